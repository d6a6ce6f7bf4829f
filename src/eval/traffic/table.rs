//! Text tables of a sweep: per flow, one column per controller; then each capacity.

use super::figures::{capacity_passed, capacity_vph, TrafficFigures, CAPACITY_DELAY_S};
use std::fmt::Write;

type Cell = fn(&TrafficFigures) -> String;

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
}

/// The rows of a flow's block: label and how to print a cell.
const ROWS: &[(&str, Cell)] = &[
    ("arrivals", |f| f.arrivals.to_string()),
    ("served", |f| f.served.to_string()),
    ("unserved", |f| f.unserved.to_string()),
    ("collided", |f| f.collided.to_string()),
    ("throughput (veh/h)", |f| format!("{:.0}", f.throughput_vph)),
    ("delay mean (s)", |f| opt(f.delay_mean_s, 2)),
    ("delay p50 (s)", |f| opt(f.delay_p50_s, 1)),
    ("delay p95 (s)", |f| opt(f.delay_p95_s, 1)),
    ("delay max (s)", |f| opt(f.delay_max_s, 1)),
    ("stops per vehicle", |f| opt(f.stops_per_vehicle, 2)),
    ("longest queue (veh)", |f| f.longest_queue.to_string()),
    ("collisions", |f| f.collisions.to_string()),
    ("deadlocks", |f| match f.deadlock_time_s {
        Some(t) => format!("1 at {t:.0} s"),
        None => "0".to_string(),
    }),
    ("compute p50 (ms)", |f| format!("{:.3}", f.compute_p50_ms)),
    ("compute p99 (ms)", |f| format!("{:.3}", f.compute_p99_ms)),
    ("compute max (ms)", |f| format!("{:.3}", f.compute_max_ms)),
    ("failed cycles", |f| f.failed_cycles.to_string()),
];

/// Per flow (ascending), a block of rows with one column per controller (in `controllers`
/// order); a controller not run at a flow shows `-`.
pub fn sweep_table(figures: &[TrafficFigures], controllers: &[String]) -> String {
    let mut flows: Vec<f64> = figures.iter().map(|f| f.flow_vph).collect();
    flows.sort_by(f64::total_cmp);
    flows.dedup();
    let width = controllers
        .iter()
        .map(String::len)
        .max()
        .unwrap_or(0)
        .max(12);
    let mut out = String::new();
    for flow in flows {
        let cells: Vec<Option<&TrafficFigures>> = controllers
            .iter()
            .map(|c| {
                figures
                    .iter()
                    .find(|f| &f.controller == c && f.flow_vph == flow)
            })
            .collect();
        let _ = write!(out, "{:<22}", format!("Q = {flow:.0} veh/h"));
        for c in controllers {
            let _ = write!(out, " {c:>width$}");
        }
        out.push('\n');
        for (label, cell) in ROWS {
            let _ = write!(out, "  {label:<20}");
            for f in &cells {
                let text = f.map_or_else(|| "-".to_string(), cell);
                let _ = write!(out, " {text:>width$}");
            }
            out.push('\n');
        }
        out.push('\n');
    }
    out
}

/// Each controller's capacity over the sweep.
pub fn capacity_table(figures: &[TrafficFigures], controllers: &[String]) -> String {
    let mut out = format!(
        "capacity (veh/h): largest flow with it and every smaller one served (all measured \
         vehicles passed, mean delay <= {CAPACITY_DELAY_S:.0} s, no collision, no deadlock)\n"
    );
    for c in controllers {
        let mine: Vec<&TrafficFigures> = figures.iter().filter(|f| &f.controller == c).collect();
        let lowest = mine
            .iter()
            .map(|f| f.flow_vph)
            .fold(f64::INFINITY, f64::min);
        let highest = mine.iter().map(|f| f.flow_vph).fold(0.0, f64::max);
        let text = match (capacity_vph(&mine), capacity_passed(&mine)) {
            (Some(q), true) => format!("{q:.0}"),
            (Some(_), false) => format!(">= {highest:.0} (not reached in the sweep)"),
            (None, _) if mine.is_empty() => "not run".to_string(),
            (None, _) => format!("< {lowest:.0} (not served at the lowest flow)"),
        };
        let _ = writeln!(out, "  {c:<20} {text}");
    }
    out
}
