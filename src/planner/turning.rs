//! Plans against a carrier turning at a constant rate: the plan against a straight carrier that
//! stands in for it over the plan's own intercept time `T` (`frames::StandIn`), `T` a root of
//! `g(T) = plan(stand_in(T)).time - T`.
//!
//! The stand-in's optimum can jump between extremals as `T` moves (two of equal cost trade
//! places), and `g` jumps with it: the secant, or a scan's bisection, then closes on the jump,
//! where no root is. Each extremal of the stand-in moves continuously with `T` between its folds,
//! and so does its own `g`: where the plain iteration does not settle, the extremals on both
//! sides of a sign change of `g` are followed in `T` (`optimal::follow_only`, from the stand-in
//! before) to their own roots, and the cheaper root is the plan.

use super::{plan_straight_with, Plan, PlanError, ValidPlanRequest};
use crate::dynamics::integrators::past_deadline;
use crate::frames::{
    chord_intercept_time, chord_scan, earliest_chord_intercept_time, wrap_angle, StandIn,
    CHORD_TOLERANCE, ROUNDING_TOLERANCE, SCAN_HORIZON_FACTOR,
};
use crate::optimal::{self, WarmStart};

/// Stand-ins solved at most to follow one extremal in `T` to its root (`root_on_branch`).
const FOLLOW_EVALUATIONS: usize = 60;
/// Halvings in a row of a step the follow cannot take (the extremal's constants move too far
/// for `optimal::follow_only`) after which the extremal has ended (a fold): a step a
/// millionth of the first.
const FOLD_HALVINGS: u32 = 20;
/// Sign changes of `g` whose extremals are followed, earliest `T` first.
const RESCUED_SIGN_CHANGES: usize = 2;

/// The extremal a stand-in's plan flies, and the course of that stand-in's relative frame (the
/// extremal's `theta_c` is relative to it).
#[derive(Debug, Clone, Copy)]
struct Carried {
    warm: WarmStart,
    course_rad: f64,
}

/// One evaluation of `g`: the stand-in at `T` and its plan's intercept time, cost and extremal.
#[derive(Debug, Clone, Copy)]
struct Eval {
    t_s: f64,
    time_s: f64,
    cost: f64,
    carried: Option<Carried>,
}

impl Eval {
    fn of(t_s: f64, plan: &Plan, carried: Option<Carried>) -> Self {
        Self {
            t_s,
            time_s: plan.time_to_intercept_s,
            cost: plan.cost,
            carried,
        }
    }

    /// `g(T)`: how much later than `T` the stand-in at `T` is met.
    fn g_s(&self) -> f64 {
        self.time_s - self.t_s
    }
}

/// A turning carrier's plan: both stand-ins settled and the cheaper plan kept: the arc's tangent
/// at `T`, whose roots are the turning problem's extremals (its capture point, time and cost are
/// exact, to the root's tolerance), and the chord, whose root is a path that meets the carrier at
/// a cost above the optimum (the fallback where no tangent root settles, and a check on the
/// tangent's root: a cheaper chord means that root is not the optimum). `T` is the root from the
/// straight carrier's time (`frames::chord_intercept_time`); when the straight carrier escapes,
/// the earliest root (`frames::earliest_chord_intercept_time`, a scan over one period of the
/// carrier's circle and more): a turning carrier comes round. A stand-in whose solve fails
/// counts as too early there (a root beside it can be missed) and does not undo a root settled
/// elsewhere. The plan's warnings say which it is. The carrier's samples are on its arc.
pub(super) fn plan(valid: &ValidPlanRequest, turn_rate: f64) -> Result<Plan, PlanError> {
    let carrier0 = valid.request.scenario.carrier;
    // The stand-in's plan at `T`; with `follow`, its exact solve follows that extremal (turned
    // into the stand-in's frame) instead of searching. The trajectory is sampled only as asked
    // (the root's plan; a probe's is not looked at).
    let at = |stand_in: StandIn,
              t_s: f64,
              follow: Option<&Carried>,
              sampled: bool|
     -> Result<(Plan, Option<Carried>), PlanError> {
        let mut req = valid.request;
        req.carrier_turn_rate_radps = 0.0;
        if !sampled {
            req.trajectory_samples = 0;
        }
        req.scenario.carrier = carrier0.stand_in(stand_in, turn_rate, t_s);
        // A stand-in is no faster than the carrier; its start is within the range plus twice
        // the carrier's travel: the domain validated, or a field violation of the stand-in's.
        let v = ValidPlanRequest::new(req).map_err(PlanError::Invalid)?;
        let course_rad = v.problem.frame.course_rad;
        let mut warm = None;
        let plan = plan_straight_with(&v, &mut |p, s| {
            let sol = match follow {
                Some(c) => {
                    let mut w = c.warm;
                    w.unknowns.collision_heading_rad -= wrap_angle(course_rad - c.course_rad);
                    optimal::follow_only(p, s, &w)
                }
                None => optimal::solve(p, s),
            };
            if let Ok(sol) = &sol {
                warm = sol.warm_start();
            }
            sol
        })?;
        Ok((plan, warm.map(|warm| Carried { warm, course_rad })))
    };
    // Against a straight carrier that escapes, the turning one may still be met on its
    // circle: the stand-ins are then scanned for the earliest intercept, and one without an
    // intercept only says "too early".
    let straight = match at(StandIn::EndTangent, 0.0, None, false) {
        Ok((plan, _)) => Ok(plan.time_to_intercept_s),
        Err(PlanError::NoIntercept(n)) => Err(n),
        Err(e) => return Err(e),
    };
    // The plan at a settled root: the probe's there where no samples are asked for, else the
    // same solve again, sampled (a full search, or the follow of the root's own extremal), its
    // time checked to be that root's.
    let at_root = |stand_in: StandIn, t_s: f64, follow: Option<&Carried>, probe: Plan| {
        if valid.request.trajectory_samples == 0 {
            return Ok(probe);
        }
        let (plan, _) = at(stand_in, t_s, follow, true)?;
        if (plan.time_to_intercept_s - t_s).abs() <= ROUNDING_TOLERANCE * t_s.max(1.0) {
            Ok(plan)
        } else {
            Err(PlanError::TurningCarrier { last_time_s: t_s })
        }
    };
    let settle = |stand_in: StandIn| -> Result<(Plan, bool), PlanError> {
        let mut evals: Vec<Eval> = vec![];
        let mut last_plan = None;
        let mut error = None;
        // Where a scan stops at the latest time its cap allows (no cap for the secant).
        let mut scan_cap_s = f64::INFINITY;
        let mut time_for = |t: f64| match at(stand_in, t, None, false) {
            Ok((plan, carried)) => {
                evals.push(Eval::of(t, &plan, carried));
                let time_s = plan.time_to_intercept_s;
                last_plan = Some(plan);
                Some(time_s)
            }
            Err(PlanError::NoIntercept(_)) if straight.is_err() => None,
            Err(e) => {
                error = Some(e);
                None
            }
        };
        let settled = match &straight {
            Ok(t0) => chord_intercept_time(&mut time_for, *t0),
            Err(n) => {
                let p = &valid.problem.params;
                let scan = chord_scan(
                    p.uav_speed_mps,
                    p.carrier_speed_mps,
                    valid.problem.initial.range_m(),
                    p.turn_radius_m,
                    turn_rate,
                )
                .ok_or(PlanError::NoIntercept(*n))?;
                let t = earliest_chord_intercept_time(&mut time_for, scan.0, scan.1);
                if t.is_none() && error.is_none() && evals.is_empty() {
                    return Err(PlanError::NoIntercept(*n));
                }
                scan_cap_s = SCAN_HORIZON_FACTOR * scan.0;
                t
            }
        };
        // A root settles when the last call was at it (a probe's failure elsewhere does not
        // touch the plan there, which is checked like every plan).
        let last = evals.last().copied();
        let failure = match (settled, last, last_plan, error) {
            (Some(t), Some(e), Some(plan), _) if e.t_s == t => {
                return at_root(stand_in, t, None, plan).map(|p| (p, false))
            }
            (_, _, _, Some(e @ (PlanError::Invalid(_) | PlanError::Deadline))) => return Err(e),
            (_, _, _, Some(e)) => e,
            // "No intercept" only when every stand-in the scan saw is met after its time, and the
            // scan went as far as the latest of them (not stopped by its cap).
            _ => match &straight {
                Err(n)
                    if evals
                        .iter()
                        .all(|e| e.g_s() > 0.0 && e.time_s <= scan_cap_s) =>
                {
                    PlanError::NoIntercept(*n)
                }
                _ => PlanError::TurningCarrier {
                    last_time_s: last.map_or(0.0, |e| e.t_s),
                },
            },
        };
        match rescue(&evals, |from| root_on_branch(&at, stand_in, from))? {
            Some((root, plan)) => at_root(stand_in, root.t_s, root.carried.as_ref(), plan).map(|mut p| {
                p.method_reason.push_str(
                    "; against the turning carrier, the root of an extremal followed in the intercept time, not the stand-in's optimum there",
                );
                (p, true)
            }),
            None => Err(failure),
        }
    };
    let (tangent, chord) = (settle(StandIn::EndTangent), settle(StandIn::Chord));
    let followed = |f: bool| {
        if f {
            " (the stand-in's optimum jumps between extremals near that time: the root is on an extremal followed in the intercept time, the cheaper of those on both sides of the jump)"
        } else {
            ""
        }
    };
    let (mut plan, how) = match (tangent, chord) {
        (Ok((t, tf)), Ok((c, cf))) if c.cost < t.cost => {
            let how = format!(
                "planned against the chord that meets its arc at the intercept{}, cheaper than the tangent's root ({:.6} at {:.3} s{}, an extremal that is not the optimum): the capture point and time are the arc's, the cost above the optimum",
                followed(cf),
                t.cost,
                t.time_to_intercept_s,
                followed(tf)
            );
            (c, how)
        }
        (Ok((t, tf)), _) => (t, format!("planned against its arc's tangent at the intercept (the turning problem's own end condition){}: the capture point, time and cost are the arc's, an extremal of the turning problem", followed(tf))),
        (Err(_), Ok((c, cf))) => (c, format!("planned against the chord that meets its arc at the intercept (no tangent root settled){}: the capture point and time are the arc's, the cost above the optimum", followed(cf))),
        (Err(PlanError::Deadline), _) | (_, Err(PlanError::Deadline)) => {
            return Err(PlanError::Deadline)
        }
        (Err(e), Err(_)) => return Err(e),
    };
    let next = plan.time_to_intercept_s;
    for s in &mut plan.trajectory {
        s.carrier_position_m = carrier0.on_arc(turn_rate, s.time_s).position_m;
        s.range_m = (s.carrier_position_m - s.uav_position_m).norm();
    }
    plan.warnings.push(format!(
        "carrier turning at {turn_rate} rad/s ({:.1} deg in the {next:.3} s to go): {how}",
        (turn_rate * next).to_degrees()
    ));
    Ok(plan)
}

/// The roots of `g` on the extremals at the first `RESCUED_SIGN_CHANGES` sign changes of `g`
/// among `evals` (in order of `T`), each followed from its side (`root_on_branch`): the cheapest
/// root with its plan, or none.
fn rescue(
    evals: &[Eval],
    mut root_from: impl FnMut(&Eval) -> Result<Option<(Eval, Plan)>, PlanError>,
) -> Result<Option<(Eval, Plan)>, PlanError> {
    let mut by_time: Vec<&Eval> = evals.iter().filter(|e| e.carried.is_some()).collect();
    by_time.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    by_time.dedup_by(|a, b| a.t_s == b.t_s);
    let starts = by_time
        .windows(2)
        .filter(|w| w[0].g_s().signum() != w[1].g_s().signum())
        .take(RESCUED_SIGN_CHANGES)
        .flat_map(|w| [*w[0], *w[1]]);
    let mut best: Option<(Eval, Plan)> = None;
    for start in starts {
        if let Some(root) = root_from(&start)? {
            if best.as_ref().is_none_or(|b| root.0.cost < b.0.cost) {
                best = Some(root);
            }
        }
    }
    Ok(best)
}

/// The root of `g` on the extremal of `start`, followed in `T` (each stand-in's solve follows the
/// extremal of the one before, `optimal::follow_only`): secant steps until `g` changes sign, then
/// false position (Illinois) inside the bracket. A step the follow cannot take is halved, up to
/// `FOLD_HALVINGS` times in a row; `FOLLOW_EVALUATIONS` stand-ins at most are solved. The root
/// with its extremal and its (unsampled) plan, or none. Only a deadline is an error.
fn root_on_branch(
    at: &impl Fn(StandIn, f64, Option<&Carried>, bool) -> Result<(Plan, Option<Carried>), PlanError>,
    stand_in: StandIn,
    start: &Eval,
) -> Result<Option<(Eval, Plan)>, PlanError> {
    let settled = |e: &Eval| e.g_s().abs() <= CHORD_TOLERANCE * e.t_s.max(1.0);
    let mut prev;
    let mut cur = *start;
    // The bracket's other end once `g` has changed sign (its `g` halved each time it is kept:
    // Illinois).
    let mut other: Option<Eval> = None;
    let mut step_s = start.g_s();
    let mut halvings = 0;
    for _ in 0..FOLLOW_EVALUATIONS {
        if past_deadline() {
            return Err(PlanError::Deadline);
        }
        let Some(carried) = cur.carried else {
            return Ok(None);
        };
        if halvings >= FOLD_HALVINGS {
            return Ok(None);
        }
        let t_s = cur.t_s + step_s;
        // A step past zero is a step the follow cannot take: halved towards it.
        let next = match (t_s > 0.0).then(|| at(stand_in, t_s, Some(&carried), false)) {
            Some(Ok((plan, Some(c)))) => {
                let e = Eval::of(t_s, &plan, Some(c));
                if settled(&e) {
                    return Ok(Some((e, plan)));
                }
                e
            }
            Some(Err(PlanError::Deadline)) => return Err(PlanError::Deadline),
            _ => {
                step_s *= 0.5;
                halvings += 1;
                continue;
            }
        };
        halvings = 0;
        if next.g_s().signum() != cur.g_s().signum() {
            other = Some(cur);
        } else if let Some(o) = &mut other {
            // The same side again: halve the other end's weight (Illinois).
            o.time_s = o.t_s + 0.5 * o.g_s();
        }
        (prev, cur) = (cur, next);
        step_s = match &other {
            // False position between the bracket's ends, from the current one.
            Some(o) => -cur.g_s() * (o.t_s - cur.t_s) / (o.g_s() - cur.g_s()),
            // A secant step from the two last points, either way (where `g` grows away from
            // zero the root lies behind the start), at most doubling.
            None => {
                let secant = -cur.g_s() * (cur.t_s - prev.t_s) / (cur.g_s() - prev.g_s());
                if secant.is_finite() && secant != 0.0 {
                    secant.clamp(-2.0 * step_s.abs(), 2.0 * step_s.abs())
                } else {
                    2.0 * step_s
                }
            }
        };
    }
    Ok(None)
}
