use super::*;
use crate::engine::hover_line;
use crate::record::NullRecorder;
use crate::scenario::ControllerKind;
use crate::Simulation;
use nalgebra::Vector3;
use skein_vehicle::Preset;

/// One UAV of `preset` hovering at 10 m under PID, in `wind_mps` along x.
fn hover(preset: Preset, wind_mps: f64) -> Scenario {
    let mut s = hover_line(ControllerKind::PID, &[0.0], 10.0);
    s.vehicle_preset = preset;
    s.vehicle = preset.params();
    s.controller = crate::scenario::ControllerSpec::default_for(&s.vehicle);
    s.controller.kind = ControllerKind::PID;
    s.uavs[0].start_m = Vector3::new(0.0, 0.0, 10.0);
    s.disturbance.wind_mps = Vector3::new(wind_mps, 0.0, 0.0);
    s
}

/// The level airspeed a hovering quadrotor holds at its tilt limit, from the
/// force balance written out by hand: K v = m g tan θ (the thrust has the
/// weight's margin for it on every preset).
fn max_airspeed_by_hand(preset: Preset) -> f64 {
    let p = preset.params();
    p.mass_kg * 9.80665 * p.max_tilt_deg.to_radians().tan() / p.k1_n_s_per_m
}

/// The demand of the whole run (the largest of the three).
fn peak(s: &Scenario) -> EnvelopeDemand {
    *s.envelope_check().unwrap().peak()
}

#[test]
fn the_hover_envelope_is_the_tilt_limited_force_balance() {
    for preset in Preset::ALL {
        let env = hover(preset, 0.0).vehicle_envelope().unwrap();
        let by_hand = max_airspeed_by_hand(preset);
        assert!(
            (env.max_airspeed_mps - by_hand).abs() < 1e-9 * by_hand,
            "{preset:?}: {} against {by_hand}",
            env.max_airspeed_mps
        );
        assert!(env.max_thrust_n > env.weight_n, "{preset:?}");
    }
    // The iris holds 40 m/s; the M300 and the Crazyflie about 32 and 26 m/s.
    let iris = hover(Preset::Iris, 0.0).vehicle_envelope().unwrap();
    assert!((iris.max_airspeed_mps - 40.1).abs() < 0.1, "{iris:?}");
    // A heavier true vehicle has less to spare.
    let mut heavy = hover(Preset::Iris, 0.0);
    heavy.disturbance.mass_scale = 1.2;
    let heavier = heavy.vehicle_envelope().unwrap();
    assert!((heavier.weight_n / iris.weight_n - 1.2).abs() < 1e-12);
}

#[test]
fn a_wind_uses_its_share_of_the_envelope() {
    for preset in Preset::ALL {
        let top = max_airspeed_by_hand(preset);
        for share in [0.1, 0.5, 0.79, 0.81, 1.3] {
            let check = hover(preset, share * top).envelope_check().unwrap();
            let d = check.sustained;
            assert!((d.ratio - share).abs() < 1e-9, "{preset:?} {share}: {d:?}");
            assert_eq!(d.source, DemandSource::Wind);
            assert_eq!(d.within_margin(), share <= ENVELOPE_MARGIN, "{preset:?}");
            assert_eq!(check.beyond_margin().is_some(), share > ENVELOPE_MARGIN);
        }
    }
}

#[test]
fn a_line_faster_than_the_vehicle_names_the_leader_speed() {
    let mut s = hover(Preset::Crazyflie, 0.0);
    s.leader =
        skein_traj::Trajectory::line(Vector3::new(0.0, 0.0, 10.0), 25.0, 90.0, 12.5, 0.0).unwrap();
    s.duration_s = 60.0;
    s.sim.settle_s = 30.0;
    let check = s.envelope_check().unwrap();
    let d = check.beyond_margin().unwrap();
    assert_eq!(d.source.field(), "leader.speed_mps");
    // Cruising: the drag of 25 m/s against the Crazyflie's 25.9 m/s.
    assert!((d.ratio - 25.0 / max_airspeed_by_hand(Preset::Crazyflie)).abs() < 1e-9);
    assert!(d.describe("crazyflie").contains("leader.speed_mps"));
    // Its ramp asks more than the vehicle has (speed and acceleration together,
    // before the steady-state window): a warning.
    let ramp = check.saturating_transient().unwrap();
    assert!(
        ramp.t_s < 12.5 && ramp.reference_accel_mps2 > 0.5,
        "{ramp:?}"
    );
    // The iris flies the same line with most of its force to spare.
    s.vehicle_preset = Preset::Iris;
    s.vehicle = Preset::Iris.params();
    let check = s.envelope_check().unwrap();
    assert!(check.beyond_margin().is_none(), "{check:?}");
    assert!(check.sustained.ratio < 0.7, "{check:?}");
}

#[test]
fn a_circle_adds_its_centripetal_acceleration() {
    let mut s = hover(Preset::Iris, 0.0);
    // 10 m/s on a 5 m circle: 20 m/s² inwards, with the drag of 10 m/s across it.
    s.leader =
        skein_traj::Trajectory::circle(Vector3::new(0.0, 0.0, 10.0), 5.0, 10.0, 0.0, 2.0, 0.0)
            .unwrap();
    s.duration_s = 30.0;
    s.sim.settle_s = 10.0;
    let check = s.envelope_check().unwrap();
    let d = check.steady_window;
    let p = Preset::Iris.params();
    let by_hand = (p.mass_kg * 20.0).hypot(p.k1_n_s_per_m * 10.0);
    assert!(
        (d.horizontal_force_n - by_hand).abs() < 1e-6 * by_hand,
        "{d:?}"
    );
    assert!((d.reference_accel_mps2 - 20.0).abs() < 1e-6);
    assert_eq!(
        check.beyond_margin().unwrap().source.field(),
        "leader.radius_m"
    );
    // Without the turn the speed alone is well inside.
    assert!(check.sustained.within_margin());
}

#[test]
fn gusts_and_noise_count_at_three_sigma() {
    let calm = peak(&hover(Preset::Iris, 0.0));
    assert_eq!(calm.ratio, 0.0);
    let mut s = hover(Preset::Iris, 0.0);
    s.disturbance.turbulence = TurbulenceSeverity::Severe;
    let d = peak(&s);
    assert_eq!(d.source, DemandSource::Turbulence);
    let sigma = DrydenScales::low_altitude(TurbulenceSeverity::Severe, 10.0).sigma_u_mps;
    let by_hand = 0.26 * 3.0 * sigma;
    assert!((d.horizontal_force_n - by_hand).abs() < 1e-9, "{d:?}");
    s.disturbance.turbulence = TurbulenceSeverity::None;
    s.disturbance.accel_noise_mps2 = 1.0;
    let d = peak(&s);
    assert_eq!(d.source, DemandSource::AccelNoise);
    assert!((d.horizontal_force_n - 1.52 * 3.0).abs() < 1e-9);
}

#[test]
fn the_double_integrator_has_no_envelope() {
    let mut s = hover(Preset::Iris, 100.0);
    s.sim.plant = PlantKind::DoubleIntegrator;
    assert!(s.envelope_check().is_none());
}

/// The steady-state horizontal error of `s` flown for 30 s (settled after 20 s).
fn flown_error_m(mut s: Scenario) -> f64 {
    s.duration_s = 30.0;
    s.sim.settle_s = 20.0;
    s.sim.allow_beyond_envelope = true;
    let summary = Simulation::new(s)
        .unwrap()
        .run(&mut NullRecorder, |_| true)
        .unwrap();
    summary.uavs[0].formation_error_final_m
}

/// The simulator, an independent model of the same physics (the rotors, the mixer
/// and the inner loop's tilt clamp), agrees with the envelope: the iris holds its
/// position in a wind at 70 % of the envelope and is blown off it at 115 %.
#[test]
fn the_simulated_vehicle_holds_inside_the_envelope_and_not_beyond() {
    let top = max_airspeed_by_hand(Preset::Iris);
    // Noise-free, the hover at 70 % holds to micrometres (2.5e-6 m measured).
    let inside = flown_error_m(hover(Preset::Iris, 0.7 * top));
    assert!(inside < 1e-5, "at 70 %: {inside} m");
    // At 115 % it is blown off until the divergence bound (20 m) ends the run.
    let beyond = flown_error_m(hover(Preset::Iris, 1.15 * top));
    assert!(beyond > 19.0, "at 115 %: {beyond} m");
}
