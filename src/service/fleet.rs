//! PlanFleet at the edge: the request read into the domain's `FleetRequest` (every bad field
//! named), the fleet planner's stages driven on the worker pool, and the schedule as the
//! protobuf.
//!
//! Each round of stage 1 (the assignment over what is known, a pool job; then the pairs it
//! needs planned, a pool job each) and stage 2 (each held re-plan, then a carrier's sequence)
//! are pool jobs in the solve lane, at most two per worker in flight at once: a large fleet
//! never fills the queue, and other calls' jobs interleave with its own. Dropping the call
//! drops the jobs (the pool stops them).

use super::convert::{carrier_pb, optimal_pb, uav_pb, Reader};
use super::pb;
use super::pool::{Lane, PoolError, WorkerPool};
use crate::fleet::{
    FleetCarrier, FleetPlan, FleetRequest, FleetUav, Objective, StageTimes, ValidFleet,
};
use crate::problem::{FieldViolation, InvalidInput};
use std::sync::Arc;
use std::time::Instant;
use tokio::task::JoinSet;

pub fn fleet_request(req: pb::PlanFleetRequest) -> Result<ValidFleet, InvalidInput> {
    let mut r = Reader::default();
    let uavs = req
        .uavs
        .into_iter()
        .enumerate()
        .map(|(i, u)| FleetUav {
            state: r.uav(&format!("uavs[{i}].state"), u.state),
            min_turn_radius_m: r.turn_radius(&format!("uavs[{i}].limits"), u.limits),
            control_weight: u.control_weight,
            hard_control_bound: u.hard_control_bound,
            id: u.id,
        })
        .collect();
    let mut straight = vec![];
    let carriers = req
        .carriers
        .into_iter()
        .enumerate()
        .map(|(j, c)| {
            if c.state
                .as_ref()
                .and_then(|s| s.turn_rate_radps)
                .is_some_and(|w| w != 0.0)
            {
                straight.push(FieldViolation {
                    field: format!("carriers[{j}].state.turn_rate_radps"),
                    rule: "must be unset or 0 in a fleet (carriers on straight tracks)".into(),
                });
            }
            FleetCarrier {
                state: r.carrier(&format!("carriers[{j}].state"), c.state),
                landing_slots: c.landing_slots,
                min_separation_s: c.min_separation_s,
                id: c.id,
            }
        })
        .collect();
    let objective = match pb::FleetObjective::try_from(req.objective) {
        Ok(pb::FleetObjective::LatestCapture) => Objective::LatestCapture,
        Ok(_) => Objective::SumOfCosts,
        Err(_) => {
            straight.push(FieldViolation {
                field: "objective".into(),
                rule: format!("unknown FleetObjective value {}", req.objective),
            });
            Objective::SumOfCosts
        }
    };
    let valid = r.finish(ValidFleet::new(FleetRequest {
        uavs,
        carriers,
        objective,
    }));
    match (straight.is_empty(), valid) {
        (true, v) => v,
        (false, Ok(_)) => Err(InvalidInput {
            violations: straight,
        }),
        (false, Err(mut e)) => {
            e.violations.extend(straight);
            Err(e)
        }
    }
}

/// Runs `f(k)` for `k` in `0..n` as pool jobs, at most `2 x workers` in flight, results in
/// order.
async fn on_pool<T: Send + 'static>(
    pool: &Arc<WorkerPool>,
    deadline: Instant,
    n: usize,
    f: Arc<dyn Fn(usize) -> T + Send + Sync>,
) -> Result<Vec<T>, PoolError> {
    let window = 2 * pool.workers().max(1);
    let mut jobs = JoinSet::new();
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    let mut next = 0;
    while next < n || !jobs.is_empty() {
        while next < n && jobs.len() < window {
            let (pool, f, k) = (pool.clone(), f.clone(), next);
            jobs.spawn(async move { (k, pool.run(Lane::Solve, deadline, move || f(k)).await) });
            next += 1;
        }
        let Some(done) = jobs.join_next().await else {
            break;
        };
        let (k, result) = done.map_err(|_| PoolError::Deadline)?;
        out[k] = Some(result?);
    }
    Ok(out
        .into_iter()
        .map(|t| t.expect("every job answered"))
        .collect())
}

/// The stages on the pool, by `deadline`.
pub async fn plan_on_pool(
    pool: &Arc<WorkerPool>,
    deadline: Instant,
    valid: ValidFleet,
) -> Result<FleetPlan, PoolError> {
    let valid = Arc::new(valid);
    let t0 = Instant::now();
    let v = valid.clone();
    let bounds = on_pool(
        pool,
        deadline,
        valid.request().uavs.len(),
        Arc::new(move |i| v.bounds_of(i)),
    )
    .await?;
    let bounds = Arc::new(bounds);
    let mut plans = valid.unplanned(&bounds);
    let mut assignment = std::time::Duration::ZERO;
    let assigned = loop {
        let (v, b, known) = (valid.clone(), bounds.clone(), Arc::new(plans.clone()));
        let ta = Instant::now();
        let (assigned, need) = pool
            .run(Lane::Solve, deadline, move || v.next(&b, &known))
            .await?;
        assignment += ta.elapsed();
        if need.is_empty() {
            break Arc::new(assigned);
        }
        let (v, pairs) = (valid.clone(), Arc::new(need.clone()));
        let planned = on_pool(
            pool,
            deadline,
            need.len(),
            Arc::new(move |k| v.plan_pair(pairs[k].0, pairs[k].1)),
        )
        .await?;
        for (&(i, j), plan) in need.iter().zip(planned) {
            plans[i][j] = Some(plan);
        }
    };
    let t2 = Instant::now();
    let plans = Arc::new(plans);
    let holds = Arc::new(valid.holds(&plans, &assigned));
    let (v, p, h) = (valid.clone(), plans.clone(), holds.clone());
    let solved = on_pool(
        pool,
        deadline,
        holds.len(),
        Arc::new(move |k| v.plan_hold(&p, h[k])),
    )
    .await?;
    // Each carrier's turns from the held plans: a re-plan the holds did not foresee (rare) runs
    // in its carrier's job.
    let (v, p, a, s) = (
        valid.clone(),
        plans.clone(),
        assigned.clone(),
        Arc::new(solved),
    );
    let turns = on_pool(
        pool,
        deadline,
        valid.request().carriers.len(),
        Arc::new(move |j| v.sequence_carrier(j, &p, &a, &holds, &s)),
    )
    .await?;
    let times = StageTimes {
        planning: (t2 - t0).saturating_sub(assignment),
        assignment,
        sequencing: t2.elapsed(),
    };
    Ok(valid.finish(&plans, &assigned, turns, times))
}

pub fn fleet_response(valid_request: &FleetRequest, plan: &FleetPlan) -> pb::PlanFleetResponse {
    let (uavs, carriers) = (&valid_request.uavs, &valid_request.carriers);
    pb::PlanFleetResponse {
        landings: plan
            .landings
            .iter()
            .map(|l| {
                let summary = crate::planner::summary(&l.plan, l.initial_range_m);
                pb::FleetLanding {
                    uav_id: uavs[l.uav].id.clone(),
                    carrier_id: carriers[l.carrier].id.clone(),
                    slot: l.slot,
                    capture_time_s: l.plan.time_s,
                    cost: l.plan.cost,
                    free_cost: l.free_cost,
                    free_capture_time_s: l.free_capture_time_s,
                    plan: Some(optimal_pb(&summary)),
                    collision_heading_rad: l.collision_heading_world_rad,
                }
            })
            .collect(),
        unassigned: plan
            .unassigned
            .iter()
            .map(|(i, u)| pb::FleetUnassigned {
                uav_id: uavs[*i].id.clone(),
                code: u.code().into(),
                reason: u.reason(carriers),
            })
            .collect(),
        objective: match plan.objective {
            Objective::SumOfCosts => pb::FleetObjective::SumOfCosts,
            Objective::LatestCapture => pb::FleetObjective::LatestCapture,
        } as i32,
        objective_value: plan.objective_value,
        lower_bound: plan.lower_bound,
        gap: plan.gap,
        pairs_planned: plan.pairs_planned as u32,
        pairs_feasible: plan.pairs_feasible as u32,
        planning_s: plan.times.planning.as_secs_f64(),
        assignment_s: plan.times.assignment.as_secs_f64(),
        sequencing_s: plan.times.sequencing.as_secs_f64(),
    }
}

/// A domain fleet request as the protobuf a client sends.
pub fn fleet_request_pb(req: &FleetRequest) -> pb::PlanFleetRequest {
    pb::PlanFleetRequest {
        uavs: req
            .uavs
            .iter()
            .map(|u| pb::FleetUav {
                id: u.id.clone(),
                state: Some(uav_pb(&u.state)),
                limits: Some(pb::UavLimits {
                    min_turn_radius_m: u.min_turn_radius_m,
                }),
                control_weight: u.control_weight,
                hard_control_bound: u.hard_control_bound,
            })
            .collect(),
        carriers: req
            .carriers
            .iter()
            .map(|c| pb::FleetCarrier {
                id: c.id.clone(),
                state: Some(carrier_pb(&c.state)),
                landing_slots: c.landing_slots,
                min_separation_s: c.min_separation_s,
            })
            .collect(),
        objective: match req.objective {
            Objective::SumOfCosts => pb::FleetObjective::SumOfCosts,
            Objective::LatestCapture => pb::FleetObjective::LatestCapture,
        } as i32,
    }
}
