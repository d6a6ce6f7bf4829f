//! Replay of failed waves (`--ppo-replay-failed-waves P`): the paper's waves on which the
//! policy collided in an earlier iteration's real samples are run again, with fresh noise,
//! in a share `P` of the wave episodes. A collision in one wave of fifty gives PPO one
//! episode's gradient per iteration; replaying the waves that still fail puts more of each
//! batch where the bare policy is unsafe (prioritised replay of failures, as in
//! prioritised level replay). Only training seeds are ever listed: the list is filled from
//! the plans, which draw from the training seeds.

use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Most waves the list holds; a new failure beyond it drops the oldest.
pub const FAILED_WAVES_CAPACITY: usize = 256;

/// The waves (training seeds) that collided at their last run, oldest first.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FailedWaves {
    seeds: VecDeque<u64>,
}

impl FailedWaves {
    /// Waves listed.
    pub fn len(&self) -> usize {
        self.seeds.len()
    }

    /// Whether no wave is listed.
    pub fn is_empty(&self) -> bool {
        self.seeds.is_empty()
    }

    /// Whether `seed` is listed.
    pub fn contains(&self, seed: u64) -> bool {
        self.seeds.contains(&seed)
    }

    /// One listed wave, uniformly (None if the list is empty).
    pub fn draw<R: Rng>(&self, rng: &mut R) -> Option<u64> {
        if self.seeds.is_empty() {
            return None;
        }
        self.seeds
            .get(rng.random_range(0..self.seeds.len()))
            .copied()
    }

    /// Records a wave's run: a collision lists it (once; the oldest leaves beyond
    /// [`FAILED_WAVES_CAPACITY`]), a run without one takes it off the list.
    pub fn record(&mut self, seed: u64, collided: bool) {
        if collided {
            if !self.contains(seed) {
                self.seeds.push_back(seed);
                if self.seeds.len() > FAILED_WAVES_CAPACITY {
                    self.seeds.pop_front();
                }
            }
        } else {
            self.seeds.retain(|&s| s != seed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_collision_lists_a_wave_once_and_a_clean_run_takes_it_off() {
        let mut f = FailedWaves::default();
        f.record(7, false);
        assert!(f.is_empty());
        f.record(7, true);
        f.record(7, true);
        f.record(9, true);
        assert_eq!(f.len(), 2);
        f.record(7, false);
        assert!(!f.contains(7) && f.contains(9));
    }

    #[test]
    fn the_list_keeps_the_most_recent_failures() {
        let mut f = FailedWaves::default();
        for s in 0..(FAILED_WAVES_CAPACITY as u64 + 10) {
            f.record(s, true);
        }
        assert_eq!(f.len(), FAILED_WAVES_CAPACITY);
        assert!(!f.contains(9) && f.contains(10));
        assert!(f.contains(FAILED_WAVES_CAPACITY as u64 + 9));
    }

    #[test]
    fn draws_come_from_the_list() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut f = FailedWaves::default();
        assert_eq!(f.draw(&mut rng), None);
        for s in [11, 22, 33] {
            f.record(s, true);
        }
        let mut seen = [false; 3];
        for _ in 0..100 {
            let s = f.draw(&mut rng).unwrap_or(0);
            let k = [11, 22, 33].iter().position(|&x| x == s);
            assert!(k.is_some(), "drew {s}");
            seen[k.unwrap_or(0)] = true;
        }
        assert_eq!(seen, [true; 3]);
    }
}
