//! The `policy` controller: a trained network (MA-PPO or PPO) deciding all eight
//! accelerations from the paper's 16-number observation, acting on its mean action.
//!
//! Scenes are mapped to the eight slots by route. A scene is servable only when every vehicle
//! follows a slot route and no slot route has two vehicles; otherwise `decide` returns
//! [`ControlError::CannotServe`] (the caller falls back to another controller). Slots without
//! a vehicle get the "left" marker, as during training. `decide` does not allocate.

pub mod file;
pub mod guard;
pub mod observation;
pub mod set;

pub use file::{
    EvalFigures, NetworkInfo, ObservationLayout, PolicyFile, PolicyFileError, Provenance,
    POLICY_FORMAT, POLICY_FORMAT_VERSION, POLICY_SIZES, VALUE_SIZES,
};
pub use observation::{encode_vehicles, slot_of_route, ACTION_DIM, OBS_DIM};

use super::{ControlError, Controller, DecisionInfo, Scene};
use crate::nn::{gaussian, InferenceScratch, Mlp, Normalizer};
use crate::scenario::WorldParams;
use std::path::Path;

/// A loaded policy ready for real-time use.
#[derive(Debug, Clone)]
pub struct PolicyController {
    policy: Mlp,
    normalizer: Normalizer,
    scratch: InferenceScratch,
    obs: [f32; OBS_DIM],
    obs_norm: [f32; OBS_DIM],
    outputs: [f32; 2 * ACTION_DIM],
    /// Per scene vehicle, its slot, or `None` for a vehicle past its exit.
    slot_of_vehicle: Vec<Option<usize>>,
}

impl PolicyController {
    /// Builds the controller from a network and its (frozen) observation normaliser.
    /// Panics if the sizes are not the policy's (use [`PolicyController::load`] for files).
    pub fn new(policy: Mlp, mut normalizer: Normalizer) -> Self {
        assert_eq!(policy.sizes(), POLICY_SIZES, "policy network sizes");
        assert_eq!(normalizer.dim(), OBS_DIM, "normaliser width");
        normalizer.freeze();
        let scratch = policy.inference_scratch();
        Self {
            policy,
            normalizer,
            scratch,
            obs: [0.0; OBS_DIM],
            obs_norm: [0.0; OBS_DIM],
            outputs: [0.0; 2 * ACTION_DIM],
            slot_of_vehicle: Vec::with_capacity(crate::scenario::params::MAX_VEHICLES),
        }
    }

    /// Loads a policy file checked against the running scenario.
    pub fn load(path: &Path, world: &WorldParams) -> Result<Self, PolicyFileError> {
        let file = PolicyFile::load(path, world)?;
        Ok(Self::from_file(file))
    }

    /// The controller of an already checked file.
    pub fn from_file(file: PolicyFile) -> Self {
        Self::new(file.policy, file.obs_normalizer)
    }

    /// Mean action of the policy for a raw observation (used by the trainer's evaluation).
    pub fn mean_action(&mut self, obs: &[f32; OBS_DIM], actions: &mut [f32; ACTION_DIM]) {
        self.normalizer.normalize_one(obs, &mut self.obs_norm);
        self.policy
            .forward_one(&self.obs_norm, &mut self.scratch, &mut self.outputs);
        gaussian::mean_action(&self.outputs, actions);
    }
}

impl Controller for PolicyController {
    fn name(&self) -> &str {
        "policy"
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        crate::control::following::check_command_slots(scene, accel_mps2)?;
        guard::check_trained_envelope(scene.vehicles)?;
        observation::clear_slots(&mut self.obs);
        self.slot_of_vehicle.clear();
        let mut used = 0u32;
        for v in scene.vehicles {
            if guard::is_past_exit(v) {
                self.slot_of_vehicle.push(None);
                continue;
            }
            let Some(slot) = slot_of_route(v.route) else {
                return Err(ControlError::CannotServe(format!(
                    "route {} is not one of the policy's eight slot routes",
                    v.route.name()
                )));
            };
            if used & (1 << slot) != 0 {
                return Err(ControlError::CannotServe(format!(
                    "two vehicles on route {} (the policy has one slot per route)",
                    v.route.name()
                )));
            }
            used |= 1 << slot;
            if !(v.s_m.is_finite() && v.speed_mps.is_finite()) {
                return Err(ControlError::CannotServe(format!(
                    "vehicle {} has a non-finite state",
                    v.key
                )));
            }
            observation::write_slot(&mut self.obs, slot, v.route, v.s_m, v.speed_mps);
            // At most one vehicle per slot (checked above), so at most eight entries; the
            // buffer keeps its capacity across calls (no allocation after the first).
            self.slot_of_vehicle.push(Some(slot));
        }
        let mut actions = [0.0f32; ACTION_DIM];
        let obs = self.obs;
        self.mean_action(&obs, &mut actions);
        for (a, &slot) in accel_mps2.iter_mut().zip(&self.slot_of_vehicle) {
            *a = slot.map_or(0.0, |slot| f64::from(actions[slot]));
        }
        Ok(DecisionInfo::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SceneVehicle;
    use crate::scenario::Route;
    use rand::SeedableRng;

    fn controller() -> PolicyController {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let net = Mlp::new_orthogonal(&POLICY_SIZES, 1.0, &mut rng).unwrap();
        PolicyController::new(net, Normalizer::new(OBS_DIM))
    }

    fn veh(key: usize, route: Route) -> SceneVehicle {
        SceneVehicle {
            key,
            route,
            s_m: 30.0,
            speed_mps: 5.0,
        }
    }

    #[test]
    fn refuses_non_slot_scenes() {
        let mut c = controller();
        let mut out = [0.0; 2];
        let bad_route = [veh(0, Route::DR), veh(1, Route::DU)];
        let r = c.decide(
            &Scene {
                vehicles: &bad_route,
                cycle: 0,
            },
            &mut out,
        );
        assert!(matches!(r, Err(ControlError::CannotServe(m)) if m.contains("DU")));
        let twice = [veh(0, Route::DR), veh(1, Route::DR)];
        let r = c.decide(
            &Scene {
                vehicles: &twice,
                cycle: 0,
            },
            &mut out,
        );
        assert!(matches!(r, Err(ControlError::CannotServe(m)) if m.contains("two vehicles")));
    }

    #[test]
    fn acts_per_slot_in_scene_order() {
        let mut c = controller();
        // The same two vehicles listed in two orders get the same per-route commands.
        let a = [veh(0, Route::UD), veh(1, Route::DL)];
        let b = [veh(1, Route::DL), veh(0, Route::UD)];
        let (mut oa, mut ob) = ([0.0; 2], [0.0; 2]);
        c.decide(
            &Scene {
                vehicles: &a,
                cycle: 0,
            },
            &mut oa,
        )
        .unwrap();
        c.decide(
            &Scene {
                vehicles: &b,
                cycle: 0,
            },
            &mut ob,
        )
        .unwrap();
        assert_eq!(oa[0], ob[1]);
        assert_eq!(oa[1], ob[0]);
        assert!(oa[0] != oa[1]);
    }

    #[test]
    fn a_cloned_controller_decides_like_the_original() {
        let mut c = controller();
        let mut d = c.clone();
        let scene = [veh(0, Route::UD), veh(1, Route::DL)];
        let sc = Scene {
            vehicles: &scene,
            cycle: 0,
        };
        let (mut oc, mut od) = ([f64::NAN; 2], [f64::NAN; 2]);
        c.decide(&sc, &mut oc).unwrap();
        d.decide(&sc, &mut od).unwrap();
        assert!(oc.iter().all(|a| a.is_finite()));
        assert_eq!(oc, od);
    }
}
