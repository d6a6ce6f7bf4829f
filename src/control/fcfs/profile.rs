//! The speed-profile family `fcfs` plans with, and the search for its earliest member that
//! keeps to a vehicle's bounds.
//!
//! A member is fixed by one number, the delay `lambda_s`: the speed at time `t` is
//! `min(10, max(v0 - 5 t, 5 (t - lambda_s), 0))`, i.e. brake at full rate, then accelerate
//! at full rate along the line that started from rest at `lambda_s` (the full-acceleration
//! profile delayed by `lambda_s`). `lambda_s = -v0 / 5` is plain full acceleration,
//! `lambda_s = inf` is braking to a stop. Speeds and positions fall pointwise as
//! `lambda_s` grows, so every bound of the form "position (or stopping point) at step `k` at
//! most `x`" that holds for one delay holds for every larger one: the earliest feasible
//! delay is found by bisection.

use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S, SPEED_MAX_MPS};

/// Delay resolution of the bisection (s).
const DELAY_TOLERANCE_S: f64 = 0.004;
/// First trial delay beyond full acceleration (s), doubled until feasible.
const FIRST_DELAY_STEP_S: f64 = 0.25;

/// Speed of the profile with delay `lambda_s` at time `t_s` from initial speed `v0_mps`.
#[inline]
pub fn profile_speed_mps(v0_mps: f64, lambda_s: f64, t_s: f64) -> f64 {
    let brake = v0_mps - ACCEL_MAX_MPS2 * t_s;
    let go = ACCEL_MAX_MPS2 * (t_s - lambda_s);
    // max/min rather than clamp: a NaN input gives 0, not NaN.
    #[allow(clippy::manual_clamp)]
    let speed_mps = brake.max(go).max(0.0).min(SPEED_MAX_MPS);
    speed_mps
}

/// Distance a vehicle at `speed_mps` needs to stop at full braking (m).
#[inline]
pub fn stopping_distance_m(speed_mps: f64) -> f64 {
    speed_mps * speed_mps / (2.0 * ACCEL_MAX_MPS2)
}

/// Upper bounds on one vehicle's planned trajectory, indexed by step (0 = now).
#[derive(Debug, Clone, Copy)]
pub struct Bounds<'a> {
    /// Largest allowed position at each step (m).
    pub s_max_m: &'a [f64],
    /// Largest allowed stopping point `s + v^2 / 10` at each step (m).
    pub stop_max_m: &'a [f64],
}

/// A planned trajectory written into caller-owned buffers (`horizon + 1` entries each).
#[derive(Debug)]
pub struct PlanBuffers<'a> {
    /// Position at each step (m).
    pub s_m: &'a mut [f64],
    /// Speed at each step (m/s).
    pub speed_mps: &'a mut [f64],
}

/// Outcome of one search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planned {
    /// Delay chosen (s; infinite for a stop).
    pub lambda_s: f64,
    /// Last step of the plan: the step the vehicle passes at, or the horizon.
    pub last_step: usize,
    /// Whether the bounds hold (false: the stop profile was returned as the best effort).
    pub feasible: bool,
    /// Rollouts evaluated.
    pub rollouts: u32,
}

/// Rolls out the profile of delay `lambda_s` from `(s0, v0)` until the vehicle reaches
/// `passed_s_m` or the horizon, checking the bounds from step 1 on. Returns the last step
/// on success and the first violating step otherwise; the buffers hold the rollout.
pub fn rollout(
    s0_m: f64,
    v0_mps: f64,
    lambda_s: f64,
    passed_s_m: f64,
    bounds: &Bounds<'_>,
    out: &mut PlanBuffers<'_>,
) -> Result<usize, usize> {
    roll(s0_m, v0_mps, lambda_s, passed_s_m, Some(bounds), out)
}

/// Rolls out the profile of delay `lambda_s` without any bound; returns the last step.
pub fn finish(
    s0_m: f64,
    v0_mps: f64,
    lambda_s: f64,
    passed_s_m: f64,
    out: &mut PlanBuffers<'_>,
) -> usize {
    roll(s0_m, v0_mps, lambda_s, passed_s_m, None, out).unwrap_or_else(|k| k)
}

fn roll(
    s0_m: f64,
    v0_mps: f64,
    lambda_s: f64,
    passed_s_m: f64,
    bounds: Option<&Bounds<'_>>,
    out: &mut PlanBuffers<'_>,
) -> Result<usize, usize> {
    let mut horizon = out.s_m.len().min(out.speed_mps.len()) - 1;
    if let Some(b) = bounds {
        horizon = horizon.min(b.s_max_m.len() - 1).min(b.stop_max_m.len() - 1);
    }
    out.s_m[0] = s0_m;
    out.speed_mps[0] = v0_mps;
    let (mut s, mut v) = (s0_m, v0_mps);
    for k in 1..=horizon {
        let v_next = profile_speed_mps(v0_mps, lambda_s, k as f64 * DT_S);
        s += 0.5 * (v + v_next) * DT_S;
        v = v_next;
        out.s_m[k] = s;
        out.speed_mps[k] = v;
        if s >= passed_s_m {
            return Ok(k);
        }
        if let Some(b) = bounds {
            if s > b.s_max_m[k] || s + stopping_distance_m(v) > b.stop_max_m[k] {
                return Err(k);
            }
        }
        if v == 0.0 && lambda_s.is_infinite() {
            // Stopped for good: the bounds never decrease, so the rest holds too.
            for j in k + 1..=horizon {
                out.s_m[j] = s;
                out.speed_mps[j] = 0.0;
            }
            return Ok(horizon);
        }
    }
    Ok(horizon)
}

/// Smallest delay in `[from_s, cap_s]` (to within 4 ms) for which `pred` holds, for a
/// predicate that stays true once true as the delay grows; `None` when it fails at the cap.
/// `horizon_s` is the planning horizon: delays beyond it all look like a stop.
pub fn first_delay_s(
    from_s: f64,
    cap_s: f64,
    horizon_s: f64,
    mut pred: impl FnMut(f64) -> bool,
) -> Option<f64> {
    if pred(from_s) {
        return Some(from_s);
    }
    if from_s >= cap_s {
        return None;
    }
    let mut lo = from_s;
    let mut step = FIRST_DELAY_STEP_S;
    let mut hi = loop {
        let hi = from_s + step;
        if hi >= cap_s || hi > horizon_s {
            if !pred(cap_s) {
                return None;
            }
            break cap_s;
        }
        if pred(hi) {
            break hi;
        }
        lo = hi;
        step *= 2.0;
    };
    if hi.is_infinite() {
        // Every finite delay up to the horizon fails: only the stop works.
        return Some(hi);
    }
    while hi - lo > DELAY_TOLERANCE_S {
        let mid = 0.5 * (lo + hi);
        if pred(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The earliest (smallest-delay) profile with a delay of at most `lambda_cap_s` that keeps
/// to `bounds`, written into `out`. When even the capped delay breaks a bound, the profile
/// of the cap is written and `feasible` is false.
pub fn earliest_feasible(
    s0_m: f64,
    v0_mps: f64,
    passed_s_m: f64,
    lambda_cap_s: f64,
    bounds: &Bounds<'_>,
    out: &mut PlanBuffers<'_>,
) -> Planned {
    let lambda_min = -v0_mps / ACCEL_MAX_MPS2;
    let cap = lambda_cap_s.max(lambda_min);
    let horizon_s = (out.s_m.len() - 1) as f64 * DT_S;
    let mut rollouts = 0;
    let found = first_delay_s(lambda_min, cap, horizon_s, |l| {
        rollouts += 1;
        rollout(s0_m, v0_mps, l, passed_s_m, bounds, out).is_ok()
    });
    let lambda_s = found.unwrap_or(cap);
    Planned {
        lambda_s,
        last_step: finish(s0_m, v0_mps, lambda_s, passed_s_m, out),
        feasible: found.is_some(),
        rollouts: rollouts + 1,
    }
}

/// The largest delay whose profile stays at or beyond `s_min_m[k]` at every step `k >= 1`
/// (lower bounds: the least progress that lets the vehicles behind stop in time; `-inf`
/// where there is none). Full acceleration when even that falls short; infinite when
/// stopping keeps them all.
pub fn latest_delay_s(s0_m: f64, v0_mps: f64, s_min_m: &[f64]) -> f64 {
    let falls_short = |lambda_s: f64| {
        let (mut s, mut v) = (s0_m, v0_mps);
        for (k, &lo) in s_min_m.iter().enumerate().skip(1) {
            let v_next = profile_speed_mps(v0_mps, lambda_s, k as f64 * DT_S);
            s += 0.5 * (v + v_next) * DT_S;
            v = v_next;
            if s < lo {
                return true;
            }
        }
        false
    };
    let lambda_min = -v0_mps / ACCEL_MAX_MPS2;
    let horizon_s = s_min_m.len() as f64 * DT_S;
    match first_delay_s(lambda_min, f64::INFINITY, horizon_s, falls_short) {
        None => f64::INFINITY,
        Some(l) if l == lambda_min => lambda_min,
        Some(l) => (l - DELAY_TOLERANCE_S).max(lambda_min),
    }
}

/// Position at step `k` of the profile with delay `lambda_s` (m).
pub fn position_at_m(s0_m: f64, v0_mps: f64, lambda_s: f64, k: usize) -> f64 {
    let (mut s, mut v) = (s0_m, v0_mps);
    for j in 1..=k {
        let v_next = profile_speed_mps(v0_mps, lambda_s, j as f64 * DT_S);
        s += 0.5 * (v + v_next) * DT_S;
        v = v_next;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn buffers(n: usize) -> (Vec<f64>, Vec<f64>) {
        (vec![0.0; n + 1], vec![0.0; n + 1])
    }

    #[test]
    fn profiles_fall_pointwise_with_the_delay() {
        for v0 in [0.0, 3.0, 7.5, 10.0] {
            let lambdas = [-v0 / 5.0, 0.0, 0.3, 1.0, 4.0, f64::INFINITY];
            for w in lambdas.windows(2) {
                for k in 0..100 {
                    let t = k as f64 * DT_S;
                    assert!(profile_speed_mps(v0, w[1], t) <= profile_speed_mps(v0, w[0], t));
                }
            }
            // Steps between samples never exceed the acceleration limit.
            for k in 0..100 {
                let t = k as f64 * DT_S;
                let dv = profile_speed_mps(v0, 0.7, t + DT_S) - profile_speed_mps(v0, 0.7, t);
                assert!(dv.abs() <= ACCEL_MAX_MPS2 * DT_S + 1e-12);
            }
        }
    }

    #[test]
    fn unbounded_vehicle_accelerates_fully_and_a_wall_delays_it() {
        let n = 200;
        let inf = vec![f64::INFINITY; n + 1];
        let (mut s, mut v) = buffers(n);
        let b = Bounds {
            s_max_m: &inf,
            stop_max_m: &inf,
        };
        let mut out = PlanBuffers {
            s_m: &mut s,
            speed_mps: &mut v,
        };
        let p = earliest_feasible(20.0, 5.0, 60.0, f64::INFINITY, &b, &mut out);
        assert!(p.feasible && p.lambda_s == -1.0);
        assert!((out.speed_mps[1] - 5.5).abs() < 1e-12);
        // Stay at or before 40 m until step 50.
        let mut wall = vec![f64::INFINITY; n + 1];
        wall[..=50].iter_mut().for_each(|x| *x = 40.0);
        let b = Bounds {
            s_max_m: &wall,
            stop_max_m: &inf,
        };
        let p = earliest_feasible(20.0, 5.0, 60.0, f64::INFINITY, &b, &mut out);
        assert!(p.feasible && p.lambda_s > -1.0);
        assert!(out.s_m[50] <= 40.0, "{}", out.s_m[50]);
        // Not much earlier than needed: the profile reaches the wall close to step 50.
        assert!(out.s_m[52] > 40.0, "{}", out.s_m[52]);
        // A wall already behind the stopping point cannot be kept.
        wall[..=50].iter_mut().for_each(|x| *x = 21.0);
        let b = Bounds {
            s_max_m: &wall,
            stop_max_m: &inf,
        };
        let p = earliest_feasible(20.0, 5.0, 60.0, f64::INFINITY, &b, &mut out);
        assert!(!p.feasible && p.lambda_s.is_infinite());
        // A cap bounds the delay; a bound the capped profile breaks is reported.
        wall[..=50].iter_mut().for_each(|x| *x = 40.0);
        let b = Bounds {
            s_max_m: &wall,
            stop_max_m: &inf,
        };
        let p = earliest_feasible(20.0, 5.0, 60.0, 0.5, &b, &mut out);
        assert!(!p.feasible && p.lambda_s == 0.5);
    }

    #[test]
    fn latest_delay_keeps_the_least_progress() {
        let mut lo = vec![f64::NEG_INFINITY; 41];
        assert!(latest_delay_s(20.0, 5.0, &lo).is_infinite());
        // Must be beyond 30 m at step 40 (4 s): 10 m in 4 s from 5 m/s.
        lo[1..]
            .iter_mut()
            .enumerate()
            .for_each(|(k, x)| *x = 20.0 + 10.0 * (k as f64 + 1.0) / 40.0);
        let l = latest_delay_s(20.0, 5.0, &lo);
        assert!(l.is_finite() && l > -1.0, "{l}");
        let (mut s, mut v) = (vec![0.0; 101], vec![0.0; 101]);
        let mut out = PlanBuffers {
            s_m: &mut s,
            speed_mps: &mut v,
        };
        finish(20.0, 5.0, l, 1e9, &mut out);
        assert!((1..=40).all(|k| out.s_m[k] >= lo[k]));
        finish(20.0, 5.0, l + 0.05, 1e9, &mut out);
        assert!((1..=40).any(|k| out.s_m[k] < lo[k]));
    }
}
