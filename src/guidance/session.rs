//! A guidance session: a validated setup, then one command per telemetry message. Bad telemetry
//! is rejected with a reason and never ends the session.

use super::proportional_navigation::{DEFAULT_NAVIGATION_CONSTANT, NAVIGATION_CONSTANT_RANGE};
use super::timing::{self, AgeMeter, Arrival, TelemetrySettings};
use super::{make_law, Command, GuidanceLaw, LawKind, Phase};
use crate::estimation::{CarrierEstimator, Estimate, Measurement};
use crate::frames::{
    chord_intercept_time, chord_scan, earliest_chord_intercept_time, CarrierState, RelativeFrame,
    StandIn, UavState,
};
use crate::problem::{
    check_carrier, check_carrier_turn_rate, check_settings, check_uav, got, settings_params,
    InvalidInput, Params, Violations,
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
    /// Latency, age limits and the carrier's estimation (`timing`).
    #[serde(default)]
    pub telemetry: TelemetrySettings,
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
                    format!("must be in [{lo}, {hi}]{}", got(n)),
                );
            }
        }
        self.telemetry.check(&mut v, "setup.");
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

/// One telemetry message, as the session reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Measurement time, s, on the setup's clock.
    pub time_s: f64,
    pub uav: UavState,
    pub carrier: CarrierState,
    /// Whether the carrier's velocity was measured (with estimation, an unmeasured one is
    /// estimated; without, it is the carrier's velocity as sent, at rest when unset).
    pub carrier_velocity_measured: bool,
    /// This message's actuation latency, s, in place of the setup's.
    pub actuation_latency_s: Option<f64>,
    /// The carrier's measured turn rate, rad/s counter-clockwise (with estimation, the
    /// estimate's is used); none: straight.
    pub carrier_turn_rate_radps: Option<f64>,
}

/// A command in the world frame, with the telemetry time echoed.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldCommand {
    pub time_s: f64,
    pub command: Command,
    /// When the command acts (the measurement time plus the actuation latency): the law was
    /// evaluated on both vehicles predicted to then.
    pub valid_from_s: f64,
    /// When it stops standing (`TelemetrySettings::valid_until_s`); a vehicle without a newer
    /// command by then holds.
    pub valid_until_s: f64,
    /// How old the telemetry was when it arrived (`timing::TelemetryClock`), s.
    pub telemetry_age_s: f64,
    /// The carrier's estimate at `valid_from_s`, with estimation.
    pub carrier_estimate: Option<Estimate>,
}

/// The command against a carrier turning at `turn_rate` that no stand-in meets yet (it would
/// escape on its line, and a scan found no intercept on its circle, or may not run yet): steer
/// for the centre of its turn, where it comes round within one period and from where every
/// point of its circle is `v_d / (|turn_rate| v_u)` seconds away (the law's own no-intercept answer
/// is for a straight carrier, and turns away from where the circle will be). Proportional to
/// the heading error, saturated at the turn-rate bound from half a radian.
fn toward_turn_centre(
    mut command: Command,
    min_turn_radius_m: f64,
    uav: &UavState,
    carrier: &CarrierState,
    turn_rate: f64,
) -> Command {
    let v = carrier.velocity_mps;
    let centre = carrier.position_m + nalgebra::Vector2::new(-v.y, v.x) / turn_rate;
    let to = centre - uav.position_m;
    let heading_rad = to.y.atan2(to.x);
    let error = crate::frames::wrap_angle(heading_rad - uav.heading_rad);
    let control = (2.0 * error).clamp(-1.0, 1.0);
    command.control = control;
    command.turn_rate_radps = control * uav.speed_mps / min_turn_radius_m;
    command.normal_accel_mps2 = uav.speed_mps * command.turn_rate_radps;
    command.commanded_heading_rad = heading_rad;
    command.time_to_go_s = 0.0;
    let steering = "the carrier turns: steering for the centre of its turn";
    command.detail = Some(match command.detail {
        Some(d) => format!("{d}; {steering}"),
        None => steering.to_string(),
    });
    command
}

/// A chord scan that found no root: when, and how long until the next may run.
#[derive(Debug, Clone, Copy)]
struct FailedScan {
    at_s: f64,
    wait_s: f64,
}

/// The wait after a chord scan that found no root before the next, s, doubling with each
/// failure up to `RESCAN_MAX_S`. A scan is a few hundred of the law's answers (an optimal law's
/// no-intercept answers are microseconds, its searches near a root milliseconds), too much for
/// every step; but a root missed early is often there a second later, once the turn rate is
/// better known (its error falls like `t^-3/2` under position noise): in the Monte Carlo's goal
/// condition a stream that never scanned again missed 9 of the 194 scenarios that rescanning
/// captures. The doubling bounds what a stream that can never intercept costs.
const RESCAN_FIRST_S: f64 = 1.0;
const RESCAN_MAX_S: f64 = 16.0;

/// The largest change, relative, between a turning carrier's time to go run down and the law's
/// answer against that time's stand-in that still counts as the same root (`command_turning`).
const RUN_DOWN_JUMP: f64 = 0.1;

pub struct Session {
    setup: SessionSetup,
    law: Option<(Params, Box<dyn GuidanceLaw>)>,
    start_time_s: f64,
    last_time_s: Option<f64>,
    ages: AgeMeter,
    estimator: Option<CarrierEstimator>,
    /// The commands issued, as `(acts from, control)`, from the one in force at the last
    /// telemetry on: the UAV flies each from its time until the next acts (a hold's control is
    /// zero, at once), straight before the first.
    issued: Vec<(f64, f64)>,
    /// The last fresh telemetry, and its arrival on the stream clock.
    last_fresh: Option<(Telemetry, f64)>,
    /// The last command's time to go, and when it acted.
    last_time_to_go: Option<(f64, f64)>,
    /// The last chord scan that found no root (`command_turning`), and the wait before the
    /// next may run (`RESCAN_FIRST_S`, doubling to `RESCAN_MAX_S`).
    failed_scan: Option<FailedScan>,
    /// The straight carrier the last time to go was settled against (`command_turning`).
    stand_in: StandIn,
    /// The relative frame's course at the last command (`GuidanceLaw::reframe`).
    course_rad: Option<f64>,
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
            ages: AgeMeter::default(),
            estimator: valid
                .setup
                .telemetry
                .carrier_estimation
                .map(CarrierEstimator::new),
            issued: Vec::new(),
            last_fresh: None,
            last_time_to_go: None,
            failed_scan: None,
            stand_in: StandIn::EndTangent,
            course_rad: None,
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

    /// One telemetry message that arrives as it is measured, the carrier's velocity measured
    /// (a simulation's telemetry). `Err` is a rejection: the message was not used; why.
    pub fn step(
        &mut self,
        time_s: f64,
        uav: &UavState,
        carrier: &CarrierState,
    ) -> Result<WorldCommand, Rejection> {
        let t = Telemetry {
            time_s,
            uav: *uav,
            carrier: *carrier,
            carrier_velocity_measured: true,
            actuation_latency_s: None,
            carrier_turn_rate_radps: None,
        };
        self.step_telemetry(&t, Arrival::at_measurement(time_s))
    }

    /// One telemetry message that arrived at `arrival`. Telemetry older than the setup's limit
    /// gets a hold command (the session goes on). `Err` is a rejection: the message was not
    /// used; why.
    pub fn step_telemetry(
        &mut self,
        t: &Telemetry,
        arrival: Arrival,
    ) -> Result<WorldCommand, Rejection> {
        let mut v = Violations::default();
        v.finite("telemetry.time_s", t.time_s);
        check_uav(&mut v, "telemetry.uav", &t.uav);
        check_carrier(&mut v, "telemetry.carrier", &t.carrier);
        let ts = self.setup.telemetry;
        let latency_s = t.actuation_latency_s.unwrap_or(ts.actuation_latency_s);
        if let Some(l) = t.actuation_latency_s {
            timing::check_latency(&mut v, "telemetry.actuation_latency_s", l);
            if ts.max_age_s.is_some_and(|a| l >= a) {
                v.add(
                    "telemetry.actuation_latency_s",
                    "must be below setup.max_telemetry_age_s",
                );
            }
        }
        if let Some(w) = t.carrier_turn_rate_radps {
            check_carrier_turn_rate(&mut v, "telemetry.carrier.turn_rate_radps", w);
        }
        v.into_result(()).map_err(Rejection::Invalid)?;
        let time_s = t.time_s;
        if let Some(last_s) = self.last_time_s {
            if time_s < last_s {
                return Err(Rejection::TimeBackwards { time_s, last_s });
            }
        }
        let age_s = self.ages.age_s(ts.clock, time_s, arrival);
        if let Some(max_s) = ts.max_age_s.filter(|&a| age_s > a) {
            let detail = format!(
                "telemetry {age_s:.3} s old, above max_telemetry_age_s ({max_s} s): hold; not used"
            );
            return Ok(self.hold(time_s, &t.uav, &t.carrier, age_s, detail));
        }
        self.last_time_s = Some(time_s);
        self.last_fresh = Some((*t, arrival.stream_s));
        let acts_s = time_s + latency_s;
        // The carrier at the moment the command acts: estimated, or as measured, on its line.
        let (carrier, carrier_estimate) = match &mut self.estimator {
            Some(f) => {
                let m = Measurement {
                    time_s,
                    position_m: t.carrier.position_m,
                    velocity_mps: t
                        .carrier_velocity_measured
                        .then_some(t.carrier.velocity_mps),
                };
                // Finite and ordered (checked above): the filter takes it.
                if f.update(&m).is_err() {
                    return Err(Rejection::TimeBackwards {
                        time_s,
                        last_s: f.estimate().time_s,
                    });
                }
                let e = f.predicted(acts_s);
                let sigma = e.covariance[(2, 2)].max(e.covariance[(3, 3)]).sqrt();
                let max_sigma = ts
                    .max_velocity_sigma_mps
                    .unwrap_or_else(|| timing::default_max_velocity_sigma_mps(self.setup.law));
                if sigma > max_sigma {
                    let detail = format!(
                        "carrier track not established: velocity sigma {sigma:.3} m/s above max_velocity_sigma_mps ({max_sigma} m/s): hold"
                    );
                    let mut hold = self.hold(time_s, &t.uav, &t.carrier, age_s, detail);
                    hold.carrier_estimate = Some(e);
                    return Ok(hold);
                }
                let c = CarrierState {
                    position_m: e.position_m(),
                    velocity_mps: e.velocity_mps(),
                };
                (c, Some(e))
            }
            None => (timing::predict_carrier(&t.carrier, latency_s), None),
        };
        let uav = self.predict_uav(&t.uav, time_s, acts_s);
        // A turning carrier: the law aims at a straight stand-in that meets the arc at the time
        // to go.
        let turn_rate = carrier_estimate
            .as_ref()
            .map_or(t.carrier_turn_rate_radps.unwrap_or(0.0), |e| {
                e.turn_rate_radps()
            });
        let command = if turn_rate == 0.0 {
            self.command_at(acts_s, &uav, &carrier)
        } else {
            self.command_turning(acts_s, &uav, &carrier, turn_rate)
        };
        self.last_time_to_go =
            (command.time_to_go_s > 0.0).then_some((acts_s, command.time_to_go_s));
        self.issue(acts_s, command.control);
        Ok(WorldCommand {
            time_s,
            command,
            valid_from_s: acts_s,
            valid_until_s: ts.valid_until_s(time_s),
            telemetry_age_s: age_s,
            carrier_estimate,
        })
    }

    /// The command against a carrier turning at `turn_rate`: the law aimed at a straight
    /// carrier that stands in for it over the time to go (`frames::StandIn`: the arc's tangent
    /// at the intercept, the chord where no tangent root settles, and the chord alone for PN).
    /// While a command stands, its time to go run down is the guess, and the law's answer
    /// against that stand-in the next (guess and answer settle together over the steps, as the
    /// time to go and with it the turn ahead shrink). The first time to go is settled as a plan
    /// settles it (`frames::chord_intercept_time` from the straight carrier's time, each try a
    /// law built afresh, so an optimal law searches every extremal as the plan does): both
    /// settle on the same root when there are several (a carrier that turns a radian or more
    /// in the time to go). Against a straight carrier that escapes, the earliest root, as a
    /// plan finds it (`frames::earliest_chord_intercept_time`); a scan that finds none runs
    /// again after a wait (`RESCAN_FIRST_S`), and meanwhile the UAV steers for the carrier's
    /// turn centre (`toward_turn_centre`). A run-down time whose stand-in has no intercept, or
    /// whose answer jumped more than `RUN_DOWN_JUMP` from it, is settled afresh from it.
    fn command_turning(
        &mut self,
        acts_s: f64,
        uav: &UavState,
        carrier: &CarrierState,
        turn_rate: f64,
    ) -> Command {
        let mut run_down = None;
        if let Some((at_s, ttg_s)) = self.last_time_to_go {
            let left = ttg_s - (acts_s - at_s);
            if left > 0.0 {
                let aim = carrier.stand_in(self.stand_in, turn_rate, left);
                let c = self.command_at(acts_s, uav, &aim);
                // The answer's time follows the time run down (both move as the estimate
                // does); one far from it has jumped to another root of the stand-in's (a far
                // one, where the carrier comes round again), and the root near the time run down
                // is settled afresh instead.
                let jumped = (c.time_to_go_s - left).abs() > RUN_DOWN_JUMP * left.max(1.0);
                if c.phase != Phase::NoIntercept && !jumped {
                    return c;
                }
                // The stand-in of the time run down has no intercept (the estimate moved): the
                // time is settled afresh, from that time (the root it left, not another one
                // far off), rather than the no-intercept answer flown (it turns away from a
                // root that is still there).
                run_down = Some(left);
            }
        }
        // The planning laws aim at the arc's tangent at the intercept, the turning problem's
        // own end condition, and at the chord where no tangent root settles. PN steers by the
        // line of sight to the stand-in's present position: only the chord's is the carrier's.
        let stand_ins: &[StandIn] = match self.setup.law {
            LawKind::ProportionalNavigation => &[StandIn::Chord],
            _ => &[StandIn::EndTangent, StandIn::Chord],
        };
        let turn_radius_m = self.setup.min_turn_radius_m;
        let scan = self
            .failed_scan
            .is_none_or(|f| acts_s - f.at_s >= f.wait_s || acts_s < f.at_s);
        self.law = None;
        let straight = self.command_at(acts_s, uav, carrier);
        // A no-intercept answer may still carry a time (the collision course's, where the turn
        // onto it is what fails): only an intercept seeds the secant.
        let straight_ttg = (straight.time_to_go_s > 0.0 && straight.phase != Phase::NoIntercept)
            .then_some(straight.time_to_go_s);
        let mut scanned = false;
        let mut settled = None;
        for &stand_in in stand_ins {
            let mut last = None;
            let mut time_for = |t: f64| {
                self.law = None;
                let c = self.command_at(acts_s, uav, &carrier.stand_in(stand_in, turn_rate, t));
                // A no-intercept answer's time (the collision course's) is no intercept time.
                let ttg = (c.time_to_go_s > 0.0 && c.phase != Phase::NoIntercept)
                    .then_some(c.time_to_go_s);
                last = Some((t, c));
                ttg
            };
            let from_run_down = run_down.and_then(|t0| chord_intercept_time(&mut time_for, t0));
            let t = if from_run_down.is_some() {
                from_run_down
            } else if let Some(t0) = straight_ttg {
                chord_intercept_time(&mut time_for, t0)
            } else if straight.phase == Phase::NoIntercept && scan {
                // A carrier that would escape on its line may still be met on its circle (as a
                // plan meets it: the earliest root).
                chord_scan(
                    uav.speed_mps,
                    carrier.speed_mps(),
                    (carrier.position_m - uav.position_m).norm(),
                    turn_radius_m,
                    turn_rate,
                )
                .and_then(|(horizon_s, step_s)| {
                    scanned = true;
                    earliest_chord_intercept_time(&mut time_for, horizon_s, step_s)
                })
            } else {
                None
            };
            if let (Some(t), Some((at_t, c))) = (t, last) {
                if at_t == t {
                    settled = Some((stand_in, c));
                    break;
                }
            }
        }
        let found = settled.is_some();
        let command = match settled {
            Some((stand_in, c)) => {
                self.stand_in = stand_in;
                c
            }
            // Unsettled (or no time to go: captured, no intercept): the straight carrier's
            // answer stands, and the next step starts from its time to go.
            None => {
                self.law = None;
                self.command_at(acts_s, uav, carrier)
            }
        };
        let command = if command.phase == Phase::NoIntercept {
            toward_turn_centre(
                command,
                self.setup.min_turn_radius_m,
                uav,
                carrier,
                turn_rate,
            )
        } else {
            command
        };
        if scanned {
            self.failed_scan = (!found).then(|| FailedScan {
                at_s: acts_s,
                wait_s: self
                    .failed_scan
                    .map_or(RESCAN_FIRST_S, |f| (2.0 * f.wait_s).min(RESCAN_MAX_S)),
            });
        }
        command
    }

    /// Records a command acting from `from_s` (a later one replaces those it overtakes).
    fn issue(&mut self, from_s: f64, control: f64) {
        self.issued.retain(|&(t, _)| t < from_s);
        self.issued.push((from_s, control));
    }

    /// The UAV measured at `from_s` predicted to `to_s`: each issued command flown over its
    /// share of the interval (with a latency longer than the telemetry period several act in
    /// it), in closed form arc by arc.
    fn predict_uav(&mut self, uav: &UavState, from_s: f64, to_s: f64) -> UavState {
        // The commands that acted before `from_s` but the last one matter no more.
        if let Some(k) = self.issued.iter().rposition(|&(t, _)| t <= from_s) {
            self.issued.drain(..k);
        }
        let radius = self.setup.min_turn_radius_m;
        let control_at = |t: f64| {
            self.issued
                .iter()
                .rev()
                .find(|&&(from, _)| from <= t)
                .map_or(0.0, |&(_, c)| c)
        };
        let mut breaks: Vec<f64> = self
            .issued
            .iter()
            .map(|&(t, _)| t)
            .filter(|&t| t > from_s && t < to_s)
            .collect();
        breaks.push(to_s);
        let (mut state, mut at) = (*uav, from_s);
        for b in breaks {
            state = timing::predict_uav(&state, control_at(at), radius, b - at);
            at = b;
        }
        state
    }

    /// The law's command from the vehicles at `time_s` (world frame).
    fn command_at(&mut self, time_s: f64, uav: &UavState, carrier: &CarrierState) -> Command {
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
        if let (Some((_, law)), Some(last)) = (&mut self.law, self.course_rad) {
            // Wrapped: a westbound course jitters across +-pi.
            let turned = crate::frames::wrap_angle(frame.course_rad - last);
            if turned != 0.0 {
                law.reframe(turned);
            }
        }
        self.course_rad = Some(frame.course_rad);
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
        let (_, law) = self.law.as_mut().expect("built above");
        let mut command = law.command(time_s - self.start_time_s, &rel);
        command.commanded_heading_rad = frame.heading_to_world(command.commanded_heading_rad);
        command
    }

    /// A hold command: wings level on the present heading (`c = 0`), at once, standing until
    /// the stream would end for silence.
    fn hold(
        &mut self,
        time_s: f64,
        uav: &UavState,
        carrier: &CarrierState,
        age_s: f64,
        detail: String,
    ) -> WorldCommand {
        self.issue(time_s, 0.0);
        let ts = self.setup.telemetry;
        let fresh_s = self.last_fresh.map_or(time_s, |(t, _)| t.time_s);
        WorldCommand {
            time_s,
            command: Command {
                control: 0.0,
                turn_rate_radps: 0.0,
                commanded_heading_rad: uav.heading_rad,
                normal_accel_mps2: 0.0,
                time_to_go_s: 0.0,
                range_m: (carrier.position_m - uav.position_m).norm(),
                phase: Phase::Hold,
                detail: Some(detail),
            },
            valid_from_s: time_s,
            valid_until_s: (fresh_s + ts.silence_timeout_s).max(time_s),
            telemetry_age_s: age_s,
            carrier_estimate: None,
        }
    }

    /// When, on the stream clock, the session ends for want of fresh telemetry (counted from
    /// the stream's start, `opened_s`, until the first).
    pub fn silence_deadline_s(&self, opened_s: f64) -> f64 {
        self.last_fresh.map_or(opened_s, |(_, at)| at) + self.setup.telemetry.silence_timeout_s
    }

    /// The session's last command, sent when it ends for silence at `now_s` on the stream
    /// clock: a hold from the last fresh telemetry's state, timed on the client's clock.
    pub fn silence_hold(&mut self, now_s: f64) -> WorldCommand {
        let timeout = self.setup.telemetry.silence_timeout_s;
        let detail = format!(
            "no fresh telemetry for {timeout} s (silence_timeout_s): hold; the session has ended"
        );
        let (t, at) = self.last_fresh.unwrap_or((
            Telemetry {
                time_s: 0.0,
                uav: UavState {
                    position_m: nalgebra::Vector2::zeros(),
                    heading_rad: 0.0,
                    speed_mps: 0.0,
                },
                carrier: CarrierState {
                    position_m: nalgebra::Vector2::zeros(),
                    velocity_mps: nalgebra::Vector2::zeros(),
                },
                carrier_velocity_measured: false,
                actuation_latency_s: None,
                carrier_turn_rate_radps: None,
            },
            now_s - timeout,
        ));
        let time_s = t.time_s + (now_s - at);
        let mut hold = self.hold(time_s, &t.uav, &t.carrier, now_s - at, detail);
        hold.valid_until_s = time_s;
        hold
    }
}

#[cfg(test)]
mod timing_tests;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::Phase;
    use nalgebra::Vector2;

    pub(super) fn setup(law: LawKind) -> SessionSetup {
        SessionSetup {
            min_turn_radius_m: 50.0,
            control_weight: 1.0,
            hard_control_bound: true,
            law,
            capture_radius_m: 5.0,
            navigation_constant: None,
            telemetry: TelemetrySettings::default(),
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

    /// Domain case 34 of the Monte Carlo: a carrier faster than the UAV whose straight track
    /// escapes, met only as it turns (at 0.06 deg/s, 58.7 s on). Told the turn rate (no
    /// estimation), at 20 Hz.
    fn circling(rate: f64, t: f64) -> Telemetry {
        Telemetry {
            time_s: t,
            uav: UavState {
                position_m: Vector2::zeros(),
                heading_rad: 2.195753141666719,
                speed_mps: 20.0,
            },
            carrier: CarrierState {
                position_m: Vector2::new(-588.6606062003426, -808.3802884211398),
                velocity_mps: Vector2::new(24.16653298733938, 0.0),
            },
            carrier_velocity_measured: true,
            actuation_latency_s: None,
            carrier_turn_rate_radps: Some(rate),
        }
    }

    /// The plan from `circling`'s UAV against `carrier` turning at `turn_rate` (the setup's
    /// turn radius, minimum time).
    fn circling_plan(carrier: CarrierState, turn_rate: f64) -> crate::planner::Plan {
        crate::planner::plan(&crate::planner::PlanRequest {
            scenario: crate::problem::Scenario {
                uav: circling(0.0, 0.0).uav,
                carrier,
                min_turn_radius_m: 16.662308514744606,
                control_weight: 0.0,
                hard_control_bound: true,
                capture_radius_m: 0.0,
            },
            method: crate::planner::Method::Auto,
            trajectory_samples: 0,
            compare_with_optimal: false,
            carrier_turn_rate_radps: turn_rate,
            earliest_capture_time_s: None,
        })
        .unwrap()
    }

    #[test]
    fn a_chord_scan_that_found_nothing_runs_again_later_and_steers_for_the_turn_centre_meanwhile() {
        let mut setup = setup(LawKind::OptimalFeedback);
        (setup.min_turn_radius_m, setup.control_weight) = (16.662308514744606, 0.0);
        let (mut s, _) = Session::new(setup).unwrap();
        let mut step = |rate: f64, t: f64| {
            s.step_telemetry(&circling(rate, t), Arrival::at_measurement(t))
                .unwrap()
                .command
        };
        // Told 1e-6 rad/s, the scan finds no root: on a circle of 24,000 km the carrier is
        // met only once it has turned about 2.1 rad (the UAV, slower, cuts across), after
        // some 2.1e6 s, beyond `MAX_INTERCEPT_TIME_S`. The UAV steers for the centre of the
        // carrier's turn, 24,000 km to its left.
        let centre =
            Vector2::<f64>::new(-588.6606062003426, -808.3802884211398 + 24.16653298733938e6);
        let c = step(1e-6, 0.0);
        assert_eq!((c.phase, c.time_to_go_s), (Phase::NoIntercept, 0.0));
        assert!((c.commanded_heading_rad - centre.y.atan2(centre.x)).abs() < 1e-12);
        // Heading 2.196 rad, the centre at 1.571: a right turn, saturated.
        assert_eq!(c.control, -1.0);
        assert!(c.detail.unwrap().contains("centre of its turn"));
        // Half a second later, told the true rate: no scan yet (the wait is one second).
        assert_eq!(step(1.05e-3, 0.5).phase, Phase::NoIntercept);
        // A second after the failed scan, the next runs and finds the root a plan finds from
        // the same state (both settle the stand-in's time to 1e-10 of itself).
        let rate = 1.0481380152959352e-3;
        let c = step(rate, 1.0);
        assert_eq!(c.phase, Phase::Aligning);
        let msg = circling(rate, 1.0);
        let plan = circling_plan(msg.carrier, rate);
        assert!(
            (c.time_to_go_s - plan.time_to_intercept_s).abs() < 1e-6,
            "{c:?} {}",
            plan.time_to_intercept_s
        );
        assert!(s.failed_scan.is_none());
    }

    #[test]
    fn a_run_down_answer_that_jumps_to_another_root_is_settled_afresh_near_the_time_run_down() {
        // Settled at 58.71 s told 1.048e-3 rad/s; told 3e-3 a step later, the law's answer
        // against the stand-in of the time run down (58.66 s) is 49.76 s, 15% off: a guess and
        // an answer that no longer agree. The command's time is then a root again, the one
        // the secant finds from the time run down: the plan's answer against that root's
        // stand-in is the root itself.
        let mut setup = setup(LawKind::OptimalFeedback);
        (setup.min_turn_radius_m, setup.control_weight) = (16.662308514744606, 0.0);
        let (mut s, _) = Session::new(setup).unwrap();
        let first = s
            .step_telemetry(
                &circling(1.0481380152959352e-3, 0.0),
                Arrival::at_measurement(0.0),
            )
            .unwrap()
            .command;
        assert!((first.time_to_go_s - 58.7125185).abs() < 1e-6, "{first:?}");
        let rate = 3e-3;
        let msg = circling(rate, 0.05);
        let plan_against =
            |t: f64| circling_plan(msg.carrier.end_tangent(rate, t), 0.0).time_to_intercept_s;
        let left = first.time_to_go_s - 0.05;
        let answer = plan_against(left);
        assert!((answer - left).abs() > 0.15 * left, "{answer} {left}");
        let c = s
            .step_telemetry(&msg, Arrival::at_measurement(0.05))
            .unwrap()
            .command;
        let t = c.time_to_go_s;
        assert!((plan_against(t) - t).abs() < 1e-6 * t, "{c:?}");
        assert!((t - answer).abs() > 0.1, "{t} {answer}");
    }

    #[test]
    fn failed_chord_scans_wait_twice_as_long_each_time_up_to_a_bound() {
        let mut setup = setup(LawKind::OptimalFeedback);
        (setup.min_turn_radius_m, setup.control_weight) = (16.662308514744606, 0.0);
        let (mut s, _) = Session::new(setup).unwrap();
        let mut scans = vec![];
        for k in 0..800 {
            let t = k as f64 / 20.0;
            s.step_telemetry(&circling(1e-6, t), Arrival::at_measurement(t))
                .unwrap();
            let f = s.failed_scan.unwrap();
            if f.at_s == t {
                scans.push((t, f.wait_s));
            }
        }
        assert_eq!(
            scans,
            [
                (0.0, 1.0),
                (1.0, 2.0),
                (3.0, 4.0),
                (7.0, 8.0),
                (15.0, 16.0),
                (31.0, 16.0)
            ]
        );
    }

    #[test]
    fn a_no_intercept_answer_s_time_is_not_an_intercept_time() {
        // Told -0.012 rad/s, the straight carrier's answer is "no intercept" with the collision
        // course's time (54 s: the turn onto it is what fails). That time had seeded the
        // chord's secant, which found no root, and the stream flew "no intercept" without a
        // scan. Now it scans, and settles the earliest root, the one the plan finds.
        let mut setup = setup(LawKind::OptimalFeedback);
        (setup.min_turn_radius_m, setup.control_weight) = (16.662308514744606, 0.0);
        let (mut s, _) = Session::new(setup).unwrap();
        let msg = circling(-0.012, 0.0);
        let c = s
            .step_telemetry(&msg, Arrival::at_measurement(0.0))
            .unwrap()
            .command;
        assert_eq!(c.phase, Phase::Aligning);
        let plan = circling_plan(msg.carrier, -0.012);
        let t = plan.time_to_intercept_s;
        assert!((200.0..300.0).contains(&t), "{t}");
        // Both bisect the same scan to 1e-10 of the time.
        assert!(
            (c.time_to_go_s - t).abs() < 1e-8 * t,
            "{} vs {t}",
            c.time_to_go_s
        );
    }
}
