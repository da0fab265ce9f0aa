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
    })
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
