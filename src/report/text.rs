//! The latency report as text for a terminal, compute times side by side like
//! the paper's Table IV.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::latency::LatencyReport;
use super::stats::Stats;
use super::supervision::Supervision;
use crate::scenario::params::DT_S;

/// Seconds with three significant figures, in ms (µs below 0.1 ms); "-" when missing.
fn ms(x: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    let (v, unit) = if x.abs() < 1e-4 {
        (x * 1e6, "µs")
    } else {
        (x * 1e3, "ms")
    };
    let decimals = if v.abs() >= 100.0 {
        1
    } else if v.abs() >= 10.0 {
        2
    } else {
        3
    };
    format!("{v:.decimals$} {unit}")
}

/// A variance in s^2, scientific ("-" when missing).
fn var_s2(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3e} s^2")
    } else {
        "-".into()
    }
}

/// A ratio "123x" ("-" when missing).
fn times(x: f64) -> String {
    if !x.is_finite() {
        "-".into()
    } else if x >= 100.0 {
        format!("{x:.0}x")
    } else {
        format!("{x:.2}x")
    }
}

/// "a 3, b 1" of a count map ("none" when empty).
fn counts(map: &BTreeMap<String, usize>) -> String {
    if map.is_empty() {
        return "none".into();
    }
    let mut v: Vec<_> = map.iter().collect();
    v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    v.iter()
        .map(|(k, n)| {
            let k = if k.is_empty() { "(empty)" } else { k.as_str() };
            format!("{k} {n}")
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// One indented "count  reason" line per reason, most frequent first.
fn reason_lines(out: &mut String, by_reason: &BTreeMap<String, usize>) {
    let mut v: Vec<_> = by_reason.iter().collect();
    v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    for (reason, n) in v {
        let _ = writeln!(out, "  {n:>6}  {reason}");
    }
}

/// `p50 .. p99 .. max` of a sample in ms, with its count.
fn spread(s: &Stats) -> String {
    if s.is_empty() {
        return "no samples".into();
    }
    format!(
        "p50 {}  p99 {}  max {}  (mean {}, n = {})",
        ms(s.p50),
        ms(s.p99),
        ms(s.max),
        ms(s.mean),
        s.n
    )
}

/// What the safety supervisor did (one line when it never ran).
fn supervision_lines(out: &mut String, s: &Supervision) {
    if s.cycles == 0 {
        let _ = writeln!(
            out,
            "Safety supervisor: did not run ({} cycles with vehicles unsupervised)",
            s.unsupervised_cycles
        );
        return;
    }
    let unsupervised = if s.unsupervised_cycles > 0 {
        format!(", {} cycles unsupervised", s.unsupervised_cycles)
    } else {
        String::new()
    };
    let _ = writeln!(
        out,
        "Safety supervisor: {} cycles{unsupervised}; {} commands replaced in {} cycles, {} vehicle-cycles outside the safe set (braked)",
        s.cycles, s.replaced, s.cycles_with_intervention, s.unsafe_vehicle_cycles
    );
    let top: Vec<String> = s
        .top_vehicles
        .iter()
        .map(|(id, n)| format!("{id} {n}"))
        .collect();
    if !top.is_empty() {
        let _ = writeln!(
            out,
            "  vehicles replaced: {}; most: {}",
            s.vehicles_replaced,
            top.join(", ")
        );
    }
    let _ = writeln!(out, "  compute per cycle: {}", spread(&s.compute_s));
}

/// Table IV: one column per controller, the ratio in the last.
fn compute_table(out: &mut String, policy: &Stats, vics: &Stats, ratio: Option<[f64; 5]>) {
    let _ = writeln!(
        out,
        "  {:<10} {:>16} {:>16} {:>12}",
        "", "policy", "VICS", "VICS/policy"
    );
    let r = |i: usize| ratio.map(|r| times(r[i])).unwrap_or_else(|| "-".into());
    let rows: [(&str, String, String, String); 6] = [
        (
            "cycles",
            policy.n.to_string(),
            vics.n.to_string(),
            String::new(),
        ),
        ("mean", ms(policy.mean), ms(vics.mean), r(0)),
        (
            "variance",
            var_s2(policy.variance),
            var_s2(vics.variance),
            r(1),
        ),
        ("p50", ms(policy.p50), ms(vics.p50), r(2)),
        ("p99", ms(policy.p99), ms(vics.p99), r(3)),
        ("max", ms(policy.max), ms(vics.max), r(4)),
    ];
    for (name, a, b, c) in rows {
        let _ = writeln!(out, "  {name:<10} {a:>16} {b:>16} {c:>12}");
    }
}

/// Renders the report for a terminal.
pub fn render(r: &LatencyReport) -> String {
    let mut out = String::new();
    let info = &r.recording;
    let _ = writeln!(out, "Crossway latency report: {}", info.path);
    match &info.truncated {
        Some(why) => {
            let _ = writeln!(
                out,
                "  TRUNCATED recording ({why}): the report covers the {} messages it holds.",
                info.messages
            );
        }
        None => {
            let _ = writeln!(out, "  complete recording, {} messages.", info.messages);
        }
    }
    let undecodable: usize = info.undecodable.values().sum();
    let _ = writeln!(
        out,
        "  {:.1} s recorded: {} cycles ({} with vehicles), {} vehicle states, {} commands{}",
        info.duration_s,
        r.cycles,
        r.cycles_with_vehicles,
        r.vehicle_states,
        r.commands,
        if undecodable > 0 {
            format!(", {undecodable} undecodable messages skipped")
        } else {
            String::new()
        }
    );

    let same = &r.same_states;
    let _ = writeln!(out);
    if same.cycles > 0 {
        let _ = writeln!(
            out,
            "Compute time per cycle on the same states: the {} cycles the policy decided, VICS timed alongside:",
            same.cycles
        );
        let q = same.vics_over_policy;
        compute_table(
            &mut out,
            &same.policy_compute_s,
            &same.vics_compute_s,
            Some([q.mean, q.variance, q.p50, q.p99, q.max]),
        );
        if r.policy_compute_s.n != same.cycles || r.vics_compute_s.n != same.cycles {
            let _ = writeln!(
                out,
                "All cycles where each ran (the policy's include its refusals):"
            );
            compute_table(&mut out, &r.policy_compute_s, &r.vics_compute_s, None);
        }
    } else {
        let _ = writeln!(
            out,
            "Compute time per cycle (no cycle decided by the policy with VICS timed alongside by --shadow-vics):"
        );
        compute_table(&mut out, &r.policy_compute_s, &r.vics_compute_s, None);
    }

    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Cycle latency (decision instant -> last command published): {}",
        spread(&r.cycle_latency_s)
    );
    let _ = writeln!(
        out,
        "State age at decision ({}): {}",
        r.state_age_basis,
        spread(&r.state_age_s)
    );
    if let Some(sv) = &r.served {
        let d = &sv.road_delay_s;
        let _ = writeln!(
            out,
            "Open traffic: {} vehicles seen, {} served; road delay (first state to passing, minus free flow) mean {:.2} s, p50 {:.2} s, p99 {:.2} s, max {:.2} s",
            sv.seen, sv.served, d.mean, d.p50, d.p99, d.max
        );
    }
    let _ = writeln!(out, "Cycles decided by: {}", counts(&r.controllers));
    let cl = &r.clamp;
    let _ = writeln!(
        out,
        "Output clamp into [-5, 5] m/s^2: {} commands clamped in {} cycles; recorded commands outside the range: {}",
        cl.clamped_commands, cl.cycles, cl.commands_outside_limit
    );
    supervision_lines(&mut out, &r.supervisor);

    let dm = &r.deadline_misses;
    let per_episode: Vec<String> = dm
        .per_episode
        .iter()
        .filter(|e| e.deadline_misses > 0)
        .map(|e| {
            format!(
                "#{} (seed {}): {}",
                e.episode_index, e.seed, e.deadline_misses
            )
        })
        .collect();
    let _ = writeln!(
        out,
        "Deadline misses: coordinator {} (cumulative); vehicles {} stale steps over {} episodes{}",
        dm.coordinator_cumulative,
        dm.vehicle_stale_steps,
        dm.per_episode.len(),
        if per_episode.is_empty() {
            String::new()
        } else {
            format!(" [{}]", per_episode.join(", "))
        }
    );
    let fb = &r.fallbacks;
    let _ = writeln!(
        out,
        "Fallbacks: {} cycles, decided instead by: {}",
        fb.cycles,
        counts(&fb.by_controller)
    );
    reason_lines(&mut out, &fb.by_reason);
    let rj = &r.rejected;
    let _ = writeln!(
        out,
        "Rejected inputs: {} recorded (coordinator count {})",
        rj.total, rj.coordinator_cumulative
    );
    reason_lines(&mut out, &rj.by_reason);

    let ep = &r.episodes;
    let len = |x: f64| {
        if x.is_finite() {
            format!("{x:.1} steps ({:.2} s)", x * DT_S)
        } else {
            "-".into()
        }
    };
    let _ = writeln!(
        out,
        "Episodes: {} seen: success {}, collision {}, timeout {}{}; mean length of successes {}, of all {}",
        ep.count,
        ep.successes,
        ep.collisions,
        ep.timeouts,
        if ep.other > 0 {
            format!(", {} other", ep.other)
        } else {
            String::new()
        },
        len(ep.mean_length),
        len(ep.mean_length_all)
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_units() {
        assert_eq!(ms(0.00417), "4.170 ms");
        assert_eq!(ms(5.83e-6), "5.830 µs");
        assert_eq!(ms(1e-4), "0.100 ms");
        assert_eq!(ms(1.6456), "1645.6 ms");
        assert_eq!(ms(f64::NAN), "-");
        assert_eq!(times(394.6), "395x");
        assert_eq!(times(2.5), "2.50x");
        let mut m = BTreeMap::new();
        m.insert("b".to_string(), 1);
        m.insert("a".to_string(), 3);
        m.insert(String::new(), 3);
        assert_eq!(counts(&m), "(empty) 3, a 3, b 1");
        assert_eq!(counts(&BTreeMap::new()), "none");
    }
}
