//! The prediction: positions and speeds over the horizon for a plan, with and without the
//! prior model's clipping, and the adjoint pass that carries partials back to the
//! accelerations.

use super::Problem;
use crate::scenario::dynamics::{applied_accel_mps2, step_prior};
use crate::scenario::params::{DT_S, SPEED_MAX_MPS};

/// Predicted positions and speeds, `[i * (T + 1) + t]` for `t = 0..=T`.
#[derive(Debug, Clone, Default)]
pub struct Prediction {
    /// Positions (m).
    pub s_m: Vec<f64>,
    /// Speeds (m/s).
    pub v_mps: Vec<f64>,
}

/// Scratch buffers for evaluations (reused, so that solving does not allocate).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// Prediction.
    pub pred: Prediction,
    /// d J / d s_i(t), same layout as the prediction.
    pub gs: Vec<f64>,
    /// d J / d v_i(t).
    pub gv: Vec<f64>,
}

impl Problem {
    /// Resizes the scratch buffers for this problem.
    pub fn prepare(&self, scratch: &mut Scratch) {
        let len = self.start.len() * (self.horizon + 1);
        scratch.pred.s_m.resize(len, 0.0);
        scratch.pred.v_mps.resize(len, 0.0);
        scratch.gs.resize(len, 0.0);
        scratch.gv.resize(len, 0.0);
    }

    /// Predicts positions and speeds for accelerations `x` (linear model, see module doc).
    pub fn predict(&self, x: &[f64], pred: &mut Prediction) {
        let t_n = self.horizon;
        for (i, v0) in self.start.iter().enumerate() {
            let base = self.at(i, 0);
            let (mut s, mut v) = (v0.s_m, v0.speed_mps);
            pred.s_m[base] = s;
            pred.v_mps[base] = v;
            for k in 0..t_n {
                let a = x[i * t_n + k];
                s += DT_S * v + 0.5 * DT_S * DT_S * a;
                v += DT_S * a;
                pred.s_m[base + k + 1] = s;
                pred.v_mps[base + k + 1] = v;
            }
        }
    }

    /// Predicts with the prior model's clipping (`dynamics::step_prior`): the trajectory
    /// the vehicles would really follow under the commands `x` (missing entries: 0).
    pub fn predict_clipped(&self, x: &[f64], pred: &mut Prediction) {
        let t_n = self.horizon;
        let len = self.start.len() * (t_n + 1);
        pred.s_m.resize(len, 0.0);
        pred.v_mps.resize(len, 0.0);
        for (i, v0) in self.start.iter().enumerate() {
            let base = self.at(i, 0);
            let (mut s, mut v) = (v0.s_m, v0.speed_mps);
            pred.s_m[base] = s;
            pred.v_mps[base] = v;
            for k in 0..t_n {
                let a = x.get(i * t_n + k).copied().unwrap_or(0.0);
                (s, v) = step_prior(s, v, a);
                pred.s_m[base + k + 1] = s;
                pred.v_mps[base + k + 1] = v;
            }
        }
    }

    /// Replaces every acceleration of `x` by the one the prior model actually applies
    /// (`dynamics::applied_accel_mps2`: the command clipped so that the speed stays in
    /// [0, 10]). The result satisfies every speed row exactly and drives the same as `x`.
    pub fn clamp_to_prior(&self, x: &mut [f64]) {
        let t_n = self.horizon;
        for (i, v0) in self.start.iter().enumerate() {
            let mut v = v0.speed_mps;
            for k in 0..t_n {
                let a = applied_accel_mps2(x[i * t_n + k], v);
                x[i * t_n + k] = a;
                v = (v + a * DT_S).clamp(0.0, SPEED_MAX_MPS);
            }
        }
    }

    /// Adds to `grad` (per acceleration) the effect of partials `gs`/`gv` (per predicted
    /// state) through the dynamics: the adjoint pass.
    pub fn backprop(&self, gs: &[f64], gv: &[f64], grad: &mut [f64]) {
        let t_n = self.horizon;
        let (dt, dt2) = (DT_S, DT_S * DT_S);
        for i in 0..self.start.len() {
            let base = self.at(i, 0);
            // a_k affects s(t) by dt^2 (t - k - 1/2) and v(t) by dt for every t > k.
            let (mut sum_s, mut moment_s, mut sum_v) = (0.0, 0.0, 0.0);
            for k in (0..t_n).rev() {
                let gs1 = gs[base + k + 1];
                moment_s += sum_s + 0.5 * gs1;
                sum_s += gs1;
                sum_v += gv[base + k + 1];
                grad[i * t_n + k] += dt * sum_v + dt2 * moment_s;
            }
        }
    }
}
