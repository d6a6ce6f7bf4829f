//! The simulated vehicles node (`crossway vehicles`): runs episodes of the scenario over
//! DDS, each vehicle with its own state publisher and command subscription and a fresh id.
//!
//! Clocked on the wall-clock grid shared with the coordinator ([`crate::control::link::grid`]):
//! step `k` of an episode is grid cycle `c0 + k`. Each vehicle ticks at its phase of the
//! cycle (0, or its own with `--unsynchronised`): it publishes its state stamped with the
//! tick's instant, through the fault model (`--drop`, `--delay-ms`: lost, or sent after its
//! delay, drawn per episode seed), and applies the newest command it heard whose cycle is
//! at most its tick's. Without the command of its own cycle it keeps the last one (a
//! deadline miss, counted per step), and after `silence_brake_after` (0.3 s) without any it
//! brakes at 5 m/s^2 on its own. Once every vehicle has ticked, the simulator steps.
//! Positions are published as x, y of the route pose of the simulator's exact arc length and
//! the speed field is exact, so a coordinator that map-matches sees the simulator's own `s`
//! and `v`: with the same controller and seeds the episodes equal the offline twin with
//! every state one cycle old (`crossway eval --delay-ms 1`).
//!
//! An episode's clock starts only once every vehicle's state topic has a subscriber and its
//! command topic a publisher (a coordinator), so discovery delays do not eat into it; the
//! initial states are announced ahead, stamped for the first cycle. A vehicle that passed
//! says so at once and repeats its final state for a few ticks; the episode event, sent
//! before the episode's topics go away, ends the scene of the others; after an episode the
//! node waits `gap` before the next one starts.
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
