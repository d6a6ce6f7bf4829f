//! The twelve routes: entrance and exit lanes, the path through the box, and the arc-length
//! parametrisation `s -> (x, y, heading)` in the `intersection` frame (docs/scenario.md).

use super::params::{APPROACH_M, BOX_HALF_M, EXIT_LEG_M, LANE_WIDTH_M, VEHICLE_LENGTH_M};
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;
use std::str::FromStr;

/// A road of the intersection, named by where it is in the paper's figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Arm {
    /// South road.
    D,
    /// North road.
    U,
    /// West road.
    L,
    /// East road.
    R,
}

impl Arm {
    /// All four arms.
    pub const ALL: [Arm; 4] = [Arm::D, Arm::U, Arm::L, Arm::R];

    /// Letter used in route names.
    pub fn letter(self) -> char {
        match self {
            Arm::D => 'D',
            Arm::U => 'U',
            Arm::L => 'L',
            Arm::R => 'R',
        }
    }

    fn from_letter(c: char) -> Option<Arm> {
        match c {
            'D' => Some(Arm::D),
            'U' => Some(Arm::U),
            'L' => Some(Arm::L),
            'R' => Some(Arm::R),
            _ => None,
        }
    }

    /// Box-edge point where the incoming lane of this arm enters the box, and its heading.
    fn entry_pose(self) -> (Point, f64) {
        let h = LANE_WIDTH_M / 2.0;
        let b = BOX_HALF_M;
        match self {
            Arm::D => (Point::new(h, -b), FRAC_PI_2),
            Arm::U => (Point::new(-h, b), -FRAC_PI_2),
            Arm::L => (Point::new(-b, -h), 0.0),
            Arm::R => (Point::new(b, h), PI),
        }
    }

    /// Box-edge point where the outgoing lane of this arm leaves the box, and its heading.
    fn exit_pose(self) -> (Point, f64) {
        let h = LANE_WIDTH_M / 2.0;
        let b = BOX_HALF_M;
        match self {
            Arm::D => (Point::new(-h, -b), -FRAC_PI_2),
            Arm::U => (Point::new(h, b), FRAC_PI_2),
            Arm::L => (Point::new(-b, h), PI),
            Arm::R => (Point::new(b, -h), 0.0),
        }
    }
}

/// A point of the `intersection` frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// East (m).
    pub x: f64,
    /// North (m).
    pub y: f64,
}

impl Point {
    /// A point from its coordinates.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to another point (m).
    pub fn distance(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Position and heading of a vehicle's reference point (its centre).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// East (m).
    pub x: f64,
    /// North (m).
    pub y: f64,
    /// Heading (rad, counter-clockwise from +x).
    pub heading_rad: f64,
}

/// One of the twelve routes, named entrance-then-exit (paper Table I).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Route {
    DR,
    DU,
    DL,
    RU,
    RL,
    RD,
    LD,
    LR,
    LU,
    UL,
    UD,
    UR,
}

/// How a route crosses the box.
#[derive(Debug, Clone, Copy, PartialEq)]
enum BoxPath {
    /// Straight segment.
    Straight,
    /// Quarter circle: centre, radius (m), +1 for a left (counter-clockwise) turn, -1 right.
    Turn {
        centre: Point,
        radius_m: f64,
        sign: f64,
        start_angle_rad: f64,
    },
}

/// Geometry of one route, computed once.
#[derive(Debug, Clone, Copy)]
pub struct RouteGeometry {
    entry: Point,
    entry_heading_rad: f64,
    exit: Point,
    exit_heading_rad: f64,
    path: BoxPath,
    in_box_m: f64,
}

/// Error for a route name that is not one of the twelve.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown route {0:?}: expected one of DR DU DL RU RL RD LD LR LU UL UD UR")]
pub struct UnknownRoute(pub String);

impl Route {
    /// All twelve routes in the paper's Table I order.
    pub const ALL: [Route; 12] = [
        Route::DR,
        Route::DU,
        Route::DL,
        Route::RU,
        Route::RL,
        Route::RD,
        Route::LD,
        Route::LR,
        Route::LU,
        Route::UL,
        Route::UD,
        Route::UR,
    ];

    /// Dense index 0..12 (position in [`Route::ALL`]).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The route's two-letter name, e.g. `DL`.
    pub fn name(self) -> &'static str {
        const NAMES: [&str; 12] = [
            "DR", "DU", "DL", "RU", "RL", "RD", "LD", "LR", "LU", "UL", "UD", "UR",
        ];
        NAMES[self.index()]
    }

    /// Entrance arm.
    pub fn entrance(self) -> Arm {
        self.arms().0
    }

    /// Exit arm.
    pub fn exit(self) -> Arm {
        self.arms().1
    }

    fn arms(self) -> (Arm, Arm) {
        let mut c = self.name().chars();
        // The names are the constant table above; both letters are valid arms.
        let a = c.next().and_then(Arm::from_letter).unwrap_or(Arm::D);
        let b = c.next().and_then(Arm::from_letter).unwrap_or(Arm::D);
        (a, b)
    }

    /// The route's geometry (cached).
    pub fn geometry(self) -> &'static RouteGeometry {
        use std::sync::OnceLock;
        static TABLE: OnceLock<[RouteGeometry; 12]> = OnceLock::new();
        &TABLE.get_or_init(|| Route::ALL.map(RouteGeometry::build))[self.index()]
    }

    /// Length inside the box `L` (m).
    pub fn in_box_length_m(self) -> f64 {
        self.geometry().in_box_m
    }

    /// Arc length of the box entry, `A` (m).
    pub fn box_entry_s_m(self) -> f64 {
        APPROACH_M
    }

    /// Arc length of the box exit, `A + L` (m).
    pub fn box_exit_s_m(self) -> f64 {
        APPROACH_M + self.in_box_length_m()
    }

    /// Arc length of the trajectory centre `s_c = A + L/2` (m).
    pub fn centre_s_m(self) -> f64 {
        APPROACH_M + self.in_box_length_m() / 2.0
    }

    /// Total length of the route, approach + box + exit leg (m).
    pub fn total_length_m(self) -> f64 {
        APPROACH_M + self.in_box_length_m() + EXIT_LEG_M
    }

    /// Arc length at which a vehicle has passed (rear bumper at the box exit).
    pub fn passed_s_m(self) -> f64 {
        self.box_exit_s_m() + VEHICLE_LENGTH_M / 2.0
    }

    /// The paper's state variable `d = s_c - s` (m): positive while approaching.
    pub fn distance_to_centre_m(self, s_m: f64) -> f64 {
        self.centre_s_m() - s_m
    }

    /// Pose of the reference point at arc length `s` (extrapolated straight beyond both ends).
    pub fn pose(self, s_m: f64) -> Pose {
        self.geometry().pose(s_m)
    }

    /// Whether a body centred at `s` overlaps the box's inner part of the route (`A <= s <= A+L`).
    pub fn is_in_box(self, s_m: f64) -> bool {
        s_m >= APPROACH_M && s_m <= self.box_exit_s_m()
    }

    /// Map-matches a position: the arc length of its projection onto the centre line and the
    /// unsigned lateral offset (m). Positions before the start or after the end project onto
    /// the straight extensions.
    pub fn project(self, p: Point) -> (f64, f64) {
        self.geometry().project(p)
    }
}

impl fmt::Display for Route {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Route {
    type Err = UnknownRoute;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Route::ALL
            .iter()
            .copied()
            .find(|r| r.name() == s)
            .ok_or_else(|| UnknownRoute(s.to_string()))
    }
}

impl serde::Serialize for Route {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Route {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

fn unit(heading_rad: f64) -> (f64, f64) {
    (heading_rad.cos(), heading_rad.sin())
}

fn wrap_angle(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a < -PI {
        a += 2.0 * PI;
    }
    a
}

impl RouteGeometry {
    fn build(route: Route) -> Self {
        let (entry, entry_heading_rad) = route.entrance().entry_pose();
        let (exit, exit_heading_rad) = route.exit().exit_pose();
        let turn = wrap_angle(exit_heading_rad - entry_heading_rad);
        if turn.abs() < 1e-9 {
            let in_box_m = entry.distance(exit);
            return Self {
                entry,
                entry_heading_rad,
                exit,
                exit_heading_rad,
                path: BoxPath::Straight,
                in_box_m,
            };
        }
        // Quarter circle tangent to both lane centre lines: chord = r * sqrt(2).
        let radius_m = entry.distance(exit) / std::f64::consts::SQRT_2;
        let sign = turn.signum();
        let (ux, uy) = unit(entry_heading_rad);
        // Left normal is (-uy, ux); right normal is (uy, -ux).
        let centre = Point::new(
            entry.x - sign * uy * radius_m,
            entry.y + sign * ux * radius_m,
        );
        let start_angle_rad = (entry.y - centre.y).atan2(entry.x - centre.x);
        Self {
            entry,
            entry_heading_rad,
            exit,
            exit_heading_rad,
            path: BoxPath::Turn {
                centre,
                radius_m,
                sign,
                start_angle_rad,
            },
            in_box_m: radius_m * FRAC_PI_2,
        }
    }

    /// Pose at arc length `s_m`.
    pub fn pose(&self, s_m: f64) -> Pose {
        let u = s_m - APPROACH_M;
        if u <= 0.0 {
            let (ux, uy) = unit(self.entry_heading_rad);
            return Pose {
                x: self.entry.x + u * ux,
                y: self.entry.y + u * uy,
                heading_rad: self.entry_heading_rad,
            };
        }
        if u >= self.in_box_m {
            let (ux, uy) = unit(self.exit_heading_rad);
            let e = u - self.in_box_m;
            return Pose {
                x: self.exit.x + e * ux,
                y: self.exit.y + e * uy,
                heading_rad: self.exit_heading_rad,
            };
        }
        match self.path {
            BoxPath::Straight => {
                let (ux, uy) = unit(self.entry_heading_rad);
                Pose {
                    x: self.entry.x + u * ux,
                    y: self.entry.y + u * uy,
                    heading_rad: self.entry_heading_rad,
                }
            }
            BoxPath::Turn {
                centre,
                radius_m,
                sign,
                start_angle_rad,
            } => {
                let phi = u / radius_m;
                let ang = start_angle_rad + sign * phi;
                Pose {
                    x: centre.x + radius_m * ang.cos(),
                    y: centre.y + radius_m * ang.sin(),
                    heading_rad: self.entry_heading_rad + sign * phi,
                }
            }
        }
    }

    fn project(&self, p: Point) -> (f64, f64) {
        // Candidate 1: the approach line (s <= A).
        let (ux, uy) = unit(self.entry_heading_rad);
        let along = (p.x - self.entry.x) * ux + (p.y - self.entry.y) * uy;
        let mut best = {
            let u = along.min(0.0);
            let q = Point::new(self.entry.x + u * ux, self.entry.y + u * uy);
            (APPROACH_M + u, q.distance(p))
        };
        // Candidate 2: the exit line (s >= A + L).
        let (ex, ey) = unit(self.exit_heading_rad);
        let along = ((p.x - self.exit.x) * ex + (p.y - self.exit.y) * ey).max(0.0);
        let q = Point::new(self.exit.x + along * ex, self.exit.y + along * ey);
        let cand = (APPROACH_M + self.in_box_m + along, q.distance(p));
        if cand.1 < best.1 {
            best = cand;
        }
        // Candidate 3: the in-box path.
        let cand = match self.path {
            BoxPath::Straight => {
                let along = ((p.x - self.entry.x) * ux + (p.y - self.entry.y) * uy)
                    .clamp(0.0, self.in_box_m);
                let q = Point::new(self.entry.x + along * ux, self.entry.y + along * uy);
                (APPROACH_M + along, q.distance(p))
            }
            BoxPath::Turn {
                centre,
                radius_m,
                sign,
                start_angle_rad,
            } => {
                let ang = (p.y - centre.y).atan2(p.x - centre.x);
                let phi = (wrap_angle(ang - start_angle_rad) * sign).clamp(0.0, FRAC_PI_2);
                let q_ang = start_angle_rad + sign * phi;
                let q = Point::new(
                    centre.x + radius_m * q_ang.cos(),
                    centre.y + radius_m * q_ang.sin(),
                );
                (APPROACH_M + phi * radius_m, q.distance(p))
            }
        };
        if cand.1 < best.1 {
            best = cand;
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_is_an_error() {
        for r in Route::ALL {
            assert_eq!(r.name().parse::<Route>(), Ok(r));
        }
        assert!("DX".parse::<Route>().is_err());
        assert!("".parse::<Route>().is_err());
    }

    #[test]
    fn in_box_lengths_match_the_geometry() {
        let straight = 2.0 * BOX_HALF_M;
        let right = (BOX_HALF_M - LANE_WIDTH_M / 2.0) * FRAC_PI_2;
        let left = (BOX_HALF_M + LANE_WIDTH_M / 2.0) * FRAC_PI_2;
        for r in Route::ALL {
            let want = match r {
                Route::DU | Route::UD | Route::LR | Route::RL => straight,
                Route::DR | Route::RU | Route::UL | Route::LD => right,
                _ => left,
            };
            assert!((r.in_box_length_m() - want).abs() < 1e-12, "{r}");
        }
    }

    #[test]
    fn routes_start_fifty_metres_out_and_are_continuous() {
        for r in Route::ALL {
            let p = r.pose(0.0);
            assert!(
                (p.x.hypot(p.y) - (APPROACH_M + BOX_HALF_M)).abs() < 2.1,
                "{r}"
            );
            let ds = 1e-7;
            let mut s = 0.0;
            while s < r.total_length_m() {
                let a = r.pose(s);
                let b = r.pose(s + ds);
                let step = (a.x - b.x).hypot(a.y - b.y);
                assert!(
                    (step - ds).abs() < 1e-9,
                    "{r} at s={s}: arc length is not unit speed"
                );
                assert!(
                    wrap_angle(a.heading_rad - b.heading_rad).abs() < 1e-6,
                    "{r} heading jump at s={s}"
                );
                // heading equals the tangent direction
                let tangent = (b.y - a.y).atan2(b.x - a.x);
                assert!(
                    wrap_angle(tangent - a.heading_rad).abs() < 1e-4,
                    "{r} heading != tangent at {s}"
                );
                s += 0.37;
            }
            for edge in [r.box_entry_s_m(), r.box_exit_s_m()] {
                let a = r.pose(edge - 1e-9);
                let b = r.pose(edge + 1e-9);
                assert!(
                    (a.x - b.x).hypot(a.y - b.y) < 1e-8,
                    "{r} position jump at box edge"
                );
                assert!(
                    wrap_angle(a.heading_rad - b.heading_rad).abs() < 1e-8,
                    "{r} heading jump at box edge"
                );
                let p = r.pose(edge);
                assert!(
                    (p.x.abs().max(p.y.abs()) - BOX_HALF_M).abs() < 1e-9,
                    "{r} box edge not on the box"
                );
            }
        }
    }

    #[test]
    fn projection_inverts_pose() {
        for r in Route::ALL {
            let mut s = 0.5;
            while s < r.total_length_m() - 0.5 {
                let p = r.pose(s);
                let (s2, off) = r.project(Point::new(p.x, p.y));
                assert!(
                    (s2 - s).abs() < 1e-9 && off < 1e-9,
                    "{r} s={s} -> {s2} off {off}"
                );
                // A point offset sideways by 1 m projects back with offset 1.
                let n = (-(p.heading_rad.sin()), p.heading_rad.cos());
                let (s3, off3) = r.project(Point::new(p.x + n.0, p.y + n.1));
                assert!((off3 - 1.0).abs() < 1e-6, "{r} s={s}: offset {off3}");
                assert!((s3 - s).abs() < 1.0, "{r} s={s} -> {s3}");
                s += 0.9;
            }
        }
    }
}
