//! Rust mirrors of the `crossway_msgs` interface package (`msgs/msg/*.msg`)
//! and of the two standard types they use (`std_msgs/Header`,
//! `builtin_interfaces/Time`).
//!
//! Field order and types follow the `.msg` files exactly, because CDR is a
//! positional encoding: a test parses the `.msg` files and compares them with
//! [`RosMessage::FIELDS`].

use serde::{Deserialize, Serialize};

/// Frame id carried by every Crossway header.
pub const FRAME_ID: &str = "intersection";

/// Scalar or nested type of one message field, as written in a `.msg` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    /// `string`
    String,
    /// `float64`
    Float64,
    /// `int32`
    Int32,
    /// `uint32`
    Uint32,
    /// `uint64`
    Uint64,
    /// A nested message, by its `.msg` spelling (`std_msgs/Header`).
    Nested(&'static str),
}

impl FieldType {
    /// The type as spelled in a `.msg` file.
    pub fn msg_spelling(&self) -> &'static str {
        match self {
            FieldType::String => "string",
            FieldType::Float64 => "float64",
            FieldType::Int32 => "int32",
            FieldType::Uint32 => "uint32",
            FieldType::Uint64 => "uint64",
            FieldType::Nested(name) => name,
        }
    }
}

/// A ROS 2 message type of this crate: its name, `.msg` definition and the
/// field layout of the Rust struct (checked against the definition by tests).
pub trait RosMessage:
    Serialize + serde::de::DeserializeOwned + Clone + std::fmt::Debug + Send + 'static
{
    /// Package name, e.g. `crossway_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `VehicleState`.
    const NAME: &'static str;
    /// The `.msg` text (embedded from `msgs/msg/` for Crossway's own types).
    const DEFINITION: &'static str;
    /// Field names and types of the Rust struct, in serialization order.
    const FIELDS: &'static [(&'static str, FieldType)];

    /// Full ROS 2 type name, e.g. `crossway_msgs/msg/VehicleState` (the MCAP
    /// schema name rosbag2 uses).
    fn type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// DDS type name, e.g. `crossway_msgs::msg::dds_::VehicleState_`.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

/// `builtin_interfaces/Time`: seconds and nanoseconds since the epoch.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second (0..1e9).
    pub nanosec: u32,
}

impl Time {
    /// Time from nanoseconds since the epoch; saturates outside the `i32` second range.
    pub fn from_nanos(ns: i64) -> Time {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Time { sec, nanosec },
            Err(_) if sec < 0 => Time {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Time {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// Nanoseconds since the epoch.
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// Seconds since the epoch as a float.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The current wall-clock time (system clock), the clock ROS 2 stamps use.
    pub fn now() -> Time {
        match std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
            Ok(d) => Time::from_nanos(i64::try_from(d.as_nanos()).unwrap_or(i64::MAX)),
            Err(_) => Time::default(),
        }
    }
}

impl RosMessage for Time {
    const PACKAGE: &'static str = "builtin_interfaces";
    const NAME: &'static str = "Time";
    const DEFINITION: &'static str = "int32 sec\nuint32 nanosec\n";
    const FIELDS: &'static [(&'static str, FieldType)] =
        &[("sec", FieldType::Int32), ("nanosec", FieldType::Uint32)];
}

/// `std_msgs/Header`: stamp and coordinate frame.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Time the data refers to.
    pub stamp: Time,
    /// Coordinate frame (always [`FRAME_ID`] in Crossway).
    pub frame_id: String,
}

impl Header {
    /// A header in the intersection frame with the given stamp.
    pub fn intersection(stamp: Time) -> Header {
        Header {
            stamp,
            frame_id: FRAME_ID.to_string(),
        }
    }
}

impl RosMessage for Header {
    const PACKAGE: &'static str = "std_msgs";
    const NAME: &'static str = "Header";
    const DEFINITION: &'static str = "builtin_interfaces/Time stamp\nstring frame_id\n";
    const FIELDS: &'static [(&'static str, FieldType)] = &[
        ("stamp", FieldType::Nested("builtin_interfaces/Time")),
        ("frame_id", FieldType::String),
    ];
}

/// The `.msg` type of a Rust field type, for [`RosMessage::FIELDS`].
pub trait MsgFieldType {
    /// The type as a `.msg` file spells it.
    const FIELD_TYPE: FieldType;
}

impl MsgFieldType for String {
    const FIELD_TYPE: FieldType = FieldType::String;
}
impl MsgFieldType for f64 {
    const FIELD_TYPE: FieldType = FieldType::Float64;
}
impl MsgFieldType for i32 {
    const FIELD_TYPE: FieldType = FieldType::Int32;
}
impl MsgFieldType for u32 {
    const FIELD_TYPE: FieldType = FieldType::Uint32;
}
impl MsgFieldType for u64 {
    const FIELD_TYPE: FieldType = FieldType::Uint64;
}
impl MsgFieldType for Header {
    const FIELD_TYPE: FieldType = FieldType::Nested("std_msgs/Header");
}
impl MsgFieldType for Time {
    const FIELD_TYPE: FieldType = FieldType::Nested("builtin_interfaces/Time");
}

/// Declares a `crossway_msgs` message: the struct and its [`RosMessage`] impl from one
/// field list, so the serialization order and [`RosMessage::FIELDS`] cannot drift apart.
/// The definition is `msgs/msg/<Name>.msg`.
macro_rules! crossway_message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty, )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl RosMessage for $name {
            const PACKAGE: &'static str = "crossway_msgs";
            const NAME: &'static str = stringify!($name);
            const DEFINITION: &'static str =
                include_str!(concat!("../../msgs/msg/", stringify!($name), ".msg"));
            const FIELDS: &'static [(&'static str, FieldType)] =
                &[$((stringify!($field), <$ty as MsgFieldType>::FIELD_TYPE)),*];
        }
    };
}

crossway_message! {
    /// `crossway_msgs/msg/VehicleState`: one vehicle's measured state.
    pub struct VehicleState {
        /// Stamp = time of measurement, frame `intersection`.
        pub header: Header,
        /// Vehicle identifier (a ROS 2 name token).
        pub vehicle_id: String,
        /// Route code, e.g. `DL`.
        pub route: String,
        /// x position in the intersection frame [m].
        pub x: f64,
        /// y position in the intersection frame [m].
        pub y: f64,
        /// Speed along the route [m/s].
        pub speed: f64,
    }
}

crossway_message! {
    /// `crossway_msgs/msg/AccelerationCommand`: the coordinator's command to one vehicle.
    pub struct AccelerationCommand {
        /// Stamp = time of publication, frame `intersection`.
        pub header: Header,
        /// Vehicle the command is for.
        pub vehicle_id: String,
        /// Commanded acceleration [m/s^2], held until the next command; always finite and
        /// within [-5, 5] (clamped at the coordinator's output).
        pub acceleration: f64,
        /// Stamp of the newest state the command was computed from (carried forward).
        pub state_stamp: Time,
        /// Cycle the command is for: the 0.1 s slot of the wall-clock grid (`k` starts at
        /// `k * 0.1 s` after the epoch); a vehicle applies it from its tick in that cycle.
        pub cycle: u64,
        /// Controller that produced it: `policy`, `vics`, `fcfs` or `brake`.
        pub source: String,
    }
}

crossway_message! {
    /// `crossway_msgs/msg/CoordinatorStatus`: one coordinator cycle's summary.
    pub struct CoordinatorStatus {
        /// Stamp = time of publication, frame `intersection`.
        pub header: Header,
        /// Cycle of the wall-clock grid this status is for (as `AccelerationCommand.cycle`).
        pub cycle: u64,
        /// Vehicles commanded this cycle.
        pub vehicles: u32,
        /// Controller that decided this cycle.
        pub controller: String,
        /// Why the policy did not decide (empty when it did).
        pub fallback_reason: String,
        /// Policy compute time [s]; NaN when the policy did not run.
        pub policy_compute_s: f64,
        /// VICS compute time [s]; NaN when VICS did not run.
        pub vics_compute_s: f64,
        /// From the decision instant to the last command published [s].
        pub cycle_latency_s: f64,
        /// Cumulative deadline misses.
        pub deadline_misses: u32,
        /// Cumulative rejected input messages.
        pub rejected_inputs: u32,
        /// Commands of this cycle the output clamp changed into [-5, 5] m/s^2 (appended, so
        /// the fields before keep their layout).
        pub clamped_commands: u32,
        /// Vehicles the safety supervisor checked this cycle (0 when it did not run).
        pub supervised_vehicles: u32,
        /// Commands of this cycle the supervisor replaced.
        pub supervisor_replaced: u32,
        /// Of those, vehicles already outside the supervisor's safe set (told to brake).
        pub supervisor_unsafe: u32,
        /// Supervisor compute time this cycle [s]; NaN when it did not run.
        pub supervisor_compute_s: f64,
        /// Ids of the vehicles whose commands the supervisor replaced, comma-separated (see
        /// [`CoordinatorStatus::replaced_ids`]).
        pub supervisor_replaced_ids: String,
    }
}

/// Largest number of bytes the numeric fields appended to `CoordinatorStatus` since its
/// first layout take on the wire (four counts, alignment padding, a `float64`).
const STATUS_APPENDED_NUMBERS_MAX_BYTES: usize = 28;
/// An empty CDR string (length 1, the NUL): how the appended id list of a status written
/// before it reads.
const EMPTY_CDR_STRING: [u8; 5] = [1, 0, 0, 0, 0];

impl CoordinatorStatus {
    /// Decodes a status in CDR, also one written before the fields after
    /// `rejected_inputs` were appended: recordings made before the output clamp or the
    /// supervisor stay readable. A status that ends early (the only malformation tried
    /// again) is read with its missing trailing fields zero or empty, as an older
    /// coordinator meant them; `supervisor_compute_s` is then NaN (the supervisor did not
    /// run).
    pub fn decode_compatible(bytes: &[u8]) -> Result<CoordinatorStatus, crate::ros::cdr::CdrError> {
        use crate::ros::cdr::{decode, CdrError};
        let ended_early = |e: &CdrError| matches!(e, CdrError::Malformed(cdr_encoding::Error::Eof));
        let first = match decode::<CoordinatorStatus>(bytes) {
            Ok(s) => return Ok(s),
            Err(e) if ended_early(&e) => e,
            Err(e) => return Err(e),
        };
        // The missing tail: zero numbers (and alignment), then an empty id list. Only the
        // right number of zeros puts the list where a string is read and leaves no bytes.
        for zeros in (0..=STATUS_APPENDED_NUMBERS_MAX_BYTES).step_by(4) {
            let mut padded = bytes.to_vec();
            padded.resize(bytes.len() + zeros, 0);
            padded.extend_from_slice(&EMPTY_CDR_STRING);
            if let Ok(mut s) = decode::<CoordinatorStatus>(&padded) {
                if s.supervised_vehicles == 0 {
                    s.supervisor_compute_s = f64::NAN;
                }
                return Ok(s);
            }
        }
        Err(first)
    }

    /// Ids of the vehicles whose commands the supervisor replaced this cycle.
    pub fn replaced_ids(&self) -> impl Iterator<Item = &str> {
        self.supervisor_replaced_ids
            .split(',')
            .filter(|id| !id.is_empty())
    }
}

crossway_message! {
    /// `crossway_msgs/msg/EpisodeEvent`: outcome of one simulated episode.
    pub struct EpisodeEvent {
        /// Stamp = time the episode ended, frame `intersection`.
        pub header: Header,
        /// Episode index within the simulator run (0-based).
        pub episode_index: u64,
        /// Scenario seed.
        pub seed: u64,
        /// `success`, `collision` or `timeout`.
        pub outcome: String,
        /// Episode length [steps of 0.1 s].
        pub length_steps: u32,
        /// Episode return.
        pub reward: f64,
        /// Steps that ran on a stale command.
        pub deadline_misses: u32,
    }
}

crossway_message! {
    /// `crossway_msgs/msg/RejectedInput`: one input message the coordinator dropped, and why.
    pub struct RejectedInput {
        /// Stamp = time of rejection, frame `intersection`.
        pub header: Header,
        /// Vehicle id the message claimed (empty when unreadable).
        pub vehicle_id: String,
        /// Topic the message arrived on.
        pub topic: String,
        /// Reason it was rejected.
        pub reason: String,
    }
}

impl ros2_client::Message for Time {}
impl ros2_client::Message for Header {}
impl ros2_client::Message for VehicleState {}
impl ros2_client::Message for AccelerationCommand {}
impl ros2_client::Message for CoordinatorStatus {}
impl ros2_client::Message for EpisodeEvent {}
impl ros2_client::Message for RejectedInput {}

#[cfg(test)]
mod tests;
