//! The command line: `serve` (the main job), `healthcheck`, and `plan`, `simulate`, `guide`,
//! `plan-fleet`, `figures` over the same core (offline) or against servers (`--server URL[,URL...]`).

mod batch;
mod figures;
mod fleet;
mod guide;
mod montecarlo;
mod output;
mod plan;
mod scenario;
mod serve;
mod simulate;
mod svg;
mod units;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::time::Duration;

pub type Error = Box<dyn std::error::Error + Send + Sync>;

#[derive(Parser)]
#[command(
    name = "intercept-planner",
    version,
    about = "Minimum-time intercept planning and guidance for landing a UAV on a moving drone carrier"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve intercept.v1 over gRPC (with health, reflection and Prometheus metrics).
    Serve(serve::Args),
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
    /// Plan an intercept offline, or on servers with --server.
    Plan(plan::Args),
    /// Decide a fleet's landings (which UAV on which carrier, in which slot, when) from CSV.
    PlanFleet(fleet::Args),
    /// Fly a scenario closed-loop in the simulator (offline, or on a server with --server).
    Simulate(simulate::Args),
    /// Play a vehicle against servers: stream telemetry, fly the commands, show progress.
    Guide(guide::Args),
    /// Fly every law over random scenarios with noisy, late telemetry and a turning carrier.
    Montecarlo(montecarlo::Args),
    /// Write the paper's figures (and the delta sweep) as SVG files into a folder.
    Figures {
        #[arg(long, default_value = "figures")]
        out: PathBuf,
    },
}

pub async fn run(cli: Cli) -> Result<i32, Error> {
    match cli.command {
        Command::Serve(args) => args.run().await,
        Command::Healthcheck { addr, timeout_ms } => {
            let ok = tokio::time::timeout(
                Duration::from_millis(timeout_ms),
                crate::client::health(&addr),
            )
            .await
            .map_err(|_| "health check timed out")??;
            println!("{}", if ok { "SERVING" } else { "NOT_SERVING" });
            Ok(if ok { 0 } else { 1 })
        }
        Command::Plan(args) => args.run().await,
        Command::PlanFleet(args) => args.run().await,
        Command::Simulate(args) => args.run().await,
        Command::Guide(args) => args.run().await,
        Command::Montecarlo(args) => args.run().await,
        Command::Figures { out } => {
            let written = figures::write_all(&out)?;
            for f in written {
                println!("{}", f.display());
            }
            Ok(0)
        }
    }
}
