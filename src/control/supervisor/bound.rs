//! How far a follower may be at each step ahead: at or before its stretch start, or a lane
//! gap behind the leader's lower envelope, or anywhere once that envelope is past the
//! leader's stretch end.

use super::envelope::ENVELOPE_LEN;
use super::pairs::{OrderedPair, PairGeometry};

/// Rounding allowance at a leader's stretch end (m): a predicted envelope counts as past
/// the stretch only this far beyond it.
pub const PAST_ROUNDING_M: f64 = 1e-9;

/// Bound on the follower's position `t` steps ahead, given the leader's lower envelope
/// value `leader_low_m` at that step.
#[inline]
pub fn follower_bound_m(pair: &OrderedPair, leader_low_m: f64) -> f64 {
    geometry_bound_m(pair.geometry, leader_low_m, pair.geometry.follower_lo_m)
}

/// The bound of a follower behind a leader whose lower envelope is at `leader_low_m`, for
/// geometry `g`, with the follower's stretch start taken as `lo_m`.
#[inline]
pub fn geometry_bound_m(g: &PairGeometry, leader_low_m: f64, lo_m: f64) -> f64 {
    if leader_low_m > g.leader_hi_m {
        return f64::INFINITY;
    }
    let lane = g.lane.map_or(f64::NEG_INFINITY, |l| {
        leader_low_m - l.leader_offset_m - l.gap_m + l.follower_offset_m
    });
    lo_m.max(lane)
}

/// Lowers `bound[t + 1]` to the pair's bound `t` steps after the next cycle, read from the
/// leader's lower envelope after its sent command (`leader_low_after[t]`); `bound[0]` is
/// not used by the check one cycle on.
#[inline]
pub fn tighten_after(
    bound: &mut [f64; ENVELOPE_LEN],
    pair: &OrderedPair,
    leader_low_after: &[f64; ENVELOPE_LEN],
) {
    let g = pair.geometry;
    for (b, &low) in bound[1..].iter_mut().zip(leader_low_after) {
        // The same envelope recomputed from the next state can differ by rounding: count
        // the leader past its stretch only once the prediction is clearly past it (the
        // bound is not continuous there).
        let bound_m = if low > g.leader_hi_m + PAST_ROUNDING_M {
            f64::INFINITY
        } else {
            geometry_bound_m(g, low.min(g.leader_hi_m), g.follower_lo_m)
        };
        *b = b.min(bound_m);
    }
}
