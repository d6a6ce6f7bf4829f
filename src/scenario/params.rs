//! The fixed numbers of the world (docs/scenario.md). Every module reads them from here.

/// Lane width `w` (m), one lane per direction (authors' code).
pub const LANE_WIDTH_M: f64 = 4.0;
/// Half side `B` of the square conflict zone ("the box"), |x|,|y| <= B (ours).
pub const BOX_HALF_M: f64 = 6.0;
/// Approach length `A` before the box entry (ours): routes start 50 m from the centre.
pub const APPROACH_M: f64 = 44.0;
/// Exit leg length `E` after the box exit (ours).
pub const EXIT_LEG_M: f64 = 30.0;
/// Vehicle body length `l` (m), reference point at its centre.
pub const VEHICLE_LENGTH_M: f64 = 4.7;
/// Vehicle body width (m).
pub const VEHICLE_WIDTH_M: f64 = 2.0;
/// Control and simulation time step `tau` (s).
pub const DT_S: f64 = 0.1;
/// Acceleration command bound (m/s^2): commands are clipped to [-A_MAX, A_MAX].
pub const ACCEL_MAX_MPS2: f64 = 5.0;
/// Highest speed (m/s); the lowest is 0.
pub const SPEED_MAX_MPS: f64 = 10.0;
/// Default noise gain `c1` of `sigma = c1 * v * tau + c2` (paper).
pub const NOISE_C1_DEFAULT: f64 = 1.0 / 30.0;
/// Noise floor `c2` (m) of `sigma` (paper).
pub const NOISE_C2_M: f64 = 2e-7;
/// Episode cut (steps): 600 steps = 60 s.
pub const MAX_EPISODE_STEPS: u32 = 600;
/// Vehicles in the paper's scenario (one per slot).
pub const SLOT_COUNT: usize = 8;
/// Spawn distance range `r` from the intersection centre along the approach (m).
pub const SPAWN_DISTANCE_RANGE_M: (f64, f64) = (15.0, 30.0);
/// Spawn speed range (km/h).
pub const SPAWN_SPEED_RANGE_KMH: (f64, f64) = (20.0, 30.0);
/// Least distance between the centres of the two vehicles of one entrance at spawn (m).
pub const SPAWN_MIN_GAP_M: f64 = 7.0;
/// Most vehicles one simulator holds (passed set is a 64-bit mask).
pub const MAX_VEHICLES: usize = 64;

/// Reward per step (paper Table II).
pub const REWARD_STEP: f64 = -1.0;
/// Extra reward for each vehicle that passed in the step.
pub const REWARD_PASS: f64 = 10.0;
/// Extra reward when the last vehicle passed (good terminal).
pub const REWARD_ALL_PASSED: f64 = 50.0;
/// Extra penalty of a collision step (bad terminal): the step earns -1 - 50 and nothing else.
pub const REWARD_COLLISION: f64 = -50.0;

/// Parameters of a simulator instance that may vary between experiments.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldParams {
    /// Noise gain `c1` (dimensionless); 0 gives the prior model.
    pub noise_c1: f64,
    /// Noise floor `c2` (m).
    pub noise_c2_m: f64,
    /// Episode cut in steps.
    pub max_steps: u32,
}

impl Default for WorldParams {
    fn default() -> Self {
        Self {
            noise_c1: NOISE_C1_DEFAULT,
            noise_c2_m: NOISE_C2_M,
            max_steps: MAX_EPISODE_STEPS,
        }
    }
}

impl WorldParams {
    /// The same world without noise: the prior model of MA-PPO and the MPC.
    pub fn prior_model(&self) -> Self {
        Self {
            noise_c1: 0.0,
            noise_c2_m: 0.0,
            ..*self
        }
    }
}
