//! The semi-analytic exact optimum (notes section 6).
//!
//! On every extremal `(mu_x, mu_y)` is constant, so the layer law is exact with `theta*` replaced
//! by `theta_c = atan2(mu_y, mu_x)` and `E` by `1 / (v_u - v_d cos theta_c)`, up to terms of order
//! `exp(-layer ratio)`. The turn displaces the UAV from the straight line at `theta_c` by a closed
//! form `dr` (a saturated arc adds its own term), so `theta_c` is the collision heading from
//! `r0 - dr`: a fixed point. `terminal_control` measures what the approximation leaves: the
//! control the layer still commands at `t_f`, which the exact optimum brings to zero.

use crate::feasibility::{collision_course, CollisionCourse, NoIntercept};
use crate::frames::RelativeState;
use crate::layer::OpenLoopLayer;
use crate::problem::Params;
use nalgebra::{Rotation2, Vector2};

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FixedPoint {
    pub course: CollisionCourse,
    /// `theta_c`.
    pub heading_rad: f64,
    /// Unwrapped `D0 = theta0 - theta_c` of the chosen turn.
    pub heading_error0_rad: f64,
    pub layer: OpenLoopLayer,
    pub time_s: f64,
    pub cost: f64,
    /// `|c(t_f)|` of the layer: zero at the exact optimum.
    pub terminal_control: f64,
    pub iterations: usize,
}

/// UAV displacement, relative to straight flight along `theta_c`, over the whole turn; in the
/// frame of `theta_c`.
pub fn turn_displacement(layer: &OpenLoopLayer, turn_radius_m: f64) -> Vector2<f64> {
    let s = layer.heading_error0_rad.signum();
    let d0 = layer.heading_error0_rad.abs();
    let ds = layer.exit_error_rad;
    let arc = if layer.hard_bound_active() {
        turn_radius_m * Vector2::new((d0.sin() - ds.sin()) - (d0 - ds), s * (ds.cos() - d0.cos()))
    } else {
        Vector2::zeros()
    };
    let tail = if layer.gain.is_finite() && layer.gain > 0.0 {
        (4.0 * turn_radius_m / layer.gain)
            * Vector2::new((0.5 * ds).cos() - 1.0, s * (0.5 * ds).sin())
    } else {
        Vector2::zeros()
    };
    arc + tail
}

/// `heading_offset_rad` picks the turn: `D0` is the wrapped heading error plus it (0 or -+2 pi).
pub fn solve(
    p: &Params,
    s: &RelativeState,
    heading_offset_rad: f64,
) -> Result<FixedPoint, NoIntercept> {
    let r0 = Vector2::new(s.x_m, s.y_m);
    let mut course = collision_course(p.uav_speed_mps, p.carrier_speed_mps, r0.x, r0.y)?;
    let mut heading = course.heading_rad;
    let layer_for = |heading: f64, course: &CollisionCourse| {
        let d0 = crate::frames::wrap_angle(s.heading_rad - heading) + heading_offset_rad;
        let e = course.costate_scale_spm;
        OpenLoopLayer::new(
            d0,
            e,
            p.uav_speed_mps,
            p.turn_radius_m,
            p.control_weight,
            p.hard_bound,
        )
    };
    let mut iterations = 0;
    loop {
        iterations += 1;
        let layer = layer_for(heading, &course);
        let dr = Rotation2::new(heading) * turn_displacement(&layer, p.turn_radius_m);
        let shifted = r0 - dr;
        let next = collision_course(p.uav_speed_mps, p.carrier_speed_mps, shifted.x, shifted.y)
            .map_err(|_| NoIntercept::EscapesDuringTurn)?;
        let change = (next.heading_rad - heading).abs();
        heading = next.heading_rad;
        course = next;
        if change <= 1e-15 * (1.0 + heading.abs()) || iterations >= 60 {
            let layer = layer_for(heading, &course);
            let d0 = layer.heading_error0_rad;
            let time_s = course.time_s;
            let terminal_control = if time_s > layer.saturated_s {
                layer.control_at(time_s).abs()
            } else {
                1.0
            };
            return Ok(FixedPoint {
                course,
                heading_rad: heading,
                heading_error0_rad: d0,
                layer,
                time_s,
                cost: time_s + layer.control_cost,
                terminal_control,
                iterations,
            });
        }
    }
}
