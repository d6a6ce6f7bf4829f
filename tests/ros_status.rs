//! The coordinator as the ROS 2 graph and a monitor see it, with no vehicle around:
//! - `CoordinatorStatus` goes out every idle period even with nobody there (a heartbeat: a
//!   quiet intersection is not a dead coordinator);
//! - the node is announced on `ros_discovery_info` (ros2-client's spinner), as
//!   `ros2 node list` needs;
//! - `serve` refuses a chain that cannot end in braking.

mod ros_common;

use std::time::{Duration, Instant};

use crossway::ros::msgs::CoordinatorStatus;
use crossway::ros::{qos, topics};
use ros2_client::builtin_topics::ros_discovery;
use ros2_client::entities_info::ParticipantEntitiesInfo;
use ros_common::*;
use rustdds::no_key::DataReader;
use rustdds::serialization::CDRDeserializerAdapter;
use rustdds::{RTPSEntity, TopicKind};

#[test]
#[ignore = "needs a private network namespace: see README"]
fn an_idle_coordinator_sends_heartbeats_and_is_in_the_ros_graph() {
    require_private_netns("ros_status heartbeat");
    let dir = scratch("status-heartbeat");
    let domain = 51;
    let mut serve = Proc::start(&dir, "serve", domain, &["serve", "--chain", "fcfs,brake"]);
    let ctx = test_context(domain);
    let mut node = ctx.create_node("/crossway_test", "monitor").unwrap();
    let status =
        subscribe::<CoordinatorStatus>(&mut node, topics::STATUS_TOPIC, &qos::status_qos());

    // The graph: the coordinator's participant announces its node.
    let participant = ctx.context.domain_participant();
    let topic = participant
        .create_topic(
            ros_discovery::TOPIC_NAME.to_string(),
            ros_discovery::TYPE_NAME.to_string(),
            &ros_discovery::QOS_PUB,
            TopicKind::NoKey,
        )
        .unwrap();
    let subscriber = participant
        .create_subscriber(&ros_discovery::QOS_PUB)
        .unwrap();
    let mut reader: DataReader<
        ParticipantEntitiesInfo,
        CDRDeserializerAdapter<ParticipantEntitiesInfo>,
    > = subscriber
        .create_datareader_no_key(&topic, Some(ros_discovery::QOS_PUB.clone()))
        .unwrap();
    let announced = wait_for(
        "/crossway/coordinator on ros_discovery_info",
        Duration::from_secs(15),
        || {
            while let Ok(Some(sample)) = reader.take_next_sample() {
                let info = sample.into_value();
                if info
                    .nodes()
                    .iter()
                    .any(|n| n.fully_qualified_name() == "/crossway/coordinator")
                {
                    return Some(info);
                }
            }
            None
        },
    );
    assert!(
        announced.gid() != ros2_client::Gid::from(participant.guid()),
        "the test's own participant announced the coordinator"
    );

    // Heartbeats: two seconds with no vehicle.
    let mut got: Vec<CoordinatorStatus> = Vec::new();
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end {
        while let Ok(Some((s, _))) = status.take() {
            got.push(s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        serve.child.try_wait().unwrap().is_none(),
        "serve died:\n{}",
        serve.stderr()
    );
    serve.interrupt_and_expect_clean_stop();
    // One every 0.15 s: about 13 in two seconds; discovery may eat the first ones.
    assert!(got.len() >= 8, "{} statuses in 2 s: {got:?}", got.len());
    for s in &got {
        assert_eq!(s.vehicles, 0, "{s:?}");
        assert!(
            s.controller.is_empty() && s.fallback_reason.is_empty(),
            "{s:?}"
        );
        assert!(s.cycle_latency_s.is_nan() && s.policy_compute_s.is_nan());
        assert_eq!(s.clamped_commands, 0);
    }
    assert!(
        got.windows(2).all(|w| w[1].cycle > w[0].cycle),
        "cycle numbers must increase: {:?}",
        got.iter().map(|s| s.cycle).collect::<Vec<_>>()
    );
}

#[test]
fn serve_refuses_a_chain_that_cannot_end_in_braking() {
    // Refused before any DDS socket is opened: no namespace needed.
    for (chain, says) in [
        ("policy,vics", "cannot end in braking"),
        ("fcfs,cruise", "cannot end in braking"),
        ("brake,fcfs", "would never run"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_crossway"))
            .args(["serve", "--chain", chain])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{chain}: {stderr}");
        assert!(stderr.contains(says), "{chain}: {stderr}");
    }
}
