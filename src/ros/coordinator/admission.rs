//! Taking in one vehicle state without I/O: validation against the previous state, the
//! registry update, and the reject counters. `serve` calls it for every DDS sample
//! ([`super::intake`]); `crossway replay` for every recorded one, at its recorded arrival.

use std::time::{Duration, Instant};

use super::registry::{Accepted, Registry};
use super::rejects::RejectCounter;
use super::validate::{validate, ValidationLimits};
use crate::control::link::AgeRule;
use crate::ros::msgs::{Header, RejectedInput, Time};

/// The registry and the reject counters, fed one state at a time.
#[derive(Debug)]
pub struct Admission {
    /// What is known of every vehicle (scene, keys, state estimates).
    pub registry: Registry,
    /// Rejected inputs.
    pub rejects: RejectCounter,
    limits: ValidationLimits,
}

/// What became of one state.
#[derive(Debug, Clone, PartialEq)]
pub enum Admitted {
    /// Valid and taken into the registry (its stamp, for the recording).
    Taken {
        /// The message's stamp.
        stamp: Time,
    },
    /// Dropped: the message to publish, and the stamp when the bytes decoded.
    Rejected {
        /// The `RejectedInput` to publish.
        message: RejectedInput,
        /// The message's stamp, if it decoded.
        stamp: Option<Time>,
    },
}

impl Admission {
    /// Nothing followed yet; states checked with `limits`, old states treated by `rule`.
    pub fn new(limits: ValidationLimits, rule: AgeRule) -> Self {
        Self {
            registry: Registry::new(rule),
            rejects: RejectCounter::new(Duration::from_secs(1)),
            limits,
        }
    }

    /// Takes one state of vehicle `id` that arrived on `topic` at `received` (monotonic, for
    /// the reject logs) and `wall` (the clock its stamp is checked against, and its arrival
    /// as the decisions see it).
    pub fn state(
        &mut self,
        id: &str,
        topic: &str,
        bytes: &[u8],
        wall: Time,
        received: Instant,
    ) -> Admitted {
        match validate(bytes, id, self.registry.previous(id), wall, &self.limits) {
            Ok((msg, valid)) => {
                if self.registry.accept(id, &valid, wall) == Accepted::Passed {
                    tracing::info!(vehicle_id = %id, s_m = valid.s_m, "vehicle passed the box");
                }
                Admitted::Taken {
                    stamp: msg.header.stamp,
                }
            }
            Err(rej) => {
                self.rejects
                    .count(rej.reason, topic, &rej.claimed_id, received);
                Admitted::Rejected {
                    message: RejectedInput {
                        header: Header::intersection(wall),
                        vehicle_id: rej.claimed_id,
                        topic: topic.to_string(),
                        reason: rej.reason.name().to_string(),
                    },
                    stamp: rej.stamp,
                }
            }
        }
    }
}
