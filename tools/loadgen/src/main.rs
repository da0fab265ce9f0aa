//! Load generator: PlanIntercept throughput and latency against the same server's health Check
//! in the same run, and StreamGuidance with many concurrent streams at 10 Hz (command latency
//! and server RSS). It starts the server binary itself, on loopback, and stops by itself.

use clap::Parser;
use intercept_planner::client;
use intercept_planner::examples::paper_scenario;
use intercept_planner::planner::{Method, PlanRequest};
use intercept_planner::service::convert::plan_request_pb;
use intercept_planner::service::pb::{self, guidance_request::Kind, GuidanceRequest};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::StreamExt;
use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};

#[derive(Parser)]
#[command(name = "intercept-loadgen")]
struct Args {
    /// Internal: run the echo baseline server on this port (the load generator starts it).
    #[arg(long, hide = true)]
    echo_server: Option<u16>,
    /// The server binary to start.
    #[arg(long, default_value = "target/release/intercept-planner")]
    server_bin: String,
    #[arg(long, default_value_t = 50071)]
    port: u16,
    /// Seconds per unary measurement.
    #[arg(long, default_value_t = 4.0)]
    unary_s: f64,
    /// Seconds per stream measurement (after all streams are open).
    #[arg(long, default_value_t = 10.0)]
    stream_s: f64,
    /// Concurrent stream counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000")]
    streams: Vec<usize>,
    /// Connections the streams are spread over.
    #[arg(long, default_value_t = 8)]
    connections: usize,
}

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn rss_mb(pid: u32) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn plan_request(delta: f64, method: Method) -> pb::PlanInterceptRequest {
    plan_request_pb(&PlanRequest {
        scenario: paper_scenario(delta),
        method,
        trajectory_samples: 0,
        compare_with_optimal: false,
        carrier_turn_rate_radps: 0.0,
        earliest_capture_time_s: None,
    })
}

#[derive(Clone, Copy)]
enum Call {
    Health,
    Plan(f64, Method),
}

struct UnaryResult {
    rps: f64,
    p50_ms: f64,
    p99_ms: f64,
    errors: usize,
}

async fn unary(url: &str, call: Call, concurrency: usize, seconds: f64) -> UnaryResult {
    let channels = 4.min(concurrency);
    let mut chans = vec![];
    for _ in 0..channels {
        chans.push(client::endpoint(url).unwrap().connect().await.unwrap());
    }
    let stop = Arc::new(AtomicBool::new(false));
    let mut tasks = vec![];
    for i in 0..concurrency {
        let ch = chans[i % channels].clone();
        let stop = stop.clone();
        tasks.push(tokio::spawn(async move {
            let mut health = HealthClient::new(ch.clone());
            let mut planner = pb::intercept_planner_client::InterceptPlannerClient::new(ch);
            let (mut lat, mut errors) = (Vec::new(), 0usize);
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                let ok = match call {
                    Call::Health => health
                        .check(HealthCheckRequest {
                            service: String::new(),
                        })
                        .await
                        .is_ok(),
                    Call::Plan(d, m) => planner.plan_intercept(plan_request(d, m)).await.is_ok(),
                };
                lat.push(t.elapsed().as_secs_f64() * 1e3);
                errors += usize::from(!ok);
            }
            (lat, errors)
        }));
    }
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    stop.store(true, Ordering::Relaxed);
    let (mut all, mut errors) = (Vec::new(), 0);
    for t in tasks {
        let (l, e) = t.await.unwrap();
        all.extend(l);
        errors += e;
    }
    all.sort_by(f64::total_cmp);
    UnaryResult {
        rps: all.len() as f64 / seconds,
        p50_ms: percentile(&all, 0.5),
        p99_ms: percentile(&all, 0.99),
        errors,
    }
}

struct StreamResult {
    msgs_per_s: f64,
    p50_ms: f64,
    p99_ms: f64,
    rss_mb: f64,
    errors: usize,
    opened: usize,
}

async fn streams(url: &str, n: usize, connections: usize, seconds: f64, pid: u32) -> StreamResult {
    let mut chans = vec![];
    for _ in 0..connections {
        chans.push(client::endpoint(url).unwrap().connect().await.unwrap());
    }
    let stop = Arc::new(AtomicBool::new(false));
    let measuring = Arc::new(AtomicBool::new(false));
    let mut tasks = vec![];
    for i in 0..n {
        let ch = chans[i % connections].clone();
        let (stop, measuring) = (stop.clone(), measuring.clone());
        tasks.push(tokio::spawn(async move {
            let mut c = pb::intercept_planner_client::InterceptPlannerClient::new(ch);
            let (tx, rx) = mpsc::channel(2);
            let setup = pb::GuidanceSetup {
                limits: Some(pb::UavLimits {
                    min_turn_radius_m: 40.0,
                }),
                control_weight: 1.0,
                hard_control_bound: true,
                law: pb::Law::SptClosedLoop as i32,
                capture_radius_m: 1.0,
                ..Default::default()
            };
            tx.send(GuidanceRequest {
                kind: Some(Kind::Setup(setup)),
            })
            .await
            .ok();
            let Ok(resp) = c.stream_guidance(ReceiverStream::new(rx)).await else {
                return (vec![], 1usize, false);
            };
            let mut replies = resp.into_inner();
            // Spread the streams over the 100 ms period.
            tokio::time::sleep(Duration::from_micros(
                (i as u64 * 100_000 / n as u64) % 100_000,
            ))
            .await;
            let mut tick = tokio::time::interval(Duration::from_millis(100));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            let (mut lat, mut errors) = (Vec::new(), 0usize);
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                tick.tick().await;
                k += 1;
                let v = |x, y| Some(pb::Vec2 { x, y });
                let t = pb::Telemetry {
                    time_s: k as f64 * 0.1,
                    uav: Some(pb::UavState {
                        position_m: v(0.0, 0.0),
                        heading_rad: 1.0,
                        speed_mps: 15.0,
                    }),
                    carrier: Some(pb::CarrierState {
                        position_m: v(3000.0, 0.0),
                        velocity_mps: v(5.0, 0.0),
                        turn_rate_radps: None,
                    }),
                    actuation_latency_s: None,
                };
                // The real send time is stamped, not the tick's nominal one.
                let sent = Instant::now();
                if tx
                    .send(GuidanceRequest {
                        kind: Some(Kind::Telemetry(t)),
                    })
                    .await
                    .is_err()
                {
                    errors += 1;
                    break;
                }
                match replies.next().await {
                    Some(Ok(_)) => {
                        if measuring.load(Ordering::Relaxed) {
                            lat.push(sent.elapsed().as_secs_f64() * 1e3);
                        }
                    }
                    _ => {
                        errors += 1;
                        break;
                    }
                }
            }
            (lat, errors, true)
        }));
    }
    // Let every stream open and settle, then measure.
    tokio::time::sleep(Duration::from_secs(3 + n as u64 / 2000)).await;
    measuring.store(true, Ordering::Relaxed);
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    measuring.store(false, Ordering::Relaxed);
    let rss = rss_mb(pid);
    stop.store(true, Ordering::Relaxed);
    let (mut all, mut errors, mut opened) = (Vec::new(), 0, 0);
    for t in tasks {
        let (l, e, o) = t.await.unwrap();
        all.extend(l);
        errors += e;
        opened += usize::from(o);
    }
    all.sort_by(f64::total_cmp);
    StreamResult {
        msgs_per_s: all.len() as f64 / seconds,
        p50_ms: percentile(&all, 0.5),
        p99_ms: percentile(&all, 0.99),
        rss_mb: rss,
        errors,
        opened,
    }
}

/// The baseline: StreamGuidance that answers every message with a fixed command, no validation
/// and no guidance law; the other RPCs are unimplemented.
struct Echo;

#[tonic::async_trait]
impl pb::intercept_planner_server::InterceptPlanner for Echo {
    async fn plan_intercept(
        &self,
        _: tonic::Request<pb::PlanInterceptRequest>,
    ) -> Result<tonic::Response<pb::PlanInterceptResponse>, tonic::Status> {
        Err(tonic::Status::unimplemented("echo baseline"))
    }
    type StreamGuidanceStream = std::pin::Pin<
        Box<dyn tokio_stream::Stream<Item = Result<pb::GuidanceCommand, tonic::Status>> + Send>,
    >;
    async fn stream_guidance(
        &self,
        req: tonic::Request<tonic::Streaming<GuidanceRequest>>,
    ) -> Result<tonic::Response<Self::StreamGuidanceStream>, tonic::Status> {
        let mut inbound = req.into_inner();
        let (tx, rx) = mpsc::channel(64);
        tokio::spawn(async move {
            while let Ok(Some(m)) = inbound.message().await {
                if let Some(Kind::Telemetry(t)) = m.kind {
                    let c = pb::GuidanceCommand {
                        time_s: t.time_s,
                        phase: pb::Phase::Aligning as i32,
                        ..Default::default()
                    };
                    if tx.send(Ok(c)).await.is_err() {
                        return;
                    }
                }
            }
        });
        Ok(tonic::Response::new(Box::pin(ReceiverStream::new(rx))))
    }
    type SimulateInterceptStream = std::pin::Pin<
        Box<dyn tokio_stream::Stream<Item = Result<pb::SimulationSample, tonic::Status>> + Send>,
    >;
    async fn simulate_intercept(
        &self,
        _: tonic::Request<pb::SimulateInterceptRequest>,
    ) -> Result<tonic::Response<Self::SimulateInterceptStream>, tonic::Status> {
        Err(tonic::Status::unimplemented("echo baseline"))
    }
    async fn plan_fleet(
        &self,
        _: tonic::Request<pb::PlanFleetRequest>,
    ) -> Result<tonic::Response<pb::PlanFleetResponse>, tonic::Status> {
        Err(tonic::Status::unimplemented("echo baseline"))
    }
}

async fn echo_server(port: u16) {
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<pb::intercept_planner_server::InterceptPlannerServer<Echo>>()
        .await;
    tonic::transport::Server::builder()
        .initial_connection_window_size(Some(16 << 20))
        .initial_stream_window_size(Some(1 << 20))
        .add_service(health_service)
        .add_service(pb::intercept_planner_server::InterceptPlannerServer::new(
            Echo,
        ))
        .serve(([127, 0, 0, 1], port).into())
        .await
        .unwrap();
}

/// Starts the server binary on `addr` and waits until it is healthy.
async fn start_planner(bin: &str, addr: &str) -> (Server, u32) {
    let child = Command::new(bin)
        .args([
            "serve",
            "--listen",
            addr,
            "--no-metrics",
            "--max-streams",
            "20000",
        ])
        .env("RUST_LOG", "warn")
        .spawn()
        .expect("start the server binary (build it with cargo build --release)");
    let pid = child.id();
    let server = Server(child);
    wait_healthy(&format!("http://{addr}")).await;
    (server, pid)
}

async fn wait_healthy(url: &str) {
    let start = Instant::now();
    while !client::health(url).await.unwrap_or(false) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "server did not come up"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::main]
async fn main() {
    let args = Args::parse();
    if let Some(port) = args.echo_server {
        echo_server(port).await;
        return;
    }
    let addr = format!("127.0.0.1:{}", args.port);
    let url = format!("http://{addr}");
    let (server, _) = start_planner(&args.server_bin, &addr).await;
    println!("| call | concurrency | req/s | ratio to health | p50 ms | p99 ms | errors |");
    println!("|---|---|---|---|---|---|---|");
    for conc in [1usize, 16, 64] {
        let base = unary(&url, Call::Health, conc, args.unary_s).await;
        println!(
            "| health Check (baseline) | {conc} | {:.0} | 1.00 | {:.3} | {:.3} | {} |",
            base.rps, base.p50_ms, base.p99_ms, base.errors
        );
        for (name, call) in [
            (
                "PlanIntercept SPT closed loop, flown (delta 0.02)",
                Call::Plan(0.02, Method::SptClosedLoop),
            ),
            (
                "PlanIntercept SPT open loop, flown (delta 0.08)",
                Call::Plan(0.08, Method::SptOpenLoop),
            ),
            (
                "PlanIntercept optimal (delta 0.08)",
                Call::Plan(0.08, Method::Optimal),
            ),
            (
                "PlanIntercept optimal (delta 0.16)",
                Call::Plan(0.16, Method::Optimal),
            ),
        ] {
            let r = unary(&url, call, conc, args.unary_s).await;
            println!(
                "| {name} | {conc} | {:.0} | {:.2} | {:.3} | {:.3} | {} |",
                r.rps,
                r.rps / base.rps,
                r.p50_ms,
                r.p99_ms,
                r.errors
            );
        }
    }
    println!();
    drop(server);
    // The echo baseline: the same load against a bare streaming echo, run back to back.
    let echo_port = args.port + 1;
    let echo = Command::new(std::env::current_exe().unwrap())
        .args(["--echo-server", &echo_port.to_string()])
        .spawn()
        .unwrap();
    let echo_pid = echo.id();
    let _echo = Server(echo);
    let echo_url = format!("http://127.0.0.1:{echo_port}");
    wait_healthy(&echo_url).await;
    println!("| server | streams at 10 Hz | connections | opened | commands/s (target) | p50 ms | p99 ms | server RSS MB | errors |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for &n in &args.streams {
        let b = streams(&echo_url, n, args.connections, args.stream_s, echo_pid).await;
        println!(
            "| echo baseline | {n} | {} | {} | {:.0} ({}) | {:.3} | {:.3} | {:.1} | {} |",
            args.connections,
            b.opened,
            b.msgs_per_s,
            n * 10,
            b.p50_ms,
            b.p99_ms,
            b.rss_mb,
            b.errors
        );
        let (server, pid) = start_planner(&args.server_bin, &addr).await;
        let r = streams(&url, n, args.connections, args.stream_s, pid).await;
        drop(server);
        println!(
            "| intercept-planner | {n} | {} | {} | {:.0} ({}) | {:.3} | {:.3} | {:.1} | {} |",
            args.connections,
            r.opened,
            r.msgs_per_s,
            n * 10,
            r.p50_ms,
            r.p99_ms,
            r.rss_mb,
            r.errors
        );
    }
}
