//! Built-in scenarios. The paper's case is in feet: Table I's geometry with its two speeds
//! swapped (as printed, `v_u = 45`, `v_d = 80` ft/s, no intercept exists), `beta = 3.5`,
//! `theta0 = 0`, and the turn radius set by `delta = R_c / R0`.

use crate::frames::{CarrierState, RelativeState, UavState};
use crate::problem::{Params, Scenario};
use nalgebra::Vector2;

pub const PAPER_X0_FT: f64 = 28.666;
pub const PAPER_Y0_FT: f64 = 32.569;
pub const PAPER_UAV_SPEED_FTPS: f64 = 80.0;
pub const PAPER_CARRIER_SPEED_FTPS: f64 = 45.0;
pub const PAPER_CONTROL_WEIGHT: f64 = 3.5;

/// `R0` of the paper's case, in feet.
pub fn paper_range_ft() -> f64 {
    PAPER_X0_FT.hypot(PAPER_Y0_FT)
}

/// The paper's case in the relative frame.
pub fn paper_relative(delta: f64) -> (Params, RelativeState) {
    let s = RelativeState {
        x_m: PAPER_X0_FT,
        y_m: PAPER_Y0_FT,
        heading_rad: 0.0,
    };
    let p = Params {
        uav_speed_mps: PAPER_UAV_SPEED_FTPS,
        carrier_speed_mps: PAPER_CARRIER_SPEED_FTPS,
        turn_radius_m: delta * s.range_m(),
        control_weight: PAPER_CONTROL_WEIGHT,
        hard_bound: false,
    };
    (p, s)
}

/// The paper's case in the world frame: the UAV at the origin heading along +x, the carrier
/// moving along +x. Capture radius 0: flights end at the closest approach.
pub fn paper_scenario(delta: f64) -> Scenario {
    Scenario {
        uav: UavState {
            position_m: Vector2::zeros(),
            heading_rad: 0.0,
            speed_mps: PAPER_UAV_SPEED_FTPS,
        },
        carrier: CarrierState {
            position_m: Vector2::new(PAPER_X0_FT, PAPER_Y0_FT),
            velocity_mps: Vector2::new(PAPER_CARRIER_SPEED_FTPS, 0.0),
        },
        min_turn_radius_m: delta * paper_range_ft(),
        control_weight: PAPER_CONTROL_WEIGHT,
        hard_control_bound: false,
        capture_radius_m: 0.0,
    }
}
