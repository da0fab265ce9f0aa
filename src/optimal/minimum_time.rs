//! The minimum-time problem (`beta = 0`, `|c| <= 1`), notes section 10: `c = -sign(mu_theta)`
//! and the only singular arc is the straight collision course, so a time-optimal path is a
//! full-rate turn then a straight line (CS, the straight possibly empty: C), or two opposite
//! full-rate turns (CC). Every arc is a circle in closed form; the unknowns are the arc
//! durations, found by a scan for sign changes (CS: one equation in one unknown) or Newton from
//! a grid of seeds (CC: two in two). The earliest capture over every candidate is the minimum
//! time, and also a lower bound on `t_f` for any `beta > 0` under the hard bound.

use crate::frames::RelativeState;
use crate::problem::Params;
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::TAU;

/// One full-rate arc or a straight leg: the turn sign (+1 left, -1 right, 0 straight) and its
/// duration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Arc {
    pub control: f64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MinimumTimePath {
    pub arcs: Vec<Arc>,
    pub time_s: f64,
}

impl MinimumTimePath {
    /// The control at `t_s`.
    pub fn control_at(&self, t_s: f64) -> f64 {
        let mut t0 = 0.0;
        for a in &self.arcs {
            if t_s < t0 + a.duration_s {
                return a.control;
            }
            t0 += a.duration_s;
        }
        self.arcs.last().map_or(0.0, |a| a.control)
    }
}

/// The relative state after an arc of `control` (`+-1` or 0) for `tau` seconds from `s`.
pub fn after_arc(p: &Params, s: &RelativeState, control: f64, tau: f64) -> RelativeState {
    let (vu, vd, rc) = (p.uav_speed_mps, p.carrier_speed_mps, p.turn_radius_m);
    if control == 0.0 {
        let (sn, cs) = s.heading_rad.sin_cos();
        return RelativeState {
            x_m: s.x_m + (vd - vu * cs) * tau,
            y_m: s.y_m - vu * sn * tau,
            heading_rad: s.heading_rad,
        };
    }
    let th = s.heading_rad + control * vu / rc * tau;
    let (s1, c1) = th.sin_cos();
    let (s0, c0) = s.heading_rad.sin_cos();
    // integral cos(theta) v_u dt = control R (sin th - sin th0), and likewise for sin.
    RelativeState {
        x_m: s.x_m + vd * tau - control * rc * (s1 - s0),
        y_m: s.y_m + control * rc * (c1 - c0),
        heading_rad: th,
    }
}

/// The straight leg that closes from `s` along its heading: its duration, if the carrier lies
/// ahead on that line (cross product zero, closing).
fn straight_to_capture(p: &Params, s: &RelativeState) -> (f64, f64) {
    let (sn, cs) = s.heading_rad.sin_cos();
    let w = Vector2::new(
        p.carrier_speed_mps - p.uav_speed_mps * cs,
        -p.uav_speed_mps * sn,
    );
    let r = Vector2::new(s.x_m, s.y_m);
    // Cross-track miss, scaled to a length, and the time to the closest point.
    let cross = (r.x * w.y - r.y * w.x) / w.norm().max(1e-300);
    let t = -r.dot(&w) / w.norm_squared().max(1e-300);
    (cross, t)
}

/// Scan points per full turn for the CS sign changes, and seeds of the CC Newton.
const SCAN: usize = 96;
const CC_SEEDS: usize = 24;
/// A candidate's miss must be below this fraction of the initial range.
const CAPTURE_TOL: f64 = 1e-11;

fn cs_candidates(p: &Params, s: &RelativeState, out: &mut Vec<MinimumTimePath>) {
    let full_turn_s = TAU * p.turn_radius_m / p.uav_speed_mps;
    let r0 = s.range_m();
    for control in [1.0, -1.0] {
        let cross = |t1: f64| straight_to_capture(p, &after_arc(p, s, control, t1)).0;
        let samples: Vec<(f64, f64)> = (0..=SCAN)
            .map(|k| full_turn_s * k as f64 / SCAN as f64)
            .map(|t1| (t1, cross(t1)))
            .collect();
        let mut roots = Vec::new();
        for (k, w) in samples.windows(2).enumerate() {
            let ((t_a, c_a), (t_b, c_b)) = (w[0], w[1]);
            if c_a == 0.0 {
                roots.push(t_a);
            } else if c_a * c_b < 0.0 {
                roots.push(bisect(cross, t_a, t_b));
            }
            // Two roots within one interval leave no sign change at the samples: where the
            // relative velocity after the turn nearly vanishes (a faster carrier, the heading
            // near the collision course's edge) the cross-track miss swings through zero and
            // back between two samples (domain seed 76235: its CS paths of 104.9 and 117.2 s
            // were both missed, and the planner answered "no intercept"). A sample nearer zero
            // than both neighbours brackets such a pair: the extremum between them, if past
            // zero, splits it.
            if let Some(&(t_c, c_c)) = samples.get(k + 2) {
                if c_b != 0.0
                    && c_a * c_b > 0.0
                    && c_b * c_c > 0.0
                    && c_b.abs() <= c_a.abs()
                    && c_b.abs() <= c_c.abs()
                {
                    let sign = c_b.signum();
                    let t_m = golden_min(|t| sign * cross(t), t_a, t_c);
                    if sign * cross(t_m) < 0.0 {
                        roots.push(bisect(cross, t_a, t_m));
                        roots.push(bisect(cross, t_m, t_c));
                    }
                }
            }
        }
        if let Some(&(t_end, 0.0)) = samples.last() {
            roots.push(t_end);
        }
        for t1 in roots {
            let end = after_arc(p, s, control, t1);
            let (cross, t2) = straight_to_capture(p, &end);
            if t2 >= 0.0 && cross.abs() <= 1e-9 * r0.max(1.0) {
                out.push(MinimumTimePath {
                    arcs: vec![
                        Arc {
                            control,
                            duration_s: t1,
                        },
                        Arc {
                            control: 0.0,
                            duration_s: t2,
                        },
                    ],
                    time_s: t1 + t2,
                });
            }
        }
    }
}

/// Golden-section search for the minimum of `f` on `[lo, hi]`, to rounding of `t`.
fn golden_min(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    const R: f64 = 0.618_033_988_749_894_9;
    let (mut x1, mut x2) = (hi - R * (hi - lo), lo + R * (hi - lo));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..200 {
        if hi - lo <= 1e-15 * hi.abs().max(1.0) {
            break;
        }
        if f1 < f2 {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = hi - R * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = lo + R * (hi - lo);
            f2 = f(x2);
        }
    }
    if f1 < f2 {
        x1
    } else {
        x2
    }
}

/// Bisection to the last bit on a bracketing interval (the scan has found the sign change).
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let flo = f(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let fm = f(mid);
        if fm == 0.0 {
            return mid;
        }
        if (fm < 0.0) == (flo < 0.0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn cc_candidates(p: &Params, s: &RelativeState, out: &mut Vec<MinimumTimePath>) {
    let full_turn_s = TAU * p.turn_radius_m / p.uav_speed_mps;
    let r0 = s.range_m();
    for control in [1.0, -1.0] {
        let miss = |t: &Vector2<f64>| {
            let mid = after_arc(p, s, control, t.x);
            let end = after_arc(p, &mid, -control, t.y);
            Vector2::new(end.x_m, end.y_m) / r0
        };
        for i in 0..CC_SEEDS {
            for j in 0..CC_SEEDS / 2 {
                let seed = Vector2::new(
                    full_turn_s * (i as f64 + 0.5) / CC_SEEDS as f64,
                    full_turn_s * (j as f64 + 0.5) / (CC_SEEDS / 2) as f64,
                );
                // Only seeds already near a capture are worth a Newton solve.
                if miss(&seed).norm() > 4.0 * TAU * p.turn_radius_m / r0 / CC_SEEDS as f64 {
                    continue;
                }
                if let Some(t) = newton2(&miss, seed, full_turn_s) {
                    out.push(MinimumTimePath {
                        arcs: vec![
                            Arc {
                                control,
                                duration_s: t.x,
                            },
                            Arc {
                                control: -control,
                                duration_s: t.y,
                            },
                        ],
                        time_s: t.x + t.y,
                    });
                }
            }
        }
    }
}

/// Newton on two arc durations, kept in `[0, full turn]`. Hand-written: two unknowns on the
/// stack, allocation-free and deterministic.
fn newton2(
    f: &impl Fn(&Vector2<f64>) -> Vector2<f64>,
    seed: Vector2<f64>,
    full_turn_s: f64,
) -> Option<Vector2<f64>> {
    let mut t = seed;
    let mut r = f(&t);
    for _ in 0..30 {
        if r.amax() <= CAPTURE_TOL {
            return Some(t);
        }
        let h = 1e-7 * full_turn_s;
        let jx = (f(&(t + Vector2::new(h, 0.0))) - r) / h;
        let jy = (f(&(t + Vector2::new(0.0, h))) - r) / h;
        let step = Matrix2::from_columns(&[jx, jy]).lu().solve(&(-r))?;
        let mut k = 1.0;
        let mut accepted = false;
        for _ in 0..20 {
            let cand = (t + step * k).map(|v| v.clamp(0.0, full_turn_s));
            let rc = f(&cand);
            if rc.norm() < r.norm() {
                t = cand;
                r = rc;
                accepted = true;
                break;
            }
            k *= 0.5;
        }
        if !accepted {
            return None;
        }
    }
    None
}

/// Every time-optimal candidate from `s`, earliest first, duplicates removed.
pub fn candidates(p: &Params, s: &RelativeState) -> Vec<MinimumTimePath> {
    let mut out = Vec::new();
    cs_candidates(p, s, &mut out);
    cc_candidates(p, s, &mut out);
    out.retain(|c| c.time_s.is_finite() && c.time_s >= 0.0);
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    out.dedup_by(|b, a| (a.time_s - b.time_s).abs() <= 1e-9 * a.time_s.max(1e-9));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(rc: f64, vd: f64) -> Params {
        Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: vd,
            turn_radius_m: rc,
            control_weight: 0.0,
            hard_bound: true,
        }
    }

    #[test]
    fn straight_ahead_is_range_over_closing_speed() {
        let s = RelativeState {
            x_m: 1000.0,
            y_m: 0.0,
            heading_rad: 0.0,
        };
        let c = candidates(&p(50.0, 0.0), &s);
        assert!((c[0].time_s - 50.0).abs() < 1e-9, "{:?}", c[0]);
    }

    /// Domain seed 76235 (a carrier 8.7% faster, turn radius 29.8 m): both CS roots lie within
    /// one scan interval. The minimum time is the tests' reference's (`tests/reference`, an
    /// exhaustive CS/CC scan of its own): 104.90027493059073 s, agreed to 1e-12.
    #[test]
    fn two_cs_roots_between_two_samples_are_both_found() {
        let p = Params {
            carrier_speed_mps: 21.737947631851142,
            ..p(29.790455978892368, 0.0)
        };
        let s = RelativeState {
            x_m: -444.69590683745935,
            y_m: 895.6816122049228,
            heading_rad: 2.9197897395384933,
        };
        let c = candidates(&p, &s);
        assert!(!c.is_empty());
        assert!(
            (c[0].time_s - 104.90027493059073).abs() < 1e-12 * 104.9,
            "{:?}",
            c[0]
        );
    }

    #[test]
    fn abeam_target_turns_then_flies_the_tangent() {
        // Carrier at rest 1000 m to the left, R = 100: the left turn circle's centre is 900 m
        // from the target; the tangent from it has length sqrt(900^2 - 100^2) and leaves the
        // circle after a turn of pi - acos(100 / 900).
        let rc = 100.0;
        let s = RelativeState {
            x_m: 0.0,
            y_m: 1000.0,
            heading_rad: 0.0,
        };
        let d: f64 = 900.0;
        let expect =
            ((std::f64::consts::PI - (rc / d).acos()) * rc + (d * d - rc * rc).sqrt()) / 20.0;
        let c = candidates(&p(rc, 0.0), &s);
        assert!(
            (c[0].time_s - expect).abs() < 1e-8,
            "{} vs {expect}",
            c[0].time_s
        );
        assert_eq!(c[0].arcs[0].control, 1.0);
    }
}
