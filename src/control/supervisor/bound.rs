//! How far a follower may be at each step ahead: at or before its stretch start, or a lane
//! gap behind the leader's lower envelope, or anywhere once that envelope is past the
//! leader's stretch end.

use super::envelope::ENVELOPE_LEN;
use super::order::OrderedPair;

/// Bound on the follower's position `t` steps ahead, given the leader's lower envelope
/// value `leader_low_m` at that step.
#[inline]
pub fn follower_bound_m(pair: &OrderedPair, leader_low_m: f64) -> f64 {
    bound_with_lo_m(pair, leader_low_m, pair.geometry.follower_lo_m)
}

/// [`follower_bound_m`] with the follower's stretch start replaced by `lo_m` (the
/// supervisor's stricter "do not block the box" bound uses an earlier one).
#[inline]
pub fn bound_with_lo_m(pair: &OrderedPair, leader_low_m: f64, lo_m: f64) -> f64 {
    let g = pair.geometry;
    if leader_low_m > g.leader_hi_m {
        return f64::INFINITY;
    }
    let lane = g.lane.map_or(f64::NEG_INFINITY, |l| {
        leader_low_m - l.leader_offset_m - l.gap_m + l.follower_offset_m
    });
    lo_m.max(lane)
}

/// Lowers `bound[t]` to the pair's bound `t` steps ahead, for every `t`, with the
/// follower's stretch start moved back to `first_lo_m` if that is earlier.
#[inline]
pub fn tighten(
    bound: &mut [f64; ENVELOPE_LEN],
    pair: &OrderedPair,
    leader_low: &[f64; ENVELOPE_LEN],
    first_lo_m: f64,
) {
    let lo = pair.geometry.follower_lo_m.min(first_lo_m);
    for (b, &low) in bound.iter_mut().zip(leader_low) {
        *b = b.min(bound_with_lo_m(pair, low, lo));
    }
}
