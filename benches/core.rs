//! Core benchmarks: SPT plan, exact plan (paper case and a low-layer-ratio case), one guidance
//! step per law, and full simulated runs. `baseline/collision_course` (the closed-form outer
//! solution) runs in the same process as a yardstick for the noise of this machine.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use intercept_planner::dynamics::point_mass::Vehicle;
use intercept_planner::feasibility::collision_course;
use intercept_planner::frames::RelativeState;
use intercept_planner::guidance::{GuidanceLaw, OptimalFeedback, SptClosedLoop, SptOpenLoop};
use intercept_planner::optimal;
use intercept_planner::planner::{plan, Method, PlanRequest};
use intercept_planner::simulation::closed_loop::run;
use intercept_planner::simulation::scenario::{Model, Simulation, SimulationRequest};
use intercept_planner::spt;

use intercept_planner::examples::{paper_relative as paper, paper_scenario as scenario};

fn benches(c: &mut Criterion) {
    let (p, s) = paper(0.08);
    c.bench_function("baseline/collision_course", |b| {
        b.iter(|| {
            collision_course(
                black_box(p.uav_speed_mps),
                p.carrier_speed_mps,
                black_box(s.x_m),
                s.y_m,
            )
        })
    });
    c.bench_function("spt/predict (plan without samples)", |b| {
        b.iter(|| spt::predict(black_box(&p), black_box(&s)))
    });
    for (name, method) in [
        (
            "plan/spt_closed_loop flown (delta 0.08)",
            Method::SptClosedLoop,
        ),
        ("plan/spt_open_loop flown (delta 0.08)", Method::SptOpenLoop),
    ] {
        let req = PlanRequest {
            scenario: scenario(0.08),
            method,
            trajectory_samples: 0,
            compare_with_optimal: false,
            carrier_turn_rate_radps: 0.0,
            earliest_capture_time_s: None,
        };
        c.bench_function(name, |b| b.iter(|| plan(black_box(&req)).unwrap()));
    }
    for (name, delta) in [
        ("exact/paper delta 0.08", 0.08),
        ("exact/paper delta 0.02", 0.02),
        ("exact/low layer ratio, delta 0.16", 0.16),
    ] {
        let (p, s) = paper(delta);
        c.bench_function(name, |b| {
            b.iter(|| optimal::solve(black_box(&p), black_box(&s)).unwrap())
        });
    }
    // The same answer without its flight check, and the check alone: what the check costs.
    {
        c.bench_function("exact/paper delta 0.08, search only (no check)", |b| {
            b.iter(|| optimal::extremals(black_box(&p), black_box(&s), None).extremals)
        });
        let sol = optimal::solve(&p, &s).unwrap();
        let law = sol.law(&p, &s);
        c.bench_function("exact/paper delta 0.08, flight check only", |b| {
            b.iter(|| optimal::check::fly(black_box(&p), black_box(&s), &law, sol.cost, false))
        });
    }
    let mid = RelativeState {
        x_m: 20.0,
        y_m: 25.0,
        heading_rad: 0.2,
    };
    let mut closed = SptClosedLoop {
        params: p,
        capture_radius_m: 0.1,
    };
    c.bench_function("guidance step/spt_closed_loop", |b| {
        b.iter(|| closed.command(0.1, black_box(&mid)))
    });
    let mut open = SptOpenLoop::new(p, 0.1, &s);
    c.bench_function("guidance step/spt_open_loop", |b| {
        b.iter(|| open.command(black_box(0.1), &mid))
    });
    // The optimal law warm-started from the previous step, 1/200 of the flight later.
    let sol = optimal::solve(&p, &s).unwrap();
    let dt = sol.time_s / 200.0;
    let (next, _) = sol.state_at(&p, &s, dt);
    c.bench_function("guidance step/optimal_feedback (warm)", |b| {
        b.iter_batched(
            || {
                let mut law = OptimalFeedback::new(p, 0.1);
                law.command(0.0, &s);
                law
            },
            |mut law| law.command(dt, black_box(&next)),
            criterion::BatchSize::SmallInput,
        )
    });
    c.bench_function("run/spt_closed_loop, 200 guidance steps", |b| {
        b.iter(|| {
            let mut law = SptClosedLoop {
                params: p,
                capture_radius_m: 0.05,
            };
            run(&p, &s, &mut law, 0.05, dt, 3.0, false)
        })
    });
    let req = SimulationRequest {
        uav: intercept_planner::frames::UavState {
            position_m: nalgebra::Vector2::zeros(),
            heading_rad: 1.0,
            speed_mps: 15.0,
        },
        carrier: intercept_planner::frames::CarrierState {
            position_m: nalgebra::Vector2::new(400.0, 50.0),
            velocity_mps: nalgebra::Vector2::new(6.0, 0.0),
        },
        setup: intercept_planner::guidance::session::SessionSetup {
            min_turn_radius_m: 40.0,
            control_weight: 2.0,
            hard_control_bound: true,
            law: intercept_planner::guidance::LawKind::SptClosedLoop,
            capture_radius_m: 2.0,
            navigation_constant: None,
            telemetry: Default::default(),
        },
        model: Model::PointMass(Vehicle::default()),
        sample_period_s: 0.1,
        max_duration_s: 0.0,
        carrier_turn_rate_radps: 0.0,
    };
    c.bench_function("run/point-mass, spt_closed_loop at 10 Hz", |b| {
        b.iter(|| Simulation::new(&req).unwrap().count())
    });
}

criterion_group! {
    name = core;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = benches
}
criterion_main!(core);
