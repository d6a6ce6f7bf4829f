//! The MPC problem of one control cycle: decision variables, prediction, cost, constraints
//! and their exact gradients. The formulation is built by `build` (speed rows),
//! [`risk`] (risk pairs), `following` (car following), `exclusion` (stretch exclusion
//! and merges) and `commit` (the either-or commitments); it is evaluated by [`predict`]
//! (dynamics and adjoint), [`cost`] (objective) and [`row_eval`] (rows).
//!
//! Decision vector `x[i * T + k] = a_i(k)`, `k = 0..T`. Prediction with the prior model of
//! docs/scenario.md, `s(k+1) = s(k) + tau v(k) + tau^2 a(k) / 2`, `v(k+1) = v(k) + tau a(k)`.
//! The prior model also clips speeds to [0, 10]; the problem instead constrains the
//! predicted speeds to [0, 10] (the paper's constraint), and on that feasible set the two
//! coincide. Hence positions and speeds are affine in `x`, and every gradient is computed
//! by one backward (adjoint) pass over the horizon.
//!
//! Cost (paper eq. 7): `sum_k sum_i w_v (v_i(k+1) - v_d)^2 + w_a a_i(k)^2` plus the risk
//! `R_ij(k+1) = H exp(-(alpha d_i^2 + alpha d_j^2))` of every risk pair at the predicted
//! positions after each step, minus the fallback's terminal progress term `w_p s_i(T)`.
//! Constraints are rows `g(x) <= 0`, each a function of the predicted state of at most two
//! vehicles at one step.

mod build;
mod commit;
pub mod cost;
mod exclusion;
mod following;
pub mod predict;
pub mod risk;
pub mod row_eval;
pub mod rows;

pub use commit::{Commitments, Either, COMMIT_SLACK_M};
pub use predict::{Prediction, Scratch};
pub use risk::{RiskPair, Span};
pub use rows::{Partial, Row, RowId, RowTag, RowValue};

use crate::scenario::Route;

/// One vehicle's state at the start of the horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartState {
    /// The vehicle's key (identity across cycles).
    pub key: usize,
    /// Route.
    pub route: Route,
    /// Arc length (m).
    pub s_m: f64,
    /// Speed (m/s), clamped to [0, 10] when the problem is built.
    pub speed_mps: f64,
}

/// The problem of one cycle.
#[derive(Debug, Clone)]
pub struct Problem {
    /// Horizon `T`.
    pub horizon: usize,
    /// Vehicles at the start.
    pub start: Vec<StartState>,
    /// Cost weights: `w_v`, `w_a`, `v_d`, `H`, `alpha`.
    pub w_v: f64,
    /// `w_a`.
    pub w_a: f64,
    /// `v_d` (m/s).
    pub v_d_mps: f64,
    /// `H`.
    pub risk_h: f64,
    /// `alpha` (1/m^2).
    pub risk_alpha: f64,
    /// Terminal progress weight `w_p` (per m).
    pub progress_weight: f64,
    /// Look-ahead `tau_c` (s) of the progress term `-w_p (s(T) + tau_c v(T))`.
    pub progress_lookahead_s: f64,
    /// Pairs charged with risk.
    pub risk_pairs: Vec<RiskPair>,
    /// Constraint rows (besides the box bounds on `x`).
    pub rows: Vec<Row>,
    /// Identity of each row (same order as `rows`).
    pub row_ids: Vec<RowId>,
    /// Deceleration of the terminal stopping condition (m/s^2).
    pub stop_decel_mps2: f64,
    /// Vehicles in priority order (first the one that goes first); index order without
    /// a priority order.
    pub order: Vec<usize>,
    /// Commitments of the previous cycle (input of `build`).
    previous: Commitments,
    /// Commitments made by this problem (to keep for the next cycle).
    pub commitments: Commitments,
    /// The cycle the problem was built for.
    cycle: u64,
}

/// The priority order of the fallback: `rank[i] < rank[j]` means `i` goes first.
pub type Ranks<'a> = &'a [f64];

impl Problem {
    /// Number of decision variables `N * T`.
    pub fn dim(&self) -> usize {
        self.start.len() * self.horizon
    }

    /// Index into the prediction of vehicle `i` at step `t`.
    #[inline]
    pub fn at(&self, i: usize, t: usize) -> usize {
        i * (self.horizon + 1) + t
    }
}
