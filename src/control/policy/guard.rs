//! The policy's envelope: the scenes the shipped eight-slot policy was trained on. Outside it
//! the policy's commands mean nothing (a vehicle 47 m out is a state it never saw), so
//! [`check_trained_envelope`] refuses the scene with [`ControlError::CannotServe`] and the
//! chain falls back.
//!
//! Training (docs/scenario.md, the paper's eight-vehicle episode) spawns every vehicle `r` in
//! [15, 30] m from the centre along its approach, i.e. at `s` in [20, 35] m, at 20-30 km/h,
//! one per slot route; from there the vehicles drive on (any speed in [0, 10] m/s) until they
//! pass. The envelope (*ours*, the tightest simple box around those states):
//! - every vehicle follows one of the eight slot routes, at most one per route;
//! - its position is finite, `s >= 20 m` (no further out than the farthest spawn) and before
//!   passing (a vehicle past its exit is left out: [`is_past_exit`]);
//! - its speed is finite, in [0, v_max(s)] with `v_max(s) = min(10, sqrt(v_spawn_max^2 +
//!   2 * 5 m/s^2 * (s + 2 m - 20 m)))`: no faster than a vehicle spawned at the top speed
//!   could be after accelerating fully from the farthest spawn point, with 2 m of slack for
//!   the position noise (which can leave a fully accelerating vehicle a few centimetres
//!   behind its noise-free place).

use crate::control::{ControlError, SceneVehicle};
use crate::scenario::params::{
    ACCEL_MAX_MPS2, APPROACH_M, BOX_HALF_M, SPAWN_DISTANCE_RANGE_M, SPAWN_SPEED_RANGE_KMH,
    SPEED_MAX_MPS,
};

use super::observation::slot_of_route;

/// Smallest `s` any training vehicle was spawned at (m): `A + B - 30 m`.
pub const TRAINED_S_MIN_M: f64 = APPROACH_M + BOX_HALF_M - SPAWN_DISTANCE_RANGE_M.1;
/// Highest spawn speed of training (m/s): 30 km/h.
pub const TRAINED_SPAWN_SPEED_MAX_MPS: f64 = SPAWN_SPEED_RANGE_KMH.1 / 3.6;
/// Slack on the speed bound for float rounding (m/s).
const SPEED_SLACK_MPS: f64 = 1e-6;
/// Position slack of the speed bound (m): noise can put a vehicle slightly behind.
pub const SPEED_ENVELOPE_SLACK_M: f64 = 2.0;

/// Highest speed the training could have shown at arc length `s_m` (m/s).
pub fn trained_speed_max_mps(s_m: f64) -> f64 {
    let v0 = TRAINED_SPAWN_SPEED_MAX_MPS;
    let run_m = (s_m + SPEED_ENVELOPE_SLACK_M - TRAINED_S_MIN_M).max(0.0);
    (v0 * v0 + 2.0 * ACCEL_MAX_MPS2 * run_m)
        .sqrt()
        .min(SPEED_MAX_MPS)
}

/// Whether a vehicle's state lies at or past its route's exit, where the simulator has
/// already removed it. Over DDS the coordinator's carried-forward estimate can get there
/// before the vehicle's own report that it passed (docs/faults.md); the policy never saw
/// such a vehicle in training, so it leaves it out of its observation and the envelope, and
/// commands it to keep its speed.
pub fn is_past_exit(v: &SceneVehicle) -> bool {
    v.s_m.is_finite() && v.s_m >= v.route.passed_s_m()
}

/// `Ok` when every vehicle of the scene lies inside the policy's training envelope (module
/// doc) or past its exit ([`is_past_exit`]); otherwise `CannotServe` naming the first vehicle
/// outside. Does not allocate.
pub fn check_trained_envelope(vehicles: &[SceneVehicle]) -> Result<(), ControlError> {
    let mut used = 0u32;
    for v in vehicles.iter().filter(|v| !is_past_exit(v)) {
        let refuse = |why: String| {
            Err(ControlError::CannotServe(format!(
                "vehicle {}: {why}",
                v.key
            )))
        };
        let Some(slot) = slot_of_route(v.route) else {
            return refuse(format!("route {} is not a slot route", v.route.name()));
        };
        if used & (1 << slot) != 0 {
            return refuse(format!(
                "two vehicles on route {} (one per slot)",
                v.route.name()
            ));
        }
        used |= 1 << slot;
        if !(v.s_m.is_finite() && v.speed_mps.is_finite()) {
            return refuse("non-finite state".to_string());
        }
        if v.s_m < TRAINED_S_MIN_M {
            return refuse(format!(
                "s = {:.1} m outside the trained [{TRAINED_S_MIN_M:.0}, {:.1}) m ({:.1} m from the centre)",
                v.s_m,
                v.route.passed_s_m(),
                APPROACH_M + BOX_HALF_M - v.s_m
            ));
        }
        let v_max = trained_speed_max_mps(v.s_m);
        if v.speed_mps < 0.0 || v.speed_mps > v_max + SPEED_SLACK_MPS {
            return refuse(format!(
                "speed {:.2} m/s outside the trained [0, {v_max:.2}] m/s at s = {:.1} m",
                v.speed_mps, v.s_m
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::policy::{PolicyController, OBS_DIM, POLICY_SIZES};
    use crate::control::{Controller, Scene};
    use crate::nn::{Mlp, Normalizer};
    use crate::scenario::{EpisodeSpec, Route};
    use rand::{Rng, SeedableRng};

    fn veh(key: usize, route: Route, s_m: f64, speed_mps: f64) -> SceneVehicle {
        SceneVehicle {
            key,
            route,
            s_m,
            speed_mps,
        }
    }

    fn policy() -> PolicyController {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let net = Mlp::new_orthogonal(&POLICY_SIZES, 1.0, &mut rng).unwrap();
        PolicyController::new(net, Normalizer::new(OBS_DIM))
    }

    fn decide(c: &mut PolicyController, vehicles: &[SceneVehicle]) -> Result<(), ControlError> {
        let mut out = vec![0.0; vehicles.len()];
        c.decide(&Scene { vehicles, cycle: 0 }, &mut out)
            .map(|_| ())
    }

    #[test]
    fn every_training_state_is_inside() {
        for seed in 0..500 {
            let spec = EpisodeSpec::generate(seed);
            assert!(check_trained_envelope(&crate::control::initial_scene(&spec)).is_ok());
        }
        // Full speed once a little way in.
        assert!(check_trained_envelope(&[veh(0, Route::DR, 30.0, 10.0)]).is_ok());
    }

    #[test]
    fn the_policy_refuses_a_second_vehicle_a_far_vehicle_and_a_fast_one() {
        let mut c = policy();
        let ok = [veh(0, Route::DR, 30.0, 6.0), veh(1, Route::UD, 25.0, 7.0)];
        assert!(decide(&mut c, &ok).is_ok());
        let second = [veh(0, Route::DR, 30.0, 6.0), veh(7, Route::DR, 22.0, 6.0)];
        let r = decide(&mut c, &second);
        assert!(
            matches!(&r, Err(ControlError::CannotServe(m)) if m.contains("two vehicles")),
            "{r:?}"
        );
        // 47 m from the centre: s = 3 m (what SUMO's vehicles were fed at 600 veh/h).
        let far = [veh(0, Route::DL, APPROACH_M + BOX_HALF_M - 47.0, 7.0)];
        let r = decide(&mut c, &far);
        assert!(
            matches!(&r, Err(ControlError::CannotServe(m)) if m.contains("47.0 m from the centre")),
            "{r:?}"
        );
        let fast = [veh(0, Route::LU, 20.5, 9.9)];
        assert!(matches!(
            decide(&mut c, &fast),
            Err(ControlError::CannotServe(_))
        ));
        let nan = [veh(0, Route::LU, f64::NAN, 1.0)];
        assert!(matches!(
            decide(&mut c, &nan),
            Err(ControlError::CannotServe(_))
        ));
    }

    #[test]
    fn a_vehicle_past_its_exit_is_left_out_and_keeps_its_speed() {
        let mut c = policy();
        let inside = [veh(0, Route::DR, 30.0, 6.0), veh(1, Route::UD, 25.0, 7.0)];
        let mut alone = [0.0; 2];
        c.decide(
            &Scene {
                vehicles: &inside,
                cycle: 0,
            },
            &mut alone,
        )
        .unwrap();
        // A carried-forward estimate 0.3 m past the exit, on a route another vehicle
        // would otherwise share a slot with.
        let past = veh(9, Route::UD, Route::UD.passed_s_m() + 0.3, 8.0);
        let scene = [inside[0], past, inside[1]];
        let mut out = [f64::NAN; 3];
        c.decide(
            &Scene {
                vehicles: &scene,
                cycle: 0,
            },
            &mut out,
        )
        .unwrap();
        assert_eq!(out, [alone[0], 0.0, alone[1]]);
    }

    #[test]
    fn random_scenes_never_panic_and_are_served_only_inside() {
        let mut c = policy();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let specials = [f64::NAN, f64::INFINITY, -1.0, 1e9, 0.0];
        for _ in 0..3000 {
            let n = rng.random_range(0..40);
            let vehicles: Vec<SceneVehicle> = (0..n)
                .map(|k| {
                    let route = Route::ALL[rng.random_range(0..12)];
                    let s = if rng.random_bool(0.05) {
                        specials[rng.random_range(0..5)]
                    } else {
                        rng.random_range(0.0..80.0)
                    };
                    let v = if rng.random_bool(0.05) {
                        specials[rng.random_range(0..5)]
                    } else {
                        rng.random_range(0.0..10.0)
                    };
                    veh(k, route, s, v)
                })
                .collect();
            let inside = check_trained_envelope(&vehicles).is_ok();
            assert_eq!(decide(&mut c, &vehicles).is_ok(), inside);
        }
    }

    /// The shipped policy behind fcfs on open traffic: never a panic; prints how often the
    /// guarded policy serves (`cargo test --release --lib guard -- --nocapture`).
    #[test]
    fn shipped_policy_on_open_traffic_serves_only_inside_and_falls_back() {
        use crate::control::fcfs::Fcfs;
        use crate::control::shield::Fallback;
        use crate::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/ma-ppo.json");
        let world = crate::scenario::WorldParams::default();
        let policy = PolicyController::load(&path, &world).unwrap();
        for flow in [600.0, 1800.0] {
            let mut config = TrafficConfig::new(Demand::new(flow).unwrap(), 1);
            config.warmup_s = 60.0;
            config.window_s = 600.0;
            let mut chain = Fallback::new("chain", policy.clone(), Fcfs::default());
            let mut sim = TrafficSim::new(config);
            let (mut cycles, mut slot_scenes) = (0u64, 0u64);
            let mut scene = Vec::new();
            let mut accel = Vec::new();
            while !sim.finished() {
                scene.clear();
                scene.extend(
                    sim.vehicles()
                        .iter()
                        .map(|v| veh(v.key, v.route, v.s_m, v.speed_mps)),
                );
                accel.clear();
                accel.resize(scene.len(), 0.0);
                if !scene.is_empty() {
                    cycles += 1;
                    // What the policy accepted before the guard: slot routes, one per route.
                    let mut used = 0u32;
                    slot_scenes += u64::from(scene.iter().all(|v| {
                        slot_of_route(v.route).is_some_and(|k| {
                            let fresh = used & (1 << k) == 0;
                            used |= 1 << k;
                            fresh
                        })
                    }));
                    let view = Scene {
                        vehicles: &scene,
                        cycle: sim.step_index(),
                    };
                    chain.decide(&view, &mut accel).unwrap();
                }
                sim.step(&accel);
            }
            let served = cycles - chain.handovers();
            let log = sim.into_log();
            println!(
                "{flow:.0} veh/h: guarded policy decided {served} of {cycles} cycles ({:.1}%); \
                 slot routes alone would have let it decide {slot_scenes} ({:.1}%); {} collisions",
                100.0 * served as f64 / cycles as f64,
                100.0 * slot_scenes as f64 / cycles as f64,
                log.collisions.len()
            );
            assert!(cycles > 1000 && chain.handovers() > 0 && served <= slot_scenes);
        }
    }
}
