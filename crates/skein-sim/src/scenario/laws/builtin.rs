//! The built-in laws as registrations: the conventional position PID (`pid`),
//! the paper's distributed formation agent (`formation`) and the leader–follower
//! baseline of §3.2.3 (`leader-follower`). Each reads its settings from the
//! scenario's typed sections (`[controller]`, `[controller.pid]`, the trigger
//! and attack sections) and takes no `[controller.params]`.

use super::FlownTrigger;
use super::{read_params, LawContext, LawFactory, LawSetup};
use crate::scenario::keys;
use crate::scenario::{ObserverInput, PlantKind, Scenario, ScenarioError};
use skein_formation::agent::AgentConfig;
use skein_formation::{FormationAgent, LeaderFollowerLoop, PidLoop};
use skein_law::{Flown, FlownLaw};
use skein_vehicle::actuation::ActuationLag;
use skein_vehicle::estimator::ExtendedStateObserver;
use skein_vehicle::position::PositionPid;

/// A built-in law's `[controller.params]`: none (its settings are the scenario's
/// typed sections).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct NoParams {}

fn no_params(scenario: &Scenario) -> Result<(), ScenarioError> {
    read_params::<NoParams>(scenario).map(|_| ())
}

/// The conventional position PID within the vehicle's envelope.
pub fn position_pid(scenario: &Scenario, setup: &LawSetup<'_>) -> PositionPid {
    PositionPid::new(
        scenario.controller.pid,
        setup.max_horizontal_accel_mps2,
        setup.max_vertical_accel_mps2,
    )
}

/// The PID with its extended-state observer (the `pid` law, and the
/// leader–follower baseline's position loop).
fn pid_loop(scenario: &Scenario, setup: &LawSetup<'_>) -> Result<PidLoop, ScenarioError> {
    let observer = ExtendedStateObserver::new(
        setup.control_dt_s,
        scenario.controller.observer_bandwidth_radps,
        setup.uav.start_m,
    )
    .map_err(|e| ScenarioError::new(keys::CONTROLLER_OBSERVER_BANDWIDTH_RADPS, e.to_string()))?
    .with_measurement_delay(setup.measurement_delay_steps);
    Ok(PidLoop::new(position_pid(scenario, setup), observer))
}

/// `pid`: every UAV tracks its slot on its own; no network.
pub struct Pid;

impl LawFactory for Pid {
    fn uses_network(&self) -> bool {
        false
    }

    fn check(&self, scenario: &Scenario) -> Result<(), ScenarioError> {
        no_params(scenario)
    }

    fn build(
        &self,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Box<dyn FlownLaw>, ScenarioError> {
        Ok(Flown::boxed(pid_loop(cx.scenario, setup)?, setup.id()))
    }
}

/// `leader-follower`: each follower's PID tracks its parent's deviation.
pub struct LeaderFollower;

impl LawFactory for LeaderFollower {
    fn uses_network(&self) -> bool {
        true
    }

    fn check(&self, scenario: &Scenario) -> Result<(), ScenarioError> {
        no_params(scenario)
    }

    fn build(
        &self,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Box<dyn FlownLaw>, ScenarioError> {
        let scenario = cx.scenario;
        let graph = cx.graph.expect("validated: a network law has a graph");
        let index = setup.index;
        let u = setup.uav;
        // The leader if it hears it, else its first in-neighbour.
        let parent_id = (u.leader_gain == 0.0)
            .then(|| graph.neighbours(index).first().map(|&j| graph.ids()[j]))
            .flatten();
        // It sends only to UAVs that follow it.
        let sends = graph.receivers(index).iter().any(|&r| {
            scenario.uavs[r].leader_gain == 0.0 && graph.neighbours(r).first() == Some(&index)
        });
        let law = LeaderFollowerLoop::new(pid_loop(scenario, setup)?, u.id, parent_id, sends);
        Ok(Flown::boxed(law, u.id))
    }

    fn trigger(&self, _scenario: &Scenario) -> FlownTrigger {
        FlownTrigger::LeaderFollower
    }
}

/// `formation`: the paper's distributed agent (§2.2).
pub struct Paper;

impl LawFactory for Paper {
    fn uses_network(&self) -> bool {
        true
    }

    fn check(&self, scenario: &Scenario) -> Result<(), ScenarioError> {
        no_params(scenario)
    }

    fn build(
        &self,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Box<dyn FlownLaw>, ScenarioError> {
        let scenario = cx.scenario;
        let design = cx.design.expect("validated: a network law has a design");
        let f = &scenario.controller.formation;
        let u = setup.uav;
        let cfg = AgentConfig {
            id: u.id,
            offset_m: u.offset_m,
            leader_gain: u.leader_gain,
            neighbour_ids: setup.in_neighbours.clone(),
            trigger: f.flown_trigger(design),
            control_dt_s: setup.control_dt_s,
            leader_feedforward: f.leader_feedforward,
            disturbance_compensation: f.disturbance_compensation,
            max_horizontal_accel_mps2: setup.max_horizontal_accel_mps2,
            max_vertical_accel_mps2: setup.max_vertical_accel_mps2,
            actuation: match (scenario.sim.plant, f.observer_input) {
                (PlantKind::Quadrotor, ObserverInput::Realised) => {
                    Some(ActuationLag::of_vehicle(&scenario.vehicle))
                }
                _ => None,
            },
            measurement_delay_steps: setup.measurement_delay_steps,
            estimator: scenario.attack.estimator,
            detection_margin_s: scenario.attack.detection_margin_s,
            detection_misses: scenario.attack.detection_misses,
            neighbour_timeout_s: scenario.attack.neighbour_timeout_s,
        };
        let agent = FormationAgent::new(cfg, design.clone(), u.start_m).map_err(|e| {
            ScenarioError::new(keys::CONTROLLER_OBSERVER_OMEGA_RAD_S, e.to_string())
        })?;
        Ok(Flown::boxed(agent, u.id))
    }

    fn trigger(&self, scenario: &Scenario) -> FlownTrigger {
        FlownTrigger::of(&scenario.controller.formation.trigger.mode)
    }

    fn uses_paper_design(&self) -> bool {
        true
    }
}
