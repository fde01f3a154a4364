//! Which UAVs a simulation flies and where their messages go: the whole formation
//! on the simulated network, or one member of a distributed formation whose
//! messages come in through [`Simulation::deliver`] and go out through
//! [`Simulation::take_outbox`] (and, for a real vehicle, whose state comes in
//! through [`Simulation::set_external_state`]). The phases ask the [`Fleet`] where a
//! node is and hand it their broadcasts; none of them tests for member mode.

use super::uav::Airframe;
use super::{FormationRuntime, Simulation};
use crate::record::EventRow;
use crate::scenario::{Scenario, ScenarioError};
use crate::vehicle_link::{ExternalState, VehicleCommand};
use skein_formation::Graph;
use skein_law::Envelope;
use skein_vehicle::atmosphere::{seeded_rng, GaussianNoise};
use skein_vehicle::point_mass::PointMassState;

/// The UAVs flown here, as nodes of the graph, and the outlet of their broadcasts.
#[derive(Debug, Clone)]
pub(super) struct Fleet {
    /// The graph node of each UAV flown here, in order.
    nodes: Vec<usize>,
    /// For each node of the graph, its UAV here (if flown here).
    position_of_node: Vec<Option<usize>>,
    outlet: Outlet,
}

/// Where broadcasts go.
#[derive(Debug, Clone)]
enum Outlet {
    /// The simulated network (with its attack, outage and link models).
    Network,
    /// The caller's real network: messages wait here for [`Simulation::take_outbox`].
    Outbox(Vec<Envelope>),
}

impl Fleet {
    /// All `n` UAVs of the scenario on the simulated network.
    pub(super) fn whole(n: usize) -> Self {
        Self {
            nodes: (0..n).collect(),
            position_of_node: (0..n).map(Some).collect(),
            outlet: Outlet::Network,
        }
    }

    /// Node `node` of `n` alone, its broadcasts into an outbox.
    fn member(node: usize, n: usize) -> Self {
        let mut position_of_node = vec![None; n];
        position_of_node[node] = Some(0);
        Self {
            nodes: vec![node],
            position_of_node,
            outlet: Outlet::Outbox(Vec::new()),
        }
    }

    /// The graph node of the UAV at `position`.
    pub(super) fn node(&self, position: usize) -> usize {
        self.nodes[position]
    }

    /// The UAV flown here at graph node `node`, if any.
    pub(super) fn position_of(&self, node: usize) -> Option<usize> {
        self.position_of_node.get(node).copied().flatten()
    }

    /// Whether every UAV of the scenario is flown here: what the oracles that judge
    /// the formation as a whole (h1, reachability, inter-UAV geometry) need.
    pub(super) fn is_whole(&self) -> bool {
        matches!(self.outlet, Outlet::Network)
    }

    /// The graph node of the one UAV flown here (member mode).
    fn member_node(&self) -> Option<usize> {
        (!self.is_whole()).then(|| self.nodes[0])
    }

    /// Broadcasts `msg` from graph node `node` and records the event.
    pub(super) fn send(
        &mut self,
        f: &mut FormationRuntime,
        pending: &mut Vec<EventRow>,
        t_s: f64,
        node: usize,
        msg: &Envelope,
    ) {
        let ids = f.graph.ids();
        match &mut self.outlet {
            Outlet::Outbox(outbox) => {
                // The real network decides who hears it; a dead radio sends nothing.
                let receivers: Vec<u32> = f.graph.receivers(node).iter().map(|&i| ids[i]).collect();
                let silent = f.network.is_silent(node, t_s);
                if !silent {
                    outbox.push(*msg);
                }
                pending.push(EventRow {
                    t_s,
                    sender: msg.header.sender,
                    kind: msg.header.kind,
                    receivers: if silent {
                        Vec::new()
                    } else {
                        receivers.clone()
                    },
                    lost: if silent { receivers } else { Vec::new() },
                });
            }
            Outlet::Network => {
                let report = f.network.broadcast(t_s, node, msg);
                pending.push(EventRow {
                    t_s,
                    sender: msg.header.sender,
                    kind: msg.header.kind,
                    receivers: report.delivered.iter().map(|&i| ids[i]).collect(),
                    lost: report
                        .lost
                        .iter()
                        .chain(report.jammed.iter())
                        .map(|&i| ids[i])
                        .collect(),
                });
            }
        }
    }
}

impl Simulation {
    /// One UAV of the scenario's formation, for a process of the distributed runtime:
    /// the same plant, inner loops, controller and triggering rule as
    /// [`new`](Self::new), but only for `uav_id`. Its broadcasts go to an outbox
    /// ([`take_outbox`](Self::take_outbox)) instead of the simulated network, and the
    /// messages of its in-neighbours come in through [`deliver`](Self::deliver),
    /// which passes them through the scenario's attack and link models on the
    /// receiving side. What needs the other UAVs' true state (inter-UAV collision
    /// checks and the avoider's sensing of other UAVs, the h1 oracle, the leader's
    /// reachability) is not available here.
    pub fn member(scenario: Scenario, uav_id: u32) -> Result<Self, ScenarioError> {
        let Some(index) = scenario.uavs.iter().position(|u| u.id == uav_id) else {
            let ids: Vec<String> = scenario.uavs.iter().map(|u| u.id.to_string()).collect();
            return Err(ScenarioError::new(
                "uav",
                format!("no UAV {uav_id} in the scenario (UAVs: {})", ids.join(", ")),
            ));
        };
        let mut sim = Self::new(scenario)?;
        let n = sim.uavs.len();
        let own = sim.uavs.swap_remove(index);
        sim.uavs = vec![own];
        sim.fleet = Fleet::member(index, n);
        sim.checks_geometry = !sim.map.is_empty();
        Ok(sim)
    }

    /// Member mode: the UAV this simulation flies.
    pub fn member_uav(&self) -> Option<u32> {
        self.fleet.member_node().map(|_| self.uavs[0].id)
    }

    /// Member mode: the UAVs whose messages this UAV listens to (its in-neighbours
    /// in the communication graph; for the leader-follower scheme the one it
    /// follows is among them). Empty outside member mode.
    pub fn member_sources(&self) -> Vec<u32> {
        self.member_links(Graph::neighbours)
    }

    /// The in-neighbours of UAV `uav` (whose messages it listens to), in the
    /// order of [`Self::latest_received`]'s search; empty without a formation
    /// graph or for an unknown UAV.
    pub fn sources_of(&self, uav: u32) -> Vec<u32> {
        let Some(f) = self.formation.as_ref() else {
            return Vec::new();
        };
        let ids = f.graph.ids();
        ids.iter()
            .position(|&id| id == uav)
            .map(|k| f.graph.neighbours(k).iter().map(|&j| ids[j]).collect())
            .unwrap_or_default()
    }

    /// Member mode: the UAVs that listen to this one.
    pub fn member_receivers(&self) -> Vec<u32> {
        self.member_links(Graph::receivers)
    }

    fn member_links(&self, side: fn(&Graph, usize) -> &[usize]) -> Vec<u32> {
        let (Some(k), Some(f)) = (self.fleet.member_node(), self.formation.as_ref()) else {
            return Vec::new();
        };
        side(&f.graph, k)
            .iter()
            .map(|&j| f.graph.ids()[j])
            .collect()
    }

    /// Member mode: hands a message from the real network to this UAV, at the
    /// current simulated time. It goes through the scenario's attack, outage and
    /// link models for the link sender → this UAV (receiving-side injection) and
    /// reaches the controller at the first control step after its arrival. `None`
    /// when there is no such link (not member mode, or the sender is not an
    /// in-neighbour).
    pub fn deliver(&mut self, msg: &Envelope) -> Option<skein_net::LinkOutcome> {
        let k = self.fleet.member_node()?;
        let t = self.time_s();
        let f = self.formation.as_mut()?;
        let from = f
            .graph
            .ids()
            .iter()
            .position(|&id| id == msg.header.sender)?;
        f.network.relay(t, from, k, msg)
    }

    /// Member mode: the messages broadcast since the last call, oldest first.
    pub fn take_outbox(&mut self) -> Vec<Envelope> {
        match &mut self.fleet.outlet {
            Outlet::Outbox(outbox) => std::mem::take(outbox),
            Outlet::Network => Vec::new(),
        }
    }

    /// Member mode for a real vehicle: as [`member`](Self::member), but the UAV is
    /// not simulated — its state is what the vehicle last reported
    /// ([`set_external_state`](Self::set_external_state)), and the controller's
    /// output ([`vehicle_command`](Self::vehicle_command)) is for the caller to send
    /// to its autopilot. No measurement noise is added to the reports.
    pub fn member_external(scenario: Scenario, uav_id: u32) -> Result<Self, ScenarioError> {
        let mut sim = Self::member(scenario, uav_id)?;
        let a = &mut sim.uavs[0];
        a.airframe = Airframe::External {
            state: PointMassState {
                position_m: a.airframe.position(),
                velocity_mps: a.airframe.velocity(),
                world_from_body: a.airframe.attitude(),
            },
        };
        a.disturbances.processes.position_noise = GaussianNoise::new(0.0, seeded_rng(0, 0));
        Ok(sim)
    }

    /// The real vehicle's latest report (member mode for a real vehicle). Returns
    /// whether this is such a simulation.
    pub fn set_external_state(&mut self, s: &ExternalState) -> bool {
        if self.fleet.member_node().is_none() {
            return false;
        }
        match self.uavs.first_mut().map(|a| &mut a.airframe) {
            Some(Airframe::External { state }) => {
                state.position_m = s.position_m;
                state.velocity_mps = s.velocity_mps;
                state.world_from_body = s.world_from_body;
                true
            }
            _ => false,
        }
    }

    /// Member mode: the controller's latest output for its vehicle.
    pub fn vehicle_command(&self) -> Option<VehicleCommand> {
        self.fleet.member_node()?;
        let a = &self.uavs[0];
        Some(VehicleCommand {
            t_s: self.time_s(),
            accel_mps2: a.command.accel_mps2,
            yaw_rad: a.command.yaw_rad,
            velocity_estimate_mps: a
                .outer
                .velocity_estimate()
                .unwrap_or_else(|| a.airframe.velocity()),
        })
    }

    /// Member mode: whether the formation controller has lost its way to the
    /// leader (its in-neighbours overdue beyond its estimator's horizon): a vehicle
    /// link's cue to stop commanding.
    pub fn member_lost_leader(&self) -> bool {
        self.fleet.member_node().is_some() && self.uavs[0].outer.has_lost_leader()
    }

    /// Member mode: whether the UAV's law considers itself cut off now (Eq 11's τ
    /// as it sees it).
    pub fn member_denied(&self) -> bool {
        self.fleet.member_node().is_some() && self.uavs[0].outer.is_denied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_whole_fleet_flies_every_node_and_a_member_one() {
        let whole = Fleet::whole(3);
        assert!(whole.is_whole() && whole.member_node().is_none());
        assert_eq!((whole.node(2), whole.position_of(1)), (2, Some(1)));
        let member = Fleet::member(2, 3);
        assert!(!member.is_whole());
        assert_eq!(member.member_node(), Some(2));
        assert_eq!((member.node(0), member.position_of(2)), (2, Some(0)));
        assert_eq!((member.position_of(0), member.position_of(7)), (None, None));
        // A formation of one flown as a member is still a member.
        assert_eq!(Fleet::member(0, 1).member_node(), Some(0));
    }
}
