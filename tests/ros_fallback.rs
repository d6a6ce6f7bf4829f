//! The fallback chain over DDS, read from `/crossway/status`:
//! - a link over its time budget is discarded and `brake` decides, with the reason published;
//! - a missing policy file makes the policy link unavailable (published), not a crash;
//! - a scene the policy cannot serve (two vehicles on one slot route) falls back.
//!
//! The policy and VICS parts run when those controllers are built into the binary (they are
//! listed by `crossway serve --help`); until then they print SKIPPED.

mod ros_common;

use std::time::{Duration, Instant};

use crossway::ros::msgs::{AccelerationCommand, CoordinatorStatus, Header, Time, VehicleState};
use crossway::ros::{qos, topics};
use crossway::scenario::Route;
use ros_common::*;

/// Controllers the binary knows (from `serve --help`).
fn known_controllers() -> Vec<String> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_crossway"))
        .args(["serve", "--help"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    text.lines()
        .skip_while(|l| !l.starts_with("Controllers:"))
        .skip(1)
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

/// Runs a coordinator with `args`, publishes `vehicles` (route, s) for a while, and returns
/// the statuses it published.
fn statuses(
    test: &str,
    domain: u16,
    args: &[&str],
    vehicles: &[(Route, f64)],
) -> Vec<CoordinatorStatus> {
    let dir = scratch(test);
    let mut serve_args = vec!["serve"];
    serve_args.extend_from_slice(args);
    let mut serve = Proc::start(&dir, "serve", domain, &serve_args);
    let ctx = test_context(domain);
    let mut node = ctx.create_node("/crossway_test", "fallback").unwrap();
    let status =
        subscribe::<CoordinatorStatus>(&mut node, topics::STATUS_TOPIC, &qos::status_qos());
    let pid = std::process::id();
    let mut pubs = Vec::new();
    for (k, _) in vehicles.iter().enumerate() {
        let id = format!("f{pid}v{k}");
        let _cmd = subscribe::<AccelerationCommand>(
            &mut node,
            &topics::accel_cmd_topic(&id).unwrap(),
            &qos::command_qos(),
        );
        let p = publisher::<VehicleState>(
            &mut node,
            &topics::vehicle_state_topic(&id).unwrap(),
            msg_type::<VehicleState>(),
            &qos::state_publisher_qos(),
        );
        pubs.push((id, p, _cmd));
    }
    let mut got = Vec::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) && got.len() < 10 {
        let stamp = Time::now();
        for ((id, p, _), (route, s)) in pubs.iter().zip(vehicles) {
            let pose = route.pose(*s);
            p.publish(VehicleState {
                header: Header::intersection(stamp),
                vehicle_id: id.clone(),
                route: route.name().into(),
                x: pose.x,
                y: pose.y,
                speed: 5.0,
            })
            .unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
        while let Ok(Some((s, _))) = status.take() {
            if s.vehicles as usize == vehicles.len() {
                got.push(s);
            }
        }
    }
    assert!(
        serve.child.try_wait().unwrap().is_none(),
        "serve died:\n{}",
        serve.stderr()
    );
    serve.interrupt_and_expect_clean_stop();
    assert!(
        got.len() >= 10,
        "too few statuses ({})\n{}",
        got.len(),
        serve.stderr()
    );
    got
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn a_link_over_its_time_budget_falls_back_to_brake() {
    require_private_netns("ros_fallback budget");
    let known = known_controllers();
    let link = if known.iter().any(|c| c == "vics") {
        "vics"
    } else {
        "fcfs"
    };
    let chain = format!("{link},brake");
    let got = statuses(
        "fallback-budget",
        35,
        &["--chain", &chain, "--link-budget-ms", "0"],
        &[(Route::DL, 10.0), (Route::UD, 12.0)],
    );
    for s in &got {
        assert_eq!(s.controller, "brake", "{s:?}");
        assert!(
            s.fallback_reason.starts_with(&format!("{link}: "))
                && s.fallback_reason.contains("budget"),
            "{}",
            s.fallback_reason
        );
        assert!(s.policy_compute_s.is_nan());
    }
    // And with a generous budget the same link decides with no reason.
    let got = statuses(
        "fallback-budget-ok",
        36,
        &["--chain", &chain, "--link-budget-ms", "1000"],
        &[(Route::DL, 10.0), (Route::UD, 12.0)],
    );
    assert!(
        got.iter()
            .all(|s| s.controller == link && s.fallback_reason.is_empty()),
        "{got:?}"
    );
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn a_missing_policy_file_is_a_published_fallback() {
    require_private_netns("ros_fallback missing policy");
    if !known_controllers().iter().any(|c| c == "policy") {
        eprintln!(
            "SKIPPED missing policy file: the policy controller is not built into crossway yet"
        );
        return;
    }
    let got = statuses(
        "fallback-missing-policy",
        37,
        &[
            "--chain",
            "policy,brake",
            "--policy",
            "/nonexistent/policy.json",
        ],
        &[(Route::DL, 10.0)],
    );
    for s in &got {
        assert_eq!(s.controller, "brake");
        assert!(
            s.fallback_reason.starts_with("policy: unavailable"),
            "{}",
            s.fallback_reason
        );
        assert!(s.policy_compute_s.is_nan());
    }
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn a_scene_the_policy_cannot_serve_falls_back() {
    require_private_netns("ros_fallback unservable scene");
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/policies/ma-ppo.json");
    if !known_controllers().iter().any(|c| c == "policy") || !std::path::Path::new(policy).exists()
    {
        eprintln!("SKIPPED unservable scene: the policy controller or its file is not there yet");
        return;
    }
    // Two vehicles on DL: the policy's slots hold one each.
    let got = statuses(
        "fallback-unservable",
        38,
        &["--chain", "policy,fcfs,brake", "--policy", policy],
        &[(Route::DL, 10.0), (Route::DL, 20.0)],
    );
    for s in &got {
        assert_eq!(s.controller, "fcfs");
        assert!(
            s.fallback_reason.starts_with("policy: cannot serve"),
            "{}",
            s.fallback_reason
        );
    }
    // One vehicle per slot route, on routes that never conflict (so the safety shield has
    // nothing to refuse), inside the policy's training envelope (s >= 20 m): it decides.
    let got = statuses(
        "fallback-servable",
        39,
        &["--chain", "policy,fcfs,brake", "--policy", policy],
        &[(Route::DL, 25.0), (Route::RU, 30.0)],
    );
    assert!(
        got.iter()
            .all(|s| s.controller == "policy" && s.fallback_reason.is_empty()),
        "{got:?}"
    );
}
