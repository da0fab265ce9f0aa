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
use intercept_planner::optimal::{self, timed::solve_no_earlier};
use transcription::{local_optima, refined, FixedTimeProblem};

fn cases() -> u64 {
    std::env::var("INTERCEPT_DOMAIN_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
        / 10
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
        let fp = FixedTimeProblem {
            x0_m: s.x_m,
            y0_m: s.y_m,
            theta0_rad: s.heading_rad,
            uav_speed_mps: p.uav_speed_mps,
            carrier_speed_mps: p.carrier_speed_mps,
            turn_radius_m: p.turn_radius_m,
            control_weight: p.control_weight,
            hard_bound: p.hard_bound,
            capture_time_s: sol.time_s,
        };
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
