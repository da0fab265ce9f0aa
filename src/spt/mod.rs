//! The singular perturbation technique (the paper's method): the outer collision course plus
//! the initial boundary layer for the heading turn, in open-loop and closed-loop form.

use crate::dynamics::kinematic::{fly, Flight};
use crate::feasibility::{collision_course, CollisionCourse, NoIntercept};
use crate::frames::{wrap_angle, RelativeState};
pub use crate::layer::{layer_control, layer_gain, OpenLoopLayer};
use crate::problem::Params;

pub use crate::frames::TurnDirection;

/// The fraction of the initial heading error that ends the reported turn.
pub const TURN_END_FRACTION: f64 = 0.01;

/// What the SPT predicts from an initial state, and the diagnostics that say whether to trust it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SptPrediction {
    pub outer: CollisionCourse,
    /// `delta = R_c / R0`.
    pub delta: f64,
    pub layer: OpenLoopLayer,
    /// `K t_f* v_u / (2 R_c)`: the SPT is accurate when this is large (notes section 5).
    pub layer_ratio: f64,
    pub turn_direction: TurnDirection,
    /// Time until the heading error is `TURN_END_FRACTION` of its initial value.
    pub turn_duration_s: f64,
    /// First-order composite time `t_f* + integral E v_u (1 - cos D) dt`.
    pub predicted_time_s: f64,
    /// First-order composite cost: predicted time plus the layer's control cost.
    pub predicted_cost: f64,
}

pub fn predict(p: &Params, initial: &RelativeState) -> Result<SptPrediction, NoIntercept> {
    let outer = collision_course(
        p.uav_speed_mps,
        p.carrier_speed_mps,
        initial.x_m,
        initial.y_m,
    )?;
    let d0 = wrap_angle(initial.heading_rad - outer.heading_rad);
    let layer = OpenLoopLayer::new(
        d0,
        outer.costate_scale_spm,
        p.uav_speed_mps,
        p.turn_radius_m,
        p.control_weight,
        p.hard_bound,
    );
    let predicted_time_s = outer.time_s + layer.extra_time_s;
    Ok(SptPrediction {
        outer,
        delta: p.turn_radius_m / initial.range_m(),
        layer,
        layer_ratio: layer.layer_rate_radps * outer.time_s,
        turn_direction: TurnDirection::of_control(layer.control_at(0.0)),
        turn_duration_s: layer.time_to_fraction(TURN_END_FRACTION),
        predicted_time_s,
        predicted_cost: predicted_time_s + layer.control_cost,
    })
}

/// One evaluation of the closed-loop (feedback) law at the current state.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FeedbackCommand {
    pub control: f64,
    /// The collision heading from the current state (the line of sight when none exists).
    pub collision_heading_rad: f64,
    pub heading_error_rad: f64,
    /// `t_f*` from the current state (infinite when no intercept).
    pub time_to_go_s: f64,
    pub no_intercept: Option<NoIntercept>,
}

/// The closed-loop SPT law: `theta*`, `E`, `K` recomputed from the current `(x, y)`, then
/// `c = sat(-K sin(D/2))`. Where no collision course exists any more the law turns towards the
/// line of sight (with `E = 1 / v_u`) and says so.
pub fn feedback(p: &Params, s: &RelativeState) -> FeedbackCommand {
    let (heading, e, ttg, no) =
        match collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m) {
            Ok(c) => (c.heading_rad, c.costate_scale_spm, c.time_s, None),
            Err(n) => (
                s.y_m.atan2(s.x_m),
                1.0 / p.uav_speed_mps,
                f64::INFINITY,
                Some(n),
            ),
        };
    let d = wrap_angle(s.heading_rad - heading);
    let control = if p.uav_speed_mps > 0.0 {
        layer_control(
            layer_gain(e, p.uav_speed_mps, p.control_weight),
            d,
            p.hard_bound,
        )
    } else {
        0.0
    };
    FeedbackCommand {
        control,
        collision_heading_rad: heading,
        heading_error_rad: d,
        time_to_go_s: ttg,
        no_intercept: no,
    }
}

/// The open-loop control as a function of time, from a prediction.
pub fn open_loop_law(pred: &SptPrediction) -> impl Fn(f64, &RelativeState) -> f64 + '_ {
    move |t, _s| pred.layer.control_at(t)
}

pub fn closed_loop_law(p: &Params) -> impl Fn(f64, &RelativeState) -> f64 + '_ {
    move |_t, s| feedback(p, s).control
}

/// A flight-time limit generous for any SPT flight: three predicted times plus two full turns.
pub fn flight_time_limit_s(p: &Params, pred: &SptPrediction) -> f64 {
    3.0 * pred.predicted_time_s
        + 4.0 * std::f64::consts::TAU * p.turn_radius_m / p.uav_speed_mps.max(1e-9)
        + 1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Form {
    OpenLoop,
    ClosedLoop,
}

/// Flies the SPT law in the kinematic model (notes section 9: a plan's time, cost and miss are
/// those of flying the law).
pub fn fly_spt(
    p: &Params,
    initial: &RelativeState,
    pred: &SptPrediction,
    form: Form,
    capture_radius_m: f64,
    keep: bool,
) -> Flight {
    let t_max = flight_time_limit_s(p, pred);
    match form {
        Form::OpenLoop => fly(
            p,
            initial,
            &open_loop_law(pred),
            capture_radius_m,
            t_max,
            keep,
        ),
        Form::ClosedLoop => fly(
            p,
            initial,
            &closed_loop_law(p),
            capture_radius_m,
            t_max,
            keep,
        ),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dynamics::kinematic::FlightEnd;

    pub use crate::examples::paper_relative as paper;
    use crate::examples::METRES_PER_FOOT as FT;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn paper_prediction_matches_notes() {
        let (p, s) = paper(0.08);
        let pr = predict(&p, &s).unwrap();
        assert!((s.range_m() - 43.3875 * FT).abs() < 1e-4 * FT);
        assert!((pr.layer.gain - 1.085647).abs() < 1e-6);
        assert!((pr.layer.control_at(0.0) - 0.222667).abs() < 1e-6);
        assert_eq!(pr.turn_direction, TurnDirection::Left);
        assert!(!pr.layer.hard_bound_active());
    }

    #[test]
    fn paper_flights_match_notes() {
        // Notes section 7, to the digits printed there, but for the closed loop at delta = 0.02:
        // the notes print 1.017596, below their own exact optimum 1.0175966, which no feasible
        // path can be. 1.0175972 is the optimum plus the third-order error the notes state
        // (5.2e-5 (0.02 / 0.08)^3 = 8e-7); the optimal tests check the order independently.
        for &(delta, miss, j_open, j_closed) in &[
            (0.08, 2.263 * FT, 1.052683, 1.029170),
            (0.02, 0.5657 * FT, 1.023692, 1.0175972),
        ] {
            let (p, s) = paper(delta);
            let pr = predict(&p, &s).unwrap();
            let open = fly_spt(&p, &s, &pr, Form::OpenLoop, 0.0, false);
            assert_eq!(open.end, FlightEnd::ClosestApproach);
            assert!(
                (open.range_m - miss).abs() < 1e-3 * miss,
                "miss {} vs {miss}",
                open.range_m
            );
            assert!(
                rel(open.cost, j_open) < 1e-6,
                "open J {} vs {j_open}",
                open.cost
            );
            let closed = fly_spt(&p, &s, &pr, Form::ClosedLoop, 0.0, false);
            assert!(
                closed.range_m < 1e-3 * FT,
                "closed range {}",
                closed.range_m
            );
            assert!(
                rel(closed.cost, j_closed) < 1e-6,
                "closed J {} vs {j_closed}",
                closed.cost
            );
        }
    }
}
