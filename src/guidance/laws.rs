//! The three laws: SPT open loop, SPT closed loop, and optimal feedback (the exact problem
//! re-solved from the current state at every step, warm-started from the last solution).

use super::{phase_of, Command, GuidanceLaw, Phase};
use crate::frames::{wrap_angle, RelativeState};
use crate::optimal::{self, ExactSolution, Path};
use crate::problem::Params;
use crate::spt::{self, SptPrediction};
use std::f64::consts::TAU;

/// The open loop: `theta*` and `K` fixed from the state the law started from.
pub struct SptOpenLoop {
    params: Params,
    capture_radius_m: f64,
    prediction: Option<SptPrediction>,
}

impl SptOpenLoop {
    pub fn new(params: Params, capture_radius_m: f64, s0: &RelativeState) -> Self {
        Self {
            params,
            capture_radius_m,
            prediction: spt::predict(&params, s0).ok(),
        }
    }
}

impl GuidanceLaw for SptOpenLoop {
    fn command(&mut self, t_s: f64, s: &RelativeState) -> Command {
        let p = &self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(p, s);
        }
        match &self.prediction {
            None => Command::new(p, s, 0.0, s.heading_rad, f64::INFINITY, Phase::NoIntercept),
            Some(pr) => {
                let d = pr.layer.heading_error_at(t_s);
                let ttg = (pr.predicted_time_s - t_s).max(0.0);
                Command::new(
                    p,
                    s,
                    pr.layer.control_at(t_s),
                    pr.outer.heading_rad,
                    ttg,
                    phase_of(d),
                )
            }
        }
    }
}

/// The closed loop: `theta*`, `E`, `K` from the current state.
pub struct SptClosedLoop {
    pub params: Params,
    pub capture_radius_m: f64,
}

impl GuidanceLaw for SptClosedLoop {
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    fn command(&mut self, _t_s: f64, s: &RelativeState) -> Command {
        let p = &self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(p, s);
        }
        let fb = spt::feedback(p, s);
        let phase = if fb.no_intercept.is_some() {
            Phase::NoIntercept
        } else {
            phase_of(fb.heading_error_rad)
        };
        let mut cmd = Command::new(
            p,
            s,
            fb.control,
            fb.collision_heading_rad,
            fb.time_to_go_s,
            phase,
        );
        cmd.detail = fb.no_intercept.map(|n| n.to_string());
        cmd
    }
}

/// Optimal feedback: the paper's "closed-loop direct optimal control" taken to its end. Where the
/// exact solver cannot answer (no convergence) the closed-loop SPT command is sent, and said so.
pub struct OptimalFeedback {
    params: Params,
    capture_radius_m: f64,
    last: Option<Last>,
}

struct Last {
    solution: ExactSolution,
    t_s: f64,
}

impl OptimalFeedback {
    pub fn new(params: Params, capture_radius_m: f64) -> Self {
        Self {
            params,
            capture_radius_m,
            last: None,
        }
    }

    fn warm_solve(&self, t_s: f64, s: &RelativeState) -> Option<ExactSolution> {
        let last = self.last.as_ref()?;
        let Path::Shooting(e) = &last.solution.path else {
            return None;
        };
        let elapsed = t_s - last.t_s;
        if !(elapsed >= 0.0 && elapsed < e.time_s) {
            return None;
        }
        let mut warm = last.solution.warm_start_after(elapsed)?;
        // Unwrap the measured heading to the branch the previous extremal predicts.
        let predicted = e.costate.heading_rad() + e.state_at(&self.params, elapsed)[2];
        warm.heading0_rad = s.heading_rad + TAU * ((predicted - s.heading_rad) / TAU).round();
        let sol = optimal::resolve(&self.params, s, warm).ok()?;
        // A warm solve may only keep the turn it was on; a much worse cost means it lost it.
        (sol.cost <= last.solution.cost).then_some(sol)
    }
}

impl GuidanceLaw for OptimalFeedback {
    /// The last extremal stays as the warm start: Newton absorbs a small change of speed.
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    fn command(&mut self, t_s: f64, s: &RelativeState) -> Command {
        let p = self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(&p, s);
        }
        // The first solve searches globally; later ones follow the chosen extremal (warm), or
        // fall back to the local solve, which is far cheaper than the multi-start.
        let solved = match self.warm_solve(t_s, s) {
            Some(sol) => Ok(sol),
            None if self.last.is_some() => optimal::solve_local(&p, s),
            None => optimal::solve(&p, s),
        };
        match solved {
            Ok(sol) => {
                let d = wrap_angle(sol.heading_error0_rad);
                let cmd = Command::new(
                    &p,
                    s,
                    sol.initial_control,
                    sol.collision_heading_rad,
                    sol.time_s,
                    phase_of(d),
                );
                self.last = Some(Last { solution: sol, t_s });
                cmd
            }
            Err(optimal::ExactFailure::NoIntercept(n)) => {
                self.last = None;
                let mut cmd = SptClosedLoop {
                    params: p,
                    capture_radius_m: self.capture_radius_m,
                }
                .command(t_s, s);
                cmd.phase = Phase::NoIntercept;
                cmd.detail = Some(n.to_string());
                cmd
            }
            Err(e) => {
                self.last = None;
                let mut cmd = SptClosedLoop {
                    params: p,
                    capture_radius_m: self.capture_radius_m,
                }
                .command(t_s, s);
                cmd.detail = Some(format!("{e}; sent the closed-loop SPT command"));
                cmd
            }
        }
    }
}
