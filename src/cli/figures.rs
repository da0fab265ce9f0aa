//! The paper's Figures 4-8 (trajectory in the relative frame, control and heading histories,
//! for delta = 0.08 and 0.02, open loop, closed loop and the exact optimum overlaid), and the
//! delta sweep of the SPT's cost gap on log-log axes.

use super::svg::{Plot, Series};
use crate::dynamics::kinematic::relative;
use crate::frames::RelativeState;
use crate::optimal;
use crate::spt::{self, Form};
use std::path::{Path, PathBuf};

use crate::examples::{paper_relative as paper, METRES_PER_FOOT};

const N: usize = 300;

/// `(t, state, control)` samples of the three solutions.
type Histories = [(String, Vec<(f64, RelativeState, f64)>); 3];

fn histories(delta: f64) -> Result<Histories, super::Error> {
    let (p, s) = paper(delta);
    let pred = spt::predict(&p, &s)?;
    let fly = |form| {
        let f = spt::fly_spt(&p, &s, &pred, form, 0.0, true);
        (0..N)
            .map(|i| {
                // Up to, not at, the end: there the range is zero and the feedback law's
                // collision heading is undefined (its last value is meaningless).
                let t = f.time_s * i as f64 / N as f64;
                let st = match form {
                    Form::OpenLoop => f.state_at(&p, &spt::open_loop_law(&pred), t),
                    Form::ClosedLoop => f.state_at(&p, &spt::closed_loop_law(&p), t),
                };
                let rs = relative(&st);
                let c = match form {
                    Form::OpenLoop => pred.layer.control_at(t),
                    Form::ClosedLoop => spt::feedback(&p, &rs).control,
                };
                (t, rs, c)
            })
            .collect::<Vec<_>>()
    };
    let exact = optimal::solve(&p, &s).map_err(|e| e.to_string())?;
    let times: Vec<f64> = (0..N)
        .map(|i| exact.time_s * i as f64 / (N - 1) as f64)
        .collect();
    let ex = times
        .iter()
        .zip(exact.sample(&p, &s, &times))
        .map(|(&t, (rs, c))| (t, rs, c))
        .collect();
    Ok([
        ("SPT open loop".into(), fly(Form::OpenLoop)),
        ("SPT closed loop".into(), fly(Form::ClosedLoop)),
        ("exact optimum".into(), ex),
    ])
}

const COLORS: [&str; 3] = ["#d62728", "#1f77b4", "#2ca02c"];

fn plot(
    title: String,
    x: &str,
    y: &str,
    h: &Histories,
    f: impl Fn(&(f64, RelativeState, f64)) -> (f64, f64),
) -> Plot {
    Plot {
        title,
        x_label: x.into(),
        y_label: y.into(),
        log_x: false,
        log_y: false,
        series: h
            .iter()
            .enumerate()
            .map(|(i, (name, pts))| Series {
                name: name.clone(),
                points: pts.iter().map(&f).collect(),
                color: COLORS[i],
                dashed: i == 2,
            })
            .collect(),
        marks: vec![],
    }
}

/// The cost gaps `J_SPT - J*` over a sweep of delta.
pub fn delta_sweep() -> Result<Vec<(f64, f64, f64)>, super::Error> {
    let mut out = vec![];
    for k in 0..13 {
        let delta = 0.005 * 2f64.powf(k as f64 * 5.0 / 12.0);
        let (p, s) = paper(delta);
        let pred = spt::predict(&p, &s)?;
        let exact = optimal::solve(&p, &s).map_err(|e| e.to_string())?;
        let open = spt::fly_spt(&p, &s, &pred, Form::OpenLoop, 0.0, false);
        let closed = spt::fly_spt(&p, &s, &pred, Form::ClosedLoop, 0.0, false);
        out.push((delta, open.cost - exact.cost, closed.cost - exact.cost));
    }
    Ok(out)
}

pub fn write_all(dir: &Path) -> Result<Vec<PathBuf>, super::Error> {
    std::fs::create_dir_all(dir)?;
    let mut written = vec![];
    let mut write = |name: String, p: Plot| -> Result<(), super::Error> {
        let path = dir.join(name);
        std::fs::write(&path, p.render())?;
        written.push(path);
        Ok(())
    };
    for delta in [0.08, 0.02] {
        let h = histories(delta)?;
        write(
            format!("trajectory_delta_{delta}.svg"),
            plot(
                format!("Carrier relative to the UAV, delta = {delta} (ft)"),
                "x (ft)",
                "y (ft)",
                &h,
                // In feet, as the paper draws it.
                |(_, s, _)| (s.x_m / METRES_PER_FOOT, s.y_m / METRES_PER_FOOT),
            ),
        )?;
        write(
            format!("control_delta_{delta}.svg"),
            plot(
                format!("Control history, delta = {delta}"),
                "t (s)",
                "c",
                &h,
                |(t, _, c)| (*t, *c),
            ),
        )?;
        write(
            format!("heading_delta_{delta}.svg"),
            plot(
                format!("Heading history, delta = {delta}"),
                "t (s)",
                "heading (rad)",
                &h,
                |(t, s, _)| (*t, s.heading_rad),
            ),
        )?;
    }
    let sweep = delta_sweep()?;
    write(
        "delta_sweep.svg".into(),
        Plot {
            title: "SPT cost gap J - J* against delta (paper geometry, beta = 3.5)".into(),
            x_label: "delta = R_c / R0".into(),
            y_label: "J - J* (s)".into(),
            log_x: true,
            log_y: true,
            series: vec![
                Series {
                    name: "SPT open loop (first order)".into(),
                    points: sweep.iter().map(|r| (r.0, r.1)).collect(),
                    color: COLORS[0],
                    dashed: false,
                },
                Series {
                    name: "SPT closed loop (third order)".into(),
                    points: sweep.iter().map(|r| (r.0, r.2)).collect(),
                    color: COLORS[1],
                    dashed: false,
                },
            ],
            marks: vec![],
        },
    )?;
    Ok(written)
}
