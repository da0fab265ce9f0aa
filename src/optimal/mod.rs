//! The exact optimum of the paper's Bolza problem (`J = t_f + beta integral c^2`, free `t_f`,
//! soft or soft plus hard bound): the semi-analytic fixed point where the layer ratio allows it,
//! backward shooting everywhere else, both turn directions tried and the best kept. Every
//! solution carries its Pontryagin residuals; a solve that does not converge says so.

pub mod fixed_point;
pub mod shooting;

use crate::feasibility::NoIntercept;
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;
use crate::spt::TurnDirection;
use fixed_point::FixedPoint;
use shooting::{Extremal, Unknowns};
use std::f64::consts::TAU;

/// The fixed point is taken as exact when the control it leaves at `t_f` is below this (the
/// exact optimum has `c(t_f) = 0`); otherwise the shooting solver refines it. Its cost error is
/// about the square of that control (measured against shooting: 2.6e-7 at 4.7e-4, 6.8e-11 at
/// 9.8e-6, 4e-13 at 7.6e-7 on the paper case), so 1e-6 leaves about 1e-12; positions are off by
/// about `R_c` times it.
pub const FIXED_POINT_TERMINAL_CONTROL_TOL: f64 = 1e-6;
/// Newton's tolerance on the initial-state residual (positions over `R0`, heading in rad).
pub const SHOOTING_TOL: f64 = 1e-11;
/// The long turn is skipped when its (accurate) fixed-point cost exceeds the best short-turn cost
/// by this factor.
pub const LONG_TURN_MARGIN: f64 = 1.1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ExactMethod {
    FixedPoint,
    Shooting,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Residuals {
    /// Initial-state mismatch, positions over `R0` and heading in rad (infinity norm).
    pub boundary: f64,
    /// `|H(0)|`; `H = 0` on the whole optimal path.
    pub hamiltonian: f64,
    /// `|c(t_f)|`, zero by the transversality condition `mu_theta(t_f) = 0`.
    pub terminal_control: f64,
}

#[derive(Debug, Clone)]
pub enum Path {
    FixedPoint(FixedPoint),
    Shooting(Box<Extremal>),
}

#[derive(Debug, Clone)]
pub struct ExactSolution {
    pub method: ExactMethod,
    pub time_s: f64,
    pub cost: f64,
    /// `theta_c = atan2(mu_y, mu_x)`, the heading the optimal path ends on.
    pub collision_heading_rad: f64,
    pub mu_x: f64,
    pub mu_y: f64,
    pub initial_control: f64,
    /// Unwrapped `theta0 - theta_c`; beyond pi in magnitude for the long turn.
    pub heading_error0_rad: f64,
    pub turn_direction: TurnDirection,
    pub long_turn: bool,
    pub hard_bound_active: bool,
    pub iterations: usize,
    pub residuals: Residuals,
    pub path: Path,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum ExactFailure {
    NoIntercept(NoIntercept),
    NotConverged { boundary_residual: f64 },
}

impl std::fmt::Display for ExactFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoIntercept(n) => n.fmt(f),
            Self::NotConverged { boundary_residual } => write!(
                f,
                "the exact solver did not converge (best boundary residual {boundary_residual:.2e})"
            ),
        }
    }
}

/// A warm start for shooting: the unknowns and the scale of a previous solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    pub unknowns: Unknowns,
    pub scale: f64,
    pub heading0_rad: f64,
}

impl ExactSolution {
    /// Warm start for the same extremal `elapsed_s` later.
    pub fn warm_start_after(&self, elapsed_s: f64) -> Option<WarmStart> {
        match &self.path {
            Path::Shooting(e) => Some(WarmStart {
                unknowns: Unknowns {
                    time_s: e.unknowns.time_s - elapsed_s,
                    ..e.unknowns
                },
                scale: e.scale,
                heading0_rad: 0.0,
            }),
            Path::FixedPoint(_) => None,
        }
    }

    /// The relative state and control at `t_s` along the optimal path.
    pub fn state_at(&self, p: &Params, initial: &RelativeState, t_s: f64) -> (RelativeState, f64) {
        match &self.path {
            Path::Shooting(e) => {
                let z = e.state_at(p, t_s);
                let heading_rad = e.costate.heading_rad() + z[2];
                (
                    RelativeState {
                        x_m: z[0],
                        y_m: z[1],
                        heading_rad,
                    },
                    shooting::control(p, z[3]),
                )
            }
            Path::FixedPoint(_) => self.sample(p, initial, &[t_s])[0],
        }
    }

    /// States and controls at `times` along the optimal path, with one integration for all of
    /// them (the fixed point's open-loop control flown in the kinematic model).
    pub fn sample(
        &self,
        p: &Params,
        initial: &RelativeState,
        times: &[f64],
    ) -> Vec<(RelativeState, f64)> {
        use crate::sim::integrators::{dopri5, sample_at};
        use crate::sim::kinematic::{derivative, flight_state, relative, tolerances, FlightState};
        match &self.path {
            Path::Shooting(_) => times
                .iter()
                .map(|&t| self.state_at(p, initial, t))
                .collect(),
            Path::FixedPoint(fp) => {
                let f = |t: f64, s: &FlightState| derivative(p, s, fp.layer.control_at(t));
                let t_end = times.iter().copied().fold(0.0, f64::max).max(1e-12);
                let tol = tolerances(initial.range_m(), t_end / 50.0);
                let tr = dopri5(&f, 0.0, flight_state(initial), t_end, &tol, &[], true);
                times
                    .iter()
                    .map(|&t| (relative(&sample_at(&f, &tr, t)), fp.layer.control_at(t)))
                    .collect()
            }
        }
    }
}

fn from_fixed_point(fp: FixedPoint, long_turn: bool) -> ExactSolution {
    let c0 = fp.layer.control_at(0.0);
    let e = fp.course.costate_scale_spm;
    ExactSolution {
        method: ExactMethod::FixedPoint,
        time_s: fp.time_s,
        cost: fp.cost,
        collision_heading_rad: fp.heading_rad,
        mu_x: e * fp.heading_rad.cos(),
        mu_y: e * fp.heading_rad.sin(),
        initial_control: c0,
        heading_error0_rad: fp.heading_error0_rad,
        turn_direction: TurnDirection::of_control(c0),
        long_turn,
        hard_bound_active: fp.layer.hard_bound_active(),
        iterations: fp.iterations,
        residuals: Residuals {
            boundary: 0.0,
            hamiltonian: 0.0,
            terminal_control: fp.terminal_control,
        },
        path: Path::FixedPoint(fp),
    }
}

fn from_extremal(p: &Params, solved: shooting::Solved, long_turn: bool) -> ExactSolution {
    let e = solved.extremal;
    let z0 = e.initial;
    let c0 = shooting::control(p, z0[3]);
    let mu = e.costate;
    let unsat = -z0[3] * p.uav_speed_mps / (2.0 * p.control_weight * p.turn_radius_m);
    ExactSolution {
        method: ExactMethod::Shooting,
        time_s: e.time_s,
        cost: e.cost,
        collision_heading_rad: mu.mu_y.atan2(mu.mu_x),
        mu_x: mu.mu_x,
        mu_y: mu.mu_y,
        initial_control: c0,
        heading_error0_rad: z0[2],
        turn_direction: TurnDirection::of_control(c0),
        long_turn,
        hard_bound_active: p.hard_bound && unsat.abs() > 1.0,
        iterations: solved.iterations,
        residuals: Residuals {
            boundary: solved.boundary_residual,
            hamiltonian: shooting::hamiltonian(p, &mu, &z0).abs(),
            terminal_control: 0.0,
        },
        path: Path::Shooting(Box::new(e)),
    }
}

/// The scale `S` and the warm `w` of a fixed point: `D_f ~ 8 tan(D_exit / 4) exp(-omega t)`
/// (the separatrix matched to the turning point `c(t_f) = 0`).
pub fn shooting_warm_start(fp: &FixedPoint) -> (Unknowns, f64) {
    let l = &fp.layer;
    let scale = (-l.layer_rate_radps * (fp.time_s - l.saturated_s).max(0.0)).exp();
    let w = l.heading_error0_rad.signum() * 8.0 * (0.25 * l.exit_error_rad).tan();
    (
        Unknowns {
            heading_rad: fp.heading_rad,
            w,
            time_s: fp.time_s,
        },
        scale,
    )
}

/// Below this layer ratio the fixed point is too rough a warm start (its turn can land Newton on
/// another extremal): the branch is continued from a smaller turn radius instead.
pub const CONTINUATION_LAYER_RATIO: f64 = 30.0;
/// ... or with an initial heading error above this (where turns have several extremals).
pub const CONTINUATION_HEADING_ERROR_RAD: f64 = 2.0;
/// Steps of the continuation in the turn radius.
const CONTINUATION_STEPS: usize = 8;

fn not_converged(boundary_residual: f64) -> ExactFailure {
    ExactFailure::NotConverged { boundary_residual }
}

/// Shooting from a fixed point at the problem's own turn radius.
fn shoot_from_fixed_point(
    p: &Params,
    s: &RelativeState,
    fp: &FixedPoint,
) -> Result<shooting::Solved, ExactFailure> {
    let (unknowns, scale) = shooting_warm_start(fp);
    shooting::solve(
        p,
        s,
        fp.heading_rad + fp.heading_error0_rad,
        unknowns,
        scale,
        SHOOTING_TOL,
    )
    .map_err(not_converged)
}

/// The branch of a turn followed from a turn radius small enough for the fixed point to be
/// exact (layer ratio `CONTINUATION_LAYER_RATIO`) up to the problem's, in geometric steps, each
/// Newton solve warm-started from the last with `D_f` carried over.
fn shoot_by_continuation(
    p: &Params,
    s: &RelativeState,
    unwrap: f64,
    layer_ratio: f64,
) -> Result<shooting::Solved, ExactFailure> {
    let f0 = (layer_ratio / CONTINUATION_LAYER_RATIO).clamp(1e-3, 1.0);
    let scaled = |k: usize| Params {
        turn_radius_m: p.turn_radius_m * f0.powf(1.0 - k as f64 / CONTINUATION_STEPS as f64),
        ..*p
    };
    let q = scaled(0);
    let fp = fixed_point::solve(&q, s, unwrap).map_err(ExactFailure::NoIntercept)?;
    let heading0 = fp.heading_rad + fp.heading_error0_rad;
    let mut sol = shoot_from_fixed_point(&q, s, &fp)?;
    for k in 1..=CONTINUATION_STEPS {
        let q = scaled(k);
        let e = &sol.extremal;
        let d_f = e.unknowns.w * e.scale;
        let gain = crate::spt::layer_gain(e.costate.magnitude(), q.uav_speed_mps, q.control_weight);
        let scale = (-0.5 * q.turn_rate_gain_radps() * gain * e.time_s).exp();
        let warm = Unknowns {
            w: d_f / scale,
            ..e.unknowns
        };
        sol = shooting::solve(&q, s, heading0, warm, scale, SHOOTING_TOL).map_err(not_converged)?;
    }
    Ok(sol)
}

fn solve_turn(
    p: &Params,
    s: &RelativeState,
    unwrap: f64,
    warm: Option<WarmStart>,
) -> Result<ExactSolution, ExactFailure> {
    let long_turn = unwrap != 0.0;
    if let Some(w) = warm {
        return shooting::solve(p, s, w.heading0_rad, w.unknowns, w.scale, SHOOTING_TOL)
            .map(|sol| from_extremal(p, sol, long_turn))
            .map_err(not_converged);
    }
    let fp = fixed_point::solve(p, s, unwrap).map_err(ExactFailure::NoIntercept)?;
    if fp.terminal_control <= FIXED_POINT_TERMINAL_CONTROL_TOL || p.control_weight == 0.0 {
        return Ok(from_fixed_point(fp, long_turn));
    }
    let layer_ratio = fp.layer.layer_rate_radps * (fp.time_s - fp.layer.saturated_s);
    let direct = shoot_from_fixed_point(p, s, &fp);
    // Several extremals of one turn appear at low layer ratios with large heading errors.
    if layer_ratio >= CONTINUATION_LAYER_RATIO
        || (direct.is_ok() && fp.heading_error0_rad.abs() < CONTINUATION_HEADING_ERROR_RAD)
    {
        return direct.map(|sol| from_extremal(p, sol, long_turn));
    }
    // At low layer ratios extremals of one turn can be several: keep the cheaper of the branch
    // continued from a small radius and the one Newton reaches from the fixed point.
    match (shoot_by_continuation(p, s, unwrap, layer_ratio), direct) {
        (Ok(a), Ok(b)) => Ok(if b.extremal.cost < a.extremal.cost {
            b
        } else {
            a
        }),
        (Ok(a), Err(_)) | (Err(_), Ok(a)) => Ok(a),
        (Err(e), Err(_)) => Err(e),
    }
    .map(|sol| from_extremal(p, sol, long_turn))
}

/// A lower bound on the cost of any path whose net turn is at least pi: the turn `Delta` takes
/// `integral c dt = Delta R_c / v_u` over at most `t_f`, so `integral c^2 >= (Delta R_c / v_u)^2 / t_f`
/// (Cauchy-Schwarz), and no intercept is earlier than the collision course `t_f*`. Hence
/// `J >= min over t >= t_f* of t + beta A^2 / t` with `A = pi R_c / v_u`; the hard bound adds
/// `t_f >= A`.
fn long_turn_cost_bound(p: &Params, collision_time_s: f64) -> f64 {
    let a = std::f64::consts::PI * p.turn_radius_m / p.uav_speed_mps;
    let t_min = if p.hard_bound {
        collision_time_s.max(a)
    } else {
        collision_time_s
    };
    let t = t_min.max(p.control_weight.sqrt() * a);
    t + p.control_weight * a * a / t
}

/// Below this layer ratio (or below `CONTINUATION_LAYER_RATIO` with a heading error above
/// `CONTINUATION_HEADING_ERROR_RAD`) extremals multiply, and Newton is also started from the
/// closed-loop SPT flight and from a ring of final headings (`multi_start`).
pub const SPT_SEED_LAYER_RATIO: f64 = 10.0;

/// Shooting from a final heading `theta_c` (unwrapped so that `theta0 - theta_c = d0`) and a
/// time `t_f`, with the layer's own estimate of `D_f`.
fn seeded(p: &Params, s: &RelativeState, heading_c: f64, time_s: f64) -> Option<ExactSolution> {
    use crate::spt::layer_gain;
    let d0 = s.heading_rad - heading_c;
    let closing = p.uav_speed_mps - p.carrier_speed_mps * heading_c.cos();
    if !(closing > 0.0 && time_s > 0.0) {
        return None;
    }
    let gain = layer_gain(1.0 / closing, p.uav_speed_mps, p.control_weight);
    let exit = if p.hard_bound && gain * (0.5 * d0.abs()).sin() > 1.0 {
        2.0 * (1.0 / gain).asin()
    } else {
        d0.abs()
    };
    let scale = (-0.5 * p.turn_rate_gain_radps() * gain * time_s).exp();
    let warm = Unknowns {
        heading_rad: heading_c,
        w: d0.signum() * 8.0 * (0.25 * exit).tan(),
        time_s,
    };
    let sol = shooting::solve(p, s, s.heading_rad, warm, scale, SHOOTING_TOL).ok()?;
    Some(from_extremal(p, sol, d0.abs() > std::f64::consts::PI))
}

/// Seeds where extremals multiply: the closed-loop SPT flight (its final unwrapped heading and
/// time), and a ring of final headings, each with the time of the straight final leg that best
/// closes the range left after the turn.
fn multi_start(
    p: &Params,
    s: &RelativeState,
    outer: &crate::feasibility::CollisionCourse,
) -> Vec<ExactSolution> {
    use crate::spt::{fly_spt, predict, Form};
    let mut out = vec![];
    if let Ok(pred) = predict(p, s) {
        let flight = fly_spt(p, s, &pred, Form::ClosedLoop, 0.0, false);
        if flight.range_m <= 1e-6 * s.range_m() {
            out.extend(seeded(p, s, flight.final_state.z, flight.time_s));
        }
    }
    let r0 = nalgebra::Vector2::new(s.x_m, s.y_m);
    for k in 0..8 {
        let ring = outer.heading_rad + k as f64 * std::f64::consts::FRAC_PI_4;
        let d_short = wrap_angle(s.heading_rad - ring);
        for d0 in [d_short, d_short - TAU * d_short.signum()] {
            let heading_c = s.heading_rad - d0;
            let closing = p.uav_speed_mps - p.carrier_speed_mps * heading_c.cos();
            if closing <= 0.0 {
                continue;
            }
            let layer = crate::spt::OpenLoopLayer::new(
                d0,
                1.0 / closing,
                p.uav_speed_mps,
                p.turn_radius_m,
                p.control_weight,
                p.hard_bound,
            );
            let dr = nalgebra::Rotation2::new(heading_c)
                * fixed_point::turn_displacement(&layer, p.turn_radius_m);
            let rel_v = nalgebra::Vector2::new(
                p.carrier_speed_mps - p.uav_speed_mps * heading_c.cos(),
                -p.uav_speed_mps * heading_c.sin(),
            );
            let t = -(r0 - dr).dot(&rel_v) / rel_v.norm_squared();
            out.extend(seeded(p, s, heading_c, t));
        }
    }
    out
}

/// The exact optimum from a relative state: both turns, the best kept; where extremals multiply,
/// also the extremal seeded from the closed-loop SPT flight.
pub fn solve(p: &Params, s: &RelativeState) -> Result<ExactSolution, ExactFailure> {
    let outer =
        crate::feasibility::collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
            .map_err(ExactFailure::NoIntercept)?;
    let best = best_turn(p, s, &outer);
    let gain = crate::spt::layer_gain(outer.costate_scale_spm, p.uav_speed_mps, p.control_weight);
    let layer_ratio = 0.5 * p.turn_rate_gain_radps() * gain * outer.time_s;
    let d0_outer = wrap_angle(s.heading_rad - outer.heading_rad).abs();
    let multiple = layer_ratio < SPT_SEED_LAYER_RATIO
        || (layer_ratio < CONTINUATION_LAYER_RATIO && d0_outer > CONTINUATION_HEADING_ERROR_RAD);
    if !multiple || p.control_weight == 0.0 || p.uav_speed_mps == 0.0 {
        return best;
    }
    multi_start(p, s, &outer)
        .into_iter()
        .fold(best, |acc, sol| cheaper(acc, Ok(sol)))
}

/// The exact optimum without the multi-start: the short and the long turn from the fixed point
/// (milliseconds at most), for re-solves that follow an already chosen extremal.
pub fn solve_local(p: &Params, s: &RelativeState) -> Result<ExactSolution, ExactFailure> {
    let outer =
        crate::feasibility::collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
            .map_err(ExactFailure::NoIntercept)?;
    best_turn(p, s, &outer)
}

/// The better of the short and the long turn.
fn best_turn(
    p: &Params,
    s: &RelativeState,
    outer: &crate::feasibility::CollisionCourse,
) -> Result<ExactSolution, ExactFailure> {
    let short = solve_turn(p, s, 0.0, None);
    let d0 = match &short {
        Ok(sol) => wrap_angle(sol.heading_error0_rad),
        Err(_) => wrap_angle(s.heading_rad - outer.heading_rad),
    };
    if d0 == 0.0 || p.uav_speed_mps == 0.0 {
        return short;
    }
    let unwrap = -TAU * d0.signum();
    let long = match &short {
        // No path turning through pi or more can beat the short turn: skip it.
        Ok(best) if long_turn_cost_bound(p, outer.time_s) > best.cost => return short,
        Ok(best) => match fixed_point::solve(p, s, unwrap) {
            // The fixed point ranks the turns reliably only when it is accurate itself.
            Ok(fp) if fp.terminal_control < 1e-3 && fp.cost > LONG_TURN_MARGIN * best.cost => {
                return short
            }
            Ok(_) => solve_turn(p, s, unwrap, None),
            Err(_) => return short,
        },
        Err(_) => solve_turn(p, s, unwrap, None),
    };
    cheaper(short, long)
}

/// The cheaper of two solutions, or the first failure when neither solved.
fn cheaper(
    a: Result<ExactSolution, ExactFailure>,
    b: Result<ExactSolution, ExactFailure>,
) -> Result<ExactSolution, ExactFailure> {
    match (a, b) {
        (Ok(a), Ok(b)) => Ok(if b.cost < a.cost { b } else { a }),
        (Ok(a), Err(_)) => Ok(a),
        (Err(_), Ok(b)) => Ok(b),
        (Err(a), Err(_)) => Err(a),
    }
}

/// Re-solve from a warm start (the optimal-feedback law): Newton from the previous extremal.
pub fn resolve(
    p: &Params,
    s: &RelativeState,
    warm: WarmStart,
) -> Result<ExactSolution, ExactFailure> {
    solve_turn(p, s, 0.0, Some(warm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spt::tests::paper;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn paper_exact_optimum_matches_notes() {
        for &(delta, tf, j, method) in &[
            (0.08, 1.0209949, 1.0291181, ExactMethod::FixedPoint),
            (0.02, 1.0157806, 1.0175966, ExactMethod::FixedPoint),
        ] {
            let (p, s) = paper(delta);
            let sol = solve(&p, &s).unwrap();
            assert_eq!(sol.method, method, "delta {delta}");
            assert!(
                rel(sol.time_s, tf) < 1e-6,
                "delta {delta}: t_f {} vs {tf}",
                sol.time_s
            );
            assert!(
                rel(sol.cost, j) < 1e-6,
                "delta {delta}: J {} vs {j}",
                sol.cost
            );
            assert!(!sol.long_turn);
            assert!(
                sol.residuals.boundary < 1e-10 && sol.residuals.hamiltonian < 1e-9,
                "{:?}",
                sol.residuals
            );
        }
    }

    #[test]
    fn fixed_point_agrees_with_shooting_at_large_layer_ratio() {
        let (p, s) = paper(0.03);
        let fp = fixed_point::solve(&p, &s, 0.0).unwrap();
        let (u, scale) = shooting_warm_start(&fp);
        let sol = shooting::solve(
            &p,
            &s,
            fp.heading_rad + fp.heading_error0_rad,
            u,
            scale,
            SHOOTING_TOL,
        )
        .unwrap();
        assert!(
            rel(sol.extremal.cost, fp.cost) < 1e-10,
            "{} vs {}",
            sol.extremal.cost,
            fp.cost
        );
    }

    #[test]
    fn fixed_point_error_is_second_order_in_its_terminal_control() {
        // The shooting solver converges across layer ratios 6 to 40, and the fixed point's cost
        // error is bounded by its own residual squared (plus the solver tolerance).
        for &d in &[0.16, 0.1, 0.08, 0.06, 0.04] {
            let (p, s) = paper(d);
            let fp = fixed_point::solve(&p, &s, 0.0).unwrap();
            let (u, scale) = shooting_warm_start(&fp);
            let sol = shooting::solve(
                &p,
                &s,
                fp.heading_rad + fp.heading_error0_rad,
                u,
                scale,
                SHOOTING_TOL,
            )
            .unwrap();
            assert!(sol.boundary_residual <= SHOOTING_TOL);
            assert!(sol.extremal.cost <= fp.cost + 1e-12, "delta {d}");
            assert!(
                fp.cost - sol.extremal.cost <= 2.0 * fp.terminal_control.powi(2) + 1e-11,
                "delta {d}"
            );
        }
    }
}
