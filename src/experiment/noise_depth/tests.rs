//! A tiny grid end to end: both cells run, a second run finds them done and trains
//! nothing, and a changed budget is refused instead of mixing results.

use super::*;
use crate::experiment::ExperimentError;
use std::sync::Mutex;

fn tiny_grid() -> GridSpec {
    GridSpec {
        noise_c1: vec![1.0 / 15.0],
        depths: vec![3],
        seeds: vec![5],
        ppo: true,
        budget: Budget {
            iterations: 1,
            workers: 1,
            steps_per_worker: 32,
            minibatch_per_worker: 16,
            tail_iterations: 1,
            entropy_coef: 0.0,
            noise_correlation: 0.0,
        },
    }
}

fn settings() -> RunSettings {
    RunSettings {
        threads: 1,
        command: vec!["test".into()],
        git_rev: "test".into(),
        git_dirty: false,
    }
}

/// Runs the grid, returning the summary and the events seen (as text).
fn run(
    dir: &std::path::Path,
    grid: &GridSpec,
) -> Result<(NoiseDepthSummary, Vec<String>), ExperimentError> {
    let events = Mutex::new(Vec::new());
    let progress = |e: GridEvent<'_>| {
        let text = match e {
            GridEvent::Planned { done, pending } => format!("planned {done} {pending}"),
            GridEvent::Advanced { cell, iterations } => {
                format!("advanced {} {iterations}", cell.name())
            }
            GridEvent::Finished { result } => format!("finished {}", result.name),
        };
        if let Ok(mut v) = events.lock() {
            v.push(text);
        }
    };
    let summary = run_grid(dir, grid, &settings(), 2, &progress)?;
    let events = events.into_inner().unwrap_or_default();
    Ok((summary, events))
}

#[test]
fn a_done_cell_is_not_run_again_and_another_budget_is_refused() {
    let dir = std::env::temp_dir().join(format!("crossway-noise-depth-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let grid = tiny_grid();
    let (first, events) = run(&dir, &grid).expect("first run");
    assert_eq!((first.cells_done, first.cells_total), (2, 2));
    assert_eq!(events[0], "planned 0 2");
    assert!(
        events.contains(&"advanced ma-ppo-d3-c1_15-s5 1".to_string()),
        "{events:?}"
    );
    assert!(
        events.contains(&"finished ppo-c1_15-s5".to_string()),
        "{events:?}"
    );
    let cell = &first.cells[1];
    assert_eq!(
        (cell.cell.depth, cell.iterations, cell.real_samples),
        (Some(3), 1, 32)
    );
    assert_eq!(cell.validation.episodes, 1000);
    assert!(cell.virtual_samples > 0 && cell.final_mean_episode_reward.is_finite());
    assert_eq!(first.groups.len(), 2);
    assert_eq!(first.groups[1].group, "ma-ppo D=3");
    assert_eq!(first.groups[1].noise_label, "1/15");
    let written: NoiseDepthSummary =
        crate::experiment::read_json(&summary_path(&dir)).expect("summary file");
    assert_eq!(written, first);

    // Second run: nothing trained, the same summary.
    let (second, events) = run(&dir, &grid).expect("second run");
    assert_eq!(events, vec!["planned 2 0".to_string()]);
    assert_eq!(second, first);

    // Fewer seeds than the directory holds: the summary of the ones asked for, nothing run.
    let mut part = grid.clone();
    part.seeds = vec![5, 6];
    let s = summarise_dir(&dir, &part).expect("summary only");
    assert_eq!((s.cells_done, s.cells_total), (2, 4));

    // Another budget in the same directory is refused, naming the cell's file.
    let mut other = grid.clone();
    other.budget.iterations = 2;
    match run(&dir, &other) {
        Err(ExperimentError::Mismatch { path, .. }) => {
            assert!(path.contains("ppo-c1_15-s5"), "{path}")
        }
        r => panic!("expected a mismatch, got {r:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
