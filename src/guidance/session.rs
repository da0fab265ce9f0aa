//! A guidance session: a validated setup, then one command per telemetry message. Bad telemetry
//! is rejected with a reason and never ends the session.

use super::proportional_navigation::{DEFAULT_NAVIGATION_CONSTANT, NAVIGATION_CONSTANT_RANGE};
use super::{make_law, Command, GuidanceLaw, LawKind};
use crate::frames::{CarrierState, RelativeFrame, UavState};
use crate::problem::{
    check_carrier, check_settings, check_uav, settings_params, InvalidInput, Params, Violations,
};

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SessionSetup {
    pub min_turn_radius_m: f64,
    pub control_weight: f64,
    pub hard_control_bound: bool,
    pub law: LawKind,
    pub capture_radius_m: f64,
    /// Proportional navigation's `N`: only with that law; none means
    /// `DEFAULT_NAVIGATION_CONSTANT`.
    pub navigation_constant: Option<f64>,
}

impl SessionSetup {
    pub fn validate(&self) -> Result<Vec<String>, InvalidInput> {
        // The plan's domain (a turn radius of 1e-306 m made turn rates of 1e307 rad/s and an
        // infinite normal acceleration: found by the fuzz target `guidance_session`), and a
        // capture radius above zero: a session ends only by a capture.
        let mut v = Violations::default();
        check_settings(
            &mut v,
            "setup.",
            self.min_turn_radius_m,
            self.control_weight,
            self.capture_radius_m,
        );
        if self.capture_radius_m == 0.0 {
            v.add("setup.capture_radius_m", "must be > 0");
        }
        if let Some(n) = self.navigation_constant {
            let (lo, hi) = NAVIGATION_CONSTANT_RANGE.into_inner();
            if self.law != LawKind::ProportionalNavigation {
                v.add(
                    "setup.navigation_constant",
                    "only with LAW_PROPORTIONAL_NAVIGATION",
                );
            } else if !NAVIGATION_CONSTANT_RANGE.contains(&n) {
                v.add(
                    "setup.navigation_constant",
                    format!("must be in [{lo}, {hi}] (got {n})"),
                );
            }
        }
        let mut warnings = Vec::new();
        if v.is_empty() {
            settings_params(
                1.0,
                0.0,
                self.min_turn_radius_m,
                self.control_weight,
                self.hard_control_bound,
                &mut warnings,
            );
        }
        v.into_result(warnings)
    }
}

/// A setup checked once, with what validation decided on the client's behalf: a session trusts
/// it and checks nothing again. Only `SessionSetup::validated` makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSetup {
    setup: SessionSetup,
    warnings: Vec<String>,
}

impl ValidSetup {
    pub fn setup(&self) -> &SessionSetup {
        &self.setup
    }

    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

impl SessionSetup {
    /// Every field checked, every violation listed.
    pub fn validated(self) -> Result<ValidSetup, InvalidInput> {
        let warnings = self.validate()?;
        Ok(ValidSetup {
            setup: self,
            warnings,
        })
    }
}

/// Why a telemetry message was not used (the session goes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// A number outside its domain, named with its rule.
    #[error(transparent)]
    Invalid(InvalidInput),
    #[error("telemetry.time_s: goes backwards ({time_s} s after {last_s} s)")]
    TimeBackwards { time_s: f64, last_s: f64 },
}

/// A command in the world frame, with the telemetry time echoed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorldCommand {
    pub time_s: f64,
    pub command: Command,
}

pub struct Session {
    setup: SessionSetup,
    law: Option<(Params, Box<dyn GuidanceLaw>)>,
    start_time_s: f64,
    last_time_s: Option<f64>,
}

impl Session {
    pub fn new(setup: SessionSetup) -> Result<(Self, Vec<String>), InvalidInput> {
        let valid = setup.validated()?;
        Ok((Self::from_valid(&valid), valid.warnings))
    }

    /// A session from a setup validated before (`SessionSetup::validated`).
    pub fn from_valid(valid: &ValidSetup) -> Self {
        Self {
            setup: valid.setup,
            law: None,
            start_time_s: 0.0,
            last_time_s: None,
        }
    }

    pub fn setup(&self) -> &SessionSetup {
        &self.setup
    }

    /// Whether the next step will search every extremal (`GuidanceLaw::next_step_searches`; the
    /// optimal-feedback law's first step does).
    pub fn next_step_searches(&self) -> bool {
        match &self.law {
            Some((_, law)) => law.next_step_searches(),
            None => self.setup.law == LawKind::OptimalFeedback,
        }
    }

    /// One telemetry message. `Err` is a rejection: the message was not used; why.
    pub fn step(
        &mut self,
        time_s: f64,
        uav: &UavState,
        carrier: &CarrierState,
    ) -> Result<WorldCommand, Rejection> {
        let mut v = Violations::default();
        v.finite("telemetry.time_s", time_s);
        check_uav(&mut v, "telemetry.uav", uav);
        check_carrier(&mut v, "telemetry.carrier", carrier);
        v.into_result(()).map_err(Rejection::Invalid)?;
        if let Some(last_s) = self.last_time_s {
            if time_s < last_s {
                return Err(Rejection::TimeBackwards { time_s, last_s });
            }
        }
        // What the settings decided on the client's behalf was said once, at the setup.
        let mut ignored = Vec::new();
        let s = &self.setup;
        let params = settings_params(
            uav.speed_mps,
            carrier.speed_mps(),
            s.min_turn_radius_m,
            s.control_weight,
            s.hard_control_bound,
            &mut ignored,
        );
        let frame = RelativeFrame::of(carrier);
        let rel = frame.to_relative(uav, carrier);
        // A law depends on the vehicles' speeds: a law that cannot take new ones starts afresh.
        let keep = match &mut self.law {
            Some((p, _)) if *p == params => true,
            Some((p, law)) => {
                let retuned = law.retune(params);
                if retuned {
                    *p = params;
                }
                retuned
            }
            None => false,
        };
        if !keep {
            let n = s.navigation_constant.unwrap_or(DEFAULT_NAVIGATION_CONSTANT);
            let law = make_law(s.law, params, s.capture_radius_m, n, &rel);
            self.law = Some((params, law));
            self.start_time_s = time_s;
        }
        self.last_time_s = Some(time_s);
        let (_, law) = self.law.as_mut().expect("built above");
        let mut command = law.command(time_s - self.start_time_s, &rel);
        command.commanded_heading_rad = frame.heading_to_world(command.commanded_heading_rad);
        Ok(WorldCommand { time_s, command })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::Phase;
    use nalgebra::Vector2;

    fn setup(law: LawKind) -> SessionSetup {
        SessionSetup {
            min_turn_radius_m: 50.0,
            control_weight: 1.0,
            hard_control_bound: true,
            law,
            capture_radius_m: 5.0,
            navigation_constant: None,
        }
    }

    #[test]
    fn rejects_bad_telemetry_and_goes_on() {
        let (mut s, _) = Session::new(setup(LawKind::SptClosedLoop)).unwrap();
        let uav = UavState {
            position_m: Vector2::zeros(),
            heading_rad: 0.0,
            speed_mps: 20.0,
        };
        let carrier = CarrierState {
            position_m: Vector2::new(1000.0, 0.0),
            velocity_mps: Vector2::new(10.0, 0.0),
        };
        let c = s.step(1.0, &uav, &carrier).unwrap();
        assert_eq!(c.command.phase, Phase::OnCourse);
        assert!((c.command.time_to_go_s - 100.0).abs() < 1e-9);
        let bad = UavState {
            speed_mps: f64::NAN,
            ..uav
        };
        assert!(s
            .step(2.0, &bad, &carrier)
            .unwrap_err()
            .to_string()
            .contains("telemetry.uav.speed_mps"));
        assert_eq!(
            s.step(0.5, &uav, &carrier).unwrap_err().to_string(),
            "telemetry.time_s: goes backwards (0.5 s after 1 s)"
        );
        assert!(s.step(2.0, &uav, &carrier).is_ok());
    }

    #[test]
    fn setup_numbers_stay_in_the_plan_s_domain() {
        let mut tiny = setup(LawKind::SptClosedLoop);
        tiny.min_turn_radius_m = 1e-306;
        tiny.control_weight = 1e300;
        let e = Session::new(tiny).err().unwrap();
        let fields: Vec<&str> = e.violations.iter().map(|v| v.field.as_str()).collect();
        assert_eq!(
            fields,
            ["setup.limits.min_turn_radius_m", "setup.control_weight"]
        );
        let mut negative = setup(LawKind::SptClosedLoop);
        negative.capture_radius_m = -1.0;
        // One violation a field, not one a rule.
        assert_eq!(Session::new(negative).err().unwrap().violations.len(), 1);
    }

    #[test]
    fn bad_setup_names_fields() {
        let mut bad = setup(LawKind::OptimalFeedback);
        bad.capture_radius_m = 0.0;
        bad.min_turn_radius_m = f64::NAN;
        let e = Session::new(bad).err().unwrap();
        assert_eq!(e.violations.len(), 2);
    }
}
