//! The completeness search: Newton from the fixed point's seeds and from a grid of seeds on all
//! four branches; every extremal found, cheapest first.

use super::bound::{Around, CostBound};
use super::family::{self, Branch, Converged, Sense, Shape, Unknowns};
use super::fixed_point;
use super::follow::follow;
use super::WarmStart;
use crate::dynamics::integrators::past_deadline;
use crate::feasibility::collision_course;
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::TAU;

/// Seeds per branch of the completeness search: headings `theta_c` around the circle, and
/// `z = ln tan(a/4)` from a final error near `pi` down to `~1e-10` (below that the tail is long
/// and Newton walks `z` linearly, since the endpoint is then affine in `z`).
const SEED_HEADINGS: usize = 32;
/// Seeds of `zeta` (`tan(a/4) = tan(a_max/4) e^zeta`, `family::unknowns_from_relative`): from a
/// path that starts at its turning point (`zeta = 0`) to a final error `~1e-10` of the largest.
const SEED_LOG_ERRORS: [f64; 7] = [-0.02, -0.4, -1.2, -2.5, -5.0, -10.0, -22.0];
/// Newton starts per branch, from the grid's best local minima of the miss.
const STARTS_PER_BRANCH: usize = 6;
/// Newton starts per branch from grid points whose linear model puts a root near them, and how
/// near (in grid cells). Four lost two optima in domain seeds 0..100,000 (64791: an S-turn 1.9%
/// cheaper, 65197: 0.9%, both a faster carrier, their roots ranked fifth); five finds both, eight
/// and twelve nothing more; six leaves a margin at no measurable cost.
const CELL_STARTS: usize = 6;
const CELL_REACH: f64 = 1.0;

fn seed_from_fixed_point(
    p: &Params,
    s: &RelativeState,
    heading_offset_rad: f64,
) -> Option<(Branch, Unknowns)> {
    let fp = fixed_point::solve(p, s, heading_offset_rad).ok()?;
    let l = &fp.layer;
    let d0 = fp.heading_error0_rad;
    if d0 == 0.0 || !l.layer_rate_radps.is_finite() {
        return None;
    }
    // D_f ~ 8 tan(D_exit / 4) exp(-omega t): the separatrix matched to its turning point.
    let ln_df = (8.0 * (0.25 * l.exit_error_rad).tan()).ln()
        - l.layer_rate_radps * (fp.time_s - l.saturated_s).max(0.0);
    let sense = if d0 > 0.0 { Sense::Right } else { Sense::Left };
    Some((
        Branch::new(sense, Shape::Monotone),
        Unknowns {
            collision_heading_rad: fp.heading_rad,
            log_tan_quarter_final_error: (ln_df - 4f64.ln()).min(-0.05),
        },
    ))
}

/// With the carrier faster than the UAV, optima can sit within ~1e-5 rad of the feasibility
/// edge `cos theta_c = v_u cos a / v_d` (the closing speed near zero, `M` huge), where the grid's
/// starts land in the infeasible side and die at their first evaluation: seeds just inside the
/// edge on both sides of the carrier course, on every branch, with a small final error.
fn faster_carrier_seeds(p: &Params, s: &RelativeState) -> Vec<Start> {
    if p.carrier_speed_mps <= p.uav_speed_mps {
        return Vec::new();
    }
    // Inside the edge by 3e-4 rad, the final error 5e-5 of its largest value (zeta = -10):
    // 3e-5 and 3e-3 rad find the same roots on the domain seeds; zeta = -2.5 starts too far out.
    let edge_rad = (p.uav_speed_mps / p.carrier_speed_mps).acos() + 3e-4;
    Branch::ALL
        .into_iter()
        .flat_map(|b| {
            [edge_rad, -edge_rad]
                .map(|tc| Start::Seed(b, family::unknowns_from_relative(s, b, tc, -10.0)))
        })
        .collect()
}

/// The grid's point `(i, j)`: `theta_c` (a fractional `i` between headings) and `zeta`
/// (piecewise linear between `SEED_LOG_ERRORS`).
fn grid_heading(s: &RelativeState, i: f64) -> f64 {
    s.heading_rad + TAU * (i + 0.5) / SEED_HEADINGS as f64
}

fn grid_zeta(j: f64) -> f64 {
    let nz = SEED_LOG_ERRORS.len();
    let lo = (j.floor().max(0.0) as usize).min(nz - 2);
    let f = j - lo as f64;
    SEED_LOG_ERRORS[lo] + f * (SEED_LOG_ERRORS[lo + 1] - SEED_LOG_ERRORS[lo])
}

/// A branch's misses (relative to the range) over the grid, `None` where no extremal exists.
pub(super) type GridMisses = [[Option<Vector2<f64>>; SEED_LOG_ERRORS.len()]; SEED_HEADINGS];

/// Newton's starts on one branch's grid, as fractional grid points `(i, j)`: the points whose
/// linear model (a Jacobian from their grid neighbours) puts a root within `CELL_REACH` cells,
/// nearest first, at most `CELL_STARTS`; then the local minima of the miss, smallest first, at
/// most `STARTS_PER_BRANCH`.
fn branch_starts(ends: &GridMisses) -> Vec<(f64, f64)> {
    let nz = SEED_LOG_ERRORS.len();
    let at = |i: i64, j: i64| -> Option<Vector2<f64>> {
        if !(0..nz as i64).contains(&j) {
            return None;
        }
        ends[i.rem_euclid(SEED_HEADINGS as i64) as usize][j as usize]
    };
    // The misses' squared norms, once (NaN where no extremal exists).
    let mut norm2 = [[f64::NAN; SEED_LOG_ERRORS.len()]; SEED_HEADINGS];
    for (row, ends) in norm2.iter_mut().zip(ends) {
        for (n, e) in row.iter_mut().zip(ends) {
            if let Some(r) = e {
                *n = r.norm_squared();
            }
        }
    }
    let norm2_at = |i: i64, j: i64| -> f64 {
        if !(0..nz as i64).contains(&j) {
            return f64::NAN;
        }
        norm2[i.rem_euclid(SEED_HEADINGS as i64) as usize][j as usize]
    };
    let mut predicted = vec![];
    let mut minima = vec![];
    for i in 0..SEED_HEADINGS as i64 {
        for j in 0..nz as i64 {
            let Some(r) = at(i, j) else { continue };
            let m2 = norm2[i as usize][j as usize];
            // The derivative along each grid direction in index units: central where both
            // neighbours exist, one-sided otherwise.
            let diff = |lo: Option<Vector2<f64>>, hi: Option<Vector2<f64>>| match (lo, hi) {
                (Some(l), Some(h)) => Some(0.5 * (h - l)),
                (None, Some(h)) => Some(h - r),
                (Some(l), None) => Some(r - l),
                (None, None) => None,
            };
            if let (Some(di), Some(dj)) = (
                diff(at(i - 1, j), at(i + 1, j)),
                diff(at(i, j - 1), at(i, j + 1)),
            ) {
                // The step's largest component is at least |r| / (sqrt 2 |J|_F): a point whose
                // miss is far beyond that of a cell needs no solve (with a margin for rounding).
                let far =
                    m2 > 2.05 * CELL_REACH * CELL_REACH * (di.norm_squared() + dj.norm_squared());
                if !far {
                    if let Some(step) = family::solve2(&Matrix2::from_columns(&[di, dj]), &(-r)) {
                        let reach = step.amax();
                        if reach <= CELL_REACH {
                            predicted.push((
                                reach,
                                i as f64 + step.x,
                                (j as f64 + step.y).max(0.0),
                            ));
                        }
                    }
                }
            }
            const NEIGHBOURS: [(i64, i64); 8] = [
                (-1, -1),
                (-1, 0),
                (-1, 1),
                (0, -1),
                (0, 1),
                (1, -1),
                (1, 0),
                (1, 1),
            ];
            let lower = NEIGHBOURS
                .iter()
                .any(|&(di, dj)| norm2_at(i + di, j + dj) < m2);
            if !lower {
                minima.push((m2.sqrt(), i as f64, j as f64));
            }
        }
    }
    predicted.sort_by(|a, b| a.0.total_cmp(&b.0));
    minima.sort_by(|a, b| a.0.total_cmp(&b.0));
    predicted
        .into_iter()
        .take(CELL_STARTS)
        .chain(minima.into_iter().take(STARTS_PER_BRANCH))
        .map(|(_, i, j)| (i, j))
        .collect()
}

/// One turn sense's seed grid for a timed family (`timed`), prepared once: a held search runs
/// it for both shapes and each count of oscillations, which change the endpoint and the
/// exclusion but not the points (the heading constraint depends on the sense alone), so each
/// point's `D0`, final error `a` and `log tan(a / 4)` and its cell's reach are computed once.
pub(super) struct SenseGrid {
    sense: Sense,
    points: [[GridPoint; SEED_LOG_ERRORS.len()]; SEED_HEADINGS],
}

#[derive(Debug, Clone, Copy, Default)]
struct GridPoint {
    d0: f64,
    a: f64,
    log_tan_quarter_a: f64,
    /// The most `D0` and `a` move to a neighbour: within the point's cell they stay that close.
    reach_d0: f64,
    reach_a: f64,
}

impl SenseGrid {
    pub(super) fn new(s: &RelativeState, sense: Sense) -> Self {
        // Either shape: the unknowns and `D0` of a grid point depend on the sense alone.
        let branch = Branch::new(sense, Shape::Monotone);
        let nz = SEED_LOG_ERRORS.len();
        let mut points = [[GridPoint::default(); SEED_LOG_ERRORS.len()]; SEED_HEADINGS];
        for (i, row) in points.iter_mut().enumerate() {
            let theta_c = grid_heading(s, i as f64);
            let d0 = family::initial_error_rad(s, branch, theta_c);
            for (j, x) in row.iter_mut().enumerate() {
                let u = family::unknowns_from_relative(s, branch, theta_c, SEED_LOG_ERRORS[j]);
                x.d0 = d0;
                x.a = u.final_error_rad();
                x.log_tan_quarter_a = u.log_tan_quarter_final_error;
            }
        }
        for i in 0..SEED_HEADINGS {
            for j in 0..nz {
                let GridPoint { d0, a, .. } = points[i][j];
                let (mut dd0, mut da) = (0f64, 0f64);
                for di in -1i64..=1 {
                    let ii = (i as i64 + di).rem_euclid(SEED_HEADINGS as i64) as usize;
                    for n in &points[ii][j.saturating_sub(1)..=(j + 1).min(nz - 1)] {
                        // D0 is continuous across the grid except where it wraps at 0 / 2 pi.
                        dd0 = dd0.max(wrap_angle(n.d0 - d0).abs());
                        da = da.max((n.a - a).abs());
                    }
                }
                (points[i][j].reach_d0, points[i][j].reach_a) = (dd0, da);
            }
        }
        SenseGrid { sense, points }
    }

    /// Newton's starts on `branch` (of this sense) from the grid, for its endpoint function
    /// `miss_at(D0, log tan(a / 4))`. A grid point is not evaluated where
    /// `excluded(D0, a, dD0, da)` holds: no extremal within its cell (`D0` and `a` within `dD0`
    /// and `da` of the point's, the most they move to a neighbour) can be the answer. A point
    /// alone is not enough: a Newton run from it can step into a narrow valley between grid
    /// points (excluding points by their own `(D0, a)` lost optima on 3 of 1,200 held cases).
    pub(super) fn starts(
        &self,
        s: &RelativeState,
        branch: Branch,
        miss_at: impl Fn(f64, f64) -> Option<Vector2<f64>>,
        excluded: impl Fn(f64, f64, f64, f64) -> bool,
    ) -> Vec<Unknowns> {
        debug_assert_eq!(branch.sense, self.sense);
        let mut ends: GridMisses = [[None; SEED_LOG_ERRORS.len()]; SEED_HEADINGS];
        for (row, points) in ends.iter_mut().zip(&self.points) {
            for (e, x) in row.iter_mut().zip(points) {
                if !excluded(x.d0, x.a, x.reach_d0, x.reach_a) {
                    *e = miss_at(x.d0, x.log_tan_quarter_a);
                }
            }
        }
        branch_starts(&ends)
            .into_iter()
            .map(|(i, j)| {
                family::unknowns_from_relative(s, branch, grid_heading(s, i), grid_zeta(j))
            })
            .collect()
    }
}

/// Newton's starts on every branch, from the grid (`branch_starts`), as fractional grid points.
/// The four branches share each grid point's evaluation (`family::grid_endpoints`).
fn grid_starts(p: &Params, s: &RelativeState) -> Vec<Start> {
    let r0 = s.range_m();
    let nz = SEED_LOG_ERRORS.len();
    let mut ends = [[[None::<Vector2<f64>>; SEED_LOG_ERRORS.len()]; SEED_HEADINGS]; 4];
    let points = (0..SEED_HEADINGS).flat_map(|i| (0..nz).map(move |j| (i, j)));
    for (i, j) in points {
        let e = family::grid_endpoints(p, s, grid_heading(s, i as f64), SEED_LOG_ERRORS[j]);
        for (b, e) in e.iter().enumerate() {
            ends[b][i][j] = e.map(|e| e.miss_m / r0);
        }
    }
    Branch::ALL
        .into_iter()
        .zip(&ends)
        .flat_map(|(branch, ends)| {
            branch_starts(ends)
                .into_iter()
                .map(move |(i, j)| Start::Grid(branch, i, j))
        })
        .collect()
}

/// Whether `bound` proves that no extremal within a grid cell of `(i, j)` on `branch` beats
/// `incumbent`: within a cell the path's turns move by at most the change of `D0` plus that
/// of `a` to a neighbour.
fn cell_beaten(
    s: &RelativeState,
    bound: &CostBound,
    branch: Branch,
    (i, j): (f64, f64),
    incumbent: f64,
) -> bool {
    let nz = SEED_LOG_ERRORS.len();
    let a_at = |i: f64, j: f64| {
        family::unknowns_from_relative(s, branch, grid_heading(s, i), grid_zeta(j))
            .final_error_rad()
    };
    let d0_at = |i: f64| family::initial_error_rad(s, branch, grid_heading(s, i));
    let (a, d0) = (a_at(i, j), d0_at(i));
    let slack = [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)]
        .into_iter()
        .map(|(di, dj)| {
            let jj = (j + dj).clamp(0.0, (nz - 1) as f64);
            (d0_at(i + di) - d0).abs() + (a_at(i + di, jj) - a).abs()
        })
        .fold(0.0, f64::max);
    let cell = Around::Cell { slack_rad: slack };
    bound.excludes(branch, 0, d0, a, cell, incumbent)
}

/// A start of the free search: a fixed point's seed, run as it is, or a grid point (fractional
/// indices), dropped where the cost bound excludes its cell.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Start {
    Seed(Branch, Unknowns),
    Grid(Branch, f64, f64),
}

/// What a free search found, cheapest first, and the starts it gave up on as dearer than its
/// own incumbent (dropped by the cost bound, or a Newton run stopped by it). A search for the
/// extremals that capture after `T` below a higher ceiling (a held capture time's,
/// `extremals_after`) runs only those again: every other start's Newton run is the same
/// deterministic run, which ended at one of `extremals` or nowhere.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FreeSearch {
    pub extremals: Vec<Converged>,
    given_up: Vec<Start>,
    /// Whether the search ran (not a closed form's answer, nor a followed warm start).
    searched: bool,
}

impl FreeSearch {
    /// A record of extremals found without a search (a followed warm start): nothing was
    /// given up, nor searched.
    pub(super) fn of(extremals: Vec<Converged>) -> FreeSearch {
        FreeSearch {
            extremals,
            given_up: vec![],
            searched: false,
        }
    }
}

pub(super) fn same_extremal(a: &Converged, b: &Converged) -> bool {
    a.branch == b.branch
        && wrap_angle(a.unknowns.collision_heading_rad - b.unknowns.collision_heading_rad).abs()
            < 1e-7
        && (a.endpoint.cost - b.endpoint.cost).abs() <= 1e-9 * a.endpoint.cost
}

/// Every extremal found from `s`, cheapest first, duplicates removed (the search's record
/// with them).
pub fn extremals(p: &Params, s: &RelativeState, warm: Option<&WarmStart>) -> FreeSearch {
    if let Some(w) = warm {
        if let Some(c) = follow(p, s, w) {
            return FreeSearch::of(vec![c]);
        }
    }
    search(p, s, 0.0, f64::INFINITY, None)
}

/// The extremals from `s` that capture no earlier than `earliest_s` and may cost less than
/// `ceiling`, cheapest first: the search prunes only against what it finds there (a held
/// capture time asks for the free extremals that capture later than it, which may cost far more
/// than the free optimum; pruning them against that optimum lost them). With `free`, the free
/// search of the same problem, only the starts it gave up on run again: its own extremals are
/// the caller's to take (those that capture after `earliest_s`). A `free` that did not search
/// (a closed form's answer) is no record: the search runs in full.
pub fn extremals_after(
    p: &Params,
    s: &RelativeState,
    earliest_s: f64,
    ceiling: f64,
    free: Option<&FreeSearch>,
) -> Vec<Converged> {
    search(p, s, earliest_s, ceiling, free).extremals
}

fn search(
    p: &Params,
    s: &RelativeState,
    earliest_s: f64,
    ceiling: f64,
    free: Option<&FreeSearch>,
) -> FreeSearch {
    let mut record = FreeSearch {
        searched: true,
        ..FreeSearch::default()
    };
    // The cheapest cost found so far, and the bound built on the first one (a later, lower
    // incumbent only narrows the window of capture times, so the bound stays valid).
    let incumbent = std::cell::Cell::new(ceiling);
    let bound = std::cell::OnceCell::<CostBound>::new();
    let run = |starts: &[Start], record: &mut FreeSearch| {
        for &start in starts {
            if past_deadline() {
                break;
            }
            let (b, u) = match start {
                Start::Seed(b, u) => (b, u),
                Start::Grid(b, i, j) => {
                    if let Some(bd) = bound.get() {
                        if cell_beaten(s, bd, b, (i, j), incumbent.get()) {
                            record.given_up.push(start);
                            continue;
                        }
                    }
                    let u = family::unknowns_from_relative(s, b, grid_heading(s, i), grid_zeta(j));
                    (b, u)
                }
            };
            let gave_up = std::cell::Cell::new(false);
            let hopeless = |d0: f64, a: f64| {
                let h = bound.get().is_some_and(|bd: &CostBound| {
                    bd.excludes(b, 0, d0, a, Around::Iterate, incumbent.get())
                });
                gave_up.set(h);
                h
            };
            match family::newton_until(p, s, b, u, family::Start::Seed, hopeless) {
                Some(c) if c.endpoint.time_s >= earliest_s => {
                    incumbent.set(incumbent.get().min(c.endpoint.cost));
                    if !record.extremals.iter().any(|f| same_extremal(f, &c)) {
                        record.extremals.push(c);
                    }
                }
                Some(_) => {}
                None if gave_up.get() => record.given_up.push(start),
                None => {}
            }
        }
    };
    let window = |incumbent: f64| {
        collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m)
            .ok()
            .and_then(|cc| CostBound::new(p, s, cc.time_s.max(earliest_s), incumbent))
    };
    match free.filter(|f| f.searched) {
        Some(free) => {
            if let Some(w) = window(ceiling) {
                let _ = bound.set(w);
            }
            run(&free.given_up, &mut record);
        }
        None => {
            // The fixed point's extremals first: the cheapest of them bounds the grid's starts.
            let fixed: Vec<_> = [0.0, -TAU, TAU]
                .into_iter()
                .filter_map(|offset| seed_from_fixed_point(p, s, offset))
                .map(|(b, u)| Start::Seed(b, u))
                .collect();
            run(&fixed, &mut record);
            if let Some(w) = window(incumbent.get()) {
                let _ = bound.set(w);
            }
            run(&grid_starts(p, s), &mut record);
            // After the grid: an incumbent found first would prune grid runs on their way to
            // cheaper roots.
            run(&faster_carrier_seeds(p, s), &mut record);
        }
    }
    record
        .extremals
        .sort_by(|a, b| a.endpoint.cost.total_cmp(&b.endpoint.cost));
    record
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::domain_case;

    /// The later-capture search from a free search's record finds every extremal the search
    /// from scratch finds (their union with the record's own extremals that capture after `T`
    /// holds each of them): the starts it skips are the same deterministic Newton runs. 203
    /// extremals compared; with no start run again it misses some (seed 2 the first).
    #[test]
    fn a_later_search_from_the_free_record_misses_nothing_a_fresh_one_finds() {
        let mut compared = 0;
        for seed in 0..150 {
            let (p, s) = domain_case(seed);
            if p.control_weight == 0.0 {
                continue;
            }
            let free = extremals(&p, &s, None);
            let Some(best) = free.extremals.first() else {
                continue;
            };
            for factor in [1.05, 1.5, 3.0] {
                let t = factor * best.endpoint.time_s;
                let ceiling = 2.0 * factor * best.endpoint.cost;
                let fresh = extremals_after(&p, &s, t, ceiling, None);
                let mut union = extremals_after(&p, &s, t, ceiling, Some(&free));
                union.extend(free.extremals.iter().filter(|c| c.endpoint.time_s >= t));
                for c in fresh.iter().filter(|c| c.endpoint.cost < ceiling) {
                    assert!(
                        union.iter().any(|u| same_extremal(u, c)),
                        "seed {seed} T {t}: {c:?} missing"
                    );
                    compared += 1;
                }
            }
        }
        assert!(compared > 150, "{compared}");
    }
}
