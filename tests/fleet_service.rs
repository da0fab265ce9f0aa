//! PlanFleet and PlanIntercept's earliest capture time on a real server on loopback.

mod common;

use common::server::TestServer;
use intercept_planner::client;
use intercept_planner::examples::random_fleet;
use intercept_planner::fleet::{self, Objective, ValidFleet};
use intercept_planner::planner::{Method, PlanRequest};
use intercept_planner::service::convert::plan_request_pb;
use intercept_planner::service::fleet::fleet_request_pb;
use intercept_planner::service::server::ServerConfig;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_fleet_answers_what_the_core_decides() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    for objective in [Objective::SumOfCosts, Objective::LatestCapture] {
        let req = random_fleet(21, 9, 3, objective);
        let r = c
            .plan_fleet(fleet_request_pb(&req))
            .await
            .unwrap()
            .into_inner();
        let core = fleet::plan_fleet(&ValidFleet::new(req.clone()).unwrap(), 2);
        // The same stages on the same numbers: the same schedule, to the bit.
        assert_eq!(r.landings.len(), core.landings.len());
        for (got, want) in r.landings.iter().zip(&core.landings) {
            assert_eq!(got.uav_id, req.uavs[want.uav].id);
            assert_eq!(got.carrier_id, req.carriers[want.carrier].id);
            assert_eq!(got.slot, want.slot);
            assert_eq!(got.capture_time_s, want.plan.time_s);
            assert_eq!(got.cost, want.plan.cost);
            let plan = got.plan.as_ref().unwrap();
            assert_eq!(plan.held_capture_time_s, want.plan.held_capture_time_s);
            assert!(plan.boundary_residual <= 1e-6);
        }
        assert_eq!(r.objective_value, core.objective_value);
        assert_eq!(r.lower_bound, core.lower_bound);
        assert_eq!(r.unassigned.len(), core.unassigned.len());
        assert_eq!(r.landings.len() + r.unassigned.len(), 9);
        assert!(r
            .unassigned
            .iter()
            .all(|u| !u.code.is_empty() && !u.reason.is_empty()));
        assert!(r.pairs_planned == core.pairs_planned as u32 && r.pairs_planned <= 27);
        assert!(r.planning_s > 0.0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_fleet_names_every_field() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let mut req = fleet_request_pb(&random_fleet(5, 3, 2, Objective::SumOfCosts));
    req.uavs[1].id = req.uavs[0].id.clone();
    req.uavs[2].state = None;
    req.carriers[0].landing_slots = 0;
    req.carriers[1].state.as_mut().unwrap().turn_rate_radps = Some(0.1);
    req.objective = 9;
    let e = c.plan_fleet(req).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let fields = common::violation_fields(&e);
    for f in [
        "uavs[1].id",
        "uavs[2].state",
        "carriers[0].landing_slots",
        "carriers[1].state.turn_rate_radps",
        "objective",
    ] {
        assert!(fields.iter().any(|g| g == f), "{f} not in {fields:?}");
    }
    let e = c
        .plan_fleet(intercept_planner::service::pb::PlanFleetRequest::default())
        .await
        .unwrap_err();
    assert_eq!(common::violation_fields(&e), ["uavs", "carriers"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_intercept_holds_an_earliest_capture_time() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let req = |method, t| {
        plan_request_pb(&PlanRequest {
            scenario: common::paper_scenario(0.08),
            method,
            trajectory_samples: 5,
            compare_with_optimal: false,
            carrier_turn_rate_radps: 0.0,
            earliest_capture_time_s: Some(t),
        })
    };
    let free = c
        .plan_intercept(req(Method::Auto, 0.0))
        .await
        .unwrap()
        .into_inner();
    let later = 1.5 * free.time_to_intercept_s;
    let held = c
        .plan_intercept(req(Method::Auto, later))
        .await
        .unwrap()
        .into_inner();
    let o = held.optimal.as_ref().unwrap();
    assert_eq!(o.held_capture_time_s, Some(later));
    assert!((held.time_to_intercept_s - later).abs() < 1e-9 * later);
    assert!(held.cost > free.cost && o.delay_cost_rate > 0.0);
    assert!(o.boundary_residual <= 1e-6);
    // The last sample is at the carrier, at the held time.
    let end = held.trajectory.last().unwrap();
    assert!(end.range_m < 1e-6 * held.trajectory[0].range_m);
    assert!(free.optimal.unwrap().held_capture_time_s.is_none());
    // The SPT cannot hold a time.
    let e = c
        .plan_intercept(req(Method::SptClosedLoop, later))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(common::violation_fields(&e), ["earliest_capture_time_s"]);
}
