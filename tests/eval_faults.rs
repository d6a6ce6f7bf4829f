//! The offline twin of a faulty radio link (`crossway eval --drop --delay-ms
//! --unsynchronised`): without faults the figures are those of the perfect link bit for bit;
//! with faults the controller sees exactly the state that arrived, carried forward on the
//! prior model; the faults are deterministic per seed.

mod cli_common;
use cli_common::crossway;

use crossway::control::fcfs::Fcfs;
use crossway::control::link::{carry_forward, AgeRule, LinkFaultConfig};
use crossway::control::{ControlError, Controller, DecisionInfo, Scene};
use crossway::eval::{
    evaluate_episodes, evaluate_episodes_under_faults, evaluation_set, EpisodeResult,
    EpisodeRunner, EvalOptions, FaultyLink, TraceWriter, TEST_FIRST_SEED,
};
use crossway::scenario::{EpisodeSpec, WorldParams};

fn faults(p: f64, mean_ms: f64, jitter_ms: f64, unsynchronised: bool) -> LinkFaultConfig {
    LinkFaultConfig {
        drop_probability: p,
        delay_mean_ms: mean_ms,
        delay_jitter_ms: jitter_ms,
        unsynchronised,
    }
}

fn link(config: LinkFaultConfig) -> FaultyLink {
    FaultyLink::new(config, AgeRule::default()).unwrap()
}

/// Outcomes, lengths and rewards (everything but the wall-clock compute times).
fn figures(results: &[EpisodeResult]) -> Vec<(u64, String, u32, u64)> {
    results
        .iter()
        .map(|r| {
            (
                r.seed,
                format!("{:?}", r.outcome),
                r.length_steps,
                r.reward.to_bits(),
            )
        })
        .collect()
}

fn fcfs_factory() -> Result<Box<dyn Controller>, ControlError> {
    Ok(Box::new(Fcfs::default()))
}

/// Runs `specs` with fcfs, perfect link or `link`, and returns the results and the trace.
fn run_fcfs(
    specs: &[EpisodeSpec],
    link: Option<&FaultyLink>,
    threads: usize,
) -> (Vec<EpisodeResult>, Vec<u8>) {
    let options = EvalOptions {
        params: WorldParams::default(),
        threads,
    };
    let mut trace = TraceWriter::in_memory();
    let results = match link {
        None => evaluate_episodes(&fcfs_factory, specs, &options, Some(&mut trace), &|| {}),
        Some(l) => evaluate_episodes_under_faults(
            &fcfs_factory,
            specs,
            &options,
            l,
            Some(&mut trace),
            &|| {},
        ),
    }
    .unwrap();
    (results, trace.take_bytes())
}

#[test]
fn a_faultless_link_is_the_perfect_link_bit_for_bit() {
    let specs = evaluation_set(TEST_FIRST_SEED, 30);
    let (perfect, perfect_trace) = run_fcfs(&specs, None, 2);
    let (faultless, faultless_trace) =
        run_fcfs(&specs, Some(&link(faults(0.0, 0.0, 0.0, false))), 2);
    assert_eq!(figures(&perfect), figures(&faultless));
    assert!(perfect_trace == faultless_trace, "the traces differ");
    // A real fault changes the episodes.
    let (late, late_trace) = run_fcfs(&specs, Some(&link(faults(0.2, 20.0, 10.0, true))), 2);
    assert!(late_trace != perfect_trace);
    assert_eq!(late.len(), perfect.len());
}

#[test]
fn faults_are_deterministic_per_seed_whatever_the_thread_count() {
    let specs = evaluation_set(TEST_FIRST_SEED, 24);
    let l = link(faults(0.4, 20.0, 10.0, true));
    let (one, one_trace) = run_fcfs(&specs, Some(&l), 1);
    let (two, two_trace) = run_fcfs(&specs, Some(&l), 2);
    assert_eq!(figures(&one), figures(&two));
    assert!(one_trace == two_trace, "the traces differ");
}

/// Commands +1 m/s^2 for every vehicle whatever it sees, and records what it saw.
#[derive(Default)]
struct Recorder {
    seen: Vec<(u64, usize, f64, f64)>,
}

impl Controller for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }
    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        for v in scene.vehicles {
            self.seen.push((scene.cycle, v.key, v.s_m, v.speed_mps));
        }
        accel_mps2.fill(1.0);
        Ok(DecisionInfo::default())
    }
}

/// What `Recorder` sees of episode `seed` through `link` (perfect link: the truth).
fn seen(seed: u64, link: Option<FaultyLink>) -> Vec<(u64, usize, f64, f64)> {
    let mut runner = EpisodeRunner::new(WorldParams::default()).with_link(link);
    let mut recorder = Recorder::default();
    runner
        .run(&mut recorder, &EpisodeSpec::generate(seed), None)
        .unwrap();
    recorder.seen
}

#[test]
fn a_late_state_is_the_previous_one_carried_forward_with_its_command() {
    // Synchronised, nothing lost, 20 +- 10 ms late: every state misses its own decision
    // and arrives for the next one.
    for seed in TEST_FIRST_SEED..TEST_FIRST_SEED + 5 {
        let truth = seen(seed, None);
        let late = seen(seed, Some(link(faults(0.0, 20.0, 10.0, false))));
        let at = |c: u64, k: usize| truth.iter().find(|t| t.0 == c && t.1 == k).copied();
        assert_eq!(late.len(), truth.len());
        for &(c, k, s, v) in &late {
            let expected = if c == 0 {
                at(0, k).map(|t| (t.2, t.3))
            } else {
                at(c - 1, k).map(|t| carry_forward(t.2, t.3, [1.0]))
            };
            assert_eq!(Some((s, v)), expected, "seed {seed} cycle {c} vehicle {k}");
        }
    }
}

#[test]
fn lost_states_are_carried_forward_from_the_newest_one_received() {
    // 40% lost, unsynchronised, late: each state seen is the truth of some earlier cycle
    // carried forward exactly, and the ages match the faults' statistics.
    let mut ages = Vec::new();
    for seed in TEST_FIRST_SEED..TEST_FIRST_SEED + 20 {
        let truth = seen(seed, None);
        let faulty = seen(seed, Some(link(faults(0.4, 20.0, 10.0, true))));
        let at = |c: u64, k: usize| truth.iter().find(|t| t.0 == c && t.1 == k).copied();
        for &(c, k, s, v) in faulty.iter().filter(|t| t.0 > 0) {
            let age = (1..=c.min(20)).find(|&j| {
                at(c - j, k)
                    .is_some_and(|t| carry_forward(t.2, t.3, vec![1.0; j as usize]) == (s, v))
            });
            let age =
                age.unwrap_or_else(|| panic!("seed {seed} cycle {c} vehicle {k}: no age fits"));
            ages.push(age);
        }
    }
    // Age 1 needs the state of the cycle before (kept with probability 0.6) to arrive in
    // time (phase + delay <= 100 ms: about 0.8 for phases U[0, 100) and delays U[10, 30]).
    let share_1 = ages.iter().filter(|&&a| a == 1).count() as f64 / ages.len() as f64;
    assert!((0.43..0.53).contains(&share_1), "share of age 1: {share_1}");
    let mean = ages.iter().sum::<u64>() as f64 / ages.len() as f64;
    eprintln!(
        "share of age 1 {share_1:.3}, mean age {mean:.3} over {} states",
        ages.len()
    );
    assert!((1.5..2.5).contains(&mean), "mean age {mean}");
}

#[test]
fn the_command_line_without_fault_options_gives_the_perfect_link_figures() {
    let dir = cli_common::temp_dir("eval-faults");
    let run = |extra: &[&str], name: &str| {
        let json = dir.join(name);
        let mut args = vec!["eval", "--controller", "fcfs", "--episodes", "25", "--json"];
        args.push(json.to_str().unwrap());
        args.extend_from_slice(extra);
        let out = crossway(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(&json).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v[0]["compute_s"] = serde_json::Value::Null;
        (v, String::from_utf8(out.stdout).unwrap())
    };
    let (plain, plain_table) = run(&[], "plain.json");
    let (zero, zero_table) = run(&["--drop", "0", "--delay-ms", "0"], "zero.json");
    assert_eq!(plain, zero);
    assert!(!plain_table.contains("link:"));
    assert!(
        zero_table.contains("link: 0% of states lost"),
        "{zero_table}"
    );
    // The library's perfect link gives the same figures.
    let (lib, _) = run_fcfs(&evaluation_set(TEST_FIRST_SEED, 25), None, 2);
    let successes = lib
        .iter()
        .filter(|r| format!("{:?}", r.outcome) == "Success")
        .count();
    assert_eq!(plain[0]["successes"], successes);
    let (faulty, table) = run(
        &["--drop", "0.4", "--delay-ms", "20,10", "--unsynchronised"],
        "faulty.json",
    );
    assert_ne!(plain, faulty);
    assert!(
        table.contains("40% of states lost, delay 20 +- 10 ms, unsynchronised"),
        "{table}"
    );
    // Bad options are refused with a clear error.
    for bad in [
        &["--drop", "1.5"][..],
        &["--delay-ms", "5,10"][..],
        &["--delay-ms", "abc"][..],
        &[
            "--drop",
            "0.1",
            "--serve-max-age",
            "12",
            "--gone-after",
            "10",
        ][..],
    ] {
        let mut args = vec!["eval", "--controller", "fcfs", "--episodes", "2"];
        args.extend_from_slice(bad);
        let out = crossway(&args);
        assert!(!out.status.success(), "{bad:?} accepted");
        assert!(!String::from_utf8_lossy(&out.stderr).is_empty());
    }
}
