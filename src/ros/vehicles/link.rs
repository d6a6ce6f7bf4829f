//! The vehicles' side of the radio link over DDS: each vehicle ticks on its own phase of the
//! shared 10 Hz wall-clock grid ([`crate::control::link::grid`]), its state messages go
//! through the fault model (lost, or sent after their delay), and at its tick of cycle `k`
//! it applies the newest command it heard whose cycle is at most `k`.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use super::episode::{check_signal, VehiclesError};
use crate::control::link::{cycle_start_ns, Delivery, VehicleLink};
use crate::ros::msgs::{Time, VehicleState};
use crate::ros::signals::ShutdownSignal;

/// Maps wall-clock instants (ns since the epoch) to the monotonic clock the node sleeps on,
/// from one reading of both at its creation.
#[derive(Debug, Clone, Copy)]
pub(super) struct WallTimer {
    origin_ns: i64,
    origin: Instant,
}

impl WallTimer {
    /// Both clocks read now.
    pub(super) fn start() -> Self {
        Self {
            origin: Instant::now(),
            origin_ns: Time::now().as_nanos(),
        }
    }

    /// The wall time now (ns since the epoch), as this timer sees it.
    pub(super) fn wall_ns(&self) -> i64 {
        let elapsed = i64::try_from(self.origin.elapsed().as_nanos()).unwrap_or(i64::MAX / 2);
        self.origin_ns.saturating_add(elapsed)
    }

    /// The monotonic instant of the wall instant `ns` (the origin if it is earlier).
    pub(super) fn instant_of(&self, ns: i64) -> Instant {
        let ahead = u64::try_from(ns.saturating_sub(self.origin_ns)).unwrap_or(0);
        self.origin + Duration::from_nanos(ahead)
    }

    /// Wall instant of the tick of cycle `cycle` at phase `phase_us`.
    pub(super) fn tick_ns(cycle: u64, phase_us: u64) -> i64 {
        let phase_ns = i64::try_from(phase_us).unwrap_or(0).saturating_mul(1_000);
        cycle_start_ns(cycle).saturating_add(phase_ns)
    }
}

/// State messages on their way: sent when their delay has passed (messages may overtake
/// each other).
#[derive(Debug)]
pub(super) struct Outbox<K> {
    queue: Vec<(Instant, u64, K, VehicleState)>,
    seq: u64,
}

impl<K: Copy> Default for Outbox<K> {
    fn default() -> Self {
        Self {
            queue: Vec::new(),
            seq: 0,
        }
    }
}

impl<K: Copy> Outbox<K> {
    /// Queues `msg` of vehicle `key` as `link` decides for its tick `tick`, published at
    /// `published`: dropped when lost, else due after its delay. Returns whether it goes.
    pub(super) fn post(
        &mut self,
        link: &mut VehicleLink,
        tick: u64,
        published: Instant,
        key: K,
        msg: VehicleState,
    ) -> bool {
        match link.delivery(tick) {
            Delivery::Lost => false,
            Delivery::Delayed { delay_us } => {
                let at = published + Duration::from_micros(delay_us);
                self.queue.push((at, self.seq, key, msg));
                self.seq += 1;
                true
            }
        }
    }

    /// When the next message is due.
    pub(super) fn next_at(&self) -> Option<Instant> {
        self.queue.iter().map(|q| q.0).min()
    }

    /// The earliest message due at `now` (in order of due time, then of posting).
    pub(super) fn pop_due(&mut self, now: Instant) -> Option<(K, VehicleState)> {
        let (i, _) = self
            .queue
            .iter()
            .enumerate()
            .filter(|(_, q)| q.0 <= now)
            .min_by_key(|(_, q)| (q.0, q.1))?;
        let (_, _, key, msg) = self.queue.swap_remove(i);
        Some((key, msg))
    }

    /// Whether a message of `key` is still on its way.
    pub(super) fn holds(&self, key: K) -> bool
    where
        K: PartialEq,
    {
        self.queue.iter().any(|q| q.2 == key)
    }

    /// Forgets every queued message (the episode ended).
    pub(super) fn clear(&mut self) {
        self.queue.clear();
    }
}

/// Hands to `send` every message of `outbox` due before `until`, sleeping until each is
/// due, then sleeps until `until` (a shutdown signal interrupts).
pub(super) fn send_until<K: Copy>(
    outbox: &mut Outbox<K>,
    until: Instant,
    shutdown: &ShutdownSignal,
    mut send: impl FnMut(K, VehicleState),
) -> Result<(), VehiclesError> {
    loop {
        check_signal(shutdown)?;
        let next = outbox.next_at().filter(|&at| at <= until);
        let wake = next.unwrap_or(until);
        let now = Instant::now();
        if wake > now {
            std::thread::sleep(wake - now);
        }
        if next.is_none() {
            return Ok(());
        }
        while let Some((key, msg)) = outbox.pop_due(Instant::now().min(until)) {
            send(key, msg);
        }
    }
}

/// Commands one vehicle heard, by the cycle they are for.
#[derive(Debug, Clone, Default)]
pub(super) struct HeardCommands {
    by_cycle: BTreeMap<u64, f64>,
}

impl HeardCommands {
    /// A command for `cycle` (a later one for the same cycle replaces it).
    pub(super) fn hear(&mut self, cycle: u64, accel_mps2: f64) {
        self.by_cycle.insert(cycle, accel_mps2);
    }

    /// The newest command for a cycle at most `cycle`, with its cycle; older ones are
    /// forgotten, later ones kept for their ticks.
    pub(super) fn for_tick(&mut self, cycle: u64) -> Option<(u64, f64)> {
        let (&c, &a) = self.by_cycle.range(..=cycle).next_back()?;
        self.by_cycle = self.by_cycle.split_off(&c);
        Some((c, a))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::link::{LinkFaultConfig, LinkFaults};

    #[test]
    fn a_tick_applies_the_newest_command_not_after_it() {
        let mut h = HeardCommands::default();
        assert_eq!(h.for_tick(5), None);
        h.hear(4, 1.0);
        h.hear(6, 3.0);
        h.hear(5, 2.0);
        assert_eq!(h.for_tick(5), Some((5, 2.0)));
        // Nothing new for 6 yet? 6 was heard early: it waits for its tick.
        assert_eq!(h.for_tick(5), Some((5, 2.0)));
        assert_eq!(h.for_tick(7), Some((6, 3.0)));
        h.hear(3, -1.0);
        assert_eq!(h.for_tick(7), Some((6, 3.0)));
    }

    #[test]
    fn lost_states_never_leave_and_late_ones_leave_in_due_order() {
        let config = LinkFaultConfig {
            drop_probability: 0.5,
            delay_mean_ms: 20.0,
            delay_jitter_ms: 10.0,
            unsynchronised: true,
        };
        let faults = LinkFaults::new(config, 7).unwrap();
        let mut link = faults.vehicle(0);
        let mut outbox: Outbox<usize> = Outbox::default();
        let t0 = Instant::now();
        let mut sent = 0;
        for tick in 0..200u64 {
            let published = t0 + Duration::from_millis(100 * tick);
            let expected = matches!(link.delivery(tick), Delivery::Delayed { .. });
            let went = outbox.post(&mut link, tick, published, 0, VehicleState::default());
            assert_eq!(went, expected);
            sent += usize::from(went);
        }
        assert!((60..140).contains(&sent), "{sent} of 200");
        let mut last = t0;
        let mut popped = 0;
        while let Some(at) = outbox.next_at() {
            assert!(at >= last && at >= t0 + Duration::from_millis(10));
            assert!(outbox.pop_due(at).is_some());
            last = at;
            popped += 1;
        }
        assert_eq!(popped, sent);
        let w = WallTimer::start();
        assert!(w.instant_of(w.wall_ns() + 5_000_000) > Instant::now());
        assert_eq!(WallTimer::tick_ns(3, 250), 300_250_000);
    }
}
