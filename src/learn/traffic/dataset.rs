//! The behaviour-cloning data set: set observations of visited states with the teacher's
//! command for every vehicle, in chunks (one per collected episode), the oldest chunks
//! dropped beyond a capacity in vehicle rows. Minibatches are drawn uniformly over rows.

use crate::control::policy::set::{SetFeatures, OWN_DIM, PAIR_DIM};
use rand::Rng;

/// Labelled vehicle rows in the network's layout (a minibatch, or a chunk's contents).
#[derive(Debug, Clone, Default)]
pub struct Rows {
    /// Own features, row-major.
    pub own: Vec<f32>,
    /// Pair features, row-major, grouped by owner.
    pub pairs: Vec<f32>,
    /// Owner row of each pair.
    pub owner: Vec<u32>,
    /// Teacher command of each row over the mean scale (in [-1, 1]).
    pub target: Vec<f32>,
}

/// One collected episode's rows, with each row's first pair (plus the end) for sampling.
#[derive(Debug, Clone, Default)]
pub struct Chunk {
    /// The rows.
    pub data: Rows,
    /// First pair of each row, plus the end (`rows + 1` entries).
    pub pair_start: Vec<u32>,
}

impl Chunk {
    /// Rows held.
    pub fn rows(&self) -> usize {
        self.data.target.len()
    }

    /// Appends the vehicles of a scene's observation with their targets.
    pub fn push_scene(&mut self, features: &SetFeatures, targets: &[f32]) {
        if self.pair_start.is_empty() {
            self.pair_start.push(0);
        }
        let n = features.vehicles();
        debug_assert_eq!(targets.len(), n);
        let (row_base, pair_base) = (self.rows() as u32, self.data.owner.len());
        let d = &mut self.data;
        d.own.extend_from_slice(&features.own);
        d.pairs.extend_from_slice(&features.pairs);
        d.owner.extend(features.owner.iter().map(|&o| row_base + o));
        d.target.extend_from_slice(targets);
        // Pairs come grouped by owner in increasing order (SetFeatures::append).
        let mut p = 0;
        for i in 0..n {
            while p < features.owner.len() && features.owner[p] as usize == i {
                p += 1;
            }
            self.pair_start.push((pair_base + p) as u32);
        }
    }
}

/// The data set: chunks, at most `capacity_rows` rows (oldest chunks dropped first).
#[derive(Debug, Clone)]
pub struct Dataset {
    chunks: std::collections::VecDeque<Chunk>,
    rows: usize,
    capacity_rows: usize,
}

impl Dataset {
    /// An empty set holding at most `capacity_rows` rows.
    pub fn new(capacity_rows: usize) -> Self {
        Self {
            chunks: Default::default(),
            rows: 0,
            capacity_rows: capacity_rows.max(1),
        }
    }

    /// Rows held.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Adds a chunk, dropping the oldest beyond the capacity.
    pub fn push(&mut self, chunk: Chunk) {
        self.rows += chunk.rows();
        self.chunks.push_back(chunk);
        while self.rows > self.capacity_rows && self.chunks.len() > 1 {
            if let Some(old) = self.chunks.pop_front() {
                self.rows -= old.rows();
            }
        }
    }

    /// Draws `size` rows uniformly (with replacement) into `out`.
    pub fn sample<R: Rng + ?Sized>(&self, size: usize, rng: &mut R, out: &mut Rows) {
        out.own.clear();
        out.pairs.clear();
        out.owner.clear();
        out.target.clear();
        if self.rows == 0 {
            return;
        }
        for b in 0..size {
            let mut k = rng.random_range(0..self.rows);
            let Some(chunk) = self.chunks.iter().find(|c| {
                if k < c.rows() {
                    true
                } else {
                    k -= c.rows();
                    false
                }
            }) else {
                continue;
            };
            let d = &chunk.data;
            out.own
                .extend_from_slice(&d.own[k * OWN_DIM..(k + 1) * OWN_DIM]);
            out.target.push(d.target[k]);
            let (lo, hi) = (
                chunk.pair_start[k] as usize,
                chunk.pair_start[k + 1] as usize,
            );
            out.pairs
                .extend_from_slice(&d.pairs[lo * PAIR_DIM..hi * PAIR_DIM]);
            out.owner.extend(std::iter::repeat_n(b as u32, hi - lo));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SceneVehicle;
    use crate::scenario::Route;
    use rand::SeedableRng;

    #[test]
    fn rows_keep_their_pairs_and_capacity_drops_old_chunks() {
        let scene = [
            SceneVehicle {
                key: 0,
                route: Route::DU,
                s_m: 30.0,
                speed_mps: 8.0,
            },
            SceneVehicle {
                key: 1,
                route: Route::LR,
                s_m: 35.0,
                speed_mps: 6.0,
            },
            SceneVehicle {
                key: 2,
                route: Route::RL,
                s_m: 70.0,
                speed_mps: 9.0,
            },
        ];
        let mut f = SetFeatures::default();
        f.build(&scene, 0);
        let mut chunk = Chunk::default();
        chunk.push_scene(&f, &[0.1, 0.2, 0.3]);
        assert_eq!(chunk.pair_start.len(), 4);
        assert_eq!(*chunk.pair_start.last().unwrap() as usize, f.owner.len());
        let mut data = Dataset::new(5);
        data.push(chunk.clone());
        data.push(chunk.clone());
        assert_eq!(data.rows(), 3, "the older chunk went");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut mb = Rows::default();
        data.sample(50, &mut rng, &mut mb);
        assert_eq!(mb.target.len(), 50);
        assert_eq!(mb.pairs.len(), mb.owner.len() * PAIR_DIM);
        // Each row's pair count is its vehicle's: DU and LR see each other, RL nobody.
        for (b, &t) in mb.target.iter().enumerate() {
            let count = mb.owner.iter().filter(|&&o| o as usize == b).count();
            assert_eq!(count, usize::from(t < 0.25), "row {b} target {t}");
        }
    }
}
