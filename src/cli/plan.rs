//! `plan`: one scenario offline or on servers, or a batch file (`batch`).

use super::output::PlanOut;
use super::scenario::ScenarioArgs;
use super::units::Units;
use super::{batch, Error};
use crate::client::Replicas;
use crate::planner::{self, Method, PlanError, PlanRequest};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
    /// Capture no earlier than this, s from now (a landing slot): the exact optimum held to
    /// it (needs the exact method and --beta > 0).
    #[arg(long)]
    earliest_capture_time: Option<f64>,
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
}

impl Args {
    pub async fn run(self) -> Result<i32, Error> {
        let Self {
            scenario,
            method: m,
            samples,
            compare,
            earliest_capture_time,
            server,
            json,
            csv,
            batch,
        } = self;
        let servers = if server.is_empty() {
            None
        } else {
            Some(Replicas::new(&server)?)
        };
        let u = scenario.units;
        if let Some(path) = batch {
            return batch::run_batch(&path, u, m, &servers, json).await;
        }
        let sc = scenario.noted()?;
        let req = PlanRequest {
            scenario: sc,
            method: m,
            trajectory_samples: samples,
            compare_with_optimal: compare,
            carrier_turn_rate_radps: 0.0,
            earliest_capture_time_s: earliest_capture_time,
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
}

/// The outcome of one plan: a plan, or a reason it is not one.
pub(super) enum Outcome {
    Planned(Box<PlanOut>),
    Infeasible { cause: String, reason: String },
    Invalid(String),
}

pub(super) async fn plan_one(
    req: &PlanRequest,
    servers: &Option<Replicas>,
    u: Units,
) -> Result<Outcome, Error> {
    match servers {
        None => Ok(match planner::plan(req) {
            Ok(p) => Outcome::Planned(Box::new(PlanOut::from_plan(&p, u))),
            Err(PlanError::NoIntercept(n)) => Outcome::Infeasible {
                cause: n.code().into(),
                reason: n.to_string(),
            },
            Err(e @ (PlanError::NotConverged { .. } | PlanError::TurningCarrier { .. })) => {
                Outcome::Infeasible {
                    cause: "SOLVER_NOT_CONVERGED".into(),
                    reason: e.to_string(),
                }
            }
            Err(PlanError::Invalid(e)) => Outcome::Invalid(e.to_string()),
            Err(e @ PlanError::Deadline) => Outcome::Infeasible {
                cause: "DEADLINE_EXCEEDED".into(),
                reason: e.to_string(),
            },
        }),
        Some(r) => Ok(
            match r.plan(crate::service::convert::plan_request_pb(req)).await {
                Ok(reply) => Outcome::Planned(Box::new(PlanOut::from_reply(&reply, u))),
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
