//! The simulated vehicles node (`crossway vehicles`): runs episodes of the scenario over
//! DDS, each vehicle with its own state publisher and command subscription and a fresh id.
//!
//! Lock-step with the coordinator, paced in real time: at tick `k` (every `period`) every
//! vehicle publishes its state stamped with the tick's time, then waits until the tick's
//! deadline for commands whose `state_stamp` is that stamp. The step from `k` to `k + 1`
//! uses those commands; a vehicle without one uses the last command it heard (a deadline
//! miss, counted per step), or brakes at 5 m/s^2 on its own after hearing nothing for
//! `silence_brake_after` (0.3 s). Positions are published as x, y of the route pose of the
//! simulator's exact arc length and the speed field is exact, so a coordinator that
//! map-matches sees the simulator's own `s` and `v`: with the same controller and seeds the
//! episodes equal the offline evaluation (`crossway eval`).
//!
//! An episode's clock starts only once every vehicle's state topic has a subscriber and its
//! command topic a publisher (a coordinator), so discovery delays do not eat into it.
//! Vehicles that passed publish their final state for a few ticks, which tells the
//! coordinator they left; after an episode the node waits `gap` so the coordinator drops
//! the remaining vehicles before the next one starts.
//!
//! With `--traffic`, [`traffic`] runs the open traffic of `crossway traffic` instead: one
//! DDS vehicle per arrival, created when it enters the road and deleted once it has passed.

pub mod episode;
mod link;
pub mod traffic;

pub use episode::{run_episodes, EpisodeResult, StepTrace, VehiclesConfig, VehiclesError};
pub use traffic::{
    run_traffic_vehicles, DiscoveryCycles, TrafficVehiclesConfig, TrafficVehiclesResult,
};
