//! The real server on loopback: every RPC and every error path.

mod common;

use common::guidance_setup as setup;
use common::server::TestServer;
use intercept_planner::client;
use intercept_planner::planner::{self, Method, PlanRequest};
use intercept_planner::service::pb::{
    self, guidance_request::Kind, intercept_planner_client::InterceptPlannerClient, GuidanceRequest,
};
use intercept_planner::service::server::ServerConfig;
use intercept_planner::service::Limits;
use std::time::Duration;
use tonic::transport::Channel;

/// Metres in a foot: the paper's case is printed in feet.
const FT: f64 = intercept_planner::examples::METRES_PER_FOOT;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic_types::StatusExt;

fn v(x: f64, y: f64) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x, y })
}

/// The default server configuration with these limits.
fn config_with_limits(limits: Limits) -> ServerConfig {
    ServerConfig {
        limits,
        ..ServerConfig::default()
    }
}

/// The error of a guidance stream whose one message is `kind` (the call must fail).
async fn refused_guidance(c: &mut InterceptPlannerClient<Channel>, kind: Kind) -> tonic::Status {
    c.stream_guidance(tokio_stream::iter([GuidanceRequest { kind: Some(kind) }]))
        .await
        .unwrap_err()
}

/// Every sample a simulation streams, to its end.
async fn simulation_samples(
    c: &mut InterceptPlannerClient<Channel>,
    req: pb::SimulateInterceptRequest,
) -> Vec<Result<pb::SimulationSample, tonic::Status>> {
    c.simulate_intercept(req)
        .await
        .unwrap()
        .into_inner()
        .collect()
        .await
}

/// The paper's case with Table I's speeds swapped, 11 samples, compared with the optimum.
fn paper_request(delta: f64, method: pb::Method) -> pb::PlanInterceptRequest {
    pb::PlanInterceptRequest {
        method: method as i32,
        ..common::paper_request(delta, Method::Auto, 11)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_matches_the_core_library_for_every_method() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    for (m, core_m) in [
        (pb::Method::SptOpenLoop, Method::SptOpenLoop),
        (pb::Method::SptClosedLoop, Method::SptClosedLoop),
        (pb::Method::Optimal, Method::Optimal),
        (pb::Method::Auto, Method::Auto),
    ] {
        let r = c
            .plan_intercept(paper_request(0.08, m))
            .await
            .unwrap()
            .into_inner();
        let core = planner::plan(&PlanRequest {
            scenario: common::paper_scenario(0.08),
            method: core_m,
            trajectory_samples: 11,
            compare_with_optimal: true,
            carrier_turn_rate_radps: 0.0,
            earliest_capture_time_s: None,
        })
        .unwrap();
        assert_eq!(r.cost, core.cost, "{m:?}");
        assert_eq!(r.time_to_intercept_s, core.time_to_intercept_s);
        assert_eq!(r.trajectory.len(), 11);
        assert_eq!(r.trajectory[0].time_s, 0.0);
        assert_eq!(r.trajectory[10].time_s, r.time_to_intercept_s);
        let r0 = (28.666 * FT).hypot(32.569 * FT);
        assert!((r.trajectory[0].range_m - r0).abs() < 1e-12);
        // Every flown or optimal path ends at the carrier (the open loop misses by 2.263 ft).
        let miss = r.trajectory[10].range_m;
        let expected_miss = if m == pb::Method::SptOpenLoop {
            2.263 * FT
        } else {
            0.0
        };
        assert!(
            (miss - expected_miss).abs() < 1e-3 * FT,
            "{m:?}: final range {miss}"
        );
        let d = r.diagnostics.unwrap();
        assert!((d.delta - 0.08).abs() < 1e-12);
        assert_eq!(d.turn_direction, pb::TurnDirection::Left as i32);
        assert!((r.optimal_cost.unwrap() - 1.0291181).abs() < 1e-6);
        assert!(r.optimality_gap.unwrap() >= -1e-9);
    }
    // AUTO returns the exact optimum at every layer ratio, with its certificate, and says why.
    for delta in [0.08, 0.02] {
        let r = c
            .plan_intercept(paper_request(delta, pb::Method::Auto))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.method_used, pb::Method::Optimal as i32);
        assert!(r.method_reason.contains("exact optimum"));
        let o = r.optimal.unwrap();
        assert_eq!(o.solver_kind, pb::SolverKind::Extremal as i32);
        // The string of the first version of the API is still sent.
        #[allow(deprecated)]
        let name = &o.solver;
        assert_eq!(name, "extremal");
        assert_eq!(o.shape, pb::ExtremalShape::MonotoneTurn as i32);
        assert!(o.extremals_found >= 1 && o.boundary_residual <= 1e-6 && o.cost_error <= 1e-6);
        assert!(o.lower_bound_cost <= o.cost && o.lower_bound_gap >= 0.0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn table_one_as_printed_is_failed_precondition_with_error_info() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let mut req = paper_request(0.02, pb::Method::Auto);
    req.uav.as_mut().unwrap().speed_mps = 45.0 * FT;
    req.carrier.as_mut().unwrap().velocity_mps = v(80.0 * FT, 0.0);
    let e = c.plan_intercept(req).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message().contains("faster") && e.message().contains("moving away"),
        "{}",
        e.message()
    );
    let info = e.get_details_error_info().expect("ErrorInfo");
    assert_eq!(info.reason, "INTERCEPT_INFEASIBLE");
    assert_eq!(
        info.metadata.get("cause").map(String::as_str),
        Some("CARRIER_FASTER_MOVING_AWAY")
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_lists_every_field() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let e = c
        .plan_intercept(pb::PlanInterceptRequest::default())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(common::violation_fields(&e), ["uav", "carrier", "limits"]);

    let mut req = paper_request(0.08, pb::Method::Auto);
    req.uav.as_mut().unwrap().speed_mps = -1.0;
    req.carrier.as_mut().unwrap().position_m = v(f64::NAN, 0.0);
    req.control_weight = -2.0;
    req.method = 42;
    req.trajectory_samples = 1_000_000;
    let e = c.plan_intercept(req).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let bad = e.get_details_bad_request().unwrap().field_violations;
    let fields: Vec<&str> = bad.iter().map(|f| f.field.as_str()).collect();
    assert_eq!(
        fields,
        [
            "method",
            "uav.speed_mps",
            "carrier.position_m.x",
            "control_weight",
            "trajectory_samples"
        ]
    );
    assert!(bad.iter().all(|f| !f.description.is_empty()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_passed_deadline_is_deadline_exceeded() {
    let config = config_with_limits(Limits {
        solve_budget: Duration::from_micros(1),
        ..Limits::default()
    });
    let server = TestServer::start(config).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let e = c
        .plan_intercept(paper_request(0.08, pb::Method::Optimal))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(e.message().contains("budget"));
    // The client's own deadline through tonic's client: its own timer may answer first
    // (CANCELLED, from the client); the server's own answer is read in tests/deadline.rs.
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let mut req = tonic::Request::new(paper_request(0.3, pb::Method::Optimal));
    req.set_timeout(Duration::from_micros(50));
    let e = c.plan_intercept(req).await.unwrap_err();
    assert!(
        matches!(e.code(), Code::DeadlineExceeded | Code::Cancelled),
        "{e:?}"
    );
}

/// Plays the vehicle: integrates the world-frame kinematics under each command (RK4 with the
/// command held) and sends the next telemetry, until the server says captured.
async fn fly_guidance(url: &str, law: pb::Law) -> (Vec<pb::GuidanceCommand>, f64) {
    let mut c = client::connect(url).await.unwrap();
    let (tx, mut replies) = common::open_guidance(&mut c, setup(law, true, 2.0), 4).await;
    let (speed, dt) = (15.0, 0.1);
    let (mut x, mut y, mut psi) = (0.0f64, 0.0f64, 2.0f64);
    let (cx0, cy0, cvx) = (400.0, -150.0, 6.0);
    let mut commands = vec![];
    let mut min_range = f64::INFINITY;
    for k in 0..2000 {
        let t = k as f64 * dt;
        let telemetry = common::telemetry(t, [x, y], psi, speed, [cx0 + cvx * t, cy0], [cvx, 0.0]);
        tx.send(GuidanceRequest {
            kind: Some(Kind::Telemetry(telemetry)),
        })
        .await
        .unwrap();
        let cmd = replies.next().await.unwrap().unwrap();
        assert_eq!(cmd.time_s, t);
        min_range = min_range.min(cmd.range_m);
        let phase = cmd.phase;
        let rate = cmd.turn_rate_radps;
        commands.push(cmd);
        if phase == pb::Phase::Captured as i32 {
            break;
        }
        assert_ne!(phase, pb::Phase::Rejected as i32);
        // Kinematics over one period, 10 RK4 steps with the turn rate held.
        let h = dt / 10.0;
        for _ in 0..10 {
            let f = |p: f64| (speed * p.cos(), speed * p.sin());
            let (k1, p1) = (f(psi), psi + 0.5 * h * rate);
            let (k2, p2) = (f(p1), psi + 0.5 * h * rate);
            let (k3, p3) = (f(p2), psi + h * rate);
            let k4 = f(p3);
            x += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            y += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            psi += h * rate;
        }
    }
    (commands, min_range)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn guidance_closed_loop_captures_with_every_feedback_law() {
    let server = TestServer::start(ServerConfig::default()).await;
    for law in [
        pb::Law::SptClosedLoop,
        pb::Law::OptimalFeedback,
        pb::Law::ProportionalNavigation,
    ] {
        let (cmds, min_range) = fly_guidance(&server.url, law).await;
        let last = cmds.last().unwrap();
        assert_eq!(
            last.phase,
            pb::Phase::Captured as i32,
            "{law:?}: min range {min_range}"
        );
        assert!(cmds.iter().all(|c| c.control.abs() <= 1.0), "hard bound");
        assert!(cmds.iter().any(|c| c.phase == pb::Phase::Aligning as i32));
        assert!(cmds.iter().any(|c| c.phase == pb::Phase::OnCourse as i32));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn guidance_rejects_bad_telemetry_without_ending_and_bad_setup_ends() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let setup_msg = setup(pb::Law::SptClosedLoop, false, 1.0);
    let good = |t: f64| common::telemetry(t, [0.0, 0.0], 0.0, 15.0, [500.0, 0.0], [5.0, 0.0]);
    let mut nan = good(2.0);
    nan.uav.as_mut().unwrap().heading_rad = f64::NAN;
    let msgs = vec![
        Kind::Setup(setup_msg),
        Kind::Telemetry(good(1.0)),
        Kind::Telemetry(nan),
        Kind::Telemetry(good(0.5)),
        Kind::Telemetry(pb::Telemetry {
            time_s: 3.0,
            uav: None,
            carrier: None,
            actuation_latency_s: None,
        }),
        Kind::Setup(setup_msg),
        Kind::Telemetry(good(4.0)),
    ];
    let stream = tokio_stream::iter(msgs.into_iter().map(|k| GuidanceRequest { kind: Some(k) }));
    let replies: Vec<_> = c
        .stream_guidance(stream)
        .await
        .unwrap()
        .into_inner()
        .collect()
        .await;
    let replies: Vec<pb::GuidanceCommand> = replies.into_iter().map(Result::unwrap).collect();
    let phases: Vec<i32> = replies.iter().map(|r| r.phase).collect();
    let rej = pb::Phase::Rejected as i32;
    assert_eq!(
        phases,
        [
            pb::Phase::OnCourse as i32,
            rej,
            rej,
            rej,
            rej,
            pb::Phase::OnCourse as i32
        ]
    );
    assert!(replies[1].detail.contains("telemetry.uav.heading_rad"));
    assert!(replies[2].detail.contains("backwards"));
    assert!(replies[3].detail.contains("telemetry.uav: is required"));
    assert!(replies[4].detail.contains("setup"));

    let bad_setup = pb::GuidanceSetup {
        capture_radius_m: 0.0,
        law: 0,
        ..setup_msg
    };
    let e = refused_guidance(&mut c, Kind::Setup(bad_setup)).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(
        common::violation_fields(&e),
        ["setup.law", "setup.capture_radius_m"]
    );
    let e = refused_guidance(&mut c, Kind::Telemetry(good(0.0))).await;
    assert_eq!(e.code(), Code::InvalidArgument);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_navigation_constant_is_checked_and_only_for_proportional_navigation() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let pn = setup(pb::Law::ProportionalNavigation, true, 1.0);
    for (setup, rule) in [
        (
            pb::GuidanceSetup {
                navigation_constant: Some(0.5),
                ..pn
            },
            "must be in [1, 10] (got 0.5)",
        ),
        (
            pb::GuidanceSetup {
                navigation_constant: Some(f64::NAN),
                ..pn
            },
            "must be in [1, 10] (got a non-finite number)",
        ),
        (
            pb::GuidanceSetup {
                navigation_constant: Some(3.0),
                ..setup(pb::Law::SptClosedLoop, true, 1.0)
            },
            "only with LAW_PROPORTIONAL_NAVIGATION",
        ),
    ] {
        let e = refused_guidance(&mut c, Kind::Setup(setup)).await;
        assert_eq!(e.code(), Code::InvalidArgument);
        let v = e.get_details_bad_request().unwrap().field_violations;
        assert_eq!(v.len(), 1, "{v:?}");
        assert_eq!(v[0].field, "setup.navigation_constant");
        assert_eq!(v[0].description, rule);
    }
    // The same in a simulation, its fields named without the prefix.
    let mut sim = common::simulation_request(pb::Model::Kinematic, 2.0, 0.1, false, 0.0);
    sim.navigation_constant = Some(20.0);
    sim.law = pb::Law::ProportionalNavigation as i32;
    let e = c.simulate_intercept(sim).await.unwrap_err();
    let v = e.get_details_bad_request().unwrap().field_violations;
    assert_eq!(v[0].field, "navigation_constant");
    // And a valid N flies.
    sim.navigation_constant = Some(4.0);
    let samples = simulation_samples(&mut c, sim).await;
    let last = samples.last().unwrap().as_ref().unwrap();
    assert_eq!(last.end, pb::SimulationEnd::Captured as i32);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn simulate_streams_to_capture_in_both_models() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    for model in [pb::Model::Kinematic, pb::Model::PointMass] {
        let req = common::simulation_request(model, 2.0, 0.1, false, 0.0);
        let samples = simulation_samples(&mut c, req).await;
        let samples: Vec<pb::SimulationSample> = samples.into_iter().map(Result::unwrap).collect();
        let last = samples.last().unwrap();
        assert_eq!(last.end, pb::SimulationEnd::Captured as i32, "{model:?}");
        assert!(last.range_m <= 2.0 + 1e-9);
        assert!(samples.windows(2).all(|w| w[1].time_s > w[0].time_s));
        if model == pb::Model::PointMass {
            assert!(samples[..samples.len() - 1]
                .iter()
                .all(|s| s.thrust_n > 0.0));
        }
    }
    let e = c
        .simulate_intercept(pb::SimulateInterceptRequest::default())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_reflection_and_metrics() {
    let server = TestServer::start(ServerConfig::default()).await;
    assert!(client::health(&server.url).await.unwrap());
    // Reflection v1 lists the service.
    use tonic_reflection::pb::v1::{
        server_reflection_client::ServerReflectionClient,
        server_reflection_request::MessageRequest, ServerReflectionRequest,
    };
    let mut r = ServerReflectionClient::new(
        client::endpoint(&server.url)
            .unwrap()
            .connect()
            .await
            .unwrap(),
    );
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut replies = r
        .server_reflection_info(tokio_stream::iter([req]))
        .await
        .unwrap()
        .into_inner();
    let reply = replies.next().await.unwrap().unwrap();
    let text = format!("{reply:?}");
    assert!(
        text.contains("intercept.v1.InterceptPlanner") && text.contains("grpc.health.v1.Health"),
        "{text}"
    );
    // Metrics after one plan.
    let mut c = client::connect(&server.url).await.unwrap();
    c.plan_intercept(paper_request(0.02, pb::Method::SptClosedLoop))
        .await
        .unwrap();
    let body = common::metrics_text(server.metrics_addr).await;
    // The gRPC ecosystem's names and labels (go-grpc-prometheus), the spec's code names.
    let labels = "grpc_service=\"intercept.v1.InterceptPlanner\",grpc_method=\"PlanIntercept\"";
    for line in [
        format!("grpc_server_handled_total{{{labels},grpc_code=\"OK\"}} 1"),
        format!("grpc_server_handling_seconds_count{{{labels}}} 1"),
        "intercept_solver_runs_total{method=\"spt_closed_loop\"} 1".to_string(),
    ] {
        assert!(body.contains(&line), "missing {line} in\n{body}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_past_capacity_are_resource_exhausted() {
    let config = config_with_limits(Limits {
        max_streams: 1,
        ..Limits::default()
    });
    let server = TestServer::start(config).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let setup_msg = setup(pb::Law::SptClosedLoop, false, 1.0);
    let (tx, _open) = common::open_guidance(&mut c, setup_msg, 1).await;
    let e = refused_guidance(&mut c, Kind::Setup(setup_msg)).await;
    assert_eq!(e.code(), Code::ResourceExhausted);
    drop(tx);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_ends_streams_and_finishes_unary_calls() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let setup_msg = setup(pb::Law::SptClosedLoop, false, 1.0);
    let (tx, mut replies) = common::open_guidance(&mut c, setup_msg, 1).await;
    // Unary calls in flight when the signal comes still complete.
    let mut c2 = c.clone();
    let inflight = tokio::spawn(async move {
        c2.plan_intercept(paper_request(0.08, pb::Method::Optimal))
            .await
    });
    tokio::time::sleep(Duration::from_millis(1)).await;
    server.signal_shutdown();
    let end = tokio::time::timeout(Duration::from_secs(5), replies.next())
        .await
        .unwrap();
    let status = end.unwrap().unwrap_err();
    assert_eq!(status.code(), Code::Unavailable);
    assert!(inflight.await.unwrap().is_ok());
    drop(tx);
    tokio::time::timeout(Duration::from_secs(15), server.handle)
        .await
        .unwrap()
        .unwrap();
}
