//! Feasibility and the outer (collision-course) solution, notes section 3.
//!
//! The collision course is the straight line on which the UAV meets the carrier:
//! `t_f*` is the smallest positive root of `(v_u^2 - v_d^2) t^2 - 2 x0 v_d t - R0^2 = 0`.
//! With `b = x0 v_d` and `s = sqrt(v_u^2 R0^2 - v_d^2 y0^2)` (the discriminant, in a product form
//! free of cancellation) that root is `R0^2 / (s - b)`, or `(b + s) / (v_u^2 - v_d^2)` when
//! `b > 0`; the same expression covers faster, equal and slower UAVs. The outer costate scale is
//! `E = 1 / (v_u - v_d cos theta*) = v_u t_f* / s`, again without the division by zero of eq 37.

/// Speeds within this relative difference are equal: after a rotation of the world frame two
/// equal speeds differ in their last bits, which must not turn "never" into "in 1e17 s".
pub const SPEED_EQUALITY_REL_TOL: f64 = 1e-9;
/// A collision course longer than this (about 11.6 days) is reported as no intercept.
pub const MAX_INTERCEPT_TIME_S: f64 = 1.0e6;
/// The discriminant, relative to `v_u R0`, below which a slower UAV's intercept is the
/// degenerate tangent case (a double root: any error misses).
const TANGENT_REL_TOL: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CollisionCourse {
    /// `t_f*`, the time to intercept on the straight collision course.
    pub time_s: f64,
    /// `theta*`, the collision heading in the relative frame.
    pub heading_rad: f64,
    /// `E` of eq 28, the magnitude of the outer costate `(mu_x, mu_y)`, in s/m.
    pub costate_scale_spm: f64,
    /// The double root of a slower UAV: the intercept exists only on this exact line.
    pub tangent: bool,
}

/// Why no intercept exists, whatever the turn radius.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, thiserror::Error)]
pub enum NoIntercept {
    #[error("no intercept: the carrier is faster than the UAV and moving away from it")]
    CarrierFasterMovingAway,
    #[error("no intercept: the carrier is faster than the UAV and its track passes outside the region the UAV can reach")]
    CarrierFasterOutOfReach,
    #[error(
        "no intercept: the carrier is as fast as the UAV and is not approaching it from behind"
    )]
    EqualSpeedNotClosing,
    #[error("no intercept: the UAV has zero speed and the carrier's track does not pass within the capture radius")]
    UavStationaryOffTrack,
    #[error("{}", beyond_horizon(.time_s))]
    BeyondHorizon { time_s: f64 },
    /// The collision course exists but the turn onto it takes so long that the (faster) carrier
    /// has left the UAV's reach by then: the exact problem has no solution.
    #[error("no intercept: the carrier is faster and leaves the UAV's reach while the UAV turns onto the collision course")]
    EscapesDuringTurn,
    /// A capture no earlier than `time_s` was asked for (a landing slot), and the faster
    /// carrier is out of the UAV's reach from then on: no path `v_u t` long reaches it.
    #[error("no intercept at or after {time_s:.3} s: the faster carrier is out of the UAV's reach from then on")]
    OutOfReachAfter { time_s: f64 },
}

impl NoIntercept {
    /// A stable machine-readable cause, for error metadata and scripts.
    pub fn code(&self) -> &'static str {
        match self {
            Self::CarrierFasterMovingAway => "CARRIER_FASTER_MOVING_AWAY",
            Self::CarrierFasterOutOfReach => "CARRIER_FASTER_OUT_OF_REACH",
            Self::EqualSpeedNotClosing => "EQUAL_SPEED_NOT_CLOSING",
            Self::UavStationaryOffTrack => "UAV_STATIONARY_OFF_TRACK",
            Self::BeyondHorizon { .. } => "BEYOND_HORIZON",
            Self::EscapesDuringTurn => "ESCAPES_DURING_TURN",
            Self::OutOfReachAfter { .. } => "OUT_OF_REACH_AFTER",
        }
    }
}

/// The text of `BeyondHorizon`: the closing speed can round to zero (found by the fuzz target
/// `guidance_session`: the text said "would take inf s").
fn beyond_horizon(time_s: &f64) -> String {
    if time_s.is_finite() {
        format!("no intercept within {MAX_INTERCEPT_TIME_S:.0} s: the collision course would take {time_s:.3e} s")
    } else {
        format!("no intercept within {MAX_INTERCEPT_TIME_S:.0} s: the collision course never closes in floating point")
    }
}

/// The feasibility of a relative state, with a capture radius for the already-captured case and
/// for a UAV that cannot move.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Feasibility {
    AlreadyCaptured { range_m: f64 },
    Intercept(CollisionCourse),
    NoIntercept(NoIntercept),
}

/// The outer solution from the relative position `(x_m, y_m)` (carrier minus UAV).
/// A zero range returns a zero-time course along the relative x-axis.
pub fn collision_course(
    uav_speed_mps: f64,
    carrier_speed_mps: f64,
    x_m: f64,
    y_m: f64,
) -> Result<CollisionCourse, NoIntercept> {
    let (vu, vd) = (uav_speed_mps, carrier_speed_mps);
    let r = x_m.hypot(y_m);
    if r == 0.0 {
        let e = if vu > 0.0 { 1.0 / vu } else { 0.0 };
        return Ok(CollisionCourse {
            time_s: 0.0,
            heading_rad: 0.0,
            costate_scale_spm: e,
            tangent: false,
        });
    }
    let equal = (vu - vd).abs() <= SPEED_EQUALITY_REL_TOL * vu.max(vd);
    let a = if equal { 0.0 } else { (vu - vd) * (vu + vd) };
    let disc = (vu * r - vd * y_m.abs()) * (vu * r + vd * y_m.abs());
    let b = x_m * vd;
    if disc < 0.0 {
        // Only a slower UAV has a negative discriminant.
        return Err(if x_m >= 0.0 {
            NoIntercept::CarrierFasterMovingAway
        } else {
            NoIntercept::CarrierFasterOutOfReach
        });
    }
    let s = disc.sqrt();
    let time_s = if a > 0.0 && b > 0.0 {
        (b + s) / a
    } else if a > 0.0 || b < 0.0 {
        r * r / (s - b)
    } else if equal {
        return Err(NoIntercept::EqualSpeedNotClosing);
    } else {
        return Err(NoIntercept::CarrierFasterMovingAway);
    };
    if vu == 0.0 {
        // Only the carrier moves: it must run through the UAV (s = 0 here means y = 0).
        return if y_m == 0.0 {
            Ok(CollisionCourse {
                time_s,
                heading_rad: 0.0,
                costate_scale_spm: 0.0,
                tangent: false,
            })
        } else {
            Err(NoIntercept::UavStationaryOffTrack)
        };
    }
    if time_s.is_nan() || time_s > MAX_INTERCEPT_TIME_S {
        return Err(NoIntercept::BeyondHorizon { time_s });
    }
    let tangent = a < 0.0 && s <= TANGENT_REL_TOL * vu * r;
    let costate_scale_spm = if s > 0.0 {
        vu * time_s / s
    } else {
        f64::INFINITY
    };
    Ok(CollisionCourse {
        time_s,
        heading_rad: y_m.atan2(x_m + vd * time_s),
        costate_scale_spm,
        tangent,
    })
}

/// Feasibility of intercepting from `(x_m, y_m)` with a capture radius. A UAV with zero speed
/// intercepts only when the carrier's track passes within the capture radius.
pub fn assess(
    uav_speed_mps: f64,
    carrier_speed_mps: f64,
    x_m: f64,
    y_m: f64,
    capture_radius_m: f64,
) -> Feasibility {
    let range_m = x_m.hypot(y_m);
    if range_m <= capture_radius_m {
        return Feasibility::AlreadyCaptured { range_m };
    }
    if uav_speed_mps == 0.0 {
        return if x_m < 0.0 && carrier_speed_mps > 0.0 && y_m.abs() <= capture_radius_m {
            let inside = (capture_radius_m * capture_radius_m - y_m * y_m).sqrt();
            Feasibility::Intercept(CollisionCourse {
                time_s: (-x_m - inside) / carrier_speed_mps,
                heading_rad: 0.0,
                costate_scale_spm: 0.0,
                tangent: false,
            })
        } else if x_m >= 0.0 && carrier_speed_mps > 0.0 {
            Feasibility::NoIntercept(NoIntercept::CarrierFasterMovingAway)
        } else {
            Feasibility::NoIntercept(NoIntercept::UavStationaryOffTrack)
        };
    }
    match collision_course(uav_speed_mps, carrier_speed_mps, x_m, y_m) {
        Ok(c) => Feasibility::Intercept(c),
        Err(e) => Feasibility::NoIntercept(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_course_that_never_closes_is_said_in_words() {
        for t in [f64::INFINITY, f64::NAN] {
            let text = NoIntercept::BeyondHorizon { time_s: t }.to_string();
            assert!(
                text.contains("never closes") && !text.contains("inf") && !text.contains("NaN")
            );
        }
        let text = NoIntercept::BeyondHorizon { time_s: 2e6 }.to_string();
        assert!(text.contains("2.000e6 s"), "{text}");
    }

    #[test]
    fn dead_ahead_and_abeam_closed_forms() {
        // Carrier 1000 m dead ahead, moving away at 10 m/s, UAV at 20 m/s: 1000 / (20 - 10).
        let c = collision_course(20.0, 10.0, 1000.0, 0.0).unwrap();
        assert!((c.time_s - 100.0).abs() < 1e-12);
        assert_eq!(c.heading_rad, 0.0);
        assert!((c.costate_scale_spm - 0.1).abs() < 1e-15);
        // Abeam at 1000 m: (v_u^2 - v_d^2) t^2 = R0^2, t = 1000 / sqrt(300).
        let c = collision_course(20.0, 10.0, 0.0, 1000.0).unwrap();
        assert!((c.time_s - 57.735026918962575).abs() < 1e-10);
        // sin(theta*) v_u t = y0: theta* = acos(v_d / v_u) = 60 degrees.
        assert!((c.heading_rad - std::f64::consts::FRAC_PI_3).abs() < 1e-12);
    }

    #[test]
    fn collision_triangle_identity() {
        // theta* = Phi - asin((v_d / v_u) sin Phi), notes section 3.
        for &(x, y) in &[(28.666, 32.569), (-500.0, 20.0), (100.0, -300.0)] {
            let c = collision_course(80.0, 45.0, x, y).unwrap();
            let phi = f64::atan2(y, x);
            let tri = phi - ((45.0 / 80.0) * phi.sin()).asin();
            assert!((c.heading_rad - tri).abs() < 1e-12, "{x} {y}");
            // The carrier is where the UAV arrives.
            let ex = x + 45.0 * c.time_s - 80.0 * c.heading_rad.cos() * c.time_s;
            let ey = y - 80.0 * c.heading_rad.sin() * c.time_s;
            assert!(ex.hypot(ey) < 1e-9);
            assert!(
                (c.costate_scale_spm - 1.0 / (80.0 - 45.0 * c.heading_rad.cos())).abs() < 1e-15
            );
        }
    }

    /// Metres in a foot: the paper's case below is in feet, the arguments in metres.
    const FT: f64 = crate::examples::METRES_PER_FOOT;

    #[test]
    fn table_one_as_printed_has_no_intercept() {
        let e = collision_course(45.0 * FT, 80.0 * FT, 28.666 * FT, 32.569 * FT).unwrap_err();
        assert_eq!(e, NoIntercept::CarrierFasterMovingAway);
        assert!(e.to_string().contains("faster") && e.to_string().contains("moving away"));
    }

    #[test]
    fn paper_case_swapped_speeds() {
        let c = collision_course(80.0 * FT, 45.0 * FT, 28.666 * FT, 32.569 * FT).unwrap();
        assert!((c.time_s - 1.014029).abs() < 1e-6);
        assert!((c.heading_rad - 0.413132).abs() < 1e-6);
        // 0.0257825 s/ft (1 / (v_u - v_d cos theta*)), in s/m.
        assert!((c.costate_scale_spm - 0.0257825 / FT).abs() < 1e-7 / FT);
    }

    #[test]
    fn equal_speeds() {
        // Astern: t = R0^2 / (-2 x0 v_d).
        let c = collision_course(10.0, 10.0, -100.0, 50.0).unwrap();
        assert!((c.time_s - 12500.0 / 2000.0).abs() < 1e-12);
        assert_eq!(
            collision_course(10.0, 10.0, 100.0, 50.0),
            Err(NoIntercept::EqualSpeedNotClosing)
        );
        assert_eq!(
            collision_course(10.0, 10.0, 0.0, 50.0),
            Err(NoIntercept::EqualSpeedNotClosing)
        );
        // Equal to within rounding is equal.
        let vd = 10.0 * (1.0 - 1e-15);
        assert_eq!(
            collision_course(10.0, vd, 100.0, 50.0),
            Err(NoIntercept::EqualSpeedNotClosing)
        );
    }

    #[test]
    fn slower_uav() {
        assert_eq!(
            collision_course(10.0, 20.0, 100.0, 0.0),
            Err(NoIntercept::CarrierFasterMovingAway)
        );
        assert_eq!(
            collision_course(10.0, 20.0, -100.0, 80.0),
            Err(NoIntercept::CarrierFasterOutOfReach)
        );
        // Carrier coming head on: t = 100 / 30.
        let c = collision_course(10.0, 20.0, -100.0, 0.0).unwrap();
        assert!((c.time_s - 100.0 / 30.0).abs() < 1e-12);
        // Tangent: v_d sin(Phi) = v_u exactly, a double root at t = -x0 v_d / (v_u^2 - v_d^2).
        let (x, y) = (-100.0 * 3f64.sqrt(), 100.0); // sin(Phi) = 1/2
        let c = collision_course(10.0, 20.0, x, y).unwrap();
        assert!(c.tangent);
        assert!((c.time_s - x * 20.0 / (100.0 - 400.0)).abs() < 1e-6);
    }

    #[test]
    fn stationary_cases() {
        let c = collision_course(20.0, 0.0, 30.0, 40.0).unwrap();
        assert!((c.time_s - 2.5).abs() < 1e-12);
        assert!(
            matches!(assess(0.0, 10.0, -100.0, 0.5, 1.0), Feasibility::Intercept(c) if (c.time_s - (100.0 - 0.75f64.sqrt()) / 10.0).abs() < 1e-12)
        );
        assert!(matches!(
            assess(0.0, 10.0, -100.0, 2.0, 1.0),
            Feasibility::NoIntercept(NoIntercept::UavStationaryOffTrack)
        ));
        assert!(matches!(
            assess(0.0, 0.0, 10.0, 0.0, 1.0),
            Feasibility::NoIntercept(_)
        ));
        assert!(matches!(
            assess(5.0, 5.0, 0.3, 0.4, 1.0),
            Feasibility::AlreadyCaptured { .. }
        ));
    }

    #[test]
    fn far_horizon_is_no_intercept() {
        let e = collision_course(10.0 * (1.0 + 1e-8), 10.0, 1e4, 0.0).unwrap_err();
        assert!(matches!(e, NoIntercept::BeyondHorizon { .. }));
    }
}
