//! The shared 10 Hz cycle grid on the wall clock: cycle `k` is the 0.1 s slot starting at
//! `k * 0.1 s` after the Unix epoch (ROS time). The coordinator and every vehicle read the
//! same clock (one host, or GNSS-disciplined clocks on the road), so a state's stamp names
//! its cycle and a command's cycle names the tick it is for, without any handshake.

use super::faults::CYCLE_US;

/// Length of a cycle (ns).
pub const CYCLE_NS: i64 = CYCLE_US as i64 * 1_000;

/// Tolerance of [`cycle_of_ns`] for an instant a hair before a cycle's start (ns): as
/// [`super::cycle_at`]'s 1 µs.
const TOLERANCE_NS: i64 = 1_000;

/// The cycle of the wall instant `ns` (ns since the epoch): the latest cycle starting at or
/// before it (1 µs tolerance); `None` before the epoch.
pub fn cycle_of_ns(ns: i64) -> Option<u64> {
    let shifted = ns.checked_add(TOLERANCE_NS)?;
    (shifted >= 0).then_some((shifted / CYCLE_NS) as u64)
}

/// Wall instant (ns since the epoch) at which cycle `cycle` starts (saturating).
pub fn cycle_start_ns(cycle: u64) -> i64 {
    i64::try_from(cycle)
        .ok()
        .and_then(|c| c.checked_mul(CYCLE_NS))
        .unwrap_or(i64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instants_fall_in_the_slot_that_starts_before_them() {
        assert_eq!(CYCLE_NS, 100_000_000);
        let c = 17_000_000_000u64;
        let start = cycle_start_ns(c);
        assert_eq!(cycle_of_ns(start), Some(c));
        assert_eq!(cycle_of_ns(start - 500), Some(c));
        assert_eq!(cycle_of_ns(start - 2_000), Some(c - 1));
        assert_eq!(cycle_of_ns(start + CYCLE_NS - 2_000), Some(c));
        assert_eq!(cycle_of_ns(-5_000), None);
        assert_eq!(cycle_of_ns(i64::MAX), None);
        assert_eq!(cycle_start_ns(u64::MAX), i64::MAX);
    }
}
