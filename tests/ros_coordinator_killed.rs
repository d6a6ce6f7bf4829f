//! A coordinator SIGKILLed mid-episode: the vehicles miss their deadlines, hold the last
//! command for 0.3 s, then brake at 5 m/s^2 on their own and stop before the box (those
//! that still had room), and the vehicles node still finishes its episode and exits 0.

mod ros_common;

use std::time::Duration;

use crossway::scenario::params::{APPROACH_M, VEHICLE_LENGTH_M};
use ros_common::*;

#[test]
#[ignore = "needs a private network namespace: see README"]
fn vehicles_brake_and_stop_before_the_box_when_the_coordinator_dies() {
    require_private_netns("ros_coordinator_killed");
    let dir = scratch("killed");
    let trace = dir.join("trace.jsonl");
    let json = dir.join("episodes.jsonl");
    let domain = 32;
    let serve = Proc::start(&dir, "serve", domain, &["serve", "--chain", "fcfs,brake"]);
    let mut vehicles = Proc::start(
        &dir,
        "vehicles",
        domain,
        &[
            "vehicles",
            "--first-seed",
            "5",
            "--episodes",
            "1",
            "--max-steps",
            "120",
            "--trace",
            trace.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ],
    );
    // Kill the coordinator two steps into the episode, while most vehicles still have room
    // to stop before the box (real-time ticks, so the 0.3 s silence is three ticks).
    wait_for(
        "the episode to run 2 steps",
        Duration::from_secs(60),
        || {
            let n = std::fs::read_to_string(&trace)
                .map(|t| t.lines().count())
                .unwrap_or(0);
            (n >= 3).then_some(())
        },
    );
    serve.signal(libc::SIGKILL);
    let st = vehicles.wait_timeout(Duration::from_secs(60));
    assert!(
        st.is_some_and(|s| s.success()),
        "vehicles: {st:?}\n{}",
        vehicles.stderr()
    );
    let steps: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let first_miss = steps
        .iter()
        .position(|s| s["missed"].as_bool() == Some(true))
        .expect("the vehicles noticed the coordinator is gone");
    let before = &steps[first_miss - 1];
    let last = steps.last().unwrap();
    let result: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(&json)
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert!(result["deadline_misses"].as_u64().unwrap() > 0);
    let mut checked = 0;
    for slot in 0..before["s_m"].as_array().unwrap().len() {
        if before["in_scene"][slot].as_bool() != Some(true) {
            continue;
        }
        // Where the vehicle started braking on its own: from then on every applied command
        // is -5 m/s^2. Judge it from its state at that moment, whatever the wall-clock
        // jitter between the kill and the 0.3 s silence timeout was.
        let accel = |j: usize| steps[j]["accel_mps2"][slot].as_f64().unwrap_or(f64::NAN);
        let Some(brake_from) = (first_miss..steps.len()).find(|&j| {
            (j..steps.len())
                .all(|k| steps[k]["in_scene"][slot].as_bool() != Some(true) || accel(k) == -5.0)
        }) else {
            continue;
        };
        let at = &steps[brake_from - 1];
        if at["in_scene"][slot].as_bool() != Some(true) {
            continue;
        }
        let s = at["s_m"][slot].as_f64().unwrap();
        let v = at["speed_mps"][slot].as_f64().unwrap();
        let room_m = APPROACH_M - (s + VEHICLE_LENGTH_M / 2.0);
        // Braking distance at 5 m/s^2 plus a margin for the position noise.
        let needed_m = v * v / 10.0 + 0.5;
        if room_m <= needed_m {
            continue;
        }
        checked += 1;
        let s_end = last["s_m"][slot].as_f64().unwrap();
        let v_end = last["speed_mps"][slot].as_f64().unwrap();
        assert_eq!(
            last["in_scene"][slot].as_bool(),
            Some(true),
            "slot {slot} left"
        );
        assert!(v_end < 1e-9, "slot {slot} still moving at {v_end} m/s");
        assert!(
            s_end + VEHICLE_LENGTH_M / 2.0 < APPROACH_M,
            "slot {slot} stopped inside the box (s = {s_end}, braking from s = {s}, v = {v})"
        );
    }
    assert!(
        checked >= 2,
        "too few vehicles had room to stop ({checked})"
    );
}
