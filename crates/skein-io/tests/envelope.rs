//! What a vehicle cannot fly is refused (issue 31): the envelope check names the
//! field, `sim.allow_beyond_envelope` flies it with a warning, and a shipped
//! file on another preset (the transformation of tools/preset_grid.py) either
//! converges within the claim or is refused with the field named.

use skein_sim::Outcome;
use std::path::Path;
mod common;

/// A shipped file's text as tools/preset_grid.py flies it on `preset`: the
/// preset swapped, `q_weight` and `eta1` left to the chooser, the wind scaled by
/// the ratio of the two vehicles' level airspeeds at their tilt limits.
fn on_preset(file: &str, preset: skein_vehicle::Preset) -> String {
    let text = std::fs::read_to_string(common::scenarios_dir().join(file)).unwrap();
    let g = skein_sim::scenario::SimConfig::default().gravity_mps2;
    let scale = preset.params().envelope(g).max_airspeed_mps
        / skein_vehicle::Preset::Iris
            .params()
            .envelope(g)
            .max_airspeed_mps;
    let mut section = String::new();
    let mut out = Vec::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            section = t.trim_matches(|c| c == '[' || c == ']').to_string();
        }
        let key = t.split('=').next().unwrap_or("").trim();
        match (section.as_str(), key) {
            ("vehicle", "preset") => out.push(format!("preset = \"{}\"", preset.name())),
            ("controller", "q_weight" | "eta1") => {}
            ("disturbance", "wind_mps") => {
                let inner = &line[line.find('[').unwrap() + 1..line.find(']').unwrap()];
                let w: Vec<String> = inner
                    .split(',')
                    .map(|x| format!("{}", x.trim().parse::<f64>().unwrap() * scale))
                    .collect();
                out.push(format!("wind_mps = [{}]", w.join(", ")));
            }
            _ => out.push(line.to_string()),
        }
    }
    out.join("\n")
}

fn parse(text: &str) -> skein_sim::Scenario {
    skein_io::parse_scenario(text, Path::new("variant.toml")).unwrap()
}

/// `Err("field: message")` when the file is refused, else the summary of its run.
fn flown(text: &str) -> Result<skein_sim::Summary, String> {
    let scenario = match skein_io::parse_scenario(text, Path::new("variant.toml")) {
        Err(skein_io::IoError::Invalid { field, message, .. }) => {
            return Err(format!("{field}: {message}"))
        }
        Err(e) => panic!("{e}"),
        Ok(s) => s,
    };
    let mut sim =
        skein_sim::Simulation::new(scenario).map_err(|e| format!("{}: {}", e.field, e.message))?;
    let Ok(s) = sim.run(&mut skein_sim::NullRecorder, |_| true);
    Ok(s)
}

#[test]
fn a_crazyflie_on_the_25_mps_line_is_refused_naming_the_leader_speed() {
    // Issue 31: 0.39 m behind its slot, `completed`, exit 0. The line asks 96 %
    // of the Crazyflie's horizontal force (25 m/s against the 25.9 m/s it holds).
    let text = on_preset(
        "pair-line-25mps-iris.toml",
        skein_vehicle::Preset::Crazyflie,
    );
    let err = flown(&text).unwrap_err();
    assert!(err.starts_with("leader.speed_mps: beyond"), "{err}");
    assert!(err.contains("crazyflie"), "{err}");
    // The iris flies the same file, and the M300.
    for preset in [skein_vehicle::Preset::Iris, skein_vehicle::Preset::M300] {
        let check = parse(&on_preset("pair-line-25mps-iris.toml", preset))
            .envelope_check()
            .unwrap();
        assert!(check.beyond_margin().is_none(), "{preset:?}: {check:?}");
    }
}

#[test]
fn a_60_mps_wind_is_refused_and_allowed_ends_diverged_with_a_warning() {
    // Issue 31: the iris pair in a 60 m/s wind was blown 1.8 km off, `completed`.
    let text = std::fs::read_to_string(common::scenarios_dir().join("pair-hover-self.toml"))
        .unwrap()
        .replace("wind_mps = [1.0, 0.0, 0.0]", "wind_mps = [60.0, 0.0, 0.0]");
    let err = flown(&text).unwrap_err();
    assert!(err.starts_with("disturbance.wind_mps: beyond"), "{err}");
    // The file's true vehicle is 5 % heavier than the preset: 42.2 m/s, not 40.1.
    assert!(err.contains("42.2 m/s of level airspeed"), "{err}");
    let allowed = text.replace("[sim]", "[sim]\nallow_beyond_envelope = true");
    let s = flown(&allowed).unwrap();
    assert_eq!(s.status, Outcome::Diverged);
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("beyond the vehicle's envelope")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn no_shipped_file_asks_more_than_the_margin_of_its_vehicle() {
    let dirs = [
        common::scenarios_dir(),
        common::scenarios_dir().join("robustness"),
    ];
    let mut worst = (0.0, String::new());
    for entry in dirs.iter().flat_map(|d| std::fs::read_dir(d).unwrap()) {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let s = skein_io::load_scenario(&path).unwrap();
        if let Some(check) = s.envelope_check() {
            assert!(
                check.beyond_margin().is_none(),
                "{}: {check:?}",
                path.display()
            );
            let d = check.sustained.ratio.max(check.steady_window.ratio);
            if d > worst.0 {
                worst = (d, path.display().to_string());
            }
        }
    }
    // docs/robustness.md: the largest, the M300's 25 m/s line.
    assert!(worst.0 > 0.5, "{worst:?}");
}

/// Converged within the claim, or refused naming `field`.
enum Expect {
    Within(f64),
    Refused(&'static str),
}

#[test]
fn shipped_files_on_other_presets_converge_or_are_refused_naming_the_field() {
    // A representative subset of the grid of docs/robustness.md ("Every shipped
    // scenario on every preset", tools/preset_grid.py for the whole): a hover,
    // a DoS window, a ring on a commanded-input observer, the 25 m/s line, a 3-D
    // field and the waypoints, each on the two presets the file was not made for.
    use skein_vehicle::Preset::{Crazyflie, M300};
    use Expect::{Refused, Within};
    let cases = [
        ("pair-hover-self.toml", M300, Within(0.05)),
        ("pair-hover-self.toml", Crazyflie, Within(0.05)),
        ("pair-dos-50.toml", M300, Within(0.05)),
        ("pair-dos-50.toml", Crazyflie, Within(0.05)),
        (
            "ring5-hover-self.toml",
            M300,
            Refused("controller.observer_omega_rad_s"),
        ),
        // On the commanded input the chooser reaches only the floor's damping
        // (0.130 at best against its aim 0.15; the realised input: 0.414).
        (
            "ring5-hover-self.toml",
            Crazyflie,
            Refused("controller.observer_input"),
        ),
        (
            "ring5-dos-20.toml",
            Crazyflie,
            Refused("controller.observer_input"),
        ),
        ("pair-line-25mps-iris.toml", M300, Within(0.05)),
        ("pair-field-3d.toml", M300, Within(0.05)),
        ("single-waypoints.toml", M300, Within(0.05)),
        ("single-waypoints.toml", Crazyflie, Within(0.05)),
        // The directed ring of ten through the M300's slow inner loop: only the
        // floor's slow design is damped, and the self-trigger holds it with its
        // lead (without it 0.10 m: the next test).
        ("ring10-hover-self.toml", M300, Within(0.05)),
    ];
    for (file, preset, expect) in cases {
        let name = format!("{file} on {}", preset.name());
        match (flown(&on_preset(file, preset)), expect) {
            (Err(e), Refused(field)) => assert!(e.starts_with(field), "{name}: {e}"),
            (Ok(s), Within(bound)) => {
                assert_eq!(s.status, Outcome::Completed, "{name}");
                assert!(s.converged, "{name}");
                let worst = s
                    .uavs
                    .iter()
                    .filter_map(|u| u.formation_error_ss_max_m)
                    .fold(0.0, f64::max);
                assert!(worst < bound, "{name}: {worst} m");
                if let Some(a) = &s.avoidance {
                    assert!(a.collisions == 0 && a.reached_goal, "{name}: {a:?}");
                }
            }
            (Err(e), Within(_)) => panic!("{name}: refused: {e}"),
            (Ok(s), Refused(field)) => {
                panic!("{name}: flew ({:?}), not refused naming {field}", s.status)
            }
        }
    }
}

/// The ring of ten on the M300 with the chooser: its design is at the damping
/// floor, below the aim, so the predictive trigger holds its feedback with the
/// lead; the same file with `hold_lead = 0` (Eq 18 held as written) trails its
/// slots by twice the claim (docs/control.md, "The held feedback's lead":
/// 0.038 and 0.103 m over 8 seeds).
#[test]
fn the_lead_holds_the_m300_ring_of_ten_and_without_it_the_ring_trails() {
    let worst = |s: &skein_sim::Summary| {
        s.uavs
            .iter()
            .filter_map(|u| u.formation_error_ss_max_m)
            .fold(0.0, f64::max)
    };
    let text = on_preset("ring10-hover-self.toml", skein_vehicle::Preset::M300);
    let led = flown(&text).unwrap();
    let f = led.formation.as_ref().unwrap();
    assert_eq!(f.hold_lead, skein_formation::design::CHOSEN_HOLD_LEAD);
    assert!(worst(&led) < 0.05, "{}", worst(&led));
    let text = text.replace("[controller]", "[controller]\nhold_lead = 0.0");
    let held = flown(&text).unwrap();
    assert_eq!(held.formation.as_ref().unwrap().hold_lead, 0.0);
    assert!(worst(&held) > 0.08, "{}", worst(&held));
}

#[test]
fn a_forest_drawn_too_dense_for_the_vehicle_is_refused_and_one_drawn_for_it_flies() {
    // Issue 31: the M300 in the iris's forest (columns ≥ 1.2 m apart, the M300
    // 1.43 m across) reached its goal in 1 of 100 seeds. Refused, naming the gap.
    let m300 = on_preset("pair-forest.toml", skein_vehicle::Preset::M300);
    let err = flown(&m300).unwrap_err();
    assert!(
        err.starts_with("field.min_gap_m: columns may stand 1.2 m apart"),
        "{err}"
    );
    assert!(err.contains("(1.630 m: 2 × (body radius 0.715 m"), "{err}");
    // Drawn for it (the gap scaled by the body radii, fewer columns to fit):
    // 100 of 100 seeds reach the goal (docs/avoidance.md); this seed too.
    let drawn = m300
        .replace("min_gap_m = 1.2", "min_gap_m = 2.26")
        .replace("count = 25", "count = 12");
    let s = flown(&drawn).unwrap();
    let a = s.avoidance.as_ref().unwrap();
    assert!(a.success && a.collisions == 0, "{a:?}");
    // The iris's own forest leaves it room (0.96 m needed).
    let iris = parse(&on_preset("pair-forest.toml", skein_vehicle::Preset::Iris));
    assert!(iris.field_too_dense().is_none());
}

#[test]
fn listed_columns_closer_than_the_vehicle_are_named_in_a_warning() {
    let m300 = parse(&on_preset(
        "pair-field-paper.toml",
        skein_vehicle::Preset::M300,
    ));
    let gaps = m300.narrow_gaps();
    let pairs: Vec<[usize; 2]> = gaps.iter().map(|g| g.obstacles).collect();
    assert_eq!(pairs, [[1, 2], [5, 6], [1, 4]], "{gaps:?}");
    let sim = skein_sim::Simulation::new(m300).unwrap();
    assert!(
        sim.warnings()
            .iter()
            .any(|w| w.contains("obstacle[1] and obstacle[2] (1.464 m)")),
        "{:?}",
        sim.warnings()
    );
    let iris = parse(&on_preset(
        "pair-field-paper.toml",
        skein_vehicle::Preset::Iris,
    ));
    assert!(iris.narrow_gaps().is_empty());
}

#[test]
fn the_m300_plans_round_the_paper_field_and_reaches_its_goal() {
    // Issue 31: the paper's §3.1 field on the M300 stalled twice and ended 8 m
    // short of its goal with the potential field alone; with the roadmap
    // (`avoidance.planner = "auto"`, on here for the narrow gaps) it passes.
    // docs/robustness.md reports 0.025 m steady state for this run and
    // docs/avoidance.md 0.11 m clearance for the file's wind: the bounds are
    // 1.8× the error and a third of the clearance.
    let s = flown(&on_preset(
        "pair-field-paper.toml",
        skein_vehicle::Preset::M300,
    ))
    .unwrap();
    let a = s.avoidance.as_ref().unwrap();
    assert_eq!(s.status, Outcome::Completed, "{:?}", s.status_detail);
    assert_eq!((a.collisions, a.stall_events), (0, 0), "{a:?}");
    assert!(a.reached_goal && a.reform_time_s.is_some(), "{a:?}");
    assert!(a.min_obstacle_clearance_m.unwrap() > 0.035, "{a:?}");
    let worst = s.uavs.iter().filter_map(|u| u.formation_error_ss_max_m);
    assert!(worst.fold(0.0, f64::max) < 0.045);
    // Without the roadmap the same file does not get through.
    let none = on_preset("pair-field-paper.toml", skein_vehicle::Preset::M300).replace(
        "safety_distance_m = 0.5",
        "safety_distance_m = 0.5\nplanner = \"none\"",
    );
    let s = flown(&none).unwrap();
    assert!(!s.avoidance.unwrap().reached_goal);
}

/// The light M300 (20 % lighter than its model) in a 1.5 m/s cross wind in the
/// paper's field: with airmode on roll and pitch the mixer raises its collective
/// to keep its attitude while it brakes near a column, the vehicle climbs and
/// loses the authority to brake (collision); with the presets' mixer, PX4's
/// default (`airmode = "off"`), it gets through (docs/vehicles.md, "Mixer
/// saturation": 144 of 144 runs of the variation grid against 131).
#[test]
fn the_light_m300_in_a_cross_wind_gets_through_the_field_with_px4_s_default_mixer() {
    let text = on_preset("pair-field-paper.toml", skein_vehicle::Preset::M300)
        .replace("mass_scale = 1.05", "mass_scale = 0.8")
        .replace("seed = 3\n", "seed = 11\n");
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("wind_mps") {
                "wind_mps = [0.5, 1.5, 0.0]".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(text.contains("seed = 11") && text.contains("mass_scale = 0.8"));
    assert_gets_through(&text);
    assert_collides_with_roll_pitch(&text, "m300");
}

/// The same on the iris, the paper's own file (its own seed) 20 % lighter: with
/// airmode on roll and pitch 10 of 20 seeds collided (the collective raised for
/// the braking torque, 14.5 N against the 4–7 N asked, the vehicle 0.4 m high
/// and its horizontal authority cut by the descent it then commands). Since the
/// attitude loop's rate shaping this seed gets through with either mixer
/// (docs/vehicles.md, "Turning no faster than it can stop"), so only the
/// presets' mixer is asserted here.
#[test]
fn the_light_iris_gets_through_the_paper_s_field_with_px4_s_default_mixer() {
    let text = std::fs::read_to_string(common::scenarios_dir().join("pair-field-paper.toml"))
        .unwrap()
        .replace("mass_scale = 1.05", "mass_scale = 0.8");
    assert!(text.contains("seed = 3") && text.contains("mass_scale = 0.8"));
    assert_gets_through(&text);
}

/// The paper's field in grid C's wind (docs/avoidance.md): the light iris stalls
/// behind a column, escapes along it, and the escape's push took it at 2 m/s
/// into the next column (obstacle[2] at 6.40 s). The escape is held to the
/// braking curves too: it gets through.
#[test]
fn an_escape_along_one_column_does_not_run_into_the_next() {
    let text = std::fs::read_to_string(common::scenarios_dir().join("pair-field-paper.toml"))
        .unwrap()
        .replace("seed = 3\n", "seed = 21\n")
        .replace("mass_scale = 1.05", "mass_scale = 0.8")
        .replace("wind_mps = [0.5, 0.0, 0.0]", "wind_mps = [2.0, -2.0, 0.0]")
        .replace("latency_ms = 2.0", "latency_ms = 20.0");
    assert!(text.contains("seed = 21") && text.contains("[2.0, -2.0, 0.0]"));
    assert!(text.contains("latency_ms = 20.0") && text.contains("mass_scale = 0.8"));
    let s = flown(&text).unwrap();
    let a = s.avoidance.as_ref().unwrap();
    assert_eq!(s.status, Outcome::Completed, "{:?}", s.status_detail);
    assert!(a.stall_events >= 1, "the case is the escape's: {a:?}");
    assert!(a.reached_goal && a.collisions == 0, "{a:?}");
}

/// The same file with the old mixer (`airmode = "roll-pitch"`) collides.
fn assert_collides_with_roll_pitch(text: &str, preset: &str) {
    let line = format!("preset = \"{preset}\"");
    assert!(text.contains(&line), "{preset}");
    let airmode = text.replace(&line, &format!("{line}\nairmode = \"roll-pitch\""));
    let s = flown(&airmode).unwrap();
    assert_eq!(s.status, Outcome::Collision, "{:?}", s.status_detail);
}

fn assert_gets_through(text: &str) {
    let s = flown(text).unwrap();
    let a = s.avoidance.as_ref().unwrap();
    assert_eq!(s.status, Outcome::Completed, "{:?}", s.status_detail);
    assert_eq!((a.collisions, a.stall_events), (0, 0), "{a:?}");
    assert!(a.reached_goal, "{a:?}");
}

#[test]
fn a_design_that_settles_after_the_window_opens_is_refused_when_chosen_and_warned_when_set() {
    // Issue 31: the ring of five on the Crazyflie with the gains chosen on its
    // commanded-input observer (q = 0.0898, whole-loop damping at the 0.1 floor)
    // was 0.414 m off its slots at 15 s, `completed`, exit 0: it settled in
    // 20.5 s. That input is now refused by the chooser (above); on the M300 with
    // the realised input the aimed design settles too late, and so does the
    // floor's: q = 0.249 settles in 16.1 s.
    let commanded = flown(&on_preset(
        "ring5-dos-20.toml",
        skein_vehicle::Preset::Crazyflie,
    ))
    .unwrap_err();
    assert!(
        commanded.contains("aims at (0.15; at best 0.130), where the realised input reaches 0.414"),
        "{commanded}"
    );
    let text = on_preset("ring5-dos-20.toml", skein_vehicle::Preset::M300)
        .replace("observer_input = \"commanded\"", "");
    let err = flown(&text).unwrap_err();
    assert!(
        err.starts_with("sim.settle_s: the design (q_weight = 0.249"),
        "{err}"
    );
    assert!(
        err.contains("observer input realised) settles in 16.1 s"),
        "{err}"
    );
    // The same gains set by the file fly, with the warning.
    let fixed = text.replace("[controller]", "[controller]\nq_weight = 0.249");
    let sim = skein_sim::Simulation::new(parse(&fixed)).unwrap();
    assert!(
        sim.warnings()
            .iter()
            .any(|w| w.contains("settles in 16.1 s")),
        "{:?}",
        sim.warnings()
    );
    // The iris's own file settles in 4.6 s.
    let iris = common::load("ring5-dos-20.toml");
    let sim = skein_sim::Simulation::new(iris).unwrap();
    assert!(sim.warnings().is_empty(), "{:?}", sim.warnings());
}
