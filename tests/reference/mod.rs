//! Independent reference solver for the interception problem (notes sections 1-3, 8, 10).
//!
//! Used only by tests. It shares no code with the production solver: std only, its own
//! complex numbers, its own Taylor-series integrator, its own search.
//!
//! Relative frame: `x' = v_d - v_u cos th`, `y' = -v_u sin th`, `th' = (v_u/R) c`,
//! cost `J = t_f + beta int c^2`, `x(t_f) = y(t_f) = 0`, `th(t_f)` free.
//!
//! # Method, beta > 0
//! An extremal is fixed by `theta_c` (direction of the constant costate `(mu_x, mu_y)`), by
//! the final heading error `a = |D_f|` (`D = th - theta_c`), by its turn sense and by the
//! number `n` of interior turning points it passes (0: monotone turn, 1: S-turn, 2: double S,
//! kept as a safety net). Integrated BACKWARD from the terminal point (`mu_th = 0`, `c = 0`),
//! the canonical system gives a pendulum `D'' = k sin D`, `k = v_u^3 M / (2 beta R^2)`,
//! `M = 1/(v_u cos a - v_d cos theta_c) > 0`, with `c = -mu_th v_u / (2 beta R)` (clipped to
//! +-1 with the hard bound). In the time `s = sqrt(k) tau` that pendulum depends on `a` only,
//! and `dz/dtau = -v_d + v_u e^{i(theta_c + D)}` (`z = x + i y`) integrates to
//! `z = (-v_d s + v_u e^{i theta_c} W(s)) / sqrt(k)`, `W = int e^{iD} ds`. So one integration
//! of the half swing `D: a -> pi` (Taylor series of order 24, exact dense output) serves every
//! `theta_c`, both senses and every type: the rest of the path follows from the pendulum's
//! symmetries (mirror about `pi`, time reversal at a turning point), and a hard-bound saturated
//! arc (`c = +-1` where `|dD/ds|` would exceed `kappa = v_u / (R sqrt k)`) is a circle in closed
//! form. The clockwise sense is the counter-clockwise one of the mirrored problem.
//!
//! Unknowns: `q = ln tan(a/4)` (= ln sin(a/2) - ln 2 + O(a^2), smooth up to `a = pi`) and a
//! chart coordinate for `theta_c`; equations: predicted start = `(x0, y0)`.
//! - Middle regime, `a` from ~1e-7 to `pi`: rows of `q` (one half swing each, clustered where
//!   `1/M -> 0` can happen), columns along the whole backward path (`D0 = pi + (pi - a)
//!   sin(pi u / 2)`, `u` in (-1, 5), which joins the three types smoothly), plus strips
//!   parametrised by `sqrt(1/M)` next to `M = infinity` (the path scales like `sqrt(1/M)`
//!   there). Cells whose corner residuals could hold 0 are split (quadtree) until a bilinear
//!   model is trustworthy; its root seeds a damped 2-D Newton.
//! - Separatrix regime, `a` below 2e-7 (down to `e^-1000` and to 0, the straight final
//!   approach): the half swing is the separatrix `D = 4 atan(e^u)` plus the inner correction
//!   of the linear tail, in closed form, error `O(a^2 ln a)`, and the prediction is affine in
//!   the tail length `L = ln(4/sin(a/2))`: a 1-D root in `D0`.
//!
//! # Method, beta = 0 (minimum time, hard bound)
//! Closed-form circle arcs and lines: turn-then-straight (CS, 1-D root in the turn angle, the
//! straight leg must be a collision course) and turn-turn (CC, 2-D Newton seeded on a grid),
//! both senses. A single turn (C) is the boundary case of both.
//!
//! Every accepted candidate is a path that meets the carrier (residual below 1e-10 of the
//! range), so the minimum over candidates can only err by missing an extremal.
#![allow(dead_code)]

use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use std::ops::{Add, Mul, Sub};
use std::rc::Rc;

/// A problem in the relative frame (x-axis along the carrier velocity, origin at the UAV).
#[derive(Debug, Clone, Copy)]
pub struct RefProblem {
    pub x0_m: f64,
    pub y0_m: f64,
    pub theta0_rad: f64,
    pub uav_speed_mps: f64,
    pub carrier_speed_mps: f64,
    pub turn_radius_m: f64,
    pub beta: f64,
    pub hard_bound: bool,
}

#[derive(Debug, Clone, Copy)]
pub struct RefOptimum {
    pub cost: f64,
    pub time_s: f64,
    /// Distinct extremals (or, for beta = 0, distinct CS/CC paths) that meet the carrier.
    pub extremals_found: usize,
}

/// The winning extremal, for tests that want to look inside.
#[derive(Debug, Clone, Copy)]
pub struct RefExtremal {
    pub cost: f64,
    pub time_s: f64,
    /// beta > 0: "monotone", "s-turn", "double-s"; beta = 0: "CS", "CC", "S".
    pub kind: &'static str,
    /// +1: the turn starts counter-clockwise (heading increasing), -1 clockwise.
    pub sense: i32,
    /// beta > 0: costate direction theta_c and final heading error a (signed, D_f).
    pub theta_c: f64,
    pub final_heading_error: f64,
    /// beta = 0: the arc angles (CS: turn, 0; CC: first, second).
    pub arcs: [f64; 2],
}

/// The global optimum by a method independent of the production solver, or None when no
/// intercept exists (or the inputs are not a problem: non-finite, speeds or radius not
/// positive, beta negative). beta = 0 without the hard bound has no minimiser; its infimum
/// (the straight collision-course time, turning instantly) is returned.
pub fn reference_optimum(p: &RefProblem) -> Option<RefOptimum> {
    let (best, count) = solve(p)?;
    Some(RefOptimum {
        cost: best.cost,
        time_s: best.time_s,
        extremals_found: count,
    })
}

/// Every extremal (or minimum-time path) found, cheapest first.
pub fn reference_extremals(p: &RefProblem) -> Vec<RefExtremal> {
    reference_extremals_dense(p, 1)
}

/// As `reference_extremals` with `density` times finer seed grids.
pub fn reference_extremals_dense(p: &RefProblem, density: usize) -> Vec<RefExtremal> {
    let mut v = candidates(p, density.max(1)).unwrap_or_default();
    v.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    v
}

/// The optimum with every seed grid `density` times finer (a robustness check on the grids).
pub fn reference_optimum_dense(p: &RefProblem, density: usize) -> Option<RefOptimum> {
    let cands = candidates(p, density.max(1))?;
    let count = cands.len();
    let best = cands.into_iter().min_by(|a, b| a.cost.total_cmp(&b.cost))?;
    Some(RefOptimum {
        cost: best.cost,
        time_s: best.time_s,
        extremals_found: count,
    })
}

/// As `reference_optimum`, with the winning extremal's description.
pub fn reference_extremal(p: &RefProblem) -> Option<RefExtremal> {
    solve(p).map(|(b, _)| b)
}

fn solve(p: &RefProblem) -> Option<(RefExtremal, usize)> {
    let cands = candidates(p, 1)?;
    let count = cands.len();
    let best = cands.into_iter().min_by(|a, b| a.cost.total_cmp(&b.cost))?;
    Some((best, count))
}

/// All paths that meet the carrier; None when the inputs are not a problem.
fn candidates(p: &RefProblem, dens: usize) -> Option<Vec<RefExtremal>> {
    let vals = [
        p.x0_m,
        p.y0_m,
        p.theta0_rad,
        p.uav_speed_mps,
        p.carrier_speed_mps,
        p.turn_radius_m,
        p.beta,
    ];
    if vals.iter().any(|v| !v.is_finite())
        || p.uav_speed_mps <= 0.0
        || p.carrier_speed_mps < 0.0
        || p.turn_radius_m <= 0.0
        || p.beta < 0.0
    {
        return None;
    }
    let pb = Pb::new(p);
    if pb.r0 == 0.0 {
        return Some(vec![straight(0.0)]);
    }
    if p.beta == 0.0 {
        if p.hard_bound {
            return Some(min_time::solve(&pb, dens));
        }
        // Infimum only: turn instantly onto the collision course.
        let t = collision_times(pb.z0, pb.vu, pb.vd);
        return Some(t.into_iter().flatten().take(1).map(straight).collect());
    }
    let mut v = smooth::solve(&pb, dens);
    // Already on a collision course: a = 0 exactly (the family's limit, not one of its points).
    let w = Cx::new(pb.vd, 0.0) - Cx::expi(pb.th0) * pb.vu;
    if w.norm2() > 0.0 {
        let t = -w.dot(pb.z0) / w.norm2();
        if t > 0.0 && (pb.z0 + w * t).abs() < 1e-12 * pb.r0 {
            v.push(straight(t));
        }
    }
    Some(v)
}

fn straight(t: f64) -> RefExtremal {
    RefExtremal {
        cost: t,
        time_s: t,
        kind: "S",
        sense: 1,
        theta_c: 0.0,
        final_heading_error: 0.0,
        arcs: [0.0; 2],
    }
}

// ---------------------------------------------------------------------------------------------
// Small helpers: complex numbers, the problem, the collision course.

#[derive(Debug, Clone, Copy, PartialEq)]
struct Cx {
    re: f64,
    im: f64,
}

impl Cx {
    const ZERO: Cx = Cx { re: 0.0, im: 0.0 };
    fn new(re: f64, im: f64) -> Cx {
        Cx { re, im }
    }
    fn expi(t: f64) -> Cx {
        let (s, c) = t.sin_cos();
        Cx { re: c, im: s }
    }
    fn conj(self) -> Cx {
        Cx::new(self.re, -self.im)
    }
    fn abs(self) -> f64 {
        self.norm2().sqrt()
    }
    fn norm2(self) -> f64 {
        self.re * self.re + self.im * self.im
    }
    /// Im(conj(self) * b): the 2-D cross product.
    fn cross(self, b: Cx) -> f64 {
        self.re * b.im - self.im * b.re
    }
    /// Re(conj(self) * b): the dot product.
    fn dot(self, b: Cx) -> f64 {
        self.re * b.re + self.im * b.im
    }
}

impl Add for Cx {
    type Output = Cx;
    fn add(self, b: Cx) -> Cx {
        Cx::new(self.re + b.re, self.im + b.im)
    }
}
impl Sub for Cx {
    type Output = Cx;
    fn sub(self, b: Cx) -> Cx {
        Cx::new(self.re - b.re, self.im - b.im)
    }
}
impl Mul for Cx {
    type Output = Cx;
    fn mul(self, b: Cx) -> Cx {
        Cx::new(
            self.re * b.re - self.im * b.im,
            self.re * b.im + self.im * b.re,
        )
    }
}
impl Mul<f64> for Cx {
    type Output = Cx;
    fn mul(self, k: f64) -> Cx {
        Cx::new(self.re * k, self.im * k)
    }
}

/// The problem as the solvers use it; `mirrored` maps the clockwise sense onto the
/// counter-clockwise one (y -> -y, headings negated), so only one sense is coded.
#[derive(Debug, Clone, Copy)]
struct Pb {
    z0: Cx,
    th0: f64,
    vu: f64,
    vd: f64,
    r: f64,
    beta: f64,
    hard: bool,
    r0: f64,
}

impl Pb {
    fn new(p: &RefProblem) -> Pb {
        let z0 = Cx::new(p.x0_m, p.y0_m);
        Pb {
            z0,
            th0: p.theta0_rad,
            vu: p.uav_speed_mps,
            vd: p.carrier_speed_mps,
            r: p.turn_radius_m,
            beta: p.beta,
            hard: p.hard_bound,
            r0: z0.abs(),
        }
    }
    fn mirrored(&self) -> Pb {
        Pb {
            z0: self.z0.conj(),
            th0: -self.th0,
            ..*self
        }
    }
}

/// Times t > 0 at which the straight collision course from relative position z meets the
/// carrier: roots of (vu^2 - vd^2) t^2 - 2 x vd t - |z|^2 = 0, smallest first.
fn collision_times(z: Cx, vu: f64, vd: f64) -> [Option<f64>; 2] {
    let (a, b, c) = (vu * vu - vd * vd, -2.0 * z.re * vd, -z.norm2());
    let mut out = [None, None];
    if a.abs() <= 1e-12 * vu * vu {
        // Equal speeds: linear, needs the carrier astern.
        if b < 0.0 {
            out[0] = Some(-c / b);
        }
        return out;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return out;
    }
    // Cancellation-free pair of roots.
    let qq = -0.5 * (b + b.signum() * disc.sqrt());
    let (r1, r2) = (qq / a, if qq != 0.0 { c / qq } else { f64::NAN });
    let mut roots: Vec<f64> = [r1, r2]
        .into_iter()
        .filter(|t| t.is_finite() && *t > 0.0)
        .collect();
    roots.sort_by(f64::total_cmp);
    for (i, t) in roots.into_iter().take(2).enumerate() {
        out[i] = Some(t);
    }
    out
}

/// Solve the 2x2 system [a b; c d] x = r.
fn solve2(a: f64, b: f64, c: f64, d: f64, r: [f64; 2]) -> Option<[f64; 2]> {
    let det = a * d - b * c;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    Some([(r[0] * d - b * r[1]) / det, (a * r[1] - c * r[0]) / det])
}

// ---------------------------------------------------------------------------------------------
// beta > 0: the pendulum family.

mod smooth {
    use super::*;

    /// Cumulative quantities along the backward path in universal time s:
    /// s itself, W = int e^{iD} ds, P = int (dD/ds)^2 ds (P gives the control cost).
    #[derive(Debug, Clone, Copy)]
    struct Q {
        s: f64,
        w: Cx,
        p: f64,
    }

    impl Q {
        const ZERO: Q = Q {
            s: 0.0,
            w: Cx::ZERO,
            p: 0.0,
        };
        /// The same stretch flown mirrored about D = pi.
        fn mirror(self) -> Q {
            Q {
                w: self.w.conj(),
                ..self
            }
        }
        fn times(self, k: f64) -> Q {
            Q {
                s: self.s * k,
                w: self.w * k,
                p: self.p * k,
            }
        }
    }
    impl Add for Q {
        type Output = Q;
        fn add(self, b: Q) -> Q {
            Q {
                s: self.s + b.s,
                w: self.w + b.w,
                p: self.p + b.p,
            }
        }
    }
    impl Sub for Q {
        type Output = Q;
        fn sub(self, b: Q) -> Q {
            Q {
                s: self.s - b.s,
                w: self.w - b.w,
                p: self.p - b.p,
            }
        }
    }

    // ---- The half swing D: a -> pi of D'' = sin D from rest, by Taylor series. ----

    /// Taylor order: steps of ~0.5 in s at 1e-16 relative truncation.
    const ORD: usize = 24;

    #[derive(Clone)]
    struct Step {
        s0: f64,
        h: f64,
        /// D and dD/ds at the end of the step.
        end: [f64; 2],
        d: [f64; ORD + 1],
        wr: [f64; ORD + 1],
        wi: [f64; ORD + 1],
        pp: [f64; ORD + 1],
    }

    fn horner(c: &[f64; ORD + 1], h: f64) -> f64 {
        c.iter().rev().fold(0.0, |acc, &x| acc * h + x)
    }

    /// Value and derivative of the D series at h.
    fn horner_d(c: &[f64; ORD + 1], h: f64) -> (f64, f64) {
        let (mut v, mut dv) = (0.0, 0.0);
        for &x in c.iter().rev() {
            dv = dv * h + v;
            v = v * h + x;
        }
        (v, dv)
    }

    impl Step {
        /// Taylor coefficients at (D, D', W, P); sin D and cos D by the usual recurrences.
        fn new(s0: f64, d0: f64, p0: f64, w0: Cx, pp0: f64) -> Step {
            let mut d = [0.0; ORD + 1];
            let mut sn = [0.0; ORD + 1];
            let mut cn = [0.0; ORD + 1];
            d[0] = d0;
            d[1] = p0;
            let (s, c) = d0.sin_cos();
            sn[0] = s;
            cn[0] = c;
            d[2] = s / 2.0;
            for n in 1..ORD {
                let (mut ss, mut cc) = (0.0, 0.0);
                for k in 1..=n {
                    let kd = k as f64 * d[k];
                    ss += kd * cn[n - k];
                    cc += kd * sn[n - k];
                }
                sn[n] = ss / n as f64;
                cn[n] = -cc / n as f64;
                if n + 2 <= ORD {
                    d[n + 2] = sn[n] / ((n + 1) * (n + 2)) as f64;
                }
            }
            let mut wr = [0.0; ORD + 1];
            let mut wi = [0.0; ORD + 1];
            let mut pp = [0.0; ORD + 1];
            wr[0] = w0.re;
            wi[0] = w0.im;
            pp[0] = pp0;
            let mut pc = [0.0; ORD];
            for k in 0..ORD {
                pc[k] = (k + 1) as f64 * d[k + 1];
            }
            for n in 0..ORD {
                wr[n + 1] = cn[n] / (n + 1) as f64;
                wi[n + 1] = sn[n] / (n + 1) as f64;
                let sq: f64 = (0..=n).map(|k| pc[k] * pc[n - k]).sum();
                pp[n + 1] = sq / (n + 1) as f64;
            }
            // Step from the last two coefficients (relative to the size of D: in the tail
            // D grows like e^s and only its relative error matters).
            let scale = d0.abs().max(p0.abs());
            let mut h: f64 = 1.5;
            for m in [ORD - 1, ORD] {
                if d[m] != 0.0 {
                    h = h.min((1e-16 * scale / d[m].abs()).powf(1.0 / m as f64));
                }
            }
            let end = {
                let (v, dv) = horner_d(&d, h);
                [v, dv]
            };
            Step {
                s0,
                h,
                end,
                d,
                wr,
                wi,
                pp,
            }
        }

        fn q_at(&self, h: f64) -> Q {
            Q {
                s: self.s0 + h,
                w: Cx::new(horner(&self.wr, h), horner(&self.wi, h)),
                p: horner(&self.pp, h),
            }
        }
    }

    /// The half swing for one final heading error a, numerically.
    struct NumSwing {
        a: f64,
        big_a: f64,
        cos_a: f64,
        steps: Vec<Step>,
        at_pi: Q,
    }

    impl NumSwing {
        fn new(q: f64) -> Option<NumSwing> {
            let (big_a, a, cos_a) = a_of_q(q);
            if !(a > 0.0 && a < PI) {
                return None;
            }
            let mut steps = Vec::with_capacity(64);
            let (mut s, mut d, mut p, mut w, mut pp) = (0.0, a, 0.0, Cx::ZERO, 0.0);
            loop {
                let st = Step::new(s, d, p, w, pp);
                let [d1, p1] = st.end;
                let q1 = st.q_at(st.h);
                steps.push(st);
                if d1 >= PI || steps.len() > 5000 {
                    break;
                }
                s = q1.s;
                d = d1;
                p = p1;
                w = q1.w;
                pp = q1.p;
            }
            let mut sw = NumSwing {
                a,
                big_a,
                cos_a,
                steps,
                at_pi: Q::ZERO,
            };
            sw.at_pi = sw.lookup(PI);
            Some(sw)
        }

        /// (s, W, P) where D first reaches `d` (a <= d <= pi): Newton on the step's series.
        fn lookup(&self, d: f64) -> Q {
            if d <= self.a {
                return Q::ZERO;
            }
            let j = self.steps.partition_point(|st| st.d[0] <= d).max(1) - 1;
            let st = &self.steps[j];
            // First guess from the cubic Hermite interpolant of D over the step (a few Newton
            // steps on the cubic are cheap), then Newton on the series itself.
            let (d0, p0, d1, p1, hs) = (st.d[0], st.d[1] * st.h, st.end[0], st.end[1] * st.h, st.h);
            let mut t = ((d - d0) / (d1 - d0)).clamp(0.0, 1.0);
            for _ in 0..4 {
                let (t2, t3) = (t * t, t * t * t);
                let hv = (2.0 * t3 - 3.0 * t2 + 1.0) * d0
                    + (t3 - 2.0 * t2 + t) * p0
                    + (3.0 * t2 - 2.0 * t3) * d1
                    + (t3 - t2) * p1;
                let dv = (6.0 * t2 - 6.0 * t) * (d0 - d1)
                    + (3.0 * t2 - 4.0 * t + 1.0) * p0
                    + (3.0 * t2 - 2.0 * t) * p1;
                if dv > 0.0 {
                    t = (t - (hv - d) / dv).clamp(0.0, 1.0);
                }
            }
            let (mut lo, mut hi) = (0.0, hs);
            let mut h = t * hs;
            // Newton, safeguarded by bisection (quadratic except on the first step, where
            // D - a ~ h^2 makes it linear).
            for _ in 0..80 {
                let (f, df) = horner_d(&st.d, h);
                let f = f - d;
                if f == 0.0 {
                    break;
                }
                if f > 0.0 {
                    hi = h;
                } else {
                    lo = h;
                }
                let mut hn = h - f / df;
                if !(df > 0.0 && hn >= lo && hn <= hi) {
                    hn = 0.5 * (lo + hi);
                }
                let dh = (hn - h).abs();
                h = hn;
                // Quadratic convergence: a step this small leaves an error near round-off.
                if dh <= 1e-9 * st.h {
                    break;
                }
            }
            st.q_at(h)
        }
    }

    /// q = ln tan(a/4)  ->  (A = sin(a/2) = sech q, a, cos a).
    fn a_of_q(q: f64) -> (f64, f64, f64) {
        let big_a = 1.0 / q.cosh();
        let a = 4.0 * q.exp().atan();
        (big_a, a, 1.0 - 2.0 * big_a * big_a)
    }

    /// The half swing: numeric, or for small a in closed form: the separatrix D = 4 atan(e^u)
    /// (outer solution) shifted by the tail length l = ln(4/A), A = sin(a/2):
    /// s = l + ln tan(D/4), W = s - 4 sin^2(D/4) + 2i sin(D/2), P = 8 sin^2(D/4),
    /// plus the correction from the linear tail D = a cosh s near the turning point (inner
    /// solution, composite expansion): error O(A^2 ln(1/A)) uniformly in D.
    enum Swing {
        Num(NumSwing),
        Sep { l: f64, a: f64 },
    }

    impl Swing {
        fn a(&self) -> f64 {
            match self {
                Swing::Num(n) => n.a,
                Swing::Sep { a, .. } => *a,
            }
        }
        fn big_a(&self) -> f64 {
            match self {
                Swing::Num(n) => n.big_a,
                Swing::Sep { a, .. } => (0.5 * a).sin(),
            }
        }
        fn cos_a(&self) -> f64 {
            match self {
                Swing::Num(n) => n.cos_a,
                Swing::Sep { a, .. } => {
                    let big_a = (0.5 * a).sin();
                    1.0 - 2.0 * big_a * big_a
                }
            }
        }
        fn at(&self, d: f64) -> Q {
            match self {
                Swing::Num(n) => {
                    if d >= PI {
                        n.at_pi
                    } else {
                        n.lookup(d)
                    }
                }
                &Swing::Sep { l, a } => {
                    if d <= a {
                        return Q::ZERO;
                    }
                    let s4 = (0.25 * d).sin();
                    // Inner minus overlap: acosh(d/a) - ln(2d/a), sqrt(d^2-a^2) - d, ...
                    let r = a / d;
                    let sq = (1.0 - r * r).sqrt();
                    let ds = (0.5 * (1.0 + sq)).ln();
                    let dp = if a > 0.0 {
                        0.5 * d * d * (sq - 1.0) - 0.5 * a * a * ((2.0 * d).ln() - a.ln() + ds)
                    } else {
                        0.0
                    };
                    let s = l + (0.25 * d).tan().ln() + ds;
                    Q {
                        s,
                        w: Cx::new(s - 4.0 * s4 * s4, 2.0 * (0.5 * d).sin() + d * (sq - 1.0)),
                        p: 8.0 * s4 * s4 + dp,
                    }
                }
            }
        }
    }

    /// One extremal evaluated backward from the terminal point to D = d0.
    #[derive(Debug, Clone, Copy)]
    struct Ev {
        z: Cx,
        tf: f64,
        cost: f64,
        theta_c: f64,
        rk: f64,
    }

    /// What all types share at one (d0, a): pass-1 cumulative to d0 and the whole pass.
    #[derive(Debug, Clone, Copy)]
    struct Parts {
        cum: Q,
        full: Q,
        theta_c: f64,
        rk: f64,
    }

    /// Backward path ending at D = +a, for initial heading error d0 = th0 - theta_c in
    /// [a, 2 pi - a]. `pre` may carry sw.at(min(d0, 2pi - d0)). `theta_c` is normally
    /// th0 - d0; the search grids also use it with d0 clamped to the window (a continuous
    /// extension that is no extremal).
    fn parts(pb: &Pb, sw: &Swing, d0: f64, theta_c: f64, pre: Option<Q>) -> Option<Parts> {
        let a = sw.a();
        // The turning points themselves (d0 = a, 2pi - a) are fine: the swing starts there.
        if !(d0 >= a && d0 <= TAU - a) {
            return None;
        }
        let den = pb.vu * sw.cos_a() - pb.vd * theta_c.cos();
        if den <= 0.0 {
            return None; // M must be positive
        }
        let m = 1.0 / den;
        let k = pb.vu.powi(3) * m / (2.0 * pb.beta * pb.r * pb.r);
        let rk = k.sqrt();
        if !(rk.is_finite() && rk > 0.0) {
            return None;
        }
        // Saturated arc |c| = 1 where the free swing's |dD/ds| would exceed kappa:
        // from D_s, sin(D_s/2)^2 = A^2 + kappa^2/4 (energy (dD/ds)^2 = 4(sin^2(D/2) - A^2)).
        let kappa = pb.vu / (pb.r * rk);
        let sat = if pb.hard {
            let big_a = sw.big_a();
            let sh2 = big_a * big_a + 0.25 * kappa * kappa;
            (sh2 < 1.0).then(|| {
                let ds = 2.0 * sh2.sqrt().asin();
                (ds, sw.at(ds))
            })
        } else {
            None
        };
        // Pass-1 cumulative from a to d <= pi.
        let cum1 = |d: f64, pre: Option<Q>| -> Q {
            match sat {
                Some((ds, qs)) if d > ds => {
                    // Circle arc at dD/ds = kappa: W gains int e^{iD} dD / kappa.
                    let dc = -2.0 * (0.5 * (d + ds)).sin() * (0.5 * (d - ds)).sin();
                    qs + Q {
                        s: (d - ds) / kappa,
                        w: Cx::new(d.sin() - ds.sin(), -dc) * (1.0 / kappa),
                        p: kappa * (d - ds),
                    }
                }
                _ => pre.unwrap_or_else(|| sw.at(d)),
            }
        };
        let half = cum1(PI, None);
        // Whole pass a -> 2pi - a: the second half mirrors the first.
        let full = half + half.mirror();
        let cum = if d0 <= PI {
            cum1(d0, pre)
        } else {
            full - cum1(TAU - d0, pre).mirror()
        };
        Some(Parts {
            cum,
            full,
            theta_c,
            rk,
        })
    }

    /// The extremal of type n (interior turning points passed) from its parts.
    fn finish(pb: &Pb, pt: &Parts, n: usize) -> Ev {
        // Later passes retrace earlier ones in reverse (time reversal at a turning point).
        let tot = match n {
            0 => pt.cum,
            1 => pt.full.times(2.0) - pt.cum,
            _ => pt.full.times(2.0) + pt.cum,
        };
        let rk = pt.rk;
        let z = (Cx::new(-pb.vd * tot.s, 0.0) + Cx::expi(pt.theta_c) * tot.w * pb.vu) * (1.0 / rk);
        let tf = tot.s / rk;
        let cost = tf + pb.beta * pb.r * pb.r * rk * tot.p / (pb.vu * pb.vu);
        Ev {
            z,
            tf,
            cost,
            theta_c: pt.theta_c,
            rk,
        }
    }

    fn eval(pb: &Pb, sw: &Swing, d0: f64, n: usize, pre: Option<Q>) -> Option<Ev> {
        parts(pb, sw, d0, pb.th0 - d0, pre).map(|pt| finish(pb, &pt, n))
    }

    /// Types searched: monotone, S-turn (and double-S as a safety net).
    const TYPES: usize = 3;
    const KIND: [&str; 3] = ["monotone", "s-turn", "double-s"];

    #[derive(Debug, Clone, Copy)]
    struct Found {
        cost: f64,
        tf: f64,
        n: usize,
        sense: i32,
        d0: f64,
        theta_c: f64,
        a: f64,
    }

    pub(super) fn solve(pb0: &Pb, dens: usize) -> Vec<RefExtremal> {
        let pbs = [*pb0, pb0.mirrored()];
        let mut found: Vec<Found> = Vec::new();
        separatrix_regime(&pbs, dens, &mut found);
        middle_regime(&pbs, dens, &mut found);
        // Dedupe: the two regimes overlap, and several seeds reach the same extremal.
        found.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        let mut out: Vec<Found> = Vec::new();
        for f in found {
            let dup = out.iter().any(|g| {
                g.n == f.n
                    && g.sense == f.sense
                    && (g.d0 - f.d0).abs() < 1e-6
                    && (g.cost - f.cost).abs() <= 1e-8 * f.cost
            });
            if !dup {
                out.push(f);
            }
        }
        out.into_iter()
            .map(|f| {
                let s = f.sense as f64;
                RefExtremal {
                    cost: f.cost,
                    time_s: f.tf,
                    kind: KIND[f.n],
                    sense: f.sense,
                    theta_c: s * f.theta_c,
                    final_heading_error: s * f.a,
                    arcs: [0.0; 2],
                }
            })
            .collect()
    }

    /// Accept an evaluated extremal if it meets the carrier.
    fn accept(pb: &Pb, e: &Ev, n: usize, sense: usize, d0: f64, a: f64, out: &mut Vec<Found>) {
        let miss = (e.z - pb.z0).abs() / pb.r0;
        if miss < 1e-10 && e.cost.is_finite() && e.tf > 0.0 {
            out.push(Found {
                cost: e.cost,
                tf: e.tf,
                n,
                sense: if sense == 0 { 1 } else { -1 },
                d0,
                theta_c: e.theta_c,
                a,
            });
        }
    }

    /// Largest A (= sin(a/2)) the separatrix regime accepts.
    const SEP_MAX_A: f64 = 2e-7;

    /// a below SEP_MAX_A: z_pred = L (2n+1) V + Z(d0) with V = (v_u e^{i theta_c} - v_d)/sqrt(k):
    /// the cross product of V with z0 - Z is a function of d0 alone; its roots give L.
    fn separatrix_regime(pbs: &[Pb; 2], dens: usize, out: &mut Vec<Found>) {
        let l_min = (4.0 / SEP_MAX_A).ln();
        let nn = 1024 * dens;
        for (sense, pb) in pbs.iter().enumerate() {
            // Grid in d0: uniform, plus clusters at the window's ends (initial heading
            // nearly on the collision course) and at M -> infinity (where 1/M ~ d0 offset).
            let mut d0s: Vec<f64> = (0..nn)
                .map(|j| TAU * (j as f64 + 0.5) / nn as f64)
                .collect();
            for k in 3..=16 {
                let e = 10f64.powi(-k);
                d0s.extend([e, TAU - e]);
            }
            if pb.vd > pb.vu {
                let phi = (pb.vu / pb.vd).acos();
                for b in [phi, -phi] {
                    let d0b = (pb.th0 - b).rem_euclid(TAU);
                    for k in 2..=12 {
                        let e = 10f64.powi(-k);
                        d0s.extend([d0b - e, d0b + e].map(|d| d.rem_euclid(TAU)));
                    }
                }
            }
            d0s.sort_by(f64::total_cmp);
            for n in 0..TYPES {
                let c = (2 * n + 1) as f64;
                // g(d0) (cross product of V with z0 - Z) and the tail length it implies, with
                // the inner correction evaluated at a fixed a.
                let g = |d0: f64, a: f64| -> Option<(f64, f64)> {
                    let e = eval(pb, &Swing::Sep { l: 0.0, a }, d0, n, None)?;
                    let v = (Cx::expi(e.theta_c) * pb.vu - Cx::new(pb.vd, 0.0)) * (1.0 / e.rk);
                    let vn = v.abs();
                    if vn == 0.0 {
                        return None;
                    }
                    let rhs = pb.z0 - e.z;
                    Some((v.cross(rhs) / (vn * pb.r0), v.dot(rhs) / (c * vn * vn)))
                };
                let bisect = |mut lo: f64, mut hi: f64, a: f64| -> Option<f64> {
                    let mut glo = g(lo, a)?.0;
                    if glo * g(hi, a)?.0 > 0.0 {
                        return None;
                    }
                    for _ in 0..64 {
                        let mid = 0.5 * (lo + hi);
                        let gm = g(mid, a)?.0;
                        if gm * glo > 0.0 {
                            lo = mid;
                            glo = gm;
                        } else {
                            hi = mid;
                        }
                    }
                    Some(0.5 * (lo + hi))
                };
                let gs: Vec<Option<f64>> = d0s.iter().map(|&d| g(d, 0.0).map(|x| x.0)).collect();
                for k in 0..d0s.len() - 1 {
                    let (Some(g1), Some(g2)) = (gs[k], gs[k + 1]) else {
                        continue;
                    };
                    if g1 * g2 > 0.0 {
                        continue;
                    }
                    // Root with a = 0, then a few fixed-point passes for the inner correction
                    // (a = 2 asin(4 e^{-L}) from the tail length; it may underflow to 0).
                    let (d1, d2) = (d0s[k], d0s[k + 1]);
                    let mut a = 0.0;
                    let mut sol = None;
                    for _ in 0..6 {
                        let Some(d0) = bisect(d1, d2, a) else { break };
                        let Some((_, l)) = g(d0, a) else { break };
                        let na = 2.0 * (4.0 * (-l).exp()).min(1.0).asin();
                        if (na - a).abs() <= 1e-6 * na {
                            sol = Some((d0, l, na));
                            break;
                        }
                        a = na;
                    }
                    let Some((d0, l, a)) = sol else { continue };
                    if l.is_nan() || l < l_min {
                        continue;
                    }
                    // Final evaluation with the a that belongs to this tail length.
                    if let Some(e) = eval(pb, &Swing::Sep { l, a }, d0, n, None) {
                        accept(pb, &e, n, sense, d0, a, out);
                    }
                }
            }
        }
    }

    /// Largest q the middle regime uses: a = pi - 2e-5 (closer to pi the path is straight).
    const Q_MAX: f64 = -1e-5;

    /// Lowest grid row (a ~ 1.4e-7, inside the separatrix regime's range). Newton gives up below
    /// Q_LOW - 1.5: the separatrix regime finds those extremals by a 1-D root.
    const Q_LOW: f64 = -16.5;

    /// Coordinates of the middle regime's unknowns besides q.
    /// `Main`: u in (-1, 5) runs along the whole backward path: D0 = pi + (pi - a) sin(pi u / 2)
    /// and the type is the pass, n = floor((u + 1) / 2). The sine removes the square-root
    /// behaviour at the turning points, so the three types join smoothly.
    /// `Strip`: near M -> infinity (1/M = v_u cos a - v_d cos theta_c -> 0) the path scales
    /// like sqrt(1/M); there theta_c = b acos(c* - e t^2), c* = v_u cos a / v_d, puts
    /// 1/M = v_d e t^2, smooth in t.
    #[derive(Debug, Clone, Copy)]
    enum Chart {
        Main,
        Strip { b: f64, n: usize },
    }

    /// Width of the strip in 1/M.
    fn strip_den(pb: &Pb) -> f64 {
        0.5 * (pb.vu + pb.vd)
    }

    /// A chart point: initial heading error, type, costate direction, and whether it is a
    /// real candidate (else a continuous extension past the edge of the D0 window).
    #[derive(Debug, Clone, Copy)]
    struct Point {
        d0: f64,
        n: usize,
        theta_c: f64,
        real: bool,
    }

    /// The point at chart coordinate u on the row with (a, cos a).
    fn chart_point(pb: &Pb, ch: Chart, u: f64, a: f64, cos_a: f64) -> Option<Point> {
        match ch {
            Chart::Main => {
                if !(u > -1.0 && u < 5.0) {
                    return None;
                }
                let n = (((u + 1.0) * 0.5).floor() as usize).min(TYPES - 1);
                let d0 = (PI + (PI - a) * (0.5 * PI * u).sin()).clamp(a, TAU - a);
                Some(Point {
                    d0,
                    n,
                    theta_c: pb.th0 - d0,
                    real: true,
                })
            }
            Chart::Strip { b, n } => {
                if pb.vd <= 1e-9 * pb.vu || u < 0.0 {
                    return None;
                }
                // Stop short of the fold at theta_c = pi (arg = -1): the main chart covers it.
                let arg = (pb.vu * cos_a - strip_den(pb) * u * u) / pb.vd;
                if !(-0.98..=1.0).contains(&arg) {
                    return None;
                }
                let theta_c = b * arg.acos();
                let d0 = (pb.th0 - theta_c).rem_euclid(TAU);
                // Outside the window (a, 2pi - a) the path is taken from its nearer end: the
                // residual stays continuous across the window's edge (which the strip may
                // cross), and only jumps at the wrap of D0, kept away from when a is small.
                if d0.min(TAU - d0) < 0.02 && a < 0.02 {
                    return None;
                }
                let dc = d0.clamp(a, TAU - a);
                Some(Point {
                    d0: dc,
                    n,
                    theta_c,
                    real: dc == d0,
                })
            }
        }
    }

    /// a from ~1e-7 up to pi: grids over (chart coordinate, q), refined where coarse, bilinear
    /// seeds, damped Newton.
    fn middle_regime(pbs: &[Pb; 2], dens: usize, out: &mut Vec<Found>) {
        let nn = 128 * dens;
        let df = 1.0 / dens as f64;
        // Rows: 0.5 apart in the tail regime, 0.25 for large a, geometric towards a = pi.
        let mut rows: Vec<f64> = Vec::new();
        let mut q = Q_LOW;
        while q < -3.0 {
            rows.push(q);
            q += 0.5 * df;
        }
        let mut q = -3.0;
        while q < -0.25 {
            rows.push(q);
            q += 0.25 * df;
        }
        let mut q = -0.25;
        while q < Q_MAX {
            rows.push(q);
            q *= 0.5f64.powf(df);
        }
        rows.push(Q_MAX);
        // Where 1/M = v_u cos a - v_d cos theta_c first reaches 0 (at theta_c = 0, a =
        // acos(v_d/v_u)) and where the last valid theta_c disappears (theta_c = pi, a =
        // acos(-v_d/v_u)) the path scales like sqrt(1/M): cluster rows there.
        let (vu, vd) = (pbs[0].vu, pbs[0].vd);
        if vd < vu {
            let m = 6 * dens;
            for ac in [(vd / vu).acos(), (-vd / vu).acos()] {
                rows.push((0.25 * ac).tan().ln());
                for j in 1..=m {
                    let off = 0.35 * (j as f64 / m as f64).powi(2);
                    for a in [ac - off, ac + off] {
                        if a > 0.0 && a < PI {
                            rows.push((0.25 * a).tan().ln());
                        }
                    }
                }
            }
        }
        rows.sort_by(f64::total_cmp);
        rows.dedup_by(|x, y| (*x - *y).abs() < 1e-9);

        // Main chart columns: pass p, index i; xi_i = -cos(pi (i + 1/2) / nn) is increasing.
        let xis: Vec<f64> = (0..nn)
            .map(|i| -(PI * (i as f64 + 0.5) / nn as f64).cos())
            .collect();
        let ncol = TYPES * nn;
        let col_u = |j: usize| -1.0 + (j as f64 + 0.5) * 2.0 / nn as f64;
        // Strip columns (t = sqrt of 1/M over its strip width).
        let nj = 24 * dens;
        let ts: Vec<f64> = (0..=nj)
            .map(|j| if j == 0 { 1e-3 } else { j as f64 / nj as f64 })
            .collect();
        let strips: Vec<Chart> = [1.0, -1.0]
            .into_iter()
            .flat_map(|b| (0..TYPES).map(move |n| Chart::Strip { b, n }))
            .collect();

        // grid_main[sense][row][col], grid_strip[sense][strip][row][j]: scaled residuals.
        let mut grid_main = vec![vec![vec![None; ncol]; rows.len()]; 2];
        let mut grid_strip = vec![vec![vec![vec![None; nj + 1]; rows.len()]; strips.len()]; 2];
        let mut swings: SwingCache = HashMap::new();
        for (ri, &q) in rows.iter().enumerate() {
            let Some(sw) = swing_at(&mut swings, q) else {
                continue;
            };
            let (a, cos_a) = (sw.a(), sw.cos_a());
            // The half swing at min(D0, 2pi - D0): xi_i and xi_{nn-1-i} share it.
            let half: Vec<Q> = (0..nn / 2).map(|i| sw.at(PI + (PI - a) * xis[i])).collect();
            for (sense, pb) in pbs.iter().enumerate() {
                for i in 0..nn {
                    let pre = half[i.min(nn - 1 - i)];
                    let d0 = PI + (PI - a) * xis[i];
                    let Some(pt) = parts(pb, &sw, d0, pb.th0 - d0, Some(pre)) else {
                        continue;
                    };
                    for n in 0..TYPES {
                        // Column j = n nn + i' with xi(j) = xis[i] (passes alternate direction).
                        let j = n * nn + if n % 2 == 0 { i } else { nn - 1 - i };
                        let e = finish(pb, &pt, n);
                        grid_main[sense][ri][j] = Some((e.z - pb.z0) * (1.0 / pb.r0));
                    }
                }
                for (si, b) in [1.0, -1.0].into_iter().enumerate() {
                    let ch = Chart::Strip { b, n: 0 };
                    for (j, &t) in ts.iter().enumerate() {
                        let Some(cp) = chart_point(pb, ch, t, a, cos_a) else {
                            continue;
                        };
                        let Some(pt) = parts(pb, &sw, cp.d0, cp.theta_c, None) else {
                            continue;
                        };
                        for n in 0..TYPES {
                            let e = finish(pb, &pt, n);
                            grid_strip[sense][si * TYPES + n][ri][j] =
                                Some((e.z - pb.z0) * (1.0 / pb.r0));
                        }
                    }
                }
            }
        }

        for (sense, pb) in pbs.iter().enumerate() {
            let us: Vec<f64> = (0..ncol).map(col_u).collect();
            let mut charts: Vec<(Chart, &Grid, &[f64])> =
                vec![(Chart::Main, &grid_main[sense], &us)];
            for (k, &ch) in strips.iter().enumerate() {
                charts.push((ch, &grid_strip[sense][k], &ts));
            }
            for (ch, g, us) in charts {
                let mut seeds: Vec<Seed> = Vec::new();
                for ri in 0..rows.len() - 1 {
                    for ci in 0..us.len() - 1 {
                        let corners = [g[ri][ci], g[ri][ci + 1], g[ri + 1][ci], g[ri + 1][ci + 1]];
                        let cell = [us[ci], us[ci + 1], rows[ri], rows[ri + 1]];
                        let Some(cs) = corners.into_iter().collect::<Option<Vec<Cx>>>() else {
                            continue;
                        };
                        let c4 = [cs[0], cs[1], cs[2], cs[3]];
                        refine(pb, ch, cell, c4, 0, &mut swings, &mut seeds);
                    }
                }
                // Newton from each seed, unless a root already found lies in or next to its
                // cell. Seeds that ran into the separatrix regime mark their column.
                let mut roots: Vec<(f64, f64, Option<Jac>)> = Vec::new();
                let mut low: Vec<[f64; 4]> = Vec::new();
                for sd in seeds {
                    let [u0, u1, q0, q1] = sd.cell;
                    let (wu, wq) = (u1 - u0, q1 - q0);
                    // Explained: a root next to the cell, or one whose linear model already
                    // predicts the cell's corners (Newton from here would only find it again).
                    let pts = [(u0, q0), (u1, q0), (u0, q1), (u1, q1)];
                    let explained = roots.iter().any(|&(ru, rq, jac)| {
                        let near = ru >= u0 - wu && ru <= u1 + wu && rq >= q0 - wq && rq <= q1 + wq;
                        near || jac.is_some_and(|(ju, jq)| {
                            pts.iter().zip(sd.corners).all(|(&(uc, qc), fc)| {
                                let pred = ju * (uc - ru) + jq * (qc - rq);
                                (fc - pred).abs() <= 0.25 * fc.abs()
                            })
                        })
                    }) || low.iter().any(|l| {
                        sd.u >= l[0] && sd.u <= l[1] && sd.q >= l[2] - wq && sd.q <= l[3] + wq
                    });
                    if explained {
                        continue;
                    }
                    let (res, went_low) = newton(pb, ch, sd.u, sd.q);
                    if went_low {
                        low.push(sd.cell);
                    }
                    if let Some(r) = res {
                        roots.push((r.u, r.q, r.jac));
                        accept(pb, &r.ev, r.n, sense, r.d0, r.a, out);
                    }
                }
            }
        }
    }

    /// Scaled residuals on a grid, [row][column]; None where no extremal exists.
    type Grid = Vec<Vec<Option<Cx>>>;

    /// d(residual)/du and d(residual)/dq.
    type Jac = (Cx, Cx);

    /// A Newton start: chart point, and the grid cell (with its corner residuals) it came from.
    struct Seed {
        u: f64,
        q: f64,
        cell: [f64; 4],
        corners: [Cx; 4],
    }

    /// Swings by row (q's bit pattern), shared by the grid, its refinement and both senses.
    type SwingCache = HashMap<u64, Option<Rc<Swing>>>;

    fn swing_at(cache: &mut SwingCache, q: f64) -> Option<Rc<Swing>> {
        cache
            .entry(q.to_bits())
            .or_insert_with(|| NumSwing::new(q).map(|n| Rc::new(Swing::Num(n))))
            .clone()
    }

    /// Scaled residual at one chart point.
    fn resid_at(pb: &Pb, ch: Chart, u: f64, q: f64, cache: &mut SwingCache) -> Option<Cx> {
        let sw = swing_at(cache, q)?;
        let cp = chart_point(pb, ch, u, sw.a(), sw.cos_a())?;
        let e = finish(pb, &parts(pb, &sw, cp.d0, cp.theta_c, None)?, cp.n);
        Some((e.z - pb.z0) * (1.0 / pb.r0))
    }

    /// Largest spread of corner residuals (in units of the range) a cell may have and still be
    /// trusted to its bilinear model; coarser cells are split, up to MAX_DEPTH times.
    const SPREAD: f64 = 0.3;
    const MAX_DEPTH: usize = 3;

    /// Seeds from one cell [u0, u1, q0, q1] with corner residuals [F00, F10, F01, F11]:
    /// quadtree refinement where the residual varies too much for a bilinear model.
    fn refine(
        pb: &Pb,
        ch: Chart,
        cell: [f64; 4],
        c: [Cx; 4],
        depth: usize,
        cache: &mut SwingCache,
        seeds: &mut Vec<Seed>,
    ) {
        let [u0, u1, q0, q1] = cell;
        // Cheap rejection: 0 farther from the corners' bounding box than the box's diagonal
        // is farther from the hull than the spread.
        let (mut lo, mut hi) = (c[0], c[0]);
        for p in &c[1..] {
            lo = Cx::new(lo.re.min(p.re), lo.im.min(p.im));
            hi = Cx::new(hi.re.max(p.re), hi.im.max(p.im));
        }
        let bx = Cx::new((lo.re.max(0.0)).max(-hi.re), (lo.im.max(0.0)).max(-hi.im));
        if bx.norm2() > (hi - lo).norm2() {
            return;
        }
        // Split a cell whose residual varies too much to trust its corners (its image may
        // reach 0 by curvature), unless 0 is far from it even so.
        let (dist, spread) = hull_dist(c);
        if spread > SPREAD && depth < MAX_DEPTH && dist <= spread {
            let (um, qm) = (0.5 * (u0 + u1), 0.5 * (q0 + q1));
            let pts = [(um, q0), (u0, qm), (um, qm), (u1, qm), (um, q1)];
            let v: Vec<Option<Cx>> = pts
                .iter()
                .map(|&(u, q)| resid_at(pb, ch, u, q, cache))
                .collect();
            if let [Some(b), Some(l), Some(m), Some(r), Some(t)] = v[..] {
                let kids = [
                    ([u0, um, q0, qm], [c[0], b, l, m]),
                    ([um, u1, q0, qm], [b, c[1], m, r]),
                    ([u0, um, qm, q1], [l, m, c[2], t]),
                    ([um, u1, qm, q1], [m, r, t, c[3]]),
                ];
                for (kc, kv) in kids {
                    refine(pb, ch, kc, kv, depth + 1, cache, seeds);
                }
                return;
            }
        }
        // Near the hull (a fifth of the spread for curvature): a seed.
        if dist > 0.2 * spread {
            return;
        }
        // Seed at the root of the cell's bilinear model, if it has one in or near the cell.
        // (Starting from cells without one, across all the random tests, only ever found
        // roots found otherwise, at a high cost.)
        let Some((al, be)) = bilinear_root(c) else {
            return;
        };
        let (u, q) = (u0 + al * (u1 - u0), q0 + be * (q1 - q0));
        seeds.push(Seed {
            u,
            q,
            cell,
            corners: c,
        });
    }

    /// Distance from 0 to the convex hull of a cell's corner residuals (0 inside), and the
    /// corners' spread. The image of a cell under a bilinear map lies in that hull.
    fn hull_dist(c: [Cx; 4]) -> (f64, f64) {
        let mut spread2: f64 = 0.0;
        let mut dist2 = f64::INFINITY;
        for i in 0..4 {
            for j in i + 1..4 {
                let (p, d) = (c[i], c[j] - c[i]);
                spread2 = spread2.max(d.norm2());
                let t = if d.norm2() > 0.0 {
                    (-p.dot(d) / d.norm2()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                dist2 = dist2.min((p + d * t).norm2());
            }
        }
        // Inside: 0 lies in one of the four corner triangles.
        let inside = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]
            .iter()
            .any(|ix| {
                let t = [c[ix[0]], c[ix[1]], c[ix[2]]];
                let s1 = t[0].cross(t[1]);
                let s2 = t[1].cross(t[2]);
                let s3 = t[2].cross(t[0]);
                (s1 >= 0.0 && s2 >= 0.0 && s3 >= 0.0) || (s1 <= 0.0 && s2 <= 0.0 && s3 <= 0.0)
            });
        (if inside { 0.0 } else { dist2.sqrt() }, spread2.sqrt())
    }

    /// Root (alpha, beta) in [-0.5, 1.5]^2 of the bilinear interpolant of corner values
    /// [F00, F10, F01, F11] (alpha along the first index), by a few Newton steps.
    fn bilinear_root(c: [Cx; 4]) -> Option<(f64, f64)> {
        let (a, b, cc, d) = (c[0], c[1] - c[0], c[2] - c[0], c[3] - c[2] - c[1] + c[0]);
        let (mut al, mut be) = (0.5, 0.5);
        for _ in 0..8 {
            let f = a + b * al + cc * be + d * (al * be);
            let ja = b + d * be;
            let jb = cc + d * al;
            let [da, db] = solve2(ja.re, jb.re, ja.im, jb.im, [-f.re, -f.im])?;
            al += da;
            be += db;
        }
        let f = a + b * al + cc * be + d * (al * be);
        let scale = c.iter().map(|x| x.abs()).fold(0.0, f64::max);
        (f.abs() <= 1e-6 * scale && (-0.5..=1.5).contains(&al) && (-0.5..=1.5).contains(&be))
            .then_some((al, be))
    }

    struct Root {
        ev: Ev,
        d0: f64,
        n: usize,
        a: f64,
        u: f64,
        q: f64,
        /// The Jacobian near the root.
        jac: Option<Jac>,
    }

    /// Damped Newton on (u, q) in a chart, Jacobian by finite differences. Returns the root if
    /// it converged, and whether it stopped by heading into the separatrix regime.
    fn newton(pb: &Pb, ch: Chart, mut u: f64, mut q: f64) -> (Option<Root>, bool) {
        let q_floor = Q_LOW - 1.5;
        let at = |sw: &Swing, u: f64, q: f64| -> Option<(Cx, Root)> {
            // Newton works on real candidates only.
            let Point { d0, n, real, .. } = chart_point(pb, ch, u, sw.a(), sw.cos_a())?;
            if !real {
                return None;
            }
            let ev = eval(pb, sw, d0, n, None)?;
            let f = (ev.z - pb.z0) * (1.0 / pb.r0);
            let a = sw.a();
            Some((
                f,
                Root {
                    ev,
                    d0,
                    n,
                    a,
                    u,
                    q,
                    jac: None,
                },
            ))
        };
        let resid = |q: f64, u: f64| -> Option<(Cx, Root, Swing)> {
            if !(q > q_floor && q <= Q_MAX) {
                return None;
            }
            let sw = Swing::Num(NumSwing::new(q)?);
            let (f, r) = at(&sw, u, q)?;
            Some((f, r, sw))
        };
        let Some((mut f, mut root, mut sw)) = resid(q, u) else {
            return (None, false);
        };
        let mut jac = None;
        for _ in 0..25 {
            if f.abs() < 1e-13 {
                break;
            }
            // One-sided differences, taken towards the inside of the chart.
            let hu = if at(&sw, u + 1e-7, q).is_some() {
                1e-7
            } else {
                -1e-7
            };
            let hq = if q + 1e-6 < Q_MAX { 1e-6 } else { -1e-6 };
            let (Some((fu, _)), Some((fq, _, _))) = (at(&sw, u + hu, q), resid(q + hq, u)) else {
                return (None, false);
            };
            let ju = (fu - f) * (1.0 / hu);
            let jq = (fq - f) * (1.0 / hq);
            jac = Some((ju, jq));
            let Some([du, dq]) = solve2(ju.re, jq.re, ju.im, jq.im, [-f.re, -f.im]) else {
                return (None, false);
            };
            // Trust region: a few cells of the seed grids per iteration at most.
            let shrink = (0.1 / du.abs()).min(1.0 / dq.abs()).min(1.0);
            let (du, dq) = (du * shrink, dq * shrink);
            // Damping: halve until the residual drops (and the point stays valid).
            let mut lam = 1.0;
            let mut next = None;
            for _ in 0..8 {
                let (nu, nq) = (u + lam * du, (q + lam * dq).min(Q_MAX));
                if let Some(r) = resid(nq, nu) {
                    if r.0.abs() < f.abs() {
                        next = Some((nu, nq, r));
                        break;
                    }
                }
                lam *= 0.5;
            }
            let Some((nu, nq, (nf, nr, nsw))) = next else {
                return (None, q + dq <= q_floor + 0.5);
            };
            let step = (nu - u).abs() + (nq - q).abs();
            (u, q, sw, f, root) = (nu, nq, nsw, nf, nr);
            if step < 1e-15 {
                break;
            }
        }
        let ok = f.abs() < 1e-10;
        root.jac = jac;
        (ok.then_some(root), !ok && q <= q_floor + 0.5)
    }
}

// ---------------------------------------------------------------------------------------------
// beta = 0: minimum time with |c| <= 1, circle arcs and straight lines in closed form.

mod min_time {
    use super::*;

    /// Relative position after turning with sense s (+1 ccw) for angle phi from (z, th).
    fn turn(pb: &Pb, z: Cx, th: f64, s: f64, phi: f64) -> (Cx, f64) {
        let th1 = th + s * phi;
        let t = phi * pb.r / pb.vu;
        let z1 =
            z + Cx::new(pb.vd * t, 0.0) + Cx::new(0.0, s * pb.r) * (Cx::expi(th1) - Cx::expi(th));
        (z1, th1)
    }

    fn cand(t: f64, kind: &'static str, s: f64, arcs: [f64; 2]) -> RefExtremal {
        RefExtremal {
            cost: t,
            time_s: t,
            kind,
            sense: s as i32,
            theta_c: 0.0,
            final_heading_error: 0.0,
            arcs,
        }
    }

    pub(super) fn solve(pb: &Pb, dens: usize) -> Vec<RefExtremal> {
        let mut out = Vec::new();
        for s in [1.0, -1.0] {
            cs(pb, s, dens, &mut out);
            cc(pb, s, dens, &mut out);
        }
        out
    }

    /// CS: after the turn, the straight leg z1 + (v_d - v_u e^{i th1}) t2 = 0 needs t2 real
    /// and >= 0, i.e. cross(z1, w) = 0 with w the closing velocity.
    fn cs(pb: &Pb, s: f64, dens: usize, out: &mut Vec<RefExtremal>) {
        let g = |phi: f64| -> (f64, f64) {
            let (z1, th1) = turn(pb, pb.z0, pb.th0, s, phi);
            let w = Cx::new(pb.vd, 0.0) - Cx::expi(th1) * pb.vu;
            let t2 = if w.norm2() > 0.0 {
                -w.dot(z1) / w.norm2()
            } else {
                f64::NAN
            };
            (w.cross(z1) / (pb.r0 * pb.vu), t2)
        };
        let nn = 1440 * dens;
        let phis: Vec<f64> = (0..=nn).map(|j| TAU * j as f64 / nn as f64).collect();
        let gs: Vec<f64> = phis.iter().map(|&p| g(p).0).collect();
        for j in 0..nn {
            if gs[j] * gs[j + 1] > 0.0 || (j > 0 && gs[j] == 0.0) {
                continue; // (an exact zero at a node is handled by the interval to its right)
            }
            let (mut lo, mut hi, mut glo) = (phis[j], phis[j + 1], gs[j]);
            if glo == 0.0 {
                hi = lo;
            }
            for _ in 0..60 {
                if hi == lo {
                    break;
                }
                let mid = 0.5 * (lo + hi);
                let gm = g(mid).0;
                if gm * glo > 0.0 {
                    lo = mid;
                    glo = gm;
                } else {
                    hi = mid;
                }
            }
            let phi = 0.5 * (lo + hi);
            let (_, t2) = g(phi);
            if t2.is_nan() || t2 < -1e-9 * pb.r0 / pb.vu {
                continue;
            }
            let t2 = t2.max(0.0);
            // Verify the miss of the whole path.
            let (z1, th1) = turn(pb, pb.z0, pb.th0, s, phi);
            let zf = z1 + (Cx::new(pb.vd, 0.0) - Cx::expi(th1) * pb.vu) * t2;
            if zf.abs() < 1e-10 * pb.r0 {
                let kind = if phi == 0.0 { "S" } else { "CS" };
                out.push(cand(phi * pb.r / pb.vu + t2, kind, s, [phi, 0.0]));
            }
        }
    }

    /// CC: turn s by phi1, then -s by phi2, ending on the carrier: 2-D Newton from a grid.
    fn cc(pb: &Pb, s: f64, dens: usize, out: &mut Vec<RefExtremal>) {
        let end = |p1: f64, p2: f64| -> Cx {
            let (z1, th1) = turn(pb, pb.z0, pb.th0, s, p1);
            let (z2, _) = turn(pb, z1, th1, -s, p2);
            z2 * (1.0 / pb.r0)
        };
        // Jacobian (scaled by 1/r0): d z2/d phi1 = v_d/w + R (e^{i th2} - 2 e^{i th1}),
        // d z2/d phi2 = v_d/w - R e^{i th2}, w = v_u / R.
        let jac = |p1: f64, p2: f64| -> (Cx, Cx) {
            let th1 = pb.th0 + s * p1;
            let th2 = th1 - s * p2;
            let vw = pb.vd * pb.r / pb.vu;
            let e1 = Cx::expi(th1);
            let e2 = Cx::expi(th2);
            let j1 = (Cx::new(vw, 0.0) + (e2 - e1 * 2.0) * pb.r) * (1.0 / pb.r0);
            let j2 = (Cx::new(vw, 0.0) - e2 * pb.r) * (1.0 / pb.r0);
            (j1, j2)
        };
        let nn = 96 * dens;
        let h = TAU / nn as f64;
        let grid: Vec<Vec<Cx>> = (0..=nn)
            .map(|i| (0..=nn).map(|j| end(i as f64 * h, j as f64 * h)).collect())
            .collect();
        let mut roots: Vec<(f64, f64)> = Vec::new();
        for i in 0..nn {
            for j in 0..nn {
                let cs = [
                    grid[i][j],
                    grid[i + 1][j],
                    grid[i][j + 1],
                    grid[i + 1][j + 1],
                ];
                let mixed = |f: fn(&Cx) -> f64| {
                    cs.iter().any(|c| f(c) <= 0.0) && cs.iter().any(|c| f(c) >= 0.0)
                };
                if !(mixed(|c| c.re) && mixed(|c| c.im)) {
                    continue;
                }
                let (mut p1, mut p2) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
                let mut f = end(p1, p2);
                for _ in 0..50 {
                    if f.abs() < 1e-14 {
                        break;
                    }
                    let (j1, j2) = jac(p1, p2);
                    let Some([d1, d2]) = solve2(j1.re, j2.re, j1.im, j2.im, [-f.re, -f.im]) else {
                        break;
                    };
                    let mut lam = 1.0;
                    let mut ok = false;
                    for _ in 0..30 {
                        let (n1, n2) = (p1 + lam * d1, p2 + lam * d2);
                        let nf = end(n1, n2);
                        if nf.abs() < f.abs() {
                            p1 = n1;
                            p2 = n2;
                            f = nf;
                            ok = true;
                            break;
                        }
                        lam *= 0.5;
                    }
                    if !ok {
                        break;
                    }
                }
                let tol = 1e-9;
                if f.abs() < 1e-10
                    && p1 >= -tol
                    && p2 >= -tol
                    && p1 <= TAU + tol
                    && p2 <= TAU + tol
                    && !roots
                        .iter()
                        .any(|&(a, b)| (a - p1).abs() < 1e-7 && (b - p2).abs() < 1e-7)
                {
                    roots.push((p1, p2));
                    let (p1, p2) = (p1.max(0.0), p2.max(0.0));
                    out.push(cand((p1 + p2) * pb.r / pb.vu, "CC", s, [p1, p2]));
                }
            }
        }
    }
}
