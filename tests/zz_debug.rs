use intercept_planner::examples::paper_relative;
use intercept_planner::optimal::{self, check};
#[test]
fn dbg() {
    let (p, s) = paper_relative(0.08);
    let sol = optimal::solve(&p, &s).unwrap();
    let law = sol.law(&p, &s);
    let (res, flight) = check::fly(&p, &s, &law, sol.cost, true);
    println!("res {res:?}");
    for g in &flight { println!("seg start {} costate {} steps {} nodes {}", g.start_s, g.from_costate, g.trajectory.steps, g.trajectory.nodes.len()); }
}
