//! A per-axis extended-state observer (position, velocity, lumped acceleration
//! disturbance) run at the controller rate from position measurements and the
//! commanded acceleration. Its exact discrete model is the double integrator with
//! zero-order hold; the disturbance state absorbs wind, drag and model errors so the
//! velocity estimate stays unbiased.

use nalgebra::{DMatrix, Matrix3, Vector3};
use skein_math::lti::{observer_gain_ackermann, LtiError};

/// Position, velocity and disturbance estimate of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TranslationalEstimate {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub disturbance_mps2: Vector3<f64>,
}

/// Discrete extended-state observer, identical on the three world axes.
#[derive(Debug, Clone)]
pub struct ExtendedStateObserver {
    a: Matrix3<f64>,
    b: Vector3<f64>,
    /// Current-estimator gain (correction applied with the newest measurement).
    gain: Vector3<f64>,
    /// Predicted state per axis: rows p, v, d; columns x, y, z.
    predicted: Matrix3<f64>,
    estimate: TranslationalEstimate,
}

impl ExtendedStateObserver {
    /// `bandwidth_radps` places the three observer poles at `e^{−ω dt}`.
    pub fn new(
        dt_s: f64,
        bandwidth_radps: f64,
        initial_position_m: Vector3<f64>,
    ) -> Result<Self, LtiError> {
        let dt = dt_s;
        let a = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        let b = Vector3::new(0.5 * dt * dt, dt, 0.0);
        let z = (-bandwidth_radps * dt).exp();
        let ad = DMatrix::from_iterator(3, 3, a.iter().copied());
        let c = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        let predictor_gain = observer_gain_ackermann(&ad, &c, &[z, z, z])?;
        // Predictor gain L_p = A L_c for the current-estimator form.
        let a_inv = a
            .try_inverse()
            .ok_or(LtiError::Singular("observer model"))?;
        let gain = a_inv * Vector3::new(predictor_gain[0], predictor_gain[1], predictor_gain[2]);
        let mut predicted = Matrix3::zeros();
        predicted.set_row(0, &initial_position_m.transpose());
        Ok(Self {
            a,
            b,
            gain,
            predicted,
            estimate: TranslationalEstimate {
                position_m: initial_position_m,
                ..Default::default()
            },
        })
    }

    /// Corrects with the newest measured position and returns the estimate.
    pub fn correct(&mut self, measured_position_m: &Vector3<f64>) -> TranslationalEstimate {
        let innovation = measured_position_m.transpose() - self.predicted.row(0);
        let corrected = self.predicted + self.gain * innovation;
        self.estimate = TranslationalEstimate {
            position_m: corrected.row(0).transpose(),
            velocity_mps: corrected.row(1).transpose(),
            disturbance_mps2: corrected.row(2).transpose(),
        };
        self.predicted = corrected;
        self.estimate
    }

    /// Propagates over one step with the acceleration command that will be held.
    pub fn predict(&mut self, accel_cmd_mps2: &Vector3<f64>) {
        self.predicted = self.a * self.predicted + self.b * accel_cmd_mps2.transpose();
    }

    pub fn estimate(&self) -> &TranslationalEstimate {
        &self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_to_true_velocity_under_a_constant_disturbance() {
        let dt = 0.01;
        let mut obs = ExtendedStateObserver::new(dt, 8.0, Vector3::zeros()).unwrap();
        let (mut p, mut v) = (Vector3::zeros(), Vector3::new(1.0, 0.0, -0.5));
        let d = Vector3::new(0.3, -0.2, 1.0);
        let u = Vector3::new(0.5, 0.1, 0.0);
        for _ in 0..500 {
            obs.correct(&p);
            obs.predict(&u);
            let a = u + d;
            p += v * dt + a * (0.5 * dt * dt);
            v += a * dt;
        }
        let e = obs.correct(&p);
        assert!(
            (e.velocity_mps - v).norm() < 1e-6,
            "{} vs {v}",
            e.velocity_mps
        );
        assert!((e.disturbance_mps2 - d).norm() < 1e-6);
    }
}
