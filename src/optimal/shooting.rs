//! The two-point boundary value problem of the exact optimum, by backward shooting.
//!
//! The state-costate system is a saddle: integrated forward, errors grow like
//! `exp(layer ratio)`. Integrated backward from the end, where every condition but the initial
//! state is known in closed form, it is stable. The end is parameterised by
//! `(theta_c, w, t_f)`: `(mu_x, mu_y) = M (cos theta_c, sin theta_c)`, the final heading error
//! `D_f = w S` with the scale `S = exp(-omega t_layer)` from the warm start (so that `w` is of the
//! order of the heading error, whatever the layer ratio), `mu_theta(t_f) = 0`, `x = y = 0`, and
//! `H(t_f) = 0` fixes `M = 1 / (v_u cos D_f - v_d cos theta_c)`. Newton's method on the three
//! initial-state residuals, with a forward-difference Jacobian, solves it; `H` is constant on an
//! extremal, so `H(0)` measures what the integration left.

use crate::frames::RelativeState;
use crate::problem::Params;
use crate::sim::integrators::{dopri5, sample_at, State, StopReason, Tolerances, Trajectory};
use nalgebra::{Matrix3, Vector3, Vector5};

/// `[x, y, D, mu_theta, integral c^2]` with `D = theta - theta_c`: near the end `D` is far below
/// the rounding of `theta`, so the heading is carried relative to `theta_c`.
pub type ExtremalState = Vector5<f64>;

/// The constant `(mu_x, mu_y) = M (cos theta_c, sin theta_c)`, kept in both forms so that the
/// right-hand side needs one `sin_cos` per evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Costate {
    pub mu_x: f64,
    pub mu_y: f64,
    magnitude: f64,
    cos_c: f64,
    sin_c: f64,
}

/// The optimal control from `mu_theta` (saturated under the hard bound).
pub fn control(p: &Params, mu_theta: f64) -> f64 {
    let c = -mu_theta * p.uav_speed_mps / (2.0 * p.control_weight * p.turn_radius_m);
    if p.hard_bound {
        c.clamp(-1.0, 1.0)
    } else {
        c
    }
}

impl Costate {
    pub fn new(magnitude: f64, heading_rad: f64) -> Self {
        let (sin_c, cos_c) = heading_rad.sin_cos();
        Self {
            mu_x: magnitude * cos_c,
            mu_y: magnitude * sin_c,
            magnitude,
            cos_c,
            sin_c,
        }
    }
    pub fn magnitude(&self) -> f64 {
        self.magnitude
    }
    pub fn heading_rad(&self) -> f64 {
        self.sin_c.atan2(self.cos_c)
    }
    /// `(sin theta, cos theta)` for `theta = theta_c + D`.
    fn heading_sin_cos(&self, d: f64) -> (f64, f64, f64) {
        let (sd, cd) = d.sin_cos();
        (
            self.sin_c * cd + self.cos_c * sd,
            self.cos_c * cd - self.sin_c * sd,
            sd,
        )
    }
}

pub fn derivative(p: &Params, mu: &Costate, z: &ExtremalState) -> ExtremalState {
    let c = control(p, z[3]);
    let (sin, cos, sin_d) = mu.heading_sin_cos(z[2]);
    let vu = p.uav_speed_mps;
    Vector5::new(
        p.carrier_speed_mps - vu * cos,
        -vu * sin,
        p.turn_rate_gain_radps() * c,
        // -dH/dtheta = -v_u (mu_x sin theta - mu_y cos theta) = -M v_u sin D
        -vu * mu.magnitude * sin_d,
        c * c,
    )
}

pub fn hamiltonian(p: &Params, mu: &Costate, z: &ExtremalState) -> f64 {
    let c = control(p, z[3]);
    let (sin, cos, _) = mu.heading_sin_cos(z[2]);
    1.0 + p.control_weight * c * c + mu.mu_x * (p.carrier_speed_mps - p.uav_speed_mps * cos)
        - mu.mu_y * p.uav_speed_mps * sin
        + z[3] * p.turn_rate_gain_radps() * c
}

/// The unknowns of the shooting problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unknowns {
    pub heading_rad: f64,
    pub w: f64,
    pub time_s: f64,
}

#[derive(Debug, Clone)]
pub struct Extremal {
    pub unknowns: Unknowns,
    /// `S` of `D_f = w S`.
    pub scale: f64,
    pub costate: Costate,
    /// Backward from `t_f` to 0.
    pub trajectory: Trajectory<5>,
    pub time_s: f64,
    pub cost: f64,
    pub initial: ExtremalState,
}

impl Extremal {
    pub fn state_at(&self, p: &Params, t_s: f64) -> ExtremalState {
        let mu = self.costate;
        sample_at(
            &|_t, z: &State<5>| derivative(p, &mu, z),
            &self.trajectory,
            t_s,
        )
    }
}

fn tolerances(range_m: f64, t_f: f64) -> Tolerances<5> {
    let a = 1e-12 * range_m;
    Tolerances {
        rtol: 1e-11,
        // The heading and costate start at tiny values near the end: relative control only.
        atol: Vector5::new(a, a, 1e-300, 1e-300, 1e-14),
        max_step: (t_f / 8.0).max(1e-9),
        max_steps: 100_000,
    }
}

/// Integrates one candidate extremal backward; `None` if it is not finite.
pub fn integrate(
    p: &Params,
    u: &Unknowns,
    scale: f64,
    range_m: f64,
    keep: bool,
) -> Option<Extremal> {
    if u.time_s.is_nan() || u.time_s <= 0.0 {
        return None;
    }
    let d_f = u.w * scale;
    let m = 1.0 / (p.uav_speed_mps * d_f.cos() - p.carrier_speed_mps * u.heading_rad.cos());
    if !(m.is_finite() && m > 0.0) {
        return None;
    }
    let mu = Costate::new(m, u.heading_rad);
    let end = Vector5::new(0.0, 0.0, d_f, 0.0, 0.0);
    let tr = dopri5(
        &|_t, z: &State<5>| derivative(p, &mu, z),
        u.time_s,
        end,
        0.0,
        &tolerances(range_m, u.time_s),
        &[],
        keep,
    );
    if tr.stop != StopReason::End {
        return None;
    }
    let z0 = tr.last().1;
    if !z0.iter().all(|v| v.is_finite()) {
        return None;
    }
    let integral = -z0[4];
    Some(Extremal {
        unknowns: *u,
        scale,
        costate: mu,
        time_s: u.time_s,
        cost: u.time_s + p.control_weight * integral,
        initial: z0,
        trajectory: tr,
    })
}

fn residual(e: &Extremal, s: &RelativeState, heading0_rad: f64, range_m: f64) -> Vector3<f64> {
    Vector3::new(
        (e.initial[0] - s.x_m) / range_m,
        (e.initial[1] - s.y_m) / range_m,
        e.unknowns.heading_rad + e.initial[2] - heading0_rad,
    )
}

#[derive(Debug, Clone)]
pub struct Solved {
    pub extremal: Extremal,
    pub iterations: usize,
    /// Scaled initial-state residual (positions over `R0`, heading in rad), infinity norm.
    pub boundary_residual: f64,
}

/// Newton on the backward-shooting residual from a warm start, with one forward-difference
/// Jacobian and Broyden's rank-one updates after it (each integration is the whole cost).
/// `heading0_rad` is the unwrapped initial heading that selects the turn. Returns the solution,
/// or the best boundary residual reached (infinite when nothing integrated).
pub fn solve(
    p: &Params,
    s: &RelativeState,
    heading0_rad: f64,
    warm: Unknowns,
    scale: f64,
    tolerance: f64,
) -> Result<Solved, f64> {
    const MAX_ITERATIONS: usize = 30;
    let r0 = s.range_m();
    let to_vec = |u: &Unknowns| Vector3::new(u.heading_rad, u.w, u.time_s);
    let from_vec = |v: &Vector3<f64>| Unknowns {
        heading_rad: v[0],
        w: v[1],
        time_s: v[2],
    };
    let mut u = warm;
    let Some(mut e) = integrate(p, &u, scale, r0, true) else {
        return Err(f64::INFINITY);
    };
    let mut f = residual(&e, s, heading0_rad, r0);
    let mut jac: Option<Matrix3<f64>> = None;
    for it in 0..MAX_ITERATIONS {
        let norm = f.amax();
        if norm <= tolerance {
            return Ok(Solved {
                extremal: e,
                iterations: it,
                boundary_residual: norm,
            });
        }
        let j = match jac {
            Some(j) => j,
            None => {
                // Forward differences: steps near the square root of the integration accuracy.
                let steps = Vector3::new(1e-7, 1e-7 * u.w.abs().max(1e-3), 1e-7 * u.time_s);
                let mut j = Matrix3::zeros();
                for k in 0..3 {
                    let mut v = to_vec(&u);
                    v[k] += steps[k];
                    let Some(ev) = integrate(p, &from_vec(&v), scale, r0, false) else {
                        return Err(f64::INFINITY);
                    };
                    j.set_column(k, &((residual(&ev, s, heading0_rad, r0) - f) / steps[k]));
                }
                j
            }
        };
        let Some(step) = j.lu().solve(&(-f)) else {
            break;
        };
        // Damped: halve the step until the residual falls.
        let mut lambda = 1.0;
        let mut accepted = None;
        for _ in 0..12 {
            let v = from_vec(&(to_vec(&u) + step * lambda));
            if let Some(ev) = integrate(p, &v, scale, r0, true) {
                let fv = residual(&ev, s, heading0_rad, r0);
                if fv.amax() < norm {
                    accepted = Some((v, ev, fv));
                    break;
                }
            }
            lambda *= 0.5;
        }
        let Some((v, ev, fv)) = accepted else {
            if jac.is_some() {
                // A stale Broyden Jacobian: take a fresh one and try again.
                jac = None;
                continue;
            }
            break;
        };
        let dx = to_vec(&v) - to_vec(&u);
        let df = fv - f;
        jac = Some(j + (df - j * dx) * dx.transpose() / dx.norm_squared());
        u = v;
        e = ev;
        f = fv;
    }
    Err(f.amax())
}
