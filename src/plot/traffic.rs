//! Open-traffic figures: the throughput-delay figure (mean delay against flow, one curve per
//! controller, the overpass as the floor) and one run's time-space diagram per approach.

use super::chart::{line_chart, Axes, Curve};
use super::font::{ensure_font, FAMILY};
use super::{draw_err, PlotError, COLOURS};
use crate::eval::traffic::{TrafficFigures, TrajectoryPoint, CAPACITY_DELAY_S};
use crate::scenario::params::{APPROACH_M, DT_S};
use crate::scenario::traffic::{entrance_index, ENTRANCES};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Mean delays above this (s) are drawn at it: saturated flows run off to thousands of
/// seconds and would flatten every other curve.
pub const DELAY_AXIS_MAX_S: f64 = 150.0;

/// Draws mean delay against flow, one curve per controller (in `controllers` order; the
/// overpass, if named, is labelled as the floor) and the 50 s capacity line, into `out`.
/// Delays above [`DELAY_AXIS_MAX_S`] are drawn at it.
pub fn plot_throughput_delay(
    figures: &[TrafficFigures],
    controllers: &[String],
    out: &Path,
) -> Result<(), PlotError> {
    plot_throughput_delay_capped(figures, controllers, DELAY_AXIS_MAX_S, out)
}

/// [`plot_throughput_delay`] with delays above `delay_max_s` drawn at it (a low cap shows
/// the unsaturated flows, where the controllers differ by fractions of a second). The
/// capacity line is drawn only when it lies below the cap.
pub fn plot_throughput_delay_capped(
    figures: &[TrafficFigures],
    controllers: &[String],
    delay_max_s: f64,
    out: &Path,
) -> Result<(), PlotError> {
    let delay_max_s = if delay_max_s.is_finite() && delay_max_s > 0.0 {
        delay_max_s
    } else {
        DELAY_AXIS_MAX_S
    };
    ensure_font()?;
    let mut curves: Vec<Curve> = controllers
        .iter()
        .map(|c| {
            let mut points: Vec<(f64, f64)> = figures
                .iter()
                .filter(|f| &f.controller == c)
                .filter_map(|f| Some((f.flow_vph, f.delay_mean_s?.min(delay_max_s))))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let label = if c == "overpass" {
                "overpass (floor: the physical limit)".to_string()
            } else {
                c.clone()
            };
            Curve { label, points }
        })
        .collect();
    if curves.iter().all(|c| c.points.is_empty()) {
        return Err(PlotError::Empty("no run served a vehicle".into()));
    }
    let q_max = figures.iter().map(|f| f.flow_vph).fold(0.0, f64::max);
    if CAPACITY_DELAY_S <= delay_max_s {
        curves.push(Curve {
            label: format!("{CAPACITY_DELAY_S:.0} s: capacity criterion"),
            points: vec![(0.0, CAPACITY_DELAY_S), (q_max, CAPACITY_DELAY_S)],
        });
    }
    let err = draw_err(out);
    let root = BitMapBackend::new(out, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let caption = format!(
        "mean delay against total flow (delays above {delay_max_s} s drawn at {delay_max_s})"
    );
    let axes = Axes {
        caption: &caption,
        x_desc: "total flow Q (veh/h)",
        y_desc: "mean delay (s)",
        legend: SeriesLabelPosition::UpperLeft,
    };
    line_chart(&root, &axes, &curves, out)?;
    root.present().map_err(&err)?;
    Ok(())
}

/// Draws a time-space diagram per approach (2 x 2 panels: D, U, L, R): each vehicle's arc
/// length against time, the box entry marked, into `out`.
pub fn plot_time_space(
    points: &[TrajectoryPoint],
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    ensure_font()?;
    if points.is_empty() {
        return Err(PlotError::Empty("no trajectory to draw".into()));
    }
    // Per entrance, per vehicle, its (t, s) points in time order.
    let mut lanes: [BTreeMap<usize, Vec<(f64, f64)>>; 4] = Default::default();
    for p in points {
        lanes[entrance_index(p.route.entrance())]
            .entry(p.key)
            .or_default()
            .push((p.step as f64 * DT_S, p.s_m));
    }
    let t_lo = points.iter().map(|p| p.step).min().unwrap_or(0) as f64 * DT_S;
    let t_hi = (points.iter().map(|p| p.step).max().unwrap_or(0) as f64 * DT_S).max(t_lo + 1.0);
    let s_hi = points
        .iter()
        .map(|p| p.s_m)
        .fold(APPROACH_M + 20.0, f64::max);
    let err = draw_err(out);
    let root = BitMapBackend::new(out, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let root = root.titled(title, (FAMILY, 22)).map_err(&err)?;
    for (k, panel) in root.split_evenly((2, 2)).iter().enumerate() {
        let caption = format!(
            "approach {} (box entry at s = {APPROACH_M:.0} m)",
            ENTRANCES[k].letter()
        );
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, (FAMILY, 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(t_lo..t_hi, 0.0..s_hi)
            .map_err(&err)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("arc length s (m)")
            .label_style((FAMILY, 12))
            .draw()
            .map_err(&err)?;
        chart
            .draw_series(LineSeries::new(
                [(t_lo, APPROACH_M), (t_hi, APPROACH_M)],
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(&err)?;
        for (n, (_, line)) in lanes[k].iter().enumerate() {
            let colour = COLOURS[n % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(
                    line.iter().copied(),
                    colour.stroke_width(1),
                ))
                .map_err(&err)?;
        }
    }
    root.present().map_err(&err)?;
    Ok(())
}
