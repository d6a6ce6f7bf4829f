//! Checking and map-matching one received vehicle state.
//!
//! Every message on a `/crossway/vehicle/<id>/state` topic goes through [`validate`]: it is
//! decoded (malformed CDR is a rejection, never a panic), its numbers and names are checked,
//! its position is projected onto its route's centre line (giving the arc length `s` and the
//! lateral offset `d`), and its stamp is compared with the clock and the last accepted stamp.
//! The first failing check names the [`RejectReason`].

use std::str::FromStr;

use crate::ros::msgs::{Time, VehicleState, FRAME_ID};
use crate::scenario::params::SPEED_MAX_MPS;
use crate::scenario::{Point, Route};

/// Why an input message was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RejectReason {
    /// The bytes are not a `VehicleState` in CDR.
    MalformedCdr,
    /// The message's `vehicle_id` is not the id of the topic it came on (two topics
    /// claiming one vehicle id, or a mislabelled vehicle).
    VehicleIdConflict,
    /// The header's frame is not `intersection`.
    WrongFrame,
    /// x, y or speed is NaN or infinite.
    NonFinite,
    /// Speed below zero (beyond a small sensor tolerance).
    NegativeSpeed,
    /// Speed far beyond what a vehicle here can do.
    AbsurdSpeed,
    /// Route is not one of the twelve.
    UnknownRoute,
    /// The vehicle's route differs from the one it announced before.
    RouteChanged,
    /// Position more than the allowed distance off the route's centre line (or beyond its ends).
    OffRoute,
    /// Stamp with `nanosec >= 1e9` (not normalised: rejected, never reinterpreted).
    MalformedStamp,
    /// Stamp too far in the future.
    FutureStamp,
    /// Stamp not newer than the last accepted one.
    StaleStamp,
}

impl RejectReason {
    /// Every reason, for counters.
    pub const ALL: [RejectReason; 12] = [
        RejectReason::MalformedCdr,
        RejectReason::VehicleIdConflict,
        RejectReason::WrongFrame,
        RejectReason::NonFinite,
        RejectReason::NegativeSpeed,
        RejectReason::AbsurdSpeed,
        RejectReason::UnknownRoute,
        RejectReason::RouteChanged,
        RejectReason::OffRoute,
        RejectReason::MalformedStamp,
        RejectReason::FutureStamp,
        RejectReason::StaleStamp,
    ];

    /// Stable snake_case name (published in `RejectedInput.reason`, counted in reports).
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::MalformedCdr => "malformed_cdr",
            RejectReason::VehicleIdConflict => "vehicle_id_conflict",
            RejectReason::WrongFrame => "wrong_frame",
            RejectReason::NonFinite => "non_finite",
            RejectReason::NegativeSpeed => "negative_speed",
            RejectReason::AbsurdSpeed => "absurd_speed",
            RejectReason::UnknownRoute => "unknown_route",
            RejectReason::RouteChanged => "route_changed",
            RejectReason::OffRoute => "off_route",
            RejectReason::MalformedStamp => "malformed_stamp",
            RejectReason::FutureStamp => "future_stamp",
            RejectReason::StaleStamp => "stale_stamp",
        }
    }
}

/// Thresholds of the checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidationLimits {
    /// Largest lateral offset from the route's centre line (m).
    pub max_lateral_m: f64,
    /// Largest stamp lead over the coordinator's clock (s).
    pub max_future_s: f64,
    /// Speeds in `[-speed_tolerance_mps, 0)` count as 0 (m/s).
    pub speed_tolerance_mps: f64,
    /// Speeds above this are absurd (m/s); those in `(SPEED_MAX, absurd]` are clamped to the max.
    pub absurd_speed_mps: f64,
    /// Arc lengths allowed before the route start and after its end (m).
    pub route_end_slack_m: f64,
}

impl Default for ValidationLimits {
    fn default() -> Self {
        Self {
            max_lateral_m: 1.5,
            max_future_s: 0.5,
            speed_tolerance_mps: 0.1,
            absurd_speed_mps: 1.5 * SPEED_MAX_MPS,
            route_end_slack_m: 10.0,
        }
    }
}

/// A state that passed every check, map-matched onto its route.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidState {
    /// Route followed.
    pub route: Route,
    /// Arc length of the projection onto the route (m).
    pub s_m: f64,
    /// Unsigned lateral offset from the centre line (m).
    pub lateral_m: f64,
    /// Speed along the route, clamped into [0, 10] (m/s).
    pub speed_mps: f64,
    /// Measurement stamp.
    pub stamp: Time,
}

/// A dropped message: why, and which vehicle it claimed to be (empty when unreadable).
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// Why it was dropped.
    pub reason: RejectReason,
    /// The `vehicle_id` field, if the message decoded.
    pub claimed_id: String,
    /// Stamp of the message, if it decoded.
    pub stamp: Option<Time>,
}

/// What the coordinator knows about the vehicle before this message.
#[derive(Debug, Clone, Copy, Default)]
pub struct Previous {
    /// Stamp of the last accepted state.
    pub stamp: Option<Time>,
    /// Route of the last accepted state.
    pub route: Option<Route>,
}

/// Decodes and checks one message received on the state topic of `topic_id`.
pub fn validate(
    bytes: &[u8],
    topic_id: &str,
    previous: Previous,
    now: Time,
    limits: &ValidationLimits,
) -> Result<(VehicleState, ValidState), Rejection> {
    let msg: VehicleState = crate::ros::cdr::decode(bytes).map_err(|_| Rejection {
        reason: RejectReason::MalformedCdr,
        claimed_id: String::new(),
        stamp: None,
    })?;
    let reject = |reason| Rejection {
        reason,
        claimed_id: msg.vehicle_id.clone(),
        stamp: Some(msg.header.stamp),
    };
    if msg.vehicle_id != topic_id {
        return Err(reject(RejectReason::VehicleIdConflict));
    }
    if msg.header.frame_id != FRAME_ID {
        return Err(reject(RejectReason::WrongFrame));
    }
    if !(msg.x.is_finite() && msg.y.is_finite() && msg.speed.is_finite()) {
        return Err(reject(RejectReason::NonFinite));
    }
    if msg.speed < -limits.speed_tolerance_mps {
        return Err(reject(RejectReason::NegativeSpeed));
    }
    if msg.speed > limits.absurd_speed_mps {
        return Err(reject(RejectReason::AbsurdSpeed));
    }
    let route = Route::from_str(&msg.route).map_err(|_| reject(RejectReason::UnknownRoute))?;
    if previous.route.is_some_and(|r| r != route) {
        return Err(reject(RejectReason::RouteChanged));
    }
    let (s_m, lateral_m) = route.project(Point::new(msg.x, msg.y));
    let s_ok = s_m >= -limits.route_end_slack_m
        && s_m <= route.total_length_m() + limits.route_end_slack_m;
    if !(lateral_m.is_finite() && lateral_m <= limits.max_lateral_m && s_ok) {
        return Err(reject(RejectReason::OffRoute));
    }
    let stamp = msg.header.stamp;
    // `Time`'s ordering and `as_nanos` disagree on a non-normalised stamp (1 s + 1.5e9 ns
    // sorts before 2 s yet is later): such a stamp is refused, so both checks below compare
    // alike.
    if stamp.nanosec >= 1_000_000_000 {
        return Err(reject(RejectReason::MalformedStamp));
    }
    let lead_s = (stamp.as_nanos() - now.as_nanos()) as f64 * 1e-9;
    if lead_s > limits.max_future_s {
        return Err(reject(RejectReason::FutureStamp));
    }
    if previous.stamp.is_some_and(|p| stamp <= p) {
        return Err(reject(RejectReason::StaleStamp));
    }
    let valid = ValidState {
        route,
        s_m,
        lateral_m,
        speed_mps: msg.speed.clamp(0.0, SPEED_MAX_MPS),
        stamp,
    };
    Ok((msg, valid))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::Header;

    fn state_at(route: Route, s_m: f64, speed: f64, stamp: Time) -> VehicleState {
        let p = route.pose(s_m);
        VehicleState {
            header: Header::intersection(stamp),
            vehicle_id: "v1".into(),
            route: route.name().into(),
            x: p.x,
            y: p.y,
            speed,
        }
    }

    fn check(
        msg: &VehicleState,
        previous: Previous,
        now: Time,
    ) -> Result<ValidState, RejectReason> {
        let bytes = crate::ros::cdr::encode(msg).unwrap();
        validate(&bytes, "v1", previous, now, &ValidationLimits::default())
            .map(|(_, v)| v)
            .map_err(|r| r.reason)
    }

    #[test]
    fn accepts_and_map_matches_exactly() {
        let now = Time {
            sec: 100,
            nanosec: 0,
        };
        for route in Route::ALL {
            for s in [3.0, 44.5, route.centre_s_m(), route.box_exit_s_m() + 1.0] {
                let v = check(&state_at(route, s, 7.25, now), Previous::default(), now).unwrap();
                assert!((v.s_m - s).abs() < 1e-9, "{route} s {s} -> {}", v.s_m);
                assert!(v.lateral_m < 1e-9);
                assert_eq!(v.speed_mps, 7.25);
            }
        }
    }

    #[test]
    fn each_bad_input_has_its_reason() {
        let now = Time {
            sec: 100,
            nanosec: 0,
        };
        let good = state_at(Route::DL, 20.0, 5.0, now);
        let prev = Previous {
            stamp: Some(Time {
                sec: 99,
                nanosec: 0,
            }),
            route: Some(Route::DL),
        };
        assert!(check(&good, prev, now).is_ok());
        let mut cases: Vec<(VehicleState, RejectReason)> = Vec::new();
        let mut m = good.clone();
        m.x = f64::NAN;
        cases.push((m, RejectReason::NonFinite));
        let mut m = good.clone();
        m.speed = f64::INFINITY;
        cases.push((m, RejectReason::NonFinite));
        let mut m = good.clone();
        m.speed = -3.0;
        cases.push((m, RejectReason::NegativeSpeed));
        let mut m = good.clone();
        m.speed = 300.0;
        cases.push((m, RejectReason::AbsurdSpeed));
        let mut m = good.clone();
        m.route = "XX".into();
        cases.push((m, RejectReason::UnknownRoute));
        let mut m = good.clone();
        m.route = "DR".into();
        cases.push((m, RejectReason::RouteChanged));
        let mut m = good.clone();
        m.x += 1.6;
        cases.push((m, RejectReason::OffRoute));
        let mut m = good.clone();
        m.header.stamp = Time {
            sec: 100,
            nanosec: 600_000_000,
        };
        cases.push((m, RejectReason::FutureStamp));
        let mut m = good.clone();
        m.header.stamp = Time {
            sec: 99,
            nanosec: 0,
        };
        cases.push((m, RejectReason::StaleStamp));
        let mut m = good.clone();
        // 99 s + 1.5e9 ns: after the last stamp by nanoseconds, before it by field order.
        m.header.stamp = Time {
            sec: 99,
            nanosec: 1_500_000_000,
        };
        cases.push((m, RejectReason::MalformedStamp));
        let mut m = good.clone();
        m.header.stamp = Time {
            sec: 99,
            nanosec: 1_000_000_000,
        };
        cases.push((m, RejectReason::MalformedStamp));
        let mut m = good.clone();
        m.vehicle_id = "v2".into();
        cases.push((m, RejectReason::VehicleIdConflict));
        let mut m = good.clone();
        m.header.frame_id = "map".into();
        cases.push((m, RejectReason::WrongFrame));
        for (m, want) in cases {
            assert_eq!(check(&m, prev, now).err(), Some(want), "{m:?}");
        }
        // Slightly into the future is fine; slight negative speed counts as standing.
        let mut m = good.clone();
        m.header.stamp = Time {
            sec: 100,
            nanosec: 400_000_000,
        };
        m.speed = -0.05;
        assert_eq!(check(&m, prev, now).unwrap().speed_mps, 0.0);
    }

    #[test]
    fn malformed_bytes_never_panic() {
        let now = Time { sec: 1, nanosec: 0 };
        let good = crate::ros::cdr::encode(&state_at(Route::UD, 10.0, 4.0, now)).unwrap();
        let lim = ValidationLimits::default();
        for cut in 0..good.len() {
            let r = validate(&good[..cut], "v1", Previous::default(), now, &lim);
            assert_eq!(
                r.err().map(|r| r.reason),
                Some(RejectReason::MalformedCdr),
                "cut {cut}"
            );
        }
        let mut junk = good.clone();
        junk[0] = 0x7f;
        assert!(validate(&junk, "v1", Previous::default(), now, &lim).is_err());
        let mut huge_len = good.clone();
        // String length field of frame_id set absurdly large.
        huge_len[12] = 0xff;
        huge_len[13] = 0xff;
        huge_len[14] = 0xff;
        assert!(validate(&huge_len, "v1", Previous::default(), now, &lim).is_err());
    }
}
