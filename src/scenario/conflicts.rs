//! The conflict table: for every pair of distinct routes, whether and where two bodies can
//! overlap, derived from the geometry by sampling (never typed in by hand).

use super::body::bodies_overlap;
use super::params::{APPROACH_M, BOX_HALF_M, VEHICLE_LENGTH_M};
use super::route::{Point, Route};
use std::sync::OnceLock;

/// Sampling step of the overlap search (m); stretches are widened by one step.
pub const STRETCH_SAMPLE_M: f64 = 0.1;
/// How far before the box entry the overlap search starts (m) for routes of different
/// entrances (bodies on distinct approach lanes cannot touch further out).
const SEARCH_BEFORE_BOX_M: f64 = 2.0 * BOX_HALF_M;

/// What kind of conflict two routes have (docs/scenario.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConflictKind {
    /// Centre lines cross inside the box.
    Crossing,
    /// Same exit: the routes join at the box exit and share the exit lane.
    Merging,
    /// Same entrance: the routes share the approach lane and part at the box entry.
    Diverging,
    /// Centre lines never meet but the bodies can overlap (opposing left turns).
    Touching,
}

/// A conflict seen from one route (`a`) against another (`b`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conflict {
    /// Kind of conflict.
    pub kind: ConflictKind,
    /// Conflict point in the intersection frame (crossing point, merge or diverge point, or
    /// the middle of the closest approach for touching routes).
    pub point: Point,
    /// Arc length of the conflict point along route `a` and route `b` (m).
    pub s_point_m: [f64; 2],
    /// Interval `[lo, hi]` of `s` on route `a` (index 0) and route `b` (index 1) over which
    /// the two bodies can overlap (m), conservative by one sampling step.
    pub stretch_m: [(f64, f64); 2],
}

impl Conflict {
    fn swapped(&self) -> Conflict {
        Conflict {
            kind: self.kind,
            point: self.point,
            s_point_m: [self.s_point_m[1], self.s_point_m[0]],
            stretch_m: [self.stretch_m[1], self.stretch_m[0]],
        }
    }
}

/// The conflict of route `a` with route `b` (`None` when their bodies never overlap or
/// when `a == b`, which is plain car following on one lane).
pub fn conflict(a: Route, b: Route) -> Option<&'static Conflict> {
    static TABLE: OnceLock<Vec<Option<Conflict>>> = OnceLock::new();
    TABLE.get_or_init(build_table)[a.index() * 12 + b.index()].as_ref()
}

/// Whether two routes share their approach lane (same entrance).
pub fn share_approach(a: Route, b: Route) -> bool {
    a.entrance() == b.entrance()
}

/// Whether two routes share their exit lane (same exit).
pub fn share_exit(a: Route, b: Route) -> bool {
    a.exit() == b.exit()
}

fn build_table() -> Vec<Option<Conflict>> {
    let mut table = vec![None; 144];
    for (i, &a) in Route::ALL.iter().enumerate() {
        for (j, &b) in Route::ALL.iter().enumerate().skip(i + 1) {
            if let Some(c) = derive_conflict(a, b) {
                table[j * 12 + i] = Some(c.swapped());
                table[i * 12 + j] = Some(c);
            }
        }
    }
    table
}

/// In-scene range of arc lengths sampled on a route for the pair.
fn sample_range(r: Route, shared_approach: bool) -> (f64, f64) {
    let lo = if shared_approach {
        0.0
    } else {
        APPROACH_M - SEARCH_BEFORE_BOX_M
    };
    (lo, r.passed_s_m())
}

fn samples(lo: f64, hi: f64) -> impl Iterator<Item = f64> + Clone {
    let n = ((hi - lo) / STRETCH_SAMPLE_M).ceil() as usize;
    (0..=n).map(move |k| (lo + k as f64 * STRETCH_SAMPLE_M).min(hi))
}

fn derive_conflict(a: Route, b: Route) -> Option<Conflict> {
    let shared_approach = share_approach(a, b);
    let (a_lo, a_hi) = sample_range(a, shared_approach);
    let (b_lo, b_hi) = sample_range(b, shared_approach);
    let mut stretch = [(f64::INFINITY, f64::NEG_INFINITY); 2];
    let b_samples: Vec<(f64, _)> = samples(b_lo, b_hi).map(|s| (s, b.pose(s))).collect();
    for sa in samples(a_lo, a_hi) {
        let pa = a.pose(sa);
        for (sb, pb) in &b_samples {
            // Cheap reject before the exact test.
            if (pa.x - pb.x).abs() > VEHICLE_LENGTH_M + 0.5
                || (pa.y - pb.y).abs() > VEHICLE_LENGTH_M + 0.5
            {
                continue;
            }
            if bodies_overlap(&pa, pb) {
                stretch[0].0 = stretch[0].0.min(sa);
                stretch[0].1 = stretch[0].1.max(sa);
                stretch[1].0 = stretch[1].0.min(*sb);
                stretch[1].1 = stretch[1].1.max(*sb);
            }
        }
    }
    if !stretch[0].0.is_finite() {
        return None;
    }
    let widen = |(lo, hi): (f64, f64), max: f64| {
        (
            (lo - STRETCH_SAMPLE_M).max(0.0),
            (hi + STRETCH_SAMPLE_M).min(max),
        )
    };
    let stretch_m = [widen(stretch[0], a_hi), widen(stretch[1], b_hi)];
    let (kind, point, s_point_m) = if shared_approach {
        let p = a.pose(APPROACH_M);
        (
            ConflictKind::Diverging,
            Point::new(p.x, p.y),
            [APPROACH_M, APPROACH_M],
        )
    } else if share_exit(a, b) {
        let p = a.pose(a.box_exit_s_m());
        (
            ConflictKind::Merging,
            Point::new(p.x, p.y),
            [a.box_exit_s_m(), b.box_exit_s_m()],
        )
    } else {
        let (sa, sb, dist) = closest_approach(a, b);
        let pa = a.pose(sa);
        let pb = b.pose(sb);
        let mid = Point::new((pa.x + pb.x) / 2.0, (pa.y + pb.y) / 2.0);
        let kind = if dist < 1e-6 {
            ConflictKind::Crossing
        } else {
            ConflictKind::Touching
        };
        (kind, mid, [sa, sb])
    };
    Some(Conflict {
        kind,
        point,
        s_point_m,
        stretch_m,
    })
}

/// Closest approach of the in-box centre lines of two routes: (s_a, s_b, distance).
/// A grid search followed by alternating golden-section refinement.
fn closest_approach(a: Route, b: Route) -> (f64, f64, f64) {
    let dist = |sa: f64, sb: f64| {
        let pa = a.pose(sa);
        let pb = b.pose(sb);
        (pa.x - pb.x).hypot(pa.y - pb.y)
    };
    let (a0, a1) = (a.box_entry_s_m(), a.box_exit_s_m());
    let (b0, b1) = (b.box_entry_s_m(), b.box_exit_s_m());
    let n = 200;
    let mut best = (a0, b0, f64::INFINITY);
    for i in 0..=n {
        let sa = a0 + (a1 - a0) * i as f64 / n as f64;
        for j in 0..=n {
            let sb = b0 + (b1 - b0) * j as f64 / n as f64;
            let d = dist(sa, sb);
            if d < best.2 {
                best = (sa, sb, d);
            }
        }
    }
    let (mut sa, mut sb) = (best.0, best.1);
    let mut ha = (a1 - a0) / n as f64;
    let mut hb = (b1 - b0) / n as f64;
    for _ in 0..60 {
        sa = golden(|x| dist(x, sb), (sa - ha).max(a0), (sa + ha).min(a1));
        sb = golden(|x| dist(sa, x), (sb - hb).max(b0), (sb + hb).min(b1));
        ha *= 0.7;
        hb *= 0.7;
    }
    (sa, sb, dist(sa, sb))
}

fn golden(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let m1 = hi - g * (hi - lo);
        let m2 = lo + g * (hi - lo);
        if f(m1) < f(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    (lo + hi) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn table_is_symmetric() {
        for a in Route::ALL {
            assert!(conflict(a, a).is_none());
            for b in Route::ALL {
                match (conflict(a, b), conflict(b, a)) {
                    (None, None) => {}
                    (Some(x), Some(y)) => assert_eq!(*x, y.swapped(), "{a}-{b}"),
                    _ => panic!("asymmetric {a}-{b}"),
                }
            }
        }
    }

    #[test]
    fn counts_per_kind() {
        let mut counts = std::collections::HashMap::new();
        for (i, &a) in Route::ALL.iter().enumerate() {
            for &b in &Route::ALL[i + 1..] {
                if let Some(c) = conflict(a, b) {
                    *counts.entry(c.kind).or_insert(0) += 1;
                }
            }
        }
        // Same entrance: 4 arms x C(3,2) = 12; same exit likewise 12.
        assert_eq!(counts.get(&ConflictKind::Diverging), Some(&12));
        assert_eq!(counts.get(&ConflictKind::Merging), Some(&12));
        // The classic 16 crossing points of a four-way intersection's through and left movements.
        assert_eq!(counts.get(&ConflictKind::Crossing), Some(&16), "{counts:?}");
        // Opposing left turns: DL-UR and LU-RD.
        assert_eq!(counts.get(&ConflictKind::Touching), Some(&2), "{counts:?}");
        let dl_ur = conflict(Route::DL, Route::UR).map(|c| c.kind);
        assert_eq!(dl_ur, Some(ConflictKind::Touching));
    }

    #[test]
    fn crossing_and_merging_points_lie_on_both_centre_lines() {
        for a in Route::ALL {
            for b in Route::ALL {
                let Some(c) = conflict(a, b) else { continue };
                if c.kind == ConflictKind::Touching {
                    continue;
                }
                for (r, s) in [(a, c.s_point_m[0]), (b, c.s_point_m[1])] {
                    let p = r.pose(s);
                    assert!(
                        Point::new(p.x, p.y).distance(c.point) < 1e-6,
                        "{a}-{b} {:?}",
                        c.kind
                    );
                    let (_, off) = r.project(c.point);
                    assert!(off < 1e-6);
                }
                assert!(
                    c.point.x.abs() <= BOX_HALF_M + 1e-9 && c.point.y.abs() <= BOX_HALF_M + 1e-9
                );
            }
        }
    }

    #[test]
    fn stretches_contain_every_sampled_overlap() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut found = 0;
        for a in Route::ALL {
            for b in Route::ALL {
                if a == b {
                    continue;
                }
                let c = conflict(a, b);
                for _ in 0..4000 {
                    let sa = rng.random_range(0.0..a.passed_s_m());
                    let sb = rng.random_range(0.0..b.passed_s_m());
                    if bodies_overlap(&a.pose(sa), &b.pose(sb)) {
                        found += 1;
                        let c = c.unwrap_or_else(|| {
                            panic!("{a}-{b} overlap at {sa},{sb} but no conflict")
                        });
                        assert!(
                            sa >= c.stretch_m[0].0 && sa <= c.stretch_m[0].1,
                            "{a}-{b} sa={sa} {:?}",
                            c.stretch_m
                        );
                        assert!(
                            sb >= c.stretch_m[1].0 && sb <= c.stretch_m[1].1,
                            "{a}-{b} sb={sb} {:?}",
                            c.stretch_m
                        );
                    }
                }
            }
        }
        assert!(
            found > 100,
            "the sampling found too few overlaps to test anything: {found}"
        );
    }

    #[test]
    fn merges_touch_well_before_the_merge_point_and_lanes_overlap_all_along() {
        let c = conflict(Route::DL, Route::RL).expect("DL and RL merge");
        assert_eq!(c.kind, ConflictKind::Merging);
        let before = c.s_point_m[0] - c.stretch_m[0].0;
        assert!(
            before > 4.0 && before < 12.0,
            "DL touches RL {before} m before the merge"
        );
        let d = conflict(Route::DL, Route::DR).expect("same approach");
        assert_eq!(d.kind, ConflictKind::Diverging);
        assert_eq!(d.stretch_m[0].0, 0.0);
    }
}
