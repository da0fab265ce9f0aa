//! The exact optimum with the capture time bounded below, `t_f >= T` (a landing slot).
//!
//! Where the free optimum captures at or after `T` it is the answer. Otherwise the constrained
//! optimum is either a free extremal that captures later than `T`, or an extremal held at
//! `t_f = T`: the same pendulum `beta c^2 = M v_u (cos a - cos D)` (notes section 10), but with
//! `H = h` constant instead of zero, so `M = (1 - h) / (v_u cos a - v_d cos theta_c)` is a third
//! unknown and `t_f = T` the third equation. The time falls strictly with `M`, so `M` is
//! eliminated per point (`family::endpoint_timed_at`) and the same 2x2 Newton in `(D0, zeta)`
//! runs on each branch, with up to `MAX_OSCILLATIONS` full oscillations between the turning
//! points after the branch's legs (a long wait). `h = dJ*/dT`: how much each second of delay
//! costs, which the fleet planner's sequencing reads.
//!
//! The answer is checked like every other: flown forward, the Hamiltonian compared with `h`.

use super::bound::{least_cost, may_capture_between, Around, CostBound, LEAST_COST_PIECES};
use super::family::{self, Branch, Converged, Sense, Shape, Timed, Unknowns};
use super::search::{self, same_extremal, SenseGrid};
use super::{
    checked, from_extremal, solve_free, ExactFailure, ExactSolution, FreePlan, FreeSearch,
};
use crate::dynamics::integrators::past_deadline;
use crate::feasibility::NoIntercept;
use crate::frames::RelativeState;
use crate::problem::Params;
use nalgebra::{Matrix2x3, Matrix3, Vector2, Vector3};
use std::f64::consts::{PI, TAU};

/// Full oscillations searched after a branch's own legs. Each adds a turn of `2 (2 pi - 2 a)`:
/// a wait is absorbed more cheaply by a lazier turn (the cost of a turn `A` spread over `T` is
/// `beta (R_c A / v_u)^2 / T`), so extra oscillations pay only where the geometry leaves no
/// lazier turn; past two the search's cost doubles for answers never seen to win.
pub const MAX_OSCILLATIONS: u32 = 2;

/// The exact optimum over paths that capture no earlier than `earliest_capture_s`. `beta > 0`
/// (the planner's validation: with `beta = 0` every path that arrives at `T` would cost `T`).
pub fn solve_no_earlier(
    p: &Params,
    s: &RelativeState,
    earliest_capture_s: f64,
) -> Result<ExactSolution, ExactFailure> {
    let FreePlan { solution, search } = solve_free(p, s);
    solve_held(p, s, &solution?, &search, earliest_capture_s)
}

/// `solve_no_earlier` from the free plan of the same problem and its search
/// (`optimal::solve_free`), which a caller that planned it already (the fleet) passes on: its
/// extremals are continued, and of its search only the starts it gave up on run again.
pub fn solve_held(
    p: &Params,
    s: &RelativeState,
    free: &ExactSolution,
    free_search: &FreeSearch,
    earliest_capture_s: f64,
) -> Result<ExactSolution, ExactFailure> {
    let free_extremals = &free_search.extremals;
    let target = earliest_capture_s;
    if free.time_s >= target || p.control_weight == 0.0 {
        return Ok(free.clone());
    }
    if !reachable_from(p, s, target) {
        return Err(ExactFailure::NoIntercept(NoIntercept::OutOfReachAfter {
            time_s: target,
        }));
    }
    // Free extremals that capture later (their `H = 0`: a local optimum of the inequality),
    // and those that capture earlier followed to T (their family deforms continuously as T
    // grows: the grid alone can miss the small delays, where the held path is the free one
    // turned a little more lazily).
    let mut found: Vec<Converged> = vec![];
    let push = |c: Converged, found: &mut Vec<Converged>| {
        let dup = found
            .iter()
            .any(|f| f.endpoint.oscillations == c.endpoint.oscillations && same_extremal(f, &c));
        if !dup {
            found.push(c);
        }
    };
    for &c in free_extremals {
        if c.endpoint.time_s >= target {
            push(c, &mut found);
        } else if let Some(held) = follow_to(p, s, &c, target) {
            push(held, &mut found);
        }
    }
    let r0 = s.range_m();
    // No held path costs less than `T + beta (R_c / v_u)^2 A^2 / T`, `A` its net turn
    // (Cauchy-Schwarz: `integral c^2 >= (integral |c|)^2 / T`): a Newton run stops at an iterate
    // whose bound is above the cheapest extremal found so far (the continuations, first).
    let k = p.control_weight * (p.turn_radius_m / p.uav_speed_mps).powi(2);
    let mut incumbent = found
        .iter()
        .map(|c| c.endpoint.cost)
        .fold(f64::INFINITY, f64::min);
    let at_target = CostBound::at_time(p, s, target);
    let (right, left) = (
        SenseGrid::new(s, Sense::Right),
        SenseGrid::new(s, Sense::Left),
    );
    for oscillations in 0..=MAX_OSCILLATIONS {
        let timed = Timed {
            capture_time_s: target,
            oscillations,
        };
        for branch in Branch::ALL {
            let grid = match branch.sense {
                Sense::Right => &right,
                Sense::Left => &left,
            };
            let at = |d0: f64, z: f64| family::endpoint_timed_at(p, s, branch, d0, z, timed);
            // A cell (`dd0`, `da` its reach; zero at a point) is too dear: by its least net turn,
            // or by the range and the heading's variation at T (`CostBound`; its turning points
            // move by at most `dd0 + da` across the cell).
            // `around`: a cell's, or a Newton iterate's (`bound::Around`).
            let beaten = |d0: f64, a: f64, dd0: f64, da: f64, around: Around, incumbent: f64| {
                let turn = family::net_turn_rad(branch.shape, oscillations, d0, a);
                let least = (turn - dd0 - a_weight(branch.shape, oscillations) * da).max(0.0);
                let level = incumbent * (1.0 + 1e-9);
                target + k * least * least / target > level
                    || at_target
                        .as_ref()
                        .is_some_and(|b| b.excludes(branch, oscillations, d0, a, around, level))
            };
            let miss_at = |d0: f64, z: f64| at(d0, z).map(|e| e.miss_m / r0);
            // Grid points whose cell no held path can make cheaper than the incumbent are not
            // evaluated (under the hard bound each is a root in M).
            let excluded = |d0: f64, a: f64, dd0: f64, da: f64| {
                let cell = Around::Cell {
                    slack_rad: dd0 + da,
                };
                beaten(d0, a, dd0, da, cell, incumbent)
            };
            let starts = grid.starts(s, branch, miss_at, excluded);
            for seed in starts {
                if past_deadline() {
                    return Err(ExactFailure::DeadlineExceeded);
                }
                let hopeless =
                    |d0: f64, a: f64| beaten(d0, a, 0.0, 0.0, Around::Iterate, incumbent);
                let c = family::newton_with(s, branch, seed, family::Start::Seed, at, hopeless);
                if let Some(c) = c {
                    incumbent = incumbent.min(c.endpoint.cost);
                    push(c, &mut found);
                }
            }
        }
    }
    // Free extremals that capture after T and cost less than every held one: the free search
    // pruned whatever cost more than the free optimum (its starts given up run again here),
    // and where no path meets the carrier at T itself (a zigzag cannot stretch that far under
    // the hard bound) a later capture, a loop for example, is the answer.
    let ceiling = incumbent * (1.0 + 1e-9);
    for c in search::extremals_after(p, s, target, ceiling, Some(free_search)) {
        push(c, &mut found);
    }
    if past_deadline() {
        return Err(ExactFailure::DeadlineExceeded);
    }
    found.sort_by(|a, b| a.endpoint.cost.total_cmp(&b.endpoint.cost));
    let mut found = found.into_iter();
    let Some(best) = found.next() else {
        // Nothing found: a proof that no path meets the carrier from T on makes it an answer.
        if !may_capture_after(p, s, target) {
            return Err(ExactFailure::NoIntercept(NoIntercept::OutOfReachAfter {
                time_s: target,
            }));
        }
        return Err(ExactFailure::NotConverged {
            best_miss_m: f64::MAX,
        });
    };
    let others: Vec<f64> = found.map(|c| c.endpoint.cost).collect();
    // No path that captures at T or later costs less than the bound from T, nor less than
    // the free problem's.
    let lower = least_cost(p, s, target, LEAST_COST_PIECES).max(free.certificate.lower_bound_cost);
    let mut sol = from_extremal(p, s, best, lower, &others);
    sol.held_capture_time_s = (best.endpoint.time_s < target * (1.0 + 1e-12)).then_some(target);
    checked(p, s, sol)
}

/// Follows the extremal `c` (free, capturing before `target`) along its branch as its capture
/// time is held later, to `target`, by pseudo-arclength continuation of the curve of held
/// extremals in `(D0, zeta, tau)` (`tau = (T - t_f) / (target - t_f)`, `zeta` weighted by its
/// depth): each step predicts along the curve's tangent (the null vector of the endpoint's 2 x 3
/// Jacobian) and corrects back onto it at a fixed distance along that tangent, so a stretch
/// where the path moves much faster than `T` (the costate passing near zero, where `theta_c`
/// turns by `pi` while `T` barely moves) costs no more steps than its length, and a fold (the
/// tangent's `tau` turning negative: no held extremal of this branch beyond it) ends the follow
/// at once instead of after halving the step to nothing. `None` at a fold, at the branch's edge
/// (`zeta > 0`: the path starts at a turning point and changes shape; the grid searches both
/// shapes), or where the steps shrink below `FOLLOW_MIN_ARC`.
fn follow_to(p: &Params, s: &RelativeState, c: &Converged, target: f64) -> Option<Converged> {
    let t0 = c.endpoint.time_s;
    let span = target - t0;
    let branch = c.branch;
    let scale = 1.0 / s.range_m();
    let l = family::log_tan_quarter_max;
    let d0 = family::initial_error_rad(s, branch, c.unknowns.collision_heading_rad);
    let zeta0 = (c.unknowns.log_tan_quarter_final_error - l(d0)).min(0.0);
    // A tail's depth sets the scale on which its `zeta` moves.
    let wz = 1.0 / (1.0 + zeta0.abs());
    let unknowns = |y: &Vector3<f64>| Unknowns {
        collision_heading_rad: s.heading_rad + branch.sense.sign() * y.x,
        log_tan_quarter_final_error: (y.y / wz).min(0.0) + l(y.x),
    };
    let miss = |y: &Vector3<f64>| -> Option<Vector2<f64>> {
        if !(y.x > 0.0 && y.x < TAU && y.y <= 0.0) {
            return None;
        }
        let timed = Timed {
            capture_time_s: t0 + span * y.z,
            oscillations: 0,
        };
        let z = unknowns(y).log_tan_quarter_final_error;
        family::endpoint_timed_at(p, s, branch, y.x, z, timed).map(|e| e.miss_m * scale)
    };
    // Forward differences, inwards in `D0` and `zeta` (as `family::newton_with`); the step in
    // `tau` moves `T` by at least 1e-9 of itself, above its rounding.
    let jacobian = |y: &Vector3<f64>, r: &Vector2<f64>| -> Option<Matrix2x3<f64>> {
        let room = y.x.min(TAU - y.x);
        let hd = (1e-7 * room.min(1.0)).max(1e-8) * if y.x < PI { 1.0 } else { -1.0 };
        let hz = -1e-7 * (wz + y.y.abs());
        let ht = 1e-7f64.max(1e-9 * t0 / span);
        let steps = [hd, hz, ht];
        let mut j = Matrix2x3::zeros();
        for (k, h) in steps.into_iter().enumerate() {
            let mut yk = *y;
            yk[k] += h;
            j.set_column(k, &((miss(&yk)? - r) / h));
        }
        Some(j)
    };
    // The null vector of `J`, oriented along `along`.
    let tangent = |j: &Matrix2x3<f64>, along: &Vector3<f64>| -> Option<Vector3<f64>> {
        let t = j.row(0).transpose().cross(&j.row(1).transpose());
        let t = t.try_normalize(0.0)?;
        Some(if t.dot(along) < 0.0 { -t } else { t })
    };
    let mut y = Vector3::new(d0, wz * zeta0, 0.0);
    let mut j = jacobian(&y, &miss(&y)?)?;
    let mut tan = tangent(&j, &Vector3::z())?;
    let mut arc = FOLLOW_FIRST_ARC;
    for _ in 0..FOLLOW_STEPS {
        if past_deadline() || arc < FOLLOW_MIN_ARC || tan.z <= 0.0 {
            return None;
        }
        // The target within this step: the held extremal there, from the tangent's point at it.
        if y.z + arc * tan.z >= 1.0 {
            let at_target = y + tan * ((1.0 - y.z) / tan.z);
            let timed = Timed {
                capture_time_s: target,
                oscillations: 0,
            };
            let at = |d0: f64, z: f64| family::endpoint_timed_at(p, s, branch, d0, z, timed);
            let seed = unknowns(&at_target);
            let held =
                family::newton_with(s, branch, seed, family::Start::Continuation, at, |_, _| {
                    false
                });
            if held.is_some() {
                return held;
            }
            arc = 0.5 * (1.0 - y.z) / tan.z;
            continue;
        }
        // Corrector on `G = [miss; tan . (y - predicted)] = 0`, from the last point's `J`
        // updated by Broyden's rank-one steps (one evaluation an iteration).
        let mut predicted = y + tan * arc;
        // Across D0 = pi zeta's reference `a_max = min(D0, 2 pi - D0)` turns, and the curve has
        // a kink in (D0, zeta): the step is taken as linear in `z = zeta + ln tan(a_max / 4)`
        // instead, in which it is smooth, and corrected from a Jacobian of the far side (domain
        // seed 38 at a delay of 1e-4 kept its held path across it only by rounding).
        let mut jp = j;
        if (predicted.x - PI) * (y.x - PI) < 0.0 {
            let kink =
                l(y.x) + arc * tan.x * family::log_tan_quarter_max_slope(y.x) - l(predicted.x);
            predicted.y += wz * kink;
            if let Some(far) = miss(&predicted).and_then(|r| jacobian(&predicted, &r)) {
                jp = far;
            }
        }
        let mut b = Matrix3::from_rows(&[
            jp.row(0).into_owned(),
            jp.row(1).into_owned(),
            tan.transpose(),
        ]);
        let g_at = |x: &Vector3<f64>| {
            miss(x).map(|r| (r, Vector3::new(r.x, r.y, tan.dot(&(x - predicted)))))
        };
        let mut x = predicted;
        let mut corrected = None;
        if let Some((mut rx, mut g)) = g_at(&x) {
            for k in 0..FOLLOW_CORRECTIONS {
                if rx.amax() <= FOLLOW_TOL {
                    corrected = Some((x, rx, k));
                    break;
                }
                let Some(dx) = b.lu().solve(&(-g)) else { break };
                let Some((rn, gn)) = g_at(&(x + dx)) else {
                    break;
                };
                if gn.norm() > 0.9 * g.norm() {
                    break;
                }
                b += (gn - g - b * dx) * dx.transpose() / dx.norm_squared();
                (x, rx, g) = (x + dx, rn, gn);
            }
        }
        match corrected.and_then(|(x, rx, k)| Some((x, jacobian(&x, &rx)?, k))) {
            Some((x, jx, corrections)) => {
                (y, j, tan) = (x, jx, tangent(&jx, &tan)?);
                // A quick correction: the curve is straighter than the step.
                if corrections <= FOLLOW_QUICK {
                    arc = (2.0 * arc).min(FOLLOW_MAX_ARC);
                }
            }
            None => arc *= 0.5,
        }
    }
    None
}

/// The continuation's arc lengths in `(D0, weighted zeta, tau)`: the first (a quarter of the
/// delay where the curve runs along `tau`), the longest, and the shortest before the follow
/// gives up (ten halvings of the first); at most `FOLLOW_STEPS` steps.
const FOLLOW_FIRST_ARC: f64 = 0.25;
const FOLLOW_MAX_ARC: f64 = 1.0;
const FOLLOW_MIN_ARC: f64 = 2.5e-4;
const FOLLOW_STEPS: usize = 200;
/// Corrector iterations, and the miss (relative to the range) at which a point is on the curve:
/// the final solve at the target then takes it to `family::NEWTON_TOL`.
const FOLLOW_CORRECTIONS: usize = 8;
const FOLLOW_TOL: f64 = 1e-9;
/// Corrections within which a step counts as quick, and the next one is twice as long.
const FOLLOW_QUICK: usize = 3;

/// Some path of length `v_u T` reaches the carrier at some `t >= T`. The shortfall
/// `f(t) = v_u t - |p0 + v_d t e_x|` is concave (a norm of an affine map is convex); it is
/// non-negative at the free optimum's time `t* < T`, so once negative at `T` it falls for ever.
/// A slower carrier never escapes (`f -> (v_u - v_d) t`).
fn reachable_from(p: &Params, s: &RelativeState, t: f64) -> bool {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    vd < vu || vu * t >= (s.x_m + vd * t).hypot(s.y_m)
}

/// Splits of the window of capture times the proof of `may_capture_after` may make.
const OUT_OF_REACH_PIECES: usize = 256;

/// Whether some path may meet the carrier at `T` or later (`false` is a proof). A faster
/// carrier is out of reach by length after the later root of `|d(t)| = v_u t` (`|d(t)|` is
/// convex, so `f(t) = |d(t)| - v_u t` is too, and positive past that root it grows for ever);
/// up to it, the hard bound's turn is counted (`bound::may_capture_between`).
fn may_capture_after(p: &Params, s: &RelativeState, t: f64) -> bool {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    if vd <= vu {
        return true;
    }
    // (vd^2 - vu^2) t^2 + 2 x vd t + x^2 + y^2 = 0; its later root.
    let (a, b, c) = (
        vd * vd - vu * vu,
        2.0 * s.x_m * vd,
        s.x_m.hypot(s.y_m).powi(2),
    );
    let disc = b * b - 4.0 * a * c;
    if disc.is_nan() {
        return true;
    }
    if disc < 0.0 {
        // Never within reach by length.
        return false;
    }
    match window_end_past(p, s, (-b + disc.sqrt()) / (2.0 * a)) {
        Some(end) => may_capture_between(p, s, t, end, OUT_OF_REACH_PIECES),
        None => true,
    }
}

/// A time past the later root of `f(t) = |d(t)| - v_u t`, from its rounded value `root`: near
/// a double root the quadratic's rounding moves the root by up to `sqrt(eps)` of itself, so
/// the end is widened until `f` there is positive by more than the rounding of its own
/// evaluation (a few ulps of `|x| + |y| + (v_d + v_u) t`; 1e-14 of it is ~45), which with `f`
/// convex and negative before is a proof. `None` where no widening shows it.
fn window_end_past(p: &Params, s: &RelativeState, root: f64) -> Option<f64> {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    [1e-9, 1e-7, 1e-5, 1e-3].into_iter().find_map(|margin| {
        let end = root * (1.0 + margin);
        let f = (s.x_m + vd * end).hypot(s.y_m) - vu * end;
        let rounding = 1e-14 * (s.x_m.abs() + s.y_m.abs() + (vd + vu) * end);
        (f > rounding).then_some(end)
    })
}

/// How far the net turn moves per unit of `a` (`family::net_turn_rad`): across a grid cell it
/// moves by at most `|dD0|` plus this times `|da|`.
fn a_weight(shape: Shape, oscillations: u32) -> f64 {
    let legs = match shape {
        Shape::Monotone => 1.0,
        Shape::STurn => 3.0,
    };
    legs + 4.0 * oscillations as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimal::{solve, Path};

    fn params(vd: f64, beta: f64, hard: bool) -> Params {
        Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: vd,
            turn_radius_m: 50.0,
            control_weight: beta,
            hard_bound: hard,
        }
    }

    const S: RelativeState = RelativeState {
        x_m: 1000.0,
        y_m: 300.0,
        heading_rad: 2.0,
    };

    /// The cases of these tests: a carrier at rest, a slower one (soft and hard), and a faster
    /// one coming from behind.
    fn cases() -> Vec<(Params, RelativeState)> {
        vec![
            (params(0.0, 1.0, false), S),
            (params(12.0, 2.0, false), S),
            (params(12.0, 2.0, true), S),
            (params(25.0, 1.0, true), RelativeState { x_m: -1000.0, ..S }),
        ]
    }

    /// The held search's cost bound at T (`CostBound::at_time`, the branch's legs and its
    /// oscillations' swings) holds under every held optimum of 300 domain cases (delays of 1%
    /// to 150%) and of long waits.
    #[test]
    fn no_held_optimum_costs_less_than_its_bound_at_the_time() {
        use crate::examples::{domain_case, SplitMix64};
        let mut checked = [0usize; 3];
        // The domain's cases, and this module's with long waits (the likeliest to oscillate).
        let long = cases()
            .into_iter()
            .flat_map(|c| [2.0, 4.0, 8.0].map(|f| (c, f)));
        let domain = (0..300).map(|seed| {
            let f = 1.0 + SplitMix64::new(seed).within(0.01, 1.5);
            (domain_case(seed), f)
        });
        for ((p, s), factor) in domain.chain(long) {
            let Ok(free) = solve(&p, &s) else { continue };
            if p.control_weight == 0.0 {
                continue;
            }
            let t = free.time_s * factor;
            let Ok(sol) = solve_no_earlier(&p, &s, t) else {
                continue;
            };
            let Path::Extremal(c) = sol.path else {
                continue;
            };
            if sol.held_capture_time_s.is_none() {
                continue;
            }
            let b = CostBound::at_time(&p, &s, t).unwrap();
            let d0 = family::initial_error_rad(&s, c.branch, c.unknowns.collision_heading_rad);
            let osc = c.endpoint.oscillations;
            let lower = b.lower(
                c.branch,
                osc,
                d0,
                c.unknowns.final_error_rad(),
                Around::Root,
            );
            assert!(
                lower <= sol.cost * (1.0 + 1e-9),
                "{p:?} {s:?} T {t}: {lower} > {}",
                sol.cost
            );
            checked[osc.min(2) as usize] += 1;
        }
        // No held optimum has oscillated in these cases (nor in 1,200 domain cases held 3 to 12
        // times their free time): the swings' legs are checked against the family's net turn
        // in bound.rs.
        assert!(checked[0] > 150, "{checked:?}");
    }

    #[test]
    fn a_held_capture_time_is_met_and_flown() {
        for (p, s) in cases() {
            let free = solve(&p, &s).unwrap();
            let faster = p.carrier_speed_mps > p.uav_speed_mps;
            let factors: &[f64] = if faster {
                &[1.01, 1.1, 1.5, 2.0]
            } else {
                &[1.01, 1.1, 1.5, 2.0, 4.0]
            };
            for &k in factors {
                let t = k * free.time_s;
                let sol =
                    solve_no_earlier(&p, &s, t).unwrap_or_else(|e| panic!("{p:?} T {t}: {e}"));
                // Held at T to the solver's rounding; flown forward to the carrier (the check).
                assert!(
                    (sol.time_s - t).abs() < 1e-9 * t,
                    "{p:?}: {} vs {t}",
                    sol.time_s
                );
                assert_eq!(sol.held_capture_time_s, Some(t));
                assert!(
                    sol.residuals.passes(s.range_m()),
                    "{p:?} T {t}: {:?}",
                    sol.residuals
                );
                // A delay costs: J > J_free, J >= T; the cost rate h = dJ/dT is positive.
                assert!(sol.cost > free.cost && sol.cost >= t, "{p:?} T {t}");
                assert!(sol.delay_cost_rate() > 0.0, "{p:?} T {t}");
                assert!(
                    sol.residuals.hamiltonian < 1e-6,
                    "{p:?} T {t}: {:?}",
                    sol.residuals
                );
                assert!(sol.warm_start().is_none());
            }
        }
    }

    #[test]
    fn the_delay_cost_rate_is_the_cost_s_slope() {
        // dJ*/dT = h (the value's sensitivity to the fixed final time), checked by a central
        // difference of independent solves. Its error is O(dT^2) (measured: 3.5e-5 of h at
        // dT = 1e-3 T, so ~3.5e-7 at 1e-4 T) plus the costs' rounding, ~1e-12 J / dT < 1e-7 h.
        for (p, s) in cases() {
            let free = solve(&p, &s).unwrap();
            for k in [1.05, 1.5] {
                let t = k * free.time_s;
                let dt = 1e-4 * t;
                let at = |t: f64| solve_no_earlier(&p, &s, t).unwrap();
                let h = at(t).delay_cost_rate();
                let slope = (at(t + dt).cost - at(t - dt).cost) / (2.0 * dt);
                assert!(
                    (slope - h).abs() < 1e-5 * h,
                    "{p:?} T {t}: slope {slope} h {h}"
                );
            }
        }
    }

    #[test]
    fn an_earlier_bound_than_the_free_optimum_changes_nothing() {
        for (p, s) in cases() {
            let free = solve(&p, &s).unwrap();
            for t in [0.0, 0.5 * free.time_s, free.time_s] {
                assert_eq!(solve_no_earlier(&p, &s, t).unwrap(), free);
            }
        }
    }

    #[test]
    fn a_held_optimum_between_grid_points_is_found() {
        // A 0.1% delay of a nearly straight approach: the held optimum is a Left S-turn through
        // 0.14 rad, in a valley narrower than a grid cell (0.2 rad of heading); the dearer Right
        // S-turn (J 116.0986) was the answer when grid points were excluded by their own turn
        // alone. 116.0674 is the cheapest extremal of the unpruned search.
        let p = Params {
            uav_speed_mps: 19.175670423260577,
            carrier_speed_mps: 2.6921724666761286,
            turn_radius_m: 67.76471047171201,
            control_weight: 4.870757077099148,
            hard_bound: false,
        };
        let s = RelativeState {
            x_m: -2424.8855171096225,
            y_m: 691.4682020723096,
            heading_rad: 2.7721916758535006,
        };
        let t = 1.001 * solve(&p, &s).unwrap().time_s;
        let sol = solve_no_earlier(&p, &s, t).unwrap();
        assert!(
            sol.cost <= 116.06738740499684 * (1.0 + 1e-9),
            "{}",
            sol.cost
        );
    }

    #[test]
    fn small_delays_keep_the_held_path_next_to_the_free_one() {
        // Delays of 1e-4 and 3e-5 of the free time (domain seeds from a review): following the
        // free optimum to T took up to ~110 steps of a continuation in T alone here, and a
        // follow cut to four such steps answered a later capture or a far dearer held path (2x
        // to 2,000x; seed 3807, a faster carrier, "not converged"), the grid not finding the
        // held one. The held optima cost 2e-5 to 3.5e-4 more than the free ones (2.4e-3 at a
        // delay of 3e-3).
        use crate::examples::domain_case;
        for (seed, delay) in [
            (41, 1e-4),
            (3807, 1e-4),
            (550, 1e-4),
            (1663, 1e-4),
            (5183, 1e-4),
            (5931, 3e-5),
            // The continuation in T alone answered these 1.08x to 212,667x dearer (1827: not
            // converged); the arclength follow, cheaper than those, flown, and each within the
            // transcription's error bar (3,904 domain seeds at 14 delays, none dearer).
            (942, 2e-5),
            (38, 1e-4),
            (1187, 1e-5),
            (1264, 1e-6),
            (1265, 3e-4),
            (1798, 3e-3),
            (1827, 3e-4),
            (3913, 1e-6),
            (4174, 1e-5),
            (5180, 1e-5),
        ] {
            let (p, s) = domain_case(seed);
            let free = solve(&p, &s).unwrap();
            let t = free.time_s * (1.0 + delay);
            let sol = solve_no_earlier(&p, &s, t).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
            assert!(
                sol.cost <= free.cost * (1.0 + 1e-3 + delay),
                "seed {seed}: {} against the free {}",
                sol.cost,
                free.cost
            );
        }
    }

    #[test]
    fn the_proof_s_window_ends_past_a_nearly_double_root() {
        // A carrier at 25 m/s from 1 km behind passes at just the UAV's reach (20 m/s) where
        // y = 4/3 |x|: |d(t)| = v_u t then has a double root at 111.1 s. Slightly nearer, two
        // roots close together, which the quadratic's rounding moves by up to ~1e-8 of their
        // time: the end must be past the later one, shown by |d| > v_u t there (at 1e-14 the
        // end the proof had used, 1e-9 past the rounded root, has |d| - v_u t = 0).
        let p = params(25.0, 1.0, true);
        let mut ends = 0;
        for delta in [1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14] {
            let (x, y) = (-1000.0, 4000.0 / 3.0 * (1.0 - delta));
            let s = RelativeState {
                x_m: x,
                y_m: y,
                heading_rad: 0.0,
            };
            let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
            let (a, b, c) = (vd * vd - vu * vu, 2.0 * x * vd, x * x + y * y);
            let disc = b * b - 4.0 * a * c;
            if disc < 0.0 {
                continue;
            }
            let root = (-b + disc.sqrt()) / (2.0 * a);
            let end = window_end_past(&p, &s, root).expect("an end past the root");
            assert!(end >= root && end <= root * (1.0 + 1e-3));
            assert!((s.x_m + vd * end).hypot(s.y_m) > vu * end, "{delta}: {end}");
            ends += 1;
        }
        assert!(ends >= 4, "{ends}");
    }

    #[test]
    fn a_faster_carrier_out_of_reach_from_then_on_is_no_intercept() {
        // From behind at 25 m/s, 1000 m back: the UAV (20 m/s) reaches it only while
        // 20 t >= |25 t - 1000| (t in [22.2, 200]) and the turn allows.
        let (p, s) = cases()[3];
        assert_eq!(
            solve_no_earlier(&p, &s, 250.0),
            Err(ExactFailure::NoIntercept(NoIntercept::OutOfReachAfter {
                time_s: 250.0
            }))
        );
    }
}
