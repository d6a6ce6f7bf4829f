//! The fallback chain: the first controller that can serve the scene decides, and braking
//! is the built-in last resort.
//!
//! A chain is a list of links, tried in order every cycle. A link is skipped, and the reason
//! recorded, when its controller could not be built (for example a missing or corrupt
//! policy file), when it says it cannot serve the scene (the policy with two vehicles on one
//! slot route), when it fails, or when it overran its time budget (its commands are then
//! discarded). When every link was skipped the chain's own last resort decides: [`Brake`]
//! (every vehicle stops before the box, those inside clear it), which needs no model and
//! always serves; were even its commands unusable, every vehicle brakes at full rate. The
//! chain never hands out "keep your speed". Compute times of the links named `policy` and
//! `vics*` are reported separately, as the status message wants; they are read on the
//! [`Clock`] passed in.
//!
//! A chain may be supervised ([`FallbackChain::supervised`]): the safety supervisor
//! ([`super::supervision`]) then checks whatever the deciding link (or the last resort)
//! commanded, every cycle, and is reset with the links between episodes.

use std::fmt;
use std::time::Duration;

use super::clock::Clock;
use super::supervision::{CycleSupervisor, SupervisedCycle};
use crate::control::brake::Brake;
use crate::control::{ControlError, Controller, Scene};
use crate::scenario::params::ACCEL_MAX_MPS2;

/// Name of the built-in last resort (and of the controller that is it).
pub const LAST_RESORT: &str = "brake";

/// One link of the chain.
pub struct ChainLink {
    /// Name the link was asked for (`policy`, `vics`, `fcfs`, ...).
    pub name: String,
    /// The controller, or why it is unavailable.
    pub controller: Result<Box<dyn Controller>, String>,
    /// Longest compute time accepted from this link; beyond it the link counts as failed.
    pub budget: Option<Duration>,
}

/// Why a link did not decide.
#[derive(Debug, Clone, PartialEq)]
pub enum Skip {
    /// Its controller could not be built.
    Unavailable(String),
    /// It said it cannot serve the scene.
    CannotServe(String),
    /// It failed.
    Failed(String),
    /// It stopped on its own time budget (a budget-cut solve).
    BudgetExhausted {
        /// Compute time (s).
        compute_s: f64,
    },
    /// It returned after the link's time budget; its commands were discarded.
    OverBudget {
        /// Compute time (s).
        compute_s: f64,
        /// The link's budget (s).
        budget_s: f64,
    },
    /// It returned a non-finite command.
    NonFinite,
}

impl fmt::Display for Skip {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Skip::Unavailable(why) => write!(f, "unavailable: {why}"),
            Skip::CannotServe(why) => write!(f, "cannot serve: {why}"),
            Skip::Failed(why) => write!(f, "failed: {why}"),
            Skip::BudgetExhausted { compute_s } => {
                write!(f, "time budget exhausted after {:.2} ms", compute_s * 1e3)
            }
            Skip::OverBudget {
                compute_s,
                budget_s,
            } => write!(
                f,
                "over time budget: {:.2} ms > {:.2} ms",
                compute_s * 1e3,
                budget_s * 1e3
            ),
            Skip::NonFinite => f.write_str("non-finite command"),
        }
    }
}

/// A link that did not decide, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedLink {
    /// The link's name.
    pub link: String,
    /// Why.
    pub why: Skip,
}

/// Who decided a cycle.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decider {
    /// A link, by its controller's name.
    Link(String),
    /// The chain's built-in last resort ([`LAST_RESORT`]).
    LastResort,
}

/// What the chain decided in one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainDecision {
    /// Whose commands are used.
    pub decider: Decider,
    /// The links tried before, in order, and why each did not decide (empty when the first
    /// link decided).
    pub skipped: Vec<SkippedLink>,
    /// Compute time of the `policy` link (s), when it ran.
    pub policy_compute_s: Option<f64>,
    /// Compute time of a `vics*` link (s), when it ran.
    pub vics_compute_s: Option<f64>,
}

impl ChainDecision {
    /// The deciding controller's name as published (`policy`, `vics`, `fcfs`, `brake`).
    pub fn controller(&self) -> &str {
        match &self.decider {
            Decider::Link(name) => name,
            Decider::LastResort => LAST_RESORT,
        }
    }

    /// The skipped links as published in `fallback_reason`: `link: why`, `; `-separated
    /// (empty when the first link decided).
    pub fn fallback_reason(&self) -> String {
        self.skipped
            .iter()
            .map(|s| format!("{}: {}", s.link, s.why))
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// Some link stopped on, or overran, its time budget (its result depends on the host's
    /// speed, so a replay need not reproduce it).
    pub fn budget_cut(&self) -> bool {
        self.skipped.iter().any(|s| {
            matches!(
                s.why,
                Skip::BudgetExhausted { .. } | Skip::OverBudget { .. }
            )
        })
    }
}

/// The ordered list of controllers, ending in the built-in last resort.
pub struct FallbackChain {
    links: Vec<ChainLink>,
    last_resort: Brake,
    scratch: Vec<f64>,
    supervisor: Option<CycleSupervisor>,
    /// Whether the controller that decided the last cycle may hold vehicles in the box
    /// (told to the supervisor for its box-stall rule; the last resort does not).
    decider_may_stall: bool,
}

impl FallbackChain {
    /// A chain of these links, tried in order, then the last resort.
    pub fn new(links: Vec<ChainLink>) -> Self {
        Self {
            links,
            last_resort: Brake,
            scratch: Vec::new(),
            supervisor: None,
            decider_may_stall: false,
        }
    }

    /// This chain behind `supervisor`: see [`FallbackChain::supervise`].
    pub fn supervised(mut self, supervisor: CycleSupervisor) -> Self {
        self.supervisor = Some(supervisor);
        self
    }

    /// Whether a supervisor checks this chain's commands.
    pub fn is_supervised(&self) -> bool {
        self.supervisor.is_some()
    }

    /// The supervisor's pass over the commands just decided for `scene` (replaced in
    /// place), timed on `clock`; `None` when the chain is not supervised.
    pub fn supervise(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
        clock: &dyn Clock,
    ) -> Option<SupervisedCycle> {
        let may_stall = self.decider_may_stall;
        self.supervisor.as_mut().map(|s| {
            s.set_decider_may_stall(may_stall);
            s.supervise(scene, accel_mps2, clock)
        })
    }

    /// Names in order, the last resort last.
    pub fn names(&self) -> Vec<String> {
        self.links
            .iter()
            .map(|l| l.name.clone())
            .chain(std::iter::once(LAST_RESORT.to_string()))
            .collect()
    }

    /// Forgets every controller's per-episode state, and the supervisor's.
    pub fn reset(&mut self) {
        for link in &mut self.links {
            if let Ok(c) = link.controller.as_mut() {
                c.reset();
            }
        }
        if let Some(s) = self.supervisor.as_mut() {
            s.reset();
        }
    }

    /// Runs every controller once on `scene` and resets it, so lazily built tables (conflict
    /// stretches, solver set-up) are ready before the first real cycle.
    pub fn warm_up(&mut self, scene: &Scene<'_>) {
        let mut out = vec![0.0; scene.vehicles.len()];
        for link in &mut self.links {
            if let Ok(c) = link.controller.as_mut() {
                let _ = c.decide(scene, &mut out);
                c.reset();
            }
        }
    }

    /// Decides one command per scene vehicle into `accel_mps2`, compute times read on
    /// `clock`. Always decides: when no link does, the last resort does.
    pub fn decide(
        &mut self,
        scene: &Scene<'_>,
        accel_mps2: &mut [f64],
        clock: &dyn Clock,
    ) -> ChainDecision {
        let mut decision = ChainDecision {
            decider: Decider::LastResort,
            skipped: Vec::new(),
            policy_compute_s: None,
            vics_compute_s: None,
        };
        self.scratch.clear();
        self.scratch.resize(accel_mps2.len(), 0.0);
        for link in &mut self.links {
            let controller = match link.controller.as_mut() {
                Ok(c) => c,
                Err(why) => {
                    decision.skipped.push(SkippedLink {
                        link: link.name.clone(),
                        why: Skip::Unavailable(why.clone()),
                    });
                    continue;
                }
            };
            if let Some(s) = &self.supervisor {
                // The list the supervisor holds after the last cycle, for a policy that reads it.
                controller.observe_priority_list(s.priority_keys());
            }
            let name = controller.name().to_string();
            let started = clock.now();
            let result = controller.decide(scene, &mut self.scratch);
            let elapsed = clock.now().saturating_duration_since(started);
            let compute_s = elapsed.as_secs_f64();
            if name == "policy" {
                decision.policy_compute_s = Some(compute_s);
            } else if name.starts_with("vics") {
                decision.vics_compute_s = Some(compute_s);
            }
            let skip = match result {
                Err(ControlError::CannotServe(why)) => Some(Skip::CannotServe(why)),
                Err(ControlError::Failed(why)) => Some(Skip::Failed(why)),
                Ok(info) if info.budget_exhausted => Some(Skip::BudgetExhausted { compute_s }),
                Ok(_) => match link.budget {
                    Some(b) if elapsed > b => Some(Skip::OverBudget {
                        compute_s,
                        budget_s: b.as_secs_f64(),
                    }),
                    _ if !self.scratch.iter().all(|a| a.is_finite()) => Some(Skip::NonFinite),
                    _ => None,
                },
            };
            match skip {
                Some(why) => decision.skipped.push(SkippedLink {
                    link: link.name.clone(),
                    why,
                }),
                None => {
                    accel_mps2.copy_from_slice(&self.scratch);
                    self.decider_may_stall = controller.may_stall_in_box();
                    decision.decider = Decider::Link(name);
                    return decision;
                }
            }
        }
        self.decider_may_stall = false;
        self.last_resort_decide(scene, accel_mps2);
        decision
    }

    /// The last resort's commands; full braking for everyone should even they be unusable.
    fn last_resort_decide(&mut self, scene: &Scene<'_>, accel_mps2: &mut [f64]) {
        let usable = self.last_resort.decide(scene, accel_mps2).is_ok()
            && accel_mps2.iter().all(|a| a.is_finite());
        if !usable {
            accel_mps2.iter_mut().for_each(|a| *a = -ACCEL_MAX_MPS2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{DecisionInfo, SceneVehicle};
    use crate::ros::coordinator::clock::SystemClock;
    use crate::scenario::Route;

    /// Test controller: refuses scenes of more than `max` vehicles, optionally sleeps.
    struct Picky {
        name: &'static str,
        max: usize,
        sleep: Duration,
        accel: f64,
    }

    impl Controller for Picky {
        fn name(&self) -> &str {
            self.name
        }
        fn decide(
            &mut self,
            scene: &Scene<'_>,
            accel_mps2: &mut [f64],
        ) -> Result<DecisionInfo, ControlError> {
            std::thread::sleep(self.sleep);
            if scene.vehicles.len() > self.max {
                return Err(ControlError::CannotServe("too many".into()));
            }
            accel_mps2.iter_mut().for_each(|a| *a = self.accel);
            Ok(DecisionInfo::default())
        }
    }

    fn scene_of(n: usize) -> Vec<SceneVehicle> {
        (0..n)
            .map(|k| SceneVehicle {
                key: k,
                route: Route::DL,
                s_m: 10.0 + 8.0 * k as f64,
                speed_mps: 5.0,
            })
            .collect()
    }

    fn chain(vics_sleep: Duration, budget: Option<Duration>) -> FallbackChain {
        FallbackChain::new(vec![
            ChainLink {
                name: "policy".into(),
                controller: Ok(Box::new(Picky {
                    name: "policy",
                    max: 1,
                    sleep: Duration::ZERO,
                    accel: 1.0,
                })),
                budget: None,
            },
            ChainLink {
                name: "vics".into(),
                controller: Ok(Box::new(Picky {
                    name: "vics",
                    max: 99,
                    sleep: vics_sleep,
                    accel: 2.0,
                })),
                budget,
            },
        ])
    }

    #[test]
    fn first_servable_link_decides_and_reasons_are_kept() {
        let mut c = chain(Duration::ZERO, None);
        let one = scene_of(1);
        let mut a = vec![0.0; 1];
        let d = c.decide(
            &Scene {
                vehicles: &one,
                cycle: 0,
            },
            &mut a,
            &SystemClock,
        );
        assert_eq!(
            (d.controller(), d.fallback_reason().as_str()),
            ("policy", "")
        );
        assert_eq!(a, vec![1.0]);
        assert!(d.policy_compute_s.is_some() && d.vics_compute_s.is_none());

        let two = scene_of(2);
        let mut a = vec![0.0; 2];
        let d = c.decide(
            &Scene {
                vehicles: &two,
                cycle: 1,
            },
            &mut a,
            &SystemClock,
        );
        assert_eq!(d.controller(), "vics");
        assert!(
            d.fallback_reason().starts_with("policy: cannot serve"),
            "{}",
            d.fallback_reason()
        );
        assert_eq!(a, vec![2.0, 2.0]);
        assert!(d.vics_compute_s.is_some() && !d.budget_cut());
    }

    #[test]
    fn budget_overrun_and_unavailable_links_fall_through_to_the_last_resort() {
        let mut c = chain(Duration::from_millis(3), Some(Duration::from_millis(1)));
        let two = scene_of(2);
        let mut a = vec![9.0; 2];
        let d = c.decide(
            &Scene {
                vehicles: &two,
                cycle: 0,
            },
            &mut a,
            &SystemClock,
        );
        assert_eq!(d.decider, Decider::LastResort);
        assert_eq!(d.controller(), "brake");
        assert!(
            d.fallback_reason().contains("vics: over time budget"),
            "{}",
            d.fallback_reason()
        );
        assert!(d.budget_cut());
        assert!(a.iter().all(|&x| x < 0.0), "{a:?}");

        let mut c = FallbackChain::new(vec![ChainLink {
            name: "policy".into(),
            controller: Err("cannot load policies/x.json: missing".into()),
            budget: None,
        }]);
        let d = c.decide(
            &Scene {
                vehicles: &two,
                cycle: 0,
            },
            &mut a,
            &SystemClock,
        );
        assert_eq!(d.controller(), "brake");
        assert_eq!(
            d.fallback_reason(),
            "policy: unavailable: cannot load policies/x.json: missing"
        );
        assert!(d.policy_compute_s.is_none());
    }

    /// Test controller: sends the first vehicle on and holds the second, crawling.
    struct Holder {
        may_stall: bool,
    }

    impl Controller for Holder {
        fn name(&self) -> &str {
            "holder"
        }
        fn may_stall_in_box(&self) -> bool {
            self.may_stall
        }
        fn decide(
            &mut self,
            _scene: &Scene<'_>,
            accel_mps2: &mut [f64],
        ) -> Result<DecisionInfo, ControlError> {
            accel_mps2.iter_mut().for_each(|a| *a = -0.1);
            accel_mps2[0] = 1.0;
            Ok(DecisionInfo::default())
        }
    }

    /// The chain tells its supervisor who decided: the box-stall rule (default scope) moves
    /// a vehicle standing in the box only when the deciding link may hold vehicles there.
    #[test]
    fn the_box_stall_rule_follows_the_deciding_link() {
        use crate::control::supervisor::tests::{box_stall_config, standing_in_the_box};
        let scene = standing_in_the_box();
        let config = box_stall_config();
        let last_command = |may_stall: bool| {
            let mut c = FallbackChain::new(vec![ChainLink {
                name: "holder".into(),
                controller: Ok(Box::new(Holder { may_stall })),
                budget: None,
            }])
            .supervised(CycleSupervisor::new(config).expect("sound"));
            let mut a = [0.0; 2];
            for cycle in 0..15 {
                let s = Scene {
                    vehicles: &scene,
                    cycle,
                };
                c.decide(&s, &mut a, &SystemClock);
                c.supervise(&s, &mut a, &SystemClock);
            }
            a[1]
        };
        assert_eq!(last_command(false), -0.1);
        assert_eq!(
            last_command(true),
            crate::control::supervisor::PROGRESS_ACCEL_MPS2
        );
    }

    #[test]
    fn a_chain_whose_every_link_fails_brakes_instead_of_keeping_speed() {
        // Vehicles at 8 m/s before the box: keeping speed (0 m/s^2) would carry them in.
        let scene: Vec<SceneVehicle> = (0..4)
            .map(|k| SceneVehicle {
                key: k,
                route: Route::ALL[k * 3],
                s_m: 20.0,
                speed_mps: 8.0,
            })
            .collect();
        let mut c = FallbackChain::new(vec![ChainLink {
            name: "policy".into(),
            controller: Ok(Box::new(Picky {
                name: "policy",
                max: 0,
                sleep: Duration::ZERO,
                accel: 3.0,
            })),
            budget: None,
        }]);
        assert_eq!(c.names(), vec!["policy".to_string(), "brake".to_string()]);
        let mut a = vec![0.0; scene.len()];
        let d = c.decide(
            &Scene {
                vehicles: &scene,
                cycle: 0,
            },
            &mut a,
            &SystemClock,
        );
        assert_eq!(d.decider, Decider::LastResort);
        assert!(a.iter().all(|&x| x < -0.5), "{a:?}");
        // A link with non-finite commands is skipped too.
        let mut c = FallbackChain::new(vec![ChainLink {
            name: "nan".into(),
            controller: Ok(Box::new(Picky {
                name: "nan",
                max: 99,
                sleep: Duration::ZERO,
                accel: f64::NAN,
            })),
            budget: None,
        }]);
        let d = c.decide(
            &Scene {
                vehicles: &scene,
                cycle: 0,
            },
            &mut a,
            &SystemClock,
        );
        assert_eq!(d.fallback_reason(), "nan: non-finite command");
        assert!(a.iter().all(|&x| x < -0.5), "{a:?}");
    }
}
