//! The one tower layer every call passes through: it counts and times each call by service,
//! method and final status code, streams to their end, and cancelled calls too (a call whose
//! client went away is counted CANCELLED when its future or body is dropped unfinished); it
//! opens a span per call (`rpc`, with the method, and the code and duration recorded at the
//! end, logged at debug level), entered while the handler and the body run; and it gives the
//! over-size message tonic answers OUT_OF_RANGE the code the gRPC spec has for it,
//! RESOURCE_EXHAUSTED (no handler of this service answers OUT_OF_RANGE).

use super::metrics::Metrics;
use http::{HeaderMap, HeaderValue, Request, Response};
use http_body::{Body, Frame};
use pin_project_lite::pin_project;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{ready, Context, Poll};
use std::time::Instant;
use tonic::Code;

#[derive(Clone)]
pub struct RpcLayer {
    metrics: Arc<Metrics>,
}

impl RpcLayer {
    pub fn new(metrics: Arc<Metrics>) -> Self {
        Self { metrics }
    }
}

impl<S> tower_layer::Layer<S> for RpcLayer {
    type Service = RpcService<S>;

    fn layer(&self, inner: S) -> RpcService<S> {
        RpcService {
            inner,
            metrics: self.metrics.clone(),
        }
    }
}

#[derive(Clone)]
pub struct RpcService<S> {
    inner: S,
    metrics: Arc<Metrics>,
}

/// The service and method labels from the request path `/package.Service/Method`: static
/// strings for this service's, health's and reflection's methods, "other" for anything else (a
/// client cannot make the label set grow).
fn labels_of(path: &str) -> (&'static str, &'static str) {
    let mut parts = path.trim_start_matches('/').splitn(2, '/');
    let service = match parts.next().unwrap_or("") {
        "intercept.v1.InterceptPlanner" => "intercept.v1.InterceptPlanner",
        "grpc.health.v1.Health" => "grpc.health.v1.Health",
        "grpc.reflection.v1.ServerReflection" => "grpc.reflection.v1.ServerReflection",
        "grpc.reflection.v1alpha.ServerReflection" => "grpc.reflection.v1alpha.ServerReflection",
        _ => "other",
    };
    let method = match parts.next().unwrap_or("") {
        "PlanIntercept" => "PlanIntercept",
        "StreamGuidance" => "StreamGuidance",
        "SimulateIntercept" => "SimulateIntercept",
        "PlanFleet" => "PlanFleet",
        "Check" => "Check",
        "Watch" => "Watch",
        "ServerReflectionInfo" => "ServerReflectionInfo",
        _ => "other",
    };
    (service, method)
}

fn code_of(headers: &HeaderMap) -> Option<Code> {
    let v = headers
        .get("grpc-status")?
        .to_str()
        .ok()?
        .parse::<i32>()
        .ok()?;
    Some(Code::from_i32(v))
}

/// Records the call once: at its end, or as CANCELLED if dropped before it.
struct Observation {
    metrics: Arc<Metrics>,
    service: &'static str,
    method: &'static str,
    start: Instant,
    span: tracing::Span,
    done: bool,
}

impl Observation {
    fn finish(&mut self, code: Code) {
        if !self.done {
            self.done = true;
            let elapsed = self.start.elapsed();
            self.metrics
                .observe(self.service, self.method, code, elapsed);
            let code = super::metrics::code_name(code);
            self.span.record("grpc.code", code);
            self.span.record("elapsed_s", elapsed.as_secs_f64());
            tracing::debug!(parent: &self.span, "call ended");
        }
    }
}

impl Drop for Observation {
    fn drop(&mut self) {
        self.finish(Code::Cancelled);
    }
}

impl<S, ReqBody, ResBody> tower_service::Service<Request<ReqBody>> for RpcService<S>
where
    S: tower_service::Service<Request<ReqBody>, Response = Response<ResBody>>,
{
    type Response = Response<ObservedBody<ResBody>>;
    type Error = S::Error;
    type Future = ObservedFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<ReqBody>) -> Self::Future {
        let (service, method) = labels_of(req.uri().path());
        let span = tracing::info_span!(
            "rpc",
            grpc.service = service,
            grpc.method = method,
            grpc.code = tracing::field::Empty,
            elapsed_s = tracing::field::Empty,
        );
        let inner = {
            let _entered = span.enter();
            self.inner.call(req)
        };
        let observation = Observation {
            metrics: self.metrics.clone(),
            service,
            method,
            start: Instant::now(),
            span,
            done: false,
        };
        ObservedFuture {
            inner,
            observation: Some(observation),
        }
    }
}

pin_project! {
    pub struct ObservedFuture<F> {
        #[pin]
        inner: F,
        observation: Option<Observation>,
    }
}

impl<F, B, E> Future for ObservedFuture<F>
where
    F: Future<Output = Result<Response<B>, E>>,
{
    type Output = Result<Response<ObservedBody<B>>, E>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        let out = {
            let _entered = this.observation.as_ref().map(|o| o.span.enter());
            ready!(this.inner.poll(cx))
        };
        let mut observation = this.observation.take().expect("polled after completion");
        Poll::Ready(match out {
            Ok(mut res) => {
                spec_codes(res.headers_mut());
                // A trailers-only answer (every error) ends the call here.
                if let Some(code) = code_of(res.headers()) {
                    observation.finish(code);
                }
                Ok(res.map(|body| ObservedBody {
                    inner: body,
                    observation,
                }))
            }
            Err(e) => {
                observation.finish(Code::Unknown);
                Err(e)
            }
        })
    }
}

/// tonic's code for an over-size message (OUT_OF_RANGE) to the spec's (RESOURCE_EXHAUSTED).
fn spec_codes(headers: &mut HeaderMap) {
    if code_of(headers) == Some(Code::OutOfRange) {
        headers.insert(
            "grpc-status",
            HeaderValue::from(Code::ResourceExhausted as i32),
        );
    }
}

pin_project! {
    pub struct ObservedBody<B> {
        #[pin]
        inner: B,
        observation: Observation,
    }
}

impl<B: Body> Body for ObservedBody<B> {
    type Data = B::Data;
    type Error = B::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        let this = self.project();
        let frame = {
            let _entered = this.observation.span.enter();
            ready!(this.inner.poll_frame(cx))
        };
        match &frame {
            Some(Ok(f)) => {
                if let Some(t) = f.trailers_ref() {
                    this.observation.finish(code_of(t).unwrap_or(Code::Ok));
                }
            }
            Some(Err(_)) => this.observation.finish(Code::Unknown),
            None => this.observation.finish(Code::Ok),
        }
        Poll::Ready(frame)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}
