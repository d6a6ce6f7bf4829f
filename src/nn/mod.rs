//! Neural networks for the policy and value functions, without an ML framework.
//!
//! - [`Mlp`]: tanh MLP with orthogonal init; batched forward/backward for PPO training,
//!   batched inference for model rollouts, allocation-free single-observation inference.
//! - [`gaussian`]: diagonal Gaussian policy head (means + log-stds), PPO clipped-surrogate and
//!   value-loss gradients with respect to the network outputs.
//! - [`Adam`] and global gradient-norm clipping.
//! - [`Normalizer`]: running observation mean/variance, frozen at evaluation.
//!
//! All networks and normalisers serialise with serde and are validated on load ([`NnError`]).

pub mod activation;
pub mod adam;
mod columns;
pub mod error;
pub mod gaussian;
mod gemm;
pub mod init;
mod kernels;
pub mod mlp;
pub mod mlp_file;
pub mod norm;
pub mod normalizer;
pub mod set;

#[cfg(test)]
mod gradcheck_tests;

pub use adam::{Adam, AdamConfig};
pub use error::NnError;
pub use gaussian::{PpoBatchStats, PpoLossConfig, PpoSampleLoss};
pub use mlp::{BatchScratch, ForwardCache, InferenceScratch, Mlp, MlpGrads};
pub use mlp_file::{LayerFile, MlpFile};
pub use norm::{clip_global_norm, global_norm};
pub use normalizer::{Normalizer, NormalizerFile};
pub use set::{SetBatch, SetCache, SetGrads, SetNet, SetScratch, SetSizes};
