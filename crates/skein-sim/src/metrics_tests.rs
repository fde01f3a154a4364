use super::*;

const STEP: Option<AttitudeStepTest> = Some(AttitudeStepTest {
    roll_pitch_settle_s: Some(0.5),
    yaw_settle_s: Some(0.9),
});

fn sample(t: f64, e: f64) -> MetricSample {
    MetricSample {
        t_s: t,
        formation_error_m: e,
        roll_pitch_error_rad: Some(0.0),
        yaw_in_band: true,
        tilt_cos: 1.0,
    }
}

#[test]
fn convergence_is_the_start_of_the_final_stay_below_threshold() {
    let mut m = UavMetrics::new(1, 1.0, 0.1, STEP);
    for (k, e) in [0.5, 0.3, 0.05, 0.2, 0.08, 0.07, 0.06].iter().enumerate() {
        m.observe(&sample(k as f64 * 0.1, *e));
    }
    let s = m.summary();
    assert!((s.convergence_time_s.unwrap() - 0.4).abs() < 1e-12);
    assert_eq!(s.formation_error_ss_max_m, None);
    let mut m = UavMetrics::new(1, 0.0, 0.1, STEP);
    m.observe(&sample(0.0, 0.01));
    m.observe(&sample(0.1, 0.5));
    assert_eq!(m.summary().convergence_time_s, None);
}

#[test]
fn steady_state_window_starts_at_settle() {
    let mut m = UavMetrics::new(1, 0.2, 0.1, None);
    for (k, e) in [1.0, 1.0, 0.03, 0.04].iter().enumerate() {
        m.observe(&sample(k as f64 * 0.1, *e));
    }
    let s = m.summary();
    assert_eq!(s.formation_error_ss_max_m, Some(0.04));
    assert!(
        (s.formation_error_ss_rms_m.unwrap()
            - (0.5f64 * (0.03f64.powi(2) + 0.04f64.powi(2))).sqrt())
        .abs()
            < 1e-12
    );
    assert_eq!(s.roll_pitch_settle_s, None);
    assert_eq!(s.attitude_error_ss_max_deg, Some(0.0));
}

/// The band test without `atan2` agrees with the exact one: on random
/// attitudes and references, and at the band's edge (within a few 1e-9 of
/// it, on either side, and within a few ulps, where it must fall back to the
/// exact form).
#[test]
fn the_yaw_band_is_decided_as_the_euler_angles_decide_it() {
    use nalgebra::UnitQuaternion;
    use skein_math::rotation::{wrap_angle_rad, EulerZyx};
    let exact = |r: &nalgebra::Matrix3<f64>, yaw_ref: f64| {
        wrap_angle_rad(EulerZyx::yaw_of(r) - yaw_ref).abs() <= ATTITUDE_BAND_RAD
    };
    assert_eq!(SIN_BAND, ATTITUDE_BAND_RAD.sin());
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move |lo: f64, hi: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut inside, mut outside) = (0, 0);
    let mut cached = UavMetrics::new(1, 0.0, 0.1, None);
    for k in 0..20_000 {
        let yaw_ref = uniform(-20.0, 20.0);
        let yaw = if k % 2 == 0 {
            uniform(-4.0, 4.0)
        } else {
            // At the edge: the band's width from the reference, ± a few 1e-9
            // (decided fast) or ± a few ulps (left to the exact form).
            let side = if k % 4 == 1 { 1.0 } else { -1.0 };
            let off = if k % 8 < 4 { 4e-9 } else { 4e-15 };
            yaw_ref + side * ATTITUDE_BAND_RAD * (1.0 + uniform(-off, off))
        };
        let (roll, pitch) = (uniform(-1.4, 1.4), uniform(-1.4, 1.4));
        let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let r = q.to_rotation_matrix();
        let want = exact(r.matrix(), yaw_ref);
        assert_eq!(
            yaw_in_band(r.matrix(), yaw_ref),
            want,
            "yaw {yaw}, ref {yaw_ref}"
        );
        // A UAV's metrics keep the reference's sine and cosine: the same answer
        // with the reference new, held, and back after another.
        for held in [yaw_ref, yaw_ref, yaw_ref + 1.0, yaw_ref] {
            let want = exact(r.matrix(), held);
            assert_eq!(cached.yaw_in_band(r.matrix(), held), want, "ref {held}");
        }
        if want {
            inside += 1;
        } else {
            outside += 1;
        }
    }
    assert!(
        inside > 1000 && outside > 1000,
        "{inside} inside, {outside} outside"
    );
}

/// The roll and pitch error with one `atan2` agrees with the error of the whole
/// Euler angles (each difference wrapped): on random attitudes and setpoints,
/// near level and across the roll's ±π seam, within a few ulps of π.
#[test]
fn the_roll_pitch_error_is_the_euler_angles_error() {
    use nalgebra::UnitQuaternion;
    use skein_math::rotation::{wrap_angle_rad, EulerZyx};
    let euler = |r: &nalgebra::Matrix3<f64>, c: &nalgebra::Matrix3<f64>| {
        wrap_angle_rad(EulerZyx::roll_of(r) - EulerZyx::roll_of(c))
            .abs()
            .max(wrap_angle_rad(EulerZyx::pitch_of(r) - EulerZyx::pitch_of(c)).abs())
    };
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move |lo: f64, hi: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut worst: f64 = 0.0;
    for k in 0..20_000 {
        let spread = match k % 3 {
            0 => 0.05,
            1 => 1.5,
            _ => 3.1,
        };
        let mut angles = || {
            (
                uniform(-spread, spread),
                uniform(-1.5, 1.5).min(spread),
                uniform(-4.0, 4.0),
            )
        };
        let (r0, p0, y0) = angles();
        let (r1, p1, y1) = angles();
        // Every fifth pair straddles the roll's seam at ±π.
        let (r0, r1) = if k % 5 == 0 {
            (3.1 + 0.04 * r0.signum(), -3.1 - 0.04 * r1.signum())
        } else {
            (r0, r1)
        };
        let a = UnitQuaternion::from_euler_angles(r0, p0, y0).to_rotation_matrix();
        let b = UnitQuaternion::from_euler_angles(r1, p1, y1).to_rotation_matrix();
        let (want, got) = (
            euler(a.matrix(), b.matrix()),
            roll_pitch_error_rad(a.matrix(), b.matrix()),
        );
        worst = worst.max((got - want).abs());
        // Measured: 1.4e-15 at worst (the wrap's rounding of the old form).
        assert!(
            (got - want).abs() <= 4.0 * f64::EPSILON * std::f64::consts::PI,
            "k {k}: {got} against {want}"
        );
    }
    assert!(
        worst > 0.0,
        "the two forms should differ somewhere in their last digits"
    );
    // Level attitudes and equal ones: exactly zero.
    let level = nalgebra::Matrix3::identity();
    assert_eq!(roll_pitch_error_rad(&level, &level), 0.0);
}
