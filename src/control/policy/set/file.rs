//! The set policy's file: the same envelope as the eight-slot file (`format`,
//! `format_version`, world, provenance, training configuration) with `kind: "set"`, the set
//! observation's layout and the set network. [`SetPolicyFile::load`] refuses an eight-slot
//! file, a file for another world or observation, and a corrupt network, with the reason;
//! [`load_policy_controller`] loads either kind and builds the matching controller.

use super::features::{LEGACY_PAIR_DIM, NEIGHBOURS_MAX, OWN_FEATURES, PAIR_FEATURES};
use super::{SetPolicy, SetPolicyController};
use crate::control::policy::file::{
    check_world, save_json, EvalFigures, PolicyFileError, Provenance, POLICY_FORMAT,
    POLICY_FORMAT_VERSION,
};
use crate::control::policy::{PolicyController, PolicyFile};
use crate::control::supervisor::SupervisorConfig;
use crate::control::Controller;
use crate::scenario::WorldParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Value of the `kind` field of a set policy file.
pub const SET_KIND: &str = "set";
/// Value of `trained_on` for a policy trained on open traffic (and the paper's waves).
pub const OPEN_TRAFFIC_WORLD: &str = "open-traffic";

/// The set observation's layout (checked against this code on load).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetObservationLayout {
    /// Own features, in order.
    pub own: Vec<String>,
    /// Pair features, in order.
    pub pairs: Vec<String>,
    /// Most neighbours per vehicle.
    pub neighbours_max: usize,
}

impl SetObservationLayout {
    /// The layout this code produces.
    pub fn current() -> Self {
        Self {
            own: OWN_FEATURES.iter().map(|s| s.to_string()).collect(),
            pairs: PAIR_FEATURES.iter().map(|s| s.to_string()).collect(),
            neighbours_max: NEIGHBOURS_MAX,
        }
    }

    /// The layout of files made before the list input: the same but its last pair feature.
    pub fn legacy() -> Self {
        let mut layout = Self::current();
        layout.pairs.truncate(LEGACY_PAIR_DIM);
        layout
    }
}

/// One open-traffic run's figures, as written into the policy file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrafficFigures {
    /// Controller name (`policy` or `supervised:policy`).
    pub controller: String,
    /// Total flow (veh/h).
    pub flow_vph: f64,
    /// Run seed.
    pub seed: u64,
    /// Measured window (s).
    pub window_s: f64,
    /// Measured arrivals.
    pub arrivals: u64,
    /// Measured vehicles served.
    pub served: u64,
    /// Measured vehicles not served by the end.
    pub unserved: u64,
    /// Collisions (pairs) in the whole run.
    pub collisions: u64,
    /// Mean delay of the served measured vehicles (s; NaN, written as null, when none was
    /// served).
    #[serde(deserialize_with = "f64_or_nan")]
    pub delay_mean_s: f64,
    /// 95th percentile of the delay (s; NaN as above).
    #[serde(deserialize_with = "f64_or_nan")]
    pub delay_p95_s: f64,
    /// The run ended in a deadlock.
    pub deadlock: bool,
}

/// A number that JSON may hold as null (how serde_json writes NaN): null reads as NaN.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The figures in the file: test-set figures (open traffic on test seeds, the paper's
/// episodes on the test set), bare and supervised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetEvaluation {
    /// Which set the figures are from ("test").
    pub set: String,
    /// Open-traffic runs.
    pub traffic: Vec<TrafficFigures>,
    /// The paper's episodes, bare policy.
    pub episodes: Option<EvalFigures>,
    /// The paper's episodes, behind the supervisor.
    pub supervised_episodes: Option<EvalFigures>,
}

/// The whole set policy file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SetPolicyFile {
    /// Always [`POLICY_FORMAT`].
    pub format: String,
    /// [`POLICY_FORMAT_VERSION`].
    pub format_version: u32,
    /// Always [`SET_KIND`].
    pub kind: String,
    /// The workload trained on ([`OPEN_TRAFFIC_WORLD`]).
    pub trained_on: String,
    /// Observation layout.
    pub observation: SetObservationLayout,
    /// Scenario parameters trained on.
    pub world: WorldParams,
    /// The policy.
    pub policy: SetPolicy,
    /// The training configuration as recorded (provenance only, never validated).
    #[serde(rename = "hyperparameters")]
    pub training_config: serde_json::Value,
    /// Command, revision, wall time and sample counts.
    pub provenance: Provenance,
    /// Test-set figures (None before evaluation).
    pub evaluation: Option<SetEvaluation>,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    format_version: Option<u32>,
    kind: Option<String>,
}

fn read(path: &Path) -> Result<String, PolicyFileError> {
    std::fs::read_to_string(path).map_err(|source| PolicyFileError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn header(text: &str, origin: &str) -> Result<Header, PolicyFileError> {
    serde_json::from_str(text).map_err(|source| PolicyFileError::Parse {
        path: origin.to_string(),
        source,
    })
}

impl SetPolicyFile {
    /// A file for `policy` trained on `world` (no figures yet).
    pub fn new(
        policy: SetPolicy,
        world: WorldParams,
        training_config: serde_json::Value,
        provenance: Provenance,
    ) -> Self {
        Self {
            format: POLICY_FORMAT.into(),
            format_version: POLICY_FORMAT_VERSION,
            kind: SET_KIND.into(),
            trained_on: OPEN_TRAFFIC_WORLD.into(),
            observation: SetObservationLayout::current(),
            world,
            policy,
            training_config,
            provenance,
            evaluation: None,
        }
    }

    /// Reads and checks a set policy file against the running scenario `world`.
    pub fn load(path: &Path, world: &WorldParams) -> Result<Self, PolicyFileError> {
        Self::from_json(&read(path)?, &path.display().to_string(), world)
    }

    /// Parses and checks set-policy JSON (`origin` names it in messages).
    pub fn from_json(
        text: &str,
        origin: &str,
        world: &WorldParams,
    ) -> Result<Self, PolicyFileError> {
        let mismatch = |what: &str, file: String, expected: String| PolicyFileError::Mismatch {
            path: origin.to_string(),
            what: what.to_string(),
            file,
            expected,
        };
        let h = header(text, origin)?;
        if h.format.as_deref() != Some(POLICY_FORMAT)
            || h.format_version != Some(POLICY_FORMAT_VERSION)
        {
            return Err(mismatch(
                "format",
                format!("{:?} version {:?}", h.format, h.format_version),
                format!("{POLICY_FORMAT:?} version {POLICY_FORMAT_VERSION}"),
            ));
        }
        if h.kind.as_deref() != Some(SET_KIND) {
            return Err(mismatch(
                "kind",
                format!("{:?}", h.kind),
                format!("{SET_KIND:?}"),
            ));
        }
        let mut file: SetPolicyFile =
            serde_json::from_str(text).map_err(|source| PolicyFileError::Parse {
                path: origin.to_string(),
                source,
            })?;
        if file.trained_on != OPEN_TRAFFIC_WORLD {
            return Err(mismatch(
                "trained_on",
                format!("{:?}", file.trained_on),
                format!("{OPEN_TRAFFIC_WORLD:?}"),
            ));
        }
        let layout = SetObservationLayout::current();
        if file.observation == SetObservationLayout::legacy() && !file.policy.list_input {
            // Made before the list input: its network gets the input with a zero weight.
            file.policy
                .widen_legacy()
                .map_err(|source| PolicyFileError::Network {
                    path: origin.to_string(),
                    source,
                })?;
            file.observation = layout.clone();
        }
        if file.observation != layout {
            let found = format!("{:?}", file.observation);
            return Err(mismatch(
                "set observation layout",
                found,
                format!("{layout:?}"),
            ));
        }
        check_world(&file.world, world, origin)?;
        file.policy
            .validate()
            .map_err(|source| PolicyFileError::Network {
                path: origin.to_string(),
                source,
            })?;
        file.provenance.check(origin)?;
        Ok(file)
    }

    /// Writes the file (pretty JSON) atomically.
    pub fn save(&self, path: &Path) -> Result<(), PolicyFileError> {
        save_json(self, path)
    }
}

/// Loads a policy file of either kind, checked against `world`, and builds its controller:
/// a set policy (`kind: "set"`) or the paper's eight-slot policy (no `kind`, or
/// `"eight-slot"`).
pub fn load_policy_controller(
    path: &Path,
    world: &WorldParams,
) -> Result<Box<dyn Controller>, PolicyFileError> {
    let text = read(path)?;
    let origin = path.display().to_string();
    if header(&text, &origin)?.kind.as_deref() == Some(SET_KIND) {
        let file = SetPolicyFile::from_json(&text, &origin, world)?;
        let controller = SetPolicyController::new(file.policy)
            .with_supervisor_config(SupervisorConfig::for_world(world))
            .map_err(|e| PolicyFileError::Mismatch {
                path: origin.clone(),
                what: "the list input's supervisor".into(),
                file: e.to_string(),
                expected: "a sound noise bound".into(),
            })?;
        Ok(Box::new(controller))
    } else {
        let file = PolicyFile::from_json(&text, &origin, world)?;
        Ok(Box::new(PolicyController::from_file(file)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn file() -> SetPolicyFile {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let policy = SetPolicy::new(-0.5, &mut rng).expect("policy");
        let provenance = Provenance {
            command: vec!["crossway".into(), "train".into()],
            earlier_commands: Vec::new(),
            git_rev: "unknown".into(),
            git_dirty: false,
            threads: 1,
            wall_s: 1.0,
            iterations_done: 0,
            real_samples: 0,
            virtual_samples: 0,
            written_unix_s: 0,
        };
        SetPolicyFile::new(
            policy,
            WorldParams::default(),
            serde_json::json!({}),
            provenance,
        )
    }

    #[test]
    fn round_trips_and_refuses_other_kinds_and_worlds() {
        let world = WorldParams::default();
        let f = file();
        let text = serde_json::to_string(&f).expect("serialises");
        let back = SetPolicyFile::from_json(&text, "t", &world).expect("loads");
        assert_eq!(back.policy, f.policy);
        // The eight-slot loader refuses it by kind.
        let e = PolicyFile::from_json(&text, "t", &world).unwrap_err();
        assert!(e.to_string().contains("kind"), "{e}");
        // Another world is refused.
        let noisy = WorldParams {
            noise_c1: 0.5,
            ..world
        };
        let e = SetPolicyFile::from_json(&text, "t", &noisy).unwrap_err();
        assert!(e.to_string().contains("scenario parameters"), "{e}");
        // The shipped eight-slot file is refused here, and still loads through the dispatcher.
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/ma-ppo.json");
        assert!(SetPolicyFile::load(&shipped, &world).is_err());
        let c = load_policy_controller(&shipped, &world).expect("eight-slot loads");
        assert_eq!(c.name(), "policy");
        // A run that served nobody (NaN delay, written as null) reads back.
        let mut g = file();
        g.evaluation = Some(SetEvaluation {
            set: "test".into(),
            traffic: vec![TrafficFigures {
                controller: "policy".into(),
                flow_vph: 3000.0,
                seed: 1,
                window_s: 60.0,
                arrivals: 3,
                served: 0,
                unserved: 3,
                collisions: 0,
                delay_mean_s: f64::NAN,
                delay_p95_s: f64::NAN,
                deadlock: true,
            }],
            episodes: None,
            supervised_episodes: None,
        });
        let nan_text = serde_json::to_string(&g).expect("serialises");
        let back = SetPolicyFile::from_json(&nan_text, "t", &world).expect("loads");
        let e = back.evaluation.expect("figures");
        assert!(e.traffic[0].delay_mean_s.is_nan() && e.traffic[0].deadlock);
        // A corrupt log-std is refused with the reason.
        let bad = text.replace("\"log_std\":-0.5", "\"log_std\":9.0");
        assert!(bad != text);
        assert!(SetPolicyFile::from_json(&bad, "t", &world).is_err());
    }
}
