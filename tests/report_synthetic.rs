//! The latency report of recordings written here with the Recorder, with
//! known numbers: the statistics must come out as computed by hand. Also a
//! truncated file (copied before the recorder finished, as a SIGKILL leaves
//! it) and the `crossway report` command on such files.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use crossway::record::read::read_recording_file;
use crossway::record::{ChannelHandle, ChannelSpec, Recorder, RecorderOptions};
use crossway::report::{report_file, text, LatencyReport};
use crossway::ros::msgs::*;
use crossway::ros::{qos, topics};

const T0_NS: i64 = 1_700_000_000_000_000_000;
const CYCLE_NS: i64 = 100_000_000;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crossway-report-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn stamp(ns: i64) -> Time {
    Time::from_nanos(ns)
}

struct Channels {
    state: ChannelHandle,
    cmd: ChannelHandle,
    status: ChannelHandle,
    episode: ChannelHandle,
    rejected: ChannelHandle,
}

fn open(path: &Path) -> (Recorder, Channels) {
    // No timed flush: chunks close only when the test asks.
    let rec = Recorder::open(
        path,
        RecorderOptions {
            chunk_interval: Duration::from_secs(3600),
            ..Default::default()
        },
    )
    .unwrap();
    let add = |spec: ChannelSpec| rec.add_channel(spec).unwrap();
    let ch = Channels {
        state: add(ChannelSpec::for_message::<VehicleState>(
            "/crossway/vehicle/v1/state",
            &[qos::state_publisher_qos()],
        )
        .unwrap()),
        cmd: add(ChannelSpec::for_message::<AccelerationCommand>(
            "/crossway/vehicle/v1/accel_cmd",
            &[qos::command_qos()],
        )
        .unwrap()),
        status: add(ChannelSpec::for_message::<CoordinatorStatus>(
            topics::STATUS_TOPIC,
            &[qos::status_qos()],
        )
        .unwrap()),
        episode: add(ChannelSpec::for_message::<EpisodeEvent>(
            topics::EPISODE_TOPIC,
            &[qos::episode_qos()],
        )
        .unwrap()),
        rejected: add(ChannelSpec::for_message::<RejectedInput>(
            topics::REJECTED_TOPIC,
            &[qos::episode_qos()],
        )
        .unwrap()),
    };
    (rec, ch)
}

/// Cycle `i` (1-based) of the synthetic run:
/// - 1..=80: the policy decides; policy i*1e-4 s, shadow VICS i*1e-2 s;
/// - 81..=85: fallback to VICS ("scene does not fit"), policy NaN, VICS i*1e-2 s;
/// - 86..=90: fallback to brake ("vics over budget"), policy NaN, VICS 0.2 s;
/// - 91..=100: idle (no vehicles), figures that must not count (latency 9 s, policy 1 s);
///
/// latency i*1e-5 s; two commands per active cycle with state age (i % 10 + 1) ms;
/// cumulative deadline misses i / 30 (3 at the end), rejected inputs 7 from cycle 50 on.
fn write_cycle(rec: &Recorder, ch: &Channels, i: u32) {
    let t = T0_NS + i64::from(i) * CYCLE_NS;
    let active = i <= 90;
    let (controller, reason, policy, vics) = match i {
        1..=80 => ("policy", "", f64::from(i) * 1e-4, f64::from(i) * 1e-2),
        81..=85 => ("vics", "scene does not fit", f64::NAN, f64::from(i) * 1e-2),
        86..=90 => ("brake", "vics over budget", f64::NAN, 0.2),
        _ => ("policy", "", 1.0, f64::NAN),
    };
    let state = VehicleState {
        header: Header::intersection(stamp(t)),
        vehicle_id: "v1".into(),
        route: "DL".into(),
        x: 1.0,
        y: -20.0 + f64::from(i) * 0.1,
        speed: 8.0,
    };
    rec.record_message(ch.state, t as u64 + 1000, t as u64, &state)
        .unwrap();
    if active {
        let age_ns = i64::from(i % 10 + 1) * 1_000_000;
        for _ in 0..2 {
            let cmd = AccelerationCommand {
                header: Header::intersection(stamp(t + age_ns)),
                vehicle_id: "v1".into(),
                acceleration: 1.0,
                state_stamp: stamp(t),
                cycle: u64::from(i),
                source: controller.into(),
            };
            rec.record_message(ch.cmd, (t + age_ns) as u64, (t + age_ns) as u64, &cmd)
                .unwrap();
        }
    }
    // The supervisor replaces v1's command every tenth cycle.
    let replaced = active && i.is_multiple_of(10);
    let status = CoordinatorStatus {
        header: Header::intersection(stamp(t + 5_000_000)),
        cycle: u64::from(i),
        vehicles: if active { 2 } else { 0 },
        controller: controller.into(),
        fallback_reason: reason.into(),
        policy_compute_s: policy,
        vics_compute_s: vics,
        cycle_latency_s: if active { f64::from(i) * 1e-5 } else { 9.0 },
        deadline_misses: i.min(90) / 30,
        rejected_inputs: if i >= 50 { 7 } else { 0 },
        clamped_commands: 0,
        supervised_vehicles: if active { 2 } else { 0 },
        supervisor_replaced: u32::from(replaced),
        supervisor_unsafe: 0,
        supervisor_compute_s: if active {
            f64::from(i) * 1e-6
        } else {
            f64::NAN
        },
        supervisor_replaced_ids: if replaced { "v1".into() } else { String::new() },
    };
    rec.record_message(ch.status, (t + 5_000_000) as u64, t as u64, &status)
        .unwrap();
}

fn episode(index: u64, outcome: &str, length_steps: u32, misses: u32) -> EpisodeEvent {
    EpisodeEvent {
        header: Header::intersection(stamp(T0_NS + index as i64)),
        episode_index: index,
        seed: 100 + index,
        outcome: outcome.into(),
        length_steps,
        reward: -f64::from(length_steps),
        deadline_misses: misses,
    }
}

/// Writes the whole synthetic run; returns the recorder still open.
fn write_run(path: &Path) -> (Recorder, Channels) {
    let (rec, ch) = open(path);
    for i in 1..=100 {
        write_cycle(&rec, &ch, i);
    }
    for (k, reason) in ["off_route"; 5]
        .into_iter()
        .chain(["non_finite"; 2])
        .enumerate()
    {
        let r = RejectedInput {
            header: Header::intersection(stamp(T0_NS + k as i64)),
            vehicle_id: "v1".into(),
            topic: "/crossway/vehicle/v1/state".into(),
            reason: reason.into(),
        };
        rec.record_message(ch.rejected, T0_NS as u64, T0_NS as u64, &r)
            .unwrap();
    }
    let events = [
        episode(0, "success", 50, 0),
        episode(1, "success", 70, 2),
        episode(2, "collision", 20, 1),
        episode(3, "timeout", 600, 0),
        episode(0, "success", 50, 0), // re-delivered: counted once
    ];
    for e in &events {
        rec.record_message(ch.episode, T0_NS as u64, T0_NS as u64, e)
            .unwrap();
    }
    // One damaged status message: skipped and counted, not fatal.
    rec.record(
        ch.status,
        T0_NS as u64,
        T0_NS as u64,
        vec![0, 1, 0, 0, 0xff],
    )
    .unwrap();
    (rec, ch)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-12)
}

fn assert_close(what: &str, got: f64, want: f64) {
    assert!(close(got, want), "{what}: got {got}, want {want}");
}

#[test]
fn known_recording_gives_known_statistics() {
    let path = tmp("known.mcap");
    let (rec, _) = write_run(&path);
    rec.finish().unwrap();
    let r = report_file(&path).unwrap();

    assert!(r.recording.truncated.is_none() && r.recording.has_summary);
    assert_eq!(r.recording.undecodable.get("/crossway/status"), Some(&1));
    assert_eq!(r.cycles, 100);
    assert_eq!(r.cycles_with_vehicles, 90);
    assert_eq!(r.commands, 180);
    assert_eq!(r.vehicle_states, 100);

    // Policy: i*1e-4 for i = 1..=80.
    let p = r.policy_compute_s;
    assert_eq!(p.n, 80);
    assert_close("policy mean", p.mean, 40.5e-4);
    assert_close(
        "policy variance",
        p.variance,
        (80.0 * 80.0 - 1.0) / 12.0 * 1e-8,
    );
    assert_close("policy p50", p.p50, 40e-4); // rank 40 of 80
    assert_close("policy p99", p.p99, 80e-4); // rank 80 of 80
    assert_close("policy max", p.max, 80e-4);

    // VICS: i*1e-2 for i = 1..=85 and five times 0.2.
    let v = r.vics_compute_s;
    assert_eq!(v.n, 90);
    assert_close(
        "vics mean",
        v.mean,
        (0.01 * 85.0 * 86.0 / 2.0 + 5.0 * 0.2) / 90.0,
    );
    // Sorted: 0.01..0.19 (ranks 1-19), 0.20 six times (20-25), then 0.21, 0.22, ...
    assert_close("vics p50", v.p50, 0.40); // rank 45
    assert_close("vics p99", v.p99, 0.85); // rank 90
    assert_close("vics max", v.max, 0.85);

    // Same states: cycles 1..=80, VICS exactly 100 times the policy.
    let s = &r.same_states;
    assert_eq!(s.cycles, 80);
    assert_close("same vics mean", s.vics_compute_s.mean, 0.405);
    for (what, q) in [
        ("mean", s.vics_over_policy.mean),
        ("p50", s.vics_over_policy.p50),
        ("p99", s.vics_over_policy.p99),
        ("max", s.vics_over_policy.max),
    ] {
        assert_close(what, q, 100.0);
    }
    assert_close("variance ratio", s.vics_over_policy.variance, 1e4);

    // Latency: i*1e-5 for i = 1..=90; the idle cycles' 9 s must not count.
    let l = r.cycle_latency_s;
    assert_eq!(l.n, 90);
    assert_close("latency mean", l.mean, 45.5e-5);
    assert_close("latency p50", l.p50, 45e-5);
    assert_close("latency p99", l.p99, 90e-5);
    assert_close("latency max", l.max, 90e-5);

    // State age: 1..=10 ms, 18 commands each.
    let a = r.state_age_s;
    assert_eq!(a.n, 180);
    assert_close("age mean", a.mean, 5.5e-3);
    assert_close("age p50", a.p50, 5e-3); // rank 90 of 180
    assert_close("age p99", a.p99, 10e-3); // rank 179
    assert_close("age max", a.max, 10e-3);

    assert_eq!(r.controllers["policy"], 80);
    assert_eq!(r.controllers["vics"], 5);
    assert_eq!(r.controllers["brake"], 5);
    assert_eq!(r.fallbacks.cycles, 10);
    assert_eq!(r.fallbacks.by_reason["scene does not fit"], 5);
    assert_eq!(r.fallbacks.by_reason["vics over budget"], 5);
    assert_eq!(r.fallbacks.by_controller["vics"], 5);

    assert_eq!(r.deadline_misses.coordinator_cumulative, 3);
    assert_eq!(r.deadline_misses.vehicle_stale_steps, 3);
    let per: Vec<_> = r
        .deadline_misses
        .per_episode
        .iter()
        .map(|e| (e.episode_index, e.deadline_misses))
        .collect();
    assert_eq!(per, [(0, 0), (1, 2), (2, 1), (3, 0)]);

    assert_eq!(r.rejected.total, 7);
    assert_eq!(r.rejected.by_reason["off_route"], 5);
    assert_eq!(r.rejected.by_reason["non_finite"], 2);
    assert_eq!(r.rejected.coordinator_cumulative, 7);

    let e = &r.episodes;
    assert_eq!(
        (e.count, e.successes, e.collisions, e.timeouts, e.other),
        (4, 2, 1, 1, 0)
    );
    assert_close("mean length of successes", e.mean_length, 60.0);
    assert_close("mean length of all", e.mean_length_all, 185.0);

    let sup = &r.supervisor;
    assert_eq!((sup.cycles, sup.unsupervised_cycles), (90, 0));
    assert_eq!((sup.replaced, sup.cycles_with_intervention), (9, 9));
    assert_eq!(sup.top_vehicles, vec![("v1".to_string(), 9)]);
    assert_close("supervisor p50", sup.compute_s.p50, 45e-6); // rank 45 of 90
    assert_close("supervisor max", sup.compute_s.max, 90e-6);

    let t = text::render(&r);
    assert!(t.contains("9 commands replaced in 9 cycles"), "{t}");
    assert!(t.contains("complete recording"), "{t}");
    assert!(t.contains("100x"), "ratio column missing:\n{t}");
    assert!(
        t.contains("4 seen: success 2, collision 1, timeout 1"),
        "{t}"
    );
}

#[test]
fn truncated_recording_reports_what_it_holds_and_says_so() {
    let path = tmp("cut.mcap");
    let (rec, ch) = open(&path);
    for i in 1..=40 {
        write_cycle(&rec, &ch, i);
    }
    rec.record_message(ch.episode, 1, 1, &episode(0, "success", 50, 0))
        .unwrap();
    rec.flush().unwrap();
    for i in 41..=60 {
        write_cycle(&rec, &ch, i);
    }
    // The file as a SIGKILL would leave it now: the last chunk never closed.
    let cut = tmp("cut-copy.mcap");
    std::fs::copy(&path, &cut).unwrap();

    let r = report_file(&cut).unwrap();
    assert!(r.recording.truncated.is_some());
    assert!(!r.recording.has_summary);
    assert_eq!(r.cycles, 40);
    assert_eq!(r.policy_compute_s.n, 40);
    assert_close("max policy of flushed part", r.policy_compute_s.max, 40e-4);
    assert_eq!(r.episodes.count, 1);
    assert!(text::render(&r).contains("TRUNCATED"));

    // Garbage after the flushed part (a torn write) changes nothing.
    let mut bytes = std::fs::read(&cut).unwrap();
    bytes.extend_from_slice(&[0x05, 0xff, 0xff, 0xff, 0x7f, 1, 2, 3]);
    let torn = tmp("torn.mcap");
    std::fs::write(&torn, &bytes).unwrap();
    let r2 = report_file(&torn).unwrap();
    assert!(r2.recording.truncated.is_some());
    assert_eq!(r2.cycles, 40);

    // Finished, the same recorder gives the whole run.
    rec.finish().unwrap();
    let full = report_file(&path).unwrap();
    assert!(full.recording.truncated.is_none());
    assert_eq!(full.cycles, 60);
    assert_eq!(
        read_recording_file(&path).unwrap().messages.len(),
        60 * 2 + 60 * 2 + 1
    );
}

#[test]
fn report_command_prints_and_writes_json() {
    let path = tmp("cli.mcap");
    let (rec, _) = write_run(&path);
    rec.finish().unwrap();
    let json = tmp("cli.json");
    let figures = tmp("figures");
    let out = Command::new(env!("CARGO_BIN_EXE_crossway"))
        .arg("report")
        .arg(&path)
        .arg("--json")
        .arg(&json)
        .arg("--plot")
        .arg(&figures)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("Crossway latency report"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in [
        "cycles",
        "policy_compute_s",
        "vics_compute_s",
        "cycle_latency_s",
        "deadline_misses",
        "fallbacks",
        "rejected",
        "episodes",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    for key in ["policy_compute_s", "vics_compute_s", "cycle_latency_s"] {
        for f in ["mean", "variance", "p50", "p99", "max"] {
            assert!(v[key][f].is_f64(), "{key}.{f} = {}", v[key][f]);
        }
    }
    for f in [
        "count",
        "successes",
        "collisions",
        "timeouts",
        "mean_length",
    ] {
        assert!(v["episodes"].get(f).is_some(), "episodes.{f} missing");
    }
    for png in ["latency.png", "compute.png"] {
        let bytes = std::fs::read(figures.join(png)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{png} is not a PNG"
        );
        assert!(bytes.len() > 10_000, "{png} is suspiciously small");
        assert!(stdout.contains(png), "{stdout}");
    }
    assert_eq!(v["cycles"], 100);
    assert_eq!(v["episodes"]["mean_length"], 60.0);
    let back: LatencyReport = serde_json::from_value(v).unwrap();
    assert_eq!(back, report_file(&path).unwrap());

    // A file that is not MCAP is a clear error, not a panic.
    let bad = tmp("bad.mcap");
    std::fs::write(&bad, b"not an mcap file").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_crossway"))
        .arg("report")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("not an MCAP recording"), "{stderr}");
    // A missing file too.
    let out = Command::new(env!("CARGO_BIN_EXE_crossway"))
        .arg("report")
        .arg(tmp("missing.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
}

#[test]
fn plotting_a_recording_without_cycles_is_a_clear_error() {
    let e = crossway::report::plot_report(&crossway::report::Decoded::default(), &tmp("none"))
        .unwrap_err();
    assert!(e.to_string().contains("nothing to plot"), "{e}");
}
