//! The paper's Fig. 9 from a noise-depth summary (`crossway experiment noise-depth`): for
//! each noise level c1, one bar per algorithm-and-depth group, the bar at the mean over
//! seeds (a thick tick), a whisker from the lowest to the highest seed and a dot per seed. Two panels:
//! the final mean episode reward (training, last iterations) and the validation success.

use super::font::{ensure_font, FAMILY};
use super::{draw_err, PlotError, COLOURS};
use crate::experiment::noise_depth::{GroupSummary, NoiseDepthSummary, Spread};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Share of each c1 slot the bars fill (the rest separates the slots).
const SLOT_FILL: f64 = 0.8;

/// One panel: its caption, the y axis and the figure it draws of a group.
struct Panel {
    caption: &'static str,
    y_desc: &'static str,
    scale: f64,
    floor_zero: bool,
    get: fn(&GroupSummary) -> &Spread,
}

/// Draws the figure of `summary` into the PNG file `out`.
pub fn plot_noise_depth(summary: &NoiseDepthSummary, out: &Path) -> Result<(), PlotError> {
    ensure_font()?;
    if summary.groups.is_empty() {
        return Err(PlotError::Empty(
            "the summary holds no finished cell".into(),
        ));
    }
    let err = draw_err(out);
    let root = BitMapBackend::new(out, (1500, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let b = &summary.grid.budget;
    let title = format!(
        "performance after a reduced budget, by noise (the paper's Fig. 9): {} iterations x {} workers x {} steps per cell, {} of {} cells",
        b.iterations, b.workers, b.steps_per_worker, summary.cells_done, summary.cells_total
    );
    let (top, body) = root.split_vertically(40);
    top.titled(&title, (FAMILY, 18)).map_err(&err)?;
    let panels = body.split_evenly((1, 2));
    let specs = [
        Panel {
            caption: "final mean episode reward (training, last iterations)",
            y_desc: "mean episode reward",
            scale: 1.0,
            floor_zero: false,
            get: |g| &g.final_mean_episode_reward,
        },
        Panel {
            caption: "validation success (mean action, 1000 episodes, same c1)",
            y_desc: "success (%)",
            scale: 100.0,
            floor_zero: true,
            get: |g| &g.validation_success_rate,
        },
    ];
    for (area, spec) in panels.iter().zip(&specs) {
        draw_panel(area, summary, spec, out)?;
    }
    root.present().map_err(&err)?;
    Ok(())
}

/// The groups in first-seen order (`ppo`, `ma-ppo D=10`, ...).
fn group_names(summary: &NoiseDepthSummary) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for g in &summary.groups {
        if !names.contains(&g.group) {
            names.push(g.group.clone());
        }
    }
    names
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    summary: &NoiseDepthSummary,
    spec: &Panel,
    path: &Path,
) -> Result<(), PlotError> {
    let err = draw_err(path);
    let levels = &summary.grid.noise_c1;
    let names = group_names(summary);
    let values = summary
        .groups
        .iter()
        .flat_map(|g| (spec.get)(g).values.iter().map(|v| v * spec.scale));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let span = (hi - lo).max(1.0);
    // Headroom above the data for the legend; a rate's axis starts at 0.
    let (y0, y1) = (
        if spec.floor_zero {
            0.0
        } else {
            lo - 0.08 * span
        },
        hi + 0.45 * span,
    );
    let slots = levels.len() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(spec.caption, (FAMILY, 18))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..slots, y0..y1)
        .map_err(&err)?;
    let label_of = |x: &f64| {
        let k = x.floor();
        let centred = (x - k - 0.5).abs() < 1e-6;
        match levels.get(k as usize) {
            Some(c1) if centred => {
                format!("c1 = {}", crate::experiment::noise_depth::c1_label(*c1))
            }
            _ => String::new(),
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * levels.len() + 1)
        .x_label_formatter(&label_of)
        .y_labels(8)
        .light_line_style(WHITE)
        .y_desc(spec.y_desc)
        .label_style((FAMILY, 14))
        .draw()
        .map_err(&err)?;
    let width = SLOT_FILL / names.len().max(1) as f64;
    for (gi, name) in names.iter().enumerate() {
        let colour = COLOURS[gi % COLOURS.len()];
        let mut shapes: Vec<DynElement<'static, DB, (f64, f64)>> = Vec::new();
        for g in summary.groups.iter().filter(|g| &g.group == name) {
            let Some(slot) = levels.iter().position(|c| *c == g.noise_c1) else {
                continue;
            };
            let s = (spec.get)(g);
            let x0 = slot as f64 + (1.0 - SLOT_FILL) / 2.0 + gi as f64 * width;
            let (x1, xm) = (x0 + width * 0.9, x0 + width * 0.45);
            let mean = s.mean * spec.scale;
            shapes.push(
                PathElement::new(
                    vec![(xm, s.min * spec.scale), (xm, s.max * spec.scale)],
                    colour.stroke_width(2),
                )
                .into_dyn(),
            );
            shapes.push(
                PathElement::new(vec![(x0, mean), (x1, mean)], colour.stroke_width(5)).into_dyn(),
            );
            for v in &s.values {
                shapes.push(Circle::new((xm, v * spec.scale), 3, BLACK.filled()).into_dyn());
            }
        }
        chart
            .draw_series(shapes)
            .map_err(&err)?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperMiddle)
        .draw()
        .map_err(&err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::policy::EvalFigures;
    use crate::experiment::noise_depth::{summarise, Budget, CellResult, GridSpec};

    fn result(cell: &crate::experiment::noise_depth::Cell, budget: &Budget) -> CellResult {
        let k = cell.seed as f64 + cell.depth.unwrap_or(0) as f64 / 10.0;
        CellResult {
            name: cell.name(),
            cell: *cell,
            final_mean_episode_reward: -60.0 + k - 100.0 * cell.noise_c1,
            final_training_success_rate: 0.01 * k,
            tail_iterations: budget.tail_iterations,
            validation: EvalFigures {
                first_seed: 1_000_000,
                episodes: 1000,
                success_rate: 0.02 * k,
                collision_rate: 1.0 - 0.02 * k,
                timeout_rate: 0.0,
                mean_episode_length: 60.0,
                mean_length_ratio_free_flow: 1.5,
            },
            iterations: budget.iterations,
            real_samples: 2048,
            virtual_samples: 0,
            wall_s: 1.0,
            config: cell.config(budget),
        }
    }

    #[test]
    fn a_summary_is_drawn_and_an_empty_one_refused() {
        let grid = GridSpec::paper(Budget {
            iterations: 60,
            workers: 4,
            steps_per_worker: 512,
            minibatch_per_worker: 64,
            tail_iterations: 10,
            entropy_coef: 0.01,
            noise_correlation: 0.95,
        });
        let cells = grid.cells();
        // Seed 3 missing: a partial grid draws with what it has.
        let done: Vec<CellResult> = cells
            .iter()
            .filter(|c| c.seed < 3)
            .map(|c| result(c, &grid.budget))
            .collect();
        let summary = summarise(&grid, &done);
        assert_eq!(summary.groups.len(), 16);
        assert_eq!(summary.groups[0].seeds, vec![1, 2]);
        let out = std::env::temp_dir().join(format!("crossway-fig9-{}.png", std::process::id()));
        plot_noise_depth(&summary, &out).expect("draws");
        let bytes = std::fs::read(&out).expect("written");
        assert_eq!(&bytes[1..4], b"PNG");
        let _ = std::fs::remove_file(&out);
        let empty = summarise(&grid, &[]);
        assert!(matches!(
            plot_noise_depth(&empty, &out),
            Err(PlotError::Empty(_))
        ));
    }
}
