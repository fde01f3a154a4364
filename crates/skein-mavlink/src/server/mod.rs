//! Simulated UAVs as MAVLink systems, as PX4 SITL presents them: each UAV of a
//! running [`Simulation`] is MAVLink system `id` (its UAV id) with one or more UDP
//! links (by default PX4's multi-vehicle SITL ports: the offboard API link to
//! 14540 + i and the ground-station link to 14550, each with PX4's stream set),
//! serving every client that writes to it. It answers the microservices PX4
//! clients rely on (commands long and int, parameters, missions, message
//! intervals, AUTOPILOT_VERSION, HOME_POSITION, TIMESYNC, PING) and flies the
//! modes PX4 has for a multicopter (hold, take-off, mission, return, land,
//! offboard), refusing what PX4 refuses. docs/mavlink.md lists every message.

// PX4's clients still send (and expect answers to) messages and frames MAVLink
// has deprecated: MISSION_ITEM, MISSION_REQUEST, SET_MODE, PING, the *_INT frames.
#[allow(deprecated)]
mod commands;
#[allow(deprecated)]
pub mod mission;
pub mod params;
pub mod streams;

use crate::frames::GeoOrigin;
use crate::link::{Incoming, Signing};
use crate::udp::{Datagram, UdpLink};
use mavlink::dialects::common::*;
use mavlink::Message;
use nalgebra::Vector3;
use skein_sim::{ModeChange, Simulation, VehicleMode};
use std::collections::BTreeMap;
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::mpsc;
use std::sync::Arc;
pub use streams::StreamSet;

/// Where each vehicle's local NED frame has its origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocalOrigin {
    /// At the UAV's start position, as an autopilot that booted there reports.
    Start,
    /// At Skein's world origin.
    World,
}

/// One UDP link of a vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Endpoint {
    /// The vehicle's own address (port 0: any free port).
    pub bind: SocketAddr,
    /// Where the stream goes before anyone writes (PX4's remote port), if anywhere.
    pub remote: Option<SocketAddr>,
    pub streams: StreamSet,
}

fn resolve(host_port: &str) -> Result<SocketAddr, String> {
    host_port
        .to_socket_addrs()
        .map_err(|e| format!("{host_port}: {e}"))?
        .next()
        .ok_or_else(|| format!("{host_port}: no address"))
}

impl Endpoint {
    /// `udpin:HOST:PORT` (listen there, serve whoever writes) or
    /// `udpout:HOST:PORT` (send there from a free port, and to whoever writes).
    pub fn parse(spec: &str, streams: StreamSet) -> Result<Self, String> {
        if let Some(a) = spec.strip_prefix("udpin:") {
            Ok(Self {
                bind: resolve(a)?,
                remote: None,
                streams,
            })
        } else if let Some(a) = spec.strip_prefix("udpout:") {
            let remote = resolve(a)?;
            let any: SocketAddr = if remote.is_ipv4() {
                "0.0.0.0:0".parse().expect("address")
            } else {
                "[::]:0".parse().expect("address")
            };
            Ok(Self {
                bind: any,
                remote: Some(remote),
                streams,
            })
        } else {
            Err(format!(
                "{spec}: a vehicle endpoint is udpin:HOST:PORT or udpout:HOST:PORT"
            ))
        }
    }

    /// PX4 multi-vehicle SITL's links of instance `i` (0-based): the offboard API
    /// link from port `offboard_port + 40 + i` to `host:offboard_port + i`, and the
    /// ground-station link from `gcs_port + 4020 + i` to `host:gcs_port` (with
    /// PX4's defaults 14540 and 14550: from 14580 + i to 14540 + i, from
    /// 18570 + i to 14550).
    pub fn px4_sitl(
        i: usize,
        host: &str,
        offboard_port: u16,
        gcs_port: u16,
    ) -> Result<Vec<Self>, String> {
        let port = |base: u16, add: usize| {
            u16::try_from(base as usize + add)
                .map_err(|_| format!("instance {i}: port {base} + {add} is beyond 65535"))
        };
        let bind_host = "0.0.0.0";
        Ok(vec![
            Self {
                bind: resolve(&format!("{bind_host}:{}", port(offboard_port, 40 + i)?))?,
                remote: Some(resolve(&format!("{host}:{}", port(offboard_port, i)?))?),
                streams: StreamSet::Onboard,
            },
            Self {
                bind: resolve(&format!("{bind_host}:{}", port(gcs_port, 4020 + i)?))?,
                remote: Some(resolve(&format!("{host}:{gcs_port}"))?),
                streams: StreamSet::Normal,
            },
        ])
    }
}

#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// Each UAV's links, in scenario order.
    pub endpoints: Vec<Vec<Endpoint>>,
    pub geo: GeoOrigin,
    pub local_origin: LocalOrigin,
    /// If set, the rate of LOCAL_POSITION_NED, ATTITUDE and ATTITUDE_QUATERNION
    /// on onboard links (Hz) instead of PX4's.
    pub pose_rate_hz: Option<f64>,
    pub signing: Option<Signing>,
    /// Battery cells in series, for the reported voltage.
    pub battery_cells: u32,
    /// PX4 parameters set at start (`NAME`, value), as a SITL parameter file.
    pub params: Vec<(String, f32)>,
}

/// What one vehicle saw of its links.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub received: u64,
    pub setpoints: u64,
    /// Setpoints refused (bad frame, NaN), by reason.
    pub setpoints_refused: BTreeMap<String, u64>,
    /// Setpoints ignored because the vehicle was disarmed on the ground.
    pub setpoints_disarmed: u64,
    pub commands: u64,
    /// Commands answered other than ACCEPTED, by command and result.
    pub commands_refused: BTreeMap<String, u64>,
    pub sent: u64,
    /// Each link's peers at the end (the clients it served).
    pub peers: Vec<Vec<String>>,
}

struct Link {
    udp: Arc<UdpLink>,
    rx: mpsc::Receiver<Datagram>,
    streams: streams::Streams,
}

/// The autopilot's side of one simulated vehicle.
struct Vehicle {
    uav: u32,
    system_id: u8,
    links: Vec<Link>,
    origin_m: Vector3<f64>,
    armed: bool,
    armed_at_s: f64,
    flew_since_arming: bool,
    on_ground_since_s: Option<f64>,
    mission: mission::MissionStore,
    counters: LinkCounters,
    statustext: Vec<(MavSeverity, String)>,
    /// What a command asked for, sent after its COMMAND_ACK (as PX4 orders them).
    after_ack: Vec<(usize, MavMessage)>,
}

/// The simulation's UAVs on MAVLink. Step it with [`VehicleServer::tick`] at the
/// simulation's plant rate (the caller keeps time).
pub struct VehicleServer {
    vehicles: Vec<Vehicle>,
    options: ServerOptions,
    tick: u64,
    mode_log: Vec<ModeChange>,
}

impl VehicleServer {
    /// Opens every UAV's links. UAV ids must fit a MAVLink system id (1–255).
    pub fn new(sim: &mut Simulation, options: ServerOptions) -> Result<Self, String> {
        let ids = sim.uav_ids();
        if options.endpoints.len() != ids.len() {
            return Err(format!(
                "{} MAVLink endpoint lists for {} UAVs",
                options.endpoints.len(),
                ids.len()
            ));
        }
        let plant_hz = sim.scenario().sim.plant_rate_hz as f64;
        let mut vehicles = Vec::new();
        for (uav, endpoints) in ids.iter().zip(&options.endpoints) {
            let system_id = u8::try_from(*uav)
                .ok()
                .filter(|&s| s > 0)
                .ok_or_else(|| format!("UAV {uav}: a MAVLink system id is 1–255"))?;
            let mut links = Vec::new();
            for e in endpoints {
                let (udp, rx) = UdpLink::bind(e.bind, e.remote, options.signing)
                    .map_err(|err| format!("UAV {uav}: MAVLink endpoint {}: {err}", e.bind))?;
                let streams = streams::Streams::new(
                    e.streams,
                    plant_hz,
                    options
                        .pose_rate_hz
                        .filter(|_| e.streams == StreamSet::Onboard),
                );
                links.push(Link { udp, rx, streams });
            }
            let mut ap = sim.autopilot_params(*uav).expect("listed UAV");
            for (name, value) in &options.params {
                let i = params::index_of(name)
                    .ok_or_else(|| format!("parameter {name}: not one this vehicle has"))?;
                ap = params::set(&ap, i, *value).map_err(|e| format!("parameter {e}"))?;
            }
            sim.set_autopilot_params(*uav, ap)?;
            let t = sim.telemetry(*uav).expect("listed UAV");
            let origin_m = match options.local_origin {
                LocalOrigin::Start => t.position_m,
                LocalOrigin::World => Vector3::zeros(),
            };
            vehicles.push(Vehicle {
                uav: *uav,
                system_id,
                links,
                origin_m,
                armed: t.airborne,
                armed_at_s: 0.0,
                flew_since_arming: t.airborne,
                on_ground_since_s: None,
                mission: mission::MissionStore::default(),
                counters: LinkCounters::default(),
                statustext: Vec::new(),
                after_ack: Vec::new(),
            });
        }
        Ok(Self {
            vehicles,
            options,
            tick: 0,
            mode_log: Vec::new(),
        })
    }

    /// Takes in what arrived, then sends what is due. Call once per plant tick,
    /// before `sim.step`.
    pub fn tick(&mut self, sim: &mut Simulation) {
        let now = sim.time_s();
        // Messages for another vehicle of this server that came in on one's
        // socket (a ground station on 14550 answers whoever wrote last) go to it,
        // on its link of the same kind, which learns the sender.
        let mut arrived = Vec::new();
        for (vi, v) in self.vehicles.iter().enumerate() {
            for (li, l) in v.links.iter().enumerate() {
                while let Ok(d) = l.rx.try_recv() {
                    arrived.push((vi, li, d));
                }
            }
        }
        for (vi, li, d) in arrived {
            let target = d.incoming.message.target_system_id().unwrap_or(0);
            let to = if target == 0 || target == self.vehicles[vi].system_id {
                Some(vi)
            } else {
                self.vehicles.iter().position(|v| v.system_id == target)
            };
            let Some(to) = to else { continue };
            if to != vi {
                if let Some(l) = self.vehicles[to].links.get(li) {
                    l.udp.learn(d.from);
                }
            }
            let v = &mut self.vehicles[to];
            v.counters.received += 1;
            commands::handle(v, li.min(v.links.len() - 1), sim, d.incoming, &self.options);
        }
        for v in &mut self.vehicles {
            if let Some((li, m)) = v.mission.overdue(now) {
                v.send(li, &m);
            }
            supervise(v, sim, now);
        }
        self.mode_log.extend(sim.take_mode_changes());
        let tick = self.tick;
        self.tick += 1;
        for v in &mut self.vehicles {
            v.stream(sim, &self.options, tick);
        }
    }

    /// Mode changes so far (commands, timeouts, the autopilot's own), oldest first.
    pub fn take_mode_changes(&mut self) -> Vec<ModeChange> {
        std::mem::take(&mut self.mode_log)
    }

    /// Per UAV, what its links saw.
    pub fn counters(&self) -> Vec<(u32, LinkCounters)> {
        self.vehicles
            .iter()
            .map(|v| {
                let mut c = v.counters.clone();
                c.peers = v
                    .links
                    .iter()
                    .map(|l| l.udp.peers().iter().map(|p| p.to_string()).collect())
                    .collect();
                (v.uav, c)
            })
            .collect()
    }
}

impl Vehicle {
    fn send(&mut self, link: usize, m: &MavMessage) {
        if let Some(l) = self.links.get(link) {
            if l.udp.send(self.system_id, m) > 0 {
                self.counters.sent += 1;
            }
        }
    }

    fn send_all(&mut self, m: &MavMessage) {
        for li in 0..self.links.len() {
            self.send(li, m);
        }
    }

    /// Sends what a command asked for, after its COMMAND_ACK.
    fn flush_after_ack(&mut self) {
        for (li, m) in std::mem::take(&mut self.after_ack) {
            self.send(li, &m);
        }
    }

    fn say(&mut self, severity: MavSeverity, text: impl Into<String>) {
        self.statustext.push((severity, text.into()));
    }

    fn snapshot<'a>(
        &self,
        t: &'a skein_sim::VehicleTelemetry,
        sim: &Simulation,
        options: &'a ServerOptions,
    ) -> streams::Snapshot<'a> {
        streams::Snapshot {
            t,
            geo: &options.geo,
            origin_m: self.origin_m,
            home_m: sim.home_m(self.uav).unwrap_or(self.origin_m),
            armed: self.armed,
            landed: landed_state(t, self.armed),
            battery_cells: options.battery_cells,
            mission: sim.mission(self.uav).map(|m| m.1).unwrap_or_default(),
            system_id: self.system_id,
        }
    }

    /// Sends what is due: status texts, mission items reached, the streams.
    fn stream(&mut self, sim: &mut Simulation, options: &ServerOptions, tick: u64) {
        let reached = sim.take_mission_reached(self.uav);
        let due: Vec<Vec<u32>> = self.links.iter_mut().map(|l| l.streams.due(tick)).collect();
        if reached.is_empty() && self.statustext.is_empty() && due.iter().all(Vec::is_empty) {
            // Nothing due this tick (most of them at 1 kHz).
            return;
        }
        let Some(t) = sim.telemetry(self.uav) else {
            return;
        };
        for (severity, text) in std::mem::take(&mut self.statustext) {
            let m = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: mavlink::types::CharArray::from(text.as_str()),
                ..Default::default()
            });
            self.send_all(&m);
        }
        let mut out: Vec<(usize, MavMessage)> = Vec::new();
        {
            let snap = self.snapshot(&t, sim, options);
            for seq in &reached {
                let m = MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA {
                    seq: *seq as u16,
                });
                for li in 0..self.links.len() {
                    out.push((li, m.clone()));
                    if let Some(c) = streams::build(42, &snap) {
                        out.push((li, c));
                    }
                }
            }
            for (li, ids) in due.iter().enumerate() {
                for id in ids {
                    if let Some(m) = streams::build(*id, &snap) {
                        out.push((li, m));
                    }
                }
            }
        }
        for (li, m) in out {
            self.send(li, &m);
        }
    }
}

/// EXTENDED_SYS_STATE's landed state of what the vehicle is doing.
fn landed_state(t: &skein_sim::VehicleTelemetry, armed: bool) -> MavLandedState {
    if !t.airborne {
        MavLandedState::MAV_LANDED_STATE_ON_GROUND
    } else if !armed {
        MavLandedState::MAV_LANDED_STATE_IN_AIR
    } else {
        match t.mode {
            VehicleMode::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
            VehicleMode::Land => MavLandedState::MAV_LANDED_STATE_LANDING,
            _ => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        }
    }
}

/// PX4's automatic disarming: `COM_DISARM_LAND` seconds on the ground after a
/// flight, `COM_DISARM_PRFLT` seconds armed on the ground without taking off.
fn supervise(v: &mut Vehicle, sim: &Simulation, now_s: f64) {
    let (Some(t), Some(p)) = (sim.telemetry(v.uav), sim.autopilot_params(v.uav)) else {
        return;
    };
    if t.airborne && !v.armed && t.mode == VehicleMode::Auto {
        // Flying its scenario's controller: armed by it.
        v.armed = true;
        v.armed_at_s = now_s;
    }
    if !v.armed {
        return;
    }
    if t.airborne {
        v.flew_since_arming = true;
        v.on_ground_since_s = None;
        return;
    }
    let since = *v.on_ground_since_s.get_or_insert(now_s);
    let (limit, why) = if v.flew_since_arming {
        (p.disarm_after_land_s, "Disarmed by landing")
    } else {
        (p.disarm_preflight_s, "Disarmed by auto preflight disarming")
    };
    if limit > 0.0 && now_s - since.max(v.armed_at_s) >= limit {
        v.armed = false;
        v.say(MavSeverity::MAV_SEVERITY_INFO, why);
    }
}

/// The incoming message's sender, for replies: (system, component).
fn partner(inc: &Incoming) -> (u8, u8) {
    (
        u8::try_from(inc.header.system_id).unwrap_or(0),
        inc.header.component_id,
    )
}
