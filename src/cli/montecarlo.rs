//! `montecarlo`: every law flown over random scenarios of the property domain under noisy,
//! late telemetry and a turning carrier, with the estimator in the loop
//! (`simulation::monte_carlo`); a summary table, the flights as CSV, and an SVG of each law's
//! flown cost over the optimum.

use super::scenario::ModelArg;
use super::svg::{Plot, Series};
use super::Error;
use crate::guidance::LawKind;
use crate::simulation::monte_carlo::{self, Conditions, FilterTuning, Flight};
use clap::ValueEnum;
use std::path::PathBuf;

#[derive(Clone, Copy, ValueEnum)]
enum ConditionsArg {
    /// 1 m position noise, 100 ms latency, 20 Hz, a carrier turning at up to 3 deg/s.
    Goal,
    /// 10-50 Hz, 0-5 m, 0-300 ms, 0-10 deg/s, each drawn per scenario.
    Full,
}

#[derive(clap::Args)]
pub struct Args {
    /// Scenarios (domain cases 0..N; those without an intercept are counted and not flown).
    #[arg(long, default_value_t = 200)]
    scenarios: u64,
    /// Seeds the conditions and the noise (the scenarios are the domain's own).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_enum, default_value = "goal")]
    conditions: ConditionsArg,
    #[arg(long, value_enum, default_value = "kinematic")]
    model: ModelArg,
    /// What the carrier's estimator is told of the carrier's motion.
    #[arg(long, value_enum, default_value = "matched")]
    filter: FilterTuning,
    /// The laws flown (default: all four).
    #[arg(long, value_enum, value_delimiter = ',')]
    laws: Vec<LawKind>,
    /// Every flight as a CSV row.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Each law's flown cost over the optimum, its captured flights sorted (an empirical CDF).
    #[arg(long)]
    svg: Option<PathBuf>,
}

impl Args {
    pub async fn run(self) -> Result<i32, Error> {
        let conditions = Conditions {
            filter: self.filter,
            ..match self.conditions {
                ConditionsArg::Goal => Conditions::GOAL,
                ConditionsArg::Full => Conditions::FULL,
            }
        };
        let model = self.model.model();
        let laws = if self.laws.is_empty() {
            vec![
                LawKind::OptimalFeedback,
                LawKind::SptClosedLoop,
                LawKind::SptOpenLoop,
                LawKind::ProportionalNavigation,
            ]
        } else {
            self.laws.clone()
        };
        let jobs: Vec<(u64, LawKind)> = (0..self.scenarios)
            .flat_map(|s| laws.iter().map(move |&l| (s, l)))
            .collect();
        let bar = indicatif::ProgressBar::new(jobs.len() as u64).with_style(
            indicatif::ProgressStyle::with_template("[{bar:30}] {pos}/{len} flights {eta}")?
                .progress_chars("#."),
        );
        let seed = self.seed;
        let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
        // Each worker flies every `workers`-th job; the order of the results is the jobs'.
        let mut flights: Vec<(usize, Flight)> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|w| {
                    let (jobs, bar) = (&jobs, &bar);
                    scope.spawn(move || {
                        jobs.iter()
                            .enumerate()
                            .skip(w)
                            .step_by(workers)
                            .map(|(i, &(s, law))| {
                                let c = monte_carlo::draw_condition(&conditions, s, seed);
                                let f = monte_carlo::fly(s, law, c, model, seed);
                                bar.inc(1);
                                (i, f)
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().expect("a flight does not panic"))
                .collect()
        });
        bar.finish_and_clear();
        flights.sort_by_key(|(i, _)| *i);
        let flights: Vec<Flight> = flights.into_iter().map(|(_, f)| f).collect();
        let (summary, cheaper) = monte_carlo::summarise(&flights);
        let count =
            |f: &dyn Fn(&Flight) -> bool| flights.iter().filter(|x| f(x)).count() / laws.len();
        let failed = count(&|f| f.plan_failed);
        let infeasible = count(&|f| f.optimum_cost.is_none()) - failed;
        println!(
            "{} scenarios ({} without an intercept, {} whose optimum's plan failed: not flown), conditions {}, filter {:?}, seed {seed}",
            self.scenarios,
            infeasible,
            failed,
            match self.conditions {
                ConditionsArg::Goal => "goal (1 m, 100 ms, 20 Hz, turning <= 3 deg/s)",
                ConditionsArg::Full => "full (10-50 Hz, 0-5 m, 0-300 ms, 0-10 deg/s)",
            },
            self.filter
        );
        println!("| law | captured | median flown / optimum | p90 flown / optimum |");
        println!("|---|---|---|---|");
        for s in &summary {
            println!(
                // Two decimals: 197 of 199 (98.995%) is not the 99% it would round to.
                "| {} | {}/{} ({:.2}%) | {:.4} | {:.4} |",
                law_name(s.law),
                s.captured,
                s.feasible,
                100.0 * s.captured as f64 / s.feasible.max(1) as f64,
                s.median_cost_ratio,
                s.p90_cost_ratio
            );
        }
        if let Some(c) = cheaper {
            println!(
                "optimal feedback cheaper than proportional navigation in {:.2}% of the scenarios where both captured",
                100.0 * c
            );
        }
        if let Some(path) = &self.csv {
            let mut w = csv::Writer::from_path(path)?;
            w.write_record([
                "scenario",
                "law",
                "rate_hz",
                "position_noise_m",
                "latency_s",
                "turn_rate_deg_s",
                "optimum_cost",
                "captured",
                "flown_time_s",
                "flown_cost",
                "cost_ratio",
            ])?;
            let opt = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
            for f in &flights {
                let c = &f.condition;
                w.write_record([
                    f.scenario.to_string(),
                    law_name(f.law).into(),
                    c.rate_hz.to_string(),
                    c.position_noise_m.to_string(),
                    c.latency_s.to_string(),
                    c.turn_rate_radps.to_degrees().to_string(),
                    opt(f.optimum_cost),
                    f.captured.to_string(),
                    f.flown_time_s.to_string(),
                    f.flown_cost.to_string(),
                    opt(f.cost_ratio()),
                ])?;
            }
            w.flush()?;
        }
        if let Some(path) = &self.svg {
            let colors = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"];
            let series = laws
                .iter()
                .zip(colors)
                .map(|(&law, color)| {
                    let mut r: Vec<f64> = flights
                        .iter()
                        .filter(|f| f.law == law)
                        .filter_map(Flight::cost_ratio)
                        .collect();
                    r.sort_by(f64::total_cmp);
                    let feasible = flights
                        .iter()
                        .filter(|f| f.law == law && f.optimum_cost.is_some())
                        .count()
                        .max(1);
                    Series {
                        name: law_name(law).into(),
                        points: r
                            .iter()
                            .enumerate()
                            .map(|(i, &x)| (x, (i + 1) as f64 / feasible as f64))
                            .collect(),
                        color,
                        dashed: false,
                    }
                })
                .collect();
            let plot = Plot {
                title: "Share of scenarios captured within a flown cost over the optimum".into(),
                x_label: "flown cost / noise-free optimum".into(),
                y_label: "share of scenarios with an intercept".into(),
                log_x: true,
                log_y: false,
                series,
                marks: vec![],
            };
            std::fs::write(path, plot.render())?;
        }
        Ok(0)
    }
}

fn law_name(l: LawKind) -> &'static str {
    match l {
        LawKind::OptimalFeedback => "optimal-feedback",
        LawKind::SptClosedLoop => "spt-closed-loop",
        LawKind::SptOpenLoop => "spt-open-loop",
        LawKind::ProportionalNavigation => "proportional-navigation",
    }
}
