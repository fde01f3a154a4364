//! The inner loop across the robustness envelope (docs/robustness.md): every
//! preset on the position PID, hover and line with cross wind and 1 cm noise, at
//! the corners of the mass and inertia range. The full grid is a documented
//! `skein sweep`; these are its worst corners.

use skein_sim::{ChosenGain, ObserverInput, Outcome};
mod common;

fn corner(file: &str, mass_scale: f64, inertia_scale: f64) -> (f64, bool) {
    let mut scenario = common::load(file);
    scenario.disturbance.mass_scale = mass_scale;
    scenario.disturbance.inertia_scale = inertia_scale;
    let s = common::run(scenario);
    assert_eq!(
        s.status,
        Outcome::Completed,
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

/// The shipped hover pair's text on another preset, with lines dropped.
fn pair_on(preset: &str, drop: &[&str], mass_scale: f64) -> String {
    let text =
        std::fs::read_to_string(common::scenarios_dir().join("pair-hover-self.toml")).unwrap();
    text.lines()
        .filter(|l| !drop.iter().any(|d| l.starts_with(d)))
        .map(|l| match l {
            l if l.starts_with("preset") => format!("preset = \"{preset}\""),
            l if l.starts_with("mass_scale") => format!("mass_scale = {mass_scale}"),
            l => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_m300_pair_flies_the_design_chosen_for_it() {
    for (mass, bound) in [(1.0, 0.03), (0.8, 0.05), (1.2, 0.05)] {
        let text = pair_on("m300", &["q_weight", "eta1"], mass);
        let scenario =
            skein_io::parse_scenario(&text, std::path::Path::new("m300-pair.toml")).unwrap();
        let s = common::run(scenario);
        assert_eq!(s.status, Outcome::Completed, "mass {mass}");
        let f = s.formation.as_ref().unwrap();
        assert_eq!(f.chosen_gains, [ChosenGain::QWeight, ChosenGain::Eta1]);
        assert_eq!(f.observer_input, ObserverInput::Realised);
        assert!(f.min_damping.unwrap() >= skein_formation::design::MIN_DAMPING - 1e-9);
        assert!(f.separation_ratio.unwrap() > 1.0);
        let worst = f.formation_error_ss_max_m.unwrap();
        assert!(worst < bound, "mass {mass}: {worst} m");
    }
}

/// The error a scenario text is refused with, by the parser or the engine.
fn refusal(text: &str) -> String {
    match skein_io::parse_scenario(text, std::path::Path::new("m300-q16.toml")) {
        Err(e) => e.to_string(),
        Ok(s) => match skein_sim::Simulation::new(s) {
            Err(e) => format!("{}: {}", e.field, e.message),
            Ok(_) => panic!("accepted"),
        },
    }
}

#[test]
fn q_16_kept_on_the_m300_is_refused_on_the_whole_loop_and_flies_when_allowed() {
    // The second case: either it flies within 0.05 m or it is refused.
    // With the commanded-input observer the disturbance state compensates part
    // of the 12.8 rad/s inner loop's lag, but the whole loop (lag, observer,
    // consensus) keeps only damping 0.048: refused, naming q_weight. Allowed
    // anyway, it flies, lightly damped (docs/robustness.md: 0.019 m at 13.6
    // messages per UAV per second against 10 on the iris).
    let commanded = |mass: f64| {
        pair_on("m300", &["eta1"], mass).replace(
            "[controller]",
            "[controller]\nobserver_input = \"commanded\"",
        )
    };
    let err = refusal(&commanded(1.0));
    assert!(err.contains("controller.q_weight"), "{err}");
    assert!(
        err.contains("observer input commanded) has damping 0.048"),
        "{err}"
    );
    for mass in [0.8, 1.0, 1.2] {
        let text =
            commanded(mass).replace("[controller]", "[controller]\nallow_fast_design = true");
        let s = common::run(
            skein_io::parse_scenario(&text, std::path::Path::new("m300-q16.toml")).unwrap(),
        );
        assert_eq!(s.status, Outcome::Completed, "mass {mass}");
        let f = s.formation.as_ref().unwrap();
        assert_eq!(f.observer_input, ObserverInput::Commanded);
        assert!(f.chosen_gains == [ChosenGain::Eta1], "{:?}", f.chosen_gains);
        let worst = f.formation_error_ss_max_m.unwrap();
        assert!(worst < 0.05, "mass {mass}: {worst} m");
    }
}

#[test]
fn a_commanded_observer_too_fast_for_the_inner_loop_is_refused_naming_the_input() {
    // The iris pair at ω_o = 8 passes the separation ratio (2.81 ≥ 2.5) but its
    // observer's disturbance loop leaves the whole loop at damping 0.075 (it flies
    // at 21 messages per UAV per second, a limit cycle of the triggered loop).
    let text = pair_on("iris", &["eta1"], 1.0)
        .replace("observer_omega_rad_s = 4.0", "observer_omega_rad_s = 8.0")
        .replace(
            "[controller]",
            "[controller]\nobserver_input = \"commanded\"",
        );
    let err = refusal(&text);
    assert!(err.contains("controller.observer_input"), "{err}");
    assert!(err.contains("damping 0.075"), "{err}");
    assert!(err.contains("with the realised input: 0.261"), "{err}");
}

#[test]
fn a_design_too_fast_for_the_vehicle_is_refused_with_its_numbers() {
    // q_weight = 16 on the realised-input observer (the default): the damping of
    // the formation loop through the inner lag refuses it, and the message
    // carries the numbers.
    let text = pair_on("m300", &["eta1"], 1.0);
    let err = refusal(&text);
    assert!(err.contains("controller.q_weight"), "{err}");
    assert!(err.contains("12.76 rad/s inner loop"), "{err}");
    assert!(err.contains("separation 0.96"), "{err}");
    assert!(err.contains("damping 0.016"), "{err}");
    // On the commanded observer, an observer too fast for the inner loop.
    let fast_observer = pair_on("m300", &["eta1"], 1.0)
        .replace("observer_omega_rad_s = 4.0", "observer_omega_rad_s = 6.0")
        .replace(
            "[controller]",
            "[controller]\nobserver_input = \"commanded\"",
        );
    let err = refusal(&fast_observer);
    assert!(err.contains("controller.observer_omega_rad_s"), "{err}");
    assert!(err.contains("ratio 2.13"), "{err}");
    // allow_fast_design flies it, with a warning in the summary.
    let text = text.replace("[controller]", "[controller]\nallow_fast_design = true");
    let mut scenario =
        skein_io::parse_scenario(&text, std::path::Path::new("m300-q16.toml")).unwrap();
    scenario.duration_s = 5.0;
    scenario.sim.settle_s = 1.0;
    let s = common::run(scenario);
    assert!(
        s.warnings.iter().any(|w| w.contains("damping")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn a_late_position_measurement_is_compensated_on_every_preset() {
    // 20 ms latency on an 8 m/s line: uncompensated, the vehicle would fly v·τ =
    // 0.16 m ahead of where it thinks it is.
    for preset in ["iris", "m300", "crazyflie"] {
        let file = format!("robustness/{preset}-pid-line.toml");
        let mut scenario = common::load(&file);
        scenario.disturbance.position_latency_ms = 20.0;
        scenario.disturbance.mass_scale = 0.8;
        scenario.disturbance.inertia_scale = 1.25;
        let s = common::run(scenario);
        assert_eq!(s.status, Outcome::Completed, "{file}");
        let worst = s.uavs[0].formation_error_ss_max_m.unwrap();
        assert!(worst < 0.05, "{file}: {worst} m");
    }
    let mut scenario = common::load("robustness/iris-pid-line.toml");
    scenario.disturbance.position_latency_ms = 2000.0;
    let err = scenario.validate().unwrap_err();
    assert_eq!(err.field, "disturbance.position_latency_ms");
}

#[test]
fn on_the_analysis_model_an_omitted_eta1_still_meets_the_gain_condition() {
    let text = std::fs::read_to_string(common::scenarios_dir().join("ring5-hover-self.toml"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("eta1") && !l.starts_with("q_weight"))
        .map(|l| {
            if l.starts_with("plant = ") {
                "plant = \"double-integrator\"".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let scenario = skein_io::parse_scenario(&text, std::path::Path::new("ring5-di.toml")).unwrap();
    let d = scenario.formation_design().unwrap();
    assert!(d.gain_condition_holds());
    assert!((d.gains.eta1 - d.eta1_min.unwrap()).abs() < 1e-12);
    assert_eq!(d.gains.q_weight, skein_formation::design::MAX_CHOSEN_Q);
    scenario.validate().unwrap();
}
