//! The set policy as a [`Controller`]: features of the scene, one batched forward pass, the
//! mean command of each vehicle. Serves any scene; buffers are kept between cycles.

use super::{SetFeatures, SetPolicy};
use crate::control::supervisor::{SupervisorConfig, SupervisorError};
use crate::control::{ControlError, Controller, DecisionInfo, Scene};
use crate::nn::SetScratch;
use crate::scenario::params::ACCEL_MAX_MPS2;
use nalgebra::DMatrix;

/// The real-time set-policy controller (`--controller policy` with a set policy file).
#[derive(Debug, Clone)]
pub struct SetPolicyController {
    policy: SetPolicy,
    buffers: Buffers,
    /// Commands above this (m/s^2) are raised to full acceleration (`None`: as they are).
    full_above_mps2: Option<f64>,
}

/// What a decision reuses from one cycle to the next.
#[derive(Debug, Clone, Default)]
struct Buffers {
    features: SetFeatures,
    scratch: SetScratch,
    raw: Option<DMatrix<f32>>,
    commands: Vec<f32>,
}

impl SetPolicyController {
    /// The controller of a (validated) policy. A policy with the list input keeps the
    /// list of a supervisor at the default settings (the paper's noise);
    /// [`SetPolicyController::with_supervisor_config`] sets others.
    pub fn new(policy: SetPolicy) -> Self {
        let mut buffers = Buffers::default();
        if policy.list_input {
            if let Err(e) = buffers.features.keep_list(SupervisorConfig::default()) {
                // The default bound is sound (the supervisor's tests), so this is not reached.
                tracing::error!("the list input is off: {e}");
            }
        }
        Self {
            policy,
            buffers,
            full_above_mps2: None,
        }
    }

    /// The list input follows a supervisor under `config` (that of the supervisor the
    /// controller runs behind, or would). Nothing changes for a policy without it.
    pub fn with_supervisor_config(
        mut self,
        config: SupervisorConfig,
    ) -> Result<Self, SupervisorError> {
        if self.policy.list_input {
            self.buffers.features.keep_list(config)?;
        }
        Ok(self)
    }

    /// The same controller, but every command above `threshold_mps2` becomes full
    /// acceleration: a teacher for cloning (`train --bc-teacher-full-above`), since the
    /// network's mean commands accelerate more gently than would pass vehicles soonest.
    pub fn with_full_acceleration_above(mut self, threshold_mps2: f64) -> Self {
        self.full_above_mps2 = Some(threshold_mps2);
        self
    }

    /// The policy it runs.
    pub fn policy(&self) -> &SetPolicy {
        &self.policy
    }
}

impl Controller for SetPolicyController {
    fn name(&self) -> &str {
        "policy"
    }

    /// A learned policy may hold vehicles standing in the box (the box-stall rule's case).
    fn may_stall_in_box(&self) -> bool {
        true
    }

    fn reset(&mut self) {
        self.buffers.features.reset();
    }

    fn observe_priority_list(&mut self, keys: &[usize]) {
        // Read only when the list is kept, that is with the list input.
        self.buffers.features.supply_list(keys);
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        if accel_mps2.len() != scene.vehicles.len() {
            return Err(ControlError::Failed(format!(
                "{} commands requested for {} vehicles",
                accel_mps2.len(),
                scene.vehicles.len()
            )));
        }
        if let Some(v) = scene
            .vehicles
            .iter()
            .find(|v| !(v.s_m.is_finite() && v.speed_mps.is_finite()))
        {
            return Err(ControlError::CannotServe(format!(
                "vehicle {} has a non-finite state",
                v.key
            )));
        }
        let b = &mut self.buffers;
        if scene.vehicles.is_empty() {
            b.features.follow(scene.vehicles, accel_mps2);
            return Ok(DecisionInfo::default());
        }
        b.features.build(scene.vehicles, scene.cycle);
        let raw = b.raw.get_or_insert_with(|| DMatrix::zeros(0, 0));
        self.policy
            .mean_commands(&b.features, &mut b.scratch, raw, &mut b.commands);
        let full_above = self.full_above_mps2.unwrap_or(f64::INFINITY);
        let commands = b.commands.iter().map(|&c| {
            let c = f64::from(c);
            if c > full_above {
                ACCEL_MAX_MPS2
            } else {
                c
            }
        });
        accel_mps2
            .iter_mut()
            .zip(commands)
            .for_each(|(a, c)| *a = c);
        b.features.follow(scene.vehicles, accel_mps2);
        Ok(DecisionInfo::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SceneVehicle;
    use crate::scenario::Route;
    use rand::seq::SliceRandom;
    use rand::SeedableRng;

    /// A policy with visible outputs (the shipped init makes the means tiny).
    fn controller() -> SetPolicyController {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut policy = SetPolicy::new(0.0, &mut rng).expect("policy");
        let sizes = policy.net.sizes();
        policy.net = crate::nn::SetNet::new(sizes, 1.0, &mut rng).expect("net");
        SetPolicyController::new(policy)
    }

    fn scene(seed: u64, n: usize) -> Vec<SceneVehicle> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|k| SceneVehicle {
                key: 100 + k,
                route: Route::ALL[rand::Rng::random_range(&mut rng, 0..12)],
                s_m: rand::Rng::random_range(&mut rng, 0.0..70.0),
                speed_mps: rand::Rng::random_range(&mut rng, 0.0..10.0),
            })
            .collect()
    }

    /// Raised above the threshold to full acceleration, every other command as it was.
    #[test]
    fn commands_above_the_threshold_become_full_acceleration() {
        let vehicles = scene(9, 20);
        let view = Scene {
            vehicles: &vehicles,
            cycle: 0,
        };
        let (mut plain, mut raised) = (vec![0.0; 20], vec![0.0; 20]);
        controller().decide(&view, &mut plain).expect("decides");
        controller()
            .with_full_acceleration_above(0.5)
            .decide(&view, &mut raised)
            .expect("decides");
        assert!(plain.iter().any(|&a| a > 0.5 && a < ACCEL_MAX_MPS2));
        assert!(plain.iter().any(|&a| a <= 0.5));
        for (&p, &r) in plain.iter().zip(&raised) {
            assert_eq!(r, if p > 0.5 { ACCEL_MAX_MPS2 } else { p });
        }
    }

    /// Behind a supervisor, the list the supervisor supplies and the list the shadow keeps
    /// give the same commands, bit for bit; and the list changes them.
    #[test]
    fn a_supplied_list_gives_the_commands_of_the_shadows_list() {
        use crate::control::supervisor::{Supervised, Supervisor};
        use crate::eval::traffic::scene_of;
        use crate::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
        let mut policy = controller().policy().clone();
        policy.list_input = true;
        let config = SupervisorConfig::default();
        let mut supplied =
            Supervised::new(Box::new(SetPolicyController::new(policy.clone())), config)
                .expect("sound");
        let mut shadowed = SetPolicyController::new(policy.clone());
        let mut supervisor = Supervisor::new(config).expect("sound");
        let mut unlisted_supervisor = Supervisor::new(config).expect("sound");
        let mut unlisted = SetPolicyController::new(SetPolicy {
            list_input: false,
            ..policy
        });
        let demand = Demand::new(3600.0).expect("flow");
        let mut sim = TrafficSim::new(TrafficConfig::new(demand, 5));
        let (mut scene, mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut differs = 0;
        for _ in 0..400 {
            scene_of(sim.vehicles(), &mut scene);
            let view = Scene {
                vehicles: &scene,
                cycle: sim.step_index(),
            };
            for v in [&mut a, &mut b, &mut c] {
                v.clear();
                v.resize(scene.len(), 0.0);
            }
            supplied.decide(&view, &mut a).expect("decides");
            shadowed.decide(&view, &mut b).expect("decides");
            supervisor.supervise(&scene, &mut b);
            unlisted.decide(&view, &mut c).expect("decides");
            unlisted_supervisor.supervise(&scene, &mut c);
            assert_same_bits(&a, &b);
            differs += usize::from(a.iter().zip(&c).any(|(x, y)| (x - y).abs() > 1e-6));
            sim.step(&a);
        }
        assert!(differs > 0, "the list input changed no command");
    }

    fn assert_same_bits(a: &[f64], b: &[f64]) {
        for (x, y) in a.iter().zip(b) {
            assert_eq!(x.to_bits(), y.to_bits(), "{x} against {y}");
        }
    }

    #[test]
    fn same_scene_in_any_order_gives_the_same_commands() {
        let mut c = controller();
        for seed in 0..20 {
            let a = scene(seed, 3 + seed as usize);
            let mut out_a = vec![0.0; a.len()];
            c.decide(
                &Scene {
                    vehicles: &a,
                    cycle: 0,
                },
                &mut out_a,
            )
            .expect("serves");
            let mut b = a.clone();
            b.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed + 99));
            let mut out_b = vec![0.0; b.len()];
            c.decide(
                &Scene {
                    vehicles: &b,
                    cycle: 0,
                },
                &mut out_b,
            )
            .expect("serves");
            for (i, v) in b.iter().enumerate() {
                let j = a
                    .iter()
                    .position(|w| w.key == v.key)
                    .expect("same vehicles");
                assert!(
                    (out_b[i] - out_a[j]).abs() < 1e-4,
                    "seed {seed}: vehicle {} gets {} and {}",
                    v.key,
                    out_b[i],
                    out_a[j]
                );
            }
            // Not a constant: commands differ between vehicles.
            assert!(out_a.iter().any(|&x| (x - out_a[0]).abs() > 1e-3));
        }
    }

    #[test]
    fn serves_any_scene_and_refuses_non_finite_states() {
        let mut c = controller();
        let many = scene(7, 40);
        let mut out = vec![f64::NAN; many.len()];
        c.decide(
            &Scene {
                vehicles: &many,
                cycle: 0,
            },
            &mut out,
        )
        .expect("40 vehicles");
        assert!(out.iter().all(|a| a.is_finite()));
        let mut bad = scene(8, 3);
        bad[1].speed_mps = f64::NAN;
        let mut out = vec![0.0; 3];
        let r = c.decide(
            &Scene {
                vehicles: &bad,
                cycle: 0,
            },
            &mut out,
        );
        assert!(matches!(r, Err(ControlError::CannotServe(_))));
        let r = c.decide(
            &Scene {
                vehicles: &many,
                cycle: 0,
            },
            &mut out,
        );
        assert!(matches!(r, Err(ControlError::Failed(_))));
    }
}
