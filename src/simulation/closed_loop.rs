//! A guidance loop: the law is sampled every `period_s`, its control held (zero-order hold) and
//! the kinematics integrated with fixed-step RK4 in between, as an autopilot would fly it.

use crate::dynamics::integrators::rk4_step;
use crate::dynamics::kinematic::{cost_integral, derivative, flight_state, relative};
use crate::frames::RelativeState;
use crate::guidance::{Command, GuidanceLaw, Phase};
use crate::problem::Params;
use nalgebra::Vector2;

/// RK4 sub-steps per guidance period.
pub const SUBSTEPS: usize = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum RunEnd {
    Captured,
    /// The range grew past twice its initial value or the time ran out.
    Missed,
}

#[derive(Debug, Clone)]
pub struct Step {
    pub time_s: f64,
    pub state: RelativeState,
    pub command: Command,
}

#[derive(Debug, Clone)]
pub struct Run {
    pub end: RunEnd,
    pub time_s: f64,
    pub min_range_m: f64,
    /// `t + beta integral c^2`.
    pub cost: f64,
    pub steps: Vec<Step>,
}

/// Distance from the origin to the segment `a`-`b` (the relative motion over a sub-step is a
/// straight line to within the step's curvature): capture is not missed between samples.
pub fn segment_min_range(a: Vector2<f64>, b: Vector2<f64>) -> (f64, f64) {
    let d = b - a;
    let len2 = d.norm_squared();
    let u = if len2 > 0.0 {
        (-a.dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a + d * u).norm(), u)
}

pub fn run(
    p: &Params,
    s0: &RelativeState,
    law: &mut dyn GuidanceLaw,
    capture_radius_m: f64,
    period_s: f64,
    t_max_s: f64,
    keep_steps: bool,
) -> Run {
    let mut y = flight_state(s0);
    let mut t = 0.0;
    let mut min_range = s0.range_m();
    let mut steps = Vec::new();
    let h = period_s / SUBSTEPS as f64;
    let r0 = s0.range_m();
    loop {
        let s = relative(&y);
        let cmd = law.command(t, &s);
        let phase = cmd.phase;
        let c = cmd.control;
        if keep_steps {
            steps.push(Step {
                time_s: t,
                state: s,
                command: cmd,
            });
        }
        let end = if phase == Phase::Captured {
            Some(RunEnd::Captured)
        } else if t >= t_max_s || s.range_m() > 2.0 * r0 + 10.0 * p.turn_radius_m {
            Some(RunEnd::Missed)
        } else {
            None
        };
        if let Some(end) = end {
            return Run {
                end,
                time_s: t,
                min_range_m: min_range,
                cost: t + p.control_weight * cost_integral(&y),
                steps,
            };
        }
        let f = |_t: f64, z: &nalgebra::Vector4<f64>| derivative(p, z, c);
        for _ in 0..SUBSTEPS {
            let a = Vector2::new(y.x, y.y);
            let next = rk4_step(&f, t, &y, h);
            let (r, u) = segment_min_range(a, Vector2::new(next.x, next.y));
            min_range = min_range.min(r);
            if r <= capture_radius_m {
                let tc = t + u * h;
                let yc = y + (next - y) * u;
                if keep_steps {
                    let sc = relative(&yc);
                    steps.push(Step {
                        time_s: tc,
                        state: sc,
                        command: Command::captured(p, &sc),
                    });
                }
                return Run {
                    end: RunEnd::Captured,
                    time_s: tc,
                    min_range_m: r,
                    cost: tc + p.control_weight * cost_integral(&yc),
                    steps,
                };
            }
            y = next;
            t += h;
        }
    }
}
