//! The certificate of an answer: extremals found, the runner-up, and a proven lower bound.

use super::Certificate;

/// `lower_cost`: a proven lower bound on the cost of every path (`bound::least_cost`). Within
/// rounding of the cost it is the cost; above that it is reported as it is (a bound that fails
/// is a bug for the tests to see, not to be hidden).
pub(super) fn certificate(cost: f64, lower_cost: f64, others: &[f64]) -> Certificate {
    let lower = if lower_cost <= cost * (1.0 + 1e-12) {
        lower_cost.min(cost)
    } else {
        lower_cost
    };
    Certificate {
        extremals_found: 1 + others.len(),
        runner_up_cost: others.iter().copied().reduce(f64::min),
        lower_bound_cost: lower,
        lower_bound_gap: ((cost - lower) / cost).max(0.0),
    }
}
