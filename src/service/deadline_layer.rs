//! The client's deadline, answered by the server: a call whose `grpc-timeout` runs out gets
//! DEADLINE_EXCEEDED, as the gRPC spec has it. tonic's own timer for the header answers
//! CANCELLED and starts when the headers arrive, before a handler can read the deadline (a
//! unary handler runs only once the message has arrived), so this layer, which tonic polls
//! first, starts its own timer at the same moment and `DEADLINE_MARGIN` earlier. However late
//! the task is polled after both have expired, this layer's answer is the one sent.

use http::{HeaderMap, Request, Response};
use pin_project_lite::pin_project;
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::time::{Instant, Sleep};

/// How much earlier than the client's deadline the server answers (and its handlers stop).
pub const DEADLINE_MARGIN: Duration = Duration::from_millis(2);

/// A `grpc-timeout` value: at most 8 digits and a unit (H M S m u n), per the gRPC spec; a
/// malformed one is `None` (the server's budget applies).
pub fn parse_grpc_timeout(v: &str) -> Option<Duration> {
    let (num, unit) = v.split_at(v.len().checked_sub(1)?);
    if num.is_empty() || num.len() > 8 || !num.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: u64 = num.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n * 3600),
        "M" => Duration::from_secs(n * 60),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

pub fn grpc_timeout(headers: &HeaderMap) -> Option<Duration> {
    parse_grpc_timeout(headers.get("grpc-timeout")?.to_str().ok()?)
}

#[derive(Clone, Copy, Default)]
pub struct DeadlineLayer;

impl<S> tower_layer::Layer<S> for DeadlineLayer {
    type Service = DeadlineService<S>;

    fn layer(&self, inner: S) -> DeadlineService<S> {
        DeadlineService { inner }
    }
}

#[derive(Clone)]
pub struct DeadlineService<S> {
    inner: S,
}

impl<S, ReqBody, ResBody> tower_service::Service<Request<ReqBody>> for DeadlineService<S>
where
    S: tower_service::Service<Request<ReqBody>, Response = Response<ResBody>>,
    ResBody: Default,
{
    type Response = Response<ResBody>;
    type Error = S::Error;
    type Future = DeadlineFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<ReqBody>) -> Self::Future {
        let expiry = grpc_timeout(req.headers())
            .map(|t| tokio::time::sleep_until(Instant::now() + t.saturating_sub(DEADLINE_MARGIN)));
        DeadlineFuture {
            inner: self.inner.call(req),
            expiry,
        }
    }
}

pin_project! {
    pub struct DeadlineFuture<F> {
        #[pin]
        inner: F,
        #[pin]
        expiry: Option<Sleep>,
    }
}

impl<F, B, E> Future for DeadlineFuture<F>
where
    F: Future<Output = Result<Response<B>, E>>,
    B: Default,
{
    type Output = Result<Response<B>, E>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        if let ready @ Poll::Ready(_) = this.inner.poll(cx) {
            return ready;
        }
        let Some(mut expiry) = this.expiry.as_pin_mut() else {
            return Poll::Pending;
        };
        // The clock, not only the timer: a late poll answers even before the timer driver runs.
        if expiry.deadline() <= Instant::now() || expiry.as_mut().poll(cx).is_ready() {
            // Dropping the handler's future stops its solve (the pool's stop flag).
            return Poll::Ready(Ok(tonic::Status::deadline_exceeded(
                "the client's deadline (grpc-timeout) passed",
            )
            .into_http()));
        }
        Poll::Pending
    }
}
