//! `intercept-planner`: the server (`serve`, the main job), its container health check, and the
//! command-line tools over the same core.

use clap::{Parser, Subcommand, ValueEnum};
use intercept_planner::service::server::{serve, shutdown_signal, ServerConfig};
use intercept_planner::service::Limits;
use std::net::SocketAddr;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "intercept-planner",
    version,
    about = "Minimum-time intercept planning and guidance for landing a UAV on a moving drone carrier"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum LogFormat {
    Text,
    Json,
}

#[derive(Subcommand)]
enum Command {
    /// Serve intercept.v1 over gRPC (with health, reflection and Prometheus metrics).
    Serve {
        #[arg(long, env = "INTERCEPT_LISTEN", default_value = "127.0.0.1:50051")]
        listen: SocketAddr,
        /// Prometheus metrics over HTTP; "off" disables them.
        #[arg(
            long,
            env = "INTERCEPT_METRICS_LISTEN",
            default_value = "127.0.0.1:9464"
        )]
        metrics_listen: String,
        #[arg(long, env = "INTERCEPT_LOG_FORMAT", value_enum, default_value = "text")]
        log_format: LogFormat,
        /// Open guidance and simulation streams at most; past it, RESOURCE_EXHAUSTED.
        #[arg(long, env = "INTERCEPT_MAX_STREAMS", default_value_t = 20_000)]
        max_streams: usize,
        /// Plans solving at once at most; past it, RESOURCE_EXHAUSTED.
        #[arg(long, env = "INTERCEPT_MAX_CONCURRENT_SOLVES", default_value_t = 256)]
        max_concurrent_solves: usize,
        /// Per-request solve budget in milliseconds (also when the client sets no deadline).
        #[arg(long, env = "INTERCEPT_SOLVE_BUDGET_MS", default_value_t = 10_000)]
        solve_budget_ms: u64,
        #[arg(long, env = "INTERCEPT_MAX_MESSAGE_BYTES", default_value_t = 16 << 20)]
        max_message_bytes: usize,
        /// Longest graceful drain on SIGTERM/SIGINT, in seconds.
        #[arg(long, env = "INTERCEPT_DRAIN_TIMEOUT_S", default_value_t = 10)]
        drain_timeout_s: u64,
    },
    /// Exit 0 when the server at ADDR reports SERVING (for container health checks).
    Healthcheck {
        #[arg(
            long,
            env = "INTERCEPT_HEALTHCHECK_ADDR",
            default_value = "http://127.0.0.1:50051"
        )]
        addr: String,
        #[arg(long, default_value_t = 2000)]
        timeout_ms: u64,
    },
}

fn init_logging(format: LogFormat) {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    match Cli::parse().command {
        Command::Serve {
            listen,
            metrics_listen,
            log_format,
            max_streams,
            max_concurrent_solves,
            solve_budget_ms,
            max_message_bytes,
            drain_timeout_s,
        } => {
            init_logging(log_format);
            let listener = tokio::net::TcpListener::bind(listen).await?;
            let metrics = if metrics_listen == "off" {
                None
            } else {
                let m = tokio::net::TcpListener::bind(&metrics_listen).await?;
                tracing::info!(addr = %m.local_addr()?, "metrics on /metrics");
                Some(m)
            };
            let config = ServerConfig {
                limits: Limits {
                    max_concurrent_solves,
                    max_streams,
                    solve_budget: Duration::from_millis(solve_budget_ms),
                },
                max_message_bytes,
                drain_timeout: Duration::from_secs(drain_timeout_s),
            };
            serve(listener, metrics, config, shutdown_signal(), None).await?;
            tracing::info!("stopped");
            Ok(())
        }
        Command::Healthcheck { addr, timeout_ms } => {
            let ok = tokio::time::timeout(
                Duration::from_millis(timeout_ms),
                intercept_planner::client::health(&addr),
            )
            .await
            .map_err(|_| "health check timed out")??;
            if ok {
                println!("SERVING");
                Ok(())
            } else {
                eprintln!("NOT_SERVING");
                std::process::exit(1)
            }
        }
    }
}
