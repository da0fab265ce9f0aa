//! Independent reference for the FIXED-final-time interception problem: a direct transcription.
//!
//! Used only by tests. It shares no code with the production solver (an indirect method built
//! on elliptic integrals) nor with `tests/reference` (shooting on Pontryagin's canonical
//! system): std only, its own quadrature, mesh and dense linear algebra.
//!
//! # Problem (relative frame, SI units)
//! `x' = v_d - v_u cos th`, `y' = -v_u sin th`, `th' = (v_u/R_c) c`; fixed `T`;
//! `x(T) = y(T) = 0`, `th(T)` free; minimise `J = T + beta int_0^T c^2 dt`; optionally
//! `|c| <= 1` (`hard_bound`). (For a fixed `T` the minimiser does not depend on `beta`.)
//!
//! # Transcription
//! The control is continuous piecewise linear on a mesh of `N` intervals (node values
//! `c_0..c_N`). Then `th(t)` is piecewise quadratic in closed form and the control cost is
//! exact: `beta h_j/3 (c_j^2 + c_j c_{j+1} + c_{j+1}^2)` per interval. `x(T)`, `y(T)` are
//! `x0 + v_d T - v_u int cos th` and `y0 - v_u int sin th`, by 6-point Gauss-Legendre on every
//! interval: for a quadratic phase turning `w` rad over the interval its relative error is
//! about `2e-16 w^12` (`< 1e-15` for `w < 1`, `< 1e-12` for `w < 2`), far below the
//! transcription error; `evaluate_subdivided` re-evaluates a solution with each interval split
//! further (the self-check: 8 x 6 points change the end point by < 1e-8 m). The discrete
//! problem is DEFINED with this quadrature and every derivative is the exact derivative of it
//! (the same rule applied to the analytic integrands), so Newton converges quadratically.
//!
//! Because the dynamics are integrated exactly for the chosen control space, this is a Ritz
//! method: a discrete solution is a genuine control of the continuous problem (the self-check
//! flies them by RK4), so a discrete optimum's cost is an UPPER bound of the continuous optimum
//! of its branch (up to round-off), and on nested meshes (bisection) it can only decrease.
//!
//! # Mesh (a change from the brief's uniform intervals)
//! Near the minimum capture time with a small turn radius the optimal turn lasts ~0.1 s of
//! a 50-100 s flight; a uniform grid of 100-200 intervals cannot represent it, and the
//! discrete problem is then infeasible or far off (measured: no solution at all at `T = T*`
//! for R = 5.5 m). So the mesh equidistributes a density that places half the nodes uniformly
//! in time and half uniformly in heading change of the start (a second solve re-adapts it to
//! the solution, and the cheaper of the two discrete optima is kept: both are upper bounds of
//! the same branch), with a grading limit (neighbouring intervals differ by about 1.5x at
//! most; `mesh_for`). `Transcribed::controls` are therefore the solution SAMPLED AT UNIFORM
//! TIMES (usable as a start again); the mesh and its node values are `node_times_s` /
//! `node_controls`, and `control_at` evaluates the piecewise-linear control.
//! A start (`initial`) must resolve the control's sharpest feature: pass dense samples (e.g.
//! 4000 over `[0, T]`) of a path whose turn is short; a turn smeared over one coarse sample
//! interval can leave restoration too far from the feasible set.
//!
//! # Convergence order (a change from the brief's O(dt^2))
//! The continuous optimum is stationary, so a control error `e` changes the cost by `O(|e|^2)`
//! only; the best piecewise-linear control is `O(h^2)` from a smooth `c*(t)`, hence
//! `J_N - J* = O(h^4)` for the soft problem. Measured on nested meshes: order 4.00-4.01 from
//! N = 25 (self-check). So `refined` extrapolates with order 4: `J_2N - (J_N - J_2N)/15`.
//! With the hard bound active the convergence is irregular (observed orders between 1 and 5
//! from one level to the next: the junctions of saturated arcs move across the mesh), so
//! the order-4 extrapolation is only an estimate there: use `J_2N` with the error bar
//! `|J_2N - J_N|` (in every measured case `0 <= J_2N - J* <= |J_2N - J_N|`).
//!
//! # Solver: feasible-path reduced-space Newton (SQP)
//! 1. Restoration: Gauss-Newton on the two end-point equations, minimum-norm in the lumped-mass
//!    metric of the control (`dc = -D^-1 J^T (J D^-1 J^T)^-1 g`), each step limited to 1 rad
//!    of heading change, backtracking on `|g|`; where it makes poor progress (`|g|` not halved:
//!    a nearly rank-deficient Jacobian, e.g. a nearly straight path at almost the largest
//!    reachable range) a Levenberg-Marquardt step on `|g|^2/2` with its exact Hessian
//!    `J^T J + gx H_x + gy H_y` competes. It reaches `|g| <= 1e-12 max(R0, v_u T)` or gives up
//!    (300 iterations, or `|g|` not halved in 25).
//! 2. Newton on the feasible manifold: Jacobian `J` (2 x (N+1)) and exact Lagrangian Hessian
//!    `2 beta M + (v_u/R_c)^2 v_u int (lx cos th + ly sin th) Phi Phi^T`
//!    (`Phi_k(t) = int_0^t hat_k`, constant past node k+1, so the matrix is tridiagonal plus
//!    semiseparable and is assembled in O(N^2)), least-squares multipliers. A pivoted
//!    Householder QR of `J^T` (two reflectors, applied to the Hessian in O(N^2)) gives the exact
//!    null-space reduced Hessian, which is Cholesky-factored. Where it is not positive definite
//!    a multiple of the identity is added (8x per failure, remembered between iterations) and a
//!    direction of negative curvature (inverse iteration with that factor) is tried as well.
//!    Trial points `c + alpha d` are projected back onto `g = 0` by Gauss-Newton (the
//!    second-order correction that avoids the Maratos effect) and accepted on an Armijo
//!    decrease of the cost itself (every iterate is feasible, so the cost is the merit
//!    function); steps are capped to a 1.5 rad heading change.
//! 3. Convergence: KKT residual (below) `<= 1e-9` with a positive definite reduced Hessian
//!    without regularisation (second-order sufficient conditions: a strict local minimum, never
//!    a saddle). When the line search can no longer make progress (round-off) a residual
//!    `<= 1e-7` with a positive definite reduced Hessian is accepted.
//! 4. Near the minimum capture time (path less than 5% longer than the straight line to the
//!    point to reach, soft problem) the feasible set is a thin, strongly curved tube and Newton
//!    from afar is slow; if the direct solve fails, a continuation in `T` is run from a later
//!    time (5% slack) down to `T` (`continued`).
//!
//! `solve` returns `None` when the restoration fails (no feasible point reached: `T` below the
//! minimum capture time, a start on a symmetric ridge such as a straight path with the carrier
//! dead behind, or a start too coarse for a sharp turn), when the Newton phase fails those
//! criteria (300 iterations, a failed line search, or creeping: 20 iterations without halving
//! the residual while the cost drops by less than 1e-6 relative; this catches a loop sliding
//! along a nearly flat valley, which is no local minimum at that mesh), or when it converges to
//! a point whose reduced Hessian is not positive definite (a saddle). Set the environment
//! variable `TRANSCRIPTION_DEBUG` to see how every run ended.
//!
//! # KKT residual (as reported)
//! `r_k = dJ/dc_k + lx dx(T)/dc_k + ly dy(T)/dc_k` with least-squares multipliers, divided by
//! the node's lumped mass (half the two neighbouring intervals; this turns the discrete gradient
//! into the continuous one, `2 beta c(t) + (v_u/R_c) mu_th(t)`) and by `2 beta max(1, max|c|)`;
//! the max over nodes. So `1e-9` is stationarity to nine digits of the control-cost term (for
//! controls much smaller than 1 it is relative to `2 beta`, not to the gradient's own size).
//! With the hard bound, nodes at `|c| >= 1 - 1e-7` are held: only the part of `r_k` that a
//! non-negative bound multiplier cannot absorb counts, and the multipliers are fitted on the
//! other nodes.
//!
//! # Hard bound `|c| <= 1`
//! The node values bound the piecewise-linear control everywhere, so the constraint is the box
//! `-1 <= c_k <= 1`, handled by an active-set method: nodes at a bound are held at exactly +-1
//! and the free ones solved as above; free nodes that cross a bound are then held, held nodes
//! whose multiplier has the wrong sign released, up to 10 rounds. It runs first straight from
//! the start (clipped to the box), which keeps warm starts (the second level of `refined`, a
//! production path) on their branch. If it does not settle, a primal log barrier
//! `- mu beta sum_k m_k ln(1 - c_k^2)` (scaled `mu` from 1e-1 down to 1e-6,
//! `mu <- min(mu/5, mu^1.5)`, inner tolerance `10 mu`, fraction-to-boundary steps, a
//! barrier-scaled projection metric so that nodes near a bound barely move) is run from the
//! start pushed into the interior, and its result (nodes within 1e-3 of a bound held) seeds
//! the active-set method again. Smaller `mu` was tried and dropped: the barrier subproblems
//! then crept (round-off in `1 - c` near 1). If that polish does not settle either, the barrier
//! solution is returned (cost high by up to ~`1e-6 beta T`; its `kkt_residual` shows it).
//!
//! # Multi-start (`local_optima`)
//! Its own starts (turn-then-straight paths of exactly the right length, both senses, 0-2 extra
//! loops; constant and front-loaded ramps for total turns 0, +-pi/2 .. +-4pi and the bearing of
//! the point to reach; out-and-back turns) are solved on a 40-interval mesh, their optima
//! grouped by cost (1e-5) and each group's cheapest re-solved at `intervals`; the
//! turn-then-straight starts are also solved at `intervals` directly. Near the minimum capture
//! time (< 2% slack) the coarse stage is skipped (the coarse problem is often infeasible there)
//! and loops are not tried. Own starts get 60 Newton iterations (25 before continuation near
//! the minimum time); `extra` starts the full `solve`.
//!
//! # Measured (release, a loaded 2-core machine)
//! Random cases (range 1000 m, `v_u` 20 m/s, `v_d` 0-30, `R_c` 5-2000 m log-uniform, `beta`
//! 0.01-20 log-uniform, random bearing and heading), against `tests/reference`'s free-time
//! optimum `(T*, J*)`:
//! - at `T = T*` the fixed-time optimum is the free one: the extrapolated cost of
//!   `local_optima` + `refined` at N = 100 matched J* to a median 6e-13 (max 4e-10) relative
//!   over 37 soft cases and a median 1e-10 (max 7e-8) over 37 hard-bound cases, always within
//!   `|J_2N - J_N|`; except one case where the transcription found a feasible path 8% CHEAPER
//!   than the reference's optimum (flown by RK4 to 2.5e-10 m): `x0` 238.20494098082142, `y0`
//!   -971.2149124124503, `th0` 3.70515018761342, `v_d` 1.647600986351666, `R_c`
//!   1619.2901518522456, `beta` 8.531459385940124, at `T*` = 1301.0824638781141 the reference
//!   gives J* = 2544.1169 and the transcription 2337.3005 (its second optimum, 2544.116901, is
//!   the reference's); scanning T, the true free optimum is about 2316.18 near T = 1132 s. So
//!   `tests/reference` misses an extremal there.
//! - at `T` in `(T*, 2.5 T*]` (105 cases, soft and hard): always `J >= J*` as it must be.
//! - time: `refined` at N = 100 (levels 100 and 200) median 6 ms, 90% under 60 ms (hard-bound
//!   cases at the top); at N = 200, 20-100 ms. `local_optima` at N = 100: median 0.26 s, 90%
//!   under 0.8 s, up to 3-5 s near the minimum capture time with a very sharp turn; a 5562 s
//!   tail chase (`v_d` = 19.9) took 2 s for `refined`.
//!
//! # What it does not handle
//! - A feasible set that is a single point (the carrier exactly at range `v_u T` straight
//!   ahead): the start `c = 0` converges at once (`J = T`); other starts get there only
//!   approximately (restoration converges linearly there).
//! - `T` below the minimum capture time (or, for `v_d > v_u`, beyond the last one): `None`.
//! - Extremely long tail chases (`v_d` within a few percent of `v_u`, `T` of thousands of
//!   seconds) close to their minimum time with the hard bound: seen to fail (one case: `v_d`
//!   19.4, `R_c` 761 m, `beta` 0.012, `T` = 2516 s); the continuation in T is soft-only.
//! - Global optimality is only as good as the multi-start; a loop that can slide along a nearly
//!   straight leg shows up as several optima whose costs differ by ~1e-9 relative.
#![allow(dead_code)]
// `!(x > 0.0)` rejects NaN on purpose; the Gauss-Legendre constants are printed to full
// precision; the mesh and Newton helpers take their state explicitly.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::excessive_precision,
    clippy::too_many_arguments,
    clippy::type_complexity
)]

use std::f64::consts::{PI, TAU};

#[derive(Debug, Clone, Copy)]
pub struct FixedTimeProblem {
    pub x0_m: f64,
    pub y0_m: f64,
    pub theta0_rad: f64,
    pub uav_speed_mps: f64,
    pub carrier_speed_mps: f64,
    pub turn_radius_m: f64,
    pub control_weight: f64,
    pub hard_bound: bool,
    pub capture_time_s: f64,
}

#[derive(Debug, Clone)]
pub struct Transcribed {
    pub intervals: usize,
    /// The discrete optimum's control sampled at `intervals + 1` UNIFORM times
    /// `t_k = k T / N` (so it can be passed back as a start); the mesh nodes themselves are
    /// `node_times_s` / `node_controls`.
    pub controls: Vec<f64>,
    /// `J` of the discrete optimum at `intervals` (exact for the piecewise-linear control).
    pub cost: f64,
    /// `|(x(T), y(T))|` of the discrete solution.
    pub miss_m: f64,
    /// Scaled max-norm of the Lagrangian gradient (see the module doc).
    pub kkt_residual: f64,
    /// The (adapted) mesh, and the discrete optimum's node values on it.
    pub node_times_s: Vec<f64>,
    pub node_controls: Vec<f64>,
}

/// End-point tolerance, relative to `max(R0, v_u T)`.
const FEAS_REL: f64 = 1e-12;
/// Converged KKT residual.
const KKT_TOL: f64 = 1e-9;
/// Accepted when the line search stalls on round-off.
const KKT_STALL: f64 = 1e-7;
const MAX_NEWTON: usize = 300;
/// The same for `local_optima`'s own starts (a branch that needs more is given up).
const MULTI_NEWTON: usize = 60;
/// Near the minimum capture time: a direct attempt's budget before continuation in T.
const DIRECT_NEWTON: usize = 25;
/// `local_optima` skips its coarse stage when the path is at most this fraction longer than
/// the straight line to the point to reach.
const NEAR_MIN_TIME_SLACK: f64 = 0.02;
/// Slack (see `slack`) below which a failed solve is retried by continuation in T.
const CONTINUATION_SLACK: f64 = 0.05;
/// Coarse optima whose costs agree to this fraction are refined as one.
const COARSE_GROUP: f64 = 1e-5;
const MAX_RESTORE: usize = 300;
/// Iterations of the projection back onto `g = 0` after a Newton step.
const PROJECT_ITERATIONS: usize = 15;
/// Restoration gives up when `|g|` has not halved in this many iterations.
const RESTORE_WINDOW: usize = 25;
/// Give up when, for this many iterations, the residual has not halved and the cost has
/// dropped by less than this fraction.
const STALL_WINDOW: usize = 20;
const STALL_DECREASE: f64 = 1e-6;
/// Heading change allowed per step (rad): restoration, Newton.
const TR_RESTORE: f64 = 1.0;
const TR_NEWTON: f64 = 1.5;
/// Backtracking halvings of a Newton line search.
const LINE_SEARCH_HALVINGS: usize = 25;
/// Largest heading change of a step along negative curvature (rad).
const TR_NEGATIVE: f64 = 0.5;
/// Scaled barrier parameter: first and last.
const MU0: f64 = 1e-1;
const MU_MIN: f64 = 1e-6;
/// Nodes this close to a bound at the last barrier parameter start the active-set polish held.
const ACTIVE_GAP: f64 = 1e-3;
/// Order of the cost error used by `refined`'s extrapolation (see the module doc).
pub const RICHARDSON_ORDER: i32 = 4;
/// Grid of `local_optima`'s own starts (refined at the requested grid afterwards).
const COARSE_INTERVALS: usize = 40;
/// Mesh adaptation: share of the nodes placed by heading change, grading limit, and the
/// interval-length change that triggers a second solve on a mesh adapted to the solution.
const MESH_WEIGHT: f64 = 0.5;
const MESH_RATIO: f64 = 1.5;
const MESH_REDO: f64 = 1.3;

/// Gauss-Legendre, 6 points on [-1, 1] (positive half; symmetric).
const GL6_X: [f64; 3] = [
    0.238_619_186_083_196_9,
    0.661_209_386_466_264_5,
    0.932_469_514_203_152_1,
];
const GL6_W: [f64; 3] = [
    0.467_913_934_572_691_05,
    0.360_761_573_048_138_6,
    0.171_324_492_379_170_35,
];

fn gl6() -> [(f64, f64); 6] {
    [
        (-GL6_X[2], GL6_W[2]),
        (-GL6_X[1], GL6_W[1]),
        (-GL6_X[0], GL6_W[0]),
        (GL6_X[0], GL6_W[0]),
        (GL6_X[1], GL6_W[1]),
        (GL6_X[2], GL6_W[2]),
    ]
}

/// The discrete problem on one mesh.
struct Disc {
    n: usize,
    /// Node times `t_0 = 0 < ... < t_N = T` and interval lengths.
    t: Vec<f64>,
    h: Vec<f64>,
    /// `v_u / R_c`: turn rate per unit control.
    a: f64,
    vu: f64,
    vd: f64,
    x0: f64,
    y0: f64,
    th0: f64,
    tf: f64,
    beta: f64,
    hard: bool,
    /// Per quadrature point of an interval, with `xi = s/h` (local time over length): `xi -
    /// xi^2/2` (weight of `c_j` in `(th - th_j)/h`), `xi^2/2` (that of `c_{j+1}`), weight.
    qb: Vec<f64>,
    qc: Vec<f64>,
    qw: Vec<f64>,
    tol_g: f64,
    /// Newton iterations allowed per run.
    max_newton: usize,
}

fn valid(p: &FixedTimeProblem) -> bool {
    let vals = [
        p.x0_m,
        p.y0_m,
        p.theta0_rad,
        p.uav_speed_mps,
        p.carrier_speed_mps,
        p.turn_radius_m,
        p.control_weight,
        p.capture_time_s,
    ];
    vals.iter().all(|v| v.is_finite())
        && p.uav_speed_mps > 0.0
        && p.turn_radius_m > 0.0
        && p.control_weight > 0.0
        && p.capture_time_s > 0.0
        && p.carrier_speed_mps >= 0.0
}

impl Disc {
    /// `times`: the mesh (from 0 to T, increasing); `sub`: Gauss rules per interval.
    fn new(p: &FixedTimeProblem, times: &[f64], sub: usize) -> Option<Self> {
        let n = times.len().checked_sub(1)?;
        if n < 2 || sub < 1 || !valid(p) {
            return None;
        }
        let h: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        if h.iter().any(|v| !(*v > 0.0)) {
            return None;
        }
        let (mut qb, mut qc, mut qw) = (Vec::new(), Vec::new(), Vec::new());
        for s in 0..sub {
            for (x, w) in gl6() {
                let xi = (s as f64 + 0.5 * (1.0 + x)) / sub as f64;
                qb.push(xi - 0.5 * xi * xi);
                qc.push(0.5 * xi * xi);
                qw.push(0.5 * w / sub as f64);
            }
        }
        let scale = p.x0_m.hypot(p.y0_m).max(p.uav_speed_mps * p.capture_time_s);
        Some(Disc {
            n,
            t: times.to_vec(),
            h,
            a: p.uav_speed_mps / p.turn_radius_m,
            vu: p.uav_speed_mps,
            vd: p.carrier_speed_mps,
            x0: p.x0_m,
            y0: p.y0_m,
            th0: p.theta0_rad,
            tf: p.capture_time_s,
            beta: p.control_weight,
            hard: p.hard_bound,
            qb,
            qc,
            qw,
            tol_g: FEAS_REL * scale,
            max_newton: MAX_NEWTON,
        })
    }

    fn nv(&self) -> usize {
        self.n + 1
    }

    /// Area of hat function k (= its lumped mass).
    fn area(&self, k: usize) -> f64 {
        let left = if k >= 1 { self.h[k - 1] } else { 0.0 };
        let right = if k < self.n { self.h[k] } else { 0.0 };
        0.5 * (left + right)
    }

    /// Part of hat function j's area left of node j (the offset of `Phi_j` on interval j).
    fn left_half(&self, j: usize) -> f64 {
        if j >= 1 {
            0.5 * self.h[j - 1]
        } else {
            0.0
        }
    }

    fn cost(&self, c: &[f64]) -> f64 {
        let mut s = 0.0;
        for j in 0..self.n {
            s += self.h[j] * (c[j] * c[j] + c[j] * c[j + 1] + c[j + 1] * c[j + 1]);
        }
        self.tf + self.beta / 3.0 * s
    }

    fn cost_grad(&self, c: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; self.nv()];
        for j in 0..self.n {
            let k = self.beta * self.h[j] / 3.0;
            g[j] += k * (2.0 * c[j] + c[j + 1]);
            g[j + 1] += k * (c[j] + 2.0 * c[j + 1]);
        }
        g
    }

    /// Heading at node j+1 from node j.
    fn advance(&self, th: f64, c: &[f64], j: usize) -> f64 {
        th + 0.5 * self.a * self.h[j] * (c[j] + c[j + 1])
    }

    /// `(x(T), y(T))`.
    fn endpoint(&self, c: &[f64]) -> [f64; 2] {
        let mut th = self.th0;
        let (mut sx, mut sy) = (0.0, 0.0);
        for j in 0..self.n {
            let (mut ix, mut iy) = (0.0, 0.0);
            let ah = self.a * self.h[j];
            for q in 0..self.qw.len() {
                let t = th + ah * (c[j] * self.qb[q] + c[j + 1] * self.qc[q]);
                let (s, co) = t.sin_cos();
                ix += self.qw[q] * co;
                iy += self.qw[q] * s;
            }
            sx += self.h[j] * ix;
            sy += self.h[j] * iy;
            th = self.advance(th, c, j);
        }
        [
            self.x0 + self.vd * self.tf - self.vu * sx,
            self.y0 - self.vu * sy,
        ]
    }

    /// End point and its gradients with respect to the node values.
    fn jac(&self, c: &[f64]) -> ([f64; 2], Vec<f64>, Vec<f64>) {
        let n = self.n;
        let m = self.qw.len();
        // Per interval: int sin, int cos, and against the two partial hat integrals.
        let mut s_i = vec![0.0; n];
        let mut c_i = vec![0.0; n];
        let mut sb = vec![0.0; n];
        let mut cb = vec![0.0; n];
        let mut sc = vec![0.0; n];
        let mut cc = vec![0.0; n];
        let mut th = self.th0;
        for j in 0..n {
            let hj = self.h[j];
            let ah = self.a * hj;
            let off = self.left_half(j);
            for q in 0..m {
                let t = th + ah * (c[j] * self.qb[q] + c[j + 1] * self.qc[q]);
                let (s, co) = t.sin_cos();
                let w = self.qw[q] * hj;
                let b = off + hj * self.qb[q];
                let e = hj * self.qc[q];
                s_i[j] += w * s;
                c_i[j] += w * co;
                sb[j] += w * s * b;
                cb[j] += w * co * b;
                sc[j] += w * s * e;
                cc[j] += w * co * e;
            }
            th = self.advance(th, c, j);
        }
        let sx: f64 = c_i.iter().sum();
        let sy: f64 = s_i.iter().sum();
        let g = [
            self.x0 + self.vd * self.tf - self.vu * sx,
            self.y0 - self.vu * sy,
        ];
        let k = self.a * self.vu;
        let mut jx = vec![0.0; n + 1];
        let mut jy = vec![0.0; n + 1];
        // Sums over the intervals past node k+1, where Phi_k is its whole area.
        let (mut ssuf, mut csuf) = (0.0, 0.0);
        for kk in (0..=n).rev() {
            let mut vx = self.area(kk) * ssuf;
            let mut vy = self.area(kk) * csuf;
            if kk < n {
                vx += sb[kk];
                vy += cb[kk];
            }
            if kk >= 1 {
                vx += sc[kk - 1];
                vy += cc[kk - 1];
            }
            jx[kk] = k * vx;
            jy[kk] = -k * vy;
            if kk < n {
                ssuf += s_i[kk];
                csuf += c_i[kk];
            }
        }
        (g, jx, jy)
    }

    /// Hessian of `J + lx x(T) + ly y(T)` (full, row-major).
    fn hess(&self, c: &[f64], lx: f64, ly: f64) -> Vec<f64> {
        let mut hm = self.hess_endpoint(c, lx, ly);
        let nv = self.nv();
        for j in 0..self.n {
            let kc = self.beta * self.h[j] / 3.0;
            hm[j * nv + j] += 2.0 * kc;
            hm[(j + 1) * nv + j + 1] += 2.0 * kc;
            hm[j * nv + j + 1] += kc;
            hm[(j + 1) * nv + j] += kc;
        }
        hm
    }

    /// Hessian of `lx x(T) + ly y(T)` (full, row-major).
    fn hess_endpoint(&self, c: &[f64], lx: f64, ly: f64) -> Vec<f64> {
        let n = self.n;
        let nv = n + 1;
        let m = self.qw.len();
        let mut w = vec![0.0; n];
        let mut wb = vec![0.0; n];
        let mut wc = vec![0.0; n];
        let mut wbb = vec![0.0; n];
        let mut wbc = vec![0.0; n];
        let mut wcc = vec![0.0; n];
        let k2 = self.a * self.a * self.vu;
        let mut th = self.th0;
        for j in 0..n {
            let hj = self.h[j];
            let ah = self.a * hj;
            let off = self.left_half(j);
            for q in 0..m {
                let t = th + ah * (c[j] * self.qb[q] + c[j + 1] * self.qc[q]);
                let (s, co) = t.sin_cos();
                let om = k2 * self.qw[q] * hj * (lx * co + ly * s);
                let b = off + hj * self.qb[q];
                let e = hj * self.qc[q];
                w[j] += om;
                wb[j] += om * b;
                wc[j] += om * e;
                wbb[j] += om * b * b;
                wbc[j] += om * b * e;
                wcc[j] += om * e * e;
            }
            th = self.advance(th, c, j);
        }
        // wsuf[k] = sum_{j >= k} w_j.
        let mut wsuf = vec![0.0; n + 2];
        for j in (0..n).rev() {
            wsuf[j] = wsuf[j + 1] + w[j];
        }
        let area: Vec<f64> = (0..nv).map(|k| self.area(k)).collect();
        // Phi_k = area_k (constant) past node k+1, so for l >= k+2 the entry is
        // area_k * v_l: the matrix is semiseparable.
        let v: Vec<f64> = (0..nv)
            .map(|l| {
                let mut s = area[l] * wsuf[l + 1];
                if l < n {
                    s += wb[l];
                }
                if l >= 1 {
                    s += wc[l - 1];
                }
                s
            })
            .collect();
        let mut hm = vec![0.0; nv * nv];
        for k in 0..nv {
            let mut d = area[k] * area[k] * wsuf[k + 1];
            if k < n {
                d += wbb[k];
            }
            if k >= 1 {
                d += wcc[k - 1];
            }
            hm[k * nv + k] = d;
            if k + 1 < nv {
                let l = k + 1;
                let mut s = area[l] * wsuf[l + 1];
                if l < n {
                    s += wb[l];
                }
                let val = area[k] * s + wbc[k];
                hm[k * nv + l] = val;
                hm[l * nv + k] = val;
            }
        }
        // Away from the tridiagonal band: upper `area_k v_l`, lower `area_l v_k`, both
        // written along rows.
        for r in 0..nv {
            let row = &mut hm[r * nv..(r + 1) * nv];
            for col in 0..r.saturating_sub(1) {
                row[col] = area[col] * v[r];
            }
            for col in r + 2..nv {
                row[col] = area[r] * v[col];
            }
        }
        hm
    }

    /// Largest heading change (rad) that the control change `d` makes.
    fn max_heading_change(&self, d: &[f64]) -> f64 {
        let mut acc = 0.0_f64;
        let mut mx = 0.0_f64;
        for j in 0..self.n {
            let half = 0.5 * self.a * self.h[j] * d[j];
            mx = mx.max((acc + half).abs());
            acc = self.advance(acc, d, j);
            mx = mx.max(acc.abs());
        }
        mx
    }
}

// ----------------------------------------------------------------------------------------
// Dense linear algebra.

fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut s = [0.0; 4];
    let xc = x.chunks_exact(4);
    let yc = y.chunks_exact(4);
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        s[0] += a[0] * b[0];
        s[1] += a[1] * b[1];
        s[2] += a[2] * b[2];
        s[3] += a[3] * b[3];
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (a, b) in xr.iter().zip(yr) {
        t += a * b;
    }
    t
}

/// In-place lower Cholesky of the m x m row-major `a` (only the lower triangle is read);
/// false when not positive definite. Row-oriented (each entry a dot product of two
/// contiguous rows), four rows at a time with two accumulators each.
fn cholesky(a: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let (lo, hi) = a.split_at_mut((j + 1) * m);
        let rowj = &mut lo[j * m..(j + 1) * m];
        let s = rowj[j] - dot(&rowj[..j], &rowj[..j]);
        if !(s > 0.0) || !s.is_finite() {
            return false;
        }
        let ljj = s.sqrt();
        rowj[j] = ljj;
        let inv = 1.0 / ljj;
        let lj = &lo[j * m..j * m + j];
        let mut rows = hi.chunks_exact_mut(m);
        while let (Some(r0), Some(r1), Some(r2), Some(r3)) =
            (rows.next(), rows.next(), rows.next(), rows.next())
        {
            let mut s = [0.0f64; 8];
            let pairs = j / 2;
            for q in 0..pairs {
                let k = 2 * q;
                let (x0, x1) = (lj[k], lj[k + 1]);
                s[0] += r0[k] * x0;
                s[1] += r0[k + 1] * x1;
                s[2] += r1[k] * x0;
                s[3] += r1[k + 1] * x1;
                s[4] += r2[k] * x0;
                s[5] += r2[k + 1] * x1;
                s[6] += r3[k] * x0;
                s[7] += r3[k + 1] * x1;
            }
            if j % 2 == 1 {
                let k = j - 1;
                let x0 = lj[k];
                s[0] += r0[k] * x0;
                s[2] += r1[k] * x0;
                s[4] += r2[k] * x0;
                s[6] += r3[k] * x0;
            }
            r0[j] = (r0[j] - (s[0] + s[1])) * inv;
            r1[j] = (r1[j] - (s[2] + s[3])) * inv;
            r2[j] = (r2[j] - (s[4] + s[5])) * inv;
            r3[j] = (r3[j] - (s[6] + s[7])) * inv;
        }
        // The rows left over (fewer than four).
        let done = ((m - j - 1) / 4) * 4;
        for i in j + 1 + done..m {
            let row = &mut hi[(i - j - 1) * m..(i - j) * m];
            row[j] = (row[j] - dot(&row[..j], lj)) * inv;
        }
    }
    true
}

fn chol_solve(l: &[f64], m: usize, b: &mut [f64]) {
    for i in 0..m {
        let row = &l[i * m..i * m + i];
        b[i] = (b[i] - dot(row, &b[..i])) / l[i * m + i];
    }
    for i in (0..m).rev() {
        b[i] /= l[i * m + i];
        let xi = b[i];
        let row = &l[i * m..i * m + i];
        for (bk, lk) in b[..i].iter_mut().zip(row) {
            *bk -= lk * xi;
        }
    }
}

/// Householder reflector `P = I - tau v v^T` with `P x = alpha e_0`.
fn house(x: &[f64]) -> (Vec<f64>, f64, f64) {
    let norm = dot(x, x).sqrt();
    let mut v = x.to_vec();
    if norm == 0.0 || x.is_empty() {
        return (v, 0.0, 0.0);
    }
    let alpha = if x[0] >= 0.0 { -norm } else { norm };
    v[0] -= alpha;
    let vv = dot(&v, &v);
    (v, 2.0 / vv, alpha)
}

fn reflect_vec(v: &[f64], tau: f64, x: &mut [f64]) {
    let s = tau * dot(v, x);
    for (xi, vi) in x.iter_mut().zip(v) {
        *xi -= s * vi;
    }
}

/// `H <- P H P` for symmetric n x n `H`.
fn reflect_sym(v: &[f64], tau: f64, h: &mut [f64], n: usize) {
    if tau == 0.0 {
        return;
    }
    let p: Vec<f64> = (0..n)
        .map(|i| tau * dot(&h[i * n..(i + 1) * n], v))
        .collect();
    let k = 0.5 * tau * dot(v, &p);
    let w: Vec<f64> = p.iter().zip(v).map(|(pi, vi)| pi - k * vi).collect();
    for i in 0..n {
        let (vi, wi) = (v[i], w[i]);
        let row = &mut h[i * n..(i + 1) * n];
        for j in 0..n {
            row[j] -= vi * w[j] + wi * v[j];
        }
    }
}

/// QR of the free part of `J^T` (two columns).
struct Qr {
    v1: Vec<f64>,
    t1: f64,
    v2: Vec<f64>,
    t2: f64,
    r11: f64,
    r12: f64,
    r22: f64,
    /// Columns pivoted (the `y` gradient is the larger, so it went first).
    swapped: bool,
}

impl Qr {
    /// QR with column pivoting of `[x y]` (the two constraint gradients).
    fn new(x: &[f64], y: &[f64]) -> Qr {
        let swapped = dot(y, y) > dot(x, x);
        let (x, y) = if swapped { (y, x) } else { (x, y) };
        let (v1, t1, r11) = house(x);
        let mut y = y.to_vec();
        reflect_vec(&v1, t1, &mut y);
        let r12 = y[0];
        let (v2s, t2, r22) = house(&y[1..]);
        let mut v2 = vec![0.0; x.len()];
        v2[1..].copy_from_slice(&v2s);
        Qr {
            v1,
            t1,
            v2,
            t2,
            r11,
            r12,
            r22,
            swapped,
        }
    }
    /// Second column negligible: J has rank one (a straight path) or zero.
    fn rank_one(&self) -> bool {
        self.r22.abs() <= 1e-12 * self.r11.abs()
    }
    fn qt(&self, x: &mut [f64]) {
        reflect_vec(&self.v1, self.t1, x);
        reflect_vec(&self.v2, self.t2, x);
    }
    fn q(&self, x: &mut [f64]) {
        reflect_vec(&self.v2, self.t2, x);
        reflect_vec(&self.v1, self.t1, x);
    }
    /// Least-squares multipliers `(lx, ly)` from `R lambda = b` (`b` in rotated coordinates);
    /// zero along a missing rank.
    fn r_solve(&self, b: [f64; 2]) -> [f64; 2] {
        if self.r11 == 0.0 {
            return [0.0, 0.0];
        }
        let l1 = if self.rank_one() {
            0.0
        } else {
            b[1] / self.r22
        };
        let l = [(b[0] - self.r12 * l1) / self.r11, l1];
        if self.swapped {
            [l[1], l[0]]
        } else {
            l
        }
    }
    /// Range-space part `u` of a step with `J d = b` (`b` in the constraints' order).
    fn rt_solve(&self, b: [f64; 2]) -> [f64; 2] {
        if self.r11 == 0.0 {
            return [0.0, 0.0];
        }
        let b = if self.swapped { [b[1], b[0]] } else { b };
        let u0 = b[0] / self.r11;
        let u1 = if self.rank_one() {
            0.0
        } else {
            (b[1] - self.r12 * u0) / self.r22
        };
        [u0, u1]
    }
}

// ----------------------------------------------------------------------------------------
// The optimiser on one grid, with a barrier parameter and a set of held nodes.

struct Opt<'a> {
    d: &'a Disc,
    /// Scaled barrier parameter (0: no barrier).
    mu: f64,
    fixed: Vec<bool>,
    free: Vec<usize>,
    delta: f64,
}

struct Step {
    dir: Vec<f64>,
    slope: f64,
    kkt: f64,
    /// Reduced Hessian positive definite without regularisation.
    pd: bool,
    /// Where it is not: a unit direction of negative curvature (descent or level), its slope
    /// and its curvature.
    neg: Option<(Vec<f64>, f64, f64)>,
}

impl<'a> Opt<'a> {
    fn new(d: &'a Disc, mu: f64, fixed: Vec<bool>) -> Self {
        let free = (0..d.nv()).filter(|&k| !fixed[k]).collect();
        Opt {
            d,
            mu,
            fixed,
            free,
            delta: 0.0,
        }
    }

    fn phi(&self, c: &[f64]) -> f64 {
        let mut f = self.d.cost(c);
        if self.mu > 0.0 {
            let k = self.mu * self.d.beta;
            for &i in &self.free {
                let gap = (1.0 - c[i]) * (1.0 + c[i]);
                if !(gap > 0.0) {
                    return f64::INFINITY;
                }
                f -= k * self.d.area(i) * gap.ln();
            }
        }
        f
    }

    fn grad(&self, c: &[f64]) -> Vec<f64> {
        let mut g = self.d.cost_grad(c);
        if self.mu > 0.0 {
            let k = self.mu * self.d.beta;
            for &i in &self.free {
                let gap = (1.0 - c[i]) * (1.0 + c[i]);
                g[i] += k * self.d.area(i) * 2.0 * c[i] / gap;
            }
        }
        g
    }

    /// Barrier Hessian (diagonal) at node i.
    fn barrier_diag(&self, c: &[f64], i: usize) -> f64 {
        if self.mu > 0.0 {
            let gap = (1.0 - c[i]) * (1.0 + c[i]);
            self.mu * self.d.beta * self.d.area(i) * 2.0 * (1.0 + c[i] * c[i]) / (gap * gap)
        } else {
            0.0
        }
    }

    /// Projection metric at node i: lumped mass, stiffened near a bound under the barrier.
    fn metric(&self, c: &[f64], i: usize) -> f64 {
        self.d.area(i) + self.barrier_diag(c, i) / (2.0 * self.d.beta)
    }

    fn inside(&self, c: &[f64]) -> bool {
        self.mu == 0.0 || self.free.iter().all(|&i| c[i].abs() < 1.0)
    }

    /// Largest step along `dir` keeping the free nodes a fraction `tau` of their gap inside.
    fn to_boundary(&self, c: &[f64], dir: &[f64], tau: f64) -> f64 {
        let mut a = f64::INFINITY;
        if self.mu > 0.0 {
            for &i in &self.free {
                if dir[i] > 0.0 {
                    a = a.min(tau * (1.0 - c[i]) / dir[i]);
                } else if dir[i] < 0.0 {
                    a = a.min(tau * (-1.0 - c[i]) / dir[i]);
                }
            }
        }
        a
    }

    /// Minimum-norm Gauss-Newton correction of the end point, in the projection metric.
    fn gn_step(&self, c: &[f64], g: [f64; 2], jx: &[f64], jy: &[f64]) -> Option<Vec<f64>> {
        let (mut m00, mut m01, mut m11) = (0.0, 0.0, 0.0);
        let mut dinv = vec![0.0; c.len()];
        for &i in &self.free {
            let di = 1.0 / self.metric(c, i);
            dinv[i] = di;
            m00 += jx[i] * jx[i] * di;
            m01 += jx[i] * jy[i] * di;
            m11 += jy[i] * jy[i] * di;
        }
        let reg = 1e-12 * (m00 + m11);
        let (m00, m11) = (m00 + reg, m11 + reg);
        let det = m00 * m11 - m01 * m01;
        if !(det > 0.0) || !det.is_finite() {
            return None;
        }
        let y0 = (m11 * g[0] - m01 * g[1]) / det;
        let y1 = (m00 * g[1] - m01 * g[0]) / det;
        let mut dir = vec![0.0; c.len()];
        for &i in &self.free {
            dir[i] = -dinv[i] * (jx[i] * y0 + jy[i] * y1);
        }
        Some(dir)
    }

    /// Back onto `g = 0` after a move: Gauss-Newton steps of the restoration below (without
    /// its second-order fallback), quadratically convergent where the Jacobian is well
    /// conditioned, with a short iteration limit.
    fn project(&self, c: Vec<f64>) -> Option<Vec<f64>> {
        self.restore_within(c, PROJECT_ITERATIONS, false)
    }

    /// Restoration onto `g = 0` from anywhere: Gauss-Newton steps (minimum norm in the
    /// projection metric, at most `TR_RESTORE` rad of heading change, backtracking on `|g|`);
    /// where they make poor progress (`|g|` not halved: near a rank-deficient Jacobian, e.g.
    /// a nearly straight path at almost the largest reachable range) a Levenberg-Marquardt
    /// step on `|g|^2/2` with its exact Hessian `J^T J + gx H_x + gy H_y` is tried as well,
    /// and the better of the two taken.
    fn restore(&self, c: Vec<f64>) -> Option<Vec<f64>> {
        self.restore_within(c, MAX_RESTORE, true)
    }

    fn restore_within(&self, c: Vec<f64>, max_it: usize, second_order: bool) -> Option<Vec<f64>> {
        let mut c = c;
        let (mut g, mut jx, mut jy) = self.d.jac(&c);
        let mut lm = 0.0;
        let (mut best_g, mut best_it) = (f64::INFINITY, 0);
        for it in 0..max_it {
            let gn = g[0].hypot(g[1]);
            if gn <= self.d.tol_g {
                return Some(c);
            }
            if gn < 0.5 * best_g {
                best_g = gn;
                best_it = it;
            } else if it >= best_it + RESTORE_WINDOW {
                // Not converging (no feasible point nearby, or none at all).
                return None;
            }
            let mut best: Option<(Vec<f64>, f64)> = None;
            if let Some(dir) = self.gn_step(&c, g, &jx, &jy) {
                let dth = self.d.max_heading_change(&dir);
                let mut alpha = if dth > TR_RESTORE {
                    TR_RESTORE / dth
                } else {
                    1.0
                };
                alpha = alpha.min(self.to_boundary(&c, &dir, 0.99));
                for _ in 0..if second_order { 40 } else { 8 } {
                    let trial: Vec<f64> = c.iter().zip(&dir).map(|(a, b)| a + alpha * b).collect();
                    if self.inside(&trial) {
                        let gt = self.d.endpoint(&trial);
                        let gtn = gt[0].hypot(gt[1]);
                        if gtn <= (1.0 - 1e-4 * alpha) * gn {
                            best = Some((trial, gtn));
                            break;
                        }
                    }
                    alpha *= 0.5;
                }
            }
            let poor = best.as_ref().is_none_or(|b| b.1 > 0.5 * gn);
            if poor && second_order {
                if let Some((trial, gtn)) = self.lm_step(&c, g, &jx, &jy, &mut lm) {
                    if best.as_ref().is_none_or(|b| gtn < b.1) {
                        best = Some((trial, gtn));
                    }
                }
            }
            let (cn, _) = best?;
            c = cn;
            (g, jx, jy) = self.d.jac(&c);
        }
        None
    }

    /// One Levenberg-Marquardt step on `|g|^2/2` (exact Hessian, damping `lm` times the
    /// projection metric, raised until the step is within the heading trust region and
    /// reduces `|g|`). Returns the new point and its `|g|`.
    fn lm_step(
        &self,
        c: &[f64],
        g: [f64; 2],
        jx: &[f64],
        jy: &[f64],
        lm: &mut f64,
    ) -> Option<(Vec<f64>, f64)> {
        let nv = self.d.nv();
        let nf = self.free.len();
        let hfull = self.d.hess_endpoint(c, g[0], g[1]);
        let mut h = vec![0.0; nf * nf];
        for (a, &i) in self.free.iter().enumerate() {
            for (b, &j) in self.free.iter().enumerate() {
                h[a * nf + b] = hfull[i * nv + j] + jx[i] * jx[j] + jy[i] * jy[j];
            }
        }
        let rhs: Vec<f64> = self
            .free
            .iter()
            .map(|&i| -(jx[i] * g[0] + jy[i] * g[1]))
            .collect();
        let metric: Vec<f64> = self.free.iter().map(|&i| self.metric(c, i)).collect();
        let scale = (0..nf)
            .map(|a| h[a * nf + a].abs() / metric[a])
            .fold(0.0_f64, f64::max)
            .max(1e-300);
        let gn = g[0].hypot(g[1]);
        let mut mu = if *lm > 0.0 { *lm / 3.0 } else { 1e-6 * scale };
        let mut l = vec![0.0; nf * nf];
        for _ in 0..10 {
            l.copy_from_slice(&h);
            for a in 0..nf {
                l[a * nf + a] += mu * metric[a];
            }
            if cholesky(&mut l, nf) {
                let mut d = rhs.clone();
                chol_solve(&l, nf, &mut d);
                let mut dir = vec![0.0; nv];
                for (a, &i) in self.free.iter().enumerate() {
                    dir[i] = d[a];
                }
                if self.d.max_heading_change(&dir) <= TR_RESTORE {
                    let alpha = self.to_boundary(c, &dir, 0.99).min(1.0);
                    let trial: Vec<f64> = c.iter().zip(&dir).map(|(a, b)| a + alpha * b).collect();
                    if self.inside(&trial) {
                        let gt = self.d.endpoint(&trial);
                        let gtn = gt[0].hypot(gt[1]);
                        if gtn < (1.0 - 1e-4) * gn {
                            *lm = mu;
                            return Some((trial, gtn));
                        }
                    }
                }
            }
            mu = (mu * 10.0).max(1e-10 * scale);
        }
        *lm = mu;
        None
    }

    /// Normalisation of the residual.
    fn kkt_scale(&self, c: &[f64]) -> f64 {
        let cm = c.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        2.0 * self.d.beta * cm
    }

    /// Least-squares multipliers on the free nodes and the scaled KKT residual.
    fn multipliers(&self, c: &[f64], grad: &[f64], jx: &[f64], jy: &[f64]) -> (Qr, [f64; 2], f64) {
        let fx: Vec<f64> = self.free.iter().map(|&i| jx[i]).collect();
        let fy: Vec<f64> = self.free.iter().map(|&i| jy[i]).collect();
        let qr = Qr::new(&fx, &fy);
        let mut t: Vec<f64> = self.free.iter().map(|&i| grad[i]).collect();
        qr.qt(&mut t);
        let lam = qr.r_solve([-t[0], -t[1]]);
        let scale = self.kkt_scale(c);
        let mut kkt = 0.0_f64;
        for k in 0..c.len() {
            let r = (grad[k] + lam[0] * jx[k] + lam[1] * jy[k]) / self.d.area(k);
            let part = if self.fixed[k] {
                // Held at a bound: a non-negative multiplier absorbs r of the right sign.
                if c[k] > 0.0 {
                    r.max(0.0)
                } else {
                    (-r).max(0.0)
                }
            } else {
                r.abs()
            };
            kkt = kkt.max(part / scale);
        }
        (qr, lam, kkt)
    }

    /// Per-node scaled residuals (signed), for the active-set polish.
    fn residuals(&self, c: &[f64]) -> Vec<f64> {
        let (_, jx, jy) = self.d.jac(c);
        let grad = self.grad(c);
        let (_, lam, _) = self.multipliers(c, &grad, &jx, &jy);
        let scale = self.kkt_scale(c);
        (0..c.len())
            .map(|k| (grad[k] + lam[0] * jx[k] + lam[1] * jy[k]) / self.d.area(k) / scale)
            .collect()
    }

    /// Reduced-space Newton step at a (nearly) feasible point.
    fn newton(&mut self, c: &[f64]) -> Option<Step> {
        let nf = self.free.len();
        if nf < 3 {
            return None;
        }
        let (g, jx, jy) = self.d.jac(c);
        let grad = self.grad(c);
        let (qr, lam, kkt) = self.multipliers(c, &grad, &jx, &jy);
        if !qr.r11.is_finite() {
            return None;
        }
        let nv = self.d.nv();
        let hfull = self.d.hess(c, lam[0], lam[1]);
        let mut h = vec![0.0; nf * nf];
        for (a, &i) in self.free.iter().enumerate() {
            for (b, &j) in self.free.iter().enumerate() {
                h[a * nf + b] = hfull[i * nv + j];
            }
            h[a * nf + a] += self.barrier_diag(c, i);
        }
        reflect_sym(&qr.v1, qr.t1, &mut h, nf);
        reflect_sym(&qr.v2, qr.t2, &mut h, nf);
        let mut t: Vec<f64> = self.free.iter().map(|&i| grad[i]).collect();
        qr.qt(&mut t);
        // Purely tangential: the iterate is feasible to `tol_g`, and the projection after the
        // step restores feasibility anyway (a range-space part would only spoil the descent
        // property when the barrier makes the Hessian stiff).
        let _ = g;
        let u = [0.0, 0.0];
        let m = nf - 2;
        let rhs: Vec<f64> = (2..nf)
            .map(|i| -(t[i] + h[i * nf] * u[0] + h[i * nf + 1] * u[1]))
            .collect();
        let dmax = (2..nf)
            .fold(0.0_f64, |a, i| a.max(h[i * nf + i].abs()))
            .max(1e-300);
        let mut delta = 0.0;
        let mut l = vec![0.0; m * m];
        let mut tries = 0;
        loop {
            for i in 0..m {
                l[i * m..(i + 1) * m].copy_from_slice(&h[(i + 2) * nf + 2..(i + 3) * nf]);
                l[i * m + i] += delta;
            }
            if cholesky(&mut l, m) {
                break;
            }
            tries += 1;
            if tries > 40 {
                return None;
            }
            delta = if delta == 0.0 {
                (0.25 * self.delta).max(1e-12 * dmax)
            } else {
                8.0 * delta
            };
        }
        self.delta = delta;
        let mut w = rhs;
        chol_solve(&l, m, &mut w);
        // Slope along the tangential part only (the range part only corrects the tiny
        // end-point residual, which the projection does anyway): negative by construction.
        let slope: f64 = (0..m).map(|i| t[i + 2] * w[i]).sum();
        let mut df = Vec::with_capacity(nf);
        df.push(u[0]);
        df.push(u[1]);
        df.extend_from_slice(&w);
        qr.q(&mut df);
        let mut dir = vec![0.0; nv];
        for (a, &i) in self.free.iter().enumerate() {
            dir[i] = df[a];
        }
        if dir.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // Where the reduced Hessian is indefinite, also a direction of negative curvature:
        // inverse iteration with the regularised factor converges to the eigenvector of the
        // most negative eigenvalue (the one closest to -delta).
        let mut neg = None;
        if delta > 0.0 {
            let mut v: Vec<f64> = (0..m)
                .map(|i| 1.0 + 0.1 * ((i * 7919) % 13) as f64)
                .collect();
            for _ in 0..4 {
                chol_solve(&l, m, &mut v);
                let nrm = dot(&v, &v).sqrt();
                if !(nrm > 0.0) || !nrm.is_finite() {
                    break;
                }
                for vi in v.iter_mut() {
                    *vi /= nrm;
                }
            }
            let av: Vec<f64> = (0..m)
                .map(|i| dot(&h[(i + 2) * nf + 2..(i + 3) * nf], &v))
                .collect();
            let rho = dot(&v, &av);
            if rho < 0.0 && rho.is_finite() {
                let mut nslope: f64 = (0..m).map(|i| t[i + 2] * v[i]).sum();
                if nslope > 0.0 {
                    for vi in v.iter_mut() {
                        *vi = -*vi;
                    }
                    nslope = -nslope;
                }
                let mut dv = vec![0.0, 0.0];
                dv.extend_from_slice(&v);
                qr.q(&mut dv);
                let mut ndir = vec![0.0; nv];
                for (a, &i) in self.free.iter().enumerate() {
                    ndir[i] = dv[a];
                }
                neg = Some((ndir, nslope, rho));
            }
        }
        Some(Step {
            dir,
            slope,
            kkt,
            pd: delta == 0.0,
            neg,
        })
    }

    /// Restoration, then Newton on the feasible set, to a KKT residual `tol`. With the
    /// environment variable `TRANSCRIPTION_DEBUG` set, every run prints how it ended.
    fn run(&mut self, c: Vec<f64>, tol: f64) -> Option<(Vec<f64>, f64)> {
        let t0 = std::time::Instant::now();
        let r = self.run_inner(c, tol);
        if std::env::var_os("TRANSCRIPTION_DEBUG").is_some() {
            eprintln!(
                "run n {} mu {:.1e}: {} after {} it ({:?}), kkt {:.2e}{}",
                self.d.n,
                self.mu,
                r.2,
                r.1,
                t0.elapsed(),
                r.3,
                match &r.0 {
                    Some((c, _)) => format!(", J {:.9}", self.d.cost(c)),
                    None => String::new(),
                }
            );
        }
        r.0
    }

    fn run_inner(
        &mut self,
        c: Vec<f64>,
        tol: f64,
    ) -> (Option<(Vec<f64>, f64)>, usize, &'static str, f64) {
        let Some(mut c) = self.restore(c) else {
            return (None, 0, "restoration failed", f64::NAN);
        };
        let (mut best_kkt, mut best_it) = (f64::INFINITY, 0);
        let mut history: Vec<f64> = Vec::new();
        for it in 0..self.d.max_newton {
            let Some(st) = self.newton(&c) else {
                return (None, it, "newton step failed", f64::NAN);
            };
            if st.kkt <= tol {
                // A strict local minimum, or a saddle: do not report saddles.
                return if st.pd {
                    (Some((c, st.kkt)), it, "converged", st.kkt)
                } else {
                    (None, it, "saddle", st.kkt)
                };
            }
            let stalled = |st: &Step, c: Vec<f64>, why: &'static str| {
                if st.kkt <= KKT_STALL.max(tol) && st.pd {
                    (Some((c, st.kkt)), it, "stalled, accepted", st.kkt)
                } else {
                    (None, it, why, st.kkt)
                }
            };
            if !(st.slope < 0.0) {
                return stalled(&st, c, "not a descent direction");
            }
            let phic = self.phi(&c);
            // Creeping (a slowly tilted, nearly flat valley: not a local minimum at this grid).
            if st.kkt < 0.5 * best_kkt {
                best_kkt = st.kkt;
                best_it = it;
            }
            history.push(phic);
            if it >= best_it + STALL_WINDOW
                && history[it - STALL_WINDOW] - phic < STALL_DECREASE * phic.abs()
            {
                return stalled(&st, c, "creeping");
            }
            let dth = self.d.max_heading_change(&st.dir);
            let mut alpha = if dth > TR_NEWTON {
                TR_NEWTON / dth
            } else {
                1.0
            };
            alpha = alpha.min(self.to_boundary(&c, &st.dir, 0.995));
            let mut accepted = false;
            let base = c.clone();
            for _ in 0..LINE_SEARCH_HALVINGS {
                let trial: Vec<f64> = c.iter().zip(&st.dir).map(|(a, b)| a + alpha * b).collect();
                if self.inside(&trial) {
                    if let Some(p) = self.project(trial) {
                        let phip = self.phi(&p);
                        let tiny = (alpha * st.slope).abs() <= 1e-14 * phic.abs();
                        if phip <= phic + 1e-4 * alpha * st.slope
                            || (tiny && phip <= phic + 1e-13 * phic.abs())
                        {
                            c = p;
                            accepted = true;
                            break;
                        }
                    }
                }
                alpha *= 0.5;
            }
            if let Some((ndir, nslope, rho)) = &st.neg {
                // Along the negative curvature, to a heading change of TR_NEGATIVE at most;
                // taken when it ends lower than the regularised Newton step.
                let nth = self.d.max_heading_change(ndir);
                let mut beta_s = if nth > 0.0 { TR_NEGATIVE / nth } else { 0.0 };
                beta_s = beta_s.min(self.to_boundary(&c, ndir, 0.995));
                let phi_newton = if accepted { self.phi(&c) } else { phic };
                for _ in 0..LINE_SEARCH_HALVINGS {
                    let pred = beta_s * nslope + 0.5 * beta_s * beta_s * rho;
                    let trial: Vec<f64> =
                        base.iter().zip(ndir).map(|(a, b)| a + beta_s * b).collect();
                    if self.inside(&trial) {
                        if let Some(p) = self.project(trial) {
                            let phip = self.phi(&p);
                            if phip <= phic + 1e-4 * pred {
                                if phip < phi_newton {
                                    c = p;
                                    accepted = true;
                                }
                                break;
                            }
                        }
                    }
                    beta_s *= 0.5;
                }
            }
            if !accepted {
                return stalled(&st, c, "line search failed");
            }
        }
        (None, self.d.max_newton, "iteration limit", f64::NAN)
    }
}

/// The residual reported in `Transcribed` (module doc).
fn report_kkt(d: &Disc, c: &[f64]) -> f64 {
    let fixed: Vec<bool> = c.iter().map(|v| d.hard && v.abs() >= 1.0 - 1e-7).collect();
    let o = Opt::new(d, 0.0, fixed);
    if o.free.len() < 2 {
        return f64::INFINITY;
    }
    let (_, jx, jy) = d.jac(c);
    let grad = o.grad(c);
    o.multipliers(c, &grad, &jx, &jy).2
}

/// Active-set polish of a barrier solution (module doc).
fn polish(d: &Disc, c: &[f64]) -> Option<Vec<f64>> {
    let mut fixed: Vec<bool> = c.iter().map(|v| 1.0 - v.abs() < ACTIVE_GAP).collect();
    let mut c = c.to_vec();
    for _ in 0..10 {
        let cs: Vec<f64> = c
            .iter()
            .zip(&fixed)
            .map(|(&v, &f)| if f { v.signum() } else { v })
            .collect();
        let mut o = Opt::new(d, 0.0, fixed.clone());
        let (cn, _) = o.run(cs, KKT_TOL)?;
        let res = o.residuals(&cn);
        let mut changed = false;
        for k in 0..cn.len() {
            if !fixed[k] && cn[k].abs() > 1.0 + 1e-12 {
                fixed[k] = true;
                changed = true;
            } else if fixed[k] && cn[k] * res[k] > 1e-9 {
                // Upper bound with r > 0 (or lower with r < 0): the bound pulls the wrong way.
                fixed[k] = false;
                changed = true;
            }
        }
        if !changed {
            return Some(cn);
        }
        c = cn.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
    }
    None
}

/// The discrete optimum's node values on `d`'s mesh from the node values `c0`.
fn solve_disc(d: &Disc, c0: Vec<f64>) -> Option<Vec<f64>> {
    let nv = d.nv();
    if !d.hard {
        let mut o = Opt::new(d, 0.0, vec![false; nv]);
        return o.run(c0, KKT_TOL).map(|r| r.0);
    }
    // First the active-set method straight from the start (warm starts stay on their
    // branch: a barrier would first push them into the interior); the barrier only if that
    // fails.
    let inside: Vec<f64> = c0.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
    if let Some(c) = polish(d, &inside) {
        return Some(c);
    }
    let mut c: Vec<f64> = c0.iter().map(|v| v.clamp(-0.99, 0.99)).collect();
    let mut mu = MU0;
    let mut o = Opt::new(d, mu, vec![false; nv]);
    loop {
        o.mu = mu;
        let (cn, _) = o.run(c, (10.0 * mu).max(KKT_TOL))?;
        c = cn;
        if mu <= MU_MIN {
            break;
        }
        mu = MU_MIN.max((0.2 * mu).min(mu.powf(1.5)));
    }
    Some(polish(d, &c).unwrap_or(c))
}

/// A piecewise-linear control: node times and values.
#[derive(Debug, Clone)]
struct Profile {
    t: Vec<f64>,
    c: Vec<f64>,
}

impl Profile {
    /// Values at uniform times on [0, tf] (one value: constant; none: zero).
    fn uniform(values: &[f64], tf: f64) -> Profile {
        let v: Vec<f64> = match values.len() {
            0 => vec![0.0, 0.0],
            1 => vec![values[0], values[0]],
            _ => values.to_vec(),
        };
        let m = v.len() - 1;
        Profile {
            t: (0..=m).map(|k| tf * k as f64 / m as f64).collect(),
            c: v,
        }
    }

    /// Values at the increasing times `ts` (linear interpolation, held beyond the ends).
    fn sample(&self, ts: &[f64]) -> Vec<f64> {
        let mut j = 0;
        let last = self.t.len() - 1;
        ts.iter()
            .map(|&t| {
                while j + 1 < last && self.t[j + 1] < t {
                    j += 1;
                }
                let (ta, tb) = (self.t[j], self.t[j + 1]);
                let f = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
                self.c[j] * (1.0 - f) + self.c[j + 1] * f
            })
            .collect()
    }
}

/// A mesh of `n` intervals adapted to a control profile: the local spacing is the ideal
/// `H(t) = 1/(n rho(t))` for the density `rho = (1 - w)/T + w |th'(t)| / int |th'|`
/// (`th' = (v_u/R_c) c`, `w = MESH_WEIGHT min(1, int |th'| / 1 rad)`: half the nodes
/// uniform in time, half uniform in heading change, so a short sharp turn gets its share),
/// replaced by its lower Lipschitz envelope of slope `MESH_RATIO - 1` (neighbouring
/// intervals then differ by a factor of about `MESH_RATIO` at most), and the nodes are
/// equidistributed in `int dt / H` computed exactly for `H` linear between samples (so the
/// grading is geometric even where the samples are coarser than the mesh). The samples are
/// a uniform grid of `16 n` intervals plus every interval of the profile split in 8.
fn mesh_for(p: &FixedTimeProblem, prof: &Profile, n: usize) -> Vec<f64> {
    let tf = p.capture_time_s;
    let a = p.uav_speed_mps / p.turn_radius_m;
    let m = 16 * n;
    let mut ts: Vec<f64> = (0..=m).map(|i| tf * i as f64 / m as f64).collect();
    for w in prof.t.windows(2) {
        let (lo, hi) = (w[0].max(0.0), w[1].min(tf));
        if hi > lo {
            ts.extend((1..8).map(|k| lo + (hi - lo) * k as f64 / 8.0));
        }
    }
    ts.sort_by(|x, y| x.total_cmp(y));
    ts.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * tf);
    let rate: Vec<f64> = prof.sample(&ts).iter().map(|c| a * c.abs()).collect();
    let total: f64 = ts
        .windows(2)
        .zip(rate.windows(2))
        .map(|(t, r)| 0.5 * (t[1] - t[0]) * (r[0] + r[1]))
        .sum();
    let w = MESH_WEIGHT * total.min(1.0);
    let mut hs: Vec<f64> = rate
        .iter()
        .map(|r| {
            let rho = (1.0 - w) / tf + if total > 0.0 { w * r / total } else { 0.0 };
            1.0 / (n as f64 * rho)
        })
        .collect();
    let slope = MESH_RATIO - 1.0;
    for i in 1..ts.len() {
        hs[i] = hs[i].min(hs[i - 1] + slope * (ts[i] - ts[i - 1]));
    }
    for i in (0..ts.len() - 1).rev() {
        hs[i] = hs[i].min(hs[i + 1] + slope * (ts[i + 1] - ts[i]));
    }
    // int dt / H over each sample interval, H linear in between.
    let piece = |i: usize| -> f64 {
        let dt = ts[i + 1] - ts[i];
        let (h0, h1) = (hs[i], hs[i + 1]);
        if (h1 - h0).abs() <= 1e-9 * h0 {
            2.0 * dt / (h0 + h1)
        } else {
            (h1 / h0).ln() / ((h1 - h0) / dt)
        }
    };
    let mut cum = vec![0.0; ts.len()];
    for i in 1..ts.len() {
        cum[i] = cum[i - 1] + piece(i - 1);
    }
    let total_u = cum[ts.len() - 1];
    let mut out = Vec::with_capacity(n + 1);
    out.push(0.0);
    let mut i = 0;
    for k in 1..n {
        let target = total_u * k as f64 / n as f64;
        while i + 2 < ts.len() && cum[i + 1] < target {
            i += 1;
        }
        let du = (target - cum[i]).max(0.0);
        let dt = ts[i + 1] - ts[i];
        let sig = (hs[i + 1] - hs[i]) / dt;
        let t = if (hs[i + 1] - hs[i]).abs() <= 1e-9 * hs[i] {
            ts[i] + hs[i] * du
        } else {
            ts[i] + hs[i] * ((sig * du).exp() - 1.0) / sig
        };
        out.push(t.clamp(ts[i], ts[i + 1]));
    }
    out.push(tf);
    // Guard against coincident nodes (round-off).
    for k in 1..=n {
        if !(out[k] > out[k - 1]) {
            out[k] = out[k - 1] + 1e-12 * tf;
        }
    }
    out[n] = tf;
    out
}

/// Every interval split in two (the nested mesh for Richardson extrapolation).
fn bisect(t: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(2 * t.len() - 1);
    for w in t.windows(2) {
        out.push(w[0]);
        out.push(0.5 * (w[0] + w[1]));
    }
    out.push(*t.last().unwrap());
    out
}

/// Solve on the mesh `times` from the profile `start`.
fn solve_on(
    p: &FixedTimeProblem,
    times: &[f64],
    start: &Profile,
    budget: usize,
) -> Option<Transcribed> {
    let mut d = Disc::new(p, times, 1)?;
    d.max_newton = budget;
    let c = solve_disc(&d, start.sample(times))?;
    Some(transcribed(&d, c))
}

/// Solve on a mesh adapted to `start`, then once more on a mesh adapted to that solution if
/// it differs (an interval length off by more than `MESH_REDO`).
fn solve_profile(
    p: &FixedTimeProblem,
    start: &Profile,
    n: usize,
    redo: bool,
    budget: usize,
) -> Option<Transcribed> {
    if n < 2 || !valid(p) {
        return None;
    }
    let mesh = mesh_for(p, start, n);
    let first = solve_on(p, &mesh, start, budget)?;
    if !redo {
        return Some(first);
    }
    let prof = first.profile();
    let mesh2 = mesh_for(p, &prof, n);
    let off = mesh
        .windows(2)
        .zip(mesh2.windows(2))
        .map(|(a, b)| ((b[1] - b[0]) / (a[1] - a[0])).ln().abs())
        .fold(0.0_f64, f64::max);
    if off <= MESH_REDO.ln() {
        return Some(first);
    }
    // Both are discrete optima of the same branch and (Ritz) upper bounds of its continuous
    // cost: keep the better approximation.
    match solve_on(p, &mesh2, &prof, budget) {
        Some(second) if second.cost <= first.cost => Some(second),
        _ => Some(first),
    }
}

fn transcribed(d: &Disc, c: Vec<f64>) -> Transcribed {
    let g = d.endpoint(&c);
    let kkt = report_kkt(d, &c);
    let prof = Profile {
        t: d.t.clone(),
        c: c.clone(),
    };
    let uni: Vec<f64> = (0..=d.n).map(|k| d.tf * k as f64 / d.n as f64).collect();
    Transcribed {
        intervals: d.n,
        controls: prof.sample(&uni),
        cost: d.cost(&c),
        miss_m: g[0].hypot(g[1]),
        kkt_residual: kkt,
        node_times_s: d.t.clone(),
        node_controls: c,
    }
}

impl Transcribed {
    fn profile(&self) -> Profile {
        Profile {
            t: self.node_times_s.clone(),
            c: self.node_controls.clone(),
        }
    }

    /// The piecewise-linear control at time `t` (held beyond [0, T]).
    pub fn control_at(&self, t: f64) -> f64 {
        self.profile().sample(&[t])[0]
    }
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// How much longer than the straight line to the point to reach the path is, as a fraction
/// of the path: 0 at the (soft problem's) minimum capture time.
fn slack(p: &FixedTimeProblem, tf: f64) -> f64 {
    1.0 - (p.x0_m + p.carrier_speed_mps * tf).hypot(p.y0_m) / (p.uav_speed_mps * tf)
}

/// The profile stretched from [0, T_from] onto [0, T_to].
fn stretched(prof: &Profile, ratio: f64) -> Profile {
    Profile {
        t: prof.t.iter().map(|t| t * ratio).collect(),
        c: prof.c.clone(),
    }
}

/// Continuation in T for a problem near its minimum capture time (slack below
/// `CONTINUATION_SLACK`), where the feasible set is a thin, strongly curved tube and Newton
/// from afar is slow or fails: solve at a later time with `CONTINUATION_SLACK` of slack (or
/// half the most the geometry allows within 8 T), then at times whose slack drops by 3x per
/// step, down to T, each start the previous solution stretched in time (and its mesh adapted
/// to it). None when the problem is not near its minimum time or a step fails.
fn continued(
    p: &FixedTimeProblem,
    start: &Profile,
    n: usize,
    budget: usize,
) -> Option<Transcribed> {
    let tf = p.capture_time_s;
    let s_target = slack(p, tf);
    if !(s_target < CONTINUATION_SLACK) || p.hard_bound {
        return None;
    }
    // The slack along T in [T, 8T]: take the first time it reaches the goal, or its maximum.
    let m = 400;
    let (mut best_t, mut best_s) = (tf, s_target);
    for i in 1..=m {
        let t = tf * (1.0 + 7.0 * i as f64 / m as f64);
        let s = slack(p, t);
        if s > best_s {
            best_t = t;
            best_s = s;
        }
        if s >= CONTINUATION_SLACK {
            break;
        }
    }
    let goal = best_s.min(CONTINUATION_SLACK);
    if !(goal > 2.0 * s_target.max(0.0)) {
        return None;
    }
    // Bisection for the time of slack `goal` (slack increasing on [T, best_t]).
    let (mut lo, mut hi) = (tf, best_t);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if slack(p, mid) < goal {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mut times = vec![hi];
    let mut s = goal;
    while s / 3.0 > s_target.max(0.0) * 1.5 {
        s /= 3.0;
        let (mut lo, mut hi) = (tf, *times.last().unwrap());
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if slack(p, mid) < s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        times.push(hi);
    }
    times.push(tf);
    let mut prof = stretched(start, times[0] / tf);
    let mut t_prev = times[0];
    let mut last = None;
    for &t in &times {
        let q = FixedTimeProblem {
            capture_time_s: t,
            ..*p
        };
        let last_step = t == tf;
        let sol = solve_profile(&q, &stretched(&prof, t / t_prev), n, last_step, budget)?;
        prof = sol.profile();
        t_prev = t;
        last = Some(sol);
    }
    last
}

/// `solve_profile`, and where that fails near the minimum capture time, `continued`.
fn solve_robust(
    p: &FixedTimeProblem,
    start: &Profile,
    n: usize,
    budget: usize,
) -> Option<Transcribed> {
    solve_profile(p, start, n, true, budget).or_else(|| continued(p, start, n, budget))
}

// ----------------------------------------------------------------------------------------
// Public API.

/// Newton-KKT from `initial` (node values at uniform times on [0, T]; any length >= 2,
/// linearly interpolated), on a mesh of `intervals` adapted to it (and once more to the
/// solution). None when it does not converge (module doc). The samples must resolve the
/// control's sharpest feature: for a turn of ~0.1 s (tight radius near the minimum capture
/// time) pass a few thousand samples, not `intervals + 1`.
pub fn solve(p: &FixedTimeProblem, initial: &[f64], intervals: usize) -> Option<Transcribed> {
    solve_robust(
        p,
        &Profile::uniform(initial, p.capture_time_s),
        intervals,
        MAX_NEWTON,
    )
}

/// The same discrete problem on the mesh of `coarse` with every interval bisected, started
/// from `coarse`'s control (exactly representable on the finer mesh).
pub fn solve_bisected(p: &FixedTimeProblem, coarse: &Transcribed) -> Option<Transcribed> {
    solve_on(
        p,
        &bisect(&coarse.node_times_s),
        &coarse.profile(),
        MAX_NEWTON,
    )
}

/// Solve at N, then at 2N (the N mesh bisected) warm-started; returns (fine, extrapolated
/// cost, |J_2N - J_N|). The extrapolation is `J_2N - (J_N - J_2N)/(2^p - 1)` with
/// `p = RICHARDSON_ORDER` = 4 (the observed order; see the module doc for why it is not 2).
/// With the hard bound active, prefer `fine.cost` with the error bar `|J_2N - J_N|`.
pub fn refined(
    p: &FixedTimeProblem,
    initial: &[f64],
    intervals: usize,
) -> Option<(Transcribed, f64, f64)> {
    let coarse = solve(p, initial, intervals)?;
    let fine = solve_bisected(p, &coarse)?;
    let diff = fine.cost - coarse.cost;
    let extrap = fine.cost + diff / (2f64.powi(RICHARDSON_ORDER) - 1.0);
    Some((fine, extrap, diff.abs()))
}

/// `local_optima`'s own starts: the turn-then-straight paths of `turn_straight_starts`, then
/// constant and front-loaded ramps (`2(1 - t/T)`, `3(1 - t/T)^2`) of the control for total
/// heading changes of 0, +-pi/2, +-pi, +-3pi/2, +-2pi, +-3pi, +-4pi and of the bearing of the
/// point to reach (and that +-2pi), and out-and-back turns (`th - th0 = A sin(pi t/T)`,
/// `A` = +-pi/2, +-pi). Clipped to +-0.9 under the hard bound.
fn start_profiles(p: &FixedTimeProblem) -> Vec<Profile> {
    let tf = p.capture_time_s;
    let at = p.uav_speed_mps / p.turn_radius_m * tf;
    let psi = wrap(p.y0_m.atan2(p.x0_m + p.carrier_speed_mps * tf) - p.theta0_rad);
    let mut totals = vec![0.0];
    for k in 1..=4 {
        let q = k as f64 * 0.5 * PI;
        totals.push(q);
        totals.push(-q);
    }
    for q in [3.0 * PI, 4.0 * PI] {
        totals.push(q);
        totals.push(-q);
    }
    totals.extend([psi, psi + TAU, psi - TAU]);
    let m = 64;
    let grid =
        |f: &dyn Fn(f64) -> f64| -> Vec<f64> { (0..=m).map(|k| f(k as f64 / m as f64)).collect() };
    let mut smooth: Vec<Vec<f64>> = Vec::new();
    for &tot in &totals {
        smooth.push(grid(&|_| tot / at));
        smooth.push(grid(&|u| tot / at * 2.0 * (1.0 - u)));
        smooth.push(grid(&|u| tot / at * 3.0 * (1.0 - u) * (1.0 - u)));
    }
    for amp in [0.5 * PI, -0.5 * PI, PI, -PI] {
        smooth.push(grid(&|u| amp * PI / at * (PI * u).cos()));
    }
    let mut out = turn_straight_starts(p);
    for mut s in smooth {
        if p.hard_bound {
            for v in s.iter_mut() {
                *v = v.clamp(-0.9, 0.9);
            }
        }
        if !out.iter().any(|u| {
            u.c.len() == s.len() && u.c.iter().zip(&s).all(|(a, b)| (a - b).abs() <= 1e-12)
        }) {
            out.push(Profile::uniform(&s, tf));
        }
    }
    out
}

/// Constant and front-loaded ramps of the control that turn the UAV onto the bearing of the
/// point to reach (within +-pi).
fn bearing_starts(p: &FixedTimeProblem) -> Vec<Profile> {
    let tf = p.capture_time_s;
    let at = p.uav_speed_mps / p.turn_radius_m * tf;
    let psi = wrap(p.y0_m.atan2(p.x0_m + p.carrier_speed_mps * tf) - p.theta0_rad);
    let clip = |v: f64| if p.hard_bound { v.clamp(-0.9, 0.9) } else { v };
    let c = clip(psi / at);
    vec![
        Profile::uniform(&[c, c], tf),
        Profile::uniform(&[clip(2.0 * psi / at), 0.0], tf),
    ]
}

/// `local_optima`'s own starts sampled at `n + 1` uniform times (for inspection).
pub fn default_starts(p: &FixedTimeProblem, n: usize) -> Vec<Vec<f64>> {
    let uni: Vec<f64> = (0..=n)
        .map(|k| p.capture_time_s * k as f64 / n as f64)
        .collect();
    start_profiles(p).iter().map(|s| s.sample(&uni)).collect()
}

/// Turn-then-straight paths of length exactly `v_u T` to the point the UAV must reach
/// (`(x0 + v_d T, y0)`): a circle of radius `r` (either sense, plus 0-2 extra full loops)
/// and its tangent through the point; `r` from a log scan of `ell(r) = v_u T` refined by
/// bisection. The control is `+-R_c/r` on the arc and 0 after (a step, kept sharp in the
/// profile). Radii below `R_c` are skipped under the hard bound.
fn turn_straight_starts(p: &FixedTimeProblem) -> Vec<Profile> {
    let tf = p.capture_time_s;
    let len = p.uav_speed_mps * tf;
    let px = p.x0_m + p.carrier_speed_mps * tf;
    let py = p.y0_m;
    let dist = px.hypot(py);
    let mut out = Vec::new();
    if !(len > dist) || !(dist > 0.0) {
        return out;
    }
    for sense in [1.0, -1.0] {
        // Mirror the clockwise case onto the counter-clockwise one.
        let th0 = sense * p.theta0_rad;
        let (qx, qy) = (px, sense * py);
        // Arc angle and length of the path with radius r and k extra loops (None: the
        // point is inside the circle).
        let path = |r: f64, k: f64| -> Option<(f64, f64)> {
            let (cx, cy) = (-r * th0.sin(), r * th0.cos());
            let d = (qx - cx).hypot(qy - cy);
            if !(d > r) {
                return None;
            }
            let phi0 = th0 - 0.5 * PI;
            let phit = (qy - cy).atan2(qx - cx) - (r / d).acos();
            let turn = (phit - phi0).rem_euclid(TAU) + TAU * k;
            Some((turn, r * turn + (d * d - r * r).sqrt()))
        };
        let loops: &[f64] = if slack(p, tf) < NEAR_MIN_TIME_SLACK {
            // A loop cannot be worth its control cost when the path must be nearly straight.
            &[0.0]
        } else {
            &[0.0, 1.0, 2.0]
        };
        for &k in loops {
            let m = 240;
            let rs: Vec<f64> = (0..=m)
                .map(|i| dist * 1e-4 * (1e6f64).powf(i as f64 / m as f64))
                .collect();
            let f = |r: f64| path(r, k).map(|(_, l)| l - len);
            let mut roots = Vec::new();
            for w in rs.windows(2) {
                let (Some(fa), Some(fb)) = (f(w[0]), f(w[1])) else {
                    continue;
                };
                if fa * fb > 0.0 {
                    continue;
                }
                let (mut lo, mut hi, mut flo) = (w[0], w[1], fa);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    match f(mid) {
                        Some(fm) if fm * flo > 0.0 => {
                            lo = mid;
                            flo = fm;
                        }
                        Some(_) => hi = mid,
                        None => break,
                    }
                }
                roots.push(0.5 * (lo + hi));
                if roots.len() >= 3 {
                    break;
                }
            }
            for r in roots {
                let Some((turn, _)) = path(r, k) else {
                    continue;
                };
                let c = sense * p.turn_radius_m / r;
                if p.hard_bound && c.abs() > 1.0 {
                    continue;
                }
                let tau = (r * turn / p.uav_speed_mps).min(tf);
                let prof = if tau >= tf * (1.0 - 1e-9) {
                    Profile::uniform(&[c, c], tf)
                } else {
                    let e = (1e-3 * tau).min(0.5 * (tf - tau));
                    Profile {
                        t: vec![0.0, tau, tau + e, tf],
                        c: vec![c, c, 0.0, 0.0],
                    }
                };
                out.push(prof);
            }
        }
    }
    out
}

fn same(a: &Transcribed, b: &Transcribed, cost_rel: f64, ctl_rel: f64) -> bool {
    if (a.cost - b.cost).abs() > cost_rel * a.cost.abs().max(1.0)
        || a.controls.len() != b.controls.len()
    {
        return false;
    }
    let cm = a
        .controls
        .iter()
        .chain(&b.controls)
        .fold(1.0_f64, |m, v| m.max(v.abs()));
    a.controls
        .iter()
        .zip(&b.controls)
        .all(|(x, y)| (x - y).abs() <= ctl_rel * cm)
}

fn dedupe(v: Vec<Transcribed>, cost_rel: f64, ctl_rel: f64) -> Vec<Transcribed> {
    let mut v = v;
    v.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let mut out: Vec<Transcribed> = Vec::new();
    for t in v {
        if !out.iter().any(|u| same(u, &t, cost_rel, ctl_rel)) {
            out.push(t);
        }
    }
    out
}

/// Multi-start. The own starts (`start_profiles`) are solved on a 40-interval mesh
/// (`intervals` if smaller) adapted to each; their optima are grouped by cost (equal to
/// `1e-5` relative: in practice one branch, pinned at slightly different places along a
/// nearly flat valley) and each group's cheapest member is re-solved at `intervals` on a mesh
/// adapted to it (the next member if that fails, up to 3). The turn-then-straight starts are
/// also solved at `intervals` directly (near the minimum capture time the coarse problem can
/// be infeasible), and so is every `extra` start (uniform samples, as for `solve`). Returns
/// every converged local optimum, cheapest first, without duplicates (same cost to `1e-9`
/// relative and uniform samples of the control within `1e-3 max(1, max|c|)`). A nearly flat
/// valley (a loop that can slide along a nearly straight leg) can still show up as several
/// entries whose costs differ by ~1e-9 relative.
pub fn local_optima(
    p: &FixedTimeProblem,
    extra: &[Vec<f64>],
    intervals: usize,
) -> Vec<Transcribed> {
    if intervals < 2 || !valid(p) {
        return Vec::new();
    }
    let nc = intervals.min(COARSE_INTERVALS);
    // Near the minimum capture time (the path at most a few percent longer than the straight
    // line to the point to reach) only turn-then-straight branches exist, and the coarse
    // problem is often infeasible: skip the coarse stage.
    let tf = p.capture_time_s;
    let slack = 1.0 - (p.x0_m + p.carrier_speed_mps * tf).hypot(p.y0_m) / (p.uav_speed_mps * tf);
    let near_min_time = slack < NEAR_MIN_TIME_SLACK;
    let starts = if near_min_time {
        Vec::new()
    } else {
        start_profiles(p)
    };
    let mut coarse: Vec<Transcribed> = starts
        .iter()
        .filter_map(|s| solve_profile(p, s, nc, false, MULTI_NEWTON))
        .collect();
    coarse.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let mut out: Vec<Transcribed> = Vec::new();
    let mut i = 0;
    while i < coarse.len() {
        // A group of (nearly) equal costs: refine its cheapest member that converges.
        let mut j = i + 1;
        while j < coarse.len()
            && coarse[j].cost - coarse[i].cost <= COARSE_GROUP * coarse[i].cost.abs().max(1.0)
        {
            j += 1;
        }
        if nc == intervals {
            out.extend(coarse[i..j].iter().cloned());
        } else {
            for t in coarse[i..j].iter().take(3) {
                if let Some(f) = solve_profile(p, &t.profile(), intervals, true, MULTI_NEWTON) {
                    out.push(f);
                    break;
                }
            }
        }
        i = j;
    }
    if nc < intervals || near_min_time {
        let mut direct = turn_straight_starts(p);
        if near_min_time {
            // Also the gentle turns towards the point to reach (a nearly straight path).
            direct.extend(bearing_starts(p));
        }
        for s in direct {
            let f = if near_min_time {
                solve_profile(p, &s, intervals, true, DIRECT_NEWTON)
                    .or_else(|| continued(p, &s, intervals, MULTI_NEWTON))
            } else {
                solve_profile(p, &s, intervals, true, MULTI_NEWTON)
            };
            if let Some(f) = f {
                out.push(f);
            }
        }
    }
    for e in extra {
        if let Some(f) = solve(p, e, intervals) {
            out.push(f);
        }
    }
    dedupe(out, 1e-9, 1e-3)
}

/// `(cost, |(x(T), y(T))|)` of a solution's piecewise-linear control with each interval's
/// quadrature split into `subdivisions` pieces of 6 Gauss points (1: the solver's own
/// rule); for checking the quadrature error.
pub fn evaluate_subdivided(
    p: &FixedTimeProblem,
    t: &Transcribed,
    subdivisions: usize,
) -> Option<(f64, f64)> {
    let d = Disc::new(p, &t.node_times_s, subdivisions)?;
    let g = d.endpoint(&t.node_controls);
    Some((d.cost(&t.node_controls), g[0].hypot(g[1])))
}

/// Largest relative discrepancy between the analytic end-point Jacobian, Lagrangian Hessian
/// (multipliers `lam`) and cost gradient, and central finite differences of the end point,
/// the analytic Jacobian and the cost, for node values `controls` on the mesh `times`; for
/// the self-check.
pub fn derivative_check(
    p: &FixedTimeProblem,
    times: &[f64],
    controls: &[f64],
    lam: [f64; 2],
) -> Option<f64> {
    let d = Disc::new(p, times, 1)?;
    let nv = d.nv();
    if controls.len() != nv {
        return None;
    }
    let (_, jx, jy) = d.jac(controls);
    let h = d.hess(controls, lam[0], lam[1]);
    let jscale = jx.iter().chain(&jy).fold(0.0_f64, |m, v| m.max(v.abs()));
    let hscale = h.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let g = d.cost_grad(controls);
    let gscale = g.iter().fold(1e-300_f64, |m, v| m.max(v.abs()));
    let mut worst = 0.0_f64;
    let eps = 1e-6;
    for k in 0..nv {
        let mut cp = controls.to_vec();
        let mut cm = controls.to_vec();
        cp[k] += eps;
        cm[k] -= eps;
        let (gp, jxp, jyp) = d.jac(&cp);
        let (gm, jxm, jym) = d.jac(&cm);
        worst = worst.max(((gp[0] - gm[0]) / (2.0 * eps) - jx[k]).abs() / jscale);
        worst = worst.max(((gp[1] - gm[1]) / (2.0 * eps) - jy[k]).abs() / jscale);
        let gcp = d.cost_grad(&cp);
        let gcm = d.cost_grad(&cm);
        for l in 0..nv {
            let fd = (gcp[l] - gcm[l] + lam[0] * (jxp[l] - jxm[l]) + lam[1] * (jyp[l] - jym[l]))
                / (2.0 * eps);
            worst = worst.max((fd - h[l * nv + k]).abs() / hscale);
        }
        let fd = (d.cost(&cp) - d.cost(&cm)) / (2.0 * eps);
        worst = worst.max((fd - g[k]).abs() / gscale);
    }
    Some(worst)
}
