//! Simulated UAVs as MAVLink systems: each UAV of a running [`Simulation`] gets its
//! own system id (its UAV id) and its own connection, sends HEARTBEAT, SYS_STATUS
//! (the energy model's battery), LOCAL_POSITION_NED, ATTITUDE and
//! GLOBAL_POSITION_INT, and takes the commands a ground station or the bridge
//! sends: arm/disarm, mode changes (PX4 custom modes; offboard refused, as PX4
//! refuses it, without a setpoint in the last 0.5 s), land, loiter, and
//! SET_POSITION_TARGET_LOCAL_NED offboard setpoints.

use crate::frames::GeoOrigin;
use crate::link::{header, open, Connection, Incoming, Signing};
use crate::messages::{self, parse_command, parse_setpoint, VehicleRequest};
use mavlink::dialects::common::{MavMessage, MavResult, COMMAND_ACK_DATA};
use mavlink::MavConnection;
use nalgebra::Vector3;
use skein_sim::{ModeChange, Simulation};
use std::collections::BTreeMap;
use std::sync::mpsc;
use std::sync::Arc;

/// Where each vehicle's local NED frame has its origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocalOrigin {
    /// At the UAV's start position, as an autopilot that booted there reports.
    Start,
    /// At Skein's world origin.
    World,
}

#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// One connection string per UAV, in scenario order.
    pub endpoints: Vec<String>,
    pub geo: GeoOrigin,
    pub local_origin: LocalOrigin,
    /// LOCAL_POSITION_NED and ATTITUDE rate; GLOBAL_POSITION_INT at a fifth of it,
    /// HEARTBEAT and SYS_STATUS at 1 Hz.
    pub telemetry_rate_hz: f64,
    pub signing: Option<Signing>,
    /// Battery cells in series, for the reported voltage.
    pub battery_cells: u32,
}

/// What one vehicle saw of its link.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub received: u64,
    pub setpoints: u64,
    /// Setpoints refused (bad frame, position setpoints, NaN), by reason.
    pub setpoints_refused: BTreeMap<String, u64>,
    /// Setpoints ignored because the vehicle was disarmed on the ground.
    pub setpoints_disarmed: u64,
    pub commands: u64,
    pub sent: u64,
}

struct VehicleLink {
    uav: u32,
    system_id: u8,
    conn: Arc<Connection>,
    rx: mpsc::Receiver<Incoming>,
    origin_m: Vector3<f64>,
    armed: bool,
    counters: LinkCounters,
}

/// The simulation's UAVs on MAVLink. Step it with [`VehicleServer::tick`] at the
/// simulation's plant rate (the caller keeps time).
pub struct VehicleServer {
    links: Vec<VehicleLink>,
    options: ServerOptions,
    telemetry_every: u64,
    heartbeat_every: u64,
    tick: u64,
    mode_log: Vec<ModeChange>,
}

impl VehicleServer {
    /// Opens one connection per UAV of `sim`. UAV ids must fit a MAVLink system id
    /// (1–255).
    pub fn new(sim: &Simulation, options: ServerOptions) -> Result<Self, String> {
        let ids = sim.uav_ids();
        if options.endpoints.len() != ids.len() {
            return Err(format!(
                "{} MAVLink endpoints for {} UAVs",
                options.endpoints.len(),
                ids.len()
            ));
        }
        let plant_hz = sim.scenario().sim.plant_rate_hz as f64;
        let mut links = Vec::new();
        for (uav, address) in ids.iter().zip(&options.endpoints) {
            let system_id = u8::try_from(*uav)
                .ok()
                .filter(|&s| s > 0)
                .ok_or_else(|| format!("UAV {uav}: a MAVLink system id is 1–255"))?;
            let (conn, rx) = open(address, options.signing)
                .map_err(|e| format!("UAV {uav}: MAVLink endpoint {address}: {e}"))?;
            let t = sim.telemetry(*uav).expect("listed UAV");
            let origin_m = match options.local_origin {
                LocalOrigin::Start => t.position_m,
                LocalOrigin::World => Vector3::zeros(),
            };
            links.push(VehicleLink {
                uav: *uav,
                system_id,
                conn,
                rx,
                origin_m,
                armed: t.airborne,
                counters: LinkCounters::default(),
            });
        }
        Ok(Self {
            telemetry_every: (plant_hz / options.telemetry_rate_hz).round().max(1.0) as u64,
            heartbeat_every: plant_hz.round().max(1.0) as u64,
            links,
            options,
            tick: 0,
            mode_log: Vec::new(),
        })
    }

    /// Takes in what arrived, then sends what is due. Call once per plant tick,
    /// before `sim.step`.
    pub fn tick(&mut self, sim: &mut Simulation) {
        for link in &mut self.links {
            while let Ok(inc) = link.rx.try_recv() {
                link.counters.received += 1;
                handle(link, sim, inc);
            }
        }
        self.mode_log.extend(sim.take_mode_changes());
        let telemetry = self.tick.is_multiple_of(self.telemetry_every);
        let global = self.tick.is_multiple_of(5 * self.telemetry_every);
        let heartbeat = self.tick.is_multiple_of(self.heartbeat_every);
        self.tick += 1;
        if !(telemetry || heartbeat) {
            // Nothing due this tick (most of them at 1 kHz).
            return;
        }
        for link in &mut self.links {
            let Some(t) = sim.telemetry(link.uav) else {
                continue;
            };
            link.armed |= t.airborne;
            let mut out = Vec::new();
            if heartbeat {
                out.push(MavMessage::HEARTBEAT(messages::vehicle_heartbeat(
                    t.mode, link.armed,
                )));
                out.push(MavMessage::SYS_STATUS(messages::sys_status(
                    &t,
                    self.options.battery_cells,
                )));
            }
            if telemetry {
                out.push(MavMessage::LOCAL_POSITION_NED(
                    messages::local_position_ned(&t, &link.origin_m),
                ));
                out.push(MavMessage::ATTITUDE(messages::attitude(&t)));
            }
            if global {
                out.push(MavMessage::GLOBAL_POSITION_INT(
                    messages::global_position_int(&t, &self.options.geo),
                ));
            }
            for m in out {
                // Nobody has written to a `udpin` link yet: nothing is sent.
                if matches!(link.conn.send(&header(link.system_id), &m), Ok(n) if n > 0) {
                    link.counters.sent += 1;
                }
            }
        }
    }

    /// Mode changes so far (commands, offboard timeouts), oldest first.
    pub fn take_mode_changes(&mut self) -> Vec<ModeChange> {
        std::mem::take(&mut self.mode_log)
    }

    /// Per UAV, what its link saw.
    pub fn counters(&self) -> Vec<(u32, LinkCounters)> {
        self.links
            .iter()
            .map(|l| (l.uav, l.counters.clone()))
            .collect()
    }
}

fn handle(link: &mut VehicleLink, sim: &mut Simulation, inc: Incoming) {
    let for_us = |target: u8| target == 0 || target == link.system_id;
    match inc.message {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) if for_us(m.target_system) => {
            match parse_setpoint(&m) {
                Ok(sp) => {
                    let on_ground = !sim.telemetry(link.uav).is_some_and(|t| t.airborne);
                    if !link.armed && on_ground {
                        link.counters.setpoints_disarmed += 1;
                    } else {
                        link.counters.setpoints += 1;
                        sim.set_offboard_setpoint(link.uav, sp);
                    }
                }
                Err(e) => {
                    *link
                        .counters
                        .setpoints_refused
                        .entry(e.to_string())
                        .or_insert(0) += 1
                }
            }
        }
        MavMessage::COMMAND_LONG(c) if for_us(c.target_system) => {
            link.counters.commands += 1;
            let from = inc.header.system_id;
            let result = match parse_command(&c) {
                VehicleRequest::Arm(true) => {
                    link.armed = true;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                VehicleRequest::Arm(false) => {
                    if sim.telemetry(link.uav).is_some_and(|t| t.airborne) {
                        MavResult::MAV_RESULT_DENIED
                    } else {
                        link.armed = false;
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                }
                VehicleRequest::Mode(skein_sim::VehicleMode::Offboard)
                    if !sim
                        .offboard_setpoint_age_s(link.uav)
                        .is_some_and(|age| age <= skein_sim::vehicle_link::OFFBOARD_TIMEOUT_S) =>
                {
                    // As PX4: no offboard without a setpoint stream.
                    MavResult::MAV_RESULT_DENIED
                }
                VehicleRequest::Mode(mode) => {
                    let reason = format!("MAVLink command from system {from}");
                    sim.set_mode(link.uav, mode, &reason);
                    MavResult::MAV_RESULT_ACCEPTED
                }
                VehicleRequest::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
            };
            let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: c.command,
                result,
            });
            let _ = link.conn.send(&header(link.system_id), &ack);
        }
        _ => {}
    }
}
