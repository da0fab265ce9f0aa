//! A proven lower bound on the cost of an extremal from its two unknowns alone, which lets the
//! completeness search skip the parts of the grid where no extremal can beat one already found.
//!
//! For any path that meets the carrier at `t`, with `d(t) = (x0 + v_d t, y0)` the UAV's
//! displacement (relative frame), `phi = arg d(t)` and `e = theta - phi`, the projection of the
//! displacement on `d(t)` gives `t = |d(t)| / v_u + integral (1 - cos e) dt` exactly, so
//! `J = |d(t)| / v_u + integral (1 - cos e + k e'^2) dt` with `k = beta R_c^2 / v_u^2`
//! (`e' = theta' = v_u c / R_c`). By `V + k e'^2 >= 2 sqrt(k V) |e'|`, the integral is at least
//! `2 sqrt(k)` times the total variation of `Phi(e)`, `Phi' = sqrt(1 - cos e)`: a turn through
//! the far side (`e` near `pi`) costs the most. An extremal's heading is monotone on each leg
//! and known from its unknowns `(D0, a)` alone, so this bound needs no endpoint evaluation; and since
//! `t >= t_lb` and `t <= J`, a search that has found a cost `J1` needs to look only where the
//! bound, taken over `t` in `[t_lb, J1]`, is below `J1`. The soft bound's relaxation covers the
//! hard bound's paths too (they are a subset). And a path meets the point `d(t)` only if its
//! heading off `d(t)` crosses a multiple of `pi` (`integral sin e = 0`) and comes within
//! `pi / 2` of it (`integral cos e > 0`): an extremal whose legs cover no such heading for any
//! capture time of a piece has no bound there (infinite), which rules out the near-side
//! turns that stop short of the line of sight, where the variation alone is small. That rule is
//! for roots and grid cells only (`Around`): a Newton iterate meets no carrier, and the rule on
//! iterates lost optima.

use super::family::{Branch, Shape};
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;
use std::f64::consts::{FRAC_PI_2, PI, SQRT_2, TAU};

/// `Phi(u) = integral_0^u sqrt(1 - cos v) dv = integral_0^u sqrt(2) |sin(v / 2)| dv`: odd,
/// increasing, `4 sqrt(2)` a full turn.
fn phi(u: f64) -> f64 {
    let r = u.abs();
    let turns = (r / TAU).floor();
    let rem = r - turns * TAU;
    u.signum() * (4.0 * SQRT_2 * turns + 2.0 * SQRT_2 * (1.0 - (0.5 * rem).cos()))
}

/// One piece of the window of capture times: the least `|d(t)| / v_u` on it, and the direction
/// `phi` of `d(t)` at its middle with the half-width of the range `phi` sweeps there.
#[derive(Debug, Clone, Copy)]
struct Piece {
    least_range_time_s: f64,
    phi_mid_rad: f64,
    phi_half_rad: f64,
}

/// The bound for a search that has found cost `j1`: capture times `[t_lb, j1]` in pieces.
#[derive(Debug, Clone)]
pub struct CostBound {
    pieces: Vec<Piece>,
    two_sqrt_k: f64,
    heading_rad: f64,
    pub incumbent: f64,
}

/// What a bound is asked about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Around {
    /// The extremal at the unknowns itself (a root: it meets its carrier).
    Root,
    /// Any extremal within a grid cell of the unknowns: each leg's ends within `slack_rad` of
    /// the point's.
    Cell { slack_rad: f64 },
    /// A Newton iterate on its way to a root elsewhere. It meets no carrier, so only the
    /// variation counts: the crossing rule, a step function of the unknowns, stopped runs one
    /// step from a good seed (optima lost near the collision course, up to 24x).
    Iterate,
}

/// Pieces of the window: `phi` sweeps less than `pi` on it (a line seen from a point), so
/// a few pieces keep the Lipschitz term small.
const PIECES: usize = 4;
/// Legs an extremal's bound follows: an S-turn's two and two oscillations' four swings.
const MAX_LEGS: usize = 6;

impl CostBound {
    pub fn new(p: &Params, s: &RelativeState, lower_time_s: f64, incumbent: f64) -> Option<Self> {
        let beta = p.control_weight;
        if !(incumbent.is_finite() && incumbent > lower_time_s && beta > 0.0) {
            return None;
        }
        let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
        let d = |t: f64| (s.x_m + vd * t, s.y_m);
        let range_time = |t: f64| {
            let (x, y) = d(t);
            x.hypot(y) / vu
        };
        // |d(t)| is convex in t: its least value on a piece is at the closest approach, clamped.
        let closest = if vd > 0.0 { -s.x_m / vd } else { f64::NAN };
        let pieces = (0..PIECES)
            .map(|i| {
                let w = (incumbent - lower_time_s) / PIECES as f64;
                let (t0, t1) = (
                    lower_time_s + w * i as f64,
                    lower_time_s + w * (i + 1) as f64,
                );
                let least = if closest > t0 && closest < t1 {
                    range_time(closest)
                } else {
                    range_time(t0).min(range_time(t1))
                };
                let (a0, a1) = (d(t0).1.atan2(d(t0).0), d(t1).1.atan2(d(t1).0));
                // Through the carrier's passage of the UAV's start, phi jumps: no direction.
                let through = closest > t0 && closest < t1 && s.y_m == 0.0;
                let sweep = wrap_angle(a1 - a0);
                Piece {
                    least_range_time_s: least,
                    phi_mid_rad: a0 + 0.5 * sweep,
                    phi_half_rad: if through { TAU } else { 0.5 * sweep.abs() },
                }
            })
            .collect();
        Some(Self {
            pieces,
            two_sqrt_k: 2.0 * beta.sqrt() * p.turn_radius_m / vu,
            heading_rad: s.heading_rad,
            incumbent,
        })
    }

    /// The bound for paths that capture at `t` exactly (a held capture time): one piece, the
    /// direction of `d(t)` known (none when `d(t) = 0`).
    pub fn at_time(p: &Params, s: &RelativeState, t: f64) -> Option<Self> {
        let beta = p.control_weight;
        if !(t.is_finite() && t >= 0.0 && beta > 0.0) {
            return None;
        }
        let (x, y) = (s.x_m + p.carrier_speed_mps * t, s.y_m);
        let vu = p.uav_speed_mps;
        Some(Self {
            pieces: vec![Piece {
                least_range_time_s: x.hypot(y) / vu,
                phi_mid_rad: y.atan2(x),
                phi_half_rad: if x == 0.0 && y == 0.0 { TAU } else { 0.0 },
            }],
            two_sqrt_k: 2.0 * beta.sqrt() * p.turn_radius_m / vu,
            heading_rad: s.heading_rad,
            incumbent: f64::INFINITY,
        })
    }

    /// The heading changes of the extremal `(D0, a)` of `branch`, leg by leg (`D0` the initial
    /// heading error, mirrored for Left, in `[0, 2 pi)`: Newton's own variable, exact where
    /// `theta_c` cannot resolve it).
    /// After them, each full oscillation (a held capture time, `family::Timed`) swings from `a`
    /// to `2 pi - a` and back; past `MAX_LEGS` legs the rest are left out (the variation of a
    /// prefix of the path is a bound on the whole's too).
    fn legs(&self, branch: Branch, oscillations: u32, d0: f64, a: f64) -> ([f64; MAX_LEGS], usize) {
        let m = -branch.sense.sign();
        let mut legs = [0.0; MAX_LEGS];
        let mut n = match branch.shape {
            Shape::Monotone => {
                legs[0] = -m * (d0 - a);
                1
            }
            Shape::STurn => {
                legs[0] = m * (TAU - a - d0);
                legs[1] = -m * (TAU - 2.0 * a);
                2
            }
        };
        for _ in 0..oscillations {
            for sign in [1.0, -1.0] {
                if n < MAX_LEGS {
                    legs[n] = sign * m * (TAU - 2.0 * a);
                    n += 1;
                }
            }
        }
        (legs, n)
    }

    /// The bound on one piece of the window.
    fn on_piece(&self, pc: &Piece, turns: &[f64], around: Around) -> f64 {
        let slack_rad = match around {
            Around::Cell { slack_rad } => slack_rad,
            Around::Root | Around::Iterate => 0.0,
        };
        let mut u = wrap_angle(self.heading_rad - pc.phi_mid_rad);
        let (mut lo, mut hi) = (u, u);
        let mut tv = 0.0;
        for &dt in turns {
            tv += (phi(u + dt) - phi(u)).abs();
            u += dt;
            lo = lo.min(u);
            hi = hi.max(u);
        }
        // The path meets the capture point only if its heading off `d(t)` crosses the line
        // (`integral sin e = 0`: `e` reaches a multiple of pi) and closes on it (`cos e > 0`
        // somewhere); its legs cover `[lo, hi]` continuously, give or take the shift of phi
        // over the piece and the slack of each leg's ends. Legs past `MAX_LEGS` (never with
        // `timed::MAX_OSCILLATIONS` = 2) would not widen the range: the first full swing
        // already covers all of the motion's `[a, 2 pi - a]`.
        // 1e-9 rad over the rounding of a root's own headings (a path along the line of sight
        // covers a range of a few ulps that need not hold 0 exactly).
        let margin = pc.phi_half_rad + slack_rad + 1e-9;
        if around != Around::Iterate
            && !u.is_nan()
            && !meets_its_capture_point(lo - margin, hi + margin)
        {
            return f64::INFINITY;
        }
        // |Phi'| <= sqrt 2. A shift of phi moves every point of the path alike, each leg's
        // variation by at most sqrt 2 times it; the slack moves the n points after the start,
        // which enter 2n - 1 legs' variations.
        let n = turns.len() as f64;
        let lip = SQRT_2 * (n * pc.phi_half_rad + (2.0 * n - 1.0) * slack_rad);
        pc.least_range_time_s + self.two_sqrt_k * (tv - lip).max(0.0)
    }

    /// A lower bound on the cost of any extremal of `branch` at `(D0, a)` that meets the
    /// carrier by `incumbent`, less `slack_rad` of heading movement of each leg's ends (for a
    /// grid cell around the point).
    pub fn lower(&self, branch: Branch, oscillations: u32, d0: f64, a: f64, around: Around) -> f64 {
        let (turns, n) = self.legs(branch, oscillations, d0, a);
        self.pieces
            .iter()
            .map(|pc| self.on_piece(pc, &turns[..n], around))
            .fold(f64::INFINITY, f64::min)
    }

    /// `lower(..) > level`, stopping at the first piece that does not exceed it (the search
    /// asks at every Newton iterate, and most iterates are not excluded).
    #[allow(clippy::too_many_arguments)]
    pub fn excludes(
        &self,
        branch: Branch,
        oscillations: u32,
        d0: f64,
        a: f64,
        around: Around,
        level: f64,
    ) -> bool {
        let (turns, n) = self.legs(branch, oscillations, d0, a);
        self.pieces
            .iter()
            .all(|pc| self.on_piece(pc, &turns[..n], around) > level)
    }
}

/// Whether a heading path covering `[lo, hi]` (the heading off the direction to the capture
/// point) can meet that point: the range holds a multiple of `pi` (the lateral displacement
/// cancels only if `sin e` takes both signs, or is zero throughout) and a point of
/// `[-pi/2, pi/2]` modulo `2 pi` (the path closes on it).
fn meets_its_capture_point(lo: f64, hi: f64) -> bool {
    if hi - lo >= PI || lo.is_nan() || hi.is_nan() {
        // A range of pi or more holds both (NaN: no exclusion either).
        return true;
    }
    let crosses = (hi / PI).floor() >= (lo / PI).ceil();
    // The nearest multiple of 2 pi at or above lo - pi/2: the range reaches its closing band.
    let n = ((lo - FRAC_PI_2) / TAU).ceil();
    let closes = n * TAU - FRAC_PI_2 <= hi;
    crosses && closes
}

/// The least total variation of `F(e)` (`F` odd and increasing: `Phi`, or `Psi` below) along
/// any heading path that starts at `|e(0)| = u` (`u` in `[0, pi]`) and meets a capture point in
/// the direction `e = 0`: its lateral displacement cancels (`integral sin e = 0`, so `e` reaches
/// the side of `0` or `pi` opposite `e(0)`) and it closes (`integral cos e > 0`, so `|e|` drops
/// below `pi / 2` somewhere). With `[lo, hi]` the range `e` covers (`e(0) = u > 0` by symmetry),
/// the variation is at least the span `F(hi) - F(lo)` plus the way from `u` to the end reached
/// first. Three ways satisfy both: down through `0` (`F(u)`); past `pi` with `|e|` below
/// `pi / 2` before or after (`F(pi) - F(min(u, pi / 2))`, plus `min(F(pi) - F(u), F(u) -
/// F(pi / 2))` when `u > pi / 2`); and on round to `3 pi / 2` (`F(3 pi / 2) - F(u)`). Each way's
/// value is monotone in `u` on either side of `pi / 2`, so over `u` in `[u_lo, u_hi]` the least
/// is at the ends (or `pi / 2`). `at` is `[F(pi / 2), F(pi), F(3 pi / 2)]`.
fn least_variation_over(u_lo: f64, u_hi: f64, f: impl Fn(f64) -> f64, at: [f64; 3]) -> f64 {
    let [f_half, f_pi, f_3half] = at;
    let (f_lo, f_hi) = (f(u_lo), f(u_hi));
    let down = f_lo;
    let round = f_3half - f_hi;
    let near = if u_lo < FRAC_PI_2 {
        f_pi - if u_hi < FRAC_PI_2 { f_hi } else { f_half }
    } else {
        f64::INFINITY
    };
    let far = if u_hi >= FRAC_PI_2 {
        (f_pi - f_half) + (f_pi - f_hi).min(if u_lo > FRAC_PI_2 { f_lo } else { f_half } - f_half)
    } else {
        f64::INFINITY
    };
    down.min(round).min(near).min(far).max(0.0)
}

/// `least_variation_over` of `Phi` (`Phi(pi / 2), Phi(pi), Phi(3 pi / 2)` in closed form,
/// `2 sqrt 2 (1 - cos(u / 2))`): the cost bound's.
fn least_phi_variation(u_lo: f64, u_hi: f64) -> f64 {
    let at = [2.0 * SQRT_2 - 2.0, 2.0 * SQRT_2, 2.0 * SQRT_2 + 2.0];
    least_variation_over(u_lo, u_hi, phi, at)
}

/// `least_variation_over` of `Psi(u) = integral_0^u (1 - cos v) dv = u - sin u`: the time
/// bound's under the hard bound.
fn least_psi_variation(u_lo: f64, u_hi: f64) -> f64 {
    let at = [FRAC_PI_2 - 1.0, PI, 1.5 * PI + 1.0];
    least_variation_over(u_lo, u_hi, |u| u - u.sin(), at)
}

/// A capture time `t` seen from the start: `|d(t)| / v_u` and the initial heading off `d(t)`.
#[derive(Debug, Clone, Copy)]
struct Capture {
    t_s: f64,
    range_time_s: f64,
    error_rad: f64,
}

/// The capture points `d(t) = (x0 + v_d t, y0)` of a window of capture times, for the whole
/// problem's bounds (`least_cost`, `earliest_capture_s`).
struct Window<'a> {
    s: &'a RelativeState,
    vu: f64,
    vd: f64,
    closest_s: f64,
}

impl<'a> Window<'a> {
    fn new(p: &Params, s: &'a RelativeState) -> Self {
        let vd = p.carrier_speed_mps;
        Self {
            s,
            vu: p.uav_speed_mps,
            vd,
            closest_s: if vd > 0.0 { -s.x_m / vd } else { f64::NAN },
        }
    }

    fn at(&self, t: f64) -> Capture {
        let (x, y) = (self.s.x_m + self.vd * t, self.s.y_m);
        Capture {
            t_s: t,
            range_time_s: x.hypot(y) / self.vu,
            error_rad: wrap_angle(self.s.heading_rad - y.atan2(x)),
        }
    }

    /// Over the capture times between `a` and `b`: the least `|d| / v_u` and the range of
    /// `|e(0)|`.
    fn between(&self, a: &Capture, b: &Capture) -> (f64, f64, f64) {
        let inside = self.closest_s > a.t_s && self.closest_s < b.t_s;
        // |d(t)| is convex: least at the closest approach, clamped to the piece.
        let least = if inside {
            self.s.y_m.abs() / self.vu
        } else {
            a.range_time_s.min(b.range_time_s)
        };
        // d(t) runs along a line: its direction turns one way, by less than pi, except through
        // the UAV's start (y0 = 0), where it has none.
        if inside && self.s.y_m == 0.0 {
            return (least, 0.0, PI);
        }
        let (e0, e1w) = (a.error_rad, b.error_rad);
        let e1 = e0 + wrap_angle(e1w - e0);
        let (lo, hi) = (e0.min(e1), e0.max(e1));
        let holds = |x: f64| lo <= x && x <= hi;
        let (w0, w1) = (e0.abs(), e1w.abs());
        let u_lo = if holds(0.0) || holds(TAU) || holds(-TAU) {
            0.0
        } else {
            w0.min(w1)
        };
        let u_hi = if holds(PI) || holds(-PI) {
            PI
        } else {
            w0.max(w1)
        };
        (least, u_lo, u_hi)
    }
}

/// Splits of the window of capture times `least_cost` (and `earliest_capture_s`) may make: each
/// costs ~0.2 us; over 20,000 domain cases 8 splits give 94% of what 48 add to the earliest
/// capture time (4: 82%).
pub const LEAST_COST_PIECES: usize = 8;

/// A proven lower bound on the cost of every path from `s` that meets the carrier (not only an
/// extremal's), for the certificate and the fleet's pairs not yet planned. For capture at `t`,
/// `J = |d(t)| / v_u + integral (1 - cos e + k e'^2) dt >= |d(t)| / v_u + 2 sqrt(k) V(e(0))`
/// (module doc; `V = least_phi_variation` at the one point) and `J >= t >= t_lb`. The least of
/// `max(t, ..)` over `t` lies in `[t_lb, T]`, `T` its value at `t_lb` (beyond, `J >= t > T`);
/// the window is split where its piece's bound is least (at most `pieces` times), each piece
/// bounded by its least `|d| / v_u` and the least `V` over the directions `d` takes on it.
/// Equal to `lower_time_s` when `beta = 0`.
pub fn least_cost(p: &Params, s: &RelativeState, lower_time_s: f64, pieces: usize) -> f64 {
    let beta = p.control_weight;
    let t_lb = lower_time_s;
    if !(beta > 0.0 && t_lb.is_finite() && t_lb >= 0.0) {
        return t_lb;
    }
    let w = Window::new(p, s);
    let two_sqrt_k = 2.0 * beta.sqrt() * p.turn_radius_m / p.uav_speed_mps;
    let value = |c: &Capture| {
        let u = c.error_rad.abs();
        c.t_s
            .max(c.range_time_s + two_sqrt_k * least_phi_variation(u, u))
    };
    let on_piece = |a: &Capture, b: &Capture| {
        let (least, u_lo, u_hi) = w.between(a, b);
        a.t_s
            .max(least + two_sqrt_k * least_phi_variation(u_lo, u_hi))
    };
    let first = w.at(t_lb);
    let top = value(&first);
    if top.is_nan() || top <= t_lb {
        return t_lb;
    }
    // Split the piece of least bound until it is within rounding of a value attained (the
    // bound of the window is then the relaxation's own least value) or the budget is spent.
    let last = w.at(top);
    let mut open = vec![(on_piece(&first, &last), first, last)];
    let mut attained = top;
    for _ in 0..pieces {
        let (k, &(v, a, b)) = open
            .iter()
            .enumerate()
            .min_by(|x, y| x.1 .0.total_cmp(&y.1 .0))
            .expect("non-empty");
        if v >= attained * (1.0 - 1e-12) {
            break;
        }
        open.swap_remove(k);
        let mid = w.at(0.5 * (a.t_s + b.t_s));
        attained = attained.min(value(&mid));
        open.push((on_piece(&a, &mid), a, mid));
        open.push((on_piece(&mid, &b), mid, b));
    }
    open.iter().map(|x| x.0).fold(top, f64::min).max(t_lb)
}

/// A proven lower bound on the capture time of every path under the hard bound
/// (`|theta'| <= v_u / R_c`), from `t_cc` (the collision course's: no capture earlier). For
/// capture at `t`, `t = |d(t)| / v_u + integral (1 - cos e) dt`, and `|e'| R_c / v_u <= 1`
/// makes the integral at least `R_c / v_u` times the variation of `Psi(e)`, `Psi' = 1 - cos e`:
/// at least `least_psi_variation` of `|e(0)|`. So no capture happens in a piece of capture
/// times whose end is below its least `|d| / v_u + (R_c / v_u) V`; the pieces are examined
/// earliest first, split where one admits a capture (at most `pieces` examined), and the
/// answer is where the first that admits one may start. `t_cc` without the hard bound.
pub fn earliest_capture_s(p: &Params, s: &RelativeState, t_cc: f64, pieces: usize) -> f64 {
    if !(p.hard_bound && t_cc.is_finite() && t_cc >= 0.0) {
        return t_cc;
    }
    let w = Window::new(p, s);
    let turn_s = p.turn_radius_m / p.uav_speed_mps;
    let earliest_in = |a: &Capture, b: &Capture| {
        let (least, u_lo, u_hi) = w.between(a, b);
        least + turn_s * least_psi_variation(u_lo, u_hi)
    };
    // Pieces to examine, the earliest last; a window of a few turn times at a time.
    let mut width = 4.0 * turn_s;
    let mut start = w.at(t_cc);
    let mut open: Vec<(Capture, Capture)> = vec![];
    for examined in 0..pieces.max(1) {
        let (a, b) = open.pop().unwrap_or_else(|| {
            let end = w.at(start.t_s + width);
            width *= 2.0;
            (start, end)
        });
        let earliest = earliest_in(&a, &b);
        if earliest > b.t_s {
            // No capture up to b.
            start = b;
            continue;
        }
        // A capture at `a` itself is not excluded: no split can raise the bound.
        if examined + 1 == pieces.max(1) || earliest_in(&a, &a) <= a.t_s {
            return a.t_s.max(earliest);
        }
        let mid = w.at(0.5 * (a.t_s + b.t_s));
        open.push((mid, b));
        open.push((a, mid));
    }
    // The budget went on pieces with no capture: none before the last one's end.
    start.t_s.max(t_cc)
}

/// Whether a path under the hard bound may meet the carrier at some time in `[t0, t1]`: `false`
/// only where every piece of that window is proven to admit no capture (the test of
/// `earliest_capture_s`: a piece's least `|d| / v_u + (R_c / v_u) V` beyond its end), the
/// window split at most `pieces` times. `true` without the hard bound (a path of any curvature
/// reaches wherever its length does).
pub fn may_capture_between(p: &Params, s: &RelativeState, t0: f64, t1: f64, pieces: usize) -> bool {
    if !(p.hard_bound && t0.is_finite() && t1.is_finite() && t0 >= 0.0) {
        return true;
    }
    if t1 < t0 {
        return false;
    }
    let w = Window::new(p, s);
    let turn_s = p.turn_radius_m / p.uav_speed_mps;
    let mut open = vec![(w.at(t0), w.at(t1))];
    let mut splits = 0;
    while let Some((a, b)) = open.pop() {
        let (least, u_lo, u_hi) = w.between(&a, &b);
        // The bound is attained by a full-rate turn then a straight line: a margin over its
        // rounding before a piece counts as ruled out.
        if least + turn_s * least_psi_variation(u_lo, u_hi) > b.t_s * (1.0 + 1e-9) {
            continue;
        }
        if splits == pieces {
            return true;
        }
        splits += 1;
        let mid = w.at(0.5 * (a.t_s + b.t_s));
        open.push((mid, b));
        open.push((a, mid));
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::domain_case;
    use crate::feasibility::collision_course;
    use crate::optimal::{extremals, family};

    /// Every extremal the search finds (a root of the endpoint equations, so a path that meets
    /// the carrier) costs at least the bound at its own unknowns, whatever the window: here the
    /// window ends at its own cost, the tightest it can be.
    #[test]
    fn no_extremal_costs_less_than_its_bound() {
        let mut checked = 0;
        for seed in 0..400 {
            let (p, s) = domain_case(seed);
            let Ok(cc) = collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
            else {
                continue;
            };
            if p.control_weight == 0.0 {
                continue;
            }
            for c in extremals(&p, &s, None).extremals {
                let j = c.endpoint.cost;
                let Some(b) = CostBound::new(&p, &s, cc.time_s, j * (1.0 + 1e-12)) else {
                    continue;
                };
                let d0 = family::initial_error_rad(&s, c.branch, c.unknowns.collision_heading_rad);
                let lower = b.lower(c.branch, 0, d0, c.unknowns.final_error_rad(), Around::Root);
                assert!(
                    lower <= j * (1.0 + 1e-9),
                    "seed {seed} {:?}: {lower} > {j}",
                    c.branch
                );
                checked += 1;
            }
        }
        assert!(checked > 300, "{checked}");
    }

    /// `least_variation_over` against a search of its own: heading paths of two monotone legs
    /// `u -> x1 -> x2` over a grid of turning points, kept when the range they cover satisfies
    /// both constraints (a point with `sin e < 0`, one with `cos e > 0`); their least total
    /// variation of `Phi` is at least the formula's (it is a lower bound) and within the grid's
    /// resolution of it (the formula is not loose: the grid steps 0.02 rad, and `|Phi'| <=
    /// sqrt 2` moves a leg's variation by at most 0.03 per turning point).
    #[test]
    fn the_least_variation_is_that_of_the_best_path() {
        let grid: Vec<f64> = (-350..=350).map(|i| i as f64 * 0.02).collect();
        let meets = |lo: f64, hi: f64| {
            // Some point of [lo, hi] in (pi, 2 pi) + 2 pi n, and some in (-pi/2, pi/2) + 2 pi n.
            let hits = |a: f64, b: f64| {
                (-3..=3).any(|n| {
                    let o = TAU * n as f64;
                    lo < b + o && hi > a + o
                })
            };
            hits(PI, TAU) && hits(-FRAC_PI_2, FRAC_PI_2)
        };
        for k in 0..=16 {
            let u = PI * k as f64 / 16.0;
            let mut best = f64::INFINITY;
            for &x1 in &grid {
                for &x2 in &grid {
                    let (lo, hi) = (u.min(x1).min(x2), u.max(x1).max(x2));
                    if meets(lo, hi) {
                        let tv = (phi(x1) - phi(u)).abs() + (phi(x2) - phi(x1)).abs();
                        best = best.min(tv);
                    }
                }
            }
            let m = least_phi_variation(u, u);
            assert!(
                m <= best + 1e-12,
                "u {u}: formula {m} above a path's {best}"
            );
            assert!(best - m < 0.07, "u {u}: formula {m}, best path {best}");
        }
    }

    /// The rule that a heading range must cross a multiple of pi and reach the closing band,
    /// against the range sampled every 1e-3 rad with its ends: it never rules out a range whose
    /// samples meet both conditions, and rules out every range whose samples miss one by more
    /// than the sampling step.
    #[test]
    fn a_heading_range_meets_its_point_only_crossing_and_closing() {
        let ends: Vec<f64> = (-80..=80).map(|i| i as f64 * 0.1 + 0.013).collect();
        for &lo in &ends {
            for &hi in ends.iter().filter(|&&h| h >= lo && h - lo < 4.0) {
                let n = ((hi - lo) / 1e-3).ceil() as usize;
                let samples: Vec<f64> = (0..=n)
                    .map(|i| lo + (hi - lo) * i as f64 / n.max(1) as f64)
                    .collect();
                let sides = |tol: f64| {
                    samples.iter().any(|e| e.sin() >= -tol)
                        && samples.iter().any(|e| e.sin() <= tol)
                };
                let closes = |tol: f64| samples.iter().any(|e| e.cos() >= -tol);
                let rule = meets_its_capture_point(lo, hi);
                if sides(0.0) && closes(0.0) {
                    assert!(rule, "[{lo}, {hi}] meets its point, ruled out");
                }
                if rule {
                    assert!(sides(1e-3) && closes(1e-3), "[{lo}, {hi}] kept, misses");
                }
            }
        }
        assert!(meets_its_capture_point(-0.1, 0.1));
        assert!(!meets_its_capture_point(0.1, 0.5));
        assert!(
            !meets_its_capture_point(3.0, 3.2),
            "crosses pi, never closes"
        );
        assert!(meets_its_capture_point(1.0, 4.5));
        assert!(meets_its_capture_point(f64::NAN, 1.0));
    }

    /// The bound over an interval of `u` is the least of the point bounds in it (sampled).
    #[test]
    fn the_least_variation_over_an_interval_is_its_least_point() {
        let us: Vec<f64> = (0..=200).map(|i| PI * i as f64 / 200.0).collect();
        for (a, &lo) in us.iter().enumerate().step_by(7) {
            for &hi in us[a..].iter().step_by(5) {
                let sampled = us
                    .iter()
                    .filter(|&&u| u >= lo && u <= hi)
                    .map(|&u| least_phi_variation(u, u))
                    .fold(f64::INFINITY, f64::min);
                let v = least_phi_variation(lo, hi);
                assert!(v <= sampled + 1e-12, "[{lo}, {hi}]: {v} > {sampled}");
                // Between samples 0.0157 apart the point bound moves by less than 0.03.
                assert!(sampled - v < 0.03, "[{lo}, {hi}]: {v} << {sampled}");
            }
        }
    }

    /// The whole-problem bound holds under every plan the planner returns (flight-checked
    /// optima), is never below the earliest capture time, and is not that time alone: facing
    /// away from the carrier it adds the turn.
    #[test]
    fn no_plan_costs_less_than_the_least_cost() {
        let (mut checked, mut above) = (0, 0);
        for seed in 0..400 {
            let (p, s) = domain_case(seed);
            let Ok(cc) = collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
            else {
                continue;
            };
            let Ok(sol) = crate::optimal::solve(&p, &s) else {
                continue;
            };
            let t_lb = cc.time_s.min(sol.time_s);
            let lower = least_cost(&p, &s, t_lb, LEAST_COST_PIECES);
            assert!(
                lower <= sol.cost * (1.0 + 1e-12) && lower >= t_lb,
                "seed {seed}: bound {lower}, cost {}, t_lb {t_lb}",
                sol.cost
            );
            checked += 1;
            if lower > t_lb * (1.0 + 1e-3) {
                above += 1;
            }
        }
        assert!(
            checked > 250 && above > checked / 4,
            "{checked} checked, {above} above"
        );
    }

    /// 20 m/s, `R_c` 50 m, facing straight away from a carrier at rest 1000 m off.
    fn facing_away(beta: f64, hard: bool) -> (Params, RelativeState) {
        let p = Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: 0.0,
            turn_radius_m: 50.0,
            control_weight: beta,
            hard_bound: hard,
        };
        let s = RelativeState {
            x_m: 1000.0,
            y_m: 0.0,
            heading_rad: PI,
        };
        (p, s)
    }

    /// Issue 8's first case: facing straight away from a carrier at rest 1000 m off (20 m/s,
    /// `R_c` 50 m, `beta` 1, so `sqrt(k) = 2.5`). The bound is closed-form there: the range
    /// time 50 s plus `2 sqrt(k)` times the least variation from `pi`, 2 (round to `pi / 2`),
    /// so 60 s; the true optimum is 64.642136.
    #[test]
    fn facing_away_the_bound_counts_the_turn() {
        let (p, s) = facing_away(1.0, false);
        let lower = least_cost(&p, &s, 50.0, LEAST_COST_PIECES);
        assert!((lower - 60.0).abs() < 1e-9, "{lower}");
        let sol = crate::optimal::solve(&p, &s).unwrap();
        assert!((sol.cost - 64.642136).abs() < 1e-6 && lower < sol.cost);
    }

    /// The hard bound's earliest capture is a lower bound on every plan's capture time; against
    /// the minimum-time problem's own optimum (`beta = 0`: the CS / CC paths in closed form, not
    /// this bound) it is at most that time and adds to the collision course's a good part of
    /// the turn the UAV must make.
    #[test]
    fn no_plan_captures_before_the_earliest_capture() {
        let (mut checked, mut min_time, mut gained) = (0, 0, 0.0);
        for seed in 0..600 {
            let (p, s) = domain_case(seed);
            if !p.hard_bound {
                continue;
            }
            let Ok(cc) = collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
            else {
                continue;
            };
            let Ok(sol) = crate::optimal::solve(&p, &s) else {
                continue;
            };
            let t = earliest_capture_s(&p, &s, cc.time_s, LEAST_COST_PIECES);
            assert!(
                t >= cc.time_s && t <= sol.time_s * (1.0 + 1e-12),
                "seed {seed}: earliest {t}, plan's {}, collision course {}",
                sol.time_s,
                cc.time_s
            );
            checked += 1;
            if p.control_weight == 0.0 && sol.time_s > cc.time_s * (1.0 + 1e-9) {
                min_time += 1;
                gained += (t - cc.time_s) / (sol.time_s - cc.time_s);
            }
        }
        let share = gained / min_time as f64;
        assert!(
            checked > 200 && min_time > 20,
            "{checked} checked, {min_time} minimum-time"
        );
        assert!(
            share > 0.3,
            "the bound covers {share:.2} of the turn's time on average"
        );
    }

    /// No window holding the time at which a flown path meets its carrier is ruled out: paths of
    /// random arcs at random rates within the hard bound (each arc exact: a circle or a line),
    /// and the carrier put where the path ends at that time, at random speed along x.
    #[test]
    fn a_window_holding_a_flown_capture_is_never_ruled_out() {
        let mut rng = crate::examples::SplitMix64::new(0xCA97);
        let mut faster = 0;
        for _ in 0..4000 {
            let vu = 20.0;
            let radius = 10f64.powf(rng.within(0.0, 3.5));
            let vd = vu * rng.within(0.0, 1.6);
            let heading = rng.within(-PI, PI);
            // Up to five arcs, a quarter of them at the full rate, one in ten straight.
            let (mut x, mut y, mut th, mut t) = (0.0, 0.0, heading, 0.0);
            for _ in 0..1 + (rng.uniform() * 5.0) as usize {
                let u = rng.uniform();
                let c = if u < 0.25 {
                    rng.uniform().round() * 2.0 - 1.0
                } else if u < 0.35 {
                    0.0
                } else {
                    rng.within(-1.0, 1.0)
                };
                let dt = rng.within(0.0, 4.0) * radius / vu;
                let rate = c * vu / radius;
                if rate.abs() < 1e-12 {
                    x += vu * dt * th.cos();
                    y += vu * dt * th.sin();
                } else {
                    let th1 = th + rate * dt;
                    x += vu / rate * (th1.sin() - th.sin());
                    y -= vu / rate * (th1.cos() - th.cos());
                    th = th1;
                }
                t += dt;
            }
            if t <= 0.0 {
                continue;
            }
            let p = Params {
                uav_speed_mps: vu,
                carrier_speed_mps: vd,
                turn_radius_m: radius,
                control_weight: 1.0,
                hard_bound: true,
            };
            // The carrier (relative to the UAV's start) is where the UAV is at t.
            let s = RelativeState {
                x_m: x - vd * t,
                y_m: y,
                heading_rad: heading,
            };
            faster += (vd > vu) as usize;
            for (lo, hi) in [
                (1.0 - 1e-9, 1.0 + 1e-9),
                (0.5, 1.0),
                (1.0, 3.0),
                (0.0, 10.0),
            ] {
                assert!(
                    may_capture_between(&p, &s, lo * t, hi * t, 256),
                    "{p:?} {s:?}: capture at {t} ruled out in [{}, {}]",
                    lo * t,
                    hi * t
                );
            }
        }
        assert!(faster > 500, "{faster}");
    }

    /// Facing straight away from a carrier at rest far off, the minimum time turns through `pi`
    /// (`pi R_c / v_u`) and flies back; the bound adds `(R_c / v_u) (pi / 2 + 1)` to the range
    /// time (the least variation of `Psi` from `pi`: round to `pi / 2`).
    #[test]
    fn facing_away_the_earliest_capture_counts_the_turn() {
        let (p, s) = facing_away(0.0, true);
        let t = earliest_capture_s(&p, &s, 50.0, LEAST_COST_PIECES);
        let want = 50.0 + 2.5 * (FRAC_PI_2 + 1.0);
        assert!((t - want).abs() < 1e-9 * want, "{t} vs {want}");
        // The same proof rules out every capture before it, and not one after.
        assert!(!may_capture_between(&p, &s, 0.0, 0.999 * want, 256));
        assert!(may_capture_between(&p, &s, 0.0, 1.001 * want, 256));
        let sol = crate::optimal::solve(&p, &s).unwrap();
        assert!(
            t < sol.time_s && sol.time_s < 50.0 + 2.5 * PI + 1.0,
            "{}",
            sol.time_s
        );
    }

    /// The legs the bound follows are the family's: their heading changes add up to its net
    /// turn (`family::net_turn_rad`), oscillations included, on every branch.
    #[test]
    fn the_bound_s_legs_make_the_family_s_net_turn() {
        let (p, s) = domain_case(3);
        let b = CostBound::at_time(&p, &s, 100.0).unwrap();
        for branch in Branch::ALL {
            for oscillations in 0..=2 {
                for &(d0, a) in &[(2.0, 0.3), (5.5, 0.01), (3.2, 1.4)] {
                    let (legs, n) = b.legs(branch, oscillations, d0, a);
                    let sum: f64 = legs[..n].iter().map(|l| l.abs()).sum();
                    let net = family::net_turn_rad(branch.shape, oscillations, d0, a);
                    assert!(
                        (sum - net).abs() < 1e-12,
                        "{branch:?} {oscillations}: {sum} vs {net}"
                    );
                    // Each leg turns the other way from the one before (a turning point).
                    assert!(legs[..n].windows(2).all(|w| w[0] * w[1] < 0.0), "{legs:?}");
                }
            }
        }
    }

    #[test]
    fn phi_is_the_integral_of_its_derivative() {
        for &u in &[
            -13.0, -7.0, -3.0, -0.5, 0.0, 0.4, 2.0, 3.5, 6.0, 6.5, 12.9, 20.0,
        ] {
            let n = 20_000;
            let h = u / n as f64;
            // Midpoint rule of sqrt(1 - cos v).
            let q: f64 = (0..n)
                .map(|i| (1.0 - ((i as f64 + 0.5) * h).cos()).max(0.0).sqrt() * h)
                .sum();
            assert!((phi(u) - q).abs() < 1e-6, "{u}: {} vs {q}", phi(u));
        }
    }
}
