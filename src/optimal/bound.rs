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
//! hard bound's paths too (they are a subset).

use super::family::{Branch, Shape};
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;
use std::f64::consts::{SQRT_2, TAU};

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

/// Pieces of the window: `phi` sweeps less than `pi` on it (a line seen from a point), so
/// a few pieces keep the Lipschitz term small.
const PIECES: usize = 4;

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

    /// The heading changes of the extremal `(D0, a)` of `branch`, leg by leg (`D0` the initial
    /// heading error, mirrored for Left, in `[0, 2 pi)`: Newton's own variable, exact where
    /// `theta_c` cannot resolve it).
    fn legs(&self, branch: Branch, d0: f64, a: f64) -> ([f64; 2], usize) {
        let m = -branch.sense.sign();
        match branch.shape {
            Shape::Monotone => ([-m * (d0 - a), 0.0], 1),
            Shape::STurn => ([m * (TAU - a - d0), -m * (TAU - 2.0 * a)], 2),
        }
    }

    /// The bound on one piece of the window.
    fn on_piece(&self, pc: &Piece, turns: &[f64], slack_rad: f64) -> f64 {
        let mut u = wrap_angle(self.heading_rad - pc.phi_mid_rad);
        let mut tv = 0.0;
        for &dt in turns {
            tv += (phi(u + dt) - phi(u)).abs();
            u += dt;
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
    pub fn lower(&self, branch: Branch, d0: f64, a: f64, slack_rad: f64) -> f64 {
        let (turns, n) = self.legs(branch, d0, a);
        self.pieces
            .iter()
            .map(|pc| self.on_piece(pc, &turns[..n], slack_rad))
            .fold(f64::INFINITY, f64::min)
    }

    /// `lower(..) > level`, stopping at the first piece that does not exceed it (the search
    /// asks at every Newton iterate, and most iterates are not excluded).
    pub fn excludes(&self, branch: Branch, d0: f64, a: f64, slack_rad: f64, level: f64) -> bool {
        let (turns, n) = self.legs(branch, d0, a);
        self.pieces
            .iter()
            .all(|pc| self.on_piece(pc, &turns[..n], slack_rad) > level)
    }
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
            for c in extremals(&p, &s, None) {
                let j = c.endpoint.cost;
                let Some(b) = CostBound::new(&p, &s, cc.time_s, j * (1.0 + 1e-12)) else {
                    continue;
                };
                let d0 = family::initial_error_rad(&s, c.branch, c.unknowns.collision_heading_rad);
                let lower = b.lower(c.branch, d0, c.unknowns.final_error_rad(), 0.0);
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
