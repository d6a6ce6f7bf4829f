//! The set policy: a learned coordinator for any scene (issue 15). Any number of vehicles on
//! any of the twelve routes, several per lane, in any order: each vehicle's command comes
//! from one shared network over its own features and those of the vehicles that matter to it
//! ([`features`]), pooled (Deep Sets, [`crate::nn::set`]). The same scene listed in any order
//! gets the same commands.
//!
//! - [`features`]: the set observation;
//! - [`SetPolicy`]: the network and the Gaussian head (one shared log-std);
//! - [`SetPolicyController`]: the real-time controller (mean action, no allocation once warm);
//! - [`file`]: the policy file with `kind: "set"`, and [`load_policy_controller`], which loads
//!   either kind of file.

pub mod controller;
pub mod features;
pub mod file;

pub use controller::SetPolicyController;
pub use features::{SetFeatures, LEGACY_PAIR_DIM, NEIGHBOURS_MAX, OWN_DIM, PAIR_DIM};
pub use file::{load_policy_controller, SetEvaluation, SetPolicyFile, TrafficFigures, SET_KIND};

use crate::nn::{NnError, SetBatch, SetNet, SetScratch, SetSizes};
use crate::scenario::params::ACCEL_MAX_MPS2;
use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Network sizes of the shipped set policy (docs/set-policy.md).
pub const POLICY_SET_SIZES: SetSizes = SetSizes {
    own_dim: OWN_DIM,
    pair_dim: PAIR_DIM,
    encoder_hidden: 32,
    embed: 24,
    head_hidden: 48,
    out_dim: 1,
};

/// The network output is the mean command over this (m/s^2): outputs near +-1 span the range.
pub const MEAN_SCALE_MPS2: f32 = ACCEL_MAX_MPS2 as f32;

/// Log-std range of the shared exploration noise (of the command in m/s^2).
pub const LOG_STD_RANGE: [f32; 2] = [-3.0, 1.5];

/// The set policy: per-vehicle Gaussian with mean `MEAN_SCALE_MPS2 * net(vehicle)` and one
/// shared log standard deviation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetPolicy {
    /// The network (one output per vehicle).
    pub net: SetNet,
    /// Shared log standard deviation of the command (m/s^2), in [`LOG_STD_RANGE`].
    pub log_std: f32,
    /// The network reads the supervisor's priority list (the last pair feature): its
    /// controller keeps the list ([`SetFeatures::keep_list`]). Off, that input is 0 (files
    /// made before it, and policies trained without it).
    #[serde(default)]
    pub list_input: bool,
}

impl SetPolicy {
    /// A fresh policy: small initial means, log-std `log_std`.
    pub fn new<R: Rng + ?Sized>(log_std: f32, rng: &mut R) -> Result<Self, NnError> {
        Self::with_sizes(POLICY_SET_SIZES, log_std, rng)
    }

    /// A fresh policy of other hidden sizes (the observation's and the output's are kept):
    /// small initial means, log-std `log_std`.
    pub fn with_sizes<R: Rng + ?Sized>(
        sizes: SetSizes,
        log_std: f32,
        rng: &mut R,
    ) -> Result<Self, NnError> {
        let sizes = SetSizes {
            own_dim: OWN_DIM,
            pair_dim: PAIR_DIM,
            out_dim: 1,
            ..sizes
        };
        Ok(Self {
            net: SetNet::new(sizes, 0.01, rng)?,
            log_std,
            list_input: false,
        })
    }

    /// A network made for the [`LEGACY_PAIR_DIM`] pair features of older files, given the
    /// list input with a zero weight: the same function of every scene (the new input adds
    /// exactly zero to each first-layer sum), ready to learn the list. Other sizes pass
    /// through unchanged.
    pub fn widen_legacy(&mut self) -> Result<(), NnError> {
        if self.net.sizes().pair_dim == LEGACY_PAIR_DIM {
            self.net = self.net.with_zero_pair_inputs(PAIR_DIM - LEGACY_PAIR_DIM)?;
        }
        Ok(())
    }

    /// Checks sizes and the log-std of a loaded policy.
    pub fn validate(&self) -> Result<(), NnError> {
        let s = self.net.sizes();
        if (s.own_dim, s.pair_dim, s.out_dim) != (OWN_DIM, PAIR_DIM, 1) {
            return Err(NnError::Invalid {
                what: "set policy".into(),
                reason: format!(
                    "network sizes {s:?} do not fit the observation ({OWN_DIM} own, {PAIR_DIM} pair features, 1 output)"
                ),
            });
        }
        if !(self.log_std.is_finite()
            && (LOG_STD_RANGE[0]..=LOG_STD_RANGE[1]).contains(&self.log_std))
        {
            return Err(NnError::Invalid {
                what: "set policy".into(),
                reason: format!("log_std {} outside {LOG_STD_RANGE:?}", self.log_std),
            });
        }
        Ok(())
    }

    /// Mean commands (m/s^2), one per vehicle of `features`, into `out` (resized).
    pub fn mean_commands(
        &self,
        features: &SetFeatures,
        scratch: &mut SetScratch,
        raw: &mut DMatrix<f32>,
        out: &mut Vec<f32>,
    ) {
        self.net.forward_inference(batch_of(features), scratch, raw);
        out.clear();
        out.extend(raw.iter().map(|&m| MEAN_SCALE_MPS2 * m));
    }
}

/// The network batch of a set observation.
pub fn batch_of(features: &SetFeatures) -> SetBatch<'_> {
    SetBatch {
        own: &features.own,
        pairs: &features.pairs,
        owner: &features.owner,
    }
}
