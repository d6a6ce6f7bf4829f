//! The side-by-side comparison table (the paper's Table IV, extended): one row per figure,
//! one column per controller.

use super::report::ControllerReport;
use std::fmt::Write;

/// Renders the reports as a plain-text table, one column per controller.
pub fn comparison_table(reports: &[ControllerReport]) -> String {
    let opt = |x: Option<f64>, digits: usize| match x {
        Some(v) => format!("{v:.digits$}"),
        None => "-".to_string(),
    };
    let ms = |s: f64| format!("{:.4}", s * 1e3);
    let rows: Vec<(&str, Box<dyn Fn(&ControllerReport) -> String>)> = vec![
        (
            "episodes",
            Box::new(|r: &ControllerReport| r.episodes.to_string()),
        ),
        (
            "success rate",
            Box::new(|r: &ControllerReport| format!("{:.1}%", 100.0 * r.success_rate)),
        ),
        (
            "collisions",
            Box::new(|r: &ControllerReport| r.collisions.to_string()),
        ),
        (
            "timeouts",
            Box::new(|r: &ControllerReport| r.timeouts.to_string()),
        ),
        (
            "average episode length (steps)",
            Box::new(move |r: &ControllerReport| opt(r.mean_episode_length, 2)),
        ),
        (
            "average free-flow bound, successes (steps)",
            Box::new(move |r: &ControllerReport| opt(r.mean_free_flow_bound, 2)),
        ),
        (
            "average free-flow bound, all episodes (steps)",
            Box::new(|r: &ControllerReport| format!("{:.2}", r.mean_free_flow_bound_all)),
        ),
        (
            "length / free-flow bound",
            Box::new(move |r: &ControllerReport| opt(r.length_over_bound, 3)),
        ),
        (
            "average reward",
            Box::new(|r: &ControllerReport| format!("{:.2}", r.mean_reward)),
        ),
        (
            "compute time mean (ms)",
            Box::new(move |r: &ControllerReport| ms(r.compute_s.mean)),
        ),
        (
            "compute time variance (s^2)",
            Box::new(|r: &ControllerReport| format!("{:.3e}", r.compute_s.variance)),
        ),
        (
            "compute time p50 (ms)",
            Box::new(move |r: &ControllerReport| ms(r.compute_s.p50)),
        ),
        (
            "compute time p99 (ms)",
            Box::new(move |r: &ControllerReport| ms(r.compute_s.p99)),
        ),
        (
            "compute time max (ms)",
            Box::new(move |r: &ControllerReport| ms(r.compute_s.max)),
        ),
    ];
    let label_w = rows.iter().map(|(l, _)| l.len()).max().unwrap_or(0);
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|(_, f)| reports.iter().map(f).collect())
        .collect();
    let col_w: Vec<usize> = (0..reports.len())
        .map(|c| {
            cells
                .iter()
                .map(|row| row[c].len())
                .chain([reports[c].controller.len()])
                .max()
                .unwrap_or(0)
                .max(8)
        })
        .collect();
    let mut out = String::new();
    let _ = write!(out, "{:label_w$}", "");
    for (r, w) in reports.iter().zip(&col_w) {
        let _ = write!(out, "  {:>w$}", r.controller);
    }
    out.push('\n');
    for ((label, _), row) in rows.iter().zip(&cells) {
        let _ = write!(out, "{label:label_w$}");
        for (cell, w) in row.iter().zip(&col_w) {
            let _ = write!(out, "  {cell:>w$}");
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{ComputeStats, EpisodeResult};
    use crate::scenario::{Outcome, WorldParams};

    #[test]
    fn table_has_one_column_per_controller_and_every_figure() {
        let ok = EpisodeResult {
            seed: 1,
            outcome: Outcome::Success,
            length_steps: 60,
            reward: 69.0,
            free_flow_bound_steps: 50,
            compute_s: vec![1e-4, 3e-4],
            budget_exhausted_steps: 0,
        };
        let bad = EpisodeResult {
            seed: 2,
            outcome: Outcome::Collision,
            length_steps: 20,
            ..ok.clone()
        };
        let p = WorldParams::default();
        let a = ControllerReport::from_results("fcfs", &p, &[ok.clone(), ok.clone()]);
        let b = ControllerReport::from_results("cruise", &p, &[ok, bad]);
        assert_eq!(b.failed_seeds, vec![2]);
        assert_eq!(b.mean_episode_length, Some(60.0));
        assert_eq!(a.length_over_bound, Some(1.2));
        assert_eq!(
            a.compute_s,
            ComputeStats::from_samples(&mut [1e-4, 3e-4, 1e-4, 3e-4])
        );
        let t = comparison_table(&[a, b]);
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[0].contains("fcfs") && lines[0].contains("cruise"));
        let success = lines
            .iter()
            .find(|l| l.starts_with("success rate"))
            .unwrap();
        assert!(
            success.contains("100.0%") && success.contains("50.0%"),
            "{success}"
        );
        assert!(t.contains("1.200") && t.contains("compute time p99 (ms)"));
    }
}
