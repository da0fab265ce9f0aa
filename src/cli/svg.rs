//! A minimal SVG line plot: axes with round ticks, optional log axes, a legend, one polyline
//! per series (named by `data-series`, so tests and scripts can find them).
//! Hand-written rather than a plotting crate: deterministic text (the same data, the same bytes)
//! with no font or system library.

use std::fmt::Write;

pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: &'static str,
    pub dashed: bool,
}

/// A labelled point (a dot and its text), in data coordinates.
pub struct Mark {
    pub x: f64,
    pub y: f64,
    pub label: String,
    pub color: &'static str,
}

pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    /// A series without a name is drawn but left out of the legend.
    pub series: Vec<Series>,
    pub marks: Vec<Mark>,
}

const W: f64 = 720.0;
const H: f64 = 480.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 60.0;

/// Round ticks over `[lo, hi]` and the decimals that print them.
fn nice_ticks(lo: f64, hi: f64) -> (Vec<f64>, usize) {
    let span = (hi - lo).max(1e-300);
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 7.0)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = vec![];
    while t <= hi + 1e-9 * step {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    (out, (-step.log10().floor()).max(0.0) as usize)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Plot {
    pub fn render(&self) -> String {
        let tx = |v: f64| if self.log_x { v.log10() } else { v };
        let ty = |v: f64| if self.log_y { v.log10() } else { v };
        let pts: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|&(x, y)| (tx(x), ty(y))))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
            (f64::MAX, f64::MIN, f64::MAX, f64::MIN),
            |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
        );
        if pts.is_empty() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = |lo: f64, hi: f64| {
            let p = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
            (lo - p, hi + p)
        };
        let (x0, x1) = pad(x0, x1);
        let (y0, y1) = pad(y0, y1);
        let px = |x: f64| LEFT + (x - x0) / (x1 - x0) * (W - LEFT - RIGHT);
        let py = |y: f64| H - BOTTOM - (y - y0) / (y1 - y0) * (H - TOP - BOTTOM);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="24" text-anchor="middle" font-size="15">{}</text>"#,
            W / 2.0,
            escape(&self.title)
        );
        let _ = writeln!(
            s,
            r#"<rect x="{LEFT}" y="{TOP}" width="{}" height="{}" fill="none" stroke="black"/>"#,
            W - LEFT - RIGHT,
            H - TOP - BOTTOM
        );
        let ticks = |lo: f64, hi: f64, log: bool| -> Vec<(f64, String)> {
            if log {
                (lo.ceil() as i64..=hi.floor() as i64)
                    .map(|v| (v as f64, format!("1e{v}")))
                    .collect()
            } else {
                let (t, dec) = nice_ticks(lo, hi);
                t.into_iter().map(|v| (v, format!("{v:.dec$}"))).collect()
            }
        };
        for (t, text) in ticks(x0, x1, self.log_x) {
            let x = px(t);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{text}</text>"##,
                H - BOTTOM,
                H - BOTTOM + 16.0
            );
        }
        for (t, text) in ticks(y0, y1, self.log_y) {
            let y = py(t);
            let _ = writeln!(
                s,
                r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{text}</text>"##,
                W - RIGHT,
                LEFT - 6.0,
                y + 4.0
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (LEFT + W - RIGHT) / 2.0,
            H - 16.0,
            escape(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>"#,
            (TOP + H - BOTTOM) / 2.0,
            (TOP + H - BOTTOM) / 2.0,
            escape(&self.y_label)
        );
        let lx = W - RIGHT - 200.0;
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="196" height="{}" fill="white" fill-opacity="0.85" stroke="#999"/>"##,
            lx - 6.0,
            TOP + 4.0,
            18.0 * self.series.iter().filter(|s| !s.name.is_empty()).count() as f64 + 6.0
        );
        let mut row = 0;
        for ser in &self.series {
            let mut d = String::new();
            for &(x, y) in &ser.points {
                let (x, y) = (tx(x), ty(y));
                if x.is_finite() && y.is_finite() {
                    let _ = write!(d, "{:.2},{:.2} ", px(x), py(y));
                }
            }
            let dash = if ser.dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            };
            let _ = writeln!(
                s,
                r#"<polyline data-series="{}" points="{}" fill="none" stroke="{}" stroke-width="1.8"{dash}/>"#,
                escape(&ser.name),
                d.trim_end(),
                ser.color
            );
            if ser.name.is_empty() {
                continue;
            }
            let ly = TOP + 16.0 + 18.0 * row as f64;
            row += 1;
            let _ = writeln!(
                s,
                r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
                lx + 24.0,
                ser.color,
                lx + 30.0,
                ly + 4.0,
                escape(&ser.name)
            );
        }
        for m in &self.marks {
            let (x, y) = (px(tx(m.x)), py(ty(m.y)));
            if x.is_finite() && y.is_finite() {
                let _ = writeln!(
                    s,
                    r#"<circle data-mark="{}" cx="{x:.2}" cy="{y:.2}" r="3" fill="{}"/><text x="{:.2}" y="{:.2}" font-size="10">{}</text>"#,
                    escape(&m.label),
                    m.color,
                    x + 4.0,
                    y - 4.0,
                    escape(&m.label)
                );
            }
        }
        s.push_str("</svg>\n");
        s
    }
}
