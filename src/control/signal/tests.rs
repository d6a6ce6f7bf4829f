use super::*;
use crate::control::open_traffic::run_controller;
use crate::control::simulator_scene;
use crate::scenario::traffic::{Demand, TrafficConfig};
use crate::scenario::{EpisodeSpec, InitialVehicle, Outcome, Route, Simulator, WorldParams};

#[test]
fn episode_with_queues_on_every_approach_passes_and_nobody_enters_on_red() {
    // Two or three vehicles per approach lane, well spaced, all at 6 m/s.
    let lanes = [
        [Route::DU, Route::DL, Route::DR],
        [Route::RL, Route::RU, Route::RD],
        [Route::UD, Route::UR, Route::UL],
        [Route::LR, Route::LU, Route::LD],
    ];
    let mut vehicles = Vec::new();
    for lane in lanes {
        for (k, route) in lane.into_iter().enumerate() {
            vehicles.push(InitialVehicle {
                slot: vehicles.len(),
                route,
                s: 30.0 - 12.0 * k as f64,
                v: 6.0,
            });
        }
    }
    let spec = EpisodeSpec { seed: 2, vehicles };
    let world = WorldParams {
        max_steps: 3000,
        ..Default::default()
    };
    let mut sim = Simulator::new(world);
    sim.reset(&spec);
    let timing = SignalTiming::with_greens([6.0; 4]).unwrap();
    let mut c = Signal::with_timing(timing.clone());
    let n = spec.vehicles.len();
    let (mut scene, mut accel) = (Vec::new(), vec![0.0; n]);
    let mut entered = vec![false; n];
    while sim.outcome().is_none() {
        let cycle = u64::from(sim.steps());
        simulator_scene(sim.vehicles(), &mut scene);
        for v in &scene {
            let front = v.s_m + VEHICLE_LENGTH_M / 2.0;
            if front >= v.route.box_entry_s_m() && !entered[v.key] {
                entered[v.key] = true;
                // Entering on red only within the first second after the amber, by a
                // driver who could not stop at 5 m/s^2.
                let arm = v.route.entrance();
                if timing.light(cycle, arm) == Light::Red {
                    let into_red = timing.phase_time_steps(cycle, arm)
                        - (timing.green_s(arm) * 10.0 + timing.amber_s() * 10.0).round() as u32;
                    assert!(
                        into_red < 10,
                        "{} entered {into_red} steps into red",
                        v.route
                    );
                }
            }
        }
        let mut out = vec![0.0; scene.len()];
        c.decide(
            &Scene {
                vehicles: &scene,
                cycle,
            },
            &mut out,
        )
        .unwrap();
        accel.iter_mut().for_each(|a| *a = 0.0);
        for (v, a) in scene.iter().zip(&out) {
            accel[v.key] = *a;
        }
        sim.step(&accel);
    }
    assert_eq!(
        sim.outcome(),
        Some(Outcome::Success),
        "after {} steps",
        sim.steps()
    );
    // The last phase's vehicles waited for their green, three phases into the cycle.
    let last_green_s = 3.0 * (6.0 + timing.amber_s() + timing.all_red_s());
    assert!(f64::from(sim.steps()) * 0.1 > last_green_s);
}

#[test]
fn amber_decision_is_taken_once_stop_if_comfortable_else_go() {
    let timing = SignalTiming::with_greens([5.0; 4]).unwrap();
    let mut c = Signal::with_timing(timing.clone());
    // D's amber starts at step 50. Vehicle 0 is 20 m from the line (can stop at 3 m/s^2),
    // vehicle 1 on another route of D is 4 m from it at 8 m/s (cannot).
    let line = Route::DU.box_entry_s_m() - VEHICLE_LENGTH_M / 2.0;
    let scene = [
        SceneVehicle {
            key: 0,
            route: Route::DL,
            s_m: line - 20.0,
            speed_mps: 8.0,
        },
        SceneVehicle {
            key: 1,
            route: Route::DU,
            s_m: line - 4.0,
            speed_mps: 8.0,
        },
    ];
    let mut out = [0.0; 2];
    c.decide(
        &Scene {
            vehicles: &scene,
            cycle: 49,
        },
        &mut out,
    )
    .unwrap();
    c.decide(
        &Scene {
            vehicles: &scene,
            cycle: 50,
        },
        &mut out,
    )
    .unwrap();
    assert_eq!(c.choices.get(&0).map(|x| x.2), Some(AmberChoice::Stop));
    assert_eq!(c.choices.get(&1).map(|x| x.2), Some(AmberChoice::Go));
    assert!(out[1] >= 0.0, "a going driver does not brake: {}", out[1]);
    // Once decided, a driver keeps its choice for the rest of the amber.
    let slower = [
        scene[0],
        SceneVehicle {
            speed_mps: 0.5,
            ..scene[1]
        },
    ];
    c.decide(
        &Scene {
            vehicles: &slower,
            cycle: 51,
        },
        &mut out,
    )
    .unwrap();
    assert_eq!(c.choices.get(&1).map(|x| x.2), Some(AmberChoice::Go));
    // The stopping driver brakes once 3 m/s^2 is what it takes (11 m from the line at 8 m/s).
    let closer = [
        SceneVehicle {
            s_m: line - 11.0,
            ..scene[0]
        },
        slower[1],
    ];
    c.decide(
        &Scene {
            vehicles: &closer,
            cycle: 52,
        },
        &mut out,
    )
    .unwrap();
    assert!(out[0] < -3.0 && out[0] >= -5.0, "{}", out[0]);
    // After the amber the choices are gone.
    c.decide(
        &Scene {
            vehicles: &slower,
            cycle: 80,
        },
        &mut out,
    )
    .unwrap();
    assert!(c.choices.is_empty());
}

#[test]
fn open_traffic_at_moderate_flow_has_no_collision_and_queues_discharge() {
    for flow in [600.0, 1200.0] {
        let demand = Demand::new(flow).unwrap();
        let signal = Signal::new(demand.entrance_flows_vph()).unwrap();
        let cycle_s = signal.timing().cycle_s();
        let mut config = TrafficConfig::new(demand, 6);
        config.warmup_s = 60.0;
        config.window_s = 900.0;
        config.deadlock_extra_s = cycle_s;
        let mut signal = signal;
        let log = run_controller(&mut signal, config, |_, _| {}).unwrap();
        assert!(
            log.collisions.is_empty(),
            "{flow}: {:?}",
            log.collisions.first()
        );
        assert!(log.deadlock.is_none());
        let measured: Vec<_> = log.vehicles.iter().filter(|r| r.measured).collect();
        assert!(
            measured.len() as f64 > flow * 0.2,
            "{flow}: {}",
            measured.len()
        );
        assert!(measured.iter().all(|r| r.served()), "{flow}: unserved");
        let mean = measured.iter().filter_map(|r| r.delay_s()).sum::<f64>() / measured.len() as f64;
        // Waiting at red costs about half a red on average; well below a cycle.
        assert!(
            mean > 1.0 && mean < cycle_s,
            "{flow}: mean delay {mean} s, cycle {cycle_s} s"
        );
    }
}
