//! The closed loop over real DDS equals its offline twin: `crossway serve` and
//! `crossway vehicles` run as separate processes; every episode's outcome and length match
//! the offline evaluation with the same controller and seeds (`fcfs` behind the safety
//! supervisor, as `serve` runs every chain by default), and the trajectories agree to
//! 1e-6 m when no deadline was missed. The coordinator decides on the clock, 50 ms before
//! each cycle, so over DDS every state a decision uses is one cycle old, carried forward
//! with its command (the episode's initial states excepted: they are announced ahead). The
//! offline reference is therefore the twin `crossway eval --delay-ms 1` (synchronised
//! vehicles, every state usable one cycle after it was measured), not the perfect link.
//! SIGINT then stops the coordinator cleanly with a finished recording holding states,
//! commands, status and episode events.

mod ros_common;

use std::time::Duration;

use crossway::control::fcfs::Fcfs;
use crossway::control::link::{AgeRule, LinkFaultConfig};
use crossway::control::supervisor::{Supervised, SupervisorConfig};
use crossway::eval::{read_trace, EpisodeRunner, FaultyLink, TraceWriter};
use crossway::record::read::read_recording_file;
use crossway::ros::msgs::{AccelerationCommand, CoordinatorStatus, EpisodeEvent, VehicleState};
use crossway::scenario::{EpisodeSpec, WorldParams};
use ros_common::*;

const FIRST_SEED: u64 = 11;
const EPISODES: u64 = 3;

#[test]
#[ignore = "needs a private network namespace: see README"]
fn closed_loop_equals_offline_evaluation() {
    require_private_netns("ros_closed_loop");
    let dir = scratch("closed-loop");
    let rec = dir.join("session.mcap");
    let json = dir.join("episodes.jsonl");
    let trace = dir.join("trace.jsonl");
    let domain = 31;
    let mut serve = Proc::start(
        &dir,
        "serve",
        domain,
        &[
            "serve",
            "--chain",
            "fcfs,brake",
            "--record",
            rec.to_str().unwrap(),
        ],
    );
    let mut vehicles = Proc::start(
        &dir,
        "vehicles",
        domain,
        &[
            "vehicles",
            "--first-seed",
            &FIRST_SEED.to_string(),
            "--episodes",
            &EPISODES.to_string(),
            "--json",
            json.to_str().unwrap(),
            "--trace",
            trace.to_str().unwrap(),
        ],
    );
    vehicles.expect_success(Duration::from_secs(180), "vehicles did not finish");
    serve.interrupt_and_expect_clean_stop();

    // Outcomes and lengths from the closed loop.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&json)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len() as u64, EPISODES);
    let steps: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();

    let params = WorldParams::default();
    let one_cycle_old = LinkFaultConfig {
        delay_mean_ms: 1.0,
        ..LinkFaultConfig::default()
    };
    let twin = FaultyLink::new(one_cycle_old, AgeRule::default()).unwrap();
    let mut runner = EpisodeRunner::new(params).with_link(Some(twin));
    let mut compared_trajectories = 0;
    for (k, line) in lines.iter().enumerate() {
        let seed = FIRST_SEED + k as u64;
        assert_eq!(line["seed"].as_u64(), Some(seed));
        let spec = EpisodeSpec::generate(seed);
        let offline_trace = dir.join(format!("offline-{seed}.jsonl"));
        let mut writer = TraceWriter::create(&offline_trace).unwrap();
        let mut supervised =
            Supervised::new(Box::new(Fcfs::default()), SupervisorConfig::default()).unwrap();
        let offline = runner
            .run(&mut supervised, &spec, Some(&mut writer))
            .unwrap();
        writer.flush().unwrap();
        drop(writer);
        if line["deadline_misses"].as_u64() != Some(0) {
            eprintln!("seed {seed}: deadline misses, the commands applied differ from the offline run; not compared");
            continue;
        }
        assert_eq!(
            line["outcome"].as_str(),
            Some(offline.outcome.name()),
            "seed {seed}"
        );
        assert_eq!(
            line["length"].as_u64(),
            Some(u64::from(offline.length_steps)),
            "seed {seed}"
        );
        assert!((line["reward"].as_f64().unwrap() - offline.reward).abs() < 1e-9);
        let traced = read_trace(&offline_trace).unwrap();
        let offline_steps = &traced[0].steps;
        let online: Vec<&serde_json::Value> = steps
            .iter()
            .filter(|s| s["seed"].as_u64() == Some(seed) && s["step"].as_u64() != Some(0))
            .collect();
        assert_eq!(online.len(), offline_steps.len(), "seed {seed}");
        let mut worst = 0.0f64;
        for (on, off) in online.iter().zip(offline_steps) {
            assert_eq!(on["step"].as_u64(), Some(u64::from(off.t)));
            for (slot, s) in off.s_m.iter().enumerate() {
                if let Some(s) = s {
                    let s_on = on["s_m"][slot].as_f64().unwrap();
                    worst = worst.max((s_on - s).abs());
                }
            }
        }
        assert!(
            worst <= 1e-6,
            "seed {seed}: trajectories differ by {worst} m"
        );
        compared_trajectories += 1;
    }
    assert!(compared_trajectories > 0, "every episode missed a deadline");

    // The recording holds every topic, finished properly.
    let recording = read_recording_file(&rec).unwrap();
    assert!(recording.truncated.is_none() && recording.has_summary);
    let count = |schema: &str| {
        recording
            .messages
            .iter()
            .filter(|m| m.schema_name == schema)
            .count()
    };
    assert!(count(&<VehicleState as crossway::ros::msgs::RosMessage>::type_name()) > 100);
    assert!(count(&<AccelerationCommand as crossway::ros::msgs::RosMessage>::type_name()) > 100);
    assert!(count(&<CoordinatorStatus as crossway::ros::msgs::RosMessage>::type_name()) > 10);
    assert_eq!(
        count(&<EpisodeEvent as crossway::ros::msgs::RosMessage>::type_name()) as u64,
        EPISODES
    );
    for m in &recording.messages {
        if m.schema_name.ends_with("VehicleState") {
            let _: VehicleState = crossway::ros::cdr::decode(&m.data).unwrap();
        }
    }
    eprintln!(
        "{}",
        serve
            .stderr()
            .lines()
            .filter(|l| l.contains("cycle latency"))
            .collect::<Vec<_>>()
            .join("\n")
    );
}
