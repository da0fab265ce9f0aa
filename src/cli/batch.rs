//! `plan --batch`: every row of a CSV file planned, one output row per input row whatever its
//! outcome. Columns are found by their names (any order, quoted or not); a missing or unknown
//! column stops the batch before anything is planned.

use super::plan::{plan_one, Outcome};
use super::units::Units;
use super::Error;
use crate::client::Replicas;
use crate::frames::{CarrierState, UavState};
use crate::planner::{Method, PlanRequest};
use crate::problem::Scenario;
use nalgebra::Vector2;
use std::path::Path;

/// Batch columns (lengths in --units, speeds per second); the README lists them in this order.
pub const BATCH_COLUMNS: [&str; 12] = [
    "uav_x",
    "uav_y",
    "uav_heading_rad",
    "uav_speed",
    "carrier_x",
    "carrier_y",
    "carrier_vx",
    "carrier_vy",
    "turn_radius",
    "beta",
    "hard",
    "capture_radius",
];

/// One input row as written, by column name: each cell is parsed with its name in the error.
#[derive(serde::Deserialize)]
struct Row {
    uav_x: String,
    uav_y: String,
    uav_heading_rad: String,
    uav_speed: String,
    carrier_x: String,
    carrier_y: String,
    carrier_vx: String,
    carrier_vy: String,
    turn_radius: String,
    beta: String,
    hard: String,
    capture_radius: String,
}

fn number(name: &str, cell: &str) -> Result<f64, String> {
    cell.parse::<f64>()
        .map_err(|_| format!("{name}: not a number: {cell:?}"))
}

impl Row {
    fn scenario(&self, u: Units) -> Result<Scenario, String> {
        let length = |name: &str, cell: &str| number(name, cell).map(|x| u.to_m(x));
        let hard = match self.hard.as_str() {
            "true" | "1" => true,
            "false" | "0" | "" => false,
            other => return Err(format!("hard: not a boolean: {other:?}")),
        };
        Ok(Scenario {
            uav: UavState {
                position_m: Vector2::new(
                    length("uav_x", &self.uav_x)?,
                    length("uav_y", &self.uav_y)?,
                ),
                heading_rad: number("uav_heading_rad", &self.uav_heading_rad)?,
                speed_mps: length("uav_speed", &self.uav_speed)?,
            },
            carrier: CarrierState {
                position_m: Vector2::new(
                    length("carrier_x", &self.carrier_x)?,
                    length("carrier_y", &self.carrier_y)?,
                ),
                velocity_mps: Vector2::new(
                    length("carrier_vx", &self.carrier_vx)?,
                    length("carrier_vy", &self.carrier_vy)?,
                ),
            },
            min_turn_radius_m: length("turn_radius", &self.turn_radius)?,
            control_weight: number("beta", &self.beta)?,
            hard_control_bound: hard,
            capture_radius_m: length("capture_radius", &self.capture_radius)?,
        })
    }
}

/// The header must name every column once and nothing else.
fn check_header(header: &csv::StringRecord) -> Result<(), Error> {
    let expected = BATCH_COLUMNS.join(",");
    for name in header {
        if !BATCH_COLUMNS.contains(&name) {
            return Err(
                format!("batch header: unknown column {name:?} (the columns: {expected})").into(),
            );
        }
        if header.iter().filter(|h| *h == name).count() > 1 {
            return Err(format!("batch header: column {name:?} appears twice").into());
        }
    }
    for name in BATCH_COLUMNS {
        if !header.iter().any(|h| h == name) {
            return Err(
                format!("batch header: missing column {name:?} (the columns: {expected})").into(),
            );
        }
    }
    Ok(())
}

pub(super) async fn run_batch(
    path: &Path,
    u: Units,
    m: Method,
    servers: &Option<Replicas>,
    json: bool,
) -> Result<i32, Error> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let header = reader.headers()?.clone();
    if header.is_empty() {
        return Err("empty batch file".into());
    }
    check_header(&header)?;
    let rows: Vec<csv::StringRecord> = reader.records().collect::<Result<_, _>>()?;
    let l = u.label();
    let mut out = csv::Writer::from_writer(vec![]);
    if !json {
        out.write_record([
            "row",
            "status",
            "method_used",
            "time_to_intercept_s",
            "cost",
            &format!("miss_distance_{l}"),
            "collision_heading_rad",
            "reason",
        ])?;
    }
    let mut records = Vec::new();
    let bar = indicatif::ProgressBar::new(rows.len() as u64).with_style(
        indicatif::ProgressStyle::with_template("[{bar:30}] {pos}/{len}")?.progress_chars("#."),
    );
    let mut counts = [0usize; 3];
    for (i, record) in rows.iter().enumerate() {
        let parsed = if record.len() == header.len() {
            record
                .deserialize::<Row>(Some(&header))
                .map_err(|e| e.to_string())
                .and_then(|r| r.scenario(u))
        } else {
            Err(format!(
                "expected {} columns, found {}",
                header.len(),
                record.len()
            ))
        };
        let outcome = match parsed {
            Err(e) => Outcome::Invalid(e),
            Ok(sc) => {
                let req = PlanRequest {
                    scenario: sc,
                    method: m,
                    trajectory_samples: 0,
                    compare_with_optimal: false,
                    carrier_turn_rate_radps: 0.0,
                    earliest_capture_time_s: None,
                };
                plan_one(&req, servers, u).await?
            }
        };
        bar.inc(1);
        let row = (i + 1).to_string();
        match outcome {
            Outcome::Planned(p) => {
                counts[0] += 1;
                let miss = p.miss_distance.map_or(String::new(), |m| m.to_string());
                out.write_record([
                    row.as_str(),
                    "ok",
                    &p.method_used,
                    &p.time_to_intercept_s.to_string(),
                    &p.cost.to_string(),
                    &miss,
                    &p.collision_heading_rad.to_string(),
                    &p.warnings.join("; "),
                ])?;
                records.push(serde_json::json!({"row": i + 1, "status": "ok", "plan": p}));
            }
            Outcome::Infeasible { cause, reason } => {
                counts[1] += 1;
                out.write_record([row.as_str(), "no_intercept", "", "", "", "", "", &reason])?;
                records.push(serde_json::json!({"row": i + 1, "status": "no_intercept", "cause": cause, "reason": reason}));
            }
            Outcome::Invalid(reason) => {
                counts[2] += 1;
                out.write_record([row.as_str(), "invalid", "", "", "", "", "", &reason])?;
                records
                    .push(serde_json::json!({"row": i + 1, "status": "invalid", "reason": reason}));
            }
        }
    }
    bar.finish_and_clear();
    let [ok, no_intercept, invalid] = counts;
    let n = rows.len();
    eprintln!("{n}/{n} rows: {ok} ok, {no_intercept} no intercept, {invalid} invalid");
    if json {
        println!("{}", serde_json::to_string_pretty(&records)?);
    } else {
        print!("{}", String::from_utf8(out.into_inner()?)?);
    }
    Ok(0)
}
