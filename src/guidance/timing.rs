//! Telemetry in time: how old a message is when it arrives, and where both vehicles will be when
//! the command computed from it acts (the measurement time plus the actuation latency).
//!
//! A command from a measurement at `t` acts at `t + L` (`L` the actuation latency: transport,
//! computation and the autopilot's own delay) and stands until `t + A` (`A` the largest telemetry
//! age the setup accepts): the law is evaluated on both vehicles predicted to `t + L`, the UAV
//! flying the command in force until then, the carrier its estimated motion.

use crate::estimation::EstimatorSettings;
use crate::frames::{CarrierState, UavState};
use crate::guidance::LawKind;
use crate::problem::{got, Violations};
use nalgebra::Vector2;

/// A guidance stream silent for this long ends (the server's `--idle-timeout-s` default, and a
/// setup's silence timeout when it states none).
pub const DEFAULT_SILENCE_TIMEOUT_S: f64 = 60.0;
/// The largest actuation latency a setup or a message may state, s.
pub const MAX_ACTUATION_LATENCY_S: f64 = 10.0;
/// The largest telemetry age limit a setup may state, s.
pub const MAX_TELEMETRY_AGE_S: f64 = 3600.0;

/// Which clock a telemetry message's `time_s` is read on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum TelemetryClock {
    /// The client's own clock, in any epoch: a message's age is its delay beyond the least
    /// delayed message of the stream so far (`(arrival - time_s) - min(arrival - time_s)`), which
    /// needs no synchronised clocks and is the age of every message after a fresh one.
    #[default]
    Stream,
    /// Seconds since the Unix epoch on a clock synchronised with the server's (GNSS, NTP, PTP):
    /// a message's age is the server's time at arrival minus `time_s`.
    Unix,
}

/// How a session treats telemetry in time, and whether it estimates the carrier; one place for
/// the defaults (all of which keep a setup that states none as it was: no latency, no age limit,
/// the carrier as measured).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TelemetrySettings {
    /// From a measurement to the moment its command acts, s, in `[0, MAX_ACTUATION_LATENCY_S]`.
    pub actuation_latency_s: f64,
    /// Telemetry older than this gets a hold command; none: no limit.
    pub max_age_s: Option<f64>,
    /// Without fresh telemetry for this long the stream gets a hold command and ends.
    pub silence_timeout_s: f64,
    pub clock: TelemetryClock,
    /// The carrier's state from a filter over its measurements (`estimation`); none: as measured.
    pub carrier_estimation: Option<EstimatorSettings>,
    /// With estimation, commands hold while the estimate's velocity standard deviation (either
    /// axis) is above this, m/s: a track not yet established is not steered at. None: the law's
    /// default (`default_max_velocity_sigma_mps`).
    pub max_velocity_sigma_mps: Option<f64>,
}

/// The open loop's hold until the carrier's track is established, m/s: at 1 m noise and 20 Hz
/// the filter is below it after about a second.
pub const OPEN_LOOP_MAX_VELOCITY_SIGMA_MPS: f64 = 1.0;

/// `TelemetrySettings::max_velocity_sigma_mps`'s default for `law`, m/s. The open loop flies
/// the plan of the first state it steers from blind, so it waits for an established track
/// (`OPEN_LOOP_MAX_VELOCITY_SIGMA_MPS`). The closed-loop laws plan afresh from every estimate:
/// a command from a rough track is undone by the next ones a period later, while holding costs
/// all the time it holds, so they do not hold (in the Monte Carlo at the goal's condition the
/// hold of about a second had cost optimal feedback 1.8% of the median flown cost: 1.026 with
/// it, 1.008 without, on two seeds, and no capture).
pub fn default_max_velocity_sigma_mps(law: LawKind) -> f64 {
    match law {
        LawKind::SptOpenLoop => OPEN_LOOP_MAX_VELOCITY_SIGMA_MPS,
        LawKind::SptClosedLoop | LawKind::OptimalFeedback | LawKind::ProportionalNavigation => {
            f64::INFINITY
        }
    }
}

impl Default for TelemetrySettings {
    fn default() -> Self {
        Self {
            actuation_latency_s: 0.0,
            max_age_s: None,
            silence_timeout_s: DEFAULT_SILENCE_TIMEOUT_S,
            clock: TelemetryClock::Stream,
            carrier_estimation: None,
            max_velocity_sigma_mps: None,
        }
    }
}

impl TelemetrySettings {
    /// Every number checked, fields named under `prefix` (`setup.`).
    pub fn check(&self, v: &mut Violations, prefix: &str) {
        check_latency(
            v,
            &format!("{prefix}actuation_latency_s"),
            self.actuation_latency_s,
        );
        if let Some(a) = self.max_age_s {
            let field = format!("{prefix}max_telemetry_age_s");
            if !(a > 0.0 && a <= MAX_TELEMETRY_AGE_S) {
                v.add(
                    field,
                    format!("must be in (0, {MAX_TELEMETRY_AGE_S}] s{}", got(a)),
                );
            } else if self.actuation_latency_s.is_finite() && a <= self.actuation_latency_s {
                // A command would be stale before it acts (a latency that is not finite has
                // its own violation).
                v.add(
                    field,
                    format!(
                        "must exceed actuation_latency_s ({} s)",
                        self.actuation_latency_s
                    ),
                );
            }
        }
        let s = self.silence_timeout_s;
        if !(s > 0.0 && s.is_finite()) {
            v.add(
                format!("{prefix}silence_timeout_s"),
                format!("must be > 0 s{}", got(s)),
            );
        }
        if let Some(m) = self
            .max_velocity_sigma_mps
            .filter(|&m| !(m > 0.0 && m.is_finite()))
        {
            v.add(
                format!("{prefix}carrier_estimation.max_velocity_sigma_mps"),
                format!("must be > 0 m/s{}", got(m)),
            );
        }
        if let Some(e) = &self.carrier_estimation {
            if let Err(bad) = e.validate(&format!("{prefix}carrier_estimation.")) {
                for f in bad.violations {
                    v.add(f.field, f.rule);
                }
            }
        }
    }

    /// Until when a command from a measurement at `time_s` stands: while its data is younger
    /// than the age limit, or, without one, until the stream would end for silence.
    pub fn valid_until_s(&self, time_s: f64) -> f64 {
        time_s + self.max_age_s.unwrap_or(self.silence_timeout_s)
    }
}

/// An actuation latency's domain.
pub fn check_latency(v: &mut Violations, field: &str, latency_s: f64) {
    if !(0.0..=MAX_ACTUATION_LATENCY_S).contains(&latency_s) {
        v.add(
            field,
            format!(
                "must be in [0, {MAX_ACTUATION_LATENCY_S}] s{}",
                got(latency_s)
            ),
        );
    }
}

/// When a message reached the server: seconds since the stream opened (a monotonic clock), and
/// the server's Unix time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    pub stream_s: f64,
    pub unix_s: f64,
}

impl Arrival {
    /// A message that arrives the moment it is measured (a simulation's telemetry).
    pub fn at_measurement(time_s: f64) -> Self {
        Self {
            stream_s: time_s,
            unix_s: time_s,
        }
    }
}

/// A stream's telemetry ages (`TelemetryClock`).
#[derive(Debug, Clone, Copy, Default)]
pub struct AgeMeter {
    /// The least `arrival - time_s` seen on the stream clock.
    least_offset_s: Option<f64>,
}

impl AgeMeter {
    /// The age of a message measured at `time_s` that arrived at `arrival`.
    pub fn age_s(&mut self, clock: TelemetryClock, time_s: f64, arrival: Arrival) -> f64 {
        match clock {
            TelemetryClock::Unix => arrival.unix_s - time_s,
            TelemetryClock::Stream => {
                let offset = arrival.stream_s - time_s;
                let least = self.least_offset_s.map_or(offset, |l| l.min(offset));
                self.least_offset_s = Some(least);
                offset - least
            }
        }
    }
}

/// The UAV `dt_s` later, flying `control` (its turn rate `control * speed / R_c`) at constant
/// speed: an arc, in closed form.
pub fn predict_uav(uav: &UavState, control: f64, min_turn_radius_m: f64, dt_s: f64) -> UavState {
    let v = uav.speed_mps;
    let omega = control * v / min_turn_radius_m;
    let turn = omega * dt_s;
    let h0 = uav.heading_rad;
    // Chord of the arc: length v dt sinc(turn / 2), along the mean heading h0 + turn / 2.
    let half = 0.5 * turn;
    let sinc = if half.abs() < 1e-8 {
        1.0 - half * half / 6.0
    } else {
        half.sin() / half
    };
    let chord = v * dt_s * sinc;
    let mean = h0 + half;
    UavState {
        position_m: uav.position_m + chord * Vector2::new(mean.cos(), mean.sin()),
        heading_rad: h0 + turn,
        speed_mps: v,
    }
}

/// The carrier `dt_s` later on its straight line.
pub fn predict_carrier(carrier: &CarrierState, dt_s: f64) -> CarrierState {
    CarrierState {
        position_m: carrier.position_m + carrier.velocity_mps * dt_s,
        velocity_mps: carrier.velocity_mps,
    }
}

/// The UAV flown `dt_s` at `control` by RK4 in `steps` steps of the kinematics
/// (`x' = v cos h, y' = v sin h, h' = omega`): the tests' own prediction, not `predict_uav`'s
/// closed form.
#[cfg(test)]
pub(crate) fn fly_rk4(
    uav: &UavState,
    control: f64,
    min_turn_radius_m: f64,
    dt_s: f64,
    steps: usize,
) -> UavState {
    let v = uav.speed_mps;
    let omega = control * v / min_turn_radius_m;
    let f = |s: [f64; 3]| [v * s[2].cos(), v * s[2].sin(), omega];
    let mut s = [uav.position_m.x, uav.position_m.y, uav.heading_rad];
    let h = dt_s / steps as f64;
    for _ in 0..steps {
        let k1 = f(s);
        let k2 = f(std::array::from_fn(|i| s[i] + 0.5 * h * k1[i]));
        let k3 = f(std::array::from_fn(|i| s[i] + 0.5 * h * k2[i]));
        let k4 = f(std::array::from_fn(|i| s[i] + h * k3[i]));
        s = std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    UavState {
        position_m: Vector2::new(s[0], s[1]),
        heading_rad: s[2],
        speed_mps: v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An infinite latency is named once, and the age rule that compares with it does not
    /// echo it.
    #[test]
    fn an_infinite_latency_is_not_echoed_by_the_age_rule() {
        let settings = TelemetrySettings {
            actuation_latency_s: f64::INFINITY,
            max_age_s: Some(1.0),
            ..TelemetrySettings::default()
        };
        let mut v = Violations::default();
        settings.check(&mut v, "setup.");
        let bad = v.into_result(()).unwrap_err().violations;
        assert_eq!(bad.len(), 1, "{bad:?}");
        assert_eq!(bad[0].field, "setup.actuation_latency_s");
        assert!(!bad[0].rule.contains("inf"), "{}", bad[0].rule);
    }

    /// A rule's text echoes the number sent only when it is finite (a fuzzed telemetry with a
    /// NaN latency had put "NaN" into the rejection's detail).
    #[test]
    fn a_non_finite_latency_is_named_without_echoing_it() {
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 11.0] {
            let mut v = Violations::default();
            check_latency(&mut v, "telemetry.actuation_latency_s", x);
            let bad = v.into_result(()).unwrap_err().violations;
            assert_eq!(bad.len(), 1);
            assert_eq!(bad[0].field, "telemetry.actuation_latency_s");
            let rule = &bad[0].rule;
            assert!(!rule.contains("NaN") && !rule.contains("inf"), "{rule}");
            assert!(rule.starts_with("must be in [0, 10] s (got "), "{rule}");
        }
    }

    #[test]
    fn the_arc_matches_a_fine_integration() {
        // RK4 with 10,000 steps: its truncation error is ~(h omega)^4 v dt, far below the
        // 1e-9 m asserted.
        let uav = UavState {
            position_m: Vector2::new(3.0, -4.0),
            heading_rad: 2.5,
            speed_mps: 25.0,
        };
        for (c, dt) in [
            (0.0, 0.3),
            (0.7, 0.3),
            (-1.0, 2.0),
            (3.0, 0.05),
            (1e-12, 1.0),
        ] {
            let got = predict_uav(&uav, c, 40.0, dt);
            let fine = fly_rk4(&uav, c, 40.0, dt, 10_000);
            let err = (got.position_m - fine.position_m).norm();
            assert!(err < 1e-9, "{c} {dt}: {err}");
            // 10,000 additions to a heading near 3 rad round by at most 2.2e-12 in all.
            assert!(
                (got.heading_rad - fine.heading_rad).abs() < 1e-10,
                "{c} {dt}"
            );
        }
    }

    #[test]
    fn stream_ages_count_from_the_least_delayed_message() {
        let mut m = AgeMeter::default();
        let at = |s: f64| Arrival {
            stream_s: s,
            unix_s: 0.0,
        };
        // The client's clock starts at 1000 s; the first message took 0.2 s, the second 0.1 s
        // (the new least), the third 0.6 s.
        assert_eq!(m.age_s(TelemetryClock::Stream, 1000.0, at(0.2)), 0.0);
        assert_eq!(m.age_s(TelemetryClock::Stream, 1001.0, at(1.1)), 0.0);
        let third = m.age_s(TelemetryClock::Stream, 1002.0, at(2.6));
        assert!((third - 0.5).abs() < 1e-12, "{third}");
        let unix = Arrival {
            stream_s: 9.0,
            unix_s: 1.7e9 + 2.0,
        };
        assert_eq!(m.age_s(TelemetryClock::Unix, 1.7e9, unix), 2.0);
    }

    #[test]
    fn settings_name_what_is_wrong() {
        let mut v = Violations::default();
        let bad = TelemetrySettings {
            actuation_latency_s: 0.5,
            max_age_s: Some(0.4),
            silence_timeout_s: 0.0,
            ..Default::default()
        };
        bad.check(&mut v, "setup.");
        let e = v.into_result(()).unwrap_err();
        let fields: Vec<&str> = e.violations.iter().map(|f| f.field.as_str()).collect();
        assert_eq!(
            fields,
            ["setup.max_telemetry_age_s", "setup.silence_timeout_s"]
        );
        let mut v = Violations::default();
        TelemetrySettings {
            actuation_latency_s: -0.1,
            ..Default::default()
        }
        .check(&mut v, "setup.");
        assert!(v.into_result(()).is_err());
        // Unset is the law's default; a stated limit must be a positive number.
        for (limit, ok) in [
            (None, true),
            (Some(2.0), true),
            (Some(0.0), false),
            (Some(f64::NAN), false),
        ] {
            let mut v = Violations::default();
            TelemetrySettings {
                max_velocity_sigma_mps: limit,
                ..Default::default()
            }
            .check(&mut v, "setup.");
            assert_eq!(v.into_result(()).is_ok(), ok, "{limit:?}");
        }
    }
}
