//! The exact planner over the whole input domain (`examples::domain_case`: speed ratio
//! `[0, 1.5]` with the carrier at rest in a fifth, a quarter of the UAVs facing away, `delta`
//! `[0.005, 2]`, `beta = 0` in a fifth, both variants), each answer checked by things that did
//! not produce it:
//! - the cost against `reference`, an independent solver written for the tests (backward
//!   integration of the state-costate system from every terminal point, seeded densely; for
//!   `beta = 0` an exhaustive CS/CC scan), and "no intercept" only where it finds none;
//! - the answer flown forward by this file's own fixed-step RK4 through eqs 8-10;
//! - invariance under rotations, translations and the mirror image of the world.
//!
//! `INTERCEPT_DOMAIN_CASES=N` sets the number of cases (default 2000, CI); the README gives the
//! longer runs.

mod reference;

use intercept_planner::examples::domain_case;
use intercept_planner::frames::{CarrierState, RelativeState, UavState};
use intercept_planner::guidance::{OptimalFeedback, ProportionalNavigation};
use intercept_planner::optimal::{self, ExactFailure, ExactSolution};
use intercept_planner::planner::{plan, Method, PlanRequest};
use intercept_planner::problem::{Params, Scenario};
use intercept_planner::simulation::closed_loop::{run, RunEnd};
use nalgebra::{Rotation2, Vector2};
use reference::{reference_extremals, reference_optimum, RefProblem};

fn cases(default: u64) -> u64 {
    env_u64("INTERCEPT_DOMAIN_CASES", default)
}

/// The first seed (`INTERCEPT_DOMAIN_FIRST`, default 0): a longer run can go on where another
/// stopped.
fn first_seed() -> u64 {
    env_u64("INTERCEPT_DOMAIN_FIRST", 0)
}

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Runs `f` on `n` seeds from `first_seed()` over two threads (the machine's cores); returns
/// the failures.
fn over_domain(n: u64, f: impl Fn(u64) -> Result<(), String> + Sync) -> Vec<String> {
    let f = &f;
    let first = first_seed();
    std::thread::scope(|sc| {
        let parts: Vec<_> = (0..2u64)
            .map(|k| {
                sc.spawn(move || {
                    (first + k..first + n)
                        .step_by(2)
                        .filter_map(|seed| f(seed).err().map(|e| format!("seed {seed}: {e}")))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        parts.into_iter().flat_map(|h| h.join().unwrap()).collect()
    })
}

fn assert_none_failed(failures: &[String], n: u64) {
    assert!(
        failures.is_empty(),
        "{} of {n} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

fn reference_problem(p: &Params, s: &RelativeState) -> RefProblem {
    RefProblem {
        x0_m: s.x_m,
        y0_m: s.y_m,
        theta0_rad: s.heading_rad,
        uav_speed_mps: p.uav_speed_mps,
        carrier_speed_mps: p.carrier_speed_mps,
        turn_radius_m: p.turn_radius_m,
        beta: p.control_weight,
        hard_bound: p.hard_bound,
    }
}

/// Flies the answer's control law with this file's own RK4 (fixed steps, eqs 8-10 written out
/// here) and returns the range to the carrier and the cost at the claimed `t_f`. The first leg
/// flies the law in the heading; a later leg starts at a turning point, where that law (a square
/// root) would stay put, so it flies the costate form instead: `mu_theta` from zero with
/// `mu_theta' = -M v_u sin D` and `c = -mu_theta v_u / (2 beta R_c)`, saturated.
fn fly_rk4(p: &Params, s: &RelativeState, sol: &ExactSolution, steps: usize) -> (f64, f64) {
    let law = sol.law(p, s);
    let (vu, vd, rc, beta) = (
        p.uav_speed_mps,
        p.carrier_speed_mps,
        p.turn_radius_m,
        p.control_weight,
    );
    let m = law.costate_magnitude_spm;
    let tc = law.collision_heading_rad;
    // [x, y, theta, cost, mu_theta]
    let mut y = nalgebra::Vector5::new(s.x_m, s.y_m, s.heading_rad, 0.0, 0.0);
    for (k, leg) in law.legs.iter().enumerate() {
        let control = law.segment_control(p, leg, false);
        let f = |y: &nalgebra::Vector5<f64>| {
            let c = if k == 0 || beta == 0.0 {
                control(y)
            } else {
                let c = -y[4] * vu / (2.0 * beta * rc);
                if p.hard_bound {
                    c.clamp(-1.0, 1.0)
                } else {
                    c
                }
            };
            nalgebra::Vector5::new(
                vd - vu * y[2].cos(),
                -vu * y[2].sin(),
                vu / rc * c,
                1.0 + beta * c * c,
                -m * vu * (y[2] - tc).sin(),
            )
        };
        y[4] = 0.0;
        // At least 50 steps per turn time constant R_c / v_u (long flights at nearly equal speeds).
        let per_leg = (steps as f64 * leg.duration_s / sol.time_s)
            .max(50.0 * leg.duration_s * vu / rc)
            .min(2e6);
        let n = (per_leg.ceil() as usize).max(1);
        let h = leg.duration_s / n as f64;
        for _ in 0..n {
            let k1 = f(&y);
            let k2 = f(&(y + k1 * (0.5 * h)));
            let k3 = f(&(y + k2 * (0.5 * h)));
            let k4 = f(&(y + k3 * h));
            y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
    }
    (y[0].hypot(y[1]), y[3])
}

/// This file's own flight: RK4 at 20,000 steps over a law that is a square root at its turning
/// points converges like h^1.5, its error growing along the path: 1e-4 of the range or of the
/// path flown, whichever is longer (a six-hour pursuit, seed 7060, flies 426 km to meet a
/// carrier 1 km away), and 1e-5 of J. A flight that fails is flown again at ten and a hundred
/// times the steps before the answer is called wrong: hours-long chases at nearly equal speeds
/// (seeds 15837, 16017, 16335: 2.2 to 14.4 hours) err by 1.8-3.2e-5 of J at 20,000 steps and by
/// 5e-11 to 4e-8 at 2,000,000, where a wrong answer's error stays put.
fn own_flight(p: &Params, s: &RelativeState, sol: &ExactSolution) -> Result<(), String> {
    let scale_m = s.range_m().max(p.uav_speed_mps * sol.time_s);
    let mut last = String::new();
    for steps in [20_000, 200_000, 2_000_000] {
        let (miss, cost) = fly_rk4(p, s, sol, steps);
        if miss <= 1e-4 * scale_m && (cost - sol.cost).abs() <= 1e-5 * sol.cost {
            return Ok(());
        }
        last = format!(
            "own RK4 flight at {steps} steps ends {miss} m away, J {cost} vs {}",
            sol.cost
        );
    }
    Err(last)
}

/// The cost against the reference: both solvers converge their endpoint equations to ~1e-12 of
/// the range, so where they find the same extremal their costs agree to ~1e-10; 1e-7 leaves room
/// for the reference's own integration and flags any other extremal (they differ by far more).
const COST_REL_TOL: f64 = 1e-7;

#[test]
fn exact_plans_match_an_independent_solver_over_the_whole_domain() {
    let n = cases(2000);
    let failures = over_domain(n, against_reference);
    assert_none_failed(&failures, n);
}

/// Domain seeds beyond CI's 2000 where the planner once failed, found by running it over seeds
/// 0..100,000 (README, "2026-12-25, core"):
/// - Newton stalled at its rounding floor (a miss of 1e-13..1e-11 of the range, deep in a tail
///   or near `zeta = 0`; 8.9e-11 at `zeta = -598`) and lost its start: 9599 and 66982 (no
///   extremal at all), 10258 (4.4% above the optimum), 32678 (3.96 times the optimum);
/// - a carrier faster than the UAV with its optimum within ~3e-5 rad of the feasibility edge,
///   where no grid start evaluates: 12549 (61% above), 14580 (3.27 times), 11348 and 20590
///   (none; for 11348 the reference finds 2.3 times the planner's optimum);
/// - honest answers on long slow turns refused by the flight check's own integration error
///   (1.2-2.1e-6 of the range at its first tolerance): 21657, 98407;
/// - two minimum-time CS roots between two samples of the scan, missed together, and the
///   planner said "no intercept": 76235;
/// - roots the grid's linear model put near a grid point, ranked fifth of its predictions
///   when four were run: 64791 (1.9% above the optimum), 65197 (0.9%);
/// - a narrow curved valley of the miss (its two components nearly parallel) whose floor
///   Newton's steps left, cut to nothing, until the stall rule gave the run up: 20640 (none;
///   the optimum J = 178.11679, a faster carrier under the hard bound).
#[test]
fn domain_seeds_that_once_failed_match_the_reference() {
    let seeds = [
        9599, 66982, 10258, 32678, 12549, 14580, 11348, 20590, 21657, 98407, 76235, 64791, 65197,
        20640,
    ];
    let failures: Vec<String> = seeds
        .into_iter()
        .filter_map(|seed| {
            against_reference(seed)
                .err()
                .map(|e| format!("seed {seed}: {e}"))
        })
        .collect();
    assert_none_failed(&failures, seeds.len() as u64);
}

/// Domain case `seed` against the reference, flown forward by this file's own RK4.
fn against_reference(seed: u64) -> Result<(), String> {
    let (p, s) = domain_case(seed);
    let ours = optimal::solve(&p, &s);
    let theirs = reference_optimum(&reference_problem(&p, &s));
    match (ours, theirs) {
        (Err(ExactFailure::NoIntercept(_)), None) => Ok(()),
        (Err(ExactFailure::NoIntercept(n)), Some(r)) => Err(format!(
            "we say no intercept ({n}), the reference finds J = {}",
            r.cost
        )),
        (Err(e), _) => Err(format!("{e}")),
        // An intercept the reference missed, provided this file's own flight confirms it
        // (seen once in 10,000 cases, seed 9736).
        (Ok(sol), None) => own_flight(&p, &s, &sol)
            .map_err(|e| format!("the reference finds no intercept, we J = {}: {e}", sol.cost)),
        (Ok(sol), Some(r)) => {
            let rel = (sol.cost - r.cost) / r.cost;
            // Cheaper than the reference is a path the reference missed, provided this file's
            // own flight below confirms it reaches the carrier at that cost (seen once in
            // 4000 cases, seed 2620); dearer is an extremal the planner missed.
            if rel > COST_REL_TOL {
                return Err(format!(
                        "J = {} vs reference {} (rel {rel:.2e}; {:?}, {} extremals, reference {}) {p:?} {s:?}",
                        sol.cost, r.cost, sol.shape(), sol.certificate.extremals_found, r.extremals_found
                    ));
            }
            let r0 = s.range_m();
            if !sol.residuals.passes(r0) {
                return Err(format!("flight check: {:?}", sol.residuals));
            }
            own_flight(&p, &s, &sol)?;
            // The proven lower bound holds under both optima: ours and the reference's
            // (found without our search, so a bound that only our answers satisfy fails).
            if !(sol.certificate.lower_bound_cost <= sol.cost
                && sol.certificate.lower_bound_cost <= r.cost * (1.0 + 1e-12)
                && sol.certificate.runner_up_cost.is_none_or(|c| c >= sol.cost))
            {
                return Err(format!("certificate {:?}", sol.certificate));
            }
            // The hard bound holds along the whole flown path.
            if p.hard_bound {
                let times: Vec<f64> = (0..=200).map(|i| sol.time_s * i as f64 / 200.0).collect();
                if let Some((_, c)) = sol
                    .sample(&p, &s, &times)
                    .iter()
                    .find(|(_, c)| c.abs() > 1.0 + 1e-12)
                {
                    return Err(format!("control {c} exceeds the hard bound"));
                }
            }
            Ok(())
        }
    }
}

/// The corner the uniform domain rarely draws: a UAV already near its collision course (what
/// guidance and fleet sequencing produce most), headings `1e-10` to `0.1` rad off it either
/// side, against the reference. Newton one step from such a seed lands on a turn that stops
/// short of the line of sight; a bound that ruled such iterates out lost optima here (up to 24x)
/// while the uniform domain saw none in 20,000.
#[test]
fn exact_plans_near_the_collision_course_match_the_reference() {
    use intercept_planner::feasibility::collision_course;
    const OFFSETS: [f64; 8] = [1e-10, -1e-6, 1e-3, -0.1, 0.1, -1e-3, 1e-6, -1e-10];
    let n = cases(2000) / 5;
    let failures = over_domain(n, |seed| {
        let (p, mut s) = domain_case(seed);
        let Ok(cc) = collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m) else {
            return Ok(());
        };
        s.heading_rad = cc.heading_rad + OFFSETS[seed as usize % OFFSETS.len()];
        let theirs = reference_optimum(&reference_problem(&p, &s));
        match (optimal::solve(&p, &s), theirs) {
            (Err(ExactFailure::NoIntercept(_)), None) => Ok(()),
            (Err(e), r) => Err(format!("{e} (reference {:?})", r.map(|r| r.cost))),
            (Ok(sol), None) => own_flight(&p, &s, &sol),
            (Ok(sol), Some(r)) => {
                let rel = (sol.cost - r.cost) / r.cost;
                if rel > COST_REL_TOL {
                    return Err(format!(
                        "J = {} vs reference {} {p:?} {s:?}",
                        sol.cost, r.cost
                    ));
                }
                own_flight(&p, &s, &sol)
            }
        }
    });
    assert_none_failed(&failures, n);
}

/// A free plan near the collision course (a review's case, domain seed 1686's geometry with the
/// heading 0.1 rad off the course): the reference's optimum, J = 106.34, where the crossing rule
/// on Newton's iterates had answered 2569.36 (its own lower bound was 33.15).
#[test]
fn a_plan_near_the_collision_course_keeps_its_optimum() {
    let p = Params {
        uav_speed_mps: 20.0,
        carrier_speed_mps: 12.133602366111287,
        turn_radius_m: 1478.434326916431,
        control_weight: 14.379788760732934,
        hard_bound: true,
    };
    let s = RelativeState {
        x_m: -974.1666306751316,
        y_m: 225.83041353870294,
        heading_rad: 2.876358160347188,
    };
    let sol = optimal::solve(&p, &s).unwrap();
    let r = reference_optimum(&reference_problem(&p, &s)).unwrap();
    assert!(
        (sol.cost - r.cost).abs() <= COST_REL_TOL * r.cost,
        "J {} vs reference {}",
        sol.cost,
        r.cost
    );
    own_flight(&p, &s, &sol).unwrap();
}

/// A held capture near the collision course (a review's case, domain seed 735's geometry with
/// the heading 0.1 rad off the course, held to 1.01 of the free time): the held optimum is
/// J = 262.56; the bound's crossing rule on Newton's iterates had answered 1126.07.
#[test]
fn a_held_capture_near_the_collision_course_keeps_its_optimum() {
    use intercept_planner::optimal::timed::solve_no_earlier;
    let p = Params {
        uav_speed_mps: 20.0,
        carrier_speed_mps: 19.31818717905831,
        turn_radius_m: 103.92923975671313,
        control_weight: 0.5291428995510687,
        hard_bound: true,
    };
    let s = RelativeState {
        x_m: 80.74885428296709,
        y_m: 996.7344794537752,
        heading_rad: 0.292945378171758,
    };
    let free = optimal::solve(&p, &s).unwrap();
    let sol = solve_no_earlier(&p, &s, 1.01 * free.time_s).unwrap();
    assert!(sol.cost < 262.57, "J {}", sol.cost);
    own_flight(&p, &s, &sol).unwrap();
}

fn scenario(
    p: &Params,
    s: &RelativeState,
    rotate: f64,
    shift: Vector2<f64>,
    mirror: bool,
) -> Scenario {
    // The UAV at `shift`, the carrier at the relative position moving along +x, then turned.
    let m = if mirror { -1.0 } else { 1.0 };
    let rot = Rotation2::new(rotate);
    Scenario {
        uav: UavState {
            position_m: shift,
            heading_rad: m * s.heading_rad + rotate,
            speed_mps: p.uav_speed_mps,
        },
        carrier: CarrierState {
            position_m: rot * Vector2::new(s.x_m, m * s.y_m) + shift,
            velocity_mps: rot * Vector2::new(p.carrier_speed_mps, 0.0),
        },
        min_turn_radius_m: p.turn_radius_m,
        control_weight: p.control_weight,
        hard_control_bound: p.hard_bound,
        capture_radius_m: 0.0,
    }
}

#[test]
fn plans_are_invariant_under_rigid_motions_and_the_mirror() {
    let n = cases(2000) / 4;
    let failures = over_domain(n, |seed| {
        let (p, s) = domain_case(seed);
        let req = |sc| PlanRequest {
            scenario: sc,
            method: Method::Optimal,
            trajectory_samples: 0,
            compare_with_optimal: false,
            carrier_turn_rate_radps: 0.0,
            earliest_capture_time_s: None,
        };
        let base = plan(&req(scenario(&p, &s, 0.0, Vector2::zeros(), false)));
        let angle = 0.7 + seed as f64;
        let shift = Vector2::new(3e3 * (seed as f64).sin(), -2e3);
        for other in [
            plan(&req(scenario(&p, &s, angle, shift, false))),
            plan(&req(scenario(&p, &s, 0.0, Vector2::zeros(), true))),
        ] {
            match (&base, &other) {
                (Ok(a), Ok(b)) => {
                    // A rotation changes the inputs in their last bits; where two extremals tie
                    // to within that the choice may flip, so compare costs, not paths.
                    if (a.cost - b.cost).abs() > 1e-9 * a.cost {
                        return Err(format!("J {} vs {}", a.cost, b.cost));
                    }
                }
                (Err(a), Err(b)) if a.to_string() == b.to_string() => {}
                (a, b) => {
                    return Err(format!(
                        "{:?} vs {:?}",
                        a.as_ref().map(|p| p.cost),
                        b.as_ref().map(|p| p.cost)
                    ))
                }
            }
        }
        Ok(())
    });
    assert_none_failed(&failures, n);
}

/// The domain case of `seed` and its exact optimum, when there is one that takes under 400 s
/// (longer flights, speeds nearly equal, are not flown by the flight tests, at any number of
/// cases).
fn flyable_optimum(seed: u64) -> Option<(Params, RelativeState, ExactSolution)> {
    let (p, s) = domain_case(seed);
    let sol = optimal::solve(&p, &s).ok()?;
    (sol.time_s <= 400.0).then_some((p, s, sol))
}

/// A closed-loop flight under `law` at 100 Hz until capture within `radius_m` or `t_max_s`.
fn fly_at_100_hz(
    p: &Params,
    s: &RelativeState,
    law: &mut dyn intercept_planner::guidance::GuidanceLaw,
    radius_m: f64,
    t_max_s: f64,
) -> intercept_planner::simulation::closed_loop::Run {
    run(p, s, law, radius_m, 0.01, t_max_s, false)
}

/// The optimal-feedback law flown at 100 Hz (command held between updates) from every feasible
/// case whose optimum takes under 400 s: it captures (within 1e-3 of the initial range) at a
/// flown cost within 0.5% of the plan's optimum, and never below it by more than the capture
/// radius allows. 200 cases in CI (a tenth of `INTERCEPT_DOMAIN_CASES`).
#[test]
fn optimal_feedback_at_100_hz_captures_at_the_planned_cost() {
    let n = cases(2000) / 10;
    let failures = over_domain(n, |seed| {
        let Some((p, s, sol)) = flyable_optimum(seed) else {
            return Ok(());
        };
        let radius = 1e-3 * s.range_m();
        let mut law = OptimalFeedback::new(p, radius);
        let r = fly_at_100_hz(&p, &s, &mut law, radius, 2.0 * sol.time_s + 10.0);
        if r.end != RunEnd::Captured {
            return Err(format!(
                "not captured: min range {} (optimum J {})",
                r.min_range_m, sol.cost
            ));
        }
        // Stopping at the capture radius saves at most radius over the slowest closing speed.
        let slack = radius / (p.uav_speed_mps - p.carrier_speed_mps).abs().max(1.0);
        if r.cost > 1.005 * sol.cost || r.cost < sol.cost - slack - 1e-6 * sol.cost {
            return Err(format!("flown J {} vs optimum {}", r.cost, sol.cost));
        }
        Ok(())
    });
    assert_none_failed(&failures, n);
}

/// Proportional navigation (N = 3) flown at 100 Hz over the domain: never cheaper than the exact
/// optimum (any flown path is a candidate of the same problem, so a cheaper one would expose the
/// solver; the law is independent of it). PN need not capture (a turn circle wider than the
/// range, a faster carrier): the share that does is printed, not asserted.
#[test]
fn proportional_navigation_is_never_cheaper_than_the_optimum() {
    let n = cases(2000) / 10;
    let captured = std::sync::atomic::AtomicU64::new(0);
    let compared = std::sync::atomic::AtomicU64::new(0);
    let ratios = std::sync::Mutex::new(vec![]);
    let failures = over_domain(n, |seed| {
        let Some((p, s, sol)) = flyable_optimum(seed) else {
            return Ok(());
        };
        compared.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let radius = 1e-3 * s.range_m();
        let mut law = ProportionalNavigation {
            params: p,
            capture_radius_m: radius,
            navigation_constant: 3.0,
        };
        let r = fly_at_100_hz(&p, &s, &mut law, radius, 3.0 * sol.time_s + 10.0);
        if r.end != RunEnd::Captured {
            return Ok(());
        }
        captured.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        ratios.lock().unwrap().push(r.cost / sol.cost);
        // As for optimal feedback: stopping at the capture radius saves at most radius over
        // the slowest closing speed; the integration's own error is far below 1e-6.
        let slack = radius / (p.uav_speed_mps - p.carrier_speed_mps).abs().max(1.0);
        if r.cost < sol.cost - slack - 1e-6 * sol.cost {
            return Err(format!(
                "PN flew J {} below the optimum {}",
                r.cost, sol.cost
            ));
        }
        Ok(())
    });
    let mut ratios = ratios.into_inner().unwrap();
    ratios.sort_by(f64::total_cmp);
    let at = |q: f64| ratios.get(((ratios.len().max(1) - 1) as f64 * q) as usize);
    println!(
        "proportional navigation captured in {} of {} cases with an optimum; flown J over the optimum: median {:?}, p90 {:?}",
        captured.into_inner(),
        compared.into_inner(),
        at(0.5),
        at(0.9)
    );
    assert_none_failed(&failures, n);
}

/// A faster carrier under the hard bound is out of reach from `t` on: beyond the later root of
/// `|d(t)| = v_u t` by length, and up to it by `bound::may_capture_between`.
fn out_of_reach_after(p: &Params, s: &RelativeState, t: f64) -> bool {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    if !(p.hard_bound && vd > vu) {
        return false;
    }
    let (a, b, c) = (
        vd * vd - vu * vu,
        2.0 * s.x_m * vd,
        s.x_m * s.x_m + s.y_m * s.y_m,
    );
    let disc = b * b - 4.0 * a * c;
    disc < 0.0 || {
        let latest = (-b + disc.sqrt()) / (2.0 * a);
        !optimal::bound::may_capture_between(p, s, t, latest * 1.01, 1024)
    }
}

/// The earliest capture time over the domain (`optimal::timed`): each case with `beta > 0` and
/// a free optimum, held to `T = t* (1 + u)`, `u` in `[0.01, 1.5]` (a quarter within 5%). The
/// answer must capture at `T` (held) or later (a free extremal), fly to the carrier on this
/// file's own RK4 flight, and cost at least the free optimum and at least `T`.
#[test]
fn held_captures_meet_their_time_and_fly_to_the_carrier_over_the_domain() {
    use intercept_planner::optimal::timed::solve_no_earlier;
    let n = cases(2000) / 5;
    let stats = std::sync::Mutex::new((0usize, 0usize, [0usize; 3]));
    let failures = over_domain(n, |seed| {
        let (p, s) = domain_case(seed);
        if p.control_weight == 0.0 {
            return Ok(());
        }
        let Ok(free) = optimal::solve(&p, &s) else {
            return Ok(());
        };
        let mut r = intercept_planner::examples::SplitMix64::new(seed ^ 0x71ED);
        let u = if r.uniform() < 0.25 {
            r.within(0.01, 0.05)
        } else {
            r.within(0.01, 1.5)
        };
        let t = free.time_s * (1.0 + u);
        // The independent reference's free extremals that capture after T: each is a path the
        // answer may not cost more than (it captures no earlier than T), found without the
        // planner's search or its pruning.
        let later = reference_extremals(&reference_problem(&p, &s))
            .into_iter()
            .filter(|e| e.time_s >= t)
            .map(|e| (e.cost, e.time_s))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let sol = match solve_no_earlier(&p, &s, t) {
            Ok(sol) => sol,
            // Checked here: the reference finds no free extremal after T, and no path v_u t long
            // reaches the carrier at T, nor later (at 2T, 4T); or, for a faster carrier under
            // the hard bound, the turn-aware proof holds up to where the length alone rules
            // capture out (`bound::may_capture_between`, whose soundness its unit test checks
            // against flown paths).
            Err(ExactFailure::NoIntercept(_))
                if later.is_none()
                    && ([1.0, 2.0, 4.0].iter().all(|k| {
                        let tk = k * t;
                        p.uav_speed_mps * tk < (s.x_m + p.carrier_speed_mps * tk).hypot(s.y_m)
                    }) || out_of_reach_after(&p, &s, t)) =>
            {
                return Ok(());
            }
            Err(e) => {
                return Err(format!(
                    "T {t} (free {}): {e}; the reference's cheapest later capture {later:?}",
                    free.time_s
                ))
            }
        };
        if let Some((cost, time_s)) = later {
            if sol.cost > cost * (1.0 + COST_REL_TOL) {
                return Err(format!(
                    "T {t}: J {} at {}, but the reference's free extremal captures at {time_s} for {cost}",
                    sol.cost, sol.time_s
                ));
            }
        }
        if sol.time_s < t * (1.0 - 1e-9) {
            return Err(format!("captures at {} before {t}", sol.time_s));
        }
        if sol.held_capture_time_s.is_some() && (sol.time_s - t).abs() > 1e-9 * t {
            return Err(format!("held at {t} but captures at {}", sol.time_s));
        }
        if sol.cost < free.cost * (1.0 - 1e-12) || sol.cost < t * (1.0 - 1e-12) {
            return Err(format!(
                "J {} below the free {} or T {t}",
                sol.cost, free.cost
            ));
        }
        own_flight(&p, &s, &sol)?;
        let mut st = stats.lock().unwrap();
        st.0 += 1;
        st.1 += sol.held_capture_time_s.is_some() as usize;
        st.2[sol.oscillations().min(2) as usize] += 1;
        Ok(())
    });
    let st = stats.lock().unwrap();
    println!(
        "held captures: {} answered, {} held, by oscillations {:?}",
        st.0, st.1, st.2
    );
    assert_none_failed(&failures, n);
}
