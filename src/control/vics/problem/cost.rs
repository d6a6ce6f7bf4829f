//! The cost: the paper's objective (eq. 7) plus the progress term, with its gradient, and
//! one pair's risk with its curvature (block Newton).

use super::{Prediction, Problem, RiskPair, Scratch};

impl Problem {
    /// The paper's cost (plus the progress term) at the prediction of `x`; accumulates its
    /// partials into `gs`/`gv` (per predicted state) and `grad` (direct, per acceleration)
    /// when `grad` is given. `predict` must have been called for `x`.
    pub fn cost(
        &self,
        x: &[f64],
        pred: &Prediction,
        mut grads: Option<(&mut [f64], &mut [f64], &mut [f64])>,
    ) -> f64 {
        let t_n = self.horizon;
        let mut f = 0.0;
        for i in 0..self.start.len() {
            for k in 0..t_n {
                let a = x[i * t_n + k];
                let idx = self.at(i, k + 1);
                let dv = pred.v_mps[idx] - self.v_d_mps;
                f += self.w_v * dv * dv + self.w_a * a * a;
                if let Some((g, _, gv)) = grads.as_mut() {
                    g[i * t_n + k] += 2.0 * self.w_a * a;
                    gv[idx] += 2.0 * self.w_v * dv;
                }
            }
            if self.progress_weight != 0.0 {
                let idx = self.at(i, t_n);
                let la = self.progress_lookahead_s;
                f -= self.progress_weight * (pred.s_m[idx] + la * pred.v_mps[idx]);
                if let Some((_, gs, gv)) = grads.as_mut() {
                    gs[idx] -= self.progress_weight;
                    gv[idx] -= self.progress_weight * la;
                }
            }
        }
        for pair in &self.risk_pairs {
            for t in 1..=t_n {
                let (ii, jj) = (self.at(pair.i, t), self.at(pair.j, t));
                let (dj, ddj) = pair.span_j.distance(pred.s_m[jj]);
                let c = -2.0 * self.risk_alpha;
                match &pair.fixed_i {
                    None => {
                        let (di, ddi) = pair.span_i.distance(pred.s_m[ii]);
                        let r = self.risk_h * (-self.risk_alpha * (di * di + dj * dj)).exp();
                        f += r;
                        if let Some((_, gs, _)) = grads.as_mut() {
                            gs[ii] += c * r * di * ddi;
                            gs[jj] += c * r * dj * ddj;
                        }
                    }
                    Some(factors) => {
                        let r = self.risk_h * factors[t - 1] * (-self.risk_alpha * dj * dj).exp();
                        f += r;
                        if let Some((_, gs, _)) = grads.as_mut() {
                            gs[jj] += c * r * dj * ddj;
                        }
                    }
                }
            }
        }
        f
    }

    /// Risk of one pair summed over the horizon at a prediction. With `grad = (v, gs, hs)`
    /// also adds, for vehicle `v` (`i` or `j` of the pair), `dR/ds_v(t)` into `gs[t]` and
    /// the positive part of `d^2R/ds_v(t)^2` into `hs[t]` (`t = 1..=T`; block Newton).
    pub fn pair_risk(
        &self,
        pair: &RiskPair,
        pred: &Prediction,
        mut grad: Option<(usize, &mut [f64], &mut [f64])>,
    ) -> f64 {
        let alpha = self.risk_alpha;
        let mut f = 0.0;
        for t in 1..=self.horizon {
            let (dj, ddj) = pair.span_j.distance(pred.s_m[self.at(pair.j, t)]);
            let (factor_i, di, ddi) = match &pair.fixed_i {
                Some(factors) => (factors[t - 1], 0.0, 0.0),
                None => {
                    let (di, ddi) = pair.span_i.distance(pred.s_m[self.at(pair.i, t)]);
                    ((-alpha * di * di).exp(), di, ddi)
                }
            };
            let r = self.risk_h * factor_i * (-alpha * dj * dj).exp();
            f += r;
            if let Some((v, gs, hs)) = grad.as_mut() {
                let (d, dd) = if *v == pair.j {
                    (dj, ddj)
                } else if *v == pair.i && pair.fixed_i.is_none() {
                    (di, ddi)
                } else {
                    continue;
                };
                gs[t] += -2.0 * alpha * d * dd * r;
                hs[t] += (r * (4.0 * alpha * alpha * d * d - 2.0 * alpha) * dd * dd).max(0.0);
            }
        }
        f
    }

    /// Objective and its gradient (the paper's problem without constraints), for SLSQP and
    /// tests. `grad` is overwritten when given.
    pub fn objective(&self, x: &[f64], grad: Option<&mut [f64]>, scratch: &mut Scratch) -> f64 {
        self.prepare(scratch);
        self.predict(x, &mut scratch.pred);
        match grad {
            None => self.cost(x, &scratch.pred, None),
            Some(g) => {
                g.iter_mut().for_each(|v| *v = 0.0);
                scratch.gs.iter_mut().for_each(|v| *v = 0.0);
                scratch.gv.iter_mut().for_each(|v| *v = 0.0);
                let f = self.cost(
                    x,
                    &scratch.pred,
                    Some((&mut *g, &mut scratch.gs, &mut scratch.gv)),
                );
                self.backprop(&scratch.gs, &scratch.gv, g);
                f
            }
        }
    }
}
