//! The supervised command of one vehicle: the proposed one if it keeps the property, else
//! the largest acceleration below it that does (the property is monotone in the command:
//! a harder brake never moves the upper envelope forward), else full braking.

#[cfg(doc)]
use super::envelope::upper_after_command;
use super::envelope::{NoiseBound, ENVELOPE_LEN, FLOOR_SLACK_M};
use crate::control::SceneVehicle;
use crate::scenario::dynamics::step_prior;
use crate::scenario::params::{ACCEL_MAX_MPS2, SPEED_MAX_MPS};

/// Bisection steps between full braking and the proposed command (10 m/s^2 / 2^14 = 0.6
/// mm/s^2 resolution).
const BISECTION_STEPS: u32 = 14;

/// What to do with a proposed command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// The proposed command keeps the property.
    Keep,
    /// Replace it.
    Replace {
        /// The command sent instead (m/s^2, within [-5, 5]).
        accel_mps2: f64,
        /// Not even full braking kept the property (the state was already outside it).
        was_unsafe: bool,
    },
}

/// For a vehicle that yields to nobody: keep the command, unless it is not a number
/// (brake then, as the vehicles would).
pub fn keep_or_brake_if_broken(proposed_mps2: f64) -> Decision {
    if proposed_mps2.is_finite() {
        Decision::Keep
    } else {
        Decision::Replace {
            accel_mps2: -ACCEL_MAX_MPS2,
            was_unsafe: false,
        }
    }
}

/// Whether command `accel_mps2` keeps the vehicle's upper envelope, one cycle on, at least
/// `slack_m` within `bound` (read one step ahead: `bound[t + 1]` bounds the position `t`
/// steps after the next cycle). Same values as [`upper_after_command`], stopping at the
/// first step that breaks the bound.
pub fn keeps_bound(
    v: &SceneVehicle,
    accel_mps2: f64,
    bound: &[f64; ENVELOPE_LEN],
    noise: &NoiseBound,
    slack_m: f64,
) -> bool {
    let speed = v.speed_mps.clamp(0.0, SPEED_MAX_MPS);
    let (s1, v1) = step_prior(v.s_m, speed, accel_mps2);
    let (mut s, mut sp) = (s1 + noise.step_m(speed), v1);
    let mut margin = 0.0;
    for b in &bound[1..] {
        if s + margin + slack_m > *b {
            return false;
        }
        margin += noise.step_m(sp);
        (s, sp) = step_prior(s, sp, -ACCEL_MAX_MPS2);
    }
    true
}

/// Whether braking keeps the bound, read from the vehicle's upper envelope now (`up[t + 1]`
/// is the upper envelope one cycle on after braking, Lemma 1 of docs/supervisor.md).
fn braking_keeps(up: &[f64; ENVELOPE_LEN], bound: &[f64; ENVELOPE_LEN], slack_m: f64) -> bool {
    up[1..].iter().zip(&bound[1..]).all(|(u, b)| u + slack_m <= *b)
}

/// The supervised command of vehicle `v` for the proposed command, against its combined
/// bound (the tightest over the vehicles it yields to); `up` is its upper envelope now.
pub fn choose(
    v: &SceneVehicle,
    proposed_mps2: f64,
    bound: &[f64; ENVELOPE_LEN],
    up: &[f64; ENVELOPE_LEN],
    noise: &NoiseBound,
) -> Decision {
    let finite = proposed_mps2.is_finite();
    let top = if finite {
        proposed_mps2.clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
    } else {
        -ACCEL_MAX_MPS2
    };
    if keeps_bound(v, top, bound, noise, FLOOR_SLACK_M) {
        return if finite {
            Decision::Keep
        } else {
            Decision::Replace {
                accel_mps2: top,
                was_unsafe: false,
            }
        };
    }
    let mut lo = -ACCEL_MAX_MPS2;
    if !braking_keeps(up, bound, FLOOR_SLACK_M) {
        // Braking is the best there is; the state is outside the property only if braking
        // breaks it even without the slack (else the slack is being used up).
        return Decision::Replace {
            accel_mps2: lo,
            was_unsafe: !braking_keeps(up, bound, 0.0),
        };
    }
    let mut hi = top;
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if keeps_bound(v, mid, bound, noise, FLOOR_SLACK_M) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Decision::Replace {
        accel_mps2: lo,
        was_unsafe: false,
    }
}
