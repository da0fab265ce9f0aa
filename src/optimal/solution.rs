//! What an exact solve returns: the solution with its path, certificate and residuals, or how it
//! failed; and the warm start the optimal-feedback law carries.

use super::check::{self, Law, Residuals};
use super::family::{Branch, Converged, Shape, Unknowns};
use super::minimum_time::MinimumTimePath;
use crate::feasibility::NoIntercept;
use crate::frames::{RelativeState, TurnDirection};
use crate::problem::Params;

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
    /// No path costs less (`bound::least_cost`): from the earliest possible capture (the
    /// collision course `t_f*`, or under the hard bound the minimum time when it was computed,
    /// or a held capture time), the range to the capture point plus the least turn any path
    /// that reaches it must make, weighted by `2 sqrt(beta) R_c / v_u`. A following solve
    /// (`resolve`, `follow_only`: the optimal-feedback law) reports the earliest capture alone.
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
    pub(super) turn_rate_radps: f64,
    /// The capture time the answer is held at (`timed`: the free optimum would capture
    /// earlier); `None` for a free capture time.
    pub held_capture_time_s: Option<f64>,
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

    /// `dJ*/dT` of a held capture time (the Hamiltonian's constant value); 0 when it is free.
    pub fn delay_cost_rate(&self) -> f64 {
        match (&self.path, self.held_capture_time_s) {
            (Path::Extremal(e), Some(_)) => e.endpoint.hamiltonian,
            _ => 0.0,
        }
    }

    /// Full oscillations between the turning points after the path's shape.
    pub fn oscillations(&self) -> u32 {
        match &self.path {
            Path::Extremal(e) => e.endpoint.oscillations,
            Path::MinimumTime(_) => 0,
        }
    }

    /// The warm start that follows this extremal from a later state (constant along it).
    pub fn warm_start(&self) -> Option<WarmStart> {
        match &self.path {
            Path::Extremal(_) if self.held_capture_time_s.is_some() => None,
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
