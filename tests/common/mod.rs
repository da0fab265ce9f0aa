//! Scenario builders shared by the integration tests.
#![allow(dead_code, unused_imports)]

pub use intercept_planner::examples::{paper_relative as paper, paper_scenario};
use intercept_planner::planner::{Method, PlanRequest};
use intercept_planner::service::{convert::plan_request_pb, pb};

/// The paper's case as a request, with trajectory samples and the exact comparison.
pub fn paper_request(delta: f64, method: Method, samples: u32) -> pb::PlanInterceptRequest {
    plan_request_pb(&PlanRequest {
        scenario: paper_scenario(delta),
        method,
        trajectory_samples: samples,
        compare_with_optimal: true,
        carrier_turn_rate_radps: 0.0,
        earliest_capture_time_s: None,
    })
}

/// A guidance setup with a 40 m turn radius; `beta` 2 under the hard bound, 1 without.
pub fn guidance_setup(law: pb::Law, hard: bool, capture_radius_m: f64) -> pb::GuidanceSetup {
    pb::GuidanceSetup {
        limits: Some(pb::UavLimits {
            min_turn_radius_m: 40.0,
        }),
        control_weight: if hard { 2.0 } else { 1.0 },
        hard_control_bound: hard,
        law: law as i32,
        capture_radius_m,
        ..Default::default()
    }
}

/// A closed-loop flight from 400 m off a slow carrier (the SPT closed-loop law, hard bound).
pub fn simulation_request(
    model: pb::Model,
    capture_radius_m: f64,
    sample_period_s: f64,
    realtime: bool,
    max_duration_s: f64,
) -> pb::SimulateInterceptRequest {
    let v = |x, y| Some(pb::Vec2 { x, y });
    pb::SimulateInterceptRequest {
        uav: Some(pb::UavState {
            position_m: v(0.0, 0.0),
            heading_rad: 1.0,
            speed_mps: 15.0,
        }),
        carrier: Some(pb::CarrierState {
            position_m: v(400.0, 50.0),
            velocity_mps: v(6.0, 0.0),
            turn_rate_radps: None,
        }),
        limits: Some(pb::UavLimits {
            min_turn_radius_m: 40.0,
        }),
        control_weight: 2.0,
        hard_control_bound: true,
        law: pb::Law::SptClosedLoop as i32,
        capture_radius_m,
        model: model as i32,
        sample_period_s,
        realtime,
        max_duration_s,
        navigation_constant: None,
    }
}

/// Telemetry: the UAV at `uav_m` heading `heading_rad` at `speed_mps`, the carrier at
/// `carrier_m` moving at `carrier_mps` (world frame).
pub fn telemetry(
    time_s: f64,
    uav_m: [f64; 2],
    heading_rad: f64,
    speed_mps: f64,
    carrier_m: [f64; 2],
    carrier_mps: [f64; 2],
) -> pb::Telemetry {
    let v = |[x, y]: [f64; 2]| Some(pb::Vec2 { x, y });
    pb::Telemetry {
        time_s,
        uav: Some(pb::UavState {
            position_m: v(uav_m),
            heading_rad,
            speed_mps,
        }),
        carrier: Some(pb::CarrierState {
            position_m: v(carrier_m),
            velocity_mps: v(carrier_mps),
            turn_rate_radps: None,
        }),
        actuation_latency_s: None,
    }
}

/// Sends `setup_msg` on a channel of `capacity` and opens a guidance stream on it: the sender
/// for the telemetry to come and the server's replies.
pub async fn open_guidance(
    c: &mut pb::intercept_planner_client::InterceptPlannerClient<tonic::transport::Channel>,
    setup_msg: pb::GuidanceSetup,
    capacity: usize,
) -> (
    tokio::sync::mpsc::Sender<pb::GuidanceRequest>,
    tonic::Streaming<pb::GuidanceCommand>,
) {
    let (tx, rx) = tokio::sync::mpsc::channel(capacity);
    tx.send(pb::GuidanceRequest {
        kind: Some(pb::guidance_request::Kind::Setup(setup_msg)),
    })
    .await
    .unwrap();
    let replies = c
        .stream_guidance(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    (tx, replies)
}

/// The fields an INVALID_ARGUMENT's google.rpc.BadRequest names, in order (none without one).
pub fn violation_fields(e: &tonic::Status) -> Vec<String> {
    use tonic_types::StatusExt;
    e.get_details_bad_request()
        .map(|b| b.field_violations.into_iter().map(|f| f.field).collect())
        .unwrap_or_default()
}

/// The metrics page's text.
pub async fn metrics_text(addr: std::net::SocketAddr) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).await.unwrap();
    out
}

pub mod server {
    use intercept_planner::service::server::{serve, Listeners, Running, ServerConfig};
    use std::net::SocketAddr;
    use tokio::sync::oneshot;

    pub struct TestServer {
        pub addr: SocketAddr,
        pub metrics_addr: SocketAddr,
        /// The plaintext port with grpc.health.v1 alone.
        pub health_url: String,
        pub url: String,
        stop: Option<oneshot::Sender<()>>,
        pub handle: tokio::task::JoinHandle<()>,
    }

    impl TestServer {
        /// Starts the real server on 127.0.0.1:0 with metrics on another free port.
        pub async fn start(config: ServerConfig) -> Self {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let metrics = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let metrics_addr = metrics.local_addr().unwrap();
            let health = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let health_addr = health.local_addr().unwrap();
            let (stop, stopped) = oneshot::channel::<()>();
            let (ready_tx, ready_rx) = oneshot::channel::<Running>();
            let handle = tokio::spawn(async move {
                serve(
                    Listeners {
                        grpc: listener,
                        metrics: Some(metrics),
                        health: Some(health),
                    },
                    config,
                    async {
                        let _ = stopped.await;
                    },
                    Some(ready_tx),
                )
                .await
                .unwrap();
            });
            let running = ready_rx.await.unwrap();
            let addr = running.addr;
            Self {
                addr,
                metrics_addr,
                health_url: format!("http://{health_addr}"),
                url: format!("http://{addr}"),
                stop: Some(stop),
                handle,
            }
        }

        /// Sends the shutdown signal (as SIGTERM would).
        pub fn signal_shutdown(&mut self) {
            if let Some(s) = self.stop.take() {
                let _ = s.send(());
            }
        }
    }
}
