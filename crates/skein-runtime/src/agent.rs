//! One UAV as its own process (`skein agent`): its member simulation (plant, inner
//! loops, formation controller, triggering rule) stepped in real time against a
//! shared clock, its broadcasts published on Zenoh at its trigger instants, its
//! in-neighbours' frames taken in, authenticated and passed through the scenario's
//! receiving-side attack and link models.

use crate::network::{clock_key, state_key, Inbound, ZenohOptions};
use crate::report::record_denial;
pub use crate::report::{
    write_report, AgentExit, AgentOutcome, AgentReport, ClockReport, FailsafeEvent, Injection,
    VehicleLinkReport,
};
use crate::stats::{LogHistogram, LoopTiming};
use crate::sync::AgentClock;
use anyhow::{anyhow, bail, Context, Result};
use skein_io::{write_summary_atomic, CsvTrajectoryWriter};
use skein_law::Envelope;
use skein_mavlink::messages::VehicleRequest;
use skein_net::LinkOutcome;
use skein_sim::{Scenario, Simulation};
use skein_wire::{formation_id, Codec, Receiver};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use zenoh::Wait;

/// When the formation's time zero is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpochSource {
    /// Nanoseconds since the Unix epoch on this host's clock.
    UnixNs(u64),
    /// Print `ready` on stdout once on the network, then read the epoch (Unix ns)
    /// as a line from stdin: how `skein launch` starts every agent together.
    Handshake,
}

/// What `skein agent` was asked to do.
#[derive(Debug, Clone)]
pub struct AgentOptions {
    pub scenario: Scenario,
    pub uav: u32,
    pub out: PathBuf,
    pub key: Vec<u8>,
    pub zenoh: ZenohOptions,
    pub epoch: EpochSource,
    /// Run the control loop under SCHED_FIFO at this priority (Linux).
    pub realtime_priority: Option<i32>,
    /// Fly a vehicle over MAVLink instead of simulating the plant.
    pub vehicle: Option<VehicleLinkOptions>,
    /// Fault injection: this host's clock reads this far from the others' (ns).
    pub clock_offset_ns: i64,
}

/// `--vehicle mavlink:ADDRESS` and what goes with it.
#[derive(Debug, Clone)]
pub struct VehicleLinkOptions {
    /// A MAVLink connection string (`udpin:0.0.0.0:14540`, `udpout:127.0.0.1:14541`).
    pub address: String,
    pub signing: Option<skein_mavlink::link::Signing>,
    /// Ask the autopilot to arm at the start.
    pub arm: bool,
    /// Ask the autopilot to switch to offboard at the start (after the first
    /// setpoints, as PX4 requires).
    pub offboard: bool,
    pub failsafe: skein_mavlink::bridge::FailsafeConfig,
    pub setpoint_rate_hz: f64,
    pub local_origin: skein_mavlink::server::LocalOrigin,
}

/// Wall-clock time as nanoseconds since the Unix epoch.
pub fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// A real vehicle the agent flies through the MAVLink bridge.
struct Vehicle {
    options: VehicleLinkOptions,
    link: skein_mavlink::bridge::AutopilotLink,
    failsafe: skein_mavlink::bridge::Failsafe,
    /// The UAV's slot offset from the leader (for the failsafe's slot distance).
    offset_m: nalgebra::Vector3<f64>,
    /// Where the UAV starts in the scenario (home should be there).
    start_m: nalgebra::Vector3<f64>,
    /// Identity checked, home warned about (each once).
    identity_checked: bool,
    home_warned: bool,
    /// Plant ticks per second, per setpoint, and before the start-up requests.
    plant_hz: u64,
    setpoint_div: u64,
    start_tick: u64,
}

/// The agent's side of the Zenoh network: its publisher, and the frames of its
/// in-neighbours as they arrive.
struct Network {
    session: zenoh::Session,
    publisher: zenoh::pubsub::Publisher<'static>,
    clock_publisher: zenoh::pubsub::Publisher<'static>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    inbound: mpsc::Receiver<Inbound>,
    clock_inbound: mpsc::Receiver<Inbound>,
}

impl Network {
    /// The session, this UAV's publishers (its state and its clock frames), its
    /// in-neighbours' state and its clock peers' frames.
    fn open(opts: &AgentOptions, name: &str, sources: &[u32], clock_peers: &[u32]) -> Result<Self> {
        let session = zenoh::open(opts.zenoh.config()?)
            .wait()
            .map_err(|e| anyhow!("zenoh: cannot open a session: {e}"))?;
        // Express: each frame leaves at once, not batched with later ones. Best
        // effort: on a link with a best-effort channel (UDP; `udp/…?rel=1;mixed_rel=1`
        // carries it beside a reliable one) a lost frame stays lost instead of
        // holding back every later one until its retransmission (docs/runtime.md,
        // "Lossy links"); on TCP it changes nothing.
        let declare = |key: String| {
            session
                .declare_publisher(key)
                .express(true)
                .reliability(zenoh::qos::Reliability::BestEffort)
                .wait()
                .map_err(|e| anyhow!("zenoh: cannot declare the publisher: {e}"))
        };
        let publisher = declare(state_key(name, opts.uav))?;
        let clock_publisher = declare(clock_key(name, opts.uav))?;
        let subscribe = |key: String, source: u32, tx: mpsc::Sender<Inbound>| {
            session
                .declare_subscriber(key)
                .callback(move |sample| {
                    // Stamped here, on Zenoh's thread, as close to arrival as we get.
                    let _ = tx.send(Inbound {
                        key_sender: source,
                        frame: sample.payload().to_bytes().into_owned(),
                        arrived: SystemTime::now(),
                    });
                })
                .wait()
                .map_err(|e| anyhow!("zenoh: cannot subscribe to UAV {source}: {e}"))
        };
        let (tx, inbound) = mpsc::channel::<Inbound>();
        let (clock_tx, clock_inbound) = mpsc::channel::<Inbound>();
        let mut subscribers = Vec::new();
        for &source in sources {
            subscribers.push(subscribe(state_key(name, source), source, tx.clone())?);
        }
        for &peer in clock_peers {
            subscribers.push(subscribe(clock_key(name, peer), peer, clock_tx.clone())?);
        }
        Ok(Self {
            session,
            publisher,
            clock_publisher,
            subscribers,
            inbound,
            clock_inbound,
        })
    }

    fn close(self) {
        drop(self.subscribers);
        let _ = self.session.close().wait();
    }
}

/// Start-up requests to a vehicle (arm, offboard) begin this long after the start
/// (s of plant ticks: a fifth of a second) and repeat each second for this many s.
const STARTUP_REQUESTS_FOR_S: u64 = 10;

/// Runs one UAV to the end of the scenario (or until `stop`), writing
/// trajectory.csv, events.csv, received.csv, summary.json and runtime.json into
/// `opts.out`.
pub fn run_agent(opts: AgentOptions, stop: Arc<AtomicBool>) -> Result<AgentReport> {
    let name = opts.scenario.name.clone();
    let codec =
        Codec::new(formation_id(&name), &opts.key).map_err(|e| anyhow!("formation key: {e}"))?;
    let mut vehicle = open_vehicle(&opts)?;
    let mut sim = match &opts.vehicle {
        None => Simulation::member(opts.scenario.clone(), opts.uav),
        Some(_) => Simulation::member_external(opts.scenario.clone(), opts.uav),
    }
    .map_err(|e| anyhow!("{e}"))?;
    let period_s = 1.0 / sim.scenario().sim.plant_rate_hz as f64;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("{}: cannot create", opts.out.display()))?;
    // Clock frames go both ways on every link: to and from in- and out-neighbours.
    let mut clock_peers = sim.member_sources();
    clock_peers.extend(sim.member_receivers());
    clock_peers.sort_unstable();
    clock_peers.dedup();
    let network = Network::open(&opts, &name, &sim.member_sources(), &clock_peers)?;
    let epoch_ns = wait_for_epoch(&opts.epoch, &stop)?;
    // Wire sequence numbers start at the process's start time in microseconds, so
    // frames of a restarted agent are newer than anything it sent before.
    let seq_base = unix_now_ns() / 1000;
    let mut clock = AgentClock::new(
        opts.uav,
        &clock_peers,
        &codec,
        opts.clock_offset_ns,
        seq_base,
    );
    clock.settle_before(
        epoch_ns,
        Duration::from_millis(30),
        &network.clock_inbound,
        &network.clock_publisher,
        &stop,
    )?;
    let mut pacer = crate::realtime::Pacer::new(clock.instant_of(epoch_ns), period_s);
    let sync_every = (sim.scenario().sim.plant_rate_hz as u64 / CLOCK_FRAMES_PER_S).max(1);

    let out = &opts.out;
    let mut writer = CsvTrajectoryWriter::create_with_events(
        &out.join("trajectory.csv"),
        &out.join("events.csv"),
    )?;
    let received_path = out.join("received.csv");
    let mut received_log = std::io::BufWriter::new(
        std::fs::File::create(&received_path)
            .with_context(|| format!("{}: cannot create", received_path.display()))?,
    );
    writeln!(received_log, "t_s,receiver,sender,seq,latency_s,outcome")?;
    let mut inbox = Inbox {
        receiver: Receiver::new(codec.clone()),
        epoch_ns,
        uav: opts.uav,
    };
    let mut report = new_report(&opts, epoch_ns, period_s);
    report.clock.injected_offset_ms = clock.injected_ms();
    report.clock.correction_at_start_ms = clock.applied_ms();
    let mut tick: u64 = 0;
    let result: Result<()> = (|| {
        loop {
            if stop.load(Ordering::SeqCst) {
                sim.interrupt();
                break;
            }
            let (start, late_s) = pacer.wait(tick);
            let t_now = sim.time_s();
            if tick.is_multiple_of(sync_every) {
                clock.exchange(&network.clock_inbound, &network.clock_publisher)?;
                clock.slew(&mut pacer);
            }
            inbox.take(
                &network.inbound,
                &clock,
                &mut sim,
                &mut report,
                &mut received_log,
            )?;
            let vehicle_state = vehicle.as_mut().and_then(|v| {
                v.link.poll();
                let s = v.link.state(Instant::now());
                if let Some((state, _)) = &s {
                    sim.set_external_state(state);
                }
                s
            });
            let going = sim.step(&mut writer)?;
            record_denial(&mut report.denied, sim.member_denied(), sim.time_s());
            for msg in sim.take_outbox() {
                publish(&network.publisher, &codec, seq_base, &msg, &mut report)?;
            }
            if let Some(v) = vehicle.as_mut() {
                drive_vehicle(v, &sim, tick, vehicle_state.as_ref(), &mut report);
            }
            let compute_s = start.elapsed().as_secs_f64();
            report.timing.record(t_now, period_s, late_s, compute_s);
            tick += 1;
            if !going {
                break;
            }
        }
        Ok(())
    })();
    let summary = sim.summary();
    finish_report(&mut report, vehicle.as_ref(), &clock, &summary);
    let finished = writer.finish();
    received_log.flush()?;
    write_summary_atomic(&out.join("summary.json"), &summary)?;
    write_report(&out.join("runtime.json"), &report)?;
    network.close();
    result?;
    finished?;
    Ok(report)
}

/// Fills in what the report learns only at the end: the vehicle link's counters,
/// the clock's estimates, the run's status and an open denial interval's end.
fn finish_report(
    report: &mut AgentReport,
    vehicle: Option<&Vehicle>,
    clock: &AgentClock,
    summary: &skein_sim::Summary,
) {
    if let (Some(v), Some(r)) = (vehicle, report.vehicle.as_mut()) {
        r.messages_received = v.link.received;
        r.setpoints_sent = v.link.setpoints_sent;
        r.final_mode = v.link.vehicle_mode().map(|m| m.name().to_string());
        r.autopilot = v.link.identity.clone();
        r.home = v.link.home.clone();
    }
    if let Some(open) = report.denied.last_mut().filter(|d| d[1].is_nan()) {
        open[1] = summary.simulated_s;
    }
    report.clock.correction_ms = clock.applied_ms();
    report.clock.frames_sent = clock.sent;
    report.clock.frames_accepted = clock.accepted;
    report.clock.frames_rejected = clock.rejected;
    report.clock.peers = clock.sync().estimates();
    report.status = summary.status;
    report.simulated_s = summary.simulated_s;
}

/// Clock frames per second during the run (50 before the epoch).
const CLOCK_FRAMES_PER_S: u64 = 10;

/// The MAVLink link to the vehicle the agent flies, if it flies one.
fn open_vehicle(opts: &AgentOptions) -> Result<Option<Vehicle>> {
    let Some(v) = &opts.vehicle else {
        return Ok(None);
    };
    let Some(u) = opts.scenario.uavs.iter().find(|u| u.id == opts.uav) else {
        bail!("field `uav`: no UAV {} in the scenario", opts.uav);
    };
    let origin = match v.local_origin {
        skein_mavlink::server::LocalOrigin::Start => u.start_m,
        skein_mavlink::server::LocalOrigin::World => nalgebra::Vector3::zeros(),
    };
    let link = skein_mavlink::bridge::AutopilotLink::open(&v.address, v.signing, origin)
        .with_context(|| format!("MAVLink vehicle {}", v.address))?;
    let plant_hz = opts.scenario.sim.plant_rate_hz as u64;
    Ok(Some(Vehicle {
        options: v.clone(),
        link,
        failsafe: skein_mavlink::bridge::Failsafe::new(v.failsafe),
        offset_m: u.offset_m,
        start_m: u.start_m,
        identity_checked: false,
        home_warned: false,
        plant_hz,
        setpoint_div: (plant_hz as f64 / v.setpoint_rate_hz).round().max(1.0) as u64,
        start_tick: plant_hz / 5,
    }))
}

/// The formation's epoch: given, or (handshake) read from stdin after saying
/// `ready`; stdin then stays the launcher's line to this agent.
fn wait_for_epoch(source: &EpochSource, stop: &Arc<AtomicBool>) -> Result<u64> {
    if let EpochSource::UnixNs(ns) = source {
        return Ok(*ns);
    }
    skein_io::say!("ready");
    std::io::stdout().flush()?;
    let mut line = String::new();
    std::io::stdin()
        .read_line(&mut line)
        .context("reading the epoch from stdin")?;
    let epoch = line
        .trim()
        .parse::<u64>()
        .with_context(|| format!("epoch from stdin: {:?} is not Unix ns", line.trim()))?;
    // From now on stdin is the launcher's line to us: `stop`, or its end (the
    // launcher is gone), ends the run cleanly; no orphaned agents.
    let stop = Arc::clone(stop);
    std::thread::spawn(move || {
        let mut line = String::new();
        loop {
            line.clear();
            match std::io::stdin().read_line(&mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) if line.trim() == "stop" => break,
                Ok(_) => {}
            }
        }
        stop.store(true, Ordering::SeqCst);
    });
    Ok(epoch)
}

/// The report before the first tick (the real-time priority asked for, if any).
fn new_report(opts: &AgentOptions, epoch_ns: u64, period_s: f64) -> AgentReport {
    AgentReport {
        uav: opts.uav,
        status: skein_sim::Outcome::Interrupted,
        epoch_unix_ns: epoch_ns,
        period_s,
        simulated_s: 0.0,
        timer_slack_tightened: crate::realtime::tighten_timer_slack(),
        realtime: opts
            .realtime_priority
            .map(|p| match crate::realtime::fifo_priority(p) {
                Ok(()) => format!("SCHED_FIFO {p}"),
                Err(e) => {
                    eprintln!("UAV {}: real-time priority refused: {e}", opts.uav);
                    format!("refused: {e}")
                }
            }),
        timing: LoopTiming::default(),
        published: 0,
        first_seq: None,
        last_seq: None,
        received: 0,
        accepted: 0,
        rejected: BTreeMap::new(),
        injection: Injection::default(),
        latency: LogHistogram::default(),
        vehicle: opts.vehicle.as_ref().map(|v| VehicleLinkReport {
            address: v.address.clone(),
            ..Default::default()
        }),
        clock: ClockReport::default(),
        denied: Vec::new(),
    }
}

/// What arrives from the wire: authenticated, attributed, then handed to the
/// simulation through the scenario's link models; every frame logged.
struct Inbox {
    receiver: Receiver,
    epoch_ns: u64,
    uav: u32,
}

impl Inbox {
    fn take(
        &mut self,
        inbound: &mpsc::Receiver<Inbound>,
        clock: &AgentClock,
        sim: &mut Simulation,
        report: &mut AgentReport,
        log: &mut impl std::io::Write,
    ) -> Result<()> {
        let t_now = sim.time_s();
        while let Ok(inb) = inbound.try_recv() {
            report.received += 1;
            // On the formation's time, as the sender's stamp is.
            let arrived_s = clock.formation_s(inb.arrived, self.epoch_ns);
            let refusal = match self.receiver.accept(&inb.frame) {
                Err(reject) => crate::refusal::Refusal::Decode(reject),
                Ok(msg) if msg.header.sender != inb.key_sender => crate::refusal::Refusal::WrongKey,
                Ok(msg) => {
                    report.accepted += 1;
                    let latency_s = arrived_s - msg.header.stamp_s;
                    report.latency.record(latency_s);
                    let o = match sim.deliver(&msg) {
                        Some(LinkOutcome::Delivered) => {
                            report.injection.delivered += 1;
                            "delivered"
                        }
                        Some(LinkOutcome::Lost) => {
                            report.injection.lost += 1;
                            "lost"
                        }
                        Some(LinkOutcome::Jammed) => {
                            report.injection.jammed += 1;
                            "jammed"
                        }
                        None => "not_a_neighbour",
                    };
                    writeln!(
                        log,
                        "{t_now},{},{},{},{latency_s},{o}",
                        self.uav, msg.header.sender, msg.header.seq
                    )?;
                    continue;
                }
            };
            *report.rejected.entry(refusal).or_insert(0) += 1;
            writeln!(log, "{t_now},{},{},,,{refusal}", self.uav, inb.key_sender)?;
        }
        Ok(())
    }
}

/// One tick of the vehicle link: heartbeat and failsafe mode each second, the
/// start-up requests, the failsafe check and the setpoint at its rate.
fn drive_vehicle(
    v: &mut Vehicle,
    sim: &Simulation,
    tick: u64,
    vehicle_state: Option<&(skein_sim::ExternalState, f64)>,
    report: &mut AgentReport,
) {
    if tick.is_multiple_of(v.plant_hz) {
        check_identity(v, sim.member_uav().unwrap_or_default(), report);
    }
    let (plant_hz, setpoint_div, start_tick) = (v.plant_hz, v.setpoint_div, v.start_tick);
    let (link, failsafe, o) = (&mut v.link, &mut v.failsafe, &v.options);
    let t = sim.time_s();
    if tick.is_multiple_of(plant_hz) {
        link.send_heartbeat();
        link.ask_identity();
        if failsafe.tripped().is_some() && link.vehicle_mode() != Some(o.failsafe.action.mode()) {
            link.request(VehicleRequest::Mode(o.failsafe.action.mode()));
        }
    }
    // Start-up: arm, then offboard once setpoints are flowing; asked again each
    // second until the autopilot reports it.
    if tick >= start_tick
        && (tick - start_tick).is_multiple_of(plant_hz)
        && tick < start_tick + STARTUP_REQUESTS_FOR_S * plant_hz
        && failsafe.tripped().is_none()
    {
        if o.arm && !link.vehicle_armed() {
            link.request(VehicleRequest::Arm(true));
        }
        // A setpoint first: an autopilot drops (PX4: denies) offboard
        // without a setpoint stream.
        if o.offboard
            && link.setpoints_sent > 0
            && link.vehicle_mode() != Some(skein_sim::VehicleMode::Offboard)
        {
            link.request(VehicleRequest::Mode(skein_sim::VehicleMode::Offboard));
        }
    }
    if !tick.is_multiple_of(setpoint_div) {
        return;
    }
    let cmd = sim.vehicle_command().expect("member mode");
    let slot = sim.scenario().leader.sample(t).position_m + v.offset_m;
    let age = vehicle_state.map(|s| s.1);
    let state = vehicle_state.map(|s| &s.0);
    if let Some(cause) = failsafe.check(t, age, sim.member_lost_leader(), state, &cmd, &slot) {
        let action = o.failsafe.action.mode();
        eprintln!(
            "UAV {}: FAILSAFE at t = {t:.3} s: {cause}; stopped commanding, asked the autopilot to {}",
            sim.member_uav().unwrap_or_default(),
            action.name()
        );
        link.request(VehicleRequest::Mode(action));
        if let Some(r) = report.vehicle.as_mut() {
            r.failsafes.push(FailsafeEvent {
                t_s: t,
                cause: cause.to_string(),
                action: action.name().into(),
            });
        }
    }
    if failsafe.tripped().is_none() && vehicle_state.is_some() {
        link.send_setpoint(&cmd);
    }
}

/// Looks at what the autopilot said about itself, once each: whether it takes
/// the setpoints the bridge sends, whether its home is at the UAV's start.
fn check_identity(v: &mut Vehicle, uav: u32, report: &mut AgentReport) {
    use skein_mavlink::identity::{capability_warning, home_warning};
    let mut warnings = Vec::new();
    if let (false, Some(id)) = (v.identity_checked, v.link.identity.as_ref()) {
        v.identity_checked = true;
        warnings.extend(capability_warning(id));
    }
    if let (false, Some(home)) = (v.home_warned, v.link.home.as_ref()) {
        if let Some(w) = home_warning(home, &v.start_m) {
            v.home_warned = true;
            warnings.push(w);
        }
    }
    for w in warnings {
        eprintln!("UAV {uav}: warning: {w}");
        if let Some(r) = report.vehicle.as_mut() {
            r.warnings.push(w);
        }
    }
}

fn publish(
    publisher: &zenoh::pubsub::Publisher<'_>,
    codec: &Codec,
    seq_base: u64,
    msg: &Envelope,
    report: &mut AgentReport,
) -> Result<()> {
    let mut wire = *msg;
    wire.header.seq = seq_base + msg.header.seq;
    publisher
        .put(codec.encode(&wire))
        .wait()
        .map_err(|e| anyhow!("zenoh: publishing: {e}"))?;
    report.published += 1;
    report.first_seq.get_or_insert(wire.header.seq);
    report.last_seq = Some(wire.header.seq);
    Ok(())
}

/// Reads a scenario for an agent, with the command line's overrides.
pub fn load_for_runtime(
    path: &std::path::Path,
    duration_s: Option<f64>,
    settle_s: Option<f64>,
) -> Result<Scenario> {
    let mut s = skein_io::load_scenario(path)?;
    if let Some(d) = duration_s {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration must be a positive number of seconds, got {d}");
        }
        s.duration_s = d;
    }
    if let Some(x) = settle_s {
        s.sim.settle_s = x;
    }
    if s.sim.settle_s >= s.duration_s {
        bail!(
            "{}: sim.settle_s = {} s is not before the end of the run ({} s); pass --settle",
            path.display(),
            s.sim.settle_s,
            s.duration_s
        );
    }
    Ok(s)
}
