//! `guide`: plays the vehicle against servers: telemetry out, commands flown, a live line.

use super::scenario::{capture_radius_or_default, FlightArgs};
use super::units::Units;
use super::Error;
use crate::client::{GuidanceSession, Replicas};
use crate::guidance::LawKind;
use crate::problem::Scenario;
use crate::service::pb;
use nalgebra::Vector2;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    flight: FlightArgs,
    #[arg(long, value_delimiter = ',', required = true)]
    server: Vec<String>,
    #[arg(long, default_value_t = 0.01)]
    period_s: f64,
    /// Pace telemetry in real time.
    #[arg(long)]
    realtime: bool,
    #[arg(long)]
    json: bool,
}

impl Args {
    pub async fn run(self) -> Result<i32, Error> {
        let Self {
            flight,
            server,
            period_s,
            realtime,
            json,
        } = self;
        let sc = flight.scenario.noted()?;
        guide(
            &sc,
            flight.scenario.units,
            flight.law_choice(),
            &server,
            period_s,
            realtime,
            json,
        )
        .await
    }
}

fn vec2(v: Vector2<f64>) -> Option<pb::Vec2> {
    Some(pb::Vec2 { x: v.x, y: v.y })
}

async fn guide(
    sc: &Scenario,
    u: Units,
    (l, navigation_constant): (LawKind, Option<f64>),
    servers: &[String],
    period_s: f64,
    realtime: bool,
    json: bool,
) -> Result<i32, Error> {
    let capture = capture_radius_or_default(sc);
    let setup = pb::GuidanceSetup {
        limits: Some(pb::UavLimits {
            min_turn_radius_m: sc.min_turn_radius_m,
        }),
        control_weight: sc.control_weight,
        hard_control_bound: sc.hard_control_bound,
        law: crate::service::convert::law_to_pb(l) as i32,
        capture_radius_m: capture,
        navigation_constant,
        ..Default::default()
    };
    let mut session = GuidanceSession::new(Replicas::new(servers)?, setup);
    let (mut pos, mut psi, speed) = (sc.uav.position_m, sc.uav.heading_rad, sc.uav.speed_mps);
    let start = Instant::now();
    let r0 = (sc.carrier.position_m - pos).norm();
    let t_max = 100.0 * r0 / speed.max(1e-9) + 1000.0 * period_s;
    let mut k = 0u64;
    // The live progress line: drawn on a terminal only (no carriage returns in a log).
    let line = indicatif::ProgressBar::new_spinner();
    let (end, t_end, range_end) = loop {
        let t = k as f64 * period_s;
        let carrier = sc.carrier.position_m + sc.carrier.velocity_mps * t;
        let tel = pb::Telemetry {
            time_s: t,
            uav: Some(pb::UavState {
                position_m: vec2(pos),
                heading_rad: psi,
                speed_mps: speed,
            }),
            carrier: Some(pb::CarrierState {
                position_m: vec2(carrier),
                velocity_mps: vec2(sc.carrier.velocity_mps),
                turn_rate_radps: None,
            }),
            actuation_latency_s: None,
        };
        let cmd = session.command(tel).await?;
        if !json {
            line.set_message(format!(
                "t {t:8.3} s  range {:10.3} {}  time to go {:9.3} s  phase {:<12}",
                u.in_units(cmd.range_m),
                u.label(),
                cmd.time_to_go_s,
                format!(
                    "{:?}",
                    pb::Phase::try_from(cmd.phase).unwrap_or(pb::Phase::Unspecified)
                )
            ));
        }
        if cmd.phase == pb::Phase::Captured as i32 {
            break ("captured", t, cmd.range_m);
        }
        if t > t_max {
            break ("time limit", t, cmd.range_m);
        }
        // Fly one period with the commanded turn rate (exact arc).
        let w = cmd.turn_rate_radps;
        let h = period_s;
        if w.abs() < 1e-12 {
            pos += Vector2::new(psi.cos(), psi.sin()) * speed * h;
        } else {
            pos += Vector2::new(
                (psi + w * h).sin() - psi.sin(),
                psi.cos() - (psi + w * h).cos(),
            ) * (speed / w);
        }
        psi += w * h;
        k += 1;
        if realtime {
            let due = start + Duration::from_secs_f64(k as f64 * period_s);
            tokio::time::sleep_until(due.into()).await;
        }
    };
    if json {
        println!(
            "{}",
            serde_json::json!({"end": end, "time_s": t_end, "range": u.in_units(range_end), "units": u.label(), "failovers": session.failovers})
        );
    } else {
        line.finish_and_clear();
        println!(
            "{end} at {t_end:.3} s, range {:.4} {} ({} failovers)",
            u.in_units(range_end),
            u.label(),
            session.failovers
        );
    }
    Ok(if end == "captured" { 0 } else { 4 })
}
