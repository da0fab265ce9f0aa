//! The held capture (`optimal::timed`, issue 11 item 1) against an independent reference: a
//! direct transcription of the fixed-time problem (`tests/transcription`: piecewise-linear
//! control, exact Newton-KKT, std only; it shares no code with the planner's elliptic integrals
//! nor with `tests/reference`).
//!
//! Tolerances, from the transcription's own accuracy: its discrete optimum is a real control
//! of the continuous problem (a Ritz method), so its cost is an upper bound of its branch's
//! optimum, converging like `h^4`; `|J_2N - J_N|` bounds its error (measured: the soft case
//! within 4e-10 of the indirect reference, the hard within 7e-8), and the planner's rounding is
//! ~1e-12. `INTERCEPT_DOMAIN_CASES=N` sets the cases (default 2000, of which a tenth are held
//! here; every fifth of those also gets the transcription's multi-start).

mod transcription;

use intercept_planner::examples::{domain_case, SplitMix64};
use intercept_planner::frames::RelativeState;
use intercept_planner::optimal::{self, timed::solve_no_earlier};
use intercept_planner::problem::Params;
use transcription::{local_optima, refined, FixedTimeProblem};

fn cases() -> u64 {
    std::env::var("INTERCEPT_DOMAIN_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
        / 10
}

/// The transcription's problem of a domain case held to capture at `t`.
fn fixed_time(p: &Params, s: &RelativeState, t: f64) -> FixedTimeProblem {
    FixedTimeProblem {
        x0_m: s.x_m,
        y0_m: s.y_m,
        theta0_rad: s.heading_rad,
        uav_speed_mps: p.uav_speed_mps,
        carrier_speed_mps: p.carrier_speed_mps,
        turn_radius_m: p.turn_radius_m,
        control_weight: p.control_weight,
        hard_bound: p.hard_bound,
        capture_time_s: t,
    }
}

#[test]
fn held_captures_match_a_direct_transcription() {
    let n = cases();
    let mut compared = 0;
    let mut globally = 0;
    let mut skipped = vec![];
    let mut failures = vec![];
    for seed in 0..n {
        let (p, s) = domain_case(seed);
        if p.control_weight == 0.0 {
            continue;
        }
        let Ok(free) = optimal::solve(&p, &s) else {
            continue;
        };
        let mut r = SplitMix64::new(seed ^ 0x7EF);
        let t = free.time_s * (1.0 + r.within(0.01, 1.5));
        let Ok(sol) = solve_no_earlier(&p, &s, t) else {
            continue;
        };
        let fp = fixed_time(&p, &s, sol.time_s);
        // The planner's control, densely sampled, as the transcription's start (it must resolve
        // the sharpest turn).
        let times: Vec<f64> = (0..=4000).map(|k| sol.time_s * k as f64 / 4000.0).collect();
        let start: Vec<f64> = sol
            .sample(&p, &s, &times)
            .into_iter()
            .map(|(_, c)| c)
            .collect();
        let Some((fine, extrapolated, diff)) = refined(&fp, &start, 100) else {
            skipped.push(seed);
            continue;
        };
        let j = sol.cost;
        let rounding = 1e-9 * j;
        let (reference, bar) = if p.hard_bound {
            (fine.cost, diff.abs())
        } else {
            (extrapolated, diff.abs())
        };
        if (j - reference).abs() > bar + rounding {
            failures.push(format!(
                "seed {seed} T {}: planner {j} transcription {reference} (bar {bar})",
                sol.time_s
            ));
        }
        compared += 1;
        if compared % 5 == 0 {
            // Every local optimum the transcription's own starts find: none may be cheaper.
            if let Some(best) = local_optima(&fp, &[start], 100).first() {
                globally += 1;
                if best.cost < j - rounding - bar {
                    failures.push(format!(
                        "seed {seed} T {}: the transcription finds {} below the planner's {j}",
                        sol.time_s, best.cost
                    ));
                }
            }
        }
    }
    println!(
        "held captures against the transcription: {compared} compared, {globally} with its multi-start; not converged there: {skipped:?}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The transcription converges from the planner's own path: a case it cannot take is a
    // limit of the reference, listed above, and must stay rare.
    assert!(skipped.len() * 10 <= compared.max(1), "{skipped:?}");
}

/// Domain seed 942 held 1.5e-5 to 3.7e-5 of its free time later: the held path's costate `mu`
/// passes near zero there (fitted to the transcription: its direction turns by `pi` between
/// 1.1e-5 and 1.5e-5, `M` down to ~1e-3 of 1/s from 0.04), so `theta_c` turns by `pi` while `T`
/// barely moves, and the held optimum beyond (the same Left monotone branch, in a valley about
/// 0.005 rad wide) lies between the grid's points. A follow in `T` alone could not keep up
/// (the planner answered 155,000-372,000, and a dearer extremal at 3.7e-5: 40.722128 against
/// 40.721373); the arclength follow crosses it. The transcription, started from the planner's
/// own held path at 1.1e-5, is a real control of the continuous problem (a Ritz method, its
/// end met to its tolerance), so its cost bounds the optimum from above: the planner's global
/// optimum may not cost more (beyond its rounding, 1e-9).
#[test]
fn a_held_costate_through_zero_keeps_the_optimum() {
    let (p, s) = domain_case(942);
    let free = optimal::solve_free(&p, &s);
    let sol = free.solution.clone().unwrap();
    let near = optimal::timed::solve_held(&p, &s, &sol, &free.search, sol.time_s * (1.0 + 1.1e-5))
        .unwrap();
    let mut failures = vec![];
    for delay in [1.5e-5, 2e-5, 3e-5, 3.7e-5] {
        let t = sol.time_s * (1.0 + delay);
        let held = optimal::timed::solve_held(&p, &s, &sol, &free.search, t).unwrap();
        let times: Vec<f64> = (0..=400).map(|k| t * k as f64 / 400.0).collect();
        let start: Vec<f64> = near
            .sample(&p, &s, &times)
            .into_iter()
            .map(|(_, c)| c)
            .collect();
        let fp = fixed_time(&p, &s, t);
        let best = local_optima(&fp, &[start], 100);
        let reference = best.first().expect("the transcription converges").cost;
        if held.cost > reference * (1.0 + 1e-9) {
            failures.push(format!(
                "delay {delay}: planner {} transcription {reference}",
                held.cost
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
