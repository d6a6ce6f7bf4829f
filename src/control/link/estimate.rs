//! State age compensation: a vehicle's newest received state, carried forward on the prior
//! model (the noise-free dynamics of `scenario::dynamics`) with the commands it was given,
//! to the decision cycle. Decisions happen on the clock; a late or lost state costs
//! accuracy, never latency. How old a state may be before its vehicle is braked or counts
//! as gone is the [`AgeRule`] (see docs/faults.md for the reasons).
//!
//! Time is counted in decision cycles of 0.1 s. A vehicle's state of cycle `k` is the state
//! from which it applies the command of cycle `k` (the simulator's state after `k` steps; a
//! DDS vehicle's state measured at its own tick within cycle `k`).

use crate::scenario::dynamics::step_prior;
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S};
use std::collections::VecDeque;

/// States up to this many cycles old (2 s) are served as usual, carried forward with their
/// commands: over 20 cycles the prior model's error is the position noise alone, about
/// 0.15 m (1 sigma at 10 m/s), while braking a vehicle on an old state was measured to cause
/// collisions (docs/faults.md).
pub const SERVE_MAX_AGE_CYCLES: u32 = 20;

/// States up to this many cycles old (2 s) keep their vehicle in the scene; beyond, it
/// counts as gone (dropping a vehicle that is still there after 0.3 s or 1 s of silence was
/// measured to cause collisions; at 40% loss a 2 s silence practically never happens).
pub const GONE_AFTER_CYCLES: u32 = 20;

/// Commands kept per vehicle since its newest state: enough to carry a state up to this
/// many cycles (an [`AgeRule`] keeps vehicles at most this long; older ones are gone).
pub const MAX_CARRY_CYCLES: u32 = 64;

/// How the age of a vehicle's newest state decides its treatment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AgeRule {
    /// Oldest state (cycles) on which the vehicle is served as usual.
    pub serve_max_age_cycles: u32,
    /// Oldest state (cycles) that keeps the vehicle in the scene (braked beyond
    /// `serve_max_age_cycles`); older means gone. Taken as at most [`MAX_CARRY_CYCLES`].
    pub gone_after_cycles: u32,
}

impl Default for AgeRule {
    fn default() -> Self {
        Self {
            serve_max_age_cycles: SERVE_MAX_AGE_CYCLES,
            gone_after_cycles: GONE_AFTER_CYCLES,
        }
    }
}

impl AgeRule {
    /// The treatment of a vehicle whose newest state is `age_cycles` old.
    pub fn treatment(&self, age_cycles: u32) -> Treatment {
        if age_cycles <= self.serve_max_age_cycles {
            Treatment::Served
        } else if age_cycles <= self.gone_after_cycles.min(MAX_CARRY_CYCLES) {
            Treatment::Braked
        } else {
            Treatment::Gone
        }
    }
}

/// What the coordinator does with a vehicle in a decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Treatment {
    /// In the scene at its carried-forward state, commanded by the controller.
    Served,
    /// In the scene at its carried-forward state (others keep avoiding it), but commanded
    /// to brake at 5 m/s^2 whatever the controller says.
    Braked,
    /// Out of the scene: no command (the vehicle brakes on its own after 0.3 s of silence).
    Gone,
}

/// A state as received: where and how fast, and for which cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedState {
    /// Cycle of the state (see the module doc).
    pub cycle: u64,
    /// Arc length along the route (m).
    pub s_m: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
}

/// A vehicle's state carried to a decision cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Arc length along the route at the decision cycle (m).
    pub s_m: f64,
    /// Speed at the decision cycle (m/s).
    pub speed_mps: f64,
    /// Cycles the newest state is older than the decision (0 = current).
    pub age_cycles: u32,
    /// What to do with the vehicle.
    pub treatment: Treatment,
}

/// The acceleration a braked vehicle is commanded (m/s^2).
pub const BRAKE_MPS2: f64 = -ACCEL_MAX_MPS2;

/// The cycle of an instant `elapsed_s` seconds after the clock's origin (the instant of
/// cycle 0's decision): the cycle whose decision instant is the latest at or before it
/// (1 µs of tolerance for rounding); `None` before the origin or for a non-finite instant.
/// A state measured at a vehicle's tick belongs to this cycle: it is the state from which the
/// vehicle applies that cycle's command.
pub fn cycle_at(elapsed_s: f64) -> Option<u64> {
    let cycles = elapsed_s / DT_S + 1e-5;
    (cycles.is_finite() && cycles >= 0.0).then(|| cycles.floor() as u64)
}

/// Carries `(s, v)` forward one prior-model step per command: the state after applying
/// `commands_mps2` in order (each clipped as the vehicles clip it).
pub fn carry_forward(
    s_m: f64,
    speed_mps: f64,
    commands_mps2: impl IntoIterator<Item = f64>,
) -> (f64, f64) {
    commands_mps2
        .into_iter()
        .fold((s_m, speed_mps), |(s, v), a| step_prior(s, v, a))
}

/// What the coordinator knows of one vehicle: its newest received state and the commands
/// it was given since. Feed it every state received ([`receive`](Self::receive)) and every
/// command sent ([`commanded`](Self::commanded)); ask it at each decision
/// ([`estimate`](Self::estimate)).
#[derive(Debug, Clone, Default)]
pub struct VehicleTrack {
    newest: Option<ReceivedState>,
    /// `(cycle, command)` in increasing cycle order.
    commands: VecDeque<(u64, f64)>,
}

impl VehicleTrack {
    /// A vehicle heard of nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The newest state received so far.
    pub fn newest(&self) -> Option<&ReceivedState> {
        self.newest.as_ref()
    }

    /// Takes a received state; keeps it only if it is newer than the newest so far (late
    /// messages can overtake each other). Non-finite values are refused. Returns whether it
    /// was kept.
    pub fn receive(&mut self, state: ReceivedState) -> bool {
        if !(state.s_m.is_finite() && state.speed_mps.is_finite()) {
            return false;
        }
        if self.newest.is_some_and(|n| n.cycle >= state.cycle) {
            return false;
        }
        self.newest = Some(state);
        while self.commands.front().is_some_and(|&(c, _)| c < state.cycle) {
            self.commands.pop_front();
        }
        true
    }

    /// Records the command the vehicle was given for `cycle` (a later record for the same
    /// cycle replaces it; cycles must not go backwards, older ones are ignored).
    pub fn commanded(&mut self, cycle: u64, accel_mps2: f64) {
        match self.commands.back_mut() {
            Some((c, a)) if *c == cycle => *a = accel_mps2,
            Some((c, _)) if *c > cycle => {}
            _ => self.commands.push_back((cycle, accel_mps2)),
        }
        while self.commands.len() > MAX_CARRY_CYCLES as usize {
            self.commands.pop_front();
        }
    }

    /// The newest state carried forward to `cycle` with the commands of the cycles in
    /// between, and the vehicle's treatment under `rule`; `None` before any state. A cycle
    /// without a recorded command is carried with the last command before it (0 if none).
    /// A state newer than `cycle` is taken as it is (age 0).
    pub fn estimate(&self, cycle: u64, rule: &AgeRule) -> Option<Estimate> {
        let newest = self.newest?;
        let age = cycle.saturating_sub(newest.cycle);
        let age_cycles = u32::try_from(age).unwrap_or(u32::MAX);
        let treatment = rule.treatment(age_cycles);
        let (s_m, speed_mps) = if treatment == Treatment::Gone {
            (newest.s_m, newest.speed_mps)
        } else {
            let mut held = 0.0;
            let mut known = self.commands.iter().peekable();
            let commands = (newest.cycle..cycle).map(|c| {
                while let Some(&&(kc, a)) = known.peek() {
                    if kc > c {
                        break;
                    }
                    held = a;
                    known.next();
                }
                held
            });
            carry_forward(newest.s_m, newest.speed_mps, commands)
        };
        Some(Estimate {
            s_m,
            speed_mps,
            age_cycles,
            treatment,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Route, Simulator, VehicleState, WorldParams};

    /// The prior model's own answer: a noise-free simulator stepped with the commands.
    fn prior_simulator(s_m: f64, speed_mps: f64, commands: &[f64]) -> (f64, f64) {
        let mut sim = Simulator::new(WorldParams::default().prior_model());
        sim.reset_states(
            0,
            &[VehicleState {
                slot: 0,
                route: Route::DU,
                s_m,
                speed_mps,
                in_scene: true,
            }],
        );
        for &a in commands {
            sim.step(&[a]);
        }
        (sim.vehicles()[0].s_m, sim.vehicles()[0].speed_mps)
    }

    #[test]
    fn states_one_two_three_cycles_old_are_carried_as_the_prior_model_would() {
        let commands = [2.5, -4.0, 7.0, 1.0];
        let rule = AgeRule::default();
        for age in 1..=3u64 {
            let mut track = VehicleTrack::new();
            let measured = 20 - age;
            assert!(track.receive(ReceivedState {
                cycle: measured,
                s_m: 12.0,
                speed_mps: 6.5,
            }));
            for (k, &a) in commands.iter().enumerate().take(age as usize) {
                track.commanded(measured + k as u64, a);
            }
            let e = track.estimate(20, &rule).unwrap();
            let mut prior = (12.0, 6.5);
            for &a in &commands[..age as usize] {
                prior = step_prior(prior.0, prior.1, a);
            }
            assert_eq!((e.s_m, e.speed_mps), prior, "age {age}");
            // The simulator without noise agrees (it sums the terms in another order).
            let (s, v) = prior_simulator(12.0, 6.5, &commands[..age as usize]);
            assert!((e.s_m - s).abs() < 1e-9 && (e.speed_mps - v).abs() < 1e-12);
            assert_eq!(e.age_cycles, age as u32);
            assert_eq!(e.treatment, Treatment::Served);
        }
    }

    #[test]
    fn instants_fall_in_the_cycle_whose_decision_precedes_them() {
        assert_eq!(cycle_at(0.0), Some(0));
        assert_eq!(cycle_at(0.0999), Some(0));
        assert_eq!(cycle_at(0.3), Some(3));
        assert_eq!(cycle_at(0.1 + 0.2), Some(3));
        assert_eq!(cycle_at(0.35), Some(3));
        assert_eq!(cycle_at(-0.01), None);
        assert_eq!(cycle_at(f64::NAN), None);
        assert_eq!(cycle_at(f64::INFINITY), None);
    }

    #[test]
    fn the_current_state_is_taken_as_it_is() {
        let mut track = VehicleTrack::new();
        assert!(track.estimate(0, &AgeRule::default()).is_none());
        track.receive(ReceivedState {
            cycle: 5,
            s_m: 3.25,
            speed_mps: 8.0,
        });
        track.commanded(5, -3.0);
        let e = track.estimate(5, &AgeRule::default()).unwrap();
        assert_eq!((e.s_m, e.speed_mps, e.age_cycles), (3.25, 8.0, 0));
        // A state from a later cycle than the decision (clock skew): as it is too.
        assert_eq!(
            track.estimate(4, &AgeRule::default()).unwrap().age_cycles,
            0
        );
    }

    #[test]
    fn the_default_rule_serves_up_to_two_seconds_then_counts_the_vehicle_gone() {
        let rule = AgeRule::default();
        assert!((0..=20).all(|age| rule.treatment(age) == Treatment::Served));
        assert!([21, 22, 100, u32::MAX]
            .iter()
            .all(|&age| rule.treatment(age) == Treatment::Gone));
    }

    #[test]
    fn older_states_are_braked_then_gone() {
        let rule = AgeRule {
            serve_max_age_cycles: 3,
            gone_after_cycles: 10,
        };
        let mut track = VehicleTrack::new();
        track.receive(ReceivedState {
            cycle: 0,
            s_m: 10.0,
            speed_mps: 9.0,
        });
        // Decision c sees the commands of the cycles before it, then gives its own.
        let mut treatments = Vec::new();
        for c in 0..12 {
            treatments.push(track.estimate(c, &rule).unwrap().treatment);
            track.commanded(c, if c < 4 { 1.0 } else { BRAKE_MPS2 });
        }
        assert!(treatments[..4].iter().all(|&t| t == Treatment::Served));
        assert!(treatments[4..11].iter().all(|&t| t == Treatment::Braked));
        assert_eq!(treatments[11], Treatment::Gone);
        // Braked cycles are carried with the brake command.
        let mut commands = vec![1.0; 4];
        commands.extend([BRAKE_MPS2; 6]);
        let e = track.estimate(10, &rule).unwrap();
        assert_eq!(
            (e.s_m, e.speed_mps),
            carry_forward(10.0, 9.0, commands.clone())
        );
        let (s, v) = prior_simulator(10.0, 9.0, &commands);
        assert!((e.s_m - s).abs() < 1e-9 && (e.speed_mps - v).abs() < 1e-12);
    }

    #[test]
    fn late_messages_do_not_replace_newer_ones_and_gaps_hold_the_last_command() {
        let mut track = VehicleTrack::new();
        let st = |cycle, s_m| ReceivedState {
            cycle,
            s_m,
            speed_mps: 5.0,
        };
        assert!(track.receive(st(4, 1.0)));
        assert!(!track.receive(st(3, 0.0)));
        assert!(!track.receive(st(4, 0.0)));
        assert!(!track.receive(st(6, f64::NAN)));
        assert_eq!(track.newest().unwrap().s_m, 1.0);
        track.commanded(4, 2.0);
        track.commanded(6, -1.0);
        let e = track.estimate(8, &AgeRule::default()).unwrap();
        assert_eq!(
            (e.s_m, e.speed_mps),
            carry_forward(1.0, 5.0, [2.0, 2.0, -1.0, -1.0])
        );
    }
}
