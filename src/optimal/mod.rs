//! The exact optimum of the paper's Bolza problem (`J = t_f + beta integral c^2`, free `t_f`,
//! soft or soft plus hard bound), over the whole extremal family (notes section 10):
//!
//! - `beta > 0`: every extremal is a closed-form function of `(theta_c, a)` per branch
//!   (`family`); Newton from the fixed point of section 6 (the fast path) and from a grid of seeds
//!   over both unknowns on all four branches finds them all; the cheapest is the optimum.
//! - `beta = 0`: the time-optimal CS and CC paths (`minimum_time`).
//!
//! Every answer is then flown forward by an integrator the solver does not use (`check`); its
//! residuals are the flight's, and an answer that fails the check is never returned as solved.
//! Each carries a certificate: how many extremals were found, the runner-up, and a proven lower
//! bound on the cost.

pub mod check;
pub mod elliptic;
pub mod family;
pub mod fixed_point;
pub mod minimum_time;

use crate::dynamics::integrators::past_deadline;
use crate::feasibility::{collision_course, CollisionCourse, NoIntercept};
use crate::frames::TurnDirection;
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;
use check::Law;
pub use check::Residuals;
use family::{Branch, Converged, Sense, Shape, Unknowns};
use minimum_time::MinimumTimePath;
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::{PI, TAU};

/// How an exact solve ended (in the manner of Clarabel's `SolverStatus`): `Ok(ExactSolution)` is
/// solved and checked; every other outcome is one of these, and none is a panic or a NaN.
#[derive(Debug, Clone, PartialEq, serde::Serialize, thiserror::Error)]
pub enum ExactFailure {
    /// No path reaches the carrier, for the stated (proven) cause.
    #[error(transparent)]
    NoIntercept(NoIntercept),
    /// No extremal was found that passes the flight check; `best_miss_m` is the closest a
    /// candidate's flight came to the carrier (finite; `f64::MAX` when none could be flown).
    #[error("{}", not_converged(.best_miss_m))]
    NotConverged { best_miss_m: f64 },
    /// The caller's deadline passed first.
    #[error("the exact solve ran past its deadline")]
    DeadlineExceeded,
}

/// The text of `NotConverged` (`f64::MAX`: no candidate could be flown).
pub(crate) fn not_converged(best_miss_m: &f64) -> String {
    if *best_miss_m == f64::MAX {
        "the exact solver found no extremal".to_string()
    } else {
        format!(
            "the exact solver's answer failed its flight check (flown miss {best_miss_m:.3e} m)"
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ExactMethod {
    /// An extremal of the closed-form family (`beta > 0`).
    Extremal,
    /// A time-optimal CS or CC path (`beta = 0`).
    MinimumTime,
}

/// How sure the answer is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Certificate {
    /// Distinct extremals (or time-optimal candidates) that reach the carrier.
    pub extremals_found: usize,
    /// The cost of the second-best of them.
    pub runner_up_cost: Option<f64>,
    /// No path costs less: the earliest possible capture (the collision course `t_f*`, or under
    /// the hard bound the minimum time when it was computed), plus `beta` times the Cauchy-Schwarz
    /// bound on the control the net turn needs.
    pub lower_bound_cost: f64,
    /// `(cost - lower bound) / cost`.
    pub lower_bound_gap: f64,
}

/// The shape of an answer, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum PathShape {
    MonotoneTurn,
    STurn,
    TurnStraight,
    TurnTurn,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Path {
    Extremal(Converged),
    MinimumTime(MinimumTimePath),
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExactSolution {
    pub method: ExactMethod,
    pub time_s: f64,
    pub cost: f64,
    /// `theta_c = atan2(mu_y, mu_x)` (relative frame): the heading the path ends near; for
    /// `beta = 0` the heading of the final leg.
    pub collision_heading_rad: f64,
    /// `M = |(mu_x, mu_y)|`, s/m.
    pub costate_magnitude_spm: f64,
    pub initial_control: f64,
    pub turn_direction: TurnDirection,
    /// The heading sweeps more than pi in all.
    pub long_turn: bool,
    pub hard_bound_active: bool,
    pub iterations: usize,
    pub residuals: Residuals,
    pub certificate: Certificate,
    pub path: Path,
    /// `v_u / R_c`, for reports of the path.
    turn_rate_radps: f64,
}

impl ExactSolution {
    /// The returned control as the flight check flies it.
    pub fn law(&self, p: &Params, s: &RelativeState) -> Law {
        match &self.path {
            Path::Extremal(e) => check::extremal_law(p, s, e.branch, &e.unknowns, &e.endpoint),
            Path::MinimumTime(m) => check::minimum_time_law(p, s, m),
        }
    }

    /// States and controls at `times` along the answer, from one flight.
    pub fn sample(
        &self,
        p: &Params,
        s: &RelativeState,
        times: &[f64],
    ) -> Vec<(RelativeState, f64)> {
        let law = self.law(p, s);
        let (_, flight) = check::fly(p, s, &law, self.cost, true);
        times
            .iter()
            .map(|&t| match check::sample(p, &law, &flight, t) {
                Some((z, c)) => (
                    RelativeState {
                        x_m: z[0],
                        y_m: z[1],
                        heading_rad: z[2],
                    },
                    c,
                ),
                None => (*s, self.initial_control),
            })
            .collect()
    }

    /// The state and control at `t_s` along the answer.
    pub fn state_at(&self, p: &Params, s: &RelativeState, t_s: f64) -> (RelativeState, f64) {
        self.sample(p, s, &[t_s])[0]
    }

    pub fn shape(&self) -> PathShape {
        match &self.path {
            Path::Extremal(e) if e.branch.shape == Shape::STurn => PathShape::STurn,
            Path::Extremal(_) => PathShape::MonotoneTurn,
            Path::MinimumTime(m) if m.arcs.last().is_some_and(|a| a.control != 0.0) => {
                PathShape::TurnTurn
            }
            Path::MinimumTime(_) => PathShape::TurnStraight,
        }
    }

    /// `D_f = theta_f - theta_c`, signed.
    pub fn final_heading_error_rad(&self) -> f64 {
        match &self.path {
            Path::Extremal(e) => -e.branch.sense.sign() * e.unknowns.final_error_rad(),
            Path::MinimumTime(m) => match m.arcs.as_slice() {
                [_, last] if last.control != 0.0 => {
                    0.5 * last.control * last.duration_s * self.turn_rate_radps
                }
                _ => 0.0,
            },
        }
    }

    /// The warm start that follows this extremal from a later state (constant along it).
    pub fn warm_start(&self) -> Option<WarmStart> {
        match &self.path {
            Path::Extremal(e) => Some(WarmStart {
                branch: e.branch,
                unknowns: e.unknowns,
                first_leg_s: e.endpoint.first_leg_s,
                cost: e.endpoint.cost,
            }),
            Path::MinimumTime(_) => None,
        }
    }
}

/// What the optimal-feedback law carries from one solve to the next: `theta_c`, `D_f`, the type
/// and the sense are constant along an optimal path (notes section 10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    pub branch: Branch,
    pub unknowns: Unknowns,
    pub first_leg_s: f64,
    /// The extremal's cost from the state it was solved at: the cost to go, which only falls
    /// along it.
    pub cost: f64,
}

/// Seeds per branch of the completeness search: headings `theta_c` around the circle, and
/// `z = ln tan(a/4)` from a final error near `pi` down to `~1e-10` (below that the tail is long
/// and Newton walks `z` linearly, since the endpoint is then affine in `z`).
const SEED_HEADINGS: usize = 32;
/// Seeds of `zeta` (`tan(a/4) = tan(a_max/4) e^zeta`, `family::unknowns_from_relative`): from a
/// path that starts at its turning point (`zeta = 0`) to a final error `~1e-10` of the largest.
const SEED_LOG_ERRORS: [f64; 7] = [-0.02, -0.4, -1.2, -2.5, -5.0, -10.0, -22.0];
/// Newton starts per branch, from the grid's best local minima of the miss.
const STARTS_PER_BRANCH: usize = 6;
/// Newton starts per branch from grid points whose linear model puts a root near them, and how
/// near (in grid cells).
const CELL_STARTS: usize = 4;
const CELL_REACH: f64 = 1.0;

fn seed_from_fixed_point(
    p: &Params,
    s: &RelativeState,
    heading_offset_rad: f64,
) -> Option<(Branch, Unknowns)> {
    let fp = fixed_point::solve(p, s, heading_offset_rad).ok()?;
    let l = &fp.layer;
    let d0 = fp.heading_error0_rad;
    if d0 == 0.0 || !l.layer_rate_radps.is_finite() {
        return None;
    }
    // D_f ~ 8 tan(D_exit / 4) exp(-omega t): the separatrix matched to its turning point.
    let ln_df = (8.0 * (0.25 * l.exit_error_rad).tan()).ln()
        - l.layer_rate_radps * (fp.time_s - l.saturated_s).max(0.0);
    let sense = if d0 > 0.0 { Sense::Right } else { Sense::Left };
    Some((
        Branch::new(sense, Shape::Monotone),
        Unknowns {
            collision_heading_rad: fp.heading_rad,
            log_tan_quarter_final_error: (ln_df - 4f64.ln()).min(-0.05),
        },
    ))
}

/// Newton's starts on every branch, from the grid: the points whose linear model (a Jacobian
/// from their grid neighbours) puts a root within `CELL_REACH` cells, nearest first, at most
/// `CELL_STARTS` a branch; then the local minima of the miss, smallest first, at most
/// `STARTS_PER_BRANCH`. The four branches share each grid point's evaluation
/// (`family::grid_endpoints`).
fn grid_starts(p: &Params, s: &RelativeState, out: &mut Vec<(Branch, Unknowns)>) {
    let r0 = s.range_m();
    let nz = SEED_LOG_ERRORS.len();
    let mut ends = [[[None::<Vector2<f64>>; SEED_LOG_ERRORS.len()]; SEED_HEADINGS]; 4];
    let heading = |i: f64| s.heading_rad + TAU * (i + 0.5) / SEED_HEADINGS as f64;
    let points = (0..SEED_HEADINGS).flat_map(|i| (0..nz).map(move |j| (i, j)));
    for (i, j) in points {
        let e = family::grid_endpoints(p, s, heading(i as f64), SEED_LOG_ERRORS[j]);
        for (b, e) in e.iter().enumerate() {
            ends[b][i][j] = e.map(|e| e.miss_m / r0);
        }
    }
    let zeta_at = |j: f64| {
        let lo = (j.floor().max(0.0) as usize).min(nz - 2);
        let f = j - lo as f64;
        SEED_LOG_ERRORS[lo] + f * (SEED_LOG_ERRORS[lo + 1] - SEED_LOG_ERRORS[lo])
    };
    for (branch, ends) in Branch::ALL.into_iter().zip(&ends) {
        let at = |i: i64, j: i64| -> Option<Vector2<f64>> {
            if !(0..nz as i64).contains(&j) {
                return None;
            }
            ends[i.rem_euclid(SEED_HEADINGS as i64) as usize][j as usize]
        };
        let mut predicted = vec![];
        let mut minima = vec![];
        for i in 0..SEED_HEADINGS as i64 {
            for j in 0..nz as i64 {
                let Some(r) = at(i, j) else { continue };
                // The derivative along each grid direction in index units: central where both
                // neighbours exist, one-sided otherwise.
                let diff = |lo: Option<Vector2<f64>>, hi: Option<Vector2<f64>>| match (lo, hi) {
                    (Some(l), Some(h)) => Some(0.5 * (h - l)),
                    (None, Some(h)) => Some(h - r),
                    (Some(l), None) => Some(r - l),
                    (None, None) => None,
                };
                if let (Some(di), Some(dj)) = (
                    diff(at(i - 1, j), at(i + 1, j)),
                    diff(at(i, j - 1), at(i, j + 1)),
                ) {
                    if let Some(step) = Matrix2::from_columns(&[di, dj]).lu().solve(&(-r)) {
                        let reach = step.amax();
                        if reach <= CELL_REACH {
                            predicted.push((
                                reach,
                                i as f64 + step.x,
                                (j as f64 + step.y).max(0.0),
                            ));
                        }
                    }
                }
                let m = r.norm();
                let lower = (-1i64..=1)
                    .flat_map(|di| (-1i64..=1).map(move |dj| (di, dj)))
                    .filter(|&d| d != (0, 0))
                    .any(|(di, dj)| at(i + di, j + dj).is_some_and(|n| n.norm() < m));
                if !lower {
                    minima.push((m, i as f64, j as f64));
                }
            }
        }
        predicted.sort_by(|a, b| a.0.total_cmp(&b.0));
        minima.sort_by(|a, b| a.0.total_cmp(&b.0));
        let starts = predicted
            .into_iter()
            .take(CELL_STARTS)
            .chain(minima.into_iter().take(STARTS_PER_BRANCH));
        out.extend(starts.map(|(_, i, j)| {
            (
                branch,
                family::unknowns_from_relative(s, branch, heading(i), zeta_at(j)),
            )
        }));
    }
}

fn same_extremal(a: &Converged, b: &Converged) -> bool {
    a.branch == b.branch
        && wrap_angle(a.unknowns.collision_heading_rad - b.unknowns.collision_heading_rad).abs()
            < 1e-7
        && (a.endpoint.cost - b.endpoint.cost).abs() <= 1e-9 * a.endpoint.cost
}

/// The net heading change of an extremal, for `long_turn`.
fn sweep_rad(s: &RelativeState, c: &Converged) -> f64 {
    let a = c.unknowns.final_error_rad();
    let m = -c.branch.sense.sign();
    let d0 = (m * (s.heading_rad - c.unknowns.collision_heading_rad)).rem_euclid(TAU);
    match c.branch.shape {
        Shape::Monotone => d0 - a,
        Shape::STurn => (TAU - a - d0) + (TAU - 2.0 * a),
    }
}

fn from_extremal(
    p: &Params,
    s: &RelativeState,
    c: Converged,
    lower_time_s: f64,
    others: &[f64],
) -> ExactSolution {
    let mut sol = ExactSolution {
        method: ExactMethod::Extremal,
        time_s: c.endpoint.time_s,
        cost: c.endpoint.cost,
        collision_heading_rad: c.unknowns.collision_heading_rad,
        costate_magnitude_spm: c.endpoint.costate_magnitude_spm,
        initial_control: 0.0,
        turn_direction: TurnDirection::Straight,
        long_turn: sweep_rad(s, &c) > PI,
        hard_bound_active: c.endpoint.hard_bound_active,
        iterations: c.iterations,
        residuals: Residuals {
            miss_m: 0.0,
            cost_error: 0.0,
            hamiltonian: 0.0,
            terminal_control: 0.0,
        },
        certificate: certificate(p, c.endpoint.cost, lower_time_s, others),
        path: Path::Extremal(c),
        turn_rate_radps: p.turn_rate_gain_radps(),
    };
    let law = sol.law(p, s);
    let z0 = nalgebra::Vector5::new(s.x_m, s.y_m, s.heading_rad, 0.0, law.initial_costate);
    sol.initial_control = law.control(p, &law.legs[0], false, &z0);
    sol.turn_direction = TurnDirection::of_control(sol.initial_control);
    sol
}

/// `min over t >= t_lb of t + beta A^2 / t`: the Cauchy-Schwarz bound for a path that must spend
/// `integral |c| dt >= A` (`A = R_c |net turn| / v_u`), at least `t_lb` long.
fn turn_cost_bound(beta: f64, a_s: f64, t_lb: f64) -> f64 {
    let t = t_lb.max(beta.sqrt() * a_s);
    if t > 0.0 {
        t + beta * a_s * a_s / t
    } else {
        0.0
    }
}

fn certificate(p: &Params, cost: f64, lower_time_s: f64, others: &[f64]) -> Certificate {
    let lower = turn_cost_bound(p.control_weight, 0.0, lower_time_s).max(lower_time_s);
    Certificate {
        extremals_found: 1 + others.len(),
        runner_up_cost: others.iter().copied().reduce(f64::min),
        lower_bound_cost: lower,
        lower_bound_gap: ((cost - lower) / cost).max(0.0),
    }
}

/// The exact optimum from a relative state (range > 0).
pub fn solve(p: &Params, s: &RelativeState) -> Result<ExactSolution, ExactFailure> {
    solve_with(p, s, None, true)
}

/// Follows a warm start (the optimal-feedback law): Newton from the carried extremal on its own
/// branch (or, past an S-turn's interior turning point, on the monotone branch it became), and
/// the full search only when that extremal has ceased to exist.
pub fn resolve(
    p: &Params,
    s: &RelativeState,
    warm: &WarmStart,
) -> Result<ExactSolution, ExactFailure> {
    solve_with(p, s, Some(warm), true)
}

/// As `resolve` without the search: `NotConverged` when the carried extremal has ceased to
/// exist (the caller decides what to do then).
pub fn follow_only(
    p: &Params,
    s: &RelativeState,
    warm: &WarmStart,
) -> Result<ExactSolution, ExactFailure> {
    solve_with(p, s, Some(warm), false)
}

fn solve_with(
    p: &Params,
    s: &RelativeState,
    warm: Option<&WarmStart>,
    search: bool,
) -> Result<ExactSolution, ExactFailure> {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    let outer: CollisionCourse =
        collision_course(vu, vd, s.x_m, s.y_m).map_err(ExactFailure::NoIntercept)?;
    let heading_error = wrap_angle(s.heading_rad - outer.heading_rad);
    if outer.tangent || heading_error == 0.0 {
        // The slower UAV reaches the carrier only on the exact collision line, at once: any
        // turn leaves it behind. And a UAV already on its collision course flies it: J >= t_f
        // >= t_f* for every path, and the straight line attains both.
        if heading_error != 0.0 {
            return Err(ExactFailure::NoIntercept(NoIntercept::EscapesDuringTurn));
        }
        let straight = MinimumTimePath {
            arcs: vec![minimum_time::Arc {
                control: 0.0,
                duration_s: outer.time_s,
            }],
            time_s: outer.time_s,
        };
        return pick_minimum_time(p, s, vec![straight], outer.time_s);
    }
    let faster_carrier = vd >= vu;
    let min_time = if p.control_weight == 0.0 || (p.hard_bound && faster_carrier) {
        let c = minimum_time::candidates(p, s);
        if c.is_empty() {
            return Err(if faster_carrier {
                ExactFailure::NoIntercept(NoIntercept::EscapesDuringTurn)
            } else {
                ExactFailure::NotConverged {
                    best_miss_m: f64::MAX,
                }
            });
        }
        Some(c)
    } else {
        None
    };
    let lower_time_s = min_time
        .as_ref()
        .map_or(outer.time_s, |c| c[0].time_s.max(outer.time_s));
    if p.control_weight == 0.0 {
        let c = min_time.expect("computed for beta = 0");
        return pick_minimum_time(p, s, c, lower_time_s);
    }
    let found = match warm {
        Some(w) if !search => follow(p, s, w).into_iter().collect(),
        _ => extremals(p, s, warm),
    };
    if past_deadline() {
        return Err(ExactFailure::DeadlineExceeded);
    }
    // The cheapest extremal, checked; should it fail its check the answer is "not converged",
    // never a dearer extremal presented as the optimum.
    let mut found = found.into_iter();
    let Some(best) = found.next() else {
        return Err(ExactFailure::NotConverged {
            best_miss_m: f64::MAX,
        });
    };
    let others: Vec<f64> = found.map(|c| c.endpoint.cost).collect();
    checked(p, s, from_extremal(p, s, best, lower_time_s, &others))
}

fn pick_minimum_time(
    p: &Params,
    s: &RelativeState,
    candidates: Vec<MinimumTimePath>,
    lower_time_s: f64,
) -> Result<ExactSolution, ExactFailure> {
    let others: Vec<f64> = candidates.iter().skip(1).map(|c| c.time_s).collect();
    let best = candidates.into_iter().next().expect("non-empty");
    let vu = p.uav_speed_mps;
    let heading_end = best.arcs.iter().fold(s.heading_rad, |h, a| {
        h + a.control * vu / p.turn_radius_m * a.duration_s
    });
    let c0 = best.arcs.first().map_or(0.0, |a| a.control);
    let sweep: f64 = best
        .arcs
        .iter()
        .map(|a| a.control.abs() * a.duration_s)
        .sum::<f64>()
        * vu
        / p.turn_radius_m;
    let sol = ExactSolution {
        method: ExactMethod::MinimumTime,
        time_s: best.time_s,
        cost: best.time_s,
        collision_heading_rad: wrap_angle(heading_end),
        costate_magnitude_spm: 1.0 / (vu - p.carrier_speed_mps * heading_end.cos()).max(1e-300),
        initial_control: c0,
        turn_direction: TurnDirection::of_control(c0),
        long_turn: sweep > PI,
        hard_bound_active: c0 != 0.0,
        iterations: 0,
        residuals: Residuals {
            miss_m: 0.0,
            cost_error: 0.0,
            hamiltonian: 0.0,
            terminal_control: 0.0,
        },
        certificate: certificate(p, best.time_s, lower_time_s.min(best.time_s), &others),
        path: Path::MinimumTime(best),
        turn_rate_radps: p.turn_rate_gain_radps(),
    };
    checked(p, s, sol)
}

/// The answer flown forward (`check`): returned with the flight's residuals when it passes, and
/// never when it does not.
fn checked(
    p: &Params,
    s: &RelativeState,
    mut sol: ExactSolution,
) -> Result<ExactSolution, ExactFailure> {
    let (res, _) = check::fly(p, s, &sol.law(p, s), sol.cost, false);
    if past_deadline() {
        return Err(ExactFailure::DeadlineExceeded);
    }
    sol.residuals = res;
    if res.passes(s.range_m()) {
        Ok(sol)
    } else {
        Err(ExactFailure::NotConverged {
            best_miss_m: if res.miss_m.is_finite() {
                res.miss_m
            } else {
                f64::MAX
            },
        })
    }
}

/// How far a followed extremal's constants may move in one re-solve (they are constant along an
/// optimal path; a guidance period's drift and a speed update move them a little). Farther, and
/// the law has left its extremal: search again.
///
/// The final error `a = |D_f|` is a heading like `theta_c`, and is held to the same limit in
/// radians; the limit on `z = ln tan(a/4)` is an alternative that matters only for larger `a`.
/// At the end of a long tail `a` is ~1e-39 and `z` is ill-conditioned (the endpoint is nearly
/// affine in `z` with a small slope, and the initial heading error `D0` is near the rounding of
/// `theta_c`): one held guidance period moves `z` by more than 0.5 while `a` moves by nothing
/// a heading could resolve. Rejecting that continuation sent the law to the full search, which
/// returned the same extremal or a dearer one.
const FOLLOW_MAX_HEADING_CHANGE_RAD: f64 = 0.05;
const FOLLOW_MAX_LOG_ERROR_CHANGE: f64 = 0.5;
/// The cost to go falls along an optimal path (by the period's `dt + beta c^2 dt`); it rises
/// only by what the held command's drift and a speed update add, a small fraction. A converged
/// extremal that costs more than this above the carried one is another extremal (seen: a loop
/// of 7.6 s in place of a 3.5 s tail, with `theta_c` 0.02 rad from the carried one), and the
/// search decides instead.
const FOLLOW_MAX_COST_RISE: f64 = 0.01;

/// Newton from the carried extremal. An S-turn past its interior turning point has become the
/// monotone turn of the same sense with the same constants: of the two shapes the one whose
/// endpoint at the carried constants is nearer the carrier is tried first, and the other next.
/// At the interior turning point itself the two shapes are the same path (an S-turn whose first
/// leg has no time left is the monotone turn from that turning point), and the held command
/// leaves the heading a hair to either side of it, where Newton on one of the two shapes can
/// fail while the other converges: both are the continuation.
fn follow(p: &Params, s: &RelativeState, w: &WarmStart) -> Option<Converged> {
    let shapes: &[Shape] = match w.branch.shape {
        Shape::STurn => &[Shape::STurn, Shape::Monotone],
        Shape::Monotone => &[Shape::Monotone],
    };
    let mut ranked: Vec<(Branch, f64)> = shapes
        .iter()
        .map(|&shape| {
            let b = Branch::new(w.branch.sense, shape);
            // The carried constants, brought inside the heading constraint (a guidance step
            // can carry the heading a hair past a turning point).
            let tc = w.unknowns.collision_heading_rad;
            let a_max = family::max_final_error_rad(s, b, tc);
            let zeta = w.unknowns.log_tan_quarter_final_error - (0.25 * a_max).tan().ln();
            let u = family::unknowns_from_relative(s, b, tc, zeta);
            let miss = family::endpoint(p, s, b, &u).map_or(f64::INFINITY, |e| e.miss_m.norm());
            (b, miss)
        })
        .collect();
    // Stable: with neither endpoint defined the carried shape stays first.
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
    let branch = ranked[0].0;
    let mut tries: Vec<Branch> = ranked.iter().map(|r| r.0).collect();
    // On the final straight of a long tail the heading error is below what the held command
    // leaves: the correction that continues the extremal may turn either way.
    let other = Branch::new(
        match branch.sense {
            Sense::Right => Sense::Left,
            Sense::Left => Sense::Right,
        },
        Shape::Monotone,
    );
    let tail = branch.shape == Shape::Monotone
        && family::max_final_error_rad(s, branch, w.unknowns.collision_heading_rad) < 1e-3;
    if tail {
        tries.push(other);
    }
    tries.into_iter().find_map(|b| {
        let c = family::newton(p, s, b, w.unknowns, family::Start::Carried)?;
        let moved_heading =
            wrap_angle(c.unknowns.collision_heading_rad - w.unknowns.collision_heading_rad).abs();
        let moved_log_error =
            (c.unknowns.log_tan_quarter_final_error - w.unknowns.log_tan_quarter_final_error).abs();
        let moved_error = (c.unknowns.final_error_rad() - w.unknowns.final_error_rad()).abs();
        // The opposite sense in a tail has its own `a` (the sign of the last correction): only
        // `theta_c` is carried over to it.
        let error_kept = moved_log_error <= FOLLOW_MAX_LOG_ERROR_CHANGE
            || moved_error <= FOLLOW_MAX_HEADING_CHANGE_RAD
            || b.sense != w.branch.sense;
        let cost_kept = c.endpoint.cost <= w.cost * (1.0 + FOLLOW_MAX_COST_RISE);
        (moved_heading <= FOLLOW_MAX_HEADING_CHANGE_RAD && error_kept && cost_kept).then_some(c)
    })
}

/// Every extremal found from `s`, cheapest first, duplicates removed.
pub fn extremals(p: &Params, s: &RelativeState, warm: Option<&WarmStart>) -> Vec<Converged> {
    let mut found: Vec<Converged> = vec![];
    let push = |c: Converged, found: &mut Vec<Converged>| {
        if !found.iter().any(|f| same_extremal(f, &c)) {
            found.push(c);
        }
    };
    if let Some(w) = warm {
        if let Some(c) = follow(p, s, w) {
            push(c, &mut found);
            return found;
        }
    }
    let mut seeds = vec![];
    for heading_offset_rad in [0.0, -TAU, TAU] {
        seeds.extend(seed_from_fixed_point(p, s, heading_offset_rad));
    }
    grid_starts(p, s, &mut seeds);
    for (b, u) in seeds {
        if past_deadline() {
            break;
        }
        if let Some(c) = family::newton(p, s, b, u, family::Start::Seed) {
            push(c, &mut found);
        }
    }
    found.sort_by(|a, b| a.endpoint.cost.total_cmp(&b.endpoint.cost));
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::paper_relative as paper;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn on_its_collision_course_the_uav_flies_straight() {
        // Dead ahead at 1000 m, carrier moving away at 10 m/s: t = J = 1000 / (20 - 10).
        let s = RelativeState {
            x_m: 1000.0,
            y_m: 0.0,
            heading_rad: 0.0,
        };
        for (beta, hard) in [(1.0, false), (0.0, true), (2.0, true)] {
            let p = Params {
                uav_speed_mps: 20.0,
                carrier_speed_mps: 10.0,
                turn_radius_m: 50.0,
                control_weight: beta,
                hard_bound: hard,
            };
            let sol = solve(&p, &s).unwrap();
            assert!((sol.cost - 100.0).abs() < 1e-12 && (sol.time_s - 100.0).abs() < 1e-12);
            assert_eq!(sol.certificate.lower_bound_gap, 0.0);
        }
    }

    #[test]
    fn paper_exact_optimum_matches_notes() {
        for &(delta, tf, j) in &[(0.08, 1.0209949, 1.0291181), (0.02, 1.0157806, 1.0175966)] {
            let (p, s) = paper(delta);
            let sol = solve(&p, &s).unwrap();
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
            assert!(sol.residuals.passes(s.range_m()), "{:?}", sol.residuals);
            assert!(sol.residuals.hamiltonian < 1e-6, "{:?}", sol.residuals);
        }
    }
}
