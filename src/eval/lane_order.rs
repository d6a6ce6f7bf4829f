//! Failures grouped by the order of the vehicles within each approach lane at the start.
//!
//! Why: a learned policy's failures are rarely spread evenly. Crossway's MA-PPO policy sat at
//! 86% success for a thousand iterations because it failed every episode of one lane-order
//! configuration (right-turner behind in three lanes at once) and almost nothing else
//! (policies/README.md). Grouping by that configuration shows such a hole at a glance.

use super::report::ControllerReport;
use crate::scenario::{Arm, EpisodeSpec};
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write;

/// The lane-order configuration of an initial state: for each entrance with vehicles, its
/// routes from the front of the lane to the back, e.g. `D:DL>DR L:LU>LD R:RU>RL U:UL>UD`.
pub fn lane_order_key(spec: &EpisodeSpec) -> String {
    let mut parts = Vec::new();
    for arm in Arm::ALL {
        let mut lane: Vec<_> = spec
            .vehicles
            .iter()
            .filter(|v| v.route.entrance() == arm)
            .collect();
        if lane.is_empty() {
            continue;
        }
        // Front first; ties (never on generated sets) keep the input order.
        lane.sort_by(|a, b| b.s.total_cmp(&a.s));
        let names: Vec<&str> = lane.iter().map(|v| v.route.name()).collect();
        parts.push(format!("{}:{}", arm.letter(), names.join(">")));
    }
    parts.join(" ")
}

/// One configuration's row: its episodes and each controller's failures among them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LaneOrderRow {
    /// The configuration ([`lane_order_key`]).
    pub key: String,
    /// Episodes of the set that start in it.
    pub episodes: usize,
    /// Failed episodes (collision or timeout) per controller, in report order.
    pub failures: Vec<usize>,
}

/// Rows for every configuration of `specs`, the most failures first (summed over the
/// controllers), then by key. `reports` must come from `specs` (their `failed_seeds`).
pub fn lane_order_rows(specs: &[EpisodeSpec], reports: &[ControllerReport]) -> Vec<LaneOrderRow> {
    let failed: Vec<HashSet<u64>> = reports
        .iter()
        .map(|r| r.failed_seeds.iter().copied().collect())
        .collect();
    let mut rows: BTreeMap<String, LaneOrderRow> = BTreeMap::new();
    for spec in specs {
        let key = lane_order_key(spec);
        let row = rows.entry(key.clone()).or_insert_with(|| LaneOrderRow {
            key,
            episodes: 0,
            failures: vec![0; reports.len()],
        });
        row.episodes += 1;
        for (f, set) in row.failures.iter_mut().zip(&failed) {
            *f += usize::from(set.contains(&spec.seed));
        }
    }
    let mut rows: Vec<LaneOrderRow> = rows.into_values().collect();
    rows.sort_by(|a, b| {
        let fa: usize = a.failures.iter().sum();
        let fb: usize = b.failures.iter().sum();
        fb.cmp(&fa).then_with(|| a.key.cmp(&b.key))
    });
    rows
}

/// The rows as a text table (failures / episodes per controller).
pub fn lane_order_table(rows: &[LaneOrderRow], reports: &[ControllerReport]) -> String {
    let width = rows.iter().map(|r| r.key.len()).max().unwrap_or(0).max(24);
    let mut out = String::new();
    let _ = write!(
        out,
        "{:<width$} {:>8}",
        "lane order (front>back)", "episodes"
    );
    for r in reports {
        let _ = write!(out, " {:>16}", format!("{} failed", r.controller));
    }
    out.push('\n');
    for row in rows {
        let _ = write!(out, "{:<width$} {:>8}", row.key, row.episodes);
        for f in &row.failures {
            let _ = write!(out, " {f:>16}");
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::report::evaluation_set;
    use crate::scenario::WorldParams;

    #[test]
    fn keys_name_each_lane_front_to_back() {
        let specs = evaluation_set(1_000_000, 50);
        for spec in &specs {
            let key = lane_order_key(spec);
            // Eight slot vehicles, two per entrance: four lanes of two.
            assert_eq!(key.split(' ').count(), 4, "{key}");
            for lane in key.split(' ') {
                let (arm, order) = lane.split_once(':').expect("arm:order");
                let routes: Vec<&str> = order.split('>').collect();
                assert_eq!(routes.len(), 2, "{key}");
                let s_of = |name: &str| {
                    spec.vehicles
                        .iter()
                        .find(|v| v.route.name() == name)
                        .map(|v| v.s)
                        .expect("route in spec")
                };
                assert!(routes.iter().all(|r| r.starts_with(arm)), "{key}");
                assert!(s_of(routes[0]) > s_of(routes[1]), "{key}");
            }
        }
    }

    #[test]
    fn rows_count_each_controllers_failures_per_configuration() {
        let specs = evaluation_set(1_000_000, 40);
        let world = WorldParams::default();
        let mut a = ControllerReport::from_results("a", &world, &[]);
        let mut b = ControllerReport::from_results("b", &world, &[]);
        // `a` fails the first three episodes, `b` none.
        a.failed_seeds = specs.iter().take(3).map(|s| s.seed).collect();
        b.failed_seeds.clear();
        let rows = lane_order_rows(&specs, &[a.clone(), b.clone()]);
        assert_eq!(rows.iter().map(|r| r.episodes).sum::<usize>(), 40);
        assert_eq!(rows.iter().map(|r| r.failures[0]).sum::<usize>(), 3);
        assert!(rows.iter().all(|r| r.failures[1] == 0));
        // The configurations with failures come first.
        let first_clean = rows.iter().position(|r| r.failures[0] == 0).unwrap_or(0);
        assert!(rows[..first_clean].iter().all(|r| r.failures[0] > 0));
        let table = lane_order_table(&rows, &[a, b]);
        assert!(table.starts_with("lane order (front>back)"));
        assert_eq!(table.lines().count(), rows.len() + 1);
    }
}
