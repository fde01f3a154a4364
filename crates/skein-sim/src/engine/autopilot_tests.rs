//! The autopilot of a linked UAV, on the quadrotor plant of every preset:
//! take-off, PX4's two-stage landing, a mission that ends in a return, offboard
//! freshness.

use crate::record::NullRecorder;
use crate::scenario::ControllerKind;
use crate::vehicle_link::{AutopilotParams, MissionItem, VehicleMode};
use crate::Simulation;
use nalgebra::Vector3;
use skein_vehicle::Preset;

/// One `preset` vehicle on the ground at (0, 0), holding (a vehicle a link flies).
fn on_the_ground(preset: Preset, duration_s: f64) -> Simulation {
    flown(ground_scenario(preset, duration_s))
}

/// The scenario of [`on_the_ground`].
fn ground_scenario(preset: Preset, duration_s: f64) -> crate::Scenario {
    let mut s = super::hover_line(ControllerKind::PID, &[0.0], 2.0);
    s.vehicle_preset = preset;
    s.vehicle = preset.params();
    s.controller = crate::scenario::ControllerSpec::default_for(&s.vehicle);
    s.controller.kind = ControllerKind::PID;
    s.uavs[0].start_m = Vector3::zeros();
    s.duration_s = duration_s;
    s
}

/// `s` with its vehicle holding, as a link would find it.
fn flown(s: crate::Scenario) -> Simulation {
    Simulation::new(s).unwrap().with_mode(VehicleMode::Hold)
}

fn run_until(sim: &mut Simulation, t_s: f64, mut each: impl FnMut(&Simulation)) {
    while sim.time_s() < t_s {
        assert!(
            sim.step(&mut NullRecorder).unwrap(),
            "ended at {}",
            sim.time_s()
        );
        each(sim);
    }
}

/// A take-off to `height_m` (MIS_TAKEOFF_ALT) flown until `until_s`; the
/// fastest climb.
fn take_off_to(sim: &mut Simulation, height_m: f64, until_s: f64) -> f64 {
    let mut params = sim.autopilot_params(1).unwrap();
    params.takeoff_altitude_m = height_m;
    sim.set_autopilot_params(1, params).unwrap();
    assert!(sim.take_off(1, None, "test"));
    let mut climb: f64 = 0.0;
    run_until(sim, until_s, |s| {
        climb = climb.max(s.telemetry(1).unwrap().velocity_mps.z)
    });
    climb
}

/// A landing flown until `until_s`; the fastest descent above 10.5 m and in
/// the air below 4 m.
fn land_until(sim: &mut Simulation, until_s: f64) -> (f64, f64) {
    assert!(sim.set_mode(1, VehicleMode::Land, "test"));
    let (mut high, mut low): (f64, f64) = (0.0, 0.0);
    run_until(sim, until_s, |s| {
        let t = s.telemetry(1).unwrap();
        if t.position_m.z > 10.5 {
            high = high.max(-t.velocity_mps.z);
        } else if t.position_m.z < 4.0 && t.airborne {
            low = low.max(-t.velocity_mps.z);
        }
    });
    (high, low)
}

#[test]
fn the_landing_speed_has_px4s_two_stages() {
    let p = AutopilotParams::default();
    assert_eq!(p.landing_descent_mps(20.0), p.max_descent_mps);
    assert_eq!(p.landing_descent_mps(10.0), p.max_descent_mps);
    assert_eq!(p.landing_descent_mps(2.0), p.land_speed_mps);
    let mid = p.landing_descent_mps(7.5);
    assert!((mid - 0.5 * (p.max_descent_mps + p.land_speed_mps)).abs() < 1e-12);
    assert!(p.check().is_ok());
    let bad = AutopilotParams {
        land_speed_mps: 0.0,
        ..p
    };
    assert_eq!(bad.check(), Err("land_speed_mps"));
}

#[test]
fn a_take_off_climbs_to_its_height_holds_and_a_landing_touches_down_slowly() {
    for preset in Preset::ALL {
        take_off_and_land(preset);
    }
}

fn take_off_and_land(preset: Preset) {
    let mut sim = on_the_ground(preset, 70.0);
    let climb_max = take_off_to(&mut sim, 20.0, 25.0);
    let t = sim.telemetry(1).unwrap();
    assert_eq!(t.mode, VehicleMode::Hold);
    assert!(
        (t.position_m.z - 20.0).abs() < 0.3,
        "{preset:?}: {}",
        t.position_m.z
    );
    assert!(
        t.position_m.xy().norm() < 0.3,
        "{preset:?}: {}",
        t.position_m
    );
    // MPC_TKO_SPEED 1.5 m/s, reached and not passed.
    assert!(
        climb_max > 1.4 && climb_max < 1.55,
        "{preset:?}: {climb_max}"
    );
    eprintln!("{preset:?}: take-off climb at most {climb_max:.2} m/s");
    let changes = sim.take_mode_changes();
    assert_eq!(changes.last().unwrap().reason, "take-off altitude reached");
    // Land: fast above 10 m, the land speed below 5 m.
    let (high, low) = land_until(&mut sim, 60.0);
    eprintln!("{preset:?}: landing at most {high:.2} m/s above 10.5 m, {low:.2} m/s below 4 m");
    // MPC_Z_VEL_MAX_DN 1.5 m/s up high, MPC_LAND_SPEED 0.7 m/s low.
    assert!(high > 1.4 && high < 1.55, "{preset:?}: {high}");
    assert!(low > 0.5 && low < 0.85, "{preset:?}: {low}");
    assert!(!sim.telemetry(1).unwrap().airborne, "{preset:?}");
}

#[test]
fn a_mission_flies_its_items_in_order_and_its_return_lands_home() {
    for preset in Preset::ALL {
        fly_mission(preset);
    }
}

fn fly_mission(preset: Preset) {
    let mut sim = on_the_ground(preset, 90.0);
    let mut params = sim.autopilot_params(1).unwrap();
    params.return_altitude_m = 8.0;
    params.acceptance_radius_m = 1.0;
    sim.set_autopilot_params(1, params).unwrap();
    sim.set_home(1, Vector3::zeros());
    let wp = |x: f64, y: f64| MissionItem::Waypoint {
        position_m: Vector3::new(x, y, 5.0),
        acceptance_radius_m: None,
        hold_s: 0.0,
        yaw_rad: None,
    };
    let items = vec![
        MissionItem::Takeoff { altitude_m: 5.0 },
        MissionItem::ChangeSpeed { speed_mps: 3.0 },
        wp(10.0, 0.0),
        // A camera item: passed at once, in its place.
        MissionItem::Payload,
        wp(10.0, 10.0),
        MissionItem::ReturnToLaunch,
    ];
    assert!(sim.set_mission(1, items));
    assert!(sim.set_mode(1, VehicleMode::Mission, "test"));
    let mut reached = Vec::new();
    let mut top: f64 = 0.0;
    let mut fastest: f64 = 0.0;
    run_until(&mut sim, 80.0, |s| {
        let t = s.telemetry(1).unwrap();
        top = top.max(t.position_m.z);
        if t.mode == VehicleMode::Mission {
            fastest = fastest.max(t.velocity_mps.xy().norm());
        }
    });
    reached.extend(sim.take_mission_reached(1));
    assert_eq!(reached, vec![0, 1, 2, 3, 4, 5], "{preset:?}");
    let (_, progress) = sim.mission(1).unwrap();
    assert_eq!((progress.current, progress.count), (6, 6));
    let t = sim.telemetry(1).unwrap();
    assert_eq!(t.mode, VehicleMode::ReturnToLaunch, "{preset:?}");
    // The return climbed to RTL_RETURN_ALT, and landed home.
    assert!((top - 8.0).abs() < 0.5, "{preset:?}: {top}");
    let home = t.position_m.xy().norm();
    assert!(!t.airborne && home < 0.5, "{preset:?}: {}", t.position_m);
    // The change-speed item held the legs to 3 m/s.
    assert!(fastest > 2.5 && fastest < 3.05, "{preset:?}: {fastest}");
    eprintln!("{preset:?}: mission top {top:.2} m, fastest leg {fastest:.2} m/s, landed {home:.3} m from home");
}

#[test]
fn offboard_is_fresh_only_within_the_loss_timeout() {
    let mut sim = on_the_ground(Preset::Iris, 10.0);
    assert!(!sim.offboard_setpoint_fresh(1));
    sim.set_offboard_setpoint(1, Default::default());
    assert!(sim.offboard_setpoint_fresh(1));
    let timeout = sim.autopilot_params(1).unwrap().offboard_loss_timeout_s;
    run_until(&mut sim, timeout + 0.01, |_| {});
    assert!(!sim.offboard_setpoint_fresh(1));
    assert!(!sim.offboard_setpoint_fresh(9));
}

/// A mission whose first item is a waypoint up and away, started on the ground
/// (MAVSDK's mission example does this): the vehicle lifts off level, then
/// flies to it. (Tilted against the ground contact, it never left it.)
#[test]
fn a_mission_from_the_ground_to_a_waypoint_up_and_away_gets_there() {
    for preset in Preset::ALL {
        let mut sim = on_the_ground(preset, 40.0);
        let items = vec![MissionItem::Waypoint {
            position_m: Vector3::new(0.0, 30.0, 25.0),
            acceptance_radius_m: Some(1.0),
            hold_s: 0.0,
            yaw_rad: None,
        }];
        assert!(sim.set_mission(1, items));
        assert!(sim.set_mode(1, VehicleMode::Mission, "test"));
        run_until(&mut sim, 38.0, |_| {});
        assert_eq!(sim.take_mission_reached(1), vec![0], "{preset:?}");
        // The mission over, it holds at the waypoint (not where it came within
        // the acceptance radius: 0.98–0.99 m short, before).
        let p = sim.telemetry(1).unwrap().position_m;
        let off = (p - Vector3::new(0.0, 30.0, 25.0)).norm();
        eprintln!("{preset:?}: the mission over, {off:.3} m from its last waypoint");
        assert!(off < 0.1, "{preset:?}: {p}");
    }
}

/// One model error of the grid the autopilot is flown over.
#[derive(Debug, Clone, Copy)]
struct ModelError {
    mass_scale: f64,
    inertia_scale: f64,
    wind_east_mps: f64,
    noise: bool,
}

fn model_errors() -> Vec<ModelError> {
    let mut grid = Vec::new();
    for mass_scale in [0.8, 1.2] {
        for inertia_scale in [0.8, 1.2] {
            for wind_east_mps in [0.0, 5.0] {
                grid.push(ModelError {
                    mass_scale,
                    inertia_scale,
                    wind_east_mps,
                    noise: wind_east_mps > 0.0,
                });
            }
        }
    }
    grid
}

fn on_the_ground_with(preset: Preset, duration_s: f64, e: ModelError) -> Simulation {
    let mut s = ground_scenario(preset, duration_s);
    s.disturbance.mass_scale = e.mass_scale;
    s.disturbance.inertia_scale = e.inertia_scale;
    s.disturbance.wind_mps = Vector3::new(e.wind_east_mps, 0.0, 0.0);
    if e.noise {
        s.disturbance.accel_noise_mps2 = 0.05;
        s.disturbance.position_noise_m = 0.01;
        s.disturbance.position_latency_ms = 20.0;
    }
    flown(s)
}

/// Every preset over mass and inertia ±20 % (the controller knows the nominal
/// values), with and without a 5 m/s wind, sensor noise and 20 ms of position
/// latency: a take-off to 12 m and a landing, then a mission (take-off,
/// 3 m/s, a waypoint held 10 s, return at 8 m). Worst measured: climb 1.59 m/s
/// (M300 at −20 % mass; 1.50–1.51 at +20 %, which climbed at 1.68–1.71 before
/// the integral handed over to the mass estimate), hold 9 mm, the last landing
/// stage 0.74 m/s, landed 46 mm off, a 3.02 m/s leg, held 63 mm from the
/// waypoint, the return's last stage 0.71 m/s, landed 53 mm from home.
#[test]
fn the_autopilot_holds_its_limits_under_model_errors() {
    for preset in Preset::ALL {
        for e in model_errors() {
            let what = format!("{preset:?} {e:?}");
            let mut sim = on_the_ground_with(preset, 100.0, e);
            let climb = take_off_to(&mut sim, 12.0, 20.0);
            let t = sim.telemetry(1).unwrap();
            let hold_err = (t.position_m - Vector3::new(0.0, 0.0, 12.0)).norm();
            let (_, low) = land_until(&mut sim, 45.0);
            let t = sim.telemetry(1).unwrap();
            let landed_off = t.position_m.xy().norm();
            eprintln!(
                "{what}: climb {climb:.2} m/s, hold {hold_err:.3} m off, last stage {low:.2} m/s, landed {landed_off:.3} m off"
            );
            // MPC_TKO_SPEED 1.5: within 10 % on a lighter vehicle, at it on a
            // heavier one.
            let climb_limit = if e.mass_scale > 1.0 { 1.55 } else { 1.65 };
            assert!(climb > 1.4 && climb < climb_limit, "{what}: climb {climb}");
            assert!(hold_err < 0.05, "{what}: hold {hold_err}");
            assert!(low > 0.5 && low < 0.85, "{what}: last stage {low}");
            assert!(!t.airborne && landed_off < 0.1, "{what}: {}", t.position_m);

            let mut sim = on_the_ground_with(preset, 100.0, e);
            let mut params = sim.autopilot_params(1).unwrap();
            params.return_altitude_m = 8.0;
            sim.set_autopilot_params(1, params).unwrap();
            let waypoint = Vector3::new(20.0, 10.0, 8.0);
            let items = vec![
                MissionItem::Takeoff { altitude_m: 5.0 },
                MissionItem::ChangeSpeed { speed_mps: 3.0 },
                MissionItem::Waypoint {
                    position_m: waypoint,
                    acceptance_radius_m: Some(1.0),
                    hold_s: 10.0,
                    yaw_rad: None,
                },
                MissionItem::ReturnToLaunch,
            ];
            assert!(sim.set_mission(1, items));
            assert!(sim.set_mode(1, VehicleMode::Mission, "test"));
            let (mut fastest, mut held_off, mut return_low): (f64, f64, f64) = (0.0, 0.0, 0.0);
            run_until(&mut sim, 80.0, |s| {
                let t = s.telemetry(1).unwrap();
                if t.mode == VehicleMode::Mission {
                    fastest = fastest.max(t.velocity_mps.xy().norm());
                    if s.mission(1).unwrap().1.current == 2 {
                        // Where the waypoint's hold leaves it.
                        held_off = (t.position_m - waypoint).norm();
                    }
                }
                if t.mode == VehicleMode::ReturnToLaunch && t.airborne && t.position_m.z < 4.0 {
                    return_low = return_low.max(-t.velocity_mps.z);
                }
            });
            assert_eq!(sim.take_mission_reached(1), vec![0, 1, 2, 3], "{what}");
            let t = sim.telemetry(1).unwrap();
            let home_off = t.position_m.xy().norm();
            eprintln!(
                "    mission: fastest leg {fastest:.2} m/s, held {held_off:.3} m off the waypoint, the return's last stage {return_low:.2} m/s, landed {home_off:.3} m from home"
            );
            assert!(fastest > 2.5 && fastest < 3.1, "{what}: leg {fastest}");
            assert!(held_off < 0.1, "{what}: held {held_off}");
            assert!(
                return_low > 0.5 && return_low < 0.85,
                "{what}: {return_low}"
            );
            assert!(!t.airborne && home_off < 0.1, "{what}: {}", t.position_m);
        }
    }
}

/// DO_REPOSITION: from a hover, to a point 36 m away and 5 m up at 4 m/s, then
/// held there; another mode change drops it.
#[test]
fn a_reposition_flies_to_its_target_at_its_speed_and_holds_there() {
    for preset in Preset::ALL {
        let mut sim = on_the_ground(preset, 80.0);
        take_off_to(&mut sim, 10.0, 15.0);
        let target = Vector3::new(30.0, -20.0, 15.0);
        assert!(sim.reposition(1, target, Some(4.0), Some(1.0), "test"));
        let mut fastest: f64 = 0.0;
        run_until(&mut sim, 45.0, |s| {
            let t = s.telemetry(1).unwrap();
            assert_eq!(t.mode, VehicleMode::Hold);
            fastest = fastest.max(t.velocity_mps.xy().norm());
        });
        let t = sim.telemetry(1).unwrap();
        let off = (t.position_m - target).norm();
        let yaw = skein_math::rotation::EulerZyx::from_quaternion(&t.world_from_body).yaw_rad;
        eprintln!(
            "{preset:?}: reposition at most {fastest:.2} m/s, holding {off:.3} m off, yaw {yaw:.3}"
        );
        assert!(fastest > 3.5 && fastest < 4.1, "{preset:?}: {fastest}");
        assert!(off < 0.1, "{preset:?}: {}", t.position_m);
        assert!((yaw - 1.0).abs() < 0.02, "{preset:?}: yaw {yaw}");
        // A landing on the way drops the reposition: it lands under itself.
        assert!(sim.reposition(1, Vector3::new(0.0, 0.0, 15.0), None, None, "test"));
        run_until(&mut sim, 47.0, |_| {});
        let under = sim.telemetry(1).unwrap().position_m.xy();
        assert!(sim.set_mode(1, VehicleMode::Land, "test"));
        run_until(&mut sim, 75.0, |_| {});
        let t = sim.telemetry(1).unwrap();
        assert!(!t.airborne, "{preset:?}");
        assert!(
            (t.position_m.xy() - under).norm() < 1.5,
            "{preset:?}: {}",
            t.position_m
        );
    }
    let mut sim = on_the_ground(Preset::Iris, 5.0);
    assert!(!sim.reposition(9, Vector3::zeros(), None, None, "test"));
    let nan = Vector3::new(f64::NAN, 0.0, 1.0);
    assert!(!sim.reposition(1, nan, None, None, "test"));
}
