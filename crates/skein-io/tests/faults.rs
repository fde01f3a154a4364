//! Denial-of-service attacks: scenario files in, the fault-tolerance numbers out.

mod common;
use common::{load, run};
use skein_sim::Outcome;

use skein_formation::agent::DenialEstimator;
use skein_sim::{Simulation, Summary};
use std::path::Path;

fn ss_max(s: &Summary) -> f64 {
    s.formation
        .as_ref()
        .unwrap()
        .formation_error_ss_max_m
        .unwrap()
}

fn worst_during_attack(s: &Summary) -> f64 {
    s.uavs
        .iter()
        .map(|u| u.formation_error_max_during_attack_m.unwrap())
        .fold(0.0, f64::max)
}

#[test]
fn the_predictive_estimator_rides_out_80_percent_duty_and_random_attacks() {
    for file in [
        "pair-dos-80.toml",
        "pair-dos-random.toml",
        "ring5-dos-80.toml",
        "ring5-dos-random.toml",
    ] {
        let s = run(load(file));
        assert_eq!(s.status, Outcome::Completed, "{file}");
        assert!(s.attack_time_s.unwrap() > 5.0, "{file}");
        assert!(
            worst_during_attack(&s) < 0.1,
            "{file}: {}",
            worst_during_attack(&s)
        );
        for u in &s.uavs {
            let rec = u.recovery_time_s.unwrap_or(f64::INFINITY);
            assert!(rec < 5.0, "{file} UAV {}: recovery {rec}", u.id);
            assert_eq!(u.false_alarms, Some(0), "{file} UAV {}", u.id);
            let delay = u.detection_delay_s.unwrap();
            assert!(
                delay > 0.0 && delay < 0.3,
                "{file} UAV {}: detection delay {delay}",
                u.id
            );
        }
    }
}

#[test]
fn the_papers_estimator_fails_where_the_notes_say() {
    // Eqs 22–23 as printed extrapolate z open-loop: at 50 % duty the pair diverges.
    let mut s = load("pair-dos-50.toml");
    s.attack.estimator = DenialEstimator::Paper;
    let paper = run(s.clone());
    // It either ends the run (divergence, attitude limit, collision) or flies on
    // metres off its slot without ever converging (12–16 m with the lag-aware
    // attitude loop, docs/faults.md).
    assert!(
        paper.status != Outcome::Completed
            || (!paper.converged && worst_during_attack(&paper) > 1.0),
        "the paper's estimator survived 50 % duty: {} {}",
        paper.status,
        worst_during_attack(&paper)
    );
    s.attack.estimator = DenialEstimator::Predictive;
    let predictive = run(s);
    assert_eq!(predictive.status, Outcome::Completed);
    assert!(worst_during_attack(&predictive) < 0.05);
    // At 20 % duty the paper's estimator holds.
    let mut mild = load("pair-dos-20.toml");
    mild.attack.estimator = DenialEstimator::Paper;
    assert_eq!(run(mild).status, Outcome::Completed);
}

#[test]
fn without_an_attack_nobody_switches() {
    let s = run(load("pair-hover-self.toml"));
    assert_eq!(s.attack_time_s, None);
    assert!(s
        .uavs
        .iter()
        .all(|u| u.false_alarms == Some(0) && u.detections == Some(0)));
    assert!(s
        .uavs
        .iter()
        .all(|u| u.formation_error_max_during_attack_m.is_none() && u.recovery_time_s.is_none()));
}

#[test]
fn bursty_loss_keeps_the_formation_and_is_seen_as_false_alarms() {
    let pair = run(load("pair-bursty-30.toml"));
    assert_eq!(pair.status, Outcome::Completed);
    let f = pair.formation.as_ref().unwrap();
    assert!(
        f.formation_error_ss_max_m.unwrap() < 0.05,
        "pair {:?}",
        f.formation_error_ss_max_m
    );
    // Bursts look like short denials to the UAVs: they switch, and the simulator
    // (which knows there was no attack) calls it a false alarm.
    assert!(pair.uavs.iter().all(|u| u.false_alarms.unwrap() > 0));
    // The directed ring, one neighbour per UAV: bursts long enough to time a
    // neighbour out make a UAV hold its position until it hears it again.
    let ring = run(load("ring5-bursty-30.toml"));
    assert_eq!(ring.status, Outcome::Completed);
    // docs/faults.md: 0.017 m steady-state max on the file's seed, 0.029 m the
    // worst of 20 seeds (the bound is within 3× of the first).
    let ring_max = ss_max(&ring);
    assert!(ring_max < 0.05, "ring {ring_max}");
}

/// Seed 16 of the bursty pair threw UAV 2 past 90° in its take-off (t = 5.2 s)
/// once PX4's default mixer flew it: the projected collective fell to zero, and
/// the roll and pitch torque with it. The least collective
/// (`skein_vehicle::inner::MIN_COLLECTIVE_FRACTION`, PX4's `MPC_THR_MIN`) keeps
/// the torque to turn back (docs/vehicles.md). Since the attitude loop's rate
/// shaping this seed no longer nears 90° (41.6° at most even without the floor,
/// measured), so the run guards against both coming undone; the floor alone is
/// tested in `skein_vehicle::inner` (`a_uav_thrown_past_90_degrees_…`).
#[test]
fn the_bursty_pair_keeps_its_attitude_on_the_seed_that_flipped() {
    let mut s = load("pair-bursty-30.toml");
    s.seed = 16;
    // The file as it flipped: the default neighbour timeout, before the file
    // shortened it.
    s.attack.neighbour_timeout_s = 1.0;
    let pair = run(s);
    assert_eq!(pair.status, Outcome::Completed, "{:?}", pair.status_detail);
    assert!(ss_max(&pair) < 0.05, "{}", ss_max(&pair));
}

#[test]
fn bad_attack_sections_are_refused() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/pair-dos-50.toml"),
    )
    .unwrap();
    let e = skein_io::parse_scenario(
        &text.replace("duty = 0.5", "duty = 1.5"),
        Path::new("a.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("attack") && e.contains("duty"), "{e}");
    let e = skein_io::parse_scenario(&text.replace("period_s = 2.0\n", ""), Path::new("a.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("attack.period_s"), "{e}");
    let e = skein_io::parse_scenario(
        &text.replace("estimator = \"predictive\"", "estimator = \"magic\""),
        Path::new("a.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("magic"), "{e}");
}

#[test]
fn a_lost_radio_never_brings_the_others_down() {
    let s = run(load("pair-radio-loss.toml"));
    assert_eq!(s.status, Outcome::Completed);
    assert_eq!(s.unreachable_uavs, vec![2]);
    let (u1, u2) = (&s.uavs[0], &s.uavs[1]);
    // UAV 2 hears neither the leader nor a live neighbour: it holds its position
    // from about a second after its radio dies until it is back.
    let lost = u2.lost_leader_s.unwrap();
    assert!(lost > 20.0 && lost < 22.0, "{lost}");
    assert!((u2.lost_leader_time_s.unwrap() - 13.9).abs() < 0.5);
    assert_eq!(u1.lost_leader_s, None);
    // Both are back in formation after the outage.
    assert!(ss_max(&s) < 0.03);
    let ring = run(load("ring5-radio-loss.toml"));
    assert_eq!(ring.status, Outcome::Completed);
    assert_eq!(ring.unreachable_uavs, vec![3, 4, 5]);
    let held: Vec<u32> = ring
        .uavs
        .iter()
        .filter(|u| u.lost_leader_s.is_some())
        .map(|u| u.id)
        .collect();
    assert_eq!(held, vec![3, 4]);
    assert!(ss_max(&ring) < 0.03);
}

#[test]
fn a_departing_uav_lands_and_rejoins_without_dragging_the_others() {
    let mut sim = Simulation::new(load("pair-leave-rejoin.toml")).unwrap();
    let mut rec = skein_sim::record::MemoryRecorder::default();
    let Ok(s) = sim.run(&mut rec, |_| true);
    assert_eq!(s.status, Outcome::Completed);
    let (u1, u2) = (&s.uavs[0], &s.uavs[1]);
    assert!(
        (u2.absent_time_s.unwrap() - 15.0).abs() < 0.05,
        "{:?}",
        u2.absent_time_s
    );
    assert_eq!(u1.absent_time_s, Some(0.0));
    assert!(ss_max(&s) < 0.03);
    // UAV 1 hears the leader: it keeps its slot while UAV 2 is away and when it
    // comes back (the returning UAV flies to its slot before it rejoins).
    let worst_uav1 = rec
        .rows
        .iter()
        .filter(|r| r.uav == 1 && r.t_s >= 15.0)
        .map(|r| r.formation_error_m)
        .fold(0.0, f64::max);
    assert!(worst_uav1 < 0.05, "UAV 1 dragged to {worst_uav1} m");
}

#[test]
fn losses_are_attributed_to_their_cause() {
    let s = run(load("ring5-leave-rejoin.toml"));
    assert_eq!(s.status, Outcome::Completed);
    let cause = |id: u32| {
        s.uavs
            .iter()
            .find(|u| u.id == id)
            .unwrap()
            .lost_cause
            .as_deref()
    };
    assert_eq!(cause(3), Some("left the formation (landed)"));
    assert_eq!(cause(4), Some("cut off from the leader"));
    assert_eq!(cause(1), None);
    assert!(ss_max(&s) < 0.03);
    let radio = run(load("pair-radio-loss.toml"));
    assert_eq!(radio.uavs[1].lost_cause.as_deref(), Some("radio silent"));
}

#[test]
fn a_link_can_have_impairments_of_its_own() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/pair-hover-self.toml"),
    )
    .unwrap()
    .replace("duration_s = 100.0", "duration_s = 20.0")
    .replace("settle_s = 40.0", "settle_s = 10.0")
    .replace(
        "loss = 0.0\n",
        "loss = 0.0\n\n[[network.link]]\nfrom = 2\nto = 1\nloss = 0.4\nlatency_ms = 10.0\n",
    );
    let scenario = skein_io::parse_scenario(&text, Path::new("own-link.toml")).unwrap();
    let mut sim = Simulation::new(scenario).unwrap();
    let mut rec = skein_sim::record::MemoryRecorder::default();
    let Ok(summary) = sim.run(&mut rec, |_| true);
    assert_eq!(summary.status, Outcome::Completed);
    let lost_share = |sender: u32| {
        let sent: Vec<_> = rec.events.iter().filter(|e| e.sender == sender).collect();
        sent.iter().filter(|e| !e.lost.is_empty()).count() as f64 / sent.len() as f64
    };
    assert!(lost_share(1) < 0.01, "{}", lost_share(1));
    assert!((lost_share(2) - 0.4).abs() < 0.1, "{}", lost_share(2));
    // An override for a link that does not exist is refused.
    let bad = text.replace("from = 2\nto = 1\n", "from = 2\nto = 2\n");
    let e = skein_io::parse_scenario(&bad, Path::new("own-link.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("network.link[0]"), "{e}");
}
