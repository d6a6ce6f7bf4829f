//! The best-iterate rule: which of two points a solve would rather return. Feasible
//! (every row within [`FEASIBILITY_TOL`]) beats infeasible; among feasible points the lower
//! cost wins (which favours points that buy cost with a little violation), among
//! infeasible ones the lower violation. Points with a non-finite cost or violation never
//! win.

use super::FEASIBILITY_TOL;

/// Whether a point of cost `f` and violation `v` is better than one of `than` (cost,
/// violation).
pub fn better(f: f64, v: f64, than: (f64, f64)) -> bool {
    if !f.is_finite() || !v.is_finite() {
        return false;
    }
    match (v <= FEASIBILITY_TOL, than.1 <= FEASIBILITY_TOL) {
        (true, false) => true,
        (false, true) => false,
        (true, true) => f < than.0,
        (false, false) => v < than.1,
    }
}

/// The best point offered during a solve (the inner solvers offer their iterates).
#[derive(Debug, Clone, Default)]
pub struct BestIterate {
    /// The point (valid when [`BestIterate::found`]).
    pub x: Vec<f64>,
    /// Its cost and violation.
    value: Option<(f64, f64)>,
}

impl BestIterate {
    /// Forgets the last solve's point; `x` sizes the buffer (and is its content until a
    /// point is offered).
    pub fn reset(&mut self, x: &[f64]) {
        self.x.clear();
        self.x.extend_from_slice(x);
        self.value = None;
    }

    /// Whether a point has been kept.
    pub fn found(&self) -> bool {
        self.value.is_some()
    }

    /// Keeps `x` (cost `f`, violation `v`) if it beats the point kept so far (any point
    /// with finite figures beats none). True if kept.
    pub fn offer(&mut self, f: f64, v: f64, x: &[f64]) -> bool {
        let wins = match self.value {
            None => f.is_finite() && v.is_finite(),
            Some(than) => better(f, v, than),
        };
        if wins {
            self.value = Some((f, v));
            self.x.copy_from_slice(x);
        }
        wins
    }
}
