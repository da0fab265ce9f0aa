//! Scenario builders shared by the integration tests.
#![allow(dead_code)]

use intercept_planner::frames::{CarrierState, RelativeState, UavState};
use intercept_planner::problem::{Params, Scenario};
use nalgebra::Vector2;

/// The paper's geometry with the two speeds of Table I swapped (feet, seconds), beta = 3.5.
pub fn paper(delta: f64) -> (Params, RelativeState) {
    let s = RelativeState { x_m: 28.666, y_m: 32.569, heading_rad: 0.0 };
    let p = Params {
        uav_speed_mps: 80.0,
        carrier_speed_mps: 45.0,
        turn_radius_m: delta * s.range_m(),
        control_weight: 3.5,
        hard_bound: false,
    };
    (p, s)
}

pub fn paper_scenario(delta: f64) -> Scenario {
    let r0 = 28.666f64.hypot(32.569);
    Scenario {
        uav: UavState { position_m: Vector2::zeros(), heading_rad: 0.0, speed_mps: 80.0 },
        carrier: CarrierState { position_m: Vector2::new(28.666, 32.569), velocity_mps: Vector2::new(45.0, 0.0) },
        min_turn_radius_m: delta * r0,
        control_weight: 3.5,
        hard_control_bound: false,
        capture_radius_m: 0.0,
    }
}
