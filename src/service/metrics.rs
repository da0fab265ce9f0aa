//! Prometheus metrics: requests by method and code, latency histograms, active streams and
//! solver method counts, served as text on a plain HTTP port.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Mutex;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

const BUCKETS_S: [f64; 14] = [
    1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 1e-2, 2.5e-2, 5e-2, 0.1, 0.25, 0.5, 1.0, 5.0,
];

#[derive(Default)]
struct Histogram {
    counts: [u64; BUCKETS_S.len()],
    count: u64,
    sum_s: f64,
}

#[derive(Default)]
pub struct Metrics {
    requests: Mutex<BTreeMap<(&'static str, String), u64>>,
    latency: Mutex<BTreeMap<&'static str, Histogram>>,
    methods: Mutex<BTreeMap<&'static str, u64>>,
    pub active_streams: AtomicI64,
    pub guidance_commands: AtomicI64,
}

impl Metrics {
    pub fn observe(&self, method: &'static str, code: tonic::Code, elapsed: Duration) {
        *self
            .requests
            .lock()
            .unwrap()
            .entry((method, format!("{code:?}")))
            .or_default() += 1;
        let s = elapsed.as_secs_f64();
        let mut lat = self.latency.lock().unwrap();
        let h = lat.entry(method).or_default();
        for (i, b) in BUCKETS_S.iter().enumerate() {
            if s <= *b {
                h.counts[i] += 1;
            }
        }
        h.count += 1;
        h.sum_s += s;
    }

    pub fn solver_method(&self, name: &'static str) {
        *self.methods.lock().unwrap().entry(name).or_default() += 1;
    }

    pub fn render(&self) -> String {
        let mut out = String::new();
        out.push_str("# HELP intercept_requests_total Requests by gRPC method and status code.\n# TYPE intercept_requests_total counter\n");
        for ((m, c), n) in self.requests.lock().unwrap().iter() {
            let _ = writeln!(
                out,
                "intercept_requests_total{{method=\"{m}\",code=\"{c}\"}} {n}"
            );
        }
        out.push_str("# HELP intercept_request_duration_seconds Handler latency.\n# TYPE intercept_request_duration_seconds histogram\n");
        for (m, h) in self.latency.lock().unwrap().iter() {
            for (i, b) in BUCKETS_S.iter().enumerate() {
                let _ = writeln!(
                    out,
                    "intercept_request_duration_seconds_bucket{{method=\"{m}\",le=\"{b}\"}} {}",
                    h.counts[i]
                );
            }
            let _ = writeln!(
                out,
                "intercept_request_duration_seconds_bucket{{method=\"{m}\",le=\"+Inf\"}} {}",
                h.count
            );
            let _ = writeln!(
                out,
                "intercept_request_duration_seconds_sum{{method=\"{m}\"}} {}",
                h.sum_s
            );
            let _ = writeln!(
                out,
                "intercept_request_duration_seconds_count{{method=\"{m}\"}} {}",
                h.count
            );
        }
        out.push_str("# HELP intercept_solver_runs_total Plans by the method that ran.\n# TYPE intercept_solver_runs_total counter\n");
        for (m, n) in self.methods.lock().unwrap().iter() {
            let _ = writeln!(out, "intercept_solver_runs_total{{method=\"{m}\"}} {n}");
        }
        let _ = writeln!(
            out,
            "# HELP intercept_active_streams Open StreamGuidance and SimulateIntercept streams.\n# TYPE intercept_active_streams gauge\nintercept_active_streams {}",
            self.active_streams.load(Ordering::Relaxed)
        );
        let _ = writeln!(
            out,
            "# HELP intercept_guidance_commands_total Guidance commands sent.\n# TYPE intercept_guidance_commands_total counter\nintercept_guidance_commands_total {}",
            self.guidance_commands.load(Ordering::Relaxed)
        );
        out
    }
}

/// Serves `GET /metrics` (any path answers the same) over HTTP/1.1, one response per connection.
pub async fn serve(listener: TcpListener, metrics: std::sync::Arc<Metrics>) {
    loop {
        let Ok((mut sock, _)) = listener.accept().await else {
            continue;
        };
        let m = metrics.clone();
        tokio::spawn(async move {
            let mut buf = [0u8; 2048];
            let mut seen = Vec::new();
            // Read the request head (bounded), then answer.
            while !seen.windows(4).any(|w| w == b"\r\n\r\n") && seen.len() < 16 * 1024 {
                match tokio::time::timeout(Duration::from_secs(5), sock.read(&mut buf)).await {
                    Ok(Ok(n)) if n > 0 => seen.extend_from_slice(&buf[..n]),
                    _ => return,
                }
            }
            let body = m.render();
            let head = format!(
                "HTTP/1.1 200 OK\r\nContent-Type: text/plain; version=0.0.4\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                body.len()
            );
            let _ = sock.write_all(head.as_bytes()).await;
            let _ = sock.write_all(body.as_bytes()).await;
            let _ = sock.shutdown().await;
        });
    }
}
