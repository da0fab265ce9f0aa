//! The carrier's state from noisy telemetry: an interacting multiple model (IMM) filter over a
//! constant-velocity Kalman filter and a coordinated-turn extended Kalman filter, mixed by their
//! likelihoods (Blom and Bar-Shalom's IMM). Positions are measured, velocities where the client
//! has them (absent, they are estimated); the noise comes from the setup. The estimate carries
//! its covariance and the two models' probabilities.
//!
//! State `[x, y, vx, vy, omega]` in the world frame (m, m/s, rad/s).

pub mod motion;

use crate::problem::{InvalidInput, Violations};
use motion::{Covariance, Motion, State};
use nalgebra::{DMatrix, DVector, Vector2};

/// What the filter assumes; one place for its defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct EstimatorSettings {
    /// Standard deviation of a measured position, per axis, m.
    pub position_sigma_m: f64,
    /// Standard deviation of a measured velocity, per axis, m/s.
    pub velocity_sigma_mps: f64,
    /// White acceleration spectral density, m^2/s^3 (how fast the carrier's velocity wanders).
    pub accel_psd: f64,
    /// White turn-rate acceleration density of the turn model, rad^2/s^3.
    pub turn_rate_psd: f64,
    /// Prior standard deviation of the velocity before one is measured or inferred, m/s.
    pub initial_speed_sigma_mps: f64,
    /// Prior standard deviation of the turn rate, rad/s.
    pub initial_turn_rate_sigma_radps: f64,
    /// Mean time the carrier keeps to one motion (straight or turning) before switching, s
    /// (infinite: it never switches).
    pub mean_sojourn_s: f64,
    /// The models' probabilities at the first measurement (constant velocity, turn).
    pub initial_mode_probability: [f64; 2],
}

impl EstimatorSettings {
    /// Every number checked, named under `prefix` (e.g. `setup.estimator.`).
    pub fn validate(&self, prefix: &str) -> Result<(), InvalidInput> {
        let mut v = Violations::default();
        let f = |name: &str| format!("{prefix}{name}");
        for (name, x) in [
            ("position_sigma_m", self.position_sigma_m),
            ("velocity_sigma_mps", self.velocity_sigma_mps),
            ("accel_psd", self.accel_psd),
            ("turn_rate_psd", self.turn_rate_psd),
            ("initial_speed_sigma_mps", self.initial_speed_sigma_mps),
            (
                "initial_turn_rate_sigma_radps",
                self.initial_turn_rate_sigma_radps,
            ),
        ] {
            v.positive(&f(name), x);
        }
        if self.mean_sojourn_s.is_nan() || self.mean_sojourn_s <= 0.0 {
            v.add(
                f("mean_sojourn_s"),
                "must be > 0 (infinite: never switches)",
            );
        }
        let [a, b] = self.initial_mode_probability;
        if !(0.0..=1.0).contains(&a) || !(0.0..=1.0).contains(&b) || (a + b - 1.0).abs() > 1e-12 {
            v.add(
                f("initial_mode_probability"),
                "two probabilities in [0, 1] that sum to 1",
            );
        }
        v.into_result(())
    }
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            position_sigma_m: 1.0,
            velocity_sigma_mps: 0.5,
            accel_psd: 0.1,
            turn_rate_psd: 1e-5,
            initial_speed_sigma_mps: 30.0,
            initial_turn_rate_sigma_radps: 0.1,
            mean_sojourn_s: 20.0,
            initial_mode_probability: [0.5, 0.5],
        }
    }
}

/// One telemetry of the carrier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub time_s: f64,
    pub position_m: Vector2<f64>,
    pub velocity_mps: Option<Vector2<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub time_s: f64,
    pub state: State,
    pub covariance: Covariance,
    /// Probabilities of the constant-velocity and the turn model; they sum to 1.
    pub mode_probability: [f64; 2],
}

impl Estimate {
    pub fn position_m(&self) -> Vector2<f64> {
        self.state.xy()
    }
    pub fn velocity_mps(&self) -> Vector2<f64> {
        Vector2::new(self.state[2], self.state[3])
    }
    pub fn turn_rate_radps(&self) -> f64 {
        self.state[4]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    #[error("telemetry.time_s: goes backwards ({time_s} s after {last_s} s)")]
    TimeBackwards { time_s: f64, last_s: f64 },
    #[error("telemetry: a time, position or velocity that is not a finite number")]
    NotFinite,
}

const MODELS: [Motion; 2] = [Motion::ConstantVelocity, Motion::ConstantTurn];

/// The chance of being in the other mode `dt_s` later, for a symmetric two-state Markov chain
/// that switches at the rate `1 / mean_sojourn_s`: `(1 - exp(-2 dt / tau)) / 2`. It tends to 1/2
/// over a long gap (the gap evens the modes out, never swaps them).
fn switch_probability(dt_s: f64, mean_sojourn_s: f64) -> f64 {
    -0.5 * (-2.0 * dt_s / mean_sojourn_s).exp_m1()
}

/// The models' estimates as one: the mixture's mean and covariance (spread of the means
/// included).
fn combine(filters: &[Filter; 2], mu: [f64; 2], time_s: f64) -> Estimate {
    let x: State = (0..2).map(|j| filters[j].x * mu[j]).sum();
    let p: Covariance = (0..2)
        .map(|j| {
            let d = filters[j].x - x;
            (filters[j].p + d * d.transpose()) * mu[j]
        })
        .sum();
    Estimate {
        time_s,
        state: x,
        covariance: p,
        mode_probability: mu,
    }
}

#[derive(Debug, Clone, Copy)]
struct Filter {
    x: State,
    p: Covariance,
}

/// The IMM over the two models.
#[derive(Debug, Clone)]
pub struct CarrierEstimator {
    settings: EstimatorSettings,
    filters: [Filter; 2],
    mu: [f64; 2],
    time_s: Option<f64>,
}

impl CarrierEstimator {
    /// A filter with `settings` (checked by `EstimatorSettings::validate` before).
    pub fn new(settings: EstimatorSettings) -> Self {
        Self {
            settings,
            filters: [Filter {
                x: State::zeros(),
                p: Covariance::zeros(),
            }; 2],
            mu: settings.initial_mode_probability,
            time_s: None,
        }
    }

    /// The estimate after `m`. A measurement with a number that is not finite, or earlier than
    /// the last, is refused and leaves the filter as it was.
    pub fn update(&mut self, m: &Measurement) -> Result<Estimate, EstimatorError> {
        let finite = |v: &Vector2<f64>| v.x.is_finite() && v.y.is_finite();
        if !m.time_s.is_finite()
            || !finite(&m.position_m)
            || !m.velocity_mps.as_ref().is_none_or(finite)
        {
            return Err(EstimatorError::NotFinite);
        }
        let Some(last_s) = self.time_s else {
            self.start(m);
            return Ok(self.estimate());
        };
        if m.time_s < last_s {
            return Err(EstimatorError::TimeBackwards {
                time_s: m.time_s,
                last_s,
            });
        }
        let dt = m.time_s - last_s;
        let s = &self.settings;
        let switch = switch_probability(dt, s.mean_sojourn_s);
        let pi = [[1.0 - switch, switch], [switch, 1.0 - switch]];
        let cbar = [
            pi[0][0] * self.mu[0] + pi[1][0] * self.mu[1],
            pi[0][1] * self.mu[0] + pi[1][1] * self.mu[1],
        ];
        let mut mixed = self.filters;
        for (j, mixed_j) in mixed.iter_mut().enumerate() {
            let w = |i: usize| {
                if cbar[j] > 0.0 {
                    pi[i][j] * self.mu[i] / cbar[j]
                } else {
                    0.5
                }
            };
            let x: State = (0..2).map(|i| self.filters[i].x * w(i)).sum();
            let p: Covariance = (0..2)
                .map(|i| {
                    let d = self.filters[i].x - x;
                    (self.filters[i].p + d * d.transpose()) * w(i)
                })
                .sum();
            *mixed_j = Filter { x, p };
        }
        // Each model's filter: predict, then update with its likelihood.
        let mut log_like = [0.0; 2];
        for (j, motion) in MODELS.into_iter().enumerate() {
            let f = &mixed[j];
            let jac = motion.jacobian(&f.x, dt);
            let x_pred = motion.predict(&f.x, dt);
            let mut p_pred = jac * f.p * jac.transpose()
                + motion.process_noise(dt, s.accel_psd, s.turn_rate_psd);
            if motion == Motion::ConstantVelocity {
                // The straight model says nothing of a turn rate: it keeps omega's prior
                // uncertainty (uncorrelated), so that mixing hands the turn model a turn rate
                // it can still learn, not the straight model's certainty that omega is zero.
                p_pred[(4, 4)] = s.initial_turn_rate_sigma_radps.powi(2);
            }
            let (x, p, ll) = self.measure(&x_pred, &p_pred, m);
            self.filters[j] = Filter { x, p };
            log_like[j] = ll;
        }
        let top = log_like[0].max(log_like[1]);
        let weights = [
            (log_like[0] - top).exp() * cbar[0],
            (log_like[1] - top).exp() * cbar[1],
        ];
        let total = weights[0] + weights[1];
        self.mu = if total > 0.0 && total.is_finite() {
            [weights[0] / total, weights[1] / total]
        } else {
            cbar
        };
        self.time_s = Some(m.time_s);
        Ok(self.estimate())
    }

    /// The combined estimate at the last measurement.
    pub fn estimate(&self) -> Estimate {
        combine(&self.filters, self.mu, self.time_s.unwrap_or(0.0))
    }

    /// The combined estimate predicted to `time_s` (at or after the last measurement): each
    /// model's filter predicted without a measurement, mixed by the current probabilities (over
    /// an actuation latency of a fraction of a second the chance of a switch, `dt / tau`, is
    /// left out).
    pub fn predicted(&self, time_s: f64) -> Estimate {
        let now = self.estimate();
        let dt = time_s - now.time_s;
        if self.time_s.is_none() || dt <= 0.0 {
            return now;
        }
        let s = &self.settings;
        let mut filters = self.filters;
        for (f, motion) in filters.iter_mut().zip(MODELS) {
            let jac = motion.jacobian(&f.x, dt);
            f.p = jac * f.p * jac.transpose()
                + motion.process_noise(dt, s.accel_psd, s.turn_rate_psd);
            f.x = motion.predict(&f.x, dt);
        }
        combine(&filters, self.mu, time_s)
    }

    fn start(&mut self, m: &Measurement) {
        let s = &self.settings;
        let mut x = State::zeros();
        let mut p = Covariance::zeros();
        x[0] = m.position_m.x;
        x[1] = m.position_m.y;
        p[(0, 0)] = s.position_sigma_m.powi(2);
        p[(1, 1)] = s.position_sigma_m.powi(2);
        let (v, var) = match m.velocity_mps {
            Some(v) => (v, s.velocity_sigma_mps.powi(2)),
            None => (Vector2::zeros(), s.initial_speed_sigma_mps.powi(2)),
        };
        x[2] = v.x;
        x[3] = v.y;
        p[(2, 2)] = var;
        p[(3, 3)] = var;
        let mut turn = p;
        turn[(4, 4)] = s.initial_turn_rate_sigma_radps.powi(2);
        self.filters = [Filter { x, p }, Filter { x, p: turn }];
        self.mu = s.initial_mode_probability;
        self.time_s = Some(m.time_s);
    }

    /// The Kalman update with `m` (position, and velocity where measured; Joseph form), and the
    /// log-likelihood of its innovation.
    fn measure(&self, x: &State, p: &Covariance, m: &Measurement) -> (State, Covariance, f64) {
        let s = &self.settings;
        let n = if m.velocity_mps.is_some() { 4 } else { 2 };
        let mut z = DVector::zeros(n);
        let mut r = DMatrix::zeros(n, n);
        z[0] = m.position_m.x;
        z[1] = m.position_m.y;
        r[(0, 0)] = s.position_sigma_m.powi(2);
        r[(1, 1)] = s.position_sigma_m.powi(2);
        if let Some(v) = m.velocity_mps {
            z[2] = v.x;
            z[3] = v.y;
            r[(2, 2)] = s.velocity_sigma_mps.powi(2);
            r[(3, 3)] = s.velocity_sigma_mps.powi(2);
        }
        // H picks the measured components: the first n of the state.
        let h = DMatrix::from_fn(n, 5, |i, j| if i == j { 1.0 } else { 0.0 });
        let xd = DVector::from_column_slice(x.as_slice());
        let pd = DMatrix::from_column_slice(5, 5, p.as_slice());
        let nu = &z - &h * &xd;
        let s_mat = &h * &pd * h.transpose() + &r;
        let Some(chol) = s_mat.clone().cholesky() else {
            return (*x, *p, f64::NEG_INFINITY);
        };
        let s_inv = chol.inverse();
        let k = &pd * h.transpose() * &s_inv;
        let x_new = &xd + &k * &nu;
        let i_kh = DMatrix::identity(5, 5) - &k * &h;
        let p_new = &i_kh * &pd * i_kh.transpose() + &k * &r * k.transpose();
        let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        let maha = (nu.transpose() * &s_inv * &nu)[(0, 0)];
        let ll = -0.5 * (maha + log_det + n as f64 * std::f64::consts::TAU.ln());
        let p_sym = (&p_new + p_new.transpose()) * 0.5;
        (
            State::from_column_slice(x_new.as_slice()),
            Covariance::from_column_slice(p_sym.as_slice()),
            ll,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix4, Vector4};

    /// Seeded normal deviates (`examples::Draws`), and draws of a state.
    struct Normal(crate::examples::Draws);

    impl Normal {
        fn sample(&mut self) -> f64 {
            self.0.normal()
        }
        /// A draw from N(0, cov) (cov positive semi-definite; zero rows stay zero).
        fn vector(&mut self, cov: &Covariance) -> State {
            let l = (cov + Covariance::identity() * 1e-300)
                .cholesky()
                .map(|c| c.l())
                .unwrap_or_else(Covariance::zeros);
            l * State::from_fn(|_, _| self.sample())
        }
    }

    /// Wilson-Hilferty: the chi-square quantile with `k` degrees of freedom at the standard
    /// normal quantile `z` (relative error below 1e-3 for k >= 100).
    fn chi_square(k: f64, z: f64) -> f64 {
        let c = 2.0 / (9.0 * k);
        k * (1.0 - c + z * c.sqrt()).powi(3)
    }

    /// Flies `runs` truths of `steps` measurements `dt` apart, the truth's motion switching to
    /// `turn` (with its own omega) at `turn_from`, and returns for each step the mean over the
    /// runs of the NEES of position and velocity (4 degrees of freedom), and the mean turn-model
    /// probability at the end.
    #[allow(clippy::too_many_arguments)]
    fn average_nees(
        settings: EstimatorSettings,
        truth_motion: impl Fn(usize) -> Motion,
        measure_velocity: bool,
        initial_turn_rate_radps: f64,
        runs: usize,
        steps: usize,
        dt: f64,
        seed: u64,
    ) -> (Vec<f64>, f64) {
        let s = settings;
        let mut rng = Normal(crate::examples::Draws(seed));
        let mut sums = vec![0.0; steps];
        let mut turn_probability = 0.0;
        for _ in 0..runs {
            // The truth's velocity drawn from the filter's own prior (a consistent filter
            // needs it): N(0, initial_speed_sigma^2) per axis; its turn rate is given.
            let mut truth = State::new(
                0.0,
                0.0,
                s.initial_speed_sigma_mps * rng.sample(),
                s.initial_speed_sigma_mps * rng.sample(),
                initial_turn_rate_radps,
            );
            let mut filter = CarrierEstimator::new(s);
            for (k, sum) in sums.iter_mut().enumerate() {
                if k > 0 {
                    let motion = truth_motion(k);
                    let w = truth[4];
                    truth = motion.predict(&truth, dt)
                        + rng.vector(&motion.process_noise(dt, s.accel_psd, s.turn_rate_psd));
                    // The straight model holds omega at zero; the truth keeps its turn rate
                    // for when it turns again.
                    if motion == Motion::ConstantVelocity {
                        truth[4] = w;
                    }
                }
                let noise = |rng: &mut Normal, sigma: f64| {
                    Vector2::new(sigma * rng.sample(), sigma * rng.sample())
                };
                let m = Measurement {
                    time_s: k as f64 * dt,
                    position_m: truth.xy() + noise(&mut rng, s.position_sigma_m),
                    velocity_mps: measure_velocity.then(|| {
                        Vector2::new(truth[2], truth[3]) + noise(&mut rng, s.velocity_sigma_mps)
                    }),
                };
                let est = filter.update(&m).unwrap();
                let e = Vector4::new(
                    truth[0] - est.state[0],
                    truth[1] - est.state[1],
                    truth[2] - est.state[2],
                    truth[3] - est.state[3],
                );
                let p: Matrix4<f64> = est.covariance.fixed_view::<4, 4>(0, 0).into();
                *sum += (e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)] / runs as f64;
                if k + 1 == steps {
                    turn_probability += est.mode_probability[1] / runs as f64;
                }
            }
        }
        (sums, turn_probability)
    }

    /// The share of steps whose mean NEES over `runs` lies in the two-sided 95% region of
    /// chi-square(4 runs) / runs.
    fn share_within_95(nees: &[f64], runs: usize) -> f64 {
        let k = 4.0 * runs as f64;
        let (lo, hi) = (
            chi_square(k, -1.959964) / runs as f64,
            chi_square(k, 1.959964) / runs as f64,
        );
        nees.iter().filter(|n| (lo..=hi).contains(*n)).count() as f64 / nees.len() as f64
    }

    fn only(motion: Motion) -> EstimatorSettings {
        EstimatorSettings {
            mean_sojourn_s: f64::INFINITY,
            initial_mode_probability: match motion {
                Motion::ConstantVelocity => [1.0, 0.0],
                Motion::ConstantTurn => [0.0, 1.0],
            },
            ..EstimatorSettings::default()
        }
    }

    // Consistency (Bar-Shalom, Li and Kirubarajan, 5.4): at each step the mean NEES over
    // independent runs of a consistent filter is chi-square(4 runs) / runs; about 95% of the
    // steps lie in its 95% region. The steps of one run are correlated, so the share wanders
    // more than a binomial's: the tests ask for 90%.

    /// One model's filter on 50 tracks of its own motion, 200 steps at 10 Hz.
    fn assert_consistent(motion: Motion, measure_velocity: bool, turn_rate_radps: f64, seed: u64) {
        let (nees, _) = average_nees(
            only(motion),
            |_| motion,
            measure_velocity,
            turn_rate_radps,
            50,
            200,
            0.1,
            seed,
        );
        let share = share_within_95(&nees, 50);
        assert!(share >= 0.9, "{motion:?}: {share}: {nees:?}");
    }

    #[test]
    fn the_constant_velocity_filter_is_consistent_on_straight_tracks() {
        assert_consistent(Motion::ConstantVelocity, false, 0.0, 1);
    }

    #[test]
    fn the_turn_filter_is_consistent_on_turning_tracks() {
        // 3 deg/s, velocities measured as well.
        assert_consistent(Motion::ConstantTurn, true, 3f64.to_radians(), 2);
    }

    #[test]
    fn the_mixture_follows_a_carrier_that_starts_to_turn() {
        // Straight for 10 s, then a 3 deg/s turn for 20 s, at 10 Hz; velocity not measured.
        let (nees, turning) = average_nees(
            EstimatorSettings::default(),
            |k| {
                if k < 100 {
                    Motion::ConstantVelocity
                } else {
                    Motion::ConstantTurn
                }
            },
            false,
            3f64.to_radians(),
            50,
            300,
            0.1,
            3,
        );
        // An IMM is consistent only in the large: conservative while straight (the turn model's
        // spread widens the mixture: mean NEES about 3.3 of 4 here), overconfident while it
        // has not yet seen a manoeuvre (the turn begins at step 100; a 3 deg/s turn departs
        // from the straight line by v omega t^2 / 2, a metre of noise after about 1 s at the
        // mean speed here, ~38 m/s), then consistent in the turn. Asserted: never overconfident outside
        // the 3 s after the turn begins (the mean NEES below the 95% region's upper end in
        // 90% of those steps), consistent in the last 10 s (two-sided, 90%), and the turn
        // model believed at the end.
        let k = 4.0 * 50.0;
        let hi = chi_square(k, 1.959964) / 50.0;
        let outside: Vec<f64> = nees
            .iter()
            .enumerate()
            .filter(|(i, _)| !(100..130).contains(i))
            .map(|(_, n)| *n)
            .collect();
        let not_over = outside.iter().filter(|n| **n <= hi).count() as f64 / outside.len() as f64;
        let late = share_within_95(&nees[200..], 50);
        let peak = nees[100..130].iter().cloned().fold(0.0, f64::max);
        println!(
            "IMM: not overconfident in {not_over:.3} of the steps outside the turn's first 3 s; \
             consistent in {late:.3} of the last 10 s; peak mean NEES {peak:.1} at the turn; \
             the turn model's probability at the end {turning:.3}"
        );
        assert!(not_over >= 0.9, "{not_over}: {nees:?}");
        assert!(late >= 0.9, "{late}: {nees:?}");
        assert!(turning > 0.9, "the turn model's probability {turning}");
    }

    #[test]
    fn a_long_gap_evens_the_modes_out() {
        // The two-state chain's transition: p(dt) = (1 - exp(-2 dt / tau)) / 2 solves
        // p' = (1 - 2p) / tau, p(0) = 0 (at rate 1/tau out of each mode). Checked against that
        // equation by the semigroup property p(2dt) = 2 p(dt) (1 - p(dt)), against its slope
        // 1/tau at zero, and its limit 1/2.
        let tau = 20.0;
        assert_eq!(switch_probability(0.0, tau), 0.0);
        // p = dt/tau - (dt/tau)^2 + ...
        let x = 1e-6 / tau;
        assert!((switch_probability(1e-6, tau) - x).abs() <= x * x);
        for dt in [0.1, 1.0, 20.0, 100.0] {
            let p = switch_probability(dt, tau);
            let p2 = switch_probability(2.0 * dt, tau);
            assert!((p2 - 2.0 * p * (1.0 - p)).abs() < 1e-15, "dt {dt}");
            assert!(p < 0.5);
        }
        assert!((switch_probability(1e4, tau) - 0.5).abs() < 1e-15);
        assert_eq!(switch_probability(1.0, f64::INFINITY), 0.0);
    }

    #[test]
    fn time_going_backwards_is_refused_and_bad_settings_are_named() {
        let mut f = CarrierEstimator::new(EstimatorSettings::default());
        let m = |t: f64| Measurement {
            time_s: t,
            position_m: Vector2::new(t, 0.0),
            velocity_mps: None,
        };
        f.update(&m(1.0)).unwrap();
        assert_eq!(
            f.update(&m(0.5)),
            Err(EstimatorError::TimeBackwards {
                time_s: 0.5,
                last_s: 1.0
            })
        );
        assert_eq!(
            f.update(&Measurement {
                position_m: Vector2::new(f64::NAN, 0.0),
                ..m(2.0)
            }),
            Err(EstimatorError::NotFinite)
        );
        assert_eq!(
            f.update(&Measurement {
                velocity_mps: Some(Vector2::new(0.0, f64::INFINITY)),
                ..m(2.0)
            }),
            Err(EstimatorError::NotFinite)
        );
        assert!(f
            .update(&m(2.0))
            .unwrap()
            .state
            .iter()
            .all(|x| x.is_finite()));
        let bad = EstimatorSettings {
            position_sigma_m: 0.0,
            mean_sojourn_s: f64::NAN,
            initial_mode_probability: [0.7, 0.7],
            ..EstimatorSettings::default()
        };
        let fields: Vec<String> = bad
            .validate("setup.estimator.")
            .unwrap_err()
            .violations
            .into_iter()
            .map(|v| v.field)
            .collect();
        assert_eq!(
            fields,
            [
                "setup.estimator.position_sigma_m",
                "setup.estimator.mean_sojourn_s",
                "setup.estimator.initial_mode_probability"
            ]
        );
        assert!(EstimatorSettings::default().validate("").is_ok());
    }
}
