//! What `plan` prints, from the core's plan or the server's reply: a table, JSON or CSV.

use super::units::Units;
use crate::planner::Plan;
use crate::service::pb;

#[derive(Debug, Clone, serde::Serialize)]
pub struct SampleOut {
    pub time_s: f64,
    pub uav_x: f64,
    pub uav_y: f64,
    pub uav_heading_rad: f64,
    pub carrier_x: f64,
    pub carrier_y: f64,
    pub control: f64,
    pub range: f64,
}

/// A plan in the command line's units (lengths in `units`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlanOut {
    pub units: Units,
    pub method_used: String,
    pub method_reason: String,
    pub time_to_intercept_s: f64,
    pub cost: f64,
    pub collision_heading_rad: f64,
    pub miss_distance: Option<f64>,
    pub captured: bool,
    pub delta: f64,
    pub layer_ratio: f64,
    pub hard_bound_active: bool,
    pub turn_direction: String,
    pub turn_duration_s: f64,
    pub predicted_cost: f64,
    pub optimal_cost: Option<f64>,
    pub optimality_gap: Option<f64>,
    /// The capture time the plan was held to (`--earliest-capture-time` later than the free
    /// optimum's), and its cost per second of delay `dJ/dT`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_capture_time_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay_cost_rate: Option<f64>,
    pub warnings: Vec<String>,
    pub trajectory: Vec<SampleOut>,
}

impl PlanOut {
    pub fn from_plan(p: &Plan, u: Units) -> Self {
        let d = &p.diagnostics;
        Self {
            units: u,
            method_used: format!("{:?}", p.method_used),
            method_reason: p.method_reason.clone(),
            time_to_intercept_s: p.time_to_intercept_s,
            cost: p.cost,
            collision_heading_rad: p.collision_heading_rad,
            miss_distance: p.miss_distance_m.map(|m| u.in_units(m)),
            captured: p.captured,
            delta: d.delta,
            layer_ratio: d.layer_ratio,
            hard_bound_active: d.hard_bound_active,
            turn_direction: format!("{:?}", d.turn_direction),
            turn_duration_s: d.turn_duration_s,
            predicted_cost: d.predicted_cost,
            optimal_cost: p.optimal.map(|o| o.cost),
            optimality_gap: p.optimality_gap,
            held_capture_time_s: p.optimal.and_then(|o| o.held_capture_time_s),
            delay_cost_rate: p
                .optimal
                .filter(|o| o.held_capture_time_s.is_some())
                .map(|o| o.delay_cost_rate),
            warnings: p.warnings.clone(),
            trajectory: p
                .trajectory
                .iter()
                .map(|s| SampleOut {
                    time_s: s.time_s,
                    uav_x: u.in_units(s.uav_position_m.x),
                    uav_y: u.in_units(s.uav_position_m.y),
                    uav_heading_rad: s.uav_heading_rad,
                    carrier_x: u.in_units(s.carrier_position_m.x),
                    carrier_y: u.in_units(s.carrier_position_m.y),
                    control: s.control,
                    range: u.in_units(s.range_m),
                })
                .collect(),
        }
    }

    pub fn from_reply(r: &pb::PlanInterceptResponse, u: Units) -> Self {
        let d = r.diagnostics.unwrap_or_default();
        let xy = |v: Option<pb::Vec2>| {
            v.map_or((f64::NAN, f64::NAN), |v| (u.in_units(v.x), u.in_units(v.y)))
        };
        let method = match pb::Method::try_from(r.method_used) {
            Ok(pb::Method::Auto) => "Auto",
            Ok(pb::Method::SptOpenLoop) => "SptOpenLoop",
            Ok(pb::Method::SptClosedLoop) => "SptClosedLoop",
            Ok(pb::Method::Optimal) => "Optimal",
            Err(_) => "Unknown",
        };
        let turn = match pb::TurnDirection::try_from(d.turn_direction) {
            Ok(pb::TurnDirection::Left) => "Left",
            Ok(pb::TurnDirection::Right) => "Right",
            Ok(pb::TurnDirection::Straight) => "Straight",
            _ => "Unspecified",
        };
        Self {
            units: u,
            method_used: method.into(),
            method_reason: r.method_reason.clone(),
            time_to_intercept_s: r.time_to_intercept_s,
            cost: r.cost,
            collision_heading_rad: r.collision_heading_rad,
            miss_distance: r.miss_distance_m.map(|m| u.in_units(m)),
            captured: r.captured,
            delta: d.delta,
            layer_ratio: d.layer_ratio,
            hard_bound_active: d.hard_bound_active,
            turn_direction: turn.into(),
            turn_duration_s: d.turn_duration_s,
            predicted_cost: d.predicted_cost,
            optimal_cost: r.optimal_cost,
            optimality_gap: r.optimality_gap,
            held_capture_time_s: r.optimal.as_ref().and_then(|o| o.held_capture_time_s),
            delay_cost_rate: r
                .optimal
                .as_ref()
                .filter(|o| o.held_capture_time_s.is_some())
                .map(|o| o.delay_cost_rate),
            warnings: r.warnings.clone(),
            trajectory: r
                .trajectory
                .iter()
                .map(|s| {
                    let (ux, uy) = xy(s.uav_position_m);
                    let (cx, cy) = xy(s.carrier_position_m);
                    SampleOut {
                        time_s: s.time_s,
                        uav_x: ux,
                        uav_y: uy,
                        uav_heading_rad: s.uav_heading_rad,
                        carrier_x: cx,
                        carrier_y: cy,
                        control: s.control,
                        range: u.in_units(s.range_m),
                    }
                })
                .collect(),
        }
    }

    pub fn table(&self) -> String {
        let l = self.units.label();
        let mut rows = vec![
            (
                "method",
                format!("{} ({})", self.method_used, self.method_reason),
            ),
            (
                "time to intercept",
                format!("{:.6} s", self.time_to_intercept_s),
            ),
            ("cost J", format!("{:.6}", self.cost)),
            (
                "collision heading",
                format!("{:.6} rad", self.collision_heading_rad),
            ),
            ("captured", self.captured.to_string()),
            ("delta", format!("{:.4}", self.delta)),
            ("layer ratio", format!("{:.2}", self.layer_ratio)),
            (
                "turn",
                format!("{} for {:.4} s", self.turn_direction, self.turn_duration_s),
            ),
            ("hard bound active", self.hard_bound_active.to_string()),
            ("SPT predicted cost", format!("{:.6}", self.predicted_cost)),
        ];
        if let Some(m) = self.miss_distance {
            rows.push(("miss distance", format!("{m:.4} {l}")));
        }
        if let Some(c) = self.optimal_cost {
            rows.push(("optimal cost", format!("{c:.7}")));
        }
        if let Some(g) = self.optimality_gap {
            rows.push(("optimality gap", format!("{g:.3e}")));
        }
        if let (Some(t), Some(h)) = (self.held_capture_time_s, self.delay_cost_rate) {
            rows.push(("held capture time", format!("{t:.6} s")));
            rows.push(("delay cost rate", format!("{h:.6} per s")));
        }
        for w in &self.warnings {
            rows.push(("warning", w.clone()));
        }
        let width = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
        rows.iter()
            .map(|(k, v)| format!("{k:<width$}  {v}\n"))
            .collect()
    }

    pub fn csv(&self) -> Result<String, super::Error> {
        let l = self.units.label();
        let header = format!("time_s,uav_x_{l},uav_y_{l},uav_heading_rad,carrier_x_{l},carrier_y_{l},control,range_{l}");
        let rows = self.trajectory.iter().map(|s| {
            [
                s.time_s,
                s.uav_x,
                s.uav_y,
                s.uav_heading_rad,
                s.carrier_x,
                s.carrier_y,
                s.control,
                s.range,
            ]
            .map(|x| x.to_string())
        });
        csv_text(header.split(','), rows)
    }
}

/// CSV text: a header and rows, each cell quoted where it needs to be.
pub fn csv_text<H, R, C>(
    header: H,
    rows: impl IntoIterator<Item = R>,
) -> Result<String, super::Error>
where
    H: IntoIterator,
    H::Item: AsRef<[u8]>,
    R: IntoIterator<Item = C>,
    C: AsRef<[u8]>,
{
    let mut w = csv::Writer::from_writer(vec![]);
    w.write_record(header)?;
    for r in rows {
        w.write_record(r)?;
    }
    Ok(String::from_utf8(w.into_inner()?)?)
}
