//! The grid of the noise-depth experiment: its settings ([`GridSpec`], [`Budget`]), its
//! cells ([`Cell`]) in the order they run, and each cell's training configuration.

use super::super::ExperimentError;
use crate::learn::{Algo, TrainConfig};
use crate::scenario::WorldParams;
use serde::{Deserialize, Serialize};

/// The reduced training budget of every cell (the paper's other settings unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    /// Iterations per cell (the learning rate falls linearly to 0 over them).
    pub iterations: u32,
    /// Parallel environments per cell (paper: 16).
    pub workers: usize,
    /// Real steps per worker per iteration (paper: 2048).
    pub steps_per_worker: usize,
    /// Minibatch per worker (paper: 64).
    pub minibatch_per_worker: usize,
    /// The final mean episode reward is the mean over this many last iterations.
    pub tail_iterations: u32,
    /// Entropy bonus of every cell (paper: 0).
    pub entropy_coef: f32,
    /// Step-to-step correlation of the exploration noise of every cell (paper: 0).
    pub noise_correlation: f32,
}

/// What the experiment runs: every algorithm-and-depth group at every noise level and
/// seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Simulator noise gains `c1` (sigma = c1 v tau + c2).
    pub noise_c1: Vec<f64>,
    /// MA-PPO rollout depths `D`.
    pub depths: Vec<u32>,
    /// Run seeds (each group runs every seed).
    pub seeds: Vec<u64>,
    /// Whether PPO runs too (one group per noise level, no depth).
    pub ppo: bool,
    /// The budget of every cell.
    pub budget: Budget,
}

/// One training run of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// PPO or MA-PPO.
    pub algo: Algo,
    /// MA-PPO's rollout depth (`None` for PPO).
    pub depth: Option<u32>,
    /// The simulator's noise gain trained in.
    pub noise_c1: f64,
    /// Run seed.
    pub seed: u64,
}

/// The group a cell belongs to: its algorithm and depth (one bar group of the figure).
pub fn group_label(algo: Algo, depth: Option<u32>) -> String {
    match depth {
        Some(d) => format!("{} D={d}", algo.name()),
        None => algo.name().to_string(),
    }
}

/// `c1` as written in names and tables: `1/30` when it is the inverse of a whole number,
/// else its decimal form.
pub fn c1_label(c1: f64) -> String {
    let inv = 1.0 / c1;
    if c1 > 0.0 && inv.is_finite() && (inv - inv.round()).abs() < 1e-6 * inv {
        format!("1/{}", inv.round() as u64)
    } else {
        format!("{c1}")
    }
}

/// Parses a noise gain written as a fraction (`1/30`) or a decimal (`0.0333`).
pub fn parse_c1(text: &str) -> Result<f64, String> {
    let value = match text.split_once('/') {
        Some((num, den)) => {
            let num: f64 = num.trim().parse().map_err(|e| format!("{text}: {e}"))?;
            let den: f64 = den.trim().parse().map_err(|e| format!("{text}: {e}"))?;
            num / den
        }
        None => text.trim().parse().map_err(|e| format!("{text}: {e}"))?,
    };
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(format!("{text}: c1 must be a finite number >= 0"))
    }
}

impl Cell {
    /// File name stem of the cell: `ma-ppo-d25-c1_30-s2`, `ppo-c1_60-s1`.
    pub fn name(&self) -> String {
        let c1 = c1_label(self.noise_c1).replace('/', "_").replace('.', "p");
        match self.depth {
            Some(d) => format!("{}-d{d}-c{c1}-s{}", self.algo.name(), self.seed),
            None => format!("{}-c{c1}-s{}", self.algo.name(), self.seed),
        }
    }

    /// The training configuration of the cell: the paper's settings with the grid's budget,
    /// depth and seed.
    pub fn config(&self, budget: &Budget) -> TrainConfig {
        let mut hp = TrainConfig::paper(self.algo);
        hp.seed = self.seed;
        hp.iterations = budget.iterations;
        hp.workers = budget.workers;
        hp.steps_per_worker = budget.steps_per_worker;
        hp.minibatch_per_worker = budget.minibatch_per_worker;
        hp.entropy_coef = budget.entropy_coef;
        hp.exploration.noise_correlation = budget.noise_correlation;
        if let Some(d) = self.depth {
            hp.depth = d;
        }
        hp.resolved()
    }

    /// The world the cell trains and is validated in (the default one with the cell's `c1`).
    pub fn world(&self) -> WorldParams {
        WorldParams {
            noise_c1: self.noise_c1,
            ..WorldParams::default()
        }
    }
}

impl GridSpec {
    /// The paper's grid (Fig. 9: c1 in {1/60, 1/30, 1/15, 1/6}) with depths {10, 25, 50},
    /// seeds 1..=3 and `budget`.
    pub fn paper(budget: Budget) -> Self {
        Self {
            noise_c1: vec![1.0 / 60.0, 1.0 / 30.0, 1.0 / 15.0, 1.0 / 6.0],
            depths: vec![10, 25, 50],
            seeds: vec![1, 2, 3],
            ppo: true,
            budget,
        }
    }

    /// Checks the settings: at least one of everything, each cell's configuration valid.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let invalid = |m: &str| Err(ExperimentError::Invalid(m.into()));
        if self.noise_c1.is_empty() || self.seeds.is_empty() {
            return invalid("at least one noise level and one seed");
        }
        if self.depths.is_empty() && !self.ppo {
            return invalid("nothing to run: no depth and no PPO");
        }
        if self.noise_c1.iter().any(|c| !(c.is_finite() && *c >= 0.0)) {
            return invalid("noise levels must be finite and >= 0");
        }
        let b = &self.budget;
        if b.tail_iterations == 0 || b.tail_iterations > b.iterations {
            return invalid("tail_iterations must be in 1..=iterations");
        }
        for cell in self.cells() {
            cell.config(b)
                .validate()
                .map_err(|e| ExperimentError::Invalid(format!("{}: {e}", cell.name())))?;
        }
        let mut names: Vec<String> = self.cells().iter().map(Cell::name).collect();
        names.sort();
        names.dedup();
        if names.len() != self.cells().len() {
            return invalid("two cells have the same name (a noise level, depth or seed repeated)");
        }
        Ok(())
    }

    /// Every cell, seed by seed (so that a stopped grid has whole groups of fewer seeds),
    /// then noise level, then PPO before MA-PPO by depth.
    pub fn cells(&self) -> Vec<Cell> {
        let mut out = Vec::new();
        for &seed in &self.seeds {
            for &noise_c1 in &self.noise_c1 {
                let ppo = self.ppo.then_some((Algo::Ppo, None));
                let mappo = self.depths.iter().map(|&d| (Algo::MaPpo, Some(d)));
                for (algo, depth) in ppo.into_iter().chain(mappo) {
                    out.push(Cell {
                        algo,
                        depth,
                        noise_c1,
                        seed,
                    });
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn budget() -> Budget {
        Budget {
            iterations: 4,
            workers: 2,
            steps_per_worker: 64,
            minibatch_per_worker: 32,
            tail_iterations: 2,
            entropy_coef: 0.0,
            noise_correlation: 0.0,
        }
    }

    #[test]
    fn the_paper_grid_has_every_group_at_every_noise_and_seed() {
        let g = GridSpec::paper(budget());
        g.validate().expect("valid");
        let cells = g.cells();
        assert_eq!(cells.len(), 4 * 4 * 3);
        assert_eq!(cells[0].name(), "ppo-c1_60-s1");
        assert_eq!(cells[3].name(), "ma-ppo-d50-c1_60-s1");
        assert_eq!(cells[47].name(), "ma-ppo-d50-c1_6-s3");
        let c = cells[3].config(&g.budget);
        assert_eq!((c.depth, c.iterations, c.workers, c.seed), (50, 4, 2, 1));
        assert_eq!(cells[3].world().noise_c1, 1.0 / 60.0);
    }

    #[test]
    fn noise_gains_parse_as_fractions_or_decimals() {
        assert_eq!(parse_c1("1/30"), Ok(1.0 / 30.0));
        assert_eq!(parse_c1("0.5"), Ok(0.5));
        assert!(parse_c1("1/0").is_err());
        assert!(parse_c1("-1").is_err());
        assert!(parse_c1("x").is_err());
        assert_eq!(c1_label(1.0 / 6.0), "1/6");
        assert_eq!(c1_label(0.04), "1/25");
        assert_eq!(c1_label(0.3), "0.3");
    }

    #[test]
    fn a_repeated_level_or_a_bad_budget_is_refused() {
        let mut g = GridSpec::paper(budget());
        g.seeds = vec![1, 1];
        assert!(g.validate().is_err());
        let mut g = GridSpec::paper(budget());
        g.budget.tail_iterations = 5;
        assert!(g.validate().is_err());
        let mut g = GridSpec::paper(budget());
        g.budget.minibatch_per_worker = 65;
        assert!(g.validate().is_err());
    }
}
