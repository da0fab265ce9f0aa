//! Small integrators over nalgebra static vectors.
//!
//! Written here rather than taken from a crate: the guidance loop needs a fixed-step RK4 with a
//! zero-order-hold control, and the planners need adaptive Dormand-Prince pairs (5(4), and
//! 8(5,3) for the flight check's tight tolerance) with event location that evaluates the event
//! at exact sub-steps. The ODE crates in reach (ode_solvers, diffsol) either lack event location
//! or bring a sparse-matrix stack this 3- to 6-state problem does not need. All are
//! allocation-free in their steps (static vectors) and deterministic (the same input, the same
//! bits).

use nalgebra::SVector;
use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

thread_local! {
    static DEADLINE: Cell<Option<Instant>> = const { Cell::new(None) };
    static CANCELLED: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// Runs `f` with a deadline on this thread: an integration still running past it stops as
/// failed, so a solve whose caller has given up ends within a few steps instead of running to
/// the end.
pub fn with_deadline<T>(deadline: Option<Instant>, f: impl FnOnce() -> T) -> T {
    let before = DEADLINE.with(|d| d.replace(deadline));
    let out = f();
    DEADLINE.with(|d| d.set(before));
    out
}

/// `with_deadline`, and stopped as well once `cancelled` is set (from another thread: the
/// caller went away).
pub fn with_stop<T>(
    deadline: Option<Instant>,
    cancelled: Arc<AtomicBool>,
    f: impl FnOnce() -> T,
) -> T {
    let before = CANCELLED.with(|c| c.replace(Some(cancelled)));
    let out = with_deadline(deadline, f);
    CANCELLED.with(|c| c.replace(before));
    out
}

/// Whether this thread's work should stop: its deadline passed, or its caller cancelled it.
pub fn past_deadline() -> bool {
    DEADLINE
        .with(|d| d.get())
        .is_some_and(|d| Instant::now() >= d)
        || CANCELLED.with(|c| {
            c.borrow()
                .as_ref()
                .is_some_and(|f| f.load(Ordering::Relaxed))
        })
}

pub type State<const N: usize> = SVector<f64, N>;

/// One classical fourth-order Runge-Kutta step.
pub fn rk4_step<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t: f64,
    y: &State<N>,
    h: f64,
) -> State<N> {
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, &(y + k1 * (0.5 * h)));
    let k3 = f(t + 0.5 * h, &(y + k2 * (0.5 * h)));
    let k4 = f(t + h, &(y + k3 * h));
    y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

// Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner, Solving ODEs I, table 5.2).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Fifth minus fourth order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// One Dormand-Prince step from `(t, y)` with `k1 = f(t, y)`: the fifth-order solution, its
/// derivative there (first stage of the next step) and the embedded error estimate.
pub fn dopri5_step<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t: f64,
    y: &State<N>,
    k1: &State<N>,
    h: f64,
) -> (State<N>, State<N>, State<N>) {
    let k2 = f(t + C2 * h, &(y + k1 * (A21 * h)));
    let k3 = f(t + C3 * h, &(y + (k1 * A31 + k2 * A32) * h));
    let k4 = f(t + C4 * h, &(y + (k1 * A41 + k2 * A42 + k3 * A43) * h));
    let k5 = f(
        t + C5 * h,
        &(y + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h),
    );
    let k6 = f(
        t + h,
        &(y + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
    );
    let y_new = y + (k1 * B1 + k3 * B3 + k4 * B4 + k5 * B5 + k6 * B6) * h;
    let k7 = f(t + h, &y_new);
    let err = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
    (y_new, k7, err)
}

// Dormand-Prince 8(5,3) (Hairer, Norsett, Wanner, Solving ODEs I, section II.10, code DOP853):
// twelve stages, the thirteenth (`f` at the new point) the next step's first; rows of `A853`
// hold each stage's weights on the stages before it. The constants are the published 30 digits
// as printed (the compiler rounds them); the tests check their sums and the order.
#[allow(clippy::excessive_precision)]
const C853: [f64; 12] = [
    0.0,
    0.526001519587677318785587544488e-1,
    0.789002279381515978178381316732e-1,
    0.118350341907227396726757197510,
    0.281649658092772603273242802490,
    0.333333333333333333333333333333,
    0.25,
    0.307692307692307692307692307692,
    0.651282051282051282051282051282,
    0.6,
    0.857142857142857142857142857142,
    1.0,
];
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const A853: [[f64; 11]; 12] = [
    [0.0; 11],
    [5.26001519587677318785587544488e-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.97250569845378994544595329183e-2, 5.91751709536136983633785987549e-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.95875854768068491816892993775e-2, 0.0, 8.87627564304205475450678981324e-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.41365134159266685502369798665e-1, 0.0, -8.84549479328286085344864962717e-1, 9.24834003261792003115737966543e-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.7037037037037037037037037037e-2, 0.0, 0.0, 1.70828608729473871279604482173e-1, 1.25467687566822425016691814123e-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.7109375e-2, 0.0, 0.0, 1.70252211019544039314978060272e-1, 6.02165389804559606850219397283e-2, -1.7578125e-2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.70920001185047927108779319836e-2, 0.0, 0.0, 1.70383925712239993810214054705e-1, 1.07262030446373284651809199168e-1, -1.53194377486244017527936158236e-2, 8.27378916381402288758473766002e-3, 0.0, 0.0, 0.0, 0.0],
    [6.24110958716075717114429577812e-1, 0.0, 0.0, -3.36089262944694129406857109825, -8.68219346841726006818189891453e-1, 2.75920996994467083049415600797e1, 2.01540675504778934086186788979e1, -4.34898841810699588477366255144e1, 0.0, 0.0, 0.0],
    [4.77662536438264365890433908527e-1, 0.0, 0.0, -2.48811461997166764192642586468, -5.90290826836842996371446475743e-1, 2.12300514481811942347288949897e1, 1.52792336328824235832596922938e1, -3.32882109689848629194453265587e1, -2.03312017085086261358222928593e-2, 0.0, 0.0],
    [-9.3714243008598732571704021658e-1, 0.0, 0.0, 5.18637242884406370830023853209, 1.09143734899672957818500254654, -8.14978701074692612513997267357, -1.85200656599969598641566180701e1, 2.27394870993505042818970056734e1, 2.49360555267965238987089396762, -3.0467644718982195003823669022, 0.0],
    [2.27331014751653820792359768449, 0.0, 0.0, -1.05344954667372501984066689879e1, -2.00087205822486249909675718444, -1.79589318631187989172765950534e1, 2.79488845294199600508499808837e1, -2.85899827713502369474065508674, -8.87285693353062954433549289258, 1.23605671757943030647266201528e1, 6.43392746015763530355970484046e-1],
];
// The eighth-order weights.
#[allow(clippy::excessive_precision)]
const B853: [f64; 12] = [
    5.42937341165687622380535766363e-2,
    0.0,
    0.0,
    0.0,
    0.0,
    4.45031289275240888144113950566,
    1.89151789931450038304281599044,
    -5.8012039600105847814672114227,
    3.1116436695781989440891606237e-1,
    -1.52160949662516078556178806805e-1,
    2.01365400804030348374776537501e-1,
    4.47106157277725905176885569043e-2,
];
// The fifth-order error estimate's weights; the third-order one's are `B853` less `BHH1..3` at
// stages 1, 9 and 12.
#[allow(clippy::excessive_precision)]
const E5_853: [f64; 12] = [
    0.1312004499419488073250102996e-1,
    0.0,
    0.0,
    0.0,
    0.0,
    -0.1225156446376204440720569753e1,
    -0.4957589496572501915214079952,
    0.1664377182454986536961530415e1,
    -0.3503288487499736816886487290,
    0.3341791187130174790297318841,
    0.8192320648511571246570742613e-1,
    -0.2235530786388629525884427845e-1,
];
#[allow(clippy::excessive_precision)]
const BHH1: f64 = 0.244094488188976377952755905512;
#[allow(clippy::excessive_precision)]
const BHH2: f64 = 0.733846688281611857341361741547;
#[allow(clippy::excessive_precision)]
const BHH3: f64 = 0.220588235294117647058823529412e-1;

/// One DOP853 step from `(t, y)` with `k1 = f(t, y)`: the eighth-order solution, its derivative
/// there, and the fifth- and third-order error estimates.
pub fn dop853_step<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t: f64,
    y: &State<N>,
    k1: &State<N>,
    h: f64,
) -> (State<N>, State<N>, State<N>, State<N>) {
    let mut k = [State::<N>::zeros(); 12];
    k[0] = *k1;
    for i in 1..12 {
        let mut dy = State::<N>::zeros();
        for (j, kj) in k.iter().enumerate().take(i) {
            if A853[i][j] != 0.0 {
                dy += kj * A853[i][j];
            }
        }
        k[i] = f(t + C853[i] * h, &(y + dy * h));
    }
    let (mut b, mut e5) = (State::<N>::zeros(), State::<N>::zeros());
    for i in [0, 5, 6, 7, 8, 9, 10, 11] {
        b += k[i] * B853[i];
        e5 += k[i] * E5_853[i];
    }
    let e3 = b - k[0] * BHH1 - k[8] * BHH2 - k[11] * BHH3;
    let y_new = y + b * h;
    let k13 = f(t + h, &y_new);
    (y_new, k13, e5 * h, e3 * h)
}

/// An embedded pair the adaptive driver steps with.
pub trait Pair {
    const METHOD: Method;
    /// `-1 / (q + 1)`, `q` the order of the error estimate: the step-size controller's exponent.
    const EXPONENT: f64;
    /// One step: the new state, its derivative (the next step's `k1`) and the error's norm
    /// against `tol` (accept at <= 1).
    fn step<const N: usize>(
        f: &impl Fn(f64, &State<N>) -> State<N>,
        t: f64,
        y: &State<N>,
        k1: &State<N>,
        h: f64,
        tol: &Tolerances<N>,
    ) -> (State<N>, State<N>, f64);
}

/// Which pair flew a trajectory (its nodes are re-stepped with the same one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Dopri5,
    Dop853,
}

pub struct Dopri5;
pub struct Dop853;

impl Pair for Dopri5 {
    const METHOD: Method = Method::Dopri5;
    const EXPONENT: f64 = -0.2;
    fn step<const N: usize>(
        f: &impl Fn(f64, &State<N>) -> State<N>,
        t: f64,
        y: &State<N>,
        k1: &State<N>,
        h: f64,
        tol: &Tolerances<N>,
    ) -> (State<N>, State<N>, f64) {
        let (y_new, k_new, err) = dopri5_step(f, t, y, k1, h);
        let en = error_norm(&err, y, &y_new, tol);
        (y_new, k_new, en)
    }
}

impl Pair for Dop853 {
    const METHOD: Method = Method::Dop853;
    const EXPONENT: f64 = -0.125;
    /// Hairer's combined norm `|e5|^2 / sqrt(|e5|^2 + 0.01 |e3|^2)`: the fifth-order estimate
    /// tempered by the third where the two disagree (large steps).
    fn step<const N: usize>(
        f: &impl Fn(f64, &State<N>) -> State<N>,
        t: f64,
        y: &State<N>,
        k1: &State<N>,
        h: f64,
        tol: &Tolerances<N>,
    ) -> (State<N>, State<N>, f64) {
        let (y_new, k_new, e5, e3) = dop853_step(f, t, y, k1, h);
        let (mut s5, mut s3) = (0.0, 0.0);
        for i in 0..N {
            let scale = tol.atol[i] + tol.rtol * y[i].abs().max(y_new[i].abs());
            s5 += (e5[i] / scale).powi(2);
            s3 += (e3[i] / scale).powi(2);
        }
        let en = if s5 == 0.0 && s3 == 0.0 {
            0.0
        } else {
            s5 / ((s5 + 0.01 * s3) * N as f64).sqrt()
        };
        (y_new, k_new, en)
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Tolerances<const N: usize> {
    pub rtol: f64,
    pub atol: State<N>,
    /// Largest step; also the first step tried.
    pub max_step: f64,
    /// Accepted plus rejected steps before giving up.
    pub max_steps: usize,
}

impl<const N: usize> Tolerances<N> {
    pub fn uniform(rtol: f64, atol: f64, max_step: f64) -> Self {
        Self {
            rtol,
            atol: State::<N>::repeat(atol),
            max_step,
            max_steps: 200_000,
        }
    }
}

/// A scalar event `g(t, y, y')` and the direction of the crossing that counts.
pub struct Event<'a, const N: usize> {
    pub g: &'a dyn Fn(f64, &State<N>, &State<N>) -> f64,
    /// +1: from negative to non-negative; -1: from positive to non-positive.
    pub direction: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// The event with this index fired.
    Event(usize),
    /// `t_end` was reached.
    End,
    /// The step budget ran out or the solution stopped being finite.
    Failed,
}

#[derive(Debug, Clone)]
pub struct Trajectory<const N: usize> {
    /// Accepted nodes, first `(t0, y0)`, last the stop.
    pub nodes: Vec<(f64, State<N>)>,
    pub stop: StopReason,
    pub steps: usize,
    pub method: Method,
}

impl<const N: usize> Trajectory<N> {
    pub fn last(&self) -> (f64, State<N>) {
        *self
            .nodes
            .last()
            .expect("a trajectory has its initial node")
    }
}

fn error_norm<const N: usize>(
    err: &State<N>,
    y0: &State<N>,
    y1: &State<N>,
    tol: &Tolerances<N>,
) -> f64 {
    let mut sum = 0.0;
    for i in 0..N {
        let scale = tol.atol[i] + tol.rtol * y0[i].abs().max(y1[i].abs());
        let e = err[i] / scale;
        sum += e * e;
    }
    (sum / N as f64).sqrt()
}

/// Integrates with Dormand-Prince 5(4) (`adaptive`).
pub fn dopri5<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t0: f64,
    y0: State<N>,
    t_end: f64,
    tol: &Tolerances<N>,
    events: &[Event<'_, N>],
    keep_nodes: bool,
) -> Trajectory<N> {
    adaptive::<Dopri5, N>(f, t0, y0, t_end, tol, events, keep_nodes)
}

/// Integrates with Dormand-Prince 8(5,3) (`adaptive`): at tolerances near 1e-9 and below, about
/// half the right-hand sides of 5(4) for the same error on a smooth problem.
pub fn dop853<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t0: f64,
    y0: State<N>,
    t_end: f64,
    tol: &Tolerances<N>,
    events: &[Event<'_, N>],
    keep_nodes: bool,
) -> Trajectory<N> {
    adaptive::<Dop853, N>(f, t0, y0, t_end, tol, events, keep_nodes)
}

/// Integrates from `t0` to `t_end` (either direction) with the pair `P`, stopping at the first
/// event crossing, located to near machine precision by re-stepping exactly from the last node
/// (no interpolation error). `keep_nodes` keeps every accepted node for sampling.
pub fn adaptive<P: Pair, const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t0: f64,
    y0: State<N>,
    t_end: f64,
    tol: &Tolerances<N>,
    events: &[Event<'_, N>],
    keep_nodes: bool,
) -> Trajectory<N> {
    let method = P::METHOD;
    let dir = if t_end >= t0 { 1.0 } else { -1.0 };
    let mut t = t0;
    let mut y = y0;
    let mut k1 = f(t, &y);
    let mut g_prev: Vec<f64> = events.iter().map(|e| (e.g)(t, &y, &k1)).collect();
    let mut nodes = vec![(t, y)];
    let mut h = tol.max_step.min((t_end - t0).abs()) * dir;
    let mut steps = 0;
    let mut stop = StopReason::End;
    while (t_end - t) * dir > 0.0 {
        if steps >= tol.max_steps || (steps % 32 == 0 && past_deadline()) {
            stop = StopReason::Failed;
            break;
        }
        steps += 1;
        if (t + h - t_end) * dir > 0.0 {
            h = t_end - t;
        }
        let (y_new, k_new, en) = P::step(f, t, &y, &k1, h, tol);
        if !en.is_finite() {
            if h.abs() < 1e-14 * (1.0 + t.abs()) {
                stop = StopReason::Failed;
                break;
            }
            h *= 0.25;
            continue;
        }
        if en > 1.0 {
            h *= (0.9 * en.powf(P::EXPONENT)).max(0.2);
            continue;
        }
        // Accepted: look for the first event that crossed in this step.
        let mut fired: Option<(usize, f64)> = None;
        for (i, e) in events.iter().enumerate() {
            let g_new = (e.g)(t + h, &y_new, &k_new);
            let crossed = if e.direction > 0.0 {
                g_prev[i] < 0.0 && g_new >= 0.0
            } else {
                g_prev[i] > 0.0 && g_new <= 0.0
            };
            if crossed {
                let tau = locate::<P, N>(f, e, t, &y, &k1, h, g_prev[i], g_new);
                if fired.is_none_or(|(_, best)| tau.abs() < best.abs()) {
                    fired = Some((i, tau));
                }
            }
            g_prev[i] = g_new;
        }
        if let Some((i, tau)) = fired {
            let ye = restep(method, f, t, &y, &k1, tau);
            nodes.push((t + tau, ye));
            stop = StopReason::Event(i);
            return Trajectory {
                nodes,
                stop,
                steps,
                method,
            };
        }
        t += h;
        y = y_new;
        k1 = k_new;
        if keep_nodes {
            nodes.push((t, y));
        }
        h *= (0.9 * en.max(1e-10).powf(P::EXPONENT)).min(5.0);
        if h.abs() > tol.max_step {
            h = tol.max_step * dir;
        }
    }
    if !keep_nodes || nodes.len() == 1 || nodes.last().map(|n| n.0) != Some(t) {
        nodes.push((t, y));
    }
    Trajectory {
        nodes,
        stop,
        steps,
        method,
    }
}

/// The state one step of `method` from `(t, y)` (`k1 = f(t, y)`) by `h`.
fn restep<const N: usize>(
    method: Method,
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t: f64,
    y: &State<N>,
    k1: &State<N>,
    h: f64,
) -> State<N> {
    match method {
        Method::Dopri5 => dopri5_step(f, t, y, k1, h).0,
        Method::Dop853 => dop853_step(f, t, y, k1, h).0,
    }
}

/// The root of the event inside a step, by the Illinois variant of regula falsi on exact
/// sub-steps of length `tau` from the step's start.
#[allow(clippy::too_many_arguments)]
fn locate<P: Pair, const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    e: &Event<'_, N>,
    t: f64,
    y: &State<N>,
    k1: &State<N>,
    h: f64,
    g0: f64,
    g1: f64,
) -> f64 {
    let g_at = |tau: f64| {
        let ys = restep(P::METHOD, f, t, y, k1, tau);
        (e.g)(t + tau, &ys, &f(t + tau, &ys))
    };
    let (mut a, mut fa, mut b, mut fb) = (0.0, g0, h, g1);
    let mut side = 0;
    for _ in 0..80 {
        if (b - a).abs() <= 1e-15 * (1.0 + t.abs() + h.abs()) {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if !c.is_finite() || (c - a) * (c - b) > 0.0 {
            c = 0.5 * (a + b);
        }
        let fc = g_at(c);
        if fc == 0.0 {
            return c;
        }
        if (fc < 0.0) == (fb < 0.0) {
            b = c;
            fb = fc;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            fa = fc;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        }
    }
    // Return the end on the far side of the crossing so that the event has happened.
    b
}

/// The state at time `t` from nodes of a trajectory: one exact step from the last node at or
/// before `t` (in the direction of integration).
pub fn sample_at<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    traj: &Trajectory<N>,
    t: f64,
) -> State<N> {
    let nodes = &traj.nodes;
    let forward = nodes.len() < 2 || nodes[nodes.len() - 1].0 >= nodes[0].0;
    let idx = if forward {
        nodes.partition_point(|n| n.0 <= t)
    } else {
        nodes.partition_point(|n| n.0 >= t)
    };
    let (t0, y0) = nodes[idx.saturating_sub(1)];
    if t == t0 {
        return y0;
    }
    let k1 = f(t0, &y0);
    restep(traj.method, f, t0, &y0, &k1, t - t0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn oscillator(_t: f64, y: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(y.y, -y.x)
    }

    #[test]
    fn rk4_is_fourth_order() {
        let err = |n: usize| {
            let h = 1.0 / n as f64;
            let mut y = Vector2::new(1.0, 0.0);
            for i in 0..n {
                y = rk4_step(&oscillator, i as f64 * h, &y, h);
            }
            (y - Vector2::new(1f64.cos(), -1f64.sin())).norm()
        };
        let ratio = err(20) / err(40);
        assert!((ratio - 16.0).abs() < 1.0, "ratio {ratio}");
    }

    /// The tableau's consistency: each stage's weights sum to its node (`sum_j a_ij = c_i`, to
    /// the 30-digit constants' rounding), the eighth-order weights to 1, and the error weights
    /// (differences of two consistent weight sets) to 0.
    #[test]
    fn dop853_tableau_is_consistent() {
        for i in 0..12 {
            let row: f64 = A853[i].iter().sum();
            assert!(
                (row - C853[i]).abs() < 1e-14,
                "row {i}: {row} vs {}",
                C853[i]
            );
        }
        assert!((B853.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        assert!(E5_853.iter().sum::<f64>().abs() < 1e-14);
        assert!((BHH1 + BHH2 + BHH3 - 1.0).abs() < 1e-15);
    }

    /// Fixed steps on the oscillator: halving the step divides the error by 2^8 (a wrong
    /// coefficient in the last digits the sums above cannot see would drop the order).
    #[test]
    fn dop853_is_eighth_order() {
        let err = |n: usize| {
            let h = 4.0 / n as f64;
            let mut y = Vector2::new(1.0, 0.0);
            let mut k1 = oscillator(0.0, &y);
            for i in 0..n {
                let (y1, k, _, _) = dop853_step(&oscillator, i as f64 * h, &y, &k1, h);
                (y, k1) = (y1, k);
            }
            (y - Vector2::new(4f64.cos(), -4f64.sin())).norm()
        };
        let (e1, e2) = (err(8), err(16));
        let order = (e1 / e2).log2();
        assert!((order - 8.0).abs() < 0.3, "order {order} ({e1:e}, {e2:e})");
        // Its estimates are of the fifth and third order: both shrink with the step.
        let y = Vector2::new(1.0, 0.0);
        let k1 = oscillator(0.0, &y);
        let (_, _, a5, a3) = dop853_step(&oscillator, 0.0, &y, &k1, 0.5);
        let (_, _, b5, b3) = dop853_step(&oscillator, 0.0, &y, &k1, 0.25);
        assert!(a5.norm() / b5.norm() > 2f64.powi(5), "{a5} {b5}");
        assert!(a3.norm() / b3.norm() > 2f64.powi(3), "{a3} {b3}");
    }

    /// The oscillator flown with the pair `P` over `[0, 10]` to `tol` and back, and sampled
    /// between its nodes (exact to the step's local error); the forward flight's steps.
    fn flies_the_oscillator_both_ways<P: Pair>(tol: &Tolerances<2>) -> usize {
        let start = Vector2::new(1.0, 0.0);
        let tr = adaptive::<P, 2>(&oscillator, 0.0, start, 10.0, tol, &[], true);
        let (t, y) = tr.last();
        assert_eq!((tr.stop, tr.method), (StopReason::End, P::METHOD));
        assert_eq!(t, 10.0);
        assert!((y - Vector2::new(10f64.cos(), -10f64.sin())).norm() < 1e-9);
        let back = adaptive::<P, 2>(&oscillator, 10.0, y, 0.0, tol, &[], false);
        assert!((back.last().1 - start).norm() < 2e-9);
        let s = sample_at(&oscillator, &tr, 3.3);
        assert!((s - Vector2::new(3.3f64.cos(), -3.3f64.sin())).norm() < 1e-9);
        tr.steps
    }

    /// Where the pair `P` places `x = cos t` crossing 0.5 downwards (at `t = pi/3`): its error.
    fn crossing_error<P: Pair>(tol: &Tolerances<2>) -> f64 {
        let g = |_t: f64, y: &Vector2<f64>, _d: &Vector2<f64>| y.x - 0.5;
        let ev = [Event {
            g: &g,
            direction: -1.0,
        }];
        let start = Vector2::new(1.0, 0.0);
        let tr = adaptive::<P, 2>(&oscillator, 0.0, start, 10.0, tol, &ev, false);
        assert_eq!(tr.stop, StopReason::Event(0));
        (tr.last().0 - std::f64::consts::FRAC_PI_3).abs()
    }

    #[test]
    fn dop853_meets_tolerance_both_directions_with_fewer_steps() {
        let tol = Tolerances::uniform(1e-11, 1e-13, 1.0);
        let steps = flies_the_oscillator_both_ways::<Dop853>(&tol);
        // 12 right-hand sides a step against 6: fewer than half the steps to break even.
        let five = flies_the_oscillator_both_ways::<Dopri5>(&tol);
        assert!(2 * steps < five, "{steps} vs {five}");
        assert!(crossing_error::<Dop853>(&tol) < 1e-12);
    }

    #[test]
    fn dopri5_meets_tolerance_both_directions() {
        flies_the_oscillator_both_ways::<Dopri5>(&Tolerances::uniform(1e-11, 1e-13, 1.0));
    }

    #[test]
    fn a_passed_deadline_stops_integration() {
        let tol = Tolerances::uniform(1e-12, 1e-14, 1e-3);
        let past = Some(Instant::now());
        let tr = with_deadline(past, || {
            dopri5(
                &oscillator,
                0.0,
                Vector2::new(1.0, 0.0),
                1e3,
                &tol,
                &[],
                false,
            )
        });
        assert_eq!(tr.stop, StopReason::Failed);
        assert!(tr.steps <= 32);
        // The deadline is gone afterwards.
        let tr = dopri5(
            &oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            1.0,
            &tol,
            &[],
            false,
        );
        assert_eq!(tr.stop, StopReason::End);
    }

    #[test]
    fn event_is_located_precisely() {
        assert!(crossing_error::<Dopri5>(&Tolerances::uniform(1e-10, 1e-12, 0.7)) < 1e-10);
    }
}
