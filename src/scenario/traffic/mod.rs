//! Open traffic (docs/scenario.md "Open traffic"): vehicles arriving all the time on all twelve
//! movements, entry queues, collisions counted and removed, deadlock detection, warm-up,
//! measured window and drain. The same dynamics, noise, passing and collision code as the
//! episode simulator ([`crate::scenario::sim`]); no cap on the number of vehicles.
//!
//! # API
//! ```text
//! let demand = Demand::new(1800.0)?;                 // Q veh/h; default shares
//! let mut config = TrafficConfig::new(demand, seed); // 300 s warm-up, 3600 s window, c1 = 1/30
//! config.cross_entrance_collisions = false;          // the overpass switch
//! config.deadlock_extra_s = cycle_s;                 // a signal's grace (60 s + one cycle)
//! let mut sim = TrafficSim::new(config);
//! while !sim.finished() {
//!     let scene: &[RoadVehicle] = sim.vehicles();    // key = arrival index, route, s_m, speed_mps
//!     let accel = /* one command per scene vehicle, same order */;
//!     let events = sim.step(&accel);                 // passed / collided keys, noise draws
//! }
//! let log: TrafficLog = sim.into_log();              // per-arrival records, collisions, deadlock
//! ```
//! - Keys (`RoadVehicle::key`) are arrival indices, unique for the whole run: present them as
//!   `SceneVehicle::key`. A scene's order is the order of entry onto the road, stable between
//!   steps (passed and collided vehicles drop out).
//! - Per-entrance arrays everywhere (flows, queues) are in D, U, L, R order
//!   ([`ENTRANCES`], [`entrance_index`]); [`Demand::entrance_flows_vph`] gives the run's flows.
//! - Arrivals come from stream [`ARRIVAL_STREAM`] of `ChaCha8Rng::seed_from_u64(seed)`;
//!   vehicle `k`'s position noise from stream `VEHICLE_NOISE_STREAM_BASE + k` of the same seed,
//!   one standard normal per step on the road: the same vehicles, at the same times, meet the
//!   same noise under every controller.
//! - Times: step `k` runs from `k * 0.1 s` to `(k + 1) * 0.1 s`; arrivals join at the first
//!   step at or after their arrival time; a vehicle entering at step `k` is in the scene of
//!   step `k` and moves in it.

pub mod config;
pub mod demand;
pub mod queue;
pub mod record;
pub mod run;

pub use config::{TrafficConfig, DEADLOCK_S, DRAIN_S_MAX, WARMUP_S_DEFAULT, WINDOW_S_DEFAULT};
pub use demand::{
    entrance_index, Arrival, ArrivalStream, Demand, DemandError, Movement, ARRIVAL_STREAM,
    ENTRANCES,
};
pub use record::{CollidedVehicle, CollisionEvent, Deadlock, TrafficLog, VehicleRecord};
pub use run::{RoadVehicle, StepEvents, TrafficSim, STOP_SPEED_MPS};

/// First stream of the run's generator used for vehicle noise: vehicle `k` draws from stream
/// `VEHICLE_NOISE_STREAM_BASE + k` (stream 0 draws the arrivals).
pub const VEHICLE_NOISE_STREAM_BASE: u64 = 1;

#[cfg(test)]
mod tests;
