//! Timing shared by the benchmarks: each call is timed by the wall clock and by the calling
//! thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`). On a virtual or loaded machine the wall
//! clock's tail is mostly time the thread was not running (preemption, the hypervisor's
//! steal); the CPU time leaves that out, so the two side by side say how much of a p99 is
//! the code and how much the machine. Included with `#[path]` (benches are separate crates).

use std::time::Instant;

/// A wall-clock and a thread-CPU-time sample of one call (s).
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Wall-clock time (s).
    pub wall_s: f64,
    /// CPU time of the calling thread (s); NaN if the clock cannot be read.
    pub cpu_s: f64,
}

/// CPU time of the calling thread (s); NaN if the clock cannot be read.
pub fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec it is given, which lives on our stack.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

/// Times `f` both ways.
pub fn timed(f: impl FnOnce()) -> Sample {
    let (w0, c0) = (Instant::now(), thread_cpu_s());
    f();
    let cpu_s = thread_cpu_s() - c0;
    Sample {
        wall_s: w0.elapsed().as_secs_f64(),
        cpu_s,
    }
}

/// p50 and p99 (s) of one clock over `samples`, by the crate's nearest-rank rule.
pub struct Quantiles {
    /// Median (s).
    pub p50_s: f64,
    /// 99th percentile (s).
    pub p99_s: f64,
    /// Largest sample (s).
    pub max_s: f64,
}

fn quantiles(mut values: Vec<f64>) -> Quantiles {
    crossway::stats::sort(&mut values);
    Quantiles {
        p50_s: crossway::stats::nearest_rank(&values, 0.5),
        p99_s: crossway::stats::nearest_rank(&values, 0.99),
        max_s: values.last().copied().unwrap_or(f64::NAN),
    }
}

/// Prints p50, p99 and max of wall and CPU time on one line; returns (wall, cpu).
pub fn report(name: &str, samples: &[Sample]) -> (Quantiles, Quantiles) {
    let wall = quantiles(samples.iter().map(|s| s.wall_s).collect());
    let cpu = quantiles(samples.iter().map(|s| s.cpu_s).collect());
    let us = |x: f64| x * 1e6;
    println!(
        "{name:<52} wall p50 {:>7.2} p99 {:>8.2} max {:>9.2} | cpu p50 {:>7.2} p99 {:>7.2} max {:>8.2} us (n = {})",
        us(wall.p50_s),
        us(wall.p99_s),
        us(wall.max_s),
        us(cpu.p50_s),
        us(cpu.p99_s),
        us(cpu.max_s),
        samples.len()
    );
    (wall, cpu)
}

/// The least wall time of each scene over its repeats (`samples[i]` timed scene
/// `i % scenes`), printed as their median and largest: what the code itself costs on its
/// cheapest and dearest scenes. A p99 far above that largest least time is the machine's
/// (other work, the hypervisor), not a costly scene.
#[allow(dead_code)]
pub fn report_scene_floor(name: &str, samples: &[Sample], scenes: usize) {
    if scenes == 0 || samples.len() < scenes {
        return;
    }
    let mut least = vec![f64::INFINITY; scenes];
    for (i, s) in samples.iter().enumerate() {
        least[i % scenes] = least[i % scenes].min(s.wall_s);
    }
    let q = quantiles(least);
    println!(
        "{name:<52} each scene's least wall time: p50 {:>7.2} max {:>8.2} us ({scenes} scenes)",
        q.p50_s * 1e6,
        q.max_s * 1e6
    );
}
