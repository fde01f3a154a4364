//! TOML scenario files (`schema = 1`). The field names are a public format:
//! documented in docs/scenario.md, extended but never renamed.

use crate::IoError;
use nalgebra::Vector3;
use skein_formation::design::GainChoice;
use skein_formation::{SelfTriggerRule, TriggerMode};
use skein_sim::scenario::keys;
use skein_sim::{
    ControllerKind, ControllerSpec, DisturbanceSpec, ObserverInput, PlantKind, Scenario, SimConfig,
    UavSpec,
};
use skein_traj::Trajectory;
use skein_vehicle::atmosphere::TurbulenceSeverity;
use std::path::{Path, PathBuf};

mod raw;
mod sections;
mod table;

use raw::*;
use sections::{build_attack, build_avoidance, build_network, build_vehicle};

/// Reads and validates a scenario file.
pub fn load_scenario(path: &Path) -> Result<Scenario, IoError> {
    let text = std::fs::read_to_string(path).map_err(|source| IoError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_scenario(&text, path)
}

/// Parses and validates scenario text; `origin` names it in errors.
pub fn parse_scenario(text: &str, origin: &Path) -> Result<Scenario, IoError> {
    let path = origin.to_path_buf();
    let value: toml::Table = toml::from_str(text).map_err(|e| IoError::Parse {
        path: path.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    check_table(&value, &path)?;
    let raw: RawScenario = toml::from_str(text).map_err(|e| IoError::Parse {
        path: path.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    finish(raw, &path)
}

/// Parses and validates a scenario given as a TOML table (the Python binding's
/// dicts and overrides). A bad field's error names it by its dotted path
/// (`field `controller.eta1`: expected a number, got "fast"`, `field
/// `controller.etaa1`: unknown field (did you mean `eta1`?)`), not a position in
/// a document the user never wrote.
pub fn parse_scenario_table(table: toml::Table, origin: &Path) -> Result<Scenario, IoError> {
    let path = origin.to_path_buf();
    check_table(&table, &path)?;
    let raw: RawScenario = serde_path_to_error::deserialize(toml::Value::Table(table))
        .map_err(|e| table::field_error(&path, e))?;
    finish(raw, &path)
}

/// What is checked on the table before its fields are read: no NaN or infinity
/// anywhere, and `schema = 1`.
fn check_table(value: &toml::Table, path: &PathBuf) -> Result<(), IoError> {
    reject_non_finite(&toml::Value::Table(value.clone()), "", path)?;
    match value.get("schema") {
        Some(toml::Value::Integer(1)) => Ok(()),
        Some(other) => Err(invalid(
            path,
            "schema",
            format!("unsupported schema {other}; this Skein reads schema = 1"),
        )),
        None => Err(invalid(
            path,
            "schema",
            "missing; add `schema = 1` at the top",
        )),
    }
}

/// The scenario of a deserialized file, validated.
fn finish(raw: RawScenario, path: &Path) -> Result<Scenario, IoError> {
    let scenario = build(raw, path)?;
    scenario
        .validate()
        .map_err(|e| invalid(path, &e.field, e.message))?;
    Ok(scenario)
}

fn invalid(path: &Path, field: &str, message: impl Into<String>) -> IoError {
    IoError::Invalid {
        path: path.to_path_buf(),
        field: field.to_string(),
        message: message.into(),
    }
}

/// TOML admits `nan` and `inf`; no Skein field does.
fn reject_non_finite(v: &toml::Value, at: &str, path: &PathBuf) -> Result<(), IoError> {
    match v {
        toml::Value::Float(f) if !f.is_finite() => Err(invalid(
            path,
            at,
            format!("must be a finite number, got {f}"),
        )),
        toml::Value::Table(t) => {
            for (k, v) in t {
                let child = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                reject_non_finite(v, &child, path)?;
            }
            Ok(())
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                reject_non_finite(v, &format!("{at}[{i}]"), path)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn default_ramp_s(speed_mps: f64) -> f64 {
    // Peak acceleration 1.5·V/T: ≤ 1.5 m/s² at low speed, 3 m/s² at 25 m/s.
    (speed_mps / 2.0).max(2.0)
}

fn parse_leader(table: &toml::Table, path: &Path) -> Result<RawLeader, IoError> {
    let kind = match table.get("kind") {
        Some(toml::Value::String(k)) => k.clone(),
        Some(other) => {
            return Err(invalid(
                path,
                keys::LEADER_KIND,
                format!("must be a string, got {other}"),
            ))
        }
        None => {
            return Err(invalid(
                path,
                keys::LEADER_KIND,
                "missing; one of hover, line, circle, waypoints",
            ))
        }
    };
    let mut rest = table.clone();
    rest.remove("kind");
    let mut wrapped = toml::Table::new();
    wrapped.insert(kind.clone(), toml::Value::Table(rest));
    let text = toml::to_string(&wrapped).map_err(|e| invalid(path, "leader", e.to_string()))?;
    toml::from_str::<RawLeader>(&text).map_err(|e| {
        let message = e.message().to_string();
        if message.contains("unknown variant") {
            return invalid(
                path,
                keys::LEADER_KIND,
                format!("unknown kind `{kind}`; one of hover, line, circle, waypoints"),
            );
        }
        if message.contains("unexpected keys") || message.contains("unknown field") {
            invalid(path, "leader", message)
        } else {
            // Re-map the span onto the key inside the leader table.
            let key = e
                .span()
                .and_then(|span| text.get(..span.start))
                .and_then(|before| before.lines().last())
                .and_then(|line| line.split('=').next())
                .map(|k| k.trim().to_string())
                .filter(|k| !k.is_empty() && !k.starts_with('['));
            let field = key.map_or_else(|| "leader".to_string(), |k| format!("leader.{k}"));
            invalid(path, &field, message)
        }
    })
}

/// The attitude loop runs at 500 Hz or faster: the smallest multiple of the control
/// rate that is at least 500 Hz and divides the plant rate (else the plant rate).
fn default_inner_rate_hz(plant_rate_hz: u32, control_rate_hz: u32) -> u32 {
    if control_rate_hz == 0 || plant_rate_hz == 0 {
        return plant_rate_hz;
    }
    (1..=plant_rate_hz / control_rate_hz)
        .map(|k| k * control_rate_hz)
        .find(|&r| r >= 500 && plant_rate_hz.is_multiple_of(r))
        .unwrap_or(plant_rate_hz)
}

fn build(raw: RawScenario, path: &Path) -> Result<Scenario, IoError> {
    let avoidance = build_avoidance(&raw, path)?;
    let (preset, vehicle) = build_vehicle(&raw.vehicle, path)?;
    let sim = build_sim(&raw.sim);
    let leader = build_leader(&raw.leader, path)?;
    let uavs = raw
        .uavs
        .into_iter()
        .map(|u| UavSpec {
            id: u.id,
            start_m: v3(u.start_m),
            offset_m: v3(u.offset_m),
            start_yaw_rad: u.start_yaw_deg.to_radians(),
            leader_gain: u.leader_gain,
        })
        .collect::<Vec<_>>();
    let network = build_network(&raw.network, &uavs, raw.seed, path)?;
    let mut attack = build_attack(&raw.attack, raw.duration_s, raw.seed, path)?;
    // A departed UAV's radio is off too.
    attack.silences = raw
        .outages
        .iter()
        .map(|o| (o.uav, o.start_s, o.end_s))
        .collect();
    attack.departures = raw
        .outages
        .iter()
        .filter(|o| o.kind == RawOutageKind::Leave)
        .map(|o| (o.uav, o.start_s, o.end_s))
        .collect();
    let disturbance = build_disturbance(raw.disturbance);
    let controller = build_controller(raw.controller, &vehicle, path)?;
    Ok(Scenario {
        name: raw.name,
        duration_s: raw.duration_s,
        seed: raw.seed,
        sim,
        vehicle_preset: preset,
        vehicle,
        leader,
        uavs,
        disturbance,
        controller,
        network,
        attack,
        avoidance,
    })
}

/// The `[sim]` section, defaults filled in.
fn build_sim(s: &RawSim) -> SimConfig {
    let defaults = SimConfig::default();
    SimConfig {
        plant: match s.plant {
            None | Some(RawPlant::Quadrotor) => PlantKind::Quadrotor,
            Some(RawPlant::DoubleIntegrator) => PlantKind::DoubleIntegrator,
        },
        plant_rate_hz: s.plant_rate_hz.unwrap_or(defaults.plant_rate_hz),
        control_rate_hz: s.control_rate_hz.unwrap_or(defaults.control_rate_hz),
        inner_rate_hz: s.inner_rate_hz.unwrap_or_else(|| {
            default_inner_rate_hz(
                s.plant_rate_hz.unwrap_or(defaults.plant_rate_hz),
                s.control_rate_hz.unwrap_or(defaults.control_rate_hz),
            )
        }),
        log_rate_hz: s.log_rate_hz.unwrap_or(defaults.log_rate_hz),
        settle_s: s.settle_s.unwrap_or(defaults.settle_s),
        gravity_mps2: s.gravity_mps2.unwrap_or(defaults.gravity_mps2),
        log_uavs: s.log_uavs.clone(),
        divergence_error_m: s.divergence_error_m,
        allow_beyond_envelope: s
            .allow_beyond_envelope
            .unwrap_or(defaults.allow_beyond_envelope),
    }
}

/// The `[leader]` table as the leader's trajectory.
fn build_leader(table: &toml::Table, path: &Path) -> Result<Trajectory, IoError> {
    let traj_err = |e: skein_traj::TrajectoryError| match e {
        skein_traj::TrajectoryError::Invalid { field, reason } => {
            invalid(path, &format!("leader.{field}"), reason)
        }
    };
    Ok(match parse_leader(table, path)? {
        RawLeader::Hover {
            position_m,
            yaw_deg,
        } => Trajectory::hover(v3(position_m), yaw_deg.to_radians()),
        RawLeader::Line {
            start_m,
            speed_mps,
            course_deg,
            ramp_s,
            yaw_deg,
        } => Trajectory::line(
            v3(start_m),
            speed_mps,
            course_deg,
            ramp_s.unwrap_or_else(|| default_ramp_s(speed_mps)),
            yaw_deg.to_radians(),
        )
        .map_err(traj_err)?,
        RawLeader::Circle {
            center_m,
            radius_m,
            speed_mps,
            phase_deg,
            ramp_s,
            yaw_deg,
        } => Trajectory::circle(
            v3(center_m),
            radius_m,
            speed_mps,
            phase_deg,
            ramp_s.unwrap_or_else(|| default_ramp_s(speed_mps)),
            yaw_deg.to_radians(),
        )
        .map_err(traj_err)?,
        RawLeader::Waypoints {
            points_m,
            speed_mps,
            ramp_s,
            hold_s,
            yaw_deg,
        } => Trajectory::waypoints(
            points_m.into_iter().map(v3).collect(),
            speed_mps,
            ramp_s.unwrap_or_else(|| default_ramp_s(speed_mps)),
            hold_s,
            yaw_deg.to_radians(),
        )
        .map_err(traj_err)?,
    })
}

/// The `[disturbance]` section, defaults filled in.
fn build_disturbance(d: RawDisturbance) -> DisturbanceSpec {
    let dd = DisturbanceSpec::default();
    DisturbanceSpec {
        wind_mps: d.wind_mps.map(v3).unwrap_or(dd.wind_mps),
        turbulence: match d.turbulence {
            None | Some(RawTurbulence::None) => TurbulenceSeverity::None,
            Some(RawTurbulence::Light) => TurbulenceSeverity::Light,
            Some(RawTurbulence::Moderate) => TurbulenceSeverity::Moderate,
            Some(RawTurbulence::Severe) => TurbulenceSeverity::Severe,
        },
        turbulence_airspeed_mps: d.turbulence_airspeed_mps,
        turbulence_altitude_m: d.turbulence_altitude_m,
        accel_noise_mps2: d.accel_noise_mps2.unwrap_or(dd.accel_noise_mps2),
        accel_noise_correlation_s: d
            .accel_noise_correlation_s
            .unwrap_or(dd.accel_noise_correlation_s),
        position_noise_m: d.position_noise_m.unwrap_or(dd.position_noise_m),
        position_latency_ms: d.position_latency_ms.unwrap_or(dd.position_latency_ms),
        mass_scale: d.mass_scale.unwrap_or(dd.mass_scale),
        inertia_scale: d.inertia_scale.unwrap_or(dd.inertia_scale),
    }
}

/// The `[controller]` section over the vehicle's default gains.
fn build_controller(
    c: RawController,
    vehicle: &skein_vehicle::VehicleParams,
    path: &Path,
) -> Result<ControllerSpec, IoError> {
    let mut controller = ControllerSpec::default_for(vehicle);
    controller.kind = match c.kind.as_deref() {
        None => ControllerKind::PID,
        Some(name) => ControllerKind::named(name).ok_or_else(|| {
            let e = skein_sim::laws::registry().unknown(name);
            invalid(path, &e.field, e.message)
        })?,
    };
    controller.params = c.params.unwrap_or_default();
    let f = &mut controller.formation;
    for (slot, value) in [
        (&mut f.gains.eta1, c.eta1),
        (&mut f.gains.xi1, c.xi1),
        (&mut f.gains.xi2, c.xi2),
        (&mut f.gains.q_weight, c.q_weight),
        (&mut f.gains.observer_omega_radps, c.observer_omega_rad_s),
        (&mut f.gains.observer_damping, c.observer_damping),
        (&mut f.gains.hold_lead, c.hold_lead),
        (&mut f.trigger.clip_ratio, c.clip_ratio),
        (&mut f.trigger.floor, c.trigger_floor),
        (&mut f.trigger.min_dwell_s, c.min_dwell_s),
        (&mut f.trigger.max_interval_s, c.max_interval_s),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    for (slot, value) in [
        (&mut f.leader_feedforward, c.leader_feedforward),
        (&mut f.disturbance_compensation, c.disturbance_compensation),
        (&mut f.allow_low_gain, c.allow_low_gain),
        (&mut f.allow_fast_design, c.allow_fast_design),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    f.observer_input = match c.observer_input {
        // The vehicle-aware observer, whatever else the file sets; the paper's
        // Eq 12 when the file asks for it (docs/control.md).
        None | Some(RawObserverInput::Realised) => ObserverInput::Realised,
        Some(RawObserverInput::Commanded) => ObserverInput::Commanded,
    };
    f.trigger.mode = match c.trigger {
        None | Some(RawTrigger::SelfTriggered) => {
            TriggerMode::SelfTriggered(match c.self_trigger_rule {
                None | Some(RawSelfRule::Predictive) => SelfTriggerRule::Predictive,
                Some(RawSelfRule::Paper) => SelfTriggerRule::Paper,
                Some(RawSelfRule::Model) => SelfTriggerRule::Model,
            })
        }
        Some(RawTrigger::Continuous) => TriggerMode::Continuous,
        Some(RawTrigger::Periodic) => TriggerMode::Periodic {
            rate_hz: c
                .periodic_rate_hz
                .unwrap_or(skein_formation::trigger::DEFAULT_PERIODIC_RATE_HZ),
        },
        Some(RawTrigger::Event) => TriggerMode::Event {
            use_h2: c.event_use_h2.unwrap_or(false),
        },
    };
    // Left out, the floor and the dwell are the rule's own (the model-based
    // rule's threshold is on the own broadcast error, which noise moves less than
    // it moves z; its own loop is closed every step, so its dwell can be longer).
    f.trigger_floor_given = c.trigger_floor.is_some();
    f.trigger_dwell_given = c.min_dwell_s.is_some();
    f.xi1_given = c.xi1.is_some();
    f.hold_lead_given = c.hold_lead.is_some();
    f.choose = GainChoice {
        q_weight: c.q_weight.is_none(),
        eta1: c.eta1.is_none(),
        hold_lead: false,
        model_xi1: false,
    };
    // The rule's own floor, dwell and (the model rule's) ξ1 where the file
    // leaves them out.
    let mode = f.trigger.mode;
    f.fly_trigger(mode);
    let g = &mut controller.pid;
    for (slot, value) in [
        (
            &mut controller.observer_bandwidth_radps,
            c.observer_bandwidth_radps,
        ),
        (&mut g.pos_p_xy_per_s, c.pos_p_xy_per_s),
        (&mut g.pos_p_z_per_s, c.pos_p_z_per_s),
        (&mut g.vel_p_xy_per_s, c.vel_p_xy_per_s),
        (&mut g.vel_p_z_per_s, c.vel_p_z_per_s),
        (&mut g.vel_i_xy_per_s2, c.vel_i_xy_per_s2),
        (&mut g.vel_i_z_per_s2, c.vel_i_z_per_s2),
        (&mut g.max_correction_xy_mps, c.max_correction_xy_mps),
        (&mut g.max_correction_z_mps, c.max_correction_z_mps),
        (&mut g.max_integral_mps2, c.max_integral_mps2),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    Ok(controller)
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_vehicle::params::FrameLayout;
    use skein_vehicle::Preset;

    const EXAMPLE: &str = r#"
schema = 1
name = "single-waypoints"
duration_s = 30.0
seed = 7

[sim]
plant = "quadrotor"
plant_rate_hz = 1000
log_rate_hz = 50
settle_s = 15.0

[vehicle]
preset = "iris"

[leader]
kind = "waypoints"
points_m = [[0.0, 0.0, 5.0], [10.0, 0.0, 5.0], [10.0, 10.0, 8.0]]
speed_mps = 2.0

[[uav]]
id = 1
start_m = [0.0, 0.0, 0.0]
offset_m = [0.0, 0.0, 0.0]

[disturbance]
wind_mps = [2.0, 0.0, 0.0]
turbulence = "none"
position_noise_m = 0.01
mass_scale = 1.1
"#;

    fn err(text: &str) -> String {
        parse_scenario(text, Path::new("test.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn the_issue_example_parses() {
        let s = parse_scenario(EXAMPLE, Path::new("example.toml")).unwrap();
        assert_eq!(s.name, "single-waypoints");
        assert_eq!(s.seed, 7);
        assert_eq!(s.uavs.len(), 1);
        assert_eq!(s.disturbance.mass_scale, 1.1);
        assert_eq!(s.sim.settle_s, 15.0);
    }

    #[test]
    fn unknown_fields_are_rejected_with_their_name() {
        let e = err(&EXAMPLE.replace("seed = 7", "seed = 7\ncolour = \"red\""));
        assert!(e.contains("test.toml") && e.contains("colour"), "{e}");
        let e = err(&EXAMPLE.replace("mass_scale = 1.1", "mass_scale = 1.1\nwindy = true"));
        assert!(e.contains("windy"), "{e}");
        let e = err(&EXAMPLE.replace("preset = \"iris\"", "preset = \"iris\"\nmass = 2.0"));
        assert!(e.contains("vehicle.mass") && e.contains("mass_kg"), "{e}");
        let e = err(&EXAMPLE.replace("speed_mps = 2.0", "speed_mps = 2.0\nradius_m = 3.0"));
        assert!(e.contains("radius_m"), "{e}");
    }

    #[test]
    fn non_finite_values_are_rejected_with_their_path() {
        let e = err(&EXAMPLE.replace("[2.0, 0.0, 0.0]", "[nan, 0.0, 0.0]"));
        assert!(e.contains("disturbance.wind_mps[0]"), "{e}");
        let e = err(&EXAMPLE.replace("duration_s = 30.0", "duration_s = inf"));
        assert!(e.contains("duration_s"), "{e}");
    }

    #[test]
    fn contradictory_values_are_rejected() {
        let e = err(&EXAMPLE.replace("settle_s = 15.0", "settle_s = 45.0"));
        assert!(e.contains("sim.settle_s"), "{e}");
        let e = err(&EXAMPLE.replace(
            "plant_rate_hz = 1000",
            "plant_rate_hz = 1000\ncontrol_rate_hz = 300",
        ));
        assert!(e.contains("sim.control_rate_hz"), "{e}");
        let e = err(&EXAMPLE.replace(
            "preset = \"iris\"",
            "preset = \"iris\"\nrotor_speed_max_radps = 50.0",
        ));
        assert!(
            e.contains("vehicle.rotor_speed_min_radps") || e.contains("hover"),
            "{e}"
        );
        let e = err(&EXAMPLE.replace("mass_scale = 1.1", "mass_scale = 3.0"));
        assert!(e.contains("disturbance.mass_scale"), "{e}");
        let e = err(&EXAMPLE.replace("start_m = [0.0, 0.0, 0.0]", "start_m = [0.0, 0.0, -1.0]"));
        assert!(e.contains("uav[0].start_m"), "{e}");
        let e = err(&EXAMPLE.replace("schema = 1", "schema = 2"));
        assert!(e.contains("schema"), "{e}");
        let e = err(&EXAMPLE
            .replace("[10.0, 0.0, 5.0], ", "")
            .replace("[10.0, 10.0, 8.0]", "[0.0, 0.0, 5.0]"));
        assert!(e.contains("leader.points_m"), "{e}");
        let e = err(&EXAMPLE.replace("preset = \"iris\"", "preset = \"tello\""));
        assert!(e.contains("tello") && e.contains("m300"), "{e}");
        let e = err(&EXAMPLE.replace(
            "\n[[uav]]\nid = 1\nstart_m = [0.0, 0.0, 0.0]\noffset_m = [0.0, 0.0, 0.0]\n",
            "\n",
        ));
        assert!(e.contains("uav"), "{e}");
        let e = err(&EXAMPLE.replace("kind = \"waypoints\"", "kind = \"spiral\""));
        assert!(e.contains("spiral"), "{e}");
    }

    #[test]
    fn inner_rate_defaults_follow_the_control_rate() {
        assert_eq!(default_inner_rate_hz(1000, 100), 500);
        assert_eq!(default_inner_rate_hz(1000, 1000), 1000);
        assert_eq!(default_inner_rate_hz(1000, 250), 500);
        assert_eq!(default_inner_rate_hz(1200, 100), 600);
        assert_eq!(default_inner_rate_hz(100, 100), 100);
        let s = parse_scenario(
            &EXAMPLE.replace(
                "plant_rate_hz = 1000",
                "plant_rate_hz = 1000\ncontrol_rate_hz = 1000",
            ),
            Path::new("t.toml"),
        )
        .unwrap();
        assert_eq!(s.sim.inner_rate_hz, 1000);
    }

    #[test]
    fn vehicle_overrides_apply() {
        let s = parse_scenario(
            &EXAMPLE.replace(
                "preset = \"iris\"",
                "preset = \"m300\"\nmass_kg = 7\nframe = \"plus\"",
            ),
            Path::new("t.toml"),
        )
        .unwrap();
        assert_eq!(s.vehicle.mass_kg, 7.0);
        assert_eq!(s.vehicle.frame, FrameLayout::Plus);
        assert_eq!(s.vehicle_preset, Preset::M300);
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
            let _ = parse_scenario(&text, Path::new("fuzz.toml"));
        }

        #[test]
        fn mutated_example_never_panics(cut in 0usize..700, insert in "[\\[\\]=\"a-z0-9., \n-]{0,12}") {
            let mut text = EXAMPLE.to_string();
            let at = cut.min(text.len());
            let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            text.insert_str(at, &insert);
            let _ = parse_scenario(&text, Path::new("fuzz.toml"));
        }
    }
}
