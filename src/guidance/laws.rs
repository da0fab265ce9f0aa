//! The three laws: SPT open loop, SPT closed loop, and optimal feedback (the exact problem
//! re-solved from the current state at every step, warm-started from the last solution).

use super::{phase_of, Command, GuidanceLaw, Phase};
use crate::frames::{wrap_angle, RelativeState};
use crate::optimal::{self, WarmStart};
use crate::problem::Params;
use crate::spt::{self, SptPrediction};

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

/// Optimal feedback: the paper's "closed-loop direct optimal control" taken to its end. The
/// first command searches every extremal; later ones follow the chosen one (`theta_c`, `D_f`, type
/// and sense are constant along it), and search again only when it has ceased to exist. Where the
/// exact solver cannot answer the closed-loop SPT command is sent, and said so.
pub struct OptimalFeedback {
    params: Params,
    capture_radius_m: f64,
    warm: Option<WarmStart>,
}

impl OptimalFeedback {
    pub fn new(params: Params, capture_radius_m: f64) -> Self {
        Self {
            params,
            capture_radius_m,
            warm: None,
        }
    }

    fn fallback(&self, t_s: f64, s: &RelativeState) -> Command {
        SptClosedLoop {
            params: self.params,
            capture_radius_m: self.capture_radius_m,
        }
        .command(t_s, s)
    }
}

impl GuidanceLaw for OptimalFeedback {
    /// The extremal stays as the warm start: Newton absorbs a small change of speed.
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    fn command(&mut self, t_s: f64, s: &RelativeState) -> Command {
        let p = self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(&p, s);
        }
        let solved = match &self.warm {
            Some(w) => optimal::resolve(&p, s, w),
            None => optimal::solve(&p, s),
        };
        match solved {
            Ok(sol) => {
                let d = wrap_angle(s.heading_rad - sol.collision_heading_rad);
                self.warm = sol.warm_start();
                Command::new(
                    &p,
                    s,
                    sol.initial_control,
                    sol.collision_heading_rad,
                    sol.time_s,
                    phase_of(d),
                )
            }
            Err(optimal::ExactFailure::NoIntercept(n)) => {
                self.warm = None;
                let mut cmd = self.fallback(t_s, s);
                cmd.phase = Phase::NoIntercept;
                cmd.detail = Some(n.to_string());
                cmd
            }
            Err(e) => {
                self.warm = None;
                let mut cmd = self.fallback(t_s, s);
                cmd.detail = Some(format!("{e}; sent the closed-loop SPT command"));
                cmd
            }
        }
    }
}
