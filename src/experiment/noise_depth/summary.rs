//! The experiment's summary: the cells' results grouped by algorithm, depth and noise
//! level, with the spread over seeds (the data of the paper's Fig. 9).

use super::cell::CellResult;
use super::grid::{c1_label, group_label, GridSpec};
use crate::learn::Algo;
use crate::stats::Summary as Sample;
use serde::{Deserialize, Serialize};

/// Mean, population standard deviation, minimum and maximum of one figure over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// The per-seed values, in seed order.
    pub values: Vec<f64>,
    /// Mean over seeds.
    pub mean: f64,
    /// Population standard deviation over seeds (the crate's rule, `crate::stats`).
    pub sd: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (`None` when empty).
    pub fn of(values: Vec<f64>) -> Option<Self> {
        let mut sorted = values.clone();
        let s = Sample::of(&mut sorted)?;
        Some(Self {
            mean: s.mean,
            sd: s.variance.sqrt(),
            min: sorted[0],
            max: s.max,
            values,
        })
    }
}

/// One algorithm-and-depth group at one noise level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    /// `ppo`, `ma-ppo D=25`, ...
    pub group: String,
    /// Algorithm.
    pub algo: Algo,
    /// MA-PPO depth (`None` for PPO).
    pub depth: Option<u32>,
    /// Noise gain c1.
    pub noise_c1: f64,
    /// c1 as a fraction when it is one (`1/30`).
    pub noise_label: String,
    /// Seeds done, in order.
    pub seeds: Vec<u64>,
    /// Final mean episode reward (training, last iterations) over seeds.
    pub final_mean_episode_reward: Spread,
    /// Validation-set success rate (mean action, 1000 episodes, the cell's noise) over
    /// seeds.
    pub validation_success_rate: Spread,
    /// Validation-set collision rate over seeds.
    pub validation_collision_rate: Spread,
    /// Real samples per cell.
    pub real_samples: u64,
    /// Mean training wall time per cell (s).
    pub mean_wall_s: f64,
}

/// The summary JSON of a grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseDepthSummary {
    /// What the grid runs.
    pub grid: GridSpec,
    /// Cells done out of the grid's.
    pub cells_done: usize,
    /// Cells in the grid.
    pub cells_total: usize,
    /// One entry per group and noise level with at least one seed done (groups in grid
    /// order, then noise levels in grid order).
    pub groups: Vec<GroupSummary>,
    /// Every cell done.
    pub cells: Vec<CellResult>,
}

impl NoiseDepthSummary {
    /// Reads a summary file (`summary.json` of an experiment directory).
    pub fn load(path: &std::path::Path) -> Result<Self, crate::experiment::ExperimentError> {
        crate::experiment::read_json(path)
    }
}

/// Groups the results of `done` cells of `grid`.
pub fn summarise(grid: &GridSpec, done: &[CellResult]) -> NoiseDepthSummary {
    let ppo = grid.ppo.then_some((Algo::Ppo, None));
    let mappo = grid.depths.iter().map(|&d| (Algo::MaPpo, Some(d)));
    let mut groups = Vec::new();
    for (algo, depth) in ppo.into_iter().chain(mappo) {
        for &c1 in &grid.noise_c1 {
            let mut rs: Vec<&CellResult> = done
                .iter()
                .filter(|r| r.cell.algo == algo && r.cell.depth == depth)
                .filter(|r| r.cell.noise_c1 == c1)
                .collect();
            rs.sort_by_key(|r| r.cell.seed);
            let spread = |f: fn(&CellResult) -> f64| Spread::of(rs.iter().map(|r| f(r)).collect());
            let (Some(reward), Some(success), Some(collision)) = (
                spread(|r| r.final_mean_episode_reward),
                spread(|r| r.validation.success_rate),
                spread(|r| r.validation.collision_rate),
            ) else {
                continue;
            };
            groups.push(GroupSummary {
                group: group_label(algo, depth),
                algo,
                depth,
                noise_c1: c1,
                noise_label: c1_label(c1),
                seeds: rs.iter().map(|r| r.cell.seed).collect(),
                final_mean_episode_reward: reward,
                validation_success_rate: success,
                validation_collision_rate: collision,
                real_samples: rs.iter().map(|r| r.real_samples).max().unwrap_or(0),
                mean_wall_s: rs.iter().map(|r| r.wall_s).sum::<f64>() / rs.len() as f64,
            });
        }
    }
    NoiseDepthSummary {
        grid: grid.clone(),
        cells_done: done.len(),
        cells_total: grid.cells().len(),
        groups,
        cells: done.to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spread_is_over_the_given_values() {
        let s = Spread::of(vec![3.0, 1.0, 2.0]).expect("non-empty");
        assert_eq!((s.mean, s.min, s.max), (2.0, 1.0, 3.0));
        assert!((s.sd - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.values, vec![3.0, 1.0, 2.0]);
        assert!(Spread::of(Vec::new()).is_none());
    }
}
