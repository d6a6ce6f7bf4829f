//! DDS smoke test: two participants (as two nodes would be) on this host.
//! A vehicle publishes `VehicleState` on a topic the coordinator was not told
//! about; the coordinator finds it through discovery, subscribes best-effort
//! and receives it; the coordinator's reliable command reaches the vehicle.
//!
//! Opens DDS sockets: run it only inside a private network namespace:
//! `unshare -n sh -c 'ip link set lo up; ip link set lo multicast on;
//!  ip route add 224.0.0.0/4 dev lo; exec cargo test --release --test dds_smoke'`

use std::time::{Duration, Instant};

use crossway::ros::{
    dds::{DdsConfig, DdsContext, DiscoveryRange},
    discovery::discovered_vehicles,
    health::{thread_names, RUSTDDS_THREAD_PREFIX},
    msgs::*,
    qos, topics,
};
use ros2_client::MessageTypeName;

/// True when the only network interface is loopback (a private namespace).
/// `/proc/self/net/dev` is per network namespace (`/sys/class/net` is not,
/// unless sysfs is remounted).
fn in_private_netns() -> bool {
    match std::fs::read_to_string("/proc/self/net/dev") {
        Ok(text) => text
            .lines()
            .skip(2)
            .filter_map(|l| l.split(':').next())
            .all(|name| name.trim() == "lo"),
        Err(_) => false,
    }
}

fn msg_type<M: RosMessage>() -> MessageTypeName {
    MessageTypeName::new(M::PACKAGE, M::NAME)
}

/// SIGINT (bit 1 of SigBlk) is blocked in every RustDDS thread.
fn rustdds_threads_block_sigint() -> (usize, bool) {
    let mut n = 0;
    let mut all = true;
    for entry in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        let comm = std::fs::read_to_string(entry.path().join("comm")).unwrap_or_default();
        if !comm.starts_with(RUSTDDS_THREAD_PREFIX) {
            continue;
        }
        n += 1;
        let status = std::fs::read_to_string(entry.path().join("status")).unwrap_or_default();
        let blk = status
            .lines()
            .find_map(|l| l.strip_prefix("SigBlk:"))
            .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
            .unwrap_or(0);
        let sigint_bit = 1u64 << (libc::SIGINT - 1);
        let sigterm_bit = 1u64 << (libc::SIGTERM - 1);
        all &= blk & sigint_bit != 0 && blk & sigterm_bit != 0;
    }
    (n, all)
}

/// The state the test vehicle publishes (stamped now).
fn sample_state(id: &str) -> VehicleState {
    VehicleState {
        header: Header::intersection(Time::now()),
        vehicle_id: id.to_string(),
        route: "DL".into(),
        x: 1.25,
        y: -3.5,
        speed: 9.0,
    }
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn vehicle_state_flows_and_is_discovered_at_run_time() {
    assert!(
        in_private_netns(),
        "opens DDS sockets: run only inside a private network namespace (see file header)"
    );
    let config = DdsConfig {
        domain_id: 17,
        range: DiscoveryRange::Localhost,
    };

    // The vehicle side.
    let vehicle = DdsContext::create(config).expect("vehicle context");
    let mut vnode = vehicle.create_node("/crossway_test", "vehicle").unwrap();
    let id = format!("smoke{}", std::process::id());
    let state_topic_name = topics::vehicle_state_topic(&id).unwrap();
    let state_topic = vnode
        .create_topic(
            &topics::ros_name(&state_topic_name).unwrap(),
            msg_type::<VehicleState>(),
            &qos::state_publisher_qos(),
        )
        .unwrap();
    let state_pub = vnode
        .create_publisher::<VehicleState>(&state_topic, None)
        .unwrap();
    let cmd_topic = vnode
        .create_topic(
            &topics::ros_name(&topics::accel_cmd_topic(&id).unwrap()).unwrap(),
            msg_type::<AccelerationCommand>(),
            &qos::command_qos(),
        )
        .unwrap();
    let cmd_sub = vnode
        .create_subscription::<AccelerationCommand>(&cmd_topic, None)
        .unwrap();

    // The coordinator side: knows no vehicle id.
    let coord = DdsContext::create(config).expect("coordinator context");
    let mut cnode = coord.create_node("/crossway_test", "coordinator").unwrap();

    let (n_threads, blocked) = rustdds_threads_block_sigint();
    assert!(
        n_threads >= 4,
        "expected RustDDS threads of two participants, found {n_threads}: {:?}",
        thread_names().unwrap()
    );
    assert!(blocked, "a RustDDS thread does not block SIGINT/SIGTERM");
    vehicle.check_alive().unwrap();
    coord.check_alive().unwrap();

    let t0 = Instant::now();
    let deadline = t0 + Duration::from_secs(60);
    let found = loop {
        state_pub.publish(sample_state(&id)).unwrap();
        if let Some(v) = discovered_vehicles(&coord.context.domain_participant())
            .into_iter()
            .find(|v| v.vehicle_id == id)
        {
            break v;
        }
        assert!(
            Instant::now() < deadline,
            "vehicle topic not discovered within 60 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let discovered_after = t0.elapsed();
    assert_eq!(found.topic, state_topic_name);
    assert!(found.type_matches, "type {}", found.type_name);

    let topic = cnode
        .create_topic(
            &topics::ros_name(&found.topic).unwrap(),
            msg_type::<VehicleState>(),
            &qos::state_subscription_qos(),
        )
        .unwrap();
    let sub = cnode
        .create_subscription::<VehicleState>(&topic, None)
        .unwrap();
    let got = loop {
        state_pub.publish(sample_state(&id)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        if let Some((m, _info)) = sub.take().unwrap() {
            break m;
        }
        assert!(
            Instant::now() < deadline,
            "no VehicleState received within 60 s"
        );
    };
    assert_eq!(
        (
            got.vehicle_id.as_str(),
            got.route.as_str(),
            got.x,
            got.y,
            got.speed
        ),
        (id.as_str(), "DL", 1.25, -3.5, 9.0)
    );
    assert_eq!(got.header.frame_id, FRAME_ID);
    let received_after = t0.elapsed();

    // Reliable command back to the vehicle.
    let ctopic = cnode
        .create_topic(
            &topics::ros_name(&topics::accel_cmd_topic(&id).unwrap()).unwrap(),
            msg_type::<AccelerationCommand>(),
            &qos::command_qos(),
        )
        .unwrap();
    let cmd_pub = cnode
        .create_publisher::<AccelerationCommand>(&ctopic, None)
        .unwrap();
    let mut cycle = 0u64;
    let cmd = loop {
        cycle += 1;
        let c = AccelerationCommand {
            header: Header::intersection(Time::now()),
            vehicle_id: id.clone(),
            acceleration: -2.5,
            state_stamp: got.header.stamp,
            cycle,
            source: "brake".into(),
        };
        let _ = cmd_pub.publish(c);
        std::thread::sleep(Duration::from_millis(20));
        if let Some((m, _)) = cmd_sub.take().unwrap() {
            break m;
        }
        assert!(
            Instant::now() < deadline,
            "no AccelerationCommand received within 60 s"
        );
    };
    assert_eq!(
        (cmd.acceleration, cmd.state_stamp, cmd.source.as_str()),
        (-2.5, got.header.stamp, "brake")
    );
    vehicle.check_alive().unwrap();
    coord.check_alive().unwrap();
    eprintln!(
        "dds_smoke: discovered after {:.3} s, first state after {:.3} s, command after {:.3} s",
        discovered_after.as_secs_f64(),
        received_after.as_secs_f64(),
        t0.elapsed().as_secs_f64()
    );
    drop(vnode);
    drop(cnode);
}
