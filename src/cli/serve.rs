//! `serve`: the service (the main job), its flags and their checks before anything binds.

use super::Error;
use crate::service::server::{serve, shutdown_signal, Listeners, ServerConfig};
use crate::service::Limits;
use clap::ValueEnum;
use std::net::SocketAddr;
use std::time::Duration;

#[derive(Clone, Copy, ValueEnum)]
enum LogFormat {
    Text,
    Json,
}

/// Where the metrics are served, if anywhere.
#[derive(Clone, Debug)]
enum MetricsListen {
    Off,
    At(String),
}

/// `--metrics-listen`: an address, or "off" (kept for the scripts that say it; `--no-metrics`
/// is the flag).
fn metrics_listen(s: &str) -> Result<MetricsListen, String> {
    match s {
        "off" => Ok(MetricsListen::Off),
        "" => Err("an address (host:port), or --no-metrics".into()),
        addr => Ok(MetricsListen::At(addr.into())),
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, env = "INTERCEPT_LISTEN", default_value = "127.0.0.1:50051")]
    listen: SocketAddr,
    /// Prometheus metrics over HTTP on this address ("off" is the same as --no-metrics).
    #[arg(
        long,
        env = "INTERCEPT_METRICS_LISTEN",
        default_value = "127.0.0.1:9464",
        value_parser = metrics_listen
    )]
    metrics_listen: MetricsListen,
    /// Serve no metrics.
    #[arg(long, env = "INTERCEPT_NO_METRICS", conflicts_with = "metrics_listen")]
    no_metrics: bool,
    /// A plaintext port that serves grpc.health.v1 alone (for probes that speak neither TLS
    /// nor tokens, such as the kubelet's gRPC probes); none by default.
    #[arg(long, env = "INTERCEPT_HEALTH_LISTEN")]
    health_listen: Option<SocketAddr>,
    #[arg(long, env = "INTERCEPT_LOG_FORMAT", value_enum, default_value = "text")]
    log_format: LogFormat,
    /// Export each call's span (method, code, time) over OTLP/gRPC to this collector, e.g.
    /// http://collector:4317; no export by default.
    #[arg(long, env = "INTERCEPT_OTLP_ENDPOINT")]
    otlp_endpoint: Option<String>,
    #[command(flatten)]
    limits: ServeLimits,
}

impl Args {
    pub async fn run(self) -> Result<i32, Error> {
        let Self {
            listen,
            metrics_listen,
            no_metrics,
            health_listen,
            log_format,
            otlp_endpoint,
            limits,
        } = self;
        // Every file and limit checked before anything binds.
        let otlp = otlp_endpoint
            .as_deref()
            .map(crate::service::otlp::OtlpExport::new)
            .transpose()?;
        init_logging(log_format, otlp.as_ref());
        let config = limits.config()?;
        let listener = tokio::net::TcpListener::bind(listen).await?;
        let metrics = match metrics_listen {
            _ if no_metrics => None,
            MetricsListen::Off => None,
            MetricsListen::At(addr) => {
                let m = tokio::net::TcpListener::bind(&addr).await?;
                tracing::info!(addr = %m.local_addr()?, "metrics on /metrics");
                Some(m)
            }
        };
        let health = match health_listen {
            Some(a) => Some(tokio::net::TcpListener::bind(a).await?),
            None => None,
        };
        let listeners = Listeners {
            grpc: listener,
            metrics,
            health,
        };
        let served = serve(listeners, config, shutdown_signal(), None).await;
        tracing::info!("stopped");
        if let Some(otlp) = otlp {
            // The last batch of spans, sent before the process ends.
            match tokio::task::spawn_blocking(move || otlp.shutdown()).await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => eprintln!("OTLP export: the last spans were not sent: {e}"),
                Err(e) => eprintln!("OTLP export: {e}"),
            }
        }
        served?;
        Ok(0)
    }
}

/// Logs to stderr (text or JSON lines), filtered by `RUST_LOG` (default `info`); and to the OTLP
/// export when there is one, the service's own spans at info and above whatever `RUST_LOG` says
/// (not the transport's, nor the exporter's own calls).
fn init_logging(format: LogFormat, otlp: Option<&crate::service::otlp::OtlpExport>) {
    use tracing_subscriber::layer::{Layer, SubscriberExt};
    use tracing_subscriber::util::SubscriberInitExt;
    let filter =
        || tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    let logs = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
    let logs = match format {
        LogFormat::Text => logs.with_filter(filter()).boxed(),
        LogFormat::Json => logs.json().with_filter(filter()).boxed(),
    };
    let spans = otlp.map(|o| {
        o.layer().with_filter(
            tracing_subscriber::filter::Targets::new()
                .with_target("intercept_planner", tracing::Level::INFO),
        )
    });
    tracing_subscriber::registry().with(logs).with(spans).init();
}

fn defaults() -> ServerConfig {
    ServerConfig::default()
}

/// A count or a time that must be at least 1 (zero is not a limit: it would refuse every call).
fn at_least_one() -> clap::builder::RangedU64ValueParser<u64> {
    clap::builder::RangedU64ValueParser::<u64>::new().range(1..)
}

/// The server's limits as flags; their defaults are `ServerConfig::default()`'s.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeLimits {
    /// Open guidance and simulation streams at most; past it, RESOURCE_EXHAUSTED.
    #[arg(long, env = "INTERCEPT_MAX_STREAMS", default_value_t = defaults().limits.max_streams as u64, value_parser = at_least_one())]
    max_streams: u64,
    /// Jobs queued ahead of a new one at most (plans, optimal-feedback steps, simulation chunks,
    /// on one worker per core; ahead: in its lane and the lanes served before it); past it,
    /// RESOURCE_EXHAUSTED with a retry delay.
    #[arg(long, env = "INTERCEPT_MAX_CONCURRENT_SOLVES", default_value_t = defaults().limits.max_concurrent_solves as u64, value_parser = at_least_one())]
    max_concurrent_solves: u64,
    /// Per-request solve budget in milliseconds (also when the client sets no deadline).
    #[arg(long, env = "INTERCEPT_SOLVE_BUDGET_MS", default_value_t = defaults().limits.solve_budget.as_millis() as u64, value_parser = at_least_one())]
    solve_budget_ms: u64,
    /// A PlanFleet call's budget in milliseconds (also when the client sets no deadline).
    #[arg(long, env = "INTERCEPT_FLEET_BUDGET_MS", default_value_t = defaults().limits.fleet_budget.as_millis() as u64, value_parser = at_least_one())]
    fleet_budget_ms: u64,
    /// A guidance stream must send its setup within this many seconds.
    #[arg(long, env = "INTERCEPT_SETUP_TIMEOUT_S", default_value_t = defaults().limits.setup_timeout.as_secs(), value_parser = at_least_one())]
    setup_timeout_s: u64,
    /// A guidance stream silent for this many seconds is ended (DEADLINE_EXCEEDED).
    #[arg(long, env = "INTERCEPT_IDLE_TIMEOUT_S", default_value_t = defaults().limits.idle_timeout.as_secs(), value_parser = at_least_one())]
    idle_timeout_s: u64,
    /// The longest a realtime simulation may last, in seconds.
    #[arg(long, env = "INTERCEPT_MAX_REALTIME_S", default_value_t = defaults().limits.max_realtime.as_secs(), value_parser = at_least_one())]
    max_realtime_s: u64,
    #[arg(long, env = "INTERCEPT_MAX_MESSAGE_BYTES", default_value_t = defaults().max_message_bytes as u64, value_parser = at_least_one())]
    max_message_bytes: u64,
    /// Longest graceful drain on SIGTERM/SIGINT, in seconds.
    #[arg(long, env = "INTERCEPT_DRAIN_TIMEOUT_S", default_value_t = defaults().drain_timeout.as_secs(), value_parser = at_least_one())]
    drain_timeout_s: u64,
    /// Open connections at most; past it new ones wait in the listen backlog.
    #[arg(long, env = "INTERCEPT_MAX_CONNECTIONS", default_value_t = defaults().connections.max_connections as u64, value_parser = at_least_one())]
    max_connections: u64,
    /// A connection that sends nothing within this many seconds of its accept is closed.
    #[arg(long, env = "INTERCEPT_HANDSHAKE_TIMEOUT_S", default_value_t = defaults().connections.handshake_timeout.as_secs(), value_parser = at_least_one())]
    handshake_timeout_s: u64,
    /// HTTP/2 concurrent streams per connection at most.
    #[arg(long, env = "INTERCEPT_MAX_CONCURRENT_STREAMS", default_value_t = defaults().max_concurrent_streams as u64, value_parser = clap::builder::RangedU64ValueParser::<u64>::new().range(1..=u32::MAX as u64))]
    max_concurrent_streams: u64,
    /// TLS: the server's certificate chain (PEM); with --tls-key.
    #[arg(long, env = "INTERCEPT_TLS_CERT", requires = "tls_key")]
    tls_cert: Option<std::path::PathBuf>,
    /// TLS: the server's private key (PEM).
    #[arg(long, env = "INTERCEPT_TLS_KEY", requires = "tls_cert")]
    tls_key: Option<std::path::PathBuf>,
    /// Mutual TLS: client certificates must chain to this CA (PEM); needs --tls-cert.
    #[arg(long, env = "INTERCEPT_TLS_CLIENT_CA", requires = "tls_cert")]
    tls_client_ca: Option<std::path::PathBuf>,
    /// Bearer tokens, one per line (optionally followed by the RPCs it may call); every call but
    /// health checks must carry one.
    #[arg(long, env = "INTERCEPT_AUTH_TOKENS_FILE")]
    auth_tokens_file: Option<std::path::PathBuf>,
    /// HTTP/2 keepalive PING interval, seconds; an unanswered PING closes the connection.
    #[arg(long, env = "INTERCEPT_KEEPALIVE_S", default_value_t = defaults().keepalive_interval.as_secs(), value_parser = at_least_one())]
    keepalive_s: u64,
}

impl ServeLimits {
    fn config(&self) -> Result<ServerConfig, Error> {
        let d = defaults();
        let read = |p: &std::path::Path| {
            std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))
        };
        let tls = match (&self.tls_cert, &self.tls_key) {
            (Some(c), Some(k)) => Some(crate::service::server::TlsPem {
                cert: read(c)?,
                key: read(k)?,
                client_ca: self.tls_client_ca.as_deref().map(read).transpose()?,
            }),
            _ => None,
        };
        let tokens = match &self.auth_tokens_file {
            Some(p) => Some(
                crate::service::auth::Tokens::parse(&read(p)?)
                    .map_err(|e| format!("{}: {e}", p.display()))?,
            ),
            None => None,
        };
        let config = ServerConfig {
            limits: Limits {
                max_concurrent_solves: self.max_concurrent_solves as usize,
                max_streams: self.max_streams as usize,
                solve_budget: Duration::from_millis(self.solve_budget_ms),
                fleet_budget: Duration::from_millis(self.fleet_budget_ms),
                setup_timeout: Duration::from_secs(self.setup_timeout_s),
                idle_timeout: Duration::from_secs(self.idle_timeout_s),
                max_realtime: Duration::from_secs(self.max_realtime_s),
            },
            max_message_bytes: self.max_message_bytes as usize,
            drain_timeout: Duration::from_secs(self.drain_timeout_s),
            connections: crate::service::incoming::ConnectionLimits {
                max_connections: self.max_connections as usize,
                handshake_timeout: Duration::from_secs(self.handshake_timeout_s),
            },
            max_concurrent_streams: self.max_concurrent_streams as u32,
            keepalive_interval: Duration::from_secs(self.keepalive_s),
            keepalive_timeout: d.keepalive_timeout,
            tls,
            tokens,
        };
        config.validate()?;
        Ok(config)
    }
}
