//! VICS in closed loop through the evaluation harness (`crossway::eval`): the default
//! episodes, and scenes with any routes and several vehicles per route and per lane.

use crossway::control::vics::{Vics, VicsConfig};
use crossway::eval::{run_episode, EpisodeResult};
use crossway::scenario::params::APPROACH_M;
use crossway::scenario::{EpisodeSpec, InitialVehicle, Outcome, Route, WorldParams};

/// The fallback with a budget far beyond what it needs, so that the tests do not depend on
/// the machine's speed (the iteration caps bound the work).
fn fallback_unhurried() -> VicsConfig {
    VicsConfig::fallback().with_budget_ms(10_000.0)
}

fn run(controller: &mut Vics, spec: &EpisodeSpec) -> EpisodeResult {
    run_episode(controller, spec, &WorldParams::default(), None)
        .unwrap_or_else(|e| panic!("seed {}: {e}", spec.seed))
}

fn spec_of(vehicles: &[(Route, f64, f64)]) -> EpisodeSpec {
    EpisodeSpec {
        seed: 77,
        vehicles: vehicles
            .iter()
            .enumerate()
            .map(|(slot, &(route, s, v))| InitialVehicle { slot, route, s, v })
            .collect(),
    }
}

#[test]
fn fallback_gets_the_default_episodes_through_without_collision() {
    let mut c = Vics::new(fallback_unhurried());
    for seed in 1_000_000..1_000_006 {
        let r = run(&mut c, &EpisodeSpec::generate(seed));
        assert_eq!(
            r.outcome,
            Outcome::Success,
            "seed {seed} after {} steps",
            r.length_steps
        );
        assert!(
            r.length_steps < 120,
            "seed {seed}: {} steps",
            r.length_steps
        );
    }
}

#[test]
fn fallback_serves_any_routes_and_shared_routes() {
    let a = APPROACH_M;
    let cases: Vec<Vec<(Route, f64, f64)>> = vec![
        // Two, then three vehicles on one route, close behind each other.
        vec![
            (Route::DL, a - 6.0, 7.0),
            (Route::DL, a - 14.0, 8.0),
            (Route::RL, a - 10.0, 6.0),
        ],
        vec![
            (Route::UD, a - 2.0, 5.0),
            (Route::UD, a - 9.0, 7.0),
            (Route::UD, a - 17.0, 8.0),
        ],
        // Routes outside the eight slots, opposing left turns that only touch.
        vec![
            (Route::DL, a - 8.0, 7.0),
            (Route::UR, a - 8.0, 7.0),
            (Route::RD, a - 9.0, 6.0),
            (Route::LU, a - 9.0, 6.0),
            (Route::DU, a - 20.0, 8.0),
            (Route::LR, a - 15.0, 8.0),
        ],
        // All twelve routes at once, three vehicles per approach.
        Route::ALL
            .iter()
            .enumerate()
            .map(|(k, &r)| (r, a - 6.0 - 8.0 * (k % 3) as f64, 6.0))
            .collect(),
    ];
    for vehicles in cases {
        let spec = spec_of(&vehicles);
        assert!(spec.validate().is_ok());
        let mut c = Vics::new(fallback_unhurried());
        let r = run(&mut c, &spec);
        assert_eq!(
            r.outcome,
            Outcome::Success,
            "{vehicles:?} after {} steps",
            r.length_steps
        );
    }
}
