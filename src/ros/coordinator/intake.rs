//! What comes in over DDS: vehicle topics found by discovery, and every received sample
//! checked ([`Admission`]), recorded, and either taken into the registry or rejected (and
//! the rejection published).

use std::collections::BTreeMap;
use std::time::Instant;

use ros2_client::Publisher;
use rustdds::DomainParticipant;
use tokio::sync::mpsc;

use super::admission::{Admission, Admitted};
use super::clock::Clock;
use super::inputs::{forward, Input, ReaderTask, Source};
use super::io::{msg_type, stamp_ns, Io};
use super::node::{CoordinatorError, MessageKind};
use super::raw::RawReader;
use super::validate::ValidationLimits;
use crate::control::link::AgeRule;
use crate::ros::discovery::discovered_vehicles;
use crate::ros::msgs::{AccelerationCommand, EpisodeEvent};
use crate::ros::{qos, topics};

/// DDS endpoints of one vehicle.
pub(super) struct Endpoint {
    /// Its state topic.
    pub(super) state_topic: String,
    /// Its command topic.
    pub(super) cmd_topic: String,
    /// Its command publisher.
    pub(super) cmd_pub: Publisher<AccelerationCommand>,
    generation: u64,
    _reader: ReaderTask,
}

/// The followed vehicles, their registry and the reject counters.
pub(super) struct Intake {
    /// The registry and the reject counters.
    pub(super) admission: Admission,
    /// Endpoints by vehicle id.
    pub(super) endpoints: BTreeMap<String, Endpoint>,
    /// Episode events received.
    pub(super) episodes_seen: u64,
    inputs: mpsc::Sender<Input>,
    next_generation: u64,
    _episodes: ReaderTask,
}

impl Intake {
    /// Follows nothing yet; samples of every reader go to `inputs`, starting with those of
    /// `episode_reader`.
    pub(super) fn new(
        limits: ValidationLimits,
        rule: AgeRule,
        inputs: mpsc::Sender<Input>,
        episode_reader: RawReader,
    ) -> Self {
        let episodes = forward(episode_reader, Source::Episode, inputs.clone());
        Self {
            admission: Admission::new(limits, rule),
            endpoints: BTreeMap::new(),
            episodes_seen: 0,
            inputs,
            next_generation: 0,
            _episodes: episodes,
        }
    }

    /// Follows new vehicle topics (a reader task and a command publisher each) and forgets
    /// those without writers.
    pub(super) fn discover(
        &mut self,
        participant: &DomainParticipant,
        io: &mut Io<'_>,
        now: Instant,
    ) -> Result<(), CoordinatorError> {
        let found = discovered_vehicles(participant);
        for v in &found {
            if self.endpoints.contains_key(&v.vehicle_id) {
                continue;
            }
            if !v.type_matches {
                tracing::warn!(topic = %v.topic, type_name = %v.type_name, "vehicle topic with a foreign type ignored");
                continue;
            }
            let Ok(cmd_topic) = topics::accel_cmd_topic(&v.vehicle_id) else {
                continue;
            };
            let reader = io.raw_reader(
                &v.topic,
                msg_type::<crate::ros::msgs::VehicleState>(),
                qos::state_subscription_qos(),
            )?;
            let cmd_pub = io.command_publisher(&cmd_topic)?;
            let generation = self.next_generation;
            self.next_generation += 1;
            let source = Source::Vehicle {
                id: v.vehicle_id.clone(),
                generation,
            };
            tracing::info!(vehicle_id = %v.vehicle_id, topic = %v.topic, "vehicle topic discovered, subscribed");
            self.admission.registry.add(&v.vehicle_id, now);
            self.endpoints.insert(
                v.vehicle_id.clone(),
                Endpoint {
                    state_topic: v.topic.clone(),
                    cmd_topic,
                    cmd_pub,
                    generation,
                    _reader: forward(reader, source, self.inputs.clone()),
                },
            );
        }
        let gone: Vec<String> = self
            .endpoints
            .keys()
            .filter(|id| !found.iter().any(|v| &v.vehicle_id == *id && v.type_matches))
            .cloned()
            .collect();
        for id in gone {
            tracing::info!(vehicle_id = %id, "vehicle topic has no writer any more, unsubscribed");
            self.endpoints.remove(&id);
            self.admission.registry.remove(&id);
        }
        Ok(())
    }

    /// Takes one received sample.
    pub(super) fn receive(&mut self, input: Input, io: &mut Io<'_>, clock: &dyn Clock) {
        match &input.source {
            Source::Vehicle { id, generation } => {
                let current = self
                    .endpoints
                    .get(id)
                    .filter(|ep| ep.generation == *generation)
                    .map(|ep| ep.state_topic.clone());
                // None: the subscription it came on was dropped meanwhile.
                if let Some(topic) = current {
                    self.state(id, &topic, &input, io);
                }
            }
            Source::Episode => self.episode(&input.bytes, io, clock),
        }
    }

    fn state(&mut self, id: &str, topic: &str, input: &Input, io: &mut Io<'_>) {
        let (bytes, wall) = (&input.bytes, input.wall);
        let admitted = self.admission.state(id, topic, bytes, wall, input.received);
        let (stamp, rejected) = match admitted {
            Admitted::Taken { stamp } => (Some(stamp), None),
            Admitted::Rejected { message, stamp } => (stamp, Some(message)),
        };
        // Every state that decoded is recorded, accepted or not (a replay sees them all).
        if let Some(stamp) = stamp {
            let kind = MessageKind::VehicleState;
            io.tap_bytes(topic, kind, stamp_ns(wall), stamp, bytes);
        }
        if let Some(message) = rejected {
            io.publish_rejected(message);
        }
    }

    fn episode(&mut self, bytes: &[u8], io: &mut Io<'_>, clock: &dyn Clock) {
        match crate::ros::cdr::decode::<EpisodeEvent>(bytes) {
            Ok(ev) => {
                self.episodes_seen += 1;
                let wall = clock.wall();
                // The episode's vehicles are done: they leave at the next decision.
                self.admission.registry.end_episode_at(wall);
                tracing::info!(seed = ev.seed, outcome = %ev.outcome, length = ev.length_steps, deadline_misses = ev.deadline_misses, "episode event");
                io.tap_bytes(
                    topics::EPISODE_TOPIC,
                    MessageKind::EpisodeEvent,
                    stamp_ns(wall),
                    ev.header.stamp,
                    bytes,
                );
            }
            Err(e) => tracing::warn!(error = %e, "malformed episode event ignored"),
        }
    }
}
