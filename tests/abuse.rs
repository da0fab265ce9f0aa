//! The server under abuse (issue 9's measured failures), on loopback, bounded in time and count:
//! each test is one way a few cheap requests used to take the service down for everyone.

mod common;

use common::server::TestServer;
use intercept_planner::client;
use intercept_planner::service::incoming::ConnectionLimits;
use intercept_planner::service::pb::{self, guidance_request::Kind, GuidanceRequest};
use intercept_planner::service::server::ServerConfig;
use intercept_planner::service::Limits;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::StreamExt;
use tonic::Code;

fn v(x: f64, y: f64) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x, y })
}

fn simulation(
    sample_period_s: f64,
    realtime: bool,
    max_duration_s: f64,
) -> pb::SimulateInterceptRequest {
    // Capture radius small: the flight runs to its closest approach, long enough to hold a stream.
    common::simulation_request(
        pb::Model::PointMass,
        0.01,
        sample_period_s,
        realtime,
        max_duration_s,
    )
}

fn paper_plan() -> pb::PlanInterceptRequest {
    common::paper_request(0.08, intercept_planner::planner::Method::Auto, 0)
}

/// Plans still answer promptly: `n` in a row, each within `within`.
async fn plans_still_answer(url: &str, n: usize, within: Duration) {
    let mut c = client::connect(url).await.unwrap();
    for _ in 0..n {
        let t0 = Instant::now();
        let r = tokio::time::timeout(within, c.plan_intercept(paper_plan())).await;
        let r = r
            .expect("a plan within the bound")
            .expect("a plan answers OK");
        assert!(r.into_inner().optimal.is_some());
        assert!(t0.elapsed() < within);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_and_unread_simulations_hold_no_thread() {
    // Issue 9.1: 600 realtime simulations, then 600 whose client never reads, held open while
    // plans are made: before, either took every blocking thread and plans timed out.
    let server = TestServer::start(ServerConfig::default()).await;
    let mut held = vec![];
    // Realtime: each sends its first sample at once, the next ten seconds later.
    let c = client::connect(&server.url).await.unwrap();
    for _ in 0..600 {
        let mut c = c.clone();
        let mut s = c
            .simulate_intercept(simulation(10.0, true, 3000.0))
            .await
            .unwrap()
            .into_inner();
        assert!(s.next().await.unwrap().is_ok());
        held.push(s);
    }
    // Unread, on their own connection (unread data stalls the connection it shares, client
    // side): the server's flights wait at their first full buffer.
    let c = client::connect(&server.url).await.unwrap();
    for _ in 0..600 {
        let mut c = c.clone();
        let s = c
            .simulate_intercept(simulation(1e-3, false, 0.0))
            .await
            .unwrap()
            .into_inner();
        held.push(s);
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    plans_still_answer(&server.url, 20, Duration::from_secs(2)).await;
    drop(held);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sample_periods_that_underflow_or_overflow_are_refused() {
    // Issue 9.6: 5e-324 s underflowed the time step (samples without end); a realtime period of
    // 1e19 s panicked in the pacing and the client saw OK with one sample.
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    for (period, realtime, field) in [
        (5e-324, false, "sample_period_s"),
        (1e-9, true, "sample_period_s"),
        (1.85e19, true, "sample_period_s"),
        (1e6, true, "sample_period_s"),
    ] {
        let e = c
            .simulate_intercept(simulation(period, realtime, 0.0))
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{period}: {e:?}");
        assert!(
            common::violation_fields(&e).iter().any(|f| f == field),
            "{period}: {e:?}"
        );
    }
    // A realtime flight longer than the bound is refused by its duration.
    let e = c
        .simulate_intercept(simulation(1.0, true, 1e5))
        .await
        .unwrap_err();
    assert_eq!(common::violation_fields(&e), ["max_duration_s"], "{e:?}");
    // The sample cap holds whatever the period: a flight at the shortest period ends, marked.
    let samples: Vec<_> = c
        .simulate_intercept(simulation(1e-4, false, 0.0))
        .await
        .unwrap()
        .into_inner()
        .collect()
        .await;
    assert!(samples.len() <= 100_000, "{}", samples.len());
    let last = samples.last().unwrap().as_ref().unwrap();
    assert_ne!(last.end, pb::SimulationEnd::Unspecified as i32);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn magnitudes_outside_the_domain_are_invalid_argument() {
    // Issue 9.7: speeds above ~1e154 gave INTERNAL, positions of 1e300 "would take NaN s".
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let mut req = paper_plan();
    req.uav.as_mut().unwrap().speed_mps = 1e155;
    req.carrier.as_mut().unwrap().position_m = v(1e300, 0.0);
    let e = c.plan_intercept(req).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert_eq!(
        common::violation_fields(&e),
        ["uav.speed_mps", "carrier.position_m.x"],
        "{e:?}"
    );
}

fn setup_msg() -> GuidanceRequest {
    GuidanceRequest {
        kind: Some(Kind::Setup(common::guidance_setup(
            pb::Law::SptClosedLoop,
            false,
            1.0,
        ))),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_without_setup_or_gone_silent_are_ended_and_free_their_slot() {
    // Issue 9.3: streams that never sent their setup were held forever against --max-streams.
    let config = ServerConfig {
        limits: Limits {
            max_streams: 1,
            setup_timeout: Duration::from_secs(1),
            idle_timeout: Duration::from_secs(1),
            ..Limits::default()
        },
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let mut c = client::connect(&server.url).await.unwrap();
    // No setup: DEADLINE_EXCEEDED after the setup timeout.
    let (tx, rx) = mpsc::channel::<GuidanceRequest>(1);
    let t0 = Instant::now();
    let e = c
        .stream_guidance(ReceiverStream::new(rx))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(t0.elapsed() < Duration::from_secs(3));
    drop(tx);
    // The slot is free again; a setup then silence ends the stream after the idle timeout.
    let (tx, rx) = mpsc::channel(1);
    tx.send(setup_msg()).await.unwrap();
    let mut replies = c
        .stream_guidance(ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let hold = tokio::time::timeout(Duration::from_secs(3), replies.next())
        .await
        .expect("the idle stream ends")
        .unwrap()
        .unwrap();
    assert_eq!(hold.phase, pb::Phase::Hold as i32, "{hold:?}");
    let end = replies.next().await.unwrap().unwrap_err();
    assert_eq!(end.code(), Code::DeadlineExceeded, "{end:?}");
    drop(tx);
    // And the slot is free once more.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let (tx, rx) = mpsc::channel(1);
    tx.send(setup_msg()).await.unwrap();
    assert!(c.stream_guidance(ReceiverStream::new(rx)).await.is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_that_never_speak_are_closed_and_the_cap_holds() {
    // Issue 9.5: 500 connections that never sent the HTTP/2 preface stayed open forever.
    let config = ServerConfig {
        connections: ConnectionLimits {
            max_connections: 4,
            handshake_timeout: Duration::from_secs(1),
        },
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let mut silent = vec![];
    for _ in 0..8 {
        silent.push(tokio::net::TcpStream::connect(server.addr).await.unwrap());
    }
    // The first four hold every slot; the rest wait in the backlog. Within a few handshake
    // timeouts every silent connection has been accepted and closed by the server.
    let t0 = Instant::now();
    for s in silent.iter_mut() {
        // The server's SETTINGS may come first; then the end of the stream (or a reset).
        let closed = tokio::time::timeout(Duration::from_secs(10), async {
            let mut buf = [0u8; 256];
            loop {
                match tokio::io::AsyncReadExt::read(s, &mut buf).await {
                    Ok(0) | Err(_) => break,
                    Ok(_) => continue,
                }
            }
        })
        .await;
        assert!(closed.is_ok(), "the server closes a silent connection");
    }
    assert!(t0.elapsed() < Duration::from_secs(10));
    // A real client gets through once slots are free.
    plans_still_answer(&server.url, 3, Duration::from_secs(5)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_call_is_counted_with_its_spec_code_cancelled_ones_too() {
    // Issue 9.8: over-size messages were OUT_OF_RANGE (spec: RESOURCE_EXHAUSTED); cancelled
    // calls were missing from the metrics.
    let config = ServerConfig {
        max_message_bytes: 64,
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let mut big = paper_plan();
    big.trajectory_samples = 10;
    big.compare_with_optimal = true;
    let e = c.plan_intercept(big).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    // A guidance stream the client abandons mid-flight.
    let (tx, rx) = mpsc::channel(1);
    tx.send(setup_msg()).await.unwrap();
    let replies = c.stream_guidance(ReceiverStream::new(rx)).await.unwrap();
    drop(replies);
    drop(tx);
    // A guidance stream that ends normally (the client closes its side).
    let (tx, rx) = mpsc::channel(1);
    tx.send(setup_msg()).await.unwrap();
    drop(tx);
    let ended: Vec<_> = c
        .stream_guidance(ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner()
        .collect()
        .await;
    assert!(ended.is_empty());
    let t0 = Instant::now();
    loop {
        let m = common::metrics_text(server.metrics_addr).await;
        let count = |method: &str, code: &str| -> u64 {
            let key = format!(
                "grpc_server_handled_total{{grpc_service=\"intercept.v1.InterceptPlanner\",grpc_method=\"{method}\",grpc_code=\"{code}\"}} "
            );
            m.lines()
                .find_map(|l| l.strip_prefix(&key))
                .map_or(0, |n| n.parse().unwrap())
        };
        // The abandoned stream is Cancelled when the client's reset arrives first, and Ok when
        // the server reads the end of the client's side first and ends the stream itself (the
        // two race on loopback; seen both under load): either way it is counted.
        let guidance = count("StreamGuidance", "CANCELLED") + count("StreamGuidance", "OK");
        if count("PlanIntercept", "RESOURCE_EXHAUSTED") == 1
            && guidance == 2
            && count("StreamGuidance", "OK") >= 1
        {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "{m}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spt_plans_overtake_a_queue_of_exact_plans() {
    // Issue 9.1: "cheap calls are not starved by expensive ones". 800 exact plans (half a
    // millisecond each or more, on two workers: >= 200 ms of queued work, inside the queue's
    // 1,024) are sent at once over four connections; SPT plans sent behind them go first (the
    // pool's quick lane).
    use intercept_planner::planner::Method;
    let server = TestServer::start(ServerConfig::default()).await;
    let mut flood = tokio::task::JoinSet::new();
    let answered = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    for _ in 0..4 {
        let c = client::connect(&server.url).await.unwrap();
        for _ in 0..200 {
            let (mut c, answered) = (c.clone(), answered.clone());
            flood.spawn(async move {
                let r = c.plan_intercept(common::paper_request(0.08, Method::Optimal, 0));
                r.await.expect("an exact plan answers OK");
                answered.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            });
        }
    }
    // Let the flood reach the server's queue.
    tokio::time::sleep(Duration::from_millis(30)).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let mut spt = common::paper_request(0.08, Method::SptClosedLoop, 0);
    spt.compare_with_optimal = false;
    let mut slowest = Duration::ZERO;
    for _ in 0..10 {
        let t0 = Instant::now();
        c.plan_intercept(spt.clone()).await.expect("an SPT plan");
        slowest = slowest.max(t0.elapsed());
    }
    // Each SPT plan waits at most for the job each worker is running (a few ms); 100 ms allows
    // for this machine's timer and scheduling noise (tens of ms at p99) and is still half the
    // queue it overtook.
    let exact_pending = 800 - answered.load(std::sync::atomic::Ordering::SeqCst);
    println!(
        "ten SPT plans, the slowest {slowest:?}, with {exact_pending} exact plans still pending"
    );
    assert!(
        slowest < Duration::from_millis(100),
        "an SPT plan took {slowest:?}"
    );
    // And they did overtake: most exact plans were still queued when the last SPT plan answered.
    assert!(
        exact_pending > 200,
        "only {exact_pending} exact plans still pending"
    );
    while let Some(r) = flood.join_next().await {
        r.unwrap();
    }
}
