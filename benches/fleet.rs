//! The fleet benchmark (issue 11): `examples::random_fleet` fleets decided end to end on the
//! machine's cores, reporting the wall time and the share of each stage (planning every pair,
//! the assignment, the sequencing with held re-plans). A bare echo of the same machine's
//! parallel map runs first as the yardstick. `cargo bench --bench fleet` (add `-- quick` for
//! the 100 x 10 fleet only).

use intercept_planner::examples::random_fleet;
use intercept_planner::fleet::{self, Objective, ValidFleet};
use std::time::Instant;

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let t0 = Instant::now();
    let echo = fleet::parallel_map(50_000, threads, std::hint::black_box);
    let echo_s = t0.elapsed().as_secs_f64();
    println!(
        "yardstick: a parallel map of {} no-op items on {threads} threads: {:.3} ms",
        echo.len(),
        echo_s * 1e3
    );
    let sizes: &[(usize, usize, f64)] = if quick {
        &[(100, 10, 0.05)]
    } else {
        &[(100, 10, 0.05), (1000, 50, 2.0)]
    };
    println!("| UAVs x carriers x slots | objective | wall | goal | validation | planning | assignment | sequencing | pairs planned | landed | held | gap |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &(n, m, goal_s) in sizes {
        for objective in [Objective::SumOfCosts, Objective::LatestCapture] {
            let mut req = random_fleet(11, n, m, objective);
            for c in &mut req.carriers {
                c.landing_slots = 4;
            }
            // The wall includes the validation (every pair's problem in its relative frame).
            let t0 = Instant::now();
            let valid = ValidFleet::new(req).expect("a valid fleet");
            let validation = t0.elapsed();
            let plan = fleet::plan_fleet(&valid, threads);
            let wall = t0.elapsed().as_secs_f64();
            let share = |d: std::time::Duration| 100.0 * d.as_secs_f64() / wall;
            let held = plan
                .landings
                .iter()
                .filter(|l| l.plan.held_capture_time_s.is_some())
                .count();
            println!(
                "| {n} x {m} x 4 | {objective:?} | {:.3} s | {goal_s} s{} | {:.0}% | {:.0}% | {:.0}% | {:.0}% | {} of {} | {} | {held} | {:.2e} |",
                wall,
                if wall <= goal_s { "" } else { " (NOT met)" },
                share(validation),
                share(plan.times.planning),
                share(plan.times.assignment),
                share(plan.times.sequencing),
                plan.pairs_planned,
                n * m,
                plan.landings.len(),
                plan.gap,
            );
        }
    }
}
