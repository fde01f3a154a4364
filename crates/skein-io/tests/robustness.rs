//! The inner loop across the robustness envelope (docs/robustness.md): every
//! preset on the position PID, hover and line with cross wind and 1 cm noise, at
//! the corners of the mass and inertia range. The full grid is a documented
//! `skein sweep`; these are its worst corners.

mod common;

fn corner(file: &str, mass_scale: f64, inertia_scale: f64) -> (f64, bool) {
    let mut scenario = common::load(file);
    scenario.disturbance.mass_scale = mass_scale;
    scenario.disturbance.inertia_scale = inertia_scale;
    let s = common::run(scenario);
    assert_eq!(
        s.status, "completed",
        "{file} mass {mass_scale} inertia {inertia_scale}"
    );
    let u = &s.uavs[0];
    (u.formation_error_ss_max_m.unwrap(), u.converged)
}

#[test]
fn every_preset_holds_5_cm_on_the_pid_at_the_corners_of_the_envelope() {
    for preset in ["iris", "m300", "crazyflie"] {
        for shape in ["hover", "line"] {
            let file = format!("robustness/{preset}-pid-{shape}.toml");
            for (mass, inertia) in [(0.8, 1.25), (1.2, 0.8), (0.9, 1.0)] {
                let (ss_max, converged) = corner(&file, mass, inertia);
                assert!(
                    ss_max < 0.05 && converged,
                    "{file} mass {mass} inertia {inertia}: {ss_max} m"
                );
            }
        }
    }
}

#[test]
fn the_attitude_steps_settle_across_the_inertia_range_on_every_preset() {
    use skein_vehicle::inner::{attitude_step_response, ROLL_PITCH_STEP, YAW_STEP};
    for preset in skein_vehicle::Preset::ALL {
        let nominal = preset.params();
        for scale in [0.8, 1.0, 1.25] {
            let mut truth = nominal.clone();
            truth.ixx_kg_m2 *= scale;
            truth.iyy_kg_m2 *= scale;
            truth.izz_kg_m2 *= scale;
            let g = 9.806_65; // standard gravity
            let rp = attitude_step_response(&nominal, &truth, g, ROLL_PITCH_STEP, 1000, 500)
                .unwrap()
                .settle_s;
            let yaw = attitude_step_response(&nominal, &truth, g, YAW_STEP, 1000, 500)
                .unwrap()
                .settle_s;
            let name = preset.name();
            assert!(
                rp.is_some_and(|t| t < 3.0),
                "{name} ×{scale}: roll/pitch {rp:?}"
            );
            assert!(yaw.is_some_and(|t| t < 2.0), "{name} ×{scale}: yaw {yaw:?}");
        }
    }
}
