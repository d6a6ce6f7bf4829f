//! The coordinator's output clamp: the last step before commands are published.
//!
//! Whoever decided (any chain link, and later a safety supervisor between the decision and
//! this clamp), every published `AccelerationCommand.acceleration` is finite and within
//! [-[`ACCEL_LIMIT_MPS2`], +[`ACCEL_LIMIT_MPS2`]]: a vehicle that does not clip, or clips
//! to its own limits, is never driven by an unchecked number. The simulator clips to the
//! same range, so clamping here changes nothing a simulated vehicle does (offline
//! evaluation and the closed loop stay equal); every clamped command is counted.

use crate::scenario::params::ACCEL_MAX_MPS2;

/// Largest magnitude of a published command (m/s^2): the vehicles' acceleration limit.
pub const ACCEL_LIMIT_MPS2: f64 = ACCEL_MAX_MPS2;

/// Clamps every command into [-limit, limit] (a non-finite one becomes full braking, as the
/// simulator reads it: `scenario::dynamics::applied_accel_mps2`) and
/// returns how many were changed.
pub fn clamp_commands(accel_mps2: &mut [f64]) -> u32 {
    let mut clamped = 0u32;
    for a in accel_mps2.iter_mut() {
        let safe = if a.is_finite() {
            a.clamp(-ACCEL_LIMIT_MPS2, ACCEL_LIMIT_MPS2)
        } else {
            -ACCEL_LIMIT_MPS2
        };
        if safe.to_bits() != a.to_bits() {
            clamped = clamped.saturating_add(1);
            *a = safe;
        }
    }
    clamped
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamps_into_the_limit_and_counts() {
        let mut a = [30.0, -8.2, 4.99, -5.0, 5.0, f64::NAN, f64::INFINITY, 0.0];
        assert_eq!(clamp_commands(&mut a), 4);
        assert_eq!(a, [5.0, -5.0, 4.99, -5.0, 5.0, -5.0, -5.0, 0.0]);
        assert_eq!(clamp_commands(&mut a), 0);
    }
}
