//! The domain benchmark (issue 8): the exact plan, its flight check included, over 1,000 cases
//! of the whole input domain (`examples::domain_case`, seeds 0..1000), reporting the median, p99
//! and max time per case and every outcome. The collision course of the same cases runs first as
//! a yardstick for this machine's noise. `cargo bench --bench domain` (add `-- N` for N cases).

use intercept_planner::examples::domain_case;
use intercept_planner::feasibility::collision_course;
use intercept_planner::optimal::{self, ExactFailure};
use std::hint::black_box;
use std::time::Instant;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let n: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1000);
    let cases: Vec<_> = (0..n).map(domain_case).collect();
    let time = |f: &dyn Fn(usize)| -> Vec<f64> {
        let mut t: Vec<f64> = (0..cases.len())
            .map(|i| {
                // The best of three runs of each case: the case's cost, not a preemption's.
                (0..3)
                    .map(|_| {
                        let t0 = Instant::now();
                        f(i);
                        t0.elapsed().as_secs_f64()
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t
    };
    let base = time(&|i| {
        let (p, s) = &cases[i];
        black_box(collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m).ok());
    });
    let (mut solved, mut none, mut failed) = (0, 0, vec![]);
    for (i, (p, s)) in cases.iter().enumerate() {
        match optimal::solve(p, s) {
            Ok(_) => solved += 1,
            Err(ExactFailure::NoIntercept(_)) => none += 1,
            Err(e) => failed.push((i, e)),
        }
    }
    let exact = time(&|i| {
        let (p, s) = &cases[i];
        black_box(optimal::solve(p, s).ok());
    });
    let us = |x: f64| x * 1e6;
    println!(
        "{n} cases: {solved} solved, {none} no intercept, {} not solved",
        failed.len()
    );
    for (i, e) in failed.iter().take(20) {
        println!("  seed {i}: {e}");
    }
    println!(
        "| what | median us | p99 us | max us |\n|---|---|---|---|\n| collision course (baseline) | {:.3} | {:.3} | {:.3} |\n| exact plan, check included | {:.1} | {:.1} | {:.1} |",
        us(percentile(&base, 0.5)),
        us(percentile(&base, 0.99)),
        us(*base.last().unwrap()),
        us(percentile(&exact, 0.5)),
        us(percentile(&exact, 0.99)),
        us(*exact.last().unwrap()),
    );
}
