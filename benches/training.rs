//! Training throughput with the paper's batch (16 workers x 2048 steps, minibatch 1024,
//! 10 epochs, depth 50): real environment steps per second of the rollout phase, virtual
//! steps per second of the model-rollout phase, and seconds per iteration, for 1 and 2
//! threads. Run with `cargo bench --bench training` (about a minute; CPU heavy).

use crossway::learn::{Algo, TrainConfig, TrainOptions, Trainer};
use crossway::scenario::WorldParams;

fn main() {
    let iterations = 3u32;
    for threads in [1usize, 2] {
        let mut hp = TrainConfig::paper(Algo::MaPpo);
        hp.iterations = iterations;
        let opts = TrainOptions {
            hp,
            world: WorldParams::default(),
            threads,
            out: std::env::temp_dir().join(format!(
                "crossway-bench-training-{}.json",
                std::process::id()
            )),
            command: vec!["bench".into()],
            git_rev: "unknown".into(),
            git_dirty: false,
            checkpoint_every: 1000,
            eval_every: 0,
        };
        let mut trainer = match Trainer::new(opts) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("cannot start: {e}");
                return;
            }
        };
        let mut sums = [0.0f64; 4];
        let (mut real, mut virt) = (0.0f64, 0.0f64);
        for _ in 0..iterations {
            let r = match trainer.iteration() {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("iteration failed: {e}");
                    return;
                }
            };
            for (sum, phase) in sums.iter_mut().zip(r.phase_s) {
                *sum += phase;
            }
            real += r.real_steps_per_s;
            virt += r.virtual_steps_per_s;
        }
        let n = f64::from(iterations);
        println!(
            "training, {threads} thread(s): {:.0} real steps/s (rollouts), {:.0} virtual steps/s (model rollouts), \
             per iteration: rollouts {:.2} s, real update {:.2} s, model rollouts {:.2} s, virtual update {:.2} s, total {:.2} s",
            real / n,
            virt / n,
            sums[0] / n,
            sums[1] / n,
            sums[2] / n,
            sums[3] / n,
            sums.iter().sum::<f64>() / n
        );
    }
}
