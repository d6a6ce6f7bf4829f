//! The coordinator's inputs, with the test itself as the vehicles:
//! - discovery: vehicles appearing at run time are commanded (time measured), a vehicle
//!   that stops publishing is still commanded on its carried-forward state for 2 s (the
//!   default age rule) and dropped then, one whose writer goes away is unsubscribed;
//! - bad input: every kind of bad message is dropped and published on /crossway/rejected with
//!   its reason, a vehicle that never sent a valid state is never commanded, and the
//!   coordinator keeps serving the good vehicle; SIGINT then stops it with exit code 0.

mod ros_common;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use crossway::ros::msgs::{
    AccelerationCommand, CoordinatorStatus, Header, RejectedInput, Time, VehicleState,
};
use crossway::ros::{qos, topics};
use crossway::scenario::Route;
use ros_common::*;

fn state(id: &str, route: Route, s_m: f64, speed: f64, stamp: Time) -> VehicleState {
    let p = route.pose(s_m);
    VehicleState {
        header: Header::intersection(stamp),
        vehicle_id: id.into(),
        route: route.name().into(),
        x: p.x,
        y: p.y,
        speed,
    }
}

struct TestVehicle {
    id: String,
    state_pub: ros2_client::Publisher<VehicleState>,
    cmd_sub: ros2_client::Subscription<AccelerationCommand>,
    created: Instant,
}

fn vehicle(node: &mut ros2_client::Node, id: &str) -> TestVehicle {
    let cmd_sub = subscribe::<AccelerationCommand>(
        node,
        &topics::accel_cmd_topic(id).unwrap(),
        &qos::command_qos(),
    );
    let state_pub = publisher::<VehicleState>(
        node,
        &topics::vehicle_state_topic(id).unwrap(),
        msg_type::<VehicleState>(),
        &qos::state_publisher_qos(),
    );
    TestVehicle {
        id: id.into(),
        state_pub,
        cmd_sub,
        created: Instant::now(),
    }
}

fn drain(v: &TestVehicle) -> Vec<AccelerationCommand> {
    let mut out = Vec::new();
    while let Ok(Some((c, _))) = v.cmd_sub.take() {
        out.push(c);
    }
    out
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn vehicles_are_discovered_at_run_time_and_dropped_when_silent_or_gone() {
    require_private_netns("ros_inputs discovery");
    let dir = scratch("discovery");
    let domain = 33;
    let mut serve = Proc::start(&dir, "serve", domain, &["serve", "--chain", "brake"]);
    let ctx = test_context(domain);
    let mut node = ctx.create_node("/crossway_test", "discovery").unwrap();
    let status =
        subscribe::<CoordinatorStatus>(&mut node, topics::STATUS_TOPIC, &qos::status_qos());
    let pid = std::process::id();
    let a = vehicle(&mut node, &format!("a{pid}"));
    let mut b: Option<TestVehicle> = None;
    let mut discovery_s = Vec::new();
    let mut a_first: Option<Instant> = None;
    let mut a_last_cmd: Option<Instant> = None;
    let mut b_first: Option<Instant> = None;
    let mut max_vehicles = 0;
    let start = Instant::now();
    let mut a_stopped: Option<Instant> = None;
    let mut b_cmds_after_a_stopped = 0;
    // Phase 1: a alone; phase 2: b joins; phase 3: a goes silent.
    while start.elapsed() < Duration::from_secs(60) {
        let now = Instant::now();
        let stamp = Time::now();
        if a_stopped.is_none() {
            a.state_pub
                .publish(state(&a.id, Route::UD, 10.0, 5.0, stamp))
                .unwrap();
        }
        if let Some(bv) = &b {
            bv.state_pub
                .publish(state(&bv.id, Route::LR, 12.0, 6.0, stamp))
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
        for c in drain(&a) {
            assert_eq!(c.vehicle_id, a.id);
            a_last_cmd = Some(Instant::now());
            if a_first.is_none() {
                a_first = Some(Instant::now());
                discovery_s.push(a.created.elapsed().as_secs_f64());
                b = Some(vehicle(&mut node, &format!("b{pid}")));
            }
        }
        if let Some(bv) = &b {
            let n = drain(bv).len();
            if n > 0 && b_first.is_none() {
                b_first = Some(Instant::now());
                discovery_s.push(bv.created.elapsed().as_secs_f64());
            }
            if a_stopped.is_some() {
                b_cmds_after_a_stopped += n;
            }
        }
        while let Ok(Some((s, _))) = status.take() {
            max_vehicles = max_vehicles.max(s.vehicles);
        }
        if b_first.is_some()
            && a_stopped.is_none()
            && b_first.is_some_and(|t| now.duration_since(t) > Duration::from_millis(500))
        {
            a_stopped = Some(Instant::now());
        }
        if a_stopped.is_some_and(|t| now.duration_since(t) > Duration::from_millis(2800)) {
            break;
        }
    }
    let a_stopped = a_stopped.expect("both vehicles were commanded");
    assert_eq!(max_vehicles, 2, "the status never counted both vehicles");
    let silent_for = a_last_cmd.unwrap().saturating_duration_since(a_stopped);
    // Gone once its newest state is more than 20 cycles old: its last command is that of
    // the 20th cycle after its last state (the test's 50 ms loop adds up to 0.1 s).
    assert!(
        silent_for > Duration::from_millis(1700) && silent_for < Duration::from_millis(2300),
        "vehicle a commanded {silent_for:?} after its last state (want about 2 s)"
    );
    assert!(
        b_cmds_after_a_stopped >= 10,
        "b no longer served after a went silent"
    );
    // b's writer goes away: the coordinator unsubscribes.
    let b_id = b.as_ref().unwrap().id.clone();
    drop(b);
    wait_for("b to be unsubscribed", Duration::from_secs(30), || {
        serve
            .stderr()
            .lines()
            .any(|l| l.contains("no writer any more") && l.contains(&b_id))
            .then_some(())
    });
    eprintln!("discovery: new vehicle commanded after {discovery_s:?} s (publisher created -> first command)");
    serve.interrupt_and_expect_clean_stop();
}

/// A payload that is not a VehicleState, sent under its type name.
#[derive(Debug, serde::Serialize)]
struct Junk {
    a: u32,
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn every_bad_input_is_rejected_with_its_reason_and_never_commanded() {
    require_private_netns("ros_inputs bad input");
    let dir = scratch("bad-input");
    let domain = 34;
    let mut serve = Proc::start(&dir, "serve", domain, &["serve", "--chain", "brake"]);
    let ctx = test_context(domain);
    let mut node = ctx.create_node("/crossway_test", "bad").unwrap();
    let rejected =
        subscribe::<RejectedInput>(&mut node, topics::REJECTED_TOPIC, &qos::status_qos());
    let pid = std::process::id();
    let bad = vehicle(&mut node, &format!("bad{pid}"));
    let good = vehicle(&mut node, &format!("good{pid}"));
    let junk = publisher::<Junk>(
        &mut node,
        &topics::vehicle_state_topic(&bad.id).unwrap(),
        msg_type::<VehicleState>(),
        &qos::state_publisher_qos(),
    );
    // Wait until the good vehicle is served (the coordinator has discovered both topics).
    wait_for(
        "the good vehicle to be commanded",
        Duration::from_secs(60),
        || {
            good.state_pub
                .publish(state(&good.id, Route::DL, 10.0, 5.0, Time::now()))
                .unwrap();
            std::thread::sleep(Duration::from_millis(30));
            (!drain(&good).is_empty()).then_some(())
        },
    );
    let want: BTreeSet<&str> = [
        "non_finite",
        "negative_speed",
        "absurd_speed",
        "unknown_route",
        "off_route",
        "future_stamp",
        "stale_stamp",
        "vehicle_id_conflict",
        "malformed_cdr",
        "wrong_frame",
    ]
    .into_iter()
    .collect();
    let mut seen: BTreeSet<String> = BTreeSet::new();
    let mut bad_commanded = 0;
    let mut good_commands = 0;
    let start = Instant::now();
    let mut last_good_stamp = Time::now();
    while start.elapsed() < Duration::from_secs(30) {
        let now = Time::now();
        let id = bad.id.as_str();
        let mut msgs = Vec::new();
        let mut m = state(id, Route::UD, 10.0, 5.0, now);
        m.x = f64::NAN;
        msgs.push(m);
        let mut m = state(id, Route::UD, 10.0, f64::INFINITY, now);
        m.y = f64::NEG_INFINITY;
        msgs.push(m);
        msgs.push(state(id, Route::UD, 10.0, -4.0, now));
        msgs.push(state(id, Route::UD, 10.0, 1e6, now));
        let mut m = state(id, Route::UD, 10.0, 5.0, now);
        m.route = "QQ".into();
        msgs.push(m);
        let mut m = state(id, Route::UD, 10.0, 5.0, now);
        m.x += 3.0;
        msgs.push(m);
        msgs.push(state(
            id,
            Route::UD,
            10.0,
            5.0,
            Time::from_nanos(now.as_nanos() + 2_000_000_000),
        ));
        msgs.push(state(&good.id, Route::UD, 10.0, 5.0, now)); // claims another vehicle's id
        let mut m = state(id, Route::UD, 10.0, 5.0, now);
        m.header.frame_id = "map".into();
        msgs.push(m);
        // The reader keeps the last sample only: space them out so each one is seen.
        let gap = Duration::from_millis(4);
        for m in msgs {
            bad.state_pub.publish(m).unwrap();
            std::thread::sleep(gap);
        }
        junk.publish(Junk { a: 7 }).unwrap();
        std::thread::sleep(gap);
        // The good vehicle, then one of its states again with an older stamp.
        good.state_pub
            .publish(state(&good.id, Route::DL, 10.0, 5.0, now))
            .unwrap();
        std::thread::sleep(gap);
        good.state_pub
            .publish(state(&good.id, Route::DL, 10.0, 5.0, last_good_stamp))
            .unwrap();
        last_good_stamp = now;
        std::thread::sleep(Duration::from_millis(40));
        bad_commanded += drain(&bad).len();
        good_commands += drain(&good).len();
        while let Ok(Some((r, _))) = rejected.take() {
            seen.insert(r.reason);
        }
        if want.iter().all(|w| seen.contains(*w)) && start.elapsed() > Duration::from_secs(2) {
            break;
        }
    }
    let missing: Vec<&&str> = want.iter().filter(|w| !seen.contains(**w)).collect();
    assert!(
        missing.is_empty(),
        "reasons never published: {missing:?} (seen {seen:?})"
    );
    assert_eq!(
        bad_commanded, 0,
        "a vehicle that never sent a valid state was commanded"
    );
    assert!(
        good_commands > 10,
        "the good vehicle was not served alongside the bad input"
    );
    assert!(
        serve.child.try_wait().unwrap().is_none(),
        "serve died:\n{}",
        serve.stderr()
    );
    serve.signal(libc::SIGTERM);
    let st = serve.wait_timeout(Duration::from_secs(20));
    assert!(
        st.is_some_and(|s| s.success()),
        "serve: {st:?}\n{}",
        serve.stderr()
    );
    assert!(serve.stderr().contains("rejected input"));
}
