//! Braking envelopes: where a vehicle can be at each of the next steps if it brakes at
//! 5 m/s^2 from now on, with the position noise of every step within its bound.
//!
//! The lower envelope bounds from below where the vehicle can be whatever it is commanded
//! (braking is the slowest it can go, and a faster speed gains more than it adds to the
//! noise bound while `k * c1 < 1/2`); the upper envelope bounds from above where it ends up
//! if it brakes. See docs/supervisor.md.

use crate::scenario::dynamics::step_prior;
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S, SPEED_MAX_MPS};

/// Steps covered by an envelope: braking from 10 m/s at 5 m/s^2 stops within 20 steps.
pub const HORIZON_STEPS: usize = 20;

/// Length of an envelope array: steps `0..=HORIZON_STEPS + 1` (one more than the horizon,
/// so that a leader's envelope can be read one cycle ahead).
pub const ENVELOPE_LEN: usize = HORIZON_STEPS + 2;

/// Slack kept on every bound for the floor part of the follower's noise, `k * c2` per step
/// (m; the lower envelopes count the leader's floor themselves): at `k` up to 4 and
/// `c2 = 2e-7` m, a follower in the scene for up to 10,000 steps (17 minutes), every step's
/// floor noise at its bound against it, uses 8 mm (6 mm at the default `k = 3`).
pub const FLOOR_SLACK_M: f64 = 0.01;

/// Speed lost in one step of full braking (m/s).
const BRAKE_STEP_MPS: f64 = ACCEL_MAX_MPS2 * DT_S;

/// One step of full braking on the prior model: the same as `step_prior(s, v, -5)` (a
/// vehicle slower than 0.5 m/s stops within the step), without its general clamping.
#[inline]
pub fn brake_step(s_m: f64, speed_mps: f64) -> (f64, f64) {
    if speed_mps >= BRAKE_STEP_MPS {
        (
            s_m + speed_mps * DT_S - 0.5 * ACCEL_MAX_MPS2 * DT_S * DT_S,
            speed_mps - BRAKE_STEP_MPS,
        )
    } else {
        (s_m + 0.5 * speed_mps * DT_S, 0.0)
    }
}

/// The stated per-step noise bound: `|psi| <= k * (c1 * v * tau + c2)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseBound {
    /// Standard deviations covered per step (`k`).
    pub k_sigma: f64,
    /// Noise gain `c1` of the world protected against.
    pub noise_c1: f64,
    /// Noise floor `c2` (m).
    pub noise_c2_m: f64,
}

impl NoiseBound {
    /// Bound on the speed part of one step's position noise taken at speed `speed_mps`
    /// (m): `k * c1 * v * tau`. In the upper envelope the floor part (`k * c2` per step,
    /// 6e-7 m at `k = 3`) is left to [`FLOOR_SLACK_M`]: counted per step it would let a
    /// stopped vehicle's envelope creep forward from cycle to cycle without end. The lower
    /// envelope counts it ([`braking_envelope`]).
    #[inline]
    pub fn step_m(&self, speed_mps: f64) -> f64 {
        self.k_sigma * self.noise_c1 * speed_mps * DT_S
    }

    /// The whole stated bound of one step's noise, floor included (m):
    /// `k * (c1 * v * tau + c2)`.
    pub fn full_step_m(&self, speed_mps: f64) -> f64 {
        self.step_m(speed_mps) + self.k_sigma * self.noise_c2_m
    }

    /// Whether the bound keeps the envelopes sound (`k * c1 < 1/2`, see the proof).
    pub fn is_sound(&self) -> bool {
        self.k_sigma.is_finite()
            && self.k_sigma >= 0.0
            && self.noise_c1.is_finite()
            && self.noise_c1 >= 0.0
            && self.noise_c2_m.is_finite()
            && self.noise_c2_m >= 0.0
            && self.k_sigma * self.noise_c1 < 0.5
    }
}

/// Fills `out[t]` (t = 0..len) with the braking positions from `(s, v)` shifted by the
/// accumulated noise bound: `sign = -1` gives the lower envelope, `+1` the upper one.
///
/// The lower envelope counts each step's whole bound, floor included
/// ([`NoiseBound::full_step_m`]): a leader's floor noise then never puts it behind its
/// predicted envelope, which matters where a follower's bound jumps (at the leader's
/// stretch end). The upper envelope counts the speed part only ([`NoiseBound::step_m`]);
/// its floor is left to [`FLOOR_SLACK_M`].
#[inline]
pub fn braking_envelope(s_m: f64, speed_mps: f64, noise: &NoiseBound, sign: f64, out: &mut [f64]) {
    let (mut s, mut v) = (s_m, speed_mps.clamp(0.0, SPEED_MAX_MPS));
    let mut margin = 0.0;
    for slot in out.iter_mut() {
        *slot = s + sign * margin;
        margin += if sign < 0.0 {
            noise.full_step_m(v)
        } else {
            noise.step_m(v)
        };
        (s, v) = brake_step(s, v);
    }
}

/// Both envelopes from `(s, v)` in one pass: `low[t]` and `up[t]` as [`braking_envelope`]
/// gives them with `sign = -1` and `+1`.
#[inline]
pub fn braking_envelopes(
    s_m: f64,
    speed_mps: f64,
    noise: &NoiseBound,
    low: &mut [f64; ENVELOPE_LEN],
    up: &mut [f64; ENVELOPE_LEN],
) {
    let (mut s, mut v) = (s_m, speed_mps.clamp(0.0, SPEED_MAX_MPS));
    let (mut low_margin, mut up_margin) = (0.0, 0.0);
    for t in 0..ENVELOPE_LEN {
        low[t] = s - low_margin;
        up[t] = s + up_margin;
        let speed_part = noise.step_m(v);
        up_margin += speed_part;
        low_margin += speed_part + noise.k_sigma * noise.noise_c2_m;
        (s, v) = brake_step(s, v);
    }
}

/// One envelope of a vehicle after one step under command `accel_mps2` from `(s, v)`: the
/// noise-free next state shifted by this step's noise bound in the envelope's direction
/// (`sign = +1` upper, `-1` lower, as in [`braking_envelope`]), then braking. `out[t]`
/// bounds the position `t` steps after the next cycle.
#[inline]
fn envelope_after_command(
    (s_m, speed_mps): (f64, f64),
    accel_mps2: f64,
    noise: &NoiseBound,
    sign: f64,
    out: &mut [f64],
) {
    let v = speed_mps.clamp(0.0, SPEED_MAX_MPS);
    let (s1, v1) = step_prior(s_m, v, accel_mps2);
    let step_m = if sign < 0.0 {
        noise.full_step_m(v)
    } else {
        noise.step_m(v)
    };
    braking_envelope(s1 + sign * step_m, v1, noise, sign, out);
}

/// Upper envelope of a vehicle after one step under command `accel_mps2` from `(s, v)`:
/// the noise-free next state, plus this step's noise bound, then braking.
#[inline]
pub fn upper_after_command(s_m: f64, v_mps: f64, a_mps2: f64, n: &NoiseBound, out: &mut [f64]) {
    envelope_after_command((s_m, v_mps), a_mps2, n, 1.0, out);
}

/// Lower envelope of a vehicle after one step under command `accel_mps2` from `(s, v)`:
/// the noise-free next state, less this step's whole noise bound, then braking; it bounds
/// from below where the vehicle can be whatever it is commanded from then on.
#[inline]
pub fn lower_after_command(s_m: f64, v_mps: f64, a_mps2: f64, n: &NoiseBound, out: &mut [f64]) {
    envelope_after_command((s_m, v_mps), a_mps2, n, -1.0, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOISE: NoiseBound = NoiseBound {
        k_sigma: 4.0,
        noise_c1: 1.0 / 15.0,
        noise_c2_m: 2e-7,
    };

    #[test]
    fn braking_from_top_speed_stops_within_the_horizon() {
        let mut up = [0.0; ENVELOPE_LEN];
        braking_envelope(0.0, 10.0, &NOISE, 1.0, &mut up);
        // 10 m of braking plus at most 4/15 * 10.5 m of noise bound plus the c2 floor.
        let last = up[HORIZON_STEPS];
        assert!((10.0..10.0 + 2.81).contains(&last), "{last}");
        assert!(up.windows(2).all(|w| w[1] >= w[0]));
        // Stopped: the envelope stays put.
        assert_eq!(up[HORIZON_STEPS + 1], up[HORIZON_STEPS]);
    }

    #[test]
    fn the_lower_envelope_of_any_command_lies_above_that_of_braking() {
        // One step under command a then braking, against braking now, at every step ahead.
        let mut now = [0.0; ENVELOPE_LEN];
        let mut next = [0.0; ENVELOPE_LEN];
        for v10 in 0..=100 {
            let v = f64::from(v10) / 10.0;
            braking_envelope(3.0, v, &NOISE, -1.0, &mut now);
            for a10 in -50..=50 {
                let a = f64::from(a10) / 10.0;
                let (s1, v1) = step_prior(3.0, v, a);
                braking_envelope(s1 - NOISE.full_step_m(v), v1, &NOISE, -1.0, &mut next);
                for t in 0..ENVELOPE_LEN - 1 {
                    assert!(
                        next[t] >= now[t + 1] - 1e-12,
                        "v {v} a {a} t {t}: {} < {}",
                        next[t],
                        now[t + 1]
                    );
                }
            }
        }
    }

    #[test]
    fn a_brake_step_is_a_prior_step_at_full_braking() {
        for v1000 in 0..=10_000 {
            let v = f64::from(v1000) / 1000.0;
            let (s0, v0) = step_prior(2.0, v, -ACCEL_MAX_MPS2);
            let (s1, v1) = brake_step(2.0, v);
            assert!((s0 - s1).abs() < 1e-12 && (v0 - v1).abs() < 1e-12, "v {v}");
        }
    }

    #[test]
    fn braking_keeps_the_upper_envelope() {
        let mut now = [0.0; ENVELOPE_LEN];
        let mut next = [0.0; ENVELOPE_LEN];
        braking_envelope(7.0, 8.3, &NOISE, 1.0, &mut now);
        upper_after_command(7.0, 8.3, -5.0, &NOISE, &mut next);
        for t in 0..ENVELOPE_LEN - 1 {
            assert!((next[t] - now[t + 1]).abs() < 1e-12);
        }
    }

    #[test]
    fn soundness_condition() {
        assert!(NOISE.is_sound());
        assert!(!NoiseBound {
            k_sigma: 4.0,
            noise_c1: 1.0 / 6.0,
            noise_c2_m: 0.0
        }
        .is_sound());
    }
}
