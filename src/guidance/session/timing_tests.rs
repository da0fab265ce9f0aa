//! The session in time: latency compensation, stale and silent telemetry, and the carrier's
//! estimator in the loop.

use super::*;
use crate::estimation::EstimatorSettings;
use crate::guidance::timing::TelemetryClock;
use nalgebra::Vector2;

/// The session tests' setup with these telemetry settings.
fn setup(law: LawKind, telemetry: TelemetrySettings) -> SessionSetup {
    SessionSetup {
        telemetry,
        ..super::tests::setup(law)
    }
}

fn session(law: LawKind, telemetry: TelemetrySettings) -> Session {
    Session::new(setup(law, telemetry)).unwrap().0
}

fn telemetry(time_s: f64, uav: UavState, carrier: CarrierState) -> Telemetry {
    Telemetry {
        time_s,
        uav,
        carrier,
        carrier_velocity_measured: true,
        actuation_latency_s: None,
        carrier_turn_rate_radps: None,
    }
}

/// The UAV flown `dt_s` at `control` by RK4 in 2,000 steps: the test's own prediction, not
/// `timing::predict_uav`'s closed form (they agree to ~1e-12 m; see `timing`'s test).
fn fly(uav: &UavState, control: f64, radius_m: f64, dt_s: f64) -> UavState {
    crate::guidance::timing::fly_rk4(uav, control, radius_m, dt_s, 2000)
}

/// Three telemetry messages 0.1 s apart of a UAV turning towards a carrier that moves: the
/// raw measurements, whatever a law commands.
fn track(k: usize) -> (f64, UavState, CarrierState) {
    let t = 0.1 * k as f64;
    let uav = UavState {
        position_m: Vector2::new(2.0 * t, 19.0 * t),
        heading_rad: 1.4 - 0.2 * t,
        speed_mps: 20.0,
    };
    let carrier = CarrierState {
        position_m: Vector2::new(600.0 + 8.0 * t, -250.0 + 3.0 * t),
        velocity_mps: Vector2::new(8.0, 3.0),
    };
    (t, uav, carrier)
}

#[test]
fn a_known_delay_gives_the_zero_delay_command_on_the_predicted_state() {
    // Session A is told the latency; B is not, and is sent the state A must predict: the UAV
    // flown for the latency on the commands in force over it (each from its measurement plus
    // the latency; straight before the first: with messages 0.1 s apart and a latency of
    // 0.25 s, two or three of them), the carrier on its line. Their commands must agree to what the predictions' ~1e-12 m difference
    // moves a law (the laws are Lipschitz in the state with constants ~1/R_c per metre; the
    // exact law resolves its extremal to a miss of 1e-13 of the range): 1e-8 is far above
    // both, and far below any real difference (a 0.25 s delay moves the UAV by 5 m).
    let latency_s = 0.25;
    for law in [
        LawKind::SptClosedLoop,
        LawKind::SptOpenLoop,
        LawKind::OptimalFeedback,
        LawKind::ProportionalNavigation,
    ] {
        let mut a = session(
            law,
            TelemetrySettings {
                actuation_latency_s: latency_s,
                ..Default::default()
            },
        );
        let mut b = session(law, TelemetrySettings::default());
        // (acts from, control) of A's commands so far.
        let mut issued: Vec<(f64, f64)> = vec![];
        for k in 0..3 {
            let (t, uav, carrier) = track(k);
            let ca = a.step(t, &uav, &carrier).unwrap();
            let mut uav_b = uav;
            let mut at = t;
            let mut ends: Vec<f64> = issued.iter().map(|c| c.0).filter(|&s| s > t).collect();
            ends.push(t + latency_s);
            for end in ends {
                let control = issued.iter().rev().find(|c| c.0 <= at).map_or(0.0, |c| c.1);
                uav_b = fly(&uav_b, control, 50.0, end - at);
                at = end;
            }
            let carrier_b = CarrierState {
                position_m: carrier.position_m + carrier.velocity_mps * latency_s,
                ..carrier
            };
            let cb = b.step(t + latency_s, &uav_b, &carrier_b).unwrap();
            let (x, y) = (&ca.command, &cb.command);
            let close = |p: f64, q: f64| (p - q).abs() <= 1e-8 * (1.0 + q.abs());
            assert!(
                close(x.control, y.control)
                    && close(x.commanded_heading_rad, y.commanded_heading_rad)
                    && close(x.time_to_go_s, y.time_to_go_s)
                    && close(x.range_m, y.range_m)
                    && x.phase == y.phase,
                "{law:?} message {k}: {x:?} vs {y:?}"
            );
            assert_eq!(ca.valid_from_s, t + latency_s);
            assert_eq!(ca.time_s, t);
            issued.push((t + latency_s, x.control));
            // Not a test that cannot fail: without compensation the commands differ.
            if k == 2 && law != LawKind::SptOpenLoop {
                let mut plain = session(law, TelemetrySettings::default());
                for j in 0..3 {
                    let (t, uav, carrier) = track(j);
                    let c = plain.step(t, &uav, &carrier).unwrap();
                    if j == 2 {
                        assert!(!close(c.command.range_m, y.range_m), "{law:?}");
                    }
                }
            }
        }
    }
}

#[test]
fn a_message_may_state_its_own_latency() {
    let mut a = session(LawKind::SptClosedLoop, TelemetrySettings::default());
    let mut b = session(
        LawKind::SptClosedLoop,
        TelemetrySettings {
            actuation_latency_s: 0.3,
            ..Default::default()
        },
    );
    let (t, uav, carrier) = track(0);
    let own = Telemetry {
        actuation_latency_s: Some(0.3),
        ..telemetry(t, uav, carrier)
    };
    let ca = a.step_telemetry(&own, Arrival::at_measurement(t)).unwrap();
    let cb = b.step(t, &uav, &carrier).unwrap();
    assert_eq!(ca.command, cb.command);
    assert_eq!(ca.valid_from_s, 0.3);
    // Above the age limit, a message's latency is refused by name.
    let mut c = session(
        LawKind::SptClosedLoop,
        TelemetrySettings {
            max_age_s: Some(0.2),
            ..Default::default()
        },
    );
    let e = c
        .step_telemetry(&own, Arrival::at_measurement(t))
        .unwrap_err();
    assert!(
        e.to_string().contains("telemetry.actuation_latency_s"),
        "{e}"
    );
}

#[test]
fn stale_telemetry_gets_a_hold_and_the_session_goes_on() {
    let mut s = session(
        LawKind::OptimalFeedback,
        TelemetrySettings {
            actuation_latency_s: 0.1,
            max_age_s: Some(0.5),
            ..Default::default()
        },
    );
    // The client's clock is 1000 s ahead of the stream's: only differences count.
    let at = |stream_s: f64| Arrival {
        stream_s,
        unix_s: 0.0,
    };
    let msg = |k: usize| {
        let (t, uav, carrier) = track(k);
        telemetry(1000.0 + t, uav, carrier)
    };
    let first = s.step_telemetry(&msg(0), at(0.05)).unwrap();
    assert_eq!(first.command.phase, Phase::Aligning);
    assert_eq!(first.valid_until_s, 1000.5);
    // Measured at 1000.1 s, it arrives 0.75 s later than the first did: 0.75 s old.
    let stale = s.step_telemetry(&msg(1), at(0.9)).unwrap();
    assert_eq!(stale.command.phase, Phase::Hold);
    assert_eq!(stale.command.control, 0.0);
    assert!((stale.telemetry_age_s - 0.75).abs() < 1e-9);
    let detail = stale.command.detail.as_deref().unwrap();
    assert!(
        detail.contains("0.750 s old") && detail.contains("max_telemetry_age_s (0.5 s)"),
        "{detail}"
    );
    assert_eq!(stale.valid_from_s, stale.time_s);
    // Fresh again: a command, predicted with the hold (straight) in force.
    let fresh = s.step_telemetry(&msg(2), at(0.26)).unwrap();
    assert_eq!(fresh.command.phase, Phase::Aligning);
    let mut reference = session(LawKind::OptimalFeedback, TelemetrySettings::default());
    let (t, uav, carrier) = track(2);
    let _ = reference.step(0.0, &track(0).1, &track(0).2);
    let uav = fly(&uav, 0.0, 50.0, 0.1);
    let carrier = CarrierState {
        position_m: carrier.position_m + carrier.velocity_mps * 0.1,
        ..carrier
    };
    let r = reference.step(t + 0.1, &uav, &carrier).unwrap();
    assert!((fresh.command.control - r.command.control).abs() < 1e-8);
}

#[test]
fn unix_clock_ages_are_the_server_s_time_minus_the_measurement_s() {
    let mut s = session(
        LawKind::SptClosedLoop,
        TelemetrySettings {
            max_age_s: Some(0.3),
            clock: TelemetryClock::Unix,
            ..Default::default()
        },
    );
    let (_, uav, carrier) = track(0);
    let now = 1.8e9;
    let at = Arrival {
        stream_s: 0.0,
        unix_s: now,
    };
    // The very first message can be stale on a shared clock.
    let old = s
        .step_telemetry(&telemetry(now - 2.0, uav, carrier), at)
        .unwrap();
    assert_eq!(old.command.phase, Phase::Hold);
    let ok = s
        .step_telemetry(&telemetry(now - 0.1, uav, carrier), at)
        .unwrap();
    assert_ne!(ok.command.phase, Phase::Hold);
    assert!((ok.telemetry_age_s - 0.1).abs() < 1e-6);
    assert!((ok.valid_until_s - (now + 0.2)).abs() < 1e-6);
}

#[test]
fn silence_ends_with_a_hold_timed_from_the_last_fresh_telemetry() {
    let mut s = session(
        LawKind::SptClosedLoop,
        TelemetrySettings {
            silence_timeout_s: 2.0,
            ..Default::default()
        },
    );
    // Before any telemetry the deadline counts from the stream's opening.
    assert_eq!(s.silence_deadline_s(0.0), 2.0);
    let (t, uav, carrier) = track(1);
    let c = s
        .step_telemetry(
            &telemetry(t, uav, carrier),
            Arrival {
                stream_s: 0.7,
                unix_s: 0.0,
            },
        )
        .unwrap();
    assert_eq!(c.valid_until_s, t + 2.0);
    assert_eq!(s.silence_deadline_s(0.0), 2.7);
    let hold = s.silence_hold(2.7);
    assert_eq!(hold.command.phase, Phase::Hold);
    assert!((hold.time_s - (t + 2.0)).abs() < 1e-12);
    assert_eq!(hold.command.commanded_heading_rad, uav.heading_rad);
    assert!(hold
        .command
        .detail
        .as_deref()
        .unwrap()
        .contains("no fresh telemetry for 2 s"));
    // Rejected telemetry is not fresh: it moves no deadline.
    let bad = UavState {
        speed_mps: -1.0,
        ..uav
    };
    assert!(s.step(5.0, &bad, &carrier).is_err());
    assert_eq!(s.silence_deadline_s(0.0), 2.7);
}

#[test]
fn the_estimated_carrier_steers_when_velocity_is_not_measured() {
    // Positions only, 1 m noise, 10 Hz, a carrier at (8, 3) m/s: after 20 s the filter's
    // velocity is within 4 sigma of the truth (its own covariance, reported), and the command
    // is the one the true carrier would give to within what the velocity error moves it.
    let settings = EstimatorSettings {
        position_sigma_m: 1.0,
        ..Default::default()
    };
    let mut s = session(
        LawKind::SptClosedLoop,
        TelemetrySettings {
            actuation_latency_s: 0.1,
            carrier_estimation: Some(settings),
            ..Default::default()
        },
    );
    let mut draws = crate::examples::Draws(0x1234_5678);
    let mut normal = || draws.normal();
    let truth = Vector2::new(8.0, 3.0);
    let uav = UavState {
        position_m: Vector2::new(0.0, 0.0),
        heading_rad: 0.3,
        speed_mps: 20.0,
    };
    let mut last = None;
    for k in 0..200 {
        let t = 0.1 * k as f64;
        let p = Vector2::new(1500.0, 200.0) + truth * t;
        let carrier = CarrierState {
            position_m: p + Vector2::new(normal(), normal()),
            // Unsent: not at rest, just not measured.
            velocity_mps: Vector2::zeros(),
        };
        let msg = Telemetry {
            carrier_velocity_measured: false,
            ..telemetry(t, uav, carrier)
        };
        last = Some(s.step_telemetry(&msg, Arrival::at_measurement(t)).unwrap());
    }
    let c = last.unwrap();
    let e = c.carrier_estimate.expect("estimation reports its estimate");
    assert!((e.time_s - (19.9 + 0.1)).abs() < 1e-9);
    let err = e.velocity_mps() - truth;
    let (sx, sy) = (e.covariance[(2, 2)].sqrt(), e.covariance[(3, 3)].sqrt());
    assert!(
        err.x.abs() < 4.0 * sx && err.y.abs() < 4.0 * sy && sx < 0.5,
        "{err:?} sigma ({sx}, {sy})"
    );
    // The command with the true carrier at the same moment.
    let mut exact = session(LawKind::SptClosedLoop, TelemetrySettings::default());
    let truth_then = CarrierState {
        position_m: Vector2::new(1500.0, 200.0) + truth * 20.0,
        velocity_mps: truth,
    };
    let r = exact.step(20.0, &uav, &truth_then).unwrap();
    assert!(
        (c.command.time_to_go_s - r.command.time_to_go_s).abs() < 0.02 * r.command.time_to_go_s,
        "{} vs {}",
        c.command.time_to_go_s,
        r.command.time_to_go_s
    );
}

#[test]
fn only_the_open_loop_holds_for_a_track_not_established_unless_the_setup_says_so() {
    // Positions only, 1 m noise at 20 Hz: the filter's velocity sigma is 30 m/s (its prior) at
    // the first message and falls below 1 m/s after about a second. By default the open loop
    // holds until then; the closed-loop laws steer from the first message; a stated limit holds
    // any law.
    let estimating = |limit: Option<f64>| TelemetrySettings {
        carrier_estimation: Some(EstimatorSettings {
            position_sigma_m: 1.0,
            ..Default::default()
        }),
        max_velocity_sigma_mps: limit,
        ..Default::default()
    };
    let uav = UavState {
        position_m: Vector2::zeros(),
        heading_rad: 0.3,
        speed_mps: 20.0,
    };
    // The phases of the first 2 s, and the detail of the first hold.
    let phases = |law: LawKind, limit: Option<f64>| {
        let mut s = session(law, estimating(limit));
        let mut draws = crate::examples::Draws(0x5EED);
        let mut detail = None;
        let held: Vec<bool> = (0..40)
            .map(|k| {
                let t = 0.05 * k as f64;
                let carrier = CarrierState {
                    position_m: Vector2::new(900.0 + 8.0 * t, 300.0 + 3.0 * t)
                        + Vector2::new(draws.normal(), draws.normal()),
                    velocity_mps: Vector2::zeros(),
                };
                let msg = Telemetry {
                    carrier_velocity_measured: false,
                    ..telemetry(t, uav, carrier)
                };
                let c = s.step_telemetry(&msg, Arrival::at_measurement(t)).unwrap();
                let hold = c.command.phase == Phase::Hold;
                if hold && detail.is_none() {
                    detail = c.command.detail;
                }
                hold
            })
            .collect();
        (held, detail)
    };
    let (open, detail) = phases(LawKind::SptOpenLoop, None);
    let established = open
        .iter()
        .position(|&h| !h)
        .expect("the track is established");
    assert!(open[..established].iter().all(|&h| h), "{open:?}");
    assert!(open[established..].iter().all(|&h| !h), "{open:?}");
    // About a second at 1 m and 20 Hz.
    assert!((10..=30).contains(&established), "{established}");
    let detail = detail.expect("a hold says why");
    assert!(
        detail.contains("track not established") && detail.contains("(1 m/s)"),
        "{detail}"
    );
    // A stated limit is taken as stated: one above the prior's 30 m/s lifts the open loop's
    // hold, and 3 m/s holds a closed-loop law for a shorter time than 1 m/s does, but holds it.
    let (lifted, _) = phases(LawKind::SptOpenLoop, Some(1e6));
    assert!(lifted.iter().all(|&h| !h), "{lifted:?}");
    for law in [
        LawKind::SptClosedLoop,
        LawKind::OptimalFeedback,
        LawKind::ProportionalNavigation,
    ] {
        let (closed, _) = phases(law, None);
        assert!(closed.iter().all(|&h| !h), "{law:?}: {closed:?}");
        let (stated, _) = phases(law, Some(1.0));
        assert_eq!(stated, open, "{law:?} with a stated limit of 1 m/s");
        let (looser, _) = phases(law, Some(3.0));
        let held = looser.iter().take_while(|&&h| h).count();
        assert!(looser[held..].iter().all(|&h| !h), "{law:?}: {looser:?}");
        assert!(
            (1..established).contains(&held),
            "{law:?}: {held} of {established}"
        );
    }
}
