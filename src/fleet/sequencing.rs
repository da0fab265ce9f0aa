//! When each assigned UAV lands: per carrier, in the order of their free capture times, each
//! capture at least the carrier's separation after the one before; a UAV whose free optimum is
//! too early is re-planned with its capture time held (`optimal::timed`), exactly for that time.
//!
//! The order is a heuristic for the sum of costs: earliest-release-first is optimal for the
//! latest capture on one carrier (a single machine with release dates and equal processing
//! times), and for the sum where every delay costs the same per second (`dJ/dT` is 1 for long
//! delays), but not in general. The fleet's reply says so, with the gap to the relaxation.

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

/// The turns on one carrier: `members` are the assigned UAVs with their pair problems, free
/// optima and the searches that found them. A UAV that cannot be held to its time gives its
/// place to the next (the gap it leaves is not closed up: the next UAV is held from the last
/// landing, as before).
pub fn sequence(
    members: &[(usize, &Problem, &ExactSolution, &FreeSearch)],
    min_separation_s: f64,
) -> Vec<Turn> {
    let mut order: Vec<_> = members.to_vec();
    order.sort_by(|a, b| a.2.time_s.total_cmp(&b.2.time_s).then(a.0.cmp(&b.0)));
    let mut last: Option<f64> = None;
    order
        .into_iter()
        .map(|(uav, problem, free, search)| {
            let earliest = last.map_or(0.0, |t| t + min_separation_s);
            let outcome = if free.time_s >= earliest {
                Ok(free.clone())
            } else {
                timed::solve_held(&problem.params, &problem.initial, free, search, earliest)
                    .map_err(|failure| TurnFailure {
                        held_capture_time_s: earliest,
                        failure,
                    })
            };
            if let Ok(sol) = &outcome {
                last = Some(sol.time_s);
            }
            Turn { uav, outcome }
        })
        .collect()
}
