//! The evaluation harness: drives any [`Controller`](crate::control::Controller) through
//! episodes of the noisy simulator, times every decision, and reports the paper's Table IV
//! figures (success, collisions, timeouts, episode length against the free-flow bound,
//! per-step compute time). Also writes and reads replayable traces. Used by
//! `crossway eval`, by the trainer's evaluation, by VICS and by the ROS 2 closed-loop test.
//! [`faulty`] is the offline twin of a lossy, late, unsynchronised radio link.
//! [`sets`] defines the validation set (what training looks at) and the test set (what is
//! reported).

pub mod episode;
pub mod faulty;
pub mod lane_order;
pub mod report;
pub mod sets;
pub mod stats;
pub mod table;
pub mod trace;
pub mod traffic;

pub use episode::{run_episode, EpisodeResult, EpisodeRunner};
pub use faulty::{evaluate_episodes_under_faults, evaluate_under_faults, FaultyLink, LinkCounts};
pub use lane_order::{lane_order_key, lane_order_rows, lane_order_table, LaneOrderRow};
pub use report::{
    evaluate, evaluate_episodes, evaluate_serial, ControllerFactory, ControllerReport, EvalOptions,
};
pub use sets::{
    evaluation_set, test_set, validation_set, SET_EPISODES, TEST_FIRST_SEED, VALIDATION_FIRST_SEED,
};
pub use stats::ComputeStats;
pub use table::comparison_table;
pub use trace::{read_trace, TraceError, TraceLine, TraceWriter, TracedEpisode, TracedStep};

use crate::control::ControlError;

/// Why an evaluation stopped.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A controller could not be made for a worker thread.
    #[error("cannot make the controller: {0}")]
    Build(ControlError),
    /// A controller failed on a scene.
    #[error("controller {controller} failed at step {step} of episode seed {seed}: {source}")]
    Controller {
        /// Controller name.
        controller: String,
        /// Episode seed.
        seed: u64,
        /// Step (from 1) being decided.
        step: u32,
        /// The controller's error.
        source: ControlError,
    },
    /// An initial state was refused.
    #[error("episode seed {seed}: {reason}")]
    BadEpisode {
        /// Episode seed.
        seed: u64,
        /// What is wrong.
        reason: String,
    },
    /// Writing the trace failed.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// Workers stopped before every episode ran (a worker thread panicked).
    #[error("only {done} of {total} episodes were run")]
    Incomplete {
        /// Episodes finished.
        done: usize,
        /// Episodes asked for.
        total: usize,
    },
}
