//! MA-PPO's buffer of real states: the most recent `capacity` simulator states (eight vehicle
//! states each, `in_scene` flags included), sampled uniformly with replacement.

use crate::scenario::params::SLOT_COUNT;
use crate::scenario::VehicleState;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Ring buffer of states.
#[derive(Debug, Clone)]
pub struct StateBuffer {
    data: Vec<VehicleState>,
    capacity: usize,
    next: usize,
}

impl StateBuffer {
    /// Empty buffer holding at most `capacity` states.
    pub fn new(capacity: usize) -> Self {
        Self {
            data: Vec::new(),
            capacity: capacity.max(1),
            next: 0,
        }
    }

    /// States held.
    pub fn len(&self) -> usize {
        self.data.len() / SLOT_COUNT
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Adds states (a multiple of SLOT_COUNT vehicles), overwriting the oldest when full.
    pub fn extend(&mut self, states: &[VehicleState]) {
        for st in states.chunks_exact(SLOT_COUNT) {
            if self.len() < self.capacity {
                self.data.extend_from_slice(st);
            } else {
                let at = self.next * SLOT_COUNT;
                self.data[at..at + SLOT_COUNT].copy_from_slice(st);
            }
            self.next = (self.next + 1) % self.capacity;
        }
    }

    /// Draws `count` states uniformly with replacement into `out` (cleared first).
    pub fn sample(&self, count: usize, rng: &mut ChaCha8Rng, out: &mut Vec<VehicleState>) {
        out.clear();
        self.sample_append(count, rng, out);
    }

    /// Draws `count` states uniformly with replacement, appended to `out`.
    pub fn sample_append(&self, count: usize, rng: &mut ChaCha8Rng, out: &mut Vec<VehicleState>) {
        let n = self.len();
        if n == 0 {
            return;
        }
        for _ in 0..count {
            let i = rng.random_range(0..n) * SLOT_COUNT;
            out.extend_from_slice(&self.data[i..i + SLOT_COUNT]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn state(tag: f64) -> Vec<VehicleState> {
        crate::learn::tests::slot_states(tag, 1.0)
    }

    #[test]
    fn keeps_the_most_recent_states() {
        let mut b = StateBuffer::new(3);
        for k in 0..5 {
            b.extend(&state(f64::from(k)));
        }
        assert_eq!(b.len(), 3);
        let mut out = Vec::new();
        b.sample(200, &mut ChaCha8Rng::seed_from_u64(1), &mut out);
        assert_eq!(out.len(), 200 * SLOT_COUNT);
        let mut seen: Vec<i64> = out.iter().map(|v| v.s_m as i64).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen, vec![2, 3, 4]);
    }
}
