//! `crossway replay`: the committed demo recording is the first regression test. Its vehicle
//! states go through the coordinator's intake, registry and cycle code again, on the
//! recorded clock, and every recorded command must come out again (budget-cut VICS solves
//! excepted, and counted). No DDS: runs anywhere.

use std::process::Command;

fn replay(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_crossway"))
        .arg("replay")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The number before `marker` on the line that contains it.
fn count_before(text: &str, line_start: &str, marker: &str) -> usize {
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with(line_start))
        .unwrap_or_else(|| panic!("no line {line_start:?} in:\n{text}"));
    let head = line.split(marker).next().unwrap_or_default();
    head.split_whitespace()
        .last()
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no count in {line:?}"))
}

#[test]
fn the_demo_recording_replays_to_the_recorded_commands() {
    // Recorded when the default chain's policy was the eight-slot one: a replay is given
    // what its recording was made with.
    let (ok, stdout, stderr) =
        replay(&["recordings/demo.mcap", "--policy", "policies/ma-ppo.json"]);
    assert!(ok, "replay failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("differences: 0"), "{stdout}");
    assert!(stdout.contains("recorded commands reproduced"), "{stdout}");
    // Nearly every command is reproduced exactly; the excepted ones are few and all from
    // the recording's budget-cut VICS solves (and the vehicles they concerned): how many
    // depends on the load of the host that recorded (2.4% on the loaded 2-core box).
    let recorded = count_before(&stdout, "commands:", " recorded");
    let reproduced = count_before(&stdout, "reproduced:", " of ");
    assert!(recorded > 2000, "{stdout}");
    assert!(
        reproduced * 100 >= recorded * 97,
        "{reproduced} of {recorded}:\n{stdout}"
    );
    // Recorded after the output clamp: nothing outside [-5, 5] m/s^2.
    assert!(!stdout.contains("outside [-5, 5]"), "{stdout}");
}

#[test]
fn a_different_controller_is_caught() {
    // The same recording through a chain it was not made with must not pass.
    let (ok, stdout, stderr) = replay(&[
        "recordings/demo.mcap",
        "--policy",
        "policies/ma-ppo.json",
        "--chain",
        "fcfs,brake",
        "--list",
        "2",
    ]);
    assert!(!ok, "a replay with another chain passed:\n{stdout}");
    assert!(stderr.contains("commands not reproduced"), "{stderr}");
    assert!(stdout.contains("controller policy -> fcfs"), "{stdout}");
}

#[test]
fn a_file_that_is_not_mcap_is_a_clear_error() {
    let path = std::env::temp_dir().join(format!("not-mcap-{}.mcap", std::process::id()));
    std::fs::write(&path, b"hello").unwrap();
    let (ok, _, stderr) = replay(&[path.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.contains("not an MCAP recording"), "{stderr}");
    let _ = std::fs::remove_file(&path);
}
