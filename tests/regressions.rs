//! The eight wrong answers of the earlier planner (issue 8), each with its true answer quoted.
//! Every case is planned through `planner::plan` (AUTO unless said), and the answer's own
//! trajectory is checked to end at the carrier.

use intercept_planner::frames::{CarrierState, UavState};
use intercept_planner::guidance::OptimalFeedback;
use intercept_planner::planner::{plan, Method, Plan, PlanError, PlanRequest};
use intercept_planner::problem::Scenario;
use intercept_planner::simulation::closed_loop::{run, RunEnd};
use nalgebra::Vector2;
use std::f64::consts::{FRAC_PI_2, PI};

fn scenario(
    heading: f64,
    speed: f64,
    carrier: (f64, f64),
    carrier_v: (f64, f64),
    radius: f64,
    beta: f64,
    hard: bool,
) -> Scenario {
    Scenario {
        uav: UavState {
            position_m: Vector2::zeros(),
            heading_rad: heading,
            speed_mps: speed,
        },
        carrier: CarrierState {
            position_m: Vector2::new(carrier.0, carrier.1),
            velocity_mps: Vector2::new(carrier_v.0, carrier_v.1),
        },
        min_turn_radius_m: radius,
        control_weight: beta,
        hard_control_bound: hard,
        capture_radius_m: 0.0,
    }
}

fn planned(s: Scenario, method: Method) -> Result<Plan, PlanError> {
    plan(&PlanRequest {
        scenario: s,
        method,
        trajectory_samples: 201,
        compare_with_optimal: false,
        carrier_turn_rate_radps: 0.0,
        earliest_capture_time_s: None,
    })
}

/// The plan's own last sample is at the carrier: the check the earlier planner failed (it claimed
/// a capture 251.6 m away). The samples come from an independent flight of the returned control.
fn assert_ends_at_carrier(p: &Plan, r0: f64) {
    let last = p.trajectory.last().expect("samples");
    assert!(
        last.range_m <= 1e-6 * r0,
        "trajectory ends {} m from the carrier",
        last.range_m
    );
    let o = p.optimal.expect("exact summary");
    assert!(o.residuals.miss_m <= 1e-6 * r0, "{:?}", o.residuals);
    assert!(p.cost.is_finite() && p.time_to_intercept_s.is_finite());
}

/// Every number in a serialised reply is finite: a null stands only where the field is optional.
fn assert_finite(v: &serde_json::Value, at: &str) {
    const OPTIONAL: [&str; 5] = [
        "miss_distance_m",
        "runner_up_cost",
        "optimality_gap",
        "optimal",
        "optimal_cost",
    ];
    match v {
        serde_json::Value::Null => {
            assert!(OPTIONAL.iter().any(|k| at.ends_with(k)), "null at {at}")
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| assert_finite(x, at)),
        serde_json::Value::Object(o) => o
            .iter()
            .for_each(|(k, x)| assert_finite(x, &format!("{at}.{k}"))),
        _ => {}
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn case1_facing_away_from_a_carrier_at_rest() {
    // True optimum J = 64.642136, t_f = 57.071068 (the earlier planner: J = 64.4436 and a
    // trajectory ending 251.6 m from the carrier).
    let p = planned(
        scenario(PI, 20.0, (1000.0, 0.0), (0.0, 0.0), 50.0, 1.0, false),
        Method::Auto,
    )
    .unwrap();
    assert_eq!(p.method_used, Method::Optimal);
    assert!(rel(p.cost, 64.642136) < 1e-7, "J = {}", p.cost);
    assert!(
        rel(p.time_to_intercept_s, 57.071068) < 1e-7,
        "t_f = {}",
        p.time_to_intercept_s
    );
    assert_ends_at_carrier(&p, 1000.0);
}

#[test]
fn case2_minimum_time_is_not_below_the_physical_minimum() {
    // beta = 0: the best turn-then-straight path takes 90.1786 s (the earlier planner: 48.72 s).
    let p = planned(
        scenario(2.6, 20.0, (1000.0, 0.0), (0.0, 0.0), 300.0, 0.0, true),
        Method::Auto,
    )
    .unwrap();
    assert!(
        rel(p.time_to_intercept_s, 90.1786) < 1e-5,
        "t_f = {}",
        p.time_to_intercept_s
    );
    assert_eq!(p.cost, p.time_to_intercept_s);
    assert_ends_at_carrier(&p, 1000.0);
}

#[test]
fn case3_an_intercept_that_was_called_impossible() {
    // The earlier planner: "no intercept: the carrier ... leaves the UAV's reach while the UAV
    // turns". An intercept exists: J = 45.6981.
    let s = scenario(
        -2.739,
        20.0,
        (-766.39, -642.37),
        (29.49, 0.0),
        24.72,
        7.0,
        true,
    );
    let r0 = s.carrier.position_m.norm();
    let p = planned(s, Method::Auto).unwrap();
    assert!(rel(p.cost, 45.6981) < 1e-5, "J = {}", p.cost);
    assert_ends_at_carrier(&p, r0);
}

#[test]
fn case4_a_solve_that_did_not_converge() {
    // The earlier planner: INTERNAL "did not converge (best boundary residual 1.50e-11)".
    // J = 129.49216.
    let p = planned(
        scenario(FRAC_PI_2, 20.0, (100.0, 0.0), (0.0, 0.0), 300.0, 0.5, true),
        Method::Auto,
    )
    .unwrap();
    assert!(rel(p.cost, 129.49216) < 1e-7, "J = {}", p.cost);
    assert_ends_at_carrier(&p, 100.0);
}

#[test]
fn case5_the_tangent_case_has_no_inf_or_nan() {
    // A slower UAV (10 m/s) and a carrier at 20 m/s whose track grazes the UAV's reachable disk
    // (v_d sin(Phi) = v_u): the intercept exists only on the exact straight line.
    let (x, y) = (-100.0 * 3f64.sqrt(), 100.0);
    let course = intercept_planner::feasibility::collision_course(10.0, 20.0, x, y).unwrap();
    assert!(course.tangent);
    let on_course = course.heading_rad;
    for heading in [on_course + 0.3, on_course] {
        for method in [Method::Auto, Method::SptClosedLoop, Method::SptOpenLoop] {
            let s = scenario(heading, 10.0, (x, y), (20.0, 0.0), 5.0, 1.0, false);
            match planned(s, method) {
                Ok(p) => {
                    // serde_json writes a non-finite number as null: only optional fields may be.
                    let v = serde_json::to_value(&p).unwrap();
                    assert_finite(&v, "plan");
                    assert!(p.cost.is_finite());
                }
                Err(PlanError::NoIntercept(n)) => {
                    assert!(heading != on_course, "{method:?}: {n}");
                    assert!(n.to_string().contains("turns"));
                }
                Err(e) => panic!("{e}"),
            }
        }
    }
}

#[test]
fn case6_optimal_feedback_stays_on_its_extremal() {
    // UAV at 85 m/s heading 0.25, carrier at (-1400, -150) moving (105, 0), delta 0.14, beta 4:
    // the plan's optimum is J = 36.874 (t_f 27.17 s); the earlier law jumped to another
    // extremal at t = 0.2 s and flew J = 60.9.
    let r0 = 1400f64.hypot(150.0);
    let mut s = scenario(
        0.25,
        85.0,
        (-1400.0, -150.0),
        (105.0, 0.0),
        0.14 * r0,
        4.0,
        false,
    );
    let p = planned(s, Method::Auto).unwrap();
    assert!(rel(p.cost, 36.874) < 1e-4, "J = {}", p.cost);
    s.capture_radius_m = 1e-3 * r0;
    let problem = s.validate().unwrap();
    let mut law = OptimalFeedback::new(problem.params, s.capture_radius_m);
    // Flown at 100 Hz with the command held between samples.
    let flown = run(
        &problem.params,
        &problem.initial,
        &mut law,
        s.capture_radius_m,
        0.01,
        200.0,
        false,
    );
    assert_eq!(flown.end, RunEnd::Captured);
    assert!(
        flown.cost <= p.cost * 1.005,
        "flown {} vs optimum {}",
        flown.cost,
        p.cost
    );
}

#[test]
fn case7_auto_is_the_exact_optimum_where_the_spt_was_chosen() {
    // The paper case at delta 0.02 (layer ratio ~50): AUTO used to fly the closed-loop SPT,
    // 5.9e-7 above the optimum 1.0175966 there.
    let s = intercept_planner::examples::paper_scenario(0.02);
    let p = planned(s, Method::Auto).unwrap();
    assert_eq!(p.method_used, Method::Optimal);
    assert!(rel(p.cost, 1.0175966) < 1e-7, "J = {}", p.cost);
}

/// Found by the fuzz target `plan_request` (`fuzz/`): vehicles 1.8e-307 m apart, inside the
/// capture radius, made `delta = R_c / R0` infinite in the reply's diagnostics.
#[test]
fn nearly_coinciding_vehicles_give_finite_diagnostics() {
    let mut s = scenario(1.0, 20.0, (1.8e-307, 0.0), (3.0, 0.0), 40.0, 1.0, true);
    s.capture_radius_m = 5.0;
    for method in [
        Method::Auto,
        Method::SptOpenLoop,
        Method::SptClosedLoop,
        Method::Optimal,
    ] {
        let p = planned(s, method).unwrap();
        assert!(p.captured, "{method:?}");
        assert_eq!(p.diagnostics.delta, 0.0, "{method:?}");
        assert_finite(&serde_json::to_value(&p).unwrap(), "plan");
    }
}
