//! The Newton–Euler quadrotor of the paper's §2.1.3 (Eqs 5–8), with motor dynamics.
//!
//! State: position and velocity in the ground frame E (z up), attitude as the unit
//! quaternion `world_from_body` (the rotation of Eq 4), body angular rates, and the
//! four rotor speeds. Translational dynamics are Eq 8's first three rows with wind
//! entering through the drag terms; rotational dynamics are Euler's equations in
//! body rates, of which Eq 8's last three rows are the near-hover form (body rates
//! ≈ Euler rates), plus the rotor gyroscopic and spin-up reaction terms that Eq 8
//! drops by assuming Ω ≈ 0.

use crate::batch::kernel::STATE as KERNEL_STATE;
use crate::params::VehicleParams;
use crate::rotor::{Allocation, Rotor};
use crate::VehicleError;
use nalgebra::{Quaternion, SVector, UnitQuaternion, Vector3};
use skein_math::integrate::rk4_step;
use skein_math::rotation::EulerZyx;

const N: usize = 17;
type Packed = SVector<f64, N>;

/// The full state of one quadrotor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QuadState {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub world_from_body: UnitQuaternion<f64>,
    pub body_rates_radps: Vector3<f64>,
    pub rotor_speeds_radps: [f64; 4],
}

impl QuadState {
    /// At rest at `position_m` with heading `yaw_rad` and rotors at `rotor_speed_radps`.
    pub fn at_rest(position_m: Vector3<f64>, yaw_rad: f64, rotor_speed_radps: f64) -> Self {
        Self {
            position_m,
            velocity_mps: Vector3::zeros(),
            world_from_body: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            body_rates_radps: Vector3::zeros(),
            rotor_speeds_radps: [rotor_speed_radps; 4],
        }
    }

    pub fn euler(&self) -> EulerZyx {
        EulerZyx::from_quaternion(&self.world_from_body)
    }

    /// Every component finite: `|v| ≤ f64::MAX` is false exactly for a NaN or
    /// an infinity, and the tests are joined with `&`, not `&&`, so that they
    /// run side by side without a branch per component.
    #[inline]
    pub fn is_finite(&self) -> bool {
        packed(self)
            .iter()
            .fold(true, |all, v| all & (v.abs() <= f64::MAX))
    }

    fn pack(&self) -> Packed {
        Packed::from(packed(self))
    }

    /// Unpacks and renormalises the quaternion (after a completed step).
    fn unpack(x: &Packed) -> Self {
        let mut s = Self::unpack_raw(x);
        s.world_from_body = UnitQuaternion::from_quaternion(s.world_from_body.into_inner());
        s
    }
}

/// External influences on the airframe during one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantInput {
    /// Commanded rotor speeds (clamped to the motor limits by the plant).
    pub rotor_speed_cmd_radps: [f64; 4],
    /// Velocity of the air mass in the world frame (mean wind plus gusts).
    pub wind_world_mps: Vector3<f64>,
    /// Unmodelled acceleration applied to the centre of mass (world frame).
    pub accel_disturbance_mps2: Vector3<f64>,
}

/// What happened at the ground during a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroundContact {
    Airborne,
    /// Resting on (or touching) the ground at a safe speed.
    OnGround,
    /// Hit the ground faster than the landing gear tolerates.
    Impact {
        vertical_speed_mps: f64,
    },
}

/// The quadrotor plant: constants of the *true* vehicle and its rotor layout.
#[derive(Debug, Clone)]
pub struct QuadrotorPlant {
    params: VehicleParams,
    rotors: [Rotor; 4],
    gravity_mps2: f64,
    inertia: Vector3<f64>,
    drag: Vector3<f64>,
    /// Reciprocals of the mass, the inertia and the two motor time constants: the
    /// derivative multiplies by them (a division costs the divider several times
    /// a multiplication, and RK4 evaluates the derivative four times a step).
    inv_mass_per_kg: f64,
    inv_inertia: Vector3<f64>,
    inv_tau_up_per_s: f64,
    inv_tau_down_per_s: f64,
    /// Touch-down speed above which a ground contact is an impact.
    pub max_touchdown_speed_mps: f64,
    /// The constants as the RK4 kernel reads them, and the kernel's compilation
    /// this processor runs.
    kernel: crate::batch::kernel::Constants,
    kernel_isa: crate::batch::kernel::Kernel,
}

impl QuadrotorPlant {
    pub fn new(params: VehicleParams, gravity_mps2: f64) -> Result<Self, VehicleError> {
        params.validate(gravity_mps2)?;
        let rotors = Allocation::new(&params)?.rotors;
        let inertia = Vector3::from(params.inertia_diag_kg_m2());
        let drag = Vector3::from(params.drag_diag_n_s_per_m());
        let kernel = crate::batch::kernel::Constants::of(&params, &rotors, gravity_mps2);
        Ok(Self {
            inv_mass_per_kg: 1.0 / params.mass_kg,
            inv_inertia: inertia.map(|i| 1.0 / i),
            inv_tau_up_per_s: 1.0 / params.motor_time_constant_up_s,
            inv_tau_down_per_s: 1.0 / params.motor_time_constant_down_s,
            params,
            rotors,
            gravity_mps2,
            inertia,
            drag,
            max_touchdown_speed_mps: 3.0,
            kernel,
            kernel_isa: crate::batch::kernel::Kernel::detect(),
        })
    }

    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    pub fn gravity_mps2(&self) -> f64 {
        self.gravity_mps2
    }

    /// `1/m` as the derivative multiplies by it (the batched kernel takes the same).
    pub fn inv_mass_per_kg(&self) -> f64 {
        self.inv_mass_per_kg
    }

    /// `1/I` per body axis, as the derivative multiplies by it.
    pub fn inv_inertia(&self) -> Vector3<f64> {
        self.inv_inertia
    }

    /// `1/τ` of the motors spinning up, as the derivative multiplies by it.
    pub fn inv_tau_up_per_s(&self) -> f64 {
        self.inv_tau_up_per_s
    }

    /// `1/τ` of the motors spinning down.
    pub fn inv_tau_down_per_s(&self) -> f64 {
        self.inv_tau_down_per_s
    }

    /// The rotors in the allocation's order (positions and spins).
    pub fn rotors(&self) -> &[Rotor; 4] {
        &self.rotors
    }

    fn motor_rate(&self, speed: f64, cmd: f64) -> f64 {
        let p = &self.params;
        let target = cmd.clamp(
            p.rotor_speed_min_radps.min(speed.max(0.0)),
            p.rotor_speed_max_radps,
        );
        let inv_tau = if target > speed {
            self.inv_tau_up_per_s
        } else {
            self.inv_tau_down_per_s
        };
        (target - speed) * inv_tau
    }

    /// Time derivative of the state (Eqs 5, 6, 8 with motors).
    pub fn derivative(&self, s: &QuadState, input: &PlantInput) -> QuadDerivative {
        let p = &self.params;
        let b = p.thrust_coeff_n_per_radps2;
        let c = p.torque_coeff_nm_per_radps2;
        let mut thrust = 0.0;
        let mut torque = Vector3::zeros();
        let mut rotor_momentum = 0.0;
        let mut rotor_accel = [0.0; 4];
        let mut spin_up_reaction = 0.0;
        for (i, r) in self.rotors.iter().enumerate() {
            let w = s.rotor_speeds_radps[i];
            let f = b * w * w;
            thrust += f;
            torque.x += r.y_m * f;
            torque.y -= r.x_m * f;
            rotor_accel[i] = self.motor_rate(w, input.rotor_speed_cmd_radps[i]);
            // The motor torque that drives the rotor (drag C ω² plus J_r ω̇) reacts on
            // the body against the rotor's spin.
            torque.z -= r.spin.sign() * c * w * w;
            spin_up_reaction -= r.spin.sign() * p.rotor_inertia_kg_m2 * rotor_accel[i];
            rotor_momentum += r.spin.sign() * p.rotor_inertia_kg_m2 * w;
        }
        torque.z += spin_up_reaction;
        let w_b = s.body_rates_radps;
        // Rotational damping of Eq 8: l K4 φ̇, l K5 θ̇, K6 ψ̇ (in body rates).
        torque -= Vector3::new(
            p.arm_length_m * p.k4_n_s_per_rad * w_b.x,
            p.arm_length_m * p.k5_n_s_per_rad * w_b.y,
            p.k6_n_m_s_per_rad * w_b.z,
        );
        let angular_momentum =
            self.inertia.component_mul(&w_b) + Vector3::new(0.0, 0.0, rotor_momentum);
        let body_rates_dot =
            (torque - w_b.cross(&angular_momentum)).component_mul(&self.inv_inertia);

        let q = s.world_from_body;
        let accel = self.translational(s, input, thrust);
        let q_dot = q.quaternion() * Quaternion::from_imag(w_b) * 0.5;
        QuadDerivative {
            velocity_mps: s.velocity_mps,
            accel_mps2: accel,
            quaternion_dot: q_dot,
            body_rates_dot_radps2: body_rates_dot,
            rotor_accel_radps2: rotor_accel,
        }
    }

    /// The acceleration of the centre of mass alone (the `accel_mps2` of
    /// [`Self::derivative`], the same numbers, without the rotational rows).
    pub fn acceleration(&self, s: &QuadState, input: &PlantInput) -> Vector3<f64> {
        let b = self.params.thrust_coeff_n_per_radps2;
        let mut thrust = 0.0;
        for w in s.rotor_speeds_radps {
            thrust += b * w * w;
        }
        self.translational(s, input, thrust)
    }

    /// Eq 8's translational rows for collective thrust `thrust`: thrust along body
    /// z, drag against the air, weight, and the disturbance.
    fn translational(&self, s: &QuadState, input: &PlantInput, thrust: f64) -> Vector3<f64> {
        let p = &self.params;
        let thrust_world = s.world_from_body * Vector3::new(0.0, 0.0, thrust);
        let air_relative = s.velocity_mps - input.wind_world_mps;
        let force = thrust_world - self.drag.component_mul(&air_relative)
            + Vector3::new(0.0, 0.0, -p.mass_kg * self.gravity_mps2);
        force * self.inv_mass_per_kg + input.accel_disturbance_mps2
    }

    /// One RK4 step of `dt_s`, followed by renormalisation and the ground contact.
    pub fn step(&self, s: &QuadState, input: &PlantInput, dt_s: f64) -> (QuadState, GroundContact) {
        self.step_on(self.kernel_isa, s, input, dt_s)
    }

    /// [`Self::step`] on the kernel compiled for `isa` (one the processor has).
    pub(crate) fn step_on(
        &self,
        isa: crate::batch::kernel::Kernel,
        s: &QuadState,
        input: &PlantInput,
        dt_s: f64,
    ) -> (QuadState, GroundContact) {
        let mut next = *s;
        let contact = self.step_in_place_on(isa, &mut next, input, dt_s);
        (next, contact)
    }

    /// [`Self::step`] on the state where it is (the same numbers, without the
    /// copies of a state returned).
    pub fn step_in_place(&self, s: &mut QuadState, input: &PlantInput, dt_s: f64) -> GroundContact {
        self.step_in_place_on(self.kernel_isa, s, input, dt_s)
    }

    fn step_in_place_on(
        &self,
        isa: crate::batch::kernel::Kernel,
        s: &mut QuadState,
        input: &PlantInput,
        dt_s: f64,
    ) -> GroundContact {
        let mut x = packed(s);
        let u = crate::batch::kernel::OneInput {
            rotor_cmd: input.rotor_speed_cmd_radps,
            wind: input.wind_world_mps.into(),
            accel: input.accel_disturbance_mps2.into(),
        };
        crate::batch::kernel::rk4_one(isa, &self.kernel, &mut x, &u, dt_s);
        *s = unpacked(&x);
        self.ground_contact(s)
    }

    /// [`Self::step`] as written first: nalgebra's RK4 (`skein_math::integrate`)
    /// on [`Self::derivative`]. The reference the kernel is held to (within
    /// 1.8e-15 of each component's size, `batch::tests`); `step` runs the kernel
    /// on one lane, with fused multiply-adds and half the instructions, and so
    /// rounds differently.
    pub fn step_reference(
        &self,
        s: &QuadState,
        input: &PlantInput,
        dt_s: f64,
    ) -> (QuadState, GroundContact) {
        let f = |_t: f64, x: &Packed| {
            let st = QuadState::unpack_raw(x);
            self.derivative(&st, input).pack()
        };
        let x1 = rk4_step(f, 0.0, &s.pack(), dt_s);
        let mut next = QuadState::unpack(&x1);
        let contact = self.ground_contact(&mut next);
        (next, contact)
    }

    /// A flat ground at z = 0 with a landing gear that keeps the vehicle level:
    /// applied to the state after each step.
    pub fn ground_contact(&self, s: &mut QuadState) -> GroundContact {
        if s.position_m.z > 0.0 {
            return GroundContact::Airborne;
        }
        let vz = s.velocity_mps.z;
        s.position_m.z = 0.0;
        if vz < -self.max_touchdown_speed_mps {
            return GroundContact::Impact {
                vertical_speed_mps: vz,
            };
        }
        let lift = s.world_from_body * Vector3::z();
        let thrust: f64 = s
            .rotor_speeds_radps
            .iter()
            .map(|w| self.params.thrust_coeff_n_per_radps2 * w * w)
            .sum();
        if vz <= 0.0 || thrust * lift.z < self.params.mass_kg * self.gravity_mps2 {
            s.velocity_mps = Vector3::zeros();
            s.body_rates_radps = Vector3::zeros();
            let yaw = s.euler().yaw_rad;
            s.world_from_body = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        }
        GroundContact::OnGround
    }
}

/// `s` in the kernel's order of the state components.
pub(crate) fn packed(s: &QuadState) -> [f64; KERNEL_STATE] {
    let q = s.world_from_body.quaternion();
    [
        s.position_m.x,
        s.position_m.y,
        s.position_m.z,
        s.velocity_mps.x,
        s.velocity_mps.y,
        s.velocity_mps.z,
        q.w,
        q.i,
        q.j,
        q.k,
        s.body_rates_radps.x,
        s.body_rates_radps.y,
        s.body_rates_radps.z,
        s.rotor_speeds_radps[0],
        s.rotor_speeds_radps[1],
        s.rotor_speeds_radps[2],
        s.rotor_speeds_radps[3],
    ]
}

/// The state of [`packed`] components (the quaternion taken as it is: the
/// kernel leaves it normalised).
pub(crate) fn unpacked(x: &[f64; KERNEL_STATE]) -> QuadState {
    QuadState {
        position_m: Vector3::new(x[0], x[1], x[2]),
        velocity_mps: Vector3::new(x[3], x[4], x[5]),
        world_from_body: UnitQuaternion::new_unchecked(Quaternion::new(x[6], x[7], x[8], x[9])),
        body_rates_radps: Vector3::new(x[10], x[11], x[12]),
        rotor_speeds_radps: [x[13], x[14], x[15], x[16]],
    }
}

/// Time derivative of [`QuadState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadDerivative {
    pub velocity_mps: Vector3<f64>,
    pub accel_mps2: Vector3<f64>,
    pub quaternion_dot: Quaternion<f64>,
    pub body_rates_dot_radps2: Vector3<f64>,
    pub rotor_accel_radps2: [f64; 4],
}

impl QuadDerivative {
    fn pack(&self) -> Packed {
        let mut x = Packed::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&self.velocity_mps);
        x.fixed_rows_mut::<3>(3).copy_from(&self.accel_mps2);
        x[6] = self.quaternion_dot.w;
        x[7] = self.quaternion_dot.i;
        x[8] = self.quaternion_dot.j;
        x[9] = self.quaternion_dot.k;
        x.fixed_rows_mut::<3>(10)
            .copy_from(&self.body_rates_dot_radps2);
        for i in 0..4 {
            x[13 + i] = self.rotor_accel_radps2[i];
        }
        x
    }
}

impl QuadState {
    /// Unpacks without renormalising (inside an RK4 stage the quaternion is used as is).
    fn unpack_raw(x: &Packed) -> Self {
        unpacked(&(*x).into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{FrameLayout, Preset};
    use skein_math::rotation::world_from_body;
    use skein_math::STANDARD_GRAVITY_MPS2 as G;

    fn plant(preset: Preset) -> QuadrotorPlant {
        QuadrotorPlant::new(preset.params(), G).unwrap()
    }

    /// The branch-free finiteness test decides as a test of each component
    /// does: every component, each non-finite value, and finite extremes.
    #[test]
    fn a_state_is_finite_exactly_when_every_component_is() {
        let base = QuadState::at_rest(Vector3::new(1.0, -2.0, 3.0), 0.3, 500.0);
        assert!(base.is_finite());
        for c in 0..17 {
            for bad in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::MAX,
                -f64::MAX,
                1e-310,
            ] {
                let mut x = base.pack();
                x[c] = bad;
                let s = QuadState::unpack_raw(&x);
                let each = x.iter().all(|v| v.is_finite());
                assert_eq!(s.is_finite(), each, "component {c} = {bad}");
            }
        }
        // Finite values whose sum would overflow are still finite.
        let mut x = base.pack();
        x[0] = f64::MAX;
        x[1] = f64::MAX;
        assert!(QuadState::unpack_raw(&x).is_finite());
    }

    #[test]
    fn hover_speed_is_an_equilibrium() {
        for preset in Preset::ALL {
            let p = plant(preset);
            let w = p.params().hover_rotor_speed_radps(G);
            // Hover thrust reproduces m g.
            let thrust = 4.0 * p.params().thrust_coeff_n_per_radps2 * w * w;
            assert!((thrust - p.params().mass_kg * G).abs() < 1e-9);
            let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, 10.0), 0.3, w);
            let input = PlantInput {
                rotor_speed_cmd_radps: [w; 4],
                ..Default::default()
            };
            for _ in 0..5000 {
                s = p.step(&s, &input, 0.001).0;
            }
            assert!(
                (s.position_m - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-9,
                "{}",
                s.position_m
            );
            assert!(s.body_rates_radps.norm() < 1e-12);
        }
    }

    #[test]
    fn the_acceleration_alone_is_the_derivatives_bit_for_bit() {
        let p = plant(Preset::M300);
        for k in 0..200 {
            let x = k as f64;
            let s = QuadState {
                position_m: Vector3::new(x.sin(), x.cos(), 3.0),
                velocity_mps: Vector3::new(0.3 * x.cos(), -0.2 * x.sin(), 0.1),
                world_from_body: UnitQuaternion::from_euler_angles(0.4 * x.sin(), 0.3 * x.cos(), x),
                body_rates_radps: Vector3::new(0.1, -0.2, 0.3),
                rotor_speeds_radps: [300.0 + x, 310.0, 305.0 - x, 320.0],
            };
            let input = PlantInput {
                rotor_speed_cmd_radps: [400.0; 4],
                wind_world_mps: Vector3::new(2.0 * x.cos(), 1.0, 0.0),
                accel_disturbance_mps2: Vector3::new(0.0, 0.1 * x.sin(), 0.0),
            };
            let a = p.acceleration(&s, &input);
            let d = p.derivative(&s, &input).accel_mps2;
            assert_eq!(a.map(f64::to_bits), d.map(f64::to_bits), "{k}");
        }
    }

    #[test]
    fn free_fall_matches_gravity_and_drag() {
        // Rotors stopped (min speed 0): ż obeys m z̈ = −m g − K3 ż, closed form
        // v(t) = −v∞ (1 − e^{−t K3/m}), v∞ = m g / K3.
        let mut params = Preset::Iris.params();
        params.rotor_speed_min_radps = 0.0;
        let p = QuadrotorPlant::new(params.clone(), G).unwrap();
        let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, 1000.0), 0.0, 0.0);
        let input = PlantInput::default();
        let dt = 0.001;
        for _ in 0..3000 {
            s = p.step(&s, &input, dt).0;
        }
        let t = 3.0;
        let k = params.k3_n_s_per_m / params.mass_kg;
        let v_inf = G / k;
        let v = -v_inf * (1.0 - (-k * t).exp());
        let z = 1000.0 - v_inf * (t - (1.0 - (-k * t).exp()) / k);
        assert!(
            (s.velocity_mps.z - v).abs() < 1e-8,
            "{} vs {v}",
            s.velocity_mps.z
        );
        assert!((s.position_m.z - z).abs() < 1e-8);
        assert!(s.velocity_mps.xy().norm() < 1e-12);
    }

    #[test]
    fn translational_rows_match_eq8_literally() {
        // Eq 8: ẍ = −K1 ẋ/m + (sθ cφ cψ + sφ sψ) u1, etc., u1 = Σ b ω²/m.
        let p = plant(Preset::Iris);
        let prm = p.params().clone();
        let e = EulerZyx::new(0.2, -0.1, 0.7);
        let r = world_from_body(&e);
        let s = QuadState {
            position_m: Vector3::new(1.0, 2.0, 3.0),
            velocity_mps: Vector3::new(1.5, -0.5, 0.3),
            world_from_body: skein_math::rotation::quaternion_world_from_body(&e),
            body_rates_radps: Vector3::zeros(),
            rotor_speeds_radps: [700.0, 720.0, 710.0, 730.0],
        };
        let d = p.derivative(
            &s,
            &PlantInput {
                rotor_speed_cmd_radps: s.rotor_speeds_radps,
                ..Default::default()
            },
        );
        let u1: f64 = s
            .rotor_speeds_radps
            .iter()
            .map(|w| prm.thrust_coeff_n_per_radps2 * w * w)
            .sum::<f64>()
            / prm.mass_kg;
        let (sf, cf) = e.roll_rad.sin_cos();
        let (st, ct) = e.pitch_rad.sin_cos();
        let (sp, cp) = e.yaw_rad.sin_cos();
        let xdd =
            -prm.k1_n_s_per_m * s.velocity_mps.x / prm.mass_kg + (st * cf * cp + sf * sp) * u1;
        let ydd =
            -prm.k2_n_s_per_m * s.velocity_mps.y / prm.mass_kg + (st * cf * sp - sf * cp) * u1;
        let zdd = -prm.k3_n_s_per_m * s.velocity_mps.z / prm.mass_kg - G + ct * cf * u1;
        assert!((d.accel_mps2 - Vector3::new(xdd, ydd, zdd)).norm() < 1e-12);
        assert!((r * Vector3::z() - s.world_from_body * Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn rotational_rows_match_eq8_near_hover_with_plus_frame() {
        // With balanced rotor momentum (Ω = 0, as the paper assumes) and a + frame,
        // Euler's equations reduce to Eq 8's last three rows at level attitude.
        let mut prm = Preset::Iris.params();
        prm.frame = FrameLayout::Plus;
        let p = QuadrotorPlant::new(prm.clone(), G).unwrap();
        let w = [700.0, 705.0, 710.0, 715.0];
        let s = QuadState {
            position_m: Vector3::new(0.0, 0.0, 5.0),
            velocity_mps: Vector3::zeros(),
            world_from_body: UnitQuaternion::identity(),
            body_rates_radps: Vector3::new(0.3, -0.2, 0.1),
            rotor_speeds_radps: w,
        };
        let mut no_gyro = prm.clone();
        no_gyro.rotor_inertia_kg_m2 = 0.0;
        let p0 = QuadrotorPlant::new(no_gyro, G).unwrap();
        let d = p0.derivative(
            &s,
            &PlantInput {
                rotor_speed_cmd_radps: w,
                ..Default::default()
            },
        );
        let (b, c, l) = (
            prm.thrust_coeff_n_per_radps2,
            prm.torque_coeff_nm_per_radps2,
            prm.arm_length_m,
        );
        let (i1, i2, i3) = (prm.ixx_kg_m2, prm.iyy_kg_m2, prm.izz_kg_m2);
        let sq = |x: f64| x * x;
        let u2 = l * b * (sq(w[3]) - sq(w[1])) / i1;
        let u3 = l * b * (sq(w[2]) - sq(w[0])) / i2;
        let u4 = c * (sq(w[0]) - sq(w[1]) + sq(w[2]) - sq(w[3])) / i3;
        let (pr, qr, rr) = (0.3, -0.2, 0.1);
        let phi_dd = u2 - l * prm.k4_n_s_per_rad * pr / i1 + (i2 - i3) / i1 * qr * rr;
        let theta_dd = u3 - l * prm.k5_n_s_per_rad * qr / i2 + (i3 - i1) / i2 * pr * rr;
        let psi_dd = u4 - prm.k6_n_m_s_per_rad * rr / i3 + (i1 - i2) / i3 * pr * qr;
        let expected = Vector3::new(phi_dd, theta_dd, psi_dd);
        assert!(
            (d.body_rates_dot_radps2 - expected).norm() < 1e-9,
            "{} vs {expected}",
            d.body_rates_dot_radps2
        );
        // And the gyroscopic term is what the real plant adds on top.
        let dg = p.derivative(
            &s,
            &PlantInput {
                rotor_speed_cmd_radps: w,
                ..Default::default()
            },
        );
        assert!((dg.body_rates_dot_radps2 - expected).norm() > 1e-6);
    }

    #[test]
    fn motors_lag_towards_their_command_and_respect_limits() {
        let p = plant(Preset::Iris);
        let prm = p.params().clone();
        let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, 50.0), 0.0, 400.0);
        let input = PlantInput {
            rotor_speed_cmd_radps: [5000.0; 4],
            ..Default::default()
        };
        let dt = 0.0005;
        let steps = (prm.motor_time_constant_up_s / dt).round() as usize;
        for _ in 0..steps {
            s = p.step(&s, &input, dt).0;
        }
        // After one time constant: 63.2 % of the way to the clamped command.
        let expected = 400.0 + (1100.0 - 400.0) * (1.0 - (-1.0f64).exp());
        assert!(
            (s.rotor_speeds_radps[0] - expected).abs() < 1.0,
            "{}",
            s.rotor_speeds_radps[0]
        );
        for _ in 0..2000 {
            s = p.step(&s, &input, dt).0;
        }
        assert!(s.rotor_speeds_radps.iter().all(|&w| w <= 1100.0 + 1e-9));
    }

    #[test]
    fn resting_on_the_ground_is_stable_and_impacts_are_reported() {
        let p = plant(Preset::Iris);
        let mut s = QuadState::at_rest(Vector3::zeros(), 0.0, 100.0);
        let input = PlantInput {
            rotor_speed_cmd_radps: [100.0; 4],
            ..Default::default()
        };
        for _ in 0..100 {
            let (n, contact) = p.step(&s, &input, 0.001);
            assert_eq!(contact, GroundContact::OnGround);
            s = n;
        }
        assert_eq!(s.position_m, Vector3::zeros());
        let mut falling = QuadState::at_rest(Vector3::new(0.0, 0.0, 0.001), 0.0, 100.0);
        falling.velocity_mps.z = -5.0;
        let (_, contact) = p.step(&falling, &input, 0.001);
        assert!(matches!(contact, GroundContact::Impact { .. }));
    }
}
