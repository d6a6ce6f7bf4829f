//! The Crossway messages of a recording, decoded from CDR and sorted by type.
//!
//! Messages are recognised by their schema name (`crossway_msgs/msg/...`), not
//! their topic, so a recording with renamed topics still reports. A message
//! whose bytes do not decode is counted per topic and otherwise skipped: one
//! bad record never hides the rest.

use std::collections::BTreeMap;

use crate::record::read::{RecordedMessage, Recording};
use crate::ros::cdr;
use crate::ros::msgs::{
    AccelerationCommand, CoordinatorStatus, EpisodeEvent, RejectedInput, RosMessage, VehicleState,
};

/// A decoded message with the recording's log time (receive or send time).
#[derive(Debug, Clone, PartialEq)]
pub struct Logged<M> {
    /// MCAP `log_time` [ns].
    pub log_time_ns: u64,
    /// The message.
    pub msg: M,
}

/// Every Crossway message of a recording, by type, in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// `CoordinatorStatus`, one per coordinator cycle.
    pub statuses: Vec<Logged<CoordinatorStatus>>,
    /// `AccelerationCommand`s sent to vehicles.
    pub commands: Vec<Logged<AccelerationCommand>>,
    /// `RejectedInput`s published by the coordinator.
    pub rejected: Vec<Logged<RejectedInput>>,
    /// `EpisodeEvent`s of the simulator.
    pub episodes: Vec<Logged<EpisodeEvent>>,
    /// Number of `VehicleState` messages (only counted: the report needs no more).
    pub vehicle_states: usize,
    /// Messages of other schemas, by schema name.
    pub other: BTreeMap<String, usize>,
    /// Messages whose bytes did not decode as their schema, by topic.
    pub undecodable: BTreeMap<String, usize>,
    /// Smallest and largest log time seen [ns], when any message was read.
    pub log_time_span_ns: Option<(u64, u64)>,
}

impl Decoded {
    /// Decodes every message of `recording`.
    pub fn from_recording(recording: &Recording) -> Decoded {
        let mut d = Decoded::default();
        for m in &recording.messages {
            d.add(m);
        }
        d
    }

    fn add(&mut self, m: &RecordedMessage) {
        let t = m.log_time_ns;
        self.log_time_span_ns = Some(match self.log_time_span_ns {
            Some((lo, hi)) => (lo.min(t), hi.max(t)),
            None => (t, t),
        });
        let name = m.schema_name.as_str();
        let ok = if name == CoordinatorStatus::type_name() {
            match CoordinatorStatus::decode_compatible(&m.data) {
                Ok(msg) => {
                    self.statuses.push(Logged {
                        log_time_ns: t,
                        msg,
                    });
                    true
                }
                Err(_) => false,
            }
        } else if name == AccelerationCommand::type_name() {
            push(&mut self.commands, m)
        } else if name == RejectedInput::type_name() {
            push(&mut self.rejected, m)
        } else if name == EpisodeEvent::type_name() {
            push(&mut self.episodes, m)
        } else if name == VehicleState::type_name() {
            let ok = cdr::decode::<VehicleState>(&m.data).is_ok();
            self.vehicle_states += usize::from(ok);
            ok
        } else {
            *self.other.entry(m.schema_name.clone()).or_default() += 1;
            true
        };
        if !ok {
            tracing::debug!(topic = %m.topic, schema = %m.schema_name, "undecodable message skipped");
            *self.undecodable.entry(m.topic.clone()).or_default() += 1;
        }
    }

    /// The statuses of cycles that commanded at least one vehicle (an idle
    /// coordinator decides nothing, so only these cycles are reported on).
    pub fn active_statuses(&self) -> impl Iterator<Item = &CoordinatorStatus> + Clone {
        self.statuses
            .iter()
            .map(|s| &s.msg)
            .filter(|s| s.vehicles > 0)
    }

    /// Total number of messages that did not decode.
    pub fn undecodable_total(&self) -> usize {
        self.undecodable.values().sum()
    }
}

/// Decodes `m` as `M` into `out`; false when it does not decode.
fn push<M: RosMessage>(out: &mut Vec<Logged<M>>, m: &RecordedMessage) -> bool {
    match cdr::decode::<M>(&m.data) {
        Ok(msg) => {
            out.push(Logged {
                log_time_ns: m.log_time_ns,
                msg,
            });
            true
        }
        Err(_) => false,
    }
}
