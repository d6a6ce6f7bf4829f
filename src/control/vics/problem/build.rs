//! Building the problem of one cycle from the configuration, the vehicles, their ranks
//! and the warm start; the speed rows.

use super::{Commitments, Prediction, Problem, Ranks, Row, RowId, RowTag, StartState};
use crate::control::vics::config::VicsConfig;
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S, SPEED_MAX_MPS};

impl Problem {
    /// Builds the problem of `config` for vehicles `start` at control cycle `cycle`.
    /// `ranks` (same length) orders conflicting pairs when the configuration has stretch
    /// exclusion; `warm` (the warm start, `N * T` accelerations) chooses the branch of each
    /// either-or safety condition (see [`Problem::add_exclusion`]).
    pub fn build(
        config: &VicsConfig,
        start: &[StartState],
        ranks: Ranks<'_>,
        warm: &[f64],
        cycle: u64,
    ) -> Problem {
        Self::build_committed(config, start, ranks, warm, cycle, &Commitments::new())
    }

    /// [`Problem::build`] keeping the commitments `previous` of the last cycle (see
    /// [`Commitments`]); the new ones are in `commitments`.
    pub fn build_committed(
        config: &VicsConfig,
        start: &[StartState],
        ranks: Ranks<'_>,
        warm: &[f64],
        cycle: u64,
        previous: &Commitments,
    ) -> Problem {
        let horizon = config.horizon_steps.max(1);
        let start: Vec<StartState> = start
            .iter()
            .map(|v| StartState {
                speed_mps: if v.speed_mps.is_finite() {
                    v.speed_mps.clamp(0.0, SPEED_MAX_MPS)
                } else {
                    0.0
                },
                s_m: if v.s_m.is_finite() { v.s_m } else { 0.0 },
                ..*v
            })
            .collect();
        let w = config.weights;
        let mut p = Problem {
            horizon,
            start,
            w_v: w.w_v,
            w_a: w.w_a,
            v_d_mps: w.v_desired_mps,
            risk_h: w.risk_h,
            risk_alpha: w.risk_alpha_per_m2,
            progress_weight: config.progress_weight_per_m,
            progress_lookahead_s: config.progress_lookahead_s,
            risk_pairs: Vec::new(),
            rows: Vec::new(),
            row_ids: Vec::new(),
            stop_decel_mps2: config
                .exclusion
                .map_or(ACCEL_MAX_MPS2, |e| e.stop_decel_mps2),
            order: Vec::new(),
            previous: previous.clone(),
            commitments: Commitments::new(),
            cycle,
        };
        p.order = (0..p.start.len()).collect();
        if ranks.len() == p.start.len() {
            p.order.sort_by(|&a, &b| {
                ranks[a]
                    .partial_cmp(&ranks[b])
                    .unwrap_or(std::cmp::Ordering::Equal)
                    .then(a.cmp(&b))
            });
        }
        // Prediction of the warm start with the prior model's clipping (its speeds may
        // leave [0, 10] by a little after shifting).
        let mut warm_pred = Prediction::default();
        p.predict_clipped(warm, &mut warm_pred);
        p.add_speed_rows(cycle);
        p.add_risk_pairs(config, ranks, &warm_pred);
        p.add_car_following(config, &warm_pred, cycle);
        p.add_exclusion(config, ranks, &warm_pred, cycle);
        p
    }

    /// Appends a row of a pair of vehicles with its identity (kind, the key of the vehicle
    /// constrained and of the other, absolute step).
    pub(super) fn push_row(
        &mut self,
        row: Row,
        tag: RowTag,
        key: usize,
        other: usize,
        cycle: u64,
        t: usize,
    ) {
        self.rows.push(row);
        self.row_ids.push(RowId {
            tag,
            key,
            other: Some(other),
            step: cycle + t as u64,
        });
    }

    /// Appends a row of one vehicle with its identity.
    fn push_own_row(&mut self, row: Row, tag: RowTag, key: usize, cycle: u64, t: usize) {
        self.rows.push(row);
        self.row_ids.push(RowId {
            tag,
            key,
            other: None,
            step: cycle + t as u64,
        });
    }

    /// Speed rows that the acceleration bounds do not already imply: `v(t) <= 10` can only
    /// bind once `v0 + 5 tau t > 10`, `v(t) >= 0` once `v0 - 5 tau t < 0`. Dropping the
    /// implied rows leaves the feasible set, hence the optimum, unchanged.
    pub(super) fn add_speed_rows(&mut self, cycle: u64) {
        for i in 0..self.start.len() {
            let v = self.start[i];
            for t in 1..=self.horizon {
                let reach = ACCEL_MAX_MPS2 * DT_S * t as f64;
                if v.speed_mps + reach > SPEED_MAX_MPS + 1e-12 {
                    self.push_own_row(Row::SpeedMax { i, t }, RowTag::SpeedMax, v.key, cycle, t);
                }
                if v.speed_mps - reach < -1e-12 {
                    self.push_own_row(Row::SpeedMin { i, t }, RowTag::SpeedMin, v.key, cycle, t);
                }
            }
        }
    }
}
