//! Adam optimiser over a flat parameter slice, and global gradient-norm clipping.
//!
//! Defaults: beta1 = 0.9, beta2 = 0.999, eps = 1e-5 (the common PPO setting: a larger eps than
//! Adam's 1e-8 damps steps of parameters whose gradients are almost always zero). Update, with
//! bias correction: `p -= lr * m_hat / (sqrt(v_hat) + eps)`. The learning rate is passed at every
//! step so the trainer can anneal it (paper: linearly from 3e-4 to 0).

use serde::{Deserialize, Serialize};

use super::error::{check_finite, check_len, NnError};
use super::mlp::{Mlp, MlpGrads};

/// Adam's constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Decay of the first-moment estimate.
    pub beta1: f32,
    /// Decay of the second-moment estimate.
    pub beta2: f32,
    /// Added to `sqrt(v_hat)` in the denominator.
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        }
    }
}

/// Adam state (moments and step count) for one parameter vector; serialisable so training can
/// resume from a checkpoint with its optimiser state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    config: AdamConfig,
    step: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    /// Fresh optimiser for `num_params` parameters.
    pub fn new(num_params: usize, config: AdamConfig) -> Adam {
        Adam {
            config,
            step: 0,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
        }
    }

    /// Fresh optimiser sized for `mlp`.
    pub fn for_mlp(mlp: &Mlp, config: AdamConfig) -> Adam {
        Adam::new(mlp.num_params(), config)
    }

    /// The constants in use.
    pub fn config(&self) -> AdamConfig {
        self.config
    }

    /// Number of steps taken so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Checks a (deserialised) state against the parameter count it is meant for: lengths,
    /// finiteness, non-negative second moments and sane constants.
    pub fn validate(&self, num_params: usize) -> Result<(), NnError> {
        check_len("Adam first moment", num_params, self.m.len())?;
        check_len("Adam second moment", num_params, self.v.len())?;
        check_finite("Adam first moment", &self.m)?;
        check_finite("Adam second moment", &self.v)?;
        if let Some(index) = self.v.iter().position(|&v| v < 0.0) {
            return Err(NnError::NonFinite {
                what: "Adam second moment (negative)".into(),
                index,
                value: f64::from(self.v[index]),
            });
        }
        let c = self.config;
        let ok = (0.0..1.0).contains(&c.beta1)
            && (0.0..1.0).contains(&c.beta2)
            && c.eps > 0.0
            && c.eps.is_finite();
        if !ok {
            return Err(NnError::Invalid {
                what: "Adam config".into(),
                reason: format!("need 0 <= beta < 1 and eps > 0, got {c:?}"),
            });
        }
        Ok(())
    }

    /// One Adam step with learning rate `lr` on `params` given `grads` (same length as the
    /// state; panics otherwise — a programming error).
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        assert_eq!(params.len(), self.m.len(), "Adam: parameter count changed");
        assert_eq!(grads.len(), self.m.len(), "Adam: gradient length");
        self.step += 1;
        let AdamConfig { beta1, beta2, eps } = self.config;
        let t = self.step as i32;
        let bc1 = 1.0 - f64::from(beta1).powi(t);
        let bc2 = 1.0 - f64::from(beta2).powi(t);
        let step_size = (f64::from(lr) / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *p -= step_size * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
        }
    }

    /// [`Adam::step`] on a network's parameters.
    pub fn step_mlp(&mut self, mlp: &mut Mlp, grads: &MlpGrads, lr: f32) {
        self.step(mlp.params_mut(), grads.as_slice(), lr);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_minimises_a_quadratic() {
        // f(p) = sum_i w_i (p_i - c_i)^2 with very different curvatures.
        let c = [3.0f32, -2.0, 0.5, 10.0];
        let w = [1.0f32, 100.0, 0.01, 5.0];
        let mut p = [0.0f32; 4];
        let mut adam = Adam::new(4, AdamConfig::default());
        let f = |p: &[f32; 4]| -> f32 { (0..4).map(|i| w[i] * (p[i] - c[i]).powi(2)).sum() };
        let f0 = f(&p);
        let mut g = [0.0f32; 4];
        for k in 0..3000 {
            for i in 0..4 {
                g[i] = 2.0 * w[i] * (p[i] - c[i]);
            }
            let lr = 0.1 * (1.0 - k as f32 / 3000.0);
            adam.step(&mut p, &g, lr);
        }
        assert!(f(&p) < 1e-4 * f0, "f = {} (start {f0}), p = {p:?}", f(&p));
        assert_eq!(adam.steps(), 3000);
    }

    #[test]
    fn first_step_has_learning_rate_magnitude() {
        // With bias correction the first step is lr * g/|g| (up to eps).
        let mut adam = Adam::new(3, AdamConfig::default());
        let mut p = [0.0f32; 3];
        adam.step(&mut p, &[0.5, -20.0, 1e-3], 0.01);
        assert!((p[0] + 0.01).abs() < 1e-5 && (p[1] - 0.01).abs() < 1e-5);
        assert!((p[2] + 0.01 * 1e-3 / (1e-3 + 1e-5)).abs() < 1e-6);
    }

    #[test]
    fn state_round_trips_and_validates() {
        let mut adam = Adam::new(2, AdamConfig::default());
        let mut p = [1.0f32, 2.0];
        adam.step(&mut p, &[0.3, -0.1], 1e-3);
        let s = serde_json::to_string(&adam).unwrap();
        let back: Adam = serde_json::from_str(&s).unwrap();
        assert_eq!(back, adam);
        assert!(back.validate(2).is_ok());
        assert!(matches!(
            back.validate(3),
            Err(NnError::ShapeMismatch { .. })
        ));
        let bad = s.replace("\"beta2\":0.999", "\"beta2\":1.5");
        let bad: Adam = serde_json::from_str(&bad).unwrap();
        assert!(bad.validate(2).is_err());
    }
}
