//! `--controller rollout`: the supervised set policy improved by rollouts on the prior model.
//! It serves open traffic without a collision, every cycle's choice scores no worse than the
//! policy's own commands in its rollouts, and over a stretch of traffic it passes vehicles
//! sooner than the supervised policy it improves.

use crossway::control::policy::set::{SetPolicyController, SetPolicyFile};
use crossway::control::rollout::{RolloutController, RolloutSettings};
use crossway::control::supervisor::{Supervised, Supervisor, SupervisorConfig};
use crossway::control::{Controller, Scene};
use crossway::eval::traffic::{run_traffic, scene_of, TrafficFigures};
use crossway::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crossway::scenario::WorldParams;

/// The stage-5 set policy (shipped until 2026-12-24), whose rollout docs/rollout.md measures.
/// The later stages clone the rollout's commonest move into the network, so over them the
/// rollout finds less to improve (at 1200 veh/h in this file's short runs, nothing).
fn shipped() -> SetPolicyController {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/traffic-stage5.json");
    let file = SetPolicyFile::load(&path, &WorldParams::default()).expect("stage-5 set policy");
    SetPolicyController::new(file.policy)
}

fn rollout() -> RolloutController {
    let world = WorldParams::default();
    let supervisor = Supervisor::new(SupervisorConfig::for_world(&world)).expect("sound bound");
    RolloutController::new(shipped(), supervisor, RolloutSettings::default())
}

fn config(flow_vph: f64, seed: u64) -> TrafficConfig {
    let mut c = TrafficConfig::new(Demand::new(flow_vph).expect("flow"), seed);
    c.warmup_s = 60.0;
    c.window_s = 240.0;
    c
}

/// Also: its "changed" labels (for cloning) are the policy's own command wherever the
/// rollout kept it, even where the supervisor replaced it, and the sent command elsewhere.
#[test]
fn every_choice_scores_no_worse_than_the_policys_commands() {
    let mut controller = rollout();
    let mut own = shipped();
    let mut sim = TrafficSim::new(config(3000.0, 5));
    let (mut scene, mut accel, mut own_accel) = (Vec::new(), Vec::new(), Vec::new());
    let (mut cycles, mut improved) = (0, 0);
    let (mut kept_over_supervisor, mut changed) = (0, 0);
    while !sim.finished() && sim.step_index() < 900 {
        scene_of(sim.vehicles(), &mut scene);
        accel.clear();
        accel.resize(scene.len(), 0.0);
        let view = Scene {
            vehicles: &scene,
            cycle: sim.step_index(),
        };
        controller.decide(&view, &mut accel).expect("decides");
        own_accel.clear();
        own_accel.resize(scene.len(), 0.0);
        own.decide(&view, &mut own_accel)
            .expect("the policy decides");
        let labels = controller.last_changed_labels();
        assert_eq!(labels.len(), scene.len());
        for ((&label, &sent), &mine) in labels.iter().zip(&accel).zip(&own_accel) {
            assert!(
                label == mine || label == sent,
                "label {label} is neither the policy's {mine} nor the sent {sent}"
            );
            kept_over_supervisor += usize::from(label == mine && sent != mine);
            changed += usize::from(label == sent && sent != mine && sent > mine);
        }
        let gain = controller.last_gain_s();
        assert!(
            gain >= 0.0 && gain.is_finite(),
            "gain {gain} at step {}",
            sim.step_index()
        );
        if !scene.is_empty() {
            cycles += 1;
            improved += usize::from(gain > 0.0);
        }
        let events = sim.step(&accel);
        assert!(
            events.collided.is_empty(),
            "collision at step {}",
            sim.step_index()
        );
    }
    assert!(cycles > 500, "only {cycles} cycles with vehicles");
    assert!(improved > 0, "no cycle of {cycles} improved on the policy");
    assert!(
        kept_over_supervisor > 0 && changed > 0,
        "{kept_over_supervisor} labels kept over the supervisor, {changed} changed"
    );
    assert!(
        controller.rollouts() > cycles as u64,
        "{} rollouts",
        controller.rollouts()
    );
}

#[test]
fn it_serves_traffic_safely_and_sooner_than_the_supervised_policy() {
    let world = WorldParams::default();
    for (flow_vph, seed) in [(1200.0, 3), (3600.0, 4)] {
        let mut base = Supervised::new(Box::new(shipped()), SupervisorConfig::for_world(&world))
            .expect("sound bound");
        let mut improved = rollout();
        let base = TrafficFigures::of_run(
            &run_traffic(&mut base, config(flow_vph, seed), None, None).expect("runs"),
        );
        let improved = TrafficFigures::of_run(
            &run_traffic(&mut improved, config(flow_vph, seed), None, None).expect("runs"),
        );
        assert_eq!(improved.collided, 0, "{flow_vph} veh/h");
        assert_eq!(improved.deadlocks, 0, "{flow_vph} veh/h");
        assert_eq!(improved.served, improved.arrivals, "{flow_vph} veh/h");
        let (ours, theirs) = (
            improved.delay_mean_s.expect("vehicles passed"),
            base.delay_mean_s.expect("vehicles passed"),
        );
        assert!(
            ours < theirs,
            "{flow_vph} veh/h: rollout {ours} s, supervised policy {theirs} s"
        );
    }
}

#[test]
fn with_no_budget_left_it_sends_the_supervised_policys_commands() {
    let world = WorldParams::default();
    let mut base =
        Supervised::new(Box::new(shipped()), SupervisorConfig::for_world(&world)).expect("sound");
    let supervisor = Supervisor::new(SupervisorConfig::for_world(&world)).expect("sound bound");
    let settings = RolloutSettings {
        budget_ms: Some(0.0),
        ..RolloutSettings::default()
    };
    let mut cut = RolloutController::new(shipped(), supervisor, settings);
    let mut sim = TrafficSim::new(config(2400.0, 6));
    let (mut scene, mut ours, mut theirs) = (Vec::new(), Vec::new(), Vec::new());
    let mut cycles = 0;
    while !sim.finished() && sim.step_index() < 600 {
        scene_of(sim.vehicles(), &mut scene);
        ours.clear();
        ours.resize(scene.len(), 0.0);
        theirs.clear();
        theirs.resize(scene.len(), 0.0);
        let view = Scene {
            vehicles: &scene,
            cycle: sim.step_index(),
        };
        cut.decide(&view, &mut ours).expect("decides");
        base.decide(&view, &mut theirs).expect("decides");
        assert_eq!(ours, theirs, "step {}", sim.step_index());
        cycles += usize::from(!scene.is_empty());
        sim.step(&ours);
    }
    assert_eq!(cut.cut_cycles(), cycles as u64);
    assert!(cycles > 300);
}
