//! `crossway train --world traffic`: the set policy's training (`learn::traffic`) with a
//! progress bar, then the test-set figures and the policy file.

use anyhow::Context;
use crossway::learn::traffic::{TrafficTrainConfig, TrafficTrainOptions, TrafficTrainer};
use crossway::scenario::WorldParams;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// Runs the set-policy training and writes `out` (figures: test set).
#[allow(clippy::too_many_arguments)]
pub fn run(
    config: &TrafficTrainConfig,
    seed: u64,
    world: WorldParams,
    threads: usize,
    out: &Path,
    resume: Option<&Path>,
    no_progress: bool,
    (git_rev, git_dirty): (String, bool),
) -> anyhow::Result<()> {
    let opts = TrafficTrainOptions {
        seed,
        config: config.clone(),
        world,
        threads,
        out: out.to_path_buf(),
        command: std::env::args().collect(),
        git_rev,
        git_dirty,
    };
    let mut trainer = match resume {
        Some(ckpt) => TrafficTrainer::resume(opts, ckpt, Some(config.bc_rounds))?,
        None => TrafficTrainer::new(opts)?,
    };
    tracing::info!(
        "training the set policy, seed {seed}, {} rounds ({} done), log {}",
        trainer.rounds(),
        trainer.rounds_done(),
        trainer.options().log_path().display()
    );
    let bar = if no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(u64::from(trainer.rounds()))
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} rounds | {msg} | ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(u64::from(trainer.rounds_done()));
    trainer.run(|r| {
        let v = &r.validation;
        let bare: Vec<String> = v
            .bare
            .iter()
            .map(|f| {
                format!(
                    "{:.0}: {:.2}s {}c",
                    f.flow_vph, f.delay_mean_s, f.collisions
                )
            })
            .collect();
        let msg = format!(
            "rows {} loss {:.4} | bare {} | sup {:.0}: {:.2}s | waves succ {:.1}% | score {:.2}",
            r.rows,
            r.loss,
            bare.join(" "),
            v.supervised.flow_vph,
            v.supervised.delay_mean_s,
            100.0 * v.waves.success_rate,
            v.score
        );
        if no_progress {
            eprintln!("round {} {msg} | wall {:.0}s", r.round, r.wall_s);
        } else {
            bar.set_message(msg);
            bar.set_position(u64::from(r.round));
        }
    })?;
    bar.finish();
    let (round, _) = trainer.shipped();
    tracing::info!("shipping round {round}; test-set figures ...");
    let figures = trainer.test_figures().context("test-set evaluation")?;
    for f in &figures.traffic {
        tracing::info!(
            "test {} {:.0} veh/h: delay {:.2} s (p95 {:.2}), served {}/{}, collisions {}{}",
            f.controller,
            f.flow_vph,
            f.delay_mean_s,
            f.delay_p95_s,
            f.served,
            f.arrivals,
            f.collisions,
            if f.deadlock { ", deadlock" } else { "" }
        );
    }
    for (name, e) in [
        ("bare", &figures.episodes),
        ("supervised", &figures.supervised_episodes),
    ] {
        if let Some(e) = e {
            tracing::info!(
                "test episodes {name}: success {:.1}%, collisions {:.1}%, mean length {:.2}",
                100.0 * e.success_rate,
                100.0 * e.collision_rate,
                e.mean_episode_length
            );
        }
    }
    trainer.policy_file(Some(figures)).save(out)?;
    tracing::info!("wrote {}", out.display());
    Ok(())
}
