//! Built-in scenarios. The paper states its case in feet: Table I's geometry with its two speeds
//! swapped (as printed, `v_u = 45`, `v_d = 80` ft/s, no intercept exists), `beta = 3.5`,
//! `theta0 = 0`, and the turn radius set by `delta = R_c / R0`. The `_FT`/`_FTPS` constants are
//! the paper's printed numbers; the scenarios built from them are in metres, like every field
//! named `_m`/`_mps` (times, costs and angles do not change with the unit of length).

use crate::fleet::{FleetCarrier, FleetRequest, FleetUav, Objective};
use crate::frames::{CarrierState, RelativeState, UavState};
use crate::problem::{Params, Scenario};
use nalgebra::Vector2;
use std::f64::consts::{PI, TAU};

/// Metres in one foot (exact, by definition): the one conversion of the paper's feet.
pub const METRES_PER_FOOT: f64 = 0.3048;

pub const PAPER_X0_FT: f64 = 28.666;
pub const PAPER_Y0_FT: f64 = 32.569;
pub const PAPER_UAV_SPEED_FTPS: f64 = 80.0;
pub const PAPER_CARRIER_SPEED_FTPS: f64 = 45.0;
pub const PAPER_CONTROL_WEIGHT: f64 = 3.5;

/// `R0` of the paper's case, in feet (the paper's number, 43.3875 ft).
pub fn paper_range_ft() -> f64 {
    PAPER_X0_FT.hypot(PAPER_Y0_FT)
}

/// `R0` of the paper's case, in metres.
pub fn paper_range_m() -> f64 {
    paper_x0_m().hypot(paper_y0_m())
}

/// The carrier's initial position relative to the UAV, in metres.
pub fn paper_x0_m() -> f64 {
    PAPER_X0_FT * METRES_PER_FOOT
}

pub fn paper_y0_m() -> f64 {
    PAPER_Y0_FT * METRES_PER_FOOT
}

/// The two speeds of the paper's case (swapped from Table I), in metres per second.
pub fn paper_uav_speed_mps() -> f64 {
    PAPER_UAV_SPEED_FTPS * METRES_PER_FOOT
}

pub fn paper_carrier_speed_mps() -> f64 {
    PAPER_CARRIER_SPEED_FTPS * METRES_PER_FOOT
}

/// The paper's case in the relative frame, in metres.
pub fn paper_relative(delta: f64) -> (Params, RelativeState) {
    let s = RelativeState {
        x_m: paper_x0_m(),
        y_m: paper_y0_m(),
        heading_rad: 0.0,
    };
    let p = Params {
        uav_speed_mps: paper_uav_speed_mps(),
        carrier_speed_mps: paper_carrier_speed_mps(),
        turn_radius_m: delta * s.range_m(),
        control_weight: PAPER_CONTROL_WEIGHT,
        hard_bound: false,
    };
    (p, s)
}

/// The paper's case in the world frame, in metres: the UAV at the origin heading along +x, the
/// carrier moving along +x. Capture radius 0: flights end at the closest approach.
pub fn paper_scenario(delta: f64) -> Scenario {
    Scenario {
        uav: UavState {
            position_m: Vector2::zeros(),
            heading_rad: 0.0,
            speed_mps: paper_uav_speed_mps(),
        },
        carrier: CarrierState {
            position_m: Vector2::new(paper_x0_m(), paper_y0_m()),
            velocity_mps: Vector2::new(paper_carrier_speed_mps(), 0.0),
        },
        min_turn_radius_m: delta * paper_range_m(),
        control_weight: PAPER_CONTROL_WEIGHT,
        hard_control_bound: false,
        capture_radius_m: 0.0,
    }
}

/// The whole input domain the solver is held to (issue 8), with its corners overweighted: speed
/// ratio `v_d / v_u` in `[0, 1.5]` with the carrier at rest in a fifth of the cases; the heading
/// anywhere, within 0.1 rad of facing away from the carrier in a quarter; `delta = R_c / R0`
/// log-uniform in `[0.005, 2]`; `beta = 0` in a fifth, log-uniform in `[0.01, 20]` otherwise;
/// the hard bound in half of the `beta > 0` cases. `v_u = 20 m/s`, `R0 = 1000 m`, the bearing of
/// the carrier uniform. Deterministic in `seed`: tests, benchmarks and the Monte Carlo draw the
/// same cases.
/// Seeded draws, the same stream on every machine and no dependency: SplitMix64 for uniforms in
/// `(0, 1)` (never 0, so a logarithm of one is finite) and Box-Muller for standard normals.
#[derive(Debug, Clone)]
pub struct Draws(pub u64);

impl Draws {
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

pub fn domain_case(seed: u64) -> (Params, RelativeState) {
    let mut rng = SplitMix64::new(seed);
    let mut uniform = || rng.uniform();
    let log_uniform = |u: f64, lo: f64, hi: f64| (lo.ln() + u * (hi / lo).ln()).exp();
    let (vu, r0) = (20.0, 1000.0);
    let ratio = if uniform() < 0.2 {
        0.0
    } else {
        1.5 * uniform()
    };
    let bearing = std::f64::consts::TAU * uniform() - std::f64::consts::PI;
    let heading = if uniform() < 0.25 {
        // Facing away: the line of sight plus pi, within 0.1 rad.
        bearing + std::f64::consts::PI + 0.2 * (uniform() - 0.5)
    } else {
        std::f64::consts::TAU * uniform() - std::f64::consts::PI
    };
    let delta = log_uniform(uniform(), 0.005, 2.0);
    let (beta, hard) = if uniform() < 0.2 {
        (0.0, true)
    } else {
        (log_uniform(uniform(), 0.01, 20.0), uniform() < 0.5)
    };
    (
        Params {
            uav_speed_mps: vu,
            carrier_speed_mps: ratio * vu,
            turn_radius_m: delta * r0,
            control_weight: beta,
            hard_bound: hard,
        },
        RelativeState {
            x_m: r0 * bearing.cos(),
            y_m: r0 * bearing.sin(),
            heading_rad: crate::frames::wrap_angle(heading),
        },
    )
}

/// SplitMix64: a few lines, no dependency, the same stream on every machine.
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(0x2545_F491_4F6C_DD1D),
        )
    }

    /// Uniform on `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn within(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// A random fleet coming home (the fleet tests and benchmark): UAVs 500 m to 3 km from the
/// origin at 15-25 m/s heading anywhere (a quarter straight away from it), turn radii 20-200 m,
/// beta 0.1-5, both bounds; carriers within 2 km at up to 15 m/s, 1-3 slots, 0-60 s apart.
pub fn random_fleet(seed: u64, uavs: usize, carriers: usize, objective: Objective) -> FleetRequest {
    let mut r = SplitMix64::new(seed ^ 0x5EED_F1EE7);
    let uavs = (0..uavs)
        .map(|i| {
            let bearing = r.within(-PI, PI);
            let range = r.within(500.0, 3000.0);
            let heading = if r.uniform() < 0.25 {
                bearing
            } else {
                r.within(-PI, PI)
            };
            FleetUav {
                id: format!("u{i}"),
                state: UavState {
                    position_m: Vector2::new(range * bearing.cos(), range * bearing.sin()),
                    heading_rad: heading,
                    speed_mps: r.within(15.0, 25.0),
                },
                min_turn_radius_m: r.within(20.0, 200.0),
                control_weight: r.within(0.1, 5.0),
                hard_control_bound: r.uniform() < 0.5,
            }
        })
        .collect();
    let carriers = (0..carriers)
        .map(|j| {
            let (b, d) = (r.within(0.0, TAU), r.within(0.0, 2000.0));
            let (course, speed) = (r.within(0.0, TAU), r.within(0.0, 15.0));
            FleetCarrier {
                id: format!("c{j}"),
                state: CarrierState {
                    position_m: Vector2::new(d * b.cos(), d * b.sin()),
                    velocity_mps: Vector2::new(speed * course.cos(), speed * course.sin()),
                },
                landing_slots: 1 + (r.uniform() * 3.0) as u32,
                min_separation_s: r.within(0.0, 60.0),
            }
        })
        .collect();
    FleetRequest {
        uavs,
        carriers,
        objective,
    }
}
