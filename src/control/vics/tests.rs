//! Behaviour of VICS: exact gradients, solver agreement with SLSQP, budget and warm starts
//! (the closed loop through `eval` is in `tests/vics_closed_loop.rs`).

use super::problem::{Problem, Row, Scratch, StartState};
use super::*;
use crate::control::{initial_scene, simulator_scene, Controller, Scene, SceneVehicle};
use crate::scenario::params::WorldParams;
use crate::scenario::{EpisodeSpec, Route, Simulator};
use rand::{Rng, SeedableRng};

/// The paper's eight vehicles plus two more on the same route as others (DL behind DL, UD
/// behind UD) and one on a route outside the slots (UR, touching DL).
fn crowded_scene() -> Vec<SceneVehicle> {
    let mut v = initial_scene(&EpisodeSpec::generate(1_000_003));
    let mut add = |key, route, s_m, speed_mps| {
        v.push(SceneVehicle {
            key,
            route,
            s_m,
            speed_mps,
        })
    };
    add(8, Route::DL, 3.0, 7.0);
    add(9, Route::UD, 5.0, 6.0);
    add(10, Route::UR, 20.0, 5.0);
    v
}

fn start_states(v: &[SceneVehicle]) -> Vec<StartState> {
    v.iter()
        .map(|v| StartState {
            key: v.key,
            route: v.route,
            s_m: v.s_m,
            speed_mps: v.speed_mps,
        })
        .collect()
}

fn random_x(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-4.0..4.0)).collect()
}

/// Central finite difference of `f` at `x` along coordinate `k`.
fn fd(f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64], k: usize, h: f64) -> f64 {
    let mut xp = x.to_vec();
    xp[k] += h;
    let fp = f(&xp);
    xp[k] -= 2.0 * h;
    let fm = f(&xp);
    (fp - fm) / (2.0 * h)
}

fn assert_close(analytic: f64, numeric: f64, what: &str) {
    let tol = 1e-5 * (1.0 + analytic.abs().max(numeric.abs()));
    assert!(
        (analytic - numeric).abs() <= tol,
        "{what}: analytic {analytic} vs finite difference {numeric}"
    );
}

#[test]
fn cost_gradient_matches_finite_differences() {
    let vehicles = crowded_scene();
    let start = start_states(&vehicles);
    let ranks: Vec<f64> = (0..start.len()).map(|i| i as f64).collect();
    for config in [VicsConfig::paper(), VicsConfig::fallback()] {
        let p = Problem::build(&config, &start, &ranks, &[], 0);
        assert!(!p.risk_pairs.is_empty());
        let mut sc = Scratch::default();
        for seed in 0..3 {
            let x = random_x(p.dim(), seed);
            let mut g = vec![0.0; p.dim()];
            p.objective(&x, Some(&mut g), &mut sc);
            let mut f = |y: &[f64]| p.objective(y, None, &mut Scratch::default());
            for k in (0..p.dim()).step_by(7) {
                assert_close(
                    g[k],
                    fd(&mut f, &x, k, 1e-5),
                    &format!("{} dJ/dx{k}", config.name),
                );
            }
        }
    }
}

#[test]
fn constraint_gradients_match_finite_differences() {
    let vehicles = crowded_scene();
    let start = start_states(&vehicles);
    let ranks: Vec<f64> = (0..start.len()).map(|i| i as f64).collect();
    // Warm starts that leave some pairs unresolved and clear others within the horizon.
    let mut seen = [0usize; 7];
    for warm_accel in [0.0, 3.0, -3.0] {
        let warm = vec![warm_accel; start.len() * 20];
        let p = Problem::build(&VicsConfig::fallback(), &start, &ranks, &warm, 0);
        let kinds = |r: &Row| match r {
            Row::SpeedMax { .. } => 0,
            Row::SpeedMin { .. } => 1,
            Row::Follow { .. } => 2,
            Row::Past { .. } => 3,
            Row::Before { .. } => 4,
            Row::StopBefore { .. } => 5,
            Row::FollowStop { .. } => 6,
        };
        let x = random_x(p.dim(), 11);
        let mut sc = Scratch::default();
        p.prepare(&mut sc);
        p.predict(&x, &mut sc.pred);
        let mut dense = vec![0.0; p.dim()];
        let mut adjoint = vec![0.0; p.dim()];
        for row in &p.rows {
            seen[kinds(row)] += 1;
            let rv = p.row(row, &sc.pred);
            p.row_gradient(&rv, &mut dense);
            // The same derivative through the adjoint pass used by our solver.
            let mut gs = vec![0.0; sc.gs.len()];
            let mut gv = vec![0.0; sc.gv.len()];
            for q in &rv.partials[..rv.len] {
                gs[p.at(q.i, q.t)] += q.ds;
                gv[p.at(q.i, q.t)] += q.dv;
            }
            adjoint.iter_mut().for_each(|g| *g = 0.0);
            p.backprop(&gs, &gv, &mut adjoint);
            let mut f = |y: &[f64]| {
                let mut s = Scratch::default();
                p.prepare(&mut s);
                p.predict(y, &mut s.pred);
                p.row(row, &s.pred).value
            };
            for k in 0..p.dim() {
                assert_close(
                    dense[k],
                    adjoint[k],
                    &format!("{row:?} dense vs adjoint x{k}"),
                );
                if dense[k] != 0.0 || k % 13 == 0 {
                    assert_close(dense[k], fd(&mut f, &x, k, 1e-6), &format!("{row:?} x{k}"));
                }
            }
        }
    }
    assert!(
        seen.iter().all(|&c| c > 0),
        "every row kind tested: {seen:?}"
    );
}

/// The fallback with a budget far beyond what it needs, so that tests do not depend on
/// the machine's speed (the iteration caps bound the work).
fn fallback_unhurried() -> VicsConfig {
    VicsConfig::fallback().with_budget_ms(10_000.0)
}

#[test]
fn our_solver_reaches_the_slsqp_optimum() {
    // States met in closed loop: the start of an episode and later ones.
    let mut c = Vics::new(fallback_unhurried());
    let mut sim = Simulator::new(WorldParams::default());
    sim.reset(&EpisodeSpec::generate(1_000_001));
    let mut out = [0.0; 8];
    let mut checked = 0;
    for step in 0..31u64 {
        let mut scene = Vec::new();
        simulator_scene(sim.vehicles(), &mut scene);
        let sc = Scene {
            vehicles: &scene,
            cycle: step,
        };
        if step % 10 == 0 {
            let (fallback, warm) = c.problem_for(&sc);
            let paper = Problem::build(&VicsConfig::paper(), &fallback.start, &[], &warm, step);
            for p in [&fallback, &paper] {
                let cmp =
                    compare::compare_with_slsqp(p, &warm, SolverKind::BlockNewton, 1e-4, 5000);
                checked += 1;
                assert!(
                    cmp.relative_gap() <= 1e-4,
                    "step {step}: ours {} vs SLSQP {} ({:?})",
                    cmp.ours,
                    cmp.slsqp,
                    cmp
                );
                assert!(cmp.ours_violation <= solver::FEASIBILITY_TOL, "{cmp:?}");
            }
        }
        c.decide(&sc, &mut out[..scene.len()]).unwrap();
        let mut cmd = vec![0.0; 8];
        for (j, v) in scene.iter().enumerate() {
            cmd[v.key] = out[j];
        }
        sim.step(&cmd);
    }
    assert_eq!(checked, 8);
}

#[test]
fn an_exhausted_budget_is_reported_and_still_gives_commands() {
    let vehicles = initial_scene(&EpisodeSpec::generate(1_000_002));
    for config in [VicsConfig::fallback(), VicsConfig::paper()] {
        let mut c = Vics::new(VicsConfig {
            budget_ms: 1e-6,
            ..config
        });
        let mut out = vec![f64::NAN; vehicles.len()];
        let info = c
            .decide(
                &Scene {
                    vehicles: &vehicles,
                    cycle: 0,
                },
                &mut out,
            )
            .unwrap();
        assert!(info.budget_exhausted, "{}", config.name);
        assert!(
            out.iter().all(|a| a.is_finite() && a.abs() <= 5.0),
            "{out:?}"
        );
    }
    // With time enough, the flag stays clear.
    let mut c = Vics::new(fallback_unhurried());
    let mut out = vec![0.0; vehicles.len()];
    let scene = Scene {
        vehicles: &vehicles,
        cycle: 0,
    };
    assert!(!c.decide(&scene, &mut out).unwrap().budget_exhausted);
}

#[test]
fn warm_starts_follow_the_vehicle_key_and_reset_clears_them() {
    let vehicles = initial_scene(&EpisodeSpec::generate(1_000_004));
    let mut c = Vics::new(fallback_unhurried());
    let mut out = vec![0.0; vehicles.len()];
    c.decide(
        &Scene {
            vehicles: &vehicles,
            cycle: 0,
        },
        &mut out,
    )
    .unwrap();
    let t_n = c.config().horizon_steps;
    let plan = c.last_plan().to_vec();
    // The same vehicles in reverse order: each gets its own shifted plan.
    let reversed: Vec<SceneVehicle> = vehicles.iter().rev().copied().collect();
    let warm = c.warm_start_for(&reversed);
    for (j, v) in reversed.iter().enumerate() {
        let i = vehicles.iter().position(|w| w.key == v.key).unwrap();
        let own = &plan[i * t_n..(i + 1) * t_n];
        let shifted: Vec<f64> = own[1..].iter().chain(&own[t_n - 1..]).copied().collect();
        assert_eq!(
            &warm[j * t_n..(j + 1) * t_n],
            shifted.as_slice(),
            "key {}",
            v.key
        );
    }
    assert!(warm.iter().any(|a| *a != 0.0));
    c.reset();
    assert!(c.warm_start_for(&vehicles).iter().all(|a| *a == 0.0));
}

#[test]
fn the_paper_variant_is_the_paper_formulation() {
    let vehicles = crowded_scene();
    let start = start_states(&vehicles);
    let p = Problem::build(&VicsConfig::paper(), &start, &[], &[], 0);
    // Only speed limits as constraints (the rows the acceleration bounds do not imply).
    assert!(p
        .rows
        .iter()
        .all(|r| matches!(r, Row::SpeedMax { .. } | Row::SpeedMin { .. })));
    assert_eq!(p.progress_weight, 0.0);
    assert_eq!(
        (p.w_v, p.w_a, p.v_d_mps, p.risk_h, p.risk_alpha),
        (1.0, 5.0, 8.0, 1000.0, 0.005)
    );
    assert_eq!(p.horizon, 20);
    // A risk pair for every pair of conflicting routes (same lane included), measured to
    // the conflict point on both sides, none for two vehicles on one route.
    let mut expected = 0;
    for i in 0..vehicles.len() {
        for j in i + 1..vehicles.len() {
            expected += usize::from(
                crate::scenario::conflict(vehicles[i].route, vehicles[j].route).is_some(),
            );
        }
    }
    assert_eq!(p.risk_pairs.len(), expected);
    for pair in &p.risk_pairs {
        assert!(pair.fixed_i.is_none());
        assert_eq!(pair.span_i.lo_m, pair.span_i.hi_m);
        assert_eq!(pair.span_i.past_gain, 1.0);
        assert_ne!(vehicles[pair.i].route, vehicles[pair.j].route);
    }
    // The speed rows left out are implied by the acceleration bounds: dropping them keeps
    // the feasible set (checked at the extremes of the box).
    for v in &start {
        for t in 1..=20usize {
            let reach = 0.5 * t as f64;
            let has_max = p.rows.iter().any(
                |r| matches!(*r, Row::SpeedMax { i, t: tt } if start[i].key == v.key && tt == t),
            );
            assert_eq!(has_max, v.speed_mps.min(10.0) + reach > 10.0 + 1e-12);
        }
    }
}

/// A clock that jumps `step` forward at every reading.
#[derive(Debug)]
struct Ticking {
    nanos: std::sync::atomic::AtomicU64,
    step: u64,
}

impl crate::control::clock::Clock for Ticking {
    fn now(&self) -> std::time::Duration {
        let n = self
            .nanos
            .fetch_add(self.step, std::sync::atomic::Ordering::Relaxed);
        std::time::Duration::from_nanos(n)
    }
}

#[test]
fn the_budget_is_measured_on_the_clock_the_caller_gives() {
    use crate::control::clock::ManualClock;
    use std::sync::Arc;
    let vehicles = initial_scene(&EpisodeSpec::generate(1_000_002));
    let scene = Scene {
        vehicles: &vehicles,
        cycle: 0,
    };
    let mut out = vec![0.0; vehicles.len()];
    // A clock that stands still never cuts a solve, however small the budget ...
    let mut frozen = Vics::new(VicsConfig::fallback().with_budget_ms(1e-6));
    frozen.set_clock(Arc::new(ManualClock::new()));
    assert!(!frozen.decide(&scene, &mut out).unwrap().budget_exhausted);
    // ... and gives the same commands as an unhurried solve on the wall clock.
    let mut wall = Vics::new(fallback_unhurried());
    let mut reference = vec![0.0; vehicles.len()];
    wall.decide(&scene, &mut reference).unwrap();
    assert_eq!(out, reference);
    // A clock that runs a second per reading exhausts a generous budget at once.
    let mut fast = Vics::new(fallback_unhurried());
    fast.set_clock(Arc::new(Ticking {
        nanos: Default::default(),
        step: 1_000_000_000,
    }));
    assert!(fast.decide(&scene, &mut out).unwrap().budget_exhausted);
    assert!(
        out.iter().all(|a| a.is_finite() && a.abs() <= 5.0),
        "{out:?}"
    );
}

#[test]
fn every_solver_says_why_it_stopped_and_returns_its_multipliers() {
    use solver::{Limits, Solver, WarmStart};
    let mut c = Vics::new(fallback_unhurried());
    let vehicles = crowded_scene();
    let scene = Scene {
        vehicles: &vehicles,
        cycle: 0,
    };
    let (problem, warm) = c.problem_for(&scene);
    assert!(!problem.rows.is_empty());
    let wall = crate::control::clock::WallClock::new();
    let unbounded = Deadline::after_ms(&wall, 3_600_000.0);
    let expired = Deadline::after_ms(&wall, 0.0);
    let limits = Limits {
        tolerance: 1e-4,
        max_iterations: 5000,
    };
    for kind in [SolverKind::BlockNewton, SolverKind::AugLagLbfgs] {
        let mut s = Solver::new(kind);
        let done = s.solve(
            &problem,
            warm.clone(),
            WarmStart::default(),
            limits,
            &unbounded,
        );
        assert_eq!(done.x.len(), problem.dim());
        assert_eq!(done.multipliers.len(), problem.rows.len(), "{kind:?}");
        assert!(done.multipliers.iter().all(|m| *m >= 0.0));
        assert!(done.penalty.is_some_and(|r| r >= 1000.0));
        assert!(
            matches!(
                done.termination,
                Termination::Converged | Termination::Stalled
            ),
            "{kind:?}: {:?}",
            done.termination
        );
        assert!(done.max_violation <= FEASIBILITY_TOL, "{kind:?}: {done:?}");
        // Warm-started from that solution, the solve still converges.
        let again = s.solve(
            &problem,
            done.x.clone(),
            WarmStart {
                multipliers: &done.multipliers,
                penalty: done.penalty,
            },
            limits,
            &unbounded,
        );
        assert!(!again.budget_exhausted() && again.max_violation <= FEASIBILITY_TOL);
        let cut = s.solve(
            &problem,
            warm.clone(),
            WarmStart::default(),
            limits,
            &expired,
        );
        assert_eq!(cut.termination, Termination::Deadline, "{kind:?}");
        assert!(cut.budget_exhausted() && cut.x.iter().all(|a| a.is_finite()));
        let one = Limits {
            max_iterations: 1,
            ..limits
        };
        let short = s.solve(
            &problem,
            warm.clone(),
            WarmStart::default(),
            one,
            &unbounded,
        );
        assert_eq!(short.termination, Termination::IterationLimit, "{kind:?}");
    }
    // SLSQP on three of the vehicles (its iterations grow like n^3).
    let t_n = problem.horizon;
    let warm = warm[..3 * t_n].to_vec();
    let paper = Problem::build(&VicsConfig::paper(), &problem.start[..3], &[], &warm, 0);
    let mut s = Solver::new(SolverKind::Slsqp);
    let sqp = Limits {
        tolerance: 1e-9,
        max_iterations: 2000,
    };
    let done = s.solve(&paper, warm.clone(), WarmStart::default(), sqp, &unbounded);
    assert!(done.multipliers.is_empty() && done.penalty.is_none());
    assert_eq!(done.termination, Termination::Converged);
    let cut = s.solve(&paper, warm, WarmStart::default(), sqp, &expired);
    assert_eq!(cut.termination, Termination::Deadline);
}
