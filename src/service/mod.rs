//! The gRPC edge: handlers validate and convert at the boundary, call the core, convert back.
//! Errors reach `tonic::Status` only through `status::ServiceError`.

pub mod auth;
pub mod convert;
pub mod deadline_layer;
pub mod fleet;
pub mod incoming;
pub mod metrics;
pub mod otlp;
pub mod pool;
pub mod rpc_layer;
pub mod server;
pub mod status;

pub mod pb {
    #![allow(clippy::all)]
    tonic::include_proto!("intercept.v1");
    /// The encoded descriptor set, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("intercept_descriptor");
}

use crate::guidance::session::Session;
use crate::guidance::timing::Arrival;
use crate::guidance::LawKind;
use crate::planner::{self, Method};
use crate::simulation::scenario::{Simulation, SimulationSample};
use metrics::Metrics;
use pb::intercept_planner_server::InterceptPlanner;
use pb::{
    guidance_request, GuidanceCommand, GuidanceRequest, PlanInterceptRequest, PlanInterceptResponse,
};
use pool::{Lane, PoolError, WorkerPool};
use status::ServiceError;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

/// The service's limits; every one a flag (`cli`), checked by `ServerConfig::validate` (none
/// may be zero).
#[derive(Debug, Clone)]
pub struct Limits {
    /// Solves (plans, simulation chunks, optimal-feedback steps) queued or running at once;
    /// past it, RESOURCE_EXHAUSTED with the wait to retry after.
    pub max_concurrent_solves: usize,
    /// Open streams (guidance and simulation); past it, RESOURCE_EXHAUSTED.
    pub max_streams: usize,
    /// Per-request solve budget, also applied when the client sets no deadline.
    pub solve_budget: Duration,
    /// The same for a PlanFleet call (hundreds of plans).
    pub fleet_budget: Duration,
    /// A guidance stream must send its setup within this time.
    pub setup_timeout: Duration,
    /// A guidance stream silent for this long is ended.
    pub idle_timeout: Duration,
    /// The longest a realtime simulation may last (it holds a stream for that long).
    pub max_realtime: Duration,
}

/// The defaults are `ServerConfig::default()`'s, where every default of the server stands.
impl Default for Limits {
    fn default() -> Self {
        server::ServerConfig::default().limits
    }
}

pub struct InterceptService {
    limits: Limits,
    pool: Arc<WorkerPool>,
    pub metrics: Arc<Metrics>,
    shutdown: watch::Receiver<bool>,
}

/// Counts a stream while it is open.
struct StreamGuard(Arc<Metrics>);

impl Drop for StreamGuard {
    fn drop(&mut self) {
        self.0.active_streams.dec();
    }
}

/// The `grpc-timeout` header (`deadline_layer::parse_grpc_timeout`).
fn grpc_timeout<T>(req: &Request<T>) -> Option<Duration> {
    let v = req.metadata().get("grpc-timeout")?.to_str().ok()?;
    deadline_layer::parse_grpc_timeout(v)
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
            pool: Arc::new(WorkerPool::for_cores(limits.max_concurrent_solves)),
            limits,
            metrics,
            shutdown,
        }
    }

    fn open_stream(&self) -> Result<StreamGuard, ServiceError> {
        if *self.shutdown.borrow() {
            return Err(ServiceError::ShuttingDown);
        }
        let n = self.metrics.active_streams.inc();
        let guard = StreamGuard(self.metrics.clone());
        if n as usize >= self.limits.max_streams {
            return Err(ServiceError::Overloaded {
                what: "too many open streams",
                retry_after: None,
            });
        }
        Ok(guard)
    }

    async fn plan(
        &self,
        req: Request<PlanInterceptRequest>,
    ) -> Result<PlanInterceptResponse, ServiceError> {
        let deadline = grpc_timeout(&req);
        let (plan_req, risk_req) = convert::plan_request_with_risk(req.into_inner())?;
        let (limit, budget) = match deadline {
            Some(d) if d < self.limits.solve_budget => {
                (d.saturating_sub(deadline_layer::DEADLINE_MARGIN), false)
            }
            _ => (self.limits.solve_budget, true),
        };
        // The solve runs on the worker pool; past the deadline the caller is answered at once
        // and the solve's integrations stop at the same instant (a cooperative cancellation),
        // as they do when the caller goes away.
        let deadline = Instant::now() + limit;
        // An SPT plan never waits behind queued exact solves.
        let lane = if plan_req.runs_exact_solver() {
            Lane::Solve
        } else {
            Lane::Quick
        };
        let outcome = self
            .pool
            .run(lane, deadline, move || {
                let plan = planner::plan_valid(&plan_req)?;
                let risk = crate::risk::assess(&plan_req, &risk_req)?;
                Ok::<_, planner::PlanError>((plan, risk))
            })
            .await
            .map_err(|e| pool_error(e, "too many solves queued", budget))?;
        let (mut plan, risk) = outcome?;
        if risk_req.abort_clearance_m.is_some() && risk.latest_abort_time_s.is_none() {
            plan.warnings.push(
                "no abort keeps abort_clearance_m from the carrier, not even from the start".into(),
            );
        }
        self.metrics.solver_method(method_label(plan.method_used));
        if let Some(o) = &plan.optimal {
            self.metrics.solver_method(convert::solver_name(o.method));
        }
        Ok(convert::plan_response_with_risk(&plan, &risk))
    }
}

impl InterceptService {
    /// A fleet's stages on the pool (`fleet`), by the client's deadline or the fleet budget.
    async fn fleet(
        &self,
        req: Request<pb::PlanFleetRequest>,
    ) -> Result<pb::PlanFleetResponse, ServiceError> {
        let deadline = grpc_timeout(&req);
        let valid = fleet::fleet_request(req.into_inner())?;
        let (limit, budget) = match deadline {
            Some(d) if d < self.limits.fleet_budget => {
                (d.saturating_sub(deadline_layer::DEADLINE_MARGIN), false)
            }
            _ => (self.limits.fleet_budget, true),
        };
        let request = valid.request().clone();
        let plan = fleet::plan_on_pool(&self.pool, Instant::now() + limit, valid)
            .await
            .map_err(|e| pool_error(e, "too many solves queued", budget))?;
        Ok(fleet::fleet_response(&request, &plan))
    }
}

fn pool_error(e: PoolError, what: &'static str, budget: bool) -> ServiceError {
    match e {
        PoolError::Refused { retry_after } => ServiceError::Overloaded {
            what,
            retry_after: Some(retry_after),
        },
        PoolError::Deadline => ServiceError::Deadline { budget },
    }
}

/// Samples per simulation job on the pool, and the longest such a job runs: a simulation holds
/// a worker for one chunk at a time, so plans never wait behind a whole flight.
const SIMULATION_CHUNK: usize = 256;
const SIMULATION_CHUNK_TIME: Duration = Duration::from_millis(5);

/// The flight's next samples: up to `SIMULATION_CHUNK`, for about `max_time`, and at least one
/// whatever the clock says (a worker preempted past `max_time` would otherwise return none, and
/// an empty chunk means the flight has ended: the stream would close unmarked).
fn next_chunk(sim: &mut Simulation, max_time: Duration) -> Vec<SimulationSample> {
    let t0 = Instant::now();
    let mut out = Vec::with_capacity(SIMULATION_CHUNK);
    for s in sim.by_ref() {
        out.push(s);
        if out.len() >= SIMULATION_CHUNK || t0.elapsed() >= max_time {
            break;
        }
    }
    out
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl InterceptPlanner for InterceptService {
    async fn plan_intercept(
        &self,
        req: Request<PlanInterceptRequest>,
    ) -> Result<Response<PlanInterceptResponse>, Status> {
        // Counted and timed, like every call, by `rpc_layer`.
        self.plan(req)
            .await
            .map(Response::new)
            .map_err(Status::from)
    }

    async fn plan_fleet(
        &self,
        req: Request<pb::PlanFleetRequest>,
    ) -> Result<Response<pb::PlanFleetResponse>, Status> {
        self.fleet(req)
            .await
            .map(Response::new)
            .map_err(Status::from)
    }

    type StreamGuidanceStream = BoxStream<GuidanceCommand>;

    async fn stream_guidance(
        &self,
        req: Request<Streaming<GuidanceRequest>>,
    ) -> Result<Response<Self::StreamGuidanceStream>, Status> {
        self.guidance(req).await
    }

    type SimulateInterceptStream = BoxStream<pb::SimulationSample>;

    async fn simulate_intercept(
        &self,
        req: Request<pb::SimulateInterceptRequest>,
    ) -> Result<Response<Self::SimulateInterceptStream>, Status> {
        self.simulate(req).await
    }
}

impl InterceptService {
    async fn guidance(
        &self,
        req: Request<Streaming<GuidanceRequest>>,
    ) -> Result<Response<BoxStream<GuidanceCommand>>, Status> {
        let guard = self.open_stream()?;
        let mut inbound = req.into_inner();
        let setup_timeout = self.limits.setup_timeout;
        let first = tokio::time::timeout(setup_timeout, inbound.message())
            .await
            .map_err(|_| {
                ServiceError::StreamTimeout(format!(
                    "no setup within {} s of the stream's start",
                    setup_timeout.as_secs_f64()
                ))
            })??;
        let idle_s = self.limits.idle_timeout.as_secs_f64();
        let setup = match first.and_then(|m| m.kind) {
            Some(guidance_request::Kind::Setup(s)) => {
                convert::session_setup(s, idle_s).map_err(ServiceError::Invalid)?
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
        // The stream clock starts at the setup: silence counts from it until the first telemetry.
        let opened = tokio::time::Instant::now();
        let session = Session::from_valid(&setup);
        // GuidanceCommand has no place for them (its `detail` is for rejections): logged.
        for w in setup.warnings() {
            tracing::info!(warning = %w, "guidance setup");
        }
        let setup = *setup.setup();
        // The optimal law solves the exact problem each step: on the pool, under the same
        // admission and budget as a plan. The session waits there between steps.
        let heavy = setup.law == LawKind::OptimalFeedback;
        let session = Arc::new(std::sync::Mutex::new(session));
        let (tx, rx) = mpsc::channel(64);
        let mut shutdown = self.shutdown.clone();
        let metrics = self.metrics.clone();
        let (pool, budget) = (self.pool.clone(), self.limits.solve_budget);
        // The stream clock: seconds since the stream opened, on the server's monotonic clock.
        let stream_s = move || opened.elapsed().as_secs_f64();
        tokio::spawn(async move {
            let _guard = guard;
            loop {
                // Silence counts from the last fresh telemetry (from the setup until the first).
                let deadline_s = session
                    .lock()
                    .expect("a guidance step does not panic")
                    .silence_deadline_s(0.0);
                let deadline = opened + Duration::from_secs_f64(deadline_s);
                let msg = tokio::select! {
                    _ = async { shutdown.wait_for(|s| *s).await.is_ok() } => {
                        let _ = tx.send(Err(ServiceError::ShuttingDown.into())).await;
                        return;
                    }
                    m = tokio::time::timeout_at(deadline, inbound.message()) => match m {
                        Ok(m) => m,
                        Err(_) => {
                            let hold = session
                                .lock()
                                .expect("a guidance step does not panic")
                                .silence_hold(stream_s());
                            metrics.guidance_commands.inc();
                            let detail = hold.command.detail.clone().unwrap_or_default();
                            if tx.send(Ok(convert::world_command(&hold))).await.is_ok() {
                                let e = ServiceError::StreamTimeout(detail);
                                let _ = tx.send(Err(e.into())).await;
                            }
                            return;
                        }
                    },
                };
                let msg = match msg {
                    Ok(Some(m)) => m,
                    Ok(None) | Err(_) => return,
                };
                let arrival = Arrival {
                    stream_s: stream_s(),
                    unix_s: std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0.0, |d| d.as_secs_f64()),
                };
                let reply = match convert::guidance_message(msg) {
                    Err(rejection) => *rejection,
                    Ok(telemetry) => {
                        let time_s = telemetry.time_s;
                        let step = {
                            let session = session.clone();
                            move || {
                                session
                                    .lock()
                                    .expect("a guidance step does not panic")
                                    .step_telemetry(&telemetry, arrival)
                            }
                        };
                        let r = if heavy {
                            // A step that follows its extremal is microseconds; one that
                            // searches every extremal (the first, or after a change of
                            // speeds) is an exact solve and queues with them.
                            let searches = session
                                .lock()
                                .expect("a guidance step does not panic")
                                .next_step_searches();
                            let lane = if searches { Lane::Solve } else { Lane::Quick };
                            pool.run(lane, Instant::now() + budget, step).await
                        } else {
                            Ok(step())
                        };
                        match r {
                            Ok(Ok(c)) => convert::world_command(&c),
                            Ok(Err(detail)) => convert::rejected(time_s, detail),
                            Err(PoolError::Refused { .. }) => convert::rejected(
                                time_s,
                                "server at capacity: too many solves queued; no command computed",
                            ),
                            Err(PoolError::Deadline) => convert::rejected(
                                time_s,
                                "the step's solve ran past the server's budget; no command computed",
                            ),
                        }
                    }
                };
                metrics.guidance_commands.inc();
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
        let sim = Simulation::from_valid(&sim_req);
        let max_realtime_s = self.limits.max_realtime.as_secs_f64();
        if realtime {
            // A realtime flight holds its stream for its duration, and a sample comes each period.
            let mut v = crate::problem::Violations::default();
            if sim.max_duration_s() > max_realtime_s {
                v.add(
                    "max_duration_s",
                    format!(
                        "a realtime simulation may last at most {max_realtime_s} s (this one up to {} s)",
                        sim.max_duration_s()
                    ),
                );
            }
            if sim_req.request().sample_period_s > max_realtime_s {
                v.add(
                    "sample_period_s",
                    format!("must be <= {max_realtime_s} s in a realtime simulation"),
                );
            }
            v.into_result(()).map_err(ServiceError::Invalid)?;
        }
        let sim = Arc::new(std::sync::Mutex::new(sim));
        let (tx, rx) = mpsc::channel(64);
        let mut shutdown = self.shutdown.clone();
        let (pool, budget) = (self.pool.clone(), self.limits.solve_budget);
        // The flight is computed a chunk at a time on the pool; pacing and sending are async,
        // so a realtime or unread simulation holds a stream slot and no thread.
        tokio::spawn(async move {
            let _guard = guard;
            let start = tokio::time::Instant::now();
            loop {
                let chunk = {
                    let sim = sim.clone();
                    move || {
                        let mut sim = sim.lock().expect("a simulation does not panic");
                        next_chunk(&mut sim, SIMULATION_CHUNK_TIME)
                    }
                };
                let samples = match pool.run(Lane::Batch, Instant::now() + budget, chunk).await {
                    Ok(s) => s,
                    Err(PoolError::Refused { retry_after }) => {
                        // The stream has started: wait for room rather than fail it.
                        if tx.is_closed() {
                            return;
                        }
                        tokio::time::sleep(retry_after.min(Duration::from_secs(1))).await;
                        continue;
                    }
                    Err(PoolError::Deadline) => {
                        let e = ServiceError::Deadline { budget: true };
                        let _ = tx.send(Err(e.into())).await;
                        return;
                    }
                };
                if samples.is_empty() {
                    return;
                }
                for s in samples {
                    if *shutdown.borrow() {
                        let _ = tx.send(Err(ServiceError::ShuttingDown.into())).await;
                        return;
                    }
                    if realtime {
                        // Bounded by max_realtime: the conversion cannot overflow.
                        let due = Duration::try_from_secs_f64(s.time_s.max(0.0))
                            .unwrap_or(Duration::ZERO);
                        tokio::select! {
                            _ = tokio::time::sleep_until(start + due) => {}
                            _ = tx.closed() => return,
                            _ = async { shutdown.wait_for(|s| *s).await.is_ok() } => {
                                let _ = tx.send(Err(ServiceError::ShuttingDown.into())).await;
                                return;
                            }
                        }
                    }
                    if tx.send(Ok(convert::simulation_sample(&s))).await.is_err() {
                        return;
                    }
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timeout_of(header: &str) -> Option<Duration> {
        let mut r = Request::new(());
        r.metadata_mut()
            .insert("grpc-timeout", header.parse().unwrap());
        grpc_timeout(&r)
    }

    #[test]
    fn a_simulation_chunk_holds_a_sample_even_when_its_time_is_up() {
        use crate::simulation::scenario::{tests::req, Model};
        let mut sim = Simulation::new(&req(Model::Kinematic, LawKind::SptClosedLoop)).unwrap();
        // A chunk whose time is already up (a preempted worker): one sample each, the flight
        // whole, and only the last chunk's sample marked as the end.
        let mut samples = vec![];
        loop {
            let chunk = next_chunk(&mut sim, Duration::ZERO);
            if chunk.is_empty() {
                break;
            }
            assert_eq!(chunk.len(), 1);
            samples.extend(chunk);
        }
        assert!(samples.len() > 10, "{}", samples.len());
        assert!(samples[..samples.len() - 1].iter().all(|s| s.end.is_none()));
        assert!(samples.last().unwrap().end.is_some());
    }

    #[test]
    fn grpc_timeout_follows_the_spec() {
        assert_eq!(timeout_of("250m"), Some(Duration::from_millis(250)));
        assert_eq!(
            timeout_of("99999999H"),
            Some(Duration::from_secs(99_999_999 * 3600))
        );
        // More than 8 digits, no digits, signs, unknown units: malformed, ignored (the budget
        // applies), never wrapped to a zero deadline.
        for bad in [
            "123456789S",
            "S",
            "-5S",
            "+5S",
            "5x",
            "18446744073709551617H",
        ] {
            assert_eq!(timeout_of(bad), None, "{bad}");
        }
    }
}
