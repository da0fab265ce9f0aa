//! Scenario builders shared by the integration tests.
#![allow(dead_code)]

use intercept_planner::frames::{CarrierState, RelativeState, UavState};
use intercept_planner::problem::{Params, Scenario};
use nalgebra::Vector2;

/// The paper's geometry with the two speeds of Table I swapped (feet, seconds), beta = 3.5.
pub fn paper(delta: f64) -> (Params, RelativeState) {
    let s = RelativeState {
        x_m: 28.666,
        y_m: 32.569,
        heading_rad: 0.0,
    };
    let p = Params {
        uav_speed_mps: 80.0,
        carrier_speed_mps: 45.0,
        turn_radius_m: delta * s.range_m(),
        control_weight: 3.5,
        hard_bound: false,
    };
    (p, s)
}

pub fn paper_scenario(delta: f64) -> Scenario {
    let r0 = 28.666f64.hypot(32.569);
    Scenario {
        uav: UavState {
            position_m: Vector2::zeros(),
            heading_rad: 0.0,
            speed_mps: 80.0,
        },
        carrier: CarrierState {
            position_m: Vector2::new(28.666, 32.569),
            velocity_mps: Vector2::new(45.0, 0.0),
        },
        min_turn_radius_m: delta * r0,
        control_weight: 3.5,
        hard_control_bound: false,
        capture_radius_m: 0.0,
    }
}

pub mod server {
    use intercept_planner::service::server::{serve, Running, ServerConfig};
    use std::net::SocketAddr;
    use tokio::sync::oneshot;

    pub struct TestServer {
        pub addr: SocketAddr,
        pub metrics_addr: SocketAddr,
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
            let (stop, stopped) = oneshot::channel::<()>();
            let (ready_tx, ready_rx) = oneshot::channel::<Running>();
            let handle = tokio::spawn(async move {
                serve(
                    listener,
                    Some(metrics),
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
