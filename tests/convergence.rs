//! SPT -> exact as delta -> 0, at the orders of notes section 5, on the paper's geometry.

mod common;

use intercept_planner::optimal;
use intercept_planner::spt::{fly_spt, predict, Form};

#[test]
fn spt_errors_vanish_at_their_orders() {
    let deltas = [0.04, 0.02, 0.01, 0.005];
    let mut closed_gap = vec![];
    let mut open_gap = vec![];
    for &d in &deltas {
        let (p, s) = common::paper(d);
        let exact = optimal::solve(&p, &s).unwrap();
        let pred = predict(&p, &s).unwrap();
        let closed = fly_spt(&p, &s, &pred, Form::ClosedLoop, 0.0, false);
        let open = fly_spt(&p, &s, &pred, Form::OpenLoop, 0.0, false);
        assert!(
            closed.cost >= exact.cost,
            "delta {d}: the SPT beat the optimum"
        );
        closed_gap.push(closed.cost - exact.cost);
        open_gap.push(open.cost - exact.cost);
        // Open-loop miss ~ 0.65 delta R0 (first order).
        let k = open.range_m / (d * s.range_m());
        assert!(
            (0.6..0.7).contains(&k),
            "delta {d}: miss / (delta R0) = {k}"
        );
    }
    for i in 1..deltas.len() {
        let closed_order = (closed_gap[i - 1] / closed_gap[i]).log2();
        let open_order = (open_gap[i - 1] / open_gap[i]).log2();
        assert!(
            (2.6..3.4).contains(&closed_order),
            "closed-loop order {closed_order} at {}",
            deltas[i]
        );
        assert!(
            (0.8..1.2).contains(&open_order),
            "open-loop order {open_order} at {}",
            deltas[i]
        );
    }
    // The notes: closed-loop cost error about 9e-9 s at delta = 0.005.
    assert!((closed_gap[3] - 9e-9).abs() < 3e-9, "{}", closed_gap[3]);
}
