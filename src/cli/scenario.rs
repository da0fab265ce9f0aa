//! The scenario flags every subcommand but `serve` shares, and the built-in example.

use super::units::Units;
use super::Error;
use crate::frames::{CarrierState, UavState};
use crate::guidance::LawKind;
use crate::problem::Scenario;
use clap::{Args, ValueEnum};
use nalgebra::Vector2;

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum Example {
    /// The paper's geometry (stated in feet) with Table I's two speeds swapped: as printed it admits no
    /// intercept.
    Paper,
}

#[derive(Args, Clone)]
pub struct ScenarioArgs {
    /// A built-in scenario; other flags override its values.
    #[arg(long, value_enum)]
    example: Option<Example>,
    /// Length unit of inputs and outputs (speeds per second).
    #[arg(long, value_enum, default_value = "m")]
    pub units: Units,
    #[arg(long, allow_negative_numbers = true)]
    uav_x: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    uav_y: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    uav_heading_rad: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    uav_speed: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_x: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_y: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_vx: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_vy: Option<f64>,
    /// Minimum turn radius R_c.
    #[arg(long, allow_negative_numbers = true)]
    turn_radius: Option<f64>,
    /// R_c as a fraction of the initial range (the paper's delta), instead of --turn-radius.
    #[arg(long, allow_negative_numbers = true)]
    delta: Option<f64>,
    /// beta in J = t_f + beta integral c^2.
    #[arg(long, allow_negative_numbers = true)]
    beta: Option<f64>,
    /// Add the hard bound |c| <= 1.
    #[arg(long)]
    hard: bool,
    #[arg(long, allow_negative_numbers = true)]
    capture_radius: Option<f64>,
}

impl ScenarioArgs {
    /// The scenario in metres, and what the example changed on the user's behalf. Every flag
    /// given overrides the example's value.
    pub fn scenario(&self) -> Result<(Scenario, Vec<String>), Error> {
        let u = self.units;
        let mut notes = vec![];
        if self.example.is_some() && self.uav_speed.is_none() && self.carrier_vx.is_none() {
            notes.push("example paper: Table I as printed (v_u = 45, v_d = 80 ft/s) admits no intercept; the two speeds are swapped (v_u = 80, v_d = 45 ft/s)".to_string());
        }
        // The example is in metres already, like everything inside.
        let ex = self.example.map(|_| crate::examples::paper_scenario(0.08));
        let pick = |flag: Option<f64>, example: Option<f64>, name: &str| -> Result<f64, Error> {
            flag.map(|x| u.to_m(x))
                .or(example)
                .ok_or_else(|| format!("missing --{name} (or use --example paper)").into())
        };
        let uav = UavState {
            position_m: Vector2::new(
                pick(self.uav_x, ex.map(|e| e.uav.position_m.x), "uav-x")?,
                pick(self.uav_y, ex.map(|e| e.uav.position_m.y), "uav-y")?,
            ),
            heading_rad: self
                .uav_heading_rad
                .or(ex.map(|e| e.uav.heading_rad))
                .ok_or("missing --uav-heading-rad")?,
            speed_mps: pick(self.uav_speed, ex.map(|e| e.uav.speed_mps), "uav-speed")?,
        };
        let carrier = CarrierState {
            position_m: Vector2::new(
                pick(
                    self.carrier_x,
                    ex.map(|e| e.carrier.position_m.x),
                    "carrier-x",
                )?,
                pick(
                    self.carrier_y,
                    ex.map(|e| e.carrier.position_m.y),
                    "carrier-y",
                )?,
            ),
            velocity_mps: Vector2::new(
                pick(
                    self.carrier_vx,
                    ex.map(|e| e.carrier.velocity_mps.x),
                    "carrier-vx",
                )?,
                pick(
                    self.carrier_vy,
                    ex.map(|e| e.carrier.velocity_mps.y),
                    "carrier-vy",
                )?,
            ),
        };
        let range = (carrier.position_m - uav.position_m).norm();
        let turn = match (self.turn_radius, self.delta, ex) {
            (Some(r), _, _) => u.to_m(r),
            (None, Some(d), _) => d * range,
            (None, None, Some(_)) => 0.08 * range,
            (None, None, None) => return Err("missing --turn-radius or --delta".into()),
        };
        let beta = self
            .beta
            .or(ex.map(|e| e.control_weight))
            .ok_or("missing --beta")?;
        Ok((
            Scenario {
                uav,
                carrier,
                min_turn_radius_m: turn,
                control_weight: beta,
                hard_control_bound: self.hard,
                capture_radius_m: self.capture_radius.map_or(0.0, |c| u.to_m(c)),
            },
            notes,
        ))
    }

    /// The scenario, with the example's notes written to stderr.
    pub fn noted(&self) -> Result<Scenario, Error> {
        let (sc, notes) = self.scenario()?;
        for n in &notes {
            eprintln!("note: {n}");
        }
        Ok(sc)
    }
}

/// A scenario and the law that flies it (`simulate`, `guide`).
#[derive(Args, Clone)]
pub struct FlightArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[arg(long, value_enum, default_value = "spt-closed-loop")]
    pub law: LawKind,
    /// Proportional navigation's N, in [1, 10] (with --law proportional-navigation; default 3).
    #[arg(long)]
    pub navigation_constant: Option<f64>,
}

impl FlightArgs {
    /// The law and its navigation constant, as the flights take them.
    pub fn law_choice(&self) -> (LawKind, Option<f64>) {
        (self.law, self.navigation_constant)
    }
}

/// The capture radius asked for, or 1% of the initial range when none is (a flight must end).
pub fn capture_radius_or_default(sc: &Scenario) -> f64 {
    if sc.capture_radius_m > 0.0 {
        sc.capture_radius_m
    } else {
        0.01 * (sc.carrier.position_m - sc.uav.position_m).norm()
    }
}

/// The simulated vehicle model (`--model`).
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ModelArg {
    Kinematic,
    PointMass,
}

impl ModelArg {
    pub fn model(self) -> crate::simulation::scenario::Model {
        match self {
            Self::Kinematic => crate::simulation::scenario::Model::Kinematic,
            Self::PointMass => crate::simulation::scenario::Model::PointMass(
                crate::dynamics::point_mass::Vehicle::default(),
            ),
        }
    }
}
