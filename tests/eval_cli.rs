//! `crossway eval` end to end: the table, the JSON figures, determinism across thread
//! counts, explicit scenarios, and clear errors on bad input.

mod cli_common;
use cli_common::{crossway, temp_dir};

use serde_json::Value;

fn json_of(path: &std::path::Path) -> Vec<Value> {
    serde_json::from_str::<Value>(&std::fs::read_to_string(path).unwrap())
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn side_by_side_table_and_json_figures() {
    let dir = temp_dir("eval-json");
    let json = dir.join("figures.json");
    let out = crossway(&[
        "eval",
        "--controller",
        "fcfs",
        "--controller",
        "cruise",
        "--episodes",
        "40",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8(out.stdout).unwrap();
    // The default set is the test set (seeds from 2000000), not the validation set that
    // training looks at (from 1000000).
    assert!(
        table.contains("seeds 2000000..2000040 (40 episodes)"),
        "{table}"
    );
    let header = table.lines().nth(1).unwrap();
    assert!(
        header.contains("fcfs") && header.contains("cruise"),
        "{table}"
    );
    for row in [
        "success rate",
        "collisions",
        "timeouts",
        "average episode length",
        "average free-flow bound",
        "length / free-flow bound",
        "compute time p99",
    ] {
        assert!(table.contains(row), "missing {row}: {table}");
    }
    let reports = json_of(&json);
    assert_eq!(reports.len(), 2);
    for key in [
        "controller",
        "episodes",
        "successes",
        "collisions",
        "timeouts",
        "mean_episode_length",
        "mean_free_flow_bound",
        "length_over_bound",
    ] {
        assert!(reports[0].get(key).is_some(), "missing key {key}");
    }
    for key in ["mean", "variance", "p50", "p99", "max"] {
        assert!(
            reports[0]["compute_s"][key].is_f64(),
            "missing compute_s.{key}"
        );
    }
    let (fcfs, cruise) = (&reports[0], &reports[1]);
    assert_eq!(fcfs["controller"], "fcfs");
    assert_eq!(fcfs["successes"], 40);
    assert!(fcfs["length_over_bound"].as_f64().unwrap() >= 0.9);
    assert_eq!(cruise["controller"], "cruise");
    assert!(
        cruise["collisions"].as_u64().unwrap() > 0,
        "uncoordinated traffic collides"
    );
    let total = |r: &Value, k| r[k].as_u64().unwrap();
    assert_eq!(
        total(cruise, "successes") + total(cruise, "collisions") + total(cruise, "timeouts"),
        40
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn figures_do_not_depend_on_the_thread_count() {
    let dir = temp_dir("eval-threads");
    let mut figures = Vec::new();
    for threads in ["1", "2", "3"] {
        let json = dir.join(format!("t{threads}.json"));
        let out = crossway(&[
            "eval",
            "--controller",
            "fcfs",
            "--episodes",
            "12",
            "--first-seed",
            "77",
            "--noise",
            "0.0666",
            "--threads",
            threads,
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut r = json_of(&json).remove(0);
        r.as_object_mut().unwrap().remove("compute_s");
        figures.push(r);
    }
    assert_eq!(figures[0], figures[1]);
    assert_eq!(figures[0], figures[2]);
    assert_eq!(figures[0]["noise_c1"], 0.0666);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn explicit_scenarios_are_evaluated() {
    let dir = temp_dir("eval-scenarios");
    let file = dir.join("s.jsonl");
    std::fs::write(
        &file,
        concat!(
            r#"{"seed":5,"vehicles":[{"slot":0,"route":"DU","s":30.0,"v":7.0},{"slot":1,"route":"LR","s":30.0,"v":7.0}]}"#,
            "\n\n",
            r#"{"seed":6,"vehicles":[{"slot":0,"route":"UL","s":10.0,"v":0.0}]}"#,
            "\n"
        ),
    )
    .unwrap();
    let json = dir.join("f.json");
    let out = crossway(&[
        "eval",
        "--controller",
        "fcfs",
        "--controller",
        "cruise",
        "--scenarios",
        file.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json_of(&json);
    assert_eq!(r[0]["episodes"], 2);
    assert_eq!(r[0]["successes"], 2);
    // Full speed at the same distance: the two cruisers meet in the box.
    assert_eq!(r[1]["collisions"], 1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_gives_clear_errors() {
    let out = crossway(&["eval", "--controller", "nosuch", "--episodes", "1"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown controller \"nosuch\"") && err.contains("fcfs"),
        "{err}"
    );
    let dir = temp_dir("eval-bad");
    let file = dir.join("bad.jsonl");
    std::fs::write(&file, "{\"seed\":1}\n").unwrap();
    let out = crossway(&[
        "eval",
        "--controller",
        "fcfs",
        "--scenarios",
        file.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.jsonl:1"), "{err}");
    let out = crossway(&["eval", "--controller", "fcfs", "--noise", "-1"]);
    assert!(!out.status.success());
    let out = crossway(&[
        "eval",
        "--controller",
        "fcfs",
        "--scenarios",
        "/nonexistent/x.jsonl",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read scenarios file"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn failures_by_lane_order() {
    // cruise crashes every episode, fcfs none: every configuration row shows all of its
    // episodes failed for cruise and none for fcfs.
    let out = crossway(&[
        "eval",
        "--controller",
        "fcfs",
        "--controller",
        "cruise",
        "--episodes",
        "30",
        "--by-lane-order",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let start = text
        .lines()
        .position(|l| l.starts_with("lane order (front>back)"))
        .unwrap_or_else(|| panic!("no lane-order table: {text}"));
    let rows: Vec<&str> = text.lines().skip(start + 1).collect();
    assert!(!rows.is_empty(), "{text}");
    let mut total = 0;
    for row in rows {
        let cols: Vec<&str> = row.split_whitespace().collect();
        // Four lanes, then episodes, fcfs failures, cruise failures.
        assert_eq!(cols.len(), 7, "{row}");
        let episodes: usize = cols[4].parse().unwrap();
        assert_eq!(cols[5], "0", "{row}");
        assert_eq!(cols[6].parse::<usize>().unwrap(), episodes, "{row}");
        total += episodes;
    }
    assert_eq!(total, 30);
}
