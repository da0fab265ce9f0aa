//! Containerised integration tests across three replicas (run by docker/test.sh, which builds
//! the image; ignored by a plain `cargo test`). Every address used is a port published on
//! 127.0.0.1.

mod common;

use intercept_planner::client::{GuidanceSession, Replicas};
use intercept_planner::service::pb;
use std::process::Command;
use std::time::{Duration, Instant};

fn docker(args: &[&str]) -> Result<String, String> {
    let out = Command::new("docker")
        .args(args)
        .output()
        .map_err(|e| e.to_string())?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).trim().to_string())
    }
}

/// Three replicas on a private network, removed on drop.
struct Cluster {
    names: Vec<String>,
    network: String,
    urls: Vec<String>,
}

impl Cluster {
    fn start(image: &str) -> Self {
        let tag = format!("ipt-{}", std::process::id());
        let network = format!("{tag}-net");
        docker(&["network", "create", &network]).expect("create the network");
        let mut names = vec![];
        let mut urls = vec![];
        for k in 1..=3 {
            let name = format!("{tag}-{k}");
            docker(&[
                "run",
                "-d",
                "--name",
                &name,
                "--network",
                &network,
                "-p",
                "127.0.0.1::50051",
                image,
            ])
            .expect("start a replica");
            let port = docker(&["port", &name, "50051"]).unwrap();
            let hostport = port
                .lines()
                .find(|l| l.starts_with("127.0.0.1:"))
                .unwrap()
                .to_string();
            urls.push(format!("http://{hostport}"));
            names.push(name);
        }
        Self {
            names,
            network,
            urls,
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = docker(&["rm", "-f", n]);
        }
        let _ = docker(&["network", "rm", &self.network]);
    }
}

/// The paper's case at delta = 0.1 (an exact plan of about 1.4 ms, flight check included), so that
/// calls are in flight when a replica is stopped.
fn paper_request() -> pb::PlanInterceptRequest {
    common::paper_request(0.1, intercept_planner::planner::Method::Optimal, 200)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs a Docker engine and the image: run docker/test.sh"]
async fn three_replicas_failover_and_drain() {
    let image =
        std::env::var("INTERCEPT_IMAGE").unwrap_or_else(|_| "intercept-planner:test".into());
    let cluster = Cluster::start(&image);
    for url in &cluster.urls {
        let t = Instant::now();
        while !intercept_planner::client::health(url)
            .await
            .unwrap_or(false)
        {
            assert!(
                t.elapsed() < Duration::from_secs(20),
                "{url} did not become healthy"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    let replicas = Replicas::new(&cluster.urls).unwrap();

    // Plan through each replica: the same answer everywhere.
    let mut costs = vec![];
    for i in 0..3 {
        let r = replicas
            .client(i)
            .plan_intercept(paper_request())
            .await
            .unwrap()
            .into_inner();
        costs.push(r.cost);
    }
    assert!(costs.iter().all(|c| *c == costs[0]), "{costs:?}");

    // Guidance through the client library while the test flies the vehicle; the serving
    // replica is killed mid-flight.
    let setup = pb::GuidanceSetup {
        limits: Some(pb::UavLimits {
            min_turn_radius_m: 40.0,
        }),
        control_weight: 2.0,
        hard_control_bound: true,
        law: pb::Law::OptimalFeedback as i32,
        capture_radius_m: 2.0,
    };
    let mut session = GuidanceSession::new(replicas.clone(), setup);
    let v = |x, y| Some(pb::Vec2 { x, y });
    let (speed, dt) = (15.0, 0.1);
    let (mut x, mut y, mut psi) = (0.0f64, 0.0f64, 2.0f64);
    let mut killed: Option<(usize, Instant)> = None;
    let mut resumed_after = None;
    let mut captured = false;
    for k in 0..3000 {
        let t = k as f64 * dt;
        let telemetry = pb::Telemetry {
            time_s: t,
            uav: Some(pb::UavState {
                position_m: v(x, y),
                heading_rad: psi,
                speed_mps: speed,
            }),
            carrier: Some(pb::CarrierState {
                position_m: v(400.0 + 6.0 * t, -150.0),
                velocity_mps: v(6.0, 0.0),
            }),
        };
        let cmd = session.command(telemetry).await.expect("guidance goes on");
        if let Some((_, at)) = killed {
            resumed_after.get_or_insert(at.elapsed());
        }
        if cmd.phase == pb::Phase::Captured as i32 {
            captured = true;
            break;
        }
        if k == 40 {
            let serving = session.replica().unwrap();
            docker(&["kill", &cluster.names[serving]]).unwrap();
            killed = Some((serving, Instant::now()));
        }
        for _ in 0..10 {
            let h = dt / 10.0;
            x += h * speed * (psi + 0.5 * h * cmd.turn_rate_radps).cos();
            y += h * speed * (psi + 0.5 * h * cmd.turn_rate_radps).sin();
            psi += h * cmd.turn_rate_radps;
        }
    }
    let (dead, _) = killed.expect("the replica was killed mid-flight");
    assert!(captured, "the vehicle was not captured");
    assert_eq!(session.failovers, 1);
    assert_ne!(session.replica(), Some(dead));
    let resumed = resumed_after.unwrap();
    assert!(
        resumed < Duration::from_secs(1),
        "guidance resumed after {resumed:?}"
    );
    println!("guidance resumed on another replica {resumed:?} after the kill");

    // SIGTERM with unary calls in flight: none is lost (in-flight calls finish during the drain;
    // calls refused by the draining replica are retried on the other one).
    let live: Vec<usize> = (0..3).filter(|i| *i != dead).collect();
    let target = live[0];
    let pair =
        Replicas::new(&[cluster.urls[target].clone(), cluster.urls[live[1]].clone()]).unwrap();
    let mut calls = vec![];
    for _ in 0..200 {
        let pair = pair.clone();
        calls.push(tokio::spawn(
            async move { pair.plan(paper_request()).await },
        ));
    }
    tokio::time::sleep(Duration::from_millis(5)).await;
    docker(&["kill", "--signal", "TERM", &cluster.names[target]]).unwrap();
    let mut served = [0usize; 2];
    for c in calls {
        let (i, r) = c.await.unwrap().expect("no call is lost");
        assert_eq!(r.cost, costs[0]);
        served[i] += 1;
    }
    assert!(
        served[0] > 0,
        "the draining replica served none of the calls: {served:?}"
    );
    let code = docker(&["wait", &cluster.names[target]]).unwrap();
    assert_eq!(code, "0", "the replica did not drain cleanly");
    println!("SIGTERM during 200 calls: {served:?} served by (draining, other), exit code {code}");
}
