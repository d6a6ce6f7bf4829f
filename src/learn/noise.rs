//! Exploration noise for the Gaussian policy: standard normal at every step, optionally
//! correlated from one step to the next (a first-order autoregressive process), so that a
//! rollout can explore a sustained deviation such as braking for a second.
//!
//! `z_t = rho z_(t-1) + sqrt(1 - rho^2) e_t` with `e_t` standard normal keeps every `z_t`
//! standard normal; the action is `mean + std * z_t` and its log-probability is the policy's
//! own. `rho = 0` is white noise (the paper's).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Fills `z` with fresh standard normal draws (the first step of a rollout).
pub fn draw_fresh(z: &mut [f32], rng: &mut impl Rng) {
    for v in z.iter_mut() {
        *v = StandardNormal.sample(rng);
    }
}

/// Advances `z` by one step of the correlated process with correlation `rho` in [0, 1).
pub fn advance(z: &mut [f32], rho: f32, rng: &mut impl Rng) {
    if rho == 0.0 {
        draw_fresh(z, rng);
        return;
    }
    let fresh = (1.0 - rho * rho).max(0.0).sqrt();
    for v in z.iter_mut() {
        let e: f32 = StandardNormal.sample(rng);
        *v = rho * *v + fresh * e;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn correlated_noise_keeps_unit_variance_and_the_asked_correlation() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let rho = 0.9f32;
        let mut z = [0.0f32; 1];
        draw_fresh(&mut z, &mut rng);
        let (mut sum2, mut lag, n) = (0.0f64, 0.0f64, 200_000);
        for _ in 0..n {
            let prev = z[0];
            advance(&mut z, rho, &mut rng);
            sum2 += f64::from(z[0]).powi(2);
            lag += f64::from(z[0] * prev);
        }
        let var = sum2 / f64::from(n);
        let corr = lag / f64::from(n) / var;
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        assert!((corr - 0.9).abs() < 0.01, "lag-1 correlation {corr}");
    }

    #[test]
    fn zero_correlation_is_white_noise_from_the_same_stream() {
        let mut a = ChaCha8Rng::seed_from_u64(5);
        let mut b = ChaCha8Rng::seed_from_u64(5);
        let mut z = [7.0f32; 4];
        let mut w = [0.0f32; 4];
        advance(&mut z, 0.0, &mut a);
        draw_fresh(&mut w, &mut b);
        assert_eq!(z, w);
    }
}
