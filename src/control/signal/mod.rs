//! `signal`: the fixed-time traffic signal a traffic engineer would install (docs/scenario.md,
//! "Reference controllers for open traffic"). Four phases, one entrance green at a time,
//! 3 s amber, the computed all-red ([`allred`]); cycle and greens by Webster's method
//! ([`webster`]) from the run's per-entrance flows with the saturation flow and lost time
//! measured on this geometry ([`saturation`]), 5 s minimum green, cycle at most 120 s
//! ([`timing`]). The stop line is the box entry.
//!
//! Its vehicles are human drivers with the reference following rule (`t_r = 0.9 s`), heading
//! for their desired speed before the box (estimated, see
//! [`crate::control::following::desired_speed`]) and for 10 m/s in it:
//! - green: drive on;
//! - amber: each driver decides once, when it first sees the amber (its onset, or its first
//!   cycle in the scene if it appears during it), to stop if it can at 3 m/s^2 or less, else
//!   to go; a stopping driver brakes to stop [`timing::STOP_MARGIN_M`] before the line;
//! - red: a driver still before the line stops if it can at 5 m/s^2 (at 3 m/s^2 when that is
//!   enough), whatever it decided at amber; one that cannot goes on.

pub mod allred;
pub mod saturation;
pub mod timing;
pub mod webster;

#[cfg(test)]
mod tests;

pub use timing::{Light, SignalError, SignalTiming};

#[cfg(test)]
use super::SceneVehicle;

use super::following::{
    accel_to_stop_within_mps2, can_stop_within, DesiredSpeeds, FollowingRule, LaneScope,
};
use super::{ControlError, Controller, DecisionInfo, Scene};
use crate::scenario::params::{DT_S, SPEED_MAX_MPS, VEHICLE_LENGTH_M};
use crate::scenario::Arm;
use std::collections::HashMap;
use timing::{
    can_stop_for, AMBER_STOP_DECEL_MPS2, LINE_SLACK_M, RED_STOP_DECEL_MPS2, STOP_MARGIN_M,
};

/// A driver's decision at amber onset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AmberChoice {
    Stop,
    Go,
}

/// The fixed-time signal controller.
#[derive(Debug, Clone)]
pub struct Signal {
    timing: SignalTiming,
    rule: FollowingRule,
    desired: DesiredSpeeds,
    /// Per key, during an amber: the entrance, the amber's phase number and the choice.
    choices: HashMap<usize, (Arm, u64, AmberChoice)>,
}

impl Signal {
    /// The signal timed by Webster's method for per-entrance flows (veh/h, D, U, L, R).
    pub fn new(entrance_flows_vph: [f64; 4]) -> Result<Self, SignalError> {
        Ok(Self::with_timing(SignalTiming::from_flows(
            entrance_flows_vph,
        )?))
    }

    /// The signal with a given timing.
    pub fn with_timing(timing: SignalTiming) -> Self {
        Self {
            timing,
            rule: FollowingRule::human(),
            desired: DesiredSpeeds::default(),
            choices: HashMap::new(),
        }
    }

    /// The timing in use (its `Display` is the line the traffic command prints).
    pub fn timing(&self) -> &SignalTiming {
        &self.timing
    }
}

impl Controller for Signal {
    fn name(&self) -> &str {
        "signal"
    }

    fn reset(&mut self) {
        self.desired.clear();
        self.choices.clear();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        super::following::check_command_slots(scene, accel_mps2)?;
        let cycle = scene.cycle;
        self.desired.update(scene.vehicles, cycle);
        for (i, v) in scene.vehicles.iter().enumerate() {
            let line_m = v.route.box_entry_s_m();
            let front_gap_m = line_m - (v.s_m + VEHICLE_LENGTH_M / 2.0);
            let before = front_gap_m > -LINE_SLACK_M;
            let target = if before {
                self.desired.get_mps(v.key)
            } else {
                SPEED_MAX_MPS
            };
            let mut a = self
                .rule
                .accel_in_lane_mps2(scene.vehicles, i, target, LaneScope::AnyLane);
            if before {
                let arm = v.route.entrance();
                let stop = match self.timing.light(cycle, arm) {
                    Light::Green => false,
                    Light::Amber => {
                        let phase = self.timing.phase_number(cycle, arm);
                        let decided = self.choices.get(&v.key).filter(|c| c.1 == phase);
                        let choice = match decided {
                            Some(c) => c.2,
                            None => {
                                // First sight of this amber: decide once.
                                let choice = if can_stop_for(
                                    v.speed_mps,
                                    front_gap_m,
                                    AMBER_STOP_DECEL_MPS2,
                                ) {
                                    AmberChoice::Stop
                                } else {
                                    AmberChoice::Go
                                };
                                self.choices.insert(v.key, (arm, phase, choice));
                                choice
                            }
                        };
                        choice == AmberChoice::Stop
                    }
                    Light::Red => can_stop_for(v.speed_mps, front_gap_m, RED_STOP_DECEL_MPS2),
                };
                if stop {
                    a = a.min(stop_at_line_mps2(v.speed_mps, front_gap_m));
                }
            }
            accel_mps2[i] = a;
        }
        // A choice lives as long as its amber.
        let timing = &self.timing;
        self.choices.retain(|_, c| {
            timing.light(cycle, c.0) == Light::Amber && timing.phase_number(cycle, c.0) == c.1
        });
        Ok(DecisionInfo::default())
    }
}

/// Command that stops a driver whose front is `front_gap_m` before the line
/// [`STOP_MARGIN_M`] before it: on the way, the largest command that still lets it stop
/// there at 3 m/s^2; when that is no longer enough, braking at what it takes (at most
/// 5 m/s^2, never accelerating), aiming at the line itself once the margin is out of reach.
pub fn stop_at_line_mps2(speed_mps: f64, front_gap_m: f64) -> f64 {
    let room_m = front_gap_m - STOP_MARGIN_M;
    if can_stop_within(speed_mps, room_m + STOP_TOLERANCE_M, AMBER_STOP_DECEL_MPS2) {
        return accel_to_stop_within_mps2(speed_mps, room_m, AMBER_STOP_DECEL_MPS2);
    }
    let v = speed_mps.max(0.0);
    let aim_m = if can_stop_within(v, room_m, RED_STOP_DECEL_MPS2) {
        room_m
    } else {
        front_gap_m
    };
    // Constant braking d stops within v^2 / (2 d) + v dt / 2 (see `following`).
    let free_m = aim_m - v * DT_S / 2.0;
    if free_m <= 0.0 {
        return -RED_STOP_DECEL_MPS2;
    }
    -(v * v / (2.0 * free_m)).min(RED_STOP_DECEL_MPS2)
}

/// Slack (m) of the stop test that keeps a driver on its 3 m/s^2 plan despite rounding.
const STOP_TOLERANCE_M: f64 = 1e-6;
