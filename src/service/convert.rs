//! Protobuf <-> domain, at the edge. Missing messages and unknown enum values become field
//! violations, merged with the domain's own so that one reply lists every bad field.

use super::pb;
use crate::dynamics::point_mass::Vehicle;
use crate::estimation::{Estimate, EstimatorSettings};
use crate::frames::{CarrierState, UavState};
use crate::guidance::session::{SessionSetup, Telemetry, ValidSetup, WorldCommand};
use crate::guidance::timing::{TelemetryClock, TelemetrySettings};
use crate::guidance::{Command, LawKind, Phase};
use crate::optimal::{ExactMethod, PathShape};
use crate::planner::{Method, OptimalSummary, Plan, PlanRequest, Sample, ValidPlanRequest};
use crate::problem::{got, FieldViolation, InvalidInput, Scenario, Violations};
use crate::risk::{Risk, RiskRequest};
use crate::simulation::scenario::{
    Model, SimulationEnd, SimulationRequest, SimulationSample, ValidSimulationRequest,
};
use crate::spt::TurnDirection;
use nalgebra::Vector2;

/// Violations found while reading a message.
#[derive(Default)]
pub struct Reader(Vec<FieldViolation>);

impl Reader {
    fn missing(&mut self, field: &str) {
        self.0.push(FieldViolation {
            field: field.into(),
            rule: "is required".into(),
        });
    }

    /// The name is built only when the message is missing (telemetry is a hot path).
    fn vec2(&mut self, parent: &str, name: &str, v: Option<pb::Vec2>) -> Vector2<f64> {
        match v {
            Some(v) => Vector2::new(v.x, v.y),
            None => {
                self.missing(&format!("{parent}.{name}"));
                Vector2::zeros()
            }
        }
    }

    pub fn uav(&mut self, field: &str, u: Option<pb::UavState>) -> UavState {
        match u {
            Some(u) => UavState {
                position_m: self.vec2(field, "position_m", u.position_m),
                heading_rad: u.heading_rad,
                speed_mps: u.speed_mps,
            },
            None => {
                self.missing(field);
                UavState {
                    position_m: Vector2::zeros(),
                    heading_rad: 0.0,
                    speed_mps: 0.0,
                }
            }
        }
    }

    /// An unset velocity is at rest (the proto's rule).
    pub fn carrier(&mut self, field: &str, c: Option<pb::CarrierState>) -> CarrierState {
        self.carrier_measured(field, c).0
    }

    /// The carrier, and whether its velocity was sent (a guidance session with estimation
    /// estimates an unsent one).
    fn carrier_measured(
        &mut self,
        field: &str,
        c: Option<pb::CarrierState>,
    ) -> (CarrierState, bool) {
        match c {
            Some(c) => {
                let measured = c.velocity_mps.is_some();
                let v = c
                    .velocity_mps
                    .map_or(Vector2::zeros(), |v| Vector2::new(v.x, v.y));
                let state = CarrierState {
                    position_m: self.vec2(field, "position_m", c.position_m),
                    velocity_mps: v,
                };
                (state, measured)
            }
            None => {
                self.missing(field);
                let state = CarrierState {
                    position_m: Vector2::new(1.0, 0.0),
                    velocity_mps: Vector2::zeros(),
                };
                (state, false)
            }
        }
    }

    pub fn turn_radius(&mut self, field: &str, l: Option<pb::UavLimits>) -> f64 {
        match l {
            Some(l) => l.min_turn_radius_m,
            None => {
                self.missing(field);
                1.0
            }
        }
    }

    fn law(&mut self, field: &str, value: i32) -> LawKind {
        match pb::Law::try_from(value) {
            Ok(pb::Law::SptClosedLoop) => LawKind::SptClosedLoop,
            Ok(pb::Law::OptimalFeedback) => LawKind::OptimalFeedback,
            Ok(pb::Law::SptOpenLoop) => LawKind::SptOpenLoop,
            Ok(pb::Law::ProportionalNavigation) => LawKind::ProportionalNavigation,
            Ok(pb::Law::Unspecified) => {
                self.0.push(FieldViolation { field: field.into(), rule: "must be set (LAW_SPT_CLOSED_LOOP, LAW_OPTIMAL_FEEDBACK, LAW_SPT_OPEN_LOOP or LAW_PROPORTIONAL_NAVIGATION)".into() });
                LawKind::SptClosedLoop
            }
            Err(_) => {
                self.0.push(FieldViolation {
                    field: field.into(),
                    rule: format!("unknown value {value}"),
                });
                LawKind::SptClosedLoop
            }
        }
    }

    /// Merges with the domain's validation: missing messages first.
    pub fn finish<T>(self, domain: Result<T, InvalidInput>) -> Result<T, InvalidInput> {
        match (self.0.is_empty(), domain) {
            (true, d) => d,
            (false, Ok(_)) => Err(InvalidInput { violations: self.0 }),
            (false, Err(mut e)) => {
                let mut v = self.0;
                v.append(&mut e.violations);
                Err(InvalidInput { violations: v })
            }
        }
    }
}

fn method_from_pb(r: &mut Reader, value: i32) -> Method {
    match pb::Method::try_from(value) {
        Ok(pb::Method::Auto) => Method::Auto,
        Ok(pb::Method::SptOpenLoop) => Method::SptOpenLoop,
        Ok(pb::Method::SptClosedLoop) => Method::SptClosedLoop,
        Ok(pb::Method::Optimal) => Method::Optimal,
        Err(_) => {
            r.0.push(FieldViolation {
                field: "method".into(),
                rule: format!("unknown value {value}"),
            });
            Method::Auto
        }
    }
}

pub fn method_to_pb(m: Method) -> pb::Method {
    match m {
        Method::Auto => pb::Method::Auto,
        Method::SptOpenLoop => pb::Method::SptOpenLoop,
        Method::SptClosedLoop => pb::Method::SptClosedLoop,
        Method::Optimal => pb::Method::Optimal,
    }
}

pub fn law_to_pb(l: LawKind) -> pb::Law {
    match l {
        LawKind::SptClosedLoop => pb::Law::SptClosedLoop,
        LawKind::OptimalFeedback => pb::Law::OptimalFeedback,
        LawKind::SptOpenLoop => pb::Law::SptOpenLoop,
        LawKind::ProportionalNavigation => pb::Law::ProportionalNavigation,
    }
}

/// The request read and validated once: the planner trusts what this returns.
pub fn plan_request(req: pb::PlanInterceptRequest) -> Result<ValidPlanRequest, InvalidInput> {
    plan_request_with_risk(req).map(|(plan, _)| plan)
}

/// The request and what its risk assessment asks for, read and validated once (every
/// violation of both listed).
pub fn plan_request_with_risk(
    req: pb::PlanInterceptRequest,
) -> Result<(ValidPlanRequest, RiskRequest), InvalidInput> {
    let mut r = Reader::default();
    let risk = RiskRequest::new(
        req.carrier_uncertainty
            .as_ref()
            .map(|u| u.covariance.as_slice()),
        req.abort_clearance_m,
        req.capture_radius_m,
    );
    if let Err(e) = &risk {
        r.0.extend(e.violations.iter().cloned());
    }
    let carrier_turn_rate_radps = carrier_turn_rate(&req.carrier);
    let scenario = Scenario {
        uav: r.uav("uav", req.uav),
        carrier: r.carrier("carrier", req.carrier),
        min_turn_radius_m: r.turn_radius("limits", req.limits),
        control_weight: req.control_weight,
        hard_control_bound: req.hard_control_bound,
        capture_radius_m: req.capture_radius_m,
    };
    let method = method_from_pb(&mut r, req.method);
    let plan = PlanRequest {
        scenario,
        method,
        trajectory_samples: req.trajectory_samples,
        compare_with_optimal: req.compare_with_optimal,
        carrier_turn_rate_radps,
        earliest_capture_time_s: req.earliest_capture_time_s,
    };
    let plan = r.finish(ValidPlanRequest::new(plan))?;
    Ok((plan, risk.expect("its violations are in the reader's")))
}

/// A carrier's turn rate; unset is straight.
fn carrier_turn_rate(c: &Option<pb::CarrierState>) -> f64 {
    c.as_ref().and_then(|c| c.turn_rate_radps).unwrap_or(0.0)
}

fn vec2(v: Vector2<f64>) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x: v.x, y: v.y })
}

fn turn_direction(d: TurnDirection) -> pb::TurnDirection {
    match d {
        TurnDirection::Left => pb::TurnDirection::Left,
        TurnDirection::Right => pb::TurnDirection::Right,
        TurnDirection::Straight => pb::TurnDirection::Straight,
    }
}

fn sample(s: &Sample) -> pb::TrajectorySample {
    pb::TrajectorySample {
        time_s: s.time_s,
        uav_position_m: vec2(s.uav_position_m),
        uav_heading_rad: s.uav_heading_rad,
        carrier_position_m: vec2(s.carrier_position_m),
        control: s.control,
        range_m: s.range_m,
    }
}

fn shape_to_pb(s: PathShape) -> pb::ExtremalShape {
    match s {
        PathShape::MonotoneTurn => pb::ExtremalShape::MonotoneTurn,
        PathShape::STurn => pb::ExtremalShape::STurn,
        PathShape::TurnStraight => pb::ExtremalShape::TurnStraight,
        PathShape::TurnTurn => pb::ExtremalShape::TurnTurn,
    }
}

pub fn solver_name(m: ExactMethod) -> &'static str {
    match m {
        ExactMethod::Extremal => "extremal",
        ExactMethod::MinimumTime => "minimum_time",
    }
}

/// The reply with a risk assessment.
pub fn plan_response_with_risk(p: &Plan, risk: &Risk) -> pb::PlanInterceptResponse {
    pb::PlanInterceptResponse {
        capture_probability: risk.capture_probability,
        miss_sigma_m: risk.miss_sigma_m,
        latest_abort_time_s: risk.latest_abort_time_s,
        ..plan_response(p)
    }
}

pub fn plan_response(p: &Plan) -> pb::PlanInterceptResponse {
    let d = &p.diagnostics;
    pb::PlanInterceptResponse {
        time_to_intercept_s: p.time_to_intercept_s,
        cost: p.cost,
        collision_heading_rad: p.collision_heading_rad,
        method_used: method_to_pb(p.method_used) as i32,
        miss_distance_m: p.miss_distance_m,
        diagnostics: Some(pb::Diagnostics {
            delta: d.delta,
            layer_ratio: d.layer_ratio,
            hard_bound_active: d.hard_bound_active,
            turn_direction: turn_direction(d.turn_direction) as i32,
            turn_duration_s: d.turn_duration_s,
            heading_error_rad: d.heading_error_rad,
            predicted_time_s: d.predicted_time_s,
            predicted_cost: d.predicted_cost,
            tangent: d.tangent,
        }),
        optimal_cost: p.optimal.map(|o| o.cost),
        optimality_gap: p.optimality_gap,
        trajectory: p.trajectory.iter().map(sample).collect(),
        warnings: p.warnings.clone(),
        method_reason: p.method_reason.clone(),
        captured: p.captured,
        optimal: p.optimal.as_ref().map(optimal_pb),
        ..Default::default()
    }
}

/// An exact solution's summary as the protobuf (a plan's, a fleet landing's).
pub fn optimal_pb(o: &OptimalSummary) -> pb::OptimalSolution {
    pb::OptimalSolution {
        time_s: o.time_s,
        cost: o.cost,
        #[allow(deprecated)]
        solver: solver_name(o.method).into(),
        solver_kind: match o.method {
            ExactMethod::Extremal => pb::SolverKind::Extremal,
            ExactMethod::MinimumTime => pb::SolverKind::MinimumTime,
        } as i32,
        iterations: o.iterations as u32,
        long_turn: o.long_turn,
        boundary_residual: o.residuals.miss_m / o.initial_range_m,
        hamiltonian_residual: o.residuals.hamiltonian,
        terminal_control_residual: o.residuals.terminal_control,
        miss_m: o.residuals.miss_m,
        cost_error: o.residuals.cost_error,
        extremals_found: o.certificate.extremals_found as u32,
        runner_up_cost: o.certificate.runner_up_cost,
        lower_bound_cost: o.certificate.lower_bound_cost,
        lower_bound_gap: o.certificate.lower_bound_gap,
        shape: shape_to_pb(o.shape) as i32,
        final_heading_error_rad: o.final_heading_error_rad,
        held_capture_time_s: o.held_capture_time_s,
        delay_cost_rate: o.delay_cost_rate,
        oscillations: o.oscillations,
    }
}

/// The setup read and validated once: a session trusts what this returns. `idle_timeout_s` is
/// the server's `--idle-timeout-s`: a setup's silence timeout is at most that, and that when
/// unset.
pub fn session_setup(
    s: pb::GuidanceSetup,
    idle_timeout_s: f64,
) -> Result<ValidSetup, InvalidInput> {
    let mut r = Reader::default();
    if let Some(t) = s.silence_timeout_s.filter(|&t| t > idle_timeout_s) {
        r.0.push(FieldViolation {
            field: "setup.silence_timeout_s".into(),
            rule: format!(
                "must be at most the server's idle timeout, {idle_timeout_s} s{}",
                got(t)
            ),
        });
    }
    let clock = match pb::TelemetryClock::try_from(s.telemetry_clock) {
        Ok(pb::TelemetryClock::Stream) => TelemetryClock::Stream,
        Ok(pb::TelemetryClock::Unix) => TelemetryClock::Unix,
        Err(_) => {
            r.0.push(FieldViolation {
                field: "setup.telemetry_clock".into(),
                rule: format!("unknown value {}", s.telemetry_clock),
            });
            TelemetryClock::Stream
        }
    };
    let max_velocity_sigma_mps = s
        .carrier_estimation
        .as_ref()
        .and_then(|e| e.max_velocity_sigma_mps);
    let carrier_estimation = s.carrier_estimation.map(|e| {
        let d = EstimatorSettings::default();
        EstimatorSettings {
            position_sigma_m: e.position_sigma_m.unwrap_or(d.position_sigma_m),
            velocity_sigma_mps: e.velocity_sigma_mps.unwrap_or(d.velocity_sigma_mps),
            accel_psd: e.accel_psd.unwrap_or(d.accel_psd),
            turn_rate_psd: e.turn_rate_psd.unwrap_or(d.turn_rate_psd),
            mean_sojourn_s: e.mean_sojourn_s.unwrap_or(d.mean_sojourn_s),
            ..d
        }
    });
    let defaults = TelemetrySettings::default();
    let setup = SessionSetup {
        min_turn_radius_m: r.turn_radius("setup.limits", s.limits),
        control_weight: s.control_weight,
        hard_control_bound: s.hard_control_bound,
        law: r.law("setup.law", s.law),
        capture_radius_m: s.capture_radius_m,
        navigation_constant: s.navigation_constant,
        telemetry: TelemetrySettings {
            actuation_latency_s: s
                .actuation_latency_s
                .unwrap_or(defaults.actuation_latency_s),
            max_age_s: s.max_telemetry_age_s,
            silence_timeout_s: s.silence_timeout_s.unwrap_or(idle_timeout_s),
            clock,
            carrier_estimation,
            max_velocity_sigma_mps,
        },
    };
    r.finish(setup.validated())
}

/// Telemetry, or the violations that make it unusable (as one line of text for the reply).
pub fn telemetry(t: pb::Telemetry) -> Result<Telemetry, String> {
    let mut r = Reader::default();
    let mut v = Violations::default();
    v.finite("telemetry.time_s", t.time_s);
    let uav = r.uav("telemetry.uav", t.uav);
    let carrier_turn_rate_radps = t.carrier.as_ref().and_then(|c| c.turn_rate_radps);
    let (carrier, carrier_velocity_measured) = r.carrier_measured("telemetry.carrier", t.carrier);
    r.finish(v.into_result(())).map_err(|e| e.to_string())?;
    Ok(Telemetry {
        time_s: t.time_s,
        uav,
        carrier,
        carrier_velocity_measured,
        actuation_latency_s: t.actuation_latency_s,
        carrier_turn_rate_radps,
    })
}

/// A guidance message after the setup: the telemetry to step the session with, or the reply
/// that rejects the message (telemetry that is unusable, a second setup, no kind).
pub fn guidance_message(m: pb::GuidanceRequest) -> Result<Telemetry, Box<pb::GuidanceCommand>> {
    let reject = |time_s, detail: &dyn std::fmt::Display| Box::new(rejected(time_s, detail));
    match m.kind {
        Some(pb::guidance_request::Kind::Telemetry(t)) => {
            let time_s = t.time_s;
            telemetry(t).map_err(|detail| reject(time_s, &detail))
        }
        Some(pb::guidance_request::Kind::Setup(_)) => Err(reject(
            0.0,
            &"setup: already received; a session has one setup",
        )),
        None => Err(reject(0.0, &"kind: is required")),
    }
}

fn phase(p: Phase) -> pb::Phase {
    match p {
        Phase::Aligning => pb::Phase::Aligning,
        Phase::OnCourse => pb::Phase::OnCourse,
        Phase::Captured => pb::Phase::Captured,
        Phase::NoIntercept => pb::Phase::NoIntercept,
        Phase::Hold => pb::Phase::Hold,
    }
}

/// Non-finite values (an infinite time to go when no intercept exists) are sent as they are:
/// protobuf doubles carry them, and the phase says what they mean.
pub fn command(time_s: f64, c: &Command) -> pb::GuidanceCommand {
    pb::GuidanceCommand {
        time_s,
        control: c.control,
        turn_rate_radps: c.turn_rate_radps,
        commanded_heading_rad: c.commanded_heading_rad,
        normal_accel_mps2: c.normal_accel_mps2,
        time_to_go_s: c.time_to_go_s,
        range_m: c.range_m,
        phase: phase(c.phase) as i32,
        detail: c.detail.clone().unwrap_or_default(),
        ..Default::default()
    }
}

pub fn world_command(c: &WorldCommand) -> pb::GuidanceCommand {
    pb::GuidanceCommand {
        valid_from_s: c.valid_from_s,
        valid_until_s: c.valid_until_s,
        telemetry_age_s: c.telemetry_age_s,
        carrier_estimate: c.carrier_estimate.as_ref().map(carrier_estimate),
        ..command(c.time_s, &c.command)
    }
}

fn carrier_estimate(e: &Estimate) -> pb::CarrierEstimate {
    let p = &e.covariance;
    let sigma = |i: usize, j: usize| vec2(Vector2::new(p[(i, i)].sqrt(), p[(j, j)].sqrt()));
    pb::CarrierEstimate {
        position_m: vec2(e.position_m()),
        velocity_mps: vec2(e.velocity_mps()),
        turn_rate_radps: e.turn_rate_radps(),
        position_sigma_m: sigma(0, 1),
        velocity_sigma_mps: sigma(2, 3),
        position_covariance_m2: vec![p[(0, 0)], p[(0, 1)], p[(1, 1)]],
        straight_probability: e.mode_probability[0],
    }
}

/// A rejection echoes the telemetry's time, or 0 when that time is itself what is wrong (NaN or
/// infinite: replies carry neither; found by the fuzz target `guidance_session`).
pub fn rejected(time_s: f64, detail: impl std::fmt::Display) -> pb::GuidanceCommand {
    pb::GuidanceCommand {
        time_s: if time_s.is_finite() { time_s } else { 0.0 },
        phase: pb::Phase::Rejected as i32,
        detail: detail.to_string(),
        ..Default::default()
    }
}

/// The request read and validated once: a simulation trusts what this returns.
pub fn simulation_request(
    req: pb::SimulateInterceptRequest,
) -> Result<ValidSimulationRequest, InvalidInput> {
    let mut r = Reader::default();
    let model = match pb::Model::try_from(req.model) {
        Ok(pb::Model::Kinematic) => Model::Kinematic,
        Ok(pb::Model::PointMass) => Model::PointMass(Vehicle::default()),
        Err(_) => {
            r.0.push(FieldViolation {
                field: "model".into(),
                rule: format!("unknown value {}", req.model),
            });
            Model::Kinematic
        }
    };
    let carrier_turn_rate_radps = carrier_turn_rate(&req.carrier);
    let sim = SimulationRequest {
        uav: r.uav("uav", req.uav),
        carrier: r.carrier("carrier", req.carrier),
        setup: SessionSetup {
            min_turn_radius_m: r.turn_radius("limits", req.limits),
            control_weight: req.control_weight,
            hard_control_bound: req.hard_control_bound,
            law: r.law("law", req.law),
            capture_radius_m: req.capture_radius_m,
            navigation_constant: req.navigation_constant,
            telemetry: TelemetrySettings::default(),
        },
        model,
        sample_period_s: req.sample_period_s,
        max_duration_s: req.max_duration_s,
        carrier_turn_rate_radps,
    };
    r.finish(sim.validated())
}

pub fn uav_pb(u: &UavState) -> pb::UavState {
    pb::UavState {
        position_m: vec2(u.position_m),
        heading_rad: u.heading_rad,
        speed_mps: u.speed_mps,
    }
}

pub fn carrier_pb(c: &CarrierState) -> pb::CarrierState {
    pb::CarrierState {
        position_m: vec2(c.position_m),
        velocity_mps: vec2(c.velocity_mps),
        turn_rate_radps: None,
    }
}

pub fn simulation_sample(s: &SimulationSample) -> pb::SimulationSample {
    pb::SimulationSample {
        time_s: s.time_s,
        uav: Some(uav_pb(&s.uav)),
        carrier: Some(pb::CarrierState {
            turn_rate_radps: (s.carrier_turn_rate_radps != 0.0)
                .then_some(s.carrier_turn_rate_radps),
            ..carrier_pb(&s.carrier)
        }),
        command: Some(command(s.time_s, &s.command)),
        range_m: s.range_m,
        end: match s.end {
            None => pb::SimulationEnd::Unspecified,
            Some(SimulationEnd::Captured) => pb::SimulationEnd::Captured,
            Some(SimulationEnd::ClosestApproach) => pb::SimulationEnd::ClosestApproach,
            Some(SimulationEnd::TimeLimit) => pb::SimulationEnd::TimeLimit,
        } as i32,
        thrust_n: s.actuation.map_or(0.0, |a| a.thrust_n),
        angle_of_attack_rad: s.actuation.map_or(0.0, |a| a.angle_of_attack_rad),
        autopilot_limited: s
            .actuation
            .is_some_and(|a| a.thrust_limited || a.angle_limited),
    }
}

/// A domain plan request as the protobuf a client sends.
pub fn plan_request_pb(req: &PlanRequest) -> pb::PlanInterceptRequest {
    let s = &req.scenario;
    pb::PlanInterceptRequest {
        uav: Some(uav_pb(&s.uav)),
        carrier: Some(pb::CarrierState {
            turn_rate_radps: (req.carrier_turn_rate_radps != 0.0)
                .then_some(req.carrier_turn_rate_radps),
            ..carrier_pb(&s.carrier)
        }),
        limits: Some(pb::UavLimits {
            min_turn_radius_m: s.min_turn_radius_m,
        }),
        control_weight: s.control_weight,
        hard_control_bound: s.hard_control_bound,
        method: method_to_pb(req.method) as i32,
        capture_radius_m: s.capture_radius_m,
        trajectory_samples: req.trajectory_samples,
        compare_with_optimal: req.compare_with_optimal,
        earliest_capture_time_s: req.earliest_capture_time_s,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rejection_carries_no_nan_and_names_the_field() {
        let m = pb::GuidanceRequest {
            kind: Some(pb::guidance_request::Kind::Telemetry(pb::Telemetry {
                time_s: f64::NAN,
                ..Default::default()
            })),
        };
        let r = guidance_message(m).unwrap_err();
        assert_eq!(r.phase, pb::Phase::Rejected as i32);
        assert_eq!(r.time_s, 0.0);
        assert!(r.detail.contains("telemetry.time_s"), "{}", r.detail);
        let again = pb::GuidanceRequest {
            kind: Some(pb::guidance_request::Kind::Setup(Default::default())),
        };
        assert!(guidance_message(again)
            .unwrap_err()
            .detail
            .contains("already received"));
    }
}
