//! OTLP export end to end: `serve --otlp-endpoint` sends each call's span (method, code, time)
//! to a collector, here a stand-in on loopback, and the last batch when it shuts down.

mod common;

use intercept_planner::client;
use intercept_planner::planner::Method;
use intercept_planner::service::pb;
use opentelemetry_proto::tonic::collector::trace::v1::trace_service_server::{
    TraceService, TraceServiceServer,
};
use opentelemetry_proto::tonic::collector::trace::v1::{
    ExportTraceServiceRequest, ExportTraceServiceResponse,
};
use opentelemetry_proto::tonic::common::v1::{any_value::Value, KeyValue};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::Code;

/// Keeps every export it receives.
#[derive(Clone, Default)]
struct Collector(Arc<Mutex<Vec<ExportTraceServiceRequest>>>);

#[tonic::async_trait]
impl TraceService for Collector {
    async fn export(
        &self,
        req: tonic::Request<ExportTraceServiceRequest>,
    ) -> Result<tonic::Response<ExportTraceServiceResponse>, tonic::Status> {
        self.0.lock().unwrap().push(req.into_inner());
        Ok(tonic::Response::new(ExportTraceServiceResponse {
            partial_success: None,
        }))
    }
}

struct KillOnDrop(Option<std::process::Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn attribute<'a>(attrs: &'a [KeyValue], key: &str) -> Option<&'a Value> {
    attrs
        .iter()
        .find(|a| a.key == key)?
        .value
        .as_ref()?
        .value
        .as_ref()
}

fn text(v: Option<&Value>) -> Option<&str> {
    match v? {
        Value::StringValue(s) => Some(s),
        _ => None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_exports_each_calls_span_to_the_collector() {
    let collector = Collector::default();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let collector_addr = listener.local_addr().unwrap();
    tokio::spawn(
        tonic::transport::Server::builder()
            .add_service(TraceServiceServer::new(collector.clone()))
            .serve_with_incoming(TcpListenerStream::new(listener)),
    );

    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("http://127.0.0.1:{port}");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_intercept-planner"))
        .args([
            "serve",
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--no-metrics",
        ])
        .args(["--otlp-endpoint", &format!("http://{collector_addr}")])
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Killed if the test fails before its SIGTERM.
    let mut child = KillOnDrop(Some(child));
    let mut c = None;
    for _ in 0..100 {
        if let Ok(ok) = client::connect(&url).await {
            c = Some(ok);
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let mut c = c.expect("the server started");

    // Two plans answered and one refused.
    for _ in 0..2 {
        c.plan_intercept(common::paper_request(0.08, Method::Auto, 0))
            .await
            .unwrap();
    }
    let refused = c
        .plan_intercept(pb::PlanInterceptRequest::default())
        .await
        .unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument);
    drop(c);

    // SIGTERM: the server drains, then sends the spans still batched (the batch's own delay
    // is 5 s: these are sent at shutdown).
    let mut child = child.0.take().unwrap();
    let term = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let status = tokio::task::spawn_blocking(move || child.wait())
        .await
        .unwrap()
        .unwrap();
    assert!(status.success(), "{status}");

    let exports = collector.0.lock().unwrap();
    let mut plans = vec![];
    for rs in exports.iter().flat_map(|e| &e.resource_spans) {
        let resource = rs.resource.as_ref().expect("a resource");
        assert_eq!(
            text(attribute(&resource.attributes, "service.name")),
            Some("intercept-planner")
        );
        for span in rs.scope_spans.iter().flat_map(|s| &s.spans) {
            if span.name != "rpc" {
                continue;
            }
            let a = &span.attributes;
            assert_eq!(
                text(attribute(a, "grpc.service")),
                Some("intercept.v1.InterceptPlanner")
            );
            if text(attribute(a, "grpc.method")) == Some("PlanIntercept") {
                assert!(span.end_time_unix_nano >= span.start_time_unix_nano);
                let elapsed_s = match attribute(a, "elapsed_s") {
                    Some(Value::DoubleValue(s)) => *s,
                    other => panic!("elapsed_s: {other:?}"),
                };
                assert!((0.0..10.0).contains(&elapsed_s), "{elapsed_s}");
                plans.push(text(attribute(a, "grpc.code")).unwrap_or("").to_string());
            }
        }
    }
    plans.sort();
    assert_eq!(
        plans,
        ["INVALID_ARGUMENT", "OK", "OK"],
        "the PlanIntercept spans' codes"
    );
}
