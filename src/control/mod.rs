//! Controllers: everything that turns a scene (every vehicle's route, position and speed)
//! into one acceleration command per vehicle. The evaluation harness, the trainer's
//! evaluation and the ROS 2 coordinator all drive controllers through [`Controller`].

pub mod brake;
pub mod clock;
pub mod cruise;
pub mod fcfs;
pub mod following;
pub mod key_map;
pub mod link;
pub mod open_traffic;
pub mod overpass;
pub mod policy;
pub mod rollout;
pub mod shield;
pub mod signal;
pub mod stop;
pub mod supervisor;
pub mod vics;

use crate::scenario::Route;

/// One vehicle as a controller sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneVehicle {
    /// Stable identity within an episode or session (slot index in the simulator, a
    /// registry index in the coordinator); lets controllers keep per-vehicle state such
    /// as warm starts.
    pub key: usize,
    /// Route the vehicle follows.
    pub route: Route,
    /// Arc length along the route (m).
    pub s_m: f64,
    /// Speed along the route (m/s).
    pub speed_mps: f64,
}

/// The scene of one control cycle: the vehicles still in the scene.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Vehicles in a stable order (slot order in the simulator).
    pub vehicles: &'a [SceneVehicle],
    /// Control cycle counter (steps since the episode or session started).
    pub cycle: u64,
}

/// Fills `out` with the scene of simulator vehicles: those still in the scene, in simulator
/// order, keyed by their simulator index (how the offline harnesses, tests and benchmarks
/// present an episode to a controller). Reuses `out`'s buffer.
pub fn simulator_scene(vehicles: &[crate::scenario::VehicleState], out: &mut Vec<SceneVehicle>) {
    out.clear();
    out.extend(
        vehicles
            .iter()
            .enumerate()
            .filter(|(_, v)| v.in_scene)
            .map(|(k, v)| SceneVehicle {
                key: k,
                route: v.route,
                s_m: v.s_m,
                speed_mps: v.speed_mps,
            }),
    );
}

/// The scene of an episode's initial state, keyed by slot (for warm-ups and tests).
pub fn initial_scene(spec: &crate::scenario::EpisodeSpec) -> Vec<SceneVehicle> {
    spec.vehicles
        .iter()
        .map(|v| SceneVehicle {
            key: v.slot,
            route: v.route,
            s_m: v.s,
            speed_mps: v.v,
        })
        .collect()
}

/// Side information about one decision, for step records and status messages.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DecisionInfo {
    /// The solver ran out of its wall-clock budget and returned its best feasible iterate.
    pub budget_exhausted: bool,
    /// Solver iterations used (0 for controllers without iterations).
    pub iterations: u32,
}

/// Why a controller gave no commands for a scene.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// The scene is outside what this controller can serve (the policy's eight slots).
    #[error("scene not servable: {0}")]
    CannotServe(String),
    /// The controller failed on a scene it should serve.
    #[error("controller failed: {0}")]
    Failed(String),
}

/// A coordinator: one acceleration per vehicle per 0.1 s cycle.
///
/// Everything that decides implements this trait; the evaluation harness, the trainer and
/// the ROS 2 coordinator drive controllers only through it. A controller that stops every
/// vehicle, run on one episode of the paper's scenario:
///
/// ```
/// use crossway::control::{Controller, ControlError, DecisionInfo, Scene};
/// use crossway::scenario::{EpisodeSpec, Outcome, WorldParams};
///
/// /// Brakes every vehicle as hard as allowed.
/// struct StopAll;
///
/// impl Controller for StopAll {
///     fn name(&self) -> &str {
///         "stop-all"
///     }
///     fn decide(&mut self, scene: &Scene<'_>, accel_mps2: &mut [f64]) -> Result<DecisionInfo, ControlError> {
///         assert_eq!(scene.vehicles.len(), accel_mps2.len());
///         accel_mps2.fill(-5.0);
///         Ok(DecisionInfo::default())
///     }
/// }
///
/// let spec = EpisodeSpec::generate(1_000_000);
/// let result = crossway::eval::run_episode(&mut StopAll, &spec, &WorldParams::default(), None)?;
/// // Nobody moves, so nobody collides and nobody passes: the episode times out.
/// assert_eq!(result.outcome, Outcome::Timeout);
/// # Ok::<(), crossway::eval::EvalError>(())
/// ```
pub trait Controller: Send {
    /// Short name (`policy`, `vics`, `fcfs`, `cruise`, `brake`, ...).
    fn name(&self) -> &str;

    /// Forget per-episode state (warm starts, reservations) before a new episode.
    fn reset(&mut self) {}

    /// The priority list of the supervisor behind this controller after the last cycle
    /// (keys, first = cleared first), given before [`Controller::decide`] by whatever
    /// supervises it (`supervised:NAME`, the coordinator's chain). Only a set policy with the
    /// list input reads it; the default ignores it.
    fn observe_priority_list(&mut self, _keys: &[usize]) {}

    /// Whether this controller may hold vehicles standing in the box while the vehicles it
    /// yields to pass them in the supervisor's list (a learned policy may; a planner that
    /// schedules every box departure, or a rule that never stops inside the box, does not).
    /// The supervisor's box-stall rule, in its default scope, applies only while such a
    /// controller decides ([`supervisor::BoxStallScope`]). The default says no.
    fn may_stall_in_box(&self) -> bool {
        false
    }

    /// Writes one command (m/s^2) per vehicle of `scene` into `accel_mps2` (same order and
    /// length). Commands beyond [-5, 5] are clamped once, at the coordinator's output.
    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError>;
}
