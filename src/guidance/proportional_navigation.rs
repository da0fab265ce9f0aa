//! Proportional navigation, the classical baseline: the heading turns at `N` times the rate of
//! the line of sight (pure PN, `theta' = N lambda'`, the form for a vehicle at constant speed),
//! saturated at the turn-rate bound `v_u / R_c` (`|c| <= 1`, whatever the soft bound allows: the
//! minimum turn radius is the airframe's). PN cannot turn a vehicle round (with the carrier
//! behind, the line of sight hardly moves), so while the carrier is behind the UAV's beam the law
//! turns at the bound toward the line of sight, as PN implementations in the field do.
//!
//! Relative frame (eqs 8-10): `r = (x, y)` carrier minus UAV, `x' = v_d - v_u cos theta`,
//! `y' = -v_u sin theta`; the line of sight `lambda = atan2(y, x)` turns at
//! `lambda' = (x y' - y x') / r^2`, and the range closes at `V_c = -(x x' + y y') / r`.

use super::{phase_of, Command, GuidanceLaw, Phase};
use crate::feasibility::collision_course;
use crate::frames::{wrap_angle, RelativeState};
use crate::problem::Params;

/// The navigation constant when the setup names none; 3 to 5 is usual.
pub const DEFAULT_NAVIGATION_CONSTANT: f64 = 3.0;
/// The navigation constants a setup may ask for: `N = 1` turns with the line of sight alone (a
/// pursuit that never leads), above 10 the law only amplifies noise.
pub const NAVIGATION_CONSTANT_RANGE: std::ops::RangeInclusive<f64> = 1.0..=10.0;

pub struct ProportionalNavigation {
    pub params: Params,
    pub capture_radius_m: f64,
    pub navigation_constant: f64,
}

/// The line of sight's angle and rate, and the closing speed, from `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineOfSight {
    pub angle_rad: f64,
    pub rate_radps: f64,
    pub closing_speed_mps: f64,
}

/// From the unit line of sight (`r^2` would underflow at ranges below 1e-154 m and make 0 / 0):
/// finite wherever the range is not zero.
pub fn line_of_sight(p: &Params, s: &RelativeState) -> LineOfSight {
    let r = s.range_m();
    let (ux, uy) = (s.x_m / r, s.y_m / r);
    let (sin_t, cos_t) = s.heading_rad.sin_cos();
    let xd = p.carrier_speed_mps - p.uav_speed_mps * cos_t;
    let yd = -p.uav_speed_mps * sin_t;
    LineOfSight {
        angle_rad: s.y_m.atan2(s.x_m),
        rate_radps: (ux * yd - uy * xd) / r,
        closing_speed_mps: -(ux * xd + uy * yd),
    }
}

impl ProportionalNavigation {
    /// The control `c` (`theta' = (v_u / R_c) c`), in `[-1, 1]`; zero where it is undefined (a
    /// UAV at rest turns at no rate; at zero range there is no line of sight).
    pub fn control(&self, s: &RelativeState) -> f64 {
        let p = &self.params;
        // A speed so small that `v_u / R_c` underflows (4e-323 m/s, found by the fuzz target
        // `guidance_session`) turns at no rate either: `0 / 0` below.
        if p.turn_rate_gain_radps() == 0.0 || s.range_m() == 0.0 {
            return 0.0;
        }
        let los = line_of_sight(p, s);
        let off_boresight = wrap_angle(los.angle_rad - s.heading_rad);
        if off_boresight.abs() > std::f64::consts::FRAC_PI_2 {
            // Behind the beam: the shorter way round, at the bound.
            return if off_boresight >= 0.0 { 1.0 } else { -1.0 };
        }
        let c = self.navigation_constant * los.rate_radps / p.turn_rate_gain_radps();
        c.clamp(-1.0, 1.0)
    }
}

impl GuidanceLaw for ProportionalNavigation {
    fn retune(&mut self, p: Params) -> bool {
        self.params = p;
        true
    }

    fn command(&mut self, _t_s: f64, s: &RelativeState) -> Command {
        let p = &self.params;
        if s.range_m() <= self.capture_radius_m {
            return Command::captured(p, s);
        }
        let control = self.control(s);
        let los = line_of_sight(p, s);
        match collision_course(p.uav_speed_mps, p.carrier_speed_mps, s.x_m, s.y_m) {
            Ok(cc) => {
                // Time to go: range over closing speed while closing (PN's own estimate), the
                // collision course's time otherwise.
                let ttg = if los.closing_speed_mps > 0.0 {
                    s.range_m() / los.closing_speed_mps
                } else {
                    cc.time_s
                };
                let d = wrap_angle(s.heading_rad - cc.heading_rad);
                Command::new(p, s, control, cc.heading_rad, ttg, phase_of(d))
            }
            Err(n) => {
                let mut cmd = Command::new(p, s, control, los.angle_rad, 0.0, Phase::NoIntercept);
                cmd.detail = Some(n.to_string());
                cmd
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law(n: f64) -> ProportionalNavigation {
        ProportionalNavigation {
            params: Params {
                uav_speed_mps: 20.0,
                carrier_speed_mps: 10.0,
                turn_radius_m: 40.0,
                control_weight: 1.0,
                hard_bound: false,
            },
            capture_radius_m: 1.0,
            navigation_constant: n,
        }
    }

    #[test]
    fn the_command_is_n_times_the_line_of_sight_rate() {
        // By hand: x = 300, y = 400 (r = 500), theta = 0.5. cos 0.5 = 0.8775826, sin 0.5 =
        // 0.4794255; x' = 10 - 17.551651 = -7.551651, y' = -9.588511;
        // lambda' = (300 (-9.588511) - 400 (-7.551651)) / 250000 = (-2876.5532 + 3020.6605) /
        // 250000 = 5.764291e-4 rad/s; N = 3: theta' = 1.729287e-3 rad/s; c = theta' / (20 / 40)
        // = 3.458574e-3. V_c = -(300 (-7.551651) + 400 (-9.588511)) / 500 = 12.20180 m/s.
        let s = RelativeState {
            x_m: 300.0,
            y_m: 400.0,
            heading_rad: 0.5,
        };
        let los = line_of_sight(&law(3.0).params, &s);
        assert!((los.rate_radps - 5.764291e-4).abs() < 1e-10, "{los:?}");
        assert!((los.closing_speed_mps - 12.20180).abs() < 1e-5, "{los:?}");
        let c = law(3.0).control(&s);
        assert!((c - 3.458574e-3).abs() < 1e-9, "{c}");
        let cmd = law(3.0).command(0.0, &s);
        assert_eq!(cmd.control, c);
        assert!((cmd.time_to_go_s - 500.0 / 12.20180).abs() < 1e-4);
    }

    #[test]
    fn the_command_saturates_at_the_turn_rate_bound() {
        // Close, nearly abeam (inside the beam): the line of sight turns fast.
        let s = RelativeState {
            x_m: 10.0,
            y_m: 30.0,
            heading_rad: 0.0,
        };
        let los = line_of_sight(&law(3.0).params, &s);
        assert!(3.0 * los.rate_radps / 0.5 > 1.0);
        assert_eq!(law(3.0).control(&s), 1.0);
        let mirrored = RelativeState { y_m: -30.0, ..s };
        assert_eq!(law(3.0).control(&mirrored), -1.0);
    }

    #[test]
    fn a_carrier_behind_the_beam_is_turned_toward_at_the_bound() {
        // Facing away from a carrier at rest dead ahead of the relative frame, a little off axis
        // on either side: the shorter way round.
        let mut l = law(4.0);
        l.params.carrier_speed_mps = 0.0;
        for (y, sense) in [(1.0, -1.0), (-1.0, 1.0)] {
            let s = RelativeState {
                x_m: 1000.0,
                y_m: y,
                heading_rad: std::f64::consts::PI,
            };
            // atan2(1, 1000) - pi wraps to just above -pi: turn clockwise (c < 0).
            assert_eq!(l.control(&s), sense, "y {y}");
        }
    }

    #[test]
    fn a_uav_at_rest_or_at_the_carrier_gets_a_finite_command() {
        // v_u = 0 makes the turn-rate gain zero, and the line of sight still (carrier on the
        // course line): 0 / 0 before the guard.
        let mut l = law(3.0);
        l.params.uav_speed_mps = 0.0;
        let s = RelativeState {
            x_m: 100.0,
            y_m: 0.0,
            heading_rad: 0.0,
        };
        assert_eq!(l.control(&s), 0.0);
        let cmd = l.command(0.0, &s);
        assert!(cmd.control.is_finite() && cmd.turn_rate_radps.is_finite());
        assert!(cmd.normal_accel_mps2.is_finite() && cmd.time_to_go_s.is_finite());
        // A subnormal speed (the fuzz target's find): the gain underflows to zero, heading
        // pi/2 across the line of sight.
        l.params.uav_speed_mps = 4e-323;
        l.params.turn_radius_m = 300.0;
        let across = RelativeState {
            heading_rad: std::f64::consts::FRAC_PI_2,
            ..s
        };
        assert_eq!(l.control(&across), 0.0);
        let cmd = l.command(0.5, &across);
        assert!(cmd.control.is_finite() && cmd.turn_rate_radps.is_finite());
        assert!(cmd.normal_accel_mps2.is_finite());
        let at = RelativeState {
            x_m: 0.0,
            y_m: 0.0,
            heading_rad: 0.0,
        };
        assert_eq!(law(3.0).control(&at), 0.0);
        // A range whose square underflows, the carrier dead ahead: no turn, not 0 / 0.
        let tiny = RelativeState {
            x_m: 1e-200,
            y_m: 0.0,
            heading_rad: 0.0,
        };
        let mut l = law(3.0);
        l.capture_radius_m = 1e-300;
        assert_eq!(l.control(&tiny), 0.0);
        let cmd = l.command(0.0, &tiny);
        assert_ne!(cmd.phase, Phase::Captured);
        assert!(cmd.control.is_finite() && cmd.time_to_go_s.is_finite());
        assert!(cmd.normal_accel_mps2.is_finite() && cmd.range_m.is_finite());
    }

    #[test]
    fn on_a_collision_course_the_command_is_zero() {
        // The collision heading holds the line of sight still: no turn.
        let p = law(3.0).params;
        let cc = collision_course(p.uav_speed_mps, p.carrier_speed_mps, 300.0, 400.0).unwrap();
        let s = RelativeState {
            x_m: 300.0,
            y_m: 400.0,
            heading_rad: cc.heading_rad,
        };
        assert!(law(3.0).control(&s).abs() < 1e-12);
        let cmd = law(3.0).command(0.0, &s);
        assert!((cmd.time_to_go_s - cc.time_s).abs() < 1e-9 * cc.time_s);
    }
}
