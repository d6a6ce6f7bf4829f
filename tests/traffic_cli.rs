//! `crossway traffic` end to end: the per-flow table, capacities, JSON figures, a replayable
//! trace, the figures, and clear errors on bad input.

mod cli_common;
use cli_common::{crossway, temp_dir};

use serde_json::Value;

#[test]
fn table_json_trace_and_plots() {
    let dir = temp_dir("traffic-cli");
    let json = dir.join("f.json");
    let trace = dir.join("run.jsonl");
    let plots = dir.join("plots");
    let out = crossway(&[
        "traffic",
        "--controller",
        "fcfs",
        "--controller",
        "cruise",
        "--flow",
        "600,1200",
        "--warmup-s",
        "20",
        "--window-s",
        "120",
        "--json",
        json.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "--plot",
        plots.to_str().unwrap(),
        "--threads",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "Q = 600 veh/h",
        "Q = 1200 veh/h",
        "delay mean (s)",
        "capacity (veh/h)",
    ] {
        assert!(table.contains(needle), "{needle}: {table}");
    }
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        let n = |k: &str| r[k].as_u64().unwrap();
        assert_eq!(n("arrivals"), n("served") + n("unserved") + n("collided"));
    }
    // fcfs never collides; cruise (everyone at full speed, no coordination) does.
    let fcfs: Vec<&Value> = runs.iter().filter(|r| r["controller"] == "fcfs").collect();
    assert!(fcfs
        .iter()
        .all(|r| r["collisions"] == 0 && r["unserved"] == 0));
    assert!(runs
        .iter()
        .any(|r| r["controller"] == "cruise" && r["collisions"].as_u64() > Some(0)));
    // Cruise fails at the lowest flow: no capacity; fcfs never failed: not reached (null).
    assert!(doc["capacity_vph"]["cruise"].is_null() && doc["capacity_vph"]["fcfs"].is_null());
    let text = std::fs::read_to_string(dir.join("run.fcfs.600.jsonl")).unwrap();
    assert!(text.starts_with("{\"type\":\"run\"") && text.contains("\"keys\":["));
    assert!(plots.join("throughput-delay.png").is_file());
    assert!(
        plots.join("time-space-fcfs-600.png").is_file()
            || plots.join("time-space-fcfs-1200.png").is_file()
    );
}

#[test]
fn bad_input_is_a_clear_error() {
    for (args, needle) in [
        (
            vec!["traffic", "--controller", "nope", "--flow", "600"],
            "unknown controller",
        ),
        (
            vec!["traffic", "--controller", "fcfs", "--flow=-5"],
            "total flow",
        ),
        (
            vec![
                "traffic",
                "--controller",
                "fcfs",
                "--flow",
                "600",
                "--plot",
                "/tmp",
                "--diagram",
                "fcfs@700",
            ],
            "not a flow",
        ),
    ] {
        let out = crossway(&args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{needle}: {err}");
    }
}
