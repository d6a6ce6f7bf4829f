//! The reference driver's following rule (docs/scenario.md, "Reference controllers for open
//! traffic"): keep a gap that lets the driver hold its speed for a reaction time `t_r`, then
//! brake at 5 m/s^2, and still stop 2 m behind where its leader would stop braking at
//! 5 m/s^2; otherwise accelerate at up to 5 m/s^2 towards a target speed. The same
//! machinery stops a driver at a line (a signal's or an all-way stop's stop line).
//!
//! Discrete reading (*ours*): commands are chosen every 0.1 s and held for the step, so the
//! command chosen now is the first step of the reaction. A driver takes the largest command
//! whose state after the step still satisfies the rule with the rest of the reaction time,
//! `t_r - 0.1 s`, against the leader's stopping point now. That point cannot move back
//! while the leader brakes at no more than 5 m/s^2, so it is the worst case of the step.
//! The follower's stopping distance in steps of 0.1 s is bounded by `v^2 / (2 b) + v dt / 2`
//! (the last step's speed floor), the leader's is at least `v^2 / (2 b)`: at equal speeds `v`
//! the gap is then `2 m + v (t_r + 0.05 s)`, and the rule can always be kept once it holds
//! (braking at 5 m/s^2 now is never worse than holding first).
//! Reaction times below one step are read as one step.

pub mod desired_speed;
pub mod leader;

pub use desired_speed::DesiredSpeeds;
pub use leader::{lane_leaders, LaneScope};

use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S};

/// Braking the rule assumes for both vehicles (m/s^2).
pub const RULE_BRAKE_MPS2: f64 = 5.0;
/// Gap left behind the leader's stopping point (m).
pub const STANDSTILL_GAP_M: f64 = 2.0;
/// Reaction time of human drivers (the signal's and the all-way stop's), s.
pub const HUMAN_REACTION_S: f64 = 0.9;
/// Reaction time of the overpass's automated vehicles: one control cycle (s).
pub const AUTOMATED_REACTION_S: f64 = 0.1;

/// What a driver sees of the vehicle ahead in its lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader {
    /// Free distance to the leader (m): its lead in the lane's coordinate minus the least
    /// lead at which the two bodies cannot overlap (bumper to bumper on a straight lane).
    pub gap_m: f64,
    /// Leader's speed (m/s).
    pub speed_mps: f64,
}

/// The following rule of one kind of driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowingRule {
    /// Reaction time `t_r` (s), at least one step.
    pub reaction_s: f64,
}

impl FollowingRule {
    /// The rule with reaction time `reaction_s` (read as one step when shorter or invalid).
    pub fn new(reaction_s: f64) -> Self {
        let reaction_s = if reaction_s.is_finite() {
            reaction_s.max(DT_S)
        } else {
            DT_S
        };
        Self { reaction_s }
    }

    /// The human drivers of the signal and the all-way stop (`t_r = 0.9 s`).
    pub fn human() -> Self {
        Self::new(HUMAN_REACTION_S)
    }

    /// The overpass's automated vehicles (`t_r = 0.1 s`).
    pub fn automated() -> Self {
        Self::new(AUTOMATED_REACTION_S)
    }

    /// Command (m/s^2) of a driver at `speed_mps` heading for `target_mps` with `leader`
    /// ahead (if any): the free-road command, capped by what keeps the rule's gap.
    pub fn accel_mps2(&self, speed_mps: f64, target_mps: f64, leader: Option<Leader>) -> f64 {
        let free = free_accel_mps2(speed_mps, target_mps);
        match leader {
            Some(l) => free.min(self.accel_behind_mps2(speed_mps, l)),
            None => free,
        }
    }

    /// Largest command (m/s^2, -5 when the rule cannot be kept) after which a driver at
    /// `speed_mps` still keeps the rule's gap to `leader`.
    pub fn accel_behind_mps2(&self, speed_mps: f64, leader: Leader) -> f64 {
        let v_l = leader.speed_mps.max(0.0);
        let budget_m = leader.gap_m + v_l * v_l / (2.0 * RULE_BRAKE_MPS2) - STANDSTILL_GAP_M;
        // Never drive this step into where the leader's rear is now (it only moves forward):
        // the rule alone lets a slow follower close in on a fast leader.
        let guard_m = leader.gap_m;
        limited_accel_mps2(
            speed_mps,
            budget_m,
            self.reaction_s - DT_S,
            RULE_BRAKE_MPS2,
            guard_m,
        )
    }
}

/// A scene vehicle from its key, route, arc length (m) and speed (m/s): the unit tests'
/// shorthand.
#[cfg(test)]
pub(crate) fn test_vehicle(
    key: usize,
    route: crate::scenario::Route,
    s_m: f64,
    speed_mps: f64,
) -> crate::control::SceneVehicle {
    crate::control::SceneVehicle {
        key,
        route,
        s_m,
        speed_mps,
    }
}

/// The check every reference controller makes first: one command slot per scene vehicle.
pub fn check_command_slots(
    scene: &crate::control::Scene<'_>,
    accel_mps2: &[f64],
) -> Result<(), crate::control::ControlError> {
    if accel_mps2.len() == scene.vehicles.len() {
        return Ok(());
    }
    Err(crate::control::ControlError::Failed(format!(
        "{} commands for {} vehicles",
        accel_mps2.len(),
        scene.vehicles.len()
    )))
}

/// Free-road command: towards `target_mps` at up to 5 m/s^2 either way.
pub fn free_accel_mps2(speed_mps: f64, target_mps: f64) -> f64 {
    ((target_mps - speed_mps) / DT_S).clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
}

/// Largest command (m/s^2) after which a driver at `speed_mps` can still stop within
/// `dist_m` braking at `decel_mps2` from the next step on (-5 when it cannot).
pub fn accel_to_stop_within_mps2(speed_mps: f64, dist_m: f64, decel_mps2: f64) -> f64 {
    limited_accel_mps2(speed_mps, dist_m, 0.0, decel_mps2, dist_m)
}

/// Whether a driver at `speed_mps` can stop within `dist_m` braking at `decel_mps2` from
/// now on, by the same bound of the stopping distance in steps as
/// [`accel_to_stop_within_mps2`] (so a driver found able to stop does so at that braking).
pub fn can_stop_within(speed_mps: f64, dist_m: f64, decel_mps2: f64) -> bool {
    let v = speed_mps.max(0.0);
    dist_m >= 0.0 && v * v / (2.0 * decel_mps2) + v * DT_S / 2.0 <= dist_m
}

/// Largest command whose state after the step satisfies
/// `ds + v' hold + stop(v') <= budget` and `ds <= guard`, where `ds = (v + v') dt / 2`
/// is the distance covered in the step, `v'` the speed after it and `stop(v')` a bound of
/// the stopping distance at `decel` in steps; -5 when none does.
fn limited_accel_mps2(
    speed_mps: f64,
    budget_m: f64,
    hold_s: f64,
    decel_mps2: f64,
    guard_m: f64,
) -> f64 {
    let v = speed_mps.max(0.0);
    let hold = hold_s.max(0.0);
    let decel = decel_mps2.max(1e-6);
    // Stopping from v' takes at most v'^2/(2 decel) + v' dt/2 in steps of dt (the last
    // step's speed floor adds up to v' dt/2), so
    // v'^2/(2 decel) + c v' + (v dt/2 - budget) <= 0 with c = dt + hold.
    let c = DT_S + hold;
    let k = v * DT_S / 2.0 - budget_m;
    let disc = c * c - 2.0 * k / decel;
    if disc < 0.0 || !disc.is_finite() {
        return -ACCEL_MAX_MPS2;
    }
    let by_rule = decel * (-c + disc.sqrt());
    let by_guard = 2.0 * guard_m / DT_S - v;
    let v_next = by_rule.min(by_guard);
    if v_next < 0.0 {
        return -ACCEL_MAX_MPS2;
    }
    ((v_next - v) / DT_S).clamp(-ACCEL_MAX_MPS2, ACCEL_MAX_MPS2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::dynamics::step_prior;

    /// Follower and leader on one straight lane on the prior model; returns the least gap.
    fn drive_pair(
        rule: FollowingRule,
        mut gap_m: f64,
        mut v_f: f64,
        mut v_l: f64,
        leader_cmd: impl Fn(usize) -> f64,
        steps: usize,
    ) -> (f64, f64, f64) {
        let (mut s_f, mut s_l) = (0.0, gap_m);
        let mut least = gap_m;
        for k in 0..steps {
            let a_f = rule.accel_mps2(
                v_f,
                10.0,
                Some(Leader {
                    gap_m,
                    speed_mps: v_l,
                }),
            );
            (s_f, v_f) = step_prior(s_f, v_f, a_f);
            (s_l, v_l) = step_prior(s_l, v_l, leader_cmd(k));
            gap_m = s_l - s_f;
            least = least.min(gap_m);
        }
        (least, gap_m, v_f)
    }

    #[test]
    fn steady_gap_is_standstill_plus_speed_times_reaction() {
        for rule in [FollowingRule::human(), FollowingRule::automated()] {
            // Leader cruising at 8 m/s; the follower settles to the rule's gap.
            let (_, gap, v) = drive_pair(rule, 40.0, 8.0, 8.0, |_| 0.0, 600);
            let want = STANDSTILL_GAP_M + 8.0 * (rule.reaction_s + DT_S / 2.0);
            assert!((v - 8.0).abs() < 1e-6, "speed {v}");
            assert!((gap - want).abs() < 0.05, "gap {gap} want {want}");
        }
    }

    #[test]
    fn emergency_stop_of_the_leader_is_survived_with_the_standstill_gap() {
        for rule in [FollowingRule::human(), FollowingRule::automated()] {
            for v in [2.0, 5.0, 8.0, 10.0] {
                // Settle behind a cruising leader, then the leader brakes fully.
                let (_, gap0, _) = drive_pair(rule, 50.0, v, v, |_| 0.0, 600);
                let (least, gap, v_f) =
                    drive_pair(rule, gap0, v, v, |k| if k >= 3 { -5.0 } else { 0.0 }, 200);
                assert!(v_f < 0.2, "still {v_f} m/s");
                assert!(
                    least > 0.0 && gap >= STANDSTILL_GAP_M - 0.05,
                    "{rule:?} v {v}: {gap}"
                );
            }
        }
    }

    #[test]
    fn a_slow_follower_never_runs_into_a_fast_leader_close_ahead() {
        // The literal rule would allow a negative gap behind a fast leader; the guard does not.
        let rule = FollowingRule::human();
        let (least, _, _) = drive_pair(rule, 0.3, 6.0, 10.0, |_| -5.0, 100);
        assert!(least > 0.0, "least gap {least}");
    }

    #[test]
    fn free_road_accelerates_at_five_towards_the_target() {
        let rule = FollowingRule::human();
        assert_eq!(rule.accel_mps2(3.0, 10.0, None), 5.0);
        assert!((rule.accel_mps2(6.9, 7.0, None) - 1.0).abs() < 1e-9);
        assert_eq!(rule.accel_mps2(9.0, 6.0, None), -5.0);
        // A leader far away does not matter.
        let far = Leader {
            gap_m: 200.0,
            speed_mps: 0.0,
        };
        assert_eq!(rule.accel_mps2(3.0, 10.0, Some(far)), 5.0);
    }

    #[test]
    fn queue_discharge_starts_as_soon_as_the_leader_moves() {
        let rule = FollowingRule::human();
        let stopped = Leader {
            gap_m: STANDSTILL_GAP_M,
            speed_mps: 0.0,
        };
        assert!(rule.accel_mps2(0.0, 10.0, Some(stopped)) <= 0.0);
        let moving = Leader {
            gap_m: STANDSTILL_GAP_M + 0.1,
            speed_mps: 2.0,
        };
        assert!(rule.accel_mps2(0.0, 10.0, Some(moving)) > 0.0);
    }

    #[test]
    fn stopping_at_a_line_ends_before_it_and_braking_stays_gentle() {
        for (v0, d0) in [(8.0, 40.0), (8.0, 11.2), (5.0, 4.5), (2.0, 1.0)] {
            let (mut s, mut v) = (0.0, v0);
            let mut hardest: f64 = 0.0;
            for _ in 0..400 {
                let a = accel_to_stop_within_mps2(v, d0 - s, 3.0).min(free_accel_mps2(v, v0));
                if v > 1e-3 {
                    hardest = hardest.min(a);
                }
                (s, v) = step_prior(s, v, a);
            }
            assert!(
                v.abs() < 1e-9 && s <= d0 + 1e-9 && s > d0 - 0.2,
                "{v0} {d0}: {s} {v}"
            );
            assert!(hardest >= -3.0 - 0.05, "{v0} {d0}: {hardest}");
        }
        assert!(can_stop_within(6.0, 6.3, 3.0) && !can_stop_within(6.0, 6.2, 3.0));
        assert!(!can_stop_within(1.0, -0.1, 5.0));
    }

    #[test]
    fn reaction_times_below_a_step_read_as_one_step() {
        assert_eq!(FollowingRule::new(0.0).reaction_s, DT_S);
        assert_eq!(FollowingRule::new(f64::NAN).reaction_s, DT_S);
        assert_eq!(FollowingRule::new(0.9).reaction_s, 0.9);
    }
}
