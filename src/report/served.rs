//! Served vehicles and their delays, from a recording's vehicle states alone (open traffic,
//! `crossway demo --traffic`).
//!
//! A vehicle is served when one of its states lies past its route's pass point (rear bumper
//! past the box exit). Its road delay is the time from its first recorded state to that
//! state, minus the free-flow time from where and how fast it was first seen
//! ([`free_flow_steps`]). The time a vehicle waited in its entry queue before it reached the
//! road is not in a recording (a queued vehicle publishes nothing), so this delay is the
//! offline delay minus the queue wait: equal to it when nobody queued.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::stats::Stats;
use crate::record::read::Recording;
use crate::ros::cdr;
use crate::ros::msgs::{RosMessage, VehicleState};
use crate::scenario::params::DT_S;
use crate::scenario::route::Point;
use crate::scenario::{free_flow_steps, Route};

/// The vehicles of a recording: how many were seen and served, and their road delays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServedVehicles {
    /// Vehicle ids with at least one state on a known route.
    pub seen: usize,
    /// Those with a state past their pass point.
    pub served: usize,
    /// Road delay of the served vehicles [s] (see the module doc).
    pub road_delay_s: Stats,
}

/// First and passing state of one vehicle: stamp [s], arc length [m], speed [m/s].
#[derive(Debug, Clone, Copy)]
struct Seen {
    route: Route,
    first: (f64, f64, f64),
    passed_at_s: Option<f64>,
}

impl ServedVehicles {
    /// Served vehicles of `recording`; `None` when it holds no vehicle state.
    pub fn of_recording(recording: &Recording) -> Option<ServedVehicles> {
        let mut by_id: BTreeMap<String, Seen> = BTreeMap::new();
        let name = VehicleState::type_name();
        for m in recording.messages.iter().filter(|m| m.schema_name == name) {
            let Ok(st) = cdr::decode::<VehicleState>(&m.data) else {
                continue;
            };
            let Ok(route) = st.route.parse::<Route>() else {
                continue;
            };
            if !(st.x.is_finite() && st.y.is_finite() && st.speed.is_finite()) {
                continue;
            }
            let (s_m, _) = route.project(Point { x: st.x, y: st.y });
            let t_s = f64::from(st.header.stamp.sec) + f64::from(st.header.stamp.nanosec) * 1e-9;
            let seen = by_id.entry(st.vehicle_id).or_insert(Seen {
                route,
                first: (t_s, s_m, st.speed),
                passed_at_s: None,
            });
            if seen.passed_at_s.is_none() && s_m >= seen.route.passed_s_m() {
                seen.passed_at_s = Some(t_s);
            }
        }
        if by_id.is_empty() {
            return None;
        }
        let delays: Vec<f64> = by_id
            .values()
            .filter_map(|v| {
                let (t0, s0, v0) = v.first;
                let free_s = f64::from(free_flow_steps(v.route, s0, v0)) * DT_S;
                v.passed_at_s.map(|t| t - t0 - free_s)
            })
            .collect();
        Some(ServedVehicles {
            seen: by_id.len(),
            served: delays.len(),
            road_delay_s: Stats::of(delays),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::read::RecordedMessage;
    use crate::ros::msgs::{Header, Time};

    fn state(id: &str, route: Route, t_s: f64, s_m: f64, speed: f64) -> RecordedMessage {
        let p = route.pose(s_m);
        let msg = VehicleState {
            header: Header::intersection(Time {
                sec: t_s.floor() as i32,
                nanosec: ((t_s - t_s.floor()) * 1e9).round() as u32,
            }),
            vehicle_id: id.to_string(),
            route: route.name().to_string(),
            x: p.x,
            y: p.y,
            speed,
        };
        RecordedMessage {
            topic: format!("/crossway/vehicle/{id}/state"),
            schema_name: VehicleState::type_name(),
            message_encoding: "cdr".into(),
            sequence: 0,
            log_time_ns: 0,
            publish_time_ns: 0,
            data: cdr::encode(&msg).unwrap(),
        }
    }

    #[test]
    fn served_vehicles_and_their_road_delay() {
        let route: Route = "DL".parse().unwrap();
        let free_s = f64::from(free_flow_steps(route, 0.0, 10.0)) * DT_S;
        let pass = route.passed_s_m();
        let rec = Recording {
            messages: vec![
                state("a", route, 100.0, 0.0, 10.0),
                state("b", route, 101.0, 0.0, 10.0),
                state("a", route, 100.0 + free_s + 2.0, pass + 0.5, 10.0),
                // A second state past the exit does not move the pass time.
                state("a", route, 100.0 + free_s + 2.1, pass + 1.5, 10.0),
            ],
            truncated: None,
            has_summary: true,
        };
        let sv = ServedVehicles::of_recording(&rec).unwrap();
        assert_eq!((sv.seen, sv.served), (2, 1));
        assert!((sv.road_delay_s.mean - 2.0).abs() < 1e-6, "{sv:?}");
        let empty = Recording {
            messages: vec![],
            truncated: None,
            has_summary: true,
        };
        assert!(ServedVehicles::of_recording(&empty).is_none());
    }
}
