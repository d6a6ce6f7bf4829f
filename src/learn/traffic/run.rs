//! What the two stages of the set-policy training share about a run (DAgger in
//! [`super::trainer`], PPO / MA-PPO in [`super::ppo::trainer`]): the log and the checkpoint
//! beside the policy file, appending a log line, writing and reading a checkpoint, keeping
//! the best validated policy, and the wall clock carried across `--resume`.

use super::TrafficTrainError;
use crate::control::policy::set::SetPolicy;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The best validated policy so far: (score, round or iteration, policy); lower scores are
/// better. A tuple so that checkpoints written before this module still load.
pub type Best = Option<(f64, u32, SetPolicy)>;

/// The JSON Lines log beside the policy file `out` (`NAME.log.jsonl`).
pub fn log_path(out: &Path) -> PathBuf {
    out.with_extension("log.jsonl")
}

/// The checkpoint beside the policy file `out` (`NAME.ckpt.json`).
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.with_extension("ckpt.json")
}

/// Appends `record` as one JSON line to the log at `path`.
pub fn append_log_line<T: Serialize>(path: &Path, record: &T) -> Result<(), TrafficTrainError> {
    let fail = |e: String| TrafficTrainError::File(path.display().to_string(), e);
    let line = serde_json::to_string(record).map_err(|e| fail(e.to_string()))?;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| fail(e.to_string()))?;
    writeln!(f, "{line}").map_err(|e| fail(e.to_string()))
}

/// Writes the checkpoint `ck` to `path` atomically (a crash leaves the previous one whole).
pub fn write_checkpoint<T: Serialize>(path: &Path, ck: &T) -> Result<(), TrafficTrainError> {
    let fail = |e: String| TrafficTrainError::File(path.display().to_string(), e);
    let text = serde_json::to_string(ck).map_err(|e| fail(e.to_string()))?;
    crate::control::policy::file::write_atomic(path, text.as_bytes())
        .map_err(|e| fail(e.to_string()))
}

/// Reads a checkpoint from `path` (networks not yet validated: the caller does that).
pub fn read_checkpoint<T: DeserializeOwned>(path: &Path) -> Result<T, TrafficTrainError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| TrafficTrainError::File(p.clone(), e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| TrafficTrainError::File(p, e.to_string()))
}

/// Keeps `policy` (validated at round or iteration `at` with `score`) if it beats `best`.
pub fn keep_if_best(best: &mut Best, score: f64, at: u32, policy: &SetPolicy) {
    if best.as_ref().is_none_or(|(s, _, _)| score < *s) {
        *best = Some((score, at, policy.clone()));
    }
}

/// The policy to ship: the best validated one, else `current` (at `done`).
pub fn shipped<'a>(best: &'a Best, done: u32, current: &'a SetPolicy) -> (u32, &'a SetPolicy) {
    match best {
        Some((_, at, p)) => (*at, p),
        None => (done, current),
    }
}

/// Wall time of a run that may have been resumed: the time recorded in the checkpoint plus
/// this process's.
#[derive(Debug, Clone, Copy)]
pub struct RunClock {
    started: Instant,
    before_s: f64,
}

impl RunClock {
    /// A clock that starts at `before_s` (the checkpoint's wall time; 0 for a fresh run).
    pub fn new(before_s: f64) -> Self {
        Self {
            started: Instant::now(),
            before_s,
        }
    }

    /// Wall time of the whole run so far (s).
    pub fn wall_s(&self) -> f64 {
        self.before_s + self.started.elapsed().as_secs_f64()
    }
}

/// Seconds since the Unix epoch (0 if the clock is before it), for the provenance.
pub fn unix_now_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}
