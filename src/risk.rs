//! How sure a plan is to end in a capture, and how late it can be given up (issue 10, item 5).
//!
//! - Capture probability, linearised in the encounter plane: the UAV flies the plan open loop
//!   and the carrier its motion from an uncertain start (`x, y, vx, vy` Gaussian). At the
//!   intercept time `T` the carrier is off the plan's end by `e = dp0 + A dv` (`A = T I` for a
//!   straight carrier, the arc's linear map for a turning one), and near the encounter the
//!   relative motion is a straight line along the relative velocity `w`: the closest approach is
//!   `e`'s component across `w`, normal with variance `n^T Sigma_e n`, and the capture
//!   probability is `erf(r / (sigma sqrt 2))`. (With `w = 0` the vehicles fly together and the
//!   miss is all of `e`: a disc's probability under a 2-D normal, by quadrature.)
//! - Latest abort: the last plan sample from which a turn at the bound (either way, by any of
//!   six angles up to a half turn) and then straight flight keeps at least the clearance from
//!   the nominal carrier over a horizon; found by bisection over the plan's samples, taking the
//!   abort's safety to be monotone along the plan (the later, the harder to give up).

use crate::frames::CarrierState;
use crate::planner::{self, Plan, PlanError, ValidPlanRequest};
use crate::problem::{got, InvalidInput, Violations, MAX_CAPTURE_RADIUS_M};
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2};
use std::f64::consts::{PI, SQRT_2, TAU};

/// What a plan's risk assessment was asked for.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RiskRequest {
    /// Covariance of the carrier's `(x, y, vx, vy)` at the request's time.
    pub carrier_covariance: Option<Matrix4<f64>>,
    /// The least range an abort must keep from the carrier, m.
    pub abort_clearance_m: Option<f64>,
}

/// The answers (each present when asked for and defined).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Risk {
    pub capture_probability: Option<f64>,
    /// Standard deviation of the closest approach across the encounter, m.
    pub miss_sigma_m: Option<f64>,
    /// None when asked for and no abort from the plan's start keeps the clearance.
    pub latest_abort_time_s: Option<f64>,
}

/// Samples of the plan the assessment flies along (the abort time's resolution is the plan's
/// time over this).
pub const ASSESSMENT_SAMPLES: u32 = 1001;

impl RiskRequest {
    pub fn is_empty(&self) -> bool {
        self.carrier_covariance.is_none() && self.abort_clearance_m.is_none()
    }

    /// The covariance read from 16 numbers (row-major), and every number checked.
    pub fn new(
        covariance: Option<&[f64]>,
        abort_clearance_m: Option<f64>,
        capture_radius_m: f64,
    ) -> Result<Self, InvalidInput> {
        let mut v = Violations::default();
        let field = "carrier_uncertainty.covariance";
        let carrier_covariance = covariance.and_then(|c| {
            if c.len() != 16 {
                v.add(
                    field,
                    format!(
                        "must hold 16 numbers, (x, y, vx, vy) row-major (got {})",
                        c.len()
                    ),
                );
                return None;
            }
            if c.iter().any(|x| !x.is_finite() || x.abs() > 1e16) {
                v.add(field, "every number must be finite and at most 1e16");
                return None;
            }
            let m = Matrix4::from_row_slice(c);
            let scale = m.amax().max(f64::MIN_POSITIVE);
            if (m - m.transpose()).amax() > 1e-9 * scale {
                v.add(field, "must be symmetric");
                return None;
            }
            let low = m.symmetric_eigenvalues().min();
            if low < -1e-9 * scale {
                v.add(
                    field,
                    format!("must be positive semidefinite (an eigenvalue is {low:e})"),
                );
                return None;
            }
            if capture_radius_m <= 0.0 {
                v.add("capture_radius_m", "must be > 0 for a capture probability");
            }
            Some(m)
        });
        if let Some(c) = abort_clearance_m {
            if !(c > 0.0 && c <= MAX_CAPTURE_RADIUS_M) {
                v.add(
                    "abort_clearance_m",
                    format!("must be in (0, {MAX_CAPTURE_RADIUS_M:e}] m{}", got(c)),
                );
            }
        }
        v.into_result(Self {
            carrier_covariance,
            abort_clearance_m,
        })
    }
}

/// The assessment of a plan request: the plan flown again with `ASSESSMENT_SAMPLES` samples
/// (its own samples are the client's), then each answer asked for.
pub fn assess(valid: &ValidPlanRequest, r: &RiskRequest) -> Result<Risk, PlanError> {
    if r.is_empty() {
        return Ok(Risk::default());
    }
    let mut dense_req = *valid.request();
    dense_req.trajectory_samples = ASSESSMENT_SAMPLES;
    let dense = planner::plan(&dense_req)?;
    let req = valid.request();
    let carrier0 = req.scenario.carrier;
    let turn_rate = req.carrier_turn_rate_radps;
    let mut risk = Risk::default();
    if let Some(cov) = &r.carrier_covariance {
        let (p, sigma) = capture_probability(
            &dense,
            &carrier0,
            turn_rate,
            req.scenario.uav.speed_mps,
            cov,
            req.scenario.capture_radius_m,
        );
        risk.capture_probability = Some(p);
        risk.miss_sigma_m = sigma;
    }
    if let Some(clearance) = r.abort_clearance_m {
        let s = &req.scenario;
        risk.latest_abort_time_s = latest_abort_time_s(
            &dense,
            &carrier0,
            turn_rate,
            s.uav.speed_mps,
            s.min_turn_radius_m,
            clearance,
        );
    }
    Ok(risk)
}

/// The carrier's position at `t_s` is linear in its start: `p(t) = p0 + A v0`.
fn position_map(turn_rate: f64, t_s: f64) -> Matrix2x4<f64> {
    // A's columns: where the arc takes a unit velocity along x and along y.
    let unit = |v: Vector2<f64>| {
        CarrierState {
            position_m: Vector2::zeros(),
            velocity_mps: v,
        }
        .on_arc(turn_rate, t_s)
        .position_m
    };
    let (ax, ay) = (unit(Vector2::x()), unit(Vector2::y()));
    Matrix2x4::new(1.0, 0.0, ax.x, ay.x, 0.0, 1.0, ax.y, ay.y)
}

/// The probability that the plan flown open loop passes within `radius_m` of the carrier, and
/// the standard deviation of the miss across the encounter (none when the vehicles meet with no
/// relative velocity and the miss is two-dimensional).
pub fn capture_probability(
    plan: &Plan,
    carrier0: &CarrierState,
    turn_rate: f64,
    uav_speed_mps: f64,
    covariance: &Matrix4<f64>,
    radius_m: f64,
) -> (f64, Option<f64>) {
    let t = plan.time_to_intercept_s;
    let end = plan
        .trajectory
        .last()
        .expect("an assessment plan has samples");
    let a = position_map(turn_rate, t);
    let sigma_e: Matrix2<f64> = a * covariance * a.transpose();
    let carrier_v = carrier0.on_arc(turn_rate, t).velocity_mps;
    let uav_v = uav_speed_mps * Vector2::new(end.uav_heading_rad.cos(), end.uav_heading_rad.sin());
    let w = carrier_v - uav_v;
    // The plan's own miss at its end (zero for an exact plan; an SPT plan's flown law may end
    // off the carrier): the closest approach is centred on it.
    let offset = end.carrier_position_m - end.uav_position_m;
    if w.norm() > 1e-9 * uav_speed_mps.max(carrier_v.norm()) {
        let n = Vector2::new(-w.y, w.x).normalize();
        let sigma = (n.transpose() * sigma_e * n)[(0, 0)].max(0.0).sqrt();
        let m0 = n.dot(&offset);
        let p = if sigma == 0.0 {
            if m0.abs() <= radius_m {
                1.0
            } else {
                0.0
            }
        } else {
            let s = sigma * SQRT_2;
            0.5 * (erf((radius_m - m0) / s) + erf((radius_m + m0) / s))
        };
        (p.clamp(0.0, 1.0), Some(sigma))
    } else {
        (disc_probability(&sigma_e, &offset, radius_m), None)
    }
}

/// `P(|m + e| <= r)` for `e ~ N(0, sigma)`, by the angle in the normal's whitened frame: with
/// `e = M z` (`M = V sqrt(L)`, `z` standard normal), the ray of `z` along a direction `u` is in
/// the disc for `rho` between the roots of `|m + rho M u|^2 = r^2`, and the standard normal's
/// mass along a ray between `rho1` and `rho2` is `exp(-rho1^2/2) - exp(-rho2^2/2)`: `P` is the
/// mean of that over the circle, exact per direction, by the trapezoid rule (spectral for a
/// centred disc, second order where a ray grazes an off-centre one); the points grow with the
/// normal's elongation.
fn disc_probability(sigma: &Matrix2<f64>, offset: &Vector2<f64>, r: f64) -> f64 {
    let eig = sigma.symmetric_eigen();
    let (l1, l2) = (eig.eigenvalues[0].max(0.0), eig.eigenvalues[1].max(0.0));
    let big = l1.max(l2);
    let elongation = (big / l1.min(l2).max(big * 1e-16).max(f64::MIN_POSITIVE)).sqrt();
    let n = ((4096.0 * elongation.min(16.0)).ceil() as usize).min(1 << 16);
    let v = eig.eigenvectors;
    let c = offset.norm_squared() - r * r;
    let total: f64 = (0..n)
        .map(|j| {
            let phi = TAU * (j as f64 + 0.5) / n as f64;
            let d = v * Vector2::new(l1.sqrt() * phi.cos(), l2.sqrt() * phi.sin());
            let (a, b) = (d.norm_squared(), offset.dot(&d));
            if a == 0.0 {
                // The ray does not move: in or out of the disc as the offset is.
                return if c <= 0.0 { 1.0 } else { 0.0 };
            }
            let disc = b * b - a * c;
            if disc < 0.0 {
                return 0.0;
            }
            let root = disc.sqrt();
            let (lo, hi) = (((-b - root) / a).max(0.0), ((-b + root) / a).max(0.0));
            (-0.5 * lo * lo).exp() - (-0.5 * hi * hi).exp()
        })
        .sum();
    (total / n as f64).clamp(0.0, 1.0)
}

/// `erf` (Abramowitz and Stegun 7.1.26 is too coarse here): by its Taylor series below 2 and
/// the continued fraction of `erfc` above, both to ~1e-15.
pub fn erf(x: f64) -> f64 {
    let a = x.abs();
    let v = if a < 2.0 {
        // erf x = 2/sqrt(pi) sum (-1)^n x^(2n+1) / (n! (2n+1))
        let mut term = a;
        let mut sum = a;
        let x2 = a * a;
        let mut n = 0.0;
        while term.abs() > 1e-17 * sum.abs() {
            n += 1.0;
            term *= -x2 / n;
            sum += term / (2.0 * n + 1.0);
        }
        2.0 / PI.sqrt() * sum
    } else if a > 27.0 {
        1.0
    } else {
        // erfc x = exp(-x^2)/sqrt(pi) * 1/(x + 1/2/(x + 1/(x + 3/2/(x + ...)))) (Lentz).
        let mut f = a;
        let (mut c, mut d) = (a, 0.0);
        for k in 1..200 {
            let an = 0.5 * k as f64;
            d = a + an * d;
            d = if d == 0.0 { 1e-300 } else { 1.0 / d };
            c = a + an / c;
            let delta = c * d;
            f *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-a * a).exp() / PI.sqrt() / f
    };
    v.copysign(x)
}

/// Turn angles an abort may use, rad (each either way).
const ABORT_TURNS_RAD: [f64; 6] = [
    PI / 6.0,
    PI / 3.0,
    PI / 2.0,
    2.0 * PI / 3.0,
    5.0 * PI / 6.0,
    PI,
];

/// Whether an abort from plan sample `k` keeps `clearance_m` from the nominal carrier.
fn abort_is_safe(
    plan: &Plan,
    k: usize,
    carrier0: &CarrierState,
    turn_rate: f64,
    speed_mps: f64,
    radius_m: f64,
    clearance_m: f64,
) -> bool {
    let s = &plan.trajectory[k];
    let omega = speed_mps / radius_m;
    let remaining = plan.time_to_intercept_s - s.time_s;
    // Long enough for the turn, the rest of the plan's time twice over and a minute: past it
    // the vehicles are apart and parting (or the carrier, faster, has long overtaken).
    let horizon = PI / omega + 2.0 * remaining + 60.0;
    let dt = (0.05f64).min(0.1 / omega).max(horizon / 20_000.0);
    let steps = (horizon / dt).ceil() as usize;
    let at_carrier = |t: f64| carrier0.on_arc(turn_rate, s.time_s + t).position_m;
    [1.0, -1.0].iter().any(|&sense| {
        ABORT_TURNS_RAD.iter().any(|&turn| {
            let turn_s = turn / omega;
            (0..=steps).all(|i| {
                let t = i as f64 * dt;
                let uav = crate::guidance::timing::predict_uav(
                    &crate::frames::UavState {
                        position_m: s.uav_position_m,
                        heading_rad: s.uav_heading_rad,
                        speed_mps,
                    },
                    sense,
                    radius_m,
                    t.min(turn_s),
                );
                let p = uav.position_m
                    + (t - turn_s).max(0.0)
                        * speed_mps
                        * Vector2::new(uav.heading_rad.cos(), uav.heading_rad.sin());
                (p - at_carrier(t)).norm() >= clearance_m
            })
        })
    })
}

/// The latest plan sample time from which an abort keeps the clearance; none if not even from
/// the start.
pub fn latest_abort_time_s(
    plan: &Plan,
    carrier0: &CarrierState,
    turn_rate: f64,
    speed_mps: f64,
    radius_m: f64,
    clearance_m: f64,
) -> Option<f64> {
    let n = plan.trajectory.len();
    let safe = |k: usize| {
        abort_is_safe(
            plan,
            k,
            carrier0,
            turn_rate,
            speed_mps,
            radius_m,
            clearance_m,
        )
    };
    if n == 0 || !safe(0) {
        return None;
    }
    // Bisection: safe at lo, unsafe at hi (the capture itself is never a safe place to abort
    // from when the clearance is above zero).
    let (mut lo, mut hi) = (0, n - 1);
    if safe(hi) {
        return Some(plan.trajectory[hi].time_s);
    }
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if safe(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(plan.trajectory[lo].time_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erf_matches_known_values() {
        // erf(0.5), erf(1), erf(2), erf(3), from tables to 15 digits.
        for (x, v) in [
            (0.5, 0.520_499_877_813_047),
            (1.0, 0.842_700_792_949_715),
            (2.0, 0.995_322_265_018_953),
            (3.0, 0.999_977_909_503_001),
            (-1.0, -0.842_700_792_949_715),
        ] {
            assert!((erf(x) - v).abs() < 1e-14, "{x}: {}", erf(x));
        }
    }

    #[test]
    fn a_disc_under_a_normal_matches_its_closed_forms() {
        // Centred and round: P(|e| <= r) = 1 - exp(-r^2 / (2 s^2)).
        let s = 2.0;
        let zero = Vector2::zeros();
        for r in [0.5, 2.0, 5.0, 2000.0] {
            let p = disc_probability(&(Matrix2::identity() * s * s), &zero, r);
            let exact = 1.0 - (-r * r / (2.0 * s * s)).exp();
            assert!((p - exact).abs() < 1e-12, "{r}: {p} vs {exact}");
        }
        // A needle: the miss lies on a line, P = erf(r / (s sqrt 2)) along it.
        let needle = Matrix2::new(1.0, 0.0, 0.0, 1e-10);
        let p = disc_probability(&needle, &zero, 1.0);
        assert!((p - erf(1.0 / SQRT_2)).abs() < 1e-4, "{p}");
        // Off centre, round: the Rice distribution's CDF at r, here by its series
        // P = 1 - Q1(m/s, r/s), checked against a 2-D quadrature of the density.
        let m = Vector2::new(1.5, 0.0);
        let p = disc_probability(&Matrix2::identity(), &m, 1.0);
        let n = 2000;
        let h = 2.0 / n as f64;
        let mut q = 0.0;
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (-1.0 + (i as f64 + 0.5) * h, -1.0 + (j as f64 + 0.5) * h);
                if x * x + y * y <= 1.0 {
                    let (dx, dy) = (x - m.x, y - m.y);
                    q += (-0.5 * (dx * dx + dy * dy)).exp() * h * h / TAU;
                }
            }
        }
        // The grid's own error: its boundary cells, ~perimeter h / 2 of the density's 0.1.
        assert!((p - q).abs() < 5e-4, "{p} vs {q}");
    }
}
