//! The carrier's two motion models over the state `[x, y, vx, vy, omega]` (world frame, m, m/s,
//! rad/s): constant velocity (the carrier does not turn: `omega` is held at zero) and the
//! coordinated turn at a constant rate `omega` (its transition is nonlinear in `omega`; the
//! extended Kalman filter uses its Jacobian). Process noise: white acceleration of spectral
//! density `accel_psd` (m^2/s^3) on each axis, and for the turn a white turn-rate acceleration
//! of density `turn_rate_psd` (rad^2/s^3).

use nalgebra::{Matrix5, Vector5};

pub type State = Vector5<f64>;
pub type Covariance = Matrix5<f64>;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    ConstantVelocity,
    ConstantTurn,
}

/// Below this `|omega T|` the turn's transition takes its series (`sin(wT)/w -> T`): the closed
/// form loses digits as `omega -> 0`. The series' first omitted terms are relative
/// `(wT)^4 / 120` in the transition and `(wT)^4 / 840` in the derivatives: below 1e-14 here.
const SERIES_BELOW: f64 = 1e-3;

/// `(sin(wT)/w, (1 - cos(wT))/w)` and their derivatives in `w`.
fn turn_terms(w: f64, t: f64) -> ([f64; 2], [f64; 2]) {
    let wt = w * t;
    if wt.abs() < SERIES_BELOW {
        let (t2, t3, t4) = (t * t, t * t * t, t * t * t * t);
        let (w2, t5) = (w * w, t4 * t);
        (
            [t - w2 * t3 / 6.0, w * t2 / 2.0 - w2 * w * t4 / 24.0],
            [-w * t3 / 3.0 + w2 * w * t5 / 30.0, t2 / 2.0 - w2 * t4 / 8.0],
        )
    } else {
        let (s, c) = wt.sin_cos();
        (
            [s / w, (1.0 - c) / w],
            [t * c / w - s / (w * w), t * s / w - (1.0 - c) / (w * w)],
        )
    }
}

impl Motion {
    /// The state `t_s` later.
    pub fn predict(self, x: &State, t_s: f64) -> State {
        let (px, py, vx, vy, w) = (x[0], x[1], x[2], x[3], x[4]);
        match self {
            Self::ConstantVelocity => State::new(px + t_s * vx, py + t_s * vy, vx, vy, 0.0),
            Self::ConstantTurn => {
                let ([a, b], _) = turn_terms(w, t_s);
                let (s, c) = (w * t_s).sin_cos();
                State::new(
                    px + a * vx - b * vy,
                    py + b * vx + a * vy,
                    c * vx - s * vy,
                    s * vx + c * vy,
                    w,
                )
            }
        }
    }

    /// The transition's Jacobian at `x`.
    pub fn jacobian(self, x: &State, t_s: f64) -> Matrix5<f64> {
        let mut f = Matrix5::identity();
        match self {
            Self::ConstantVelocity => {
                f[(0, 2)] = t_s;
                f[(1, 3)] = t_s;
                f[(4, 4)] = 0.0;
            }
            Self::ConstantTurn => {
                let (vx, vy, w) = (x[2], x[3], x[4]);
                let ([a, b], [da, db]) = turn_terms(w, t_s);
                let (s, c) = (w * t_s).sin_cos();
                f[(0, 2)] = a;
                f[(0, 3)] = -b;
                f[(1, 2)] = b;
                f[(1, 3)] = a;
                f[(2, 2)] = c;
                f[(2, 3)] = -s;
                f[(3, 2)] = s;
                f[(3, 3)] = c;
                f[(0, 4)] = da * vx - db * vy;
                f[(1, 4)] = db * vx + da * vy;
                f[(2, 4)] = -t_s * (s * vx + c * vy);
                f[(3, 4)] = t_s * (c * vx - s * vy);
            }
        }
        f
    }

    /// The process noise over `t_s`: white acceleration on each axis (the discretised
    /// `[[T^3/3, T^2/2], [T^2/2, T]] q`), and for the turn a random walk of `omega`.
    pub fn process_noise(self, t_s: f64, accel_psd: f64, turn_rate_psd: f64) -> Covariance {
        let mut q = Covariance::zeros();
        let (t2, t3) = (t_s * t_s, t_s * t_s * t_s);
        for (p, v) in [(0, 2), (1, 3)] {
            q[(p, p)] = accel_psd * t3 / 3.0;
            q[(p, v)] = accel_psd * t2 / 2.0;
            q[(v, p)] = accel_psd * t2 / 2.0;
            q[(v, v)] = accel_psd * t_s;
        }
        if self == Self::ConstantTurn {
            q[(4, 4)] = turn_rate_psd * t_s;
        }
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_turn_is_a_circle_of_radius_v_over_omega() {
        // 10 m/s along +x turning left at 0.1 rad/s: centre (0, 100); a quarter turn in 5 pi s.
        let x = State::new(0.0, 0.0, 10.0, 0.0, 0.1);
        let y = Motion::ConstantTurn.predict(&x, 5.0 * std::f64::consts::PI);
        assert!(
            (y[0] - 100.0).abs() < 1e-9 && (y[1] - 100.0).abs() < 1e-9,
            "{y}"
        );
        assert!(y[2].abs() < 1e-12 && (y[3] - 10.0).abs() < 1e-12);
        // And omega -> 0 is the straight line, continuously across the series' threshold.
        for w in [0.0, 1e-9, 0.9e-4, 1.1e-4, 1e-2] {
            let x = State::new(1.0, 2.0, 10.0, -3.0, w);
            let t = 10.0;
            let y = Motion::ConstantTurn.predict(&x, t);
            let straight = Motion::ConstantVelocity.predict(&x, t);
            let bound = 0.5 * 10.5 * w * t * t + 1e-12;
            assert!(
                (y.xy() - straight.xy()).norm() <= bound,
                "w {w}: {y} vs {straight}"
            );
        }
    }

    #[test]
    fn the_series_and_the_closed_form_agree_at_the_switch() {
        // On either side of |wT| = 1e-3 the two forms must agree to the series' truncation
        // (relative 1e-14) plus the closed form's cancellation (about 1e-16 / (wT)^2 = 1e-10).
        let t = 2.0;
        for w in [0.999e-3 / t, -0.999e-3 / t] {
            let (series, d_series) = turn_terms(w, t);
            let wt = w * t;
            let (s, c) = wt.sin_cos();
            let closed = [s / w, (1.0 - c) / w];
            let d_closed = [t * c / w - s / (w * w), t * s / w - (1.0 - c) / (w * w)];
            for k in 0..2 {
                assert!(
                    (series[k] - closed[k]).abs() <= 1e-10 * t,
                    "{k}: {series:?} {closed:?}"
                );
                assert!(
                    (d_series[k] - d_closed[k]).abs() <= 1e-7 * t * t,
                    "{k}: {d_series:?} {d_closed:?}"
                );
            }
        }
    }

    #[test]
    fn the_jacobians_match_central_differences() {
        for motion in [Motion::ConstantVelocity, Motion::ConstantTurn] {
            for w in [0.0, 3e-5, 0.05, -0.3] {
                let x = State::new(5.0, -7.0, 12.0, 4.0, w);
                let t = 0.7;
                let f = motion.jacobian(&x, t);
                for k in 0..5 {
                    let h = 1e-6;
                    let mut hi = x;
                    let mut lo = x;
                    hi[k] += h;
                    lo[k] -= h;
                    let d = (motion.predict(&hi, t) - motion.predict(&lo, t)) / (2.0 * h);
                    // Central differences are exact to O(h^2) times the third derivative
                    // (here < 1e3): 1e-6 absolute with rounding included.
                    assert!(
                        (f.column(k) - d).amax() < 1e-6,
                        "{motion:?} w {w} column {k}: {} vs {d}",
                        f.column(k)
                    );
                }
            }
        }
    }
}
