//! A per-axis extended-state observer (position, velocity, lumped acceleration
//! disturbance) run at the controller rate from position measurements and the
//! commanded acceleration. Its exact discrete model is the double integrator with
//! zero-order hold; the disturbance state absorbs wind, drag and model errors so the
//! velocity estimate stays unbiased.

use nalgebra::{DMatrix, Matrix3, Vector3};
use skein_math::lti::{observer_gain_from_poly, poly_from_roots, LtiError};
use std::collections::VecDeque;

/// Where the observer's continuous-time poles go; each is mapped to `e^{s dt}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObserverPoles {
    /// Three poles at −ω (position, velocity and disturbance).
    Triple { omega_radps: f64 },
    /// The poles of Eq 12's `H = [2ζω I; ω² I]`: `s² + 2ζω s + ω²`; with a
    /// disturbance state, one more pole at `−disturbance_omega_radps`.
    SecondOrder {
        omega_radps: f64,
        damping: f64,
        disturbance_omega_radps: Option<f64>,
    },
}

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
    innovation: Vector3<f64>,
    /// Measurements arrive this many steps after they were taken.
    delay_steps: usize,
    /// The predicted position change of each of the last `delay_steps` steps, and
    /// their sum: the estimate of where the vehicle was when the measurement was
    /// taken is the current one minus it.
    motion: VecDeque<Vector3<f64>>,
    motion_sum: Vector3<f64>,
}

impl ExtendedStateObserver {
    /// `bandwidth_radps` places the three observer poles at `e^{−ω dt}`.
    pub fn new(
        dt_s: f64,
        bandwidth_radps: f64,
        initial_position_m: Vector3<f64>,
    ) -> Result<Self, LtiError> {
        Self::with_poles(
            dt_s,
            ObserverPoles::Triple {
                omega_radps: bandwidth_radps,
            },
            initial_position_m,
        )
    }

    /// An observer with the given poles, in exact discrete form at `dt_s`.
    pub fn with_poles(
        dt_s: f64,
        poles: ObserverPoles,
        initial_position_m: Vector3<f64>,
    ) -> Result<Self, LtiError> {
        let dt = dt_s;
        let a = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        let b = Vector3::new(0.5 * dt * dt, dt, 0.0);
        let to_z = |s: f64| (s * dt).exp();
        let second_order_roots = |w: f64, zeta: f64| -> (Vec<f64>, Vec<(f64, f64)>) {
            if zeta < 1.0 {
                let (sigma, wd) = (-zeta * w, w * (1.0 - zeta * zeta).sqrt());
                let r = to_z(sigma);
                (vec![], vec![(r * (wd * dt).cos(), r * (wd * dt).sin())])
            } else {
                let root = w * (zeta * zeta - 1.0).sqrt();
                (vec![to_z(-zeta * w + root), to_z(-zeta * w - root)], vec![])
            }
        };
        let c3 = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        let a3 = DMatrix::from_iterator(3, 3, a.iter().copied());
        let predictor_gain: Vector3<f64> = match poles {
            ObserverPoles::Triple { omega_radps } => {
                let z = to_z(-omega_radps);
                let l = observer_gain_from_poly(&a3, &c3, &poly_from_roots(&[z, z, z], &[]))?;
                Vector3::new(l[0], l[1], l[2])
            }
            ObserverPoles::SecondOrder {
                omega_radps,
                damping,
                disturbance_omega_radps: Some(wd),
            } => {
                let (mut real, pairs) = second_order_roots(omega_radps, damping);
                real.push(to_z(-wd));
                let l = observer_gain_from_poly(&a3, &c3, &poly_from_roots(&real, &pairs))?;
                Vector3::new(l[0], l[1], l[2])
            }
            ObserverPoles::SecondOrder {
                omega_radps,
                damping,
                disturbance_omega_radps: None,
            } => {
                // No disturbance state: a 2-state observer, the third state stays 0.
                let a2 = DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
                let c2 = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
                let (real, pairs) = second_order_roots(omega_radps, damping);
                let l = observer_gain_from_poly(&a2, &c2, &poly_from_roots(&real, &pairs))?;
                Vector3::new(l[0], l[1], 0.0)
            }
        };
        // Predictor gain L_p = A L_c for the current-estimator form.
        let a_inv = a
            .try_inverse()
            .ok_or(LtiError::Singular("observer model"))?;
        let gain = a_inv * predictor_gain;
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
            innovation: Vector3::zeros(),
            delay_steps: 0,
            motion: VecDeque::new(),
            motion_sum: Vector3::zeros(),
        })
    }

    /// The same observer for measurements that arrive `steps` control steps after
    /// they were taken (a known sensor latency, as PX4's EKF2_*_DELAY): each is
    /// compared with the estimate of the position at the time it was taken (the
    /// current estimate rewound by the predicted motion since), and the correction
    /// is applied to the current state.
    pub fn with_measurement_delay(mut self, steps: usize) -> Self {
        self.delay_steps = steps;
        self.motion = VecDeque::with_capacity(steps + 1);
        self
    }

    /// Corrects with the newest measured position and returns the estimate.
    pub fn correct(&mut self, measured_position_m: &Vector3<f64>) -> TranslationalEstimate {
        let then = self.predicted.row(0) - self.motion_sum.transpose();
        let innovation = measured_position_m.transpose() - then;
        self.innovation = innovation.transpose();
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
        let before = self.predicted.row(0).transpose();
        self.predicted = self.a * self.predicted + self.b * accel_cmd_mps2.transpose();
        if self.delay_steps > 0 {
            let step = self.predicted.row(0).transpose() - before;
            self.motion.push_back(step);
            self.motion_sum += step;
            if self.motion.len() > self.delay_steps {
                if let Some(old) = self.motion.pop_front() {
                    self.motion_sum -= old;
                }
            }
        }
    }

    /// Ỹ = Y − C X̂ before the last correction (the paper's Eq 15 output error).
    pub fn innovation(&self) -> Vector3<f64> {
        self.innovation
    }

    pub fn estimate(&self) -> &TranslationalEstimate {
        &self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn closed_loop_eigenvalues(obs: &ExtendedStateObserver) -> Vec<nalgebra::Complex<f64>> {
        // Current estimator error dynamics: (I − L_c C) A.
        let c = nalgebra::RowVector3::new(1.0, 0.0, 0.0);
        let m = (Matrix3::identity() - obs.gain * c) * obs.a;
        m.complex_eigenvalues().iter().copied().collect()
    }

    #[test]
    fn eq12_poles_are_the_exact_images_of_the_continuous_ones() {
        let dt = 0.01;
        let (w, z) = (4.0, std::f64::consts::FRAC_1_SQRT_2);
        let obs = ExtendedStateObserver::with_poles(
            dt,
            ObserverPoles::SecondOrder {
                omega_radps: w,
                damping: z,
                disturbance_omega_radps: None,
            },
            Vector3::zeros(),
        )
        .unwrap();
        let eig = closed_loop_eigenvalues(&obs);
        let r = (-z * w * dt).exp();
        let wd = w * (1.0 - z * z).sqrt() * dt;
        let complex: Vec<_> = eig.iter().filter(|e| e.im.abs() > 1e-12).collect();
        assert_eq!(complex.len(), 2);
        for e in complex {
            assert!(
                (e.norm() - r).abs() < 1e-9 && (e.im.abs() - r * wd.sin()).abs() < 1e-9,
                "{e}"
            );
        }
    }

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

    #[test]
    fn a_known_measurement_delay_leaves_no_lag_at_constant_velocity() {
        // A vehicle at 8 m/s measured 20 ms late: without compensation the estimate
        // trails by v·τ = 0.16 m; with it, it converges to the true position.
        let dt = 1e-3;
        let delay = 20;
        let run = |steps: usize| {
            let mut obs = ExtendedStateObserver::new(dt, 4.0, Vector3::zeros())
                .unwrap()
                .with_measurement_delay(steps);
            let mut history = std::collections::VecDeque::new();
            let mut est = TranslationalEstimate::default();
            for k in 0..20_000 {
                let truth = Vector3::new(8.0 * k as f64 * dt, 0.0, 0.0);
                history.push_back(truth);
                let measured = if history.len() > delay {
                    history.pop_front().unwrap()
                } else {
                    history[0]
                };
                est = obs.correct(&measured);
                obs.predict(&Vector3::zeros());
                if k == 19_999 {
                    return (est.position_m - truth).norm();
                }
            }
            (est.position_m).norm()
        };
        assert!((run(0) - 0.16).abs() < 2e-3, "uncompensated {}", run(0));
        assert!(run(delay) < 1e-6, "compensated {}", run(delay));
    }
}
