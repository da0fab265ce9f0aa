//! Containerised integration tests across three replicas (run by docker/test.sh, which builds
//! the image; ignored by a plain `cargo test`): once with client-side balancing (the client
//! library over the three addresses) and once through nginx's `grpc_pass` (an L7 balancer on
//! the host, Debian's package, config in docker/nginx/). Every address used is a port
//! published on 127.0.0.1.

mod common;

use intercept_planner::client::{GuidanceSession, Replicas};
use intercept_planner::service::pb;
use std::net::SocketAddr;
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

/// A loopback port free now (the replicas publish fixed ports, so that a restarted replica
/// comes back where the balancer expects it).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Three replicas on a private network, removed on drop.
struct Cluster {
    names: Vec<String>,
    network: String,
    grpc: Vec<SocketAddr>,
    metrics: Vec<SocketAddr>,
}

impl Cluster {
    fn start(image: &str) -> Self {
        let tag = format!("ipt-{}-{}", std::process::id(), free_port());
        let network = format!("{tag}-net");
        docker(&["network", "create", &network]).expect("create the network");
        let mut cluster = Self {
            names: vec![],
            network,
            grpc: vec![],
            metrics: vec![],
        };
        for k in 1..=3 {
            let name = format!("{tag}-{k}");
            let grpc = SocketAddr::from(([127, 0, 0, 1], free_port()));
            let metrics = SocketAddr::from(([127, 0, 0, 1], free_port()));
            docker(&[
                "run",
                "-d",
                "--name",
                &name,
                "--network",
                &cluster.network,
                "-p",
                &format!("{grpc}:50051"),
                "-p",
                &format!("{metrics}:9464"),
                image,
            ])
            .expect("start a replica");
            cluster.names.push(name);
            cluster.grpc.push(grpc);
            cluster.metrics.push(metrics);
        }
        cluster
    }

    fn urls(&self) -> Vec<String> {
        self.grpc.iter().map(|a| format!("http://{a}")).collect()
    }

    async fn wait_healthy(&self, i: usize) {
        let url = format!("http://{}", self.grpc[i]);
        let t = Instant::now();
        while !intercept_planner::client::health(&url)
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

    async fn wait_all_healthy(&self) {
        for i in 0..self.names.len() {
            self.wait_healthy(i).await;
        }
    }

    fn kill(&self, i: usize) {
        docker(&["kill", &self.names[i]]).unwrap();
    }

    /// Starts a killed replica again, on the same ports.
    async fn restart(&self, i: usize) {
        docker(&["start", &self.names[i]]).unwrap();
        self.wait_healthy(i).await;
    }

    /// The replica with an open guidance stream (by its `intercept_active_streams` gauge).
    async fn serving_stream(&self) -> usize {
        for (i, m) in self.metrics.iter().enumerate() {
            let text = common::metrics_text(*m).await;
            let open = text
                .lines()
                .find_map(|l| l.strip_prefix("intercept_active_streams "))
                .and_then(|v| v.trim().parse::<f64>().ok());
            if open.is_some_and(|n| n >= 1.0) {
                return i;
            }
        }
        panic!("no replica reports an open guidance stream");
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

/// nginx on the host in front of the replicas, from docker/nginx/nginx.conf.template; stopped on
/// drop.
struct Nginx {
    child: std::process::Child,
    url: String,
    dir: std::path::PathBuf,
}

impl Nginx {
    fn start(upstreams: &[SocketAddr]) -> Self {
        let dir =
            std::env::temp_dir().join(format!("ipt-nginx-{}-{}", std::process::id(), free_port()));
        std::fs::create_dir_all(&dir).unwrap();
        let listen = SocketAddr::from(([127, 0, 0, 1], free_port()));
        let servers: String = upstreams
            .iter()
            .map(|a| format!("        server {a} max_fails=1 fail_timeout=2s;\n"))
            .collect();
        let template = include_str!("../docker/nginx/nginx.conf.template");
        let conf = template
            .replace("@PREFIX@", dir.to_str().unwrap())
            .replace("@LISTEN@", &listen.to_string())
            .replace("@UPSTREAMS@\n", &servers);
        let path = dir.join("nginx.conf");
        std::fs::write(&path, conf).unwrap();
        let nginx = std::env::var("NGINX").unwrap_or_else(|_| "nginx".into());
        // One process (no master and workers), so that killing it leaves nothing behind.
        let child = Command::new(&nginx)
            .args(["-g", "master_process off;"])
            .arg("-p")
            .arg(&dir)
            .arg("-c")
            .arg(&path)
            .spawn()
            .unwrap_or_else(|e| {
                panic!("{nginx}: {e} (docker/test.sh needs nginx: apt-get install nginx-light)")
            });
        Self {
            child,
            url: format!("http://{listen}"),
            dir,
        }
    }
}

impl Drop for Nginx {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if std::thread::panicking() {
            if let Ok(log) = std::fs::read_to_string(self.dir.join("error.log")) {
                eprintln!("nginx error.log:\n{log}");
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The paper's case at delta = 0.1 (an exact plan of about 1.4 ms, flight check included), so that
/// calls are in flight when a replica is stopped.
fn paper_request() -> pb::PlanInterceptRequest {
    common::paper_request(0.1, intercept_planner::planner::Method::Optimal, 200)
}

/// What a guidance flight saw.
struct Flight {
    captured: bool,
    killed: usize,
    resumed_after: Duration,
}

/// Flies the vehicle in the test on the session's commands; after 40 commands `kill` stops the
/// replica serving the stream (and returns which one it was).
async fn fly_and_kill<F, Fut>(session: &mut GuidanceSession, kill: F) -> Flight
where
    F: FnOnce(Option<usize>) -> Fut,
    Fut: std::future::Future<Output = usize>,
{
    let (speed, dt) = (15.0, 0.1);
    let (mut x, mut y, mut psi) = (0.0f64, 0.0f64, 2.0f64);
    let mut kill = Some(kill);
    let mut killed: Option<(usize, Instant)> = None;
    let mut resumed_after = None;
    let mut captured = false;
    for k in 0..3000 {
        let t = k as f64 * dt;
        let telemetry =
            common::telemetry(t, [x, y], psi, speed, [400.0 + 6.0 * t, -150.0], [6.0, 0.0]);
        let cmd = session.command(telemetry).await.expect("guidance goes on");
        if let Some((_, at)) = killed {
            resumed_after.get_or_insert(at.elapsed());
        }
        if cmd.phase == pb::Phase::Captured as i32 {
            captured = true;
            break;
        }
        if k == 40 {
            let kill = kill.take().unwrap();
            let serving = kill(session.replica()).await;
            killed = Some((serving, Instant::now()));
        }
        for _ in 0..10 {
            let h = dt / 10.0;
            x += h * speed * (psi + 0.5 * h * cmd.turn_rate_radps).cos();
            y += h * speed * (psi + 0.5 * h * cmd.turn_rate_radps).sin();
            psi += h * cmd.turn_rate_radps;
        }
    }
    let (killed, _) = killed.expect("the replica was killed mid-flight");
    Flight {
        captured,
        killed,
        resumed_after: resumed_after.expect("guidance went on after the kill"),
    }
}

/// Optimal feedback, hard bound, beta 2, capture within 2 m.
fn guidance_setup() -> pb::GuidanceSetup {
    common::guidance_setup(pb::Law::OptimalFeedback, true, 2.0)
}

/// 200 plans in flight over `replicas`; `stop` is called 5 ms in. Every call must succeed with
/// the expected cost.
async fn plans_while(replicas: &Replicas, expected_cost: f64, stop: impl FnOnce()) {
    let mut calls = vec![];
    for _ in 0..200 {
        let r = replicas.clone();
        calls.push(tokio::spawn(async move { r.plan(paper_request()).await }));
    }
    tokio::time::sleep(Duration::from_millis(5)).await;
    stop();
    for c in calls {
        let r = c.await.unwrap().expect("no call is lost");
        assert_eq!(r.cost, expected_cost);
    }
}

/// Exact solves a replica has run (its `intercept_solver_runs_total`, all methods).
/// Plans a replica has answered OK, from its metrics (one count per call, whatever solvers the
/// plan ran).
async fn plans_answered(metrics: SocketAddr) -> f64 {
    common::metrics_text(metrics)
        .await
        .lines()
        .filter(|l| {
            l.starts_with("grpc_server_handled_total{")
                && l.contains("grpc_method=\"PlanIntercept\"")
                && l.contains("grpc_code=\"OK\"")
        })
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs a Docker engine and the image: run docker/test.sh"]
async fn three_replicas_failover_and_drain() {
    let image =
        std::env::var("INTERCEPT_IMAGE").unwrap_or_else(|_| "intercept-planner:test".into());
    let cluster = Cluster::start(&image);
    cluster.wait_all_healthy().await;
    let replicas = Replicas::new(&cluster.urls()).unwrap();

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
    let mut session = GuidanceSession::new(replicas.clone(), guidance_setup());
    let flight = fly_and_kill(&mut session, |serving| {
        let serving = serving.unwrap();
        cluster.kill(serving);
        std::future::ready(serving)
    })
    .await;
    assert!(flight.captured, "the vehicle was not captured");
    assert_eq!(session.failovers, 1);
    assert_ne!(session.replica(), Some(flight.killed));
    assert!(
        flight.resumed_after < Duration::from_secs(1),
        "guidance resumed after {:?}",
        flight.resumed_after
    );
    println!(
        "guidance resumed on another replica {:?} after the kill",
        flight.resumed_after
    );

    // SIGTERM with unary calls in flight: none is lost (in-flight calls finish during the drain;
    // calls refused by the draining replica are retried on the other one).
    let live: Vec<usize> = (0..3).filter(|i| *i != flight.killed).collect();
    let target = live[0];
    let urls = cluster.urls();
    let pair = Replicas::new(&[urls[target].clone(), urls[live[1]].clone()]).unwrap();
    let other_before = plans_answered(cluster.metrics[live[1]]).await;
    plans_while(&pair, costs[0], || {
        docker(&["kill", "--signal", "TERM", &cluster.names[target]]).unwrap();
    })
    .await;
    let by_other = plans_answered(cluster.metrics[live[1]]).await - other_before;
    assert!(
        by_other < 200.0,
        "the draining replica served none of the calls (the other ran {by_other})"
    );
    let code = docker(&["wait", &cluster.names[target]]).unwrap();
    assert_eq!(code, "0", "the replica did not drain cleanly");
    println!(
        "SIGTERM during 200 calls: {} served by the draining replica, {by_other} by the other, exit code {code}",
        200.0 - by_other
    );
}

/// The same failures through nginx: the client knows one address, the balancer's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs a Docker engine, nginx and the image: run docker/test.sh"]
async fn through_nginx_kill_drain_and_resume() {
    let image =
        std::env::var("INTERCEPT_IMAGE").unwrap_or_else(|_| "intercept-planner:test".into());
    let cluster = Cluster::start(&image);
    cluster.wait_all_healthy().await;
    let nginx = Nginx::start(&cluster.grpc);
    let balancer = Replicas::new(std::slice::from_ref(&nginx.url)).unwrap();
    let t = Instant::now();
    let expected = loop {
        match balancer.plan(paper_request()).await {
            Ok(r) => break r.cost,
            // nginx may still be starting.
            Err(_) if t.elapsed() < Duration::from_secs(10) => {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(e) => panic!("no plan through nginx: {e}"),
        }
    };
    // Round-robin behind the balancer: every replica serves, all with the same answer.
    plans_while(&balancer, expected, || ()).await;
    let mut per_replica = vec![];
    for m in &cluster.metrics {
        per_replica.push(plans_answered(*m).await);
    }
    assert!(
        per_replica.iter().all(|n| *n > 0.0),
        "plans per replica {per_replica:?}"
    );
    println!("through nginx: plans per replica {per_replica:?}");

    // Guidance through the balancer; the replica serving the stream (found by its metrics) is
    // killed mid-flight, and the session re-opens through the same address.
    let mut session = GuidanceSession::new(balancer.clone(), guidance_setup());
    let flight = fly_and_kill(&mut session, |_| async {
        let serving = cluster.serving_stream().await;
        cluster.kill(serving);
        serving
    })
    .await;
    assert!(flight.captured, "the vehicle was not captured");
    assert_eq!(session.failovers, 1);
    assert!(
        flight.resumed_after < Duration::from_secs(1),
        "guidance resumed after {:?}",
        flight.resumed_after
    );
    println!(
        "through nginx: guidance resumed {:?} after replica {} was killed",
        flight.resumed_after, flight.killed
    );
    cluster.restart(flight.killed).await;

    // A replica killed with 200 plans in flight: no call fails (nginx passes calls that could
    // not be served to the next replica; the client retries UNAVAILABLE, planning being
    // idempotent).
    let victim = (flight.killed + 1) % 3;
    plans_while(&balancer, expected, || cluster.kill(victim)).await;
    println!("through nginx: replica {victim} killed during 200 calls, none failed");
    cluster.restart(victim).await;

    // A replica drained with SIGTERM under the same load: none fails, and it exits 0.
    let drained = (victim + 1) % 3;
    plans_while(&balancer, expected, || {
        docker(&["kill", "--signal", "TERM", &cluster.names[drained]]).unwrap();
    })
    .await;
    let code = docker(&["wait", &cluster.names[drained]]).unwrap();
    assert_eq!(code, "0", "the replica did not drain cleanly");
    println!("through nginx: replica {drained} drained during 200 calls, none failed, exit {code}");
}
