//! Per-step solve time of VICS in closed loop on the default evaluation set (seeds 1000000..,
//! noise c1 = 1/30), one thread: `vics` (the fallback) over the first N episodes and
//! `vics-paper` (SLSQP) over fewer. Reports median, p99 and max of the decision time on
//! steps with all eight vehicles in the scene, and over all steps, plus the outcomes.
//! Percentiles by the crate's one rule (nearest rank, `crossway::stats`).
//!
//! `cargo bench --bench vics` (defaults: 100 episodes of `vics`, 3 of `vics-paper`).
//! Environment: `VICS_EPISODES`, `VICS_PAPER_EPISODES`, `VICS_FIRST_SEED`,
//! `VICS_BUDGET_MS` (applies to both; the paper's own solver ran unbounded, so
//! `VICS_PAPER_BUDGET_MS` defaults to 60000), `VICS_ONLY` (`vics` or `vics-paper`),
//! `VICS_VERBOSE=1` (one line per episode). Experiments on the fallback's settings (see
//! `fallback_with_overrides`), and the modes `VICS_TRACE=SEED` (print an episode),
//! `VICS_STATS=1` (solver statistics in closed loop) and `VICS_GAP=1` (our solver against
//! SLSQP on closed-loop states, `VICS_MAX_IT` iterations; `VICS_BUDGET_MS` is the closed
//! loop's budget there).
//!
//! `VICS_SCALE=1`: decision time against the number of vehicles in the scene, `vics`
//! beside `fcfs`, on random scenes of `VICS_SCALE_SIZES` vehicles (default
//! 2,4,8,12,16,20; 30 needs eight in some lane, which these gaps rarely allow) spread along the four approach lanes (entrances in turn, routes at
//! random: several per lane and per route), each at least
//! the geometric gap, the standstill gap and a headway behind its leader (`VICS_SCALE_SCENES`
//! scenes per size, default 20, seeded); each scene is driven for 10 cycles with the prior
//! model, warm-started from cycle to cycle; p50/p99/max per size over all of them.

use crossway::control::vics::{Vics, VicsConfig};
use crossway::control::{ControlError, Controller, DecisionInfo, Scene};
use crossway::eval::EpisodeRunner;
use crossway::scenario::{EpisodeSpec, Outcome, Simulator, WorldParams};
use crossway::stats::{nearest_rank, sort};

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn report(label: &str, mut times: Vec<f64>) {
    sort(&mut times);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    println!(
        "  {label}: {} steps, median {:.3} ms, p99 {:.3} ms, max {:.3} ms, mean {:.3} ms",
        times.len(),
        nearest_rank(&times, 0.50) * 1e3,
        nearest_rank(&times, 0.99) * 1e3,
        times.last().copied().unwrap_or(f64::NAN) * 1e3,
        mean * 1e3
    );
}

fn run(name: &str, config: VicsConfig, first: u64, episodes: u64, verbose: bool) {
    let controller = Vics::new(config);
    let budget = controller.config().budget_ms;
    run_controller(name, Box::new(controller), budget, first, episodes, verbose);
}

/// A controller that notes how many vehicles each decision saw (for the 8-vehicle figure).
struct CountingVehicles<'a> {
    inner: &'a mut dyn Controller,
    vehicles: Vec<usize>,
}

impl Controller for CountingVehicles<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn reset(&mut self) {
        self.vehicles.clear();
        self.inner.reset();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        self.vehicles.push(scene.vehicles.len());
        self.inner.decide(scene, accel_mps2)
    }
}

fn run_controller(
    name: &str,
    mut controller: Box<dyn Controller>,
    budget: f64,
    first: u64,
    episodes: u64,
    verbose: bool,
) {
    let mut runner = EpisodeRunner::new(WorldParams::default());
    let mut counting = CountingVehicles {
        inner: controller.as_mut(),
        vehicles: Vec::new(),
    };
    let mut eight = Vec::new();
    let mut all = Vec::new();
    let (mut ok, mut coll, mut tout, mut len_sum, mut exhausted) = (0u32, 0u32, 0u32, 0u64, 0u32);
    let mut failed = 0u32;
    for k in 0..episodes {
        let spec = EpisodeSpec::generate(first + k);
        let r = match runner.run(&mut counting, &spec, None) {
            Ok(r) => r,
            Err(e) => {
                println!("  seed {}: {e}", first + k);
                failed += 1;
                continue;
            }
        };
        for (t, n) in r.compute_s.iter().zip(&counting.vehicles) {
            all.push(*t);
            if *n == 8 {
                eight.push(*t);
            }
        }
        exhausted += r.budget_exhausted_steps;
        match r.outcome {
            Outcome::Success => {
                ok += 1;
                len_sum += u64::from(r.length_steps);
            }
            Outcome::Collision => coll += 1,
            Outcome::Timeout => tout += 1,
        }
        if verbose {
            let mut t = r.compute_s.clone();
            sort(&mut t);
            println!(
                "  seed {} {:?} steps {} median {:.2} ms max {:.2} ms exhausted {}",
                first + k,
                r.outcome,
                r.length_steps,
                nearest_rank(&t, 0.50) * 1e3,
                t.last().copied().unwrap_or(0.0) * 1e3,
                r.budget_exhausted_steps
            );
        }
    }
    println!(
        "{name} ({} episodes from seed {first}, budget {} ms): success {ok}, collisions {coll}, timeouts {tout}, controller errors {failed}, mean length over successes {:.2} steps, budget exhausted on {exhausted} steps",
        episodes,
        budget,
        len_sum as f64 / ok.max(1) as f64
    );
    report("decision time, 8 vehicles", eight);
    report("decision time, all steps", all);
}

/// Prints the scene every `every` steps of one episode (diagnostics).
fn trace(config: VicsConfig, seed: u64, every: u32) {
    use crossway::control::simulator_scene;
    let mut c = Vics::new(config);
    let mut fcfs = crossway::control::fcfs::Fcfs::default();
    let use_fcfs = env_or("VICS_TRACE_FCFS", 0u32) == 1;
    let mut sim = Simulator::new(WorldParams::default());
    sim.reset(&EpisodeSpec::generate(seed));
    let mut out = [0.0; 8];
    let mut cmd = vec![0.0; 8];
    loop {
        let mut scene = Vec::new();
        simulator_scene(sim.vehicles(), &mut scene);
        let sc = Scene {
            vehicles: &scene,
            cycle: sim.steps() as u64,
        };
        if use_fcfs {
            let _ = fcfs.decide(&sc, &mut out[..scene.len()]);
        } else {
            let _ = c.decide(&sc, &mut out[..scene.len()]);
        }
        cmd.iter_mut().for_each(|x| *x = 0.0);
        for (j, v) in scene.iter().enumerate() {
            cmd[v.key] = out[j];
        }
        if sim.steps().is_multiple_of(every) {
            let o = c.last_solve();
            println!(
                "step {} obj {:.1} viol {:.3} it {} stop {:?}",
                sim.steps(),
                o.objective,
                o.max_violation,
                o.iterations,
                o.termination
            );
            for (j, v) in scene.iter().enumerate() {
                println!(
                    "   {} {} s {:.2} (entry {:.1} exit {:.1}) v {:.2} a {:.2}",
                    v.key,
                    v.route,
                    v.s_m,
                    v.route.box_entry_s_m(),
                    v.route.box_exit_s_m(),
                    v.speed_mps,
                    out[j]
                );
            }
            if env_or("VICS_TRACE_ROWS", 0u32) == 1 {
                let (p, _) = c.problem_for(&sc);
                for (row, id) in p.rows.iter().zip(&p.row_ids) {
                    use crossway::control::vics::problem::Row;
                    match row {
                        Row::Past { t, s_m, .. } => println!(
                            "     key {} past {:.2} at t {} (for {:?})",
                            id.key, s_m, t, id.other
                        ),
                        Row::Before { t, s_m, .. } => println!(
                            "     key {} before {:.2} at t {} (for {:?})",
                            id.key, s_m, t, id.other
                        ),
                        Row::StopBefore { s_m, .. } => println!(
                            "     key {} stop before {:.2} (for {:?})",
                            id.key, s_m, id.other
                        ),
                        _ => {}
                    }
                }
            }
        }
        let r = sim.step(&cmd);
        if let Some(o) = r.outcome {
            println!("outcome {:?} at {}", o, sim.steps());
            break;
        }
    }
}

/// Experiment overrides of the fallback's settings (`VICS_WP`, `VICS_HEADWAY_S`,
/// `VICS_GAP_M`, `VICS_MARGIN_M`, `VICS_STOP_DECEL`, `VICS_PAST_GAIN`, `VICS_TOL`,
/// `VICS_MAX_IT`, `VICS_ALPHA`, `VICS_H`).
fn fallback_with_overrides() -> VicsConfig {
    let mut c = VicsConfig::fallback();
    c.progress_weight_per_m = env_or("VICS_WP", c.progress_weight_per_m);
    c.progress_lookahead_s = env_or("VICS_LOOKAHEAD_S", c.progress_lookahead_s);
    if let Some(cf) = c.car_following.as_mut() {
        cf.headway_s = env_or("VICS_HEADWAY_S", cf.headway_s);
        cf.standstill_gap_m = env_or("VICS_GAP_M", cf.standstill_gap_m);
    }
    if let Some(ex) = c.exclusion.as_mut() {
        ex.margin_m = env_or("VICS_MARGIN_M", ex.margin_m);
        ex.stop_decel_mps2 = env_or("VICS_STOP_DECEL", ex.stop_decel_mps2);
        if env_or("VICS_RANK_ENTRY", 0u32) == 1 {
            ex.priority = crossway::control::vics::PriorityRule::BoxEntry;
        }
    }
    if let crossway::control::vics::RiskDistance::ToStretch { past_gain } = &mut c.risk_distance {
        *past_gain = env_or("VICS_PAST_GAIN", *past_gain);
    }
    c.tolerance = env_or("VICS_TOL", c.tolerance);
    if env_or("VICS_LBFGS", 0u32) == 1 {
        c.solver = crossway::control::vics::SolverKind::AugLagLbfgs;
    }
    c.risk_to_yielding = env_or("VICS_RISK_YIELD", 1u32) == 1;
    c.max_iterations = env_or("VICS_MAX_IT", c.max_iterations);
    c.weights.risk_alpha_per_m2 = env_or("VICS_ALPHA", c.weights.risk_alpha_per_m2);
    // Ablations: take one documented change back out.
    if env_or("VICS_NO_CAR_FOLLOWING", 0u32) == 1 {
        c.car_following = None;
    }
    if env_or("VICS_NO_EXCLUSION", 0u32) == 1 {
        c.exclusion = None;
    }
    if env_or("VICS_RISK_AT_POINT", 0u32) == 1 {
        c.risk_distance = crossway::control::vics::RiskDistance::ToPoint;
    }
    c.weights.risk_h = env_or("VICS_H", c.weights.risk_h);
    c
}

/// Our solver against SLSQP on closed-loop states of `vics` (every `every`-th step of
/// the first `episodes` episodes), on the fallback's problem and on the paper's.
fn gap(first: u64, episodes: u64, every: u32) {
    use crossway::control::simulator_scene;
    use crossway::control::vics::compare::compare_with_slsqp;
    use crossway::control::vics::problem::Problem;
    // The closed loop's budget (`VICS_BUDGET_MS`, default 50 ms): with the default, solves
    // cut short on a loaded machine change the states met, and so the gap's median from
    // run to run; a large budget makes the states independent of the machine.
    let budget = env_or("VICS_BUDGET_MS", crossway::control::vics::DEFAULT_BUDGET_MS);
    let config = VicsConfig::fallback().with_budget_ms(budget);
    let paper = VicsConfig::paper();
    let mut c = Vics::new(config);
    let mut sim = Simulator::new(WorldParams::default());
    let mut gaps = [Vec::new(), Vec::new()];
    let mut worst_violation = [[0.0f64; 2]; 2];
    for k in 0..episodes {
        sim.reset(&EpisodeSpec::generate(first + k));
        c.reset();
        let mut out = [0.0; 8];
        let mut cmd = vec![0.0; 8];
        loop {
            let mut scene = Vec::new();
            simulator_scene(sim.vehicles(), &mut scene);
            let sc = Scene {
                vehicles: &scene,
                cycle: sim.steps() as u64,
            };
            if sim.steps().is_multiple_of(every) && scene.len() >= 2 {
                let (fallback, warm) = c.problem_for(&sc);
                let paper_problem = Problem::build(&paper, &fallback.start, &[], &warm, sc.cycle);
                for (idx, p) in [fallback, paper_problem].iter().enumerate() {
                    let tol = env_or("VICS_TOL", config.tolerance);
                    let it = env_or("VICS_MAX_IT", config.max_iterations);
                    let cmp = compare_with_slsqp(p, &warm, config.solver, tol, it);
                    gaps[idx].push(cmp.relative_gap());
                    worst_violation[idx][0] = worst_violation[idx][0].max(cmp.ours_violation);
                    worst_violation[idx][1] = worst_violation[idx][1].max(cmp.slsqp_violation);
                }
            }
            let _ = c.decide(&sc, &mut out[..scene.len()]);
            cmd.iter_mut().for_each(|x| *x = 0.0);
            for (j, v) in scene.iter().enumerate() {
                cmd[v.key] = out[j];
            }
            if sim.step(&cmd).outcome.is_some() {
                break;
            }
        }
    }
    for (idx, name) in ["fallback problem", "paper problem"].iter().enumerate() {
        let g = &mut gaps[idx];
        sort(g);
        let worse = g.iter().filter(|&&x| x > 1e-4).count();
        println!(
            "gap ours vs SLSQP on the {name}: {} states, relative gap (ours - slsqp)/|slsqp| median {:.2e}, p99 {:.2e}, max {:.2e}, min {:.2e}; ours worse by > 1e-4 on {worse}; largest violation ours {:.4}, slsqp {:.4}",
            g.len(),
            nearest_rank(g, 0.50),
            nearest_rank(g, 0.99),
            g.last().copied().unwrap_or(f64::NAN),
            g.first().copied().unwrap_or(f64::NAN),
            worst_violation[idx][0],
            worst_violation[idx][1]
        );
    }
}

/// Closed-loop statistics of the fallback's solves: iterations, violations, objective gap
/// to SLSQP with the controller's own warm multipliers.
fn stats(first: u64, episodes: u64, with_gap: bool) {
    use crossway::control::simulator_scene;
    use crossway::control::vics::compare::compare_with_slsqp;
    let config = fallback_with_overrides();
    let mut c = Vics::new(config);
    let mut sim = Simulator::new(WorldParams::default());
    let (mut its, mut viols, mut gaps) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..episodes {
        sim.reset(&EpisodeSpec::generate(first + k));
        c.reset();
        let mut out = [0.0; 8];
        let mut cmd = vec![0.0; 8];
        loop {
            let mut scene = Vec::new();
            simulator_scene(sim.vehicles(), &mut scene);
            let sc = Scene {
                vehicles: &scene,
                cycle: sim.steps() as u64,
            };
            let probe = if with_gap && sim.steps().is_multiple_of(5) && scene.len() >= 2 {
                Some(c.problem_for(&sc))
            } else {
                None
            };
            let t0 = std::time::Instant::now();
            let _ = c.decide(&sc, &mut out[..scene.len()]);
            let dt_ms = t0.elapsed().as_secs_f64() * 1e3;
            let o = c.last_solve();
            if dt_ms > 20.0 && env_or("VICS_STATS_SLOW", 0u32) == 1 {
                println!("slow: seed {} step {} vehicles {} {:.1} ms iterations {} violation {:.2e} groups {:?}", first + k, sim.steps(), scene.len(), dt_ms, o.iterations, o.max_violation, c.last_groups());
            }
            if o.max_violation > 0.02 && env_or("VICS_STATS_SHOW", 0u32) == 1 {
                println!(
                    "seed {} step {} vehicles {} violation {:.3} iterations {}",
                    first + k,
                    sim.steps(),
                    scene.len(),
                    o.max_violation,
                    o.iterations
                );
            }
            if scene.len() == 8 {
                its.push(o.iterations as f64);
                viols.push(o.max_violation);
            }
            if let Some((p, warm)) = probe {
                let cmp = compare_with_slsqp(
                    &p,
                    &warm,
                    config.solver,
                    config.tolerance,
                    config.max_iterations,
                );
                // Our side as the controller solved it (warm multipliers): its objective.
                gaps.push((o.objective - cmp.slsqp) / cmp.slsqp.abs().max(1.0));
            }
            cmd.iter_mut().for_each(|x| *x = 0.0);
            for (j, v) in scene.iter().enumerate() {
                cmd[v.key] = out[j];
            }
            if sim.step(&cmd).outcome.is_some() {
                break;
            }
        }
    }
    for (name, v) in [
        ("iterations (8 vehicles)", &mut its),
        ("max violation (8 vehicles)", &mut viols),
        ("gap to SLSQP", &mut gaps),
    ] {
        sort(v);
        println!(
            "{name}: n {} median {:.3e} p90 {:.3e} p99 {:.3e} max {:.3e}",
            v.len(),
            nearest_rank(v, 0.50),
            nearest_rank(v, 0.90),
            nearest_rank(v, 0.99),
            v.last().copied().unwrap_or(f64::NAN)
        );
    }
}

/// A random scene of `n` vehicles on the approaches: entrances in turn, routes drawn within
/// them, each lane's
/// front vehicle 2 to 14 m before the box, the others behind it at least the geometric gap
/// plus 0.5 m plus 0.1 s of their speed, the lane's remaining room shared out at random.
fn spread_scene(
    n: usize,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Vec<crossway::control::SceneVehicle> {
    use crossway::scenario::lanes::follow_gap_m;
    use crossway::scenario::params::APPROACH_M;
    use crossway::scenario::{Arm, Route};
    use rand::Rng;
    loop {
        let mut out = Vec::with_capacity(n);
        let mut ok = true;
        let routes: Vec<Route> = (0..n)
            .map(|_| Route::ALL[rng.random_range(0..12)])
            .collect();
        for arm in Arm::ALL {
            let lane: Vec<Route> = routes
                .iter()
                .copied()
                .filter(|r| r.entrance() == arm)
                .collect();
            if lane.is_empty() {
                continue;
            }
            let speeds: Vec<f64> = lane.iter().map(|_| rng.random_range(2.0..8.0)).collect();
            let front_m = APPROACH_M - rng.random_range(2.0..14.0);
            let least: Vec<f64> = (1..lane.len())
                .map(|k| follow_gap_m(lane[k - 1], lane[k]) + 0.5 + 0.1 * speeds[k])
                .collect();
            let room = front_m - least.iter().sum::<f64>();
            if room < 0.0 {
                ok = false;
                break;
            }
            let weights: Vec<f64> = (0..lane.len())
                .map(|_| rng.random_range(0.0..1.0))
                .collect();
            let total: f64 = weights.iter().sum::<f64>().max(1e-9);
            let mut s = front_m;
            for k in 0..lane.len() {
                if k > 0 {
                    s -= least[k - 1] + room * weights[k] / total;
                }
                out.push(crossway::control::SceneVehicle {
                    key: out.len(),
                    route: lane[k],
                    s_m: s.max(0.0),
                    speed_mps: speeds[k],
                });
            }
        }
        if ok {
            return out;
        }
    }
}

/// Times `controller` over `cycles` cycles from `scene`, moving the vehicles with the prior
/// model; pushes each decision's time (s) and returns how many ran out of budget.
fn time_cycles(
    controller: &mut dyn Controller,
    mut vehicles: Vec<crossway::control::SceneVehicle>,
    cycles: u64,
    times: &mut Vec<f64>,
) -> u32 {
    use crossway::scenario::dynamics::step_prior;
    controller.reset();
    let mut out = vec![0.0; vehicles.len()];
    let mut exhausted = 0;
    for cycle in 0..cycles {
        let scene = Scene {
            vehicles: &vehicles,
            cycle,
        };
        let t0 = std::time::Instant::now();
        let info = controller.decide(&scene, &mut out);
        times.push(t0.elapsed().as_secs_f64());
        match info {
            Ok(i) => exhausted += u32::from(i.budget_exhausted),
            Err(e) => {
                println!("  {}: {e}", controller.name());
                break;
            }
        }
        for (v, a) in vehicles.iter_mut().zip(&out) {
            (v.s_m, v.speed_mps) = step_prior(v.s_m, v.speed_mps, *a);
        }
    }
    exhausted
}

/// Decision time by scene size, `vics` beside `fcfs` (see the module doc).
fn scale() {
    use rand::SeedableRng;
    let sizes: Vec<usize> = std::env::var("VICS_SCALE_SIZES")
        .unwrap_or_else(|_| "2,4,8,12,16,20".into())
        .split(',')
        .filter_map(|x| x.trim().parse().ok())
        .collect();
    let scenes: u64 = env_or("VICS_SCALE_SCENES", 20);
    let cycles = 10;
    let mut vics = Vics::new(VicsConfig::fallback());
    let mut fcfs = crossway::control::fcfs::Fcfs::default();
    println!(
        "vehicles  scenes  decisions | vics p50 ms  p99 ms  max ms  budget cut | fcfs p50 ms  p99 ms  max ms"
    );
    for &n in &sizes {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
        let (mut tv, mut tf, mut cut) = (Vec::new(), Vec::new(), 0);
        for _ in 0..scenes {
            let scene = spread_scene(n, &mut rng);
            cut += time_cycles(&mut vics, scene.clone(), cycles, &mut tv);
            time_cycles(&mut fcfs, scene, cycles, &mut tf);
        }
        sort(&mut tv);
        sort(&mut tf);
        let ms = |t: &[f64], q: f64| nearest_rank(t, q) * 1e3;
        println!(
            "{n:>8}  {scenes:>6}  {:>9} | {:>11.3} {:>7.3} {:>7.3} {:>11} | {:>11.4} {:>7.4} {:>7.4}",
            tv.len(),
            ms(&tv, 0.5),
            ms(&tv, 0.99),
            ms(&tv, 1.0),
            cut,
            ms(&tf, 0.5),
            ms(&tf, 0.99),
            ms(&tf, 1.0),
        );
    }
}

fn main() {
    if env_or("VICS_SCALE", 0u32) == 1 {
        scale();
        return;
    }
    if env_or("VICS_STATS", 0u32) == 1 {
        stats(
            env_or("VICS_FIRST_SEED", 1_000_000),
            env_or("VICS_EPISODES", 20),
            env_or("VICS_STATS_GAP", 0u32) == 1,
        );
        return;
    }
    if env_or("VICS_GAP", 0u32) == 1 {
        gap(
            env_or("VICS_FIRST_SEED", 1_000_000),
            env_or("VICS_EPISODES", 3),
            env_or("VICS_GAP_EVERY", 10),
        );
        return;
    }
    if let Ok(seed) = std::env::var("VICS_TRACE") {
        let seed: u64 = seed.parse().unwrap_or(1_000_000);
        let every: u32 = env_or("VICS_TRACE_EVERY", 10);
        let config = if env_or("VICS_TRACE_PAPER", 0u32) == 1 {
            VicsConfig::paper()
        } else {
            fallback_with_overrides()
        };
        trace(config, seed, every);
        return;
    }
    let first: u64 = env_or("VICS_FIRST_SEED", 1_000_000);
    let episodes: u64 = env_or("VICS_EPISODES", 100);
    let paper_episodes: u64 = env_or("VICS_PAPER_EPISODES", 3);
    let budget: f64 = env_or("VICS_BUDGET_MS", crossway::control::vics::DEFAULT_BUDGET_MS);
    let paper_budget: f64 = env_or("VICS_PAPER_BUDGET_MS", 60_000.0);
    let only: String = env_or("VICS_ONLY", String::new());
    let verbose = env_or("VICS_VERBOSE", 0u32) == 1;
    if only.is_empty() || only == "vics" {
        run(
            "vics",
            fallback_with_overrides().with_budget_ms(budget),
            first,
            episodes,
            verbose,
        );
    }
    if only == "fcfs" {
        let fcfs = crossway::control::fcfs::Fcfs::default();
        run_controller("fcfs", Box::new(fcfs), 0.0, first, episodes, verbose);
    }
    if only.is_empty() || only == "vics-paper" {
        run(
            "vics-paper",
            VicsConfig::paper().with_budget_ms(paper_budget),
            first,
            paper_episodes,
            verbose,
        );
    }
}
