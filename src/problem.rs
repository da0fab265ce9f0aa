//! The problem the solvers take, in the relative frame, and the validation of a world-frame
//! scenario into it. Every rule is stated once here; errors name the field and the rule.

use crate::frames::{CarrierState, RelativeFrame, RelativeState, UavState};

/// Largest trajectory a plan will sample (the cap keeps a reply below the gRPC message limit).
pub const MAX_TRAJECTORY_SAMPLES: u32 = 10_000;

/// Constant-speed vehicles and the cost of eq 13 (`J = t_f + beta * integral c^2`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Params {
    pub uav_speed_mps: f64,
    pub carrier_speed_mps: f64,
    /// Minimum turn radius `R_c`: at `|c| = 1` the UAV turns at `v_u / R_c`.
    pub turn_radius_m: f64,
    /// `beta >= 0`. Zero is the minimum-time limit and needs the hard bound.
    pub control_weight: f64,
    /// Soft and hard bound (`|c| <= 1`) when true, soft bound only when false.
    pub hard_bound: bool,
}

impl Params {
    /// Turn rate per unit control, `v_u / R_c` (eq 11).
    pub fn turn_rate_gain_radps(&self) -> f64 {
        self.uav_speed_mps / self.turn_radius_m
    }
}

/// A scenario in the world frame, as a client states it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scenario {
    pub uav: UavState,
    pub carrier: CarrierState,
    pub min_turn_radius_m: f64,
    pub control_weight: f64,
    pub hard_control_bound: bool,
    /// Range at which a simulated flight counts as captured (0: fly to closest approach).
    pub capture_radius_m: f64,
}

/// A validated scenario: the solver's parameters, the relative initial state, and the frame to
/// map results back. `warnings` says what validation decided on the client's behalf.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub params: Params,
    pub initial: RelativeState,
    pub frame: RelativeFrame,
    pub capture_radius_m: f64,
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FieldViolation {
    pub field: String,
    pub rule: String,
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, thiserror::Error)]
#[error("invalid input: {}", list(.violations))]
pub struct InvalidInput {
    pub violations: Vec<FieldViolation>,
}

/// `field: rule` for each violation, `; ` between them.
fn list(violations: &[FieldViolation]) -> String {
    let items: Vec<String> = violations
        .iter()
        .map(|v| format!("{}: {}", v.field, v.rule))
        .collect();
    items.join("; ")
}

/// The documented domain of every number a client sends; outside it a request is refused with
/// INVALID_ARGUMENT naming the field. Wide enough for any vehicle and any range on Earth, narrow
/// enough that no product, square or time in the solvers overflows or loses all precision (a
/// speed of 1e154 squares to infinity; a heading of 1e17 rad has no fractional part left).
pub const MAX_POSITION_M: f64 = 1e8;
pub const MAX_SPEED_MPS: f64 = 1e4;
/// The largest carrier turn rate, rad/s (57 deg/s: beyond any carrier's).
pub const MAX_CARRIER_TURN_RATE_RADPS: f64 = 1.0;

/// A carrier's turn rate within its domain.
pub fn check_carrier_turn_rate(v: &mut Violations, field: &str, turn_rate_radps: f64) {
    // A reply names the rule, and echoes the number only when it is finite (replies carry no
    // NaN or infinity, not even in a detail's text).
    if v.finite(field, turn_rate_radps) && turn_rate_radps.abs() > MAX_CARRIER_TURN_RATE_RADPS {
        v.add(
            field,
            format!("must be <= {MAX_CARRIER_TURN_RATE_RADPS} rad/s in magnitude (got {turn_rate_radps})"),
        );
    }
}
pub const MAX_HEADING_RAD: f64 = 1e6;
pub const MAX_CONTROL_WEIGHT: f64 = 1e6;
/// The smallest non-zero `beta`: below it `lambda = sqrt(M v_u / beta)` and the costate overflow
/// (a subnormal beta was seen to give infinite residuals); `beta = 0` is its own problem.
pub const MIN_CONTROL_WEIGHT: f64 = 1e-6;
pub const MIN_TURN_RADIUS_M: f64 = 1e-3;
pub const MAX_TURN_RADIUS_M: f64 = 1e8;
pub const MAX_CAPTURE_RADIUS_M: f64 = 1e8;

/// The number a client sent, echoed in a rule's text: ` (got x)`, or ` (got a non-finite number)`
/// (replies carry no NaN or infinity, not even in a detail's text).
pub fn got(x: f64) -> String {
    if x.is_finite() {
        format!(" (got {x})")
    } else {
        " (got a non-finite number)".into()
    }
}

/// Collects violations so that one reply lists every bad field.
#[derive(Default)]
pub struct Violations(Vec<FieldViolation>);

impl Violations {
    pub fn add(&mut self, field: impl Into<String>, rule: impl Into<String>) {
        self.0.push(FieldViolation {
            field: field.into(),
            rule: rule.into(),
        });
    }

    /// Adds a violation unless `x` is finite; returns whether it was.
    pub fn finite(&mut self, field: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.add(field, "must be a finite number");
            false
        }
    }

    pub fn non_negative(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x < 0.0 {
            self.add(field, "must be >= 0");
        }
    }

    pub fn positive(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x <= 0.0 {
            self.add(field, "must be > 0");
        }
    }

    /// `finite` for `prefix.name`; the name is only built for a violation (hot path: telemetry).
    pub fn finite_in(&mut self, prefix: &str, name: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.add(format!("{prefix}.{name}"), "must be a finite number");
            false
        }
    }

    pub fn non_negative_in(&mut self, prefix: &str, name: &str, x: f64) {
        if self.finite_in(prefix, name, x) && x < 0.0 {
            self.add(format!("{prefix}.{name}"), "must be >= 0");
        }
    }

    /// `|x| <= max` for a finite `x` (a non-finite one has its own violation already).
    pub fn magnitude_in(&mut self, prefix: &str, name: &str, x: f64, max: f64, unit: &str) {
        if x.is_finite() && x.abs() > max {
            self.add(
                format!("{prefix}.{name}"),
                format!("magnitude must be <= {max:e} {unit}"),
            );
        }
    }

    /// `lo <= x <= hi` for a finite, positive `x`.
    pub fn range(&mut self, field: &str, x: f64, lo: f64, hi: f64, unit: &str) {
        if x.is_finite() && x > 0.0 && !(lo..=hi).contains(&x) {
            self.add(field, format!("must be in [{lo:e}, {hi:e}] {unit}"));
        }
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    pub fn into_result<T>(self, ok: T) -> Result<T, InvalidInput> {
        if self.0.is_empty() {
            Ok(ok)
        } else {
            Err(InvalidInput { violations: self.0 })
        }
    }
}

pub fn check_trajectory_samples(v: &mut Violations, samples: u32) {
    if samples > MAX_TRAJECTORY_SAMPLES {
        v.add(
            "trajectory_samples",
            format!("must be <= {MAX_TRAJECTORY_SAMPLES}"),
        );
    }
}

/// Checks the parts of a scenario that do not depend on the vehicles' states; `prefix` names
/// the message they came in (`""` for a plan, `"setup."` for a guidance session).
pub fn check_settings(
    v: &mut Violations,
    prefix: &str,
    min_turn_radius_m: f64,
    control_weight: f64,
    capture_radius_m: f64,
) {
    let radius = format!("{prefix}limits.min_turn_radius_m");
    v.positive(&radius, min_turn_radius_m);
    v.range(
        &radius,
        min_turn_radius_m,
        MIN_TURN_RADIUS_M,
        MAX_TURN_RADIUS_M,
        "m",
    );
    let weight = format!("{prefix}control_weight");
    v.non_negative(&weight, control_weight);
    if control_weight != 0.0 {
        v.range(
            &weight,
            control_weight,
            MIN_CONTROL_WEIGHT,
            MAX_CONTROL_WEIGHT,
            "s (or exactly 0)",
        );
    }
    let capture = format!("{prefix}capture_radius_m");
    v.non_negative(&capture, capture_radius_m);
    v.range(&capture, capture_radius_m, 0.0, MAX_CAPTURE_RADIUS_M, "m");
}

pub fn check_uav(v: &mut Violations, prefix: &str, uav: &UavState) {
    for (name, x, max, unit) in [
        ("position_m.x", uav.position_m.x, MAX_POSITION_M, "m"),
        ("position_m.y", uav.position_m.y, MAX_POSITION_M, "m"),
        ("heading_rad", uav.heading_rad, MAX_HEADING_RAD, "rad"),
        ("speed_mps", uav.speed_mps, MAX_SPEED_MPS, "m/s"),
    ] {
        v.finite_in(prefix, name, x);
        v.magnitude_in(prefix, name, x, max, unit);
    }
    if uav.speed_mps < 0.0 {
        v.add(format!("{prefix}.speed_mps"), "must be >= 0");
    }
}

pub fn check_carrier(v: &mut Violations, prefix: &str, carrier: &CarrierState) {
    for (name, x, max, unit) in [
        ("position_m.x", carrier.position_m.x, MAX_POSITION_M, "m"),
        ("position_m.y", carrier.position_m.y, MAX_POSITION_M, "m"),
        (
            "velocity_mps.x",
            carrier.velocity_mps.x,
            MAX_SPEED_MPS,
            "m/s",
        ),
        (
            "velocity_mps.y",
            carrier.velocity_mps.y,
            MAX_SPEED_MPS,
            "m/s",
        ),
    ] {
        v.finite_in(prefix, name, x);
        v.magnitude_in(prefix, name, x, max, unit);
    }
}

/// The settings shared by a plan and a guidance session, after validation.
pub fn settings_params(
    uav_speed_mps: f64,
    carrier_speed_mps: f64,
    min_turn_radius_m: f64,
    control_weight: f64,
    hard_control_bound: bool,
    warnings: &mut Vec<String>,
) -> Params {
    // beta = 0 without the hard bound leaves the control unbounded (an impulsive turn): the
    // minimum-time problem is only posed with |c| <= 1, so the bound is applied and said so.
    let hard_bound = if control_weight == 0.0 && !hard_control_bound {
        warnings.push(
            "control_weight 0 poses the minimum-time problem: the hard bound |c| <= 1 was applied"
                .into(),
        );
        true
    } else {
        hard_control_bound
    };
    Params {
        uav_speed_mps,
        carrier_speed_mps,
        turn_radius_m: min_turn_radius_m,
        control_weight,
        hard_bound,
    }
}

impl Scenario {
    pub fn validate(&self) -> Result<Problem, InvalidInput> {
        let mut v = Violations::default();
        check_uav(&mut v, "uav", &self.uav);
        check_carrier(&mut v, "carrier", &self.carrier);
        check_settings(
            &mut v,
            "",
            self.min_turn_radius_m,
            self.control_weight,
            self.capture_radius_m,
        );
        v.into_result(())?;
        let mut warnings = Vec::new();
        let params = settings_params(
            self.uav.speed_mps,
            self.carrier.speed_mps(),
            self.min_turn_radius_m,
            self.control_weight,
            self.hard_control_bound,
            &mut warnings,
        );
        let frame = RelativeFrame::of(&self.carrier);
        Ok(Problem {
            params,
            initial: frame.to_relative(&self.uav, &self.carrier),
            frame,
            capture_radius_m: self.capture_radius_m,
            warnings,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn scenario() -> Scenario {
        Scenario {
            uav: UavState {
                position_m: Vector2::zeros(),
                heading_rad: 0.0,
                speed_mps: 20.0,
            },
            carrier: CarrierState {
                position_m: Vector2::new(1000.0, 0.0),
                velocity_mps: Vector2::new(10.0, 0.0),
            },
            min_turn_radius_m: 50.0,
            control_weight: 1.0,
            hard_control_bound: false,
            capture_radius_m: 1.0,
        }
    }

    #[test]
    fn names_every_bad_field() {
        let mut s = scenario();
        s.uav.speed_mps = -1.0;
        s.uav.position_m.x = f64::NAN;
        s.carrier.velocity_mps.y = f64::INFINITY;
        s.min_turn_radius_m = 0.0;
        s.control_weight = -0.5;
        let err = s.validate().unwrap_err();
        let fields: Vec<_> = err.violations.iter().map(|v| v.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "uav.position_m.x",
                "uav.speed_mps",
                "carrier.velocity_mps.y",
                "limits.min_turn_radius_m",
                "control_weight"
            ]
        );
        assert!(err.to_string().contains("uav.speed_mps: must be >= 0"));
    }

    #[test]
    fn numbers_outside_the_documented_domain_are_refused_by_name() {
        let mut s = scenario();
        s.uav.speed_mps = 1e155;
        s.carrier.position_m.x = 1e300;
        s.min_turn_radius_m = 1e-9;
        s.control_weight = 1e7;
        s.uav.heading_rad = 1e17;
        let err = s.validate().unwrap_err();
        let fields: Vec<&str> = err.violations.iter().map(|v| v.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "uav.heading_rad",
                "uav.speed_mps",
                "carrier.position_m.x",
                "limits.min_turn_radius_m",
                "control_weight"
            ],
            "{err}"
        );
        assert!(err
            .to_string()
            .contains("uav.speed_mps: magnitude must be <= 1e4 m/s"));
        // A subnormal beta overflowed the costate; zero is its own (minimum-time) problem.
        let mut s = scenario();
        s.control_weight = f64::MIN_POSITIVE / 8.0;
        assert_eq!(
            s.validate().unwrap_err().violations[0].field,
            "control_weight"
        );
        s.control_weight = 0.0;
        assert!(s.validate().is_ok());
        // The edges of the domain are inside it.
        let mut s = scenario();
        s.uav.speed_mps = MAX_SPEED_MPS;
        s.carrier.position_m.y = -MAX_POSITION_M;
        s.min_turn_radius_m = MIN_TURN_RADIUS_M;
        assert!(s.validate().is_ok());
    }

    #[test]
    fn zero_weight_applies_hard_bound_and_says_so() {
        let mut s = scenario();
        s.control_weight = 0.0;
        let p = s.validate().unwrap();
        assert!(p.params.hard_bound);
        assert_eq!(p.warnings.len(), 1);
    }
}
