//! Webster's method for a fixed-time signal: the cycle length that minimises delay and the
//! green splits in proportion to the phases' flow ratios (Webster, "Traffic signal
//! settings", Road Research Technical Paper 39, 1958), with a minimum green and a longest
//! cycle, and Webster's analytic delay of the resulting plan. Pure functions of their inputs.
//!
//! Notation: `q_i` the flow of phase `i`, `s` the saturation flow of an approach, `y_i = q_i/s`,
//! `Y = sum y_i`; `l` the lost time of a phase (start-up plus clearance, measured), `L` the
//! cycle's total lost time `sum (l + all-red)`; displayed green `G`, effective green
//! `g = G + amber - l`; cycle `C = sum (G + amber + all-red) = sum g + L`.

/// Phases of the signal: one per entrance.
pub const PHASES: usize = 4;

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WebsterError {
    /// An input is negative, zero where it must not be, or not finite.
    #[error("Webster inputs invalid: {0}")]
    Invalid(String),
}

/// What Webster's method needs (one phase per entrance, in the caller's entrance order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WebsterInputs {
    /// Flow of each phase (veh/h).
    pub flows_vph: [f64; PHASES],
    /// Saturation flow of one approach (veh/h of green), measured.
    pub saturation_vph: f64,
    /// Lost time of one phase `l` (s): start-up plus clearance, measured (may be negative).
    pub lost_per_phase_s: f64,
    /// Amber (s).
    pub amber_s: f64,
    /// All-red after each amber (s).
    pub all_red_s: f64,
    /// Least displayed green (s).
    pub min_green_s: f64,
    /// Longest cycle (s).
    pub max_cycle_s: f64,
    /// Time step the plan is rounded to (s).
    pub step_s: f64,
}

/// A fixed-time plan by Webster's method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WebsterPlan {
    /// Flow ratio `y_i = q_i / s` of each phase.
    pub flow_ratios: [f64; PHASES],
    /// Their sum `Y`.
    pub flow_ratio_sum: f64,
    /// Total lost time of the cycle `L` (s).
    pub total_lost_s: f64,
    /// Webster's optimum `C0 = (1.5 max(L, 0) + 5) / (1 - Y)` (s; infinite when `Y >= 1`).
    pub optimal_cycle_s: f64,
    /// Cycle used (s): `C0` within [every phase at its minimum green, the longest cycle],
    /// rounded to a step.
    pub cycle_s: f64,
    /// Displayed green of each phase (s), whole steps, at least the minimum green.
    pub green_s: [f64; PHASES],
    /// Effective green of each phase `g = G + amber - l` (s).
    pub effective_green_s: [f64; PHASES],
}

/// Webster's cycle and splits for `inputs` (see the module doc). The splits share the
/// effective green `C - L` in proportion to `y_i`; a phase below the minimum green gets the
/// minimum and the others share the rest (equally when no phase has any flow). Greens are
/// rounded to whole steps by largest remainder, so that they add up to the rounded cycle.
pub fn webster(inputs: &WebsterInputs) -> Result<WebsterPlan, WebsterError> {
    validate(inputs)?;
    let i = inputs;
    let s_vph = i.saturation_vph;
    let flow_ratios = i.flows_vph.map(|q| q / s_vph);
    let y_sum: f64 = flow_ratios.iter().sum();
    let intergreen_s = i.amber_s + i.all_red_s;
    let total_lost_s = PHASES as f64 * (i.lost_per_phase_s + i.all_red_s);
    // The formula assumes a lost time >= 0; drivers that lose less than nothing (see
    // `saturation`) are given none in it, while the splits keep the measured value.
    let optimal_cycle_s = if y_sum < 1.0 {
        (1.5 * total_lost_s.max(0.0) + 5.0) / (1.0 - y_sum)
    } else {
        f64::INFINITY
    };
    let min_cycle_s = PHASES as f64 * (i.min_green_s + intergreen_s);
    if min_cycle_s > i.max_cycle_s {
        return Err(WebsterError::Invalid(format!(
            "the minimum greens need a {min_cycle_s} s cycle, longer than the longest {} s",
            i.max_cycle_s
        )));
    }
    let cycle_s = round_to_step(optimal_cycle_s.clamp(min_cycle_s, i.max_cycle_s), i.step_s)
        .max(round_up_to_step(min_cycle_s, i.step_s));
    let min_effective_s = i.min_green_s + i.amber_s - i.lost_per_phase_s;
    let effective = split_effective_green(cycle_s - total_lost_s, &flow_ratios, min_effective_s);
    let exact_green = effective.map(|g| g - i.amber_s + i.lost_per_phase_s);
    let green_s = round_greens(
        exact_green,
        cycle_s - PHASES as f64 * intergreen_s,
        i.step_s,
    );
    let effective_green_s = green_s.map(|g| g + i.amber_s - i.lost_per_phase_s);
    Ok(WebsterPlan {
        flow_ratios,
        flow_ratio_sum: y_sum,
        total_lost_s,
        optimal_cycle_s,
        cycle_s,
        green_s,
        effective_green_s,
    })
}

/// Webster's average delay per vehicle (s) of a plan, flow-weighted over the phases:
/// `d = C (1 - λ)^2 / (2 (1 - λ x)) + x^2 / (2 q (1 - x)) - 0.65 (C / q^2)^(1/3) x^(2 + 5 λ)`
/// with `λ = g / C`, `x = q / (λ s)`, `q` and `s` in veh/s. `None` when some phase with flow
/// is at or over saturation (`x >= 1`), where the formula does not hold, or without flow.
pub fn webster_delay_s(
    plan: &WebsterPlan,
    flows_vph: &[f64; PHASES],
    saturation_vph: f64,
) -> Option<f64> {
    let c = plan.cycle_s;
    let s = saturation_vph / 3600.0;
    let (mut weighted, mut total_q) = (0.0, 0.0);
    for (k, &q_vph) in flows_vph.iter().enumerate() {
        let q = q_vph / 3600.0;
        if q <= 0.0 {
            continue;
        }
        let lambda = plan.effective_green_s[k] / c;
        let x = q / (lambda * s);
        if !(lambda > 0.0 && x < 1.0) {
            return None;
        }
        let uniform = c * (1.0 - lambda).powi(2) / (2.0 * (1.0 - lambda * x));
        let random = x * x / (2.0 * q * (1.0 - x));
        let correction = 0.65 * (c / (q * q)).cbrt() * x.powf(2.0 + 5.0 * lambda);
        weighted += q * (uniform + random - correction);
        total_q += q;
    }
    (total_q > 0.0).then(|| weighted / total_q)
}

fn validate(i: &WebsterInputs) -> Result<(), WebsterError> {
    let bad = |what: &str, v: f64| WebsterError::Invalid(format!("{what} = {v}"));
    for (k, &q) in i.flows_vph.iter().enumerate() {
        if !(q.is_finite() && q >= 0.0) {
            return Err(bad(&format!("flow of phase {k} (veh/h)"), q));
        }
    }
    let positive = [
        ("saturation flow (veh/h)", i.saturation_vph),
        ("longest cycle (s)", i.max_cycle_s),
        ("step (s)", i.step_s),
    ];
    for (what, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(what, v));
        }
    }
    if !i.lost_per_phase_s.is_finite() {
        return Err(bad("lost time per phase (s)", i.lost_per_phase_s));
    }
    let non_negative = [
        ("amber (s)", i.amber_s),
        ("all-red (s)", i.all_red_s),
        ("minimum green (s)", i.min_green_s),
    ];
    for (what, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(what, v));
        }
    }
    Ok(())
}

/// Shares `available_s` of effective green in proportion to `ratios`, none below `min_s`.
fn split_effective_green(available_s: f64, ratios: &[f64; PHASES], min_s: f64) -> [f64; PHASES] {
    let mut fixed = [false; PHASES];
    let mut green = [0.0; PHASES];
    loop {
        let n_fixed = fixed.iter().filter(|&&f| f).count();
        let rest_s = available_s - n_fixed as f64 * min_s;
        let free_ratio: f64 = (0..PHASES).filter(|&k| !fixed[k]).map(|k| ratios[k]).sum();
        let n_free = (PHASES - n_fixed) as f64;
        let mut changed = false;
        for k in 0..PHASES {
            if fixed[k] {
                green[k] = min_s;
                continue;
            }
            green[k] = if free_ratio > 0.0 {
                rest_s * ratios[k] / free_ratio
            } else {
                rest_s / n_free
            };
            if green[k] < min_s {
                fixed[k] = true;
                changed = true;
            }
        }
        if !changed || fixed.iter().all(|&f| f) {
            for k in 0..PHASES {
                if fixed[k] {
                    green[k] = min_s;
                }
            }
            return green;
        }
    }
}

/// Rounds greens to whole steps so that they add up to `total_s` (largest remainder).
fn round_greens(exact_s: [f64; PHASES], total_s: f64, step_s: f64) -> [f64; PHASES] {
    let total_steps = (total_s / step_s).round() as i64;
    let mut steps = exact_s.map(|g| ((g / step_s) + 1e-9).floor() as i64);
    let mut left = total_steps - steps.iter().sum::<i64>();
    let mut order: Vec<usize> = (0..PHASES).collect();
    order.sort_by(|&a, &b| {
        let ra = exact_s[a] / step_s - steps[a] as f64;
        let rb = exact_s[b] / step_s - steps[b] as f64;
        rb.total_cmp(&ra).then(a.cmp(&b))
    });
    for &k in order.iter().cycle().take(PHASES * 4) {
        if left <= 0 {
            break;
        }
        steps[k] += 1;
        left -= 1;
    }
    steps.map(|n| n as f64 * step_s)
}

fn round_to_step(t_s: f64, step_s: f64) -> f64 {
    (t_s / step_s).round() * step_s
}

fn round_up_to_step(t_s: f64, step_s: f64) -> f64 {
    (t_s / step_s - 1e-9).ceil() * step_s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(flows_vph: [f64; PHASES]) -> WebsterInputs {
        WebsterInputs {
            flows_vph,
            saturation_vph: 1800.0,
            lost_per_phase_s: 2.0,
            amber_s: 3.0,
            all_red_s: 1.0,
            min_green_s: 5.0,
            max_cycle_s: 120.0,
            step_s: 0.1,
        }
    }

    #[test]
    fn hand_computed_plan() {
        // y = 0.2, 0.1, 0.15, 0.05 (Y = 0.5); L = 4 (2 + 1) = 12 s; C0 = (18 + 5) / 0.5 = 46 s.
        // Effective green 34 s in proportion to y: 13.6, 6.8, 10.2, 3.4; the last is below
        // the minimum 5 + 3 - 2 = 6 s, so it gets 6 and the others share 28 s:
        // 12.444, 6.222, 9.333. Displayed G = g - 1: 11.444, 5.222, 8.333, 5; to steps by
        // largest remainder within 46 - 16 = 30 s: 11.5, 5.2, 8.3, 5.0.
        let plan = webster(&inputs([360.0, 180.0, 270.0, 90.0])).unwrap();
        assert!((plan.flow_ratio_sum - 0.5).abs() < 1e-12);
        assert!((plan.total_lost_s - 12.0).abs() < 1e-12);
        assert!((plan.optimal_cycle_s - 46.0).abs() < 1e-9);
        assert!((plan.cycle_s - 46.0).abs() < 1e-9);
        for (got, want) in plan.green_s.iter().zip([11.5, 5.2, 8.3, 5.0]) {
            assert!((got - want).abs() < 1e-9, "{:?}", plan.green_s);
        }
        let sum: f64 = plan.green_s.iter().sum::<f64>() + 4.0 * 4.0;
        assert!((sum - plan.cycle_s).abs() < 1e-9);
    }

    #[test]
    fn hand_computed_delay() {
        // One loaded phase: C = 60, g = 27 (lambda 0.45), q = 360 veh/h = 0.1 veh/s,
        // s = 0.5 veh/s, x = 0.4444: 11.34375 + 1.77778 - 0.37629 = 12.7452 s.
        let plan = WebsterPlan {
            flow_ratios: [0.2, 0.0, 0.0, 0.0],
            flow_ratio_sum: 0.2,
            total_lost_s: 0.0,
            optimal_cycle_s: 60.0,
            cycle_s: 60.0,
            green_s: [26.0, 5.0, 5.0, 5.0],
            effective_green_s: [27.0, 6.0, 6.0, 6.0],
        };
        let d = webster_delay_s(&plan, &[360.0, 0.0, 0.0, 0.0], 1800.0).unwrap();
        assert!((d - 12.74524).abs() < 1e-4, "{d}");
        // At or over saturation the formula does not apply.
        assert!(webster_delay_s(&plan, &[900.0, 0.0, 0.0, 0.0], 1800.0).is_none());
        assert!(webster_delay_s(&plan, &[0.0; 4], 1800.0).is_none());
    }

    #[test]
    fn heavy_demand_hits_the_longest_cycle_and_light_demand_the_minimum_greens() {
        let heavy = webster(&inputs([500.0, 500.0, 500.0, 500.0])).unwrap();
        assert!(heavy.optimal_cycle_s.is_infinite());
        assert_eq!(heavy.cycle_s, 120.0);
        for g in heavy.green_s {
            assert!((g - 26.0).abs() < 1e-9, "{:?}", heavy.green_s);
        }
        let none = webster(&inputs([0.0; 4])).unwrap();
        assert!((none.cycle_s - 36.0).abs() < 1e-9, "{}", none.cycle_s);
        assert_eq!(none.green_s, [5.0; 4]);
    }

    #[test]
    fn a_negative_lost_time_counts_as_none_in_the_cycle_formula() {
        let mut i = inputs([360.0, 180.0, 270.0, 90.0]);
        i.lost_per_phase_s = -2.0;
        let plan = webster(&i).unwrap();
        // L = 4 (-2 + 1) = -4 s; C0 = 5 / 0.5 = 10 s, below the 4 (5 + 4) = 36 s minimum.
        assert!((plan.total_lost_s + 4.0).abs() < 1e-12);
        assert!((plan.optimal_cycle_s - 10.0).abs() < 1e-9);
        assert!((plan.cycle_s - 36.0).abs() < 1e-9);
        // Effective greens still add up to C - L.
        let g: f64 = plan.effective_green_s.iter().sum();
        assert!((g - 40.0).abs() < 1e-9, "{g}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let mut i = inputs([100.0; 4]);
        i.flows_vph[2] = f64::NAN;
        assert!(webster(&i).is_err());
        let mut i = inputs([100.0; 4]);
        i.saturation_vph = 0.0;
        assert!(webster(&i).is_err());
        let mut i = inputs([100.0; 4]);
        i.max_cycle_s = 20.0;
        assert!(webster(&i).is_err());
    }
}
