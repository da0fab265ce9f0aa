//! The independent check of every exact answer (notes section 9, last point): the returned
//! control is flown forward from the true initial state through eqs 8-10 with the adaptive
//! Dormand-Prince 8(5,3) integrator (no elliptic integral, no Newton), and the residuals a plan
//! reports are read off that flight: where it ends against the carrier, and the Pontryagin
//! conditions with `mu_theta` integrated as its own state (`mu_theta' = -M v_u sin D`), not
//! derived from the control.
//!
//! The control is flown as the extremal's law in the flown heading,
//! `c = sigma lambda sqrt(cos a - cos D)` (saturated), leg by leg at the returned leg durations:
//! that law is stable in the flight (it contracts onto the extremal), where integrating the
//! state-costate system forward would amplify rounding like `exp(layer ratio)`. At a turning
//! point that law has a second solution (stay there: `sqrt(0) = 0`) and is not smooth, so each
//! leg starts and ends with a short stretch flown by the costate law
//! `c = -mu_theta v_u / (2 beta R_c)`, smooth through a turning point; each stretch is at most
//! `1 / (lambda v_u / R_c)`, the layer's own time scale, so the costate law's instability grows
//! rounding by at most `e` there.
//!
//! The flight carries the heading as the unit vector of half its error,
//! `(cos(D/2), sin(D/2))`, which the turn rotates at half its rate: the law and eqs 8-10 need
//! only that vector's sines and cosines, so a right-hand side calls no trigonometric function
//! (two library calls had been a third of the check's instructions). `D = 2 atan2(sin, cos)`
//! is the heading error without wrapping for `|D| < 2 pi`, which holds between an extremal's
//! turning points; a heading from elsewhere (wrapped, as telemetry's is) is brought into the
//! law's range first (`Law::heading_in_range`).

use super::family::{Branch, Endpoint, Shape, Unknowns};
use super::minimum_time::MinimumTimePath;
use crate::dynamics::integrators::{dop853, Event, State, StopReason, Tolerances, Trajectory};
use crate::frames::RelativeState;
use crate::problem::Params;
use nalgebra::{Vector5, Vector6};
use std::f64::consts::{PI, TAU};

/// The check's acceptance: the flown end within this fraction of the initial range of the
/// carrier, and the flown cost within this fraction of the claimed one. The flight integrates to
/// `FLIGHT_RTOL`, so an honest answer ends ~1e-11 R0 away (over domain seeds 0..5000: median
/// 3.7e-11, p99 2.6e-9, worst 6.0e-8, the long slow turns of `FINE_FLIGHT_RTOL` apart); a
/// wrong extremal
/// misses by far more than 1e-6 R0 (a turn radius, typically).
pub const CHECK_REL_TOL: f64 = 1e-6;
const FLIGHT_RTOL: f64 = 1e-9;
/// A flight that fails at `FLIGHT_RTOL` is flown again at this before the answer is refused: the
/// flight's own global error grows with the path, and long slow turns (turn radius about the
/// range, 400-1000 s) end 1.2-2.1e-6 R0 off at 1e-9 where the answer's cost equals the test
/// reference's to 1e-14 (5 of 100,000 domain cases, with Dormand-Prince 5(4) or 8(5,3) alike:
/// the heading's error accumulated over the turn, not the steps' order); at 1e-11 they end
/// within 8.4e-9 R0. A wrong extremal misses by a turn radius at any tolerance, and the second
/// flight is paid only by answers that failed the first.
const FINE_FLIGHT_RTOL: f64 = 1e-11;

/// What the flight found. Every number comes from the flight, none from the solver.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Residuals {
    /// Range to the carrier at the claimed `t_f`, metres.
    pub miss_m: f64,
    /// `|J_flown - J_claimed| / J_claimed`.
    pub cost_error: f64,
    /// `max |H|` over the flight's nodes, `H` with the integrated `mu_theta`. For `beta = 0`
    /// `H(0) = 0` fixes `mu_theta(0)`, and `H` jumps at a switch unless `mu_theta` is zero there.
    pub hamiltonian: f64,
    /// `|c(t_f)|` from the integrated `mu_theta` (`mu_theta(t_f) = 0` by transversality); for
    /// `beta = 0` the switching function `|mu_theta| v_u / R_c` at the end.
    pub terminal_control: f64,
}

impl Residuals {
    /// The flight ends at the carrier at the claimed cost; and every residual is a number (a
    /// flight whose costate overflowed is not evidence of anything).
    pub fn passes(&self, initial_range_m: f64) -> bool {
        self.miss_m <= CHECK_REL_TOL * initial_range_m
            && self.cost_error <= CHECK_REL_TOL
            && self.hamiltonian.is_finite()
            && self.terminal_control.is_finite()
    }
}

/// The control of one leg: the extremal's law in the heading error, or a constant (a full-rate
/// arc or a straight of a minimum-time path).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Control {
    /// `sigma lambda sqrt(cos a - cos D)`, saturated at 1 when `hard`.
    Extremal {
        lambda: f64,
        final_error_rad: f64,
        hard: bool,
    },
    /// `c = sigma`.
    Constant,
}

/// A leg: the sign `sigma` of its control, its duration, and the heading error `D` of the
/// turning point it ends at (in the law's representation of `theta_c`, so that the flown `D`
/// moves continuously towards it). Flown past that point (rounding, when the turning points `a`
/// and `-a` are closer than the heading's last bit) the law holds `c = 0`: the leg has ended;
/// without the hold `sqrt(cos a - cos D)` would turn it on round the circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    pub sign: f64,
    pub duration_s: f64,
    pub end_error_rad: f64,
}

/// The flown law: `theta_c`, `M`, `mu_theta(0)`, the Hamiltonian's constant value (zero unless
/// the capture time is held fixed), and its legs.
#[derive(Debug, Clone, PartialEq)]
pub struct Law {
    pub collision_heading_rad: f64,
    pub costate_magnitude_spm: f64,
    pub hamiltonian: f64,
    pub initial_costate: f64,
    pub control: Control,
    pub legs: Vec<Leg>,
}

/// A stretch of a flight under one rule: from `start_s`, the leg's `sign`, and whether the
/// control comes from the integrated costate (a leg's lead) or from the heading.
#[derive(Debug, Clone)]
pub struct Segment {
    pub start_s: f64,
    pub leg: Leg,
    pub from_costate: bool,
    /// `[x, y, cos(D/2), sin(D/2), J, mu_theta]` (the module's documentation).
    pub trajectory: Trajectory<6>,
}

impl Law {
    /// The unsaturated control of a leg of sign `sign` at heading error `d`.
    pub fn unsaturated(&self, sign: f64, d: f64) -> f64 {
        match self.control {
            Control::Extremal {
                lambda,
                final_error_rad: a,
                ..
            } => sign * lambda * turn_gap((0.5 * d).sin(), (0.5 * a).sin()).sqrt(),
            Control::Constant => sign,
        }
    }

    /// `mu_theta` at heading error `d` on a leg of sign `sign`: `-2 beta R_c c_u / v_u` with
    /// `c_u` the unsaturated control. On a saturated arc `H = 0` gives
    /// `beta (2 |c_u| - 1) = M v_u (cos a - cos D)`, so there `|c_u| = (1 + c^2) / 2` with `c`
    /// the law's unsaturated value.
    pub fn costate_at(&self, p: &Params, sign: f64, d: f64) -> f64 {
        let c = self.unsaturated(sign, d);
        let c_u = match self.control {
            Control::Extremal { hard: true, .. } if c.abs() > 1.0 => {
                0.5 * (1.0 + c * c) * c.signum()
            }
            _ => c,
        };
        -2.0 * p.control_weight * p.turn_radius_m * c_u / p.uav_speed_mps
    }

    /// The leg flown at `t_s`: its index and start time.
    pub fn leg_at(&self, t_s: f64) -> (usize, f64) {
        let mut t0 = 0.0;
        for (k, l) in self.legs.iter().enumerate() {
            if t_s < t0 + l.duration_s || k + 1 == self.legs.len() {
                return (k, t0);
            }
            t0 += l.duration_s;
        }
        (0, 0.0)
    }

    /// `heading_rad` less whole turns, so that its error from `theta_c` lies in the law's range
    /// (`(0, 2 pi]` for a right turn's legs, `(-2 pi, 0]` for a left turn's, the end errors'
    /// sides): a heading wrapped into `(-pi, pi]` (the relative frame's) is off by a turn for
    /// part of a long leg, which moves `sin(D/2)`'s sign and with it the leg's end test. It can
    /// jump only at `D = 0`, the collision course, where the law's control vanishes anyway.
    pub fn heading_in_range(&self, leg: &Leg, heading_rad: f64) -> f64 {
        let mid = if leg.end_error_rad.is_sign_negative() {
            -PI
        } else {
            PI
        };
        let theta_c = self.collision_heading_rad;
        theta_c + mid + crate::frames::wrap_angle(heading_rad - theta_c - mid)
    }

    /// The law can meet the hard bound.
    pub fn saturates(&self) -> bool {
        matches!(self.control, Control::Extremal { hard: true, .. })
    }

    fn saturate(&self, c: f64) -> f64 {
        match self.control {
            Control::Extremal { hard: true, .. } => c.clamp(-1.0, 1.0),
            _ => c,
        }
    }

    /// The control flown on a segment, from the state `z` (`z[2]` the heading, `z[4]` the
    /// integrated `mu_theta`).
    pub fn control(&self, p: &Params, leg: &Leg, from_costate: bool, z: &State<5>) -> f64 {
        self.segment_control(p, leg, from_costate)(z)
    }

    /// `control` on one segment as a function of the state, the segment's constants computed
    /// once (for a flight's inner loop).
    pub fn segment_control<'a>(
        &'a self,
        p: &Params,
        leg: &Leg,
        from_costate: bool,
    ) -> impl Fn(&State<5>) -> f64 + 'a {
        let rule = Rule::new(p, self, *leg, from_costate);
        move |z| rule.at(z).control
    }

    /// Each leg split into a costate-flown lead, the heading law, and a costate-flown tail (both
    /// turning points are where the heading law is a square root).
    fn segments(&self, p: &Params) -> Vec<(Leg, f64, bool)> {
        let lead = match self.control {
            Control::Extremal { lambda, .. } if p.control_weight > 0.0 => {
                p.turn_radius_m / (lambda * p.uav_speed_mps)
            }
            _ => 0.0,
        };
        self.legs
            .iter()
            .flat_map(|l| {
                let lead = lead.min(0.05 * l.duration_s);
                [
                    (*l, lead, true),
                    (*l, l.duration_s - 2.0 * lead, false),
                    (*l, lead, true),
                ]
            })
            .filter(|&(_, d, _)| d > 0.0)
            .collect()
    }
}

/// `cos a - cos D = 2 (sin^2(D/2) - sin^2(a/2))` from the half angles' sines, factored so that it
/// vanishes at a turning point (`|sin(D/2)| = sin(a/2)`) with no cancellation beyond their
/// rounding; zero past it.
fn turn_gap(sin_half_d: f64, sin_half_a: f64) -> f64 {
    let s = sin_half_d.abs();
    (2.0 * (s - sin_half_a) * (s + sin_half_a)).max(0.0)
}

/// One segment's rule with what it needs of the law computed once (the flight evaluates it at
/// every stage): the control, and the heading's sine and cosine, all from the cosine and sine
/// of half the heading error.
#[derive(Debug, Clone, Copy)]
struct Rule<'a> {
    law: &'a Law,
    leg: Leg,
    from_costate: bool,
    /// `c = -mu_theta * costate_gain` on a costate-flown stretch.
    costate_gain: f64,
    sin_c: f64,
    cos_c: f64,
    sin_half_a: f64,
    /// `(cos, sin)` of half the leg's end error, for the test that the leg has ended.
    half_end: (f64, f64),
}

/// The rule's values at a state.
#[derive(Debug, Clone, Copy)]
struct Flown {
    control: f64,
    /// Before the hard bound, for the saturation events.
    unsaturated: f64,
    sin_heading: f64,
    cos_heading: f64,
    sin_error: f64,
    cos_error: f64,
}

impl<'a> Rule<'a> {
    fn new(p: &Params, law: &'a Law, leg: Leg, from_costate: bool) -> Self {
        let (sin_c, cos_c) = law.collision_heading_rad.sin_cos();
        let sin_half_a = match law.control {
            Control::Extremal {
                final_error_rad, ..
            } => (0.5 * final_error_rad).sin(),
            Control::Constant => 0.0,
        };
        Rule {
            law,
            leg,
            from_costate,
            costate_gain: p.uav_speed_mps / (2.0 * p.control_weight * p.turn_radius_m),
            sin_c,
            cos_c,
            sin_half_a,
            half_end: {
                let (s, c) = (0.5 * leg.end_error_rad).sin_cos();
                (c, s)
            },
        }
    }

    /// The rule at the heading state `[x, y, theta, J, mu_theta]` (the laws' own form).
    fn at(&self, z: &State<5>) -> Flown {
        let (sh, ch) = (0.5 * (z[2] - self.law.collision_heading_rad)).sin_cos();
        self.at_half(ch, sh, z[4])
    }

    /// The rule at half the heading error's cosine `ch` and sine `sh` and `mu_theta`.
    fn at_half(&self, ch: f64, sh: f64, mu_theta: f64) -> Flown {
        let law = self.law;
        let unsaturated = if self.from_costate {
            -mu_theta * self.costate_gain
        } else {
            match law.control {
                Control::Constant => self.leg.sign,
                // Flown past the leg's turning point (rounding) the leg has ended: hold.
                // `sin((D - e) / 2)` has the sign of `D - e` for `|D - e| < 2 pi`.
                Control::Extremal { .. }
                    if self.leg.sign * (sh * self.half_end.0 - ch * self.half_end.1) >= 0.0 =>
                {
                    0.0
                }
                Control::Extremal { lambda, .. } => {
                    self.leg.sign * lambda * turn_gap(sh, self.sin_half_a).sqrt()
                }
            }
        };
        let (sin_error, cos_error) = (2.0 * sh * ch, (ch - sh) * (ch + sh));
        Flown {
            control: law.saturate(unsaturated),
            unsaturated,
            sin_heading: sin_error * self.cos_c + cos_error * self.sin_c,
            cos_heading: cos_error * self.cos_c - sin_error * self.sin_c,
            sin_error,
            cos_error,
        }
    }
}

impl Law {
    /// The flight's state `[x, y, cos(D/2), sin(D/2), J, mu_theta]` from the heading state.
    fn half_state(&self, z: &State<5>) -> State<6> {
        let (sh, ch) = (0.5 * (z[2] - self.collision_heading_rad)).sin_cos();
        Vector6::new(z[0], z[1], ch, sh, z[3], z[4])
    }

    /// The heading state from the flight's (`theta` within `2 pi` of `theta_c`).
    fn heading_state(&self, y: &State<6>) -> State<5> {
        let theta = self.collision_heading_rad + 2.0 * y[3].atan2(y[2]);
        Vector5::new(y[0], y[1], theta, y[4], y[5])
    }
}

/// Eqs 8-10 with `[x, y, cos(D/2), sin(D/2), t + beta integral c^2, mu_theta]` on one segment.
fn rhs_of<'a>(p: &'a Params, rule: Rule<'a>) -> impl Fn(f64, &State<6>) -> State<6> + 'a {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    let gain = vu / p.turn_radius_m;
    let mu_m = rule.law.costate_magnitude_spm;
    move |_t: f64, z: &State<6>| {
        let f = rule.at_half(z[2], z[3], z[5]);
        let c = f.control;
        // The half angle turns at half the heading's rate.
        let half_rate = 0.5 * gain * c;
        Vector6::new(
            vd - vu * f.cos_heading,
            -vu * f.sin_heading,
            -half_rate * z[3],
            half_rate * z[2],
            1.0 + p.control_weight * c * c,
            -mu_m * vu * f.sin_error,
        )
    }
}

/// The check's verdict: the residuals of the flight at `FLIGHT_RTOL`, or where those fail, of
/// the flight at `FINE_FLIGHT_RTOL`.
pub fn verify(p: &Params, s: &RelativeState, law: &Law, claimed_cost: f64) -> Residuals {
    let (res, _) = fly(p, s, law, claimed_cost, false);
    if res.passes(s.range_m()) {
        return res;
    }
    fly_to(p, s, law, claimed_cost, false, FINE_FLIGHT_RTOL).0
}

/// Flies `law` from `s`; returns the flight's residuals against `claimed_cost`, and the
/// flight's segments when `keep` (for sampling).
pub fn fly(
    p: &Params,
    s: &RelativeState,
    law: &Law,
    claimed_cost: f64,
    keep: bool,
) -> (Residuals, Vec<Segment>) {
    fly_to(p, s, law, claimed_cost, keep, FLIGHT_RTOL)
}

fn fly_to(
    p: &Params,
    s: &RelativeState,
    law: &Law,
    claimed_cost: f64,
    keep: bool,
    rtol: f64,
) -> (Residuals, Vec<Segment>) {
    let (vu, vd) = (p.uav_speed_mps, p.carrier_speed_mps);
    let gain = vu / p.turn_radius_m;
    let mu_m = law.costate_magnitude_spm;
    let cos_c = law.collision_heading_rad.cos();
    let a = 1e-10 * s.range_m();
    // The half-angle vector runs on from segment to segment: it passes `D = +-2 pi` (the
    // vector at (-1, 0)) continuously, where `atan2` would jump.
    let mut y = law.half_state(&Vector5::new(
        s.x_m,
        s.y_m,
        s.heading_rad,
        0.0,
        law.initial_costate,
    ));
    // The costate's scale: mu_theta at |c| = 1.
    let mu_scale = 2.0 * p.control_weight.max(1e-300) * p.turn_radius_m / vu;
    let mut t0 = 0.0;
    let mut h_max: f64 = 0.0;
    let mut out = Vec::new();
    for (leg, duration_s, from_costate) in law.segments(p) {
        let rule = Rule::new(p, law, leg, from_costate);
        let f = rhs_of(p, rule);
        let hamiltonian = |z: &State<6>| {
            let r = rule.at_half(z[2], z[3], z[5]);
            let c = r.control;
            // cos_c (v_d - v_u cos theta) - sin_c v_u sin theta = v_d cos_c - v_u cos D.
            let h = 1.0
                + p.control_weight * c * c
                + mu_m * (vd * cos_c - vu * r.cos_error)
                + z[5] * gain * c;
            (h - law.hamiltonian).abs()
        };
        let tol = Tolerances {
            rtol,
            // mu_theta decays with the control: resolve it to rtol of its initial size, not
            // relative to its own vanishing value (that would set the step in the tail).
            atol: Vector6::new(a, a, 0.5 * rtol, 0.5 * rtol, 1e-12, rtol * mu_scale),
            // The first step tried (and the longest): a costate-flown stretch whole (it is at
            // most the layer's time scale long, and one DOP853 step often covers it), a quarter
            // of the heading law's (a longer first step is mostly rejected, at 11 right-hand
            // sides each).
            max_step: if from_costate {
                duration_s
            } else {
                duration_s / 4.0
            },
            max_steps: 100_000,
        };
        // Where the control leaves or meets the bound its derivative jumps: stop there and
        // start a fresh step, rather than let one step straddle the kink.
        let unsat = |z: &State<6>| rule.at_half(z[2], z[3], z[5]).unsaturated.abs();
        let saturation = |_t: f64, z: &State<6>, _dz: &State<6>| unsat(z) - 1.0;
        let kinks = [
            Event {
                g: &saturation,
                direction: 1.0,
            },
            Event {
                g: &saturation,
                direction: -1.0,
            },
        ];
        // A few restarts cover every kink an extremal has (a saturated arc has two ends); past
        // that the control is grazing the bound and the steps go on without stopping.
        let mut restarts = 0;
        let (t_end, mut t) = (t0 + duration_s, t0);
        while t < t_end {
            let events: &[Event<6>] = if law.saturates() && restarts < 4 {
                &kinks
            } else {
                &[]
            };
            restarts += 1;
            let tr = dop853(&f, t, y, t_end, &tol, events, true);
            let stuck = tr.last().0 <= t;
            if stuck || !matches!(tr.stop, StopReason::End | StopReason::Event(_)) {
                let bad = Residuals {
                    miss_m: f64::MAX,
                    cost_error: f64::MAX,
                    hamiltonian: f64::MAX,
                    terminal_control: f64::MAX,
                };
                return (bad, out);
            }
            h_max = tr
                .nodes
                .iter()
                .map(|(_, z)| hamiltonian(z))
                .fold(h_max, f64::max);
            (t, y) = tr.last();
            if keep {
                out.push(Segment {
                    start_s: tr.nodes[0].0,
                    leg,
                    from_costate,
                    trajectory: tr,
                });
            }
        }
        t0 += duration_s;
    }
    let z = law.heading_state(&y);
    let beta = p.control_weight;
    let terminal = if beta > 0.0 {
        (z[4] * vu / (2.0 * beta * p.turn_radius_m)).abs()
    } else {
        // The switching function `mu_theta v_u / R_c`: zero where the straight leg starts (it
        // stays constant along the straight) and at the end of a CC path.
        (z[4] * gain).abs()
    };
    let res = Residuals {
        miss_m: z[0].hypot(z[1]),
        cost_error: (z[3] - claimed_cost).abs() / claimed_cost.abs().max(1e-300),
        hamiltonian: h_max,
        terminal_control: terminal,
    };
    (res, out)
}

/// The state `[x, y, theta, J, mu_theta]` and control at `t_s` from a kept flight.
pub fn sample(p: &Params, law: &Law, flight: &[Segment], t_s: f64) -> Option<(State<5>, f64)> {
    let k = flight.iter().rposition(|g| g.start_s <= t_s).unwrap_or(0);
    let g = flight.get(k)?;
    let rule = Rule::new(p, law, g.leg, g.from_costate);
    let tr = &g.trajectory;
    let y = crate::dynamics::integrators::sample_at(
        &rhs_of(p, rule),
        tr,
        t_s.clamp(tr.nodes[0].0, tr.last().0),
    );
    Some((
        law.heading_state(&y),
        rule.at_half(y[2], y[3], y[5]).control,
    ))
}

/// The law of an extremal: its legs with their signs and durations, `mu_theta(0)`, and `theta_c`
/// represented so that `D0` lies in the branch's range (`[a, 2 pi - a]` for Right, its mirror
/// `[-(2 pi - a), -a]` for Left): the flown `D` then moves continuously between the turning
/// points.
pub fn extremal_law(
    p: &Params,
    s: &RelativeState,
    branch: Branch,
    u: &Unknowns,
    e: &Endpoint,
) -> Law {
    let m = -branch.sense.sign();
    let a = u.final_error_rad();
    let d0 = m * super::family::initial_error_rad(s, branch, u.collision_heading_rad);
    let (near, far) = (m * a, m * (TAU - a));
    let last = branch.sense.sign();
    let leg = |sign: f64, duration_s: f64| Leg {
        sign,
        duration_s,
        end_error_rad: if sign == last { near } else { far },
    };
    // The last leg's duration is what is left of the time (it carries the rounding).
    let swings = 2 * e.oscillations as usize;
    let mut legs = match branch.shape {
        Shape::Monotone => vec![leg(last, e.first_leg_s)],
        Shape::STurn => vec![leg(-last, e.first_leg_s), leg(last, e.swing_s)],
    };
    // Each oscillation: out to the far turning point and back.
    for k in 0..swings {
        let sign = if k % 2 == 0 { -last } else { last };
        legs.push(leg(sign, e.swing_s));
    }
    let flown: f64 = legs[..legs.len() - 1].iter().map(|l| l.duration_s).sum();
    if let Some(l) = legs.last_mut() {
        l.duration_s = e.time_s - flown;
    }
    let mut law = Law {
        collision_heading_rad: s.heading_rad - d0,
        costate_magnitude_spm: e.costate_magnitude_spm,
        hamiltonian: e.hamiltonian,
        initial_costate: 0.0,
        control: Control::Extremal {
            lambda: (e.costate_magnitude_spm * p.uav_speed_mps / p.control_weight).sqrt(),
            final_error_rad: a,
            hard: p.hard_bound,
        },
        legs,
    };
    law.initial_costate = law.costate_at(p, law.legs[0].sign, d0);
    law
}

/// The law of a minimum-time path; `mu_theta(0)` from `H(0) = 0` (`|mu_theta| = (1 + M v_d
/// cos theta_c - M v_u cos D0) R_c / v_u`, sign against the first turn) and `M`, `theta_c` from
/// the final straight leg, so the switching function at the start of the straight leg is a real
/// residual.
pub fn minimum_time_law(p: &Params, s: &RelativeState, path: &MinimumTimePath) -> Law {
    let vu = p.uav_speed_mps;
    let heading_end = path.arcs.iter().fold(s.heading_rad, |h, a| {
        h + a.control * vu / p.turn_radius_m * a.duration_s
    });
    // CS: the straight leg is the singular arc D = 0, so theta_c is its heading. CC: mu_theta
    // vanishes at the switch and at the end, so cos D is equal there and theta_c bisects them.
    let heading_c = match path.arcs.as_slice() {
        [_, last] if last.control != 0.0 => {
            heading_end - 0.5 * last.control * vu / p.turn_radius_m * last.duration_s
        }
        _ => heading_end,
    };
    let d_f = heading_end - heading_c;
    let closing = vu * d_f.cos() - p.carrier_speed_mps * heading_c.cos();
    let mu_m = if closing > 0.0 { 1.0 / closing } else { 0.0 };
    let d0 = s.heading_rad - heading_c;
    let h0 = 1.0 + mu_m * (p.carrier_speed_mps * heading_c.cos() - vu * d0.cos());
    let first = path.arcs.first().map_or(0.0, |a| a.control);
    Law {
        collision_heading_rad: heading_c,
        costate_magnitude_spm: mu_m,
        hamiltonian: 0.0,
        initial_costate: -first * h0 * p.turn_radius_m / vu,
        control: Control::Constant,
        legs: path
            .arcs
            .iter()
            .map(|a| Leg {
                sign: a.control,
                duration_s: a.duration_s,
                end_error_rad: 0.0,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rule's values from half the heading error against the direct forms: the turn gap
    /// against `2 sin((D - a)/2) sin((D + a)/2)` (they differ by the rounding of the half
    /// angles' sines, `~2 eps (sin(D/2) + sin(a/2))^2`), the
    /// heading's sine and cosine against the library's at `theta_c + D` (a few ulp of 1), over
    /// both turn senses and the whole range between the turning points, zero at them.
    #[test]
    fn the_rule_from_half_angles_matches_the_direct_forms() {
        let p = Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: 8.0,
            turn_radius_m: 50.0,
            control_weight: 1.5,
            hard_bound: false,
        };
        let mut checked = 0;
        for (i, a) in [1e-30, 1e-9, 1e-3, 0.4, 1.5, 2.9, 3.1]
            .into_iter()
            .enumerate()
        {
            for sign in [1.0, -1.0] {
                let law = Law {
                    collision_heading_rad: 0.3 + i as f64,
                    costate_magnitude_spm: 0.07,
                    hamiltonian: 0.0,
                    initial_costate: 0.0,
                    control: Control::Extremal {
                        lambda: 2.0,
                        final_error_rad: a,
                        hard: false,
                    },
                    legs: vec![],
                };
                // A leg towards the turning point `sign * a` from the far side.
                let leg = Leg {
                    sign: -sign,
                    duration_s: 1.0,
                    end_error_rad: sign * a,
                };
                let rule = Rule::new(&p, &law, leg, false);
                for k in 0..=200 {
                    let d = sign * (a + (TAU - 2.0 * a) * k as f64 / 200.0);
                    let z = Vector5::new(0.0, 0.0, law.collision_heading_rad + d, 0.0, 0.0);
                    let f = rule.at(&z);
                    let d = z[2] - law.collision_heading_rad;
                    // The direct form on the near half; on the far half at the mirror
                    // `2 pi - D` (`D + a` would round there), which `TAU` misplaces by
                    // `2 pi - TAU ~ 2.4e-16`: the gap's slope `sin D` times that.
                    let (m, mirror) = if d.abs() <= PI {
                        (d.abs(), 0.0)
                    } else {
                        (TAU - d.abs(), 4e-16 * d.sin().abs())
                    };
                    let direct = (2.0 * (0.5 * (m - a)).sin() * (0.5 * (m + a)).sin()).max(0.0);
                    let gap = turn_gap((0.5 * d).sin(), (0.5 * a).sin());
                    let scale = ((0.5 * d).sin().abs() + (0.5 * a).sin()).powi(2);
                    assert!(
                        (gap - direct).abs() <= 8.0 * f64::EPSILON * scale + mirror,
                        "a {a} d {d}: {gap} vs {direct}"
                    );
                    let (sn, cs) = z[2].sin_cos();
                    assert!((f.sin_heading - sn).abs() <= 4.0 * f64::EPSILON, "{d}");
                    assert!((f.cos_heading - cs).abs() <= 4.0 * f64::EPSILON, "{d}");
                    assert!((f.sin_error - d.sin()).abs() <= 4.0 * f64::EPSILON, "{d}");
                    assert_eq!(f.control, -sign * 2.0 * gap.sqrt(), "{d}");
                    checked += 1;
                }
                assert_eq!(turn_gap((0.5 * a).sin(), (0.5 * a).sin()), 0.0);
                // Past the turning point the leg has ended: held at zero.
                let past = Vector5::new(
                    0.0,
                    0.0,
                    law.collision_heading_rad + 0.5 * sign * a,
                    0.0,
                    0.0,
                );
                assert_eq!(rule.at(&past).control, 0.0);
            }
        }
        assert_eq!(checked, 7 * 2 * 201);
    }

    /// A leg ending at the far turning point `e = 2 pi - a` (a right S-turn's first leg, `a`
    /// tiny) is flown through `D / 2 = pi`, where the half-angle vector passes (-1, 0) and
    /// `atan2` jumps: the end test (the sign of `sin((D - e) / 2)` from the vector) has the
    /// control on before `e` and held at zero past it on either side of the jump, and the
    /// heading state round-trips within 2 ulp of `2 pi` away from it; a heading a whole turn
    /// off (wrapped) comes back into the range.
    #[test]
    fn a_leg_ending_near_a_full_turn_ends_where_the_half_angle_wraps() {
        let p = Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: 8.0,
            turn_radius_m: 50.0,
            control_weight: 1.5,
            hard_bound: false,
        };
        let a = 1e-6;
        let law = Law {
            collision_heading_rad: 0.4,
            costate_magnitude_spm: 0.07,
            hamiltonian: 0.0,
            initial_costate: 0.0,
            control: Control::Extremal {
                lambda: 2.0,
                final_error_rad: a,
                hard: false,
            },
            legs: vec![],
        };
        let leg = Leg {
            sign: 1.0,
            duration_s: 1.0,
            end_error_rad: TAU - a,
        };
        let rule = Rule::new(&p, &law, leg, false);
        let at = |d: f64| {
            let (sh, ch) = (0.5 * d).sin_cos();
            rule.at_half(ch, sh, 0.0).control
        };
        assert!(at(TAU - 2.0 * a) > 0.0 && at(PI) > 0.0);
        for d in [TAU - 0.5 * a, TAU, TAU + 1e-3, -TAU + 1e-3] {
            assert_eq!(at(d), 0.0, "{d}");
        }
        for d in [0.3, -2.0, PI, TAU - 1e-3, -(TAU - 1e-3)] {
            let z = Vector5::new(1.0, 2.0, law.collision_heading_rad + d, 3.0, 4.0);
            let back = law.heading_state(&law.half_state(&z));
            assert!(
                (back - z).amax() <= 2.0 * TAU * f64::EPSILON,
                "{d}: {back:?}"
            );
        }
        for d in [1e-3, 1.0, PI, TAU - 1e-3] {
            let theta = law.collision_heading_rad + d;
            for turns in [-2.0, -1.0, 0.0, 1.0] {
                let back = law.heading_in_range(&leg, theta + turns * TAU);
                assert!(
                    (back - theta).abs() <= 16.0 * f64::EPSILON,
                    "{d} {turns}: {back}"
                );
            }
        }
    }
}
