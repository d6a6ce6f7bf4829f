//! The latency report: what a recording says about the coordinator's timing,
//! its fallbacks and rejected inputs, and the episodes the vehicles ran.
//!
//! Computed from the recording alone (no other input), so any recording can
//! be reported on later, a truncated one included.
//!
//! - Cycle figures come from `CoordinatorStatus` (one per cycle); only cycles
//!   with at least one vehicle count (an idle coordinator decides nothing).
//! - State age at decision is per command: `AccelerationCommand`
//!   `header.stamp` (time of publication) minus its `state_stamp` (time of
//!   measurement of the state it was computed from). Both stamps come from
//!   the host's system clock, so the figure is exact on one host and includes
//!   clock offset across hosts.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::decoded::Decoded;
use super::served::ServedVehicles;
use super::stats::{Stats, StatsRatio};
use super::supervision::Supervision;
use crate::record::read::Recording;
use crate::ros::coordinator::output::ACCEL_LIMIT_MPS2;
use crate::ros::msgs::AccelerationCommand;

/// Name of the policy controller in `CoordinatorStatus.controller`.
pub const POLICY: &str = "policy";

/// How `state_age_s` is measured (stated in the report).
pub const STATE_AGE_BASIS: &str = "AccelerationCommand header.stamp - state_stamp";

/// The whole latency report (serialised as the `--json` output).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    /// What was read and whether the file was complete.
    pub recording: RecordingInfo,
    /// `CoordinatorStatus` messages (coordinator cycles) in the recording.
    pub cycles: usize,
    /// Cycles that commanded at least one vehicle (those the figures below describe).
    pub cycles_with_vehicles: usize,
    /// Policy compute time per cycle [s], over the cycles where the policy ran
    /// (its refusals, "cannot serve", included).
    pub policy_compute_s: Stats,
    /// VICS compute time per cycle [s], over the cycles where VICS ran.
    pub vics_compute_s: Stats,
    /// Both controllers on identical states: the cycles the policy decided,
    /// with VICS timed on the same states by `--shadow-vics` (Table IV).
    pub same_states: SameStates,
    /// Newest state received to last command published, per cycle [s].
    pub cycle_latency_s: Stats,
    /// Age of the state a command was computed from, per command [s].
    pub state_age_s: Stats,
    /// How `state_age_s` is measured.
    pub state_age_basis: String,
    /// Cycles decided by each controller (`policy`, `vics`, `fcfs`, `brake`).
    pub controllers: BTreeMap<String, usize>,
    /// Deadline misses seen by the coordinator and by the vehicles.
    pub deadline_misses: DeadlineMisses,
    /// Cycles the policy did not decide, by reason.
    pub fallbacks: Fallbacks,
    /// Input messages the coordinator rejected, by reason.
    pub rejected: Rejected,
    /// Episodes the simulator reported.
    pub episodes: Episodes,
    /// The coordinator's output clamp into [-5, 5] m/s^2.
    pub clamp: Clamp,
    /// The coordinator's safety supervisor (absent from reports written before it).
    #[serde(default)]
    pub supervisor: Supervision,
    /// `AccelerationCommand` messages in the recording.
    pub commands: usize,
    /// `VehicleState` messages in the recording.
    pub vehicle_states: usize,
    /// Open traffic (a recording without episode events): vehicles seen, served and their
    /// road delays, from the vehicle states; `None` otherwise.
    #[serde(default)]
    pub served: Option<ServedVehicles>,
}

/// What was read from the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingInfo {
    /// Path of the recording (empty when built from bytes).
    pub path: String,
    /// Why the file ended early (killed recorder, damage); `None` when complete.
    pub truncated: Option<String>,
    /// Whether the file had its summary section (finished properly).
    pub has_summary: bool,
    /// Messages read.
    pub messages: usize,
    /// From the first to the last message's log time [s].
    pub duration_s: f64,
    /// Messages that did not decode, by topic.
    pub undecodable: BTreeMap<String, usize>,
}

/// Policy and VICS compute times on the same states: the cycles the policy
/// decided (its commands went out; a refusal is not a decision and can take
/// next to no time) and VICS also ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SameStates {
    /// Cycles the policy decided with VICS timed alongside.
    pub cycles: usize,
    /// Policy compute time on those cycles [s].
    pub policy_compute_s: Stats,
    /// VICS compute time on those cycles [s].
    pub vics_compute_s: Stats,
    /// VICS over policy, figure by figure (the paper's "1/400 of the time").
    pub vics_over_policy: StatsRatio,
}

/// Deadline misses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeadlineMisses {
    /// Coordinator's cumulative count (largest `CoordinatorStatus.deadline_misses` seen).
    pub coordinator_cumulative: u32,
    /// Steps the vehicles ran on a stale command, summed over episodes.
    pub vehicle_stale_steps: u64,
    /// Per episode (from `EpisodeEvent`).
    pub per_episode: Vec<EpisodeMisses>,
}

/// One episode's deadline misses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMisses {
    /// Episode index within the simulator run.
    pub episode_index: u64,
    /// Scenario seed.
    pub seed: u64,
    /// Steps on a stale command.
    pub deadline_misses: u32,
}

/// Cycles the policy did not decide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fallbacks {
    /// Cycles with a non-empty `fallback_reason`.
    pub cycles: usize,
    /// Those cycles by `fallback_reason`, measured numbers replaced by `#`
    /// ("vics: over time budget: # ms > # ms"), so that reasons group by kind.
    pub by_reason: BTreeMap<String, usize>,
    /// Those cycles by the controller that decided instead.
    pub by_controller: BTreeMap<String, usize>,
}

/// The output clamp: commands changed into [-5, 5] m/s^2 before publication.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clamp {
    /// Commands the coordinator clamped (sum of `CoordinatorStatus.clamped_commands`).
    pub clamped_commands: u64,
    /// Cycles with at least one clamped command.
    pub cycles: usize,
    /// Recorded commands outside [-5, 5] m/s^2 or not finite (0 since the clamp exists;
    /// older recordings have them).
    pub commands_outside_limit: usize,
}

/// Rejected inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    /// `RejectedInput` messages in the recording.
    pub total: usize,
    /// Those messages by reason.
    pub by_reason: BTreeMap<String, usize>,
    /// Coordinator's cumulative count (largest `CoordinatorStatus.rejected_inputs` seen).
    pub coordinator_cumulative: u32,
}

/// Episodes the simulator reported (`EpisodeEvent`, duplicates removed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episodes {
    /// Episodes seen.
    pub count: usize,
    /// Outcome `success`.
    pub successes: usize,
    /// Outcome `collision`.
    pub collisions: usize,
    /// Outcome `timeout`.
    pub timeouts: usize,
    /// Any other outcome string.
    pub other: usize,
    /// Mean length of the successful episodes [steps of 0.1 s] (the paper's
    /// "average episode length"); null when none succeeded.
    #[serde(with = "super::stats::nan_as_null")]
    pub mean_length: f64,
    /// Mean length of all episodes [steps].
    #[serde(with = "super::stats::nan_as_null")]
    pub mean_length_all: f64,
    /// Each episode, in the order reported.
    pub list: Vec<EpisodeSummary>,
}

/// One episode as reported by the simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Episode index within the simulator run.
    pub episode_index: u64,
    /// Scenario seed.
    pub seed: u64,
    /// `success`, `collision` or `timeout`.
    pub outcome: String,
    /// Length [steps].
    pub length_steps: u32,
    /// Episode return.
    #[serde(with = "super::stats::nan_as_null")]
    pub reward: f64,
    /// Steps on a stale command.
    pub deadline_misses: u32,
}

impl LatencyReport {
    /// Computes the report of a recording read with [`crate::record::read`];
    /// `path` is only shown.
    pub fn from_recording(recording: &Recording, path: &str) -> LatencyReport {
        LatencyReport::from_parts(recording, &Decoded::from_recording(recording), path)
    }

    /// Like [`Self::from_recording`] with the recording already decoded (`decoded`
    /// must come from `recording`).
    pub fn from_parts(recording: &Recording, decoded: &Decoded, path: &str) -> LatencyReport {
        let mut report = LatencyReport::from_decoded(decoded);
        report.recording.path = path.to_string();
        report.recording.truncated = recording.truncated.clone();
        report.recording.has_summary = recording.has_summary;
        report.recording.messages = recording.messages.len();
        if decoded.episodes.is_empty() {
            report.served = ServedVehicles::of_recording(recording);
        }
        report
    }

    /// Computes the report of already decoded messages (the file facts stay empty).
    pub fn from_decoded(d: &Decoded) -> LatencyReport {
        let active: Vec<_> = d.active_statuses().collect();
        let both: Vec<_> = active
            .iter()
            .filter(|s| {
                s.controller == POLICY
                    && s.policy_compute_s.is_finite()
                    && s.vics_compute_s.is_finite()
            })
            .collect();
        let same_policy = Stats::of(both.iter().map(|s| s.policy_compute_s));
        let same_vics = Stats::of(both.iter().map(|s| s.vics_compute_s));

        let mut controllers = BTreeMap::new();
        let mut fallbacks = Fallbacks {
            cycles: 0,
            by_reason: BTreeMap::new(),
            by_controller: BTreeMap::new(),
        };
        for s in &active {
            *controllers.entry(s.controller.clone()).or_insert(0) += 1;
            if !s.fallback_reason.is_empty() {
                fallbacks.cycles += 1;
                *fallbacks
                    .by_reason
                    .entry(reason_kind(&s.fallback_reason))
                    .or_insert(0) += 1;
                *fallbacks
                    .by_controller
                    .entry(s.controller.clone())
                    .or_insert(0) += 1;
            }
        }

        let mut by_reason = BTreeMap::new();
        for r in &d.rejected {
            *by_reason.entry(r.msg.reason.clone()).or_insert(0) += 1;
        }
        let statuses = d.statuses.iter().map(|s| &s.msg);
        let episodes = episodes(d);
        let duration_s = d
            .log_time_span_ns
            .map(|(lo, hi)| (hi - lo) as f64 * 1e-9)
            .unwrap_or(0.0);

        LatencyReport {
            recording: RecordingInfo {
                path: String::new(),
                truncated: None,
                has_summary: false,
                messages: 0,
                duration_s,
                undecodable: d.undecodable.clone(),
            },
            cycles: d.statuses.len(),
            cycles_with_vehicles: active.len(),
            policy_compute_s: Stats::of(active.iter().map(|s| s.policy_compute_s)),
            vics_compute_s: Stats::of(active.iter().map(|s| s.vics_compute_s)),
            same_states: SameStates {
                cycles: both.len(),
                vics_over_policy: StatsRatio::of(&same_vics, &same_policy),
                policy_compute_s: same_policy,
                vics_compute_s: same_vics,
            },
            cycle_latency_s: Stats::of(active.iter().map(|s| s.cycle_latency_s)),
            state_age_s: Stats::of(d.commands.iter().map(|c| state_age_s(&c.msg))),
            state_age_basis: STATE_AGE_BASIS.to_string(),
            controllers,
            deadline_misses: DeadlineMisses {
                coordinator_cumulative: statuses
                    .clone()
                    .map(|s| s.deadline_misses)
                    .max()
                    .unwrap_or(0),
                vehicle_stale_steps: episodes
                    .list
                    .iter()
                    .map(|e| u64::from(e.deadline_misses))
                    .sum(),
                per_episode: episodes
                    .list
                    .iter()
                    .map(|e| EpisodeMisses {
                        episode_index: e.episode_index,
                        seed: e.seed,
                        deadline_misses: e.deadline_misses,
                    })
                    .collect(),
            },
            fallbacks,
            rejected: Rejected {
                total: d.rejected.len(),
                by_reason,
                coordinator_cumulative: statuses.map(|s| s.rejected_inputs).max().unwrap_or(0),
            },
            episodes,
            clamp: Clamp {
                clamped_commands: active.iter().map(|s| u64::from(s.clamped_commands)).sum(),
                cycles: active.iter().filter(|s| s.clamped_commands > 0).count(),
                commands_outside_limit: d
                    .commands
                    .iter()
                    .filter(|c| {
                        let a = c.msg.acceleration;
                        !a.is_finite() || a.abs() > ACCEL_LIMIT_MPS2
                    })
                    .count(),
            },
            supervisor: Supervision::of(active.iter().copied()),
            commands: d.commands.len(),
            vehicle_states: d.vehicle_states,
            served: None,
        }
    }
}

/// Age of the state a command was computed from when it was published [s]
/// (see [`STATE_AGE_BASIS`]).
pub fn state_age_s(cmd: &AccelerationCommand) -> f64 {
    (cmd.header.stamp.as_nanos() - cmd.state_stamp.as_nanos()) as f64 * 1e-9
}

/// `reason` with every number (digits, a decimal point between digits) replaced
/// by `#`, so reasons that differ only in measured values count together.
pub fn reason_kind(reason: &str) -> String {
    let chars: Vec<char> = reason.chars().collect();
    let digit = |i: usize| chars.get(i).is_some_and(char::is_ascii_digit);
    let mut out = String::with_capacity(reason.len());
    let mut i = 0;
    while i < chars.len() {
        if digit(i) {
            while digit(i) || (chars[i] == '.' && digit(i + 1)) {
                i += 1;
                if i == chars.len() {
                    break;
                }
            }
            out.push('#');
        } else {
            out.push(chars[i]);
            i += 1;
        }
    }
    out
}

/// The episodes of `d`, each reported once (a re-delivered event has the same
/// index, seed and stamp).
fn episodes(d: &Decoded) -> Episodes {
    let mut seen = BTreeSet::new();
    let list: Vec<EpisodeSummary> = d
        .episodes
        .iter()
        .map(|e| &e.msg)
        .filter(|e| seen.insert((e.episode_index, e.seed, e.header.stamp)))
        .map(|e| EpisodeSummary {
            episode_index: e.episode_index,
            seed: e.seed,
            outcome: e.outcome.clone(),
            length_steps: e.length_steps,
            reward: e.reward,
            deadline_misses: e.deadline_misses,
        })
        .collect();
    let count_of = |o: &str| list.iter().filter(|e| e.outcome == o).count();
    let (successes, collisions, timeouts) = (
        count_of("success"),
        count_of("collision"),
        count_of("timeout"),
    );
    let mean = |it: &mut dyn Iterator<Item = u32>| {
        let (sum, n) = it.fold((0.0, 0usize), |(s, n), l| (s + f64::from(l), n + 1));
        if n > 0 {
            sum / n as f64
        } else {
            f64::NAN
        }
    };
    Episodes {
        count: list.len(),
        successes,
        collisions,
        timeouts,
        other: list.len() - successes - collisions - timeouts,
        mean_length: mean(
            &mut list
                .iter()
                .filter(|e| e.outcome == "success")
                .map(|e| e.length_steps),
        ),
        mean_length_all: mean(&mut list.iter().map(|e| e.length_steps)),
        list,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::decoded::Logged;
    use crate::ros::msgs::CoordinatorStatus;

    fn status(controller: &str, policy_s: f64, vics_s: f64) -> Logged<CoordinatorStatus> {
        Logged {
            log_time_ns: 0,
            msg: CoordinatorStatus {
                vehicles: 3,
                controller: controller.into(),
                policy_compute_s: policy_s,
                vics_compute_s: vics_s,
                ..Default::default()
            },
        }
    }

    #[test]
    fn quick_policy_refusals_count_apart() {
        let d = Decoded {
            statuses: vec![
                status("policy", 2e-3, 0.1),
                status("policy", 4e-3, 0.2),
                status("vics", 1e-6, 0.3), // the policy refused at once
                status("brake", f64::NAN, 0.4),
            ],
            ..Default::default()
        };
        let r = LatencyReport::from_decoded(&d);
        assert_eq!(r.policy_compute_s.n, 3);
        assert_eq!(r.vics_compute_s.n, 4);
        let same = &r.same_states;
        assert_eq!(same.cycles, 2);
        assert_eq!(same.policy_compute_s.p50, 2e-3);
        assert_eq!(same.policy_compute_s.max, 4e-3);
        assert_eq!(same.vics_compute_s.max, 0.2);
        assert_eq!(r.fallbacks.cycles, 0); // no reason given: not counted as fallback
        assert_eq!(r.controllers["vics"], 1);
    }

    #[test]
    fn reasons_group_without_their_numbers() {
        assert_eq!(
            reason_kind("vics: over time budget: 12.34 ms > 8.00 ms"),
            "vics: over time budget: # ms > # ms"
        );
        assert_eq!(
            reason_kind("policy: cannot serve: two on DL"),
            "policy: cannot serve: two on DL"
        );
        assert_eq!(reason_kind("v12 off by 3."), "v# off by #.");
        assert_eq!(reason_kind("1.5.7"), "#");
    }
}
