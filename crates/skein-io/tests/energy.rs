//! The energy model in a run, and the traditional leader–follower baseline.

mod common;
use common::{load, run};
use skein_sim::Outcome;

use skein_io::parse_scenario;
use skein_sim::{ControllerKind, Scenario};
use skein_vehicle::energy::EnergyParams;
use skein_vehicle::Preset;
use std::path::Path;

fn hover(preset: &str) -> Scenario {
    let text = format!(
        r#"
schema = 1
name = "hover-energy"
duration_s = 20.0
[vehicle]
preset = "{preset}"
[leader]
kind = "hover"
position_m = [0.0, 0.0, 10.0]
[[uav]]
id = 1
start_m = [0.0, 0.0, 10.0]
"#
    );
    parse_scenario(&text, Path::new("hover.toml")).unwrap()
}

/// A hover in calm air draws the preset's hover power, part by part.
#[test]
fn a_calm_hover_draws_the_model_hover_power() {
    for (name, preset) in [("iris", Preset::Iris), ("m300", Preset::M300)] {
        let scenario = hover(name);
        let g = scenario.sim.gravity_mps2;
        let s = run(scenario);
        let u = &s.uavs[0];
        let e = EnergyParams::for_preset(preset);
        let expected = e.hover_power_w(&preset.params(), g);
        assert!(
            (u.mean_power_w / expected - 1.0).abs() < 0.01,
            "{name}: {} W against {expected} W",
            u.mean_power_w
        );
        let parts = u.energy_rotor_shaft_j + u.energy_drive_loss_j + u.energy_avionics_j;
        assert!((parts - u.energy_j).abs() < 1e-9 * u.energy_j);
        assert!((u.energy_avionics_j - e.avionics_power_w * 20.0).abs() < 1e-6);
        assert_eq!(u.energy_radio_tx_j, 0.0, "a lone PID UAV sends nothing");
        assert!(u.battery_remaining < 1.0 && u.battery_remaining > 0.9);
    }
}

/// Every message costs its radio energy, sent and received.
#[test]
fn radio_energy_counts_the_messages() {
    let sc = load("pair-hover-self.toml");
    let e = EnergyParams::for_preset(sc.vehicle_preset);
    let s = run(sc);
    for u in &s.uavs {
        let sent = u.transmissions.unwrap() as f64;
        assert!((u.energy_radio_tx_j - sent * e.radio_tx_j_per_message).abs() < 1e-9);
        // Each UAV hears its one neighbour (no loss in this scenario).
        assert!(u.energy_radio_rx_j > 0.0);
    }
    let rx: f64 = s
        .uavs
        .iter()
        .map(|u| u.energy_radio_rx_j / e.radio_rx_j_per_message)
        .sum();
    let tx: f64 = s.uavs.iter().map(|u| u.transmissions.unwrap() as f64).sum();
    // Every message has one receiver here; the last ones may still be in flight.
    assert!((rx - tx).abs() <= 4.0, "received {rx}, sent {tx}");
}

/// The leader–follower baseline: the parent sends every control step, the follower
/// keeps its offset from the parent.
#[test]
fn the_leader_follower_baseline_follows_its_parent() {
    let mut sc = load("pair-hover-self.toml");
    sc.controller.kind = ControllerKind::LEADER_FOLLOWER;
    let rate = sc.sim.control_rate_hz as f64;
    let s = run(sc);
    assert_eq!(s.status, Outcome::Completed);
    let f = s.formation.as_ref().unwrap();
    assert_eq!(f.trigger, skein_sim::FlownTrigger::LeaderFollower);
    assert!(
        f.formation_error_ss_max_m.unwrap() < 0.1,
        "{:?}",
        f.formation_error_ss_max_m
    );
    // UAV 1 hears the leader and is UAV 2's parent; UAV 2 has no follower.
    let (u1, u2) = (&s.uavs[0], &s.uavs[1]);
    let per_s = u1.transmissions.unwrap() as f64 / s.simulated_s;
    assert!((per_s - rate).abs() < 0.1, "{per_s} messages/s");
    assert_eq!(u2.transmissions, Some(0));
}
