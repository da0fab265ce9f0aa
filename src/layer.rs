//! The initial boundary layer of the SPT (notes section 4).
//!
//! With `D = wrap(theta - theta*)`, `H = 0` gives `beta c^2 = E v_u (1 - cos D)`, so the layer
//! law is `c = -K sin(D/2)`, `K = sqrt(2 E v_u / beta)`, and in closed form
//! `tan(D/4) = tan(D0/4) exp(-omega t)` with the layer rate `omega = v_u K / (2 R_c)`.
//! With the hard bound and `K |sin(D0/2)| > 1` the open loop first flies a saturated arc
//! `c = -sign(D0)` down to `|D| = D_s = 2 asin(1/K)`, then restarts the closed form from there.

/// The layer gain `K`; infinite for `beta = 0` (the minimum-time limit).
pub fn layer_gain(costate_scale_spm: f64, uav_speed_mps: f64, control_weight: f64) -> f64 {
    (2.0 * costate_scale_spm * uav_speed_mps / control_weight).sqrt()
}

/// `beta * K`, finite in the limit `beta -> 0` where it goes to zero.
fn weight_times_gain(costate_scale_spm: f64, uav_speed_mps: f64, control_weight: f64) -> f64 {
    (2.0 * costate_scale_spm * uav_speed_mps * control_weight).sqrt()
}

/// The feedback law `c = -K sin(D/2)`, saturated under the hard bound. An infinite gain (beta = 0,
/// or the tangent case where `E` is infinite) turns at the full rate: `|c| = 1` until aligned.
pub fn layer_control(gain: f64, heading_error_rad: f64, hard_bound: bool) -> f64 {
    if !gain.is_finite() {
        return if heading_error_rad == 0.0 {
            0.0
        } else {
            -heading_error_rad.signum()
        };
    }
    let c = -gain * (0.5 * heading_error_rad).sin();
    if hard_bound {
        c.clamp(-1.0, 1.0)
    } else {
        c
    }
}

/// The open-loop boundary layer from an initial heading error, with its costs in closed form.
/// `heading_error0_rad` may be unwrapped (|D0| up to 2 pi) to describe the long turn.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct OpenLoopLayer {
    pub heading_error0_rad: f64,
    pub gain: f64,
    /// `v_u / R_c`, turn rate at unit control.
    pub turn_rate_gain_radps: f64,
    /// `omega = v_u K / (2 R_c)`.
    pub layer_rate_radps: f64,
    /// Duration of the saturated arc (0 when the hard bound is not reached).
    pub saturated_s: f64,
    /// `|D|` where the saturated arc ends and the closed form starts (`|D0|` without an arc).
    pub exit_error_rad: f64,
    /// Extra time over the collision course, `integral E v_u (1 - cos D) dt`, first order.
    pub extra_time_s: f64,
    /// `beta * integral c^2 dt` of the layer.
    pub control_cost: f64,
}

impl OpenLoopLayer {
    pub fn new(
        heading_error0_rad: f64,
        costate_scale_spm: f64,
        uav_speed_mps: f64,
        turn_radius_m: f64,
        control_weight: f64,
        hard_bound: bool,
    ) -> Self {
        let (e, vu, rc, beta) = (
            costate_scale_spm,
            uav_speed_mps,
            turn_radius_m,
            control_weight,
        );
        let gain = layer_gain(e, vu, beta);
        let bk = weight_times_gain(e, vu, beta);
        let rate_gain = vu / rc;
        let d0 = heading_error0_rad.abs();
        let hard_active = hard_bound && gain * (0.5 * d0).sin() > 1.0;
        let (saturated_s, exit, arc_time, arc_cost) = if hard_active {
            let ds = if gain.is_finite() {
                2.0 * (1.0 / gain).asin()
            } else {
                0.0
            };
            let ts = (d0 - ds) / rate_gain;
            // integral E v_u (1 - cos D) dt over the arc, with dt = dD / rate_gain.
            let extra = e * rc * ((d0 - ds) - (d0.sin() - ds.sin()));
            (ts, ds, extra, beta * ts)
        } else {
            (0.0, d0, 0.0, 0.0)
        };
        // Closed-form layer integrals: both equal 2 beta K R_c (1 - cos(D/2)) / v_u.
        let layer = if vu > 0.0 {
            2.0 * bk * rc * (1.0 - (0.5 * exit).cos()) / vu
        } else {
            0.0
        };
        Self {
            heading_error0_rad,
            gain,
            turn_rate_gain_radps: rate_gain,
            layer_rate_radps: 0.5 * rate_gain * gain,
            saturated_s,
            exit_error_rad: exit,
            extra_time_s: arc_time + layer,
            control_cost: arc_cost + layer,
        }
    }

    pub fn hard_bound_active(&self) -> bool {
        self.saturated_s > 0.0
    }

    fn sign(&self) -> f64 {
        self.heading_error0_rad.signum()
    }

    /// Heading error `D(t)` of the open loop.
    pub fn heading_error_at(&self, t_s: f64) -> f64 {
        let s = self.sign();
        if t_s < self.saturated_s {
            return self.heading_error0_rad - s * self.turn_rate_gain_radps * t_s;
        }
        let tau = t_s - self.saturated_s;
        if !self.layer_rate_radps.is_finite() {
            return 0.0;
        }
        s * 4.0 * ((0.25 * self.exit_error_rad).tan() * (-self.layer_rate_radps * tau).exp()).atan()
    }

    /// Control `c(t)` of the open loop.
    pub fn control_at(&self, t_s: f64) -> f64 {
        if t_s < self.saturated_s {
            return -self.sign();
        }
        if !self.gain.is_finite() {
            return 0.0;
        }
        -self.gain * (0.5 * self.heading_error_at(t_s)).sin()
    }

    /// Time for `|D|` to fall to `fraction` of `|D0|`: the reported turn duration.
    pub fn time_to_fraction(&self, fraction: f64) -> f64 {
        let d_end = fraction * self.heading_error0_rad.abs();
        if d_end == 0.0 {
            return 0.0;
        }
        if self.exit_error_rad <= d_end {
            // Reached on the saturated arc (always so for beta = 0).
            return (self.heading_error0_rad.abs() - d_end) / self.turn_rate_gain_radps;
        }
        self.saturated_s
            + ((0.25 * self.exit_error_rad).tan() / (0.25 * d_end).tan()).ln()
                / self.layer_rate_radps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_solves_the_layer_ode() {
        let l = OpenLoopLayer::new(2.5, 0.03, 80.0, 2.0, 1.0, false);
        // dD/dt = (v_u / R_c) c, checked by central differences.
        for &t in &[0.0, 0.01, 0.05, 0.2] {
            let h = 1e-6;
            let t = t + h;
            let dd = (l.heading_error_at(t + h) - l.heading_error_at(t - h)) / (2.0 * h);
            assert!((dd - l.turn_rate_gain_radps * l.control_at(t)).abs() < 1e-5);
        }
        assert_eq!(l.heading_error_at(0.0), 2.5);
    }

    #[test]
    fn saturated_arc_then_layer_is_continuous() {
        let l = OpenLoopLayer::new(-2.0, 0.05, 80.0, 2.0, 0.1, true);
        assert!(l.hard_bound_active());
        assert!((l.gain * (0.5 * l.exit_error_rad).sin() - 1.0).abs() < 1e-12);
        let ts = l.saturated_s;
        assert!((l.heading_error_at(ts - 1e-12) - l.heading_error_at(ts + 1e-12)).abs() < 1e-9);
        assert!((l.control_at(ts + 1e-12) - 1.0).abs() < 1e-9);
        assert_eq!(l.control_at(0.0), 1.0);
        for i in 0..100 {
            assert!(l.control_at(i as f64 * 0.01).abs() <= 1.0 + 1e-12);
        }
    }

    #[test]
    fn zero_weight_is_bang_then_straight() {
        let l = OpenLoopLayer::new(1.0, 0.05, 80.0, 2.0, 0.0, true);
        assert!((l.saturated_s - 1.0 / 40.0).abs() < 1e-15);
        assert_eq!(l.control_at(0.03), 0.0);
        assert_eq!(l.heading_error_at(0.03), 0.0);
        // The arc's extra time: E R_c (D0 - sin D0); no control cost.
        assert!((l.extra_time_s - 0.05 * 2.0 * (1.0 - 1f64.sin())).abs() < 1e-15);
        assert_eq!(l.control_cost, 0.0);
    }

    #[test]
    fn layer_control_saturates_and_handles_infinite_gain() {
        assert_eq!(layer_control(10.0, 2.0, true), -1.0);
        assert!(layer_control(10.0, 2.0, false) < -1.0);
        assert_eq!(layer_control(f64::INFINITY, 0.0, true), 0.0);
        assert_eq!(layer_control(f64::INFINITY, -0.1, true), 1.0);
    }
}
