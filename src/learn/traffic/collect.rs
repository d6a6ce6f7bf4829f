//! Collecting states: one episode (a stretch of open traffic at one flow, or one of the
//! paper's waves) driven by the teacher or by the learner (bare or supervised), with the
//! teacher deciding every visited scene as well (DAgger: the learner is trained on the
//! states it reaches, labelled with what the teacher would do there).

use super::dataset::Chunk;
use super::{
    BcTeacher, RaisedLabels, RolloutLabels, SetTeacher, SetTeacherMode, TeacherSpec,
    TrafficTrainError,
};
use crate::control::clock::ManualClock;
use crate::control::fcfs::Fcfs;
use crate::control::policy::set::{SetFeatures, SetPolicy, SetPolicyController, MEAN_SCALE_MPS2};
use crate::control::policy::PolicyController;
use crate::control::rollout::RolloutController;
use crate::control::supervisor::{Supervised, Supervisor, SupervisorConfig};
use crate::control::vics::{Vics, VicsConfig};
use crate::control::{simulator_scene, Controller, Scene, SceneVehicle};
use crate::eval::traffic::scene_of;
use crate::scenario::params::ACCEL_MAX_MPS2;
use crate::scenario::traffic::{Demand, TrafficConfig, TrafficSim};
use crate::scenario::{EpisodeSpec, Simulator, WorldParams};

/// What an episode is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Source {
    /// Open traffic at a total flow (veh/h) for a duration (s), starting from an empty road.
    Traffic {
        /// Total flow (veh/h).
        flow_vph: f64,
        /// Simulated time (s).
        duration_s: f64,
    },
    /// One of the paper's eight-vehicle waves.
    Wave,
}

/// Who drives an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Driver {
    /// The teacher (supervised fcfs or vics).
    Teacher,
    /// The learner's mean action, bare.
    Learner,
    /// The learner's mean action behind the supervisor.
    SupervisedLearner,
}

/// One episode to collect.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EpisodePlan {
    /// Workload.
    pub source: Source,
    /// Driver.
    pub driver: Driver,
    /// Seed (a training seed: arrivals and noise, or the wave).
    pub seed: u64,
}

/// What an episode gave.
#[derive(Debug, Clone, Default)]
pub struct Collected {
    /// Labelled rows.
    pub chunk: Chunk,
    /// Steps simulated.
    pub steps: u64,
    /// Vehicle-steps on the road (the delay cost's main part).
    pub vehicle_steps: u64,
    /// Collisions (pairs).
    pub collisions: u64,
    /// Vehicles that passed.
    pub passed: u64,
}

/// The teacher of an episode from `source`: `fcfs` or `vics` behind the supervisor, or on
/// the paper's waves the eight-slot policy `spec.wave_policy` if given, or in every episode
/// the set policy `spec.set_policy` if given, as its mode says. VICS runs on a
/// [`ManualClock`] that is never advanced, so its wall-clock budget never cuts a solve: the
/// fixed iteration cap `spec.vics_max_iterations` bounds the work, and the labels are the
/// same on any machine and under any load.
pub fn teacher(
    world: &WorldParams,
    spec: &TeacherSpec,
    source: Source,
) -> Result<Teacher, TrafficTrainError> {
    if let Some(SetTeacher { policy, mode }) = &spec.set_policy {
        let inner = SetPolicyController::new((**policy).clone());
        let supervisor = || Supervisor::new(SupervisorConfig::for_world(world));
        return Ok(match mode {
            SetTeacherMode::Supervised => Teacher::Sends(Box::new(Supervised::new(
                Box::new(inner),
                SupervisorConfig::for_world(world),
            )?)),
            SetTeacherMode::Rollout(settings, labels) => Teacher::Rollout(
                Box::new(RolloutController::new(
                    inner,
                    supervisor()?,
                    settings.clone(),
                )),
                *labels,
            ),
            SetTeacherMode::Raised { above_mps2, labels } => Teacher::Own(
                Box::new(inner.with_full_acceleration_above(*above_mps2)),
                Box::new(supervisor()?),
                *labels,
            ),
        });
    }
    let inner: Box<dyn Controller> = match (spec.kind, &spec.wave_policy, source) {
        (_, Some(file), Source::Wave) => Box::new(PolicyController::from_file((**file).clone())),
        (BcTeacher::Fcfs, _, _) => Box::new(Fcfs::default()),
        (BcTeacher::Vics, _, _) => {
            let mut config = VicsConfig::fallback();
            config.max_iterations = spec.vics_max_iterations.max(1);
            let mut vics = Vics::new(config);
            vics.set_clock(std::sync::Arc::new(ManualClock::new()));
            Box::new(vics)
        }
    };
    Ok(Teacher::Sends(Box::new(Supervised::new(
        inner,
        SupervisorConfig::for_world(world),
    )?)))
}

/// A teacher: a controller whose commands are its labels, or a rollout teacher with a
/// choice of labels.
pub enum Teacher {
    /// Labels are the commands it sends.
    Sends(Box<dyn Controller>),
    /// Labels are `RolloutLabels` of what it decides.
    Rollout(Box<RolloutController>, RolloutLabels),
    /// Labels are the controller's own commands (those at full acceleration as
    /// `RaisedLabels` says); it sends them behind the supervisor.
    Own(Box<dyn Controller>, Box<Supervisor>, RaisedLabels),
}

impl Teacher {
    /// Decides `scene`: the commands to send into `sent`, the labels into `label`.
    fn decide(&mut self, scene: &Scene<'_>, sent: &mut [f64], label: &mut [f64]) {
        match self {
            Teacher::Sends(c) => {
                decide_or_brake(c.as_mut(), scene, sent);
                label.copy_from_slice(sent);
            }
            Teacher::Rollout(c, labels) => {
                decide_or_brake(c.as_mut(), scene, sent);
                let changed = c.last_changed_labels();
                if *labels == RolloutLabels::Changed && changed.len() == label.len() {
                    label.copy_from_slice(changed);
                } else {
                    label.copy_from_slice(sent);
                }
            }
            Teacher::Own(c, supervisor, raised) => {
                decide_or_brake(c.as_mut(), scene, label);
                sent.copy_from_slice(label);
                supervisor.supervise(scene.vehicles, sent);
                if *raised == RaisedLabels::Bound {
                    for (l, &s) in label.iter_mut().zip(sent.iter()) {
                        if *l == ACCEL_MAX_MPS2 {
                            *l = s;
                        }
                    }
                }
            }
        }
    }
}

/// `controller`'s commands for `scene` into `out`, or full braking if it fails.
fn decide_or_brake(controller: &mut dyn Controller, scene: &Scene<'_>, out: &mut [f64]) {
    if controller.decide(scene, out).is_err() {
        out.fill(-ACCEL_MAX_MPS2);
    }
}

struct Runner {
    teacher: Teacher,
    sent: Vec<f64>,
    driver: Option<Box<dyn Controller>>,
    features: SetFeatures,
    label: Vec<f64>,
    accel: Vec<f64>,
    target: Vec<f32>,
    stride: u64,
    out: Collected,
}

impl Runner {
    /// Decides one scene: the teacher labels it (every `stride`-th step is recorded), the
    /// driver's commands go to `accel`. With the list input, the observation's list is that
    /// of a shadow supervisor following the driving commands (the teacher's supervised ones,
    /// or the learner's; behind the supervisor the learner's would be its proposals, a
    /// difference only in which moves the list makes on intent).
    fn decide(&mut self, scene: &[SceneVehicle], step: u64) {
        let n = scene.len();
        self.label.clear();
        self.label.resize(n, 0.0);
        self.accel.clear();
        self.accel.resize(n, 0.0);
        self.sent.clear();
        self.sent.resize(n, 0.0);
        if n == 0 {
            return;
        }
        let view = Scene {
            vehicles: scene,
            cycle: step,
        };
        self.teacher.decide(&view, &mut self.sent, &mut self.label);
        // Built every step so the priority times see each vehicle when it first appears.
        self.features.build(scene, step);
        if step.is_multiple_of(self.stride) {
            self.target.clear();
            self.target.extend(
                self.label
                    .iter()
                    .map(|&a| (a as f32 / MEAN_SCALE_MPS2).clamp(-1.0, 1.0)),
            );
            self.out.chunk.push_scene(&self.features, &self.target);
        }
        match self.driver.as_mut() {
            None => self.accel.copy_from_slice(&self.sent),
            Some(d) => decide_or_brake(d.as_mut(), &view, &mut self.accel),
        }
        // The list input (when kept) follows the commands that drive the episode.
        self.features.follow(scene, &self.accel);
        self.out.steps += 1;
        self.out.vehicle_steps += n as u64;
    }
}

/// Runs one episode of `plan`, labelled by the teacher `spec`, and returns its labelled rows
/// (every `stride`-th step).
pub fn collect(
    plan: &EpisodePlan,
    policy: &SetPolicy,
    world: &WorldParams,
    stride: u64,
    spec: &TeacherSpec,
) -> Result<Collected, TrafficTrainError> {
    let learner = || Box::new(SetPolicyController::new(policy.clone())) as Box<dyn Controller>;
    let driver: Option<Box<dyn Controller>> = match plan.driver {
        Driver::Teacher => None,
        Driver::Learner => Some(learner()),
        Driver::SupervisedLearner => Some(Box::new(Supervised::new(
            learner(),
            SupervisorConfig::for_world(world),
        )?)),
    };
    let mut features = SetFeatures::default();
    if policy.list_input {
        features.keep_list(SupervisorConfig::for_world(world))?;
    }
    let mut r = Runner {
        teacher: teacher(world, spec, plan.source)?,
        sent: Vec::new(),
        driver,
        features,
        label: Vec::new(),
        accel: Vec::new(),
        target: Vec::new(),
        stride: stride.max(1),
        out: Collected::default(),
    };
    let mut scene = Vec::new();
    match plan.source {
        Source::Traffic {
            flow_vph,
            duration_s,
        } => {
            let mut config = TrafficConfig::new(Demand::new(flow_vph)?, plan.seed);
            config.world = *world;
            config.warmup_s = 0.0;
            config.window_s = duration_s;
            config.drain_s = 0.0;
            let mut sim = TrafficSim::new(config);
            while !sim.finished() {
                scene_of(sim.vehicles(), &mut scene);
                r.decide(&scene, sim.step_index());
                let events = sim.step(&r.accel);
                r.out.collisions += events.collided.len() as u64 / 2;
                r.out.passed += events.passed.len() as u64;
            }
        }
        Source::Wave => {
            let mut sim = Simulator::new(*world);
            sim.reset(&EpisodeSpec::generate(plan.seed));
            let mut step = 0;
            let mut full = Vec::new();
            while sim.outcome().is_none() {
                simulator_scene(sim.vehicles(), &mut scene);
                r.decide(&scene, step);
                // The simulator takes one command per vehicle slot; the scene's keys are slots.
                full.clear();
                full.resize(sim.vehicles().len(), 0.0);
                for (v, &a) in scene.iter().zip(&r.accel) {
                    full[v.key] = a;
                }
                let report = sim.step(&full);
                r.out.collisions += sim.collisions().len() as u64;
                r.out.passed += u64::from(report.passed_mask.count_ones());
                step += 1;
            }
        }
    }
    Ok(r.out)
}
