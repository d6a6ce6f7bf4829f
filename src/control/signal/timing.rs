//! The signal's timing: four phases (one entrance green at a time) in a fixed order, each a
//! green, a 3 s amber and the computed all-red, with greens and cycle by Webster's method
//! from the run's per-entrance flows and the measured saturation flow and lost time. All
//! intervals are whole 0.1 s steps; the cycle starts with the first phase's green at step 0.

use super::allred::all_red_steps;
use super::saturation::{LOST_TIME_PER_PHASE_S, SATURATION_FLOW_VPH};
use super::webster::{webster, webster_delay_s, WebsterError, WebsterInputs, WebsterPlan, PHASES};
use crate::control::following::can_stop_within;
use crate::scenario::params::DT_S;
use crate::scenario::Arm;
use std::fmt;

/// Amber (s).
pub const AMBER_S: f64 = 3.0;
/// Least displayed green (s).
pub const MIN_GREEN_S: f64 = 5.0;
/// Longest cycle (s).
pub const MAX_CYCLE_S: f64 = 120.0;
/// A driver at amber onset stops when it can at this braking or less (m/s^2).
pub const AMBER_STOP_DECEL_MPS2: f64 = 3.0;
/// At red, a driver still before the line stops when it can at this braking (m/s^2).
pub const RED_STOP_DECEL_MPS2: f64 = 5.0;
/// Drivers stop with their front this far before the stop line (m, *ours*): room for the
/// position noise, a few centimetres per step.
pub const STOP_MARGIN_M: f64 = 0.25;
/// A driver counts as still before the line while its front is less than this far past it
/// (m, *ours*): a driver that had to brake hard may creep up to the line itself, and must
/// not be taken for one in the box.
pub const LINE_SLACK_M: f64 = 0.5;
/// A driver slower than this (m/s) stands, and can always stay where it is.
pub const STANDING_MPS: f64 = 0.05;
/// Phase order (*ours*): counter-clockwise round the intersection, D (south) first.
pub const PHASE_ORDER: [Arm; PHASES] = [Arm::D, Arm::R, Arm::U, Arm::L];

/// Distance (m) before the stop line beyond which a driver's front must be for it to be
/// able to stop before the line braking at `decel_mps2` from `speed_mps` (in steps of
/// 0.1 s, see [`crate::control::following`]).
pub fn stop_distance_m(speed_mps: f64, decel_mps2: f64) -> f64 {
    let v = speed_mps.max(0.0);
    v * v / (2.0 * decel_mps2) + v * DT_S / 2.0
}

/// Whether a driver whose front is `front_gap_m` before the line can stop before it at
/// `decel_mps2` (the same bound as [`stop_distance_m`]). A driver that can aims to stop
/// [`STOP_MARGIN_M`] before the line, and uses the margin only when it must.
/// A standing driver always can.
pub fn can_stop_for(speed_mps: f64, front_gap_m: f64, decel_mps2: f64) -> bool {
    speed_mps < STANDING_MPS || can_stop_within(speed_mps, front_gap_m, decel_mps2)
}

/// What an entrance's signal shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Light {
    /// Go.
    Green,
    /// Stop if you comfortably can.
    Amber,
    /// Stop (all-red and the other phases).
    Red,
}

/// Why a signal could not be timed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    /// Webster's method refused the inputs.
    #[error(transparent)]
    Webster(#[from] WebsterError),
    /// An explicit green is not a valid duration.
    #[error("green of {0} s is not a duration of at least one step")]
    BadGreen(f64),
}

/// One fixed-time plan, in steps. Per-entrance arrays are in D, U, L, R order.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalTiming {
    green_steps: [u32; PHASES],
    amber_steps: u32,
    all_red_steps: u32,
    cycle_steps: u32,
    /// Step within the cycle at which each entrance's green starts.
    offset_steps: [u32; PHASES],
    /// The demand and Webster's plan it was timed from (`None` for explicit greens).
    webster: Option<(WebsterPlan, [f64; PHASES], f64, f64)>,
}

impl SignalTiming {
    /// Webster's timing for per-entrance flows (veh/h, D, U, L, R) with the saturation flow
    /// and lost time measured on this geometry.
    pub fn from_flows(flows_vph: [f64; PHASES]) -> Result<Self, SignalError> {
        Self::from_flows_with(flows_vph, SATURATION_FLOW_VPH, LOST_TIME_PER_PHASE_S)
    }

    /// Webster's timing with a given saturation flow (veh/h) and lost time per phase (s).
    pub fn from_flows_with(
        flows_vph: [f64; PHASES],
        saturation_vph: f64,
        lost_per_phase_s: f64,
    ) -> Result<Self, SignalError> {
        let amber_steps = steps(AMBER_S);
        let all_red = all_red_steps(amber_steps);
        let plan = webster(&WebsterInputs {
            flows_vph,
            saturation_vph,
            lost_per_phase_s,
            amber_s: AMBER_S,
            all_red_s: all_red as f64 * DT_S,
            min_green_s: MIN_GREEN_S,
            max_cycle_s: MAX_CYCLE_S,
            step_s: DT_S,
        })?;
        let mut timing = Self::build(plan.green_s.map(steps), amber_steps, all_red);
        timing.webster = Some((plan, flows_vph, saturation_vph, lost_per_phase_s));
        Ok(timing)
    }

    /// A timing with explicit greens (s, D, U, L, R; at least one step each), the usual
    /// amber and all-red (for measurements such as the saturation flow).
    pub fn with_greens(green_s: [f64; PHASES]) -> Result<Self, SignalError> {
        if let Some(&g) = green_s
            .iter()
            .find(|g| !(g.is_finite() && **g >= DT_S - 1e-9))
        {
            return Err(SignalError::BadGreen(g));
        }
        let amber_steps = steps(AMBER_S);
        Ok(Self::build(
            green_s.map(steps),
            amber_steps,
            all_red_steps(amber_steps),
        ))
    }

    fn build(green_steps: [u32; PHASES], amber_steps: u32, all_red_steps: u32) -> Self {
        let mut offset_steps = [0; PHASES];
        let mut t = 0;
        for arm in PHASE_ORDER {
            let k = arm as usize;
            offset_steps[k] = t;
            t += green_steps[k] + amber_steps + all_red_steps;
        }
        Self {
            green_steps,
            amber_steps,
            all_red_steps,
            cycle_steps: t,
            offset_steps,
            webster: None,
        }
    }

    /// What `arm`'s signal shows during step `cycle`.
    pub fn light(&self, cycle: u64, arm: Arm) -> Light {
        let k = arm as usize;
        let rel = self.phase_time_steps(cycle, arm);
        if rel < self.green_steps[k] {
            Light::Green
        } else if rel < self.green_steps[k] + self.amber_steps {
            Light::Amber
        } else {
            Light::Red
        }
    }

    /// Steps since `arm`'s green last started, at step `cycle`.
    pub fn phase_time_steps(&self, cycle: u64, arm: Arm) -> u32 {
        let c = u64::from(self.cycle_steps);
        let shifted = cycle % c + c - u64::from(self.offset_steps[arm as usize]);
        (shifted % c) as u32
    }

    /// Number of `arm`'s current (or last) green: the signal cycle its phase belongs to.
    pub fn phase_number(&self, cycle: u64, arm: Arm) -> u64 {
        let offset = u64::from(self.offset_steps[arm as usize]);
        (cycle + u64::from(self.cycle_steps) - offset) / u64::from(self.cycle_steps)
    }

    /// Cycle length (s).
    pub fn cycle_s(&self) -> f64 {
        f64::from(self.cycle_steps) * DT_S
    }

    /// Cycle length (steps).
    pub fn cycle_steps(&self) -> u32 {
        self.cycle_steps
    }

    /// Displayed green of `arm` (s).
    pub fn green_s(&self, arm: Arm) -> f64 {
        f64::from(self.green_steps[arm as usize]) * DT_S
    }

    /// Amber (s).
    pub fn amber_s(&self) -> f64 {
        f64::from(self.amber_steps) * DT_S
    }

    /// All-red after each amber (s).
    pub fn all_red_s(&self) -> f64 {
        f64::from(self.all_red_steps) * DT_S
    }

    /// Webster's plan the greens came from (`None` for explicit greens).
    pub fn webster_plan(&self) -> Option<&WebsterPlan> {
        self.webster.as_ref().map(|w| &w.0)
    }

    /// Webster's analytic delay (s per vehicle) of this timing at the flows it was timed
    /// for; `None` for explicit greens and at or over saturation.
    pub fn webster_delay_s(&self) -> Option<f64> {
        let (plan, flows, saturation, _) = self.webster.as_ref()?;
        webster_delay_s(plan, flows, *saturation)
    }
}

impl fmt::Display for SignalTiming {
    /// One line: cycle, greens in phase order, amber, all-red, and where they came from.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cycle {:.1} s, green", self.cycle_s())?;
        for arm in PHASE_ORDER {
            write!(f, " {} {:.1}", arm.letter(), self.green_s(arm))?;
        }
        write!(
            f,
            " s, amber {:.1} s, all-red {:.1} s",
            self.amber_s(),
            self.all_red_s()
        )?;
        if let Some((plan, _, saturation, lost)) = &self.webster {
            write!(
                f,
                " (Webster: Y {:.3}, L {:.1} s, C0 {:.1} s; s = {:.0} veh/h, l = {:.2} s/phase)",
                plan.flow_ratio_sum, plan.total_lost_s, plan.optimal_cycle_s, saturation, lost
            )?;
            match self.webster_delay_s() {
                Some(d) => write!(f, ", Webster delay {d:.1} s")?,
                None => write!(f, ", Webster delay n/a (x >= 1)")?,
            }
        }
        Ok(())
    }
}

fn steps(t_s: f64) -> u32 {
    (t_s / DT_S).round().max(0.0) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_sequence_and_intervals() {
        let t = SignalTiming::with_greens([10.0, 6.0, 5.0, 8.0]).unwrap();
        let ar = t.all_red_steps;
        assert_eq!(t.amber_steps, 30);
        let per = |g: u32| g + 30 + ar;
        assert_eq!(t.cycle_steps, per(100) + per(60) + per(50) + per(80));
        // D first, then R, U, L; exactly one entrance green or amber at any step.
        let mut order = Vec::new();
        for k in 0..u64::from(t.cycle_steps) * 2 {
            let lit: Vec<_> = Arm::ALL
                .iter()
                .filter(|&&a| t.light(k, a) != Light::Red)
                .collect();
            assert!(lit.len() <= 1, "step {k}: {lit:?}");
            for a in Arm::ALL {
                if t.light(k, a) == Light::Green && (k == 0 || t.light(k - 1, a) != Light::Green) {
                    order.push(a);
                }
            }
        }
        assert_eq!(order, [PHASE_ORDER, PHASE_ORDER].concat());
        // D: green 0..100, amber 100..130, then red; R's green starts after D's all-red.
        assert_eq!(t.light(99, Arm::D), Light::Green);
        assert_eq!(t.light(100, Arm::D), Light::Amber);
        assert_eq!(t.light(129, Arm::D), Light::Amber);
        assert_eq!(t.light(130, Arm::D), Light::Red);
        let r_start = u64::from(per(100));
        assert_eq!(t.light(r_start - 1, Arm::R), Light::Red);
        assert_eq!(t.light(r_start, Arm::R), Light::Green);
        assert_eq!(t.phase_number(r_start - 1, Arm::R), 0);
        assert_eq!(t.phase_number(r_start, Arm::R), 1);
        assert_eq!(t.phase_number(u64::from(t.cycle_steps), Arm::D), 2);
        assert!(SignalTiming::with_greens([0.0, 6.0, 5.0, 8.0]).is_err());
    }

    #[test]
    fn webster_timing_is_printed_with_its_delay() {
        let t = SignalTiming::from_flows_with([360.0, 180.0, 270.0, 90.0], 1800.0, 2.0).unwrap();
        let text = t.to_string();
        assert!(text.starts_with("cycle "), "{text}");
        assert!(text.contains("Webster delay"), "{text}");
        assert!(t
            .webster_delay_s()
            .is_some_and(|d| d > 0.0 && d < t.cycle_s()));
        assert!(t.green_s(Arm::R) >= MIN_GREEN_S - 1e-9);
        assert!(t.cycle_s() <= MAX_CYCLE_S + 1e-9);
    }

    #[test]
    fn stopping_distance_matches_the_stop_test() {
        for v in [2.0, 5.5, 8.3] {
            let d = stop_distance_m(v, 3.0);
            assert!(can_stop_for(v, d + 1e-9, 3.0) && !can_stop_for(v, d - 1e-3, 3.0));
        }
        // A standing driver can always stay, even a little past the line.
        assert!(can_stop_for(0.0, -0.1, 5.0) && !can_stop_for(1.0, -0.1, 5.0));
    }
}
