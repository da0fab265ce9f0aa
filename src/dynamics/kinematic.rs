//! The relative kinematic model, eqs 8-11, flown under a control law to capture or to the
//! closest approach (notes sections 5 and 9: locate the event, do not take the last step).

use super::integrators::{dopri5, sample_at, Event, State, StopReason, Tolerances, Trajectory};
use crate::frames::RelativeState;
use crate::problem::Params;
use nalgebra::Vector4;

/// `[x, y, theta, integral c^2]`.
pub type FlightState = Vector4<f64>;

/// The running integral of `c^2` in a flight state (its fourth component).
pub fn cost_integral(s: &FlightState) -> f64 {
    s.w
}

/// Right-hand side of eqs 8-10 with the running control cost as a fourth state.
pub fn derivative(p: &Params, s: &FlightState, control: f64) -> FlightState {
    let (sin, cos) = s.z.sin_cos();
    Vector4::new(
        p.carrier_speed_mps - p.uav_speed_mps * cos,
        -p.uav_speed_mps * sin,
        p.turn_rate_gain_radps() * control,
        control * control,
    )
}

pub fn flight_state(s: &RelativeState) -> FlightState {
    Vector4::new(s.x_m, s.y_m, s.heading_rad, 0.0)
}

pub fn relative(s: &FlightState) -> RelativeState {
    RelativeState {
        x_m: s.x,
        y_m: s.y,
        heading_rad: s.z,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum FlightEnd {
    Captured,
    ClosestApproach,
    /// The time limit came first (range still falling, or never closing).
    TimeLimit,
    Failed,
}

#[derive(Debug, Clone)]
pub struct Flight {
    pub end: FlightEnd,
    pub time_s: f64,
    pub final_state: FlightState,
    /// `t + beta * integral c^2` at the end.
    pub cost: f64,
    pub range_m: f64,
    pub trajectory: Trajectory<4>,
}

/// Integration accuracy of a simulated plan: relative 1e-10, absolute 1e-10 of the initial range
/// (the flown cost to about 1e-10, far below the SPT's own errors).
pub fn tolerances(initial_range_m: f64, max_step_s: f64) -> Tolerances<4> {
    let a = 1e-10 * initial_range_m.max(1e-9);
    Tolerances {
        rtol: 1e-10,
        atol: Vector4::new(a, a, 1e-12, 1e-12),
        max_step: max_step_s,
        max_steps: 500_000,
    }
}

/// Flies `law(t, state) -> c` from `initial` until the range reaches `capture_radius_m` (when
/// positive), the range stops falling (closest approach), or `t_max_s`.
pub fn fly(
    p: &Params,
    initial: &RelativeState,
    law: &impl Fn(f64, &RelativeState) -> f64,
    capture_radius_m: f64,
    t_max_s: f64,
    keep_nodes: bool,
) -> Flight {
    let f = |t: f64, s: &State<4>| derivative(p, s, law(t, &relative(s)));
    let capture = |_t: f64, s: &State<4>, _d: &State<4>| s.x.hypot(s.y) - capture_radius_m;
    // d(range^2)/dt / 2: crosses zero upwards at the closest approach.
    let closing = |_t: f64, s: &State<4>, d: &State<4>| s.x * d.x + s.y * d.y;
    let mut events = vec![Event {
        g: &closing,
        direction: 1.0,
    }];
    if capture_radius_m > 0.0 {
        events.push(Event {
            g: &capture,
            direction: -1.0,
        });
    }
    let r0 = initial.range_m();
    let max_step = (t_max_s / 50.0).max(1e-6);
    let tr = dopri5(
        &f,
        0.0,
        flight_state(initial),
        t_max_s,
        &tolerances(r0, max_step),
        &events,
        keep_nodes,
    );
    let (t, s) = tr.last();
    let end = match tr.stop {
        StopReason::Event(0) => FlightEnd::ClosestApproach,
        StopReason::Event(_) => FlightEnd::Captured,
        StopReason::End => FlightEnd::TimeLimit,
        StopReason::Failed => FlightEnd::Failed,
    };
    let range_m = s.x.hypot(s.y);
    // A closest approach inside the capture radius is a capture (possible when the capture
    // radius is zero and the range reaches it within rounding).
    let end = if end == FlightEnd::ClosestApproach && range_m <= capture_radius_m {
        FlightEnd::Captured
    } else {
        end
    };
    Flight {
        end,
        time_s: t,
        final_state: s,
        cost: t + p.control_weight * cost_integral(&s),
        range_m,
        trajectory: tr,
    }
}

impl Flight {
    /// The state at `t_s` within the flight (requires `keep_nodes`).
    pub fn state_at(
        &self,
        p: &Params,
        law: &impl Fn(f64, &RelativeState) -> f64,
        t_s: f64,
    ) -> FlightState {
        let f = |t: f64, s: &State<4>| derivative(p, s, law(t, &relative(s)));
        sample_at(&f, &self.trajectory, t_s)
    }
}
