//! The property itself, checked on a state: with the pair orders the supervisor would use
//! for it, every follower's upper braking envelope stays within its bound at every step of
//! the horizon. The supervisor keeps it; the property tests and debugging read it.

use super::bound::follower_bound_m;
use super::envelope::HORIZON_STEPS;
use super::Supervisor;
use crate::control::SceneVehicle;
use std::fmt;

/// Floating-point allowance of the check (m).
const CHECK_TOLERANCE_M: f64 = 1e-9;

/// A pair that breaks the property.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// The follower.
    pub follower: SceneVehicle,
    /// The vehicle it yields to.
    pub leader: SceneVehicle,
    /// Step ahead at which the follower's upper envelope passes its bound.
    pub step: usize,
    /// The follower's upper envelope there (m).
    pub upper_m: f64,
    /// Its bound there (m).
    pub bound_m: f64,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (a, b) = (&self.follower, &self.leader);
        write!(
            f,
            "{} #{} (s {:.3} m, v {:.3} m/s) yielding to {} #{} (s {:.3} m, v {:.3} m/s): upper envelope {:.4} m > bound {:.4} m {} steps ahead",
            a.route, a.key, a.s_m, a.speed_mps, b.route, b.key, b.s_m, b.speed_mps, self.upper_m, self.bound_m, self.step
        )
    }
}

impl Supervisor {
    /// Every pair of `vehicles` breaking the property, with the orders the supervisor would
    /// assign them now (its stored priority list is not changed).
    pub fn violations(&mut self, vehicles: &[SceneVehicle]) -> Vec<Violation> {
        self.prepare(vehicles);
        self.order(vehicles, super::OrderPass::Check);
        let mut out = Vec::new();
        for p in &self.pairs {
            let (up, low) = (&self.up[p.follower], &self.low[p.leader]);
            for t in 0..=HORIZON_STEPS {
                let bound = follower_bound_m(p, low[t]);
                if up[t] > bound + CHECK_TOLERANCE_M {
                    out.push(Violation {
                        follower: vehicles[p.follower],
                        leader: vehicles[p.leader],
                        step: t,
                        upper_m: up[t],
                        bound_m: bound,
                    });
                    break;
                }
            }
        }
        out
    }
}
