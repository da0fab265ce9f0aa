//! Property tests over random feasible geometries (issue: speed ratio v_d/v_u in [0, 1.5],
//! any heading, beta in [0.5, 10], delta in [0.005, 0.3], both variants).

use intercept_planner::feasibility::collision_course;
use intercept_planner::frames::{CarrierState, RelativeState, UavState};
use intercept_planner::guidance::{OptimalFeedback, SptClosedLoop};
use intercept_planner::optimal::{self, ExactSolution};
use intercept_planner::planner::{plan, Method, PlanRequest};
use intercept_planner::problem::{Params, Scenario};
use intercept_planner::simulation::closed_loop::{run, RunEnd};
use intercept_planner::spt::{fly_spt, predict, Form};
use nalgebra::{Rotation2, Vector2};
use proptest::prelude::*;
use std::f64::consts::PI;

const V_U: f64 = 20.0;
const R0: f64 = 1000.0;

#[derive(Debug, Clone, Copy)]
struct Case {
    p: Params,
    s: RelativeState,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0.0..1.5f64,
        -PI..PI,
        -PI..PI,
        0.5..10.0f64,
        0.005..0.3f64,
        any::<bool>(),
    )
        .prop_map(|(ratio, bearing, heading, beta, delta, hard)| Case {
            p: Params {
                uav_speed_mps: V_U,
                carrier_speed_mps: ratio * V_U,
                turn_radius_m: delta * R0,
                control_weight: beta,
                hard_bound: hard,
            },
            s: RelativeState {
                x_m: R0 * bearing.cos(),
                y_m: R0 * bearing.sin(),
                heading_rad: heading,
            },
        })
}

/// A feasible case whose exact problem is solved (prop_assume rejects the rest).
fn solved(c: &Case) -> Option<ExactSolution> {
    let course =
        collision_course(c.p.uav_speed_mps, c.p.carrier_speed_mps, c.s.x_m, c.s.y_m).ok()?;
    if course.tangent {
        return None;
    }
    optimal::solve(&c.p, &c.s).ok()
}

fn config(cases: u32) -> ProptestConfig {
    // A fixed seed: CI runs the same cases every time.
    ProptestConfig {
        cases,
        max_global_rejects: 1 << 16,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261213),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn scenario(c: &Case, rotate: f64, shift: Vector2<f64>, mirror: bool) -> Scenario {
    // Put the UAV at the origin and the carrier at (x, y) moving along +x, then transform.
    let m = if mirror { -1.0 } else { 1.0 };
    let rot = Rotation2::new(rotate);
    let pos = rot * Vector2::new(c.s.x_m, m * c.s.y_m) + shift;
    Scenario {
        uav: UavState {
            position_m: shift,
            heading_rad: m * c.s.heading_rad + rotate,
            speed_mps: c.p.uav_speed_mps,
        },
        carrier: CarrierState {
            position_m: pos,
            velocity_mps: rot * Vector2::new(c.p.carrier_speed_mps, 0.0),
        },
        min_turn_radius_m: c.p.turn_radius_m,
        control_weight: c.p.control_weight,
        hard_control_bound: c.p.hard_bound,
        capture_radius_m: 0.0,
    }
}

proptest! {
    #![proptest_config(config(48))]

    #[test]
    fn exact_is_optimal_and_satisfies_pontryagin(c in case()) {
        let sol = solved(&c);
        prop_assume!(sol.is_some());
        let sol = sol.unwrap();
        // Residuals: Newton's tolerance on the boundary, integration drift in H, transversality.
        prop_assert!(sol.residuals.passes(R0), "{:?}", sol.residuals);
        // H drifts where the hard bound's kink makes the right-hand side non-smooth (seen:
        // 8.8e-8 on a long saturated arc at integration tolerance 1e-11).
        prop_assert!(sol.residuals.hamiltonian <= 1e-6, "{:?}", sol.residuals);
        prop_assert!(sol.residuals.terminal_control <= 1e-6, "{:?}", sol.residuals);
        prop_assert!(sol.cost.is_finite() && sol.time_s > 0.0);
        // No SPT flight that reaches the carrier is cheaper. Integration and Newton tolerances
        // are 1e-11; a flight that stops at a closest approach m short of zero range saves at
        // most about m / (v_u - v_d cos) of time, bounded here by m / (0.1 v_u).
        let pred = predict(&c.p, &c.s).unwrap();
        for form in [Form::ClosedLoop, Form::OpenLoop] {
            let f = fly_spt(&c.p, &c.s, &pred, form, 0.0, false);
            if f.range_m < 1e-3 * c.p.turn_radius_m {
                let slack = 1e-9 * sol.cost + 10.0 * f.range_m / V_U;
                prop_assert!(sol.cost <= f.cost + slack, "{form:?}: exact {} vs SPT {}", sol.cost, f.cost);
            }
        }
    }

    #[test]
    fn hard_bound_is_never_exceeded(c in case()) {
        let c = Case { p: Params { hard_bound: true, control_weight: c.p.control_weight * 0.1, ..c.p }, ..c };
        let sol = solved(&c);
        prop_assume!(sol.is_some());
        let sol = sol.unwrap();
        for i in 0..=50 {
            let t = sol.time_s * i as f64 / 50.0;
            let (_, u) = sol.state_at(&c.p, &c.s, t);
            prop_assert!(u.abs() <= 1.0 + 1e-12, "exact control {u} at {t}");
        }
        let pred = predict(&c.p, &c.s).unwrap();
        let law = intercept_planner::spt::closed_loop_law(&c.p);
        for i in 0..=50 {
            let t = pred.predicted_time_s * i as f64 / 50.0;
            prop_assert!(pred.layer.control_at(t).abs() <= 1.0 + 1e-12);
            let s = RelativeState { heading_rad: c.s.heading_rad + 0.3 * i as f64, ..c.s };
            prop_assert!(law(t, &s).abs() <= 1.0);
        }
    }

    #[test]
    fn plans_are_invariant_under_rigid_motions_and_mirror(c in case(), rot in -PI..PI, dx in -1e4..1e4f64, dy in -1e4..1e4f64) {
        prop_assume!(solved(&c).is_some());
        // Stay away from the turn-direction tie at a heading error of pi.
        let course = collision_course(c.p.uav_speed_mps, c.p.carrier_speed_mps, c.s.x_m, c.s.y_m).unwrap();
        prop_assume!((intercept_planner::frames::wrap_angle(c.s.heading_rad - course.heading_rad).abs() - PI).abs() > 1e-3);
        for method in [Method::SptClosedLoop, Method::Optimal] {
            let req = |sc| PlanRequest { scenario: sc, method, trajectory_samples: 0, compare_with_optimal: false };
            let base = plan(&req(scenario(&c, 0.0, Vector2::zeros(), false))).unwrap();
            let moved = plan(&req(scenario(&c, rot, Vector2::new(dx, dy), false))).unwrap();
            let mirrored = plan(&req(scenario(&c, 0.0, Vector2::zeros(), true))).unwrap();
            // Rotation changes the inputs in their last bits; the integrators' 1e-11 tolerance is
            // amplified where the closed-loop law saturates or jumps at D = pi (seen: 1.6e-8).
            for other in [&moved, &mirrored] {
                prop_assert!((other.cost - base.cost).abs() <= 1e-7 * base.cost, "{method:?}: {} vs {}", other.cost, base.cost);
                prop_assert!((other.time_to_intercept_s - base.time_to_intercept_s).abs() <= 1e-7 * base.time_to_intercept_s);
            }
            let flipped = match base.diagnostics.turn_direction {
                intercept_planner::spt::TurnDirection::Left => intercept_planner::spt::TurnDirection::Right,
                intercept_planner::spt::TurnDirection::Right => intercept_planner::spt::TurnDirection::Left,
                d => d,
            };
            prop_assert_eq!(mirrored.diagnostics.turn_direction, flipped);
        }
    }
}

proptest! {
    #![proptest_config(config(10))]

    /// Faster UAVs only: with a faster carrier the intercept window is a thin sliver that a
    /// 200-update zero-order-hold loop can slip out of (seen: a miss by 1.04 capture radii at
    /// v_d / v_u = 1.3); that case is open work.
    #[test]
    fn feedback_laws_capture(c in case()) {
        let sol = solved(&c);
        prop_assume!(sol.is_some());
        let sol = sol.unwrap();
        // Guidance at 200 updates over the flight, and fast enough for the turn (a quarter of
        // the turn's time constant R_c / v_u); capture within 1% of the initial range. Flights
        // needing more than 5000 updates (speeds equal to within 0.1%) are not flown here.
        let period = (sol.time_s / 200.0).min(0.25 * c.p.turn_radius_m / V_U);
        prop_assume!(sol.time_s / period <= 5000.0);
        let radius = 0.01 * R0;
        let t_max = 3.0 * sol.time_s;
        let mut opt = OptimalFeedback::new(c.p, radius);
        let r = run(&c.p, &c.s, &mut opt, radius, period, t_max, false);
        prop_assert_eq!(r.end, RunEnd::Captured, "optimal feedback: min range {}", r.min_range_m);
        // No flown path beats the optimum (a cheaper one would mean the planner missed the
        // global optimum).
        // Stopping at the capture radius saves at most radius / |v_u - v_d| (the slowest closing
        // speed of any relative velocity).
        let slack = radius / (V_U - c.p.carrier_speed_mps).abs() + 1e-6 * sol.cost;
        prop_assert!(r.cost >= sol.cost - slack, "{} vs {}", r.cost, sol.cost);
        let pred = predict(&c.p, &c.s).unwrap();
        if pred.layer_ratio >= 20.0 {
            let mut spt = SptClosedLoop { params: c.p, capture_radius_m: radius };
            let r = run(&c.p, &c.s, &mut spt, radius, period, t_max, false);
            prop_assert_eq!(r.end, RunEnd::Captured, "SPT closed loop (layer ratio {}): min range {}", pred.layer_ratio, r.min_range_m);
        }
    }
}

/// Counterexamples the properties found before the multi-start (`optimal::multi_start`): the
/// planner settled on a local optimum.
#[test]
fn known_local_optima() {
    let p = |vd: f64, rc: f64, beta: f64, hard: bool| Params {
        uav_speed_mps: V_U,
        carrier_speed_mps: vd,
        turn_radius_m: rc,
        control_weight: beta,
        hard_bound: hard,
    };
    // The closed-loop SPT flies 107.670 where the planner returns 109.045.
    let c = Case {
        p: p(
            6.947676810036837,
            42.61786396741851,
            5.946382668155373,
            false,
        ),
        s: RelativeState {
            x_m: 827.9243480458706,
            y_m: -560.839793446239,
            heading_rad: 2.684064889895561,
        },
    };
    let sol = solved(&c).unwrap();
    let pred = predict(&c.p, &c.s).unwrap();
    let f = fly_spt(&c.p, &c.s, &pred, Form::ClosedLoop, 0.0, false);
    assert!(sol.cost <= f.cost, "exact {} vs SPT {}", sol.cost, f.cost);
    // A rotation of the world changes the planner's answer (335.44 against 330.50).
    let c = Case {
        p: p(
            14.58481257512332,
            220.01466063460336,
            7.227413508785184,
            true,
        ),
        s: RelativeState {
            x_m: -300.4667400081973,
            y_m: -953.7922929804195,
            heading_rad: 2.7096545892513992,
        },
    };
    let base = plan(&PlanRequest {
        scenario: scenario(&c, 0.0, Vector2::zeros(), false),
        method: Method::Optimal,
        trajectory_samples: 0,
        compare_with_optimal: false,
    })
    .unwrap();
    for rot in [0.5, 1.0, 2.0, -1.0] {
        let moved = plan(&PlanRequest {
            scenario: scenario(&c, rot, Vector2::zeros(), false),
            method: Method::Optimal,
            trajectory_samples: 0,
            compare_with_optimal: false,
        })
        .unwrap();
        assert!(
            (moved.cost - base.cost).abs() <= 1e-7 * base.cost,
            "rotation {rot}: {} vs {}",
            moved.cost,
            base.cost
        );
    }
}

/// Found by `feedback_laws_capture` (layer ratio below 8): the
/// initial solve returns a saturated short turn (t_f 34.8 s, J 267.46) while the re-solve one step
/// later finds a gentle wide turn costing about 140; the feedback follows that one, which
/// intercepts after the 3 t_f horizon taken from the first plan, so the run ends at 821 m. At
/// root a global-optimality failure of the first solve, fixed by the multi-start.
#[test]
fn feedback_at_low_layer_ratio() {
    let c = Case {
        p: Params {
            uav_speed_mps: V_U,
            carrier_speed_mps: 16.0754803425002,
            turn_radius_m: 194.8092713118309,
            control_weight: 9.047098768890823,
            hard_bound: true,
        },
        s: RelativeState {
            x_m: -999.8969909693872,
            y_m: 14.352959637835845,
            heading_rad: -1.4333925110275572,
        },
    };
    let sol = solved(&c).unwrap();
    let period = (sol.time_s / 200.0).min(0.25 * c.p.turn_radius_m / V_U);
    let mut opt = OptimalFeedback::new(c.p, 0.01 * R0);
    let r = run(
        &c.p,
        &c.s,
        &mut opt,
        0.01 * R0,
        period,
        3.0 * sol.time_s,
        false,
    );
    assert_eq!(r.end, RunEnd::Captured, "min range {}", r.min_range_m);
}
