//! The Monte Carlo of guidance in the real world (issue 10, item 6): scenarios of the property
//! domain (`examples::domain_case`) flown by each law with noisy carrier positions, telemetry at
//! a rate, an actuation latency, a turning carrier and the carrier's estimator in the loop,
//! against the noise-free optimum of the same scenario (the exact plan; against a turning
//! carrier, the plan against its arc's tangent at the intercept, `planner::plan_turning`).
//!
//! Per flight: every period the carrier's position is measured with Gaussian noise (its velocity
//! is not measured: the estimator infers it), the UAV's state exactly; the session (told the
//! latency, estimating the carrier) returns a command, which the UAV flies from the measurement
//! time plus the latency until the next one acts. The flown cost is `t + beta integral c^2` of
//! the control flown, to the capture (range within `CAPTURE_RADIUS_M`, the true carrier).

use super::closed_loop::segment_min_range;
use super::scenario::Model;
use crate::dynamics::point_mass::{self, PointMassState};
use crate::estimation::EstimatorSettings;
use crate::examples::{domain_case, Draws};
use crate::frames::{CarrierState, UavState};
use crate::guidance::session::{Session, SessionSetup, Telemetry};
use crate::guidance::timing::{Arrival, TelemetrySettings};
use crate::guidance::LawKind;
use crate::planner::{self, Method, PlanRequest};
use crate::problem::Scenario;
use nalgebra::{Vector2, Vector4};

/// The range that counts as a landing, m (the domain's ranges are 1000 m).
pub const CAPTURE_RADIUS_M: f64 = 1.0;
/// Integration steps per guidance period.
const SUBSTEPS: usize = 10;

/// The conditions a flight draws from, each uniformly from its range (a point where both ends
/// are equal); the turn rate's sign is drawn too.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Conditions {
    pub rate_hz: (f64, f64),
    pub position_noise_m: (f64, f64),
    pub latency_s: (f64, f64),
    pub turn_rate_deg_s: (f64, f64),
    pub filter: FilterTuning,
}

impl Conditions {
    /// The full ranges: 10-50 Hz, 0-5 m, 0-300 ms, 0-10 deg/s.
    pub const FULL: Self = Self {
        rate_hz: (10.0, 50.0),
        position_noise_m: (0.0, 5.0),
        latency_s: (0.0, 0.3),
        turn_rate_deg_s: (0.0, 10.0),
        filter: FilterTuning::Matched,
    };
    /// The goal's condition: 1 m, 100 ms, 20 Hz, a carrier turning at up to 3 deg/s.
    pub const GOAL: Self = Self {
        rate_hz: (20.0, 20.0),
        position_noise_m: (1.0, 1.0),
        latency_s: (0.1, 0.1),
        turn_rate_deg_s: (0.0, 3.0),
        filter: FilterTuning::Matched,
    };
}

/// What the carrier's estimator is told of the carrier's motion (its position noise it is told
/// in either case).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, clap::ValueEnum)]
pub enum FilterTuning {
    /// The truth's own statistics: the simulated carrier flies one circle (or line) at a
    /// constant speed and never switches, so the modes never switch (`mean_sojourn_s`
    /// infinite) and the process noise is a floor (`MATCHED_ACCEL_PSD`,
    /// `MATCHED_TURN_RATE_PSD`), not zero, so that the filter stays open to its own errors.
    #[default]
    Matched,
    /// `EstimatorSettings::default()`: a carrier that accelerates (0.1 m^2/s^3) and switches
    /// between straight and turning every 20 s on average. On this truth the mixing pulls the
    /// turn model's rate towards the straight model's zero every step, and a slow turn is
    /// predicted minutes ahead with a fraction of its rate.
    Defaults,
}

/// The matched filter's process noise floors. The simulated carrier has none; a floor keeps the
/// covariance from collapsing and the filter open to its own linearisation, and beyond that is
/// a loss: it is the belief that the motion wanders, so the filter forgets old positions and its
/// turn rate wanders with the noise. Each is sized so that the drift it stands for over 100 s
/// (about a flight's time to go) is about a metre at 20 m/s: `sqrt(q_a tau^3 / 3)` for the
/// acceleration, `v sqrt(q_w tau^5 / 20)` for the turn rate. The floors before (1e-3 and 1e-7,
/// sized to what 1 m of noise resolves in one second) stood for 18 m and 140 m over 100 s: the
/// estimated turn rate wandered 2-3% about its truth, and a flight saturated at its bound for
/// minutes lost its root (domain case 0, `a_flight_saturated_for_minutes_lands`).
pub const MATCHED_ACCEL_PSD: f64 = 3e-6;
pub const MATCHED_TURN_RATE_PSD: f64 = 5e-12;

impl FilterTuning {
    pub fn settings(self) -> EstimatorSettings {
        match self {
            Self::Matched => EstimatorSettings {
                accel_psd: MATCHED_ACCEL_PSD,
                turn_rate_psd: MATCHED_TURN_RATE_PSD,
                mean_sojourn_s: f64::INFINITY,
                ..Default::default()
            },
            Self::Defaults => EstimatorSettings::default(),
        }
    }
}

/// One flight's drawn condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Condition {
    pub rate_hz: f64,
    pub position_noise_m: f64,
    pub latency_s: f64,
    pub turn_rate_radps: f64,
    /// The run's, not drawn.
    #[serde(skip)]
    pub filter: FilterTuning,
}

/// How one flight went.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Flight {
    pub scenario: u64,
    pub law: LawKind,
    pub condition: Condition,
    /// The noise-free optimum's cost; none when the scenario has no intercept or its plan
    /// failed (`plan_failed`), and the flight is not flown.
    pub optimum_cost: Option<f64>,
    /// The optimum's plan failed (not converged, or a turning carrier's time not settled):
    /// counted apart from the scenarios without an intercept.
    pub plan_failed: bool,
    pub captured: bool,
    pub flown_time_s: f64,
    pub flown_cost: f64,
}

impl Flight {
    /// Flown cost over the optimum's, for a captured flight.
    pub fn cost_ratio(&self) -> Option<f64> {
        match (self.captured, self.optimum_cost) {
            (true, Some(j)) if j > 0.0 => Some(self.flown_cost / j),
            _ => None,
        }
    }
}

/// The scenario of domain case `seed` in the world frame: the UAV at the origin, the carrier's
/// course along +x.
pub fn world_scenario(seed: u64) -> Scenario {
    let (p, s) = domain_case(seed);
    Scenario {
        uav: UavState {
            position_m: Vector2::zeros(),
            heading_rad: s.heading_rad,
            speed_mps: p.uav_speed_mps,
        },
        carrier: CarrierState {
            position_m: Vector2::new(s.x_m, s.y_m),
            velocity_mps: Vector2::new(p.carrier_speed_mps, 0.0),
        },
        min_turn_radius_m: p.turn_radius_m,
        control_weight: p.control_weight,
        hard_control_bound: p.hard_bound,
        capture_radius_m: CAPTURE_RADIUS_M,
    }
}

/// The condition of scenario `seed` (the same for every law).
pub fn draw_condition(conditions: &Conditions, seed: u64, run_seed: u64) -> Condition {
    let mut d = Draws(seed.wrapping_mul(0xA24B_AED4_963E_E407) ^ run_seed);
    let mut within = |(lo, hi): (f64, f64)| lo + (hi - lo) * d.uniform();
    let sign = if within((0.0, 1.0)) < 0.5 { -1.0 } else { 1.0 };
    Condition {
        rate_hz: within(conditions.rate_hz),
        position_noise_m: within(conditions.position_noise_m),
        latency_s: within(conditions.latency_s),
        turn_rate_radps: sign * within(conditions.turn_rate_deg_s).to_radians(),
        filter: conditions.filter,
    }
}

/// The noise-free optimum of a scenario against the carrier turning at `turn_rate`.
pub fn optimum_cost(sc: &Scenario, turn_rate: f64) -> Result<f64, planner::PlanError> {
    let req = PlanRequest {
        scenario: Scenario {
            capture_radius_m: 0.0,
            ..*sc
        },
        method: Method::Auto,
        trajectory_samples: 0,
        compare_with_optimal: false,
        carrier_turn_rate_radps: turn_rate,
        earliest_capture_time_s: None,
    };
    planner::plan(&req).map(|p| p.cost)
}

/// Flies scenario `seed` with `law` under `condition` (noise drawn from `noise_seed`).
pub fn fly(seed: u64, law: LawKind, condition: Condition, model: Model, noise_seed: u64) -> Flight {
    fly_with(seed, law, condition, model, noise_seed, true)
}

/// `fly`, with or without the estimator (without: the carrier's true velocity is sent).
pub fn fly_with(
    seed: u64,
    law: LawKind,
    condition: Condition,
    model: Model,
    noise_seed: u64,
    estimate: bool,
) -> Flight {
    let sc = world_scenario(seed);
    let w = condition.turn_rate_radps;
    let optimum = optimum_cost(&sc, w);
    let mut flight = Flight {
        scenario: seed,
        law,
        condition,
        optimum_cost: optimum.as_ref().ok().copied(),
        plan_failed: matches!(&optimum, Err(e) if !matches!(e, planner::PlanError::NoIntercept(_))),
        captured: false,
        flown_time_s: 0.0,
        flown_cost: 0.0,
    };
    let Ok(j_opt) = optimum else {
        return flight;
    };
    let setup = SessionSetup {
        min_turn_radius_m: sc.min_turn_radius_m,
        control_weight: sc.control_weight,
        hard_control_bound: sc.hard_control_bound,
        law,
        capture_radius_m: CAPTURE_RADIUS_M,
        navigation_constant: None,
        telemetry: TelemetrySettings {
            actuation_latency_s: condition.latency_s,
            carrier_estimation: estimate.then_some(EstimatorSettings {
                // The filter is told the noise (a floor keeps noise-free positions usable).
                position_sigma_m: condition.position_noise_m.max(0.05),
                ..condition.filter.settings()
            }),
            ..Default::default()
        },
    };
    let Ok((mut session, _)) = Session::new(setup) else {
        return flight;
    };
    let mut noise = Draws(noise_seed ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let period = 1.0 / condition.rate_hz;
    let h = period / SUBSTEPS as f64;
    // Long enough for any law that lands: twice the optimum (at least its time) and a minute.
    let t_max = 2.0 * j_opt + 60.0;
    let beta = sc.control_weight;
    let (mut uav, mut t) = (sc.uav, 0.0);
    let mut pm: PointMassState = Vector4::new(0.0, 0.0, sc.uav.heading_rad, sc.uav.speed_mps);
    // Commands waiting to act: (from when, control, turn rate).
    let mut pending: Vec<(f64, f64, f64)> = vec![];
    let (mut control, mut turn_rate) = (0.0, 0.0);
    let mut cost_integral = 0.0;
    while t < t_max {
        let carrier = sc.carrier.on_arc(w, t);
        let measured = CarrierState {
            position_m: carrier.position_m
                + condition.position_noise_m * Vector2::new(noise.normal(), noise.normal()),
            velocity_mps: if estimate {
                Vector2::zeros()
            } else {
                carrier.velocity_mps
            },
        };
        let msg = Telemetry {
            time_s: t,
            uav,
            carrier: measured,
            carrier_velocity_measured: !estimate,
            actuation_latency_s: None,
            carrier_turn_rate_radps: (!estimate && w != 0.0).then_some(w),
        };
        let got = session.step_telemetry(&msg, Arrival::at_measurement(t));
        if let Ok(c) = got {
            pending.push((c.valid_from_s, c.command.control, c.command.turn_rate_radps));
        }
        for _ in 0..SUBSTEPS {
            // The latest command whose time has come acts.
            while let Some(&(from, c, r)) = pending.first() {
                if from > t + 1e-12 {
                    break;
                }
                (control, turn_rate) = (c, r);
                pending.remove(0);
            }
            let before = sc.carrier.on_arc(w, t).position_m - uav.position_m;
            match model {
                Model::Kinematic => {
                    uav = crate::guidance::timing::predict_uav(
                        &uav,
                        turn_rate * sc.min_turn_radius_m / uav.speed_mps.max(1e-9),
                        sc.min_turn_radius_m,
                        h,
                    );
                }
                Model::PointMass(vehicle) => {
                    let act = vehicle.autopilot(&pm, turn_rate, sc.uav.speed_mps);
                    pm = vehicle.step(&pm, &act, h);
                    uav = UavState {
                        position_m: Vector2::new(pm.x, pm.y),
                        heading_rad: pm.z,
                        speed_mps: point_mass::speed_mps(&pm),
                    };
                }
            }
            cost_integral += control * control * h;
            t += h;
            let after = sc.carrier.on_arc(w, t).position_m - uav.position_m;
            let (r, _) = segment_min_range(before, after);
            if r <= CAPTURE_RADIUS_M {
                flight.captured = true;
                flight.flown_time_s = t;
                flight.flown_cost = t + beta * cost_integral;
                return flight;
            }
        }
    }
    flight.flown_time_s = t;
    flight.flown_cost = t + beta * cost_integral;
    flight
}

/// One law's results under the runs' conditions.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LawSummary {
    pub law: LawKind,
    /// Flights of scenarios with an intercept.
    pub feasible: usize,
    pub captured: usize,
    pub median_cost_ratio: f64,
    pub p90_cost_ratio: f64,
}

/// The summary per law, and for the optimal law the share of scenarios where both it and
/// proportional navigation captured in which it flew cheaper.
pub fn summarise(flights: &[Flight]) -> (Vec<LawSummary>, Option<f64>) {
    let mut laws: Vec<LawKind> = vec![];
    for f in flights {
        if !laws.contains(&f.law) {
            laws.push(f.law);
        }
    }
    let quantile = |v: &mut Vec<f64>, q: f64| {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    };
    let summaries = laws
        .iter()
        .map(|&law| {
            let mine: Vec<&Flight> = flights
                .iter()
                .filter(|f| f.law == law && f.optimum_cost.is_some())
                .collect();
            let mut ratios: Vec<f64> = mine.iter().filter_map(|f| f.cost_ratio()).collect();
            LawSummary {
                law,
                feasible: mine.len(),
                captured: mine.iter().filter(|f| f.captured).count(),
                median_cost_ratio: quantile(&mut ratios, 0.5),
                p90_cost_ratio: quantile(&mut ratios, 0.9),
            }
        })
        .collect();
    let cost = |law: LawKind, s: u64| {
        flights
            .iter()
            .find(|f| f.law == law && f.scenario == s)
            .and_then(|f| f.cost_ratio())
    };
    let both: Vec<(f64, f64)> = flights
        .iter()
        .filter(|f| f.law == LawKind::OptimalFeedback)
        .filter_map(|f| {
            Some((
                cost(LawKind::OptimalFeedback, f.scenario)?,
                cost(LawKind::ProportionalNavigation, f.scenario)?,
            ))
        })
        .collect();
    let cheaper = (!both.is_empty())
        .then(|| both.iter().filter(|(o, p)| o < p).count() as f64 / both.len() as f64);
    (summaries, cheaper)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flight_is_reproducible_and_lands_without_noise() {
        // Seeded: the same flight twice; and with no noise, latency or turn the optimal law
        // flies within a few percent of the optimum (the 20 Hz held command and the estimator's
        // start cost a little).
        let calm = Condition {
            rate_hz: 20.0,
            position_noise_m: 0.0,
            latency_s: 0.0,
            turn_rate_radps: 0.0,
            filter: FilterTuning::Matched,
        };
        let seed = (0..50)
            .find(|&s| optimum_cost(&world_scenario(s), 0.0).is_ok_and(|j| j < 100.0))
            .unwrap();
        let a = fly(seed, LawKind::OptimalFeedback, calm, Model::Kinematic, 1);
        let b = fly(seed, LawKind::OptimalFeedback, calm, Model::Kinematic, 1);
        assert_eq!(a, b);
        assert!(a.captured, "{a:?}");
        let ratio = a.cost_ratio().unwrap();
        assert!((0.999..1.05).contains(&ratio), "{a:?}");
    }

    #[test]
    fn a_flight_saturated_for_minutes_lands() {
        // Domain case 0 under the goal's conditions (seed 1): a 1,423 m turn radius and the
        // carrier circling inside it at 1.33 deg/s; the optimum (J 370.5, 341 s) turns at the
        // hard bound for most of the flight, so no authority is left to correct a carrier
        // predicted off its arc. With the matched filter's floors before (1e-3, 1e-7) the
        // estimated turn rate wandered 2-3% about its truth, the root was gone after 180 s and
        // the flight missed to its end (the next capture, a circle later, would cost about 1.7
        // times the optimum). It now lands at 1.0007; flown on the true carrier velocity and
        // rate it lands at 1.0004. The bound is the goal's median, 1.02.
        let condition = draw_condition(&Conditions::GOAL, 0, 1);
        let f = fly(0, LawKind::OptimalFeedback, condition, Model::Kinematic, 1);
        assert!(f.captured, "{f:?}");
        assert!(f.cost_ratio().unwrap() < 1.02, "{f:?}");
    }

    #[test]
    fn optimal_feedback_searches_again_when_its_follow_fails_near_the_end() {
        // Domain case 153 under the goal's conditions (seed 1): a 526 m turn radius (a turn time
        // constant of 26 s) and a carrier turning at 0.65 deg/s. The follow fails for the last
        // 15 s of the approach; holding the closed-loop SPT command through them (it was held
        // for the whole time constant) passed the carrier 4.4 m off. Searching again after
        // `HOLD_MAX_S` lands at 1.038 times the noise-free optimum. The bound is 1.10 (the
        // goal's p90 is 1.08): a capture after passing, a root a circle later, costs more than
        // twice the optimum.
        let condition = draw_condition(&Conditions::GOAL, 153, 1);
        let f = fly(
            153,
            LawKind::OptimalFeedback,
            condition,
            Model::Kinematic,
            1,
        );
        assert!(f.captured, "{f:?}");
        assert!(f.cost_ratio().unwrap() < 1.10, "{f:?}");
    }
}
