//! The constraint rows `g(x) <= 0` and their identity across cycles.

/// One inequality constraint `g(x) <= 0` on the predicted state at step `t` (1..=T).
/// Every row is affine in `x` except [`Row::StopBefore`], which is convex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Row {
    /// `v_i(t) - 10 <= 0`.
    SpeedMax {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
    },
    /// `-v_i(t) <= 0`.
    SpeedMin {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
    },
    /// Car following in lane coordinates `u = s - offset`:
    /// `base + headway * v_follow(t) - (u_lead(t) - u_follow(t)) <= 0`.
    Follow {
        /// Leader.
        lead: usize,
        /// Follower.
        follow: usize,
        /// Step.
        t: usize,
        /// Least overlap-free lead plus standstill gap, minus any start-up relaxation (m).
        base_gap_m: f64,
        /// Time headway (s).
        headway_s: f64,
        /// Lane offset of the leader's route (m; 0 on a shared approach).
        lead_offset_m: f64,
        /// Lane offset of the follower's route (m).
        follow_offset_m: f64,
    },
    /// Terminal car following (at `t = T`): the follower can stop behind the leader's
    /// stopping point, `(u_f + v_f^2 / (2 b)) - (u_l + lead_stop) + base <= 0`, where
    /// `lead_stop` is the leader's stopping distance at full braking from its speed at `T`
    /// in the last plan (data, so the row stays convex).
    FollowStop {
        /// Leader.
        lead: usize,
        /// Follower.
        follow: usize,
        /// Step (T).
        t: usize,
        /// Least overlap-free lead plus standstill gap (m).
        base_gap_m: f64,
        /// Leader's stopping distance (m).
        lead_stop_m: f64,
        /// Follower's deceleration `b` (m/s^2).
        decel_mps2: f64,
        /// Lane offset of the leader's route (m).
        lead_offset_m: f64,
        /// Lane offset of the follower's route (m).
        follow_offset_m: f64,
    },
    /// `s_m - s_i(t) <= 0`: vehicle `i` is past `s_m` at step `t` (it has left a stretch).
    Past {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
        /// Position (m).
        s_m: f64,
    },
    /// `s_i(t) - s_m <= 0`: vehicle `i` is still before `s_m` at step `t`.
    Before {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
        /// Position (m).
        s_m: f64,
    },
    /// `s_i(t) + v_i(t)^2 / (2 b) - s_m <= 0`: vehicle `i` can still stop before `s_m`.
    StopBefore {
        /// Vehicle.
        i: usize,
        /// Step.
        t: usize,
        /// Position (m).
        s_m: f64,
        /// Deceleration `b` (m/s^2).
        decel_mps2: f64,
    },
}

/// Kind and role of a row, part of its identity across cycles ([`RowId`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RowTag {
    /// [`Row::SpeedMax`].
    SpeedMax,
    /// [`Row::SpeedMin`].
    SpeedMin,
    /// [`Row::Follow`] on a shared approach.
    ApproachFollow,
    /// [`Row::Past`]: a leader past the point where it can no longer touch its follower.
    ApproachRelease,
    /// [`Row::Past`]: the vehicle with priority past its stretch (or merge release).
    Past,
    /// [`Row::Before`]: the yielding vehicle still before its stretch.
    Before,
    /// [`Row::StopBefore`]: the yielding vehicle can stop before its stretch.
    StopBefore,
    /// [`Row::Follow`] after a merge, in exit-lane coordinates.
    MergeFollow,
    /// [`Row::FollowStop`] on a shared approach.
    ApproachFollowStop,
    /// [`Row::FollowStop`] after a merge.
    MergeFollowStop,
}

/// Identity of a row across cycles (for warm-starting its multiplier): kind, the keys of
/// the vehicles it concerns and its absolute step (cycle + t).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RowId {
    /// Kind of row and role.
    pub tag: RowTag,
    /// Key of the vehicle constrained.
    pub key: usize,
    /// Key of the other vehicle of the pair (`None` for single-vehicle rows).
    pub other: Option<usize>,
    /// Absolute step.
    pub step: u64,
}

/// Derivative of a row with respect to one vehicle's predicted position and speed at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Partial {
    /// Vehicle.
    pub i: usize,
    /// Step (1..=T).
    pub t: usize,
    /// d g / d s_i(t).
    pub ds: f64,
    /// d g / d v_i(t).
    pub dv: f64,
}

/// A row's value and its (at most two) non-zero partials.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RowValue {
    /// `g(x)`.
    pub value: f64,
    /// Partials; only the first `len` are used.
    pub partials: [Partial; 2],
    /// Number of partials in use.
    pub len: usize,
}
