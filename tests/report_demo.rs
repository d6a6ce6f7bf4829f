//! `crossway demo` end to end: coordinator and vehicles as separate processes
//! over real DDS, a finished recording, and its report.
//!
//! Opens DDS sockets (in the children): run it only inside a private network namespace:
//! `unshare -n sh -c 'ip link set lo up; ip link set lo multicast on;
//!  ip route add 224.0.0.0/4 dev lo; exec cargo test --release --test report_demo -- --include-ignored'`
//! Outside one the DDS tests fail; they are ignored unless asked for.

use std::process::Command;

/// DDS domains of the two tests, which run in parallel and must not see each other.
const DEMO_DOMAIN: &str = "41";
const KILL_DOMAIN: &str = "42";

/// Whether loopback is the only interface of this network namespace.
fn only_loopback() -> bool {
    std::fs::read_to_string("/proc/self/net/dev")
        .is_ok_and(|t| t.lines().skip(2).all(|l| l.trim_start().starts_with("lo:")))
}

/// A `--policy` that does not exist is an error before any process starts (no DDS).
#[test]
fn demo_refuses_a_missing_policy_file_before_starting_anything() {
    let dir = std::env::temp_dir().join(format!("crossway-demo-nopol-{}", std::process::id()));
    let record = dir.join("never.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_crossway"))
        .args(["demo", "--policy", "/nonexistent/traffic.json", "--record"])
        .arg(&record)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("policy file /nonexistent/traffic.json not found"),
        "{stderr}"
    );
    assert!(!record.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[ignore = "needs a private network namespace: see README"]
fn demo_runs_episodes_records_and_reports() {
    assert!(
        only_loopback(),
        "opens DDS sockets: run only inside a private network namespace (see file header)"
    );
    let dir = std::env::temp_dir().join(format!("crossway-demo-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("demo.mcap");
    let json = dir.join("demo.json");
    let out = Command::new(env!("CARGO_BIN_EXE_crossway"))
        .args(["demo", "--episodes", "2", "--first-seed", "1000000"])
        .env("ROS_DOMAIN_ID", DEMO_DOMAIN)
        .arg("--record")
        .arg(&record)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "demo failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("Crossway latency report"), "{stdout}");
    assert!(stdout.contains("complete recording"), "{stdout}");
    assert!(stdout.contains(&record.display().to_string()));

    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["episodes"]["count"], 2, "{v}");
    assert!(v["recording"]["truncated"].is_null(), "{v}");
    assert!(v["cycles"].as_u64().unwrap() > 0);
    assert!(v["commands"].as_u64().unwrap() > 0);
    assert!(v["vehicle_states"].as_u64().unwrap() > 0);
    assert!(v["cycle_latency_s"]["p99"].is_f64());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A coordinator SIGKILLed while recording leaves a file the report still reads:
/// every chunk flushed before the kill (about one second each), marked truncated.
#[test]
#[ignore = "needs a private network namespace: see README"]
fn report_of_a_sigkilled_coordinators_recording() {
    assert!(
        only_loopback(),
        "opens DDS sockets: run only inside a private network namespace (see file header)"
    );
    let dir = std::env::temp_dir().join(format!("crossway-kill-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("killed.mcap");
    let exe = env!("CARGO_BIN_EXE_crossway");
    let mut serve = Command::new(exe)
        .args(["serve", "--discovery", "localhost", "--record"])
        .env("ROS_DOMAIN_ID", KILL_DOMAIN)
        .arg(&record)
        .spawn()
        .unwrap();
    let mut vehicles = Command::new(exe)
        .args(["vehicles", "--discovery", "localhost", "--episodes", "3"])
        .env("ROS_DOMAIN_ID", KILL_DOMAIN)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until some chunks are on disk (the recorder flushes about every second).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::fs::metadata(&record).map(|m| m.len()).unwrap_or(0) < 20_000 {
        assert!(
            std::time::Instant::now() < deadline,
            "recording does not grow"
        );
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    serve.kill().unwrap(); // SIGKILL: no chance to finish the file
    serve.wait().unwrap();
    let _ = vehicles.kill();
    let _ = vehicles.wait();

    let json = dir.join("killed.json");
    let out = Command::new(exe)
        .arg("report")
        .arg(&record)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("TRUNCATED"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["recording"]["has_summary"], false);
    assert!(v["cycles"].as_u64().unwrap() > 0, "{v}");
    assert!(v["vehicle_states"].as_u64().unwrap() > 0, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}
