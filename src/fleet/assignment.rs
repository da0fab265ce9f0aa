//! Who lands where: the assignment of UAVs to carriers' landing slots, exact for the relaxation
//! without separation (every slot of a carrier costs a UAV its free optimum there).
//!
//! Kuhn-Munkres (`pathfinding::kuhn_munkres_min`, O(rows^2 columns)) on integers: the costs are
//! scaled so that the dearest pair is 2^40 units, exact to ~1e-12 of it per pair, and the sums
//! stay far inside `i64` (a float solver such as `lsap` would avoid the scaling, but
//! `pathfinding` is the better-kept crate, and its integer arithmetic makes ties and the
//! priority weight below exact). The most UAVs are assigned first: a pair that cannot be used
//! (no intercept, or a padding column) weighs more than every usable pair together, so one more
//! landing always beats any saving in cost.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// One UAV-carrier pair of the relaxation: its free optimum's cost and capture time, `None`
/// where the UAV cannot land on that carrier.
pub type PairCosts = Vec<Vec<Option<(f64, f64)>>>;

/// What the assignment decides: each UAV's carrier (or none), and the relaxation's objective
/// over them, a lower bound on any schedule of the same number of landings.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    pub carrier_of: Vec<Option<usize>>,
    pub landings: usize,
    /// Sum of the assigned free costs, or under `LatestCapture` the bottleneck free time.
    pub lower_bound: f64,
}

/// Minimises the sum of free costs over the assignments with the most landings, at most
/// `slots[j]` UAVs on carrier `j`.
pub fn min_total_cost(pairs: &PairCosts, slots: &[usize]) -> Assignment {
    let carrier_of = solve(pairs, slots, |c, _| Some(c));
    summarise(pairs, carrier_of, |costs| {
        costs.iter().map(|(c, _)| c).sum()
    })
}

/// Minimises the latest free capture time (a bottleneck assignment) over the assignments with
/// the most landings, then the sum of free costs among those: a binary search over the pairs'
/// capture times for the least threshold that keeps the most landings (each test a maximum
/// matching, `max_landings`), then one weighted assignment under it.
pub fn min_latest_capture(pairs: &PairCosts, slots: &[usize]) -> Assignment {
    let usable = |tau: f64| move |i: usize, j: usize| pairs[i][j].is_some_and(|(_, t)| t <= tau);
    let most = max_landings(pairs.len(), slots, usize::MAX, usable(f64::INFINITY));
    let mut times: Vec<f64> = pairs.iter().flatten().flatten().map(|&(_, t)| t).collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    let (mut lo, mut hi) = (0, times.len().saturating_sub(1));
    while lo < hi {
        let mid = (lo + hi) / 2;
        if max_landings(pairs.len(), slots, most, usable(times[mid])) == most {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    let tau = times.get(lo).copied().unwrap_or(0.0);
    let carrier_of = solve(pairs, slots, |c, t| (t <= tau).then_some(c));
    summarise(pairs, carrier_of, |costs| {
        costs.iter().map(|&(_, t)| t).fold(0.0, f64::max)
    })
}

/// The most UAVs that can land at once on the usable pairs, each carrier taking at most its
/// slots, or `enough` if that many can: augmenting paths (Kuhn's algorithm with capacities),
/// searched from the carriers' free slots. There are far fewer carriers than UAVs, and a search
/// from a carrier that finds no path is never repeated (none appears as the matching grows),
/// so a threshold the most landings cannot pass costs at most one failed search per carrier,
/// where searching from each UAV cost one per UAV left out (800 of 1,000 at 1000 x 50).
fn max_landings(
    n: usize,
    slots: &[usize],
    enough: usize,
    usable: impl Fn(usize, usize) -> bool,
) -> usize {
    let m = slots.len();
    let mut carrier_of: Vec<Option<usize>> = vec![None; n];
    /// One more UAV on carrier `j`: a UAV that lands nowhere, or one that moves here from a
    /// carrier that can take another in its place.
    fn augment(
        j: usize,
        usable: &dyn Fn(usize, usize) -> bool,
        carrier_of: &mut [Option<usize>],
        seen: &mut [bool],
    ) -> bool {
        seen[j] = true;
        let n = carrier_of.len();
        if let Some(i) = (0..n).find(|&i| carrier_of[i].is_none() && usable(i, j)) {
            carrier_of[i] = Some(j);
            return true;
        }
        for i in 0..n {
            let Some(other) = carrier_of[i] else { continue };
            if other != j
                && !seen[other]
                && usable(i, j)
                && augment(other, usable, carrier_of, seen)
            {
                carrier_of[i] = Some(j);
                return true;
            }
        }
        false
    }
    // At most every slot, or `enough`, is filled: the search stops there.
    let cap = slots.iter().sum::<usize>().min(n).min(enough);
    let mut placed = 0;
    for (j, &k) in slots.iter().enumerate() {
        for _ in 0..k {
            if placed == cap || !augment(j, &usable, &mut carrier_of, &mut vec![false; m]) {
                break;
            }
            placed += 1;
        }
    }
    placed
}

fn summarise(
    pairs: &PairCosts,
    carrier_of: Vec<Option<usize>>,
    objective: impl Fn(&[(f64, f64)]) -> f64,
) -> Assignment {
    let assigned: Vec<(f64, f64)> = carrier_of
        .iter()
        .enumerate()
        .filter_map(|(i, j)| j.and_then(|j| pairs[i][j]))
        .collect();
    Assignment {
        landings: assigned.len(),
        lower_bound: objective(&assigned),
        carrier_of,
    }
}

/// The min-cost assignment with the most landings, where `usable(cost, time)` gives the weight
/// of a pair (`None`: not usable). Slots become columns (a carrier's `k` slots, `k` identical
/// columns, at most one per UAV); the smaller side is the rows, as Kuhn-Munkres requires. A UAV
/// with no usable pair lands nowhere and is left out of the matrix: under a bottleneck's
/// threshold that is most of them, and the solve is `O(rows^2 columns)`.
fn solve(
    pairs: &PairCosts,
    slots: &[usize],
    usable: impl Fn(f64, f64) -> Option<f64>,
) -> Vec<Option<usize>> {
    let n = pairs.len();
    let weight = |i: usize, j: usize| pairs[i][j].and_then(|(c, t)| usable(c, t));
    let uavs: Vec<usize> = (0..n)
        .filter(|&i| (0..slots.len()).any(|j| weight(i, j).is_some()))
        .collect();
    let columns: Vec<usize> = slots
        .iter()
        .enumerate()
        .flat_map(|(j, &k)| std::iter::repeat_n(j, k.min(uavs.len())))
        .collect();
    let mut carrier_of = vec![None; n];
    if uavs.is_empty() || columns.is_empty() {
        return carrier_of;
    }
    let dearest = uavs
        .iter()
        .flat_map(|&i| (0..slots.len()).map(move |j| (i, j)))
        .filter_map(|(i, j)| weight(i, j))
        .fold(0.0, f64::max);
    let unit = if dearest > 0.0 {
        dearest / (1u64 << 40) as f64
    } else {
        1.0
    };
    // More than every usable pair together: the most landings come first.
    let unusable = (uavs.len().max(columns.len()) as i64 + 1) << 40;
    // `k` indexes `uavs`.
    let w = |k: usize, col: usize| {
        weight(uavs[k], columns[col]).map_or(unusable, |c| (c / unit).round() as i64)
    };
    let mut land = |k: usize, col: usize| {
        if w(k, col) < unusable {
            carrier_of[uavs[k]] = Some(columns[col]);
        }
    };
    if uavs.len() <= columns.len() {
        let m = Matrix::from_fn(uavs.len(), columns.len(), |(k, col)| w(k, col));
        let (_, cols) = kuhn_munkres_min(&m);
        for (k, col) in cols.into_iter().enumerate() {
            land(k, col);
        }
    } else {
        let m = Matrix::from_fn(columns.len(), uavs.len(), |(col, k)| w(k, col));
        let (_, ks) = kuhn_munkres_min(&m);
        for (col, k) in ks.into_iter().enumerate() {
            land(k, col);
        }
    }
    carrier_of
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_most_landings_come_before_a_lower_cost() {
        // One slot on each of two carriers. UAV 0 is cheap on both; UAV 1 can land only on
        // carrier 0: the cheaper assignment for UAV 0 (carrier 0) would leave UAV 1 out.
        let pairs = vec![
            vec![Some((10.0, 10.0)), Some((50.0, 50.0))],
            vec![Some((100.0, 100.0)), None],
        ];
        let a = min_total_cost(&pairs, &[1, 1]);
        assert_eq!(a.carrier_of, vec![Some(1), Some(0)]);
        assert_eq!(a.landings, 2);
        assert_eq!(a.lower_bound, 150.0);
    }

    #[test]
    fn slots_bound_each_carrier_and_the_rest_are_left_out() {
        // Three UAVs, one carrier with two slots: the two cheapest land.
        let pairs = vec![
            vec![Some((30.0, 30.0))],
            vec![Some((10.0, 10.0))],
            vec![Some((20.0, 20.0))],
        ];
        let a = min_total_cost(&pairs, &[2]);
        assert_eq!(a.carrier_of, vec![None, Some(0), Some(0)]);
        assert_eq!(a.lower_bound, 30.0);
    }

    #[test]
    fn uavs_with_no_usable_pair_stay_out_of_the_matrix() {
        // Four UAVs, three slots: UAVs 0 and 2 reach no carrier and stay out of the matrix,
        // which then has fewer UAVs than slots and turns round. The sum takes each UAV's
        // cheapest carrier; the bottleneck puts both on carrier 0 (latest 10, not 20).
        let pairs = vec![
            vec![None, None],
            vec![Some((10.0, 10.0)), Some((4.0, 20.0))],
            vec![None, None],
            vec![Some((2.0, 5.0)), None],
        ];
        let sum = min_total_cost(&pairs, &[2, 1]);
        assert_eq!(sum.carrier_of, vec![None, Some(1), None, Some(0)]);
        assert_eq!(sum.lower_bound, 6.0);
        let late = min_latest_capture(&pairs, &[2, 1]);
        assert_eq!(late.carrier_of, vec![None, Some(0), None, Some(0)]);
        assert_eq!(late.lower_bound, 10.0);
        let nobody = vec![vec![None, None]; 3];
        assert_eq!(min_total_cost(&nobody, &[2, 1]).carrier_of, vec![None; 3]);
        assert_eq!(min_latest_capture(&nobody, &[2, 1]).landings, 0);
    }

    #[test]
    fn the_bottleneck_trades_cost_for_the_latest_capture() {
        // Sum of costs: UAV 0 -> carrier 0 (1), UAV 1 -> carrier 1 (1): latest 100. The
        // bottleneck prefers UAV 0 -> 1, UAV 1 -> 0: costs 20 + 20, latest 20.
        let pairs = vec![
            vec![Some((1.0, 1.0)), Some((20.0, 20.0))],
            vec![Some((20.0, 20.0)), Some((1.0, 100.0))],
        ];
        let sum = min_total_cost(&pairs, &[1, 1]);
        assert_eq!(sum.carrier_of, vec![Some(0), Some(1)]);
        let late = min_latest_capture(&pairs, &[1, 1]);
        assert_eq!(late.carrier_of, vec![Some(1), Some(0)]);
        assert_eq!(late.lower_bound, 20.0);
    }
}
