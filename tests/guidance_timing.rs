//! Guidance in time over the real server on loopback (issue 10, item 1): commands say when they
//! act and until when they stand, stale telemetry gets a hold, a silent stream gets a hold and
//! ends, and the carrier's estimator reports its estimate.

mod common;

use common::guidance_setup as setup;
use common::server::TestServer;
use intercept_planner::client;
use intercept_planner::service::pb::{self, guidance_request::Kind, GuidanceRequest};
use intercept_planner::service::server::ServerConfig;
use intercept_planner::service::Limits;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio_stream::StreamExt;
use tonic::Code;
use tonic_types::StatusExt;

fn telemetry(time_s: f64) -> GuidanceRequest {
    GuidanceRequest {
        kind: Some(Kind::Telemetry(common::telemetry(
            time_s,
            [0.0, 0.0],
            0.5,
            20.0,
            [800.0, -300.0],
            [6.0, 2.0],
        ))),
    }
}

fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_carry_their_validity_and_stale_telemetry_gets_a_hold() {
    let server = TestServer::start(ServerConfig::default()).await;
    let s = pb::GuidanceSetup {
        actuation_latency_s: Some(0.15),
        max_telemetry_age_s: Some(1.0),
        telemetry_clock: pb::TelemetryClock::Unix as i32,
        ..setup(pb::Law::OptimalFeedback, true, 1.0)
    };
    let mut c = client::connect(&server.url).await.unwrap();
    let (tx, mut replies) = common::open_guidance(&mut c, s, 4).await;
    // Measured 5 s ago on a clock shared with the server (this machine's): a hold, and the
    // stream goes on.
    tx.send(telemetry(unix_now_s() - 5.0)).await.unwrap();
    let hold = replies.next().await.unwrap().unwrap();
    assert_eq!(hold.phase, pb::Phase::Hold as i32, "{hold:?}");
    assert_eq!(hold.control, 0.0);
    assert!(
        hold.detail.contains("max_telemetry_age_s (1 s)"),
        "{hold:?}"
    );
    // Measured 0.1 s ago: a command, acting after the latency, standing for the age limit.
    let t = unix_now_s() - 0.1;
    tx.send(telemetry(t)).await.unwrap();
    let fresh = replies.next().await.unwrap().unwrap();
    assert_eq!(fresh.phase, pb::Phase::Aligning as i32, "{fresh:?}");
    assert_eq!(fresh.time_s, t);
    assert_eq!(fresh.valid_from_s, t + 0.15);
    assert_eq!(fresh.valid_until_s, t + 1.0);
    // Its age: 0.1 s plus loopback's fraction of a millisecond (and a busy machine's pause).
    assert!(
        fresh.telemetry_age_s >= 0.1 && fresh.telemetry_age_s < 0.6,
        "{fresh:?}"
    );
    tx.send(telemetry(unix_now_s())).await.unwrap();
    let again = replies.next().await.unwrap().unwrap();
    assert_eq!(again.phase, pb::Phase::Aligning as i32, "{again:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_stream_gets_a_hold_and_ends() {
    let server = TestServer::start(ServerConfig::default()).await;
    let s = pb::GuidanceSetup {
        silence_timeout_s: Some(0.3),
        ..setup(pb::Law::SptClosedLoop, true, 1.0)
    };
    let mut c = client::connect(&server.url).await.unwrap();
    let (tx, mut replies) = common::open_guidance(&mut c, s, 4).await;
    tx.send(telemetry(7.0)).await.unwrap();
    let first = replies.next().await.unwrap().unwrap();
    let t0 = Instant::now();
    assert_eq!(first.valid_until_s, 7.3);
    let hold = tokio::time::timeout(Duration::from_secs(5), replies.next())
        .await
        .expect("the silent stream ends")
        .unwrap()
        .unwrap();
    let waited = t0.elapsed();
    assert_eq!(hold.phase, pb::Phase::Hold as i32, "{hold:?}");
    assert!(
        hold.detail.contains("no fresh telemetry for 0.3 s"),
        "{hold:?}"
    );
    // On the client's clock: the last fresh measurement plus the silence.
    assert!(hold.time_s >= 7.29 && hold.time_s < 9.0, "{hold:?}");
    assert!(waited < Duration::from_secs(3), "{waited:?}");
    let end = replies.next().await.unwrap().unwrap_err();
    assert_eq!(end.code(), Code::DeadlineExceeded, "{end:?}");
    assert!(replies.next().await.is_none());
    drop(tx);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn timing_settings_are_checked_by_field() {
    let config = ServerConfig {
        limits: Limits {
            idle_timeout: Duration::from_secs(20),
            ..Limits::default()
        },
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let base = setup(pb::Law::SptClosedLoop, true, 1.0);
    for (s, field, rule) in [
        (
            pb::GuidanceSetup {
                silence_timeout_s: Some(30.0),
                ..base
            },
            "setup.silence_timeout_s",
            "must be at most the server's idle timeout, 20 s (got 30)",
        ),
        (
            pb::GuidanceSetup {
                actuation_latency_s: Some(0.5),
                max_telemetry_age_s: Some(0.5),
                ..base
            },
            "setup.max_telemetry_age_s",
            "must exceed actuation_latency_s (0.5 s)",
        ),
        (
            pb::GuidanceSetup {
                actuation_latency_s: Some(-0.01),
                ..base
            },
            "setup.actuation_latency_s",
            "must be in [0, 10] s (got -0.01)",
        ),
        (
            pb::GuidanceSetup {
                telemetry_clock: 7,
                ..base
            },
            "setup.telemetry_clock",
            "unknown value 7",
        ),
        (
            pb::GuidanceSetup {
                carrier_estimation: Some(pb::CarrierEstimation {
                    position_sigma_m: Some(0.0),
                    ..Default::default()
                }),
                ..base
            },
            "setup.carrier_estimation.position_sigma_m",
            "must be > 0",
        ),
        (
            pb::GuidanceSetup {
                carrier_estimation: Some(pb::CarrierEstimation {
                    max_velocity_sigma_mps: Some(-1.0),
                    ..Default::default()
                }),
                ..base
            },
            "setup.carrier_estimation.max_velocity_sigma_mps",
            "must be > 0 m/s (got -1)",
        ),
    ] {
        let e = c
            .stream_guidance(tokio_stream::iter([GuidanceRequest {
                kind: Some(Kind::Setup(s)),
            }]))
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        let v = e.get_details_bad_request().unwrap().field_violations;
        assert_eq!(v.len(), 1, "{v:?}");
        assert_eq!(v[0].field, field);
        assert!(v[0].description.starts_with(rule), "{v:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_carrier_estimate_comes_with_each_command() {
    let server = TestServer::start(ServerConfig::default()).await;
    let mut c = client::connect(&server.url).await.unwrap();
    let s = pb::GuidanceSetup {
        carrier_estimation: Some(pb::CarrierEstimation {
            position_sigma_m: Some(0.5),
            ..Default::default()
        }),
        ..setup(pb::Law::SptClosedLoop, true, 1.0)
    };
    // Positions only (the velocity unsent): a carrier at (6, 2) m/s seen at 10 Hz for 5 s.
    let msgs = std::iter::once(GuidanceRequest {
        kind: Some(Kind::Setup(s)),
    })
    .chain((0..50).map(|k| {
        let t = 0.1 * k as f64;
        let mut m = common::telemetry(
            t,
            [0.0, 0.0],
            0.5,
            20.0,
            [800.0 + 6.0 * t, -300.0 + 2.0 * t],
            [0.0, 0.0],
        );
        m.carrier.as_mut().unwrap().velocity_mps = None;
        GuidanceRequest {
            kind: Some(Kind::Telemetry(m)),
        }
    }));
    let replies: Vec<_> = c
        .stream_guidance(tokio_stream::iter(msgs))
        .await
        .unwrap()
        .into_inner()
        .collect::<Vec<_>>()
        .await;
    assert_eq!(replies.len(), 50);
    let last = replies.last().unwrap().as_ref().unwrap();
    let e = last.carrier_estimate.as_ref().expect("an estimate");
    let v = e.velocity_mps.as_ref().unwrap();
    // Noise-free positions: the filter's velocity converges to the truth well within its
    // reported uncertainty.
    let sv = e.velocity_sigma_mps.as_ref().unwrap();
    assert!((v.x - 6.0).abs() < 3.0 * sv.x + 0.05, "{e:?}");
    assert!((v.y - 2.0).abs() < 3.0 * sv.y + 0.05, "{e:?}");
    assert_eq!(e.position_covariance_m2.len(), 3);
    assert!(e.straight_probability > 0.0 && e.straight_probability <= 1.0);
}
