//! Open-traffic demand (docs/scenario.md "Open traffic"): Poisson arrivals at each entrance from a
//! total flow, entrance shares and movement shares, drawn from a random stream of their own.
//!
//! Generator (fixed, documented): `ChaCha8Rng::seed_from_u64(seed)` on stream
//! [`ARRIVAL_STREAM`]. The four entrance processes are drawn as their superposition: one
//! Poisson process of the total rate `Q / 3600` per second whose arrivals pick their entrance
//! by the entrance shares (a thinned Poisson process is Poisson, so each entrance gets a
//! Poisson process of rate `share * Q`, independent of the others). Per arrival, in this
//! order: `u1 = random::<f64>()`, the gap `-ln(1 - u1) / rate` (s) since the previous arrival
//! (the first one counts from t = 0); `u2`, the entrance (first whose cumulative share in
//! D, U, L, R order exceeds `u2`); `u3`, the movement (left, straight, right, same rule);
//! then `v0 = random_range(20.0..30.0)` km/h / 3.6. Arrivals are numbered 0, 1, ... in time
//! order (the *arrival index*).

use crate::scenario::episode::EpisodeRng;
use crate::scenario::params::{DT_S, SPAWN_SPEED_RANGE_KMH};
use crate::scenario::route::{Arm, Route};
use rand::{Rng, SeedableRng};

/// Stream of the run's generator that draws arrivals (vehicle noise uses streams from
/// [`super::VEHICLE_NOISE_STREAM_BASE`] on).
pub const ARRIVAL_STREAM: u64 = 0;

/// Default movement shares per entrance: left, straight, right (docs/scenario.md).
pub const MOVEMENT_SHARES_DEFAULT: [f64; 3] = [0.25, 0.5, 0.25];

/// Entrances in the order every per-entrance array of open traffic uses: D, U, L, R
/// (`Arm as usize`).
pub const ENTRANCES: [Arm; 4] = Arm::ALL;

/// Index of an entrance in per-entrance arrays (D 0, U 1, L 2, R 3).
pub fn entrance_index(arm: Arm) -> usize {
    arm as usize
}

/// What a vehicle does at the intersection (right-hand traffic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Movement {
    /// Left turn (radius 8 m).
    Left,
    /// Straight on.
    Straight,
    /// Right turn (radius 4 m).
    Right,
}

impl Movement {
    /// The three movements in the order of the movement shares.
    pub const ALL: [Movement; 3] = [Movement::Left, Movement::Straight, Movement::Right];

    /// The route of this movement from `entrance`.
    pub fn route_from(self, entrance: Arm) -> Route {
        use Movement::{Left, Right, Straight};
        match (entrance, self) {
            (Arm::D, Left) => Route::DL,
            (Arm::D, Straight) => Route::DU,
            (Arm::D, Right) => Route::DR,
            (Arm::U, Left) => Route::UR,
            (Arm::U, Straight) => Route::UD,
            (Arm::U, Right) => Route::UL,
            (Arm::L, Left) => Route::LU,
            (Arm::L, Straight) => Route::LR,
            (Arm::L, Right) => Route::LD,
            (Arm::R, Left) => Route::RD,
            (Arm::R, Straight) => Route::RL,
            (Arm::R, Right) => Route::RU,
        }
    }
}

/// Why a demand was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemandError {
    /// The total flow is negative or not a number.
    #[error("total flow must be a finite number >= 0 veh/h, got {0}")]
    Flow(f64),
    /// Shares must be finite, >= 0 and not all zero.
    #[error("{what} shares must be finite, >= 0 and not all zero, got {shares:?}")]
    Shares {
        /// Which shares (`entrance` or `movement`).
        what: &'static str,
        /// The values given.
        shares: Vec<f64>,
    },
}

/// The demand of a run: total flow, entrance shares (D, U, L, R) and movement shares
/// (left, straight, right, the same at every entrance). Shares are normalised to sum 1.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Demand {
    /// Total flow `Q` over all entrances (veh/h).
    pub total_flow_vph: f64,
    /// Share of each entrance, D, U, L, R (sum 1).
    pub entrance_shares: [f64; 4],
    /// Share of each movement, left, straight, right (sum 1).
    pub movement_shares: [f64; 3],
}

impl Demand {
    /// docs/scenario.md defaults: `Q / 4` per entrance, left 0.25, straight 0.5, right 0.25.
    pub fn new(total_flow_vph: f64) -> Result<Self, DemandError> {
        Self::with_shares(total_flow_vph, [0.25; 4], MOVEMENT_SHARES_DEFAULT)
    }

    /// A demand with explicit shares (normalised here).
    pub fn with_shares(
        total_flow_vph: f64,
        entrance_shares: [f64; 4],
        movement_shares: [f64; 3],
    ) -> Result<Self, DemandError> {
        if !total_flow_vph.is_finite() || total_flow_vph < 0.0 {
            return Err(DemandError::Flow(total_flow_vph));
        }
        Ok(Self {
            total_flow_vph,
            entrance_shares: normalised("entrance", entrance_shares)?,
            movement_shares: normalised("movement", movement_shares)?,
        })
    }

    /// Flow of each entrance, D, U, L, R (veh/h): what a signal times its greens from.
    pub fn entrance_flows_vph(&self) -> [f64; 4] {
        self.entrance_shares.map(|s| s * self.total_flow_vph)
    }
}

fn normalised<const N: usize>(
    what: &'static str,
    shares: [f64; N],
) -> Result<[f64; N], DemandError> {
    let sum: f64 = shares.iter().sum();
    if shares.iter().any(|s| !s.is_finite() || *s < 0.0) || sum <= 0.0 {
        return Err(DemandError::Shares {
            what,
            shares: shares.to_vec(),
        });
    }
    Ok(shares.map(|s| s / sum))
}

/// One arrival of the run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Arrival {
    /// Arrival index (0, 1, ... in time order): the vehicle's key for the whole run.
    pub index: usize,
    /// Arrival time (s since the run started).
    pub time_s: f64,
    /// Step at which the vehicle joins its entry queue: the first step at or after its
    /// arrival time (`ceil(time_s / 0.1 s)`); its delay counts from there.
    pub join_step: u64,
    /// Route (entrance and movement).
    pub route: Route,
    /// Desired entry speed `v0` (m/s).
    pub v0_mps: f64,
}

/// The run's arrivals in time order, drawn lazily from their own stream.
#[derive(Debug, Clone)]
pub struct ArrivalStream {
    demand: Demand,
    rng: EpisodeRng,
    time_s: f64,
    next_index: usize,
}

impl ArrivalStream {
    /// The arrivals of `demand` under `seed` (see the module doc for the draws).
    pub fn new(demand: Demand, seed: u64) -> Self {
        let mut rng = EpisodeRng::seed_from_u64(seed);
        rng.set_stream(ARRIVAL_STREAM);
        Self {
            demand,
            rng,
            time_s: 0.0,
            next_index: 0,
        }
    }

    /// The next arrival (`None` when the flow is zero).
    pub fn next_arrival(&mut self) -> Option<Arrival> {
        let rate_per_s = self.demand.total_flow_vph / 3600.0;
        if rate_per_s <= 0.0 {
            return None;
        }
        let u1: f64 = self.rng.random();
        self.time_s += -(1.0 - u1).ln() / rate_per_s;
        let entrance = ENTRANCES[pick(&self.demand.entrance_shares, self.rng.random())];
        let movement = Movement::ALL[pick(&self.demand.movement_shares, self.rng.random())];
        let kmh: f64 = self
            .rng
            .random_range(SPAWN_SPEED_RANGE_KMH.0..SPAWN_SPEED_RANGE_KMH.1);
        let index = self.next_index;
        self.next_index += 1;
        Some(Arrival {
            index,
            time_s: self.time_s,
            join_step: join_step_of(self.time_s),
            route: movement.route_from(entrance),
            v0_mps: kmh / 3.6,
        })
    }
}

/// First step at or after `time_s`.
fn join_step_of(time_s: f64) -> u64 {
    (time_s / DT_S).ceil().max(0.0) as u64
}

/// Index of the first cumulative share above `u` (the last one if rounding leaves `u` above all).
fn pick(shares: &[f64], u: f64) -> usize {
    let mut cumulative = 0.0;
    for (k, s) in shares.iter().enumerate() {
        cumulative += s;
        if u < cumulative {
            return k;
        }
    }
    shares.iter().rposition(|s| *s > 0.0).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrivals_are_poisson_and_follow_shares() {
        let demand = Demand::new(3600.0).unwrap();
        let mut stream = ArrivalStream::new(demand, 7);
        let arrivals: Vec<Arrival> = std::iter::from_fn(|| stream.next_arrival())
            .take_while(|a| a.time_s < 10_000.0)
            .collect();
        // 1 veh/s for 10 000 s: 10 000 +- 3 sigma (300).
        assert!(
            (9_700..10_300).contains(&arrivals.len()),
            "{}",
            arrivals.len()
        );
        let mut per_arm = [0usize; 4];
        let mut straight = 0usize;
        for (k, a) in arrivals.iter().enumerate() {
            assert_eq!(a.index, k);
            assert!(k == 0 || a.time_s >= arrivals[k - 1].time_s);
            assert!((20.0 / 3.6..30.0 / 3.6).contains(&a.v0_mps));
            per_arm[entrance_index(a.route.entrance())] += 1;
            straight += usize::from(Movement::Straight.route_from(a.route.entrance()) == a.route);
            assert!(a.join_step as f64 * DT_S >= a.time_s - 1e-9);
            assert!((a.join_step as f64 - 1.0) * DT_S < a.time_s);
        }
        let n = arrivals.len() as f64;
        for c in per_arm {
            assert!((c as f64 / n - 0.25).abs() < 0.02, "{per_arm:?}");
        }
        assert!((straight as f64 / n - 0.5).abs() < 0.02, "{straight}");
    }

    #[test]
    fn same_seed_same_arrivals_and_bad_demand_refused() {
        let d = Demand::new(900.0).unwrap();
        let a: Vec<_> = {
            let mut s = ArrivalStream::new(d, 3);
            (0..50).filter_map(|_| s.next_arrival()).collect()
        };
        let mut s = ArrivalStream::new(d, 3);
        let b: Vec<_> = (0..50).filter_map(|_| s.next_arrival()).collect();
        assert_eq!(a, b);
        let mut s = ArrivalStream::new(d, 4);
        assert_ne!(a[0], s.next_arrival().unwrap());
        assert!(ArrivalStream::new(Demand::new(0.0).unwrap(), 1)
            .next_arrival()
            .is_none());
        assert!(Demand::new(f64::NAN).is_err());
        assert!(Demand::new(-1.0).is_err());
        assert!(Demand::with_shares(100.0, [0.0; 4], MOVEMENT_SHARES_DEFAULT).is_err());
        let d = Demand::with_shares(100.0, [1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0]).unwrap();
        let mut s = ArrivalStream::new(d, 1);
        for _ in 0..20 {
            assert_eq!(s.next_arrival().unwrap().route, Route::DU);
        }
    }
}
