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

pub mod bound;
mod certificate;
pub mod check;
pub mod elliptic;
pub mod family;
pub mod fixed_point;
mod follow;
pub mod minimum_time;
mod search;
mod solution;
pub mod timed;

use crate::dynamics::integrators::past_deadline;
use crate::feasibility::{collision_course, CollisionCourse, NoIntercept};
use crate::frames::TurnDirection;
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;
use certificate::certificate;
pub use check::Residuals;
use family::Converged;
use follow::follow;
use minimum_time::MinimumTimePath;
pub use search::{extremals, FreeSearch};
pub(crate) use solution::not_converged;
pub use solution::{
    Certificate, ExactFailure, ExactMethod, ExactSolution, Path, PathShape, WarmStart,
};
use std::f64::consts::PI;

/// The net heading change of an extremal, for `long_turn`.
fn sweep_rad(s: &RelativeState, c: &Converged) -> f64 {
    let a = c.unknowns.final_error_rad();
    let d0 = family::initial_error_rad(s, c.branch, c.unknowns.collision_heading_rad);
    family::net_turn_rad(c.branch.shape, c.endpoint.oscillations, d0, a)
}

/// The solution of the extremal `c`, `lower_cost` its certificate's proven bound.
fn from_extremal(
    p: &Params,
    s: &RelativeState,
    c: Converged,
    lower_cost: f64,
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
        certificate: certificate(c.endpoint.cost, lower_cost, others),
        path: Path::Extremal(c),
        turn_rate_radps: p.turn_rate_gain_radps(),
        held_capture_time_s: None,
    };
    let law = sol.law(p, s);
    let z0 = nalgebra::Vector5::new(s.x_m, s.y_m, s.heading_rad, 0.0, law.initial_costate);
    sol.initial_control = law.control(p, &law.legs[0], false, &z0);
    sol.turn_direction = TurnDirection::of_control(sol.initial_control);
    sol
}

/// The exact optimum from a relative state (range > 0).
pub fn solve(p: &Params, s: &RelativeState) -> Result<ExactSolution, ExactFailure> {
    solve_free(p, s).solution
}

/// A free plan with the search behind it: what a held capture time starts from
/// (`timed::solve_held`), which then need not search the free problem again.
#[derive(Debug, Clone, PartialEq)]
pub struct FreePlan {
    pub solution: Result<ExactSolution, ExactFailure>,
    /// Empty where the answer came from a closed form.
    pub search: FreeSearch,
}

/// `solve`, with its search's record (`FreeSearch`).
pub fn solve_free(p: &Params, s: &RelativeState) -> FreePlan {
    let mut search = FreeSearch::default();
    let solution = solve_with(p, s, None, true, &mut search);
    FreePlan { solution, search }
}

/// Follows a warm start (the optimal-feedback law): Newton from the carried extremal on its own
/// branch (or, past an S-turn's interior turning point, on the monotone branch it became), and
/// the full search only when that extremal has ceased to exist.
pub fn resolve(
    p: &Params,
    s: &RelativeState,
    warm: &WarmStart,
) -> Result<ExactSolution, ExactFailure> {
    solve_with(p, s, Some(warm), true, &mut FreeSearch::default())
}

/// As `resolve` without the search: `NotConverged` when the carried extremal has ceased to
/// exist (the caller decides what to do then).
pub fn follow_only(
    p: &Params,
    s: &RelativeState,
    warm: &WarmStart,
) -> Result<ExactSolution, ExactFailure> {
    solve_with(p, s, Some(warm), false, &mut FreeSearch::default())
}

fn solve_with(
    p: &Params,
    s: &RelativeState,
    warm: Option<&WarmStart>,
    search: bool,
    record: &mut FreeSearch,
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
    *record = match warm {
        Some(w) if !search => FreeSearch::of(follow(p, s, w).into_iter().collect()),
        _ => extremals(p, s, warm),
    };
    if past_deadline() {
        return Err(ExactFailure::DeadlineExceeded);
    }
    // The cheapest extremal, checked; should it fail its check the answer is "not converged",
    // never a dearer extremal presented as the optimum.
    let found = &record.extremals;
    let Some(&best) = found.first() else {
        return Err(ExactFailure::NotConverged {
            best_miss_m: f64::MAX,
        });
    };
    let others: Vec<f64> = found[1..].iter().map(|c| c.endpoint.cost).collect();
    // A following solve (the optimal-feedback law, whose commands carry no certificate) skips
    // the whole problem's bounds: about 2-4 us of a warm step.
    let lower_cost = match warm {
        Some(_) => lower_time_s,
        None => {
            let pieces = bound::LEAST_COST_PIECES;
            let t_lb = lower_time_s.max(bound::earliest_capture_s(p, s, outer.time_s, pieces));
            bound::least_cost(p, s, t_lb, pieces)
        }
    };
    checked(p, s, from_extremal(p, s, best, lower_cost, &others))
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
        certificate: certificate(best.time_s, lower_time_s, &others),
        path: Path::MinimumTime(best),
        turn_rate_radps: p.turn_rate_gain_radps(),
        held_capture_time_s: None,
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
    let res = check::verify(p, s, &sol.law(p, s), sol.cost);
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
