//! The policy file (JSON via `serde_json`): the network, its observation normalisation and
//! layout, the world it was trained on, and as provenance how it was trained, where it came
//! from and how it did on the validation set.
//!
//! [`PolicyFile::load`] checks every part the runtime uses against what this code and the
//! running scenario expect and refuses a corrupt or mismatching file with a clear message; it
//! never panics. The training configuration is carried as recorded and never validated.
//!
//! ```
//! use crossway::control::policy::{PolicyController, PolicyFile};
//! use crossway::control::Controller;
//! use crossway::scenario::WorldParams;
//! use std::path::Path;
//!
//! let world = WorldParams::default();
//! let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/ma-ppo.json");
//! let file = PolicyFile::load(&path, &world).expect("the shipped policy loads");
//! let figures = file.evaluation.clone().expect("evaluated on the validation set");
//! assert_eq!((figures.first_seed, figures.episodes), (1_000_000, 1000));
//! assert_eq!(file.training_config["algo"], "ma-ppo");
//! // The controller that serves it (checks the same, from the path).
//! let controller = PolicyController::load(&path, &world).expect("loads");
//! assert_eq!(controller.name(), "policy");
//! // A file for another world is refused with the reason.
//! let noisy = WorldParams { noise_c1: 0.5, ..world };
//! let err = PolicyFile::load(&path, &noisy).unwrap_err();
//! assert!(err.to_string().contains("scenario parameters mismatch"));
//! ```

use super::observation::{ACTION_DIM, LEFT_D_M, LEFT_SPEED_MPS, OBS_DIM};
use crate::nn::{Mlp, NnError, Normalizer};
use crate::scenario::{WorldParams, SLOT_ROUTES};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Value of the `format` field.
pub const POLICY_FORMAT: &str = "crossway-policy";
/// Version of the layout written by this code (loading accepts exactly this one).
pub const POLICY_FORMAT_VERSION: u32 = 1;
/// Value of the optional `kind` field of the paper's eight-slot policy files (older files
/// have no `kind`; a set policy's file says `"set"` and is refused here).
pub const EIGHT_SLOT_KIND: &str = "eight-slot";
/// Layer widths of the policy network (paper Section V-A).
pub const POLICY_SIZES: [usize; 4] = [OBS_DIM, 128, 128, 2 * ACTION_DIM];
/// Layer widths of the value network.
pub const VALUE_SIZES: [usize; 4] = [OBS_DIM, 128, 128, 1];

/// How the observation vector is laid out (checked against this code on load).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservationLayout {
    /// Route name of each slot, in order.
    pub slots: Vec<String>,
    /// Per-slot entries, in order.
    pub per_slot: Vec<String>,
    /// `d` of a slot whose vehicle left (m).
    pub left_d_m: f32,
    /// `v` of a slot whose vehicle left (m/s).
    pub left_speed_mps: f32,
}

impl ObservationLayout {
    /// The layout this code produces.
    pub fn current() -> Self {
        Self {
            slots: SLOT_ROUTES.iter().map(|r| r.name().to_string()).collect(),
            per_slot: vec!["d_m".into(), "speed_mps".into()],
            left_d_m: LEFT_D_M,
            left_speed_mps: LEFT_SPEED_MPS,
        }
    }
}

/// Where a policy came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The exact command line (argv) of the training run that wrote the file.
    pub command: Vec<String>,
    /// Command lines of earlier segments when the run was resumed from checkpoints.
    #[serde(default)]
    pub earlier_commands: Vec<Vec<String>>,
    /// The commit of the code that trained (the binary's own revision, `build_info`), or
    /// "unknown". Files written before 2026-12-25 (stop 33) record the checkout the trainer
    /// ran in instead, which is the same unless a binary was run from another checkout.
    pub git_rev: String,
    /// Whether that code had uncommitted changes (the binary's sources at build time; before
    /// stop 33, the checkout's tracked files).
    pub git_dirty: bool,
    /// Worker threads used.
    pub threads: usize,
    /// Wall time of training (s), over all resumed segments.
    pub wall_s: f64,
    /// Iterations completed.
    pub iterations_done: u32,
    /// Real environment steps used.
    pub real_samples: u64,
    /// Virtual (model) steps used.
    pub virtual_samples: u64,
    /// Time the file was written (s since the Unix epoch, system clock).
    pub written_unix_s: u64,
}

impl Provenance {
    /// Checks the recorded command, revision and wall time (`origin` names the file).
    pub fn check(&self, origin: &str) -> Result<(), PolicyFileError> {
        let invalid = |reason: String| PolicyFileError::Invalid {
            path: origin.to_string(),
            what: "provenance".to_string(),
            reason,
        };
        if self.command.is_empty() {
            return Err(invalid("empty command".into()));
        }
        let rev_ok = self.git_rev == "unknown"
            || (self.git_rev.len() == 40 && self.git_rev.chars().all(|c| c.is_ascii_hexdigit()));
        if !rev_ok {
            return Err(invalid(format!(
                "git_rev {:?} is not a commit id",
                self.git_rev
            )));
        }
        if !(self.wall_s.is_finite() && self.wall_s >= 0.0) {
            return Err(invalid(format!("wall_s {}", self.wall_s)));
        }
        Ok(())
    }
}

/// Figures of the policy (mean action) on an evaluation set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalFigures {
    /// First seed of the set.
    pub first_seed: u64,
    /// Episodes.
    pub episodes: u32,
    /// Fraction of episodes ending in success.
    pub success_rate: f64,
    /// Fraction ending in a collision.
    pub collision_rate: f64,
    /// Fraction ending in a timeout.
    pub timeout_rate: f64,
    /// Mean episode length over successful episodes (steps).
    pub mean_episode_length: f64,
    /// Mean over successful episodes of length / free-flow bound.
    pub mean_length_ratio_free_flow: f64,
}

/// Network details needed to rebuild and interpret it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkInfo {
    /// Hidden activation.
    pub hidden_activation: String,
    /// Initialisation used.
    pub init: String,
    /// Meaning of the outputs.
    pub head: String,
    /// Range the raw log-std outputs are clamped to.
    pub log_std_range: [f32; 2],
}

impl NetworkInfo {
    /// The description of this code's networks.
    pub fn current() -> Self {
        Self {
            hidden_activation: crate::nn::mlp_file::HIDDEN_ACTIVATION.into(),
            init: "orthogonal, hidden gain sqrt(2), zero biases".into(),
            head: "diagonal Gaussian: 8 means then 8 log-stds; deployment uses the means".into(),
            log_std_range: [
                crate::nn::gaussian::LOG_STD_MIN,
                crate::nn::gaussian::LOG_STD_MAX,
            ],
        }
    }
}

/// The whole policy file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PolicyFile {
    /// Always [`POLICY_FORMAT`].
    pub format: String,
    /// Layout version, [`POLICY_FORMAT_VERSION`].
    pub format_version: u32,
    /// Observation layout.
    pub observation: ObservationLayout,
    /// Scenario parameters trained on.
    pub world: WorldParams,
    /// Network description.
    pub network: NetworkInfo,
    /// Policy network 16-128-128-16.
    pub policy: Mlp,
    /// Observation normaliser (frozen).
    pub obs_normalizer: Normalizer,
    /// The training configuration (`learn::TrainConfig` as recorded by the trainer): provenance
    /// only, read by people and tools; loading never interprets or validates it, so a file
    /// stays loadable whatever later trainers accept.
    #[serde(rename = "hyperparameters")]
    pub training_config: serde_json::Value,
    /// Command, revision, wall time and sample counts.
    pub provenance: Provenance,
    /// Figures on the validation set (None before evaluation).
    pub evaluation: Option<EvalFigures>,
}

/// Why a policy file was refused.
#[derive(Debug, thiserror::Error)]
pub enum PolicyFileError {
    /// Reading or writing failed.
    #[error("policy file {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid JSON of the policy layout (includes corrupt weights and normaliser).
    #[error("policy file {path}: not a valid policy file: {source}")]
    Parse {
        /// File path.
        path: String,
        /// Cause.
        source: serde_json::Error,
    },
    /// A field does not match what this code or the running scenario expects.
    #[error("policy file {path}: {what} mismatch: file has {file}, expected {expected}")]
    Mismatch {
        /// File path.
        path: String,
        /// Which field.
        what: String,
        /// Value in the file.
        file: String,
        /// Value expected.
        expected: String,
    },
    /// A field is out of range.
    #[error("policy file {path}: invalid {what}: {reason}")]
    Invalid {
        /// File path.
        path: String,
        /// Which field.
        what: String,
        /// What is wrong.
        reason: String,
    },
    /// A network-level check failed.
    #[error("policy file {path}: {source}")]
    Network {
        /// File path.
        path: String,
        /// Cause.
        source: NnError,
    },
}

impl PolicyFile {
    /// Reads and checks a policy file against the running scenario `world`.
    pub fn load(path: &Path, world: &WorldParams) -> Result<Self, PolicyFileError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PolicyFileError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_json(&text, &p, world)
    }

    /// Parses and checks policy JSON (`origin` names it in messages).
    pub fn from_json(
        text: &str,
        origin: &str,
        world: &WorldParams,
    ) -> Result<Self, PolicyFileError> {
        // Check the header first so an unrelated or future file gets a precise message.
        #[derive(Deserialize)]
        struct Header {
            format: Option<String>,
            format_version: Option<u32>,
            kind: Option<String>,
        }
        let parse = |source| PolicyFileError::Parse {
            path: origin.to_string(),
            source,
        };
        let header: Header = serde_json::from_str(text).map_err(parse)?;
        let mismatch = |what: &str, file: String, expected: String| PolicyFileError::Mismatch {
            path: origin.to_string(),
            what: what.to_string(),
            file,
            expected,
        };
        if header.format.as_deref() != Some(POLICY_FORMAT) {
            return Err(mismatch(
                "format",
                format!("{:?}", header.format),
                format!("{POLICY_FORMAT:?}"),
            ));
        }
        if header.format_version != Some(POLICY_FORMAT_VERSION) {
            return Err(mismatch(
                "format_version",
                format!("{:?}", header.format_version),
                POLICY_FORMAT_VERSION.to_string(),
            ));
        }
        if let Some(kind) = header.kind.filter(|k| k != EIGHT_SLOT_KIND) {
            return Err(mismatch(
                "kind",
                format!("{kind:?}"),
                format!("{EIGHT_SLOT_KIND:?} (a set policy loads with control::policy::set)"),
            ));
        }
        let file: PolicyFile = serde_json::from_str(text).map_err(parse)?;
        file.check(origin, world)?;
        Ok(file)
    }

    /// Checks the parsed file against this code and the running scenario.
    pub fn check(&self, origin: &str, world: &WorldParams) -> Result<(), PolicyFileError> {
        let mismatch = |what: &str, file: String, expected: String| PolicyFileError::Mismatch {
            path: origin.to_string(),
            what: what.to_string(),
            file,
            expected,
        };
        let invalid = |what: &str, reason: String| PolicyFileError::Invalid {
            path: origin.to_string(),
            what: what.to_string(),
            reason,
        };
        let layout = ObservationLayout::current();
        if self.observation != layout {
            return Err(mismatch(
                "observation layout",
                format!("{:?}", self.observation),
                format!("{layout:?}"),
            ));
        }
        check_world(&self.world, world, origin)?;
        let net = NetworkInfo::current();
        if self.network.hidden_activation != net.hidden_activation
            || self.network.log_std_range != net.log_std_range
        {
            return Err(mismatch(
                "network",
                format!("{:?}", self.network),
                format!("{net:?}"),
            ));
        }
        if self.policy.sizes() != POLICY_SIZES {
            return Err(mismatch(
                "policy layer sizes",
                format!("{:?}", self.policy.sizes()),
                format!("{POLICY_SIZES:?}"),
            ));
        }
        if self.obs_normalizer.dim() != OBS_DIM {
            return Err(mismatch(
                "normaliser width",
                self.obs_normalizer.dim().to_string(),
                OBS_DIM.to_string(),
            ));
        }
        self.provenance.check(origin)?;
        if let Some(e) = &self.evaluation {
            let rates = [e.success_rate, e.collision_rate, e.timeout_rate];
            if rates.iter().any(|r| !(0.0..=1.0).contains(r)) || !e.mean_episode_length.is_finite()
            {
                return Err(invalid("evaluation", format!("{e:?}")));
            }
        }
        Ok(())
    }

    /// Writes the file (pretty JSON) via a temporary file and a rename, so a reader never sees
    /// half a file.
    pub fn save(&self, path: &Path) -> Result<(), PolicyFileError> {
        save_json(self, path)
    }
}

/// Writes `value` as pretty JSON to `path` atomically ([`write_atomic`]): how every policy
/// file is saved.
pub fn save_json<T: Serialize>(value: &T, path: &Path) -> Result<(), PolicyFileError> {
    let p = path.display().to_string();
    let text = serde_json::to_string_pretty(value).map_err(|source| PolicyFileError::Parse {
        path: p.clone(),
        source,
    })?;
    write_atomic(path, text.as_bytes()).map_err(|source| PolicyFileError::Io { path: p, source })
}

/// Refuses a file trained on another world than the running one (`origin` names the file).
pub fn check_world(
    file: &WorldParams,
    running: &WorldParams,
    origin: &str,
) -> Result<(), PolicyFileError> {
    if file == running {
        return Ok(());
    }
    Err(PolicyFileError::Mismatch {
        path: origin.to_string(),
        what: "scenario parameters".to_string(),
        file: format!("{file:?}"),
        expected: format!("{running:?}"),
    })
}

/// Writes `bytes` to `path` through `path.tmp` and a rename, durably: the temporary file is
/// flushed to disk before the rename and the directory after it, so that after a crash or
/// power loss `path` holds either the old or the new contents, never a truncated file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    sync_dir(path)
}

/// Flushes the directory holding `path` (its entry for the renamed file). Directories cannot
/// be opened for syncing on every platform; there it is skipped.
fn sync_dir(path: &Path) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if cfg!(unix) {
        std::fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_replaces_the_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("crossway-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("f.json");
        write_atomic(&path, b"old").expect("first write");
        write_atomic(&path, b"new").expect("second write");
        assert_eq!(std::fs::read(&path).expect("reads"), b"new");
        assert!(!dir.join("f.json.tmp").exists());
        // A missing directory is an error, not a panic.
        assert!(write_atomic(&dir.join("missing").join("f.json"), b"x").is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
