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
//!
//! Where to start: record a message, finish the file, read it back.
//!
//! ```
//! use crossway::record::read::read_recording_file;
//! use crossway::record::{ChannelSpec, Recorder, RecorderOptions};
//! use crossway::ros::msgs::{Header, Time, VehicleState};
//! use crossway::ros::qos;
//!
//! let path = std::env::temp_dir().join(format!("doc-{}.mcap", std::process::id()));
//! let recorder = Recorder::open(&path, RecorderOptions::default())?;
//! // One channel per topic, with the QoS rosbag2 stores beside it.
//! let topic = "/crossway/vehicle/v1/state";
//! let spec = ChannelSpec::for_message::<VehicleState>(topic, &[qos::state_publisher_qos()])?;
//! let channel = recorder.add_channel(spec)?;
//! let state = VehicleState {
//!     header: Header::intersection(Time::from_nanos(1_500_000_000)),
//!     vehicle_id: "v1".into(),
//!     route: "DL".into(),
//!     x: 1.75,
//!     y: -40.0,
//!     speed: 8.0,
//! };
//! // Log time (received) and publish time (the message's stamp), ns since the epoch. This
//! // never blocks: a full queue drops the message and counts it.
//! recorder.record_message(channel, 1_500_200_000, 1_500_000_000, &state)?;
//! let report = recorder.finish()?; // summary and footer: a complete file
//! assert_eq!(report.message_count, 1);
//!
//! let recording = read_recording_file(&path)?;
//! assert!(recording.truncated.is_none());
//! assert_eq!(recording.messages[0].topic, topic);
//! assert_eq!(recording.messages[0].schema_name, "crossway_msgs/msg/VehicleState");
//! # std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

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
