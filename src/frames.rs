//! World and relative frames (notes section 1).
//!
//! World frame: a plane in metres, x east and y north (or, for the paper's vertical case, x along
//! track and y up); angles in radians, counter-clockwise from +x. Relative frame (paper Fig. 2):
//! origin at the UAV, x-axis along the carrier's velocity; `x, y` are the carrier's position minus
//! the UAV's, rotated into that frame, and `theta` is the UAV heading minus the carrier course.

use nalgebra::{Rotation2, Vector2, Vector3};
use std::f64::consts::{PI, TAU};

/// Wraps an angle into (-pi, pi]. Without the wrap the boundary-layer law takes the long turn.
pub fn wrap_angle(a_rad: f64) -> f64 {
    let w = a_rad - TAU * (a_rad / TAU).round();
    if w <= -PI {
        w + TAU
    } else if w > PI {
        w - TAU
    } else {
        w
    }
}

/// The sense of the initial turn: left is counter-clockwise (`c > 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TurnDirection {
    Left,
    Right,
    Straight,
}

impl TurnDirection {
    pub fn of_control(c: f64) -> Self {
        if c > 0.0 {
            Self::Left
        } else if c < 0.0 {
            Self::Right
        } else {
            Self::Straight
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UavState {
    pub position_m: Vector2<f64>,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CarrierState {
    pub position_m: Vector2<f64>,
    pub velocity_mps: Vector2<f64>,
}

impl CarrierState {
    pub fn speed_mps(&self) -> f64 {
        self.velocity_mps.norm()
    }

    /// Course of the carrier; with the carrier at rest the world x-axis is used.
    pub fn course_rad(&self) -> f64 {
        if self.speed_mps() > 0.0 {
            self.velocity_mps.y.atan2(self.velocity_mps.x)
        } else {
            0.0
        }
    }

    /// The carrier `t_s` later turning at `turn_rate_radps` (counter-clockwise positive) at
    /// constant speed: on a circle, in closed form (`t sinc` forms, exact as the rate goes to 0).
    pub fn on_arc(&self, turn_rate_radps: f64, t_s: f64) -> CarrierState {
        let turn = turn_rate_radps * t_s;
        let half = 0.5 * turn;
        let sinc = |x: f64| {
            if x.abs() < 1e-8 {
                1.0 - x * x / 6.0
            } else {
                x.sin() / x
            }
        };
        // integral_0^t R(omega tau) v dtau = t (sinc(turn) v + sin(turn/2) sinc(turn/2) J v).
        let v = self.velocity_mps;
        let jv = Vector2::new(-v.y, v.x);
        let along = t_s * sinc(turn);
        let across = t_s * half.sin() * sinc(half);
        CarrierState {
            position_m: self.position_m + along * v + across * jv,
            velocity_mps: Rotation2::new(turn) * v,
        }
    }

    /// The straight-line carrier that is where the turning one is `t_s` later: from the same
    /// position at the chord's velocity. An intercept of it at `t_s` meets the turning carrier
    /// there and then, but its velocity is not the arc's at the end: its optimum is a path that
    /// meets the turning carrier, not that problem's optimum (`StandIn::Chord`).
    pub fn chord(&self, turn_rate_radps: f64, t_s: f64) -> CarrierState {
        if t_s.is_nan() || t_s <= 0.0 || turn_rate_radps == 0.0 {
            return *self;
        }
        let end = self.on_arc(turn_rate_radps, t_s);
        CarrierState {
            position_m: self.position_m,
            velocity_mps: (end.position_m - self.position_m) / t_s,
        }
    }

    /// The straight-line carrier that is where the turning one is `t_s` later and moves as it
    /// moves then: the tangent of its arc at `t_s`, run back to the start (position
    /// `P(T) - V(T) T`, velocity `V(T)`). Against either carrier the world-frame costates of
    /// position are constant and the end's transversality condition reads `H = mu . V(T)`: an
    /// extremal of the tangent that meets it at `t_s` is an extremal of the turning problem
    /// (`StandIn::EndTangent`).
    pub fn end_tangent(&self, turn_rate_radps: f64, t_s: f64) -> CarrierState {
        if t_s.is_nan() || t_s <= 0.0 || turn_rate_radps == 0.0 {
            return *self;
        }
        let end = self.on_arc(turn_rate_radps, t_s);
        CarrierState {
            position_m: end.position_m - end.velocity_mps * t_s,
            velocity_mps: end.velocity_mps,
        }
    }

    /// The straight carrier that `stand_in` puts in place of this one turning at
    /// `turn_rate_radps`, for an intercept `t_s` from now.
    pub fn stand_in(&self, stand_in: StandIn, turn_rate_radps: f64, t_s: f64) -> CarrierState {
        match stand_in {
            StandIn::EndTangent => self.end_tangent(turn_rate_radps, t_s),
            StandIn::Chord => self.chord(turn_rate_radps, t_s),
        }
    }
}

/// The straight carrier planned against in place of a turning one, for an intercept time `T`
/// that the plan itself must meet (the root of `time_for(T) - T`). Both meet the turning
/// carrier where it is at `T`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StandIn {
    /// Its arc's tangent at `T` (`CarrierState::end_tangent`): the turning problem's own
    /// necessary conditions, so a root is an extremal of it, and its optimum is one of them.
    EndTangent,
    /// The chord from now to `T` (`CarrierState::chord`): its velocity is not the arc's at the
    /// end, so a root's cost is that of a path that meets the carrier, above the optimum. Kept as
    /// the fallback where no tangent root settles.
    Chord,
}

/// Secant steps of `chord_intercept_time`, and its tolerance on the time (relative): the plan
/// and the feedback laws settle the same root to the same tolerance.
pub const CHORD_ITERATIONS: usize = 30;
pub const CHORD_TOLERANCE: f64 = 1e-10;
/// How far past its horizon a scan for the earliest root may go (`earliest_chord_intercept_time`).
pub const SCAN_HORIZON_FACTOR: f64 = 4.0;
/// A bisected bracket whose ends are both this close to a root (relative to the time) is a root
/// the time's rounding keeps from settling, not a jump: a plan's time is a converged solve's, good
/// to about 1e-9 of itself, and a jump between extremals is seconds.
pub const ROUNDING_TOLERANCE: f64 = 1e-6;

/// The intercept time against a turning carrier: the root of `time_for(T) - T`, `time_for(T)`
/// the intercept time against the carrier's chord of `T` (`CarrierState::chord`), by the secant
/// method from `t0_s` (a plain fixed-point iteration oscillates once the carrier turns a radian
/// or more in the time to go). Settled when a step is below `CHORD_TOLERANCE` of the time; none
/// when `time_for` has no answer or `CHORD_ITERATIONS` pass first.
pub fn chord_intercept_time(
    mut time_for: impl FnMut(f64) -> Option<f64>,
    t0_s: f64,
) -> Option<f64> {
    let (tolerance, iterations) = (CHORD_TOLERANCE, CHORD_ITERATIONS);
    let mut a = t0_s;
    let mut ga = time_for(a)? - a;
    if ga.abs() <= tolerance * a.max(1.0) {
        return Some(a);
    }
    let mut b = a + ga;
    for _ in 0..iterations {
        let gb = time_for(b)? - b;
        if gb.abs() <= tolerance * b.max(1.0) {
            return Some(b);
        }
        let slope = (gb - ga) / (b - a);
        let next = if slope.is_finite() && slope != 0.0 {
            b - gb / slope
        } else {
            b + gb
        };
        // Times stay positive: a step past zero is halved towards it instead.
        let next = if next > 0.0 && next.is_finite() {
            next
        } else {
            0.5 * b
        };
        (a, ga, b) = (b, gb, next);
    }
    None
}

/// A scan's horizon and step for `earliest_chord_intercept_time`: a UAV at `uav_speed_mps`
/// `range_m` from a carrier at `carrier_speed_mps` turning at `turn_rate_radps` on its circle
/// reaches the circle within `(range + 2 radius + 2 pi turn_radius) / v_u` (a full turn of its own
/// on the way), and the carrier passes every point of it within one period more. The step is a
/// quarter radian of the carrier's turn, so that two roots of one turn are not stepped over, and
/// no more than a quarter of the UAV's time to the carrier's present position, and no more than
/// 400 steps. None for a UAV at rest or a straight carrier.
pub fn chord_scan(
    uav_speed_mps: f64,
    carrier_speed_mps: f64,
    range_m: f64,
    turn_radius_m: f64,
    turn_rate_radps: f64,
) -> Option<(f64, f64)> {
    let w = turn_rate_radps.abs();
    if !(uav_speed_mps > 0.0 && w > 0.0) {
        return None;
    }
    let circle_m = carrier_speed_mps / w;
    let horizon_s = (range_m + 2.0 * circle_m + std::f64::consts::TAU * turn_radius_m)
        / uav_speed_mps
        + std::f64::consts::TAU / w;
    // A quarter of the UAV's time to where the carrier is now (a turn included): an early
    // root's window of `T` can be shorter than a quarter radian of a slow turn.
    let reach_s = (range_m + std::f64::consts::TAU * turn_radius_m) / uav_speed_mps;
    let step_s = (0.25 / w)
        .min(0.25 * reach_s)
        .clamp(horizon_s / 400.0, horizon_s / 16.0);
    (horizon_s.is_finite() && step_s > 0.0).then_some((horizon_s, step_s))
}

/// The earliest root of `time_for(T) - T`, for a carrier whose straight carrier has no intercept
/// (a turning carrier that a straight one would escape can still be met on its circle): `T`
/// scanned in steps of `step_s`, and each change of side between two scanned points (the chord's
/// intercept later than `T`, "early", or no later; a chord without an intercept, `None`, counts
/// as early: the UAV cannot be where the arc is by then) bisected to `CHORD_TOLERANCE`. A bracket
/// that closes on a jump (the stand-in's optimum changes extremal, or its intercept begins to
/// exist) holds no root, and the scan goes on past it; one whose ends are both within
/// `ROUNDING_TOLERANCE` of a root is one that the time's own rounding keeps from settling, and
/// its nearer end is taken. The scan runs past `horizon_s` to the latest intercept a stand-in has
/// needed (a root `T = time_for(T)` can lie that late; a plan that pays for a gentler turn with
/// time needs longer than the reach `horizon_s` stands for), up to `SCAN_HORIZON_FACTOR`
/// horizons. The last call of `time_for` is at the root returned. None when no bracket holds a
/// root.
pub fn earliest_chord_intercept_time(
    mut time_for: impl FnMut(f64) -> Option<f64>,
    horizon_s: f64,
    step_s: f64,
) -> Option<f64> {
    let early = |g: Option<f64>| g.is_none_or(|g| g > 0.0);
    let within = |g: Option<f64>, t: f64, tol: f64| g.is_some_and(|g| g.abs() <= tol * t.max(1.0));
    let mut latest_s = horizon_s;
    let mut g_at = |t: f64, latest_s: &mut f64| {
        let x = time_for(t);
        if let Some(x) = x {
            *latest_s = latest_s.max(x);
        }
        x.map(|x| x - t)
    };
    // The last scanned point and its `g` (at `T = 0` the UAV is not at the carrier: early).
    let mut prev: (f64, Option<f64>) = (0.0, None);
    let mut t = step_s;
    while t <= latest_s.min(SCAN_HORIZON_FACTOR * horizon_s) {
        let g = g_at(t, &mut latest_s);
        if within(g, t, CHORD_TOLERANCE) {
            return Some(t);
        }
        if early(g) != early(prev.1) {
            let ((mut a, mut ga), (mut b, mut gb)) = (prev, (t, g));
            for _ in 0..200 {
                let mid = 0.5 * (a + b);
                let gm = g_at(mid, &mut latest_s);
                if within(gm, mid, CHORD_TOLERANCE) {
                    return Some(mid);
                }
                if early(gm) == early(ga) {
                    (a, ga) = (mid, gm);
                } else {
                    (b, gb) = (mid, gm);
                }
                if (b - a).abs() <= f64::EPSILON * b.max(a) {
                    break;
                }
            }
            if within(ga, a, ROUNDING_TOLERANCE) && within(gb, b, ROUNDING_TOLERANCE) {
                let nearer = if ga.map(f64::abs) <= gb.map(f64::abs) {
                    a
                } else {
                    b
                };
                if g_at(nearer, &mut latest_s).is_some() {
                    return Some(nearer);
                }
            }
        }
        prev = (t, g);
        t += step_s;
    }
    None
}

/// The relative state of eqs 8-10: carrier minus UAV in the carrier-course frame, and the UAV
/// heading relative to the carrier course.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RelativeState {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
}

impl RelativeState {
    pub fn range_m(&self) -> f64 {
        self.x_m.hypot(self.y_m)
    }
    pub fn as_vector(&self) -> Vector3<f64> {
        Vector3::new(self.x_m, self.y_m, self.heading_rad)
    }
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Self {
            x_m: v.x,
            y_m: v.y,
            heading_rad: v.z,
        }
    }
}

/// The rotation that takes world vectors into the relative frame of a carrier course.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeFrame {
    pub course_rad: f64,
}

impl RelativeFrame {
    pub fn of(carrier: &CarrierState) -> Self {
        Self {
            course_rad: carrier.course_rad(),
        }
    }

    pub fn to_relative(&self, uav: &UavState, carrier: &CarrierState) -> RelativeState {
        let d = Rotation2::new(-self.course_rad) * (carrier.position_m - uav.position_m);
        RelativeState {
            x_m: d.x,
            y_m: d.y,
            heading_rad: wrap_angle(uav.heading_rad - self.course_rad),
        }
    }

    /// Relative vector (carrier minus UAV, relative frame) back into the world frame.
    pub fn vector_to_world(&self, v: Vector2<f64>) -> Vector2<f64> {
        Rotation2::new(self.course_rad) * v
    }

    pub fn heading_to_world(&self, heading_rel_rad: f64) -> f64 {
        wrap_angle(heading_rel_rad + self.course_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_earliest_root_scan_passes_a_jump_and_its_horizon() {
        // `time_for` jumps from 30 s later than `T` to 20 s earlier at T = 50 (the stand-in's
        // optimum changing extremal): no root there. The next branch, `T / 2 + 37.5`, is met at
        // T = 75, past the horizon of 60 s but not past the intercepts seen (79 s at T = 49):
        // the scan goes on to it and bisects it to the tolerance.
        let jumpy = |t: f64| {
            if t < 50.0 {
                t + 30.0
            } else if t < 70.0 {
                t - 20.0
            } else {
                0.5 * t + 37.5
            }
        };
        let mut calls = vec![];
        let root = earliest_chord_intercept_time(
            |t| {
                calls.push(t);
                Some(jumpy(t))
            },
            60.0,
            7.0,
        )
        .expect("the root at 75 s");
        // Settled where |g| <= 1e-10 T; g's slope is -1/2 there, so T is within 2e-10 T.
        assert!(
            (root - 75.0).abs() <= 2.0 * CHORD_TOLERANCE * 75.0,
            "{root}"
        );
        assert_eq!(calls.last(), Some(&root), "the last call is at the root");
        // Always 10 s later than `T` (steps of 7 s): the scan follows the intercepts seen to its
        // cap of `SCAN_HORIZON_FACTOR` horizons, and finds none.
        let mut latest = 0.0f64;
        let none = earliest_chord_intercept_time(
            |t| {
                latest = latest.max(t);
                Some(t + 10.0)
            },
            60.0,
            7.0,
        );
        assert_eq!(none, None);
        assert!(latest <= SCAN_HORIZON_FACTOR * 60.0 && latest > SCAN_HORIZON_FACTOR * 60.0 - 7.0);
    }

    #[test]
    fn the_earliest_root_scan_finds_a_root_of_either_side_and_one_rounding_hides() {
        // After the jump at 50 s, `g = T - 60` rises through zero: bracketed from late to early.
        let rising = |t: f64| Some(if t < 50.0 { t + 30.0 } else { 2.0 * t - 60.0 });
        let root = earliest_chord_intercept_time(rising, 100.0, 7.0).expect("the root at 60 s");
        assert!(
            (root - 60.0).abs() <= 2.0 * CHORD_TOLERANCE * 60.0,
            "{root}"
        );
        // A time with 1e-7 s of noise cannot settle to 1e-10 of 20 s: the bracket's ends are
        // within `ROUNDING_TOLERANCE` of the root at 20 s, which is taken, not the one at 80 s.
        let noisy = |t: f64| {
            Some(if t < 40.0 {
                20.0 + 1e-7 * (1e7 * t).sin()
            } else {
                0.5 * t + 40.0
            })
        };
        let root = earliest_chord_intercept_time(noisy, 100.0, 7.0).expect("a root");
        assert!((root - 20.0).abs() <= 1e-5, "{root}");
    }

    #[test]
    fn the_arc_is_the_integral_of_a_turning_velocity() {
        // Trapezoids of the rotating velocity, 20,000 of them over up to 2 turns: error
        // ~ t^3 omega^2 v / (12 n^2), below 1e-7 m here; the closed form must match to 1e-6 m.
        let c = CarrierState {
            position_m: Vector2::new(10.0, -5.0),
            velocity_mps: Vector2::new(12.0, 5.0),
        };
        for (omega, t) in [
            (0.0, 30.0),
            (0.05, 30.0),
            (-0.3, 40.0),
            (1e-10, 50.0),
            (0.2, 0.0),
        ] {
            let n = 20_000;
            let h = t / n as f64;
            let vel = |tau: f64| Rotation2::new(omega * tau) * c.velocity_mps;
            let mut p = c.position_m;
            for k in 0..n {
                p += 0.5 * h * (vel(k as f64 * h) + vel((k + 1) as f64 * h));
            }
            let arc = c.on_arc(omega, t);
            assert!((arc.position_m - p).norm() < 1e-6, "{omega} {t}");
            assert!((arc.velocity_mps - vel(t)).norm() < 1e-12);
            // The chord's carrier is where the turning one is at t.
            let chord = c.chord(omega, t);
            let there = chord.position_m + chord.velocity_mps * t;
            assert!((there - arc.position_m).norm() < 1e-9, "{omega} {t}");
            // So is the end tangent's, moving as the turning one moves then.
            let tangent = c.end_tangent(omega, t);
            let there = tangent.position_m + tangent.velocity_mps * t;
            assert!((there - arc.position_m).norm() < 1e-9, "{omega} {t}");
            assert!((tangent.velocity_mps - vel(t)).norm() < 1e-12);
        }
    }

    #[test]
    fn wrap_is_half_open() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5 - TAU) - 0.5).abs() < 1e-12);
        assert_eq!(wrap_angle(0.0), 0.0);
    }

    #[test]
    fn round_trip_world_relative() {
        let uav = UavState {
            position_m: Vector2::new(10.0, -5.0),
            heading_rad: 2.0,
            speed_mps: 20.0,
        };
        let carrier = CarrierState {
            position_m: Vector2::new(-300.0, 400.0),
            velocity_mps: Vector2::new(0.0, 10.0),
        };
        let f = RelativeFrame::of(&carrier);
        let r = f.to_relative(&uav, &carrier);
        // Carrier course is +y (pi/2): the world offset (-310, 405) becomes (405, 310).
        assert!((r.x_m - 405.0).abs() < 1e-9 && (r.y_m - 310.0).abs() < 1e-9);
        assert!((r.heading_rad - (2.0 - PI / 2.0)).abs() < 1e-12);
        let back = f.vector_to_world(Vector2::new(r.x_m, r.y_m));
        assert!((back - (carrier.position_m - uav.position_m)).norm() < 1e-9);
        assert!((f.heading_to_world(r.heading_rad) - 2.0).abs() < 1e-12);
    }
}
