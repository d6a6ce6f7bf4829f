//! The open-traffic trace: JSON Lines that replay a run step by step.
//!
//! Lines: `{"type":"run","controller":..,"config":{..}}` first (the whole [`TrafficConfig`]:
//! demand, seed, noise, phases, switches); `{"type":"arrival","index":..,"time_s":..,
//! "join_step":..,"route":"DL","v0_mps":..}` at the step an arrival joins its queue; per step
//! with vehicles on the road `{"type":"step","k":..,"keys":[..],"s":[..],"v":[..],"accel":[..],
//! "passed":[..],"collided":[..]}`: the scene before step `k` (keys are arrival indices), the
//! commands as the controller gave them, and the keys that passed or collided in the step;
//! finally `{"type":"result","figures":{..}}`. [`replay_trace`] re-runs the simulator on the
//! recorded commands and checks every scene against the trace.

use super::figures::TrafficFigures;
use crate::control::SceneVehicle;
use crate::eval::TraceError;
use crate::scenario::traffic::{Arrival, StepEvents, TrafficConfig, TrafficLog, TrafficSim};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::Path;

/// One line of an open-traffic trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum TrafficTraceLine {
    /// Start of the run.
    Run {
        /// Controller name.
        controller: String,
        /// The run's settings (enough to regenerate arrivals and noise).
        config: TrafficConfig,
    },
    /// An arrival joined its entry queue.
    Arrival(Arrival),
    /// One 0.1 s step with vehicles on the road.
    Step {
        /// Step index (from 0).
        k: u64,
        /// Keys (arrival indices) of the scene, in scene order.
        keys: Vec<usize>,
        /// Positions before the step (m).
        s: Vec<f64>,
        /// Speeds before the step (m/s).
        v: Vec<f64>,
        /// Commands (m/s^2) as given (the vehicles clip them).
        accel: Vec<f64>,
        /// Keys that passed in the step.
        passed: Vec<usize>,
        /// Keys removed in a collision in the step.
        collided: Vec<usize>,
    },
    /// The run's figures.
    Result {
        /// Figures of the run.
        figures: Box<TrafficFigures>,
    },
}

/// Writes the lines of one run.
pub struct TrafficTraceWriter {
    out: Box<dyn Write + Send>,
    path: String,
}

impl TrafficTraceWriter {
    /// A buffered trace file at `path` (created or truncated).
    pub fn create(path: &Path) -> Result<Self, TraceError> {
        let file = std::fs::File::create(path).map_err(|source| TraceError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Ok(Self::new(
            Box::new(std::io::BufWriter::new(file)),
            path.display().to_string(),
        ))
    }

    /// A writer over any sink (`name` appears in errors).
    pub fn new(out: Box<dyn Write + Send>, name: String) -> Self {
        Self { out, path: name }
    }

    fn write(&mut self, line: &TrafficTraceLine) -> Result<(), TraceError> {
        let io = |source| TraceError::Io {
            path: self.path.clone(),
            source,
        };
        serde_json::to_writer(&mut self.out, line).map_err(|e| io(e.into()))?;
        self.out.write_all(b"\n").map_err(io)
    }

    /// The run line.
    pub fn header(&mut self, controller: &str, config: &TrafficConfig) -> Result<(), TraceError> {
        self.write(&TrafficTraceLine::Run {
            controller: controller.to_string(),
            config: *config,
        })
    }

    /// An arrival line.
    pub fn arrival(&mut self, arrival: &Arrival) -> Result<(), TraceError> {
        self.write(&TrafficTraceLine::Arrival(*arrival))
    }

    /// A step line (nothing for a step with an empty road).
    pub fn step(
        &mut self,
        k: u64,
        scene: &[SceneVehicle],
        accel_mps2: &[f64],
        events: &StepEvents,
    ) -> Result<(), TraceError> {
        if scene.is_empty() {
            return Ok(());
        }
        self.write(&TrafficTraceLine::Step {
            k,
            keys: scene.iter().map(|v| v.key).collect(),
            s: scene.iter().map(|v| v.s_m).collect(),
            v: scene.iter().map(|v| v.speed_mps).collect(),
            accel: accel_mps2.to_vec(),
            passed: events.passed.clone(),
            collided: events.collided.clone(),
        })
    }

    /// The result line; flushes.
    pub fn result(&mut self, figures: &TrafficFigures) -> Result<(), TraceError> {
        self.write(&TrafficTraceLine::Result {
            figures: Box::new(figures.clone()),
        })?;
        let path = self.path.clone();
        self.out
            .flush()
            .map_err(|source| TraceError::Io { path, source })
    }
}

/// Re-runs the simulator of a trace's run line on its recorded commands, checking every
/// arrival, scene (keys, positions, speeds, exactly) and pass/collision against the trace;
/// returns the replayed records.
pub fn replay_trace(path: &Path) -> Result<TrafficLog, TraceError> {
    let p = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| TraceError::Io {
        path: p.clone(),
        source,
    })?;
    let mismatch = |line: usize, reason: String| TraceError::Structure {
        path: p.clone(),
        line,
        reason,
    };
    let mut sim: Option<TrafficSim> = None;
    for (i, text) in std::io::BufReader::new(file).lines().enumerate() {
        let line_no = i + 1;
        let text = text.map_err(|source| TraceError::Io {
            path: p.clone(),
            source,
        })?;
        if text.trim().is_empty() {
            continue;
        }
        let line: TrafficTraceLine =
            serde_json::from_str(&text).map_err(|source| TraceError::Parse {
                path: p.clone(),
                line: line_no,
                source,
            })?;
        match line {
            TrafficTraceLine::Run { config, .. } => sim = Some(TrafficSim::new(config)),
            TrafficTraceLine::Arrival(a) => {
                let sim = sim
                    .as_mut()
                    .ok_or_else(|| mismatch(line_no, "no run line".into()))?;
                skip_empty_steps(sim, a.join_step).map_err(|r| mismatch(line_no, r))?;
                if !sim.joined().contains(&a) {
                    return Err(mismatch(
                        line_no,
                        format!("arrival {} not replayed", a.index),
                    ));
                }
            }
            TrafficTraceLine::Step {
                k,
                keys,
                s,
                v,
                accel,
                passed,
                collided,
            } => {
                let sim = sim
                    .as_mut()
                    .ok_or_else(|| mismatch(line_no, "no run line".into()))?;
                skip_empty_steps(sim, k).map_err(|r| mismatch(line_no, r))?;
                let same = sim.vehicles().len() == keys.len()
                    && sim
                        .vehicles()
                        .iter()
                        .enumerate()
                        .all(|(j, x)| x.key == keys[j] && x.s_m == s[j] && x.speed_mps == v[j]);
                if !same {
                    return Err(mismatch(line_no, format!("scene of step {k} differs")));
                }
                let events = sim.step(&accel);
                if events.passed != passed || events.collided != collided {
                    return Err(mismatch(line_no, format!("events of step {k} differ")));
                }
            }
            TrafficTraceLine::Result { .. } => {}
        }
    }
    let mut sim = sim.ok_or_else(|| mismatch(0, "no run line".into()))?;
    skip_empty_steps(&mut sim, u64::MAX).map_err(|r| mismatch(0, r))?;
    Ok(sim.into_log())
}

/// Steps an empty road up to step `k` (or the run's end); a vehicle on the road before then
/// means the trace lacks a step line.
fn skip_empty_steps(sim: &mut TrafficSim, k: u64) -> Result<(), String> {
    while sim.step_index() < k && !sim.finished() {
        if !sim.vehicles().is_empty() {
            return Err(format!("step line {} missing", sim.step_index()));
        }
        sim.step(&[]);
    }
    Ok(())
}
