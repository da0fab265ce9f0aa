//! Every extremal of the soft-bound problem (`beta > 0`, with or without `|c| <= 1`) in closed
//! form, by the first integral of notes section 10.
//!
//! With `(mu_x, mu_y) = M (cos theta_c, sin theta_c)` and `D = theta - theta_c`, `H = 0` gives
//! `beta c^2 = M v_u (cos a - cos D)` on unsaturated arcs, `a = |D_f|`,
//! `M = 1 / (v_u cos a - v_d cos theta_c) > 0`. `D` swings like a pendulum between the turning
//! points `a` and `2 pi - a` and the path ends at one of them (`c = 0`). Unfolded onto
//! `[a, 2 pi - a]`, with `dt = R_c dD / (v_u |c|)` and `|c| = lambda sqrt(cos a - cos D)`,
//! `lambda = sqrt(M v_u / beta)`, the time and `integral cos D dt` are incomplete elliptic
//! integrals of the first and second kind, `integral sin D dt` is elementary, and a saturated arc
//! (where `lambda^2 (cos a - cos D) > 1` under the hard bound) is a circle. So the endpoint of
//! any extremal is a closed-form function of two unknowns, `(theta_c, z)` with
//! `z = ln tan(a / 4)` (which keeps `a` down to `e^-700` and below without underflow: the tail of
//! a path that ends almost exactly on its collision course), per branch: the sense of the last
//! leg and the shape (a monotone turn, or an S-turn through the other turning point first).
//!
//! A `Right` branch ends at `D = a` with `D` falling (the last leg turns clockwise); `Left` is its
//! mirror image (`y -> -y`, angles negated), evaluated as such.

use super::elliptic::{complete_ke, legendre_fe};
use crate::frames::RelativeState;
use crate::problem::Params;
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::{PI, SQRT_2, TAU};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Sense {
    /// The last leg turns clockwise (`c <= 0`), ending at `D = +a`.
    Right,
    /// The last leg turns counter-clockwise, ending at `D = -a`.
    Left,
}

impl Sense {
    pub fn sign(self) -> f64 {
        match self {
            Self::Right => -1.0,
            Self::Left => 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Shape {
    /// One leg: `D0 -> D_f`.
    Monotone,
    /// Two legs: to the other turning point first (the control changes sign there), then back.
    STurn,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Branch {
    pub sense: Sense,
    pub shape: Shape,
}

impl Branch {
    pub const ALL: [Branch; 4] = [
        Branch::new(Sense::Right, Shape::Monotone),
        Branch::new(Sense::Left, Shape::Monotone),
        Branch::new(Sense::Right, Shape::STurn),
        Branch::new(Sense::Left, Shape::STurn),
    ];

    pub const fn new(sense: Sense, shape: Shape) -> Self {
        Self { sense, shape }
    }
}

/// The two unknowns of an extremal of a given branch.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Unknowns {
    /// `theta_c = atan2(mu_y, mu_x)`, relative frame.
    pub collision_heading_rad: f64,
    /// `z = ln tan(a / 4)`, `a = |D_f|` in `(0, pi]`.
    pub log_tan_quarter_final_error: f64,
}

impl Unknowns {
    /// `a = |D_f| = 4 atan(e^z)`.
    pub fn final_error_rad(&self) -> f64 {
        4.0 * self.log_tan_quarter_final_error.exp().atan()
    }
}

/// What a candidate extremal does: where it ends (carrier minus UAV, relative frame, should be
/// zero), when, at what cost, and the constants of its control law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Endpoint {
    pub miss_m: Vector2<f64>,
    pub time_s: f64,
    pub cost: f64,
    /// Duration of the first leg (the whole path for a monotone turn).
    pub first_leg_s: f64,
    pub costate_magnitude_spm: f64,
    pub hard_bound_active: bool,
    /// The Hamiltonian's constant value: zero for a free capture time; for a capture time held
    /// at `T` it is `dJ*/dT` (`timed`).
    pub hamiltonian: f64,
    /// Full oscillations between the turning points after the branch's own legs (`timed`: a
    /// later capture), each two traverses of `swing_s`.
    pub oscillations: u32,
    /// One traverse between the turning points, `a -> 2 pi - a`.
    pub swing_s: f64,
}

/// The pendulum of one `(a, lambda)`: its turning points, saturation, and the elliptic
/// integrals `Q(D) = integral_a^D (1, cos D, sin D, beta c^2) dt` along the unfolded leg.
/// What depends on `a` alone (the turning points, `G(pi)`) is kept apart from what `M` sets (the
/// rate, the saturation): a held capture time searches `M` at a fixed `a` (`with_costate`).
#[derive(Clone, Copy)]
struct Pendulum {
    /// `a`, `sin(a/2)`, `cos(a/2)`, `ln sin(a/2)`, `cos a`.
    a: f64,
    sa: f64,
    ca: f64,
    ln_sa: f64,
    cos_a: f64,
    lambda: f64,
    /// `R_c / v_u`, seconds per radian at `|c| = 1`.
    s_per_rad: f64,
    m_vu: f64,
    beta: f64,
    hard_bound: bool,
    /// Start of the saturated arc (`pi` when the bound is never reached).
    d_sat: f64,
    /// `G(pi)`, the kernel's integrals over the half swing (see `leg_integrals`).
    full: [f64; 3],
    /// `G(d_sat)`: every leg that saturates, and the half swing, reach it.
    at_sat: [f64; 3],
    /// The point `d_sat` (its gap, and the sine and cosine of `d_sat / 2`).
    sat: Point,
}

/// A heading error `D` on the half swing `[a, pi]`, with the sine and cosine of `D / 2` and
/// `cos a - cos D`: computed once for all of a leg's integrals.
#[derive(Clone, Copy)]
struct Point {
    d: f64,
    sin_half: f64,
    cos_half: f64,
    gap: f64,
}

/// Below this `sin(a/2)` the integrals take their small-`a` forms, exact to
/// `O(sin^2(a/2) ln sin(a/2))`, below 1e-16 here: the elliptic integrals' logarithmic
/// divergence as `a -> 0` is then carried by `ln sin(a/2)`, computed from `z` without underflow.
const ASYMPTOTIC_SIN_HALF: f64 = 1e-9;

impl Pendulum {
    fn new(z: f64, m_vu: f64, beta: f64, s_per_rad: f64, hard_bound: bool) -> Self {
        let t = z.exp();
        let t2 = t * t;
        let sa = 2.0 * t / (1.0 + t2);
        let ca = (1.0 - t2) / (1.0 + t2);
        let mut pend = Self {
            a: 4.0 * t.atan(),
            sa,
            ca,
            // sin(a/2) = 2 e^z / (1 + e^2z)
            ln_sa: std::f64::consts::LN_2 + z - t2.ln_1p(),
            cos_a: ca * ca - sa * sa,
            lambda: 0.0,
            s_per_rad,
            m_vu: 0.0,
            beta,
            hard_bound,
            d_sat: PI,
            full: [0.0; 3],
            at_sat: [0.0; 3],
            sat: Point {
                d: PI,
                sin_half: 1.0,
                cos_half: 0.0,
                gap: 2.0 * ca * ca,
            },
        };
        pend.full = if sa < ASYMPTOTIC_SIN_HALF {
            pend.small_a(&pend.sat)
        } else {
            // sqrt(2) (K, K - 2E) with modulus cos(a/2), complementary modulus sin(a/2).
            let (k, e) = complete_ke(sa);
            let (g0, g1) = (SQRT_2 * k, SQRT_2 * (k - 2.0 * e));
            [g0, g1, pend.cos_a * g0 - g1]
        };
        pend.with_costate(m_vu)
    }

    /// The same `a` with `M v_u = m_vu`.
    fn with_costate(&self, m_vu: f64) -> Self {
        let lambda = (m_vu / self.beta).sqrt();
        let sat2 = self.sa * self.sa + 0.5 / (lambda * lambda);
        let d_sat = if self.hard_bound && sat2 < 1.0 {
            2.0 * sat2.sqrt().asin()
        } else {
            PI
        };
        let mut pend = Self {
            lambda,
            m_vu,
            d_sat,
            ..*self
        };
        if d_sat < PI {
            // The saturation's point in closed form: `sin^2(d_sat/2) = sat2` and, as
            // `lambda sqrt(cos a - cos D) = 1` there, a gap of `1 / lambda^2`. From `d_sat`
            // itself the gap would cancel in `d_sat - a`, which the rounding of `d_sat`
            // swamps once `lambda` is large (near the feasibility edge `M` grows without
            // bound): at `lambda = 1e10` the gap is 1e-20 and `d_sat` rounds by 1e-16.
            let inv_lambda2 = 1.0 / (lambda * lambda);
            pend.sat = Point {
                d: d_sat,
                sin_half: sat2.sqrt(),
                cos_half: (self.ca * self.ca - 0.5 * inv_lambda2).max(0.0).sqrt(),
                gap: inv_lambda2,
            };
            pend.at_sat = pend.integrals_at(&pend.sat);
        } else {
            pend.sat = self.point(PI);
            pend.at_sat = pend.full;
        }
        pend
    }

    /// The point `d` of the half swing. `cos a - cos D = 2 sin((D - a)/2) sin((D + a)/2)`
    /// without cancellation: the first factor directly (it vanishes at the turning point), the
    /// second from the half angles (`sin(D/2) cos(a/2) + cos(D/2) sin(a/2)`, a sum of
    /// non-negative terms on `[a, pi]`); at `pi`, `1 + cos a = 2 cos^2(a/2)`.
    fn point(&self, d: f64) -> Point {
        if d == PI {
            return Point {
                d,
                sin_half: 1.0,
                cos_half: 0.0,
                gap: 2.0 * self.ca * self.ca,
            };
        }
        let (sin_half, cos_half) = (0.5 * d).sin_cos();
        let gap = 2.0 * (0.5 * (d - self.a)).sin() * (sin_half * self.ca + cos_half * self.sa);
        Point {
            d,
            sin_half,
            cos_half,
            gap: gap.max(0.0),
        }
    }

    /// `G(d)` for `sin(a/2) -> 0`: with `s = sin(D/2)`,
    /// `G0 = sqrt 2 integral ds / (sqrt(1 - s^2) sqrt(s^2 - sin^2(a/2)))
    ///     = sqrt 2 (acosh(s / sin(a/2)) + ln(2 / (1 + cos(d/2))))`,
    /// `G2 = 2 sqrt 2 (1 - cos(d/2))`, `G1 = cos a G0 - G2`.
    fn small_a(&self, pt: &Point) -> [f64; 3] {
        let (d, sh, ch) = (pt.d, pt.sin_half, pt.cos_half);
        let ratio = sh / self.sa;
        let acosh = if ratio.is_finite() && ratio < 1e150 {
            ratio.max(1.0).acosh()
        } else {
            std::f64::consts::LN_2 + sh.ln() - self.ln_sa
        };
        let g0 = SQRT_2 * (acosh + (2.0 / (1.0 + ch)).ln());
        // 1 - cos(d/2) = 2 sin^2(d/4)
        let g2 = 4.0 * SQRT_2 * (0.25 * d).sin().powi(2);
        [g0, self.cos_a * g0 - g2, g2]
    }

    /// `G(d) = integral_a^d (1, cos D, sqrt(cos a - cos D)) dD / sqrt(cos a - cos D)` for `d` in
    /// `[a, pi]`. With `cos(D/2) = cos(a/2) sin(phi)` the first two are
    /// `sqrt 2 (K - F(phi), K - F(phi) - 2 (E - E(phi)))` (modulus `cos(a/2)`); near the turning
    /// point (`phi > pi/4`) they are taken at the complementary amplitude `psi`,
    /// `tan phi tan psi = 1 / sin(a/2)`, where `K - F(phi) = F(psi)` and
    /// `E - E(phi) = E(psi) - cos^2(a/2) sin phi sin psi`, free of cancellation.
    fn integrals_at(&self, pt: &Point) -> [f64; 3] {
        if self.sa < ASYMPTOTIC_SIN_HALF {
            return self.small_a(pt);
        }
        let ca2 = self.ca * self.ca;
        let half = pt.sin_half;
        let sin_phi = (pt.cos_half / self.ca).clamp(0.0, 1.0);
        let cos2_phi = (0.5 * pt.gap / ca2).min(1.0);
        let (g0, g1) = if sin_phi * sin_phi >= 0.5 {
            let sa2 = self.sa * self.sa;
            let den = cos2_phi + sa2 * sin_phi * sin_phi;
            let sin_psi = (cos2_phi / den).sqrt();
            let (f, e) = legendre_fe(sin_psi, sa2 * sin_phi * sin_phi / den, sa2 / den, ca2);
            (
                SQRT_2 * f,
                SQRT_2 * (f - 2.0 * e + 2.0 * ca2 * sin_phi * sin_psi),
            )
        } else {
            let (f, e) = legendre_fe(sin_phi, cos2_phi, half * half, ca2);
            (
                self.full[0] - SQRT_2 * f,
                self.full[1] - SQRT_2 * (f - 2.0 * e),
            )
        };
        [g0, g1, self.cos_a * g0 - g1]
    }

    /// `Q(D)` for `D` in `[a, pi]`: `[t, integral cos D dt, integral sin D dt, beta integral c^2]`.
    fn leg_integrals(&self, d: f64) -> [f64; 4] {
        self.leg_integrals_with(d, |pt| self.integrals_at(pt))
    }

    /// `leg_integrals` with `G(d)` below the saturation given by `unsaturated` (a held capture
    /// time's search in `M` computes it once).
    fn leg_integrals_with(&self, d: f64, unsaturated: impl FnOnce(&Point) -> [f64; 3]) -> [f64; 4] {
        let u = d.min(self.d_sat);
        let (gap, [g0, g1, g2]) = if u == self.d_sat {
            (self.sat.gap, self.at_sat)
        } else {
            let pt = self.point(u);
            (pt.gap, unsaturated(&pt))
        };
        let scale = self.s_per_rad / self.lambda;
        let mut q = [
            scale * g0,
            scale * g1,
            scale * 2.0 * gap.sqrt(),
            self.m_vu * scale * g2,
        ];
        if d > self.d_sat {
            // The saturated arc from d_sat to d, flown at |c| = 1.
            let (s1, c1) = d.sin_cos();
            // sin and cos of d_sat from its half angle's.
            let (sh, ch) = (self.sat.sin_half, self.sat.cos_half);
            let (s0, c0) = (2.0 * sh * ch, (ch - sh) * (ch + sh));
            let dt = self.s_per_rad * (d - self.d_sat);
            q[0] += dt;
            q[1] += self.s_per_rad * (s1 - s0);
            q[2] += self.s_per_rad * (c0 - c1);
            q[3] += self.beta * dt;
        }
        q
    }

    /// `Q(D)` anywhere on `[a, 2 pi - a]`, by the symmetry `D -> 2 pi - D`.
    fn cumulative(&self, d: f64, q_pi: &[f64; 4]) -> [f64; 4] {
        self.cumulative_with(d, q_pi, |pt| self.integrals_at(pt))
    }

    fn cumulative_with(
        &self,
        d: f64,
        q_pi: &[f64; 4],
        unsaturated: impl FnOnce(&Point) -> [f64; 3],
    ) -> [f64; 4] {
        if d <= PI {
            self.leg_integrals_with(d, unsaturated)
        } else {
            let m = self.leg_integrals_with(TAU - d, unsaturated);
            [
                2.0 * q_pi[0] - m[0],
                2.0 * q_pi[1] - m[1],
                m[2],
                2.0 * q_pi[3] - m[3],
            ]
        }
    }
}

/// `cos a` from `z = ln tan(a / 4)`.
fn cos_of_final_error(z: f64) -> f64 {
    let t = z.exp();
    let sa = 2.0 * t / (1.0 + t * t);
    1.0 - 2.0 * sa * sa
}

/// The endpoint of the extremal `(branch, u)` from `s`; `None` when it does not exist (`M <= 0`,
/// or the initial heading outside the motion's range `cos D0 <= cos a`).
pub fn endpoint(p: &Params, s: &RelativeState, branch: Branch, u: &Unknowns) -> Option<Endpoint> {
    let d0 = initial_error_rad(s, branch, u.collision_heading_rad);
    endpoint_at(p, s, branch, d0, u.log_tan_quarter_final_error)
}

/// `endpoint` with the initial heading error `D0` (mirrored for Left, in `[0, 2 pi)`) given
/// directly: near the end of a long tail `D0` is far below the rounding of `theta_c`.
fn endpoint_at(p: &Params, s: &RelativeState, branch: Branch, d0: f64, z: f64) -> Option<Endpoint> {
    let m = -branch.sense.sign(); // +1 for Right, -1 for Left
    let (sin_c, cos_c) = (m * s.heading_rad - d0).sin_cos();
    let family = Family::new(p, cos_c, z)?;
    if !family.admits(d0) {
        return None;
    }
    let q0 = family.pend.cumulative(d0, &family.q_pi);
    Some(family.finish(p, s, branch, (sin_c, cos_c), d0, &q0))
}

/// A capture time held at `capture_time_s` (a later capture than the free optimum's, `timed`),
/// and the full oscillations between the turning points the path makes after its branch's legs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timed {
    pub capture_time_s: f64,
    pub oscillations: u32,
}

/// The endpoint of the extremal of `branch` from `D0` that reaches its end at exactly
/// `timed.capture_time_s`: `M` is no longer `1 / closing` (`H = 0`) but whatever makes the time
/// come out. The time falls strictly as `M` grows (the turn rate `lambda sqrt(cos a - cos D)`
/// grows pointwise): without the hard bound it is `propto 1 / sqrt(M)`, so `M` is closed form;
/// under it the saturated arcs do not scale and `M` is a 1D root, bracketed, in `ln M`. `None`
/// where no `M` gives the time (under the hard bound a full-rate turn through the path's turns
/// already takes longer).
pub fn endpoint_timed_at(
    p: &Params,
    s: &RelativeState,
    branch: Branch,
    d0: f64,
    z: f64,
    timed: Timed,
) -> Option<Endpoint> {
    let m = -branch.sense.sign();
    let sin_cos_c = (m * s.heading_rad - d0).sin_cos();
    let target = timed.capture_time_s;
    // Any M to start: the soft-bound time scales as 1 / sqrt(M).
    let m1 = 1.0 / p.uav_speed_mps;
    let base = Family::with_costate(p, z, m1, timed.oscillations)?;
    if !base.admits(d0) {
        return None;
    }
    // What depends on `a` alone is computed once: `G(pi)` (in `base`) and `G(D0)` below the
    // saturation; each further `M` costs at most `G(d_sat)`, and nothing without the hard bound
    // (the first is `base` itself).
    let unsaturated = std::cell::OnceCell::new();
    let on = |family: &Family| {
        let q0 = family.pend.cumulative_with(d0, &family.q_pi, |pt| {
            *unsaturated.get_or_init(|| base.pend.integrals_at(pt))
        });
        family.finish(p, s, branch, sin_cos_c, d0, &q0)
    };
    let at = |costate: f64| base.at_costate(p, costate).map(|f| (on(&f), f.pend.d_sat));
    let e1 = on(&base);
    let soft = m1 * (e1.time_s / target).powi(2);
    let (mut e, mut d_sat) = at(soft)?;
    if !p.hard_bound || (e.time_s - target).abs() <= 1e-15 * target {
        return Some(e);
    }
    // Under the hard bound: the time at M -> infinity is a full-rate turn through every turn.
    let pend_a = 4.0 * z.exp().atan();
    let turns_rad = match branch.shape {
        Shape::Monotone => d0 - pend_a,
        Shape::STurn => (TAU - pend_a - d0) + (TAU - 2.0 * pend_a),
    } + 2.0 * timed.oscillations as f64 * (TAU - 2.0 * pend_a);
    let s_per_rad = p.turn_radius_m / p.uav_speed_mps;
    if s_per_rad * turns_rad >= target * (1.0 - 1e-12) {
        return None;
    }
    // Newton on F(u) = ln t(e^u) - ln T, u = ln M. With lambda ~ sqrt(M), the unsaturated arcs'
    // time scales as 1 / lambda and the saturated arcs' ends move where the rate is continuous
    // (|c| = 1 on both sides), so F'(u) = -(unsaturated share of t) / 2, in [-1/2, 0): F falls,
    // and Newton is kept inside the bracket its iterates build (bisection where a step leaves it).
    let saturated_rad = |d_sat: f64| {
        if d_sat >= PI {
            return 0.0;
        }
        let arc = TAU - 2.0 * d_sat;
        let first = match branch.shape {
            Shape::Monotone => (d0.min(TAU - d_sat) - d_sat).max(0.0),
            Shape::STurn => (TAU - d_sat - d0.max(d_sat)).max(0.0) + arc,
        };
        first + 2.0 * timed.oscillations as f64 * arc
    };
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut u = soft.ln();
    for _ in 0..60 {
        let f = (e.time_s / target).ln();
        if f.abs() <= 1e-15 {
            break;
        }
        // A longer time than T wants a larger M.
        if f > 0.0 {
            lo = u;
        } else {
            hi = u;
        }
        let unsaturated = 1.0 - s_per_rad * saturated_rad(d_sat) / e.time_s;
        let slope = -0.5 * unsaturated.max(1e-12);
        let mut next = u - f / slope;
        if !(next > lo && next < hi) {
            // A step past the bracket's far end is bisected; a one-sided bracket is only left
            // by a NaN (the step always moves towards the root), which ends the search.
            if !(lo.is_finite() && hi.is_finite()) {
                return None;
            }
            next = 0.5 * (lo + hi);
        }
        if (next - u).abs() <= 1e-16 * u.abs().max(1.0) {
            break;
        }
        u = next;
        (e, d_sat) = at(u.exp())?;
    }
    ((e.time_s / target).ln().abs() <= 1e-13).then_some(e)
}

/// The extremals of one `(a, M)`: the pendulum and its half-swing integrals, shared by the four
/// branches (the mirror image keeps `cos theta_c`, hence `M`).
struct Family {
    pend: Pendulum,
    q_pi: [f64; 4],
    costate: f64,
    /// Full oscillations after the branch's legs (`Timed`; 0 for a free capture time).
    oscillations: u32,
}

impl Family {
    /// `None` when `M <= 0` (the UAV does not close on the carrier along this collision heading).
    fn new(p: &Params, cos_c: f64, z: f64) -> Option<Self> {
        if !(z <= 0.0 && cos_c.is_finite()) {
            return None;
        }
        let closing = p.uav_speed_mps * cos_of_final_error(z) - p.carrier_speed_mps * cos_c;
        if closing.is_nan() || closing <= 0.0 {
            return None;
        }
        Self::with_costate(p, z, 1.0 / closing, 0)
    }

    /// The family of a given `M > 0` (a capture time held fixed: `H = 1 - M closing` is then
    /// whatever it must be), with `oscillations` after the branch's legs.
    fn with_costate(p: &Params, z: f64, costate: f64, oscillations: u32) -> Option<Self> {
        if !(z <= 0.0 && costate > 0.0 && costate.is_finite()) {
            return None;
        }
        let vu = p.uav_speed_mps;
        let pend = Pendulum::new(
            z,
            costate * vu,
            p.control_weight,
            p.turn_radius_m / vu,
            p.hard_bound,
        );
        let q_pi = pend.leg_integrals(PI);
        Some(Self {
            pend,
            q_pi,
            costate,
            oscillations,
        })
    }

    /// The family of the same `a` and oscillations with `M = costate`.
    fn at_costate(&self, p: &Params, costate: f64) -> Option<Self> {
        if !(costate > 0.0 && costate.is_finite()) {
            return None;
        }
        let pend = self.pend.with_costate(costate * p.uav_speed_mps);
        Some(Self {
            pend,
            q_pi: pend.leg_integrals(PI),
            costate,
            oscillations: self.oscillations,
        })
    }

    /// The initial heading error lies in the motion's range.
    fn admits(&self, d0: f64) -> bool {
        d0 >= self.pend.a && d0 <= TAU - self.pend.a
    }

    /// The endpoint of `branch` from `D0` (mirrored for Left), `(sin, cos)` of `theta_c` in the
    /// mirrored frame, `q0 = Q(D0)`.
    fn finish(
        &self,
        p: &Params,
        s: &RelativeState,
        branch: Branch,
        (sin_c, cos_c): (f64, f64),
        d0: f64,
        q0: &[f64; 4],
    ) -> Endpoint {
        let oscillations = self.oscillations;
        let m = -branch.sense.sign();
        let y0 = m * s.y_m;
        let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
        let q_pi = &self.q_pi;
        // Q(2 pi - a): the whole swing between the turning points (its sin integral is zero).
        let swing = [2.0 * q_pi[0], 2.0 * q_pi[1], 0.0, 2.0 * q_pi[3]];
        let (q, first_leg_s) = match branch.shape {
            Shape::Monotone => (*q0, q0[0]),
            Shape::STurn => (
                [
                    2.0 * swing[0] - q0[0],
                    2.0 * swing[1] - q0[1],
                    -q0[2],
                    2.0 * swing[3] - q0[3],
                ],
                swing[0] - q0[0],
            ),
        };
        // Each full oscillation after the branch's legs: two swings (and no sin integral).
        let n = 2.0 * oscillations as f64;
        let [time, int_cos, int_sin, control_cost] = [
            q[0] + n * swing[0],
            q[1] + n * swing[1],
            q[2],
            q[3] + n * swing[3],
        ];
        // theta = theta_c + D: cos theta = cos_c cos D - sin_c sin D, sin theta = sin_c cos D + cos_c sin D.
        let x = s.x_m + vd * time - vu * (cos_c * int_cos - sin_c * int_sin);
        let y = y0 - vu * (sin_c * int_cos + cos_c * int_sin);
        // The saturated arc is [d_sat, 2 pi - d_sat]: the swing crosses it, a monotone leg from d0.
        let d_sat = self.pend.d_sat;
        let touches_bound =
            d_sat < PI && (branch.shape == Shape::STurn || oscillations > 0 || d0 > d_sat);
        let closing = vu * self.pend.cos_a - vd * cos_c;
        Endpoint {
            miss_m: Vector2::new(x, m * y),
            time_s: time,
            cost: time + control_cost,
            first_leg_s,
            costate_magnitude_spm: self.costate,
            hard_bound_active: touches_bound,
            hamiltonian: 1.0 - self.costate * closing,
            oscillations,
            swing_s: swing[0],
        }
    }
}

/// The endpoints of the four branches (in `Branch::ALL`'s order) at the point
/// `unknowns_from_relative(s, _, collision_heading_rad, zeta)` of each: the same `(theta_c, a)`
/// for all four (`a_max` is symmetric under the mirror), so they share one pendulum and one leg
/// integral, and the completeness grid costs one endpoint evaluation a point instead of four.
pub fn grid_endpoints(
    p: &Params,
    s: &RelativeState,
    collision_heading_rad: f64,
    zeta: f64,
) -> [Option<Endpoint>; 4] {
    let none = [None; 4];
    let d0_right = (s.heading_rad - collision_heading_rad).rem_euclid(TAU);
    let d0_left = (collision_heading_rad - s.heading_rad).rem_euclid(TAU);
    let z = unknowns_from_relative(s, Branch::ALL[0], collision_heading_rad, zeta)
        .log_tan_quarter_final_error;
    let (sin_c, cos_c) = collision_heading_rad.sin_cos();
    let Some(family) = Family::new(p, cos_c, z) else {
        return none;
    };
    if !family.admits(d0_right) {
        return none;
    }
    // Q(D0) on the near half of the swing, and its mirror Q(2 pi - D0) on the far half.
    let near = family.pend.leg_integrals(d0_right.min(TAU - d0_right));
    let q = &family.q_pi;
    let far = [
        2.0 * q[0] - near[0],
        2.0 * q[1] - near[1],
        near[2],
        2.0 * q[3] - near[3],
    ];
    let (q_right, q_left) = if d0_right <= PI {
        (near, far)
    } else {
        (far, near)
    };
    // theta_c in each sense's mirrored frame: the collision heading, and its mirror image.
    Branch::ALL.map(|b| {
        let (d0, q0, sin_cos_c) = match b.sense {
            Sense::Right => (d0_right, &q_right, (sin_c, cos_c)),
            Sense::Left => (d0_left, &q_left, (-sin_c, cos_c)),
        };
        Some(family.finish(p, s, b, sin_cos_c, d0, q0))
    })
}

/// `m x = b` for a 2 x 2 `m` by its explicit inverse (a tenth of the cost of an LU here, and
/// as accurate for two unknowns); `None` where `m` is singular.
pub(super) fn solve2(m: &Matrix2<f64>, b: &Vector2<f64>) -> Option<Vector2<f64>> {
    let det = m.m11 * m.m22 - m.m12 * m.m21;
    (det != 0.0).then(|| {
        Vector2::new(
            (m.m22 * b.x - m.m12 * b.y) / det,
            (m.m11 * b.y - m.m21 * b.x) / det,
        )
    })
}

/// Newton's tolerance on the miss, relative to the initial range: far below what the flight
/// check can resolve (1e-9), and reached in one or two steps from 1e-6 (the Jacobian is good to
/// ~1e-7).
pub const NEWTON_TOL: f64 = 1e-13;
/// Where rounding keeps Newton above `NEWTON_TOL` (deep in a tail, or near `zeta = 0`, the
/// endpoint's own evaluation is noisy at 1e-13..1e-11 of the range), a point is still a root
/// when the full Newton step is at rounding of the unknowns and its miss is under this plus
/// `NEWTON_FLOOR_TOL_PER_ZETA` for each unit of the tail's depth: the tail's stretch on the
/// collision course grows with it and cancels in the miss (seen: 1e-13..8e-12 at `zeta` -100 to
/// -250, 8.9e-11 at -598, domain seed 66982), up to 1e-9 (from `zeta = -1000` on), what the flight
/// check resolves; the check confirms every answer anyway.
const NEWTON_FLOOR_TOL: f64 = 1e-11;
const NEWTON_FLOOR_TOL_PER_ZETA: f64 = 1e-12;
/// The full Newton step, relative to the unknowns, under which a miss is rounding.
const ROUNDING_STEP: f64 = 1e-9;
/// Where Newton starts, which sets how far it may go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// A seed of the completeness search: up to 60 iterations, and steps into a tail that grow
    /// with its depth. A tail tens of thousands of units of `z` deep (speeds nearly equal, or a
    /// faster carrier) is then walked in tens of steps (10,000 domain cases: 40 iterations with
    /// steps of 2 left 6 optima unfound that these find).
    Seed,
    /// A carried extremal (the optimal-feedback law), one guidance period away: up to 40
    /// iterations of at most 2 units of `z`. Farther, the start has lost its extremal, and
    /// longer steps or more iterations only let it wander to another one (seen: a loop 4 s
    /// longer, and a tail that jumped to an S-turn of twice the cost, both accepted because
    /// their constants lay within the follow limits of the carried one).
    Carried,
    /// A continuation step (`timed`): the extremal of a nearby held capture time, moved along
    /// the secant of the last two. Up to `CONTINUATION_ITERATIONS` iterations (measured: steps
    /// that succeed take 6 to 10 from such a start); a step that needs more is too long, and
    /// halving it is cheaper than iterating on.
    Continuation,
}

/// Iterations of a continuation step (`Start::Continuation`).
pub const CONTINUATION_ITERATIONS: usize = 12;

impl Start {
    fn iterations(self) -> usize {
        match self {
            Self::Seed => 60,
            Self::Carried => 40,
            Self::Continuation => CONTINUATION_ITERATIONS,
        }
    }
}

/// Step halvings before a step is given up (then a fresh Jacobian, then the start): a step cut to
/// 1/256 of Newton's is a start outside its root's basin, and the grid's other starts are cheaper
/// than the next 22 halvings were (30 halvings cost 3x the search time and found no more
/// extremals over 10,000 domain cases).
const BACKTRACKS: usize = 8;

/// A run far from any root (miss above `STALL_MISS` of the range) whose last
/// `STALL_ITERATIONS` iterations took no full step and together lowered the miss by less than
/// 1% is sliding along a valley with no root in it (`zeta` falling by a fraction of a unit a
/// step at a constant miss): it is given up then rather than after all its iterations. Not
/// while it dives into a tail (`zeta` now below `1.5 zeta - 0.5` of then, more than half as deep
/// again: a long chase's root lies hundreds of units deep, reached at a slowly falling miss),
/// nor within `STALL_ITERATIONS` of a full step (the count starts again), nor below
/// `STALL_MISS`.
const STALL_ITERATIONS: usize = 8;
const STALL_MISS: f64 = 1e-6;

/// A run that stalls, or whose line search fails, this near a root (miss relative to the range)
/// walks its valley's floor once (`valley_walk`).
const VALLEY_MISS: f64 = 1e-3;
/// Secant steps along a valley's floor, and Gauss-Newton steps to the floor at each.
const VALLEY_STEPS: usize = 16;
const FLOOR_STEPS: usize = 5;

/// `ln tan(a_max / 4)`, `a_max = min(D0, 2 pi - D0)` the largest final error from `D0`: the
/// reference of `zeta = z - ln tan(a_max / 4)`.
pub fn log_tan_quarter_max(d0: f64) -> f64 {
    (0.25 * d0.min(TAU - d0).max(1e-300)).tan().ln()
}

/// Its slope in `D0` on `D0`'s side of `pi`: `+-1 / (2 sin(a_max / 2))`.
pub fn log_tan_quarter_max_slope(d0: f64) -> f64 {
    let slope = 0.5 / (0.5 * d0.min(TAU - d0)).sin();
    if d0 < PI {
        slope
    } else {
        -slope
    }
}

/// Where the miss's two components are nearly parallel, it lies in a narrow curved valley:
/// Newton's steps along it leave its floor and are cut to nothing by the line search (domain
/// seed 20640, a faster carrier under the hard bound: the valley to its optimum is 0.3 rad long
/// in `D0` and its floor 0.01 wide in `zeta`). This walks the floor instead: at each `D0` the
/// `z` of the least miss (Gauss-Newton in `z`), and a secant in `D0` on what is left of the miss
/// across the floor, to where Newton can finish (the miss below 1e-9 of the range), or `None`.
/// In `(D0, z)`, not `(D0, zeta)`: `a_max` turns at `D0 = pi`, a kink in `zeta` that such a
/// valley crosses.
fn valley_walk<T>(
    eval: &impl Fn(&Vector2<f64>) -> Option<(Vector2<f64>, T)>,
    x: &Vector2<f64>,
) -> Option<(Vector2<f64>, Vector2<f64>, T)> {
    // (D0, z) -> (D0, zeta); above the largest final error no extremal exists.
    let to_zeta = |d0: f64, z: f64| {
        let zeta = z - log_tan_quarter_max(d0);
        (d0 > 0.0 && d0 < TAU && zeta <= 0.0).then(|| Vector2::new(d0, zeta))
    };
    // The floor at `d0` from `z`: the point, its miss, and the miss across the floor (signed).
    let floor = |d0: f64, mut z: f64| {
        let mut out = None;
        for _ in 0..FLOOR_STEPS {
            let x = to_zeta(d0, z)?;
            let (r, rest) = eval(&x)?;
            let hz = 1e-7 * (1.0 + z.abs());
            let (rz, _) = eval(&to_zeta(d0, z - hz)?)?;
            let jz = (r - rz) / hz;
            let dz = -jz.dot(&r) / jz.norm_squared();
            let across = (jz.x * r.y - jz.y * r.x) / jz.norm();
            out = Some((x, r, rest, across));
            if !dz.is_finite() || dz.abs() <= 1e-12 * (1.0 + z.abs()) {
                break;
            }
            z += dz.clamp(-0.5, 0.5);
        }
        out
    };
    let z0 = x.y + log_tan_quarter_max(x.x);
    let (mut xa, _, _, mut ha) = floor(x.x, z0)?;
    let mut za = xa.y + log_tan_quarter_max(xa.x);
    // The second point 1e-3 rad along D0, towards the middle of (0, 2 pi).
    let d0b = xa.x + if xa.x < PI { 1e-3 } else { -1e-3 };
    let (mut xb, mut rb, mut restb, mut hb) = floor(d0b, za)?;
    for _ in 0..VALLEY_STEPS {
        if rb.amax() <= 1e-9 {
            return Some((xb, rb, restb));
        }
        let zb = xb.y + log_tan_quarter_max(xb.x);
        let slope = (hb - ha) / (xb.x - xa.x);
        let step = (-hb / slope).clamp(-0.25, 0.25);
        if !step.is_finite() {
            return None;
        }
        // The floor's z at the next D0, extrapolated from the last two.
        let z_next = zb + (zb - za) / (xb.x - xa.x) * step;
        let (xc, rc, restc, hc) = floor(xb.x + step, z_next)?;
        (xa, ha, za) = (xb, hb, zb);
        (xb, rb, restb, hb) = (xc, rc, restc, hc);
    }
    (rb.amax() <= 1e-9).then_some((xb, rb, restb))
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Converged {
    pub branch: Branch,
    pub unknowns: Unknowns,
    pub endpoint: Endpoint,
    pub iterations: usize,
}

/// The initial heading error `D0 = theta0 - theta_c` of the branch, mirrored for `Left`, in
/// `[0, 2 pi)`.
pub fn initial_error_rad(s: &RelativeState, branch: Branch, collision_heading_rad: f64) -> f64 {
    (-branch.sense.sign() * (s.heading_rad - collision_heading_rad)).rem_euclid(TAU)
}

/// The net heading change of an extremal: its branch's legs from `D0` (mirrored for Left) to
/// the turning point `a`, and two swings of `2 pi - 2 a` per full oscillation after them.
pub fn net_turn_rad(shape: Shape, oscillations: u32, d0: f64, a: f64) -> f64 {
    let legs = match shape {
        Shape::Monotone => d0 - a,
        Shape::STurn => (TAU - a - d0) + (TAU - 2.0 * a),
    };
    legs + 2.0 * oscillations as f64 * (TAU - 2.0 * a)
}

/// The largest final error `a` the branch allows at `theta_c`: the initial heading error must lie
/// in the motion's range, `a <= min(D0, 2 pi - D0)` (`D0` mirrored for `Left`).
pub fn max_final_error_rad(s: &RelativeState, branch: Branch, collision_heading_rad: f64) -> f64 {
    let d0 = initial_error_rad(s, branch, collision_heading_rad);
    d0.min(TAU - d0)
}

/// `z` for a final error `a` given relative to its largest allowed value:
/// `tan(a / 4) = tan(a_max / 4) e^zeta`, `zeta <= 0`. Newton works in `(theta_c, zeta)`, where
/// every point with `zeta <= 0` satisfies the heading constraint (an optimum that starts at a
/// turning point, `c(0) = 0`, sits at `zeta = 0` instead of on a boundary that moves with
/// `theta_c`).
pub fn unknowns_from_relative(
    s: &RelativeState,
    branch: Branch,
    collision_heading_rad: f64,
    zeta: f64,
) -> Unknowns {
    let d0 = initial_error_rad(s, branch, collision_heading_rad);
    Unknowns {
        collision_heading_rad,
        log_tan_quarter_final_error: zeta.min(0.0) + log_tan_quarter_max(d0),
    }
}

fn relative_of(s: &RelativeState, branch: Branch, u: &Unknowns) -> f64 {
    let d0 = initial_error_rad(s, branch, u.collision_heading_rad);
    (u.log_tan_quarter_final_error - log_tan_quarter_max(d0)).min(0.0)
}

/// Newton's method on the two endpoint equations in `(D0, zeta)` (`D0` the initial heading error
/// on the branch, mirrored for Left; `theta_c = theta0 - D0`): a forward-difference Jacobian with
/// the `D0` step relative to `D0` itself (at the end of a long tail `D0` is tiny and `theta_c`
/// cannot resolve it), kept up to date by Broyden's rank-one updates while full steps succeed
/// (one evaluation an iteration instead of three), a step bound that keeps `D0` inside
/// `(0, 2 pi)`, and backtracking (`M > 0` may not hold across the whole step). A seed outside the
/// heading constraint is first brought inside it.
/// Hand-written: two unknowns on the stack, allocation-free and deterministic (a solver crate
/// would allocate per call and could not keep the bit-identical results the tests rely on).
pub fn newton(
    p: &Params,
    s: &RelativeState,
    branch: Branch,
    seed: Unknowns,
    start: Start,
) -> Option<Converged> {
    newton_until(p, s, branch, seed, start, |_, _| false)
}

/// `newton`, given up at the first iterate `(D0, a)` where `hopeless` holds (the completeness
/// search: where the cost bound proves that no extremal there beats one already found).
pub fn newton_until(
    p: &Params,
    s: &RelativeState,
    branch: Branch,
    seed: Unknowns,
    start: Start,
    hopeless: impl Fn(f64, f64) -> bool,
) -> Option<Converged> {
    let endpoint = |d0: f64, z: f64| endpoint_at(p, s, branch, d0, z);
    newton_with(s, branch, seed, start, endpoint, hopeless)
}

/// `newton` on the extremals whose endpoint `endpoint_at(D0, z)` gives (the free family, or a
/// timed one).
pub fn newton_with(
    s: &RelativeState,
    branch: Branch,
    seed: Unknowns,
    start: Start,
    endpoint_at: impl Fn(f64, f64) -> Option<Endpoint>,
    hopeless: impl Fn(f64, f64) -> bool,
) -> Option<Converged> {
    let m = -branch.sense.sign();
    let scale = 1.0 / s.range_m();
    let z_of = |x: &Vector2<f64>| x.y.min(0.0) + log_tan_quarter_max(x.x);
    let eval = |x: &Vector2<f64>| {
        if !(x.x > 0.0 && x.x < TAU) {
            return None;
        }
        let z = z_of(x);
        endpoint_at(x.x, z).map(|e| {
            let u = Unknowns {
                collision_heading_rad: s.heading_rad - m * x.x,
                log_tan_quarter_final_error: z,
            };
            (e.miss_m * scale, e, u)
        })
    };
    let d0 = initial_error_rad(s, branch, seed.collision_heading_rad);
    let mut x = Vector2::new(d0, relative_of(s, branch, &seed));
    let (mut r, mut e, mut u) = eval(&x)?;
    // The valley's walk, once a run (`valley_walk`).
    let mut walked = false;
    let mut walk = |x: &Vector2<f64>, r: &Vector2<f64>| {
        if walked || r.norm() > VALLEY_MISS {
            return None;
        }
        walked = true;
        valley_walk(&|x: &Vector2<f64>| eval(x).map(|(r, e, u)| (r, (e, u))), x)
    };
    let mut jac: Option<Matrix2<f64>> = None;
    let mut misses = [(f64::INFINITY, 0.0); STALL_ITERATIONS];
    for it in 0..start.iterations() {
        if r.amax() <= NEWTON_TOL {
            return Some(Converged {
                branch,
                unknowns: u,
                endpoint: e,
                iterations: it,
            });
        }
        let miss = r.norm();
        let (miss_then, zeta_then) = misses[it % STALL_ITERATIONS];
        let diving = x.y < 1.5 * zeta_then - 0.5;
        if miss > STALL_MISS && miss > 0.99 * miss_then && !diving {
            match walk(&x, &r) {
                Some(found) => {
                    (x, r, (e, u)) = found;
                    jac = None;
                    misses = [(f64::INFINITY, 0.0); STALL_ITERATIONS];
                    continue;
                }
                None => return None,
            }
        }
        misses[it % STALL_ITERATIONS] = (miss, x.y);
        let room = x.x.min(TAU - x.x);
        let j = match jac {
            Some(j) => j,
            None => {
                // Not below 1e-8: theta_c = theta0 - D0 must move by more than its rounding,
                // or the rotation that D0 also is would vanish from the difference.
                let hd = (1e-7 * room.min(1.0)).max(1e-8);
                let hz = 1e-7 * (1.0 + x.y.abs());
                // Step towards the middle of (0, 2 pi), and inwards in zeta (<= 0).
                let sd = if x.x < PI { hd } else { -hd };
                let (rd, _, _) = eval(&(x + Vector2::new(sd, 0.0)))?;
                let (rz, _, _) = eval(&(x - Vector2::new(0.0, hz)))?;
                Matrix2::from_columns(&[(rd - r) / sd, (r - rz) / hz])
            }
        };
        let step = solve2(&j, &(-r))?;
        // Towards the nearer end of (0, 2 pi) at most half the room left; away from it freely.
        let towards_end = (x.x < PI) == (step.x < 0.0);
        let d_limit = if towards_end { 0.5 * room } else { 0.5 };
        // Into a tail the endpoint is nearly affine in zeta (each unit adds the same stretch on
        // the collision course): from a seed the step may grow with the depth reached; out of
        // a tail, or from a carried extremal, two units at most.
        let zeta_limit = if start == Start::Seed && step.y < 0.0 {
            2f64.max(0.5 * x.y.abs())
        } else {
            2.0
        };
        let bound = (d_limit.max(1e-300) / step.x.abs())
            .min(zeta_limit / step.y.abs())
            .min(1.0);
        let mut f = bound;
        let mut accepted = None;
        for _ in 0..BACKTRACKS {
            let mut cand = x + step * f;
            cand.y = cand.y.min(0.0);
            if let Some((rc, ec, uc)) = eval(&cand) {
                if rc.norm() < r.norm() {
                    accepted = Some((cand, rc, ec, uc));
                    break;
                }
            }
            f *= 0.5;
        }
        let Some((cand, rc, ec, uc)) = accepted else {
            if jac.is_some() {
                // The updated Jacobian led nowhere: try again with a fresh one.
                jac = None;
                continue;
            }
            // No step lowers the miss: at the floor of rounding this is the root.
            let at_rounding = step.x.abs() <= ROUNDING_STEP * x.x.abs()
                && step.y.abs() <= ROUNDING_STEP * (1.0 + x.y.abs());
            let floor = (NEWTON_FLOOR_TOL + NEWTON_FLOOR_TOL_PER_ZETA * x.y.abs()).min(1e-9);
            if bound == 1.0 && at_rounding && r.amax() <= floor {
                return Some(Converged {
                    branch,
                    unknowns: u,
                    endpoint: e,
                    iterations: it,
                });
            }
            match walk(&x, &r) {
                Some(found) => {
                    (x, r, (e, u)) = found;
                    continue;
                }
                None => return None,
            }
        };
        if f == bound {
            misses = [(f64::INFINITY, 0.0); STALL_ITERATIONS];
        }
        let dx = cand - x;
        jac = (f == bound && dx.norm_squared() > 0.0)
            .then(|| j + (rc - r - j * dx) * dx.transpose() / dx.norm_squared());
        (x, r, e, u) = (cand, rc, ec, uc);
        if hopeless(x.x, u.final_error_rad()) {
            return None;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `log_tan_quarter_max_slope` against a central difference of `log_tan_quarter_max` on
    /// each side of `pi`, `h = 1e-6`. The difference's truncation error `h^2 |L'''| / 6` is
    /// largest at `D0 = 1e-3`, where `L ~ ln D0` (`L''' ~ 2 / D0^3`): 3e-7 of the slope's 1000;
    /// its rounding, `~1e-16 |L| / h`, is ~1e-9. Hence 1e-6 relative.
    #[test]
    fn the_references_slope_is_its_derivative_on_each_side_of_pi() {
        let h = 1e-6;
        for d0 in [
            1e-3,
            0.3,
            1.0,
            2.5,
            PI - 1e-3,
            PI + 1e-3,
            4.0,
            5.9,
            TAU - 1e-3,
        ] {
            let fd = (log_tan_quarter_max(d0 + h) - log_tan_quarter_max(d0 - h)) / (2.0 * h);
            let slope = log_tan_quarter_max_slope(d0);
            assert!(
                (fd - slope).abs() <= 1e-6 * slope.abs(),
                "{d0}: {fd} vs {slope}"
            );
        }
    }

    /// The stall rule on the start that made it: a held re-plan of the fleet benchmark (UAV 90
    /// on carrier 7 of `random_fleet(11, 100, 10)`, held from 30.8 s to 41.3 s) whose Newton run
    /// slid along a valley at a constant miss of 92% of the range, `zeta` falling a quarter of
    /// a unit a step, for 43 iterations and 365 evaluations (five such starts were 8 of that
    /// solve's 10 ms). It is now given up after 57 evaluations.
    #[test]
    fn a_start_sliding_along_a_rootless_valley_is_given_up_early() {
        let p = Params {
            uav_speed_mps: 16.87103719403655,
            carrier_speed_mps: 1.5636861616016033,
            turn_radius_m: 110.10544711651484,
            control_weight: 2.781542839933137,
            hard_bound: true,
        };
        let s = RelativeState {
            x_m: -348.88252057901616,
            y_m: 423.6770687066013,
            heading_rad: 2.180470013402809,
        };
        let timed = Timed {
            capture_time_s: 41.30365,
            oscillations: 0,
        };
        let branch = Branch::new(Sense::Right, Shape::Monotone);
        let theta_c = s.heading_rad + branch.sense.sign() * 6.275374;
        assert!((initial_error_rad(&s, branch, theta_c) - 6.275374).abs() < 1e-9);
        let seed = unknowns_from_relative(&s, branch, theta_c, -0.7475);
        let evaluations = std::cell::Cell::new(0);
        let at = |d0: f64, z: f64| {
            evaluations.set(evaluations.get() + 1);
            endpoint_timed_at(&p, &s, branch, d0, z, timed)
        };
        let run = newton_with(&s, branch, seed, Start::Seed, at, |_, _| false);
        assert!(run.is_none());
        assert!(evaluations.get() < 150, "{} evaluations", evaluations.get());
    }

    /// What the stall rule must not stop: a long chase's root hundreds of units deep in a tail,
    /// reached at a miss that falls by a few parts in 10,000 a step (domain case 6119, a
    /// 9.9-hour flight; a rule without the dive exception lost it for an extremal 9% dearer).
    /// The cost is the one the independent reference confirms (`tests/properties.rs` at 10,000
    /// cases).
    #[test]
    fn a_start_diving_deep_into_a_tail_is_not_given_up() {
        let (p, s) = crate::examples::domain_case(6119);
        let plan = crate::optimal::solve_free(&p, &s);
        let cost = plan.solution.expect("an intercept").cost;
        assert!((cost / 3.577202355125952e4 - 1.0).abs() < 1e-9, "{cost}");
    }

    /// The valley's walk on the case that made it (domain seed 20640): from the grid's start
    /// nearest the optimum (`D0` 3.33, `zeta` -0.43), Newton reached the valley at a miss of
    /// 4e-4 of the range and slid along it 0.005 rad a step until the stall rule stopped it;
    /// the walk follows the floor across `D0 = pi` to the root (`D0` 3.0576), whose cost the
    /// independent reference confirms (`tests/properties.rs`, the once-failed seeds).
    #[test]
    fn a_start_in_a_narrow_curved_valley_walks_its_floor_to_the_root() {
        let (p, s) = crate::examples::domain_case(20640);
        let branch = Branch::new(Sense::Right, Shape::Monotone);
        let seed = unknowns_from_relative(&s, branch, 3.4164, -0.433);
        assert!(initial_error_rad(&s, branch, seed.collision_heading_rad) > PI);
        let c = newton_until(&p, &s, branch, seed, Start::Seed, |_, _| false).expect("the root");
        assert!(
            (c.endpoint.cost / 178.11679047110 - 1.0).abs() < 1e-9,
            "{c:?}"
        );
        assert!(initial_error_rad(&s, branch, c.unknowns.collision_heading_rad) < PI);
        assert!(c.endpoint.miss_m.amax() < 1e-9 * s.range_m());
    }

    fn params(beta: f64, hard: bool) -> Params {
        Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: 12.0,
            turn_radius_m: 40.0,
            control_weight: beta,
            hard_bound: hard,
        }
    }

    /// Flies the extremal's control law with the flight check's integrator, for the leg
    /// durations the closed form gives, and returns the relative position and cost at the end:
    /// an independent evaluation of `endpoint`.
    fn fly(p: &Params, s: &RelativeState, b: Branch, u: &Unknowns) -> (Vector2<f64>, f64) {
        use crate::optimal::check;
        let e = endpoint(p, s, b, u).unwrap();
        let law = check::extremal_law(p, s, b, u, &e);
        let (_, flight) = check::fly(p, s, &law, e.cost, true);
        let (z, _) = check::sample(p, &law, &flight, e.time_s).unwrap();
        (Vector2::new(z[0], z[1]), z[3])
    }

    #[test]
    fn closed_form_matches_a_flight_on_every_branch() {
        let s = RelativeState {
            x_m: 300.0,
            y_m: -200.0,
            heading_rad: 2.0,
        };
        for &(beta, hard) in &[(2.0, false), (0.3, true), (5.0, true)] {
            let p = params(beta, hard);
            for b in Branch::ALL {
                for &(tc, z) in &[(0.3, -2.0), (-1.0, -0.4), (1.2, -6.0)] {
                    let u = Unknowns {
                        collision_heading_rad: tc,
                        log_tan_quarter_final_error: z,
                    };
                    let Some(e) = endpoint(&p, &s, b, &u) else {
                        continue;
                    };
                    let (pos, cost) = fly(&p, &s, b, &u);
                    // The flight integrates to rtol 1e-10 but the law is a square root at the
                    // turning points, where it keeps ~4e-9 of the range (measured; 3e-9 at rtol
                    // 1e-13): 1e-8 R0 bounds the flight's error, not the closed form's.
                    let err = (pos - e.miss_m).norm();
                    assert!(
                        err < 1e-8 * s.range_m(),
                        "{b:?} beta {beta} hard {hard} u {u:?}: {err}"
                    );
                    assert!(
                        (cost - e.cost).abs() < 1e-8 * cost,
                        "{b:?} beta {beta} hard {hard} u {u:?}: {cost} vs {}",
                        e.cost
                    );
                }
            }
        }
    }

    #[test]
    fn the_shared_grid_evaluation_is_each_branch_s_own() {
        // Every quadrant of D0 (the near half of the swing on either side of pi), headings
        // whose collision course closes and ones where M <= 0, and both bound variants.
        let s = RelativeState {
            x_m: -150.0,
            y_m: 420.0,
            heading_rad: 2.4,
        };
        let mut compared = 0;
        for &(beta, hard) in &[(2.0, false), (0.3, true)] {
            let p = params(beta, hard);
            for i in 0..24 {
                let tc = s.heading_rad + TAU * (i as f64 + 0.3) / 24.0;
                for zeta in [-0.02, -1.2, -10.0] {
                    let shared = grid_endpoints(&p, &s, tc, zeta);
                    for (b, got) in Branch::ALL.into_iter().zip(shared) {
                        let u = unknowns_from_relative(&s, b, tc, zeta);
                        let own = endpoint(&p, &s, b, &u);
                        match (got, own) {
                            (None, None) => {}
                            (Some(g), Some(o)) => {
                                // The same integrals, summed in another order (the mirror's
                                // far half by symmetry): rounding only.
                                let r0 = s.range_m();
                                assert!((g.miss_m - o.miss_m).norm() < 1e-11 * r0, "{b:?} {tc}");
                                assert!((g.cost - o.cost).abs() < 1e-12 * o.cost, "{b:?} {tc}");
                                assert_eq!(g.hard_bound_active, o.hard_bound_active);
                                compared += 1;
                            }
                            other => panic!("{b:?} {tc} {zeta}: {other:?}"),
                        }
                    }
                }
            }
        }
        // Most of the 576 points exist (M > 0 wherever cos theta_c < v_u cos a / v_d).
        assert!(compared > 300, "{compared}");
    }

    #[test]
    fn mirror_branches_are_mirror_images() {
        let p = params(1.5, false);
        let s = RelativeState {
            x_m: 250.0,
            y_m: 120.0,
            heading_rad: -0.7,
        };
        let ms = RelativeState {
            y_m: -s.y_m,
            heading_rad: -s.heading_rad,
            ..s
        };
        let u = Unknowns {
            collision_heading_rad: 0.4,
            log_tan_quarter_final_error: -3.0,
        };
        let mu = Unknowns {
            collision_heading_rad: -0.4,
            ..u
        };
        for shape in [Shape::Monotone, Shape::STurn] {
            let r = endpoint(&p, &s, Branch::new(Sense::Left, shape), &u);
            let l = endpoint(&p, &ms, Branch::new(Sense::Right, shape), &mu);
            match (r, l) {
                (Some(r), Some(l)) => {
                    assert!((r.miss_m.x - l.miss_m.x).abs() < 1e-9);
                    assert!((r.miss_m.y + l.miss_m.y).abs() < 1e-9);
                    assert!((r.cost - l.cost).abs() < 1e-12);
                }
                (None, None) => {}
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn tiny_final_errors_do_not_underflow() {
        // a = 4 e^-800: the path ends on its collision course; the integrals grow like -z.
        let p = params(1.0, false);
        let s = RelativeState {
            x_m: 500.0,
            y_m: 100.0,
            heading_rad: 1.0,
        };
        let b = Branch::new(Sense::Right, Shape::Monotone);
        let at = |z: f64| {
            endpoint(
                &p,
                &s,
                b,
                &Unknowns {
                    collision_heading_rad: 0.2,
                    log_tan_quarter_final_error: z,
                },
            )
            .unwrap()
        };
        let (e1, e2, e3) = (at(-800.0), at(-801.0), at(-802.0));
        assert!(e1.time_s.is_finite() && e1.time_s > 0.0);
        // Equal steps in z add equal time in the tail.
        let (d1, d2) = (e2.time_s - e1.time_s, e3.time_s - e2.time_s);
        assert!((d1 - d2).abs() < 1e-9 * d1, "{d1} {d2}");
    }

    /// The saturation's point in closed form is the point of `d_sat` where that is well
    /// conditioned (the sines and the gap to a few ulp), and keeps `lambda^2 gap = 1`, the
    /// bound, where it is not: at `lambda = 1e9` the gap from `d_sat` is off by more than 0.1%.
    #[test]
    fn the_saturation_point_is_on_the_bound() {
        for z in [-1.0, -3.0, -6.0] {
            for m_vu in [3.0, 30.0, 1e4, 1e18] {
                let pend = Pendulum::new(z, m_vu, 1.0, 2.0, true);
                assert!(pend.d_sat < PI, "z {z} M v_u {m_vu}");
                let sat = pend.sat;
                assert_eq!(sat.d, pend.d_sat);
                let l2 = pend.lambda * pend.lambda;
                assert!((sat.gap * l2 - 1.0).abs() < 1e-15, "{}", sat.gap * l2);
                let from_d = pend.point(pend.d_sat);
                assert!((sat.sin_half - from_d.sin_half).abs() < 4e-16);
                assert!((sat.cos_half - from_d.cos_half).abs() < 4e-16);
                let off = (from_d.gap * l2 - 1.0).abs();
                if m_vu < 1e3 {
                    assert!(off < 1e-13, "z {z} M v_u {m_vu}: {off}");
                } else if m_vu > 1e17 {
                    assert!(off > 1e-3, "z {z} M v_u {m_vu}: {off}");
                }
            }
        }
    }
}
