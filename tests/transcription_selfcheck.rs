//! Checks of the direct-transcription reference for the fixed-final-time problem
//! (tests/transcription/mod.rs) against closed forms and checks that need none of its
//! machinery: finite differences, a linear-quadratic small-turn solution, the straight path,
//! Dubins' minimum time under the hard bound, an RK4 flight of its controls, the order of
//! convergence, and optimum costs computed by the Pontryagin shooting reference
//! (tests/reference) at the free optimum's own time.

mod transcription;

use std::f64::consts::PI;
use transcription::*;

#[allow(clippy::too_many_arguments)] // the problem's numbers, named at each call
fn problem(
    x0: f64,
    y0: f64,
    th0: f64,
    vd: f64,
    r: f64,
    beta: f64,
    hard: bool,
    tf: f64,
) -> FixedTimeProblem {
    FixedTimeProblem {
        x0_m: x0,
        y0_m: y0,
        theta0_rad: th0,
        uav_speed_mps: 20.0,
        carrier_speed_mps: vd,
        turn_radius_m: r,
        control_weight: beta,
        hard_bound: hard,
        capture_time_s: tf,
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// RK4 flight of a solution's piecewise-linear control, by its own integrator (not the
/// module's quadrature): (miss, cost). Each mesh interval (where the control is linear) is
/// split in `sub` steps.
fn rk4_flight(p: &FixedTimeProblem, t: &Transcribed, sub: usize) -> (f64, f64) {
    let a = p.uav_speed_mps / p.turn_radius_m;
    let f = |tt: f64, s: [f64; 4]| -> [f64; 4] {
        let c = t.control_at(tt);
        [
            p.carrier_speed_mps - p.uav_speed_mps * s[2].cos(),
            -p.uav_speed_mps * s[2].sin(),
            a * c,
            c * c,
        ]
    };
    let mut s = [p.x0_m, p.y0_m, p.theta0_rad, 0.0];
    for w in t.node_times_s.windows(2) {
        let h = (w[1] - w[0]) / sub as f64;
        for i in 0..sub {
            let tt = w[0] + i as f64 * h;
            let k1 = f(tt, s);
            let s2: [f64; 4] = std::array::from_fn(|j| s[j] + 0.5 * h * k1[j]);
            let k2 = f(tt + 0.5 * h, s2);
            let s3: [f64; 4] = std::array::from_fn(|j| s[j] + 0.5 * h * k2[j]);
            let k3 = f(tt + 0.5 * h, s3);
            let s4: [f64; 4] = std::array::from_fn(|j| s[j] + h * k3[j]);
            let k4 = f(tt + h, s4);
            for j in 0..4 {
                s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
    }
    (s[0].hypot(s[1]), p.capture_time_s + p.control_weight * s[3])
}

/// Minimum capture time with `|c| <= 1` (Dubins: the shortest path to a point with free
/// final heading is a turn at the minimum radius then a straight tangent, or a single arc
/// when the point is inside the turning circle), by bisection on T of
/// `length(T) = v_u T` for the carrier's position at T. Closed-form geometry, independent of
/// the module. Only the turn-then-straight case is handled (asserted).
fn dubins_min_time(p: &FixedTimeProblem) -> f64 {
    let len = |tf: f64| -> f64 {
        let (px, py) = (p.x0_m + p.carrier_speed_mps * tf, p.y0_m);
        let r = p.turn_radius_m;
        let mut best = f64::INFINITY;
        for sense in [1.0_f64, -1.0] {
            let th0 = sense * p.theta0_rad;
            let (qx, qy) = (px, sense * py);
            let (cx, cy) = (-r * th0.sin(), r * th0.cos());
            let d = (qx - cx).hypot(qy - cy);
            assert!(d > r, "the point is inside a turning circle");
            let phi0 = th0 - 0.5 * PI;
            let phit = (qy - cy).atan2(qx - cx) - (r / d).acos();
            let turn = (phit - phi0).rem_euclid(2.0 * PI);
            best = best.min(r * turn + (d * d - r * r).sqrt());
        }
        best
    };
    let mut hi = 1.0;
    while len(hi) > p.uav_speed_mps * hi {
        hi *= 1.5;
    }
    let mut lo = hi / 1.5;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if len(mid) > p.uav_speed_mps * mid {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// Analytic derivatives against central differences, on a non-uniform mesh. Differences with
/// step 1e-6 err by O(1e-12 f''') + O(1e-16 f / 1e-6), i.e. ~1e-9 of the entries' scale;
/// a wrong term (a missing hat-function piece, a sign) would be O(1).
#[test]
fn derivatives_match_finite_differences() {
    let p = problem(800.0, 300.0, 2.0, 10.0, 100.0, 1.0, false, 120.0);
    let n = 30;
    let times: Vec<f64> = (0..=n)
        .map(|k| {
            let u = k as f64 / n as f64;
            120.0 * (0.6 * u * u + 0.4 * u)
        })
        .collect();
    let controls: Vec<f64> = (0..=n).map(|k| 0.4 * (0.7 * k as f64).sin()).collect();
    let worst = derivative_check(&p, &times, &controls, [0.03, -0.05]).unwrap();
    assert!(worst < 1e-6, "derivative mismatch {worst:e}");
}

/// A straight path. (a) The carrier at rest dead ahead at exactly `v_u T`: the feasible set
/// is the single control `c = 0`, `J = T` exactly (the cost is computed exactly and the end
/// point to round-off). (b) A moving carrier on a collision course: `c = 0` is feasible and
/// `J >= T` for every control, so it is the global optimum, non-degenerate; from a wiggly
/// start Newton must return to it: at the KKT tolerance 1e-9 the control is ~1e-9 (measured
/// 3e-7 at most) and `J - T = beta int c^2 <= 1e-10 T`.
#[test]
fn straight_path_is_the_optimum() {
    let p = problem(1000.0, 0.0, 0.0, 0.0, 50.0, 1.0, false, 50.0);
    let s = solve(&p, &[0.0, 0.0], 100).expect("straight path");
    assert_eq!(s.cost, 50.0);
    assert!(s.miss_m <= 1e-9 && max_abs(&s.node_controls) == 0.0);
    let lo = local_optima(&p, &[], 100);
    assert!(!lo.is_empty() && (lo[0].cost - 50.0).abs() <= 1e-12 * 50.0);

    // Collision course: 20 t (cos th, sin th) = (600 + 10 t, 400) at t = T.
    let (x0, y0, vd, vu) = (600.0_f64, 400.0_f64, 10.0_f64, 20.0_f64);
    let (qa, qb, qc) = (vu * vu - vd * vd, -2.0 * x0 * vd, -(x0 * x0 + y0 * y0));
    let tf = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
    let th = y0.atan2(x0 + vd * tf);
    let p = problem(x0, y0, th, vd, 50.0, 1.0, false, tf);
    let lo = local_optima(&p, &[], 100);
    assert!(
        !lo.is_empty() && lo[0].cost - tf <= 1e-12 * tf,
        "{:?}",
        lo.first().map(|t| t.cost - tf)
    );
    let s = solve(&p, &[0.3, -0.2, 0.1], 100).expect("from a wiggle");
    assert!(
        s.cost - tf <= 1e-10 * tf && s.cost >= tf,
        "J - T = {:e}",
        s.cost - tf
    );
    assert!(max_abs(&s.node_controls) < 1e-5 && s.miss_m < 1e-8);
}

/// A closed form with a genuine turn. The brief's suggestion (a circular arc of constant `c`
/// onto a carrier at rest) is NOT an optimum: the final heading is free, so Pontryagin's
/// transversality gives `mu_th(T) = 0`, i.e. `c(T) = 0`. The check below shows the solver
/// finds a strictly cheaper path than the arc, with `c(T) = 0`.
///
/// Instead: a small turn. UAV at the origin heading +x, carrier at rest at `(X, Y)`; for small
/// headings `y(T) = 0` reads `int th = Y / v_u` and `x(T) = 0` reads `int th^2 = 2 (T - X/v_u)`.
/// Minimising `int th'^2` with `th(0) = 0`, `th'(T) = 0` (free end) under the first alone gives
/// `th = k (T t - t^2/2)`, `k = 3 Y / (v_u T^3)`: a linear ramp `c = k (T - t) R/v_u`, and
/// `J_lin = T + beta k^2 T^3 R^2 / (3 v_u^2)`; `X` is set to what that path needs
/// (`T - X/v_u = k^2 T^5 / 15`), so the second constraint's multiplier vanishes to leading
/// order. The exact optimum differs by `O(th_max^2)` relatively: `e = (J - T)/(J_lin - T) - 1`
/// must scale like `th_max^2` (ratio 4 per halving; measured e = 0.229 th_max^2 from 0.08 down
/// to 0.0025), and its extrapolation to zero amplitude must vanish (measured -3e-8, bounded
/// here by 1e-6). The ramp is exactly piecewise linear, so the discretisation adds nothing
/// (`|J_2N - J_N|` ~ 1e-15).
#[test]
fn small_turn_matches_the_linear_quadratic_closed_form() {
    let (vu, rc, tf, beta) = (20.0_f64, 100.0_f64, 50.0_f64, 1.0_f64);
    let a = vu / rc;
    let mut errs = Vec::new();
    for thmax in [0.02, 0.01] {
        let amp = 2.0 * tf * thmax / 3.0; // int th dt
        let k = 3.0 * amp / tf.powi(3);
        let p = problem(
            vu * (tf - k * k * tf.powi(5) / 15.0),
            vu * amp,
            0.0,
            0.0,
            rc,
            beta,
            false,
            tf,
        );
        let jlin = tf + beta * k * k * tf.powi(3) / (3.0 * a * a);
        let (fine, _, diff) = refined(&p, &[0.0, 0.0], 50).expect("small turn");
        assert!(diff < 1e-12 * tf && fine.kkt_residual < 1e-8);
        errs.push((fine.cost - tf) / (jlin - tf) - 1.0);
        // The control is the ramp to the same relative order.
        let c0 = k * tf / a;
        let worst = (0..=100)
            .map(|i| {
                let t = tf * i as f64 / 100.0;
                (fine.control_at(t) - k * (tf - t) / a).abs()
            })
            .fold(0.0_f64, f64::max);
        assert!(
            worst < 3.0 * thmax * thmax * c0,
            "control off the ramp by {worst:e}"
        );
        // Multi-start finds nothing cheaper.
        let lo = local_optima(&p, &[], 50);
        assert!(
            lo[0].cost >= fine.cost - 1e-12 * tf,
            "{} < {}",
            lo[0].cost,
            fine.cost
        );
    }
    let (e2, e1) = (errs[0], errs[1]);
    assert!(e1.abs() < 1e-4, "relative error {e1:e} at 0.01 rad");
    assert!(
        (3.8..4.2).contains(&(e2 / e1)),
        "not second order in amplitude: {}",
        e2 / e1
    );
    assert!(
        ((4.0 * e1 - e2) / 3.0).abs() < 1e-6,
        "extrapolation {:e}",
        (4.0 * e1 - e2) / 3.0
    );

    // The constant-c arc: feasible, but not optimal.
    let (r, phi) = (200.0, 1.2);
    let t_arc = r * phi / vu;
    let c_arc = rc / r;
    let p = problem(
        r * phi.sin(),
        r * (1.0 - phi.cos()),
        0.0,
        0.0,
        rc,
        beta,
        false,
        t_arc,
    );
    let j_arc = t_arc + beta * c_arc * c_arc * t_arc;
    let s = solve(&p, &[c_arc, c_arc], 100).expect("from the arc");
    assert!(s.miss_m < 1e-9);
    assert!(
        j_arc - s.cost > 0.05 * (j_arc - t_arc),
        "arc {j_arc} vs {}",
        s.cost
    );
    assert!(
        s.control_at(t_arc).abs() < 0.05 * c_arc,
        "c(T) = {}",
        s.control_at(t_arc)
    );
}

/// Order of convergence on nested meshes (every interval bisected, so each level's control
/// space holds the previous one's and the cost can only decrease). The brief expected
/// O(dt^2); the transcription is a Ritz method at a stationary point, so the cost error is
/// quadratic in the O(dt^2) control error: O(dt^4). Observed orders 4.00-4.01 (from N = 25);
/// asserted in [3.7, 4.3]. `refined`'s order-4 extrapolation at N = 100 must agree with the
/// one from the 100/200 levels to a tenth of its own `|J_2N - J_N|`.
#[test]
fn cost_converges_at_fourth_order() {
    let cases = [
        problem(800.0, 300.0, 2.0, 10.0, 100.0, 1.0, false, 120.0),
        problem(1000.0, 0.0, 3.0, 15.0, 300.0, 5.0, false, 260.0),
    ];
    for p in cases {
        let lo = local_optima(&p, &[], 25);
        let mut levels = vec![lo[0].clone()];
        for _ in 0..3 {
            let next = solve_bisected(&p, levels.last().unwrap()).expect("bisected level");
            levels.push(next);
        }
        let j: Vec<f64> = levels.iter().map(|l| l.cost).collect();
        let d: Vec<f64> = j.windows(2).map(|w| w[0] - w[1]).collect();
        assert!(d.iter().all(|&x| x > 0.0), "not decreasing: {j:?}");
        for w in d.windows(2).skip(1) {
            let order = (w[0] / w[1]).log2();
            assert!((3.7..4.3).contains(&order), "order {order} from {j:?}");
        }
        let start: Vec<f64> = (0..=2000)
            .map(|i| levels[3].control_at(p.capture_time_s * i as f64 / 2000.0))
            .collect();
        let (fine, ex, diff) = refined(&p, &start, 100).expect("refined");
        let t = std::time::Instant::now();
        let _ = refined(&p, &start, 200).expect("refined at 200");
        println!("refined at N = 200 (and 400): {:?}", t.elapsed());
        let ex_ref = levels[3].cost - (levels[2].cost - levels[3].cost) / 15.0;
        println!(
            "extrapolations {ex} vs {ex_ref}: {:e}, diff {diff:e}",
            ex - ex_ref
        );
        assert!(
            (ex - ex_ref).abs() < 0.1 * diff + 1e-12 * fine.cost,
            "extrapolations {ex} vs {ex_ref}, diff {diff:e}"
        );
    }
}

/// The hard bound, active. Dubins gives the minimum capture time with `|c| <= 1`; the
/// discrete controls are a subset of the continuous ones, so below it there is no discrete
/// solution either; just above it the optimum must saturate. The soft optimum at the same T
/// exceeds 1, so the hard optimum costs more (the soft problem is a relaxation).
#[test]
fn hard_bound_active() {
    let p = problem(800.0, 300.0, 2.0, 10.0, 300.0, 1.0, true, 0.0);
    let tmin = dubins_min_time(&p);
    let below = FixedTimeProblem {
        capture_time_s: 0.995 * tmin,
        ..p
    };
    assert!(local_optima(&below, &[], 50).is_empty());
    let p = FixedTimeProblem {
        capture_time_s: 1.01 * tmin,
        ..p
    };
    let lo = local_optima(&p, &[], 100);
    let best = lo.first().expect("feasible just above the minimum time");
    assert!(max_abs(&best.node_controls) <= 1.0);
    let saturated = best.node_controls.iter().filter(|v| v.abs() == 1.0).count();
    assert!(saturated >= 5, "only {saturated} nodes at the bound");
    assert!(best.kkt_residual < 1e-8 && best.miss_m < 1e-9);
    let (miss, cost) = rk4_flight(&p, best, 50);
    assert!(
        miss < 1e-6 && (cost - best.cost).abs() < 1e-9 * cost,
        "{miss} {cost}"
    );
    let soft = local_optima(
        &FixedTimeProblem {
            hard_bound: false,
            ..p
        },
        &[],
        100,
    );
    assert!(max_abs(&soft[0].node_controls) > 1.2);
    assert!(
        best.cost > soft[0].cost + 1e-3,
        "{} vs soft {}",
        best.cost,
        soft[0].cost
    );
    let (fine, _, diff) = refined(&p, &best.controls, 100).expect("refined, hard");
    assert!((fine.cost - best.cost).abs() <= 2.0 * diff + 1e-9 * fine.cost);
}

/// At the free-time optimum's own time T*, the fixed-time optimum is that optimum, so its
/// cost must equal J* from tests/reference (an indirect shooting method on the canonical
/// system: no shared code). Values computed by `reference_optimum` (tests/reference at the
/// time of writing) for three of its randomised cases, one with the hard bound. The
/// transcription's cost is a Ritz upper bound (`J_2N >= J*`, up to round-off); the
/// extrapolated cost must agree within the error bar `|J_2N - J_N|` (soft: measured
/// agreement 1e-13..6e-11 relative, far inside it).
#[test]
fn agrees_with_the_pontryagin_reference() {
    let cases = [
        (
            problem(
                -885.8418757918897,
                463.9872531584314,
                3.200701360494918,
                19.450781818902918,
                49.568241833713735,
                4.2247097817944885,
                false,
                29.723402733901985,
            ),
            32.882676470623785,
        ),
        (
            problem(
                -207.18730858391706,
                978.3012926301144,
                4.022988256794368,
                9.622979555899994,
                132.68762058254578,
                0.6034010178395915,
                false,
                63.402047816179866,
            ),
            80.061_015_852_781_03,
        ),
        (
            problem(
                10.912652847700082,
                999.9404552311231,
                5.027767932047659,
                5.510750106456265,
                5.549616009217521,
                0.10209903352106516,
                true,
                52.77221053090942,
            ),
            52.838_090_799_210_34,
        ),
    ];
    for (p, jstar) in cases {
        let lo = local_optima(&p, &[], 100);
        let best = lo.first().expect("an optimum");
        let start: Vec<f64> = (0..=4000)
            .map(|i| best.control_at(p.capture_time_s * i as f64 / 4000.0))
            .collect();
        let (fine, ex, diff) = refined(&p, &start, 100).expect("refined");
        assert!(
            fine.cost >= jstar * (1.0 - 1e-10),
            "{} below J* {jstar}",
            fine.cost
        );
        assert!(
            (ex - jstar).abs() <= diff.max(1e-9 * jstar),
            "extrapolated {ex} vs J* {jstar} (diff {diff:e})"
        );
    }
}

/// The discrete solution is a genuine flight: flown by RK4 (the control is linear on each
/// mesh interval; 50 steps per interval, error far below 1e-6 m) it meets the carrier and
/// costs the same; and the module's 6-point Gauss rule agrees with 8 x 6 points per interval
/// (its error is ~(turn per interval)^12 x 2e-16).
#[test]
fn solutions_fly_and_the_quadrature_is_exact_enough() {
    let p = problem(800.0, 300.0, 2.0, 10.0, 100.0, 1.0, false, 120.0);
    for n in [40, 200] {
        let s = local_optima(&p, &[], n).remove(0);
        let (miss, cost) = rk4_flight(&p, &s, 50);
        assert!(miss < 1e-6, "RK4 miss {miss:e} at N = {n}");
        assert!((cost - s.cost).abs() < 1e-10 * cost);
        let (c8, m8) = evaluate_subdivided(&p, &s, 8).unwrap();
        assert!(m8 < 1e-8 && c8 == s.cost, "8x quadrature: miss {m8:e}");
    }
}

/// No solution when T is too short even for a straight line at full speed.
#[test]
fn infeasible_time_has_no_solution() {
    let p = problem(800.0, 300.0, 2.0, 10.0, 100.0, 1.0, false, 40.0);
    assert!(solve(&p, &[0.1, 0.0], 50).is_none());
    assert!(local_optima(&p, &[], 50).is_empty());
}
