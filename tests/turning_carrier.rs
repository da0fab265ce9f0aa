//! Carriers that turn (issue 10, item 3): a plan and the feedback laws aim at the carrier on its
//! arc. Checked against the test's own integration of the turning carrier, and flown closed
//! loop in the simulator.

mod common;
mod transcription;

use common::server::TestServer;
use intercept_planner::client;
use intercept_planner::frames::{chord_intercept_time, CarrierState, StandIn, UavState};
use intercept_planner::guidance::LawKind;
use intercept_planner::planner::{self, Method, PlanRequest};
use intercept_planner::problem::Scenario;
use intercept_planner::service::pb::{self, guidance_request::Kind, GuidanceRequest};
use intercept_planner::service::server::ServerConfig;
use intercept_planner::simulation::scenario::{
    Model, Simulation, SimulationEnd, SimulationRequest,
};
use nalgebra::{Rotation2, Vector2};
use tokio_stream::StreamExt;
use tonic::Code;
use tonic_types::StatusExt;
use transcription::{refined, FixedTimeProblem};

/// The turning carrier `t_s` on, by trapezoids of its rotating velocity (40,000 of them: error
/// ~ t^3 omega^2 v / (12 n^2), below 1e-6 m for the cases here), not by `CarrierState::on_arc`.
fn carrier_at(c: &CarrierState, turn_rate: f64, t_s: f64) -> Vector2<f64> {
    let n = 40_000;
    let h = t_s / n as f64;
    let vel = |tau: f64| Rotation2::new(turn_rate * tau) * c.velocity_mps;
    (0..n).fold(c.position_m, |p, k| {
        p + 0.5 * h * (vel(k as f64 * h) + vel((k + 1) as f64 * h))
    })
}

fn scenario(bearing: f64, heading: f64, carrier_mps: [f64; 2], hard: bool) -> Scenario {
    Scenario {
        uav: UavState {
            position_m: Vector2::zeros(),
            heading_rad: heading,
            speed_mps: 20.0,
        },
        carrier: CarrierState {
            position_m: 800.0 * Vector2::new(bearing.cos(), bearing.sin()),
            velocity_mps: Vector2::new(carrier_mps[0], carrier_mps[1]),
        },
        min_turn_radius_m: 40.0,
        control_weight: 1.0,
        hard_control_bound: hard,
        capture_radius_m: 0.0,
    }
}

/// A closed-loop flight of `law` from `sc` at 100 Hz (kinematic model, capture within 1 m)
/// against the carrier turning at `turn_rate`.
fn flight(sc: &Scenario, law: LawKind, turn_rate: f64) -> SimulationRequest {
    SimulationRequest {
        uav: sc.uav,
        carrier: sc.carrier,
        setup: intercept_planner::guidance::session::SessionSetup {
            min_turn_radius_m: sc.min_turn_radius_m,
            control_weight: sc.control_weight,
            hard_control_bound: sc.hard_control_bound,
            law,
            capture_radius_m: 1.0,
            navigation_constant: None,
            telemetry: Default::default(),
        },
        model: Model::Kinematic,
        sample_period_s: 0.01,
        max_duration_s: 0.0,
        carrier_turn_rate_radps: turn_rate,
    }
}

const CASES: [(f64, f64, [f64; 2], bool, f64); 5] = [
    (0.3, 2.0, [8.0, 3.0], true, 0.05),
    (-1.2, -2.5, [-6.0, 4.0], false, -0.05),
    (2.8, 0.0, [10.0, 0.0], true, 0.03),
    (1.5, 1.5, [0.0, -12.0], false, -0.02),
    (-2.0, 3.0, [5.0, 5.0], true, 0.052),
];

/// The stand-in a turning plan was made against, as its warning says.
fn stand_in_of(plan: &planner::Plan) -> StandIn {
    if plan.warnings.iter().any(|w| w.contains("arc's tangent")) {
        StandIn::EndTangent
    } else {
        StandIn::Chord
    }
}

/// The cost of the plan against the chord at its own root (the chord's secant from the straight
/// carrier's time `straight_s`, as plans settled it before the tangent); none where it does not
/// settle.
fn chord_root_cost(sc: &Scenario, turn_rate: f64, straight_s: f64) -> Option<f64> {
    let mut cost = None;
    chord_intercept_time(
        |t| {
            let p = planner::plan(&PlanRequest {
                scenario: Scenario {
                    carrier: sc.carrier.chord(turn_rate, t),
                    ..*sc
                },
                method: Method::Auto,
                trajectory_samples: 0,
                compare_with_optimal: false,
                carrier_turn_rate_radps: 0.0,
                earliest_capture_time_s: None,
            })
            .ok()?;
            cost = Some(p.cost);
            Some(p.time_to_intercept_s)
        },
        straight_s,
    )?;
    // The secant's last call is at the root it returns.
    cost
}

/// The least cost of being where the turning carrier is `t_s` from now, then (the capture
/// time held fixed), by the direct transcription (`tests/transcription`: it shares no code with
/// the planner), started from the control `start` (uniform samples over the flight, stretched
/// to `t_s`). With its error bar: `J_2N` and `|J_2N - J_N|` under the hard bound, else the
/// order-4 extrapolation with the same bar (the transcription module's convergence notes).
fn held_at_arc(
    sc: &Scenario,
    turn_rate: f64,
    t_s: f64,
    start: &[f64],
) -> Option<(f64, f64, Vec<f64>)> {
    let to = carrier_at(&sc.carrier, turn_rate, t_s) - sc.uav.position_m;
    let fp = FixedTimeProblem {
        x0_m: to.x,
        y0_m: to.y,
        theta0_rad: sc.uav.heading_rad,
        uav_speed_mps: sc.uav.speed_mps,
        carrier_speed_mps: 0.0,
        turn_radius_m: sc.min_turn_radius_m,
        control_weight: sc.control_weight,
        hard_bound: sc.hard_control_bound,
        capture_time_s: t_s,
    };
    let (fine, extrapolated, bar) = refined(&fp, start, 100)?;
    let cost = if sc.hard_control_bound {
        fine.cost
    } else {
        extrapolated
    };
    Some((cost, bar, fine.controls))
}

/// The turning problem's optimum is the least over capture times `T` of `held_at_arc(T)`: a
/// plan's time must be where that is least, and its cost the least there. Against the
/// transcription at the plan's time and 0.5% either side: the plan's cost is the held optimum
/// at its time (within the transcription's error bar and 1e-9 of rounding), and no neighbour is
/// cheaper (the same allowance) or it is out of reach (beyond a straight flight: a near-straight
/// optimum is within 0.5% of its shortest time). The chord's own root, settled as plans once were, costs more
/// wherever the carrier turns much in the time to go: the case the tangent's end condition
/// exists for, and what makes this a test that can fail.
#[test]
fn a_plan_against_a_turning_carrier_is_the_least_cost_over_capture_times() {
    let mut cases: Vec<(Scenario, f64)> = CASES
        .iter()
        .map(|&(bearing, heading, v, hard, w)| (scenario(bearing, heading, v, hard), w))
        .collect();
    // Turning faster: a radian or more in the time to go.
    for (bearing, heading, v, hard, w) in [
        (0.3, 2.0, [8.0, 3.0], false, 0.03),
        (2.8, 0.0, [10.0, 0.0], true, 0.05),
    ] {
        cases.push((scenario(bearing, heading, v, hard), w));
    }
    let mut chord_above = 0.0f64;
    let mut failures = vec![];
    for (sc, w) in cases {
        let req = |carrier: CarrierState, turn_rate: f64| PlanRequest {
            scenario: Scenario { carrier, ..sc },
            method: Method::Auto,
            trajectory_samples: 4001,
            compare_with_optimal: false,
            carrier_turn_rate_radps: turn_rate,
            earliest_capture_time_s: None,
        };
        let plan = planner::plan(&req(sc.carrier, w)).unwrap();
        assert_eq!(
            stand_in_of(&plan),
            StandIn::EndTangent,
            "{w}: {:?}",
            plan.warnings
        );
        let (t, j) = (plan.time_to_intercept_s, plan.cost);
        let start: Vec<f64> = plan.trajectory.iter().map(|s| s.control).collect();
        let rounding = 1e-9 * j;
        let Some((at_t, bar, there)) = held_at_arc(&sc, w, t, &start) else {
            failures.push(format!(
                "{w}: the transcription did not converge at {t} s (the plan's)"
            ));
            continue;
        };
        if (j - at_t).abs() > bar + rounding {
            failures.push(format!(
                "{w}: plan {j} at {t} s, held optimum there {at_t} (bar {bar})"
            ));
        }
        for dt in [-0.005 * t, 0.005 * t] {
            match held_at_arc(&sc, w, t + dt, &there) {
                Some((near, near_bar, _)) if near < at_t - bar - near_bar - rounding => failures
                    .push(format!(
                        "{w}: at {} s the held optimum {near} is below the plan's {at_t} at {t} s",
                        t + dt
                    )),
                Some(_) => {}
                // Where the arc is then lies beyond a straight flight: no path, none cheaper.
                None if (carrier_at(&sc.carrier, w, t + dt) - sc.uav.position_m).norm()
                    > sc.uav.speed_mps * (t + dt) => {}
                None => failures.push(format!(
                    "{w}: the transcription did not converge at {} s",
                    t + dt
                )),
            }
        }
        // The chord's root from the straight carrier's time, and its plan's cost.
        let straight = planner::plan(&req(sc.carrier, 0.0))
            .unwrap()
            .time_to_intercept_s;
        if let Some(c) = chord_root_cost(&sc, w, straight) {
            if c < j - rounding {
                failures.push(format!(
                    "{w}: the chord's root costs {c} below the plan's {j}"
                ));
            }
            chord_above = chord_above.max((c - j) / j);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    println!("the chord's roots: at most {chord_above:.3e} above the plan's cost");
    assert!(
        chord_above > 1e-3,
        "the chord's roots are at most {chord_above} above"
    );
}

/// A carrier faster than the UAV that a straight one would escape, turning: it comes round its
/// circle (radius 150 m here, 300 m away), and the plan meets it there at the earliest chord's
/// intercept, checked against the test's own integration of the arc. Before, the plan answered
/// "no intercept" from the straight carrier's feasibility.
#[test]
fn a_carrier_that_would_escape_on_a_line_is_met_on_its_circle() {
    let mut sc = scenario(0.0, 0.0, [15.0, 0.0], true);
    sc.uav.speed_mps = 10.0;
    sc.carrier.position_m = Vector2::new(300.0, 0.0);
    let req = |turn_rate| PlanRequest {
        scenario: sc,
        method: Method::Auto,
        trajectory_samples: 50,
        compare_with_optimal: false,
        carrier_turn_rate_radps: turn_rate,
        earliest_capture_time_s: None,
    };
    assert!(matches!(
        planner::plan(&req(0.0)),
        Err(planner::PlanError::NoIntercept(_))
    ));
    for w in [0.1, -0.1, 0.03] {
        let plan = planner::plan(&req(w)).unwrap_or_else(|e| panic!("{w}: {e}"));
        let t = plan.time_to_intercept_s;
        let end = plan.trajectory.last().unwrap();
        let miss = (end.uav_position_m - carrier_at(&sc.carrier, w, t)).norm();
        assert!(miss < 1e-6 * 300.0, "{w}: {miss} m at {t} s");
        // The earliest: no stand-in of an earlier time (the plan's own kind) on a fine grid has
        // its intercept by then (the UAV cannot be where the arc is at that time along the
        // stand-in's optimum).
        let stand_in = stand_in_of(&plan);
        let mut earlier = 0.05 * t;
        while earlier < 0.999 * t {
            let mut r = req(0.0);
            r.scenario.carrier = sc.carrier.stand_in(stand_in, w, earlier);
            if let Ok(p) = planner::plan(&r) {
                assert!(
                    p.time_to_intercept_s > earlier,
                    "{w}: a root at {earlier} < {t}"
                );
            }
            earlier += 0.02 * t;
        }
        // The optimal law, whose first step settles its time to go as the plan does, flies
        // there closed loop (100 Hz) and captures within 1 m, near the planned time (the
        // capture radius and two periods).
        let run = flight(&sc, LawKind::OptimalFeedback, w);
        let samples: Vec<_> = Simulation::new(&run).unwrap().collect();
        let (first, last) = (&samples[0], samples.last().unwrap());
        assert_eq!(
            last.end,
            Some(SimulationEnd::Captured),
            "{w}: {}",
            last.range_m
        );
        assert!(
            (first.command.time_to_go_s - t).abs() < 1e-6 * t,
            "{w}: first time to go {} vs the plan's {t}",
            first.command.time_to_go_s
        );
        assert!(
            (last.time_s - t).abs() < 1.0 / sc.uav.speed_mps + 0.02 + 0.01 * t,
            "{w}: flown {} s, planned {t} s",
            last.time_s
        );
    }
}

#[test]
fn a_plan_meets_the_carrier_on_its_arc() {
    for (bearing, heading, v, hard, w) in CASES {
        let sc = scenario(bearing, heading, v, hard);
        let req = |turn_rate| PlanRequest {
            scenario: sc,
            method: Method::Auto,
            trajectory_samples: 50,
            compare_with_optimal: false,
            carrier_turn_rate_radps: turn_rate,
            earliest_capture_time_s: None,
        };
        let plan = planner::plan(&req(w)).unwrap();
        let t = plan.time_to_intercept_s;
        let end = plan.trajectory.last().unwrap();
        assert_eq!(end.time_s, t);
        let truth = carrier_at(&sc.carrier, w, t);
        // The flight check's miss is below 1e-9 of the range and the fixed point settles the
        // time to 1e-10 of itself (the carrier moves 1e-10 t v_d then): 1e-6 of the range
        // bounds both with room, and is far below what the turn moves the carrier.
        let miss = (end.uav_position_m - truth).norm();
        assert!(miss < 1e-6 * 800.0, "{bearing} {w}: {miss} m");
        assert!((end.carrier_position_m - truth).norm() < 1e-6);
        assert!(
            plan.warnings.iter().any(|s| s.contains("carrier turning")),
            "{:?}",
            plan.warnings
        );
        // The tangent line misses the turning carrier by metres: not a test that cannot fail.
        let tangent = planner::plan(&req(0.0)).unwrap();
        let t0 = tangent.time_to_intercept_s;
        let off = (tangent.trajectory.last().unwrap().uav_position_m
            - carrier_at(&sc.carrier, w, t0))
        .norm();
        assert!(off > 1.0, "{bearing} {w}: {off} m");
    }
}

#[test]
fn the_feedback_laws_capture_a_turning_carrier_when_they_predicted() {
    // Flown closed loop at 100 Hz (kinematic model) against a carrier turning up to 3 deg/s:
    // every law captures, and the optimal law's first time to go (the chord's, settled as the
    // plan settles it) is the flown capture time to within what the capture radius takes off
    // it (1 m at a closing speed of at least v_u - v_d) and two periods.
    for (bearing, heading, v, hard, w) in CASES {
        let sc = scenario(bearing, heading, v, hard);
        for law in [
            LawKind::OptimalFeedback,
            LawKind::SptClosedLoop,
            LawKind::ProportionalNavigation,
        ] {
            let req = flight(&sc, law, w);
            let samples: Vec<_> = Simulation::new(&req).unwrap().collect();
            let last = samples.last().unwrap();
            assert_eq!(
                last.end,
                Some(SimulationEnd::Captured),
                "{law:?} {bearing} {w}: range {}",
                last.range_m
            );
            // The carrier flew its arc.
            let truth = carrier_at(&sc.carrier, w, last.time_s);
            assert!((last.carrier.position_m - truth).norm() < 1e-6);
            if law == LawKind::OptimalFeedback {
                let predicted = samples[0].command.time_to_go_s;
                let closing_mps = sc.uav.speed_mps - sc.carrier.speed_mps();
                assert!(
                    (predicted - last.time_s).abs() < 1.0 / closing_mps + 0.02,
                    "{bearing} {w}: predicted {predicted} s, flown {} s",
                    last.time_s
                );
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_plans_and_guides_against_a_turning_carrier() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let turning = |w: f64| pb::CarrierState {
        position_m: Some(pb::Vec2 { x: 700.0, y: 300.0 }),
        velocity_mps: Some(pb::Vec2 { x: 8.0, y: 3.0 }),
        turn_rate_radps: Some(w),
    };
    let req = |w| pb::PlanInterceptRequest {
        uav: Some(pb::UavState {
            position_m: Some(pb::Vec2 { x: 0.0, y: 0.0 }),
            heading_rad: 2.0,
            speed_mps: 20.0,
        }),
        carrier: Some(turning(w)),
        limits: Some(pb::UavLimits {
            min_turn_radius_m: 40.0,
        }),
        // The guidance setup's (`common::guidance_setup` under the hard bound).
        control_weight: 2.0,
        hard_control_bound: true,
        ..Default::default()
    };
    let plan = c.plan_intercept(req(0.05)).await.unwrap().into_inner();
    assert!(plan.warnings.iter().any(|w| w.contains("carrier turning")));
    let straight = c.plan_intercept(req(0.0)).await.unwrap().into_inner();
    assert!((plan.time_to_intercept_s - straight.time_to_intercept_s).abs() > 0.01);
    // A simulation flies the carrier on its arc and says so in every sample.
    let mut sim = common::simulation_request(pb::Model::Kinematic, 2.0, 0.05, false, 0.0);
    sim.carrier.as_mut().unwrap().turn_rate_radps = Some(0.05);
    let samples: Vec<_> = c
        .simulate_intercept(sim)
        .await
        .unwrap()
        .into_inner()
        .collect::<Vec<_>>()
        .await;
    let last = samples.last().unwrap().as_ref().unwrap();
    assert_eq!(last.end, pb::SimulationEnd::Captured as i32);
    assert_eq!(last.carrier.as_ref().unwrap().turn_rate_radps, Some(0.05));
    let e = c.plan_intercept(req(2.0)).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let v = e.get_details_bad_request().unwrap().field_violations;
    assert_eq!(v[0].field, "carrier.turn_rate_radps");
    // In guidance, a turn rate outside its domain is a rejection naming the field.
    let msgs = [
        GuidanceRequest {
            kind: Some(Kind::Setup(common::guidance_setup(
                pb::Law::OptimalFeedback,
                true,
                1.0,
            ))),
        },
        GuidanceRequest {
            kind: Some(Kind::Telemetry(pb::Telemetry {
                carrier: Some(turning(0.05)),
                ..common::telemetry(0.0, [0.0, 0.0], 2.0, 20.0, [0.0, 0.0], [0.0, 0.0])
            })),
        },
        GuidanceRequest {
            kind: Some(Kind::Telemetry(pb::Telemetry {
                carrier: Some(turning(-3.0)),
                ..common::telemetry(0.1, [0.0, 0.0], 2.0, 20.0, [0.0, 0.0], [0.0, 0.0])
            })),
        },
    ];
    let replies: Vec<_> = c
        .stream_guidance(tokio_stream::iter(msgs))
        .await
        .unwrap()
        .into_inner()
        .collect::<Vec<_>>()
        .await;
    let first = replies[0].as_ref().unwrap();
    // The law's time to go is the turning carrier's, as the plan's.
    assert!(
        (first.time_to_go_s - plan.time_to_intercept_s).abs() < 1e-6 * plan.time_to_intercept_s,
        "{} vs {}",
        first.time_to_go_s,
        plan.time_to_intercept_s
    );
    let second = replies[1].as_ref().unwrap();
    assert_eq!(second.phase, pb::Phase::Rejected as i32);
    assert!(
        second.detail.contains("telemetry.carrier.turn_rate_radps"),
        "{second:?}"
    );
}

/// The turning carrier `t_s` on by Simpson's rule over 20,000 intervals of its rotating velocity
/// (error ~ t h^4 omega^4 v / 180: below 1e-8 m for an hour at 10 deg/s), for flights longer
/// than `carrier_at` resolves.
fn carrier_at_simpson(c: &CarrierState, turn_rate: f64, t_s: f64) -> Vector2<f64> {
    let n = 20_000;
    let h = t_s / n as f64;
    let vel = |tau: f64| Rotation2::new(turn_rate * tau) * c.velocity_mps;
    let sum = (0..=n).fold(Vector2::zeros(), |acc, k| {
        let weight = if k == 0 || k == n {
            1.0
        } else if k % 2 == 1 {
            4.0
        } else {
            2.0
        };
        acc + weight * vel(k as f64 * h)
    });
    c.position_m + sum * (h / 3.0)
}

/// Over the property domain (`examples::domain_case` in the world frame, the Monte Carlo's
/// scenarios) with a turn rate drawn up to 3 deg/s either way, and up to 10 deg/s in every fifth
/// case: every plan ends where the arc is at its time (to 1e-6 of the range and 1e-6 m: the
/// flight check's 1e-9 and the root's 1e-10 of the time, with room), and costs no more than the
/// chord's own root where that settles. Every tenth case with `beta > 0` is also held to the
/// transcription at its time (the cost, within the error bar and 1e-9). Failures to plan are
/// listed, and must stay rare (1%: none in CI's 200 since the extremals across a jump of the
/// stand-in's optimum are followed, `a_root_across_a_jump_of_the_stand_in_s_optimum_is_found_on_its_extremal`).
#[test]
fn turning_plans_over_the_domain_meet_the_arc_and_cost_no_more_than_the_chord() {
    use intercept_planner::examples::SplitMix64;
    use intercept_planner::simulation::monte_carlo::world_scenario;
    let n: u64 = std::env::var("INTERCEPT_DOMAIN_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
        / 10;
    let (mut planned, mut failed, mut held, mut failures) = (0, vec![], 0, vec![]);
    for seed in 0..n {
        let sc = Scenario {
            capture_radius_m: 0.0,
            ..world_scenario(seed)
        };
        let mut r = SplitMix64::new(seed ^ 0x7C4);
        let max_deg_s = if seed % 5 == 0 { 10.0 } else { 3.0 };
        let w = r.within(-max_deg_s, max_deg_s).to_radians();
        let req = |carrier: CarrierState, turn_rate: f64, samples: u32| PlanRequest {
            scenario: Scenario { carrier, ..sc },
            method: Method::Auto,
            trajectory_samples: samples,
            compare_with_optimal: false,
            carrier_turn_rate_radps: turn_rate,
            earliest_capture_time_s: None,
        };
        let check = seed % 10 == 0 && sc.control_weight > 0.0;
        let plan = match planner::plan(&req(sc.carrier, w, if check { 4001 } else { 2 })) {
            Ok(p) => p,
            Err(planner::PlanError::NoIntercept(_)) => continue,
            Err(e) => {
                failed.push(format!("{seed} ({w} rad/s): {e}"));
                continue;
            }
        };
        planned += 1;
        let t = plan.time_to_intercept_s;
        let range = (sc.carrier.position_m - sc.uav.position_m).norm();
        let end = plan.trajectory.last().unwrap();
        let miss = (end.uav_position_m - carrier_at_simpson(&sc.carrier, w, t)).norm();
        if miss > 1e-6 * range.max(1.0) {
            failures.push(format!(
                "{seed}: the plan ends {miss} m from the arc at {t} s"
            ));
        }
        let j = plan.cost;
        let rounding = 1e-9 * j;
        if let Ok(straight) = planner::plan(&req(sc.carrier, 0.0, 0)) {
            if let Some(c) = chord_root_cost(&sc, w, straight.time_to_intercept_s) {
                if c < j - rounding {
                    failures.push(format!("{seed}: the chord's root costs {c}, the plan {j}"));
                }
            }
        }
        if check && stand_in_of(&plan) == StandIn::EndTangent {
            let start: Vec<f64> = plan.trajectory.iter().map(|s| s.control).collect();
            if let Some((at_t, bar, _)) = held_at_arc(&sc, w, t, &start) {
                held += 1;
                if (j - at_t).abs() > bar + rounding {
                    failures.push(format!(
                        "{seed}: plan {j} at {t} s, held optimum there {at_t} (bar {bar})"
                    ));
                }
            }
        }
    }
    println!(
        "turning plans over the domain: {planned} planned, {held} held to the transcription; failed: {failed:?}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(failed.len() * 100 <= planned, "{failed:?}");
}

/// Where the stand-in's optimum jumps between extremals across the root (two of nearly equal
/// cost trade places as `T` moves, so `g(T) = time - T` of the optimum has no zero), the plan
/// follows the extremals on both sides of the jump in `T` to their own roots (`planner`'s
/// `turning`). Before, these answered "did not settle": Monte Carlo case 190 under the goal's
/// condition (seed 1, the carrier turning at -2.7 deg/s; `g` of the optimum +30 s at 98 s and
/// -57 s at 114 s) and case 80 under the full one (seed 1, 6.0 deg/s). Each plan ends on the arc
/// (the test's own integration of it) and costs what the transcription finds with the capture
/// time held at the plan's (within its error bar); and no capture time on a grid over
/// `[0.3 T, 2 T]` is cheaper by the transcription started from the plan's control or from a
/// straight flight (each a local optimum, an upper bound on the held optimum there: a cheaper
/// one would prove the plan not the optimum). Case 80's grid has its least cost at the plan's
/// time; for 190 (a 501 m turn radius under the hard bound) the transcription finds no path to
/// the arc before the plan's time.
#[test]
fn a_root_across_a_jump_of_the_stand_in_s_optimum_is_found_on_its_extremal() {
    use intercept_planner::simulation::monte_carlo::{draw_condition, world_scenario, Conditions};
    for (case, conditions) in [(190, Conditions::GOAL), (80, Conditions::FULL)] {
        let w = draw_condition(&conditions, case, 1).turn_rate_radps;
        let sc = Scenario {
            capture_radius_m: 0.0,
            ..world_scenario(case)
        };
        let plan = planner::plan(&PlanRequest {
            scenario: sc,
            method: Method::Auto,
            trajectory_samples: 4001,
            compare_with_optimal: false,
            carrier_turn_rate_radps: w,
            earliest_capture_time_s: None,
        })
        .unwrap_or_else(|e| panic!("case {case}: {e}"));
        let (t, j) = (plan.time_to_intercept_s, plan.cost);
        let range = (sc.carrier.position_m - sc.uav.position_m).norm();
        let end = plan.trajectory.last().unwrap();
        let miss = (end.uav_position_m - carrier_at_simpson(&sc.carrier, w, t)).norm();
        assert!(miss <= 1e-6 * range, "case {case}: {miss} m from the arc");
        let start: Vec<f64> = plan.trajectory.iter().map(|s| s.control).collect();
        let (at_t, bar, _) = held_at_arc(&sc, w, t, &start).expect("converges at the plan's time");
        let rounding = 1e-9 * j;
        println!(
            "case {case}: plan {j} at {t} s ({:?}); held there {at_t} (bar {bar})",
            plan.warnings.last()
        );
        assert!(
            (j - at_t).abs() <= bar + rounding,
            "case {case}: plan {j}, held {at_t}"
        );
        let straight = vec![0.0; start.len()];
        for k in 0..=17 {
            let tk = t * (0.3 + 0.1 * k as f64);
            let held = [&start, &straight]
                .into_iter()
                .filter_map(|s| held_at_arc(&sc, w, tk, s))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let reach = (carrier_at(&sc.carrier, w, tk) - sc.uav.position_m).norm()
                / (sc.uav.speed_mps * tk);
            println!(
                "  T {tk:.3}: {:?} (range over straight flight {reach:.3})",
                held.as_ref().map(|h| h.0)
            );
            if let Some((held, held_bar, _)) = held {
                assert!(
                    held >= j - bar - held_bar - rounding,
                    "case {case}: at {tk} s the held optimum {held} is below the plan's {j} at {t} s"
                );
            }
        }
    }
}
