//! The link fault model: which vehicle states are lost, how late the others arrive, and at
//! which phase of the 0.1 s cycle each vehicle publishes. Pure and deterministic: every draw
//! is a function of (seed, vehicle key, tick) only, so it does not depend on how many other
//! vehicles there are or in which order they are processed.
//!
//! Generator (fixed, documented): `ChaCha8Rng::seed_from_u64(seed)` on stream
//! [`LINK_STREAM_BASE`]` + key` (the simulator's noise uses stream 1 of the same seed, the
//! episode generator stream 0, so the three never share numbers). On that stream, word
//! position 0 holds the vehicle's phase draw and word position `16 + 4 * tick` the tick's two
//! draws (loss, then delay), each one `f64` from `rand`'s standard uniform in [0, 1).
//! - loss: the state of that tick is lost when the loss draw is `< drop_probability`;
//! - delay: uniform in `[mean - jitter, mean + jitter]` ms (jitter at most the mean, so never
//!   negative), rounded to whole microseconds;
//! - phase (unsynchronised only): uniform in [0, 100 ms), whole microseconds, fixed for the
//!   vehicle's life; synchronised vehicles all publish at phase 0.

use crate::scenario::params::DT_S;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// First random stream of the link faults (vehicle `key` uses `LINK_STREAM_BASE + key`).
pub const LINK_STREAM_BASE: u64 = 1 << 32;

/// Length of one decision cycle in whole microseconds (the time base of the fault model).
pub const CYCLE_US: u64 = (DT_S * 1e6) as u64;

/// Word position of a tick's draws on a vehicle's stream (two `f64`, four 32-bit words).
fn tick_word_pos(tick: u64) -> u128 {
    16 + 4 * u128::from(tick)
}

/// What is wrong with a fault configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkFaultError {
    /// The loss probability is not in [0, 1].
    #[error("the loss probability must be in [0, 1], got {0}")]
    DropProbability(f64),
    /// The delay mean or jitter is negative or not finite.
    #[error("the delay mean and jitter must be finite and >= 0 ms, got {mean_ms} +- {jitter_ms}")]
    Delay {
        /// Mean delay (ms).
        mean_ms: f64,
        /// Jitter (ms).
        jitter_ms: f64,
    },
    /// The jitter exceeds the mean: some delays would be negative.
    #[error("the delay jitter ({jitter_ms} ms) exceeds its mean ({mean_ms} ms): delays would be negative")]
    NegativeDelay {
        /// Mean delay (ms).
        mean_ms: f64,
        /// Jitter (ms).
        jitter_ms: f64,
    },
    /// The delay is beyond what the model supports (one minute).
    #[error("the delay ({0} ms) exceeds one minute")]
    DelayTooLong(f64),
}

/// How bad the link is: the same options as `--drop`, `--delay-ms` and `--unsynchronised`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LinkFaultConfig {
    /// Probability that a vehicle's state message of a tick is lost, in [0, 1].
    pub drop_probability: f64,
    /// Mean delivery delay of a state message (ms).
    pub delay_mean_ms: f64,
    /// Half-width of the uniform delay distribution around the mean (ms), at most the mean.
    pub delay_jitter_ms: f64,
    /// Each vehicle publishes at its own random phase within the cycle (else all at phase 0).
    pub unsynchronised: bool,
}

impl LinkFaultConfig {
    /// Checks the ranges (see [`LinkFaultError`]).
    pub fn validate(&self) -> Result<(), LinkFaultError> {
        let p = self.drop_probability;
        if !(0.0..=1.0).contains(&p) {
            return Err(LinkFaultError::DropProbability(p));
        }
        let (mean_ms, jitter_ms) = (self.delay_mean_ms, self.delay_jitter_ms);
        let ok = |x: f64| x.is_finite() && x >= 0.0;
        if !(ok(mean_ms) && ok(jitter_ms)) {
            return Err(LinkFaultError::Delay { mean_ms, jitter_ms });
        }
        if jitter_ms > mean_ms {
            return Err(LinkFaultError::NegativeDelay { mean_ms, jitter_ms });
        }
        if mean_ms + jitter_ms > 60_000.0 {
            return Err(LinkFaultError::DelayTooLong(mean_ms + jitter_ms));
        }
        Ok(())
    }

    /// True when nothing is lost, nothing is late and every vehicle publishes at phase 0:
    /// the faultless link (every state usable in the cycle it was measured).
    pub fn is_faultless(&self) -> bool {
        self.drop_probability == 0.0
            && self.delay_mean_ms == 0.0
            && self.delay_jitter_ms == 0.0
            && !self.unsynchronised
    }
}

/// The fate of one state message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// The message never arrives.
    Lost,
    /// The message arrives this long after it was published (µs).
    Delayed {
        /// Delivery delay (µs, >= 0).
        delay_us: u64,
    },
}

/// The fault model of one run (an episode, a `crossway vehicles` session): a configuration
/// and a seed. Cheap to copy; hands out one [`VehicleLink`] per vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFaults {
    config: LinkFaultConfig,
    seed: u64,
}

impl LinkFaults {
    /// The faults of the run `seed` (the configuration is validated).
    pub fn new(config: LinkFaultConfig, seed: u64) -> Result<Self, LinkFaultError> {
        config.validate()?;
        Ok(Self { config, seed })
    }

    /// The same faults for another run (the configuration was validated already).
    pub fn with_seed(&self, seed: u64) -> Self {
        Self { seed, ..*self }
    }

    /// The configuration.
    pub fn config(&self) -> &LinkFaultConfig {
        &self.config
    }

    /// The link of vehicle `key` (its phase and per-tick faults).
    pub fn vehicle(&self, key: usize) -> VehicleLink {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(LINK_STREAM_BASE.wrapping_add(key as u64));
        let phase_us = if self.config.unsynchronised {
            rng.set_word_pos(0);
            let u: f64 = rng.random();
            ((u * CYCLE_US as f64) as u64).min(CYCLE_US - 1)
        } else {
            0
        };
        VehicleLink {
            config: self.config,
            rng,
            phase_us,
        }
    }
}

/// The link of one vehicle: its publish phase and the fate of each tick's state message.
#[derive(Debug, Clone)]
pub struct VehicleLink {
    config: LinkFaultConfig,
    rng: ChaCha8Rng,
    phase_us: u64,
}

impl VehicleLink {
    /// Publish phase within the cycle (µs after the cycle's start, in [0, 100 000)); the
    /// vehicle's state of tick `k` is measured and published at `k * 0.1 s + phase`.
    pub fn phase_us(&self) -> u64 {
        self.phase_us
    }

    /// The fate of the state message of tick `tick` (a pure function of seed, key, tick).
    pub fn delivery(&mut self, tick: u64) -> Delivery {
        self.rng.set_word_pos(tick_word_pos(tick));
        let loss: f64 = self.rng.random();
        let jitter: f64 = self.rng.random();
        if loss < self.config.drop_probability {
            return Delivery::Lost;
        }
        let c = &self.config;
        let delay_ms = c.delay_mean_ms + c.delay_jitter_ms * (2.0 * jitter - 1.0);
        Delivery::Delayed {
            delay_us: (delay_ms * 1000.0).round().max(0.0) as u64,
        }
    }

    /// The first decision cycle whose decision instant (`cycle * 0.1 s`) the state of tick
    /// `tick` reaches, or `None` when it is lost. A state published at phase 0 with no delay
    /// is usable in its own cycle; any later arrival waits for the next decision instant.
    pub fn usable_at_cycle(&mut self, tick: u64) -> Option<u64> {
        match self.delivery(tick) {
            Delivery::Lost => None,
            Delivery::Delayed { delay_us } => {
                Some(tick + (self.phase_us + delay_us).div_ceil(CYCLE_US))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(p: f64, mean: f64, jitter: f64, unsync: bool) -> LinkFaultConfig {
        LinkFaultConfig {
            drop_probability: p,
            delay_mean_ms: mean,
            delay_jitter_ms: jitter,
            unsynchronised: unsync,
        }
    }

    #[test]
    fn loss_rate_and_delay_statistics_match_the_configuration() {
        let faults = LinkFaults::new(config(0.2, 20.0, 10.0, true), 2_000_000).unwrap();
        let (mut lost, mut n, mut sum, mut sum2) = (0u64, 0u64, 0.0, 0.0);
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for key in 0..50 {
            let mut link = faults.vehicle(key);
            for tick in 0..2000 {
                match link.delivery(tick) {
                    Delivery::Lost => lost += 1,
                    Delivery::Delayed { delay_us } => {
                        let d = delay_us as f64 / 1000.0;
                        n += 1;
                        sum += d;
                        sum2 += d * d;
                        lo = lo.min(d);
                        hi = hi.max(d);
                    }
                }
            }
        }
        let total = (lost + n) as f64;
        let rate = lost as f64 / total;
        // Binomial standard error at 100 000 draws: 0.0013; allow four of them.
        assert!((rate - 0.2).abs() < 0.0052, "loss rate {rate}");
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).sqrt();
        // Uniform on [10, 30] ms: mean 20, sd 10 / sqrt(3) = 5.77; standard error of the
        // mean 0.02 ms.
        assert!((mean - 20.0).abs() < 0.1, "mean delay {mean}");
        assert!((sd - 10.0 / 3f64.sqrt()).abs() < 0.1, "delay sd {sd}");
        assert!(lo >= 10.0 && hi <= 30.0, "delay range [{lo}, {hi}]");
    }

    #[test]
    fn phases_are_uniform_and_fixed_per_vehicle() {
        let faults = LinkFaults::new(config(0.0, 0.0, 0.0, true), 7).unwrap();
        let phases: Vec<u64> = (0..4000).map(|k| faults.vehicle(k).phase_us()).collect();
        assert!(phases.iter().all(|&p| p < CYCLE_US));
        let mean = phases.iter().sum::<u64>() as f64 / phases.len() as f64;
        // Uniform on [0, 100 000) µs: sd 28 868, standard error of the mean 456.
        assert!((mean - 50_000.0).abs() < 2_000.0, "mean phase {mean}");
        assert_eq!(faults.vehicle(3).phase_us(), phases[3]);
        let sync = LinkFaults::new(config(0.5, 0.0, 0.0, false), 7).unwrap();
        assert!((0..100).all(|k| sync.vehicle(k).phase_us() == 0));
    }

    #[test]
    fn same_seed_same_faults_whatever_the_order() {
        let c = config(0.4, 20.0, 10.0, true);
        let a = LinkFaults::new(c, 11).unwrap();
        let b = LinkFaults::new(c, 11).unwrap();
        let forward: Vec<Vec<Option<u64>>> = (0..8)
            .map(|key| {
                let mut l = a.vehicle(key);
                (0..100).map(|t| l.usable_at_cycle(t)).collect()
            })
            .collect();
        // Other vehicles first, ticks backwards: the same fates.
        for key in (0..8).rev() {
            let mut l = b.vehicle(key);
            for t in (0..100).rev() {
                assert_eq!(l.usable_at_cycle(t), forward[key][t as usize]);
            }
        }
        let other = LinkFaults::new(c, 12).unwrap();
        let mut l = other.vehicle(0);
        let differs = (0..100).any(|t| l.usable_at_cycle(t) != forward[0][t as usize]);
        assert!(differs, "another seed gives other faults");
    }

    #[test]
    fn faultless_link_delivers_in_the_same_cycle() {
        let faults = LinkFaults::new(LinkFaultConfig::default(), 3).unwrap();
        assert!(faults.config().is_faultless());
        let mut l = faults.vehicle(0);
        assert!((0..50).all(|t| l.usable_at_cycle(t) == Some(t)));
        // 20 +- 10 ms synchronised: always the next cycle.
        let late = LinkFaults::new(config(0.0, 20.0, 10.0, false), 3).unwrap();
        let mut l = late.vehicle(5);
        assert!((0..50).all(|t| l.usable_at_cycle(t) == Some(t + 1)));
    }

    #[test]
    fn bad_configurations_are_refused() {
        assert!(LinkFaults::new(config(1.5, 0.0, 0.0, false), 0).is_err());
        assert!(LinkFaults::new(config(f64::NAN, 0.0, 0.0, false), 0).is_err());
        assert!(LinkFaults::new(config(0.1, -1.0, 0.0, false), 0).is_err());
        assert!(LinkFaults::new(config(0.1, 5.0, 10.0, false), 0).is_err());
        assert!(LinkFaults::new(config(0.1, 5.0, f64::INFINITY, false), 0).is_err());
        assert!(LinkFaults::new(config(1.0, 100.0, 100.0, true), 0).is_ok());
    }
}
