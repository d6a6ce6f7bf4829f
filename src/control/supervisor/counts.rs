//! Intervention counts: how often the supervisor replaced a command, per cycle and per
//! vehicle, in a form a coordinator can publish and a harness can print.

use std::collections::HashMap;

/// What the supervisor did in one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CycleInterventions {
    /// Vehicles supervised this cycle.
    pub vehicles: u32,
    /// Commands replaced this cycle.
    pub replaced: u32,
    /// Vehicles for which not even full braking kept the property (their state was already
    /// outside it, e.g. a vehicle that appeared too close); they were told to brake.
    pub unsafe_vehicles: u32,
}

/// Counts since creation (a session or an evaluation run).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct InterventionTotals {
    /// Cycles supervised.
    pub cycles: u64,
    /// Cycles in which at least one command was replaced.
    pub cycles_with_intervention: u64,
    /// Commands replaced.
    pub replaced: u64,
    /// Vehicle-cycles outside the property (see [`CycleInterventions::unsafe_vehicles`]).
    pub unsafe_vehicle_cycles: u64,
}

/// Running counts, with the replaced commands of each vehicle still in the scene.
#[derive(Debug, Clone, Default)]
pub struct Interventions {
    /// Totals since creation.
    pub totals: InterventionTotals,
    /// The last cycle.
    pub last: CycleInterventions,
    /// Keys of the vehicles whose commands were replaced in the last cycle.
    pub last_replaced_keys: Vec<usize>,
    per_vehicle: HashMap<usize, u64>,
}

impl Interventions {
    /// Starts a cycle of `vehicles` vehicles.
    pub(super) fn begin(&mut self, vehicles: usize) {
        self.last = CycleInterventions {
            vehicles: u32::try_from(vehicles).unwrap_or(u32::MAX),
            ..CycleInterventions::default()
        };
        self.last_replaced_keys.clear();
    }

    /// Counts a replaced command of vehicle `key`.
    pub(super) fn replaced(&mut self, key: usize, was_unsafe: bool) {
        self.last.replaced += 1;
        self.last.unsafe_vehicles += u32::from(was_unsafe);
        self.last_replaced_keys.push(key);
        *self.per_vehicle.entry(key).or_insert(0) += 1;
    }

    /// Ends the cycle; forgets vehicles no longer in `keys`.
    pub(super) fn end(&mut self, keys: impl Fn(usize) -> bool) {
        let t = &mut self.totals;
        t.cycles += 1;
        t.replaced += u64::from(self.last.replaced);
        t.unsafe_vehicle_cycles += u64::from(self.last.unsafe_vehicles);
        t.cycles_with_intervention += u64::from(self.last.replaced > 0);
        if self.per_vehicle.len() > 4 * self.last.vehicles as usize + 16 {
            self.per_vehicle.retain(|k, _| keys(*k));
        }
    }

    /// Replaced commands of vehicle `key` so far (0 if none or no longer tracked).
    pub fn of_vehicle(&self, key: usize) -> u64 {
        self.per_vehicle.get(&key).copied().unwrap_or(0)
    }

    /// `(key, replaced commands)` of every tracked vehicle, in key order.
    pub fn per_vehicle(&self) -> Vec<(usize, u64)> {
        let mut v: Vec<(usize, u64)> = self.per_vehicle.iter().map(|(&k, &n)| (k, n)).collect();
        v.sort_unstable();
        v
    }

    /// Forgets everything (a new episode or session).
    pub(super) fn clear(&mut self) {
        *self = Self::default();
    }
}
