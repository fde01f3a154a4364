//! Tests of the inner loop ([`super`]).

use super::*;
use crate::params::Preset;
use skein_math::STANDARD_GRAVITY_MPS2 as G;

proptest::proptest! {
    /// The quaternion form of the attitude error is Lee et al.'s matrix form.
    #[test]
    fn the_attitude_error_is_lee_s_matrix_form(
        a in proptest::array::uniform4(-1.0f64..1.0),
        b in proptest::array::uniform4(-1.0f64..1.0),
    ) {
        let quat = |c: [f64; 4]| {
            let q = nalgebra::Quaternion::new(c[0], c[1], c[2], c[3]);
            proptest::prop_assume!(q.norm() > 0.1);
            Ok(UnitQuaternion::from_quaternion(q))
        };
        let (qd, q) = (quat(a)?, quat(b)?);
        let (rd, r) = (qd.to_rotation_matrix(), q.to_rotation_matrix());
        let (rd, r) = (rd.matrix(), r.matrix());
        let reference: Vector3<f64> =
            skein_math::rotation::vee(&(rd.transpose() * r - r.transpose() * rd)) * 0.5;
        let e = attitude_error(&qd, &q);
        proptest::prop_assert!((e - reference).norm() < 1e-14, "{e} against {reference}");
    }
}

#[test]
fn hover_command_gives_level_attitude_and_weight() {
    let p = Preset::Iris.params();
    let inner = InnerLoop::new(&p, G).unwrap();
    let sp = inner.setpoint(&Vector3::zeros(), 0.4, &Vector3::zeros());
    let e = EulerZyx::from_quaternion(&sp.world_from_body);
    assert!(e.roll_rad.abs() < 1e-12 && e.pitch_rad.abs() < 1e-12);
    assert!((e.yaw_rad - 0.4).abs() < 1e-12);
    assert!((sp.thrust_world_n.z - p.mass_kg * G).abs() < 1e-9);
}

#[test]
fn desired_attitude_keeps_the_commanded_yaw_when_tilted() {
    for (fx, fy, yaw) in [(3.0, -2.0, 0.7), (-4.0, 1.0, -2.5), (0.0, 5.0, 3.0)] {
        let q = attitude_from_thrust(&Vector3::new(fx, fy, 12.0), yaw);
        let e = EulerZyx::from_quaternion(&q);
        assert!(
            wrap_angle_rad(e.yaw_rad - yaw).abs() < 1e-12,
            "{e:?} vs {yaw}"
        );
        let z = q * Vector3::z();
        assert!((z - Vector3::new(fx, fy, 12.0).normalize()).norm() < 1e-12);
    }
}

/// A heading kept from step to step gives the setpoint a fresh one gives, bit
/// for bit, and is refreshed when the yaw moves by as little as one ulp.
#[test]
fn a_kept_heading_gives_the_setpoint_of_a_fresh_one() {
    let p = Preset::Iris.params();
    let inner = InnerLoop::new(&p, G).unwrap();
    let mut heading = Heading::new(0.0);
    for (k, yaw) in [
        0.0,
        0.0,
        0.7,
        0.7,
        f64::from_bits(0.7f64.to_bits() + 1),
        -2.5,
        -0.0,
    ]
    .into_iter()
    .enumerate()
    {
        heading = heading.at(yaw);
        assert_eq!(heading.yaw_rad().to_bits(), yaw.to_bits());
        assert_eq!(heading, Heading::new(yaw));
        let accel = Vector3::new(0.3 * k as f64, -0.2, 0.1);
        let velocity = Vector3::new(1.0, 0.5, -0.1);
        let kept = inner.setpoint_heading(&accel, &heading, &velocity);
        let fresh = inner.setpoint(&accel, yaw, &velocity);
        assert_eq!(
            kept.world_from_body.coords.map(f64::to_bits),
            fresh.world_from_body.coords.map(f64::to_bits)
        );
        assert_eq!(kept.thrust_world_n, fresh.thrust_world_n);
        assert_eq!(kept.yaw_rad.to_bits(), fresh.yaw_rad.to_bits());
    }
}

/// A UAV thrown past 90° from its setpoint keeps the least collective and
/// with it torque to turn back, with PX4's default mixer on every preset
/// (the projected thrust alone would be zero, and the torque with it).
#[test]
fn a_uav_thrown_past_90_degrees_keeps_torque_to_turn_back() {
    for preset in Preset::ALL {
        let p = preset.params();
        assert_eq!(p.airmode, crate::params::Airmode::Off);
        let inner = InnerLoop::new(&p, G).unwrap();
        let sp = inner.setpoint(&Vector3::zeros(), 0.0, &Vector3::zeros());
        let rolled = UnitQuaternion::from_euler_angles(2.2, 0.0, 0.0);
        let hover = (p.mass_kg * G / (4.0 * p.thrust_coeff_n_per_radps2)).sqrt();
        let out = inner.rotor_commands(&sp, &rolled, &Vector3::zeros(), &[hover; 4]);
        let w = inner
            .mixer()
            .allocation()
            .wrench(&out.rotor_speed_cmd_radps);
        let floor = MIN_COLLECTIVE_FRACTION * inner.design.max_thrust_n;
        assert!(w.thrust_n >= floor * (1.0 - 1e-9), "{preset:?}: {w:?}");
        assert!(
            w.torque_body_nm[0] < -0.05 * floor * p.arm_length_m,
            "{preset:?}: no torque back towards level: {w:?}"
        );
    }
}

/// Largest tilt (deg) a vehicle reaches when, level and at rest, it is asked
/// for `tilt_deg` of roll and pitch together at `collective` times its weight
/// (the heavy corner of the robustness grid: mass and inertia 1.2).
fn peak_tilt_deg(preset: Preset, tilt_deg: f64, collective: f64) -> f64 {
    let p = preset.params();
    let mut truth = p.clone();
    truth.mass_kg *= 1.2;
    truth.ixx_kg_m2 *= 1.2;
    truth.iyy_kg_m2 *= 1.2;
    let inner = InnerLoop::new(&p, G).unwrap();
    let plant = QuadrotorPlant::new(truth.clone(), G).unwrap();
    let hover = truth.hover_rotor_speed_radps(G);
    let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, 100.0), 0.0, hover);
    let half = (tilt_deg.to_radians().cos().sqrt()).acos();
    let rd = UnitQuaternion::from_euler_angles(half, -half, 0.0);
    let sp = AttitudeSetpoint {
        world_from_body: rd,
        thrust_world_n: rd * Vector3::z() * (collective * p.mass_kg * G),
        yaw_rad: 0.0,
    };
    let mut cmd = PlantInput::default();
    let mut peak: f64 = 0.0;
    for k in 0..2000 {
        s = hold_attitude_step(&inner, &plant, &sp, &s, &mut cmd, k % 2 == 0, 1e-3);
        peak = peak.max((s.world_from_body * Vector3::z()).z.acos().to_degrees());
    }
    peak
}

/// A large tilt asked at low collective (a climb braking hard: the shipped pairs'
/// take-off) stays near the tilt asked on every preset: the rate towards it is
/// shaped by the torque there is to stop it. Without the shaping the iris
/// reached 53° on a 35° command in `pair-hover-self`, and a heavy iris in the
/// paper's field sank in the overshoot and hit a column.
#[test]
fn a_hard_tilt_at_low_collective_does_not_overshoot() {
    // Measured: the iris 38.3° at 0.4 of its weight (44.7° unshaped), every
    // other case 35.7–37.4° (docs/vehicles.md, "Turning no faster than it can stop").
    for preset in Preset::ALL {
        for collective in [0.4, 1.0] {
            let peak = peak_tilt_deg(preset, 35.0, collective);
            assert!(
                peak < 39.0,
                "{preset:?} at {collective} of its weight: {peak:.2}° on a 35° command"
            );
        }
    }
}

#[test]
fn tilt_limit_is_respected() {
    let p = Preset::Iris.params();
    let inner = InnerLoop::new(&p, G).unwrap();
    let sp = inner.setpoint(&Vector3::new(50.0, 0.0, 0.0), 0.0, &Vector3::zeros());
    let tilt = sp
        .thrust_world_n
        .xy()
        .norm()
        .atan2(sp.thrust_world_n.z)
        .to_degrees();
    assert!(tilt <= p.max_tilt_deg + 1e-9, "{tilt}");
}

#[test]
fn roll_and_pitch_steps_settle_within_3_s_on_both_presets() {
    for preset in Preset::ALL {
        let p = preset.params();
        let r = attitude_step_response(&p, &p, G, ROLL_PITCH_STEP, 1000, 500).unwrap();
        let t = r.settle_s.expect("settles");
        assert!(
            t > 0.05 && t < 3.0,
            "{}: roll/pitch settle {t} s",
            preset.name()
        );
        assert!(
            r.roll_overshoot < 0.15,
            "{}: overshoot {}",
            preset.name(),
            r.roll_overshoot
        );
        // Still within the claim with the model errors of the example scenario.
        let mut truth = p.clone();
        truth.mass_kg *= 1.1;
        truth.ixx_kg_m2 *= 1.2;
        truth.iyy_kg_m2 *= 1.2;
        let r = attitude_step_response(&p, &truth, G, ROLL_PITCH_STEP, 1000, 500).unwrap();
        assert!(
            r.settle_s.expect("settles") < 3.0,
            "{}: mismatched roll/pitch settle {:?} s",
            preset.name(),
            r.settle_s
        );
    }
}

#[test]
fn an_unstable_attitude_loop_never_settles() {
    let mut p = Preset::Iris.params();
    p.attitude_natural_freq_radps = 300.0;
    p.attitude_damping_ratio = 0.05;
    let r = attitude_step_response(&p, &p, G, ROLL_PITCH_STEP, 1000, 500).unwrap();
    assert_eq!(r.settle_s, None);
}

#[test]
fn yaw_step_converges_within_2_s_on_both_presets() {
    for preset in Preset::ALL {
        let p = preset.params();
        let r = attitude_step_response(&p, &p, G, YAW_STEP, 1000, 500).unwrap();
        let t = r.settle_s.expect("settles");
        assert!(t > 0.05 && t < 2.0, "{}: yaw settle {t} s", preset.name());
    }
}

proptest::proptest! {
    /// The attitude loop's rotor commands compiled for AVX2 are the baseline's
    /// bit for bit (skein_math::isa), on every preset, far from the setpoint
    /// and near it, rotors saturated or not.
    #[test]
    fn rotor_commands_are_the_same_bits_in_both_compilations(
        preset in 0usize..3,
        accel in proptest::array::uniform3(-8.0f64..8.0),
        yaw in -3.2f64..3.2,
        attitude in proptest::array::uniform4(-1.0f64..1.0),
        rates in proptest::array::uniform3(-6.0f64..6.0),
        rotor_fraction in proptest::array::uniform4(0.0f64..1.2),
    ) {
        let p = [Preset::Iris, Preset::M300, Preset::Crazyflie][preset].params();
        let inner = InnerLoop::new(&p, G).unwrap();
        let sp = inner.setpoint(&Vector3::from(accel), yaw, &Vector3::zeros());
        let q = nalgebra::Quaternion::new(attitude[0], attitude[1], attitude[2], attitude[3]);
        proptest::prop_assume!(q.norm() > 0.1);
        let q = UnitQuaternion::from_quaternion(q);
        let hover = p.hover_rotor_speed_radps(G);
        let rotors = rotor_fraction.map(|f| f * 2.0 * hover);
        let rates = Vector3::from(rates);
        let bits = |m: &MixerOutput| {
            (
                m.rotor_speed_cmd_radps.map(f64::to_bits),
                m.roll_pitch_scale.to_bits(),
                m.yaw_scale.to_bits(),
                m.thrust_clipped,
            )
        };
        let baseline = inner.rotor_commands_baseline(&sp, &q, &rates, &rotors);
        proptest::prop_assert_eq!(bits(&inner.rotor_commands(&sp, &q, &rates, &rotors)), bits(&baseline));
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, checked just above.
            let avx2 = unsafe { inner.rotor_commands_avx2(&sp, &q, &rates, &rotors) };
            proptest::prop_assert_eq!(bits(&avx2), bits(&baseline));
        }
    }
}
