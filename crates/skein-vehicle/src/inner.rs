//! The inner loops every real multirotor has: a commanded world-frame acceleration
//! and a yaw reference become a collective thrust and a desired attitude, an
//! attitude controller turns the attitude error into body torques, and the mixer
//! (inverse of Eq 7) turns the wrench into rotor speed commands.
//!
//! The attitude controller is a proportional–derivative law on SO(3) (Lee, Leok,
//! McClamroch 2010) with the gyroscopic feed-forward `ω × Iω`, designed against the
//! motor lag: the rotors' first-order lag τ makes each axis third order, `I θ̈ = M`,
//! `τ Ṁ = M_c − M`, and a PD law alone cannot place three poles (on the M300 class,
//! τ ≈ 60 ms against ω_n = 9 rad/s, the plain `K_R = I ω_n²`, `K_ω = 2ζω_n I` design
//! leaves a pair at damping 0.2–0.3 instead of 0.8: docs/robustness.md). The law
//! therefore also feeds back the torque the rotors deliver now (from the rotor
//! speeds an ESC reports, through Eq 7):
//!
//! `M_c = −r I ω_n² e_R − I (2ζω_n r + τ ω_n²) ω − (2ζω_n τ + r − 1) M̂ + ω × Iω`,
//!
//! which gives exactly `(s² + 2ζω_n s + ω_n²)(s + r/τ)`: the designed pair, and the
//! motor pole moved out to `r/τ` ([`MOTOR_POLE_RATIO`], r = 4), so the realised
//! torque follows its command four times faster than the bare motors would. τ is
//! the mean of the spin-up and spin-down constants.
//!
//! The collective thrust uses an online estimate of the vehicle's effective mass
//! (the thrust the rotors deliver over the specific force the accelerometer
//! measures along body z; [`MassEstimator`]) instead of trusting the nominal mass,
//! so a lighter or heavier vehicle keeps the loop gain its outer controller was
//! designed for.

use crate::params::VehicleParams;
use crate::plant::{PlantInput, QuadState, QuadrotorPlant};
use crate::rotor::{Mixer, MixerOutput, Wrench};
use crate::VehicleError;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use skein_math::rotation::{wrap_angle_rad, EulerZyx};
use std::sync::Arc;

/// What the inner loop holds between two outer-loop updates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSetpoint {
    /// Desired body attitude.
    pub world_from_body: UnitQuaternion<f64>,
    /// Desired thrust force in the world frame (after tilt limiting).
    pub thrust_world_n: Vector3<f64>,
    pub yaw_rad: f64,
}

/// Acceleration → thrust → attitude → torques → rotor speeds, from the *nominal*
/// vehicle constants (the controller does not know the true mass or inertia).
#[derive(Debug, Clone)]
pub struct InnerLoop {
    /// The mass the thrust is computed with: the online estimate.
    mass: MassEstimator,
    /// The constants, shared by the clones of one loop (a formation's UAVs fly
    /// one design: 10 000 of them read one copy, not 10 000).
    design: Arc<InnerDesign>,
}

/// The inner loop's constants, from the nominal vehicle.
#[derive(Debug)]
struct InnerDesign {
    drag: Vector3<f64>,
    inertia: Vector3<f64>,
    gravity_mps2: f64,
    tan_max_tilt: f64,
    max_thrust_n: f64,
    kr: Vector3<f64>,
    kw: Vector3<f64>,
    /// Feedback of the delivered torque, per axis (dimensionless).
    km: Vector3<f64>,
    mixer: Mixer,
    bandwidth_radps: f64,
    /// The PD's rate towards the setpoint per unit of attitude error, kr / kw,
    /// for roll and pitch (1/s).
    rate_per_error_per_s: [f64; 2],
    /// The roll and pitch errors at or below which the rate shaping cannot bind
    /// at any collective: 2 α_max / (kr / kw)², α_max the largest acceleration
    /// the rotors give (times the shaping's fraction).
    shaping_free_error: [f64; 2],
}

impl InnerLoop {
    pub fn new(nominal: &VehicleParams, gravity_mps2: f64) -> Result<Self, VehicleError> {
        nominal.validate(gravity_mps2)?;
        let inertia = Vector3::from(nominal.inertia_diag_kg_m2());
        let (wn, wy, z) = (
            nominal.attitude_natural_freq_radps,
            nominal.yaw_natural_freq_radps,
            nominal.attitude_damping_ratio,
        );
        let tau = motor_lag_s(nominal);
        let mixer = Mixer::new(nominal)?;
        let w = Vector3::new(wn, wn, wy);
        // Yaw is slow against the motors (ω_ψ τ ≈ 0.2) and limited by its torque
        // authority, not by the lag: it keeps the plain PD.
        let lag_aware = Vector3::new(tau, tau, 0.0);
        let kr = inertia.component_mul(&w.zip_map(&lag_aware, |wi, t| {
            wi * wi * if t > 0.0 { MOTOR_POLE_RATIO } else { 1.0 }
        }));
        let kw = inertia.component_mul(&w.zip_map(&lag_aware, |wi, t| {
            t * wi * wi + 2.0 * z * wi * if t > 0.0 { MOTOR_POLE_RATIO } else { 1.0 }
        }));
        Ok(Self {
            mass: MassEstimator::new(nominal.mass_kg),
            design: Arc::new(InnerDesign {
                drag: Vector3::from(nominal.drag_diag_n_s_per_m()),
                inertia,
                gravity_mps2,
                tan_max_tilt: nominal.max_tilt_deg.to_radians().tan(),
                max_thrust_n: 4.0
                    * nominal.thrust_coeff_n_per_radps2
                    * nominal.rotor_speed_max_radps.powi(2),
                km: w.zip_map(&lag_aware, |wi, t| {
                    if t > 0.0 {
                        2.0 * z * wi * t + MOTOR_POLE_RATIO - 1.0
                    } else {
                        0.0
                    }
                }),
                rate_per_error_per_s: std::array::from_fn(|i| kr[i] / kw[i]),
                shaping_free_error: {
                    // The authority is largest with the collective mid-range.
                    let mid_range_n = 0.5
                        * (4.0 * nominal.thrust_coeff_n_per_radps2)
                        * (nominal.rotor_speed_max_radps.powi(2)
                            + nominal.rotor_speed_min_radps.powi(2));
                    let most = mixer.roll_pitch_authority_nm(mid_range_n);
                    std::array::from_fn(|i| {
                        let accel = RATE_SHAPING_AUTHORITY_FRACTION * most[i] / inertia[i];
                        2.0 * accel / (kr[i] / kw[i]).powi(2)
                    })
                },
                kr,
                kw,
                mixer,
                bandwidth_radps: attitude_bandwidth_radps(wn, z, tau),
            }),
        })
    }

    /// −3 dB bandwidth of the closed roll/pitch loop with the motor lag (the
    /// bandwidth of the acceleration the vehicle realises): what outer loops must
    /// stay below (docs/robustness.md).
    pub fn bandwidth_radps(&self) -> f64 {
        self.design.bandwidth_radps
    }

    pub fn gravity_mps2(&self) -> f64 {
        self.design.gravity_mps2
    }

    /// The mass the thrust is computed with now.
    pub fn mass_estimate_kg(&self) -> f64 {
        self.mass.mass_kg()
    }

    /// The collective thrust that rotor speeds deliver, on the nominal Eq 7.
    pub fn delivered_thrust_n(&self, rotor_speeds_radps: &[f64; 4]) -> f64 {
        self.design
            .mixer
            .allocation()
            .wrench(rotor_speeds_radps)
            .thrust_n
    }

    /// One update of the mass estimate at `dt_s` (see [`MassEstimator::update`]):
    /// `thrust_n` the rotors deliver, `specific_force_body_z_mps2` the
    /// accelerometer's body-z reading, `body_z_world` the body z axis in the world
    /// frame and `velocity_est_mps` the velocity estimate. The accelerometer also
    /// feels the drag, `−K v` (the nominal Eq 8 terms, wind unknown); its body-z
    /// part is added to the thrust so that a climb or a descent does not read as a
    /// mass change.
    pub fn update_mass_estimate(
        &mut self,
        dt_s: f64,
        thrust_n: f64,
        specific_force_body_z_mps2: f64,
        body_z_world: &Vector3<f64>,
        velocity_est_mps: &Vector3<f64>,
    ) {
        let drag_along_body_z_n = -self
            .design
            .drag
            .component_mul(velocity_est_mps)
            .dot(body_z_world);
        self.mass.update(
            dt_s,
            thrust_n + drag_along_body_z_n,
            specific_force_body_z_mps2,
            self.design.gravity_mps2,
        );
    }

    pub fn mixer(&self) -> &Mixer {
        &self.design.mixer
    }

    /// Largest horizontal acceleration the tilt limit allows at hover thrust.
    pub fn max_horizontal_accel_mps2(&self) -> f64 {
        self.design.gravity_mps2 * self.design.tan_max_tilt
    }

    /// The thrust force that realises `accel_cmd_mps2` on the nominal model
    /// (`m (a + g) + K v`, drag compensated from the velocity estimate), limited to
    /// the tilt and thrust envelope; vertical authority has priority over horizontal.
    pub fn thrust_world(
        &self,
        accel_cmd_mps2: &Vector3<f64>,
        velocity_est_mps: &Vector3<f64>,
    ) -> Vector3<f64> {
        let mass_kg = self.mass.mass_kg();
        let mut f = (accel_cmd_mps2 + Vector3::new(0.0, 0.0, self.design.gravity_mps2)) * mass_kg
            + self.design.drag.component_mul(velocity_est_mps);
        let fz_min = 0.1 * mass_kg * self.design.gravity_mps2;
        let fz_max = 0.95 * self.design.max_thrust_n;
        f.z = f.z.clamp(fz_min, fz_max);
        let horizontal_max =
            (f.z * self.design.tan_max_tilt).min((fz_max * fz_max - f.z * f.z).max(0.0).sqrt());
        let h = f.xy().norm();
        if h > horizontal_max {
            let s = horizontal_max / h;
            f.x *= s;
            f.y *= s;
        }
        f
    }

    /// Desired attitude: body z along the thrust, heading `yaw_rad`.
    pub fn setpoint(
        &self,
        accel_cmd_mps2: &Vector3<f64>,
        yaw_rad: f64,
        velocity_est_mps: &Vector3<f64>,
    ) -> AttitudeSetpoint {
        self.setpoint_heading(accel_cmd_mps2, &Heading::new(yaw_rad), velocity_est_mps)
    }

    /// [`Self::setpoint`] at a heading whose sine and cosine are already known
    /// (the same setpoint, bit for bit).
    pub fn setpoint_heading(
        &self,
        accel_cmd_mps2: &Vector3<f64>,
        heading: &Heading,
        velocity_est_mps: &Vector3<f64>,
    ) -> AttitudeSetpoint {
        let f = self.thrust_world(accel_cmd_mps2, velocity_est_mps);
        AttitudeSetpoint {
            world_from_body: attitude_from_thrust_heading(&f, heading),
            thrust_world_n: f,
            yaw_rad: heading.yaw_rad,
        }
    }

    /// Body torques of the SO(3) law for the current attitude, rates and the rotor
    /// speeds the motors report (the torque they deliver now is fed back).
    /// (Always inlined: into the AVX2 compilation of [`Self::rotor_commands`] too.)
    #[inline(always)]
    pub fn torque(
        &self,
        sp: &AttitudeSetpoint,
        world_from_body: &UnitQuaternion<f64>,
        body_rates_radps: &Vector3<f64>,
        rotor_speeds_radps: &[f64; 4],
    ) -> Vector3<f64> {
        let e_r = attitude_error(&sp.world_from_body, world_from_body);
        let iw = self.design.inertia.component_mul(body_rates_radps);
        let delivered = Vector3::from(
            self.design
                .mixer
                .allocation()
                .wrench(rotor_speeds_radps)
                .torque_body_nm,
        );
        let (kr, kw) = (&self.design.kr, &self.design.kw);
        let mut pd = -kr.component_mul(&e_r) - kw.component_mul(body_rates_radps);
        // Roll and pitch turn towards the setpoint no faster than the torque at
        // this collective can stop them at it (ArduPilot's square-root shaping):
        // the PD alone, on a large error at low collective, overshoots the tilt limit.
        let free = &self.design.shaping_free_error;
        if e_r.x.abs() > free[0] || e_r.y.abs() > free[1] {
            self.shape_rates(&mut pd, &e_r, sp, world_from_body, body_rates_radps);
        }
        pd - self.design.km.component_mul(&delivered) + body_rates_radps.cross(&iw)
    }

    /// The square-root shaping of the roll and pitch rates in the PD `pd`
    /// ([`Self::torque`]), on the axes whose error `e_r` it may bind on.
    #[cold]
    #[inline(never)]
    fn shape_rates(
        &self,
        pd: &mut Vector3<f64>,
        e_r: &Vector3<f64>,
        sp: &AttitudeSetpoint,
        world_from_body: &UnitQuaternion<f64>,
        body_rates_radps: &Vector3<f64>,
    ) {
        // The angular acceleration the rotors can give along the error's
        // direction (roll and pitch share the rotors).
        let norm = e_r.xy().norm();
        let (ux, uy) = (e_r.x / norm, e_r.y / norm);
        let j = &self.design.inertia;
        let collective_n = self.collective_n(sp, world_from_body);
        let most_radps2 = RATE_SHAPING_AUTHORITY_FRACTION
            * self
                .design
                .mixer
                .torque_authority_nm(collective_n, [j.x * ux, j.y * uy]);
        for axis in 0..2 {
            if e_r[axis].abs() <= self.design.shaping_free_error[axis] {
                continue;
            }
            let rate_radps = self.design.rate_per_error_per_s[axis] * e_r[axis];
            let share = e_r[axis].abs() / norm;
            let most_radps = (2.0 * most_radps2 * share * e_r[axis].abs()).sqrt();
            if rate_radps.abs() > most_radps {
                let wanted_radps = -most_radps * rate_radps.signum();
                pd[axis] = self.design.kw[axis] * (wanted_radps - body_rates_radps[axis]);
            }
        }
    }

    /// The collective thrust the attitude loop commands: the setpoint's thrust on
    /// the body z axis, at least the least collective.
    #[inline(always)]
    fn collective_n(&self, sp: &AttitudeSetpoint, world_from_body: &UnitQuaternion<f64>) -> f64 {
        let body_z = world_from_body * Vector3::z();
        sp.thrust_world_n
            .dot(&body_z)
            .max(MIN_COLLECTIVE_FRACTION * self.design.max_thrust_n)
    }

    skein_math::avx2_or_baseline! {
        /// Rotor speed commands for the current attitude, rates and rotor
        /// speeds; compiled for AVX2 too (skein_math::isa).
        pub fn rotor_commands(
            &self,
            sp: &AttitudeSetpoint,
            world_from_body: &UnitQuaternion<f64>,
            body_rates_radps: &Vector3<f64>,
            rotor_speeds_radps: &[f64; 4],
        ) -> MixerOutput => rotor_commands_avx2, rotor_commands_baseline
    }

    #[inline(always)]
    fn rotor_commands_baseline(
        &self,
        sp: &AttitudeSetpoint,
        world_from_body: &UnitQuaternion<f64>,
        body_rates_radps: &Vector3<f64>,
        rotor_speeds_radps: &[f64; 4],
    ) -> MixerOutput {
        let thrust_n = self.collective_n(sp, world_from_body);
        let torque = self.torque(sp, world_from_body, body_rates_radps, rotor_speeds_radps);
        self.design.mixer.mix(&Wrench {
            thrust_n,
            torque_body_nm: [torque.x, torque.y, torque.z],
        })
    }
}

/// The least collective thrust the attitude loop commands, a fraction of the
/// rotors' maximum: PX4's `MPC_THR_MIN` (default 0.12, the multicopter position
/// controller's minimum collective thrust). The thrust is the setpoint's
/// projection on the body z axis (Lee et al. 2010), which falls to zero as the
/// attitude error nears 90°; with PX4's default mixer ([`crate::params::Airmode::Off`])
/// the roll and pitch torque then gives way too, and a UAV thrown past 90° could not
/// turn back: the shipped `pair-bursty-30` flipped on seed 16 of 20. With the floor
/// every rotor keeps some range for the torque (docs/vehicles.md).
pub const MIN_COLLECTIVE_FRACTION: f64 = 0.12;

/// The share of the roll or pitch torque the rotors have at the commanded
/// collective that the attitude loop counts on to stop a rotation at its setpoint
/// (the rest covers the motor lag and the torque the rate damping takes).
pub const RATE_SHAPING_AUTHORITY_FRACTION: f64 = 0.3;

/// Where the design puts the third closed-loop pole, in units of the motor's own
/// pole 1/τ: 4 drives the torque loop four times faster than the bare motors (a
/// lead on the torque command). Measured (docs/robustness.md): r = 1 slowed the
/// iris's tracking pair to 0.065 m and r = 2 left it at 0.053 m against the 0.05 m
/// claim; r = 4 gives 0.049 m and lets the M300 class's PID cascade run at
/// ω_v = ω_inner/5 within the envelope. Beyond 4 the bandwidth gains under 1 %.
pub const MOTOR_POLE_RATIO: f64 = 4.0;

/// The motor lag the attitude design works against: the mean of the spin-up and
/// spin-down constants (a differential torque speeds one rotor pair up and slows
/// the other down).
pub fn motor_lag_s(v: &VehicleParams) -> f64 {
    0.5 * (v.motor_time_constant_up_s + v.motor_time_constant_down_s)
}

/// The closed roll/pitch loop of the design, `ω_n² p / ((s² + 2ζω_n s + ω_n²)(s + p))`, p = r/τ.
fn attitude_closed_loop_gain(wn: f64, zeta: f64, tau_s: f64, w: f64) -> f64 {
    let p = MOTOR_POLE_RATIO / tau_s;
    let second = ((wn * wn - w * w).powi(2) + (2.0 * zeta * wn * w).powi(2)).sqrt();
    let first = (p * p + w * w).sqrt();
    wn * wn * p / (second * first)
}

/// −3 dB bandwidth of the designed roll/pitch loop with motor lag `tau_s` (bisection
/// on the magnitude; the designed loop has no resonant peak above 1 for ζ ≥ 0.7).
pub fn attitude_bandwidth_radps(wn: f64, zeta: f64, tau_s: f64) -> f64 {
    let target = std::f64::consts::FRAC_1_SQRT_2;
    let (mut lo, mut hi) = (1e-6 * wn, 100.0 * wn + 100.0 / tau_s);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if attitude_closed_loop_gain(wn, zeta, tau_s, mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The inner loop's −3 dB bandwidth for a vehicle's constants (see
/// [`InnerLoop::bandwidth_radps`]).
pub fn inner_loop_bandwidth_radps(v: &VehicleParams) -> f64 {
    attitude_bandwidth_radps(
        v.attitude_natural_freq_radps,
        v.attitude_damping_ratio,
        motor_lag_s(v),
    )
}

/// Online estimate of the vehicle's effective mass: the thrust the rotors deliver
/// (rotor speeds through the nominal Eq 7) over the specific force the
/// accelerometer measures along body z, low-pass filtered over
/// [`MassEstimator::TIME_CONSTANT_S`] and held within
/// [`MassEstimator::RANGE`] × nominal. It updates only in flight with a usable
/// thrust (a vehicle on the ground reads gravity, not thrust). What it estimates is
/// the mass *as the nominal thrust coefficient sees it*, which is what the thrust
/// command needs: a weaker propeller looks like a heavier vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassEstimator {
    nominal_kg: f64,
    estimate_kg: f64,
}

impl MassEstimator {
    /// Filter time constant: slow against the outer loops (a velocity loop at
    /// ≤ 2.5 rad/s), fast against battery and payload changes.
    pub const TIME_CONSTANT_S: f64 = 1.5;
    /// The estimate stays within this range of the nominal mass.
    pub const RANGE: (f64, f64) = (0.5, 2.0);

    pub fn new(nominal_kg: f64) -> Self {
        Self {
            nominal_kg,
            estimate_kg: nominal_kg,
        }
    }

    pub fn mass_kg(&self) -> f64 {
        self.estimate_kg
    }

    /// One filter step: `thrust_n` delivered now, `specific_force_body_z_mps2` the
    /// accelerometer's body-z reading. Skipped when the reading is below 0.3 g (free
    /// fall, on the ground, or not a number).
    pub fn update(
        &mut self,
        dt_s: f64,
        thrust_n: f64,
        specific_force_body_z_mps2: f64,
        gravity_mps2: f64,
    ) {
        let reading_usable = specific_force_body_z_mps2 > 0.3 * gravity_mps2;
        if !reading_usable || !thrust_n.is_finite() || dt_s <= 0.0 || dt_s.is_nan() {
            return;
        }
        let (lo, hi) = Self::RANGE;
        let measured = (thrust_n / specific_force_body_z_mps2)
            .clamp(lo * self.nominal_kg, hi * self.nominal_kg);
        let k = 1.0 - (-dt_s / Self::TIME_CONSTANT_S).exp();
        self.estimate_kg += k * (measured - self.estimate_kg);
    }
}

/// Attitude whose body z axis is along `thrust_world` and whose ZYX yaw is exactly
/// `yaw_rad`: body x is taken perpendicular to the heading's lateral axis
/// `y_c = [−sin ψ, cos ψ, 0]`, so its horizontal projection points along the heading.
pub fn attitude_from_thrust(thrust_world: &Vector3<f64>, yaw_rad: f64) -> UnitQuaternion<f64> {
    attitude_from_thrust_heading(thrust_world, &Heading::new(yaw_rad))
}

/// A heading (ZYX yaw) with its sine and cosine, worked out once: every control
/// step flown at one heading needs them for its attitude setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heading {
    yaw_rad: f64,
    sin: f64,
    cos: f64,
}

impl Heading {
    pub fn new(yaw_rad: f64) -> Self {
        Self {
            yaw_rad,
            sin: yaw_rad.sin(),
            cos: yaw_rad.cos(),
        }
    }

    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }

    /// This heading if it is `yaw_rad` (bit for bit), else `yaw_rad`'s.
    pub fn at(self, yaw_rad: f64) -> Self {
        if self.yaw_rad.to_bits() == yaw_rad.to_bits() {
            self
        } else {
            Self::new(yaw_rad)
        }
    }
}

/// [`attitude_from_thrust`] at `heading`.
pub fn attitude_from_thrust_heading(
    thrust_world: &Vector3<f64>,
    heading: &Heading,
) -> UnitQuaternion<f64> {
    let zb = thrust_world.try_normalize(1e-9).unwrap_or_else(Vector3::z);
    let lateral = Vector3::new(-heading.sin, heading.cos, 0.0);
    let xb = lateral
        .cross(&zb)
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::x);
    let yb = zb.cross(&xb);
    let m = Matrix3::from_columns(&[xb, yb, zb]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// `e_R = ½ vee(R_dᵀ R − Rᵀ R_d)` (Lee et al. 2010), from the quaternions:
/// `R_dᵀ R` is the rotation of `q_e = q_d⁻¹ q = (w, v)`, whose antisymmetric
/// part `(R − Rᵀ)/2` is `2 w [v]×`, so `e_R = 2 w v` (one quaternion product in
/// place of two rotation matrices and two matrix products; the matrix form is
/// the test's reference).
pub fn attitude_error(desired: &UnitQuaternion<f64>, actual: &UnitQuaternion<f64>) -> Vector3<f64> {
    let e = desired.inverse() * actual;
    e.vector() * (2.0 * e.w)
}

/// Settling of the closed attitude loop after a step, on the full plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResponse {
    /// Time after which every stepped angle stays within 2 % of its step; None if it
    /// is still outside the band at the end of the test.
    pub settle_s: Option<f64>,
    /// Largest overshoot of the roll response, as a fraction of the step.
    pub roll_overshoot: f64,
}

/// The paper's Fig 6 test: from hover, command the attitude `target` and measure the
/// 2 %-band settling time of the closed loop (inner loop from `nominal`, plant from
/// `truth`), attitude loop at `inner_rate_hz`, plant at `plant_rate_hz`, for 6 s.
pub fn attitude_step_response(
    nominal: &VehicleParams,
    truth: &VehicleParams,
    gravity_mps2: f64,
    target: EulerZyx,
    plant_rate_hz: u32,
    inner_rate_hz: u32,
) -> Result<StepResponse, VehicleError> {
    let inner = InnerLoop::new(nominal, gravity_mps2)?;
    let plant = QuadrotorPlant::new(truth.clone(), gravity_mps2)?;
    let hover = truth.hover_rotor_speed_radps(gravity_mps2);
    let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, 100.0), 0.0, hover);
    let rd = skein_math::rotation::quaternion_world_from_body(&target);
    let lift = rd * Vector3::z();
    let sp = AttitudeSetpoint {
        world_from_body: rd,
        thrust_world_n: lift * (nominal.mass_kg * gravity_mps2 / lift.z),
        yaw_rad: target.yaw_rad,
    };
    let dt = 1.0 / plant_rate_hz as f64;
    let div = (plant_rate_hz / inner_rate_hz.max(1)).max(1) as usize;
    let band = |step: f64| (0.02 * step.abs()).max(1e-3);
    let bands = [
        band(target.roll_rad),
        band(target.pitch_rad),
        band(target.yaw_rad),
    ];
    let mut last_outside: f64 = 0.0;
    let mut outside_at_end = false;
    let mut roll_overshoot: f64 = 0.0;
    let mut cmd = PlantInput::default();
    let steps = 6 * plant_rate_hz as usize;
    for k in 0..steps {
        s = hold_attitude_step(&inner, &plant, &sp, &s, &mut cmd, k % div == 0, dt);
        let e = s.euler();
        let errs = [
            e.roll_rad - target.roll_rad,
            e.pitch_rad - target.pitch_rad,
            wrap_angle_rad(e.yaw_rad - target.yaw_rad),
        ];
        // Only the stepped axes count: the others see a coupling disturbance, not a step.
        let stepped = [target.roll_rad, target.pitch_rad, target.yaw_rad];
        if errs
            .iter()
            .zip(bands)
            .zip(stepped)
            .any(|((x, b), step)| step != 0.0 && x.abs() > b)
        {
            last_outside = (k + 1) as f64 * dt;
            outside_at_end = k + 1 == steps;
        }
        if target.roll_rad != 0.0 {
            roll_overshoot = roll_overshoot.max((e.roll_rad - target.roll_rad) / target.roll_rad);
        }
    }
    Ok(StepResponse {
        settle_s: (!outside_at_end).then_some(last_outside),
        roll_overshoot,
    })
}

/// One plant step of `inner` holding `sp` from `s`, the rotor commands `cmd`
/// renewed first where `renew` (the attitude loop's tick).
pub(crate) fn hold_attitude_step(
    inner: &InnerLoop,
    plant: &QuadrotorPlant,
    sp: &AttitudeSetpoint,
    s: &QuadState,
    cmd: &mut PlantInput,
    renew: bool,
    dt_s: f64,
) -> QuadState {
    if renew {
        cmd.rotor_speed_cmd_radps = inner
            .rotor_commands(
                sp,
                &s.world_from_body,
                &s.body_rates_radps,
                &s.rotor_speeds_radps,
            )
            .rotor_speed_cmd_radps;
    }
    plant.step(s, cmd, dt_s).0
}

/// The Fig 6 roll/pitch step used in summaries: roll 20°, pitch −15°.
pub const ROLL_PITCH_STEP: EulerZyx =
    EulerZyx::new(0.349_065_850_398_865_9, -0.261_799_387_799_149_4, 0.0);
/// The Fig 6 yaw step used in summaries: 60°.
pub const YAW_STEP: EulerZyx = EulerZyx::new(0.0, 0.0, 1.047_197_551_196_597_6);

#[path = "inner_lanes.rs"]
mod lanes;
pub use lanes::AttitudeInputs;

#[cfg(test)]
#[path = "inner_tests.rs"]
mod tests;
