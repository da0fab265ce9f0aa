//! A closed-loop flight in the world frame: a guidance session flies the UAV (kinematic or
//! point-mass model) against a carrier at constant speed, straight or turning at a constant
//! rate, one sample per guidance period.

use super::closed_loop::segment_min_range;
use crate::dynamics::point_mass::{Actuation, PointMassState, Vehicle};
use crate::feasibility::collision_course;
use crate::frames::{chord_scan, CarrierState, UavState};
use crate::guidance::session::{Session, SessionSetup, Telemetry, ValidSetup};
use crate::guidance::timing::Arrival;
use crate::guidance::{Command, LawKind, Phase};
use crate::problem::{check_carrier, check_carrier_turn_rate, check_uav, InvalidInput, Violations};
use nalgebra::{Vector2, Vector4};

/// Most samples one simulation may produce: the flight ends (`TimeLimit`) at this many samples
/// whatever its period and duration.
pub const MAX_SIMULATION_SAMPLES: f64 = 100_000.0;
/// The shortest sample period (10 kHz): a shorter one resolves nothing the vehicles do, and one
/// near the smallest double would underflow the time step.
pub const MIN_SAMPLE_PERIOD_S: f64 = 1e-4;
/// RK4 sub-steps per sample period.
const SUBSTEPS: usize = 10;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Model {
    Kinematic,
    PointMass(Vehicle),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationRequest {
    pub uav: UavState,
    pub carrier: CarrierState,
    pub setup: SessionSetup,
    pub model: Model,
    pub sample_period_s: f64,
    /// 0: three times the collision-course time plus two full turns.
    pub max_duration_s: f64,
    /// The carrier turns at this rate, rad/s counter-clockwise (0: straight); the telemetry
    /// says so.
    pub carrier_turn_rate_radps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SimulationEnd {
    Captured,
    ClosestApproach,
    TimeLimit,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimulationSample {
    pub time_s: f64,
    pub uav: UavState,
    pub carrier: CarrierState,
    /// The carrier's turn rate, rad/s (0: straight).
    pub carrier_turn_rate_radps: f64,
    pub command: Command,
    pub range_m: f64,
    pub end: Option<SimulationEnd>,
    pub actuation: Option<Actuation>,
}

/// Yields samples until the flight ends; the last one carries the end.
pub struct Simulation {
    session: Session,
    model: Model,
    period_s: f64,
    max_duration_s: f64,
    t_s: f64,
    uav: UavState,
    speed_ref_mps: f64,
    carrier: CarrierState,
    carrier0: CarrierState,
    carrier_turn_rate_radps: f64,
    min_range_m: f64,
    initial_range_m: f64,
    done: bool,
    pending: Option<SimulationSample>,
    samples: u64,
}

/// A simulation request checked once (its setup with it): a simulation trusts it and checks
/// nothing again. Only `SimulationRequest::validated` makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSimulationRequest {
    request: SimulationRequest,
    setup: ValidSetup,
}

impl ValidSimulationRequest {
    pub fn request(&self) -> &SimulationRequest {
        &self.request
    }

    pub fn setup(&self) -> &ValidSetup {
        &self.setup
    }
}

impl SimulationRequest {
    /// Every field checked (the setup's named as the request's), every violation listed.
    pub fn validated(self) -> Result<ValidSimulationRequest, InvalidInput> {
        let mut v = Violations::default();
        check_uav(&mut v, "uav", &self.uav);
        check_carrier(&mut v, "carrier", &self.carrier);
        check_carrier_turn_rate(
            &mut v,
            "carrier.turn_rate_radps",
            self.carrier_turn_rate_radps,
        );
        let setup = match self.setup.validated() {
            Ok(setup) => Some(setup),
            Err(e) => {
                for f in e.violations {
                    v.add(f.field.trim_start_matches("setup."), f.rule);
                }
                None
            }
        };
        if v.finite("sample_period_s", self.sample_period_s)
            && self.sample_period_s < MIN_SAMPLE_PERIOD_S
        {
            v.add(
                "sample_period_s",
                format!("must be >= {MIN_SAMPLE_PERIOD_S} s"),
            );
        }
        v.non_negative("max_duration_s", self.max_duration_s);
        if v.is_empty() && self.max_duration_s / self.sample_period_s > MAX_SIMULATION_SAMPLES {
            v.add(
                "max_duration_s",
                format!("must be at most {MAX_SIMULATION_SAMPLES} sample periods"),
            );
        }
        v.into_result(())?;
        Ok(ValidSimulationRequest {
            request: self,
            setup: setup.expect("no violation: the setup is valid"),
        })
    }
}

impl Simulation {
    pub fn new(req: &SimulationRequest) -> Result<Self, InvalidInput> {
        Ok(Self::from_valid(&req.validated()?))
    }

    /// A simulation of a request validated before (`SimulationRequest::validated`).
    pub fn from_valid(valid: &ValidSimulationRequest) -> Self {
        let req = &valid.request;
        let session = Session::from_valid(&valid.setup);
        // A simulation's samples have no place for them: logged.
        for w in valid.setup.warnings() {
            tracing::info!(warning = %w, "simulation setup");
        }
        let rel = req.carrier.position_m - req.uav.position_m;
        let r0 = rel.norm();
        let max_duration_s = if req.max_duration_s > 0.0 {
            req.max_duration_s
        } else {
            let vu = req.uav.speed_mps.max(1e-9);
            let course = collision_course(vu, req.carrier.speed_mps(), r0, 0.0)
                .map(|c| c.time_s)
                .unwrap_or(r0 / vu);
            // A turning carrier that escapes on its line comes round: its chord scan's horizon.
            let circle = chord_scan(
                vu,
                req.carrier.speed_mps(),
                r0,
                req.setup.min_turn_radius_m,
                req.carrier_turn_rate_radps,
            )
            .map_or(0.0, |(horizon_s, _)| horizon_s);
            (3.0 * course + 4.0 * std::f64::consts::TAU * req.setup.min_turn_radius_m / vu + 1.0)
                .max(circle)
                .min(MAX_SIMULATION_SAMPLES * req.sample_period_s)
        };
        Self {
            session,
            model: req.model,
            period_s: req.sample_period_s,
            max_duration_s,
            t_s: 0.0,
            uav: req.uav,
            speed_ref_mps: req.uav.speed_mps,
            carrier: req.carrier,
            carrier0: req.carrier,
            carrier_turn_rate_radps: req.carrier_turn_rate_radps,
            min_range_m: r0,
            initial_range_m: r0,
            done: false,
            pending: None,
            samples: 0,
        }
    }

    fn sample(
        &self,
        command: Command,
        end: Option<SimulationEnd>,
        actuation: Option<Actuation>,
    ) -> SimulationSample {
        SimulationSample {
            time_s: self.t_s,
            uav: self.uav,
            carrier: self.carrier,
            carrier_turn_rate_radps: self.carrier_turn_rate_radps,
            range_m: (self.carrier.position_m - self.uav.position_m).norm(),
            command,
            end,
            actuation,
        }
    }

    /// Advances one period under `command`; returns whether capture happened on the way.
    fn advance(
        &mut self,
        turn_rate_radps: f64,
        capture_radius_m: f64,
    ) -> (bool, Option<Actuation>) {
        let h = self.period_s / SUBSTEPS as f64;
        let mut last_act = None;
        for _ in 0..SUBSTEPS {
            let before = self.carrier.position_m - self.uav.position_m;
            match self.model {
                Model::Kinematic => {
                    let v = self.uav.speed_mps;
                    let f = |_t: f64, y: &nalgebra::Vector3<f64>| {
                        nalgebra::Vector3::new(v * y.z.cos(), v * y.z.sin(), turn_rate_radps)
                    };
                    let y0 = nalgebra::Vector3::new(
                        self.uav.position_m.x,
                        self.uav.position_m.y,
                        self.uav.heading_rad,
                    );
                    let y1 = crate::dynamics::integrators::rk4_step(&f, 0.0, &y0, h);
                    self.uav.position_m = Vector2::new(y1.x, y1.y);
                    self.uav.heading_rad = y1.z;
                }
                Model::PointMass(vehicle) => {
                    let s: PointMassState = Vector4::new(
                        self.uav.position_m.x,
                        self.uav.position_m.y,
                        self.uav.heading_rad,
                        self.uav.speed_mps,
                    );
                    let act = vehicle.autopilot(&s, turn_rate_radps, self.speed_ref_mps);
                    let s1 = vehicle.step(&s, &act, h);
                    self.uav = UavState {
                        position_m: Vector2::new(s1.x, s1.y),
                        heading_rad: s1.z,
                        speed_mps: crate::dynamics::point_mass::speed_mps(&s1),
                    };
                    last_act = Some(match last_act {
                        Some(Actuation {
                            thrust_limited,
                            angle_limited,
                            ..
                        }) => Actuation {
                            thrust_limited: thrust_limited || act.thrust_limited,
                            angle_limited: angle_limited || act.angle_limited,
                            ..act
                        },
                        None => act,
                    });
                }
            }
            self.t_s += h;
            self.carrier = self.carrier0.on_arc(self.carrier_turn_rate_radps, self.t_s);
            let after = self.carrier.position_m - self.uav.position_m;
            let (r, _) = segment_min_range(before, after);
            self.min_range_m = self.min_range_m.min(r);
            if r <= capture_radius_m {
                return (true, last_act);
            }
        }
        (false, last_act)
    }
}

impl Iterator for Simulation {
    type Item = SimulationSample;

    fn next(&mut self) -> Option<SimulationSample> {
        if let Some(p) = self.pending.take() {
            return Some(p);
        }
        if self.done {
            return None;
        }
        let telemetry = Telemetry {
            time_s: self.t_s,
            uav: self.uav,
            carrier: self.carrier,
            carrier_velocity_measured: true,
            actuation_latency_s: None,
            carrier_turn_rate_radps: (self.carrier_turn_rate_radps != 0.0)
                .then_some(self.carrier_turn_rate_radps),
        };
        let cmd = match self
            .session
            .step_telemetry(&telemetry, Arrival::at_measurement(self.t_s))
        {
            Ok(c) => c.command,
            // The simulator only sends finite, ordered telemetry; a rejection means the model
            // itself went wrong (for instance the point-mass speed fell to zero).
            Err(_) => {
                self.done = true;
                let c = Command::captured(
                    &crate::problem::Params {
                        uav_speed_mps: 1.0,
                        carrier_speed_mps: 0.0,
                        turn_radius_m: 1.0,
                        control_weight: 1.0,
                        hard_bound: true,
                    },
                    &crate::frames::RelativeState {
                        x_m: 0.0,
                        y_m: 0.0,
                        heading_rad: 0.0,
                    },
                );
                return Some(self.sample(
                    Command {
                        phase: Phase::NoIntercept,
                        detail: Some("the model left its valid range".into()),
                        ..c
                    },
                    Some(SimulationEnd::TimeLimit),
                    None,
                ));
            }
        };
        let range = (self.carrier.position_m - self.uav.position_m).norm();
        if cmd.phase == Phase::Captured {
            self.done = true;
            return Some(self.sample(cmd, Some(SimulationEnd::Captured), None));
        }
        // Closest approach: the range has grown well past its minimum. Not against a turning
        // carrier, whose range to a UAV that will meet it may grow for most of a circle first:
        // that flight ends at the capture or at its duration.
        if range > self.min_range_m + 0.05 * self.initial_range_m
            && cmd.phase != Phase::Aligning
            && self.carrier_turn_rate_radps == 0.0
        {
            self.done = true;
            return Some(self.sample(cmd, Some(SimulationEnd::ClosestApproach), None));
        }
        self.samples += 1;
        if self.t_s >= self.max_duration_s || self.samples as f64 >= MAX_SIMULATION_SAMPLES {
            self.done = true;
            return Some(self.sample(cmd, Some(SimulationEnd::TimeLimit), None));
        }
        let capture = self.session.setup().capture_radius_m;
        let here = self.sample(cmd.clone(), None, None);
        let (captured, act) = self.advance(cmd.turn_rate_radps, capture);
        let here = SimulationSample {
            actuation: act,
            ..here
        };
        if captured {
            self.done = true;
            let mut c = cmd;
            c.phase = Phase::Captured;
            self.pending = Some(self.sample(c, Some(SimulationEnd::Captured), None));
        }
        Some(here)
    }
}

impl Simulation {
    pub fn law(&self) -> LawKind {
        self.session.setup().law
    }

    /// The longest the flight may last (the request's, or the default from the geometry).
    pub fn max_duration_s(&self) -> f64 {
        self.max_duration_s
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A flight that captures: the UAV 400 m from a slower carrier, 0.1 s samples.
    pub(crate) fn req(model: Model, law: LawKind) -> SimulationRequest {
        SimulationRequest {
            uav: UavState {
                position_m: Vector2::zeros(),
                heading_rad: 1.0,
                speed_mps: 15.0,
            },
            carrier: CarrierState {
                position_m: Vector2::new(400.0, 50.0),
                velocity_mps: Vector2::new(6.0, 0.0),
            },
            setup: SessionSetup {
                min_turn_radius_m: 40.0,
                control_weight: 2.0,
                hard_control_bound: true,
                law,
                capture_radius_m: 2.0,
                navigation_constant: None,
                telemetry: Default::default(),
            },
            model,
            sample_period_s: 0.1,
            max_duration_s: 0.0,
            carrier_turn_rate_radps: 0.0,
        }
    }

    #[test]
    fn a_request_is_validated_once_with_its_setup() {
        let mut r = req(Model::Kinematic, LawKind::SptClosedLoop);
        let valid = r.validated().unwrap();
        assert_eq!(valid.request(), &r);
        assert_eq!(valid.setup().setup(), &r.setup);
        // The setup's fields are named as the request's.
        r.setup.capture_radius_m = 0.0;
        r.sample_period_s = -1.0;
        let fields: Vec<String> = r
            .validated()
            .unwrap_err()
            .violations
            .into_iter()
            .map(|v| v.field)
            .collect();
        assert_eq!(fields, ["capture_radius_m", "sample_period_s"]);
    }

    #[test]
    fn kinematic_and_point_mass_flights_capture() {
        for model in [Model::Kinematic, Model::PointMass(Vehicle::default())] {
            for law in [LawKind::SptClosedLoop, LawKind::OptimalFeedback] {
                let samples: Vec<_> = Simulation::new(&req(model, law)).unwrap().collect();
                let last = samples.last().unwrap();
                assert_eq!(
                    last.end,
                    Some(SimulationEnd::Captured),
                    "{model:?} {law:?}: range {}",
                    last.range_m
                );
                assert!(samples[..samples.len() - 1].iter().all(|s| s.end.is_none()));
                if let Model::PointMass(_) = model {
                    // The autopilot held the speed.
                    assert!(samples.iter().all(|s| (s.uav.speed_mps - 15.0).abs() < 0.5));
                }
            }
        }
    }
}
