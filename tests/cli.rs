//! Every subcommand, run as a user would.

mod common;

use assert_cmd::Command;
use intercept_planner::optimal;
use intercept_planner::planner::{self, Method, PlanRequest};
use std::time::Duration;

/// Metres in a foot: the paper's case is printed in feet.
const FT: f64 = intercept_planner::examples::METRES_PER_FOOT;

fn bin() -> Command {
    Command::cargo_bin("intercept-planner").unwrap()
}

fn json(out: &[u8]) -> serde_json::Value {
    serde_json::from_slice(out).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(out)))
}

/// `plan --example paper --units <units>` followed by `flags`, run to completion.
fn plan_paper(units: &str, flags: &[&str]) -> std::process::Output {
    bin()
        .args(["plan", "--example", "paper", "--units", units])
        .args(flags)
        .output()
        .unwrap()
}

#[test]
fn plan_json_matches_the_library() {
    let out = plan_paper("ft", &["--method", "optimal", "--json", "--samples", "5"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("swapped"));
    let v = json(&out.stdout);
    let (p, s) = common::paper(0.08);
    let exact = optimal::solve(&p, &s).unwrap();
    // Feet are converted to metres and back: equal to the last few bits.
    assert!((v["cost"].as_f64().unwrap() - exact.cost).abs() < 1e-12);
    assert!((v["time_to_intercept_s"].as_f64().unwrap() - exact.time_s).abs() < 1e-12);
    assert_eq!(v["trajectory"].as_array().unwrap().len(), 5);
    assert_eq!(v["units"], "Ft");
    // The same case in metres: times and costs unchanged, lengths scaled.
    let ft = plan_paper("ft", &["--method", "spt-open-loop", "--json"]);
    let m = plan_paper("m", &["--method", "spt-open-loop", "--json"]);
    let (ft, m) = (json(&ft.stdout), json(&m.stdout));
    assert!((ft["cost"].as_f64().unwrap() - m["cost"].as_f64().unwrap()).abs() < 1e-9);
    let (mf, mm) = (
        ft["miss_distance"].as_f64().unwrap(),
        m["miss_distance"].as_f64().unwrap(),
    );
    assert!((mf * FT - mm).abs() < 1e-9 * mm, "{mf} ft vs {mm} m");
    assert!((mf - 2.263).abs() < 1e-3);
}

#[test]
fn a_held_plan_says_so_in_its_table_and_json() {
    // The paper's case held 10 s past its free optimum: the table and the JSON name the held
    // time and its cost rate, the library's own numbers; a free plan names neither.
    let (p, s) = common::paper(0.08);
    let free = optimal::solve(&p, &s).unwrap();
    let t = free.time_s + 10.0;
    let held = optimal::timed::solve_no_earlier(&p, &s, t).unwrap();
    let arg = format!("{t}");
    let v = json(&plan_paper("m", &["--earliest-capture-time", &arg, "--json"]).stdout);
    assert!((v["held_capture_time_s"].as_f64().unwrap() - t).abs() < 1e-9 * t);
    assert!((v["delay_cost_rate"].as_f64().unwrap() - held.delay_cost_rate()).abs() < 1e-9);
    assert!((v["cost"].as_f64().unwrap() - held.cost).abs() < 1e-9 * held.cost);
    let table = plan_paper("m", &["--earliest-capture-time", &arg]);
    let text = String::from_utf8_lossy(&table.stdout);
    let row = text.lines().find(|l| l.starts_with("held capture time"));
    assert!(
        row.is_some_and(|r| r.ends_with(&format!(" {t:.6} s"))),
        "{text}"
    );
    assert!(text.contains("delay cost rate"), "{text}");
    let free_json = json(&plan_paper("m", &["--json"]).stdout);
    assert!(free_json.get("held_capture_time_s").is_none());
    assert!(free_json.get("delay_cost_rate").is_none());
}

#[test]
fn plan_table_csv_and_table_one() {
    let out = plan_paper("ft", &[]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("time to intercept") && text.contains("Optimal"),
        "{text}"
    );
    let out = plan_paper("ft", &["--csv", "--samples", "4"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 5);
    assert!(text.starts_with("time_s,uav_x_ft"));
    // Table I as printed.
    let out = plan_paper("ft", &["--uav-speed", "45", "--carrier-vx", "80", "--json"]);
    assert_eq!(out.status.code(), Some(3));
    let v = json(&out.stdout);
    assert_eq!(v["status"], "no_intercept");
    assert_eq!(v["cause"], "CARRIER_FASTER_MOVING_AWAY");
    assert!(!String::from_utf8_lossy(&out.stderr).contains("swapped"));
    // Bad input names the field.
    let out = bin()
        .args(["plan", "--example", "paper", "--beta", "-1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("control_weight: must be >= 0"));
}

/// `plan --batch` on a file of these contents.
fn batch(contents: &str) -> std::process::Output {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scenarios.csv");
    std::fs::write(&path, contents).unwrap();
    bin()
        .args(["plan", "--batch", path.to_str().unwrap()])
        .output()
        .unwrap()
}

#[test]
fn batch_keeps_every_row() {
    // The second row is Table I as printed (feet), in metres.
    let out = batch(&format!(
        "uav_x,uav_y,uav_heading_rad,uav_speed,carrier_x,carrier_y,carrier_vx,carrier_vy,turn_radius,beta,hard,capture_radius\n\
         0,0,0,20,1000,0,10,0,50,1,false,1\n\
         0,0,0,{},{},{},{},0,{},3.5,false,0\n\
         0,0,0,-3,1000,0,10,0,50,1,false,1\n\
         0,0,zero,20,1000,0,10,0,50,1,false,1\n\
         0,0,1.5,20,0,1000,10,0,50,1,true,2\n",
        45.0 * FT,
        28.666 * FT,
        32.569 * FT,
        80.0 * FT,
        FT,
    ));
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), 5, "{text}");
    let status: Vec<&str> = rows.iter().map(|r| r.split(',').nth(1).unwrap()).collect();
    assert_eq!(status, ["ok", "no_intercept", "invalid", "invalid", "ok"]);
    assert!(rows[1].contains("moving away"));
    assert!(rows[2].contains("uav.speed_mps: must be >= 0"));
    assert!(rows[3].contains("uav_heading_rad: not a number"));
    // The first row is the dead-ahead closed form: AUTO's exact optimum flies straight,
    // t = 1000 / (20 - 10) (the exact problem ends at zero range; the capture radius ends
    // simulated flights only).
    let t: f64 = rows[0].split(',').nth(3).unwrap().parse().unwrap();
    assert!((t - 100.0).abs() < 1e-9, "{t}");
    // A summary line, and no progress bar off a terminal (no carriage returns in a log).
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("5/5 rows: 2 ok, 1 no intercept, 2 invalid"),
        "{err}"
    );
    assert!(!err.contains('\r'), "{err}");
}

#[test]
fn batch_finds_columns_by_name_and_quotes_what_needs_it() {
    // Any column order, spaces around cells, a quoted cell.
    let out = batch(
        "capture_radius, hard, beta, turn_radius, carrier_vy, carrier_vx, carrier_y, carrier_x, uav_speed, uav_heading_rad, uav_y, uav_x\n\
         1, false, 1, 50, 0, 10, 0, 1000,\"20\", 0, 0, 0\n\
         1, false, 1, 50, 0, 10, 0, 1000, 20,\"a, b\", 0, 0\n",
    );
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let mut rows = csv::Reader::from_reader(text.as_bytes());
    let rows: Vec<csv::StringRecord> = rows.records().map(Result::unwrap).collect();
    assert_eq!(&rows[0][1], "ok", "{text}");
    let t: f64 = rows[0][3].parse().unwrap();
    assert!((t - 100.0).abs() < 1e-9, "{t}");
    assert_eq!(&rows[1][1], "invalid");
    assert_eq!(&rows[1][7], "uav_heading_rad: not a number: \"a, b\"");
    // A column it does not know is refused before anything is planned, by name.
    let out = batch("uav_x,uav_y,wind\n0,0,1\n");
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("unknown column \"wind\""),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The scenario flags of the flights below: the UAV at the origin at 15 m/s, the carrier 400 m
/// along x at 6 m/s, a 40 m turn radius, beta 2 under the hard bound, capture within 2 m.
fn flight<'a>(uav_heading_rad: &'a str, carrier_y_m: &'a str) -> [&'a str; 23] {
    [
        "--uav-x",
        "0",
        "--uav-y",
        "0",
        "--uav-heading-rad",
        uav_heading_rad,
        "--uav-speed",
        "15",
        "--carrier-x",
        "400",
        "--carrier-y",
        carrier_y_m,
        "--carrier-vx",
        "6",
        "--carrier-vy",
        "0",
        "--turn-radius",
        "40",
        "--beta",
        "2",
        "--hard",
        "--capture-radius",
        "2",
    ]
}

#[test]
fn simulate_both_models() {
    for model in ["kinematic", "point-mass"] {
        let out = bin()
            .arg("simulate")
            .args(flight("1", "50"))
            .args(["--model", model, "--period-s", "0.1", "--json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v = json(&out.stdout);
        assert_eq!(v["end"], "captured", "{model}");
        assert!(v["final_range"].as_f64().unwrap() <= 2.0);
    }
    let out = bin()
        .args(["simulate", "--example", "paper", "--units", "ft", "--csv"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout)
        .lines()
        .last()
        .unwrap()
        .ends_with("captured"));
}

struct Server(std::process::Child, String);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn server() -> Server {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("intercept-planner"))
        .args([
            "serve",
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--no-metrics",
        ])
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let server = Server(child, format!("http://127.0.0.1:{port}"));
    for _ in 0..100 {
        let up = bin()
            .args(["healthcheck", "--addr", &server.1])
            .output()
            .unwrap();
        if up.status.success() {
            return server;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("server did not start");
}

#[test]
fn plan_and_guide_against_a_server() {
    let s = server();
    let offline = plan_paper("ft", &["--method", "spt-closed-loop", "--json"]);
    let online = plan_paper(
        "ft",
        &["--method", "spt-closed-loop", "--json", "--server", &s.1],
    );
    assert!(
        online.status.success(),
        "{}",
        String::from_utf8_lossy(&online.stderr)
    );
    let (a, b) = (json(&offline.stdout), json(&online.stdout));
    assert_eq!(a["cost"], b["cost"]);
    let core = planner::plan(&PlanRequest {
        scenario: common::paper_scenario(0.08),
        method: Method::SptClosedLoop,
        trajectory_samples: 0,
        compare_with_optimal: false,
        carrier_turn_rate_radps: 0.0,
        earliest_capture_time_s: None,
    })
    .unwrap();
    // Feet in, feet out: the same numbers as the library's (which runs in metres, as the CLI
    // does inside).
    assert!((a["cost"].as_f64().unwrap() - core.cost).abs() < 1e-9);
    for law in [
        "spt-closed-loop",
        "optimal-feedback",
        "proportional-navigation",
    ] {
        let out = bin()
            .args(["guide", "--server", &s.1, "--law", law])
            .args(flight("2", "-150"))
            .args(["--period-s", "0.1"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{law}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).starts_with("captured"));
        // The live progress line is drawn on a terminal only: none in a log.
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains('\r') && !err.contains("time to go"), "{err}");
    }
}

#[test]
fn figures_are_valid_svg_with_the_expected_series() {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["figures", "--out", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success());
    let files: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(files.len(), 7);
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{f}: {e}"));
        let series: Vec<&str> = doc
            .descendants()
            .filter_map(|n| n.attribute("data-series"))
            .collect();
        let expected: &[&str] = if f.ends_with("delta_sweep.svg") {
            &[
                "SPT open loop (first order)",
                "SPT closed loop (third order)",
            ]
        } else {
            &["SPT open loop", "SPT closed loop", "exact optimum"]
        };
        assert_eq!(series, expected, "{f}");
        for n in doc.descendants().filter(|n| n.has_tag_name("polyline")) {
            assert!(
                n.attribute("points").unwrap().split(' ').count() >= 10,
                "{f}: a series is nearly empty"
            );
        }
    }
}

#[test]
fn serve_takes_no_metrics_or_an_address_not_both() {
    let out = bin()
        .args(["serve", "--listen", "127.0.0.1:0", "--no-metrics"])
        .args(["--metrics-listen", "127.0.0.1:0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--no-metrics") && err.contains("--metrics-listen"),
        "{err}"
    );
}

#[test]
fn serve_refuses_a_zero_limit_at_start() {
    // Zero is not a limit: it would refuse every call. Each flag says so before binding.
    for flag in [
        "--max-streams",
        "--max-concurrent-solves",
        "--solve-budget-ms",
        "--setup-timeout-s",
        "--idle-timeout-s",
        "--max-connections",
        "--handshake-timeout-s",
        "--max-concurrent-streams",
    ] {
        let out = bin()
            .args(["serve", "--listen", "127.0.0.1:0", flag, "0"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{flag}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flag) && err.contains("0"), "{flag}: {err}");
    }
}

#[test]
fn montecarlo_writes_a_table_a_csv_and_a_plot_and_is_reproducible() {
    // A small fixed configuration (CI); the full one is in the README.
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let (csv, svg) = (
            dir.path().join(format!("{name}.csv")),
            dir.path().join(format!("{name}.svg")),
        );
        let out = bin()
            .args([
                "montecarlo",
                "--scenarios",
                "6",
                "--laws",
                "optimal-feedback,proportional-navigation",
            ])
            .arg("--csv")
            .arg(&csv)
            .arg("--svg")
            .arg(&svg)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            String::from_utf8(out.stdout).unwrap(),
            std::fs::read_to_string(csv).unwrap(),
            std::fs::read_to_string(svg).unwrap(),
        )
    };
    let (table, csv, svg) = run("a");
    assert!(table.contains("| optimal-feedback |"), "{table}");
    assert!(table.contains("| proportional-navigation |"), "{table}");
    // A header and one row per scenario and law.
    assert_eq!(csv.lines().count(), 1 + 6 * 2, "{csv}");
    assert!(csv.starts_with("scenario,law,rate_hz,position_noise_m,latency_s,turn_rate_deg_s"));
    assert!(svg.contains("data-series=\"optimal-feedback\""), "{svg}");
    // Seeded: the same flights again.
    assert_eq!(run("b").1, csv);
}

/// Writes a fleet's CSV files (the README's format) into `dir`.
fn fleet_files(
    dir: &std::path::Path,
    req: &intercept_planner::fleet::FleetRequest,
) -> (String, String) {
    let mut uavs = String::from(
        "id,x_m,y_m,heading_rad,speed_mps,min_turn_radius_m,control_weight,hard_control_bound\n",
    );
    for u in &req.uavs {
        uavs += &format!(
            "{},{},{},{},{},{},{},{}\n",
            u.id,
            u.state.position_m.x,
            u.state.position_m.y,
            u.state.heading_rad,
            u.state.speed_mps,
            u.min_turn_radius_m,
            u.control_weight,
            u.hard_control_bound
        );
    }
    let mut carriers = String::from("id,x_m,y_m,vx_mps,vy_mps,landing_slots,min_separation_s\n");
    for c in &req.carriers {
        carriers += &format!(
            "{},{},{},{},{},{},{}\n",
            c.id,
            c.state.position_m.x,
            c.state.position_m.y,
            c.state.velocity_mps.x,
            c.state.velocity_mps.y,
            c.landing_slots,
            c.min_separation_s
        );
    }
    let (u, c) = (dir.join("uavs.csv"), dir.join("carriers.csv"));
    std::fs::write(&u, uavs).unwrap();
    std::fs::write(&c, carriers).unwrap();
    (u.display().to_string(), c.display().to_string())
}

#[test]
fn plan_fleet_reads_csv_and_writes_a_table_json_csv_and_svg() {
    use intercept_planner::fleet::{self, Objective, ValidFleet};
    let dir = tempfile::tempdir().unwrap();
    let req = intercept_planner::examples::random_fleet(3, 6, 2, Objective::SumOfCosts);
    let (u, c) = fleet_files(dir.path(), &req);
    let svg_path = dir.path().join("fleet.svg");
    let out = bin()
        .args([
            "plan-fleet",
            "--uavs",
            &u,
            "--carriers",
            &c,
            "--json",
            "--svg",
        ])
        .arg(&svg_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j = json(&out.stdout);
    // The CSV round trip (shortest decimal) gives the same numbers: the core's schedule.
    let core = fleet::plan_fleet(&ValidFleet::new(req.clone()).unwrap(), 2);
    let landings = j["landings"].as_array().unwrap();
    assert_eq!(landings.len(), core.landings.len());
    assert_eq!(j["objective_value"].as_f64().unwrap(), core.objective_value);
    assert_eq!(
        landings.len() + j["unassigned"].as_array().unwrap().len(),
        6
    );
    // The SVG: one dashed track per carrier in the legend, a mark per landing.
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let marks = doc
        .descendants()
        .filter(|n| n.has_attribute("data-mark"))
        .count();
    assert_eq!(marks, core.landings.len());
    assert!(svg.contains("c0 (carrier)") && svg.contains("c1 (carrier)"));

    let table = bin()
        .args([
            "plan-fleet",
            "--uavs",
            &u,
            "--carriers",
            &c,
            "--objective",
            "latest-capture",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8(table.stdout).unwrap();
    assert!(text.contains("objective (latest capture)"), "{text}");
    let csv = bin()
        .args(["plan-fleet", "--uavs", &u, "--carriers", &c, "--csv"])
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8(csv.stdout).unwrap().lines().count(),
        1 + 6
    );

    // A bad file names the row; a bad fleet names the field.
    std::fs::write(&c, "id,x_m\nc0,1\n").unwrap();
    let bad = bin()
        .args(["plan-fleet", "--uavs", &u, "--carriers", &c])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("row 1"));
}
