//! Prometheus metrics (`prometheus-client`, OpenMetrics text) under the names and labels the
//! gRPC ecosystem uses (go-grpc-prometheus): `grpc_server_handled_total` by `grpc_service`,
//! `grpc_method` and `grpc_code` (the spec's code names), `grpc_server_handling_seconds` by
//! service and method; and the service's own: plans by the method that ran, open streams,
//! guidance commands sent. Served as text on a plain HTTP port.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

/// Latency buckets, seconds: from a microsecond plan's call (~0.1 ms) to a long simulation.
const BUCKETS_S: [f64; 14] = [
    1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 1e-2, 2.5e-2, 5e-2, 0.1, 0.25, 0.5, 1.0, 5.0,
];

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct CallLabels {
    grpc_service: &'static str,
    grpc_method: &'static str,
    grpc_code: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct MethodLabels {
    grpc_service: &'static str,
    grpc_method: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct SolverLabels {
    method: &'static str,
}

fn latency_histogram() -> Histogram {
    Histogram::new(BUCKETS_S)
}

pub struct Metrics {
    registry: Registry,
    handled: Family<CallLabels, Counter>,
    handling_s: Family<MethodLabels, Histogram, fn() -> Histogram>,
    solver_runs: Family<SolverLabels, Counter>,
    /// Open StreamGuidance and SimulateIntercept streams (also the stream limit's count).
    pub active_streams: Gauge,
    pub guidance_commands: Counter,
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::default();
        let handled = Family::<CallLabels, Counter>::default();
        let handling_s = Family::new_with_constructor(latency_histogram as fn() -> Histogram);
        let solver_runs = Family::<SolverLabels, Counter>::default();
        let active_streams = Gauge::default();
        let guidance_commands = Counter::default();
        registry.register(
            "grpc_server_handled",
            "RPCs completed on the server, by final status code (cancelled ones included)",
            handled.clone(),
        );
        registry.register(
            "grpc_server_handling_seconds",
            "Time from a call's start to its end (a stream's end for streams)",
            handling_s.clone(),
        );
        registry.register(
            "intercept_solver_runs",
            "Plans by the method that ran",
            solver_runs.clone(),
        );
        registry.register(
            "intercept_active_streams",
            "Open StreamGuidance and SimulateIntercept streams",
            active_streams.clone(),
        );
        registry.register(
            "intercept_guidance_commands",
            "Guidance commands sent",
            guidance_commands.clone(),
        );
        Self {
            registry,
            handled,
            handling_s,
            solver_runs,
            active_streams,
            guidance_commands,
        }
    }
}

impl Metrics {
    /// One finished call (`rpc_layer`).
    pub fn observe(
        &self,
        service: &'static str,
        method: &'static str,
        code: tonic::Code,
        elapsed: Duration,
    ) {
        self.handled
            .get_or_create(&CallLabels {
                grpc_service: service,
                grpc_method: method,
                grpc_code: code_name(code),
            })
            .inc();
        self.handling_s
            .get_or_create(&MethodLabels {
                grpc_service: service,
                grpc_method: method,
            })
            .observe(elapsed.as_secs_f64());
    }

    pub fn solver_method(&self, name: &'static str) {
        self.solver_runs
            .get_or_create(&SolverLabels { method: name })
            .inc();
    }

    pub fn render(&self) -> String {
        let mut out = String::new();
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("writing to a String does not fail");
        out
    }
}

/// The gRPC spec's name of a status code (`OK`, `CANCELLED`, `RESOURCE_EXHAUSTED`, ...).
pub fn code_name(code: tonic::Code) -> &'static str {
    use tonic::Code::*;
    match code {
        Ok => "OK",
        Cancelled => "CANCELLED",
        Unknown => "UNKNOWN",
        InvalidArgument => "INVALID_ARGUMENT",
        DeadlineExceeded => "DEADLINE_EXCEEDED",
        NotFound => "NOT_FOUND",
        AlreadyExists => "ALREADY_EXISTS",
        PermissionDenied => "PERMISSION_DENIED",
        ResourceExhausted => "RESOURCE_EXHAUSTED",
        FailedPrecondition => "FAILED_PRECONDITION",
        Aborted => "ABORTED",
        OutOfRange => "OUT_OF_RANGE",
        Unimplemented => "UNIMPLEMENTED",
        Internal => "INTERNAL",
        Unavailable => "UNAVAILABLE",
        DataLoss => "DATA_LOSS",
        Unauthenticated => "UNAUTHENTICATED",
    }
}

/// Serves `GET /metrics` (any path answers the same) over HTTP/1.1, one response per connection.
pub async fn serve(listener: TcpListener, metrics: std::sync::Arc<Metrics>) {
    loop {
        let Ok((mut sock, _)) = listener.accept().await else {
            continue;
        };
        let m = metrics.clone();
        tokio::spawn(async move {
            let mut buf = [0u8; 2048];
            let mut seen = Vec::new();
            // Read the request head (bounded), then answer.
            while !seen.windows(4).any(|w| w == b"\r\n\r\n") && seen.len() < 16 * 1024 {
                match tokio::time::timeout(Duration::from_secs(5), sock.read(&mut buf)).await {
                    Ok(Ok(n)) if n > 0 => seen.extend_from_slice(&buf[..n]),
                    _ => return,
                }
            }
            let body = m.render();
            let head = format!(
                "HTTP/1.1 200 OK\r\nContent-Type: application/openmetrics-text; version=1.0.0; charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                body.len()
            );
            let _ = sock.write_all(head.as_bytes()).await;
            let _ = sock.write_all(body.as_bytes()).await;
            let _ = sock.shutdown().await;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventional_names_labels_and_units() {
        let m = Metrics::default();
        m.observe(
            "intercept.v1.InterceptPlanner",
            "PlanIntercept",
            tonic::Code::Ok,
            Duration::from_micros(300),
        );
        m.solver_method("extremal");
        m.active_streams.inc();
        let text = m.render();
        for line in [
            "grpc_server_handled_total{grpc_service=\"intercept.v1.InterceptPlanner\",grpc_method=\"PlanIntercept\",grpc_code=\"OK\"} 1",
            "grpc_server_handling_seconds_bucket{le=\"0.0005\",grpc_service=\"intercept.v1.InterceptPlanner\",grpc_method=\"PlanIntercept\"} 1",
            "grpc_server_handling_seconds_bucket{le=\"0.00025\",grpc_service=\"intercept.v1.InterceptPlanner\",grpc_method=\"PlanIntercept\"} 0",
            "intercept_solver_runs_total{method=\"extremal\"} 1",
            "intercept_active_streams 1",
            "intercept_guidance_commands_total 0",
        ] {
            assert!(text.contains(line), "missing {line} in\n{text}");
        }
        assert!(text.ends_with("# EOF\n"));
    }
}
