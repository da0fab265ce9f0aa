//! The three laws: SPT open loop, SPT closed loop, and optimal feedback (the exact problem
//! re-solved from the current state at every step, warm-started from the last solution).

use super::{phase_of, Command, GuidanceLaw, Phase, ON_COURSE_HEADING_ERROR_RAD};
use crate::frames::{wrap_angle, RelativeState};
use crate::optimal::check::Law;
use crate::optimal::{self, WarmStart};
use crate::problem::Params;
use crate::spt::{self, SptPrediction};

/// The open loop: `theta*` and `K` fixed from the state the law started from.
pub struct SptOpenLoop {
    params: Params,
    capture_radius_m: f64,
    prediction: Option<SptPrediction>,
}

impl SptOpenLoop {
    pub fn new(params: Params, capture_radius_m: f64, s0: &RelativeState) -> Self {
        Self {
            params,
            capture_radius_m,
            prediction: spt::predict(&params, s0).ok(),
        }
    }
}

impl GuidanceLaw for SptOpenLoop {
    /// Fixed from its first state: new speeds (a point-mass UAV's drift, an estimated carrier's)
    /// change the reported numbers, never the plan (rebuilt each step, it was a closed loop).
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    fn command(&mut self, t_s: f64, s: &RelativeState) -> Command {
        let p = &self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(p, s);
        }
        match &self.prediction {
            None => Command::new(p, s, 0.0, s.heading_rad, f64::INFINITY, Phase::NoIntercept),
            Some(pr) => {
                let d = pr.layer.heading_error_at(t_s);
                let ttg = (pr.predicted_time_s - t_s).max(0.0);
                Command::new(
                    p,
                    s,
                    pr.layer.control_at(t_s),
                    pr.outer.heading_rad,
                    ttg,
                    phase_of(d),
                )
            }
        }
    }
}

/// The closed loop: `theta*`, `E`, `K` from the current state.
pub struct SptClosedLoop {
    pub params: Params,
    pub capture_radius_m: f64,
}

impl GuidanceLaw for SptClosedLoop {
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    fn command(&mut self, _t_s: f64, s: &RelativeState) -> Command {
        let p = &self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(p, s);
        }
        let fb = spt::feedback(p, s);
        let phase = if fb.no_intercept.is_some() {
            Phase::NoIntercept
        } else {
            phase_of(fb.heading_error_rad)
        };
        let mut cmd = Command::new(
            p,
            s,
            fb.control,
            fb.collision_heading_rad,
            fb.time_to_go_s,
            phase,
        );
        cmd.detail = fb.no_intercept.map(|n| n.to_string());
        cmd
    }
}

/// Optimal feedback: the paper's "closed-loop direct optimal control" taken to its end. The
/// first command searches every extremal; later ones follow the chosen one (`theta_c`, `D_f`, type
/// and sense are constant along it), and search again when it has ceased to exist or the speeds
/// have drifted (below). Where the exact solver cannot answer the closed-loop SPT command is
/// sent, and said so.
///
/// A failed follow: by Bellman's principle the carried extremal is still optimal from a state a
/// hair off it, so a follow that fails one guidance period after it succeeded is numerical, not
/// a sign that the extremal has ceased to exist. That happens where its constants are
/// ill-conditioned: at an S-turn's interior turning point, and at the end of a long tail, where
/// the heading error `D0` falls to the rounding of `theta_c` (or to zero) and the turn sense is
/// no longer resolved. There a new search at once is harmful (it may pick another extremal that
/// costs more, or, within a turn time constant `R_c / v_u` of the end, a whole loop, because the
/// carrier is too close to correct the last centimetres cheaply), so for up to `HOLD_MAX_S` (at
/// most one turn time constant) after the last successful solve the law holds: on the
/// extremal's last leg and on course, the closed-loop SPT command (that leg's own law in the
/// limit of a small final error, re-aimed each step at the collision course from the present
/// state), otherwise the extremal's own control; and it keeps trying to follow. A failure that
/// persists longer (an extremal that has really ceased: a speed change, a carrier estimate that
/// moved) sends it to the full search, near the end too: holding the SPT command there for the
/// rest of a long turn time constant is flying a law too slow for the time left (domain case
/// 153 of the Monte Carlo, a 526 m turn radius: 15 s of it at the end missed by 4.4 m).
///
/// New speeds (`retune`): Bellman's principle holds for the problem the extremal was searched
/// under, and another extremal may be the optimum of a changed one (domain seed 388: the UAV 3%
/// faster, the followed extremal captures at 107.6 s for a cost 17.5% above the new optimum's,
/// which captures at 30.3 s). Newton follows through noise; once either speed has moved by more
/// than `RESEARCH_SPEED_DRIFT` of the UAV's since that search, the next step (one guidance
/// period later, so that the service can queue it as a search) searches beside its follow and
/// takes the search's optimum if it is cheaper by `SWITCH_MARGIN`. A follow that fails is held
/// as above, drift or not: answering it with the search at once instead flew dearer on the
/// Monte Carlo's noisy estimates (median flown / optimum 1.0072 -> 1.0086 on seed 1).
pub struct OptimalFeedback {
    params: Params,
    capture_radius_m: f64,
    carried: Option<Carried>,
}

struct Carried {
    warm: WarmStart,
    law: Law,
    /// When `law` was solved (its legs' clock) and its time to go then.
    solved_at_s: f64,
    time_to_go_s: f64,
    /// The last successful solve, the straight collision course at the tail's end included
    /// (it keeps `law`): the hold's clock.
    succeeded_at_s: f64,
    /// The parameters of the search that found the extremal, and whether the speeds had
    /// drifted from them at the last step (`RESEARCH_SPEED_DRIFT`).
    searched_under: Params,
    drifted: bool,
}

/// The change of either speed since the carried extremal's search, as a fraction of the UAV's
/// speed then, past which the law searches again. Over domain seeds 0..2000 a change of 0.2%
/// of one speed, followed by Newton, ended at the new optimum in every one of 4,923 follows; at
/// 1%, one landed 8.3e-5 above it (seed 659), at 3%, 17.5% (seed 388). On the Monte Carlo
/// (seeds 1 and 2, 200 scenarios, optimal feedback) 0.5% and 2% fly alike (median flown /
/// optimum 1.0068 and 1.0072 on seed 1, 1.0063 on seed 2); the smaller bounds the loss more.
const RESEARCH_SPEED_DRIFT: f64 = 0.005;

fn speeds_drifted(searched: &Params, now: &Params) -> bool {
    let drift = (now.uav_speed_mps - searched.uav_speed_mps)
        .abs()
        .max((now.carrier_speed_mps - searched.carrier_speed_mps).abs());
    drift > RESEARCH_SPEED_DRIFT * searched.uav_speed_mps
}

impl OptimalFeedback {
    pub fn new(params: Params, capture_radius_m: f64) -> Self {
        Self {
            params,
            capture_radius_m,
            carried: None,
        }
    }

    fn fallback(&self, t_s: f64, s: &RelativeState) -> Command {
        SptClosedLoop {
            params: self.params,
            capture_radius_m: self.capture_radius_m,
        }
        .command(t_s, s)
    }

    /// The answer while a follow fails, if the carried extremal's time has not run out and its
    /// last successful solve is within `HOLD_MAX_S` and one turn time constant (see the type's
    /// documentation): on its last leg and on course, the closed-loop SPT command (the
    /// extremal's own law in the limit `a -> 0`, re-aimed at the collision course from `s`);
    /// otherwise the carried extremal's own control at `s`.
    fn hold(&self, t_s: f64, s: &RelativeState) -> Option<Command> {
        let c = self.carried.as_ref()?;
        let p = &self.params;
        let elapsed = t_s - c.solved_at_s;
        let left = c.time_to_go_s - elapsed;
        let failing = t_s - c.succeeded_at_s;
        let time_constant = p.turn_radius_m / p.uav_speed_mps;
        if !(elapsed >= 0.0 && left > 0.0 && failing <= time_constant.min(HOLD_MAX_S)) {
            return None;
        }
        let (k, _) = c.law.leg_at(elapsed);
        let d = wrap_angle(s.heading_rad - c.law.collision_heading_rad);
        if k + 1 == c.law.legs.len() && d.abs() <= ON_COURSE_HEADING_ERROR_RAD {
            return Some(self.fallback(t_s, s));
        }
        let leg = &c.law.legs[k];
        let heading = c.law.heading_in_range(leg, s.heading_rad);
        let z = nalgebra::Vector5::new(s.x_m, s.y_m, heading, 0.0, 0.0);
        let control = c.law.control(p, leg, false, &z);
        Some(Command::new(
            p,
            s,
            control,
            c.law.collision_heading_rad,
            left,
            phase_of(d),
        ))
    }
}

/// How long after the last success a failed follow may be held (the carried extremal's own
/// control, or on its last leg and on course the SPT command; at most one turn time constant),
/// s: a numerical failure one guidance period after a success passes within a few periods;
/// beyond that the state has left the extremal (a carrier estimate that moved, a noisy turn
/// rate), and holding on is flying open loop, or a law too slow for the time left (the Monte
/// Carlo's noisy flights with turn radii of hundreds of metres, whose turn time constants are
/// tens of seconds, missed the carrier by metres that way).
const HOLD_MAX_S: f64 = 1.0;

/// How much cheaper the optimum of a search after a drift of speeds must be than the followed
/// extremal to be taken instead: estimated speeds jitter, and a law that switched between
/// nearly equal extremals at each jitter would fly neither.
const SWITCH_MARGIN: f64 = 0.01;

impl GuidanceLaw for OptimalFeedback {
    /// The extremal stays as the warm start: Newton absorbs a small change of speed; a larger
    /// one (`RESEARCH_SPEED_DRIFT`) is followed at this step and searched at the next.
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    /// The carried extremal's direction and its law's, into the new frame.
    fn reframe(&mut self, course_change_rad: f64) {
        if let Some(c) = &mut self.carried {
            c.warm.unknowns.collision_heading_rad -= course_change_rad;
            c.law.collision_heading_rad -= course_change_rad;
        }
    }

    /// With no extremal carried (the first step, or after no intercept or a failed solve), and
    /// after the speeds drifted from the carried extremal's search. A follow that fails and ends
    /// in a search (after `HOLD_MAX_S` of failed follows) is not foreseen.
    fn next_step_searches(&self) -> bool {
        self.carried.as_ref().is_none_or(|c| c.drifted)
    }

    fn command(&mut self, t_s: f64, s: &RelativeState) -> Command {
        let p = self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(&p, s);
        }
        // The parameters an answer's extremal was searched under: these for a search, the
        // carried extremal's for a follow.
        let (solved, searched_under) = match &self.carried {
            Some(c) => match optimal::follow_only(&p, s, &c.warm) {
                // After the speeds drifted: a search beside the follow; the drift stands for the
                // next step where the search ran out of time.
                Ok(followed) if c.drifted => match optimal::solve(&p, s) {
                    Ok(best) if best.cost < (1.0 - SWITCH_MARGIN) * followed.cost => (Ok(best), p),
                    Err(optimal::ExactFailure::DeadlineExceeded) => {
                        (Ok(followed), c.searched_under)
                    }
                    _ => (Ok(followed), p),
                },
                Ok(sol) => (Ok(sol), c.searched_under),
                Err(optimal::ExactFailure::DeadlineExceeded) => (
                    Err(optimal::ExactFailure::DeadlineExceeded),
                    c.searched_under,
                ),
                Err(_) => match self.hold(t_s, s) {
                    Some(cmd) => {
                        if let Some(c) = &mut self.carried {
                            c.drifted = speeds_drifted(&c.searched_under, &p);
                        }
                        return cmd;
                    }
                    None => (optimal::solve(&p, s), p),
                },
            },
            None => (optimal::solve(&p, s), p),
        };
        match solved {
            Ok(sol) => {
                let d = wrap_angle(s.heading_rad - sol.collision_heading_rad);
                // A path with no constants to carry (the straight collision course, returned
                // when the heading is on it to the bit) is, under `beta > 0`, the end of the
                // carried extremal's tail (`a -> 0`): keep that extremal as the warm start, or
                // the next period would search from scratch a hair off the line and can pick a
                // loop or an S-turn.
                if let Some(warm) = sol.warm_start() {
                    self.carried = Some(Carried {
                        warm,
                        law: sol.law(&p, s),
                        solved_at_s: t_s,
                        time_to_go_s: sol.time_s,
                        succeeded_at_s: t_s,
                        searched_under,
                        drifted: speeds_drifted(&searched_under, &p),
                    });
                } else if p.control_weight == 0.0 {
                    self.carried = None;
                } else if let Some(c) = &mut self.carried {
                    c.succeeded_at_s = t_s;
                    c.searched_under = searched_under;
                    c.drifted = speeds_drifted(&searched_under, &p);
                }
                Command::new(
                    &p,
                    s,
                    sol.initial_control,
                    sol.collision_heading_rad,
                    sol.time_s,
                    phase_of(d),
                )
            }
            Err(optimal::ExactFailure::NoIntercept(n)) => {
                self.carried = None;
                let mut cmd = self.fallback(t_s, s);
                cmd.phase = Phase::NoIntercept;
                // The SPT's time is its collision course's, which exists where the turn onto
                // it is what fails: a command with no intercept has no time to go.
                cmd.time_to_go_s = 0.0;
                cmd.detail = Some(n.to_string());
                cmd
            }
            Err(e) => {
                self.carried = None;
                let mut cmd = self.fallback(t_s, s);
                cmd.detail = Some(format!("{e}; sent the closed-loop SPT command"));
                cmd
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_intercept_has_no_time_to_go_even_where_a_collision_course_exists() {
        // Domain case 34 on a straight carrier: faster than the UAV, which faces away; the
        // collision course exists (54 s) but the carrier leaves the UAV's reach during the turn
        // onto it. The SPT fallback's time is that course's; the command's is 0.
        let p = Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: 24.16653298733938,
            turn_radius_m: 16.662308514744606,
            control_weight: 0.0,
            hard_bound: true,
        };
        let s = RelativeState {
            x_m: -588.6606062003426,
            y_m: -808.3802884211398,
            heading_rad: 2.195753141666719,
        };
        assert!(spt::feedback(&p, &s).time_to_go_s > 50.0);
        let c = OptimalFeedback::new(p, 1.0).command(0.0, &s);
        assert_eq!((c.phase, c.time_to_go_s), (Phase::NoIntercept, 0.0));
        assert!(
            c.detail
                .as_deref()
                .unwrap_or("")
                .contains("leaves the UAV's reach"),
            "{c:?}"
        );
    }

    /// Domain seed 388: with the UAV 3% faster the extremal it follows still exists (captures
    /// at 107.6 s) but costs 17.5% more than the new optimum, which captures at 30.3 s; the
    /// step after the change follows it, the next searches (foreseen) and answers the optimum.
    #[test]
    fn a_change_of_speed_past_the_drift_searches_again_at_the_next_step() {
        let (p, s) = crate::examples::domain_case(388);
        let mut law = OptimalFeedback::new(p, 1.0);
        let first = law.command(0.0, &s);
        assert!((first.time_to_go_s - 109.007).abs() < 1e-3, "{first:?}");
        assert!(!law.next_step_searches());
        let q = Params {
            uav_speed_mps: 1.03 * p.uav_speed_mps,
            ..p
        };
        assert!(law.retune(q));
        let followed = law.command(0.01, &s);
        assert!(
            (followed.time_to_go_s - 107.571).abs() < 1e-3,
            "{followed:?}"
        );
        assert!(law.next_step_searches());
        let searched = law.command(0.02, &s);
        // The same solve from the same inputs: bit for bit.
        let best = optimal::solve(&q, &s).expect("an intercept");
        assert!((best.time_s - 30.307).abs() < 1e-3, "{best:?}");
        assert_eq!(searched.time_to_go_s, best.time_s);
        assert_eq!(searched.control, best.initial_control);
        assert!(!law.next_step_searches());
    }

    /// The drift is counted from the search, not from step to step: changes of 0.2% of the
    /// UAV's speed a step keep following for two steps (0.4% in all) and search after the
    /// third (0.6%); from there the count starts again.
    #[test]
    fn small_changes_of_speed_follow_until_their_sum_passes_the_drift() {
        let (p, s) = crate::examples::paper_relative(0.08);
        let mut law = OptimalFeedback::new(p, 1.0);
        law.command(0.0, &s);
        let mut searches = vec![];
        for k in 1..=5 {
            let q = Params {
                carrier_speed_mps: p.carrier_speed_mps + 0.002 * k as f64 * p.uav_speed_mps,
                ..p
            };
            assert!(law.retune(q));
            law.command(0.01 * k as f64, &s);
            searches.push(law.next_step_searches());
        }
        assert_eq!(searches, [false, false, true, false, false]);
    }

    /// A held command from a heading wrapped a turn either way (the relative frame wraps it
    /// into `(-pi, pi]`, the law's `theta_c` puts `D0` in `(0, 2 pi)`): the same control, the
    /// extremal's own. Unreduced, a turn's shift flipped the sign of `sin(D/2)` and the leg's
    /// end test held `c = 0` instead.
    #[test]
    fn a_held_command_does_not_depend_on_the_turn_the_heading_is_wrapped_to() {
        let p = Params {
            uav_speed_mps: 20.0,
            carrier_speed_mps: 0.0,
            turn_radius_m: 50.0,
            control_weight: 1.0,
            hard_bound: false,
        };
        let s = RelativeState {
            x_m: 1000.0,
            y_m: 0.0,
            heading_rad: 3.0,
        };
        let mut law = OptimalFeedback::new(p, 1.0);
        let first = law.command(0.0, &s);
        let held = law.hold(0.01, &s).expect("within the hold");
        assert!(first.control.abs() > 0.5, "{first:?}");
        assert!((held.control - first.control).abs() <= 1e-9, "{held:?}");
        for turns in [-1.0, 1.0] {
            let wrapped = RelativeState {
                heading_rad: s.heading_rad + turns * std::f64::consts::TAU,
                ..s
            };
            let c = law.hold(0.01, &wrapped).expect("within the hold").control;
            assert_eq!(c, held.control, "{turns}");
        }
    }
}
