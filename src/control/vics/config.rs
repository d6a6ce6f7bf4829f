//! Settings of VICS: the paper's formulation (Table III), the fallback's documented changes,
//! the solver and its wall-clock budget.
//!
//! `vics` ([`VicsConfig::fallback`]) keeps the paper's horizon, bounds, prediction and cost
//! (`w_v = 1, w_a = 5, v_d = 8, H = 1000, alpha = 0.005`) and changes exactly this:
//! 1. Car following in a shared lane ([`CarFollowing`]): on a shared approach (same
//!    route included) and, after a merge, on the shared exit lane, the follower keeps a
//!    gap that grows with its speed, and at the end of the horizon it can stop behind the
//!    leader's stopping point. Same-lane pairs get this instead of a risk at their
//!    diverging point (two vehicles in one lane have no crossing point).
//! 2. Risk over the stretch ([`RiskDistance::ToStretch`]): `d` is the distance to the part
//!    of the route where the two bodies can overlap (0 inside), fading quickly behind it.
//! 3. A priority order with hard stretch exclusion ([`StretchExclusion`]): first come,
//!    first served by the earliest possible time to pass; the vehicle that yields does not
//!    enter its stretch before the other has left its own (at a merge: before the other is
//!    a following gap ahead), and can stop before it at the end of the horizon otherwise.
//!    With the order, each pair's risk is charged to the vehicle that yields
//!    (`risk_to_yielding`), so the vehicle first in line is never deterred.
//! 4. A terminal progress term `-w_p (s(T) + tau_c v(T))`: the value of getting further,
//!    which the paper's 2 s horizon does not see.

pub use super::order::PriorityRule;

/// Which optimiser solves the MPC problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// SLSQP (crate `slsqp`, a Rust port of NLopt's Kraft SLSQP, the algorithm SciPy wraps):
    /// the paper's solver.
    Slsqp,
    /// Our projected L-BFGS on the acceleration box with an augmented Lagrangian on every
    /// other constraint (speed limits, car following, stretch exclusion).
    AugLagLbfgs,
    /// The same augmented Lagrangian with its inner problem solved by block-coordinate
    /// projected Newton, one group of vehicles tied by car following at a time, in
    /// priority order (the fallback's solver, [`super::newton`]).
    BlockNewton,
}

/// The paper's cost (eq. 7, Table III). Distances in metres, speeds in m/s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CostWeights {
    /// Weight `w_v` of the speed-tracking term `(v(t+1) - v_d)^2`.
    pub w_v: f64,
    /// Weight `w_a` of the acceleration term `a(t)^2`.
    pub w_a: f64,
    /// Desired speed `v_d` (m/s).
    pub v_desired_mps: f64,
    /// Highest risk `H` of a pair.
    pub risk_h: f64,
    /// Risk decay `alpha` (1/m^2) of `H exp(-(alpha d_i^2 + alpha d_j^2))`.
    pub risk_alpha_per_m2: f64,
}

impl CostWeights {
    /// Table III: `w_v = 1, w_a = 5, v_d = 8 m/s, H = 1000, alpha = 0.005`.
    pub const PAPER: CostWeights = CostWeights {
        w_v: 1.0,
        w_a: 5.0,
        v_desired_mps: 8.0,
        risk_h: 1000.0,
        risk_alpha_per_m2: 0.005,
    };
}

/// Where the risk distance `d` of a pair is measured.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiskDistance {
    /// The paper: `d` is the distance to the pair's conflict point, on both sides of it.
    ToPoint,
    /// The fallback: `d` is the distance to the stretch of the route on which the two bodies
    /// can overlap (`Conflict::stretch_m`), 0 inside it. Once a vehicle has left its stretch
    /// the pair has nothing left to meet at, so the distance past the stretch counts
    /// `past_gain` times (the risk fades within a metre or two, yet stays smooth).
    ToStretch {
        /// Factor applied to the distance beyond the end of the stretch.
        past_gain: f64,
    },
}

/// Car following between two vehicles in one lane (fallback change 1): the follower keeps
/// `u_lead - u_follow >= gap + standstill_gap_m + headway_s * v_follow` at every predicted
/// step while the two can still touch, in lane coordinates `u` (`s` on a shared approach,
/// `s - s_merge` on a shared exit), where `gap` is the least overlap-free lead derived from
/// the geometry ([`crate::scenario::lanes`]; 4.7 to 5.4 m), and at `T` the follower can stop behind
/// the leader's stopping point.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CarFollowing {
    /// Gap between bumpers at standstill (m).
    pub standstill_gap_m: f64,
    /// Time headway (s): the gap grows by this times the follower's speed.
    pub headway_s: f64,
}

/// The fallback's hard safety layer (fallback change 3): a priority order over vehicles and,
/// for every conflicting pair in another lane, the constraint that the later vehicle does
/// not enter its stretch until the earlier one has left its own (for a merge: until the
/// earlier one is a following gap ahead, then it follows), with the later one able to stop
/// before the stretch at the end of the horizon if the earlier one is still in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StretchExclusion {
    /// Safety margin added to both ends of every stretch (m); covers the position noise
    /// of one step (sigma <= 0.034 m) many times over.
    pub margin_m: f64,
    /// Deceleration assumed for the terminal stopping condition (m/s^2, below the 5 m/s^2
    /// limit so that the condition can be kept under noise).
    pub stop_decel_mps2: f64,
    /// What the priority order sorts by.
    pub priority: PriorityRule,
}

/// Settings of one VICS controller. Use [`VicsConfig::paper`] or [`VicsConfig::fallback`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VicsConfig {
    /// Controller name (`vics-paper` or `vics`).
    pub name: &'static str,
    /// Prediction horizon `T` (steps of 0.1 s).
    pub horizon_steps: usize,
    /// Cost weights.
    pub weights: CostWeights,
    /// Where risk distances are measured.
    pub risk_distance: RiskDistance,
    /// Whether same-lane pairs (same entrance) are given a risk at their diverging point
    /// (the paper: every pair of routes with a common point) or only car following.
    pub risk_for_same_lane: bool,
    /// Car following in shared lanes (`None` in the paper).
    pub car_following: Option<CarFollowing>,
    /// Priority order with stretch exclusion (`None` in the paper).
    pub exclusion: Option<StretchExclusion>,
    /// With a priority order: charge each pair's risk to the vehicle that yields, measured
    /// against the priority vehicle's last plan (fallback change 3b). Without it the risk
    /// is symmetric, and a waiting vehicle close to its stretch deters the very vehicle it
    /// waits for.
    pub risk_to_yielding: bool,
    /// Weight (per metre) of the terminal term `-w_p (s_i(T) + tau_c v_i(T))` rewarding
    /// progress (fallback change 4; 0 in the paper).
    pub progress_weight_per_m: f64,
    /// Look-ahead `tau_c` (s) of the progress term: progress is valued where the vehicle
    /// will be `tau_c` after the horizon at its terminal speed.
    pub progress_lookahead_s: f64,
    /// Solver.
    pub solver: SolverKind,
    /// Wall-clock budget per solve (ms): when it runs out the best feasible iterate so far
    /// is applied and `DecisionInfo::budget_exhausted` is set.
    pub budget_ms: f64,
    /// Stopping tolerance of the solver (SLSQP: SciPy's `ftol`, absolute change of the
    /// objective; ours: largest projected-gradient step of a block, m/s^2).
    pub tolerance: f64,
    /// Most solver iterations per solve (besides the budget).
    pub max_iterations: u32,
}

/// Default wall-clock budget of one solve (ms).
pub const DEFAULT_BUDGET_MS: f64 = 50.0;

impl VicsConfig {
    /// The paper's VICS (Section IV-B, eq. 6-7, Table III) solved with SLSQP: horizon 20,
    /// accelerations in [-5, 5], predicted speeds in [0, 10], risk at the conflict point of
    /// every pair of conflicting routes. Name `vics-paper`.
    pub fn paper() -> Self {
        Self {
            name: "vics-paper",
            horizon_steps: 20,
            weights: CostWeights::PAPER,
            risk_distance: RiskDistance::ToPoint,
            risk_for_same_lane: true,
            car_following: None,
            exclusion: None,
            risk_to_yielding: false,
            progress_weight_per_m: 0.0,
            progress_lookahead_s: 0.0,
            solver: SolverKind::Slsqp,
            budget_ms: DEFAULT_BUDGET_MS,
            // SciPy's default `ftol` of `minimize(method="SLSQP")`.
            tolerance: 1e-6,
            // SciPy's default `maxiter`.
            max_iterations: 100,
        }
    }

    /// The real-time fallback `vics`: the paper's cost and horizon with the documented
    /// changes (car following, risk over the overlap stretch, priority order with stretch
    /// exclusion, terminal progress term) and our structure-aware solver.
    pub fn fallback() -> Self {
        Self {
            name: "vics",
            horizon_steps: 20,
            weights: CostWeights::PAPER,
            risk_distance: RiskDistance::ToStretch { past_gain: 10.0 },
            risk_for_same_lane: false,
            car_following: Some(CarFollowing {
                standstill_gap_m: 0.5,
                headway_s: 0.1,
            }),
            exclusion: Some(StretchExclusion {
                margin_m: 0.15,
                stop_decel_mps2: 4.5,
                priority: PriorityRule::BoxExit,
            }),
            risk_to_yielding: true,
            progress_weight_per_m: 2000.0,
            progress_lookahead_s: 0.5,
            solver: SolverKind::BlockNewton,
            budget_ms: DEFAULT_BUDGET_MS,
            tolerance: 1e-3,
            max_iterations: 800,
        }
    }

    /// The same settings with another wall-clock budget (ms; non-finite or non-positive
    /// values keep the current one, with a warning).
    pub fn with_budget_ms(mut self, budget_ms: f64) -> Self {
        if budget_ms.is_finite() && budget_ms > 0.0 {
            self.budget_ms = budget_ms;
        } else {
            tracing::warn!(
                "ignoring VICS budget {budget_ms} ms (must be a positive number of ms); keeping {} ms",
                self.budget_ms
            );
        }
        self
    }
}
