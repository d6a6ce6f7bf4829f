//! Finding vehicles at run time from DDS discovery.
//!
//! RustDDS keeps every remote writer it learned through SEDP in its discovery
//! database; `DomainParticipant::discovered_writers()` returns a snapshot,
//! and a writer disappears from it when its participant leaves or its lease
//! expires. The coordinator polls this every 20 ms and subscribes to each
//! new `/crossway/vehicle/<id>/state` writer. (ros2-client's
//! `Node::status_receiver()` graph events carry only GUIDs on the DDS
//! backend, so they cannot tell the topic name.)

use rustdds::DomainParticipant;

use super::msgs::{RosMessage, VehicleState};
use super::topics::{ros_topic_of_dds, vehicle_id_of_state_topic};

/// A remote writer on a vehicle state topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiscoveredVehicle {
    /// Vehicle id from the topic name.
    pub vehicle_id: String,
    /// ROS topic name, `/crossway/vehicle/<id>/state`.
    pub topic: String,
    /// DDS type name the writer announced.
    pub type_name: String,
    /// Whether the type is `crossway_msgs/msg/VehicleState`.
    pub type_matches: bool,
    /// The writer's GUID (for telling two writers on one topic apart).
    pub writer_guid: String,
}

/// Extracts a vehicle from a discovered writer's DDS topic and type names.
pub fn vehicle_of_writer(
    dds_topic: &str,
    dds_type: &str,
    writer_guid: String,
) -> Option<DiscoveredVehicle> {
    let topic = ros_topic_of_dds(dds_topic)?;
    let id = vehicle_id_of_state_topic(topic)?;
    Some(DiscoveredVehicle {
        vehicle_id: id.to_string(),
        topic: topic.to_string(),
        type_name: dds_type.to_string(),
        type_matches: dds_type == VehicleState::dds_type_name(),
        writer_guid,
    })
}

/// Every remote writer on a `/crossway/vehicle/*/state` topic known now.
pub fn discovered_vehicles(participant: &DomainParticipant) -> Vec<DiscoveredVehicle> {
    participant
        .discovered_writers()
        .iter()
        .filter_map(|w| {
            let t = &w.publication_topic_data;
            vehicle_of_writer(&t.topic_name, &t.type_name, format!("{:?}", t.key))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recognises_vehicle_state_writers_only() {
        let v = vehicle_of_writer(
            "rt/crossway/vehicle/v3/state",
            "crossway_msgs::msg::dds_::VehicleState_",
            "g".into(),
        )
        .unwrap();
        assert_eq!(v.vehicle_id, "v3");
        assert_eq!(v.topic, "/crossway/vehicle/v3/state");
        assert!(v.type_matches);
        let wrong = vehicle_of_writer(
            "rt/crossway/vehicle/v3/state",
            "std_msgs::msg::dds_::String_",
            "g".into(),
        )
        .unwrap();
        assert!(!wrong.type_matches);
        assert!(vehicle_of_writer("rt/crossway/status", "x", "g".into()).is_none());
        assert!(vehicle_of_writer("rt/crossway/vehicle/v3/accel_cmd", "x", "g".into()).is_none());
        assert!(vehicle_of_writer("crossway/vehicle/v3/state", "x", "g".into()).is_none());
    }
}
