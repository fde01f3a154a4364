//! What acceleration the inner loop realises from an acceleration command: the
//! designed closed loops of [`crate::inner`] as a discrete linear model, for outer
//! controllers whose observers must not read the inner loop's lag as a disturbance.
//!
//! An extended-state observer propagated with the *commanded* acceleration sees
//! the difference between command and realised acceleration (the inner loop's
//! lag) in its disturbance state; cancelling that estimate closes a loop through
//! the lag at about the observer's bandwidth, which is what limits the observer
//! on a slow vehicle (docs/robustness.md). Propagated with this model's output
//! instead, the observer sees only the real disturbance.
//!
//! Horizontal (world x, y): the roll/pitch closed loop of the design,
//! `G(s) = ω_n² p / ((s² + 2ζω_n s + ω_n²)(s + p))`, p = r/τ (a horizontal
//! acceleration is a tilt; the loop is the same for both axes, so the world axes
//! see the same `G` whatever the heading). Vertical: the collective thrust behind
//! the motor lag, `1/(τ s + 1)`. Each is discretised exactly (zero-order hold) at
//! the control step.

use crate::inner::{motor_lag_s, MOTOR_POLE_RATIO};
use crate::params::VehicleParams;
use nalgebra::{DMatrix, Matrix3, Vector3};
use skein_math::lti::{zoh_discretize, LtiError};

/// The inner loop's design, as the outer loop sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuationLag {
    pub attitude_natural_freq_radps: f64,
    pub attitude_damping_ratio: f64,
    /// Mean motor constant τ (spin-up and spin-down).
    pub motor_lag_s: f64,
}

impl ActuationLag {
    /// The design of [`crate::inner::InnerLoop`] for these nominal parameters.
    pub fn of_vehicle(v: &VehicleParams) -> Self {
        Self {
            attitude_natural_freq_radps: v.attitude_natural_freq_radps,
            attitude_damping_ratio: v.attitude_damping_ratio,
            motor_lag_s: motor_lag_s(v),
        }
    }
}

/// The discrete model: three states per horizontal axis, one for vertical.
#[derive(Debug, Clone, PartialEq)]
pub struct RealisedAccelModel {
    a_h: Matrix3<f64>,
    b_h: Vector3<f64>,
    c_h: Vector3<f64>,
    a_v: f64,
    b_v: f64,
    /// Horizontal states, columns x and y (controllable canonical form).
    x_h: [Vector3<f64>; 2],
    /// Realised vertical acceleration.
    x_v: f64,
}

impl RealisedAccelModel {
    /// The model at control step `dt_s`, at rest (zero acceleration realised).
    pub fn new(lag: &ActuationLag, dt_s: f64) -> Result<Self, LtiError> {
        let (wn, z, tau) = (
            lag.attitude_natural_freq_radps,
            lag.attitude_damping_ratio,
            lag.motor_lag_s,
        );
        if !(wn > 0.0 && z > 0.0 && tau > 0.0 && dt_s > 0.0)
            || !(wn.is_finite() && z.is_finite() && tau.is_finite() && dt_s.is_finite())
        {
            return Err(LtiError::Shape(format!(
                "actuation model needs positive finite ω_n, ζ, τ and dt (got {wn}, {z}, {tau}, {dt_s})"
            )));
        }
        let p = MOTOR_POLE_RATIO / tau;
        // s³ + a2 s² + a1 s + a0, numerator a0 (unit gain at DC).
        let (a2, a1, a0) = (2.0 * z * wn + p, wn * wn + 2.0 * z * wn * p, wn * wn * p);
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -a0, -a1, -a2]);
        let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
        let (ad, bd) = zoh_discretize(&a, &b, dt_s)?;
        let a_v = (-dt_s / tau).exp();
        Ok(Self {
            a_h: Matrix3::from_iterator(ad.iter().copied()),
            b_h: Vector3::new(bd[0], bd[1], bd[2]),
            c_h: Vector3::new(a0, 0.0, 0.0),
            a_v,
            b_v: 1.0 - a_v,
            x_h: [Vector3::zeros(); 2],
            x_v: 0.0,
        })
    }

    /// The acceleration realised now (before this step's command acts).
    pub fn realised_mps2(&self) -> Vector3<f64> {
        Vector3::new(
            self.c_h.dot(&self.x_h[0]),
            self.c_h.dot(&self.x_h[1]),
            self.x_v,
        )
    }

    /// Holds `accel_cmd_mps2` over one step and returns the mean of the realised
    /// acceleration at the start and end of the step (what a double integrator
    /// propagated with one held value should use).
    pub fn step(&mut self, accel_cmd_mps2: &Vector3<f64>) -> Vector3<f64> {
        let before = self.realised_mps2();
        for (axis, x) in self.x_h.iter_mut().enumerate() {
            *x = self.a_h * *x + self.b_h * accel_cmd_mps2[axis];
        }
        self.x_v = self.a_v * self.x_v + self.b_v * accel_cmd_mps2.z;
        0.5 * (before + self.realised_mps2())
    }

    /// Sets the model to a steady state realising `accel_mps2` (a start in flight).
    pub fn reset_to(&mut self, accel_mps2: &Vector3<f64>) {
        let a0 = self.c_h.x;
        for (axis, x) in self.x_h.iter_mut().enumerate() {
            *x = Vector3::new(accel_mps2[axis] / a0, 0.0, 0.0);
        }
        self.x_v = accel_mps2.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;

    fn model(preset: Preset, dt: f64) -> RealisedAccelModel {
        RealisedAccelModel::new(&ActuationLag::of_vehicle(&preset.params()), dt).unwrap()
    }

    #[test]
    fn a_held_command_is_realised_in_full() {
        for preset in Preset::ALL {
            let mut m = model(preset, 1e-3);
            let cmd = Vector3::new(1.0, -2.0, 0.5);
            for _ in 0..5000 {
                m.step(&cmd);
            }
            assert!((m.realised_mps2() - cmd).norm() < 1e-9, "{preset:?}");
        }
    }

    #[test]
    fn the_step_response_matches_the_continuous_third_order_loop() {
        // Independent reference: the same G(s) integrated with small Euler steps
        // from its pole form (two cascaded sections), not from the canonical form.
        let v = Preset::M300.params();
        let lag = ActuationLag::of_vehicle(&v);
        let (wn, z, p) = (
            lag.attitude_natural_freq_radps,
            lag.attitude_damping_ratio,
            MOTOR_POLE_RATIO / lag.motor_lag_s,
        );
        let mut m = model(Preset::M300, 1e-3);
        let (mut y1, mut y, mut yd) = (0.0_f64, 0.0_f64, 0.0_f64);
        let h = 1e-6;
        for k in 1..=1000 {
            m.step(&Vector3::new(1.0, 0.0, 0.0));
            for _ in 0..1000 {
                // first order p/(s+p) then ω²/(s²+2ζωs+ω²)
                y1 += h * p * (1.0 - y1);
                let ydd = wn * wn * (y1 - y) - 2.0 * z * wn * yd;
                y += h * yd;
                yd += h * ydd;
            }
            if k % 100 == 0 {
                let got = m.realised_mps2().x;
                assert!((got - y).abs() < 2e-4, "t = {} ms: {got} vs {y}", k);
            }
        }
    }

    #[test]
    fn the_vertical_channel_is_the_motor_lag() {
        let v = Preset::Iris.params();
        let mut m = model(Preset::Iris, 1e-3);
        let tau = motor_lag_s(&v);
        let steps = (tau / 1e-3).round() as usize;
        for _ in 0..steps {
            m.step(&Vector3::new(0.0, 0.0, 1.0));
        }
        assert!((m.realised_mps2().z - (1.0 - (-1.0_f64).exp())).abs() < 1e-2);
    }

    #[test]
    fn nonsense_parameters_are_an_error() {
        let mut lag = ActuationLag::of_vehicle(&Preset::Iris.params());
        lag.motor_lag_s = f64::NAN;
        assert!(RealisedAccelModel::new(&lag, 1e-3).is_err());
        lag.motor_lag_s = 0.02;
        assert!(RealisedAccelModel::new(&lag, 0.0).is_err());
    }
}
