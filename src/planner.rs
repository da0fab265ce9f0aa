//! Planning: method selection (AUTO), the SPT flown in the simulator, the exact optimum, and
//! the plan in the world frame with its diagnostics and a uniformly sampled trajectory.

use crate::dynamics::kinematic::FlightEnd;
use crate::feasibility::{assess, Feasibility, NoIntercept, MAX_INTERCEPT_TIME_S};
use crate::frames::{wrap_angle, RelativeState};
use crate::optimal::{
    self, Certificate, ExactFailure, ExactMethod, ExactSolution, PathShape, Residuals,
};
use crate::problem::{
    check_carrier_turn_rate, check_trajectory_samples, InvalidInput, Params, Problem, Scenario,
    Violations,
};
use crate::spt::{self, Form, SptPrediction, TurnDirection};
use nalgebra::Vector2;

mod turning;

/// Which method plans (also the command line's `--method`, in kebab case).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
pub enum Method {
    Auto,
    SptOpenLoop,
    SptClosedLoop,
    Optimal,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRequest {
    pub scenario: Scenario,
    pub method: Method,
    pub trajectory_samples: u32,
    /// Also solve the exact problem for an SPT method, to report the optimality gap.
    pub compare_with_optimal: bool,
    /// The carrier turns at this rate, rad/s counter-clockwise (0: straight; `plan_turning`).
    pub carrier_turn_rate_radps: f64,
    /// Capture no earlier than this, s from now (a landing slot): the exact optimum of
    /// `t_f >= T` (`optimal::timed`). Needs the exact method, `beta > 0`, a moving UAV and a
    /// straight carrier.
    pub earliest_capture_time_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Diagnostics {
    pub delta: f64,
    pub layer_ratio: f64,
    pub hard_bound_active: bool,
    pub turn_direction: TurnDirection,
    pub turn_duration_s: f64,
    /// Initial heading error from the collision course (wrapped).
    pub heading_error_rad: f64,
    pub predicted_time_s: f64,
    pub predicted_cost: f64,
    /// The slower UAV's double root: the intercept exists only on the exact collision line.
    pub tangent: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct OptimalSummary {
    pub time_s: f64,
    pub cost: f64,
    pub method: ExactMethod,
    pub iterations: usize,
    pub long_turn: bool,
    /// From the independent flight of the answer (`optimal::check`).
    pub residuals: Residuals,
    pub certificate: Certificate,
    pub shape: PathShape,
    pub final_heading_error_rad: f64,
    pub initial_range_m: f64,
    /// The capture time held (an earliest capture time later than the free optimum's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_capture_time_s: Option<f64>,
    /// `dJ/dT` of the held capture time; 0 when free.
    pub delay_cost_rate: f64,
    pub oscillations: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Sample {
    pub time_s: f64,
    pub uav_position_m: Vector2<f64>,
    pub uav_heading_rad: f64,
    pub carrier_position_m: Vector2<f64>,
    pub control: f64,
    pub range_m: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Plan {
    pub method_used: Method,
    pub method_reason: String,
    pub time_to_intercept_s: f64,
    pub cost: f64,
    /// World-frame heading of the final straight leg.
    pub collision_heading_rad: f64,
    /// Range at the end of the simulated flight (SPT methods).
    pub miss_distance_m: Option<f64>,
    pub captured: bool,
    pub diagnostics: Diagnostics,
    pub optimal: Option<OptimalSummary>,
    /// `(cost - optimal cost) / optimal cost`.
    pub optimality_gap: Option<f64>,
    pub trajectory: Vec<Sample>,
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Invalid(InvalidInput),
    #[error(transparent)]
    NoIntercept(NoIntercept),
    /// No answer passed the flight check; the closest a flown candidate came, metres.
    #[error("{}", optimal::not_converged(.best_miss_m))]
    NotConverged { best_miss_m: f64 },
    /// The deadline the solve ran under passed first.
    #[error("{}", ExactFailure::DeadlineExceeded)]
    Deadline,
    /// The intercept time against a turning carrier did not settle (`plan_turning`): the
    /// carrier turns too far in the time to go for the chord to stand in for its arc.
    #[error("the intercept time against the turning carrier did not settle (last {last_time_s:.3} s): it turns too far in the time to go")]
    TurningCarrier { last_time_s: f64 },
}

impl From<ExactFailure> for PlanError {
    fn from(e: ExactFailure) -> Self {
        match e {
            ExactFailure::NoIntercept(n) => Self::NoIntercept(n),
            ExactFailure::NotConverged { best_miss_m } => Self::NotConverged { best_miss_m },
            ExactFailure::DeadlineExceeded => Self::Deadline,
        }
    }
}

/// Uniform sample times on `[0, t_end]`, both ends included.
pub fn sample_times(n: u32, t_end: f64) -> impl Iterator<Item = f64> {
    (0..n).map(move |i| {
        if n == 1 {
            0.0
        } else {
            t_end * i as f64 / (n - 1) as f64
        }
    })
}

fn world_sample(
    problem: &Problem,
    scenario: &Scenario,
    t: f64,
    s: &RelativeState,
    control: f64,
) -> Sample {
    let carrier = scenario.carrier.position_m + scenario.carrier.velocity_mps * t;
    let uav = carrier - problem.frame.vector_to_world(Vector2::new(s.x_m, s.y_m));
    Sample {
        time_s: t,
        uav_position_m: uav,
        uav_heading_rad: problem.frame.heading_to_world(s.heading_rad),
        carrier_position_m: carrier,
        control,
        range_m: s.range_m(),
    }
}

/// `delta = R_c / R0` for the diagnostics: undefined (infinite) where the vehicles coincide or
/// nearly do (a range of 1e-307 m overflows it), and then 0, as every undefined diagnostic is.
fn delta_of(turn_radius_m: f64, range_m: f64) -> f64 {
    let delta = turn_radius_m / range_m;
    if delta.is_finite() {
        delta
    } else {
        0.0
    }
}

/// The SPT's diagnostics. Where one is undefined (the layer ratio of `beta = 0` is infinite; the
/// tangent case's costate is infinite) it is reported as 0 and the plan says so in a warning:
/// replies carry no infinities or NaNs.
fn diagnostics(pred: &SptPrediction, warnings: &mut Vec<String>) -> Diagnostics {
    let mut undefined = vec![];
    let mut finite = |name: &'static str, x: f64| {
        if x.is_finite() {
            x
        } else {
            undefined.push(name);
            0.0
        }
    };
    let d = Diagnostics {
        delta: finite("delta", pred.delta),
        layer_ratio: finite("layer_ratio", pred.layer_ratio),
        hard_bound_active: pred.layer.hard_bound_active(),
        turn_direction: pred.turn_direction,
        turn_duration_s: finite("turn_duration_s", pred.turn_duration_s),
        heading_error_rad: finite("heading_error_rad", pred.layer.heading_error0_rad),
        predicted_time_s: finite("predicted_time_s", pred.predicted_time_s),
        predicted_cost: finite("predicted_cost", pred.predicted_cost),
        tangent: pred.outer.tangent,
    };
    if !undefined.is_empty() {
        warnings.push(format!(
            "SPT diagnostics undefined here (reported as 0): {}",
            undefined.join(", ")
        ));
    }
    d
}

/// The summary a plan (or a fleet landing) reports of its exact solution.
pub fn summary(sol: &ExactSolution, initial_range_m: f64) -> OptimalSummary {
    OptimalSummary {
        time_s: sol.time_s,
        cost: sol.cost,
        method: sol.method,
        iterations: sol.iterations,
        long_turn: sol.long_turn,
        residuals: sol.residuals,
        certificate: sol.certificate,
        shape: sol.shape(),
        final_heading_error_rad: sol.final_heading_error_rad(),
        initial_range_m,
        held_capture_time_s: sol.held_capture_time_s,
        delay_cost_rate: sol.delay_cost_rate(),
        oscillations: sol.oscillations(),
    }
}

fn validate(req: &PlanRequest) -> Result<Problem, InvalidInput> {
    let mut v = Violations::default();
    check_trajectory_samples(&mut v, req.trajectory_samples);
    check_carrier_turn_rate(
        &mut v,
        "carrier.turn_rate_radps",
        req.carrier_turn_rate_radps,
    );
    if let Some(t) = req.earliest_capture_time_s {
        check_earliest_capture(&mut v, req, t);
    }
    match (req.scenario.validate(), v.into_result(())) {
        (Ok(p), Ok(())) => Ok(p),
        (Err(mut a), Err(b)) => {
            a.violations.extend(b.violations);
            Err(a)
        }
        (Err(a), Ok(())) | (Ok(_), Err(a)) => Err(a),
    }
}

/// The rules of `earliest_capture_time_s`: a time in the horizon, and a request the timed
/// solver answers (it holds the exact problem's capture time; the SPT and the turning carrier's
/// chord iteration cannot).
fn check_earliest_capture(v: &mut Violations, req: &PlanRequest, t: f64) {
    const FIELD: &str = "earliest_capture_time_s";
    if v.finite(FIELD, t) && !(0.0..=MAX_INTERCEPT_TIME_S).contains(&t) {
        v.add(
            FIELD,
            format!("must be in [0, {MAX_INTERCEPT_TIME_S:.0}] s (got {t})"),
        );
    }
    if !matches!(req.method, Method::Auto | Method::Optimal) {
        v.add(
            FIELD,
            "needs METHOD_AUTO or METHOD_OPTIMAL (the SPT cannot hold a capture time)",
        );
    }
    let sc = &req.scenario;
    if sc.control_weight == 0.0 {
        v.add(FIELD, "needs control_weight > 0 (with beta = 0 every path that arrives at the time costs the same)");
    }
    if sc.uav.speed_mps == 0.0 {
        v.add(FIELD, "needs a moving UAV (uav.speed_mps > 0)");
    }
    if req.carrier_turn_rate_radps != 0.0 {
        v.add(
            FIELD,
            "needs a carrier on a straight track (carrier.turn_rate_radps = 0)",
        );
    }
    if sc.uav.position_m == sc.carrier.position_m {
        v.add(FIELD, "the UAV is at the carrier already");
    }
}

/// A plan request checked once (at the edge, or by `plan`): the planner trusts it and checks
/// nothing again. Only `new` makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidPlanRequest {
    request: PlanRequest,
    problem: Problem,
}

impl ValidPlanRequest {
    /// Every field checked, every violation listed.
    pub fn new(request: PlanRequest) -> Result<Self, InvalidInput> {
        let problem = validate(&request)?;
        Ok(Self { request, problem })
    }

    pub fn request(&self) -> &PlanRequest {
        &self.request
    }

    /// Whether the plan runs the exact solver (AUTO, OPTIMAL, or an SPT plan compared with the
    /// optimum): milliseconds at worst, against the SPT's microseconds. (A tangent case, measure
    /// zero, is answered by the exact solver whatever was asked: a straight line, quick too.)
    pub fn runs_exact_solver(&self) -> bool {
        matches!(self.request.method, Method::Auto | Method::Optimal)
            || self.request.compare_with_optimal
    }
}

/// Plans an intercept. An impossible intercept is an `Err(PlanError::NoIntercept)`, a normal
/// answer with its reason.
pub fn plan(req: &PlanRequest) -> Result<Plan, PlanError> {
    let valid = ValidPlanRequest::new(*req).map_err(PlanError::Invalid)?;
    plan_valid(&valid)
}

/// Plans a request validated before (`ValidPlanRequest::new`).
pub fn plan_valid(valid: &ValidPlanRequest) -> Result<Plan, PlanError> {
    match valid.request.carrier_turn_rate_radps {
        0.0 => plan_straight(valid),
        w => turning::plan(valid, w),
    }
}

/// A plan against a straight carrier, the exact solve by `optimal::solve`.
fn plan_straight(valid: &ValidPlanRequest) -> Result<Plan, PlanError> {
    plan_straight_with(valid, &mut |p, s| optimal::solve(p, s))
}

/// `plan_straight`, with the free problem's exact solve given (a turning carrier's stand-in
/// follows an extremal carried from the stand-in before, `turning`).
fn plan_straight_with(
    valid: &ValidPlanRequest,
    exact_solve: &mut dyn FnMut(&Params, &RelativeState) -> Result<ExactSolution, ExactFailure>,
) -> Result<Plan, PlanError> {
    let (req, problem) = (&valid.request, &valid.problem);
    let p: Params = problem.params;
    let s0 = problem.initial;
    let scenario = &req.scenario;
    let mut warnings = problem.warnings.clone();
    // A capture held to a later time is no capture now, whatever the range.
    let capture_radius_m = match req.earliest_capture_time_s {
        Some(_) => 0.0,
        None => problem.capture_radius_m,
    };
    let feas = assess(
        p.uav_speed_mps,
        p.carrier_speed_mps,
        s0.x_m,
        s0.y_m,
        capture_radius_m,
    );
    let course = match feas {
        Feasibility::NoIntercept(n) => return Err(PlanError::NoIntercept(n)),
        Feasibility::AlreadyCaptured { range_m } => {
            warnings.push(format!(
                "already captured: range {range_m:.3} m is within the capture radius"
            ));
            let sample = world_sample(problem, scenario, 0.0, &s0, 0.0);
            return Ok(unturned_plan(
                req,
                "already within the capture radius",
                0.0,
                delta_of(p.turn_radius_m, range_m),
                range_m,
                sample_times(req.trajectory_samples.min(1), 0.0)
                    .map(|_| sample)
                    .collect(),
                warnings,
            ));
        }
        Feasibility::Intercept(c) => c,
    };
    if p.uav_speed_mps == 0.0 {
        return Ok(stationary_plan(req, problem, course.time_s, warnings));
    }
    let pred = spt::predict(&p, &s0).map_err(PlanError::NoIntercept)?;
    let (method, reason) = match req.method {
        Method::Auto => (
            Method::Optimal,
            "AUTO returns the exact optimum (every extremal searched, the answer flown and checked)"
                .to_string(),
        ),
        m => (m, "requested".into()),
    };
    if pred.outer.tangent {
        // A slower UAV whose carrier grazes its reachable disk: only the exact straight line
        // meets it, and the SPT's layer (E infinite) is undefined; the exact solver answers.
        if wrap_angle(s0.heading_rad - pred.outer.heading_rad) != 0.0 {
            return Err(PlanError::NoIntercept(NoIntercept::EscapesDuringTurn));
        }
        warnings.push("tangent case: the intercept exists only on the exact collision course; any error misses".into());
    }
    let method = if pred.outer.tangent {
        Method::Optimal
    } else {
        method
    };
    let exact = if method == Method::Optimal || req.compare_with_optimal {
        Some(match req.earliest_capture_time_s {
            Some(t) => optimal::timed::solve_no_earlier(&p, &s0, t),
            None => exact_solve(&p, &s0),
        })
    } else {
        None
    };
    let diagnostics = diagnostics(&pred, &mut warnings);
    if let Some(Ok(sol)) = &exact {
        if sol.certificate.extremals_found > 1 {
            let runner = sol.certificate.runner_up_cost.unwrap_or(sol.cost);
            if runner - sol.cost <= 1e-6 * sol.cost {
                warnings.push(format!(
                    "a second extremal costs within 1e-6 of the optimum ({runner:.9}): the choice between them is not robust"
                ));
            }
        }
    }
    let n = req.trajectory_samples;
    if method == Method::Optimal {
        let sol = exact.expect("solved above")?;
        if sol.long_turn {
            warnings.push("the optimum turns the long way round".into());
        }
        let times: Vec<f64> = sample_times(n, sol.time_s).collect();
        let trajectory = times
            .iter()
            .zip(sol.sample(&p, &s0, &times))
            .map(|(&t, (s, c))| world_sample(problem, scenario, t, &s, c))
            .collect();
        return Ok(Plan {
            method_used: method,
            method_reason: reason,
            time_to_intercept_s: sol.time_s,
            cost: sol.cost,
            collision_heading_rad: problem.frame.heading_to_world(sol.collision_heading_rad),
            miss_distance_m: None,
            captured: true,
            diagnostics,
            optimal: Some(summary(&sol, s0.range_m())),
            optimality_gap: Some(0.0),
            trajectory,
            warnings,
        });
    }
    let form = if method == Method::SptOpenLoop {
        Form::OpenLoop
    } else {
        Form::ClosedLoop
    };
    let flight = spt::fly_spt(&p, &s0, &pred, form, problem.capture_radius_m, n > 0);
    let captured = flight.end == FlightEnd::Captured;
    match flight.end {
        FlightEnd::Captured => {}
        FlightEnd::ClosestApproach => warnings.push(format!(
            "the flown law misses: closest approach {:.3} m is outside the capture radius {:.3} m",
            flight.range_m, problem.capture_radius_m
        )),
        FlightEnd::TimeLimit | FlightEnd::Failed => warnings.push(format!(
            "the flown law had not reached a closest approach after {:.3} s (range {:.3} m)",
            flight.time_s, flight.range_m
        )),
    }
    let (optimal, gap) = match exact {
        Some(Ok(sol)) => (
            Some(summary(&sol, s0.range_m())),
            Some((flight.cost - sol.cost) / sol.cost),
        ),
        Some(Err(e)) => {
            warnings.push(format!("no exact comparison: {e}"));
            (None, None)
        }
        None => (None, None),
    };
    let law_pred = pred;
    let trajectory = sample_times(n, flight.time_s)
        .map(|t| {
            let st = match form {
                Form::OpenLoop => flight.state_at(&p, &spt::open_loop_law(&law_pred), t),
                Form::ClosedLoop => flight.state_at(&p, &spt::closed_loop_law(&p), t),
            };
            let s = crate::dynamics::kinematic::relative(&st);
            let c = match form {
                Form::OpenLoop => law_pred.layer.control_at(t),
                Form::ClosedLoop => spt::feedback(&p, &s).control,
            };
            world_sample(problem, scenario, t, &s, c)
        })
        .collect();
    Ok(Plan {
        method_used: method,
        method_reason: reason,
        time_to_intercept_s: flight.time_s,
        cost: flight.cost,
        collision_heading_rad: problem.frame.heading_to_world(pred.outer.heading_rad),
        miss_distance_m: Some(flight.range_m),
        captured,
        diagnostics,
        optimal,
        optimality_gap: gap,
        trajectory,
        warnings,
    })
}

/// A UAV that cannot move waits for the carrier to run through the capture radius.
fn stationary_plan(
    req: &PlanRequest,
    problem: &Problem,
    time_s: f64,
    mut warnings: Vec<String>,
) -> Plan {
    warnings.push(
        "the UAV has zero speed: it waits while the carrier's track passes through it".into(),
    );
    let s0 = problem.initial;
    let vd = problem.params.carrier_speed_mps;
    let trajectory = sample_times(req.trajectory_samples, time_s)
        .map(|t| {
            let s = RelativeState {
                x_m: s0.x_m + vd * t,
                ..s0
            };
            world_sample(problem, &req.scenario, t, &s, 0.0)
        })
        .collect();
    let end = RelativeState {
        x_m: s0.x_m + vd * time_s,
        ..s0
    };
    unturned_plan(
        req,
        "a stationary UAV cannot turn: every method waits",
        time_s,
        delta_of(problem.params.turn_radius_m, s0.range_m()),
        end.range_m(),
        trajectory,
        warnings,
    )
}

/// A plan that makes no turn (already captured, or a UAV that cannot move): the method asked
/// for answers as it is, the cost is the time, and the diagnostics are those of no turn.
fn unturned_plan(
    req: &PlanRequest,
    reason: &str,
    time_s: f64,
    delta: f64,
    miss_distance_m: f64,
    trajectory: Vec<Sample>,
    warnings: Vec<String>,
) -> Plan {
    Plan {
        method_used: req.method,
        method_reason: reason.into(),
        time_to_intercept_s: time_s,
        cost: time_s,
        collision_heading_rad: req.scenario.uav.heading_rad,
        miss_distance_m: Some(miss_distance_m),
        captured: true,
        diagnostics: Diagnostics {
            delta,
            layer_ratio: 0.0,
            hard_bound_active: false,
            turn_direction: TurnDirection::Straight,
            turn_duration_s: 0.0,
            heading_error_rad: 0.0,
            predicted_time_s: time_s,
            predicted_cost: time_s,
            tangent: false,
        },
        optimal: None,
        optimality_gap: None,
        trajectory,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_validated_once_and_planned_as_validated() {
        let req = PlanRequest {
            scenario: crate::examples::paper_scenario(0.08),
            method: Method::Optimal,
            trajectory_samples: 3,
            compare_with_optimal: false,
            carrier_turn_rate_radps: 0.0,
            earliest_capture_time_s: None,
        };
        let valid = ValidPlanRequest::new(req).unwrap();
        assert_eq!(valid.request(), &req);
        assert_eq!(plan_valid(&valid), plan(&req));
        let mut bad = req;
        bad.scenario.control_weight = -1.0;
        let e = ValidPlanRequest::new(bad).unwrap_err();
        assert_eq!(e.violations[0].field, "control_weight");
        assert_eq!(plan(&bad), Err(PlanError::Invalid(e)));
    }
}
