//! The MPC problem of one control cycle: decision variables, prediction, cost, constraints
//! and their exact gradients.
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

use super::config::{CarFollowing, RiskDistance, VicsConfig};
use crate::scenario::dynamics::{applied_accel_mps2, step_prior};
use crate::scenario::lanes::{follow_gap_m, lane_offset_m, SharedLane};
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S, SPEED_MAX_MPS};
use crate::scenario::{conflict, share_approach, share_exit, Route};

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

/// Interval of a route a risk distance is measured to (a point when `lo == hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// Start of the interval (m).
    pub lo_m: f64,
    /// End of the interval (m).
    pub hi_m: f64,
    /// Factor on the distance beyond `hi_m`.
    pub past_gain: f64,
}

impl Span {
    /// Distance of `s` to the span and its derivative with respect to `s`.
    #[inline]
    pub fn distance(&self, s_m: f64) -> (f64, f64) {
        if s_m < self.lo_m {
            (self.lo_m - s_m, -1.0)
        } else if s_m > self.hi_m {
            (self.past_gain * (s_m - self.hi_m), self.past_gain)
        } else {
            (0.0, 0.0)
        }
    }
}

/// A pair of vehicles charged with the risk term.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskPair {
    /// First vehicle (index into the problem's vehicles).
    pub i: usize,
    /// Second vehicle.
    pub j: usize,
    /// Where `d_i` is measured on `i`'s route.
    pub span_i: Span,
    /// Where `d_j` is measured on `j`'s route.
    pub span_j: Span,
    /// With a priority order (fallback): `i` has priority and its factor
    /// `exp(-alpha d_i^2)` at steps `1..=T` is taken from its last plan (the warm start)
    /// rather than from `x`, so the risk is charged to the yielding vehicle `j` alone.
    pub fixed_i: Option<Vec<f64>>,
}

/// One inequality constraint `g(x) <= 0` on the predicted state at step `t` (1..=T).
/// Every row is affine in `x` except [`Row::StopBefore`], which is convex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Row {
    /// `v_i(t) - 10 <= 0`.
    SpeedMax {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
    },
    /// `-v_i(t) <= 0`.
    SpeedMin {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
    },
    /// Car following in lane coordinates `u = s - offset`:
    /// `base + headway * v_follow(t) - (u_lead(t) - u_follow(t)) <= 0`.
    Follow {
        /// Leader.
        lead: usize,
        /// Follower.
        follow: usize,
        /// Step.
        t: usize,
        /// Least overlap-free lead plus standstill gap, minus any start-up relaxation (m).
        base_gap_m: f64,
        /// Time headway (s).
        headway_s: f64,
        /// Lane offset of the leader's route (m; 0 on a shared approach).
        lead_offset_m: f64,
        /// Lane offset of the follower's route (m).
        follow_offset_m: f64,
    },
    /// Terminal car following (at `t = T`): the follower can stop behind the leader's
    /// stopping point, `(u_f + v_f^2 / (2 b)) - (u_l + lead_stop) + base <= 0`, where
    /// `lead_stop` is the leader's stopping distance at full braking from its speed at `T`
    /// in the last plan (data, so the row stays convex).
    FollowStop {
        /// Leader.
        lead: usize,
        /// Follower.
        follow: usize,
        /// Step (T).
        t: usize,
        /// Least overlap-free lead plus standstill gap (m).
        base_gap_m: f64,
        /// Leader's stopping distance (m).
        lead_stop_m: f64,
        /// Follower's deceleration `b` (m/s^2).
        decel_mps2: f64,
        /// Lane offset of the leader's route (m).
        lead_offset_m: f64,
        /// Lane offset of the follower's route (m).
        follow_offset_m: f64,
    },
    /// `s_m - s_i(t) <= 0`: vehicle `i` is past `s_m` at step `t` (it has left a stretch).
    Past {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
        /// Position (m).
        s_m: f64,
    },
    /// `s_i(t) - s_m <= 0`: vehicle `i` is still before `s_m` at step `t`.
    Before {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
        /// Position (m).
        s_m: f64,
    },
    /// `s_i(t) + v_i(t)^2 / (2 b) - s_m <= 0`: vehicle `i` can still stop before `s_m`.
    StopBefore {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
        /// Position (m).
        s_m: f64,
        /// Deceleration `b` (m/s^2).
        decel_mps2: f64,
    },
}

/// Kind and role of a row, part of its identity across cycles ([`RowId`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RowTag {
    /// [`Row::SpeedMax`].
    SpeedMax,
    /// [`Row::SpeedMin`].
    SpeedMin,
    /// [`Row::Follow`] on a shared approach.
    ApproachFollow,
    /// [`Row::Past`]: a leader past the point where it can no longer touch its follower.
    ApproachRelease,
    /// [`Row::Past`]: the vehicle with priority past its stretch (or merge release).
    Past,
    /// [`Row::Before`]: the yielding vehicle still before its stretch.
    Before,
    /// [`Row::StopBefore`]: the yielding vehicle can stop before its stretch.
    StopBefore,
    /// [`Row::Follow`] after a merge, in exit-lane coordinates.
    MergeFollow,
    /// [`Row::FollowStop`] on a shared approach.
    ApproachFollowStop,
    /// [`Row::FollowStop`] after a merge.
    MergeFollowStop,
}

/// The either-or conditions whose switching step is committed ([`Commitments`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Either {
    /// Car following on an approach until the leader has left the shared stretch.
    ApproachRelease,
    /// Stretch exclusion between vehicles of different lanes.
    Exclusion,
    /// A merge into a shared exit lane.
    Merge,
}

/// Identity of a row across cycles (for warm-starting its multiplier): kind, the keys of
/// the vehicles it concerns and its absolute step (cycle + t).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RowId {
    /// Kind of row and role.
    pub tag: RowTag,
    /// Key of the vehicle constrained.
    pub key: usize,
    /// Key of the other vehicle of the pair (`usize::MAX` for single-vehicle rows).
    pub other: usize,
    /// Absolute step.
    pub step: u64,
}

/// Derivative of a row with respect to one vehicle's predicted position and speed at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Partial {
    /// Vehicle.
    pub i: usize,
    /// Step (1..=T).
    pub t: usize,
    /// d g / d s_i(t).
    pub ds: f64,
    /// d g / d v_i(t).
    pub dv: f64,
}

/// A row's value and its (at most two) non-zero partials.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RowValue {
    /// `g(x)`.
    pub value: f64,
    /// Partials; only the first `len` are used.
    pub partials: [Partial; 2],
    /// Number of partials in use.
    pub len: usize,
}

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

/// Committed switching steps of either-or conditions, by (kind, key with priority, key
/// yielding): the absolute step at which the vehicle with priority is to be past its
/// release point. Kept from cycle to cycle so that noise cannot push a commitment later.
pub type Commitments = std::collections::HashMap<(Either, usize, usize), u64>;

/// Margin (m) beyond a release point that the warm start must reach for a new
/// commitment: a commitment made with no slack could slip by a step under noise.
pub const COMMIT_SLACK_M: f64 = 0.2;

/// The priority order of the fallback: `rank[i] < rank[j]` means `i` goes first.
pub type Ranks<'a> = &'a [f64];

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

    /// Number of decision variables `N * T`.
    pub fn dim(&self) -> usize {
        self.start.len() * self.horizon
    }

    fn push_row(&mut self, row: Row, tag: RowTag, key: usize, other: usize, cycle: u64, t: usize) {
        self.rows.push(row);
        self.row_ids.push(RowId {
            tag,
            key,
            other,
            step: cycle + t as u64,
        });
    }

    /// Speed rows that the acceleration bounds do not already imply: `v(t) <= 10` can only
    /// bind once `v0 + 5 tau t > 10`, `v(t) >= 0` once `v0 - 5 tau t < 0`. Dropping the
    /// implied rows leaves the feasible set, hence the optimum, unchanged.
    fn add_speed_rows(&mut self, cycle: u64) {
        for i in 0..self.start.len() {
            let v = self.start[i];
            for t in 1..=self.horizon {
                let reach = ACCEL_MAX_MPS2 * DT_S * t as f64;
                if v.speed_mps + reach > SPEED_MAX_MPS + 1e-12 {
                    self.push_row(
                        Row::SpeedMax { i, t },
                        RowTag::SpeedMax,
                        v.key,
                        usize::MAX,
                        cycle,
                        t,
                    );
                }
                if v.speed_mps - reach < -1e-12 {
                    self.push_row(
                        Row::SpeedMin { i, t },
                        RowTag::SpeedMin,
                        v.key,
                        usize::MAX,
                        cycle,
                        t,
                    );
                }
            }
        }
    }

    /// Risk pairs: every pair of conflicting routes (the paper), or (fallback) those in
    /// different lanes that still have a stretch ahead of both, with the priority
    /// vehicle's factor fixed by its last plan when there is a priority order.
    fn add_risk_pairs(&mut self, config: &VicsConfig, ranks: Ranks<'_>, warm: &Prediction) {
        let n = self.start.len();
        for a in 0..n {
            for b in a + 1..n {
                let (ra, rb) = (self.start[a].route, self.start[b].route);
                let Some(c) = conflict(ra, rb) else { continue };
                if share_approach(ra, rb) && !config.risk_for_same_lane {
                    continue;
                }
                let (span_a, span_b) = match config.risk_distance {
                    RiskDistance::ToPoint => (
                        Span {
                            lo_m: c.s_point_m[0],
                            hi_m: c.s_point_m[0],
                            past_gain: 1.0,
                        },
                        Span {
                            lo_m: c.s_point_m[1],
                            hi_m: c.s_point_m[1],
                            past_gain: 1.0,
                        },
                    ),
                    RiskDistance::ToStretch { past_gain } => {
                        let (sa, sb) = (c.stretch_m[0], c.stretch_m[1]);
                        // Nothing left to meet once either has left its stretch.
                        if self.start[a].s_m > sa.1 || self.start[b].s_m > sb.1 {
                            continue;
                        }
                        (
                            Span {
                                lo_m: sa.0,
                                hi_m: sa.1,
                                past_gain,
                            },
                            Span {
                                lo_m: sb.0,
                                hi_m: sb.1,
                                past_gain,
                            },
                        )
                    }
                };
                let ordered = match config.exclusion {
                    Some(ex) if config.risk_to_yielding => self
                        .pair_order(a, b, c, ex.margin_m, ranks)
                        .map(|first| first == a),
                    _ => None,
                };
                let pair = match ordered {
                    None => RiskPair {
                        i: a,
                        j: b,
                        span_i: span_a,
                        span_j: span_b,
                        fixed_i: None,
                    },
                    Some(a_first) => {
                        let (i, j, span_i, span_j) = if a_first {
                            (a, b, span_a, span_b)
                        } else {
                            (b, a, span_b, span_a)
                        };
                        let factors = (1..=self.horizon)
                            .map(|t| {
                                let (d, _) = span_i.distance(warm.s_m[self.at(i, t)]);
                                (-self.risk_alpha * d * d).exp()
                            })
                            .collect();
                        RiskPair {
                            i,
                            j,
                            span_i,
                            span_j,
                            fixed_i: Some(factors),
                        }
                    }
                };
                self.risk_pairs.push(pair);
            }
        }
    }

    /// Which of vehicles `a`, `b` (conflict `c` seen from `a`) goes first under the
    /// priority order: the one already inside its stretch, else the lower rank. `None`
    /// when either has already left its stretch (widened by `margin_m`).
    fn pair_order(
        &self,
        a: usize,
        b: usize,
        c: &crate::scenario::Conflict,
        margin_m: f64,
        ranks: Ranks<'_>,
    ) -> Option<usize> {
        let (sa, sb) = (self.start[a].s_m, self.start[b].s_m);
        let clear = [c.stretch_m[0].1 + margin_m, c.stretch_m[1].1 + margin_m];
        if sa >= clear[0] || sb >= clear[1] {
            return None;
        }
        // Whether a body is already where the two can overlap (the true stretch, not the
        // margin: a yielding vehicle held at the widened entry may be pushed a little past
        // it by noise without taking the other's turn).
        let lo = [c.stretch_m[0].0, c.stretch_m[1].0];
        let inside = [sa > lo[0], sb > lo[1]];
        let rank = |k: usize| ranks.get(k).copied().unwrap_or(k as f64);
        let a_first = match inside {
            [true, false] => true,
            [false, true] => false,
            // Both inside (should not happen): the one further in goes first.
            [true, true] => (sa - lo[0]) / (clear[0] - lo[0]) >= (sb - lo[1]) / (clear[1] - lo[1]),
            [false, false] => rank(a) <= rank(b),
        };
        Some(if a_first { a } else { b })
    }

    /// First step `t` in `1..=T` at which the prediction puts vehicle `i` at or past
    /// `s_m` (`T + 1` when it does not get there within the horizon).
    fn first_past(&self, pred: &Prediction, i: usize, s_m: f64) -> usize {
        (1..=self.horizon)
            .find(|&t| pred.s_m[self.at(i, t)] >= s_m)
            .unwrap_or(self.horizon + 1)
    }

    /// The step (1..=T, or T + 1 for "not within the horizon") at which vehicle `first`
    /// is to be past `release_m` for the either-or condition `tag` with `second`, which
    /// waits before `entry_m` until then (`None`: no such wait, car following). It is the
    /// first step at which the warm start reaches `release_m + COMMIT_SLACK_M`; when that
    /// is later than the previous cycle's commitment (the first vehicle fell behind, by
    /// noise), the later step is taken only if the waiting vehicle can still stop before
    /// `entry_m` by then at full braking: otherwise the commitment stands. Records it.
    fn commit(
        &mut self,
        tag: Either,
        first: usize,
        second: usize,
        release_m: f64,
        entry_m: Option<f64>,
        warm: &Prediction,
    ) -> usize {
        let key = (tag, self.start[first].key, self.start[second].key);
        let warm_t = self.first_past(warm, first, release_m + COMMIT_SLACK_M);
        let t_c = match self.previous.get(&key).copied() {
            Some(prev) => {
                let prev_t = (prev.saturating_sub(self.cycle) as usize).clamp(1, self.horizon);
                let can_wait = entry_m.is_none_or(|e| self.can_wait(second, e, warm_t));
                if warm_t <= prev_t || can_wait {
                    warm_t
                } else {
                    prev_t
                }
            }
            None => warm_t,
        };
        if t_c <= self.horizon {
            self.commitments.insert(key, self.cycle + t_c as u64);
        }
        t_c
    }

    /// Whether vehicle `i`, braking at 5 m/s^2 from now, is still before `entry_m` at
    /// step `t_c - 1` (for `t_c > T`: stops before it).
    fn can_wait(&self, i: usize, entry_m: f64, t_c: usize) -> bool {
        let v0 = self.start[i];
        if t_c > self.horizon {
            return v0.s_m + v0.speed_mps * v0.speed_mps / (2.0 * ACCEL_MAX_MPS2) <= entry_m;
        }
        let (mut s, mut v) = (v0.s_m, v0.speed_mps);
        for _ in 1..t_c {
            (s, v) = step_prior(s, v, -ACCEL_MAX_MPS2);
        }
        s <= entry_m
    }

    /// Car-following rows for every pair sharing an approach lane (same route included).
    /// For different routes the gap is needed only until the leader has left the stretch
    /// where the two can touch (`release`); the warm start says when (`t_r`): the rows hold
    /// for `t < t_r` and the leader is held to be past `release` at `t_r`.
    fn add_car_following(&mut self, config: &VicsConfig, warm: &Prediction, cycle: u64) {
        let Some(cf) = config.car_following else {
            return;
        };
        let margin = config.exclusion.map_or(0.0, |e| e.margin_m);
        let n = self.start.len();
        for a in 0..n {
            for b in a + 1..n {
                let (ra, rb) = (self.start[a].route, self.start[b].route);
                if !share_approach(ra, rb) {
                    continue;
                }
                let (lead, follow) = if self.start[a].s_m >= self.start[b].s_m {
                    (a, b)
                } else {
                    (b, a)
                };
                let (rl, rf) = (self.start[lead].route, self.start[follow].route);
                let release = if rl == rf {
                    f64::INFINITY
                } else {
                    match conflict(rl, rf) {
                        Some(c) => c.stretch_m[0].1 + margin,
                        None => continue,
                    }
                };
                let (l0, f0) = (self.start[lead], self.start[follow]);
                if l0.s_m >= release {
                    continue;
                }
                let t_r = self.commit(Either::ApproachRelease, lead, follow, release, None, warm);
                let base = follow_gap_m(rl, rf) + cf.standstill_gap_m;
                // A gap already shorter than required (spawned vehicles, noise) is restored
                // over the horizon rather than at once: the requirement starts at the
                // current gap and reaches its full value at t = T.
                let shortfall = (base + cf.headway_s * f0.speed_mps - (l0.s_m - f0.s_m)).max(0.0);
                for t in 1..t_r.min(self.horizon + 1) {
                    let relax = shortfall * (1.0 - t as f64 / self.horizon as f64);
                    self.push_row(
                        Row::Follow {
                            lead,
                            follow,
                            t,
                            base_gap_m: base - relax,
                            headway_s: cf.headway_s,
                            lead_offset_m: 0.0,
                            follow_offset_m: 0.0,
                        },
                        RowTag::ApproachFollow,
                        f0.key,
                        l0.key,
                        cycle,
                        t,
                    );
                }
                if t_r > self.horizon {
                    self.push_follow_stop(
                        lead,
                        follow,
                        base,
                        (0.0, 0.0),
                        warm,
                        RowTag::ApproachFollowStop,
                        cycle,
                    );
                } else {
                    self.push_row(
                        Row::Past {
                            i: lead,
                            t: t_r,
                            s_m: release,
                        },
                        RowTag::ApproachRelease,
                        l0.key,
                        f0.key,
                        cycle,
                        t_r,
                    );
                }
            }
        }
    }

    /// Exclusion rows for every conflicting pair in different approach lanes, in the order
    /// of `ranks` (a vehicle already inside its stretch goes first whatever its rank).
    ///
    /// "The later vehicle is not in its stretch while the earlier one has not left its own"
    /// is an either-or condition at every step. The warm start fixes its branch: if it has
    /// the earlier vehicle past its stretch at step `t_c`, the rows are "earlier one past at
    /// `t_c`" and "later one still before its stretch at `t_c - 1`" (positions only grow,
    /// so this covers every step before); if not within the horizon, the later one must be
    /// able to stop before its stretch at `T`. Both are linear or convex, and the warm start
    /// (the last plan, shifted) satisfies them, so each cycle keeps the last cycle's
    /// commitments and can only bring `t_c` earlier.
    fn add_exclusion(
        &mut self,
        config: &VicsConfig,
        ranks: Ranks<'_>,
        warm: &Prediction,
        cycle: u64,
    ) {
        let Some(ex) = config.exclusion else { return };
        let n = self.start.len();
        for a in 0..n {
            for b in a + 1..n {
                let (ra, rb) = (self.start[a].route, self.start[b].route);
                if share_approach(ra, rb) {
                    continue;
                }
                let Some(c) = conflict(ra, rb) else { continue };
                let Some(first_idx) = self.pair_order(a, b, c, ex.margin_m, ranks) else {
                    continue;
                };
                let clear = [
                    c.stretch_m[0].1 + ex.margin_m,
                    c.stretch_m[1].1 + ex.margin_m,
                ];
                let entry = [
                    c.stretch_m[0].0 - ex.margin_m,
                    c.stretch_m[1].0 - ex.margin_m,
                ];
                let (first, second, fc, se) = if first_idx == a {
                    (a, b, clear[0], entry[1])
                } else {
                    (b, a, clear[1], entry[0])
                };
                let (kf, ks) = (self.start[first].key, self.start[second].key);
                if share_exit(ra, rb) {
                    if let Some(cf) = config.car_following {
                        self.add_merge(first, second, se, cf, warm, cycle);
                        continue;
                    }
                }
                let t_c = self.commit(Either::Exclusion, first, second, fc, Some(se), warm);
                if t_c <= self.horizon {
                    self.push_row(
                        Row::Past {
                            i: first,
                            t: t_c,
                            s_m: fc,
                        },
                        RowTag::Past,
                        kf,
                        ks,
                        cycle,
                        t_c,
                    );
                    if t_c > 1 {
                        self.push_row(
                            Row::Before {
                                i: second,
                                t: t_c - 1,
                                s_m: se,
                            },
                            RowTag::Before,
                            ks,
                            kf,
                            cycle,
                            t_c - 1,
                        );
                    }
                } else {
                    self.push_row(
                        Row::StopBefore {
                            i: second,
                            t: self.horizon,
                            s_m: se,
                            decel_mps2: ex.stop_decel_mps2,
                        },
                        RowTag::StopBefore,
                        ks,
                        kf,
                        cycle,
                        self.horizon,
                    );
                }
            }
        }
    }

    /// A merge (same exit, different entrances) in the priority order: the two share the
    /// exit lane, so rather than wait until `first` has left the whole merge stretch (which
    /// ends where it leaves the scene), `second` may enter its stretch once `first` is far
    /// enough ahead that `second` at the entry would already be a following gap behind, and
    /// from then on follows it in exit-lane coordinates (`u = s - s_merge`). The warm start
    /// says when `first` gets that far (`t_c`), as for [`Problem::add_exclusion`].
    fn add_merge(
        &mut self,
        first: usize,
        second: usize,
        entry_s_m: f64,
        cf: CarFollowing,
        warm: &Prediction,
        cycle: u64,
    ) {
        let (rf, rs) = (self.start[first].route, self.start[second].route);
        let (kf, ks) = (self.start[first].key, self.start[second].key);
        let (of, os) = (
            lane_offset_m(rf, SharedLane::Exit),
            lane_offset_m(rs, SharedLane::Exit),
        );
        let base = follow_gap_m(rf, rs) + cf.standstill_gap_m;
        let release = of + (entry_s_m - os) + base;
        let t_c = self.commit(Either::Merge, first, second, release, Some(entry_s_m), warm);
        if t_c > self.horizon {
            self.push_row(
                Row::StopBefore {
                    i: second,
                    t: self.horizon,
                    s_m: entry_s_m,
                    decel_mps2: self.stop_decel_mps2,
                },
                RowTag::StopBefore,
                ks,
                kf,
                cycle,
                self.horizon,
            );
            return;
        }
        self.push_row(
            Row::Past {
                i: first,
                t: t_c,
                s_m: release,
            },
            RowTag::Past,
            kf,
            ks,
            cycle,
            t_c,
        );
        if t_c > 1 {
            self.push_row(
                Row::Before {
                    i: second,
                    t: t_c - 1,
                    s_m: entry_s_m,
                },
                RowTag::Before,
                ks,
                kf,
                cycle,
                t_c - 1,
            );
        }
        for t in t_c..=self.horizon {
            self.push_row(
                Row::Follow {
                    lead: first,
                    follow: second,
                    t,
                    base_gap_m: base,
                    headway_s: cf.headway_s,
                    lead_offset_m: of,
                    follow_offset_m: os,
                },
                RowTag::MergeFollow,
                ks,
                kf,
                cycle,
                t,
            );
        }
        self.push_follow_stop(
            first,
            second,
            base,
            (of, os),
            warm,
            RowTag::MergeFollowStop,
            cycle,
        );
    }

    /// The terminal following row of a pair whose gap rows reach `T`.
    #[allow(clippy::too_many_arguments)]
    fn push_follow_stop(
        &mut self,
        lead: usize,
        follow: usize,
        base_gap_m: f64,
        offsets: (f64, f64),
        warm: &Prediction,
        tag: RowTag,
        cycle: u64,
    ) {
        let t = self.horizon;
        let v_lead = warm.v_mps[self.at(lead, t)].max(0.0);
        self.push_row(
            Row::FollowStop {
                lead,
                follow,
                t,
                base_gap_m,
                lead_stop_m: v_lead * v_lead / (2.0 * ACCEL_MAX_MPS2),
                decel_mps2: self.stop_decel_mps2,
                lead_offset_m: offsets.0,
                follow_offset_m: offsets.1,
            },
            tag,
            self.start[follow].key,
            self.start[lead].key,
            cycle,
            t,
        );
    }

    /// Index into the prediction of vehicle `i` at step `t`.
    #[inline]
    pub fn at(&self, i: usize, t: usize) -> usize {
        i * (self.horizon + 1) + t
    }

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
