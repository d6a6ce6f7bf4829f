//! What an open-traffic run records: one record per arrival, every collision, the deadlock if
//! any, passes in the window and the longest entry queue. Figures (means, percentiles) are
//! made from these by the evaluation.

use super::config::TrafficConfig;
use crate::scenario::params::DT_S;
use crate::scenario::route::Route;

/// The life of one arrival.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VehicleRecord {
    /// Arrival index (the vehicle's key for the whole run).
    pub index: usize,
    /// Route.
    pub route: Route,
    /// Desired entry speed `v0` (m/s).
    pub v0_mps: f64,
    /// Step it joined its entry queue (delay counts from here).
    pub join_step: u64,
    /// Step it entered the road (`None` while queued).
    pub entry_step: Option<u64>,
    /// Speed it entered the road with, `v_in` (m/s; 0 while queued).
    pub entry_speed_mps: f64,
    /// End of the step in which it passed: that step's index + 1 (pass time = `pass_step * 0.1 s`).
    pub pass_step: Option<u64>,
    /// Set when it was removed in a collision (never served).
    pub collided: bool,
    /// Stops: each fall of speed below 0.5 m/s on the road, plus one for waiting in the queue.
    pub stops: u32,
    /// Steps it would need alone from `s = 0` at `v0`, full acceleration to 10 m/s, to pass.
    pub free_flow_steps: u32,
    /// Joined during the measured window (warm-up vehicles are not measured).
    pub measured: bool,
}

impl VehicleRecord {
    /// Delay (s): arrival-to-pass time minus the free-flow time; `None` unless it passed.
    pub fn delay_s(&self) -> Option<f64> {
        self.pass_step
            .map(|p| (p as f64 - self.join_step as f64 - self.free_flow_steps as f64) * DT_S)
    }

    /// Passed (and so served).
    pub fn served(&self) -> bool {
        self.pass_step.is_some()
    }
}

/// One body of a colliding pair.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CollidedVehicle {
    /// Arrival index.
    pub key: usize,
    /// Route.
    pub route: Route,
    /// Speed after the step in which the bodies overlapped (m/s).
    pub speed_mps: f64,
    /// Arc length (m).
    pub s_m: f64,
}

/// A colliding pair (both were removed).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CollisionEvent {
    /// Step in which the bodies overlapped.
    pub step: u64,
    /// Time at the end of that step (s).
    pub time_s: f64,
    /// The two vehicles, lower arrival index first.
    pub vehicles: [CollidedVehicle; 2],
}

/// A stalled run: no vehicle passed for the deadlock time while vehicles were in the scene.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Deadlock {
    /// Step at which it was declared (the run stopped there).
    pub step: u64,
    /// Time (s).
    pub time_s: f64,
    /// Vehicles on the road then.
    pub vehicles_in_scene: usize,
}

/// Everything one run recorded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrafficLog {
    /// The run's settings.
    pub config: TrafficConfig,
    /// One record per arrival, by arrival index.
    pub vehicles: Vec<VehicleRecord>,
    /// Every colliding pair in time order.
    pub collisions: Vec<CollisionEvent>,
    /// Set when the run stopped on a deadlock.
    pub deadlock: Option<Deadlock>,
    /// Vehicles (measured or not) that passed during the measured window.
    pub window_passes: u64,
    /// Longest entry queue of any entrance during the measured window (vehicles).
    pub longest_queue: usize,
    /// Steps simulated.
    pub steps: u64,
}
