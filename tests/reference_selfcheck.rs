//! Checks of the independent reference solver (tests/reference/mod.rs) against closed forms,
//! the notes' reference numbers, and checks that need none of its machinery: the canonical
//! system of Pontryagin's principle integrated by plain RK4, and feasible comparison paths.

mod reference;

use reference::{
    reference_extremal, reference_extremals, reference_optimum, reference_optimum_dense,
    RefExtremal, RefOptimum, RefProblem,
};
use std::f64::consts::PI;

/// Relative problem from a world-frame scene: UAV at the origin with `heading`, carrier at
/// (cx, cy) moving with (vx, vy); x-axis along the carrier velocity (world x at rest).
#[allow(clippy::too_many_arguments)]
fn world(
    heading: f64,
    vu: f64,
    cx: f64,
    cy: f64,
    vx: f64,
    vy: f64,
    r: f64,
    beta: f64,
    hard: bool,
) -> RefProblem {
    let vd = vx.hypot(vy);
    let chi = if vd > 0.0 { vy.atan2(vx) } else { 0.0 };
    let (s, c) = chi.sin_cos();
    RefProblem {
        x0_m: c * cx + s * cy,
        y0_m: -s * cx + c * cy,
        theta0_rad: heading - chi,
        uav_speed_mps: vu,
        carrier_speed_mps: vd,
        turn_radius_m: r,
        beta,
        hard_bound: hard,
    }
}

fn opt(p: &RefProblem) -> RefOptimum {
    reference_optimum(p).unwrap_or_else(|| panic!("no optimum for {p:?}"))
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Small deterministic generator for the randomised checks.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A random problem over the domain: speed ratio in [0, 1.5], any bearing and heading,
/// delta in [0.005, 2] (log-uniform), beta in [0.01, 20] (log-uniform).
fn random_problem(g: &mut Lcg, hard: bool) -> RefProblem {
    let r0 = 1000.0;
    let bearing = g.range(-PI, PI);
    let delta = (0.005f64.ln() + g.next() * (2.0f64 / 0.005).ln()).exp();
    RefProblem {
        x0_m: r0 * bearing.cos(),
        y0_m: r0 * bearing.sin(),
        theta0_rad: g.range(-PI, PI),
        uav_speed_mps: 20.0,
        carrier_speed_mps: 20.0 * g.range(0.0, 1.5),
        turn_radius_m: delta * r0,
        beta: (0.01f64.ln() + g.next() * 2000f64.ln()).exp(),
        hard_bound: hard,
    }
}

/// A case of the brief (claim J = 36.874, t_f = 27.17): a faster carrier 1400 m behind and
/// 150 m aside, a turn radius 0.14 of the first range; its extremal is an S-turn.
fn s_turn_ahead_of_a_faster_carrier() -> RefProblem {
    let r0 = 1400f64.hypot(150.0);
    world(
        0.25,
        85.0,
        -1400.0,
        -150.0,
        105.0,
        0.0,
        0.14 * r0,
        4.0,
        false,
    )
}

/// The problem's (UAV speed, carrier speed, turn radius, beta).
fn speeds_radius_beta(p: &RefProblem) -> (f64, f64, f64, f64) {
    (
        p.uav_speed_mps,
        p.carrier_speed_mps,
        p.turn_radius_m,
        p.beta,
    )
}

// ---------------------------------------------------------------------------------------------
// Closed forms.

#[test]
fn straight_ahead_is_fifty_seconds() {
    for (beta, hard) in [(0.0, true), (1.0, false), (1.0, true), (20.0, false)] {
        let p = world(0.0, 20.0, 1000.0, 0.0, 0.0, 0.0, 50.0, beta, hard);
        let o = opt(&p);
        assert!(close(o.cost, 50.0, 1e-12), "{beta} {hard}: {o:?}");
        assert!(close(o.time_s, 50.0, 1e-12), "{beta} {hard}: {o:?}");
    }
}

#[test]
fn abeam_minimum_time_is_the_dubins_tangent() {
    // Carrier at rest abeam at (0, +-d), d > 2R: turn towards it by pi/2 + atan(R/L), then
    // the tangent of length L = sqrt((d - R)^2 - R^2).
    let (vu, r) = (20.0f64, 100.0f64);
    for d in [250.0, 400.0, 1000.0, 5000.0] {
        let l = ((d - r) * (d - r) - r * r).sqrt();
        let t = (r * (0.5 * PI + r.atan2(l)) + l) / vu;
        for side in [1.0, -1.0] {
            let p = world(0.0, vu, 0.0, side * d, 0.0, 0.0, r, 0.0, true);
            let e = reference_extremal(&p).unwrap();
            assert!(close(e.cost, t, 1e-10), "d={d} side={side}: {e:?} vs {t}");
            assert_eq!(e.kind, "CS");
            assert_eq!(e.sense, side as i32);
        }
    }
}

#[test]
fn paper_case_matches_the_notes() {
    // Notes section 7: feet and seconds, speeds swapped, beta = 3.5, theta0 = 0; in metres here.
    const FT: f64 = 0.3048;
    let (x0, y0) = (28.666 * FT, 32.569 * FT);
    let r0 = x0.hypot(y0);
    for (delta, tf, j) in [(0.08, 1.0209949, 1.0291181), (0.02, 1.0157806, 1.0175966)] {
        for hard in [false, true] {
            let p = RefProblem {
                x0_m: x0,
                y0_m: y0,
                theta0_rad: 0.0,
                uav_speed_mps: 80.0 * FT,
                carrier_speed_mps: 45.0 * FT,
                turn_radius_m: delta * r0,
                beta: 3.5,
                hard_bound: hard,
            };
            let o = opt(&p);
            assert!((o.time_s - tf).abs() < 6e-8, "{delta} {hard}: {o:?}");
            assert!((o.cost - j).abs() < 6e-8, "{delta} {hard}: {o:?}");
        }
    }
    // Table I as printed: the carrier is faster and ahead, no intercept.
    let p = RefProblem {
        x0_m: x0,
        y0_m: y0,
        theta0_rad: 0.0,
        uav_speed_mps: 45.0 * FT,
        carrier_speed_mps: 80.0 * FT,
        turn_radius_m: 0.08 * r0,
        beta: 3.5,
        hard_bound: false,
    };
    assert!(reference_optimum(&p).is_none());
}

#[test]
fn cases_of_the_brief() {
    // Values computed by this reference (and the claims they were checked against).
    let cases: [(RefProblem, f64, Option<f64>, &str, i32); 5] = [
        // claim J = 64.642136, t_f = 57.071068 (heading exactly away: both senses tie)
        (
            world(PI, 20.0, 1000.0, 0.0, 0.0, 0.0, 50.0, 1.0, false),
            64.64213562373,
            Some(57.0710678118),
            "monotone",
            0,
        ),
        // claim t_f = 90.1786
        (
            world(2.6, 20.0, 1000.0, 0.0, 0.0, 0.0, 300.0, 0.0, true),
            90.17857185638,
            Some(90.17857185638),
            "CS",
            -1,
        ),
        // claim J = 45.6981
        (
            world(-2.739, 20.0, -766.39, -642.37, 29.49, 0.0, 24.72, 7.0, true),
            45.69810112382,
            Some(37.94641332615),
            "monotone",
            -1,
        ),
        // claim J = 129.49216
        (
            world(PI / 2.0, 20.0, 100.0, 0.0, 0.0, 0.0, 300.0, 0.5, true),
            129.49216093473,
            Some(95.31687096963),
            "s-turn",
            1,
        ),
        // claim J = 36.874, t_f = 27.17
        (
            s_turn_ahead_of_a_faster_carrier(),
            36.87405785830,
            Some(27.16623452479),
            "s-turn",
            1,
        ),
    ];
    for (p, j, tf, kind, sense) in cases {
        let e = reference_extremal(&p).unwrap();
        assert!(close(e.cost, j, 1e-10), "{p:?}: {e:?}");
        if let Some(tf) = tf {
            assert!(close(e.time_s, tf, 1e-10), "{p:?}: {e:?}");
        }
        assert_eq!(e.kind, kind, "{e:?}");
        if sense != 0 {
            assert_eq!(e.sense, sense, "{e:?}");
        }
    }
}

#[test]
fn no_intercept_and_bad_inputs() {
    // Faster carrier moving away from a UAV behind it.
    let p = world(0.0, 20.0, 500.0, 0.0, 30.0, 0.0, 50.0, 1.0, false);
    assert!(reference_optimum(&p).is_none());
    let p = world(0.0, 20.0, 500.0, 0.0, 30.0, 0.0, 50.0, 0.0, true);
    assert!(reference_optimum(&p).is_none());
    let good = world(0.3, 20.0, 800.0, 300.0, 5.0, 0.0, 80.0, 1.0, true);
    assert!(reference_optimum(&good).is_some());
    for bad in [
        RefProblem {
            uav_speed_mps: 0.0,
            ..good
        },
        RefProblem {
            turn_radius_m: -1.0,
            ..good
        },
        RefProblem {
            beta: f64::NAN,
            ..good
        },
        RefProblem {
            x0_m: f64::INFINITY,
            ..good
        },
        RefProblem {
            carrier_speed_mps: -1.0,
            ..good
        },
    ] {
        assert!(reference_optimum(&bad).is_none(), "{bad:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// Checks with no closed form.

/// The canonical system (x, y, theta, mu_theta) of notes section 2, with the cost, integrated
/// BACKWARD in time by classical RK4 from the extremal's terminal point (x = y = 0,
/// theta = theta_c + D_f, mu_theta = 0) for the reported t_f. Returns (x, y, theta, J).
/// The heading is carried as D = theta - theta_c: near the collision course D is tiny and
/// theta itself would lose its digits to round-off.
fn canonical_backward(p: &RefProblem, e: &RefExtremal, steps: usize) -> [f64; 4] {
    let (vu, vd, r, beta) = speeds_radius_beta(p);
    let th_c = e.theta_c;
    let m = 1.0 / (vu * e.final_heading_error.cos() - vd * th_c.cos());
    let rate = |s: &[f64; 5]| -> [f64; 5] {
        let mut c = -s[3] * vu / (2.0 * beta * r);
        if p.hard_bound {
            c = c.clamp(-1.0, 1.0);
        }
        // d/dtau = -d/dt.
        let th = th_c + s[2];
        [
            -(vd - vu * th.cos()),
            vu * th.sin(),
            -(vu / r) * c,
            m * vu * s[2].sin(),
            1.0 + beta * c * c,
        ]
    };
    let mut s = [0.0, 0.0, e.final_heading_error, 0.0, 0.0];
    let h = e.time_s / steps as f64;
    let add = |s: &[f64; 5], k: &[f64; 5], f: f64| -> [f64; 5] {
        std::array::from_fn(|i| s[i] + f * k[i])
    };
    for _ in 0..steps {
        let k1 = rate(&s);
        let k2 = rate(&add(&s, &k1, 0.5 * h));
        let k3 = rate(&add(&s, &k2, 0.5 * h));
        let k4 = rate(&add(&s, &k3, h));
        s = std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    [s[0], s[1], th_c + s[2], s[4]]
}

/// Whether an extremal, flown backward through the canonical system, starts where the problem
/// does, with its cost.
fn check_canonical(p: &RefProblem, e: &RefExtremal, steps: usize) {
    let [x, y, th, j] = canonical_backward(p, e, steps);
    let r0 = p.x0_m.hypot(p.y0_m);
    let tol = if p.hard_bound { 1e-7 } else { 1e-9 };
    assert!(
        (x - p.x0_m).abs() < tol * r0 && (y - p.y0_m).abs() < tol * r0,
        "{p:?} {e:?}: ended at ({x}, {y})"
    );
    assert!(
        wrap(th - p.theta0_rad).abs() < 1e-6,
        "{p:?} {e:?}: heading {th}"
    );
    assert!(close(j, e.cost, tol), "{p:?} {e:?}: cost {j}");
}

#[test]
fn every_type_solves_the_canonical_system() {
    // All extremals found (monotone, S and double S, both senses, saturated or not).
    let cases = [
        world(PI / 2.0, 20.0, 100.0, 0.0, 0.0, 0.0, 300.0, 0.5, true),
        world(1.0, 20.0, 600.0, 500.0, 8.0, 3.0, 400.0, 2.0, true),
        world(2.5, 20.0, 900.0, 100.0, 12.0, 0.0, 250.0, 6.0, false),
        world(-2.9, 20.0, -995.0, -100.0, 14.9, 0.0, 1351.0, 13.5, true),
    ];
    let mut kinds = std::collections::BTreeSet::new();
    for p in cases {
        for e in reference_extremals(&p) {
            if e.final_heading_error.abs() < 1e-6 || e.time_s > 2000.0 {
                continue; // long straight tails: covered by the winners' test
            }
            check_canonical(&p, &e, 800_000);
            kinds.insert((e.kind, p.hard_bound));
        }
    }
    assert!(kinds.len() >= 5, "{kinds:?}");
}

#[test]
fn winning_extremals_solve_the_canonical_system() {
    let mut cases = vec![
        s_turn_ahead_of_a_faster_carrier(),
        world(PI / 2.0, 20.0, 100.0, 0.0, 0.0, 0.0, 300.0, 0.5, true),
        world(1.0, 20.0, 600.0, 500.0, 8.0, 3.0, 400.0, 2.0, true),
        world(-2.0, 20.0, 300.0, -700.0, 0.0, 25.0, 150.0, 0.2, true),
        world(2.5, 20.0, 900.0, 100.0, 12.0, 0.0, 250.0, 6.0, false),
        world(3.0, 20.0, -500.0, 400.0, 15.0, -4.0, 1500.0, 10.0, false),
    ];
    // Random ones with a short enough tail for a fixed-step RK4.
    let mut g = Lcg(7);
    while cases.len() < 24 {
        let hard = g.next() < 0.5;
        let mut p = random_problem(&mut g, hard);
        p.turn_radius_m = p.turn_radius_m.max(80.0);
        cases.push(p);
    }
    let mut checked = 0;
    for p in cases {
        let Some(e) = reference_extremal(&p) else {
            continue;
        };
        if e.kind == "S" || e.final_heading_error.abs() < 1e-9 {
            continue;
        }
        check_canonical(&p, &e, 400_000);
        checked += 1;
    }
    assert!(checked >= 15, "only {checked} cases checked");
}

/// Cheapest path of the family "turn at a constant rate c, then fly the collision course",
/// both senses, a grid of rates: a feasible path, so an upper bound on the optimum.
fn constant_rate_family(p: &RefProblem) -> Option<f64> {
    let (vu, vd, r, beta) = speeds_radius_beta(p);
    let r0 = p.x0_m.hypot(p.y0_m);
    let cmax = if p.hard_bound { 1.0 } else { 4.0 };
    let mut best: Option<f64> = None;
    for ic in 1..=40 {
        let c = cmax * ic as f64 / 40.0;
        for sense in [1.0, -1.0] {
            let w = vu * c / r; // turn rate
            let tturn = 2.0 * PI / w;
            // After turning for t1: relative position, heading, closing velocity.
            let after = |t1: f64| {
                let th = p.theta0_rad + sense * w * t1;
                let rr = r / c;
                let x = p.x0_m + vd * t1 - sense * rr * (th.sin() - p.theta0_rad.sin());
                let y = p.y0_m + sense * rr * (th.cos() - p.theta0_rad.cos());
                let (wx, wy) = (vd - vu * th.cos(), -vu * th.sin());
                (x, y, wx, wy)
            };
            let g = |t1: f64| {
                let (x, y, wx, wy) = after(t1);
                (wx * y - wy * x) / (r0 * vu)
            };
            let n = 720;
            let mut prev = g(0.0);
            for k in 1..=n {
                let (mut lo, mut hi) = (
                    (k - 1) as f64 * tturn / n as f64,
                    k as f64 * tturn / n as f64,
                );
                let cur = g(hi);
                if prev * cur <= 0.0 {
                    let mut glo = prev;
                    for _ in 0..80 {
                        let mid = 0.5 * (lo + hi);
                        let gm = g(mid);
                        if gm * glo > 0.0 {
                            lo = mid;
                            glo = gm;
                        } else {
                            hi = mid;
                        }
                    }
                    let t1 = 0.5 * (lo + hi);
                    let (x, y, wx, wy) = after(t1);
                    let t2 = -(x * wx + y * wy) / (wx * wx + wy * wy);
                    let miss = (x + wx * t2).hypot(y + wy * t2);
                    if t2 >= 0.0 && miss < 1e-6 * r0 {
                        let j = t1 + t2 + beta * c * c * t1;
                        best = Some(best.map_or(j, |b| b.min(j)));
                    }
                }
                prev = cur;
            }
        }
    }
    best
}

#[test]
fn optimum_is_below_every_constant_rate_turn() {
    let mut g = Lcg(11);
    let mut compared = 0;
    for i in 0..60 {
        let p = random_problem(&mut g, i % 2 == 0);
        let Some(fam) = constant_rate_family(&p) else {
            continue;
        };
        let o = reference_optimum(&p).unwrap_or_else(|| panic!("feasible path but none: {p:?}"));
        assert!(o.cost <= fam * (1.0 + 1e-9), "{p:?}: {o:?} above {fam}");
        compared += 1;
    }
    assert!(compared >= 30, "{compared}");
}

#[test]
fn small_beta_is_sandwiched_by_minimum_time() {
    // J(beta) >= t_f(beta) >= T_min, and the minimum-time path flown with |c| = 1 costs
    // T_min + beta * (time on arcs), so J(beta) lies between.
    let mut g = Lcg(5);
    let mut compared = 0;
    for _ in 0..30 {
        let mut p = random_problem(&mut g, true);
        p.beta = 0.0;
        let Some(mt) = reference_extremal(&p) else {
            continue;
        };
        let turn = (mt.arcs[0] + mt.arcs[1]) * p.turn_radius_m / p.uav_speed_mps;
        for beta in [0.01, 0.05] {
            let o = opt(&RefProblem { beta, ..p });
            assert!(
                o.time_s >= mt.time_s * (1.0 - 1e-9),
                "{p:?} {beta}: {o:?} {mt:?}"
            );
            assert!(
                o.cost <= (mt.time_s + beta * turn) * (1.0 + 1e-9),
                "{p:?} {beta}: {o:?} {mt:?}"
            );
        }
        compared += 1;
    }
    assert!(compared >= 15, "{compared}");
}

#[test]
fn symmetries_and_bound_ordering() {
    let mut g = Lcg(3);
    for _ in 0..20 {
        let p = random_problem(&mut g, false);
        let (Some(soft), Some(hard)) = (
            reference_optimum(&p),
            reference_optimum(&RefProblem {
                hard_bound: true,
                ..p
            }),
        ) else {
            continue;
        };
        // The hard bound only removes paths.
        assert!(
            soft.cost <= hard.cost * (1.0 + 1e-10),
            "{p:?}: {soft:?} {hard:?}"
        );
        // Mirror image (y -> -y, headings negated).
        let m = opt(&RefProblem {
            y0_m: -p.y0_m,
            theta0_rad: -p.theta0_rad,
            ..p
        });
        assert!(close(m.cost, soft.cost, 1e-9), "{p:?}: {m:?} {soft:?}");
        // Lengths times k: times (and the cost) times k.
        let k = 3.7;
        let s = opt(&RefProblem {
            x0_m: k * p.x0_m,
            y0_m: k * p.y0_m,
            turn_radius_m: k * p.turn_radius_m,
            ..p
        });
        assert!(close(s.cost, k * soft.cost, 1e-9), "{p:?}: {s:?} {soft:?}");
    }
}

#[test]
fn finer_seed_grids_find_nothing_better() {
    let mut g = Lcg(13);
    for i in 0..16 {
        let p = random_problem(&mut g, i % 2 == 1);
        let (a, b) = (reference_optimum(&p), reference_optimum_dense(&p, 2));
        match (a, b) {
            (Some(a), Some(b)) => assert!(close(a.cost, b.cost, 1e-9), "{p:?}: {a:?} {b:?}"),
            (a, b) => assert!(a.is_none() && b.is_none(), "{p:?}: {a:?} {b:?}"),
        }
    }
}

#[test]
fn speed_per_case() {
    // Reported, with a loose bound that only catches a pathological slow-down.
    let mut g = Lcg(17);
    let n = 100;
    let t = std::time::Instant::now();
    let mut worst: f64 = 0.0;
    for i in 0..n {
        let mut p = random_problem(&mut g, i % 2 == 0);
        if i % 5 == 0 {
            p.beta = 0.0;
            p.hard_bound = true;
        }
        let t1 = std::time::Instant::now();
        std::hint::black_box(reference_optimum(&p));
        worst = worst.max(t1.elapsed().as_secs_f64());
    }
    let mean = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "reference solver: {:.2} ms per case, worst {:.2} ms",
        1e3 * mean,
        1e3 * worst
    );
    assert!(mean < 0.2, "{mean} s per case");
}
