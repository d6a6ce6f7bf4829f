//! The safety supervisor in `crossway serve`, over real DDS: the chain's only controller is
//! `cruise` (everyone to 10 m/s, no coordination), which crashes this paper episode when
//! run bare offline. Behind the coordinator's supervisor (on by default) the episode ends
//! without a collision, the supervisor's replacements are published in every status (with
//! the vehicles' ids) and recorded, and no command outside [-5, 5] m/s^2 goes out.

mod ros_common;

use std::time::Duration;

use crossway::control::cruise::Cruise;
use crossway::eval::run_episode;
use crossway::record::read::read_recording_file;
use crossway::ros::cdr;
use crossway::ros::msgs::{AccelerationCommand, CoordinatorStatus, RosMessage};
use crossway::scenario::{EpisodeSpec, WorldParams};
use ros_common::*;

/// A paper episode that bare `cruise` ends in a collision.
const SEED: u64 = 1_000_000;

#[test]
#[ignore = "needs a private network namespace: see README"]
fn the_supervisor_in_serve_replaces_unsafe_commands_and_publishes_it() {
    require_private_netns("ros_supervisor");
    // Offline, unsupervised: the episode crashes (else this test would prove nothing).
    let bare = run_episode(
        &mut Cruise,
        &EpisodeSpec::generate(SEED),
        &WorldParams::default(),
        None,
    )
    .unwrap();
    assert_eq!(bare.outcome.name(), "collision", "{bare:?}");

    let dir = scratch("supervisor");
    let rec = dir.join("session.mcap");
    let json = dir.join("episodes.jsonl");
    let domain = 38;
    let mut serve = Proc::start(
        &dir,
        "serve",
        domain,
        &[
            "serve",
            "--chain",
            "cruise,brake",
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
            &SEED.to_string(),
            "--episodes",
            "1",
            "--json",
            json.to_str().unwrap(),
        ],
    );
    vehicles.expect_success(Duration::from_secs(25), "vehicles did not finish");
    serve.interrupt_and_expect_clean_stop();

    let line: serde_json::Value =
        serde_json::from_str(std::fs::read_to_string(&json).unwrap().trim()).unwrap();
    assert_eq!(line["outcome"].as_str(), Some("success"), "{line}");

    let recording = read_recording_file(&rec).unwrap();
    let statuses: Vec<CoordinatorStatus> = recording
        .messages
        .iter()
        .filter(|m| m.schema_name == CoordinatorStatus::type_name())
        .map(|m| CoordinatorStatus::decode_compatible(&m.data).unwrap())
        .filter(|s| s.vehicles > 0)
        .collect();
    assert!(
        statuses.len() > 20,
        "{} cycles with vehicles",
        statuses.len()
    );
    let mut replaced = 0;
    for s in &statuses {
        assert_eq!(s.supervised_vehicles, s.vehicles, "{s:?}");
        assert!(s.supervisor_compute_s.is_finite(), "{s:?}");
        assert_eq!(
            s.replaced_ids().count(),
            s.supervisor_replaced as usize,
            "{s:?}"
        );
        replaced += s.supervisor_replaced;
    }
    assert!(
        replaced > 0,
        "the supervisor never replaced a cruise command"
    );
    let commands: Vec<AccelerationCommand> = recording
        .messages
        .iter()
        .filter(|m| m.schema_name == AccelerationCommand::type_name())
        .map(|m| cdr::decode(&m.data).unwrap())
        .collect();
    assert!(!commands.is_empty());
    for c in &commands {
        assert!(c.acceleration.abs() <= 5.0, "{c:?}");
    }
    // Some command differs from cruise's (5 m/s^2 below 10 m/s): the supervisor's.
    assert!(
        commands.iter().any(|c| c.acceleration < 0.0),
        "no braking command went out"
    );
    eprintln!(
        "{} cycles, {replaced} commands replaced, supervisor compute p50 {:.1} us",
        statuses.len(),
        {
            let mut t: Vec<f64> = statuses.iter().map(|s| s.supervisor_compute_s).collect();
            t.sort_by(f64::total_cmp);
            t[t.len() / 2] * 1e6
        }
    );
}
