//! The coordinator node (`crossway serve`): finds vehicles through DDS discovery, checks and
//! map-matches their states, decides every vehicle's acceleration with the fallback chain,
//! and publishes commands, a status per cycle and every rejected input.
//!
//! - [`raw`]: vehicle states are read as raw CDR bytes (decoded here, recorded as received).
//! - [`inputs`]: one tokio task per reader, forwarding samples as they arrive.
//! - [`validate`]: decoding, checks and map matching of one state.
//! - [`registry`]: which vehicles are in the scene, their keys, their states carried
//!   forward to each decision, and when decisions run.
//! - [`clock`]: where the logic reads time (the system clock, or a recording's).
//! - [`admission`]: one state taken in (validation, registry, reject counters), no I/O.
//! - [`chain`]: the fallback chain (policy -> VICS -> fcfs by default), braking built in as
//!   its last resort.
//! - [`supervision`]: the safety supervisor behind the chain (on by default in `serve`),
//!   timed on the cycle's clock.
//! - [`output`]: the output clamp into [-5, 5] m/s^2, the last step before publishing.
//! - [`cycle_logic`]: one cycle without I/O (timer, scene, decision, supervisor, clamp, commands,
//!   status): the code `serve` and `crossway replay` share.
//! - [`latency`]: the bounded cycle-latency summary.
//! - [`shadow`]: `--shadow-vics`, VICS timed on every cycle's states on its own thread.
//! - [`rejects`]: counters by reason and rate-limited logs.
//! - `intake`: discovery of vehicle topics, and every received sample checked and recorded.
//! - `cycle`: one cycle over DDS: publishes what [`cycle_logic`] decided.
//! - `pending`: statuses waiting for their shadow result.
//! - `io`: the node's topics, readers and publishers, and the recording tap.
//! - [`node`]: the event loop tying them together on a tokio runtime.
//!
//! The coordinator decides on the clock: one decision every 0.1 s on the wall-clock grid
//! (`lead`, 50 ms, before each cycle starts), whatever has arrived. Each vehicle's newest
//! state is carried forward to the decision's cycle on the prior model with the commands it
//! was given, so a lost or late state costs accuracy, never latency (docs/faults.md).

pub mod admission;
pub mod chain;
pub mod clock;
mod cycle;
pub mod cycle_logic;
pub mod inputs;
mod intake;
mod io;
pub mod latency;
pub mod node;
pub mod output;
mod pending;
pub mod raw;
pub mod registry;
pub mod rejects;
pub mod shadow;
pub mod supervision;
pub mod validate;

pub use chain::{ChainDecision, ChainLink, Decider, FallbackChain, Skip, SkippedLink};
pub use clock::{Clock, ManualClock, SystemClock};
pub use node::{
    run, CoordinatorConfig, CoordinatorError, CoordinatorSummary, MessageKind, MessageTap,
};
