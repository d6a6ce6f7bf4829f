//! Shared-lane gaps against sampled body overlaps, and leaders against a brute force.

use super::*;
use rand::{Rng, SeedableRng};

#[test]
fn gaps_rule_out_every_sampled_overlap() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut checked = 0;
    for lead in Route::ALL {
        for follow in Route::ALL {
            let Some(lane) = shared_lane(lead, follow) else {
                continue;
            };
            let gap = follow_gap_m(lead, follow);
            assert!(
                (VEHICLE_LENGTH_M..2.0 * VEHICLE_LENGTH_M).contains(&gap),
                "{lead}-{follow}: {gap}"
            );
            let (ol, of) = (lane_offset_m(lead, lane), lane_offset_m(follow, lane));
            for _ in 0..20_000 {
                let sl = rng.random_range(0.0..lead.passed_s_m());
                let sf = rng.random_range(0.0..follow.passed_s_m());
                if (sl - ol) - (sf - of) >= gap {
                    checked += 1;
                    assert!(
                        !bodies_overlap(&lead.pose(sl), &follow.pose(sf)),
                        "{lead} at {sl} leads {follow} at {sf} by the gap {gap} yet they overlap"
                    );
                }
            }
        }
    }
    assert!(
        checked > 10_000,
        "too few configurations checked: {checked}"
    );
}

#[test]
fn gaps_keep_bodies_apart_on_a_fine_grid_beyond_the_gap() {
    // Every follower position on a 5 cm grid, leaders at the gap and a little beyond.
    let mut exits = 0;
    for lead in Route::ALL {
        for follow in Route::ALL {
            let Some(lane) = shared_lane(lead, follow) else {
                continue;
            };
            exits += usize::from(lane == SharedLane::Exit);
            let g = follow_gap_m(lead, follow);
            let (ol, of) = (lane_offset_m(lead, lane), lane_offset_m(follow, lane));
            let mut sf = 0.0;
            while sf < follow.passed_s_m() {
                for extra in [0.0, 0.37, 1.1, 2.9] {
                    let sl = sf - of + ol + g + extra;
                    if (0.0..lead.passed_s_m()).contains(&sl) {
                        assert!(
                            !bodies_overlap(&follow.pose(sf), &lead.pose(sl)),
                            "{lead}-{follow} {sf}"
                        );
                    }
                }
                sf += 0.05;
            }
        }
    }
    assert_eq!(exits, 24, "12 merging pairs, both ways");
    assert!(shared_lane(Route::DL, Route::LU).is_none());
    assert_eq!(follow_gap_m(Route::DL, Route::LU), VEHICLE_LENGTH_M);
    assert_eq!(shared_lane(Route::DL, Route::RL), Some(SharedLane::Exit));
    assert_eq!(
        shared_lane(Route::DL, Route::DL),
        Some(SharedLane::Approach)
    );
}

#[test]
fn turns_and_merges_need_more_than_a_body_length() {
    // On a turn the chord is shorter than the arc; where paths part or join, a turning
    // body's corner reaches beyond a straight body's bumper.
    for (a, b) in [
        (Route::DL, Route::DL),
        (Route::DR, Route::DU),
        (Route::DL, Route::RL),
    ] {
        let gap = follow_gap_m(a, b);
        assert!(gap > VEHICLE_LENGTH_M + 0.1, "{a} leads {b}: {gap}");
    }
    // A straight route: exactly a body length plus the sampling allowance.
    assert!((follow_gap_m(Route::DU, Route::DU) - VEHICLE_LENGTH_M).abs() < 0.11);
    assert!(max_follow_gap_m() < 2.0 * VEHICLE_LENGTH_M);
}

#[test]
fn contact_on_an_approach_ends_where_the_routes_part_and_on_an_exit_begins_at_the_merge() {
    let p = |route, s_m| LanePlace { route, s_m };
    // Same route: always, whatever the distance.
    assert_eq!(
        in_contact(p(Route::DU, 70.0), p(Route::DU, 1.0)),
        Some(SharedLane::Approach)
    );
    assert_eq!(in_contact(p(Route::DU, 1.0), p(Route::DU, 70.0)), None);
    // Diverging: a leader far past the box cannot touch a follower turning the other way.
    assert!(in_contact(p(Route::DU, 30.0), p(Route::DL, 20.0)).is_some());
    assert!(in_contact(p(Route::DU, 75.0), p(Route::DL, 20.0)).is_none());
    // Merging: the follower on another approach is not yet behind the leader ...
    let (lead, follow) = (Route::DL, Route::RL);
    let c = conflict(lead, follow).unwrap();
    // Just before it leaves the scene (half a body past the box exit).
    let lead_s = c.stretch_m[0].1 - 0.5;
    assert!(lead_s > lead.box_exit_s_m());
    assert!(in_contact(p(lead, lead_s), p(follow, 10.0)).is_none());
    // ... until it reaches its merge stretch.
    assert_eq!(
        in_contact(p(lead, lead_s), p(follow, c.stretch_m[1].0 + 0.1)),
        Some(SharedLane::Exit)
    );
    // Crossing routes share no lane.
    assert!(lead_by_m(p(Route::DU, 40.0), p(Route::LR, 40.0)).is_none());
}

/// The leader by definition: among all vehicles in contact, the least gap (ties: lower
/// index ahead).
fn brute_leader(places: &[LanePlace], i: usize) -> Option<Leader> {
    let mut best: Option<Leader> = None;
    for (j, &lead) in places.iter().enumerate() {
        if j == i {
            continue;
        }
        let Some((lane, by)) = lead_by_m(lead, places[i]) else {
            continue;
        };
        if by == 0.0 && j > i {
            continue;
        }
        if in_contact(lead, places[i]).is_none() {
            continue;
        }
        let gap_m = by - follow_gap_m(lead.route, places[i].route);
        if best.is_none_or(|b| gap_m < b.gap_m) {
            best = Some(Leader {
                index: j,
                lane,
                lead_by_m: by,
                gap_m,
            });
        }
    }
    best
}

#[test]
fn leaders_match_the_brute_force_on_crowded_random_scenes() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let mut leaders = LaneLeaders::default();
    let (mut with, mut exit) = (0usize, 0usize);
    for n in [0usize, 1, 2, 5, 12, 40, 64] {
        for _ in 0..20 {
            let places: Vec<LanePlace> = (0..n)
                .map(|_| {
                    let route = Route::ALL[rng.random_range(0..12)];
                    // Mostly on the approach, some in the box and beyond, a few exact ties.
                    let s_m = if rng.random_bool(0.05) {
                        20.0
                    } else {
                        rng.random_range(0.0..route.passed_s_m())
                    };
                    LanePlace { route, s_m }
                })
                .collect();
            leaders.build(&places);
            assert_eq!(leaders.leaders().len(), n);
            for i in 0..n {
                let got = leaders.leader(i);
                let want = brute_leader(&places, i);
                assert_eq!(
                    got.map(|l| l.gap_m),
                    want.map(|l| l.gap_m),
                    "{places:?} vehicle {i}"
                );
                if let Some(l) = got {
                    with += 1;
                    exit += usize::from(l.lane == SharedLane::Exit);
                    assert!(l.lead_by_m >= 0.0 && l.index != i);
                }
            }
        }
    }
    assert!(
        with > 500 && exit > 20,
        "{with} leaders, {exit} on an exit lane"
    );
}

#[test]
fn queues_list_an_approach_front_first() {
    let places: Vec<LanePlace> = [(Route::DL, 10.0), (Route::UD, 5.0), (Route::DU, 30.0)]
        .iter()
        .map(|&(route, s_m)| LanePlace { route, s_m })
        .collect();
    let mut leaders = LaneLeaders::default();
    leaders.build(&places);
    assert_eq!(leaders.approach_queue(Arm::D), &[2, 0]);
    assert_eq!(leaders.approach_queue(Arm::U), &[1]);
    assert!(leaders.approach_queue(Arm::L).is_empty());
    assert_eq!(leaders.leader(0).map(|l| l.index), Some(2));
}

#[test]
fn the_vehicle_ahead_on_the_approach_is_the_nearest_of_the_entrance() {
    let at = |route, s_m| LanePlace { route, s_m };
    let me = at(Route::DL, 10.0);
    let others = [
        at(Route::DU, 40.0),
        at(Route::LR, 12.0),
        at(Route::DR, 25.0),
        at(Route::DL, 10.0),
        at(Route::DL, 5.0),
    ];
    // LR is of another entrance, the DL at 10 m is level (not ahead), the DL at 5 m behind.
    assert_eq!(
        nearest_ahead_on_approach(me, others).map(|(j, _)| j),
        Some(2)
    );
    assert!(nearest_ahead_on_approach(at(Route::DU, 41.0), others).is_none());
}
