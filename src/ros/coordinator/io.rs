//! The coordinator's DDS endpoints and outgoing messages: topics, readers and publishers
//! created on its node, every publish (with the recording tap seeing what is sent), and
//! rate-limited logs of failed publishes.

use std::time::{Duration, Instant};

use ros2_client::{MessageTypeName, Node, Publisher, QosProfile};
use rustdds::{QosPolicies, Subscriber};

use super::node::{CoordinatorError, MessageKind, MessageTap};
use super::raw::{RawCdr, RawCdrAdapter, RawReader};
use crate::ros::dds::DdsContext;
use crate::ros::msgs::{
    AccelerationCommand, CoordinatorStatus, EpisodeEvent, RejectedInput, RosMessage, Time,
};
use crate::ros::{qos, topics};

/// A [`CoordinatorError::Create`] for `what`, taking the reason.
pub(super) fn create_err(what: impl Into<String>) -> impl FnOnce(String) -> CoordinatorError {
    let what = what.into();
    move |reason| CoordinatorError::Create { what, reason }
}

/// The ROS type name of `M`.
pub(super) fn msg_type<M: RosMessage>() -> MessageTypeName {
    MessageTypeName::new(M::PACKAGE, M::NAME)
}

/// Wall-clock time now, ns since the epoch.
pub(super) fn now_ns() -> u64 {
    stamp_ns(Time::now())
}

/// A stamp as ns since the epoch (0 before it).
pub(super) fn stamp_ns(t: Time) -> u64 {
    u64::try_from(t.as_nanos()).unwrap_or(0)
}

/// The coordinator's node, its fixed publishers and the tap.
pub(super) struct Io<'a> {
    node: Node,
    subscriber: Subscriber,
    status_pub: Publisher<CoordinatorStatus>,
    rejected_pub: Publisher<RejectedInput>,
    out: Outlet<'a>,
}

/// Where every sent message goes besides DDS: the tap, and the count of failed publishes.
struct Outlet<'a> {
    tap: Option<&'a mut dyn MessageTap>,
    publish_errors: u64,
    last_publish_error_log: Option<Instant>,
}

impl Outlet<'_> {
    /// Publishes `msg` on `topic`, then shows its bytes to the tap (the recorder comes after
    /// the send).
    fn send<M: RosMessage>(
        &mut self,
        publisher: &Publisher<M>,
        topic: &str,
        kind: MessageKind,
        stamp: Time,
        msg: M,
    ) {
        let bytes = match self.tap {
            Some(_) => crate::ros::cdr::encode(&msg).ok(),
            None => None,
        };
        if let Err(e) = publisher.publish(msg) {
            self.publish_error(topic, e);
        }
        if let (Some(bytes), Some(tap)) = (bytes, self.tap.as_deref_mut()) {
            tap.message(topic, kind, now_ns(), stamp_ns(stamp), &bytes);
        }
    }

    fn publish_error(&mut self, topic: &str, err: impl std::fmt::Debug) {
        self.publish_errors += 1;
        let now = Instant::now();
        if self
            .last_publish_error_log
            .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            tracing::warn!(topic, error = ?err, total = self.publish_errors, "publish failed");
            self.last_publish_error_log = Some(now);
        }
    }
}

impl<'a> Io<'a> {
    /// Creates the node `/crossway/coordinator`, the status and rejected-input publishers and
    /// the reader of episode events (returned beside, for its own input task).
    pub(super) fn create(
        ctx: &DdsContext,
        tap: Option<&'a mut dyn MessageTap>,
    ) -> Result<(Io<'a>, RawReader), CoordinatorError> {
        let mut node = ctx.create_node("/crossway", "coordinator")?;
        let subscriber = ctx
            .context
            .domain_participant()
            .create_subscriber(&QosPolicies::from(qos::state_subscription_qos()))
            .map_err(|e| create_err("DDS subscriber")(format!("{e:?}")))?;
        let status_pub =
            publisher::<CoordinatorStatus>(&mut node, topics::STATUS_TOPIC, &qos::status_qos())?;
        let rejected_pub =
            publisher::<RejectedInput>(&mut node, topics::REJECTED_TOPIC, &qos::status_qos())?;
        let io = Io {
            node,
            subscriber,
            status_pub,
            rejected_pub,
            out: Outlet {
                tap,
                publish_errors: 0,
                last_publish_error_log: None,
            },
        };
        let episode_reader = io.raw_reader(
            topics::EPISODE_TOPIC,
            msg_type::<EpisodeEvent>(),
            qos::episode_qos(),
        )?;
        Ok((io, episode_reader))
    }

    /// A reader of raw CDR samples on `name`.
    pub(super) fn raw_reader(
        &self,
        name: &str,
        ty: MessageTypeName,
        q: QosProfile,
    ) -> Result<RawReader, CoordinatorError> {
        let topic = make_topic(&self.node, name, ty, &q)?;
        self.subscriber
            .create_simple_datareader_no_key::<RawCdr, RawCdrAdapter>(
                &topic,
                Some(QosPolicies::from(q)),
            )
            .map_err(|e| create_err(format!("reader on {name}"))(format!("{e:?}")))
    }

    /// The command publisher on `cmd_topic`.
    pub(super) fn command_publisher(
        &mut self,
        cmd_topic: &str,
    ) -> Result<Publisher<AccelerationCommand>, CoordinatorError> {
        publisher::<AccelerationCommand>(&mut self.node, cmd_topic, &qos::command_qos())
    }

    /// Shows a received message's bytes to the tap.
    pub(super) fn tap_bytes(
        &mut self,
        topic: &str,
        kind: MessageKind,
        log_ns: u64,
        stamp: Time,
        bytes: &[u8],
    ) {
        if let Some(tap) = self.out.tap.as_deref_mut() {
            tap.message(topic, kind, log_ns, stamp_ns(stamp), bytes);
        }
    }

    /// Publishes a cycle's status.
    pub(super) fn publish_status(&mut self, status: CoordinatorStatus) {
        let stamp = status.header.stamp;
        let kind = MessageKind::CoordinatorStatus;
        self.out
            .send(&self.status_pub, topics::STATUS_TOPIC, kind, stamp, status);
    }

    /// Publishes a rejected input.
    pub(super) fn publish_rejected(&mut self, msg: RejectedInput) {
        let stamp = msg.header.stamp;
        let kind = MessageKind::RejectedInput;
        self.out
            .send(&self.rejected_pub, topics::REJECTED_TOPIC, kind, stamp, msg);
    }

    /// Publishes a command on `topic` with `publisher`.
    pub(super) fn publish_command(
        &mut self,
        publisher: &Publisher<AccelerationCommand>,
        topic: &str,
        cmd: AccelerationCommand,
    ) {
        let stamp = cmd.header.stamp;
        let kind = MessageKind::AccelerationCommand;
        self.out.send(publisher, topic, kind, stamp, cmd);
    }
}

fn make_topic(
    node: &Node,
    name: &str,
    ty: MessageTypeName,
    q: &QosProfile,
) -> Result<rustdds::Topic, CoordinatorError> {
    let ros_name = topics::ros_name(name)
        .map_err(|e| create_err(format!("topic {name}"))(format!("{e:?}")))?;
    node.create_topic(&ros_name, ty, q)
        .map_err(|e| create_err(format!("topic {name}"))(format!("{e:?}")))
}

fn publisher<M: RosMessage>(
    node: &mut Node,
    name: &str,
    q: &QosProfile,
) -> Result<Publisher<M>, CoordinatorError> {
    let topic = make_topic(node, name, msg_type::<M>(), q)?;
    node.create_publisher::<M>(&topic, None)
        .map_err(|e| create_err(format!("publisher on {name}"))(format!("{e:?}")))
}
