//! Following a carried extremal (the optimal-feedback law's warm start) from a later state.

use super::family::{self, Branch, Converged, Sense, Shape};
use super::WarmStart;
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;

/// How far a followed extremal's constants may move in one re-solve (they are constant along an
/// optimal path; a guidance period's drift and a speed update move them a little). Farther, and
/// the law has left its extremal: search again.
///
/// The final error `a = |D_f|` is a heading like `theta_c`, and is held to the same limit in
/// radians; the limit on `z = ln tan(a/4)` is an alternative that matters only for larger `a`.
/// At the end of a long tail `a` is ~1e-39 and `z` is ill-conditioned (the endpoint is nearly
/// affine in `z` with a small slope, and the initial heading error `D0` is near the rounding of
/// `theta_c`): one held guidance period moves `z` by more than 0.5 while `a` moves by nothing
/// a heading could resolve. Rejecting that continuation sent the law to the full search, which
/// returned the same extremal or a dearer one.
const FOLLOW_MAX_HEADING_CHANGE_RAD: f64 = 0.05;
const FOLLOW_MAX_LOG_ERROR_CHANGE: f64 = 0.5;
/// The cost to go falls along an optimal path (by the period's `dt + beta c^2 dt`); it rises
/// only by what the held command's drift and a speed update add, a small fraction. A converged
/// extremal that costs more than this above the carried one is another extremal (seen: a loop
/// of 7.6 s in place of a 3.5 s tail, with `theta_c` 0.02 rad from the carried one), and the
/// search decides instead.
const FOLLOW_MAX_COST_RISE: f64 = 0.01;

/// Newton from the carried extremal. An S-turn past its interior turning point has become the
/// monotone turn of the same sense with the same constants: of the two shapes the one whose
/// endpoint at the carried constants is nearer the carrier is tried first, and the other next.
/// At the interior turning point itself the two shapes are the same path (an S-turn whose first
/// leg has no time left is the monotone turn from that turning point), and the held command
/// leaves the heading a hair to either side of it, where Newton on one of the two shapes can
/// fail while the other converges: both are the continuation.
pub(super) fn follow(p: &Params, s: &RelativeState, w: &WarmStart) -> Option<Converged> {
    let shapes: &[Shape] = match w.branch.shape {
        Shape::STurn => &[Shape::STurn, Shape::Monotone],
        Shape::Monotone => &[Shape::Monotone],
    };
    let mut ranked: Vec<(Branch, f64)> = shapes
        .iter()
        .map(|&shape| {
            let b = Branch::new(w.branch.sense, shape);
            // The carried constants, brought inside the heading constraint (a guidance step
            // can carry the heading a hair past a turning point).
            let tc = w.unknowns.collision_heading_rad;
            let a_max = family::max_final_error_rad(s, b, tc);
            let zeta = w.unknowns.log_tan_quarter_final_error - (0.25 * a_max).tan().ln();
            let u = family::unknowns_from_relative(s, b, tc, zeta);
            let miss = family::endpoint(p, s, b, &u).map_or(f64::INFINITY, |e| e.miss_m.norm());
            (b, miss)
        })
        .collect();
    // Stable: with neither endpoint defined the carried shape stays first.
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
    let branch = ranked[0].0;
    let mut tries: Vec<Branch> = ranked.iter().map(|r| r.0).collect();
    // On the final straight of a long tail the heading error is below what the held command
    // leaves: the correction that continues the extremal may turn either way.
    let other = Branch::new(
        match branch.sense {
            Sense::Right => Sense::Left,
            Sense::Left => Sense::Right,
        },
        Shape::Monotone,
    );
    let tail = branch.shape == Shape::Monotone
        && family::max_final_error_rad(s, branch, w.unknowns.collision_heading_rad) < 1e-3;
    if tail {
        tries.push(other);
    }
    tries.into_iter().find_map(|b| {
        let c = family::newton(p, s, b, w.unknowns, family::Start::Carried)?;
        let moved_heading =
            wrap_angle(c.unknowns.collision_heading_rad - w.unknowns.collision_heading_rad).abs();
        let moved_log_error =
            (c.unknowns.log_tan_quarter_final_error - w.unknowns.log_tan_quarter_final_error).abs();
        let moved_error = (c.unknowns.final_error_rad() - w.unknowns.final_error_rad()).abs();
        // The opposite sense in a tail has its own `a` (the sign of the last correction): only
        // `theta_c` is carried over to it.
        let error_kept = moved_log_error <= FOLLOW_MAX_LOG_ERROR_CHANGE
            || moved_error <= FOLLOW_MAX_HEADING_CHANGE_RAD
            || b.sense != w.branch.sense;
        let cost_kept = c.endpoint.cost <= w.cost * (1.0 + FOLLOW_MAX_COST_RISE);
        (moved_heading <= FOLLOW_MAX_HEADING_CHANGE_RAD && error_kept && cost_kept).then_some(c)
    })
}
