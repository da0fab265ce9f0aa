//! The gRPC edge: handlers validate and convert at the boundary, call the core, convert back.
//! Errors reach `tonic::Status` only through `status::ServiceError`.

pub mod convert;
pub mod metrics;
pub mod server;
pub mod status;

pub mod pb {
    #![allow(clippy::all)]
    tonic::include_proto!("intercept.v1");
    /// The encoded descriptor set, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        include_bytes!(concat!(env!("OUT_DIR"), "/intercept_descriptor.bin"));
}

use crate::guidance::session::Session;
use crate::guidance::LawKind;
use crate::planner::{self, Method};
use crate::simulation::scenario::Simulation;
use metrics::Metrics;
use pb::intercept_planner_server::InterceptPlanner;
use pb::{
    guidance_request, GuidanceCommand, GuidanceRequest, PlanInterceptRequest, PlanInterceptResponse,
};
use status::ServiceError;
use std::pin::Pin;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch, Semaphore};
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

#[derive(Debug, Clone)]
pub struct Limits {
    /// Solves running at once (unary plans); past it, RESOURCE_EXHAUSTED.
    pub max_concurrent_solves: usize,
    /// Open streams (guidance and simulation); past it, RESOURCE_EXHAUSTED.
    pub max_streams: usize,
    /// Per-request solve budget, also applied when the client sets no deadline.
    pub solve_budget: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_concurrent_solves: 256,
            max_streams: 20_000,
            solve_budget: Duration::from_secs(10),
        }
    }
}

pub struct InterceptService {
    limits: Limits,
    solves: Arc<Semaphore>,
    pub metrics: Arc<Metrics>,
    shutdown: watch::Receiver<bool>,
}

/// Counts a stream while it is open.
struct StreamGuard(Arc<Metrics>);

impl Drop for StreamGuard {
    fn drop(&mut self) {
        self.0.active_streams.fetch_sub(1, Ordering::Relaxed);
    }
}

/// The `grpc-timeout` header (`<digits><unit>`, unit one of H M S m u n).
fn grpc_timeout<T>(req: &Request<T>) -> Option<Duration> {
    let v = req.metadata().get("grpc-timeout")?.to_str().ok()?;
    let (num, unit) = v.split_at(v.len().checked_sub(1)?);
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

fn method_label(m: Method) -> &'static str {
    match m {
        Method::Auto => "auto",
        Method::SptOpenLoop => "spt_open_loop",
        Method::SptClosedLoop => "spt_closed_loop",
        Method::Optimal => "optimal",
    }
}

impl InterceptService {
    pub fn new(limits: Limits, metrics: Arc<Metrics>, shutdown: watch::Receiver<bool>) -> Self {
        Self {
            solves: Arc::new(Semaphore::new(limits.max_concurrent_solves)),
            limits,
            metrics,
            shutdown,
        }
    }

    fn open_stream(&self) -> Result<StreamGuard, ServiceError> {
        if *self.shutdown.borrow() {
            return Err(ServiceError::ShuttingDown);
        }
        let n = self.metrics.active_streams.fetch_add(1, Ordering::Relaxed);
        let guard = StreamGuard(self.metrics.clone());
        if n as usize >= self.limits.max_streams {
            return Err(ServiceError::Overloaded("too many open streams"));
        }
        Ok(guard)
    }

    async fn plan(
        &self,
        req: Request<PlanInterceptRequest>,
    ) -> Result<PlanInterceptResponse, ServiceError> {
        let deadline = grpc_timeout(&req);
        let plan_req = convert::plan_request(req.into_inner())?;
        let permit = self
            .solves
            .clone()
            .try_acquire_owned()
            .map_err(|_| ServiceError::Overloaded("too many solves in flight"))?;
        let (limit, budget) = match deadline {
            Some(d) if d < self.limits.solve_budget => (d, false),
            _ => (self.limits.solve_budget, true),
        };
        // Solves run off the async executor. Past the deadline the caller is answered at once and
        // the solve's integrations stop at the same instant (a cooperative cancellation).
        let deadline = std::time::Instant::now() + limit;
        let task = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            crate::dynamics::integrators::with_deadline(Some(deadline), || planner::plan(&plan_req))
        });
        let outcome = match tokio::time::timeout(limit, task).await {
            Err(_) => return Err(ServiceError::Deadline { budget }),
            Ok(joined) => joined.expect("the planner does not panic"),
        };
        // A solve that finished past the deadline may have been cut short: never send it.
        if std::time::Instant::now() >= deadline {
            return Err(ServiceError::Deadline { budget });
        }
        let plan = outcome?;
        self.metrics.solver_method(method_label(plan.method_used));
        if let Some(o) = &plan.optimal {
            self.metrics.solver_method(convert::solver_name(o.method));
        }
        Ok(convert::plan_response(&plan))
    }
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl InterceptPlanner for InterceptService {
    async fn plan_intercept(
        &self,
        req: Request<PlanInterceptRequest>,
    ) -> Result<Response<PlanInterceptResponse>, Status> {
        let start = Instant::now();
        let out = self
            .plan(req)
            .await
            .map(Response::new)
            .map_err(Status::from);
        let code = out.as_ref().map_or_else(|s| s.code(), |_| tonic::Code::Ok);
        self.metrics.observe("PlanIntercept", code, start.elapsed());
        out
    }

    type StreamGuidanceStream = BoxStream<GuidanceCommand>;

    async fn stream_guidance(
        &self,
        req: Request<Streaming<GuidanceRequest>>,
    ) -> Result<Response<Self::StreamGuidanceStream>, Status> {
        let start = Instant::now();
        let out = self.guidance(req).await;
        let code = out.as_ref().map_or_else(|s| s.code(), |_| tonic::Code::Ok);
        self.metrics
            .observe("StreamGuidance", code, start.elapsed());
        out
    }

    type SimulateInterceptStream = BoxStream<pb::SimulationSample>;

    async fn simulate_intercept(
        &self,
        req: Request<pb::SimulateInterceptRequest>,
    ) -> Result<Response<Self::SimulateInterceptStream>, Status> {
        let start = Instant::now();
        let out = self.simulate(req).await;
        let code = out.as_ref().map_or_else(|s| s.code(), |_| tonic::Code::Ok);
        self.metrics
            .observe("SimulateIntercept", code, start.elapsed());
        out
    }
}

impl InterceptService {
    async fn guidance(
        &self,
        req: Request<Streaming<GuidanceRequest>>,
    ) -> Result<Response<BoxStream<GuidanceCommand>>, Status> {
        let guard = self.open_stream()?;
        let mut inbound = req.into_inner();
        let first = inbound.message().await?;
        let setup = match first.and_then(|m| m.kind) {
            Some(guidance_request::Kind::Setup(s)) => {
                convert::session_setup(s).map_err(ServiceError::Invalid)?
            }
            _ => {
                let e = crate::problem::InvalidInput {
                    violations: vec![crate::problem::FieldViolation {
                        field: "setup".into(),
                        rule: "the first message must be a setup".into(),
                    }],
                };
                return Err(ServiceError::Invalid(e).into());
            }
        };
        let (mut session, _warnings) = Session::new(setup).map_err(ServiceError::Invalid)?;
        let heavy = setup.law == LawKind::OptimalFeedback;
        let (tx, rx) = mpsc::channel(64);
        let mut shutdown = self.shutdown.clone();
        let metrics = self.metrics.clone();
        let (solves, budget) = (self.solves.clone(), self.limits.solve_budget);
        tokio::spawn(async move {
            let _guard = guard;
            loop {
                let msg = tokio::select! {
                    _ = async { shutdown.wait_for(|s| *s).await.is_ok() } => {
                        let _ = tx.send(Err(ServiceError::ShuttingDown.into())).await;
                        return;
                    }
                    m = inbound.message() => m,
                };
                let reply = match msg {
                    Ok(Some(GuidanceRequest {
                        kind: Some(guidance_request::Kind::Telemetry(t)),
                    })) => {
                        let time_s = t.time_s;
                        match convert::telemetry(t) {
                            Err(detail) => convert::rejected(time_s, detail),
                            Ok((time_s, uav, carrier)) if heavy => {
                                // The optimal law solves the exact problem each step: off the
                                // executor, under the same solve limit and budget as a plan.
                                let Ok(permit) = solves.clone().try_acquire_owned() else {
                                    let detail = "server at capacity: too many solves in flight; no command computed".into();
                                    if tx
                                        .send(Ok(convert::rejected(time_s, detail)))
                                        .await
                                        .is_err()
                                    {
                                        return;
                                    }
                                    continue;
                                };
                                let deadline = Instant::now() + budget;
                                let (back, r) = tokio::task::spawn_blocking(move || {
                                    let _permit = permit;
                                    let r = crate::dynamics::integrators::with_deadline(
                                        Some(deadline),
                                        || session.step(time_s, &uav, &carrier),
                                    );
                                    (session, r)
                                })
                                .await
                                .expect("a guidance step does not panic");
                                session = back;
                                match r {
                                    Ok(c) => convert::world_command(&c),
                                    Err(detail) => convert::rejected(time_s, detail),
                                }
                            }
                            Ok((time_s, uav, carrier)) => {
                                match session.step(time_s, &uav, &carrier) {
                                    Ok(c) => convert::world_command(&c),
                                    Err(detail) => convert::rejected(time_s, detail),
                                }
                            }
                        }
                    }
                    Ok(Some(GuidanceRequest {
                        kind: Some(guidance_request::Kind::Setup(_)),
                    })) => convert::rejected(
                        0.0,
                        "setup: already received; a session has one setup".into(),
                    ),
                    Ok(Some(GuidanceRequest { kind: None })) => {
                        convert::rejected(0.0, "kind: is required".into())
                    }
                    Ok(None) | Err(_) => return,
                };
                metrics.guidance_commands.fetch_add(1, Ordering::Relaxed);
                if tx.send(Ok(reply)).await.is_err() {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn simulate(
        &self,
        req: Request<pb::SimulateInterceptRequest>,
    ) -> Result<Response<BoxStream<pb::SimulationSample>>, Status> {
        let guard = self.open_stream()?;
        let inner = req.into_inner();
        let realtime = inner.realtime;
        let sim_req = convert::simulation_request(inner).map_err(ServiceError::Invalid)?;
        let sim = Simulation::new(&sim_req).map_err(ServiceError::Invalid)?;
        let (tx, rx) = mpsc::channel(64);
        let shutdown = self.shutdown.clone();
        tokio::task::spawn_blocking(move || {
            let _guard = guard;
            let start = Instant::now();
            for s in sim {
                if *shutdown.borrow() {
                    let _ = tx.blocking_send(Err(ServiceError::ShuttingDown.into()));
                    return;
                }
                if realtime {
                    let due = Duration::from_secs_f64(s.time_s);
                    if let Some(wait) = due.checked_sub(start.elapsed()) {
                        std::thread::sleep(wait);
                    }
                }
                if tx
                    .blocking_send(Ok(convert::simulation_sample(&s)))
                    .is_err()
                {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}
