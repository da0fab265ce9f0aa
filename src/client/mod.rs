//! A small client library over intercept.v1, used by the CLI and the tests: plans spread over
//! several replicas (tonic's balanced channel; a call that finds its replica gone is retried by
//! tower's retry), and a guidance session that moves to another replica when the one it uses
//! goes away. Guidance depends only on the setup and the latest telemetry, so the new replica
//! resumes from the next message.

use crate::service::pb::{
    self, guidance_request::Kind, intercept_planner_client::InterceptPlannerClient, GuidanceRequest,
};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Status, Streaming};
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

pub type Error = Box<dyn std::error::Error + Send + Sync>;

/// A channel with windows large enough for many small guidance messages on one connection.
pub fn endpoint(url: &str) -> Result<Endpoint, Error> {
    Ok(Endpoint::from_shared(url.to_string())?
        .initial_connection_window_size(Some(16 << 20))
        .initial_stream_window_size(Some(1 << 20))
        .tcp_nodelay(true)
        .connect_timeout(Duration::from_millis(500)))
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

/// Whether a status means "this replica is gone or going": worth trying another one. By code:
/// UNAVAILABLE (refused, reset, draining, or a balancer's 502/503/504), and UNKNOWN or
/// CANCELLED for a connection cut mid-call (h2's resets carry no gRPC status); and INTERNAL
/// made here from a transport error (it has a source: a balancer's stream reset when the
/// replica behind it died mid-reply), never a server's INTERNAL (from its trailers, no source:
/// a solver that did not converge, which another replica would not solve either).
pub fn is_replica_failure(s: &Status) -> bool {
    use std::error::Error as _;
    matches!(
        s.code(),
        Code::Unavailable | Code::Unknown | Code::Cancelled
    ) || (s.code() == Code::Internal && s.source().is_some())
}

/// Attempts of an idempotent unary call: at least this many, and one more than there are
/// replicas, even over one address (behind a balancer one address is many replicas).
pub const MIN_ATTEMPTS: usize = 3;
/// The pause before the k-th retry is k times this (a balancer needs a moment to see a replica
/// go).
const RETRY_BACKOFF: Duration = Duration::from_millis(20);

/// tower's retry policy for idempotent calls: a replica failure (`is_replica_failure`) is
/// retried, `RETRY_BACKOFF` x k later, until `attempts` calls have been made.
#[derive(Clone, Copy)]
struct RetryReplicaFailures {
    attempts_left: usize,
    retries: u32,
}

impl<Req: Clone, Res> tower::retry::Policy<Req, Res, Status> for RetryReplicaFailures {
    type Future = tokio::time::Sleep;

    fn retry(&mut self, _req: &mut Req, result: &mut Result<Res, Status>) -> Option<Self::Future> {
        match result {
            Err(s) if is_replica_failure(s) && self.attempts_left > 1 => {
                self.attempts_left -= 1;
                self.retries += 1;
                Some(tokio::time::sleep(RETRY_BACKOFF * self.retries))
            }
            _ => None,
        }
    }

    fn clone_request(&mut self, req: &Req) -> Option<Req> {
        Some(req.clone())
    }
}

/// Several replicas: unary calls over tonic's balanced channel (tower's power-of-two-choices
/// balancer over all of them) with tower's retry, and one channel per replica for the streams
/// that must stay on one (a guidance session).
#[derive(Clone)]
pub struct Replicas {
    urls: Vec<String>,
    channels: Vec<Channel>,
    balanced: Channel,
    next: std::sync::Arc<AtomicUsize>,
}

impl Replicas {
    /// Lazily connected channels, one per URL, and the balanced one over all (call from within
    /// a tokio runtime: the balancer runs as a task).
    pub fn new<S: AsRef<str>>(urls: &[S]) -> Result<Self, Error> {
        let urls: Vec<String> = urls.iter().map(|u| u.as_ref().to_string()).collect();
        if urls.is_empty() {
            return Err("no server URL given".into());
        }
        let endpoints = urls
            .iter()
            .map(|u| endpoint(u))
            .collect::<Result<Vec<_>, _>>()?;
        let channels = endpoints.iter().map(Endpoint::connect_lazy).collect();
        Ok(Self {
            urls,
            channels,
            balanced: Channel::balance_list(endpoints.into_iter()),
            next: Default::default(),
        })
    }

    pub fn len(&self) -> usize {
        self.urls.len()
    }

    pub fn is_empty(&self) -> bool {
        self.urls.is_empty()
    }

    pub fn url(&self, i: usize) -> &str {
        &self.urls[i % self.urls.len()]
    }

    /// A client on replica `i` alone.
    pub fn client(&self, i: usize) -> InterceptPlannerClient<Channel> {
        InterceptPlannerClient::new(self.channels[i % self.channels.len()].clone())
    }

    fn pick(&self) -> usize {
        self.next.fetch_add(1, Ordering::Relaxed) % self.urls.len()
    }

    /// Plans on the balanced channel; a replica failure is retried (`MIN_ATTEMPTS` calls at
    /// least, one more than there are replicas). Planning is idempotent, so a retry cannot do
    /// harm.
    pub async fn plan(
        &self,
        req: pb::PlanInterceptRequest,
    ) -> Result<pb::PlanInterceptResponse, Status> {
        use tower::ServiceExt;
        let client = InterceptPlannerClient::new(self.balanced.clone());
        let call = tower::service_fn(move |r: pb::PlanInterceptRequest| {
            let mut c = client.clone();
            async move { c.plan_intercept(r).await.map(tonic::Response::into_inner) }
        });
        let policy = RetryReplicaFailures {
            attempts_left: (self.len() + 1).max(MIN_ATTEMPTS),
            retries: 0,
        };
        tower::retry::Retry::new(policy, call).oneshot(req).await
    }
}

struct OpenStream {
    replica: usize,
    tx: mpsc::Sender<GuidanceRequest>,
    replies: Streaming<pb::GuidanceCommand>,
}

/// A guidance session over replicas with failover.
pub struct GuidanceSession {
    replicas: Replicas,
    setup: pb::GuidanceSetup,
    open: Option<OpenStream>,
    /// A reply slower than this counts as a lost replica (bounds the failover time).
    pub reply_timeout: Duration,
    /// How many times the session moved to another replica.
    pub failovers: usize,
    start_replica: usize,
}

impl GuidanceSession {
    pub fn new(replicas: Replicas, setup: pb::GuidanceSetup) -> Self {
        let start_replica = replicas.pick();
        Self {
            replicas,
            setup,
            open: None,
            reply_timeout: Duration::from_millis(400),
            failovers: 0,
            start_replica,
        }
    }

    /// The replica serving the session now.
    pub fn replica(&self) -> Option<usize> {
        self.open.as_ref().map(|o| o.replica)
    }

    async fn open(&mut self, replica: usize) -> Result<OpenStream, Status> {
        let (tx, rx) = mpsc::channel(4);
        tx.send(GuidanceRequest {
            kind: Some(Kind::Setup(self.setup)),
        })
        .await
        .map_err(|_| Status::internal("request channel closed"))?;
        let mut client = self.replicas.client(replica);
        let call = client.stream_guidance(ReceiverStream::new(rx));
        let replies = tokio::time::timeout(self.reply_timeout, call)
            .await
            .map_err(|_| Status::unavailable("replica did not answer"))??
            .into_inner();
        Ok(OpenStream {
            replica,
            tx,
            replies,
        })
    }

    async fn exchange(
        open: &mut OpenStream,
        t: pb::Telemetry,
        timeout: Duration,
    ) -> Result<pb::GuidanceCommand, Status> {
        open.tx
            .send(GuidanceRequest {
                kind: Some(Kind::Telemetry(t)),
            })
            .await
            .map_err(|_| Status::unavailable("stream closed"))?;
        match tokio::time::timeout(timeout, open.replies.message()).await {
            Err(_) => Err(Status::unavailable("replica did not answer in time")),
            Ok(Err(s)) => Err(s),
            Ok(Ok(None)) => Err(Status::unavailable("stream ended")),
            Ok(Ok(Some(c))) => Ok(c),
        }
    }

    /// One telemetry message, one command. On a replica failure the session re-opens on the
    /// next replica (setup again) and sends the same telemetry there.
    pub async fn command(&mut self, t: pb::Telemetry) -> Result<pb::GuidanceCommand, Status> {
        let n = self.replicas.len();
        let mut last = Status::unavailable("no replica answered");
        for _ in 0..=n {
            let mut open = match self.open.take() {
                Some(o) => o,
                None => {
                    let replica = self.start_replica % n;
                    match self.open(replica).await {
                        Ok(o) => o,
                        Err(s) if is_replica_failure(&s) => {
                            self.start_replica += 1;
                            last = s;
                            continue;
                        }
                        Err(s) => return Err(s),
                    }
                }
            };
            match Self::exchange(&mut open, t, self.reply_timeout).await {
                Ok(c) => {
                    self.open = Some(open);
                    return Ok(c);
                }
                Err(s) if is_replica_failure(&s) => {
                    self.failovers += 1;
                    self.start_replica = open.replica + 1;
                    last = s;
                }
                Err(s) => return Err(s),
            }
        }
        Err(last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tower::retry::Policy;

    #[tokio::test]
    async fn retries_replica_failures_only_and_stops_after_the_attempts() {
        let mut p = RetryReplicaFailures {
            attempts_left: 3,
            retries: 0,
        };
        let mut req = ();
        let mut gone: Result<(), Status> = Err(Status::unavailable("replica gone"));
        assert!(Policy::<(), (), Status>::retry(&mut p, &mut req, &mut gone).is_some());
        assert!(Policy::<(), (), Status>::retry(&mut p, &mut req, &mut gone).is_some());
        // Three calls made: no fourth.
        assert!(Policy::<(), (), Status>::retry(&mut p, &mut req, &mut gone).is_none());
        let mut fresh = RetryReplicaFailures {
            attempts_left: 3,
            retries: 0,
        };
        // A reset relayed by a balancer is retried; a server's own INTERNAL is not.
        let mut reset = Status::internal("h2 protocol error: error reading a body from connection");
        reset.set_source(std::sync::Arc::new(std::io::Error::other("stream reset")));
        let mut r: Result<(), Status> = Err(reset);
        assert!(Policy::<(), (), Status>::retry(&mut fresh, &mut req, &mut r).is_some());
        let mut fresh = RetryReplicaFailures {
            attempts_left: 3,
            retries: 0,
        };
        for s in [
            Status::invalid_argument("bad"),
            Status::failed_precondition("no intercept"),
            Status::deadline_exceeded("late"),
            Status::internal("the solver did not converge"),
        ] {
            let mut r: Result<(), Status> = Err(s);
            assert!(Policy::<(), (), Status>::retry(&mut fresh, &mut req, &mut r).is_none());
        }
        let mut ok: Result<(), Status> = Ok(());
        assert!(Policy::<(), (), Status>::retry(&mut fresh, &mut req, &mut ok).is_none());
    }
}
