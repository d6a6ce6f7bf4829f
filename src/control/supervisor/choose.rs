//! The supervised command of one vehicle: the proposed one if it keeps the property, else
//! the largest acceleration below it that does (the property is monotone in the command:
//! a harder brake never moves the upper envelope forward), else full braking.

use super::envelope::{
    upper_after_command, NoiseBound, ENVELOPE_LEN, FLOOR_SLACK_M, HORIZON_STEPS,
};
use crate::control::SceneVehicle;
use crate::scenario::params::ACCEL_MAX_MPS2;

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
/// steps after the next cycle).
pub fn keeps_bound(
    v: &SceneVehicle,
    accel_mps2: f64,
    bound: &[f64; ENVELOPE_LEN],
    noise: &NoiseBound,
    slack_m: f64,
) -> bool {
    let mut up = [0.0; HORIZON_STEPS + 1];
    upper_after_command(v.s_m, v.speed_mps, accel_mps2, noise, &mut up);
    up.iter().zip(&bound[1..]).all(|(u, b)| u + slack_m <= *b)
}

/// The supervised command of vehicle `v` for the proposed command, against its combined
/// bound (the tightest over the vehicles it yields to).
pub fn choose(
    v: &SceneVehicle,
    proposed_mps2: f64,
    bound: &[f64; ENVELOPE_LEN],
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
    if !keeps_bound(v, lo, bound, noise, FLOOR_SLACK_M) {
        // Braking is the best there is; the state is outside the property only if braking
        // breaks it even without the slack (else the slack is being used up).
        return Decision::Replace {
            accel_mps2: lo,
            was_unsafe: !keeps_bound(v, lo, bound, noise, 0.0),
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

/// [`choose`] against the stricter `strict` bound (hold before the first stretch, not
/// inside the box) where full braking can keep it, else against the property's `bound`.
pub fn choose_not_blocking(
    v: &SceneVehicle,
    proposed_mps2: f64,
    strict: &[f64; ENVELOPE_LEN],
    bound: &[f64; ENVELOPE_LEN],
    noise: &NoiseBound,
) -> Decision {
    if keeps_bound(v, -ACCEL_MAX_MPS2, strict, noise, FLOOR_SLACK_M) {
        choose(v, proposed_mps2, strict, noise)
    } else {
        choose(v, proposed_mps2, bound, noise)
    }
}
