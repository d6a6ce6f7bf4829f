//! MCAP recording of Crossway's topics, following rosbag2's conventions so
//! `ros2 bag`, Foxglove and the Python readers open the files as they are.
//!
//! - [`qos_yaml`]: the `offered_qos_profiles` channel metadata.
//! - [`channel`]: one channel per topic (schema, encoding, metadata).
//! - [`recorder`]: the writer thread fed by a bounded queue.
//! - [`read`]: reading a recording back, also a truncated one.
//! - [`tap`]: the coordinator's recording tap (every message it receives or sends).
//! - [`replay`]: a recording's vehicle states fed through the coordinator's logic again,
//!   its commands compared with the recorded ones (`crossway replay`).

pub mod channel;
pub mod qos_yaml;
pub mod read;
pub mod recorder;
pub mod replay;
mod sink;
pub mod tap;

pub use channel::ChannelSpec;
pub use recorder::{ChannelHandle, RecordError, Recorder, RecorderOptions, RecorderStatus};
pub use tap::RecordingTap;
