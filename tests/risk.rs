//! A plan's capture probability against a sampled estimate, its latest abort flown, and the
//! assessment's inputs checked by field over the server (issue 10, item 5).

mod common;

use common::server::TestServer;
use intercept_planner::client;
use intercept_planner::examples::Draws;
use intercept_planner::frames::{CarrierState, UavState};
use intercept_planner::planner::{self, Method, Plan, PlanRequest, ValidPlanRequest};
use intercept_planner::problem::Scenario;
use intercept_planner::risk::{self, RiskRequest};
use intercept_planner::service::pb;
use nalgebra::{Matrix4, Vector2, Vector4};
use tonic::Code;
use tonic_types::StatusExt;

fn request(turn_rate: f64, capture_radius_m: f64) -> PlanRequest {
    PlanRequest {
        scenario: Scenario {
            uav: UavState {
                position_m: Vector2::zeros(),
                heading_rad: 2.0,
                speed_mps: 20.0,
            },
            carrier: CarrierState {
                position_m: Vector2::new(700.0, 300.0),
                velocity_mps: Vector2::new(8.0, 3.0),
            },
            min_turn_radius_m: 40.0,
            control_weight: 1.0,
            hard_control_bound: true,
            capture_radius_m,
        },
        method: Method::Auto,
        trajectory_samples: 2001,
        compare_with_optimal: false,
        carrier_turn_rate_radps: turn_rate,
        earliest_capture_time_s: None,
    }
}

/// The carrier from `start` (`x, y, vx, vy`) at `t_s`, by the rotation of its velocity in
/// closed form, written out here (the arc's integral: `(sin wt, 1 - cos wt) / w` terms).
fn carrier_at(start: &Vector4<f64>, turn_rate: f64, t_s: f64) -> Vector2<f64> {
    let (p, v) = (
        Vector2::new(start[0], start[1]),
        Vector2::new(start[2], start[3]),
    );
    if turn_rate == 0.0 {
        return p + v * t_s;
    }
    let (s, c) = (turn_rate * t_s).sin_cos();
    let jv = Vector2::new(-v.y, v.x);
    p + (s * v + (1.0 - c) * jv) / turn_rate
}

/// The closest the plan's UAV (its samples joined by straight segments, and straight on along
/// its last heading for 10 s past the end) comes to a carrier from `start`.
fn closest_approach_m(plan: &Plan, start: &Vector4<f64>, turn_rate: f64, speed_mps: f64) -> f64 {
    let tr = &plan.trajectory;
    let last = tr.last().unwrap();
    let ahead = Vector2::new(last.uav_heading_rad.cos(), last.uav_heading_rad.sin()) * speed_mps;
    let mut points: Vec<(f64, Vector2<f64>)> =
        tr.iter().map(|s| (s.time_s, s.uav_position_m)).collect();
    for k in 1..=200 {
        let dt = 0.05 * k as f64;
        points.push((last.time_s + dt, last.uav_position_m + ahead * dt));
    }
    // Within each interval both move nearly linearly: the relative segment's closest point,
    // with the carrier's arc split the same way (its curvature over 0.05 s is a few mm).
    points
        .windows(2)
        .map(|w| {
            let (t0, u0) = w[0];
            let (t1, u1) = w[1];
            let r0 = carrier_at(start, turn_rate, t0) - u0;
            let r1 = carrier_at(start, turn_rate, t1) - u1;
            let d = r1 - r0;
            let f = if d.norm_squared() > 0.0 {
                (-r0.dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (r0 + f * d).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_capture_probability_matches_a_sampled_estimate() {
    // Flying the plan open loop against 20,000 carriers drawn from the covariance, the share
    // that pass within the capture radius is the probability to within 4 binomial standard
    // deviations (sqrt(p (1 - p) / n) <= 0.0036) plus 0.01 for the linearisation (the relative
    // motion's curvature over the few metres of the encounter, and the encounter's shift in
    // time as the carrier's start moves it).
    let cov = Matrix4::from_diagonal(&Vector4::new(4.0, 2.25, 0.01, 0.0225));
    let cov = {
        // And a position-velocity correlation, as a filter reports.
        let mut c = cov;
        c[(0, 2)] = 0.1;
        c[(2, 0)] = 0.1;
        c
    };
    for turn_rate in [0.0, 0.03] {
        let req = request(turn_rate, 3.0);
        let valid = ValidPlanRequest::new(req).unwrap();
        let r = RiskRequest {
            carrier_covariance: Some(cov),
            abort_clearance_m: None,
        };
        let assessed = risk::assess(&valid, &r).unwrap();
        let p = assessed.capture_probability.unwrap();
        assert!(assessed.miss_sigma_m.unwrap() > 0.0);
        let plan = planner::plan(&req).unwrap();
        let l = cov.cholesky().unwrap().l();
        let c0 = req.scenario.carrier;
        let mean = Vector4::new(
            c0.position_m.x,
            c0.position_m.y,
            c0.velocity_mps.x,
            c0.velocity_mps.y,
        );
        let mut normal = Draws(7 + turn_rate.to_bits());
        let n = 20_000;
        let hits = (0..n)
            .filter(|_| {
                let z = Vector4::new(
                    normal.normal(),
                    normal.normal(),
                    normal.normal(),
                    normal.normal(),
                );
                let start = mean + l * z;
                closest_approach_m(&plan, &start, turn_rate, 20.0) <= 3.0
            })
            .count();
        let sampled = hits as f64 / n as f64;
        let sd = (p * (1.0 - p) / n as f64).sqrt();
        eprintln!(
            "turn rate {turn_rate}: linearised {p}, sampled {sampled}, sigma {:?}",
            assessed.miss_sigma_m
        );
        assert!(
            (p - sampled).abs() < 4.0 * sd + 0.01,
            "turn rate {turn_rate}: linearised {p}, sampled {sampled}"
        );
        // Not a probability that cannot be wrong: a wide uncertainty lowers it a lot.
        let wide = RiskRequest {
            carrier_covariance: Some(cov * 25.0),
            abort_clearance_m: None,
        };
        let q = risk::assess(&valid, &wide)
            .unwrap()
            .capture_probability
            .unwrap();
        eprintln!("wide: {q}");
        assert!(q < 0.6 * p, "{q} vs {p}");
    }
}

#[test]
fn the_latest_abort_is_flyable_and_a_later_one_is_not() {
    // Flown here by RK4 (turn at the bound, then straight): from the reported time some abort
    // keeps the clearance; 2 s later none of 36 turn angles either way does.
    let clearance = 30.0;
    let req = request(0.0, 1.0);
    let valid = ValidPlanRequest::new(req).unwrap();
    let r = RiskRequest {
        carrier_covariance: None,
        abort_clearance_m: Some(clearance),
    };
    let t_abort = risk::assess(&valid, &r)
        .unwrap()
        .latest_abort_time_s
        .unwrap();
    let plan = planner::plan(&req).unwrap();
    eprintln!("abort {t_abort} of {}", plan.time_to_intercept_s);
    assert!(t_abort > 0.0 && t_abort < plan.time_to_intercept_s);
    let state_at = |t: f64| {
        let tr = &plan.trajectory;
        let k = tr.iter().position(|s| s.time_s >= t).unwrap();
        (tr[k].time_s, tr[k].uav_position_m, tr[k].uav_heading_rad)
    };
    let c0 = req.scenario.carrier;
    let start = Vector4::new(
        c0.position_m.x,
        c0.position_m.y,
        c0.velocity_mps.x,
        c0.velocity_mps.y,
    );
    let (v, omega) = (20.0, 20.0 / 40.0);
    let safe = |t0: f64, p0: Vector2<f64>, h0: f64, sense: f64, turn: f64| {
        let (mut p, mut h) = (p0, h0);
        let dt = 0.01;
        let turn_s = turn / omega;
        let f = |h: f64| Vector2::new(h.cos(), h.sin()) * v;
        for i in 0..20_000 {
            let t = i as f64 * dt;
            if (carrier_at(&start, 0.0, t0 + t) - p).norm() < clearance {
                return false;
            }
            let rate = if t < turn_s { sense * omega } else { 0.0 };
            // RK4 on (p, h) with a constant rate over the step.
            let k1 = (f(h), rate);
            let k2 = (f(h + 0.5 * dt * k1.1), rate);
            let k3 = (f(h + 0.5 * dt * k2.1), rate);
            let k4 = (f(h + dt * k3.1), rate);
            p += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            h += dt * rate;
        }
        true
    };
    let (t0, p0, h0) = state_at(t_abort);
    let angles = |n: usize| (1..=n).map(move |k| std::f64::consts::PI * k as f64 / n as f64);
    assert!(
        [1.0, -1.0]
            .iter()
            .any(|&s| angles(6).any(|a| safe(t0, p0, h0, s, a))),
        "the reported abort at {t_abort} s is not flyable"
    );
    let (t1, p1, h1) = state_at(t_abort + 2.0);
    assert!(
        ![1.0, -1.0]
            .iter()
            .any(|&s| angles(36).any(|a| safe(t1, p1, h1, s, a))),
        "an abort 2 s after the reported {t_abort} s still keeps the clearance"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_assessment_is_answered_and_its_inputs_checked_by_field() {
    let server = TestServer::start(Default::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let base = intercept_planner::service::convert::plan_request_pb(&request(0.0, 3.0));
    let mut cov = vec![0.0; 16];
    for (i, v) in [4.0, 2.25, 0.01, 0.0225].into_iter().enumerate() {
        cov[5 * i] = v;
    }
    let ok = c
        .plan_intercept(pb::PlanInterceptRequest {
            carrier_uncertainty: Some(pb::CarrierUncertainty {
                covariance: cov.clone(),
            }),
            abort_clearance_m: Some(30.0),
            ..base.clone()
        })
        .await
        .unwrap()
        .into_inner();
    let p = ok.capture_probability.unwrap();
    assert!(p > 0.0 && p <= 1.0, "{p}");
    assert!(ok.latest_abort_time_s.unwrap() > 0.0);
    // Without the asks, no answers.
    let plain = c.plan_intercept(base.clone()).await.unwrap().into_inner();
    assert!(plain.capture_probability.is_none() && plain.latest_abort_time_s.is_none());
    let mut asymmetric = cov.clone();
    asymmetric[1] = 1.0;
    let mut negative = cov.clone();
    negative[0] = -1.0;
    for (uncertainty, clearance, radius, fields) in [
        (
            Some(vec![1.0; 15]),
            None,
            3.0,
            vec!["carrier_uncertainty.covariance"],
        ),
        (
            Some(asymmetric),
            None,
            3.0,
            vec!["carrier_uncertainty.covariance"],
        ),
        (
            Some(negative),
            None,
            3.0,
            vec!["carrier_uncertainty.covariance"],
        ),
        (
            Some(cov.clone()),
            Some(0.0),
            0.0,
            vec!["capture_radius_m", "abort_clearance_m"],
        ),
    ] {
        let e = c
            .plan_intercept(pb::PlanInterceptRequest {
                carrier_uncertainty: uncertainty
                    .map(|covariance| pb::CarrierUncertainty { covariance }),
                abort_clearance_m: clearance,
                capture_radius_m: radius,
                ..base.clone()
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        let got: Vec<String> = e
            .get_details_bad_request()
            .unwrap()
            .field_violations
            .into_iter()
            .map(|v| v.field)
            .collect();
        assert_eq!(got, fields);
    }
}
