//! Figures of the latency report (PNG, with the embedded font of [`crate::plot`]):
//! - `latency.png`: the distribution of the cycle latency and of the state age
//!   at decision (histograms, p50 and p99 marked);
//! - `compute.png`: the compute time of the policy and of VICS per cycle
//!   (logarithmic axis: the two differ by orders of magnitude).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::decoded::Decoded;
use super::latency::state_age_s;
use super::stats::Stats;
use crate::plot::font::{ensure_font, FAMILY};
use crate::plot::{draw_err, PlotError, COLOURS};
use crate::ros::msgs::CoordinatorStatus;

/// Histogram bins of the latency figure.
const BINS: usize = 40;

/// Draws the report's figures of `d` into `out_dir` (created if missing);
/// returns the files written.
pub fn plot_report(d: &Decoded, out_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    std::fs::create_dir_all(out_dir).map_err(|source| PlotError::Io {
        path: out_dir.display().to_string(),
        source,
    })?;
    let active: Vec<_> = d.active_statuses().collect();
    if active.is_empty() {
        return Err(PlotError::Empty(
            "the recording holds no coordinator cycle with vehicles: nothing to plot".into(),
        ));
    }
    let latency_ms: Vec<f64> = active.iter().map(|s| s.cycle_latency_s * 1e3).collect();
    let age_ms: Vec<f64> = d
        .commands
        .iter()
        .map(|c| state_age_s(&c.msg) * 1e3)
        .collect();
    let latency_png = out_dir.join("latency.png");
    draw_histograms(
        &[
            (
                "cycle latency: decision instant -> last command (ms)",
                &latency_ms,
            ),
            (
                "state age at decision: command stamp - state stamp (ms)",
                &age_ms,
            ),
        ],
        &latency_png,
    )?;
    let per_cycle = |f: fn(&CoordinatorStatus) -> f64| -> Vec<(f64, f64)> {
        active
            .iter()
            .enumerate()
            .map(|(i, s)| (i as f64, f(s) * 1e3))
            .filter(|(_, y)| y.is_finite() && *y > 0.0)
            .collect()
    };
    let compute_png = out_dir.join("compute.png");
    draw_compute(
        &[
            ("policy", per_cycle(|s| s.policy_compute_s)),
            ("VICS", per_cycle(|s| s.vics_compute_s)),
        ],
        active.len(),
        &compute_png,
    )?;
    Ok(vec![latency_png, compute_png])
}

/// One histogram panel per sample, side by side, with p50 and p99 as vertical lines.
fn draw_histograms(samples: &[(&str, &[f64])], out: &Path) -> Result<(), PlotError> {
    let err = draw_err(out);
    let root = BitMapBackend::new(out, (1400, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let panels = root.split_evenly((1, samples.len().max(1)));
    for (i, (panel, (title, xs))) in panels.iter().zip(samples).enumerate() {
        let stats = Stats::of(xs.iter().copied());
        let hi = if stats.max.is_finite() && stats.max > 0.0 {
            stats.max * 1.02
        } else {
            1.0
        };
        let width = hi / BINS as f64;
        let mut counts = [0usize; BINS];
        for &x in xs.iter().filter(|x| x.is_finite()) {
            let bin = ((x.max(0.0) / width) as usize).min(BINS - 1);
            counts[bin] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(panel)
            .caption(*title, (FAMILY, 18))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..hi, 0.0..top)
            .map_err(&err)?;
        chart
            .configure_mesh()
            .x_desc("ms")
            .y_desc("count")
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style((FAMILY, 14))
            .draw()
            .map_err(&err)?;
        let colour = COLOURS[(i + 1) % COLOURS.len()];
        chart
            .draw_series(counts.iter().enumerate().map(|(b, &n)| {
                let x0 = b as f64 * width;
                Rectangle::new(
                    [(x0, 0.0), (x0 + width, n as f64)],
                    colour.mix(0.7).filled(),
                )
            }))
            .map_err(&err)?
            .label(format!("n = {}", stats.n))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], colour.filled()));
        for (name, at, marker) in [
            ("p50", stats.p50, COLOURS[2]),
            ("p99", stats.p99, COLOURS[0]),
        ] {
            if at.is_finite() {
                chart
                    .draw_series(LineSeries::new(
                        [(at, 0.0), (at, top)],
                        marker.stroke_width(2),
                    ))
                    .map_err(&err)?
                    .label(format!("{name} = {at:.3} ms"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], marker.stroke_width(2))
                    });
            }
        }
        legend(&mut chart, out)?;
    }
    root.present().map_err(&err)?;
    Ok(())
}

/// Compute time per cycle of each controller (points), logarithmic time axis.
fn draw_compute(
    series: &[(&str, Vec<(f64, f64)>)],
    cycles: usize,
    out: &Path,
) -> Result<(), PlotError> {
    let err = draw_err(out);
    let ys = series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1));
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    let (lo, hi) = if lo.is_finite() {
        (lo / 1.5, hi * 1.5)
    } else {
        (1e-3, 1.0)
    };
    let root = BitMapBackend::new(out, (1400, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "compute time per cycle, policy and VICS on the same states",
            (FAMILY, 20),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..cycles.max(1) as f64, (lo..hi).log_scale())
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("cycle (with vehicles, in recording order)")
        .y_desc("compute time (ms, log)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.3}"))
        .label_style((FAMILY, 14))
        .draw()
        .map_err(&err)?;
    for (i, (name, pts)) in series.iter().enumerate() {
        if pts.is_empty() {
            continue;
        }
        let colour = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(
                pts.iter()
                    .map(|&p| Circle::new(p, 2, colour.mix(0.8).filled())),
            )
            .map_err(&err)?
            .label(format!("{name} (n = {})", pts.len()))
            .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
    }
    legend(&mut chart, out)?;
    root.present().map_err(&err)?;
    Ok(())
}

/// The legend box, upper right.
fn legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    out: &Path,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(draw_err(out))
}
