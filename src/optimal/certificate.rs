//! The certificate of an answer: extremals found, the runner-up, and a proven lower bound.

use super::Certificate;
use crate::problem::Params;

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

pub(super) fn certificate(p: &Params, cost: f64, lower_time_s: f64, others: &[f64]) -> Certificate {
    let lower = turn_cost_bound(p.control_weight, 0.0, lower_time_s).max(lower_time_s);
    Certificate {
        extremals_found: 1 + others.len(),
        runner_up_cost: others.iter().copied().reduce(f64::min),
        lower_bound_cost: lower,
        lower_bound_gap: ((cost - lower) / cost).max(0.0),
    }
}
