//! Arbitrary bytes through PlanIntercept's path: decode, validate and convert
//! (`service::convert`), plan under a budget, convert back, map errors to a status. Asserts: no
//! panic; a refusal names at least one field and its rule; a reply carries no NaN or infinity.
#![no_main]

mod common;

use intercept_planner::dynamics::integrators::with_deadline;
use intercept_planner::planner;
use intercept_planner::service::status::ServiceError;
use intercept_planner::service::{convert, pb};
use libfuzzer_sys::fuzz_target;
use prost::Message;
use std::time::Instant;

fuzz_target!(|data: &[u8]| {
    let Ok(req) = pb::PlanInterceptRequest::decode(data) else {
        return;
    };
    let plan_req = match convert::plan_request(req) {
        Ok(r) => r,
        Err(e) => {
            assert!(!e.violations.is_empty(), "a refusal without a violation");
            for v in &e.violations {
                assert!(!v.field.is_empty() && !v.rule.is_empty(), "{v:?}");
            }
            return;
        }
    };
    let deadline = Instant::now() + common::SOLVE_BUDGET;
    match with_deadline(Some(deadline), || planner::plan_valid(&plan_req)) {
        Ok(plan) => common::assert_finite("a plan", &convert::plan_response(&plan)),
        Err(e) => {
            let status = tonic::Status::from(ServiceError::from(e));
            assert!(!status.message().is_empty());
        }
    }
});
