//! The risk term's pairs: which vehicles are charged with the paper's risk, where their
//! distances are measured, and (with the priority order) who goes first.

use super::{Prediction, Problem, Ranks};
use crate::control::vics::config::{RiskDistance, VicsConfig};
use crate::scenario::{conflict, share_approach};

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

impl Problem {
    /// Risk pairs: every pair of conflicting routes (the paper), or (fallback) those in
    /// different lanes that still have a stretch ahead of both, with the priority
    /// vehicle's factor fixed by its last plan when there is a priority order.
    pub(super) fn add_risk_pairs(
        &mut self,
        config: &VicsConfig,
        ranks: Ranks<'_>,
        warm: &Prediction,
    ) {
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
    pub(super) fn pair_order(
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
}
