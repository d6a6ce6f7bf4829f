//! `--shadow-vics`: VICS timed on every cycle's states on a thread of its own.
//!
//! The cycle hands the shadow a copy of the scene it just decided and goes on; the shadow
//! never delays commands. It takes one job at a time: when it is still busy with an earlier
//! cycle the new one is skipped (its VICS time is then NaN), so it can never fall behind.
//! Results come back tagged with their cycle, so the status of a cycle carries the policy's
//! and VICS's compute times on identical states. The results channel is a tokio one, so the
//! coordinator's loop awaits results ([`Shadow::next_result`]) instead of polling for them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Instant;

use tokio::sync::mpsc::{unbounded_channel, UnboundedReceiver};

use crate::control::{Controller, Scene, SceneVehicle};

/// One timed shadow decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowResult {
    /// Coordinator cycle the scene came from.
    pub cycle: u64,
    /// Compute time (s); `None` when the controller refused or failed.
    pub compute_s: Option<f64>,
}

struct Job {
    cycle: u64,
    scene_cycle: u64,
    vehicles: Vec<SceneVehicle>,
}

/// Handle of the shadow thread.
pub struct Shadow {
    jobs: Option<SyncSender<Job>>,
    results: UnboundedReceiver<ShadowResult>,
    reset: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    name: String,
}

impl Shadow {
    /// Starts the thread running `controller`.
    pub fn spawn(mut controller: Box<dyn Controller>) -> std::io::Result<Shadow> {
        let (job_tx, job_rx) = mpsc::sync_channel::<Job>(1);
        let (res_tx, res_rx) = unbounded_channel::<ShadowResult>();
        let reset = Arc::new(AtomicBool::new(false));
        let reset_flag = Arc::clone(&reset);
        let name = controller.name().to_string();
        let thread = std::thread::Builder::new()
            .name("crossway-shadow".into())
            .spawn(move || {
                let mut accel = Vec::new();
                while let Ok(job) = job_rx.recv() {
                    if reset_flag.swap(false, Ordering::AcqRel) {
                        controller.reset();
                    }
                    accel.clear();
                    accel.resize(job.vehicles.len(), 0.0);
                    let scene = Scene {
                        vehicles: &job.vehicles,
                        cycle: job.scene_cycle,
                    };
                    let started = Instant::now();
                    let ok = controller.decide(&scene, &mut accel).is_ok();
                    let compute_s = started.elapsed().as_secs_f64();
                    let result = ShadowResult {
                        cycle: job.cycle,
                        compute_s: ok.then_some(compute_s),
                    };
                    if res_tx.send(result).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Shadow {
            jobs: Some(job_tx),
            results: res_rx,
            reset,
            thread: Some(thread),
            name,
        })
    }

    /// Name of the shadow controller.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Offers a cycle's scene; false when the shadow is still busy (the cycle is skipped).
    pub fn offer(&self, cycle: u64, scene: &Scene<'_>) -> bool {
        let Some(jobs) = &self.jobs else { return false };
        let job = Job {
            cycle,
            scene_cycle: scene.cycle,
            vehicles: scene.vehicles.to_vec(),
        };
        match jobs.try_send(job) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// Asks the shadow to reset its controller before its next job (new episode).
    pub fn reset(&self) {
        self.reset.store(true, Ordering::Release);
    }

    /// Results that arrived since the last call.
    pub fn try_results(&mut self) -> Vec<ShadowResult> {
        std::iter::from_fn(|| self.results.try_recv().ok()).collect()
    }

    /// The next result, waiting for it (asynchronously); `None` once the thread has ended.
    pub async fn next_result(&mut self) -> Option<ShadowResult> {
        self.results.recv().await
    }
}

impl Drop for Shadow {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::brake::Brake;
    use crate::scenario::Route;
    use std::time::Duration;

    /// One vehicle approaching the box.
    const ONE: [SceneVehicle; 1] = [SceneVehicle {
        key: 0,
        route: Route::DU,
        s_m: 20.0,
        speed_mps: 6.0,
    }];
    const SCENE: Scene<'static> = Scene {
        vehicles: &ONE,
        cycle: 0,
    };

    #[test]
    fn times_offered_scenes_and_skips_when_busy() {
        let mut shadow = Shadow::spawn(Box::new(Brake)).unwrap();
        let mut offered = Vec::new();
        for c in 0..50 {
            if shadow.offer(c, &SCENE) {
                offered.push(c);
            }
        }
        assert!(!offered.is_empty());
        let mut got = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(5);
        while got.len() < offered.len() && Instant::now() < deadline {
            got.extend(shadow.try_results());
            std::thread::sleep(Duration::from_millis(1));
        }
        let cycles: Vec<u64> = got.iter().map(|r| r.cycle).collect();
        assert_eq!(cycles, offered);
        assert!(got.iter().all(|r| r.compute_s.is_some_and(|t| t >= 0.0)));
    }

    #[test]
    fn results_can_be_awaited() {
        let mut shadow = Shadow::spawn(Box::new(Brake)).unwrap();
        assert!(shadow.offer(7, &SCENE));
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        let got = rt.block_on(async {
            tokio::time::timeout(Duration::from_secs(5), shadow.next_result()).await
        });
        let r = got.ok().flatten().unwrap();
        assert_eq!(r.cycle, 7);
        assert!(r.compute_s.is_some());
    }
}
