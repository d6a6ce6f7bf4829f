//! Entry queues and the insertion rule (docs/scenario.md "Insertion"): one FIFO queue per entrance,
//! off the modelled road and unbounded; at most one vehicle per entrance per step enters, its
//! centre at `s = 0`, when the entrance's last vehicle leaves room for it.

use super::demand::Arrival;
use crate::scenario::params::VEHICLE_LENGTH_M;
use std::collections::VecDeque;

/// Free gap (m) the insertion rule asks for beyond `v_in * INSERT_HEADWAY_S`.
pub const INSERT_GAP_M: f64 = 2.0;
/// Time headway (s) of the insertion rule.
pub const INSERT_HEADWAY_S: f64 = 1.0;
/// A last vehicle with its centre at or before this `s` (m) limits the entry speed.
pub const INSERT_LEADER_NEAR_S_M: f64 = 50.0;

/// The last vehicle of an entrance on the road: the one with the smallest `s`, whatever its route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastVehicle {
    /// Its arc length (m); every route of an entrance shares the approach, so `s` compares.
    pub s_m: f64,
    /// Its speed (m/s).
    pub speed_mps: f64,
}

/// Entry speed `v_in` of a vehicle wishing `v0_mps` behind `last`, if it may enter now.
///
/// The vehicle enters when the last vehicle's rear is at least `2 m + v_in * 1 s` ahead of
/// the new vehicle's front (centre at `s = 0`); `v_in = min(v0, last speed)` when the last
/// vehicle's centre is at `s <= 50 m`, else `v0`. *Ours* (the contract leaves the entry speed
/// open): the vehicle enters at `v_in`, so it never enters faster than a near leader.
pub fn entry_speed_mps(v0_mps: f64, last: Option<LastVehicle>) -> Option<f64> {
    let Some(last) = last else {
        return Some(v0_mps);
    };
    let v_in = if last.s_m <= INSERT_LEADER_NEAR_S_M {
        v0_mps.min(last.speed_mps)
    } else {
        v0_mps
    };
    let gap_m = (last.s_m - VEHICLE_LENGTH_M / 2.0) - VEHICLE_LENGTH_M / 2.0;
    (gap_m >= INSERT_GAP_M + v_in * INSERT_HEADWAY_S).then_some(v_in)
}

/// The four entry queues (D, U, L, R), first in, first out.
#[derive(Debug, Clone, Default)]
pub struct EntryQueues {
    queues: [VecDeque<Arrival>; 4],
}

impl EntryQueues {
    /// Appends an arrival to its entrance's queue.
    pub fn push(&mut self, entrance: usize, arrival: Arrival) {
        self.queues[entrance].push_back(arrival);
    }

    /// The head of an entrance's queue.
    pub fn front(&self, entrance: usize) -> Option<&Arrival> {
        self.queues[entrance].front()
    }

    /// Removes the head of an entrance's queue.
    pub fn pop(&mut self, entrance: usize) -> Option<Arrival> {
        self.queues[entrance].pop_front()
    }

    /// Queue length of each entrance.
    pub fn lengths(&self) -> [usize; 4] {
        [0, 1, 2, 3].map(|k| self.queues[k].len())
    }

    /// No vehicle waits anywhere.
    pub fn is_empty(&self) -> bool {
        self.queues.iter().all(VecDeque::is_empty)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insertion_rule() {
        assert_eq!(entry_speed_mps(7.0, None), Some(7.0));
        // Leader at 5 m/s, near: v_in = 5, needs rear - front >= 7 m: s >= 11.7.
        let at = |s_m| {
            Some(LastVehicle {
                s_m,
                speed_mps: 5.0,
            })
        };
        assert_eq!(entry_speed_mps(7.0, at(11.7 + 1e-9)), Some(5.0));
        assert_eq!(entry_speed_mps(7.0, at(11.6)), None);
        // Standing leader: 2 m clear is enough, entry at 0.
        let stopped = Some(LastVehicle {
            s_m: 6.8,
            speed_mps: 0.0,
        });
        assert_eq!(entry_speed_mps(7.0, stopped), Some(0.0));
        // A far leader does not limit the speed.
        let far = Some(LastVehicle {
            s_m: 60.0,
            speed_mps: 0.0,
        });
        assert_eq!(entry_speed_mps(7.0, far), Some(7.0));
    }
}
