//! `cruise`: every vehicle accelerates to 10 m/s and holds it, with no coordination at all.
//! Shows what coordination buys: it is as fast as the free-flow bound when nobody meets,
//! and collides whenever two vehicles reach a conflict together.

use super::{ControlError, Controller, DecisionInfo, Scene};
use crate::scenario::params::ACCEL_MAX_MPS2;

/// The uncoordinated full-speed controller.
#[derive(Debug, Default, Clone)]
pub struct Cruise;

impl Controller for Cruise {
    fn name(&self) -> &str {
        "cruise"
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        crate::control::following::check_command_slots(scene, accel_mps2)?;
        // Full acceleration; the vehicles' speed limit turns it into holding 10 m/s.
        accel_mps2.iter_mut().for_each(|a| *a = ACCEL_MAX_MPS2);
        Ok(DecisionInfo::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SceneVehicle;
    use crate::scenario::Route;

    #[test]
    fn everyone_gets_full_acceleration() {
        let v = [
            SceneVehicle {
                key: 0,
                route: Route::DU,
                s_m: 10.0,
                speed_mps: 3.0,
            },
            SceneVehicle {
                key: 4,
                route: Route::LR,
                s_m: 20.0,
                speed_mps: 10.0,
            },
        ];
        let mut out = [0.0; 2];
        Cruise
            .decide(
                &Scene {
                    vehicles: &v,
                    cycle: 0,
                },
                &mut out,
            )
            .unwrap();
        assert_eq!(out, [ACCEL_MAX_MPS2; 2]);
        assert!(Cruise
            .decide(
                &Scene {
                    vehicles: &v,
                    cycle: 0
                },
                &mut [0.0]
            )
            .is_err());
    }
}
