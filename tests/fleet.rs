//! The fleet planner: its assignment against exhaustive enumeration on every size up to 7 UAVs
//! x 3 carriers, its schedule's separation and held plans, and what it says about UAVs that do
//! not land.

use intercept_planner::fleet::sequencing::{Hold, Turn};
use intercept_planner::fleet::{
    self, assignment, FleetCarrier, FleetRequest, FleetUav, Objective, Unassigned, ValidFleet,
};
use intercept_planner::frames::{CarrierState, UavState};
use nalgebra::Vector2;

fn fleet(seed: u64, n: usize, m: usize, objective: Objective) -> FleetRequest {
    intercept_planner::examples::random_fleet(seed, n, m, objective)
}

/// Stage 1 as the planner runs it, serially: bounds stand in for the pairs not planned until
/// the assignment needs them.
fn stage_one(valid: &ValidFleet) -> (fleet::Plans, assignment::Assignment) {
    let n = valid.request().uavs.len();
    let bounds: Vec<_> = (0..n).map(|i| valid.bounds_of(i)).collect();
    let mut plans = valid.unplanned(&bounds);
    loop {
        let (assigned, need) = valid.next(&bounds, &plans);
        if need.is_empty() {
            return (plans, assigned);
        }
        for (i, j) in need {
            plans[i][j] = Some(valid.plan_pair(i, j));
        }
    }
}

/// `n` UAVs crowding two carriers: `slots` each and 45 s separations, so UAVs are held.
fn crowded(seed: u64, n: usize, slots: u32, objective: Objective) -> ValidFleet {
    let mut req = fleet(seed, n, 2, objective);
    for c in &mut req.carriers {
        c.landing_slots = slots;
        c.min_separation_s = 45.0;
    }
    ValidFleet::new(req).unwrap()
}

/// Every assignment of UAVs to carriers (or none) within the slots: the most landings, then
/// the least objective, by enumeration.
fn exhaustive(
    pairs: &assignment::PairCosts,
    slots: &[usize],
    objective: Objective,
) -> (usize, f64, f64) {
    fn walk(
        i: usize,
        pairs: &assignment::PairCosts,
        left: &mut Vec<usize>,
        chosen: &mut Vec<(f64, f64)>,
        best: &mut (usize, f64, f64),
        objective: Objective,
    ) {
        if i == pairs.len() {
            let count = chosen.len();
            let sum: f64 = chosen.iter().map(|c| c.0).sum();
            let late = chosen.iter().map(|c| c.1).fold(0.0, f64::max);
            let key = match objective {
                Objective::SumOfCosts => (sum, 0.0),
                Objective::LatestCapture => (late, sum),
            };
            let best_key = match objective {
                Objective::SumOfCosts => (best.1, 0.0),
                Objective::LatestCapture => (best.2, best.1),
            };
            if count > best.0 || (count == best.0 && key < best_key) {
                *best = (count, sum, late);
            }
            return;
        }
        walk(i + 1, pairs, left, chosen, best, objective);
        for j in 0..left.len() {
            if let (Some(c), true) = (pairs[i][j], left[j] > 0) {
                left[j] -= 1;
                chosen.push(c);
                walk(i + 1, pairs, left, chosen, best, objective);
                chosen.pop();
                left[j] += 1;
            }
        }
    }
    let mut best = (0, f64::INFINITY, f64::INFINITY);
    walk(
        0,
        pairs,
        &mut slots.to_vec(),
        &mut vec![],
        &mut best,
        objective,
    );
    if best.0 == 0 {
        (0, 0.0, 0.0)
    } else {
        best
    }
}

#[test]
fn the_assignment_is_optimal_against_enumeration_on_every_size_up_to_7_by_3() {
    // Costs from real exact plans (so infeasible pairs occur as they do), and each size drawn
    // several times; the enumeration's (m + 1)^n <= 16,384 assignments per instance.
    let (mut instances, mut planned, mut total) = (0, 0, 0);
    for n in 1..=7 {
        for m in 1..=3 {
            for rep in 0..3 {
                for objective in [Objective::SumOfCosts, Objective::LatestCapture] {
                    let seed = (n * 100 + m * 10 + rep) as u64;
                    let valid = ValidFleet::new(fleet(seed, n, m, objective)).unwrap();
                    // Every pair planned, for the enumeration.
                    let pairs: assignment::PairCosts = (0..n)
                        .map(|i| {
                            (0..m)
                                .map(|j| {
                                    valid
                                        .plan_pair(i, j)
                                        .solution
                                        .ok()
                                        .map(|s| (s.cost, s.time_s))
                                })
                                .collect()
                        })
                        .collect();
                    let slots: Vec<usize> = valid
                        .request()
                        .carriers
                        .iter()
                        .map(|c| c.landing_slots as usize)
                        .collect();
                    let (plans, got) = stage_one(&valid);
                    planned += plans.iter().flatten().filter(|p| p.is_some()).count();
                    total += n * m;
                    let (count, sum, late) = exhaustive(&pairs, &slots, objective);
                    assert_eq!(got.landings, count, "seed {seed} {objective:?}");
                    // Kuhn-Munkres on costs scaled to 2^40 units of the dearest pair: exact to
                    // ~n 2^-40 of it, far inside 1e-9.
                    let want = match objective {
                        Objective::SumOfCosts => sum,
                        Objective::LatestCapture => late,
                    };
                    assert!(
                        (got.lower_bound - want).abs() <= 1e-9 * want.max(1.0),
                        "seed {seed} {objective:?}: {} vs {want}",
                        got.lower_bound
                    );
                    // Within the slots, and only on feasible pairs.
                    for (j, &k) in slots.iter().enumerate() {
                        assert!(got.carrier_of.iter().filter(|c| **c == Some(j)).count() <= k);
                    }
                    for (i, c) in got.carrier_of.iter().enumerate() {
                        if let Some(j) = c {
                            assert!(pairs[i][*j].is_some());
                        }
                    }
                    instances += 1;
                }
            }
        }
    }
    assert_eq!(instances, 7 * 3 * 3 * 2);
    println!("the rounds planned {planned} of {total} pairs");
}

#[test]
fn a_schedule_keeps_the_separation_and_flies_every_held_plan() {
    for seed in 0..6 {
        for objective in [Objective::SumOfCosts, Objective::LatestCapture] {
            let valid = crowded(1000 + seed, 8, 3, objective);
            let plan = fleet::plan_fleet(&valid, 2);
            let mut held = 0;
            for j in 0..2 {
                let mut on: Vec<_> = plan.landings.iter().filter(|l| l.carrier == j).collect();
                on.sort_by_key(|l| l.slot);
                for w in on.windows(2) {
                    // The held time is met to the timed solver's 1e-9 (relative).
                    let (a, b) = (w[0].plan.time_s, w[1].plan.time_s);
                    assert!(b >= a + 45.0 - 1e-9 * b, "seed {seed}: {a} then {b}");
                }
                for l in &on {
                    let pr = valid.problem(l.uav, l.carrier);
                    assert!(
                        l.plan.residuals.passes(pr.initial.range_m()),
                        "{:?}",
                        l.plan.residuals
                    );
                    assert!(l.plan.time_s >= l.free_capture_time_s * (1.0 - 1e-12));
                    // Held or not, no plan beats the free optimum of its pair.
                    assert!(l.plan.cost >= l.free_cost * (1.0 - 1e-12));
                    if l.plan.held_capture_time_s.is_some() {
                        held += 1;
                        assert!(l.plan.delay_cost_rate() > 0.0);
                    }
                }
            }
            assert!(plan.objective_value >= plan.lower_bound * (1.0 - 1e-12));
            assert!((0.0..1.0).contains(&plan.gap));
            assert_eq!(plan.landings.len() + plan.unassigned.len(), 8);
            if seed == 0 {
                assert!(held > 0, "the crowded fleet should hold someone");
            }
        }
    }
}

/// The held re-plans solved ahead, in parallel (`ValidFleet::holds`), give the schedule that
/// solving each carrier's turns one after another gives, to the bit; and so do answers that do
/// not fit the turns (held one second off) or only some of them: those turns are solved again.
#[test]
fn holds_solved_ahead_give_the_turn_by_turn_schedule() {
    let same = |a: &[Turn], b: &[Turn], seed: u64| {
        assert_eq!(a.len(), b.len());
        for (a, b) in a.iter().zip(b) {
            assert_eq!(a.uav, b.uav, "seed {seed}");
            match (&a.outcome, &b.outcome) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(a.cost.to_bits(), b.cost.to_bits(), "seed {seed}");
                    assert_eq!(a.time_s.to_bits(), b.time_s.to_bits(), "seed {seed}");
                    assert_eq!(a.held_capture_time_s, b.held_capture_time_s);
                }
                (Err(a), Err(b)) => assert_eq!(a.held_capture_time_s, b.held_capture_time_s),
                _ => panic!("seed {seed}: one landed, the other did not"),
            }
        }
    };
    let (mut predicted, mut used) = (0, 0);
    for seed in 0..6 {
        for objective in [Objective::SumOfCosts, Objective::LatestCapture] {
            let valid = crowded(2000 + seed, 12, 6, objective);
            let (plans, assigned) = stage_one(&valid);
            let holds = valid.holds(&plans, &assigned);
            let solved: Vec<_> = holds.iter().map(|&h| valid.plan_hold(&plans, h)).collect();
            let off: Vec<_> = holds
                .iter()
                .map(|&(j, h)| {
                    let capture_time_s = h.capture_time_s + 1.0;
                    (
                        j,
                        Hold {
                            capture_time_s,
                            ..h
                        },
                    )
                })
                .collect();
            let half = holds.len() / 2;
            for j in 0..2 {
                let serial = valid.sequence_carrier(j, &plans, &assigned, &[], &[]);
                let ahead = valid.sequence_carrier(j, &plans, &assigned, &holds, &solved);
                same(&ahead, &serial, seed);
                let misfit = valid.sequence_carrier(j, &plans, &assigned, &off, &solved);
                same(&misfit, &serial, seed);
                let some =
                    valid.sequence_carrier(j, &plans, &assigned, &holds[..half], &solved[..half]);
                same(&some, &serial, seed);
                // Each held turn whose time was foreseen used an answer solved ahead.
                for t in &serial {
                    let held = match &t.outcome {
                        Ok(sol) => sol.held_capture_time_s,
                        Err(f) => Some(f.held_capture_time_s),
                    };
                    if let Some(capture_time_s) = held {
                        let hold = Hold {
                            uav: t.uav,
                            capture_time_s,
                        };
                        used += usize::from(holds.contains(&(j, hold)));
                    }
                }
            }
            predicted += holds.len();
        }
    }
    println!("{used} of {predicted} holds solved ahead were used");
    assert!(used > 10, "only {used} holds used: the test holds too few");
    assert!(used * 10 >= predicted * 9, "{used} of {predicted} used");
}

#[test]
fn uavs_that_do_not_land_say_why() {
    let mut req = fleet(7, 5, 1, Objective::SumOfCosts);
    req.carriers[0].landing_slots = 2;
    // A carrier at 30 m/s flying away from a 20 m/s UAV behind it: no intercept.
    req.carriers.push(FleetCarrier {
        id: "fast".into(),
        state: CarrierState {
            position_m: Vector2::new(50_000.0, 0.0),
            velocity_mps: Vector2::new(30.0, 0.0),
        },
        landing_slots: 1,
        min_separation_s: 0.0,
    });
    req.uavs[4] = FleetUav {
        id: "lost".into(),
        state: UavState {
            position_m: Vector2::new(-1e6, 0.0),
            heading_rad: 0.0,
            speed_mps: 5.0,
        },
        ..req.uavs[4].clone()
    };
    let valid = ValidFleet::new(req).unwrap();
    let plan = fleet::plan_fleet(&valid, 2);
    let lost = plan
        .unassigned
        .iter()
        .find(|(i, _)| *i == 4)
        .expect("reported");
    match &lost.1 {
        Unassigned::Infeasible { reasons } => {
            assert_eq!(reasons.len(), 2);
            assert!(reasons[1].starts_with("fast: no intercept"), "{reasons:?}");
        }
        other => panic!("{other:?}"),
    }
    // Four UAVs that can land, three slots (two on c0, one on the fast carrier, which none
    // reaches): two land, two find no slot.
    assert_eq!(plan.landings.len(), 2);
    let no_slot = plan
        .unassigned
        .iter()
        .filter(|(_, u)| *u == Unassigned::NoSlotLeft)
        .count();
    assert_eq!(no_slot, 2);
    assert_eq!(lost.1.code(), "INFEASIBLE");
}

#[test]
fn bad_fleets_name_the_field_and_the_rule() {
    let mut req = fleet(3, 3, 2, Objective::SumOfCosts);
    req.uavs[2].id = "u0".into();
    req.carriers[1].landing_slots = 0;
    req.uavs[1].state.speed_mps = f64::NAN;
    req.uavs[0].control_weight = 0.0;
    let e = ValidFleet::new(req).unwrap_err();
    let fields: Vec<&str> = e.violations.iter().map(|v| v.field.as_str()).collect();
    for f in [
        "uavs[2].id",
        "carriers[1].landing_slots",
        "uavs[1].state.speed_mps",
        "uavs[0].control_weight",
    ] {
        assert!(fields.contains(&f), "{f} not in {fields:?}");
    }
    let mut big = fleet(4, 1, 1, Objective::SumOfCosts);
    big.uavs = vec![big.uavs[0].clone(); fleet::MAX_FLEET_UAVS + 1];
    for (i, u) in big.uavs.iter_mut().enumerate() {
        u.id = format!("u{i}");
    }
    let e = ValidFleet::new(big).unwrap_err();
    assert_eq!(e.violations[0].field, "uavs");
}

/// A UAV left out with a slower carrier in the fleet reaches it for certain: it is told "no slot
/// left" without a plan of its own (only the landing pair is planned here, the two far UAVs'
/// bounds being far above the near one's cost).
#[test]
fn a_slower_carrier_proves_no_slot_left_without_a_plan() {
    let uav = |id: &str, x: f64, heading_rad: f64| FleetUav {
        id: id.into(),
        state: UavState {
            position_m: Vector2::new(x, 0.0),
            heading_rad,
            speed_mps: 20.0,
        },
        min_turn_radius_m: 50.0,
        control_weight: 1.0,
        hard_control_bound: false,
    };
    let req = FleetRequest {
        uavs: vec![
            uav("near", -500.0, 0.0),
            uav("far", -20_000.0, std::f64::consts::PI),
            uav("farther", 25_000.0, 0.0),
        ],
        carriers: vec![FleetCarrier {
            id: "c".into(),
            state: CarrierState {
                position_m: Vector2::new(0.0, 0.0),
                velocity_mps: Vector2::new(5.0, 0.0),
            },
            landing_slots: 1,
            min_separation_s: 0.0,
        }],
        objective: Objective::SumOfCosts,
    };
    let plan = fleet::plan_fleet(&ValidFleet::new(req).unwrap(), 2);
    assert_eq!(plan.landings.len(), 1);
    assert_eq!(plan.landings[0].uav, 0);
    assert_eq!(
        plan.unassigned,
        vec![(1, Unassigned::NoSlotLeft), (2, Unassigned::NoSlotLeft)]
    );
    assert_eq!(plan.pairs_planned, 1);
}
