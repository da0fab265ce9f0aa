//! `simulate`: a scenario flown closed-loop in the simulator, offline or on a server.

use super::output;
use super::scenario::{capture_radius_or_default, FlightArgs, ModelArg};
use super::units::Units;
use super::Error;
use crate::guidance::session::SessionSetup;
use crate::guidance::LawKind;
use crate::problem::Scenario;
use crate::service::pb;
use crate::simulation::scenario::{Simulation, SimulationRequest};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    flight: FlightArgs,
    #[arg(long, value_enum, default_value = "kinematic")]
    model: ModelArg,
    #[arg(long, default_value_t = 0.01)]
    period_s: f64,
    #[arg(long, default_value_t = 0.0)]
    max_duration_s: f64,
    #[arg(long)]
    server: Option<String>,
    #[arg(long, conflicts_with = "csv")]
    json: bool,
    #[arg(long)]
    csv: bool,
}

impl Args {
    pub async fn run(self) -> Result<i32, Error> {
        let Self {
            flight,
            model,
            period_s,
            max_duration_s,
            server,
            json,
            csv,
        } = self;
        let sc = flight.scenario.noted()?;
        let u = flight.scenario.units;
        let capture = capture_radius_or_default(&sc);
        let samples = simulate(
            &sc,
            capture,
            flight.law_choice(),
            model,
            period_s,
            max_duration_s,
            server.as_deref(),
        )
        .await?;
        print_samples(&samples, u, json, csv)?;
        Ok(
            if samples
                .last()
                .is_some_and(|s| s.end == pb::SimulationEnd::Captured as i32)
            {
                0
            } else {
                4
            },
        )
    }
}

async fn simulate(
    sc: &Scenario,
    capture_radius_m: f64,
    (l, navigation_constant): (LawKind, Option<f64>),
    model: ModelArg,
    period_s: f64,
    max_duration_s: f64,
    server: Option<&str>,
) -> Result<Vec<pb::SimulationSample>, Error> {
    let m = model.model();
    match server {
        None => {
            let req = SimulationRequest {
                uav: sc.uav,
                carrier: sc.carrier,
                setup: SessionSetup {
                    min_turn_radius_m: sc.min_turn_radius_m,
                    control_weight: sc.control_weight,
                    hard_control_bound: sc.hard_control_bound,
                    law: l,
                    capture_radius_m,
                    navigation_constant,
                    telemetry: Default::default(),
                },
                model: m,
                sample_period_s: period_s,
                max_duration_s,
                carrier_turn_rate_radps: 0.0,
            };
            let sim = Simulation::new(&req)?;
            Ok(sim
                .map(|s| crate::service::convert::simulation_sample(&s))
                .collect())
        }
        Some(url) => {
            let mut c = crate::client::connect(url).await?;
            let req = pb::SimulateInterceptRequest {
                uav: Some(crate::service::convert::uav_pb(&sc.uav)),
                carrier: Some(crate::service::convert::carrier_pb(&sc.carrier)),
                limits: Some(pb::UavLimits {
                    min_turn_radius_m: sc.min_turn_radius_m,
                }),
                control_weight: sc.control_weight,
                hard_control_bound: sc.hard_control_bound,
                law: crate::service::convert::law_to_pb(l) as i32,
                capture_radius_m,
                model: match model {
                    ModelArg::Kinematic => pb::Model::Kinematic,
                    ModelArg::PointMass => pb::Model::PointMass,
                } as i32,
                sample_period_s: period_s,
                realtime: false,
                max_duration_s,
                navigation_constant,
            };
            let mut stream = c.simulate_intercept(req).await?.into_inner();
            let mut out = vec![];
            while let Some(s) = stream.message().await? {
                out.push(s);
            }
            Ok(out)
        }
    }
}

fn end_name(e: i32) -> &'static str {
    match pb::SimulationEnd::try_from(e) {
        Ok(pb::SimulationEnd::Captured) => "captured",
        Ok(pb::SimulationEnd::ClosestApproach) => "closest approach",
        Ok(pb::SimulationEnd::TimeLimit) => "time limit",
        _ => "",
    }
}

fn print_samples(
    samples: &[pb::SimulationSample],
    u: Units,
    json: bool,
    csv: bool,
) -> Result<(), Error> {
    let l = u.label();
    let pos = |v: &Option<pb::UavState>| {
        v.as_ref()
            .and_then(|s| s.position_m)
            .map_or((f64::NAN, f64::NAN), |p| (u.in_units(p.x), u.in_units(p.y)))
    };
    if csv {
        let header = format!("time_s,uav_x_{l},uav_y_{l},uav_heading_rad,uav_speed_{l}ps,carrier_x_{l},carrier_y_{l},control,range_{l},thrust_n,angle_of_attack_rad,autopilot_limited,end");
        let rows = samples.iter().map(|s| {
            let (x, y) = pos(&s.uav);
            let c = s
                .carrier
                .and_then(|c| c.position_m)
                .map_or((f64::NAN, f64::NAN), |p| (u.in_units(p.x), u.in_units(p.y)));
            let uav = s.uav.unwrap_or_default();
            let cmd = s.command.clone().unwrap_or_default();
            [
                s.time_s,
                x,
                y,
                uav.heading_rad,
                u.in_units(uav.speed_mps),
                c.0,
                c.1,
                cmd.control,
                u.in_units(s.range_m),
                s.thrust_n,
                s.angle_of_attack_rad,
            ]
            .map(|v| v.to_string())
            .into_iter()
            .chain([s.autopilot_limited.to_string(), end_name(s.end).to_string()])
        });
        print!("{}", output::csv_text(header.split(','), rows)?);
        return Ok(());
    }
    let last = samples.last().ok_or("the simulation produced no sample")?;
    let limited = samples.iter().filter(|s| s.autopilot_limited).count();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "units": l, "end": end_name(last.end), "time_s": last.time_s, "final_range": u.in_units(last.range_m),
                "samples": samples.len(), "autopilot_limited_samples": limited,
            }))?
        );
    } else {
        println!("end                {}", end_name(last.end));
        println!("time               {:.4} s", last.time_s);
        println!("final range        {:.4} {l}", u.in_units(last.range_m));
        println!("samples            {}", samples.len());
        println!("autopilot limited  {limited} samples");
    }
    Ok(())
}
