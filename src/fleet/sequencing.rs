//! When each assigned UAV lands: per carrier, in the order of their free capture times, each
//! capture at least the carrier's separation after the one before; a UAV whose free optimum is
//! too early is re-planned with its capture time held (`optimal::timed`), exactly for that time.
//!
//! The order is a heuristic for the sum of costs: earliest-release-first is optimal for the
//! latest capture on one carrier (a single machine with release dates and equal processing
//! times), and for the sum where every delay costs the same per second (`dJ/dT` is 1 for long
//! delays), but not in general. The fleet's reply says so, with the gap to the relaxation.
//!
//! A held plan's slot is its held time (it captures there to the timed solver's tolerance), so
//! the held times a carrier's sequence needs can be predicted before any is solved (`holds`),
//! and the edges solve every carrier's at once, in parallel; `sequence` then walks each
//! carrier's turns with those answers, solving a turn itself where its time came out otherwise:
//! after a held time with no plan (the next UAV is held from the last landing instead) or a
//! held UAV that lands later (a free extremal capturing after its time is cheaper), every later
//! prediction on that carrier is off and solved in vain. The schedule is the same as one solved
//! turn by turn.

use crate::optimal::{timed, ExactFailure, ExactSolution, FreeSearch};
use crate::problem::Problem;

/// One UAV's turn on a carrier.
#[derive(Debug, Clone, PartialEq)]
pub struct Turn {
    pub uav: usize,
    pub outcome: Result<ExactSolution, TurnFailure>,
}

/// A UAV the sequence could not land: its held time has no plan.
#[derive(Debug, Clone, PartialEq)]
pub struct TurnFailure {
    pub held_capture_time_s: f64,
    pub failure: ExactFailure,
}

/// A UAV to be re-planned with its capture held to `capture_time_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub uav: usize,
    pub capture_time_s: f64,
}

/// An assigned UAV with its pair's problem, free optimum and the search that found it.
pub type Member<'a> = (usize, &'a Problem, &'a ExactSolution, &'a FreeSearch);

/// The held re-plan of a member.
pub fn solve_hold(member: &Member, capture_time_s: f64) -> Result<ExactSolution, ExactFailure> {
    let (_, problem, free, search) = member;
    timed::solve_held(
        &problem.params,
        &problem.initial,
        free,
        search,
        capture_time_s,
    )
}

/// The held re-plans `sequence` needs if each held plan captures at its held time.
pub fn holds(members: &[Member], min_separation_s: f64) -> Vec<Hold> {
    let mut last: Option<f64> = None;
    in_order(members)
        .into_iter()
        .filter_map(|(uav, _, free, _)| {
            let earliest = last.map_or(0.0, |t| t + min_separation_s);
            if free.time_s >= earliest {
                last = Some(free.time_s);
                None
            } else {
                last = Some(earliest);
                Some(Hold {
                    uav,
                    capture_time_s: earliest,
                })
            }
        })
        .collect()
}

/// The turns on one carrier, with `solved` the held re-plans already made (from `holds`). A
/// UAV that cannot be held to its time gives its place to the next (the gap it leaves is not
/// closed up: the next UAV is held from the last landing, as before).
pub fn sequence(
    members: &[Member],
    min_separation_s: f64,
    solved: &[(Hold, &Result<ExactSolution, ExactFailure>)],
) -> Vec<Turn> {
    let mut last: Option<f64> = None;
    in_order(members)
        .into_iter()
        .map(|member| {
            let (uav, _, free, _) = member;
            let earliest = last.map_or(0.0, |t| t + min_separation_s);
            let outcome = if free.time_s >= earliest {
                Ok(free.clone())
            } else {
                let hold = Hold {
                    uav,
                    capture_time_s: earliest,
                };
                solved
                    .iter()
                    .find(|(h, _)| *h == hold)
                    .map_or_else(|| solve_hold(&member, earliest), |(_, r)| (*r).clone())
                    .map_err(|failure| TurnFailure {
                        held_capture_time_s: earliest,
                        failure,
                    })
            };
            if let Ok(sol) = &outcome {
                // A held plan's slot is its held time (it captures there to 1e-9).
                last = Some(sol.held_capture_time_s.unwrap_or(sol.time_s));
            }
            Turn { uav, outcome }
        })
        .collect()
}

/// Earliest free capture first (ties by UAV).
fn in_order<'a>(members: &[Member<'a>]) -> Vec<Member<'a>> {
    let mut order = members.to_vec();
    order.sort_by(|a, b| a.2.time_s.total_cmp(&b.2.time_s).then(a.0.cmp(&b.0)));
    order
}
