//! The supervised command of one vehicle: the proposed one if it keeps the property, else
//! the largest acceleration below it that does, to within 1 mm/s^2 (the property is
//! monotone in the command: a harder brake never moves the upper envelope forward), else
//! full braking.

#[cfg(doc)]
use super::envelope::upper_after_command;
use super::envelope::{brake_step, NoiseBound, ENVELOPE_LEN, FLOOR_SLACK_M};
use crate::control::SceneVehicle;
use crate::scenario::dynamics::step_prior;
use crate::scenario::params::{ACCEL_MAX_MPS2, SPEED_MAX_MPS};

/// Most solver steps between full braking and the proposed command.
const SOLVE_STEPS: u32 = 24;
/// The solver stops once the safe and the unsafe command are this close (m/s^2).
const SOLVE_TOLERANCE_MPS2: f64 = 1e-3;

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

/// Least room (m) that command `accel_mps2` leaves between the vehicle's upper envelope,
/// one cycle on, and `bound` (read one step ahead: `bound[t + 1]` bounds the position `t`
/// steps after the next cycle); `suffix_min[t]` is the least of `bound[t..]`, used once the
/// vehicle has stopped in the envelope (it stays put from there). Same positions as
/// [`upper_after_command`].
#[inline]
pub fn room_m(
    v: &SceneVehicle,
    accel_mps2: f64,
    bound: &[f64; ENVELOPE_LEN],
    suffix_min: &[f64; ENVELOPE_LEN],
    noise: &NoiseBound,
) -> f64 {
    let speed = v.speed_mps.clamp(0.0, SPEED_MAX_MPS);
    let (s1, v1) = step_prior(v.s_m, speed, accel_mps2);
    let (mut s, mut sp) = (s1 + noise.step_m(speed), v1);
    let mut margin = 0.0;
    let mut least = f64::INFINITY;
    for t in 1..ENVELOPE_LEN {
        let u = s + margin;
        if sp <= 0.0 {
            return least.min(suffix_min[t] - u);
        }
        least = least.min(bound[t] - u);
        margin += noise.step_m(sp);
        (s, sp) = brake_step(s, sp);
    }
    least
}

/// Least room (m) braking leaves, read from the vehicle's upper envelope now (`up[t + 1]`
/// is the upper envelope one cycle on after braking, Lemma 1 of docs/supervisor.md).
fn braking_room_m(up: &[f64; ENVELOPE_LEN], bound: &[f64; ENVELOPE_LEN]) -> f64 {
    up[1..]
        .iter()
        .zip(&bound[1..])
        .fold(f64::INFINITY, |least, (u, b)| least.min(b - u))
}

/// The supervised command of vehicle `v` for the proposed command, against its combined
/// bound (the tightest over the vehicles it yields to); `up` is its upper envelope now.
/// The largest safe command below the proposed one is found by regula falsi (Illinois)
/// on the room, which is continuous and decreasing in the command, always keeping a safe
/// lower end.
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
    let mut suffix_min = *bound;
    for t in (0..ENVELOPE_LEN - 1).rev() {
        suffix_min[t] = suffix_min[t].min(suffix_min[t + 1]);
    }
    let room = |a: f64| room_m(v, a, bound, &suffix_min, noise) - FLOOR_SLACK_M;
    let f_top = room(top);
    if f_top >= 0.0 {
        return if finite {
            Decision::Keep
        } else {
            Decision::Replace {
                accel_mps2: top,
                was_unsafe: false,
            }
        };
    }
    let braking = braking_room_m(up, bound);
    if braking < FLOOR_SLACK_M {
        // Braking is the best there is; the state is outside the property only if braking
        // breaks it even without the slack (else the slack is being used up).
        return Decision::Replace {
            accel_mps2: -ACCEL_MAX_MPS2,
            was_unsafe: braking < 0.0,
        };
    }
    let (mut lo, mut hi) = (-ACCEL_MAX_MPS2, top);
    let (mut f_lo, mut f_hi) = (braking - FLOOR_SLACK_M, f_top);
    let mut last_side = 0i8;
    for _ in 0..SOLVE_STEPS {
        if hi - lo <= SOLVE_TOLERANCE_MPS2 {
            break;
        }
        let mut x = hi - f_hi * (hi - lo) / (f_hi - f_lo);
        if !(x > lo && x < hi) {
            x = 0.5 * (lo + hi);
        }
        let f_x = room(x);
        if f_x >= 0.0 {
            (lo, f_lo) = (x, f_x);
            if last_side == 1 {
                f_hi *= 0.5;
            }
            last_side = 1;
        } else {
            (hi, f_hi) = (x, f_x);
            if last_side == -1 {
                f_lo *= 0.5;
            }
            last_side = -1;
        }
    }
    Decision::Replace {
        accel_mps2: lo,
        was_unsafe: false,
    }
}
