//! `crossway replay`: a recording's vehicle states fed again through the coordinator's own
//! intake ([`Admission`]), registry and cycle code ([`CycleLogic`]), on the recording's
//! clock ([`ManualClock`] set to each state's recorded arrival), and the commands compared
//! with the recorded ones.
//!
//! - Decisions run on the recording's clock at the same wall-clock grid instants as live
//!   (`lead` before each 0.1 s cycle), and each sees the states that arrived by its instant,
//!   so commands are matched by vehicle and the cycle they are for. A command is reproduced
//!   when the same controller produced it and its acceleration agrees within a tolerance,
//!   after the output clamp (a recording made before the clamp existed is compared as it
//!   would be published now; such recorded values are counted). Recordings made before
//!   decisions ran on the clock (arrival-triggered cycles) do not reproduce.
//! - A difference in a cycle whose decision hung on the host's speed (a link stopped on, or
//!   overran, its time budget, in the recording or in the replay) is excepted and listed
//!   apart: budget-cut solves cannot be replayed. So are later differences for the vehicles
//!   of such a cycle: the cut solve left the controller's warm start elsewhere, and its
//!   later solves converge from another point (listed apart too, with their largest
//!   difference). Give the replay's VICS an ample budget (the CLI does) and the replay
//!   itself never depends on the host's speed.
//! - Recordings do not hold DDS discovery: a vehicle counts as discovered at its first state
//!   (decisions do not depend on discovery). Episode events are fed at their recorded
//!   arrival, as live. Compute times read on the recording's clock are zero, so the
//!   chain's link budgets never trip in a replay.

use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

use crate::record::read::Recording;
use crate::ros::cdr;
use crate::ros::coordinator::admission::Admission;
use crate::ros::coordinator::cycle_logic::{CycleLogic, Due};
use crate::ros::coordinator::output::clamp_commands;
use crate::ros::coordinator::{
    Clock, CoordinatorConfig, CoordinatorSummary, FallbackChain, ManualClock,
};
use crate::ros::msgs::{
    AccelerationCommand, CoordinatorStatus, EpisodeEvent, RosMessage, Time, VehicleState,
};
use crate::ros::topics::vehicle_id_of_state_topic;

/// Default tolerance on accelerations (m/s^2): the replay runs the same code on the same
/// inputs, so anything beyond rounding is a difference.
pub const DEFAULT_TOLERANCE_MPS2: f64 = 1e-9;

/// Why a recording cannot be replayed at all.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// No `VehicleState` on a vehicle state topic.
    #[error("the recording holds no vehicle states on /crossway/vehicle/<id>/state topics")]
    NoStates,
}

/// What differs for one command.
#[derive(Debug, Clone, PartialEq)]
pub enum Mismatch {
    /// Another controller decided.
    Controller {
        /// In the recording.
        recorded: String,
        /// In the replay.
        replayed: String,
    },
    /// Same controller, another acceleration (m/s^2, after the clamp).
    Acceleration {
        /// In the recording.
        recorded: f64,
        /// In the replay.
        replayed: f64,
    },
    /// Recorded, but the replay sent no command for that state.
    MissingInReplay,
    /// Sent by the replay, but not in the recording.
    ExtraInReplay,
}

/// One command that was not reproduced.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Vehicle.
    pub vehicle_id: String,
    /// Stamp of the newest state the command was computed from.
    pub state_stamp: Time,
    /// Cycle in the recording, if it has the command.
    pub recorded_cycle: Option<u64>,
    /// Cycle in the replay, if it has the command.
    pub replayed_cycle: Option<u64>,
    /// What differs.
    pub mismatch: Mismatch,
}

/// The outcome of a replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Vehicle states fed in.
    pub vehicle_states: usize,
    /// Of those, rejected again by the intake.
    pub rejected_states: u64,
    /// Replay cycles that commanded vehicles.
    pub commanded_cycles: u64,
    /// Commands in the recording.
    pub recorded_commands: usize,
    /// Commands of the replay.
    pub replayed_commands: usize,
    /// Commands reproduced (same controller, same acceleration within the tolerance).
    pub reproduced: usize,
    /// Largest acceleration difference among the reproduced commands (m/s^2).
    pub max_abs_diff_mps2: f64,
    /// Recorded commands outside [-5, 5] m/s^2 (made before the output clamp existed);
    /// compared after clamping.
    pub recorded_outside_limit: usize,
    /// Recorded commands by controller.
    pub recorded_by_controller: BTreeMap<String, usize>,
    /// Differences in budget-cut cycles (excepted).
    pub budget_cut: Vec<Difference>,
    /// Differences for vehicles of a budget-cut cycle in later cycles (excepted: the cut
    /// solve moved the controller's warm start).
    pub after_budget_cut: Vec<Difference>,
    /// Every other difference.
    pub differences: Vec<Difference>,
}

impl ReplayReport {
    /// Every recorded command was reproduced, budget-cut cycles excepted.
    pub fn reproduced_all(&self) -> bool {
        self.differences.is_empty()
    }
}

/// A command with what the comparison needs.
struct Sent {
    cycle: u64,
    controller: String,
    accel_mps2: f64,
    state_stamp: Time,
    budget_cut: bool,
}

/// A command's vehicle and the cycle it is for.
type Key = (String, u64);

/// A vehicle state of the recording.
struct RecordedState<'a> {
    id: &'a str,
    topic: &'a str,
    log_ns: i64,
    bytes: &'a [u8],
}

/// What the replay feeds in, at its recorded arrival.
enum Arrival<'a> {
    /// A vehicle state.
    State(RecordedState<'a>),
    /// An episode event (its vehicles are done).
    EpisodeEnd(i64),
}

impl Arrival<'_> {
    fn log_ns(&self) -> i64 {
        match self {
            Arrival::State(s) => s.log_ns,
            Arrival::EpisodeEnd(ns) => *ns,
        }
    }
}

/// Replays `recording` through `chain` with `config` (the coordinator's settings) and
/// compares with the recorded commands.
pub fn replay(
    recording: &Recording,
    chain: FallbackChain,
    config: &CoordinatorConfig,
    tolerance_mps2: f64,
) -> Result<ReplayReport, ReplayError> {
    let states = recorded_states(recording);
    let Some(first) = states.first() else {
        return Err(ReplayError::NoStates);
    };
    let start_ns = recording
        .messages
        .iter()
        .map(|m| i64::try_from(m.log_time_ns).unwrap_or(i64::MAX))
        .min()
        .unwrap_or(first.log_ns);
    let end_ns = recording
        .messages
        .iter()
        .map(|m| i64::try_from(m.log_time_ns).unwrap_or(i64::MAX))
        .max()
        .unwrap_or(first.log_ns);
    let vehicle_states = states.len();
    let mut arrivals: Vec<Arrival<'_>> = states.into_iter().map(Arrival::State).collect();
    arrivals.extend(
        recording
            .messages
            .iter()
            .filter(|m| m.schema_name == EpisodeEvent::type_name())
            .filter_map(|m| i64::try_from(m.log_time_ns).ok())
            .map(Arrival::EpisodeEnd),
    );
    arrivals.sort_by_key(Arrival::log_ns);
    let clock = ManualClock::new(start_ns);
    let mut admission = Admission::new(config.limits, config.age_rule);
    let mut logic = CycleLogic::new(chain, config.trigger, config.deadline, &clock);
    let mut summary = CoordinatorSummary::default();
    let mut replayed: HashMap<Key, Sent> = HashMap::new();
    for arrival in &arrivals {
        // Live, a decision sees what arrived by its instant: decide up to just before.
        let log_ns = arrival.log_ns();
        let before = clock.instant_at(log_ns.saturating_sub(1));
        run_due_until(
            &clock,
            before,
            &mut logic,
            &mut admission,
            &mut summary,
            &mut replayed,
        );
        clock.set_ns(log_ns);
        match arrival {
            Arrival::State(s) => {
                admission.registry.add(s.id, clock.now());
                admission.state(s.id, s.topic, s.bytes, clock.wall(), clock.now());
            }
            Arrival::EpisodeEnd(_) => admission.registry.end_episode_at(clock.wall()),
        }
    }
    run_due_until(
        &clock,
        clock.instant_at(end_ns),
        &mut logic,
        &mut admission,
        &mut summary,
        &mut replayed,
    );
    let mut report = compare(recording, &replayed, tolerance_mps2);
    report.vehicle_states = vehicle_states;
    report.rejected_states = admission.rejects.total();
    report.commanded_cycles = summary.latency.count();
    Ok(report)
}

/// The recording's vehicle states in arrival order.
fn recorded_states(recording: &Recording) -> Vec<RecordedState<'_>> {
    let schema = VehicleState::type_name();
    let mut states: Vec<RecordedState<'_>> = recording
        .messages
        .iter()
        .filter(|m| m.schema_name == schema)
        .filter_map(|m| {
            Some(RecordedState {
                id: vehicle_id_of_state_topic(&m.topic)?,
                topic: &m.topic,
                log_ns: i64::try_from(m.log_time_ns).ok()?,
                bytes: &m.data,
            })
        })
        .collect();
    states.sort_by_key(|s| s.log_ns);
    states
}

/// Runs every cycle due up to `until` on the recording's clock.
fn run_due_until(
    clock: &ManualClock,
    until: Instant,
    logic: &mut CycleLogic,
    admission: &mut Admission,
    summary: &mut CoordinatorSummary,
    replayed: &mut HashMap<Key, Sent>,
) {
    while let Some(wake) = logic.next_wake(clock) {
        let at = wake.max(clock.now());
        if at > until {
            break;
        }
        clock.set_to(at);
        let rejected = admission.rejects.total();
        let due = logic.run_if_due(
            clock,
            &mut admission.registry,
            rejected,
            summary,
            &mut || {},
        );
        match due {
            Some(Due::Commanded(decided)) => {
                let status = logic.status(&decided, clock, rejected, summary);
                for cmd in &decided.commands {
                    replayed.insert(
                        (cmd.vehicle_id.clone(), cmd.cycle),
                        Sent {
                            cycle: status.cycle,
                            controller: cmd.source.clone(),
                            accel_mps2: cmd.acceleration,
                            state_stamp: cmd.state_stamp,
                            budget_cut: decided.decision.budget_cut(),
                        },
                    );
                }
            }
            Some(Due::Empty(_)) => {}
            // The instant next_wake names is always due; never spin on it.
            None => break,
        }
    }
}

/// Whether the recording was made with the safety supervisor on: some recorded status of a
/// cycle with vehicles says it supervised them (statuses written before the supervisor
/// existed read as unsupervised).
pub fn recorded_with_supervisor(recording: &Recording) -> bool {
    recording
        .messages
        .iter()
        .filter(|m| m.schema_name == CoordinatorStatus::type_name())
        .filter_map(|m| CoordinatorStatus::decode_compatible(&m.data).ok())
        .any(|s| s.supervised_vehicles > 0)
}

/// Whether a recorded status says its decision hung on a time budget.
fn status_budget_cut(s: &CoordinatorStatus) -> bool {
    s.fallback_reason.contains("time budget exhausted")
        || s.fallback_reason.contains("over time budget")
}

/// Compares the replay's commands with the recorded ones.
fn compare(
    recording: &Recording,
    replayed: &HashMap<Key, Sent>,
    tolerance_mps2: f64,
) -> ReplayReport {
    let mut budget_cut_cycles: HashMap<u64, bool> = HashMap::new();
    let mut recorded: BTreeMap<Key, AccelerationCommand> = BTreeMap::new();
    let mut report = ReplayReport {
        vehicle_states: 0,
        rejected_states: 0,
        commanded_cycles: 0,
        recorded_commands: 0,
        replayed_commands: replayed.len(),
        reproduced: 0,
        max_abs_diff_mps2: 0.0,
        recorded_outside_limit: 0,
        recorded_by_controller: BTreeMap::new(),
        budget_cut: Vec::new(),
        after_budget_cut: Vec::new(),
        differences: Vec::new(),
    };
    for m in &recording.messages {
        if m.schema_name == CoordinatorStatus::type_name() {
            if let Ok(s) = CoordinatorStatus::decode_compatible(&m.data) {
                budget_cut_cycles.insert(s.cycle, status_budget_cut(&s));
            }
        } else if m.schema_name == AccelerationCommand::type_name() {
            if let Ok(mut c) = cdr::decode::<AccelerationCommand>(&m.data) {
                let mut a = [c.acceleration];
                if clamp_commands(&mut a) > 0 {
                    report.recorded_outside_limit += 1;
                }
                c.acceleration = a[0];
                report.recorded_commands += 1;
                *report
                    .recorded_by_controller
                    .entry(c.source.clone())
                    .or_default() += 1;
                recorded.insert((c.vehicle_id.clone(), c.cycle), c);
            }
        }
    }
    // Per vehicle, the first budget-cut recorded cycle it was commanded in.
    let mut cut_from: HashMap<&str, u64> = HashMap::new();
    for ((id, cycle), c) in &recorded {
        if budget_cut_cycles.get(&c.cycle).copied().unwrap_or(false) {
            let first = cut_from.entry(id.as_str()).or_insert(*cycle);
            *first = (*first).min(*cycle);
        }
    }
    let after_cut = |id: &str, cycle: u64| cut_from.get(id).is_some_and(|c| cycle > *c);
    let mut file = |d: Difference, cut: bool| {
        let cycle = d.recorded_cycle.or(d.replayed_cycle).unwrap_or(0);
        if cut {
            report.budget_cut.push(d);
        } else if after_cut(&d.vehicle_id, cycle) {
            report.after_budget_cut.push(d);
        } else {
            report.differences.push(d);
        }
    };
    let mut reproduced = 0;
    let mut max_diff: f64 = 0.0;
    for (key, rec) in &recorded {
        let rec_cut = budget_cut_cycles.get(&rec.cycle).copied().unwrap_or(false);
        let diff = |mismatch, replayed_cycle| Difference {
            vehicle_id: key.0.clone(),
            state_stamp: rec.state_stamp,
            recorded_cycle: Some(rec.cycle),
            replayed_cycle,
            mismatch,
        };
        match replayed.get(key) {
            None => file(diff(Mismatch::MissingInReplay, None), rec_cut),
            Some(rep) if rep.controller != rec.source => file(
                diff(
                    Mismatch::Controller {
                        recorded: rec.source.clone(),
                        replayed: rep.controller.clone(),
                    },
                    Some(rep.cycle),
                ),
                rec_cut || rep.budget_cut,
            ),
            Some(rep) => {
                let d = (rep.accel_mps2 - rec.acceleration).abs();
                if d <= tolerance_mps2 {
                    reproduced += 1;
                    max_diff = max_diff.max(d);
                } else {
                    file(
                        diff(
                            Mismatch::Acceleration {
                                recorded: rec.acceleration,
                                replayed: rep.accel_mps2,
                            },
                            Some(rep.cycle),
                        ),
                        rec_cut || rep.budget_cut,
                    );
                }
            }
        }
    }
    let mut extra: Vec<(&Key, &Sent)> = replayed
        .iter()
        .filter(|(k, _)| !recorded.contains_key(*k))
        .collect();
    extra.sort_by(|a, b| a.0.cmp(b.0));
    for (key, rep) in extra {
        file(
            Difference {
                vehicle_id: key.0.clone(),
                state_stamp: rep.state_stamp,
                recorded_cycle: None,
                replayed_cycle: Some(rep.cycle),
                mismatch: Mismatch::ExtraInReplay,
            },
            rep.budget_cut,
        );
    }
    report.reproduced = reproduced;
    report.max_abs_diff_mps2 = max_diff;
    report
}
