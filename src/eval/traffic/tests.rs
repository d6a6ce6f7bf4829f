//! Open-traffic evaluation on real controllers: determinism across controllers and threads,
//! figures and traces.

use super::*;
use crate::control::brake::Brake;
use crate::control::cruise::Cruise;
use crate::control::fcfs::Fcfs;
use crate::control::Controller;
use crate::scenario::traffic::{Demand, TrafficConfig};

fn config(flow_vph: f64, seed: u64) -> TrafficConfig {
    let mut c = TrafficConfig::new(Demand::new(flow_vph).unwrap(), seed);
    c.warmup_s = 60.0;
    c.window_s = 300.0;
    c
}

fn noise_draws(controller: &mut dyn Controller, config: TrafficConfig) -> Vec<Vec<f64>> {
    // The simulator's own per-vehicle draws, observed through the step events.
    let mut sim = crate::scenario::traffic::TrafficSim::new(config);
    let mut draws: Vec<Vec<f64>> = Vec::new();
    let mut scene = Vec::new();
    let mut accel = Vec::new();
    while !sim.finished() {
        scene_of(sim.vehicles(), &mut scene);
        accel.clear();
        accel.resize(scene.len(), 0.0);
        if !scene.is_empty() {
            let view = crate::control::Scene {
                vehicles: &scene,
                cycle: sim.step_index(),
            };
            let _ = controller.decide(&view, &mut accel);
        }
        for (key, z) in sim.step(&accel).noise_z {
            if draws.len() <= key {
                draws.resize(key + 1, Vec::new());
            }
            draws[key].push(z);
        }
    }
    draws
}

#[test]
fn same_seed_same_arrivals_and_noise_under_every_controller() {
    let c = config(1500.0, 21);
    let mut controllers: Vec<Box<dyn Controller>> =
        vec![Box::new(Fcfs::default()), Box::new(Cruise), Box::new(Brake)];
    let runs: Vec<TrafficRun> = controllers
        .iter_mut()
        .map(|k| run_traffic(k.as_mut(), c, None, None).unwrap())
        .collect();
    let arrivals = |r: &TrafficRun| -> Vec<_> {
        r.log
            .vehicles
            .iter()
            .map(|v| (v.index, v.route, v.v0_mps, v.join_step))
            .collect()
    };
    // A run that deadlocks stops early: its arrivals are a prefix of the others'.
    for r in &runs[1..] {
        let (a, b) = (arrivals(r), arrivals(&runs[0]));
        let n = a.len().min(b.len());
        assert!(n > 20, "{}", r.controller);
        assert_eq!(a[..n], b[..n], "{}", r.controller);
    }
    let draws: Vec<_> = controllers
        .iter_mut()
        .map(|k| noise_draws(k.as_mut(), c))
        .collect();
    let mut compared = 0;
    for other in &draws[1..] {
        for (key, a) in draws[0].iter().enumerate() {
            let Some(b) = other.get(key) else { continue };
            let n = a.len().min(b.len());
            assert_eq!(a[..n], b[..n], "vehicle {key}");
            compared += usize::from(n > 5);
        }
    }
    assert!(compared > 100, "{compared}");
    // Fcfs serves everyone without a collision; cruising does not.
    let fcfs = TrafficFigures::of_run(&runs[0]);
    assert_eq!((fcfs.collisions, fcfs.unserved, fcfs.deadlocks), (0, 0, 0));
    assert_eq!(fcfs.served, fcfs.arrivals);
    assert!(fcfs.served_within_capacity());
    let cruise = TrafficFigures::of_run(&runs[1]);
    assert!(cruise.collisions > 0 && !cruise.served_within_capacity());
    assert_eq!(
        cruise.arrivals,
        cruise.served + cruise.unserved + cruise.collided
    );
    let brake = TrafficFigures::of_run(&runs[2]);
    assert_eq!(brake.deadlocks, 1);
}

#[test]
fn results_do_not_depend_on_the_thread_count_and_traces_replay() {
    let dir = std::env::temp_dir().join(format!("crossway-traffic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let jobs: Vec<TrafficJob> = [600.0, 1200.0, 1800.0]
        .iter()
        .enumerate()
        .map(|(k, &q)| TrafficJob {
            controller: k % 2,
            config: config(q, 1),
            trace: (k == 1).then(|| dir.join("run.jsonl")),
            keep: None,
        })
        .collect();
    let factory = |k: usize, _: &TrafficConfig| -> Result<Box<dyn Controller>, _> {
        Ok(if k == 0 {
            Box::new(Fcfs::default())
        } else {
            Box::new(Cruise)
        })
    };
    let figures = |threads| -> Vec<TrafficFigures> {
        run_jobs(&jobs, &factory, threads, &|_| {})
            .unwrap()
            .iter()
            .map(|r| TrafficFigures::of_run(r).without_timing())
            .collect()
    };
    let one = figures(1);
    assert_eq!(one, figures(2));
    assert_eq!(one.len(), 3);
    // The trace replays to the same records.
    let replayed = replay_trace(&dir.join("run.jsonl")).unwrap();
    let direct = run_traffic(&mut Cruise, config(1200.0, 1), None, None).unwrap();
    assert_eq!(replayed.vehicles, direct.log.vehicles);
    assert_eq!(replayed.collisions, direct.log.collisions);
    // A tampered trace does not.
    let text = std::fs::read_to_string(dir.join("run.jsonl")).unwrap();
    assert!(text.contains("\"type\":\"step\"") && text.contains("\"type\":\"result\""));
    let bad = text.replacen("\"accel\":[", "\"accel\":[-3.0,", 1);
    std::fs::write(dir.join("bad.jsonl"), bad).unwrap();
    assert!(replay_trace(&dir.join("bad.jsonl")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn capacity_is_the_last_flow_of_an_unbroken_served_run() {
    let f = |q: f64, delay: f64| TrafficFigures {
        flow_vph: q,
        delay_mean_s: Some(delay),
        ..TrafficFigures::of_run(
            &run_traffic(&mut Fcfs::default(), config(0.0, 1), None, None).unwrap(),
        )
    };
    let sweep = [
        f(300.0, 5.0),
        f(600.0, 20.0),
        f(900.0, 70.0),
        f(1200.0, 10.0),
    ];
    let refs: Vec<&TrafficFigures> = sweep.iter().collect();
    assert_eq!(capacity_vph(&refs), Some(600.0));
    assert!(capacity_passed(&refs));
    assert_eq!(capacity_vph(&refs[..2]), Some(600.0));
    assert!(!capacity_passed(&refs[..2]));
    assert_eq!(capacity_vph(&refs[2..3]), None);
    assert_eq!(default_flows().len(), 16);
    assert_eq!(next_flow(4800.0), Some(5100.0));
    assert_eq!(next_flow(9600.0), None);
}
