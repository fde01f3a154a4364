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
use nalgebra::{DMatrix, Matrix3, Matrix5, Vector3, Vector5, Vector6};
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
        check_step(dt_s)?;
        let (a, b, a0) = horizontal_loop(lag)?;
        let (ad, bd) = zoh_discretize(&a, &b, dt_s)?;
        let a_v = (-dt_s / lag.motor_lag_s).exp();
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

    /// What is left of the response to past commands once `accel_cmd_mps2` is held
    /// from now on: the state minus its steady state for that command. It decays to
    /// zero; [`TransientPropagator`] says what it does to position and velocity.
    pub fn transient(&self, accel_cmd_mps2: &Vector3<f64>) -> LagTransient {
        let a0 = self.c_h.x;
        let mut horizontal = self.x_h;
        for (axis, x) in horizontal.iter_mut().enumerate() {
            x.x -= accel_cmd_mps2[axis] / a0;
        }
        LagTransient {
            horizontal,
            vertical: self.x_v - accel_cmd_mps2.z,
        }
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

fn check_step(dt_s: f64) -> Result<(), LtiError> {
    if dt_s > 0.0 && dt_s.is_finite() {
        Ok(())
    } else {
        Err(LtiError::Shape(format!(
            "actuation model needs a positive finite step (got {dt_s})"
        )))
    }
}

/// The horizontal loop `G(s)` in controllable canonical form (`A`, `B`) and its DC
/// numerator `a0` (the output is `a0 x₁`), checked.
fn horizontal_loop(lag: &ActuationLag) -> Result<(DMatrix<f64>, DMatrix<f64>, f64), LtiError> {
    let (wn, z, tau) = (
        lag.attitude_natural_freq_radps,
        lag.attitude_damping_ratio,
        lag.motor_lag_s,
    );
    if ![wn, z, tau].iter().all(|v| v.is_finite() && *v > 0.0) {
        return Err(LtiError::Shape(format!(
            "actuation model needs positive finite ω_n, ζ and τ (got {wn}, {z}, {tau})"
        )));
    }
    let p = MOTOR_POLE_RATIO / tau;
    // s³ + a2 s² + a1 s + a0, numerator a0 (unit gain at DC).
    let (a2, a1, a0) = (2.0 * z * wn + p, wn * wn + 2.0 * z * wn * p, wn * wn * p);
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -a0, -a1, -a2]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    Ok((a, b, a0))
}

/// The part of the inner loop's state a held command has not yet settled
/// ([`RealisedAccelModel::transient`]): per horizontal axis the canonical state
/// minus its steady state, vertically the realised minus the commanded
/// acceleration. Linear: transients of several UAVs add.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LagTransient {
    pub horizontal: [Vector3<f64>; 2],
    pub vertical: f64,
}

impl LagTransient {
    /// `k · self`.
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            horizontal: [self.horizontal[0] * k, self.horizontal[1] * k],
            vertical: self.vertical * k,
        }
    }
}

/// A transient together with what it has added to position and velocity since it
/// was taken (a double integrator driven by the transient's acceleration).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TransientState {
    /// Per horizontal axis `[p, v, x₁, x₂, x₃]`.
    horizontal: [Vector5<f64>; 2],
    /// `[p, v, a]`.
    vertical: Vector3<f64>,
}

impl TransientState {
    /// Position then velocity added so far (world x, y, z).
    #[inline(always)]
    pub fn position_velocity(&self) -> Vector6<f64> {
        let [x, y] = self.horizontal;
        let v = self.vertical;
        Vector6::new(x[0], y[0], v[0], x[1], y[1], v[1])
    }

    /// What is left of the transient.
    pub fn remaining(&self) -> LagTransient {
        let [x, y] = self.horizontal;
        LagTransient {
            horizontal: [x.fixed_rows::<3>(2).into(), y.fixed_rows::<3>(2).into()],
            vertical: self.vertical[2],
        }
    }
}

/// How a [`LagTransient`] moves a UAV: `ṗ = v`, `v̇ = a`, the realised acceleration
/// `a` the transient's own decay (`ẋ = A x`, `a = a0 x₁` horizontally; `ȧ = −a/τ`
/// vertically), integrated exactly, one control step at a time. What
/// the formation law's self-trigger adds to its double-integrator prediction so
/// that it propagates through the inner loop (docs/control.md).
#[derive(Debug, Clone, PartialEq)]
pub struct TransientPropagator {
    /// The horizontal axis's step matrix by rows, for [`Self::advance`]'s
    /// pairs of axes.
    rows_h: [[f64; 5]; 5],
    step_v: Matrix3<f64>,
}

impl TransientPropagator {
    pub fn new(lag: &ActuationLag, dt_s: f64) -> Result<Self, LtiError> {
        check_step(dt_s)?;
        let (a, _, a0) = horizontal_loop(lag)?;
        let mut cont_h = DMatrix::<f64>::zeros(5, 5);
        cont_h[(0, 1)] = 1.0;
        cont_h[(1, 2)] = a0;
        cont_h.view_mut((2, 2), (3, 3)).copy_from(&a);
        let cont_v = DMatrix::from_row_slice(
            3,
            3,
            &[
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                1.0,
                0.0,
                0.0,
                -1.0 / lag.motor_lag_s,
            ],
        );
        let (h, _) = zoh_discretize(&cont_h, &DMatrix::zeros(5, 1), dt_s)?;
        let (v, _) = zoh_discretize(&cont_v, &DMatrix::zeros(3, 1), dt_s)?;
        let step_h = Matrix5::from_iterator(h.iter().copied());
        Ok(Self {
            rows_h: std::array::from_fn(|i| std::array::from_fn(|j| step_h[(i, j)])),
            step_v: Matrix3::from_iterator(v.iter().copied()),
        })
    }

    /// The transient `e` as taken, nothing added yet.
    pub fn start(e: &LagTransient) -> TransientState {
        let h = |x: &Vector3<f64>| Vector5::new(0.0, 0.0, x.x, x.y, x.z);
        TransientState {
            horizontal: [h(&e.horizontal[0]), h(&e.horizontal[1])],
            vertical: Vector3::new(0.0, 0.0, e.vertical),
        }
    }

    /// One control step on: each axis's state times its step matrix, as
    /// nalgebra's `Matrix * Vector` forms it (each row's sum in column order,
    /// the products not fused: bit for bit, test
    /// `advance_is_nalgebra_s_product_bit_for_bit`), the two horizontal axes
    /// side by side (one matrix: each operation is one instruction on the pair).
    /// The self-trigger's prediction runs this a few hundred times a re-plan
    /// (always inlined: into its AVX2 compilation too).
    #[inline(always)]
    pub fn advance(&self, st: &mut TransientState) {
        let [x, y] = &st.horizontal;
        let (x, y) = (x.as_slice(), y.as_slice());
        let mut nx = [0.0; 5];
        let mut ny = [0.0; 5];
        for ((row, ox), oy) in self.rows_h.iter().zip(&mut nx).zip(&mut ny) {
            let (mut sx, mut sy) = (row[0] * x[0], row[0] * y[0]);
            sx += row[1] * x[1];
            sy += row[1] * y[1];
            sx += row[2] * x[2];
            sy += row[2] * y[2];
            sx += row[3] * x[3];
            sy += row[3] * y[3];
            sx += row[4] * x[4];
            sy += row[4] * y[4];
            (*ox, *oy) = (sx, sy);
        }
        st.horizontal = [Vector5::from(nx), Vector5::from(ny)];
        st.vertical = self.step_v * st.vertical;
    }

    /// `e` after `steps` control steps.
    pub fn after_steps(&self, e: &LagTransient, steps: usize) -> TransientState {
        let mut st = Self::start(e);
        for _ in 0..steps {
            self.advance(&mut st);
        }
        st
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;

    fn model(preset: Preset, dt: f64) -> RealisedAccelModel {
        RealisedAccelModel::new(&ActuationLag::of_vehicle(&preset.params()), dt).unwrap()
    }

    /// `advance` is nalgebra's matrix-vector products bit for bit, on every
    /// preset's propagator and on random states (a different summation order or
    /// a fused product shows in the last bits of most of them).
    #[test]
    fn advance_is_nalgebra_s_product_bit_for_bit() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Uniform};
        let uniform = Uniform::new(-10.0, 10.0).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(32);
        for preset in Preset::ALL {
            for dt in [1e-3, 5e-3, 1e-2] {
                let lag = ActuationLag::of_vehicle(&preset.params());
                let prop = TransientPropagator::new(&lag, dt).unwrap();
                let step_h = Matrix5::from_fn(|i, j| prop.rows_h[i][j]);
                for _ in 0..200 {
                    let mut r = || uniform.sample(&mut rng);
                    let mut st = TransientState {
                        horizontal: [Vector5::from_fn(|_, _| r()), Vector5::from_fn(|_, _| r())],
                        vertical: Vector3::from_fn(|_, _| r()),
                    };
                    let want = TransientState {
                        horizontal: st.horizontal.map(|x| step_h * x),
                        vertical: prop.step_v * st.vertical,
                    };
                    prop.advance(&mut st);
                    let bits = |s: &TransientState| {
                        let [x, y] = s.horizontal;
                        (
                            x.map(f64::to_bits),
                            y.map(f64::to_bits),
                            s.vertical.map(f64::to_bits),
                        )
                    };
                    assert_eq!(bits(&st), bits(&want), "{preset:?} dt {dt}");
                }
            }
        }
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

    /// A model driven by a varying command, then one held: what it realises and
    /// where it takes a double integrator, against the transient's prediction. The
    /// reference integrates the model's own steps at 10 µs (trapezoid), not the
    /// propagator's matrix exponential.
    #[test]
    fn the_transient_predicts_the_held_commands_response() {
        for preset in Preset::ALL {
            let lag = ActuationLag::of_vehicle(&preset.params());
            let fine = 1e-5;
            let mut m = RealisedAccelModel::new(&lag, fine).unwrap();
            for k in 0..20_000 {
                let t = k as f64 * fine;
                m.step(&Vector3::new((7.0 * t).sin(), 0.5 - t, (3.0 * t).cos()));
            }
            let cmd = Vector3::new(0.3, -0.2, 0.1);
            let e = m.transient(&cmd);
            let prop = TransientPropagator::new(&lag, 1e-3).unwrap();
            let (mut pos, mut vel) = (Vector3::zeros(), Vector3::zeros());
            let horizon_s = 0.4;
            for _ in 0..(horizon_s / fine).round() as usize {
                let a = m.step(&cmd);
                pos += vel * fine + a * (0.5 * fine * fine);
                vel += a * fine;
            }
            let st = prop.after_steps(&e, (horizon_s / 1e-3).round() as usize);
            let pv = st.position_velocity();
            let want_p = pos - cmd * (0.5 * horizon_s * horizon_s);
            let want_v = vel - cmd * horizon_s;
            let got_p = Vector3::new(pv[0], pv[1], pv[2]);
            let got_v = Vector3::new(pv[3], pv[4], pv[5]);
            assert!(
                (got_p - want_p).norm() < 1e-6,
                "{preset:?}: {got_p} vs {want_p}"
            );
            assert!(
                (got_v - want_v).norm() < 1e-6,
                "{preset:?}: {got_v} vs {want_v}"
            );
            // What is left, added to the command, is what the model realises now.
            let left = st.remaining();
            let a0 = m.c_h.x;
            let realised = Vector3::new(
                cmd.x + a0 * left.horizontal[0].x,
                cmd.y + a0 * left.horizontal[1].x,
                cmd.z + left.vertical,
            );
            assert!((realised - m.realised_mps2()).norm() < 1e-9, "{preset:?}");
            assert!(
                pv.norm() > 1e-4,
                "{preset:?}: the case must exercise the lag"
            );
        }
    }

    #[test]
    fn transients_add_and_decay() {
        let lag = ActuationLag::of_vehicle(&Preset::M300.params());
        let prop = TransientPropagator::new(&lag, 1e-3).unwrap();
        let e1 = LagTransient {
            horizontal: [Vector3::new(0.1, -0.3, 2.0), Vector3::new(0.05, 0.0, -1.0)],
            vertical: 0.2,
        };
        let e2 = LagTransient {
            horizontal: [Vector3::new(-0.2, 0.1, 0.5), Vector3::new(0.0, 0.4, 0.3)],
            vertical: -0.1,
        };
        let sum = LagTransient {
            horizontal: [
                e1.horizontal[0] + e2.scaled(-2.0).horizontal[0],
                e1.horizontal[1] + e2.scaled(-2.0).horizontal[1],
            ],
            vertical: e1.vertical - 2.0 * e2.vertical,
        };
        let at = |e: &LagTransient| prop.after_steps(e, 250).position_velocity();
        let parts = at(&e1) - at(&e2) * 2.0;
        assert!((at(&sum) - parts).norm() < 1e-12 * parts.norm().max(1.0));
        // It decays: nothing left after a few seconds.
        let late = prop.after_steps(&e1, 5000).remaining();
        let left = late.horizontal[0].norm() + late.horizontal[1].norm() + late.vertical.abs();
        assert!(left < 1e-9, "{late:?}");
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
