//! The following guide: an auxiliary supervised loss that teaches the rear vehicle of a
//! shared approach lane to stay able to stop behind the one ahead.
//!
//! Why: with the paper's settings the policy learns, early, to run the right-turner of an
//! entrance at full throttle. When it is the *rear* vehicle of its lane and the front one
//! yields, it rear-ends it. Under that policy such states are doomed whatever one step's
//! action is: the critic values them as a collision, the advantage is flat, and Gaussian
//! exploration (white or correlated) never shows that braking for a second would save the
//! episode. The plateau at 72-86% validation-set success is made of these collisions
//! (policies/README.md).
//!
//! The guide is a rule on the observation alone (the 16 numbers the policy sees), so the
//! network can represent it exactly: for each entrance, if the rear vehicle could not stop
//! behind the front one should that one brake fully now (one step of reaction during which
//! the rear one may still accelerate fully, then both braking at the limit, a small
//! margin: the responsibility-sensitive-safety distance), the rear vehicle's target is full
//! braking. Every iteration the policy's means are regressed towards these targets on
//! the iteration's real states where the rule fires; other outputs are left free. The
//! reward and the PPO and MA-PPO updates are unchanged; once the policy follows safely the
//! rule stops firing and the loss is zero.

use crate::control::policy::observation::LEFT_D_M;
use crate::control::policy::{ACTION_DIM, OBS_DIM};
use crate::nn::{clip_global_norm, Adam, ForwardCache, Mlp, MlpGrads};
use crate::scenario::params::{ACCEL_MAX_MPS2, DT_S, SLOT_COUNT, SPEED_MAX_MPS, VEHICLE_LENGTH_M};
use crate::scenario::SLOT_ROUTES;
use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// Slots sharing an approach lane: the two vehicles of each entrance (slot order DR, DL,
/// RU, RL, LD, LU, UL, UD).
pub const LANE_PAIRS: [(usize, usize); 4] = [(0, 1), (2, 3), (4, 5), (6, 7)];

/// Extra clearance kept by the rule beyond the stopping distances (m).
pub const FOLLOW_MARGIN_M: f64 = 0.5;

/// How far into the box (m past the box entry) the front vehicle's rear bumper may be for
/// the two to still count as sharing a lane: the routes of an entrance part at the box
/// entry, but their bodies can touch for the first metres of the box.
pub const SHARED_INTO_BOX_M: f64 = 6.0;

/// Arc length of a slot's vehicle from the observation, `None` for a departed slot.
fn slot_s_m(obs_raw: &[f32], slot: usize) -> Option<f64> {
    let d = f64::from(obs_raw[2 * slot]);
    (d > f64::from(LEFT_D_M) + 1e-3).then(|| SLOT_ROUTES[slot].centre_s_m() - d)
}

/// Marks in `brake` (one flag per slot) the rear vehicles that the rule says must brake;
/// returns whether any did. `obs_raw` is one raw observation (`OBS_DIM` numbers).
pub fn rear_vehicles_to_brake(obs_raw: &[f32], brake: &mut [bool; ACTION_DIM]) -> bool {
    debug_assert_eq!(obs_raw.len(), OBS_DIM);
    *brake = [false; ACTION_DIM];
    let mut any = false;
    for &(a, b) in &LANE_PAIRS {
        let (Some(sa), Some(sb)) = (slot_s_m(obs_raw, a), slot_s_m(obs_raw, b)) else {
            continue;
        };
        let (front, rear, s_front, s_rear) = if sa >= sb {
            (a, b, sa, sb)
        } else {
            (b, a, sb, sa)
        };
        let front_rear_bumper = s_front - VEHICLE_LENGTH_M / 2.0;
        if front_rear_bumper > SLOT_ROUTES[front].box_entry_s_m() + SHARED_INTO_BOX_M {
            continue;
        }
        let gap_m = s_front - s_rear - VEHICLE_LENGTH_M;
        let v_rear = f64::from(obs_raw[2 * rear + 1]).max(0.0);
        let v_front = f64::from(obs_raw[2 * front + 1]).max(0.0);
        // The rear vehicle may still accelerate fully during the step before it reacts.
        let v_react = (v_rear + ACCEL_MAX_MPS2 * DT_S).min(SPEED_MAX_MPS);
        let stop_rear =
            (v_rear + v_react) / 2.0 * DT_S + v_react * v_react / (2.0 * ACCEL_MAX_MPS2);
        let stop_front = v_front * v_front / (2.0 * ACCEL_MAX_MPS2);
        if gap_m - FOLLOW_MARGIN_M < stop_rear - stop_front {
            brake[rear] = true;
            any = true;
        }
    }
    any
}

/// Gradient of the guide loss with respect to the policy's outputs for one sample: for
/// each flagged slot, `mean - (-a_max)` unless the mean already brakes at least fully
/// (the vehicle clips the command, so any mean at or below the limit is right). Writes
/// `2 * ACTION_DIM` numbers (the log-std half is zero) and returns the sample's loss
/// `0.5 * sum(err^2)`.
pub fn guide_grad(outputs: &[f32], brake: &[bool; ACTION_DIM], grad: &mut [f32]) -> f32 {
    let limit = -(ACCEL_MAX_MPS2 as f32);
    let mut loss = 0.0;
    for g in grad.iter_mut() {
        *g = 0.0;
    }
    for j in 0..SLOT_COUNT {
        if brake[j] && outputs[j] > limit {
            let err = outputs[j] - limit;
            grad[j] = err;
            loss += 0.5 * err * err;
        }
    }
    loss
}

/// What one guide update did.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GuideStats {
    /// Real states of the iteration where the rule fired.
    pub states: usize,
    /// Rear vehicles flagged over those states.
    pub flagged: usize,
    /// Mean guide loss per state before the update (m^2/s^4).
    pub loss: f32,
}

impl GuideStats {
    /// Adds another update's figures (the loss stays a mean per state).
    pub fn absorb(&mut self, other: GuideStats) {
        let states = self.states + other.states;
        if states > 0 {
            self.loss =
                (self.loss * self.states as f32 + other.loss * other.states as f32) / states as f32;
        }
        self.states = states;
        self.flagged += other.flagged;
    }
}

/// The guide update: one pass of shuffled minibatches over the states where the rule fires,
/// each an Adam step on the policy of `coef * mean(0.5 * err^2)` after gradient-norm
/// clipping. `obs_raw` and `obs_norm` hold the same states (`OBS_DIM` numbers each).
#[allow(clippy::too_many_arguments)]
pub fn guide_update(
    policy: &mut Mlp,
    adam: &mut Adam,
    obs_raw: &[f32],
    obs_norm: &[f32],
    coef: f32,
    minibatch: usize,
    lr: f32,
    max_grad_norm: f32,
    rng: &mut ChaCha8Rng,
) -> GuideStats {
    // (row, flags) of every state where the rule fires.
    let mut fired = Vec::new();
    let mut brake = [false; ACTION_DIM];
    for (k, o) in obs_raw.chunks_exact(OBS_DIM).enumerate() {
        if rear_vehicles_to_brake(o, &mut brake) {
            fired.push((k, brake));
        }
    }
    let mut stats = GuideStats {
        states: fired.len(),
        flagged: fired.iter().flat_map(|(_, f)| f).filter(|&&b| b).count(),
        loss: 0.0,
    };
    if fired.is_empty() || coef <= 0.0 {
        return stats;
    }
    fired.shuffle(rng);
    let mut cache = ForwardCache::new();
    let mut grads = MlpGrads::new(policy);
    let mut loss_sum = 0.0f64;
    let mut row_out = [0.0f32; 2 * ACTION_DIM];
    let mut row_grad = [0.0f32; 2 * ACTION_DIM];
    for batch in fired.chunks(minibatch.max(1)) {
        let n = batch.len();
        let mut x = DMatrix::zeros(n, OBS_DIM);
        for (r, (row, _)) in batch.iter().enumerate() {
            let at = row * OBS_DIM;
            for j in 0..OBS_DIM {
                x[(r, j)] = obs_norm[at + j];
            }
        }
        let mut g_out = DMatrix::zeros(n, 2 * ACTION_DIM);
        let scale = coef / n as f32;
        let out = policy.forward(&x, &mut cache);
        for (r, (_, flags)) in batch.iter().enumerate() {
            for (c, v) in row_out.iter_mut().enumerate() {
                *v = out[(r, c)];
            }
            loss_sum += f64::from(guide_grad(&row_out, flags, &mut row_grad));
            for (c, g) in row_grad.iter().enumerate() {
                g_out[(r, c)] = g * scale;
            }
        }
        step_on_output_grad(
            policy,
            adam,
            &mut cache,
            &g_out,
            &mut grads,
            lr,
            max_grad_norm,
        );
    }
    stats.loss = (loss_sum / fired.len() as f64) as f32;
    stats
}

/// One Adam step of an auxiliary regression, shared by the following and yield guides:
/// back-propagates `g_out` (the loss gradient with respect to the outputs of the forward
/// pass held in `cache`), skips the step if a gradient is not finite, clips the gradient
/// norm to `max_grad_norm` and applies it with learning rate `lr`.
pub fn step_on_output_grad(
    policy: &mut Mlp,
    adam: &mut Adam,
    cache: &mut ForwardCache,
    g_out: &DMatrix<f32>,
    grads: &mut MlpGrads,
    lr: f32,
    max_grad_norm: f32,
) {
    grads.zero();
    policy.backward(cache, g_out, grads);
    if !grads.as_slice().iter().all(|g| g.is_finite()) {
        return;
    }
    clip_global_norm(&mut [grads.as_mut_slice()], max_grad_norm);
    adam.step_mlp(policy, grads, lr);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::policy::observation::{clear_slots, write_slot};

    fn obs_with(pairs: &[(usize, f64, f64)]) -> [f32; OBS_DIM] {
        let mut o = [0.0f32; OBS_DIM];
        clear_slots(&mut o);
        for &(slot, s, v) in pairs {
            write_slot(&mut o, slot, SLOT_ROUTES[slot], s, v);
        }
        o
    }

    #[test]
    fn a_fast_rear_vehicle_close_behind_must_brake() {
        let mut brake = [false; ACTION_DIM];
        // LD (slot 4) 8 m behind LU (slot 5): bumper gap 3.3 m, LD at 10 m/s, LU at 5 m/s.
        let o = obs_with(&[(4, 30.0, 10.0), (5, 38.0, 5.0)]);
        assert!(rear_vehicles_to_brake(&o, &mut brake));
        assert_eq!(
            brake,
            [false, false, false, false, true, false, false, false]
        );
        // The same gap at equal speeds is safe.
        let o = obs_with(&[(4, 30.0, 5.0), (5, 38.0, 5.0)]);
        assert!(!rear_vehicles_to_brake(&o, &mut brake));
        // The order decides who is rear: LU behind LD.
        let o = obs_with(&[(4, 38.0, 5.0), (5, 30.0, 10.0)]);
        assert!(rear_vehicles_to_brake(&o, &mut brake));
        assert!(brake[5] && !brake[4]);
    }

    #[test]
    fn departed_or_far_into_the_box_does_not_count() {
        let mut brake = [false; ACTION_DIM];
        let o = obs_with(&[(4, 30.0, 10.0)]);
        assert!(!rear_vehicles_to_brake(&o, &mut brake));
        // Front vehicle's rear bumper 8 m into the box: the lanes have parted.
        let o = obs_with(&[(2, 45.0, 10.0), (3, 44.0 + 8.0 + 2.35, 1.0)]);
        assert!(!rear_vehicles_to_brake(&o, &mut brake));
    }

    #[test]
    fn gradient_pulls_flagged_means_to_full_braking_only() {
        let mut brake = [false; ACTION_DIM];
        brake[1] = true;
        brake[2] = true;
        let mut out = [0.0f32; 2 * ACTION_DIM];
        out[0] = 3.0;
        out[1] = 2.0;
        out[2] = -7.0;
        let mut g = [1.0f32; 2 * ACTION_DIM];
        let loss = guide_grad(&out, &brake, &mut g);
        assert_eq!(g[1], 7.0);
        assert_eq!(loss, 24.5);
        assert!(g.iter().enumerate().all(|(j, &x)| j == 1 || x == 0.0));
    }

    #[test]
    fn the_update_moves_flagged_means_towards_braking() {
        use crate::nn::AdamConfig;
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut policy = Mlp::new_orthogonal(&[OBS_DIM, 32, 32, 2 * ACTION_DIM], 0.01, &mut rng)
            .expect("valid sizes");
        let mut adam = Adam::for_mlp(&policy, AdamConfig::default());
        let raw = obs_with(&[(4, 30.0, 10.0), (5, 38.0, 5.0)]);
        let norm: Vec<f32> = raw.iter().map(|x| x / 10.0).collect();
        let mean_of_ld = |p: &Mlp| {
            let mut scratch = p.inference_scratch();
            let mut out = [0.0f32; 2 * ACTION_DIM];
            p.forward_one(&norm, &mut scratch, &mut out);
            out[4]
        };
        let before = mean_of_ld(&policy);
        let mut last = GuideStats::default();
        for _ in 0..200 {
            last = guide_update(
                &mut policy,
                &mut adam,
                &raw,
                &norm,
                1.0,
                64,
                1e-3,
                0.5,
                &mut rng,
            );
        }
        assert_eq!((last.states, last.flagged), (1, 1));
        assert!(
            before > -1.0 && mean_of_ld(&policy) < -4.5,
            "{before} -> {}",
            mean_of_ld(&policy)
        );
    }
}
