//! The recording tap: what `serve` hands the coordinator so that every message it receives
//! or sends is recorded ([`MessageTap`] on a [`Recorder`]), one channel per topic created on
//! first use with rosbag2's QoS metadata. It never blocks the command path: a full queue
//! drops the message (counted by the recorder), a failed recorder stops recording and the
//! coordinator goes on.

use std::collections::HashMap;
use std::path::Path;

use super::channel::ChannelSpec;
use super::recorder::{ChannelHandle, FinishReport, RecordError, Recorder, RecorderOptions};
use crate::ros::coordinator::{MessageKind, MessageTap};
use crate::ros::msgs::{
    AccelerationCommand, CoordinatorStatus, EpisodeEvent, RejectedInput, VehicleState,
};
use crate::ros::qos;

/// Records through a [`Recorder`].
pub struct RecordingTap {
    recorder: Recorder,
    channels: HashMap<String, ChannelHandle>,
    failed: bool,
}

impl RecordingTap {
    /// Opens a recording at `path`.
    pub fn open(path: &Path, options: RecorderOptions) -> Result<Self, RecordError> {
        Ok(Self {
            recorder: Recorder::open(path, options)?,
            channels: HashMap::new(),
            failed: false,
        })
    }

    /// Writes the summary and footer (call once the coordinator stopped).
    pub fn finish(self) -> Result<FinishReport, RecordError> {
        self.recorder.finish()
    }

    fn channel(&mut self, topic: &str, kind: MessageKind) -> Option<ChannelHandle> {
        if let Some(h) = self.channels.get(topic) {
            return Some(*h);
        }
        let spec = match kind {
            MessageKind::VehicleState => {
                ChannelSpec::for_message::<VehicleState>(topic, &[qos::state_publisher_qos()])
            }
            MessageKind::AccelerationCommand => {
                ChannelSpec::for_message::<AccelerationCommand>(topic, &[qos::command_qos()])
            }
            MessageKind::CoordinatorStatus => {
                ChannelSpec::for_message::<CoordinatorStatus>(topic, &[qos::status_qos()])
            }
            MessageKind::EpisodeEvent => {
                ChannelSpec::for_message::<EpisodeEvent>(topic, &[qos::episode_qos()])
            }
            MessageKind::RejectedInput => {
                ChannelSpec::for_message::<RejectedInput>(topic, &[qos::status_qos()])
            }
        };
        let handle = spec
            .map_err(|e| e.to_string())
            .and_then(|s| self.recorder.add_channel(s).map_err(|e| e.to_string()));
        match handle {
            Ok(h) => {
                self.channels.insert(topic.to_string(), h);
                Some(h)
            }
            Err(e) => {
                tracing::warn!(topic, error = %e, "cannot record topic");
                None
            }
        }
    }
}

impl MessageTap for RecordingTap {
    fn message(
        &mut self,
        topic: &str,
        kind: MessageKind,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    ) {
        if self.failed {
            return;
        }
        let Some(ch) = self.channel(topic, kind) else {
            return;
        };
        match self
            .recorder
            .record(ch, log_time_ns, publish_time_ns, cdr.to_vec())
        {
            Ok(()) | Err(RecordError::QueueFull) => {}
            Err(e) => {
                tracing::error!(error = %e, "recording stopped; the coordinator goes on without it");
                self.failed = true;
            }
        }
    }
}
