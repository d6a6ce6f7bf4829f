//! Real time under a faulty radio link, over real DDS: `crossway serve` (the default chain,
//! the shipped policy first) and `crossway vehicles --drop 0.2 --delay-ms 20,10
//! --unsynchronised` run as separate processes for a few episodes. The coordinator decides
//! on the clock, so lost and late states cost no time: no collision, every episode served,
//! no vehicle ever without the command of its tick, no coordinator deadline miss, every
//! cycle's latency (decision instant to last command published) within the decision lead.
//! The recording then replays: every command is reproduced on the recorded clock.

mod ros_common;

use std::time::Duration;

use crossway::record::read::read_recording_file;
use crossway::ros::msgs::{CoordinatorStatus, RosMessage};
use ros_common::*;

const FIRST_SEED: u64 = 1_000_000;
const EPISODES: u64 = 4;

#[test]
#[ignore = "needs a private network namespace: see README"]
fn lost_late_unsynchronised_states_cost_no_deadline_and_no_collision() {
    require_private_netns("ros_faults");
    let dir = scratch("faults");
    let rec = dir.join("faults.mcap");
    let json = dir.join("episodes.jsonl");
    let domain = 41;
    let policy = "policies/ma-ppo.json";
    let rec_arg = rec.to_str().unwrap();
    let mut serve = Proc::start(
        &dir,
        "serve",
        domain,
        &["serve", "--policy", policy, "--record", rec_arg],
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
            "--drop",
            "0.2",
            "--delay-ms",
            "20,10",
            "--unsynchronised",
            "--json",
            json.to_str().unwrap(),
        ],
    );
    vehicles.expect_success(Duration::from_secs(120), "vehicles did not finish");
    serve.interrupt_and_expect_clean_stop();

    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&json)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len() as u64, EPISODES);
    let mut lost = 0;
    for line in &lines {
        assert_eq!(line["outcome"].as_str(), Some("success"), "{line}");
        assert_eq!(line["deadline_misses"].as_u64(), Some(0), "{line}");
        lost += line["states_lost"].as_u64().unwrap();
    }
    // The faults were applied: about a fifth of some 8 * 55 states per episode.
    assert!(lost >= 40 * EPISODES, "only {lost} states lost");

    let recording = read_recording_file(&rec).unwrap();
    assert!(recording.truncated.is_none() && recording.has_summary);
    let statuses: Vec<CoordinatorStatus> = recording
        .messages
        .iter()
        .filter(|m| m.schema_name == CoordinatorStatus::type_name())
        .map(|m| CoordinatorStatus::decode_compatible(&m.data).unwrap())
        .collect();
    let commanded: Vec<&CoordinatorStatus> = statuses.iter().filter(|s| s.vehicles > 0).collect();
    assert!(
        commanded.len() > 150,
        "{} commanded cycles",
        commanded.len()
    );
    let last = statuses.iter().max_by_key(|s| s.cycle).unwrap();
    assert_eq!(last.deadline_misses, 0);
    let worst = commanded
        .iter()
        .map(|s| s.cycle_latency_s)
        .fold(0.0, f64::max);
    // Within the decision lead (50 ms): the commands reached the vehicles before their ticks.
    assert!(
        worst < 0.05,
        "a cycle took {worst} s from its decision instant"
    );
    // Decisions on the clock: one per 0.1 s cycle, numbered by the grid.
    assert!(statuses.windows(2).all(|w| w[1].cycle > w[0].cycle));

    let mut replay = Proc::start(
        &dir,
        "replay",
        domain,
        &["replay", rec_arg, "--policy", policy],
    );
    replay.expect_success(Duration::from_secs(120), "replay failed");
    let out = replay.stdout();
    assert!(out.contains("recorded commands reproduced"), "{out}");
}
