//! Fleets: which UAV lands on which carrier, in which slot, when.
//!
//! Two stages, each a function of plain data that the edges drive (the service on its worker
//! pool, the CLI and the benchmark on threads, `plan_fleet`):
//! 1. Planning and assignment, interleaved (`ValidFleet::next`): the assignment to landing slots
//!    is exact for the relaxation in which every slot costs a UAV its free optimum there
//!    (`assignment`): the most landings, then the least objective. A pair not planned yet
//!    stands in with proven lower bounds (the collision course's time: no path captures
//!    earlier; and its cost, at least the range to the capture point plus the least turn the
//!    path must make, `optimal::bound::least_cost`); the pairs the assignment uses are planned exactly
//!    (`optimal::solve`, checked like every plan) and the assignment is made again, until it
//!    uses planned pairs only. It is then optimal for the relaxation (every other assignment
//!    costs at least its value on bounds no higher than the truth), having planned a fraction
//!    of the pairs. Its objective is a proven lower bound on any schedule with as many
//!    landings.
//! 2. `ValidFleet::sequence_carrier`: per carrier, the order and the separated capture times,
//!    re-planning a UAV held to a later time exactly (`sequencing`, a heuristic order); the
//!    held re-plans of every carrier are known at once (`ValidFleet::holds`) and solved in
//!    parallel first (`ValidFleet::plan_hold`).
//!
//! `ValidFleet::finish` puts them together with the gap between the schedule and the bound.

pub mod assignment;
pub mod sequencing;

use crate::feasibility::collision_course;
use crate::frames::{CarrierState, UavState};
use crate::optimal::bound::{earliest_capture_s, least_cost, LEAST_COST_PIECES};
use crate::optimal::{self, ExactFailure, ExactSolution, FreePlan};
use crate::problem::{
    check_carrier, check_settings, check_uav, InvalidInput, Problem, Scenario, Violations,
};
use sequencing::{Hold, Turn, TurnFailure};
use std::time::{Duration, Instant};

/// The documented domain of a fleet request (the assignment is O(n^2 m) in the smaller and the
/// larger of UAVs and slots).
pub const MAX_FLEET_UAVS: usize = 1000;
pub const MAX_FLEET_CARRIERS: usize = 100;
pub const MAX_FLEET_PAIRS: usize = 50_000;
pub const MAX_LANDING_SLOTS: u32 = 64;
/// The sum of the carriers' slots.
pub const MAX_FLEET_SLOTS: usize = 1000;
pub const MAX_SEPARATION_S: f64 = 1e5;
pub const MAX_ID_LEN: usize = 128;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FleetUav {
    pub id: String,
    pub state: UavState,
    pub min_turn_radius_m: f64,
    /// `beta > 0`: a UAV held to a later capture needs it (with `beta = 0` every path that
    /// arrives at the time costs the same).
    pub control_weight: f64,
    pub hard_control_bound: bool,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FleetCarrier {
    pub id: String,
    pub state: CarrierState,
    /// Landings it takes, 1 to `MAX_LANDING_SLOTS`.
    pub landing_slots: u32,
    /// Least time between two captures on it, s.
    pub min_separation_s: f64,
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
pub enum Objective {
    /// The sum of the landed UAVs' costs.
    SumOfCosts,
    /// The latest capture time of the fleet (then the sum of costs).
    LatestCapture,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FleetRequest {
    pub uavs: Vec<FleetUav>,
    pub carriers: Vec<FleetCarrier>,
    pub objective: Objective,
}

/// A fleet request checked once, with every pair's problem in the relative frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidFleet {
    request: FleetRequest,
    /// `problems[i][j]`: UAV `i` against carrier `j`.
    problems: Vec<Vec<Problem>>,
}

/// What stands in for a pair not planned yet: no path captures earlier than `time_s` (the
/// collision course's, or under the hard bound `optimal::bound::earliest_capture_s`: the range
/// plus the least turn at full rate) nor costs less than `cost` (`optimal::bound::least_cost`:
/// the range plus the least turn the path must make).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairBound {
    pub cost: f64,
    pub time_s: f64,
}

/// Every pair's bounds (`bounds[uav][carrier]`, rows from `ValidFleet::bounds_of`), or why no
/// path captures.
pub type Bounds = Vec<Vec<Result<PairBound, ExactFailure>>>;

/// What is known of each pair (`plans[uav][carrier]`): its free exact plan with the search
/// behind it (a held re-plan starts from both), or `None` while its lower bounds
/// (`ValidFleet::bounds_of`) stand in for it.
pub type Plans = Vec<Vec<Option<FreePlan>>>;

/// Why a UAV does not land.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum Unassigned {
    /// It reaches no carrier: each carrier's reason, in the request's order.
    Infeasible { reasons: Vec<String> },
    /// It reaches some carrier, but the slots went to others (the most landings were kept).
    NoSlotLeft,
    /// Held to the capture time its turn gave it, no plan was found (the reason says why).
    HeldTimeFailed {
        carrier: usize,
        held_capture_time_s: f64,
        reason: String,
    },
}

impl Unassigned {
    /// A stable machine-readable cause.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Infeasible { .. } => "INFEASIBLE",
            Self::NoSlotLeft => "NO_SLOT_LEFT",
            Self::HeldTimeFailed { .. } => "HELD_TIME_FAILED",
        }
    }

    pub fn reason(&self, carriers: &[FleetCarrier]) -> String {
        match self {
            Self::Infeasible { reasons } => format!("reaches no carrier: {}", reasons.join("; ")),
            Self::NoSlotLeft => {
                "every slot it could take went to another UAV (the most landings were kept)".into()
            }
            Self::HeldTimeFailed {
                carrier,
                held_capture_time_s,
                reason,
            } => format!(
                "held to capture on {} no earlier than {held_capture_time_s:.3} s: {reason}",
                carriers[*carrier].id
            ),
        }
    }
}

/// One landing of the schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Landing {
    pub uav: usize,
    pub carrier: usize,
    /// 1 for the carrier's first capture, and so on.
    pub slot: u32,
    /// The plan flown: the free optimum, or held to its turn's time.
    pub plan: ExactSolution,
    pub free_cost: f64,
    pub free_capture_time_s: f64,
    pub initial_range_m: f64,
    /// The plan's collision-course heading in the world frame.
    pub collision_heading_world_rad: f64,
}

/// Wall time of each stage (the driver's: stage 1 and 3 run in parallel).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Stage 1 less its assignments: every pair's bounds, and the plans the rounds need.
    pub planning: Duration,
    pub assignment: Duration,
    pub sequencing: Duration,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FleetPlan {
    pub objective: Objective,
    /// By carrier, then slot.
    pub landings: Vec<Landing>,
    pub unassigned: Vec<(usize, Unassigned)>,
    /// The schedule's objective: the sum of the landed costs, or the latest capture.
    pub objective_value: f64,
    /// The relaxation's objective over the assignment's landings (no separation): no schedule
    /// with as many landings does better.
    pub lower_bound: f64,
    /// `(objective_value - lower_bound) / objective_value`: how far from optimal the schedule
    /// can be (the assignment is exact, the order on each carrier a heuristic).
    pub gap: f64,
    pub pairs_planned: usize,
    pub pairs_feasible: usize,
    pub times: StageTimes,
}

impl ValidFleet {
    /// Every field checked, every violation listed, each named by its place in the request
    /// (`uavs[3].state.speed_mps`).
    pub fn new(request: FleetRequest) -> Result<Self, InvalidInput> {
        let mut v = Violations::default();
        let (n, m) = (request.uavs.len(), request.carriers.len());
        if n == 0 || n > MAX_FLEET_UAVS {
            v.add(
                "uavs",
                format!("must hold 1 to {MAX_FLEET_UAVS} UAVs (got {n})"),
            );
        }
        if m == 0 || m > MAX_FLEET_CARRIERS {
            v.add(
                "carriers",
                format!("must hold 1 to {MAX_FLEET_CARRIERS} carriers (got {m})"),
            );
        }
        if n * m > MAX_FLEET_PAIRS {
            v.add(
                "uavs",
                format!(
                    "UAVs x carriers must be <= {MAX_FLEET_PAIRS} (got {})",
                    n * m
                ),
            );
        }
        check_ids(&mut v, "uavs", request.uavs.iter().map(|u| u.id.as_str()));
        check_ids(
            &mut v,
            "carriers",
            request.carriers.iter().map(|c| c.id.as_str()),
        );
        for (i, u) in request.uavs.iter().enumerate() {
            let prefix = format!("uavs[{i}]");
            check_uav(&mut v, &format!("{prefix}.state"), &u.state);
            check_settings(
                &mut v,
                &format!("{prefix}."),
                u.min_turn_radius_m,
                u.control_weight,
                0.0,
            );
            if u.control_weight == 0.0 {
                v.add(
                    format!("{prefix}.control_weight"),
                    "must be > 0 in a fleet (a UAV held to a later capture needs it)",
                );
            }
            if u.state.speed_mps == 0.0 {
                v.add(
                    format!("{prefix}.state.speed_mps"),
                    "must be > 0 in a fleet",
                );
            }
        }
        let mut slots = 0usize;
        for (j, c) in request.carriers.iter().enumerate() {
            let prefix = format!("carriers[{j}]");
            check_carrier(&mut v, &format!("{prefix}.state"), &c.state);
            if !(1..=MAX_LANDING_SLOTS).contains(&c.landing_slots) {
                v.add(
                    format!("{prefix}.landing_slots"),
                    format!(
                        "must be in [1, {MAX_LANDING_SLOTS}] (got {})",
                        c.landing_slots
                    ),
                );
            }
            slots += c.landing_slots as usize;
            let sep = format!("{prefix}.min_separation_s");
            if v.finite(&sep, c.min_separation_s)
                && !(0.0..=MAX_SEPARATION_S).contains(&c.min_separation_s)
            {
                v.add(
                    sep,
                    format!(
                        "must be in [0, {MAX_SEPARATION_S:.0}] s (got {})",
                        c.min_separation_s
                    ),
                );
            }
        }
        if slots > MAX_FLEET_SLOTS {
            v.add(
                "carriers",
                format!("the landing slots must sum to <= {MAX_FLEET_SLOTS} (got {slots})"),
            );
        }
        v.into_result(())?;
        let problems = request
            .uavs
            .iter()
            .map(|u| {
                request
                    .carriers
                    .iter()
                    .map(|c| {
                        Scenario {
                            uav: u.state,
                            carrier: c.state,
                            min_turn_radius_m: u.min_turn_radius_m,
                            control_weight: u.control_weight,
                            hard_control_bound: u.hard_control_bound,
                            capture_radius_m: 0.0,
                        }
                        .validate()
                    })
                    .collect::<Result<Vec<_>, _>>()
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { request, problems })
    }

    pub fn request(&self) -> &FleetRequest {
        &self.request
    }

    pub fn problem(&self, uav: usize, carrier: usize) -> &Problem {
        &self.problems[uav][carrier]
    }

    /// Stage 1's start, one UAV's row of `Bounds` (cheap next to a plan, but the fleet has
    /// many pairs: the edges run the rows in parallel).
    pub fn bounds_of(&self, uav: usize) -> Vec<Result<PairBound, ExactFailure>> {
        self.problems[uav]
            .iter()
            .map(|pr| {
                let (p, s) = (&pr.params, &pr.initial);
                if s.range_m() == 0.0 {
                    return Err(ExactFailure::NotConverged {
                        best_miss_m: f64::MAX,
                    });
                }
                collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
                    .map(|c| {
                        let time_s = earliest_capture_s(p, s, c.time_s, LEAST_COST_PIECES);
                        PairBound {
                            cost: least_cost(p, s, time_s, LEAST_COST_PIECES),
                            time_s,
                        }
                    })
                    .map_err(ExactFailure::NoIntercept)
            })
            .collect()
    }

    /// Nothing planned yet; a pair with no collision course (or at range 0) is decided at once
    /// (no path captures: its bound's failure is the answer).
    pub fn unplanned(&self, bounds: &Bounds) -> Plans {
        bounds
            .iter()
            .map(|row| {
                row.iter()
                    .map(|b| {
                        b.as_ref().err().map(|e| FreePlan {
                            solution: Err(e.clone()),
                            search: Default::default(),
                        })
                    })
                    .collect()
            })
            .collect()
    }

    /// The free exact optimum of one pair, with its search.
    pub fn plan_pair(&self, uav: usize, carrier: usize) -> FreePlan {
        let pr = &self.problems[uav][carrier];
        optimal::solve_free(&pr.params, &pr.initial)
    }

    /// Stage 1, one round: the assignment over what `plans` knows (a bound for a pair not
    /// planned), and the pairs to plan before it can be trusted: those it uses that are only
    /// bounded; once there are none, for each UAV it leaves out that is not known to reach a
    /// carrier (`reaches_a_carrier`), its pair of least bound (to tell "no slot left" from
    /// "reaches no carrier"). Done when the list is empty.
    pub fn next(
        &self,
        bounds: &Bounds,
        plans: &Plans,
    ) -> (assignment::Assignment, Vec<(usize, usize)>) {
        let pairs: assignment::PairCosts = plans
            .iter()
            .zip(bounds)
            .map(|(row, bounds)| {
                row.iter()
                    .zip(bounds)
                    .map(
                        |(plan, bound)| match (plan.as_ref().map(|p| &p.solution), bound) {
                            (Some(Ok(s)), _) => Some((s.cost, s.time_s)),
                            (Some(Err(_)), _) | (None, Err(_)) => None,
                            (None, Ok(b)) => Some((b.cost, b.time_s)),
                        },
                    )
                    .collect()
            })
            .collect();
        let slots: Vec<usize> = self
            .request
            .carriers
            .iter()
            .map(|c| c.landing_slots as usize)
            .collect();
        let assigned = match self.request.objective {
            Objective::SumOfCosts => assignment::min_total_cost(&pairs, &slots),
            Objective::LatestCapture => assignment::min_latest_capture(&pairs, &slots),
        };
        let mut need: Vec<(usize, usize)> = assigned
            .carrier_of
            .iter()
            .enumerate()
            .filter_map(|(i, j)| j.filter(|&j| plans[i][j].is_none()).map(|j| (i, j)))
            .collect();
        if need.is_empty() {
            need = (0..plans.len())
                .filter(|&i| assigned.carrier_of[i].is_none())
                .filter(|&i| !self.reaches_a_carrier(i, &plans[i]))
                .filter_map(|i| {
                    (0..plans[i].len())
                        .filter(|&j| plans[i][j].is_none())
                        .filter_map(|j| bounds[i][j].as_ref().ok().map(|b| (b.cost, j)))
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .map(|(_, j)| (i, j))
                })
                .collect();
        }
        (assigned, need)
    }

    /// The UAV reaches some carrier: a pair has a feasible plan, or a carrier is slower than
    /// it, which never escapes (the UAV can turn onto any course within one full turn and then
    /// gains `v_u - v_d` every second; time to spare is lost in a loop, as `optimal::timed`
    /// argues). A UAV left out needs no plan to be told "no slot left" then.
    fn reaches_a_carrier(&self, uav: usize, plans: &[Option<FreePlan>]) -> bool {
        plans.iter().any(feasible)
            || self.problems[uav]
                .iter()
                .any(|pr| pr.params.carrier_speed_mps < pr.params.uav_speed_mps)
    }

    /// Carrier `j`'s assigned UAVs with their free plans.
    fn members<'a>(
        &'a self,
        carrier: usize,
        plans: &'a Plans,
        assigned: &assignment::Assignment,
    ) -> Vec<sequencing::Member<'a>> {
        assigned
            .carrier_of
            .iter()
            .enumerate()
            .filter(|(_, j)| **j == Some(carrier))
            .filter_map(|(i, _)| {
                let free = plans[i][carrier].as_ref()?;
                let solution = free.solution.as_ref().ok()?;
                Some((i, &self.problems[i][carrier], solution, &free.search))
            })
            .collect()
    }

    /// Stage 2's held re-plans on every carrier (`sequencing::holds`), as `(carrier, hold)`:
    /// independent of each other, the edges solve them in parallel (`plan_hold`) and pass the
    /// answers to `sequence_carrier`.
    pub fn holds(&self, plans: &Plans, assigned: &assignment::Assignment) -> Vec<(usize, Hold)> {
        self.request
            .carriers
            .iter()
            .enumerate()
            .flat_map(|(j, c)| {
                sequencing::holds(&self.members(j, plans, assigned), c.min_separation_s)
                    .into_iter()
                    .map(move |h| (j, h))
            })
            .collect()
    }

    /// One held re-plan of `holds` (of the same `plans`: a held UAV's pair is planned and
    /// feasible there, or this panics).
    pub fn plan_hold(
        &self,
        plans: &Plans,
        (carrier, hold): (usize, Hold),
    ) -> Result<ExactSolution, ExactFailure> {
        let free = plans[hold.uav][carrier]
            .as_ref()
            .expect("a held UAV's pair is planned");
        let solution = free.solution.as_ref().expect("and feasible");
        let member = (
            hold.uav,
            &self.problems[hold.uav][carrier],
            solution,
            &free.search,
        );
        sequencing::solve_hold(&member, hold.capture_time_s)
    }

    /// Stage 2 for one carrier: its assigned UAVs' turns, with the held re-plans of `holds`
    /// already solved (`solved[k]` answers `holds[k]`; any, or none: a turn whose hold is not
    /// there is solved here).
    pub fn sequence_carrier(
        &self,
        carrier: usize,
        plans: &Plans,
        assigned: &assignment::Assignment,
        holds: &[(usize, Hold)],
        solved: &[Result<ExactSolution, ExactFailure>],
    ) -> Vec<Turn> {
        let mine: Vec<_> = holds
            .iter()
            .zip(solved)
            .filter(|((j, _), _)| *j == carrier)
            .map(|((_, h), r)| (*h, r))
            .collect();
        sequencing::sequence(
            &self.members(carrier, plans, assigned),
            self.request.carriers[carrier].min_separation_s,
            &mine,
        )
    }

    /// The schedule from the two stages' results (`turns[j]` from `sequence_carrier(j)`).
    pub fn finish(
        &self,
        plans: &Plans,
        assigned: &assignment::Assignment,
        turns: Vec<Vec<Turn>>,
        times: StageTimes,
    ) -> FleetPlan {
        let mut landings = vec![];
        let mut unassigned = vec![];
        for (j, carrier_turns) in turns.into_iter().enumerate() {
            let mut slot = 0;
            for Turn { uav, outcome } in carrier_turns {
                let free = match plans[uav][j].as_ref().map(|p| &p.solution) {
                    Some(Ok(free)) => free,
                    _ => unreachable!("an assigned pair is planned and feasible"),
                };
                match outcome {
                    Ok(plan) => {
                        slot += 1;
                        let pr = &self.problems[uav][j];
                        landings.push(Landing {
                            uav,
                            carrier: j,
                            slot,
                            initial_range_m: pr.initial.range_m(),
                            collision_heading_world_rad: pr
                                .frame
                                .heading_to_world(plan.collision_heading_rad),
                            plan,
                            free_cost: free.cost,
                            free_capture_time_s: free.time_s,
                        });
                    }
                    Err(TurnFailure {
                        held_capture_time_s,
                        failure,
                    }) => unassigned.push((
                        uav,
                        Unassigned::HeldTimeFailed {
                            carrier: j,
                            held_capture_time_s,
                            reason: failure.to_string(),
                        },
                    )),
                }
            }
        }
        for (i, row) in plans.iter().enumerate() {
            if assigned.carrier_of[i].is_some() {
                continue;
            }
            // `next` planned every pair of a UAV it left out until one was feasible, unless a
            // slower carrier was there to prove it.
            let reason = if self.reaches_a_carrier(i, row) {
                Unassigned::NoSlotLeft
            } else {
                let reasons = row
                    .iter()
                    .zip(&self.request.carriers)
                    .map(|(r, c)| {
                        let why = match r.as_ref().map(|p| &p.solution) {
                            Some(Err(e)) => reason_of(e),
                            _ => "not planned".into(),
                        };
                        format!("{}: {why}", c.id)
                    })
                    .collect();
                Unassigned::Infeasible { reasons }
            };
            unassigned.push((i, reason));
        }
        unassigned.sort_by_key(|(i, _)| *i);
        let objective_value = match self.request.objective {
            Objective::SumOfCosts => landings.iter().map(|l| l.plan.cost).sum(),
            Objective::LatestCapture => landings.iter().map(|l| l.plan.time_s).fold(0.0, f64::max),
        };
        let gap = if objective_value > 0.0 {
            ((objective_value - assigned.lower_bound) / objective_value).max(0.0)
        } else {
            0.0
        };
        FleetPlan {
            objective: self.request.objective,
            landings,
            unassigned,
            objective_value,
            lower_bound: assigned.lower_bound,
            gap,
            pairs_planned: plans.iter().flatten().filter(|r| r.is_some()).count(),
            pairs_feasible: plans.iter().flatten().filter(|r| feasible(r)).count(),
            times,
        }
    }
}

/// A pair planned and feasible.
fn feasible(plan: &Option<FreePlan>) -> bool {
    matches!(
        plan,
        Some(FreePlan {
            solution: Ok(_),
            ..
        })
    )
}

fn reason_of(e: &ExactFailure) -> String {
    match e {
        ExactFailure::NotConverged { best_miss_m } if *best_miss_m == f64::MAX => {
            "no plan (at the carrier already, or no extremal found)".into()
        }
        e => e.to_string(),
    }
}

/// Ids non-empty, at most `MAX_ID_LEN` bytes, unique in their list.
fn check_ids<'a>(v: &mut Violations, list: &str, ids: impl Iterator<Item = &'a str>) {
    let mut seen = std::collections::HashSet::new();
    for (k, id) in ids.enumerate() {
        let field = format!("{list}[{k}].id");
        if id.is_empty() || id.len() > MAX_ID_LEN {
            v.add(&field, format!("must be 1 to {MAX_ID_LEN} bytes"));
        } else if !seen.insert(id) {
            v.add(&field, format!("duplicates the id {id:?}"));
        }
    }
}

/// Runs `f(k)` for `k` in `0..n` on `threads` threads, results in order.
pub fn parallel_map<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, T)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.clamp(1, n.max(1)))
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = vec![];
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if k >= n {
                            return mine;
                        }
                        mine.push((k, f(k)));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("fleet worker"))
            .collect()
    });
    out.sort_by_key(|(k, _)| *k);
    out.into_iter().map(|(_, t)| t).collect()
}

/// The stages on `threads` threads (the CLI, the benchmark and the tests; the service drives
/// the same stages on its worker pool).
pub fn plan_fleet(valid: &ValidFleet, threads: usize) -> FleetPlan {
    let t0 = Instant::now();
    let bounds = parallel_map(valid.request.uavs.len(), threads, |i| valid.bounds_of(i));
    let mut plans = valid.unplanned(&bounds);
    let mut assignment_time = Duration::ZERO;
    let assigned = loop {
        let ta = Instant::now();
        let (assigned, need) = valid.next(&bounds, &plans);
        assignment_time += ta.elapsed();
        if need.is_empty() {
            break assigned;
        }
        let planned = parallel_map(need.len(), threads, |k| {
            valid.plan_pair(need[k].0, need[k].1)
        });
        for (&(i, j), plan) in need.iter().zip(planned) {
            plans[i][j] = Some(plan);
        }
    };
    let t1 = Instant::now();
    let holds = valid.holds(&plans, &assigned);
    let solved = parallel_map(holds.len(), threads, |k| valid.plan_hold(&plans, holds[k]));
    let turns = parallel_map(valid.request.carriers.len(), threads, |j| {
        valid.sequence_carrier(j, &plans, &assigned, &holds, &solved)
    });
    let times = StageTimes {
        planning: (t1 - t0).saturating_sub(assignment_time),
        assignment: assignment_time,
        sequencing: t1.elapsed(),
    };
    valid.finish(&plans, &assigned, turns, times)
}
