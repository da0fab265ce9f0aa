//! The command line: `serve` (the main job), `healthcheck`, and `plan`, `simulate`, `guide`,
//! `figures` over the same core (offline) or against servers (`--server URL[,URL...]`).

mod batch;
mod figures;
mod output;
mod svg;
mod units;

use crate::client::{GuidanceSession, Replicas};
use crate::dynamics::point_mass::Vehicle;
use crate::frames::{CarrierState, UavState};
use crate::guidance::session::SessionSetup;
use crate::guidance::LawKind;
use crate::planner::{self, Method, PlanError, PlanRequest};
use crate::problem::Scenario;
use crate::service::pb;
use crate::service::server::{serve, shutdown_signal, ServerConfig};
use crate::service::Limits;
use crate::simulation::scenario::{Model, Simulation, SimulationRequest};
use clap::{Args, Parser, Subcommand, ValueEnum};
use nalgebra::Vector2;
use output::PlanOut;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use units::Units;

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

#[derive(Clone, Copy, ValueEnum)]
enum ModelArg {
    Kinematic,
    PointMass,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum Example {
    /// The paper's geometry (feet) with Table I's two speeds swapped: as printed it admits no
    /// intercept.
    Paper,
}

#[derive(Args, Clone)]
struct ScenarioArgs {
    /// A built-in scenario; other flags override its values.
    #[arg(long, value_enum)]
    example: Option<Example>,
    /// Length unit of inputs and outputs (speeds per second).
    #[arg(long, value_enum, default_value = "m")]
    units: Units,
    #[arg(long, allow_negative_numbers = true)]
    uav_x: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    uav_y: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    uav_heading_rad: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    uav_speed: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_x: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_y: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_vx: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    carrier_vy: Option<f64>,
    /// Minimum turn radius R_c.
    #[arg(long, allow_negative_numbers = true)]
    turn_radius: Option<f64>,
    /// R_c as a fraction of the initial range (the paper's delta), instead of --turn-radius.
    #[arg(long, allow_negative_numbers = true)]
    delta: Option<f64>,
    /// beta in J = t_f + beta integral c^2.
    #[arg(long, allow_negative_numbers = true)]
    beta: Option<f64>,
    /// Add the hard bound |c| <= 1.
    #[arg(long)]
    hard: bool,
    #[arg(long, allow_negative_numbers = true)]
    capture_radius: Option<f64>,
}

#[derive(Subcommand)]
enum Command {
    /// Serve intercept.v1 over gRPC (with health, reflection and Prometheus metrics).
    Serve {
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
        #[arg(long, env = "INTERCEPT_LOG_FORMAT", value_enum, default_value = "text")]
        log_format: LogFormat,
        #[command(flatten)]
        limits: ServeLimits,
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
    /// Plan an intercept offline, or on servers with --server.
    Plan {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[arg(long, value_enum, default_value = "auto")]
        method: Method,
        /// Trajectory samples (uniform in time, both ends).
        #[arg(long, default_value_t = 0)]
        samples: u32,
        /// Also solve the exact problem for an SPT method.
        #[arg(long)]
        compare: bool,
        /// Plan on these servers (comma-separated URLs) instead of offline.
        #[arg(long, value_delimiter = ',')]
        server: Vec<String>,
        #[arg(long, conflicts_with = "csv")]
        json: bool,
        /// Print the trajectory as CSV.
        #[arg(long)]
        csv: bool,
        /// Plan every row of this CSV file (header: see the README); one output row per input.
        #[arg(long)]
        batch: Option<PathBuf>,
    },
    /// Fly a scenario closed-loop in the simulator (offline, or on a server with --server).
    Simulate {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[arg(long, value_enum, default_value = "spt-closed-loop")]
        law: LawKind,
        #[arg(long, value_enum, default_value = "kinematic")]
        model: ModelArg,
        #[arg(long, default_value_t = 0.01)]
        period_s: f64,
        #[arg(long, default_value_t = 0.0)]
        max_duration_s: f64,
        #[arg(long)]
        server: Option<String>,
        #[arg(long, conflicts_with = "csv")]
        json: bool,
        #[arg(long)]
        csv: bool,
    },
    /// Play a vehicle against servers: stream telemetry, fly the commands, show progress.
    Guide {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[arg(long, value_enum, default_value = "spt-closed-loop")]
        law: LawKind,
        #[arg(long, value_delimiter = ',', required = true)]
        server: Vec<String>,
        #[arg(long, default_value_t = 0.01)]
        period_s: f64,
        /// Pace telemetry in real time.
        #[arg(long)]
        realtime: bool,
        #[arg(long)]
        json: bool,
    },
    /// Write the paper's figures (and the delta sweep) as SVG files into a folder.
    Figures {
        #[arg(long, default_value = "figures")]
        out: PathBuf,
    },
}

impl ScenarioArgs {
    /// The scenario in metres, and what the example changed on the user's behalf. Every flag
    /// given overrides the example's value.
    fn scenario(&self) -> Result<(Scenario, Vec<String>), Error> {
        let u = self.units;
        let mut notes = vec![];
        if self.example.is_some() && self.uav_speed.is_none() && self.carrier_vx.is_none() {
            notes.push("example paper: Table I as printed (v_u = 45, v_d = 80 ft/s) admits no intercept; the two speeds are swapped (v_u = 80, v_d = 45 ft/s)".to_string());
        }
        // The example is in feet; in metres here, like everything inside.
        let ex = self.example.map(|_| {
            let mut s = crate::examples::paper_scenario(0.08);
            let ft = Units::Ft;
            s.uav.position_m = s.uav.position_m.map(|v| ft.to_m(v));
            s.uav.speed_mps = ft.to_m(s.uav.speed_mps);
            s.carrier.position_m = s.carrier.position_m.map(|v| ft.to_m(v));
            s.carrier.velocity_mps = s.carrier.velocity_mps.map(|v| ft.to_m(v));
            s
        });
        let pick = |flag: Option<f64>, example: Option<f64>, name: &str| -> Result<f64, Error> {
            flag.map(|x| u.to_m(x))
                .or(example)
                .ok_or_else(|| format!("missing --{name} (or use --example paper)").into())
        };
        let uav = UavState {
            position_m: Vector2::new(
                pick(self.uav_x, ex.map(|e| e.uav.position_m.x), "uav-x")?,
                pick(self.uav_y, ex.map(|e| e.uav.position_m.y), "uav-y")?,
            ),
            heading_rad: self
                .uav_heading_rad
                .or(ex.map(|e| e.uav.heading_rad))
                .ok_or("missing --uav-heading-rad")?,
            speed_mps: pick(self.uav_speed, ex.map(|e| e.uav.speed_mps), "uav-speed")?,
        };
        let carrier = CarrierState {
            position_m: Vector2::new(
                pick(
                    self.carrier_x,
                    ex.map(|e| e.carrier.position_m.x),
                    "carrier-x",
                )?,
                pick(
                    self.carrier_y,
                    ex.map(|e| e.carrier.position_m.y),
                    "carrier-y",
                )?,
            ),
            velocity_mps: Vector2::new(
                pick(
                    self.carrier_vx,
                    ex.map(|e| e.carrier.velocity_mps.x),
                    "carrier-vx",
                )?,
                pick(
                    self.carrier_vy,
                    ex.map(|e| e.carrier.velocity_mps.y),
                    "carrier-vy",
                )?,
            ),
        };
        let range = (carrier.position_m - uav.position_m).norm();
        let turn = match (self.turn_radius, self.delta, ex) {
            (Some(r), _, _) => u.to_m(r),
            (None, Some(d), _) => d * range,
            (None, None, Some(_)) => 0.08 * range,
            (None, None, None) => return Err("missing --turn-radius or --delta".into()),
        };
        let beta = self
            .beta
            .or(ex.map(|e| e.control_weight))
            .ok_or("missing --beta")?;
        Ok((
            Scenario {
                uav,
                carrier,
                min_turn_radius_m: turn,
                control_weight: beta,
                hard_control_bound: self.hard,
                capture_radius_m: self.capture_radius.map_or(0.0, |c| u.to_m(c)),
            },
            notes,
        ))
    }
}

fn vec2(v: Vector2<f64>) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x: v.x, y: v.y })
}

/// The outcome of one plan: a plan, or a reason it is not one.
enum Outcome {
    Planned(PlanOut),
    Infeasible { cause: String, reason: String },
    Invalid(String),
}

async fn plan_one(
    req: &PlanRequest,
    servers: &Option<Replicas>,
    u: Units,
) -> Result<Outcome, Error> {
    match servers {
        None => Ok(match planner::plan(req) {
            Ok(p) => Outcome::Planned(PlanOut::from_plan(&p, u)),
            Err(PlanError::NoIntercept(n)) => Outcome::Infeasible {
                cause: n.code().into(),
                reason: n.to_string(),
            },
            Err(e @ PlanError::NotConverged { .. }) => Outcome::Infeasible {
                cause: "SOLVER_NOT_CONVERGED".into(),
                reason: e.to_string(),
            },
            Err(PlanError::Invalid(e)) => Outcome::Invalid(e.to_string()),
            Err(e @ PlanError::Deadline) => Outcome::Infeasible {
                cause: "DEADLINE_EXCEEDED".into(),
                reason: e.to_string(),
            },
        }),
        Some(r) => Ok(
            match r.plan(crate::service::convert::plan_request_pb(req)).await {
                Ok((_, reply)) => Outcome::Planned(PlanOut::from_reply(&reply, u)),
                Err(s)
                    if s.code() == tonic::Code::FailedPrecondition
                        || s.code() == tonic::Code::Internal =>
                {
                    use tonic_types::StatusExt;
                    let cause = s
                        .get_details_error_info()
                        .and_then(|i| i.metadata.get("cause").cloned())
                        .unwrap_or_else(|| "SOLVER_NOT_CONVERGED".into());
                    Outcome::Infeasible {
                        cause,
                        reason: s.message().into(),
                    }
                }
                Err(s) if s.code() == tonic::Code::InvalidArgument => {
                    Outcome::Invalid(s.message().into())
                }
                Err(s) => return Err(Box::new(s)),
            },
        ),
    }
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
    /// Solves queued or running at once at most (plans, simulation chunks, optimal-feedback
    /// steps, on one worker per core); past it, RESOURCE_EXHAUSTED with a retry delay.
    #[arg(long, env = "INTERCEPT_MAX_CONCURRENT_SOLVES", default_value_t = defaults().limits.max_concurrent_solves as u64, value_parser = at_least_one())]
    max_concurrent_solves: u64,
    /// Per-request solve budget in milliseconds (also when the client sets no deadline).
    #[arg(long, env = "INTERCEPT_SOLVE_BUDGET_MS", default_value_t = defaults().limits.solve_budget.as_millis() as u64, value_parser = at_least_one())]
    solve_budget_ms: u64,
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

pub async fn run(cli: Cli) -> Result<i32, Error> {
    match cli.command {
        Command::Serve {
            listen,
            metrics_listen,
            no_metrics,
            log_format,
            limits,
        } => {
            init_logging(log_format);
            // Every file and limit checked before anything binds.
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
            serve(listener, metrics, config, shutdown_signal(), None).await?;
            tracing::info!("stopped");
            Ok(0)
        }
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
        Command::Plan {
            scenario,
            method: m,
            samples,
            compare,
            server,
            json,
            csv,
            batch,
        } => {
            let servers = if server.is_empty() {
                None
            } else {
                Some(Replicas::new(&server)?)
            };
            let u = scenario.units;
            if let Some(path) = batch {
                return batch::run_batch(&path, u, m, &servers, json).await;
            }
            let (sc, notes) = scenario.scenario()?;
            for n in &notes {
                eprintln!("note: {n}");
            }
            let req = PlanRequest {
                scenario: sc,
                method: m,
                trajectory_samples: samples,
                compare_with_optimal: compare,
            };
            match plan_one(&req, &servers, u).await? {
                Outcome::Planned(p) => {
                    let out = if json {
                        serde_json::to_string_pretty(&p)? + "\n"
                    } else if csv {
                        p.csv()?
                    } else {
                        p.table()
                    };
                    print!("{out}");
                    Ok(0)
                }
                Outcome::Infeasible { cause, reason } => {
                    if json {
                        println!(
                            "{}",
                            serde_json::json!({"status": "no_intercept", "cause": cause, "reason": reason})
                        );
                    } else {
                        println!("{reason}");
                    }
                    Ok(3)
                }
                Outcome::Invalid(msg) => {
                    eprintln!("{msg}");
                    Ok(2)
                }
            }
        }
        Command::Simulate {
            scenario,
            law: l,
            model,
            period_s,
            max_duration_s,
            server,
            json,
            csv,
        } => {
            let (sc, notes) = scenario.scenario()?;
            for n in &notes {
                eprintln!("note: {n}");
            }
            let u = scenario.units;
            let capture = if sc.capture_radius_m > 0.0 {
                sc.capture_radius_m
            } else {
                0.01 * (sc.carrier.position_m - sc.uav.position_m).norm()
            };
            let samples = simulate(
                &sc,
                capture,
                l,
                model,
                period_s,
                max_duration_s,
                server.as_deref(),
            )
            .await?;
            print_samples(&samples, u, json, csv)?;
            Ok(
                if samples
                    .last()
                    .is_some_and(|s| s.end == pb::SimulationEnd::Captured as i32)
                {
                    0
                } else {
                    4
                },
            )
        }
        Command::Guide {
            scenario,
            law: l,
            server,
            period_s,
            realtime,
            json,
        } => {
            let (sc, notes) = scenario.scenario()?;
            for n in &notes {
                eprintln!("note: {n}");
            }
            guide(&sc, scenario.units, l, &server, period_s, realtime, json).await
        }
        Command::Figures { out } => {
            let written = figures::write_all(&out)?;
            for f in written {
                println!("{}", f.display());
            }
            Ok(0)
        }
    }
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

async fn simulate(
    sc: &Scenario,
    capture_radius_m: f64,
    l: LawKind,
    model: ModelArg,
    period_s: f64,
    max_duration_s: f64,
    server: Option<&str>,
) -> Result<Vec<pb::SimulationSample>, Error> {
    let m = match model {
        ModelArg::Kinematic => Model::Kinematic,
        ModelArg::PointMass => Model::PointMass(Vehicle::default()),
    };
    match server {
        None => {
            let req = SimulationRequest {
                uav: sc.uav,
                carrier: sc.carrier,
                setup: SessionSetup {
                    min_turn_radius_m: sc.min_turn_radius_m,
                    control_weight: sc.control_weight,
                    hard_control_bound: sc.hard_control_bound,
                    law: l,
                    capture_radius_m,
                },
                model: m,
                sample_period_s: period_s,
                max_duration_s,
            };
            let sim = Simulation::new(&req)?;
            Ok(sim
                .map(|s| crate::service::convert::simulation_sample(&s))
                .collect())
        }
        Some(url) => {
            let mut c = crate::client::connect(url).await?;
            let req = pb::SimulateInterceptRequest {
                uav: Some(crate::service::convert::uav_pb(&sc.uav)),
                carrier: Some(crate::service::convert::carrier_pb(&sc.carrier)),
                limits: Some(pb::UavLimits {
                    min_turn_radius_m: sc.min_turn_radius_m,
                }),
                control_weight: sc.control_weight,
                hard_control_bound: sc.hard_control_bound,
                law: crate::service::convert::law_to_pb(l) as i32,
                capture_radius_m,
                model: match model {
                    ModelArg::Kinematic => pb::Model::Kinematic,
                    ModelArg::PointMass => pb::Model::PointMass,
                } as i32,
                sample_period_s: period_s,
                realtime: false,
                max_duration_s,
            };
            let mut stream = c.simulate_intercept(req).await?.into_inner();
            let mut out = vec![];
            while let Some(s) = stream.message().await? {
                out.push(s);
            }
            Ok(out)
        }
    }
}

fn end_name(e: i32) -> &'static str {
    match pb::SimulationEnd::try_from(e) {
        Ok(pb::SimulationEnd::Captured) => "captured",
        Ok(pb::SimulationEnd::ClosestApproach) => "closest approach",
        Ok(pb::SimulationEnd::TimeLimit) => "time limit",
        _ => "",
    }
}

fn print_samples(
    samples: &[pb::SimulationSample],
    u: Units,
    json: bool,
    csv: bool,
) -> Result<(), Error> {
    let l = u.label();
    let pos = |v: &Option<pb::UavState>| {
        v.as_ref()
            .and_then(|s| s.position_m)
            .map_or((f64::NAN, f64::NAN), |p| (u.in_units(p.x), u.in_units(p.y)))
    };
    if csv {
        let header = format!("time_s,uav_x_{l},uav_y_{l},uav_heading_rad,uav_speed_{l}ps,carrier_x_{l},carrier_y_{l},control,range_{l},thrust_n,angle_of_attack_rad,autopilot_limited,end");
        let rows = samples.iter().map(|s| {
            let (x, y) = pos(&s.uav);
            let c = s
                .carrier
                .and_then(|c| c.position_m)
                .map_or((f64::NAN, f64::NAN), |p| (u.in_units(p.x), u.in_units(p.y)));
            let uav = s.uav.unwrap_or_default();
            let cmd = s.command.clone().unwrap_or_default();
            [
                s.time_s,
                x,
                y,
                uav.heading_rad,
                u.in_units(uav.speed_mps),
                c.0,
                c.1,
                cmd.control,
                u.in_units(s.range_m),
                s.thrust_n,
                s.angle_of_attack_rad,
            ]
            .map(|v| v.to_string())
            .into_iter()
            .chain([s.autopilot_limited.to_string(), end_name(s.end).to_string()])
        });
        print!("{}", output::csv_text(header.split(','), rows)?);
        return Ok(());
    }
    let last = samples.last().ok_or("the simulation produced no sample")?;
    let limited = samples.iter().filter(|s| s.autopilot_limited).count();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "units": l, "end": end_name(last.end), "time_s": last.time_s, "final_range": u.in_units(last.range_m),
                "samples": samples.len(), "autopilot_limited_samples": limited,
            }))?
        );
    } else {
        println!("end                {}", end_name(last.end));
        println!("time               {:.4} s", last.time_s);
        println!("final range        {:.4} {l}", u.in_units(last.range_m));
        println!("samples            {}", samples.len());
        println!("autopilot limited  {limited} samples");
    }
    Ok(())
}

async fn guide(
    sc: &Scenario,
    u: Units,
    l: LawKind,
    servers: &[String],
    period_s: f64,
    realtime: bool,
    json: bool,
) -> Result<i32, Error> {
    let capture = if sc.capture_radius_m > 0.0 {
        sc.capture_radius_m
    } else {
        0.01 * (sc.carrier.position_m - sc.uav.position_m).norm()
    };
    let setup = pb::GuidanceSetup {
        limits: Some(pb::UavLimits {
            min_turn_radius_m: sc.min_turn_radius_m,
        }),
        control_weight: sc.control_weight,
        hard_control_bound: sc.hard_control_bound,
        law: crate::service::convert::law_to_pb(l) as i32,
        capture_radius_m: capture,
    };
    let mut session = GuidanceSession::new(Replicas::new(servers)?, setup);
    let (mut pos, mut psi, speed) = (sc.uav.position_m, sc.uav.heading_rad, sc.uav.speed_mps);
    let start = Instant::now();
    let r0 = (sc.carrier.position_m - pos).norm();
    let t_max = 100.0 * r0 / speed.max(1e-9) + 1000.0 * period_s;
    let mut k = 0u64;
    // The live progress line: drawn on a terminal only (no carriage returns in a log).
    let line = indicatif::ProgressBar::new_spinner();
    let (end, t_end, range_end) = loop {
        let t = k as f64 * period_s;
        let carrier = sc.carrier.position_m + sc.carrier.velocity_mps * t;
        let tel = pb::Telemetry {
            time_s: t,
            uav: Some(pb::UavState {
                position_m: vec2(pos),
                heading_rad: psi,
                speed_mps: speed,
            }),
            carrier: Some(pb::CarrierState {
                position_m: vec2(carrier),
                velocity_mps: vec2(sc.carrier.velocity_mps),
            }),
        };
        let cmd = session.command(tel).await?;
        if !json {
            line.set_message(format!(
                "t {t:8.3} s  range {:10.3} {}  time to go {:9.3} s  phase {:<12}",
                u.in_units(cmd.range_m),
                u.label(),
                cmd.time_to_go_s,
                format!(
                    "{:?}",
                    pb::Phase::try_from(cmd.phase).unwrap_or(pb::Phase::Unspecified)
                )
            ));
        }
        if cmd.phase == pb::Phase::Captured as i32 {
            break ("captured", t, cmd.range_m);
        }
        if t > t_max {
            break ("time limit", t, cmd.range_m);
        }
        // Fly one period with the commanded turn rate (exact arc).
        let w = cmd.turn_rate_radps;
        let h = period_s;
        if w.abs() < 1e-12 {
            pos += Vector2::new(psi.cos(), psi.sin()) * speed * h;
        } else {
            pos += Vector2::new(
                (psi + w * h).sin() - psi.sin(),
                psi.cos() - (psi + w * h).cos(),
            ) * (speed / w);
        }
        psi += w * h;
        k += 1;
        if realtime {
            let due = start + Duration::from_secs_f64(k as f64 * period_s);
            tokio::time::sleep_until(due.into()).await;
        }
    };
    if json {
        println!(
            "{}",
            serde_json::json!({"end": end, "time_s": t_end, "range": u.in_units(range_end), "units": u.label(), "failovers": session.failovers})
        );
    } else {
        line.finish_and_clear();
        println!(
            "{end} at {t_end:.3} s, range {:.4} {} ({} failovers)",
            u.in_units(range_end),
            u.label(),
            session.failovers
        );
    }
    Ok(if end == "captured" { 0 } else { 4 })
}
