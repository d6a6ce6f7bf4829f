//! Figures as PNG files: one episode of a trace (the paper's Fig. 5 and 6: top view at a
//! few instants; distance to the trajectory centre, speed and acceleration against time
//! step) and training curves (the paper's Fig. 8). Drawn with `plotters`' bitmap backend
//! and an embedded font, so no system font libraries are needed.

mod chart;
pub mod episode;
pub mod font;
pub mod noise_depth;
pub mod traffic;
pub mod training;

pub use episode::plot_episode;
pub use noise_depth::plot_noise_depth;
pub use traffic::{
    plot_throughput_delay, plot_throughput_delay_capped, plot_time_space, DELAY_AXIS_MAX_S,
};
pub use training::{plot_training, read_training_log, TrainingLog, TrainingRecord};

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The embedded font could not be registered.
    #[error("cannot register the embedded font")]
    Font,
    /// Drawing or encoding the PNG failed.
    #[error("cannot draw {path}: {reason}")]
    Draw {
        /// Output file.
        path: String,
        /// The backend's message.
        reason: String,
    },
    /// An input file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A line of a training log is not a log record.
    #[error("{path}:{line}: not a training log record ({source}); expected at least {{\"iteration\":N,\"mean_episode_reward\":X,\"mean_episode_length\":Y}}")]
    Parse {
        /// File path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// Cause.
        source: serde_json::Error,
    },
    /// Nothing to draw.
    #[error("{0}")]
    Empty(String),
}

/// Maps a plotters error of drawing `path` into a [`PlotError`].
pub(crate) fn draw_err<E: std::fmt::Display>(
    path: &std::path::Path,
) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Colours of the curves, one per vehicle or log (cycled).
pub(crate) const COLOURS: [plotters::style::RGBColor; 8] = [
    plotters::style::RGBColor(214, 39, 40),
    plotters::style::RGBColor(31, 119, 180),
    plotters::style::RGBColor(44, 160, 44),
    plotters::style::RGBColor(148, 103, 189),
    plotters::style::RGBColor(255, 127, 14),
    plotters::style::RGBColor(23, 190, 207),
    plotters::style::RGBColor(140, 86, 75),
    plotters::style::RGBColor(60, 60, 60),
];
