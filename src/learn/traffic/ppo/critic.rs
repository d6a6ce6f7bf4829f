//! The centralised critic: a Deep Sets network pooled over the whole scene. The scene is one
//! element of a [`SetNet`] whose own features are the scene's (queue lengths per entrance,
//! vehicles on the road, the flow) and whose "pairs" are the scene's vehicles, each with its
//! own set features ([`SetFeatures`]'s own rows): a shared encoder over
//! `[scene, vehicle]`, mean and max pooling over the vehicles, a head over
//! `[scene, mean, max]` to one value. Its output times [`VALUE_SCALE_S`] is the value (s of
//! discounted delay reward). Nothing depends on the order of the vehicles.

use crate::control::policy::set::{SetFeatures, OWN_DIM};
use crate::nn::gaussian::value_loss_grad;
use crate::nn::{NnError, SetBatch, SetCache, SetGrads, SetNet, SetScratch, SetSizes};
use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Scene features: queue lengths D, U, L, R (/10), vehicles on the road (/10), total flow
/// (/3600 veh/h; 0 for the paper's waves).
pub const SCENE_DIM: usize = 6;

/// Network sizes of the critic.
pub const CRITIC_SIZES: SetSizes = SetSizes {
    own_dim: SCENE_DIM,
    pair_dim: OWN_DIM,
    encoder_hidden: 32,
    embed: 24,
    head_hidden: 48,
    out_dim: 1,
};

/// The network's output times this is the value (s).
pub const VALUE_SCALE_S: f32 = 100.0;

/// Scene features of a scene with `queues` (D, U, L, R), `on_road` vehicles, at `flow_vph`.
pub fn scene_features(queues: [usize; 4], on_road: usize, flow_vph: f64) -> [f32; SCENE_DIM] {
    let q = |k: usize| queues[k] as f32 / 10.0;
    [
        q(0),
        q(1),
        q(2),
        q(3),
        on_road as f32 / 10.0,
        (flow_vph / 3600.0) as f32,
    ]
}

/// The critic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Critic {
    /// The network (one element per scene).
    pub net: SetNet,
}

/// Buffers of [`Critic::value`].
#[derive(Debug, Clone, Default)]
pub struct CriticScratch {
    owner: Vec<u32>,
    scratch: SetScratch,
    out: Option<DMatrix<f32>>,
}

/// A minibatch of scenes for the critic: scene rows, the vehicles' own rows, their scene.
#[derive(Debug, Clone, Default)]
pub struct CriticBatch {
    /// Scene features, `scenes x SCENE_DIM`.
    pub scene: Vec<f32>,
    /// Own features of the scenes' vehicles, `vehicles x OWN_DIM`.
    pub vehicles: Vec<f32>,
    /// Scene (row of `scene`) of each vehicle.
    pub owner: Vec<u32>,
    /// Value target of each scene (s).
    pub target: Vec<f32>,
}

impl CriticBatch {
    /// Empties it (keeps the allocations).
    pub fn clear(&mut self) {
        self.scene.clear();
        self.vehicles.clear();
        self.owner.clear();
        self.target.clear();
    }

    fn set_batch(&self) -> SetBatch<'_> {
        SetBatch {
            own: &self.scene,
            pairs: &self.vehicles,
            owner: &self.owner,
        }
    }
}

/// Buffers of [`Critic::loss_grad`].
#[derive(Debug, Clone, Default)]
pub struct CriticWorkspace {
    cache: SetCache,
    scaled: Vec<f32>,
    d_out: DMatrix<f32>,
}

impl Critic {
    /// A fresh critic (orthogonal init, output gain 1).
    pub fn new<R: Rng + ?Sized>(rng: &mut R) -> Result<Self, NnError> {
        Ok(Self {
            net: SetNet::new(CRITIC_SIZES, 1.0, rng)?,
        })
    }

    /// Checks a loaded critic's sizes.
    pub fn validate(&self) -> Result<(), NnError> {
        let s = self.net.sizes();
        if (s.own_dim, s.pair_dim, s.out_dim) != (SCENE_DIM, OWN_DIM, 1) {
            return Err(NnError::Invalid {
                what: "critic".into(),
                reason: format!("sizes {s:?} do not fit the scene ({SCENE_DIM}, {OWN_DIM}, 1)"),
            });
        }
        Ok(())
    }

    /// Value (s) of one scene: its features and its vehicles' own rows (`features.own`).
    pub fn value(
        &self,
        scene: &[f32; SCENE_DIM],
        features: &SetFeatures,
        s: &mut CriticScratch,
    ) -> f32 {
        let n = features.vehicles();
        s.owner.clear();
        s.owner.resize(n, 0);
        let out = s.out.get_or_insert_with(|| DMatrix::zeros(0, 0));
        let batch = SetBatch {
            own: scene,
            pairs: &features.own,
            owner: &s.owner,
        };
        self.net.forward_inference(batch, &mut s.scratch, out);
        VALUE_SCALE_S * out[(0, 0)]
    }

    /// Loss `mean 0.5 (V / scale - target / scale)^2` over the batch's scenes; ADDS its
    /// gradient to `grads`. Returns the loss.
    pub fn loss_grad(
        &self,
        batch: &CriticBatch,
        ws: &mut CriticWorkspace,
        grads: &mut SetGrads,
    ) -> f32 {
        let b = batch.set_batch();
        ws.scaled.clear();
        ws.scaled
            .extend(batch.target.iter().map(|&t| t / VALUE_SCALE_S));
        let y = self.net.forward(b, &mut ws.cache);
        let loss = value_loss_grad(y, &ws.scaled, &mut ws.d_out);
        self.net.backward(b, &mut ws.cache, &ws.d_out, grads);
        loss
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SceneVehicle;
    use crate::scenario::Route;
    use rand::SeedableRng;

    fn batch() -> CriticBatch {
        let scenes: [(&[(Route, f64, f64)], [usize; 4]); 3] = [
            (
                &[
                    (Route::DU, 30.0, 8.0),
                    (Route::LR, 35.0, 6.0),
                    (Route::DU, 20.0, 8.0),
                ],
                [0, 1, 0, 2],
            ),
            (&[], [1, 0, 0, 0]),
            (&[(Route::RL, 10.0, 3.0)], [0, 0, 0, 0]),
        ];
        let mut b = CriticBatch::default();
        let mut f = SetFeatures::default();
        for (k, (vehicles, queues)) in scenes.iter().enumerate() {
            let scene: Vec<SceneVehicle> = vehicles
                .iter()
                .enumerate()
                .map(|(i, &(route, s_m, speed_mps))| SceneVehicle {
                    key: i,
                    route,
                    s_m,
                    speed_mps,
                })
                .collect();
            f.reset();
            f.build(&scene, 0);
            b.scene
                .extend_from_slice(&scene_features(*queues, scene.len(), 1800.0));
            b.vehicles.extend_from_slice(&f.own);
            b.owner.extend(std::iter::repeat_n(k as u32, scene.len()));
            b.target.push(-30.0 - 20.0 * k as f32);
        }
        b
    }

    fn loss(c: &Critic, b: &CriticBatch) -> f64 {
        let mut g = c.net.grads();
        f64::from(c.loss_grad(b, &mut CriticWorkspace::default(), &mut g))
    }

    /// Parameter `k` (encoder, then head); set to `value` when given; returns the old value.
    fn param(c: &mut Critic, k: usize, n_enc: usize, value: Option<f32>) -> f32 {
        let (e, h) = c.net.parts_mut();
        let slot = if k < n_enc {
            &mut e.params_mut()[k]
        } else {
            &mut h.params_mut()[k - n_enc]
        };
        let old = *slot;
        if let Some(v) = value {
            *slot = v;
        }
        old
    }

    #[test]
    fn critic_gradient_matches_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut c = Critic::new(&mut rng).expect("critic");
        let b = batch();
        let mut g = c.net.grads();
        c.loss_grad(&b, &mut CriticWorkspace::default(), &mut g);
        let analytic: Vec<f32> = g
            .encoder
            .as_slice()
            .iter()
            .chain(g.head.as_slice())
            .copied()
            .collect();
        let n_enc = c.net.encoder().num_params();
        let eps = 1e-2f32;
        let mut worst = 0.0f64;
        for k in 0..c.net.num_params() {
            let orig = param(&mut c, k, n_enc, None);
            param(&mut c, k, n_enc, Some(orig + eps));
            let up = loss(&c, &b);
            param(&mut c, k, n_enc, Some(orig - eps));
            let down = loss(&c, &b);
            param(&mut c, k, n_enc, Some(orig));
            let numeric = (up - down) / (2.0 * f64::from(eps));
            let err = (numeric - f64::from(analytic[k])).abs() / (1e-2 + numeric.abs());
            worst = worst.max(err);
        }
        assert!(worst < 3e-2, "worst relative gradient error {worst}");
        assert!(g.encoder.norm() > 0.0 && g.head.norm() > 0.0);
        // The single-scene value is the batched forward's, scaled.
        let mut f = SetFeatures::default();
        f.build(
            &[SceneVehicle {
                key: 0,
                route: Route::RL,
                s_m: 10.0,
                speed_mps: 3.0,
            }],
            0,
        );
        let v = c.value(
            &scene_features([0; 4], 1, 1800.0),
            &f,
            &mut CriticScratch::default(),
        );
        let mut cache = SetCache::default();
        let y = c.net.forward(b.set_batch(), &mut cache);
        assert!((v - VALUE_SCALE_S * y[(2, 0)]).abs() < 1e-3, "{v}");
    }
}
