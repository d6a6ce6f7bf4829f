//! One step of policy iteration on the supervised set policy (`--controller rollout`): every
//! cycle, each vehicle in turn tries a few held commands (by default: full acceleration for
//! 2 s), each scored by rolling the whole scene forward on the prior model under the
//! supervised policy; it keeps the one with the least total time in the scene. The rollout
//! algorithm of dynamic programming (Bertsekas), one agent at a time: on the noise-free
//! prior model it can only lower the rollout cost of the base policy. It costs hundreds of
//! policy decisions per cycle (milliseconds, as VICS does), so it runs under a budget in the
//! coordinator; docs/rollout.md has its figures.
//!
//! - **Rollout**: the vehicles now in the scene, no arrivals, the base policy and a copy of
//!   the supervisor deciding (so every scored future is one the supervisor allows).
//! - **Cost**: 0.1 s per vehicle and step in the scene over the horizon, then each vehicle
//!   still in the scene its free-flow time to pass; both continuous in position (a vehicle
//!   that passes is charged only the part of its last step it needed).
//! - **Sent**: the chosen commands of this cycle, behind the real supervisor: the
//!   controller is always supervised.
//! - **Budget**: with a compute budget per cycle (measured on the controller's [`Clock`]),
//!   a vehicle is tried only if its tries, timed by the cycle's first rollout, fit in what
//!   is left; the others keep the policy's commands.

use super::clock::{Clock, Deadline, WallClock};
use super::policy::set::SetPolicyController;
use super::supervisor::Supervisor;
use super::{ControlError, Controller, DecisionInfo, Scene, SceneVehicle};
use crate::scenario::dynamics::step_prior;
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S};
use crate::scenario::sim::has_passed;
use std::sync::Arc;

/// Default horizon of a rollout (s).
pub const HORIZON_S_DEFAULT: f64 = 6.0;
/// Default time a candidate command is held (s).
pub const HOLD_S_DEFAULT: f64 = 2.0;

/// Settings given in seconds that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RolloutSettingsError {
    /// A horizon or hold time that is negative or not a number.
    #[error("the {what} must be a non-negative number of seconds, got {seconds}")]
    Seconds {
        /// Which setting (`horizon`, `hold`).
        what: &'static str,
        /// The value given.
        seconds: f64,
    },
    /// A candidate command that is not a number.
    #[error("the candidates must be finite accelerations (m/s^2), got {0:?}")]
    Candidates(Vec<f64>),
}

/// Steps of `seconds` (rounded; at most a million), refused if negative or not a number.
fn steps_of(seconds: f64, what: &'static str) -> Result<u32, RolloutSettingsError> {
    if seconds.is_finite() && seconds >= 0.0 {
        Ok((seconds / DT_S).round().min(1e6) as u32)
    } else {
        Err(RolloutSettingsError::Seconds { what, seconds })
    }
}

/// How far and over what the rollouts look.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutSettings {
    /// Steps rolled forward per scored candidate.
    pub horizon_steps: u32,
    /// Steps a candidate command is held before the base policy takes over.
    pub hold_steps: u32,
    /// Commands each vehicle tries besides the base policy's (m/s^2).
    pub candidates_mps2: Vec<f64>,
    /// Rounds over the vehicles (each round starts from the choices of the one before).
    pub passes: u32,
    /// The candidates are offsets from the base policy's command (then clamped to the
    /// limits), not commands.
    pub relative: bool,
    /// Least improvement of the rollout cost (s) that a changed command must bring.
    pub min_gain_s: f64,
    /// Compute budget per cycle (ms; `None`: every vehicle is tried).
    pub budget_ms: Option<f64>,
}

impl RolloutSettings {
    /// The settings of a horizon and a hold time in seconds and the candidate commands, the
    /// rest at their defaults; refuses negative or non-number times and candidates.
    pub fn from_seconds(
        horizon_s: f64,
        hold_s: f64,
        candidates_mps2: Vec<f64>,
    ) -> Result<Self, RolloutSettingsError> {
        if !candidates_mps2.iter().all(|a| a.is_finite()) {
            return Err(RolloutSettingsError::Candidates(candidates_mps2));
        }
        Ok(Self {
            horizon_steps: steps_of(horizon_s, "horizon")?,
            hold_steps: steps_of(hold_s, "hold")?,
            candidates_mps2,
            passes: 1,
            relative: false,
            min_gain_s: 0.0,
            budget_ms: None,
        })
    }
}

impl Default for RolloutSettings {
    fn default() -> Self {
        Self::from_seconds(HORIZON_S_DEFAULT, HOLD_S_DEFAULT, vec![ACCEL_MAX_MPS2])
            .unwrap_or_else(|e| unreachable!("the defaults are valid: {e}"))
    }
}

/// The supervised set policy improved by rollouts.
#[derive(Debug, Clone)]
pub struct RolloutController {
    clock: Arc<dyn Clock>,
    /// Cycles in which the budget ran out before every vehicle was tried.
    cut_cycles: u64,
    policy: SetPolicyController,
    supervisor: Supervisor,
    settings: RolloutSettings,
    /// Rollouts scored since the last reset (for the cost of the method).
    rollouts: u64,
    /// Rollout cost of the policy's commands less that of the chosen ones, last cycle (s).
    last_gain_s: f64,
    /// Last cycle, per vehicle: the policy's own command where the rollout kept it, the sent
    /// command where the rollout changed it (see [`RolloutController::last_changed_labels`]).
    last_changed_labels: Vec<f64>,
}

impl RolloutController {
    /// `policy` behind `supervisor`, improved with `settings`.
    pub fn new(
        policy: SetPolicyController,
        supervisor: Supervisor,
        settings: RolloutSettings,
    ) -> Self {
        Self {
            clock: WallClock::shared(),
            cut_cycles: 0,
            policy,
            supervisor,
            settings,
            rollouts: 0,
            last_gain_s: 0.0,
            last_changed_labels: Vec::new(),
        }
    }

    /// How much the last cycle's choice lowered the rollout cost from the policy's commands
    /// (s of time in the scene; never negative: a command changes only for a lower cost).
    pub fn last_gain_s(&self) -> f64 {
        self.last_gain_s
    }

    /// Per vehicle of the last cycle's scene, in its order: the policy's own command (before
    /// the supervisor) where the rollout kept it, the sent command (after the supervisor)
    /// where the rollout changed it. Labels that teach only the rollout's changes: a network
    /// cloned on them keeps its own commands everywhere else, and behind the supervisor
    /// sends what the rollout sent.
    pub fn last_changed_labels(&self) -> &[f64] {
        &self.last_changed_labels
    }

    /// Rollouts scored since the last reset.
    pub fn rollouts(&self) -> u64 {
        self.rollouts
    }

    /// Cycles since the last reset in which the budget ran out before every vehicle was
    /// tried.
    pub fn cut_cycles(&self) -> u64 {
        self.cut_cycles
    }

    /// Measures the budget on `clock` instead of the wall clock (a replay's recorded clock;
    /// a clock that stands still never cuts a cycle short).
    pub fn set_clock(&mut self, clock: Arc<dyn Clock>) {
        self.clock = clock;
    }

    /// Total time in the scene (s) of the vehicles of `scene` over the horizon and after,
    /// when the vehicles of `held` (key, command) hold their command for the hold steps and
    /// everything else follows the supervised base policy. Infinite if the policy fails.
    fn rollout_cost_s(&mut self, scene: &Scene<'_>, held: &[(usize, f64)]) -> f64 {
        self.rollouts += 1;
        let mut policy = self.policy.clone();
        let mut supervisor = self.supervisor.clone();
        let mut vehicles: Vec<SceneVehicle> = scene.vehicles.to_vec();
        let mut commands = Vec::with_capacity(vehicles.len());
        let mut cost_s = 0.0;
        for step in 0..self.settings.horizon_steps {
            if vehicles.is_empty() {
                break;
            }
            commands.clear();
            commands.resize(vehicles.len(), 0.0);
            let now = Scene {
                vehicles: &vehicles,
                cycle: scene.cycle + u64::from(step),
            };
            if policy.decide(&now, &mut commands).is_err() {
                return f64::INFINITY;
            }
            if step < self.settings.hold_steps {
                for (v, a) in vehicles.iter().zip(commands.iter_mut()) {
                    if let Some(&(_, c)) = held.iter().find(|(k, _)| *k == v.key) {
                        *a = c;
                    }
                }
            }
            supervisor.supervise(&vehicles, &mut commands);
            cost_s += DT_S * vehicles.len() as f64;
            for (v, &a) in vehicles.iter_mut().zip(&commands) {
                (v.s_m, v.speed_mps) = step_prior(v.s_m, v.speed_mps, a);
                if has_passed(v.route, v.s_m) {
                    cost_s -= overshoot_s(v);
                }
            }
            vehicles.retain(|v| !has_passed(v.route, v.s_m));
        }
        cost_s + vehicles.iter().map(free_flow_time_s).sum::<f64>()
    }
}

/// The part of the last step a vehicle that just passed did not need (s): its distance
/// beyond the pass point over its speed, at most one step. Makes the cost continuous in
/// position, as the expected delay under noise is, so a few centimetres gained count.
fn overshoot_s(v: &SceneVehicle) -> f64 {
    let beyond_m = v.s_m - v.route.passed_s_m();
    if v.speed_mps > 0.0 {
        (beyond_m / v.speed_mps).clamp(0.0, DT_S)
    } else {
        0.0
    }
}

/// Time (s) a vehicle alone needs to pass from its state at full acceleration, continuous
/// in its position (`scenario::free_flow_steps`, less the last step's overshoot).
fn free_flow_time_s(v: &SceneVehicle) -> f64 {
    let mut alone = *v;
    let mut time_s = 0.0;
    for _ in 0..100_000 {
        if has_passed(alone.route, alone.s_m) {
            return time_s - overshoot_s(&alone);
        }
        (alone.s_m, alone.speed_mps) = step_prior(alone.s_m, alone.speed_mps, ACCEL_MAX_MPS2);
        time_s += DT_S;
    }
    time_s
}

impl Controller for RolloutController {
    fn name(&self) -> &str {
        "rollout"
    }

    fn reset(&mut self) {
        self.policy.reset();
        self.supervisor.reset();
        self.rollouts = 0;
        self.last_gain_s = 0.0;
        self.cut_cycles = 0;
        self.last_changed_labels.clear();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        let clock = Arc::clone(&self.clock);
        let deadline = self
            .settings
            .budget_ms
            .map(|ms| Deadline::after_ms(clock.as_ref(), ms));
        let mut base = self.policy.clone();
        base.decide(scene, accel_mps2)?;
        self.last_gain_s = 0.0;
        let (rollouts_before, cut_before) = (self.rollouts, self.cut_cycles);
        let proposed: Vec<f64> = accel_mps2.to_vec();
        let mut held: Vec<(usize, f64)> = Vec::new();
        if !scene.vehicles.is_empty() {
            let started_s = deadline.map_or(0.0, |d| d.elapsed_s());
            let base_s = self.rollout_cost_s(scene, &held);
            let mut best_s = base_s;
            // One rollout's time, from the first one (they all roll the same scene forward):
            // a vehicle is tried only if its tries fit in what is left of the budget.
            let rollout_s = deadline.map_or(0.0, |d| d.elapsed_s() - started_s);
            let candidates = self.settings.candidates_mps2.clone();
            let tries_s = rollout_s * candidates.len() as f64;
            'passes: for _ in 0..self.settings.passes {
                let mut changed = false;
                for (v, &p) in scene.vehicles.iter().zip(&proposed) {
                    if deadline.is_some_and(|d| d.expired() || d.remaining_s() < tries_s) {
                        self.cut_cycles += 1;
                        break 'passes;
                    }
                    let current = held.iter().position(|(k, _)| *k == v.key);
                    let mut choice = None;
                    for &c in &candidates {
                        let c = if self.settings.relative {
                            (p + c).clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
                        } else {
                            c
                        };
                        if current.is_some_and(|p| held[p].1 == c) {
                            continue;
                        }
                        let mut trial = held.clone();
                        match current {
                            Some(p) => trial[p].1 = c,
                            None => trial.push((v.key, c)),
                        }
                        let cost_s = self.rollout_cost_s(scene, &trial);
                        if cost_s < best_s - self.settings.min_gain_s.max(1e-9) {
                            best_s = cost_s;
                            choice = Some(trial);
                        }
                    }
                    if let Some(trial) = choice {
                        held = trial;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            self.last_gain_s = base_s - best_s;
            for (a, (v, &p)) in accel_mps2
                .iter_mut()
                .zip(scene.vehicles.iter().zip(&proposed))
            {
                *a = held
                    .iter()
                    .find(|(k, _)| *k == v.key)
                    .map_or(p, |&(_, c)| c);
            }
        }
        self.policy = base;
        self.supervisor.supervise(scene.vehicles, accel_mps2);
        self.last_changed_labels.clear();
        self.last_changed_labels.extend(
            scene
                .vehicles
                .iter()
                .zip(accel_mps2.iter().zip(&proposed))
                .map(|(v, (&sent, &own))| {
                    if held.iter().any(|(k, _)| *k == v.key) {
                        sent
                    } else {
                        own
                    }
                }),
        );
        Ok(DecisionInfo {
            budget_exhausted: self.cut_cycles > cut_before,
            iterations: u32::try_from(self.rollouts - rollouts_before).unwrap_or(u32::MAX),
        })
    }
}
