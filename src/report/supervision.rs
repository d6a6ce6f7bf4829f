//! What the coordinator's safety supervisor did in a recording, from its statuses: cycles
//! supervised, commands replaced (in total, cycles with any, the vehicles most often
//! replaced) and its compute time per cycle.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::stats::Stats;
use crate::ros::msgs::CoordinatorStatus;

/// Vehicles listed at most in [`Supervision::top_vehicles`].
pub const TOP_VEHICLES: usize = 5;

/// The supervisor's figures of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Supervision {
    /// Cycles with vehicles in which the supervisor ran.
    pub cycles: usize,
    /// Cycles with vehicles in which it did not (`--no-supervisor`, older recordings).
    pub unsupervised_cycles: usize,
    /// Commands it replaced.
    pub replaced: u64,
    /// Cycles in which it replaced at least one command.
    pub cycles_with_intervention: usize,
    /// Vehicle-cycles already outside the safe set (told to brake).
    pub unsafe_vehicle_cycles: u64,
    /// Vehicles whose commands it replaced.
    pub vehicles_replaced: usize,
    /// The vehicles most often replaced, `(id, commands replaced)`, most first.
    pub top_vehicles: Vec<(String, u64)>,
    /// Its compute time per supervised cycle [s].
    pub compute_s: Stats,
}

impl Default for Supervision {
    fn default() -> Self {
        Supervision::of(std::iter::empty())
    }
}

impl Supervision {
    /// The figures of these statuses of cycles with vehicles.
    pub fn of<'a>(active: impl IntoIterator<Item = &'a CoordinatorStatus>) -> Supervision {
        let mut per_vehicle: BTreeMap<&str, u64> = BTreeMap::new();
        let mut compute = Vec::new();
        let mut s = Supervision {
            cycles: 0,
            unsupervised_cycles: 0,
            replaced: 0,
            cycles_with_intervention: 0,
            unsafe_vehicle_cycles: 0,
            vehicles_replaced: 0,
            top_vehicles: Vec::new(),
            compute_s: Stats::EMPTY,
        };
        for st in active {
            if st.supervised_vehicles == 0 {
                s.unsupervised_cycles += 1;
                continue;
            }
            s.cycles += 1;
            s.replaced += u64::from(st.supervisor_replaced);
            s.cycles_with_intervention += usize::from(st.supervisor_replaced > 0);
            s.unsafe_vehicle_cycles += u64::from(st.supervisor_unsafe);
            compute.push(st.supervisor_compute_s);
            for id in st.replaced_ids() {
                *per_vehicle.entry(id).or_insert(0) += 1;
            }
        }
        s.vehicles_replaced = per_vehicle.len();
        let mut top: Vec<(String, u64)> = per_vehicle
            .into_iter()
            .map(|(id, n)| (id.to_string(), n))
            .collect();
        top.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        top.truncate(TOP_VEHICLES);
        s.top_vehicles = top;
        s.compute_s = Stats::of(compute);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(supervised: u32, replaced: &[&str], compute_s: f64) -> CoordinatorStatus {
        CoordinatorStatus {
            vehicles: supervised.max(1),
            supervised_vehicles: supervised,
            supervisor_replaced: replaced.len() as u32,
            supervisor_compute_s: compute_s,
            supervisor_replaced_ids: replaced.join(","),
            ..Default::default()
        }
    }

    #[test]
    fn counts_cycles_commands_and_vehicles() {
        let statuses = [
            status(3, &["a", "b"], 2e-5),
            status(3, &[], 1e-5),
            status(3, &["b"], 3e-5),
            status(0, &[], f64::NAN),
        ];
        let s = Supervision::of(&statuses);
        assert_eq!((s.cycles, s.unsupervised_cycles), (3, 1));
        assert_eq!((s.replaced, s.cycles_with_intervention), (3, 2));
        assert_eq!(s.vehicles_replaced, 2);
        assert_eq!(s.top_vehicles, vec![("b".into(), 2), ("a".into(), 1)]);
        assert_eq!((s.compute_s.n, s.compute_s.p50), (3, 2e-5));
    }
}
