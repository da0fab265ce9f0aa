//! The point-mass model of eqs 1-7 in the vertical plane (x along track, y up) and the
//! inner-loop autopilot that turns a commanded turn rate into thrust and angle of attack while
//! holding speed.
//!
//! Eqs 5 and 7 of the paper print the same expression twice; 5 is the normal acceleration the
//! vehicle generates, `a_n = (T sin a + L) / M - g cos theta`, and 7 is meant as the one the
//! guidance requires, `a_r = v dtheta/dt`; the autopilot makes them equal.

use super::integrators::rk4_step;
use nalgebra::Vector4;

pub const GRAVITY_MPS2: f64 = 9.80665;

/// Vehicle parameters. Defaults: a DJI Mavic Pro-class quadrotor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Vehicle {
    /// 0.734 kg: DJI's published take-off weight of the Mavic Pro.
    pub mass_kg: f64,
    /// 2 x weight (about 14.4 N): assumption, a thrust-to-weight ratio of 2 typical of camera
    /// quadrotors of this size; DJI publishes no thrust figure.
    pub max_thrust_n: f64,
    /// 0.03 m^2: assumption, the frontal area of a 0.2 m x 0.15 m body with folded arms.
    pub reference_area_m2: f64,
    /// 0.5 per rad: assumption, weak body lift of a quadrotor fuselage.
    pub lift_slope_per_rad: f64,
    /// 1.0: assumption, a bluff body's drag coefficient.
    pub zero_lift_drag: f64,
    /// 0.05: assumption, drag due to lift.
    pub induced_drag_factor: f64,
    /// 1.75 rad (about 100 degrees): assumption; a quadrotor tilts its thrust far from its
    /// velocity, so the "angle of attack" of eq 3 is the thrust's angle to the velocity.
    pub max_angle_of_attack_rad: f64,
    /// 1.225 kg/m^3: ISA sea-level air density.
    pub air_density_kgpm3: f64,
    /// 1 1/s: speed-hold gain of the autopilot (assumption).
    pub speed_gain_per_s: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Self {
            mass_kg: 0.734,
            max_thrust_n: 2.0 * 0.734 * GRAVITY_MPS2,
            reference_area_m2: 0.03,
            lift_slope_per_rad: 0.5,
            zero_lift_drag: 1.0,
            induced_drag_factor: 0.05,
            max_angle_of_attack_rad: 1.75,
            air_density_kgpm3: 1.225,
            speed_gain_per_s: 1.0,
        }
    }
}

/// `[x, y, theta, v]`: position, flight-path angle and speed (eqs 1-4).
pub type PointMassState = Vector4<f64>;

/// The speed in a point-mass state (its fourth component), m/s.
pub fn speed_mps(s: &PointMassState) -> f64 {
    s.w
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Actuation {
    pub thrust_n: f64,
    pub angle_of_attack_rad: f64,
    /// The autopilot hit a limit and the vehicle cannot follow the command exactly.
    pub thrust_limited: bool,
    pub angle_limited: bool,
}

impl Vehicle {
    fn dynamic_pressure_area(&self, v: f64) -> f64 {
        0.5 * self.air_density_kgpm3 * self.reference_area_m2 * v * v
    }

    /// Lift and drag at angle of attack `a` (eq 6 and a parabolic drag polar).
    pub fn aero(&self, v: f64, a: f64) -> (f64, f64) {
        let q = self.dynamic_pressure_area(v);
        let cl = self.lift_slope_per_rad * a;
        (
            q * cl,
            q * (self.zero_lift_drag + self.induced_drag_factor * cl * cl),
        )
    }

    /// Eqs 1-4 with thrust `t` and angle of attack `a`.
    pub fn derivative(&self, s: &PointMassState, act: &Actuation) -> PointMassState {
        let (theta, v) = (s.z, speed_mps(s).max(1e-6));
        let (lift, drag) = self.aero(v, act.angle_of_attack_rad);
        let (sa, ca) = act.angle_of_attack_rad.sin_cos();
        Vector4::new(
            v * theta.cos(),
            v * theta.sin(),
            (act.thrust_n * sa + lift) / (self.mass_kg * v) - GRAVITY_MPS2 * theta.cos() / v,
            (act.thrust_n * ca - drag) / self.mass_kg - GRAVITY_MPS2 * theta.sin(),
        )
    }

    /// Normal acceleration the vehicle generates (eq 5).
    pub fn normal_accel_mps2(&self, s: &PointMassState, act: &Actuation) -> f64 {
        let (lift, _) = self.aero(speed_mps(s), act.angle_of_attack_rad);
        (act.thrust_n * act.angle_of_attack_rad.sin() + lift) / self.mass_kg
            - GRAVITY_MPS2 * s.z.cos()
    }

    /// The inner loop: thrust and angle of attack for a turn rate while holding `speed_ref_mps`.
    /// The force needed along and across the velocity fixes thrust and its angle; lift and drag
    /// depend on the angle, so a few fixed-point passes settle it (the body's lift is weak).
    pub fn autopilot(
        &self,
        s: &PointMassState,
        turn_rate_radps: f64,
        speed_ref_mps: f64,
    ) -> Actuation {
        let (theta, v) = (s.z, speed_mps(s));
        let m = self.mass_kg;
        let normal = m * (v * turn_rate_radps + GRAVITY_MPS2 * theta.cos());
        let along = m * (GRAVITY_MPS2 * theta.sin() + self.speed_gain_per_s * (speed_ref_mps - v));
        let mut a = 0.0;
        let mut t = 0.0;
        for _ in 0..60 {
            let (lift, drag) = self.aero(v, a);
            let (ft, fn_) = (along + drag, normal - lift);
            t = ft.hypot(fn_);
            let next = fn_.atan2(ft);
            let done = (next - a).abs() < 1e-14;
            a = next;
            if done {
                break;
            }
        }
        let angle_limited = a.abs() > self.max_angle_of_attack_rad;
        let thrust_limited = t > self.max_thrust_n;
        Actuation {
            thrust_n: t.min(self.max_thrust_n),
            angle_of_attack_rad: a
                .clamp(-self.max_angle_of_attack_rad, self.max_angle_of_attack_rad),
            thrust_limited,
            angle_limited,
        }
    }

    /// One RK4 step with the actuation held.
    pub fn step(&self, s: &PointMassState, act: &Actuation, h: f64) -> PointMassState {
        rk4_step(&|_t, y: &PointMassState| self.derivative(y, act), 0.0, s, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn autopilot_holds_level_flight_and_follows_a_turn() {
        let v = Vehicle::default();
        let s = Vector4::new(0.0, 0.0, 0.0, 15.0);
        let act = v.autopilot(&s, 0.0, 15.0);
        let d = v.derivative(&s, &act);
        assert!(d.z.abs() < 1e-9 && d.w.abs() < 1e-9, "{d:?}");
        assert!(!act.thrust_limited && !act.angle_limited);
        let act = v.autopilot(&s, 0.3, 15.0);
        let d = v.derivative(&s, &act);
        assert!((d.z - 0.3).abs() < 1e-9);
        assert!((v.normal_accel_mps2(&s, &act) - 15.0 * 0.3).abs() < 1e-9);
    }

    #[test]
    fn autopilot_reports_what_it_cannot_do() {
        let v = Vehicle::default();
        let s = Vector4::new(0.0, 0.0, 0.0, 15.0);
        let act = v.autopilot(&s, 3.0, 15.0); // 45 m/s^2 of normal acceleration
        assert!(act.thrust_limited);
        assert!(v.derivative(&s, &act).z < 3.0);
    }
}
