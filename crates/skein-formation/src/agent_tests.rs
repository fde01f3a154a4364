//! Unit tests of [`FormationAgent`] on its own.

use super::*;
use crate::design::FormationGains;
use crate::graph::Graph;

const DT_S: f64 = 0.01;

/// UAV 2 of a pair: it hears the leader (c = 1) and UAV 1.
fn agent(mode: TriggerMode) -> FormationAgent {
    agent_with(mode, FormationGains::default())
}

fn agent_with(mode: TriggerMode, gains: FormationGains) -> FormationAgent {
    let graph = Graph::new(&[1, 2], &[[1, 2], [2, 1]], &[1.0, 1.0]).unwrap();
    let design = FormationDesign::new(gains, &graph).unwrap();
    let cfg = AgentConfig {
        id: 2,
        offset_m: Vector3::new(0.0, 1.0, 0.0),
        leader_gain: 1.0,
        neighbour_ids: vec![1],
        trigger: TriggerConfig {
            mode,
            ..TriggerConfig::default()
        },
        control_dt_s: DT_S,
        leader_feedforward: true,
        disturbance_compensation: false,
        max_horizontal_accel_mps2: 8.0,
        max_vertical_accel_mps2: 8.0,
        actuation: None,
        measurement_delay_steps: 0,
        estimator: DenialEstimator::Predictive,
        detection_margin_s: 0.05,
        detection_misses: 1,
        neighbour_timeout_s: 1.0,
    };
    FormationAgent::new(cfg, design, Vector3::new(0.0, 1.0, 0.0)).unwrap()
}

fn hover() -> ReferenceSample {
    ReferenceSample::default()
}

#[test]
fn the_first_step_triggers_and_promises_the_next_message() {
    let mut a = agent(TriggerMode::SelfTriggered(SelfTriggerRule::Predictive));
    let out = a.step(0.0, &Vector3::new(0.0, 1.0, 0.0), &hover());
    let msg = out.broadcast.expect("a trigger broadcasts");
    assert!(out.triggered && msg.kind == MessageKind::Trigger && msg.seq == 1);
    assert!(msg.next_due_s > 0.0 && msg.next_due_s <= a.config().trigger.max_interval_s);
    // On its slot and at rest: nothing to correct.
    assert!(out.accel_cmd_mps2.norm() < 1e-9, "{}", out.accel_cmd_mps2);
}

#[test]
fn off_its_slot_the_agent_pulls_back_towards_it() {
    let mut a = agent(TriggerMode::Continuous);
    let out = a.step(0.0, &Vector3::new(0.5, 1.0, 0.0), &hover());
    assert!(out.accel_cmd_mps2.x < 0.0, "{}", out.accel_cmd_mps2);
    assert!(a.delta_hat()[0] > 0.0);
}

#[test]
fn periodic_triggering_keeps_its_rate() {
    let mut a = agent(TriggerMode::Periodic { rate_hz: 10.0 });
    let p = Vector3::new(0.0, 1.0, 0.0);
    let triggers = (0..100)
        .filter(|k| a.step(*k as f64 * DT_S, &p, &hover()).triggered)
        .count();
    assert_eq!(triggers, 10);
}

/// A trigger message from UAV 1 stamped `t_s`, promising the next by 0.1 s later.
fn heard_from_1(seq: u64, t_s: f64) -> StateMessage {
    StateMessage {
        sender: 1,
        seq,
        stamp_s: t_s,
        kind: MessageKind::Trigger,
        delta_hat: [0.0; 6],
        z: [0.0; 6],
        feedback_mps2: [0.0; 3],
        output_error_m: [0.0; 3],
        next_due_s: t_s + 0.1,
    }
}

#[test]
fn an_overdue_neighbour_is_a_denial_and_its_return_ends_it() {
    let mut a = agent(TriggerMode::SelfTriggered(SelfTriggerRule::Predictive));
    let p = Vector3::new(0.0, 1.0, 0.0);
    assert!(a.receive(&heard_from_1(1, 0.0)));
    assert!(!a.receive(&heard_from_1(1, 0.0)), "a duplicate is ignored");
    a.step(0.05, &p, &hover());
    assert!(!a.is_denied());
    // Due at 0.1 s, margin 0.05 s: cut off after 0.15 s.
    a.step(0.2, &p, &hover());
    assert!(a.is_denied());
    assert!(a.receive(&heard_from_1(2, 0.2)));
    a.step(0.21, &p, &hover());
    assert!(!a.is_denied());
}

#[test]
fn with_misses_tolerated_a_lost_message_is_not_a_denial_but_silence_is() {
    let mut a = agent(TriggerMode::SelfTriggered(SelfTriggerRule::Predictive));
    a.cfg.detection_misses = 3;
    a.cfg.trigger.max_interval_s = 0.1;
    let p = Vector3::new(0.0, 1.0, 0.0);
    assert!(a.receive(&heard_from_1(1, 0.0)));
    // Due at 0.1 s, margin 0.05 s, two more misses of 0.1 s each: 0.35 s.
    a.step(0.2, &p, &hover());
    assert!(!a.is_denied(), "one lost message is not a denial");
    a.step(0.34, &p, &hover());
    assert!(!a.is_denied());
    a.step(0.36, &p, &hover());
    assert!(a.is_denied(), "three in a row are");
}

#[test]
fn a_departed_uav_tracks_silently_and_rejoins_near_its_slot() {
    let mut a = agent(TriggerMode::Continuous);
    a.track_only(&Vector3::new(3.0, 1.0, 0.0), &Vector3::zeros());
    assert!(a.is_rejoining());
    // Far from the slot: flies to it on the plan alone, sends nothing.
    let out = a.step(0.0, &Vector3::new(3.0, 1.0, 0.0), &hover());
    assert!(out.broadcast.is_none() && !out.triggered && a.is_rejoining());
    // Back on the slot (the observer converges): rejoins and triggers.
    let mut rejoined = false;
    for k in 1..400 {
        let out = a.step(k as f64 * DT_S, &Vector3::new(0.0, 1.0, 0.0), &hover());
        if out.triggered {
            rejoined = true;
            break;
        }
    }
    assert!(rejoined && !a.is_rejoining());
}

/// The predictive rule's lead: the feedback held (and sent) is Eq 18's at the z
/// predicted the lead's fraction of the planned interval ahead, the prediction
/// and the plan computed here from the public rule; without the lead, Eq 18's at
/// the trigger's z.
#[test]
fn with_a_lead_the_held_feedback_is_eq_18_at_the_predicted_z() {
    let eq18 = |d: &FormationDesign, z: &Vector6<f64>| -> Vector3<f64> {
        -(z.fixed_rows::<3>(0) * d.kp + z.fixed_rows::<3>(3) * d.kv) * d.gains.eta1
    };
    let mode = TriggerMode::SelfTriggered(SelfTriggerRule::Predictive);
    let off_slot = Vector3::new(0.4, 1.3, -0.2);
    for lead in [0.0, 0.125, 0.5] {
        let mut a = agent_with(
            mode,
            FormationGains {
                hold_lead: lead,
                ..Default::default()
            },
        );
        let out = a.step(0.0, &off_slot, &hover());
        let msg = out.broadcast.expect("the first step triggers");
        let (d, tc) = (a.design.clone(), a.config().trigger);
        let z = a.held_z();
        // No message from UAV 1 yet: the consensus input is the own feedback (c = 1).
        let w0 = eq18(&d, &z);
        let planned = trigger::predictive_delay_s(
            &z,
            &z,
            &w0,
            d.gains.xi1,
            tc.floor,
            DT_S,
            0.0,
            tc.max_interval_s,
            None,
        )
        .max(tc.min_dwell_s);
        let steps = (lead * planned / DT_S).round();
        let expected = if steps >= 1.0 {
            eq18(&d, &trigger::predict_z(&z, &w0, steps * DT_S))
        } else {
            w0
        };
        let held = Vector3::from_column_slice(&msg.feedback_mps2);
        assert!(
            (held - expected).norm() < 1e-12,
            "lead {lead}: {held} vs {expected}"
        );
        assert!(
            (out.accel_cmd_mps2 - expected).norm() < 1e-12,
            "lead {lead}"
        );
        if lead > 0.0 {
            assert!(
                steps >= 1.0 && (held - w0).norm() > 1e-3,
                "lead {lead}: no lead taken"
            );
        }
    }
}
