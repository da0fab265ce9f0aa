//! The one mapping from domain errors to `tonic::Status`, with the rich error details of
//! google.rpc (BadRequest, ErrorInfo) that clients can read field by field.

use crate::feasibility::NoIntercept;
use crate::planner::PlanError;
use crate::problem::InvalidInput;
use std::collections::HashMap;
use tonic::{Code, Status};
use tonic_types::{ErrorDetails, StatusExt};

pub const DOMAIN: &str = "intercept.v1";
pub const REASON_INFEASIBLE: &str = "INTERCEPT_INFEASIBLE";
pub const REASON_NOT_CONVERGED: &str = "SOLVER_NOT_CONVERGED";

#[derive(Debug)]
pub enum ServiceError {
    Plan(PlanError),
    Invalid(InvalidInput),
    /// The deadline the client set, or the server's per-request budget, ran out.
    Deadline {
        budget: bool,
    },
    /// Refused at admission; `retry_after` is the wait the client should leave before retrying
    /// (sent as `google.rpc.RetryInfo`).
    Overloaded {
        what: &'static str,
        retry_after: Option<std::time::Duration>,
    },
    /// A stream's setup or its next message did not come in time.
    StreamTimeout(String),
    ShuttingDown,
}

impl From<PlanError> for ServiceError {
    fn from(e: PlanError) -> Self {
        Self::Plan(e)
    }
}

impl From<InvalidInput> for ServiceError {
    fn from(e: InvalidInput) -> Self {
        Self::Invalid(e)
    }
}

fn invalid(e: &InvalidInput) -> Status {
    let mut details = ErrorDetails::new();
    for v in &e.violations {
        details.add_bad_request_violation(v.field.clone(), v.rule.clone());
    }
    Status::with_error_details(Code::InvalidArgument, e.to_string(), details)
}

fn infeasible(n: &NoIntercept) -> Status {
    let mut meta = HashMap::from([("cause".to_string(), n.code().to_string())]);
    // A time that is not a number (a closing speed that rounds to zero) is left out: the
    // message words it, and replies carry no NaN or infinity.
    if let NoIntercept::BeyondHorizon { time_s } = n {
        if time_s.is_finite() {
            meta.insert("collision_course_time_s".into(), format!("{time_s}"));
        }
    }
    Status::with_error_details(
        Code::FailedPrecondition,
        n.to_string(),
        ErrorDetails::with_error_info(REASON_INFEASIBLE, DOMAIN, meta),
    )
}

/// A numerical outcome that is not an answer: INTERNAL with reason `SOLVER_NOT_CONVERGED` and
/// the number that says how far it got.
fn not_converged(e: &PlanError, key: &str, value: f64) -> Status {
    Status::with_error_details(
        Code::Internal,
        e.to_string(),
        ErrorDetails::with_error_info(
            REASON_NOT_CONVERGED,
            DOMAIN,
            HashMap::from([(key.to_string(), format!("{value:e}"))]),
        ),
    )
}

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Self {
        match e {
            ServiceError::Invalid(e) | ServiceError::Plan(PlanError::Invalid(e)) => invalid(&e),
            ServiceError::Plan(PlanError::NoIntercept(n)) => infeasible(&n),
            ServiceError::Plan(e @ PlanError::NotConverged { best_miss_m }) => {
                not_converged(&e, "best_miss_m", best_miss_m)
            }
            ServiceError::Plan(e @ PlanError::TurningCarrier { last_time_s }) => {
                not_converged(&e, "last_time_s", last_time_s)
            }
            ServiceError::Plan(PlanError::Deadline) => {
                Status::deadline_exceeded("the solve ran past its deadline")
            }
            ServiceError::Deadline { budget: false } => {
                Status::deadline_exceeded("the request's deadline passed before the solve finished")
            }
            ServiceError::Deadline { budget: true } => {
                Status::deadline_exceeded("the solve ran past the server's per-request budget")
            }
            ServiceError::Overloaded { what, retry_after } => {
                let message = format!("server at capacity: {what}");
                match retry_after {
                    Some(d) => Status::with_error_details(
                        Code::ResourceExhausted,
                        message,
                        ErrorDetails::with_retry_info(Some(
                            d.max(std::time::Duration::from_millis(1)),
                        )),
                    ),
                    None => Status::resource_exhausted(message),
                }
            }
            ServiceError::StreamTimeout(what) => Status::deadline_exceeded(what),
            ServiceError::ShuttingDown => {
                Status::unavailable("the server is shutting down; reconnect to another replica")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A collision course beyond the horizon by a closing speed that rounds to zero has no time
    /// to report: its ErrorInfo leaves the key out rather than send "inf" or "NaN".
    #[test]
    fn a_time_that_is_not_a_number_is_left_out_of_the_error_info() {
        for (time_s, kept) in [(f64::INFINITY, false), (f64::NAN, false), (2e7, true)] {
            let n = NoIntercept::BeyondHorizon { time_s };
            let status: Status = ServiceError::Plan(PlanError::NoIntercept(n)).into();
            assert_eq!(status.code(), Code::FailedPrecondition);
            let info = status.get_details_error_info().expect("ErrorInfo");
            assert_eq!(
                info.metadata.get("cause").map(String::as_str),
                Some("BEYOND_HORIZON")
            );
            assert_eq!(info.metadata.contains_key("collision_course_time_s"), kept);
            for text in info
                .metadata
                .values()
                .chain([&status.message().to_string()])
            {
                assert!(!text.contains("inf") && !text.contains("NaN"), "{text}");
            }
        }
    }
}
