//! The rows' values and partials at a prediction, their dense gradients (SLSQP) and the
//! largest violation.

use super::{Partial, Prediction, Problem, Row, RowValue, Scratch};
use crate::scenario::params::{DT_S, SPEED_MAX_MPS};

impl Problem {
    /// Value and partials of one row at a prediction.
    #[inline]
    pub fn row(&self, row: &Row, pred: &Prediction) -> RowValue {
        let mut out = RowValue::default();
        let push = |out: &mut RowValue, i: usize, t: usize, ds: f64, dv: f64| {
            out.partials[out.len] = Partial { i, t, ds, dv };
            out.len += 1;
        };
        match *row {
            Row::SpeedMax { i, t } => {
                out.value = pred.v_mps[self.at(i, t)] - SPEED_MAX_MPS;
                push(&mut out, i, t, 0.0, 1.0);
            }
            Row::SpeedMin { i, t } => {
                out.value = -pred.v_mps[self.at(i, t)];
                push(&mut out, i, t, 0.0, -1.0);
            }
            Row::Follow {
                lead,
                follow,
                t,
                base_gap_m,
                headway_s,
                lead_offset_m,
                follow_offset_m,
            } => {
                let (l, f) = (self.at(lead, t), self.at(follow, t));
                let lead_by = (pred.s_m[l] - lead_offset_m) - (pred.s_m[f] - follow_offset_m);
                out.value = base_gap_m + headway_s * pred.v_mps[f] - lead_by;
                push(&mut out, lead, t, -1.0, 0.0);
                push(&mut out, follow, t, 1.0, headway_s);
            }
            Row::FollowStop {
                lead,
                follow,
                t,
                base_gap_m,
                lead_stop_m,
                decel_mps2,
                lead_offset_m,
                follow_offset_m,
            } => {
                let (l, f) = (self.at(lead, t), self.at(follow, t));
                let v = pred.v_mps[f].max(0.0);
                let follow_stop = pred.s_m[f] - follow_offset_m + v * v / (2.0 * decel_mps2);
                let lead_stop = pred.s_m[l] - lead_offset_m + lead_stop_m;
                out.value = follow_stop - lead_stop + base_gap_m;
                push(&mut out, lead, t, -1.0, 0.0);
                push(&mut out, follow, t, 1.0, v / decel_mps2);
            }
            Row::Past { i, t, s_m } => {
                out.value = s_m - pred.s_m[self.at(i, t)];
                push(&mut out, i, t, -1.0, 0.0);
            }
            Row::Before { i, t, s_m } => {
                out.value = pred.s_m[self.at(i, t)] - s_m;
                push(&mut out, i, t, 1.0, 0.0);
            }
            Row::StopBefore {
                i,
                t,
                s_m,
                decel_mps2,
            } => {
                let idx = self.at(i, t);
                let v = pred.v_mps[idx].max(0.0);
                out.value = pred.s_m[idx] + v * v / (2.0 * decel_mps2) - s_m;
                push(&mut out, i, t, 1.0, v / decel_mps2);
            }
        }
        out
    }

    /// Dense gradient of one row (for SLSQP): writes `d g / d x` into `grad`.
    pub fn row_gradient(&self, value: &RowValue, grad: &mut [f64]) {
        grad.iter_mut().for_each(|g| *g = 0.0);
        let t_n = self.horizon;
        for p in &value.partials[..value.len] {
            for k in 0..p.t {
                grad[p.i * t_n + k] +=
                    p.ds * DT_S * DT_S * (p.t as f64 - k as f64 - 0.5) + p.dv * DT_S;
            }
        }
    }

    /// Largest row value (constraint violation when positive) at the prediction of `x`.
    pub fn max_violation(&self, x: &[f64], scratch: &mut Scratch) -> f64 {
        self.prepare(scratch);
        self.predict(x, &mut scratch.pred);
        self.rows
            .iter()
            .map(|r| self.row(r, &scratch.pred).value)
            .fold(0.0, f64::max)
    }
}
