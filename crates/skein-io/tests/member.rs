//! Member mode (one UAV per simulation, as the distributed runtime runs it) against
//! the whole-formation engine: shuttling the outboxes between members in lock step
//! must reproduce the engine's trajectory exactly when the link delivers instantly.

mod common;

use common::{hand_over, load};
use skein_sim::{MemoryRecorder, Scenario, Simulation};

/// Runs every UAV of `scenario` as its own member simulation, delivering each
/// broadcast to every member after the tick it was sent in.
fn lockstep(scenario: &Scenario) -> MemoryRecorder {
    let mut members: Vec<Simulation> = scenario
        .uavs
        .iter()
        .map(|u| Simulation::member(scenario.clone(), u.id).unwrap())
        .collect();
    let mut rec = MemoryRecorder::default();
    loop {
        let mut going = false;
        for m in &mut members {
            going |= m.step(&mut rec).unwrap();
        }
        hand_over(&mut members);
        if !going {
            break;
        }
    }
    rec
}

fn sorted(mut rec: MemoryRecorder) -> MemoryRecorder {
    rec.rows
        .sort_by(|a, b| a.t_s.total_cmp(&b.t_s).then(a.uav.cmp(&b.uav)));
    rec.events
        .sort_by(|a, b| a.t_s.total_cmp(&b.t_s).then(a.sender.cmp(&b.sender)));
    rec
}

fn check(file: &str, duration_s: f64) {
    let mut scenario = load(file);
    scenario.duration_s = duration_s;
    scenario.sim.settle_s = duration_s / 2.0;
    // The members hand messages over one tick after they were sent; with the
    // scenario's latency the engine would deliver them a tick earlier.
    scenario.network.latency_s = 0.0;
    let mut whole = Simulation::new(scenario.clone()).unwrap();
    let mut rec = MemoryRecorder::default();
    let Ok(summary) = whole.run(&mut rec, |_| true);
    let members = sorted(lockstep(&scenario));
    let rec = sorted(rec);
    assert_eq!(rec.rows.len(), members.rows.len(), "{file}");
    for (a, b) in rec.rows.iter().zip(&members.rows) {
        assert_eq!(a, b, "{file}: rows differ at t = {} UAV {}", a.t_s, a.uav);
    }
    // Same transmissions at the same instants (who hears them is the network's
    // business in member mode).
    let times = |r: &MemoryRecorder| -> Vec<(u64, u32)> {
        r.events
            .iter()
            .map(|e| (e.t_s.to_bits(), e.sender))
            .collect()
    };
    assert_eq!(times(&rec), times(&members), "{file}");
    assert!(summary.formation.unwrap().transmissions_total > 10);
}

#[test]
fn members_in_lockstep_equal_the_engine_pair() {
    check("pair-hover-self.toml", 20.0);
}

#[test]
fn members_in_lockstep_equal_the_engine_ring() {
    check("ring5-hover-self.toml", 10.0);
}

#[test]
fn member_rejects_an_unknown_uav() {
    let e = Simulation::member(load("pair-hover-self.toml"), 9).unwrap_err();
    assert_eq!(e.field, "uav");
    assert!(e.message.contains("no UAV 9"), "{}", e.message);
}
