//! A controller behind the supervisor: `supervised:NAME`. The wrapped controller decides,
//! then the supervisor replaces what it must; same code offline and in the coordinator.

use super::counts::Interventions;
use super::{Supervisor, SupervisorConfig, SupervisorError};
use crate::control::{ControlError, Controller, DecisionInfo, Scene};

/// `inner` supervised.
pub struct Supervised {
    inner: Box<dyn Controller>,
    supervisor: Supervisor,
    name: String,
}

impl Supervised {
    /// Wraps `inner`; known as `supervised:` followed by its name.
    pub fn new(
        inner: Box<dyn Controller>,
        config: SupervisorConfig,
    ) -> Result<Self, SupervisorError> {
        let name = format!("supervised:{}", inner.name());
        Ok(Self {
            inner,
            supervisor: Supervisor::new(config)?,
            name,
        })
    }

    /// Intervention counts since the last reset.
    pub fn interventions(&self) -> &Interventions {
        self.supervisor.interventions()
    }
}

impl Controller for Supervised {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.supervisor.reset();
    }

    fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
    ) -> Result<DecisionInfo, ControlError> {
        self.inner
            .observe_priority_list(self.supervisor.priority_keys());
        let info = self.inner.decide(scene, accel_mps2)?;
        self.supervisor
            .set_decider_may_stall(self.inner.may_stall_in_box());
        self.supervisor.supervise(scene.vehicles, accel_mps2);
        Ok(info)
    }
}
