//! A small client library over intercept.v1, used by the CLI and the tests.

use crate::service::pb::intercept_planner_client::InterceptPlannerClient;
use tonic::transport::{Channel, Endpoint};
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

pub type Error = Box<dyn std::error::Error + Send + Sync>;

/// A channel with windows large enough for many small guidance messages on one connection.
pub fn endpoint(url: &str) -> Result<Endpoint, Error> {
    Ok(Endpoint::from_shared(url.to_string())?
        .initial_connection_window_size(Some(16 << 20))
        .initial_stream_window_size(Some(1 << 20))
        .tcp_nodelay(true))
}

pub async fn connect(url: &str) -> Result<InterceptPlannerClient<Channel>, Error> {
    Ok(InterceptPlannerClient::new(endpoint(url)?.connect().await?))
}

/// Whether the server's overall health is SERVING.
pub async fn health(url: &str) -> Result<bool, Error> {
    let mut h = HealthClient::new(endpoint(url)?.connect().await?);
    let r = h
        .check(HealthCheckRequest {
            service: String::new(),
        })
        .await?;
    Ok(r.into_inner().status == ServingStatus::Serving as i32)
}
