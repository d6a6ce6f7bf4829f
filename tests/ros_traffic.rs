//! Open traffic over DDS equals open traffic offline: `crossway serve --chain fcfs,brake` and
//! `crossway vehicles --traffic` run as separate processes on the arrivals of seed 1 at
//! 900 veh/h; every measured vehicle is served, nothing collides, the arrivals are the offline
//! run's and the mean delay is within 0.5 s of `crossway traffic`'s with fcfs on the same seed.

mod ros_common;

use std::time::Duration;

use crossway::control::fcfs::Fcfs;
use crossway::eval::traffic::{run_traffic, TrafficFigures};
use crossway::scenario::traffic::{Demand, TrafficConfig};
use ros_common::*;

const FLOW_VPH: f64 = 900.0;
const SEED: u64 = 1;
const WARMUP_S: f64 = 20.0;
const WINDOW_S: f64 = 120.0;

#[test]
#[ignore = "needs a private network namespace: see README"]
fn open_traffic_over_dds_matches_offline() {
    require_private_netns("ros_traffic");
    let dir = scratch("traffic");
    let json = dir.join("traffic.json");
    let domain = 37;
    let mut serve = Proc::start(&dir, "serve", domain, &["serve", "--chain", "fcfs,brake"]);
    let mut vehicles = Proc::start(
        &dir,
        "vehicles",
        domain,
        &[
            "vehicles",
            "--traffic",
            "--flow",
            &FLOW_VPH.to_string(),
            "--duration",
            &WINDOW_S.to_string(),
            "--warmup-s",
            &WARMUP_S.to_string(),
            "--seed",
            &SEED.to_string(),
            "--json",
            json.to_str().unwrap(),
        ],
    );
    vehicles.expect_success(Duration::from_secs(400), "vehicles did not finish");
    serve.interrupt_and_expect_clean_stop();
    let online: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let fig = &online["figures"];

    let mut config = TrafficConfig::new(Demand::new(FLOW_VPH).unwrap(), SEED);
    config.warmup_s = WARMUP_S;
    config.window_s = WINDOW_S;
    let offline = run_traffic(&mut Fcfs::default(), config, None, None).unwrap();
    let offline = TrafficFigures::of_run(&offline);
    eprintln!("over DDS: {}", serde_json::to_string(&online).unwrap());
    eprintln!(
        "offline: arrivals {} served {} delay mean {:?} p95 {:?}",
        offline.arrivals, offline.served, offline.delay_mean_s, offline.delay_p95_s
    );

    let arrivals = fig["arrivals"].as_u64().unwrap();
    assert_eq!(arrivals, offline.arrivals as u64, "same arrivals");
    assert!(arrivals >= 20, "too few arrivals for a check: {arrivals}");
    assert_eq!(
        fig["served"].as_u64(),
        Some(arrivals),
        "every vehicle served"
    );
    assert_eq!(fig["collisions"].as_u64(), Some(0), "no collision");
    assert_eq!(fig["deadlocks"].as_u64(), Some(0), "no deadlock");
    assert_eq!(
        online["discovery"]["never_commanded"].as_u64(),
        Some(0),
        "a vehicle left without a command"
    );
    let online_mean = fig["delay_mean_s"].as_f64().unwrap();
    let offline_mean = offline.delay_mean_s.unwrap();
    assert!(
        (online_mean - offline_mean).abs() <= 0.5,
        "mean delay over DDS {online_mean:.3} s against offline {offline_mean:.3} s"
    );
    let stderr = serve.stderr();
    assert!(
        stderr.contains("decided_by"),
        "coordinator summary missing:\n{stderr}"
    );
}
