//! Crossway: a roadside-unit coordinator for automated vehicles at an unsignalized four-way
//! intersection. One centralized policy trained with MA-PPO decides every vehicle's
//! acceleration every 0.1 s; VICS (MPC) is the baseline and the fallback.
//!
//! Layers, each depending only on those before it: `scenario` (the world) <- `nn` (networks)
//! <- `control` (controllers) <- `learn`, `eval` <- `ros`, `record`, `report` <- the CLI.
//! `experiment` (grids of training runs, e.g. the paper's Fig. 9) sits on `learn` and `eval`.
//! `stats` (the one percentile rule) depends on nothing and serves every layer;
//! `build_info` (the revision the binary was built from) likewise.

// Numerical code indexes several arrays with one loop variable, and solver and training entry
// points take many scalar settings: these three style lints are allowed crate-wide; every other
// clippy warning is an error in CI (`cargo clippy --release --all-targets -- -D warnings`).
#![allow(
    clippy::needless_range_loop,
    clippy::too_many_arguments,
    clippy::type_complexity
)]

pub mod build_info;
pub mod control;
pub mod eval;
pub mod experiment;
pub mod learn;
pub mod nn;
pub mod parallel;
pub mod plot;
pub mod record;
pub mod report;
pub mod ros;
pub mod scenario;
pub mod stats;
