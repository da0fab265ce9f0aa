use intercept_planner::examples::domain_case;
use intercept_planner::optimal::{self, check};
#[test]
fn dbg() {
    let (p, s) = domain_case(38);
    let ex = optimal::extremals(&p, &s, None);
    let e = ex[0];
    println!("{:?}", e);
    let r = optimal::solve(&p, &s);
    println!("{:?}", r.as_ref().map(|x| x.residuals));
    // fly it by hand
    let sol = optimal::solve_unchecked_for_debug(&p, &s, e);
    let law = sol.law(&p, &s);
    println!("law {:?}", law);
    let (res, flight) = check::fly(&p, &s, &law, sol.cost, true);
    println!("res {res:?}");
    for t in [0.0, 0.2, 0.33, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 40.0, sol.time_s] {
        let (z, c) = check::sample(&p, &law, &flight, t).unwrap();
        println!("t {t:.3} x {:.4} y {:.4} D {:.3e} c {:.3e} mu {:.3e}", z[0], z[1], z[2] - law.collision_heading_rad, c, z[4]);
    }
}
