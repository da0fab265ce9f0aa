//! Two small integrators over nalgebra static vectors.
//!
//! Written here rather than taken from a crate: the guidance loop needs a fixed-step RK4 with a
//! zero-order-hold control, and the planners need Dormand-Prince 5(4) with event location that
//! evaluates the event at exact sub-steps. The ODE crates in reach (ode_solvers, diffsol) either
//! lack event location or bring a sparse-matrix stack this 3- to 6-state problem does not need.
//! Both are allocation-free (static vectors) and deterministic (the same input, the same bits).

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

/// Integrates from `t0` to `t_end` (either direction), stopping at the first event crossing,
/// located to near machine precision by re-stepping exactly from the last node (no
/// interpolation error). `keep_nodes` keeps every accepted node for sampling.
pub fn dopri5<const N: usize>(
    f: &impl Fn(f64, &State<N>) -> State<N>,
    t0: f64,
    y0: State<N>,
    t_end: f64,
    tol: &Tolerances<N>,
    events: &[Event<'_, N>],
    keep_nodes: bool,
) -> Trajectory<N> {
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
        let (y_new, k_new, err) = dopri5_step(f, t, &y, &k1, h);
        let en = error_norm(&err, &y, &y_new, tol);
        if !en.is_finite() {
            if h.abs() < 1e-14 * (1.0 + t.abs()) {
                stop = StopReason::Failed;
                break;
            }
            h *= 0.25;
            continue;
        }
        if en > 1.0 {
            h *= (0.9 * en.powf(-0.2)).max(0.2);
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
                let tau = locate(f, e, t, &y, &k1, h, g_prev[i], g_new);
                if fired.is_none_or(|(_, best)| tau.abs() < best.abs()) {
                    fired = Some((i, tau));
                }
            }
            g_prev[i] = g_new;
        }
        if let Some((i, tau)) = fired {
            let (ye, _, _) = dopri5_step(f, t, &y, &k1, tau);
            nodes.push((t + tau, ye));
            stop = StopReason::Event(i);
            return Trajectory { nodes, stop, steps };
        }
        t += h;
        y = y_new;
        k1 = k_new;
        if keep_nodes {
            nodes.push((t, y));
        }
        h *= (0.9 * en.max(1e-10).powf(-0.2)).min(5.0);
        if h.abs() > tol.max_step {
            h = tol.max_step * dir;
        }
    }
    if !keep_nodes || nodes.len() == 1 || nodes.last().map(|n| n.0) != Some(t) {
        nodes.push((t, y));
    }
    Trajectory { nodes, stop, steps }
}

/// The root of the event inside a step, by the Illinois variant of regula falsi on exact
/// sub-steps of length `tau` from the step's start.
#[allow(clippy::too_many_arguments)]
fn locate<const N: usize>(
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
        let (ys, _, _) = dopri5_step(f, t, y, k1, tau);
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
    dopri5_step(f, t0, &y0, &k1, t - t0).0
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

    #[test]
    fn dopri5_meets_tolerance_both_directions() {
        let tol = Tolerances::uniform(1e-11, 1e-13, 1.0);
        let tr = dopri5(
            &oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            10.0,
            &tol,
            &[],
            true,
        );
        let (t, y) = tr.last();
        assert_eq!(tr.stop, StopReason::End);
        assert_eq!(t, 10.0);
        assert!((y - Vector2::new(10f64.cos(), -10f64.sin())).norm() < 1e-9);
        let back = dopri5(&oscillator, 10.0, y, 0.0, &tol, &[], false);
        assert!((back.last().1 - Vector2::new(1.0, 0.0)).norm() < 2e-9);
        // Sampling between nodes is exact to the step's local error.
        let s = sample_at(&oscillator, &tr, 3.3);
        assert!((s - Vector2::new(3.3f64.cos(), -3.3f64.sin())).norm() < 1e-9);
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
        let tol = Tolerances::uniform(1e-10, 1e-12, 0.7);
        // x = cos t crosses 0.5 downwards at t = pi/3.
        let g = |_t: f64, y: &Vector2<f64>, _d: &Vector2<f64>| y.x - 0.5;
        let ev = [Event {
            g: &g,
            direction: -1.0,
        }];
        let tr = dopri5(
            &oscillator,
            0.0,
            Vector2::new(1.0, 0.0),
            10.0,
            &tol,
            &ev,
            false,
        );
        assert_eq!(tr.stop, StopReason::Event(0));
        assert!((tr.last().0 - std::f64::consts::FRAC_PI_3).abs() < 1e-10);
    }
}
