//! `plan-fleet`: a fleet's landings from two CSV files, offline or on a server; a table, JSON or
//! CSV, and an SVG of the assignment (offline: paths coloured by carrier, capture order marked).
//!
//! `uavs.csv`: `id,x_m,y_m,heading_rad,speed_mps,min_turn_radius_m,control_weight,hard_control_bound`
//! `carriers.csv`: `id,x_m,y_m,vx_mps,vy_mps,landing_slots,min_separation_s` (SI units).

use super::output::csv_text;
use super::svg::{Mark, Plot, Series};
use super::Error;
use crate::fleet::{self, FleetCarrier, FleetRequest, FleetUav, Objective, ValidFleet};
use crate::frames::{CarrierState, UavState};
use crate::service::fleet::{fleet_request_pb, fleet_response};
use crate::service::pb;
use nalgebra::Vector2;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    uavs: PathBuf,
    #[arg(long)]
    carriers: PathBuf,
    #[arg(long, value_enum, default_value = "sum-of-costs")]
    objective: Objective,
    /// Plan on this server instead of offline.
    #[arg(long, conflicts_with = "svg")]
    server: Option<String>,
    #[arg(long, conflicts_with = "csv")]
    json: bool,
    /// One CSV row per UAV (landed or not).
    #[arg(long)]
    csv: bool,
    /// Write an SVG of the assignment here (offline only: it samples the plans).
    #[arg(long)]
    svg: Option<PathBuf>,
}

#[derive(serde::Deserialize)]
struct UavRow {
    id: String,
    x_m: f64,
    y_m: f64,
    heading_rad: f64,
    speed_mps: f64,
    min_turn_radius_m: f64,
    control_weight: f64,
    hard_control_bound: bool,
}

#[derive(serde::Deserialize)]
struct CarrierRow {
    id: String,
    x_m: f64,
    y_m: f64,
    vx_mps: f64,
    vy_mps: f64,
    landing_slots: u32,
    min_separation_s: f64,
}

fn rows<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, Error> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    r.deserialize()
        .enumerate()
        .map(|(k, row)| row.map_err(|e| format!("{} row {}: {e}", path.display(), k + 1).into()))
        .collect()
}

pub fn read_request(
    uavs: &Path,
    carriers: &Path,
    objective: Objective,
) -> Result<FleetRequest, Error> {
    let uavs = rows::<UavRow>(uavs)?
        .into_iter()
        .map(|u| FleetUav {
            id: u.id,
            state: UavState {
                position_m: Vector2::new(u.x_m, u.y_m),
                heading_rad: u.heading_rad,
                speed_mps: u.speed_mps,
            },
            min_turn_radius_m: u.min_turn_radius_m,
            control_weight: u.control_weight,
            hard_control_bound: u.hard_control_bound,
        })
        .collect();
    let carriers = rows::<CarrierRow>(carriers)?
        .into_iter()
        .map(|c| FleetCarrier {
            id: c.id,
            state: CarrierState {
                position_m: Vector2::new(c.x_m, c.y_m),
                velocity_mps: Vector2::new(c.vx_mps, c.vy_mps),
            },
            landing_slots: c.landing_slots,
            min_separation_s: c.min_separation_s,
        })
        .collect();
    Ok(FleetRequest {
        uavs,
        carriers,
        objective,
    })
}

impl Args {
    pub async fn run(self) -> Result<i32, Error> {
        let req = read_request(&self.uavs, &self.carriers, self.objective)?;
        let reply = match &self.server {
            Some(url) => {
                let mut c = crate::client::connect(url).await?;
                c.plan_fleet(fleet_request_pb(&req)).await?.into_inner()
            }
            None => {
                let valid = ValidFleet::new(req.clone())?;
                let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
                let plan = fleet::plan_fleet(&valid, threads);
                if let Some(path) = &self.svg {
                    std::fs::write(path, svg(&valid, &plan).render())?;
                }
                fleet_response(&req, &plan)
            }
        };
        let out = if self.json {
            serde_json::to_string_pretty(&json(&reply))? + "\n"
        } else if self.csv {
            csv_of(&req, &reply)?
        } else {
            table(&reply)
        };
        print!("{out}");
        Ok(0)
    }
}

fn objective_name(o: i32) -> &'static str {
    match pb::FleetObjective::try_from(o) {
        Ok(pb::FleetObjective::LatestCapture) => "latest capture",
        _ => "sum of costs",
    }
}

fn table(r: &pb::PlanFleetResponse) -> String {
    let mut s = format!(
        "{:<12} {:>4} {:<12} {:>12} {:>12} {:>12} {:>8}\n",
        "carrier", "slot", "uav", "capture (s)", "cost (s)", "free (s)", "held"
    );
    for l in &r.landings {
        let held = l
            .plan
            .as_ref()
            .is_some_and(|p| p.held_capture_time_s.is_some());
        s += &format!(
            "{:<12} {:>4} {:<12} {:>12.3} {:>12.3} {:>12.3} {:>8}\n",
            l.carrier_id,
            l.slot,
            l.uav_id,
            l.capture_time_s,
            l.cost,
            l.free_cost,
            if held { "yes" } else { "" }
        );
    }
    for u in &r.unassigned {
        s += &format!("not landed: {} ({}): {}\n", u.uav_id, u.code, u.reason);
    }
    s += &format!(
        "objective ({}): {:.3} s; lower bound {:.3} s; gap {:.2}%\n",
        objective_name(r.objective),
        r.objective_value,
        r.lower_bound,
        100.0 * r.gap
    );
    s += &format!(
        "{} pairs planned ({} feasible); planning {:.3} s, assignment {:.3} s, sequencing {:.3} s\n",
        r.pairs_planned, r.pairs_feasible, r.planning_s, r.assignment_s, r.sequencing_s
    );
    s
}

fn json(r: &pb::PlanFleetResponse) -> serde_json::Value {
    serde_json::json!({
        "landings": r.landings.iter().map(|l| serde_json::json!({
            "uav_id": l.uav_id,
            "carrier_id": l.carrier_id,
            "slot": l.slot,
            "capture_time_s": l.capture_time_s,
            "cost": l.cost,
            "free_cost": l.free_cost,
            "free_capture_time_s": l.free_capture_time_s,
            "held": l.plan.as_ref().is_some_and(|p| p.held_capture_time_s.is_some()),
            "delay_cost_rate": l.plan.as_ref().map_or(0.0, |p| p.delay_cost_rate),
        })).collect::<Vec<_>>(),
        "unassigned": r.unassigned.iter().map(|u| serde_json::json!({
            "uav_id": u.uav_id, "code": u.code, "reason": u.reason,
        })).collect::<Vec<_>>(),
        "objective": objective_name(r.objective),
        "objective_value": r.objective_value,
        "lower_bound": r.lower_bound,
        "gap": r.gap,
        "pairs_planned": r.pairs_planned,
        "pairs_feasible": r.pairs_feasible,
        "planning_s": r.planning_s,
        "assignment_s": r.assignment_s,
        "sequencing_s": r.sequencing_s,
    })
}

/// One row per UAV, in the request's order.
fn csv_of(req: &FleetRequest, r: &pb::PlanFleetResponse) -> Result<String, Error> {
    let header = "uav_id,carrier_id,slot,capture_time_s,cost,free_cost,held,code,reason";
    let rows = req.uavs.iter().map(|u| {
        if let Some(l) = r.landings.iter().find(|l| l.uav_id == u.id) {
            let held = l
                .plan
                .as_ref()
                .is_some_and(|p| p.held_capture_time_s.is_some());
            vec![
                u.id.clone(),
                l.carrier_id.clone(),
                l.slot.to_string(),
                l.capture_time_s.to_string(),
                l.cost.to_string(),
                l.free_cost.to_string(),
                held.to_string(),
                String::new(),
                String::new(),
            ]
        } else {
            let n = r.unassigned.iter().find(|n| n.uav_id == u.id);
            vec![
                u.id.clone(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                n.map_or(String::new(), |n| n.code.clone()),
                n.map_or(String::new(), |n| n.reason.clone()),
            ]
        }
    });
    csv_text(header.split(','), rows)
}

const PALETTE: [&str; 8] = [
    "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

/// The assignment in the world frame: each carrier's track to its last capture (dashed, in the
/// legend), each landing's path in its carrier's colour, its capture marked `#slot uav`.
fn svg(valid: &ValidFleet, plan: &fleet::FleetPlan) -> Plot {
    let req = valid.request();
    let color = |j: usize| PALETTE[j % PALETTE.len()];
    let mut series = vec![];
    let mut marks = vec![];
    for (j, c) in req.carriers.iter().enumerate() {
        let last = plan
            .landings
            .iter()
            .filter(|l| l.carrier == j)
            .map(|l| l.plan.time_s)
            .fold(0.0, f64::max);
        series.push(Series {
            name: format!("{} (carrier)", c.id),
            points: (0..=20)
                .map(|k| {
                    let p = c.state.position_m + c.state.velocity_mps * (last * k as f64 / 20.0);
                    (p.x, p.y)
                })
                .collect(),
            color: color(j),
            dashed: true,
        });
    }
    for l in &plan.landings {
        let pr = valid.problem(l.uav, l.carrier);
        let carrier = &req.carriers[l.carrier].state;
        let times: Vec<f64> = (0..=60).map(|k| l.plan.time_s * k as f64 / 60.0).collect();
        let points: Vec<(f64, f64)> = times
            .iter()
            .zip(l.plan.sample(&pr.params, &pr.initial, &times))
            .map(|(&t, (s, _))| {
                let c = carrier.position_m + carrier.velocity_mps * t;
                let u = c - pr.frame.vector_to_world(Vector2::new(s.x_m, s.y_m));
                (u.x, u.y)
            })
            .collect();
        if let Some(&(x, y)) = points.last() {
            marks.push(Mark {
                x,
                y,
                label: format!("#{} {}", l.slot, req.uavs[l.uav].id),
                color: color(l.carrier),
            });
        }
        series.push(Series {
            name: String::new(),
            points,
            color: color(l.carrier),
            dashed: false,
        });
    }
    Plot {
        title: format!(
            "Fleet: {} of {} UAVs landed ({})",
            plan.landings.len(),
            req.uavs.len(),
            match plan.objective {
                Objective::SumOfCosts => "sum of costs",
                Objective::LatestCapture => "latest capture",
            }
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        log_x: false,
        log_y: false,
        series,
        marks,
    }
}
