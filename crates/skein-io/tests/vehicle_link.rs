//! Vehicle links in the engine: simulated UAVs flown by offboard setpoints, hold
//! and land, and a formation controller flying "real" vehicles through
//! `member_external` — here the vehicles are another simulation, stepped in lock
//! step, which is what the MAVLink bridge does over UDP.

mod common;

use common::{hand_over, load};
use nalgebra::Vector3;
use skein_sim::Outcome;
use skein_sim::{
    ExternalState, MemoryRecorder, NullRecorder, OffboardSetpoint, Simulation, VehicleMode,
};

fn step_for(sim: &mut Simulation, seconds: f64) {
    let ticks = (seconds * sim.scenario().sim.plant_rate_hz as f64).round() as u64;
    for _ in 0..ticks {
        let Ok(going) = sim.step(&mut NullRecorder);
        assert!(going, "{:?}", sim.status());
    }
}

#[test]
fn offboard_velocity_setpoints_move_it_and_their_loss_means_hold() {
    let mut sc = load("pair-hover-self.toml");
    sc.duration_s = 40.0;
    sc.sim.settle_s = 10.0;
    let mut sim = Simulation::new(sc).unwrap();
    // Let the formation take off under its own controller, then take UAV 1 over.
    step_for(&mut sim, 15.0);
    let before = sim.telemetry(1).unwrap();
    assert_eq!(before.mode, VehicleMode::Auto);
    assert!(before.airborne && before.position_m.z > 8.0);
    assert!(sim.set_mode(1, VehicleMode::Offboard, "test"));
    for _ in 0..300 {
        // 3 s of 1 m/s east, sent at 100 Hz.
        sim.set_offboard_setpoint(
            1,
            OffboardSetpoint {
                velocity_mps: Some(Vector3::new(1.0, 0.0, 0.0)),
                ..Default::default()
            },
        );
        step_for(&mut sim, 0.01);
    }
    let moved = sim.telemetry(1).unwrap();
    let d = moved.position_m - before.position_m;
    assert!(d.x > 2.0 && d.y.abs() < 0.3 && d.z.abs() < 0.3, "{d:?}");
    assert!(
        (moved.velocity_mps.x - 1.0).abs() < 0.2,
        "{:?}",
        moved.velocity_mps
    );
    // Setpoints stop: after the timeout it holds where it was then.
    step_for(&mut sim, 4.0);
    let held = sim.telemetry(1).unwrap();
    assert_eq!(held.mode, VehicleMode::Hold);
    assert!(held.velocity_mps.norm() < 0.1, "{:?}", held.velocity_mps);
    assert!((held.position_m - moved.position_m).norm() < 1.0);
    let changes = sim.take_mode_changes();
    assert_eq!(changes.len(), 2, "{changes:?}");
    assert_eq!(
        (changes[0].from, changes[0].to),
        (VehicleMode::Auto, VehicleMode::Offboard)
    );
    assert_eq!(changes[1].to, VehicleMode::Hold);
    assert!(
        changes[1].reason.contains("setpoints stopped"),
        "{}",
        changes[1].reason
    );
    // UAV 2 never noticed anything: still the scenario's controller.
    assert_eq!(sim.telemetry(2).unwrap().mode, VehicleMode::Auto);
    // Land: down to the ground where it is.
    assert!(sim.set_mode(1, VehicleMode::Land, "test"));
    step_for(&mut sim, 16.0);
    let landed = sim.telemetry(1).unwrap();
    assert!(landed.position_m.z < 0.1, "{:?}", landed.position_m);
    assert!((landed.position_m.xy() - held.position_m.xy()).norm() < 0.5);
    assert!(!sim.set_mode(9, VehicleMode::Hold, "no such UAV"));
}

/// The formation's controllers in `member_external` simulations fly vehicles
/// simulated elsewhere, through acceleration setpoints and state reports.
#[test]
fn members_fly_external_vehicles_to_formation() {
    let mut sc = load("pair-hover-self.toml");
    sc.duration_s = 40.0;
    sc.sim.settle_s = 20.0;
    sc.network.latency_s = 0.0;
    let reference = {
        let mut sim = Simulation::new(sc.clone()).unwrap();
        let Ok(s) = sim.run(&mut NullRecorder, |_| true);
        s.formation.unwrap().formation_error_ss_rms_m.unwrap()
    };
    let mut vehicles = Simulation::new(sc.clone())
        .unwrap()
        .with_mode(VehicleMode::Offboard);
    let mut members: Vec<Simulation> = sc
        .uavs
        .iter()
        .map(|u| Simulation::member_external(sc.clone(), u.id).unwrap())
        .collect();
    let mut rec = MemoryRecorder::default();
    loop {
        for m in &mut members {
            let id = m.member_uav().unwrap();
            let t = vehicles.telemetry(id).unwrap();
            assert!(m.set_external_state(&ExternalState {
                position_m: t.position_m,
                velocity_mps: t.velocity_mps,
                world_from_body: t.world_from_body,
            }));
            let Ok(_) = m.step(&mut NullRecorder);
            let c = m.vehicle_command().unwrap();
            vehicles.set_offboard_setpoint(
                id,
                OffboardSetpoint {
                    accel_mps2: Some(c.accel_mps2),
                    yaw_rad: Some(c.yaw_rad),
                    ..Default::default()
                },
            );
        }
        hand_over(&mut members);
        let Ok(going) = vehicles.step(&mut rec);
        if !going {
            break;
        }
    }
    let summary = vehicles.summary();
    assert_eq!(
        summary.status,
        Outcome::Completed,
        "{:?}",
        summary.status_detail
    );
    assert!(
        vehicles.take_mode_changes().is_empty(),
        "nobody fell back to hold"
    );
    let rms = summary.formation.unwrap().formation_error_ss_rms_m.unwrap();
    let ratio = rms / reference;
    assert!(
        (0.8..=1.25).contains(&ratio),
        "rms {rms} against {reference}"
    );
    // A simulation that is not a member flying a real vehicle refuses reports.
    let mut plain = Simulation::member(sc.clone(), 1).unwrap();
    assert!(!plain.set_external_state(&ExternalState {
        position_m: Vector3::zeros(),
        velocity_mps: Vector3::zeros(),
        world_from_body: nalgebra::UnitQuaternion::identity(),
    }));
}
