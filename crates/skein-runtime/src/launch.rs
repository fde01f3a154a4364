//! `skein launch`: one agent process per UAV on this machine, started together on
//! a shared epoch, supervised (a failed agent is reported, never hidden), an
//! independent monitor counting every frame on the wire, and the agents' outputs
//! merged into what `skein run` writes plus runtime.json.

use crate::agent::{unix_now_ns, AgentReport};
pub use crate::agent::{AgentExit, AgentOutcome};
use crate::merge::{merge_csv, merge_summaries};
use crate::network::{all_states_key, sender_of_key, ZenohOptions};
use crate::refusal::Refusal;
use crate::stats::{LogHistogram, LoopTiming};
use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use serde_json::Value;
use skein_sim::Scenario;
use skein_wire::{formation_id, Codec, Receiver};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// What `skein launch` was asked to do.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub scenario_path: PathBuf,
    pub scenario: Scenario,
    pub out: PathBuf,
    /// The agent executable (this binary).
    pub agent_exe: PathBuf,
    /// Formation key file; a fresh key is drawn into `out/formation.key` if absent.
    pub key_file: Option<PathBuf>,
    /// The launcher's own endpoint (agents connect to it); a free loopback port if
    /// absent.
    pub listen: Option<String>,
    pub multicast_scouting: bool,
    /// Fault injection: kill UAV `id` at scenario time `t_s`.
    pub kills: Vec<(u32, f64)>,
    /// Overrides passed on to every agent.
    pub duration_s: Option<f64>,
    pub settle_s: Option<f64>,
    /// Time between the last agent reporting ready and the epoch.
    pub start_margin_s: f64,
    /// Passed on to every agent.
    pub realtime_priority: Option<i32>,
    /// Serve the UAVs as simulated MAVLink vehicles and have each agent fly its
    /// vehicle through the bridge.
    pub mavlink: bool,
    /// Further options passed on to every agent (its detection profile).
    pub agent_args: Vec<String>,
}

/// Frames seen by the launcher's independent subscriber, per sender.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct WireCount {
    pub accepted: u64,
    pub rejected: BTreeMap<Refusal, u64>,
}

/// The launcher's runtime.json.
#[derive(Debug, Clone, Serialize)]
pub struct LaunchReport {
    pub scenario: String,
    pub agents: usize,
    pub epoch_unix_ns: u64,
    pub period_s: f64,
    pub exits: Vec<AgentExit>,
    /// Every agent's ticks together.
    pub timing: LoopTiming,
    pub deadline_miss_ratio: f64,
    pub start_lateness: crate::stats::Distribution,
    pub compute: crate::stats::Distribution,
    /// Arrival minus the sender's timestamp, over every accepted message.
    pub latency: crate::stats::Distribution,
    /// What each sender reported publishing, and what the monitor saw of it.
    pub published: BTreeMap<u32, u64>,
    pub wire: BTreeMap<u32, WireCount>,
    /// Frames on the wire that no sender accounts for (forged, replayed, ...).
    pub wire_unattributed: WireCount,
    pub per_agent: Vec<AgentReport>,
    /// With --mavlink: the simulated vehicles' timing and links (their outputs,
    /// the formation as actually flown, are in vehicles/).
    pub vehicles: Option<Value>,
}

struct Running {
    uav: u32,
    child: Child,
    dir: PathBuf,
    killed_at: Option<f64>,
    exit: Option<AgentExit>,
}

/// How long the agents have to come up on the network.
const READY_TIMEOUT: Duration = Duration::from_secs(60);
/// After the scenario's duration the launcher waits this long, plus
/// [`GIVE_UP_FRACTION`] of the duration, before it kills what still runs.
const GIVE_UP_SLACK_S: f64 = 30.0;
const GIVE_UP_FRACTION: f64 = 0.01;
/// How often the supervisor looks at the agents.
const SUPERVISE_PERIOD: Duration = Duration::from_millis(20);
/// Frames still in flight to the monitor after the last agent ended.
const MONITOR_DRAIN: Duration = Duration::from_millis(300);
/// The simulated vehicles' pose rate (LOCAL_POSITION_NED, ATTITUDE) with
/// --mavlink (Hz): the rate the agents' telemetry timeout was tuned for.
const VEHICLE_TELEMETRY_RATE_HZ: f64 = 50.0;
/// The simulated vehicles' battery (cells), the Iris's 3S.
const VEHICLE_BATTERY_CELLS: u32 = 3;

/// Starts, supervises and collects the formation. Returns the merged summary and
/// the launch report (both also written to `out`).
pub fn launch(opts: &LaunchOptions, stop: Arc<AtomicBool>) -> Result<(Value, LaunchReport)> {
    let sc = &opts.scenario;
    let out = &opts.out;
    let key_file = prepare(opts)?;
    let key = crate::keys::read_key_file(&key_file)?;
    let codec = Codec::new(formation_id(&sc.name), &key).map_err(|e| anyhow!("{e}"))?;
    // The monitor listens on the launcher's own session, the agents' meeting point.
    let listen = match &opts.listen {
        Some(l) => l.clone(),
        None => format!("tcp/127.0.0.1:{}", crate::network::free_loopback_port()?),
    };
    let monitor = Monitor::start(opts, codec, &listen)?;
    let vehicle_ports = vehicle_ports(opts)?;
    let mut running = start_agents(opts, &key_file, &listen, &vehicle_ports)?;
    // Everyone is on the network: a common epoch a little ahead, so the Zenoh
    // peers finish connecting to each other before the first message.
    let epoch_ns = unix_now_ns() + (opts.start_margin_s * 1e9) as u64;
    for r in &mut running {
        let stdin = r.child.stdin.as_mut().expect("piped");
        writeln!(stdin, "{epoch_ns}").context("sending the epoch")?;
    }
    let epoch = Instant::now() + Duration::from_nanos(epoch_ns.saturating_sub(unix_now_ns()));
    let vehicles = opts
        .mavlink
        .then(|| start_vehicles(sc, &vehicle_ports, epoch, out, &stop));
    supervise(opts, &mut running, epoch, &stop)?;
    std::thread::sleep(MONITOR_DRAIN);
    let vehicles_report = match vehicles {
        Some(h) => Some(
            h.join()
                .map_err(|_| anyhow!("the vehicle server panicked"))?
                .context("the simulated MAVLink vehicles")?,
        ),
        None => None,
    };
    let (wire, stray) = monitor.finish()?;
    let exits: Vec<AgentExit> = running
        .iter()
        .map(|r| r.exit.clone().expect("set"))
        .collect();
    let (per_agent, summary) = collect_outputs(sc, out, &running, &exits)?;
    let report = launch_report(sc, epoch_ns, exits, per_agent, wire, stray, vehicles_report);
    let text = serde_json::to_string_pretty(&report)? + "\n";
    std::fs::write(out.join("runtime.json"), text)?;
    Ok((summary, report))
}

/// The output directory with the scenario copied in, the kills checked, and the
/// formation key file (a fresh key drawn into it if none was given).
fn prepare(opts: &LaunchOptions) -> Result<PathBuf> {
    let out = &opts.out;
    std::fs::create_dir_all(out.join("agents"))
        .with_context(|| format!("{}: cannot create", out.display()))?;
    std::fs::copy(&opts.scenario_path, out.join("scenario.toml"))
        .with_context(|| format!("{}: cannot copy", opts.scenario_path.display()))?;
    for &(id, t) in &opts.kills {
        if !opts.scenario.uavs.iter().any(|u| u.id == id) {
            bail!("--kill {id}@{t}: no UAV {id} in the scenario");
        }
    }
    Ok(match &opts.key_file {
        Some(k) => k.clone(),
        None => {
            let k = out.join("formation.key");
            crate::keys::write_key_file(&k, &crate::keys::generate_hex_key()?)?;
            k
        }
    })
}

type MonitorState = (Receiver, BTreeMap<u32, WireCount>, WireCount);

/// An independent subscriber to every UAV's key: counts the frames it accepts per
/// sender and what it rejects, and why.
struct Monitor {
    session: zenoh::Session,
    subscriber: zenoh::pubsub::Subscriber<()>,
    state: Arc<Mutex<MonitorState>>,
}

impl Monitor {
    fn start(opts: &LaunchOptions, codec: Codec, listen: &str) -> Result<Self> {
        let zopts = ZenohOptions {
            listen: vec![listen.to_string()],
            connect: Vec::new(),
            multicast_scouting: opts.multicast_scouting,
            tls: None,
            access_control: None,
        };
        let session = zenoh::open(zopts.config()?)
            .wait()
            .map_err(|e| anyhow!("zenoh: cannot open the launcher's session on {listen}: {e}"))?;
        let state = Arc::new(Mutex::new((
            Receiver::new(codec),
            BTreeMap::<u32, WireCount>::new(),
            WireCount::default(),
        )));
        let m = Arc::clone(&state);
        let subscriber = session
            .declare_subscriber(all_states_key(&opts.scenario.name))
            .callback(move |sample| {
                let frame = sample.payload().to_bytes();
                let key_sender = sender_of_key(sample.key_expr().as_str());
                let mut g = m.lock().expect("monitor lock");
                let (receiver, per_sender, stray) = &mut *g;
                match (receiver.accept(&frame), key_sender) {
                    (Ok(msg), Some(k)) if k == msg.header.sender => {
                        per_sender.entry(k).or_default().accepted += 1;
                    }
                    (Ok(_), _) => *stray.rejected.entry(Refusal::WrongKey).or_insert(0) += 1,
                    (Err(r), _) => *stray.rejected.entry(Refusal::Decode(r)).or_insert(0) += 1,
                }
            })
            .wait()
            .map_err(|e| anyhow!("zenoh: cannot subscribe the monitor: {e}"))?;
        Ok(Self {
            session,
            subscriber,
            state,
        })
    }

    /// Closes the session; the counts per sender and the unattributed ones.
    fn finish(self) -> Result<(BTreeMap<u32, WireCount>, WireCount)> {
        drop(self.subscriber);
        let _ = self.session.close().wait();
        let (_, wire, stray) = Arc::try_unwrap(self.state)
            .map_err(|_| anyhow!("monitor still in use"))?
            .into_inner()
            .expect("monitor lock");
        Ok((wire, stray))
    }
}

/// With --mavlink: one free UDP port per simulated vehicle.
fn vehicle_ports(opts: &LaunchOptions) -> Result<Vec<u16>> {
    if !opts.mavlink {
        return Ok(Vec::new());
    }
    Ok(opts
        .scenario
        .uavs
        .iter()
        .map(|_| {
            std::net::UdpSocket::bind("127.0.0.1:0")
                .and_then(|s| s.local_addr())
                .map(|a| a.port())
        })
        .collect::<std::io::Result<_>>()?)
}

/// The command line of UAV `uav`'s agent process.
fn agent_command(
    opts: &LaunchOptions,
    uav: u32,
    dir: &Path,
    key_file: &Path,
    listen: &str,
    vehicle_port: Option<u16>,
) -> Command {
    let mut cmd = Command::new(&opts.agent_exe);
    cmd.arg("agent")
        .arg(&opts.scenario_path)
        .args(["--uav", &uav.to_string()])
        .arg("--out")
        .arg(dir)
        .arg("--key")
        .arg(key_file)
        .args(["--connect", listen])
        .args(["--listen", "tcp/127.0.0.1:0"])
        .arg("--epoch-from-stdin")
        .args(&opts.agent_args);
    if opts.multicast_scouting {
        cmd.arg("--multicast-scouting");
    }
    if let Some(d) = opts.duration_s {
        cmd.args(["--duration", &d.to_string()]);
    }
    if let Some(s) = opts.settle_s {
        cmd.args(["--settle", &s.to_string()]);
    }
    if let Some(p) = opts.realtime_priority {
        cmd.args(["--realtime-priority", &p.to_string()]);
    }
    if let Some(port) = vehicle_port {
        cmd.args(["--vehicle", &format!("mavlink:udpout:127.0.0.1:{port}")])
            .args(["--arm", "--offboard"]);
    }
    cmd
}

/// Starts every agent and waits until each says `ready` (it is on the network).
fn start_agents(
    opts: &LaunchOptions,
    key_file: &Path,
    listen: &str,
    vehicle_ports: &[u16],
) -> Result<Vec<Running>> {
    let mut running = Vec::new();
    let (ready_tx, ready_rx) = mpsc::channel::<(u32, Result<()>)>();
    for u in &opts.scenario.uavs {
        let dir = opts.out.join("agents").join(format!("uav-{}", u.id));
        std::fs::create_dir_all(&dir)?;
        let log = std::fs::File::create(dir.join("agent.log"))?;
        let port = vehicle_ports.get(running.len()).copied();
        let mut child = agent_command(opts, u.id, &dir, key_file, listen, port)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::from(log))
            .spawn()
            .with_context(|| format!("cannot start {}", opts.agent_exe.display()))?;
        let stdout = child.stdout.take().expect("piped");
        let tx = ready_tx.clone();
        let id = u.id;
        std::thread::spawn(move || {
            let mut line = String::new();
            let r = match BufReader::new(stdout).read_line(&mut line) {
                Ok(_) if line.trim() == "ready" => Ok(()),
                Ok(_) => Err(anyhow!("said {:?} instead of `ready`", line.trim())),
                Err(e) => Err(e.into()),
            };
            let _ = tx.send((id, r));
        });
        running.push(Running {
            uav: u.id,
            child,
            dir,
            killed_at: None,
            exit: None,
        });
    }
    drop(ready_tx);
    let mut waiting = running.len();
    let ready_deadline = Instant::now() + READY_TIMEOUT;
    while waiting > 0 {
        let left = ready_deadline.saturating_duration_since(Instant::now());
        match ready_rx.recv_timeout(left) {
            Ok((_, Ok(()))) => waiting -= 1,
            Ok((id, Err(e))) => {
                kill_all(&mut running);
                let log = agent_log_tail(&opts.out, id);
                bail!("agent for UAV {id} did not start: {e}\n{log}");
            }
            Err(_) => {
                kill_all(&mut running);
                bail!("agents not ready within {} s", READY_TIMEOUT.as_secs());
            }
        }
    }
    Ok(running)
}

/// With --mavlink: the scenario's UAVs as simulated vehicles, holding until their
/// agents arm them and switch them to offboard.
fn start_vehicles(
    sc: &Scenario,
    vehicle_ports: &[u16],
    epoch: Instant,
    out: &Path,
    stop: &Arc<AtomicBool>,
) -> std::thread::JoinHandle<Result<Value>> {
    let sc = sc.clone();
    let out = out.join("vehicles");
    let stop = Arc::clone(stop);
    let options = skein_mavlink::server::ServerOptions {
        endpoints: vehicle_ports
            .iter()
            .map(|p| {
                vec![skein_mavlink::server::Endpoint {
                    bind: std::net::SocketAddr::from(([127, 0, 0, 1], *p)),
                    remote: None,
                    streams: skein_mavlink::server::StreamSet::Onboard,
                }]
            })
            .collect(),
        geo: skein_mavlink::frames::GeoOrigin::default(),
        local_origin: skein_mavlink::server::LocalOrigin::Start,
        pose_rate_hz: Some(VEHICLE_TELEMETRY_RATE_HZ),
        signing: None,
        battery_cells: VEHICLE_BATTERY_CELLS,
        params: Vec::new(),
    };
    std::thread::spawn(move || {
        crate::vehicles::serve(sc, skein_sim::VehicleMode::Hold, options, epoch, &out, stop)
    })
}

/// Watches the agents until every one has ended: records how each ended, kills
/// those the fault injection names at their time and those past the deadline, and
/// passes a stop request on.
fn supervise(
    opts: &LaunchOptions,
    running: &mut [Running],
    epoch: Instant,
    stop: &AtomicBool,
) -> Result<()> {
    let duration = opts.duration_s.unwrap_or(opts.scenario.duration_s);
    let give_up =
        epoch + Duration::from_secs_f64(duration + GIVE_UP_SLACK_S + GIVE_UP_FRACTION * duration);
    loop {
        let now = Instant::now();
        let t = now.saturating_duration_since(epoch).as_secs_f64();
        let mut alive = 0;
        for r in running.iter_mut() {
            if r.exit.is_some() {
                continue;
            }
            if let Some(status) = r.child.try_wait()? {
                r.exit = Some(exit_of(r.uav, status, r.killed_at));
                continue;
            }
            alive += 1;
            if r.killed_at.is_none() && opts.kills.iter().any(|&(id, tk)| id == r.uav && t >= tk) {
                let _ = r.child.kill();
                r.killed_at = Some(t);
            }
            if now > give_up {
                let _ = r.child.kill();
                let _ = r.child.wait();
                r.exit = Some(AgentExit {
                    uav: r.uav,
                    outcome: AgentOutcome::TimedOut,
                    exit_code: None,
                    detail: Some(format!("still running {:.0} s after the epoch", t)),
                });
            }
        }
        if alive == 0 {
            return Ok(());
        }
        if stop.load(Ordering::SeqCst) {
            // Ctrl-C reaches the agents by itself (same process group), SIGTERM to
            // the launcher does not: ask each agent to stop cleanly, once.
            for r in running.iter_mut().filter(|r| r.exit.is_none()) {
                if let Some(mut stdin) = r.child.stdin.take() {
                    let _ = writeln!(stdin, "stop");
                }
            }
        }
        std::thread::sleep(SUPERVISE_PERIOD);
    }
}

/// The agents' reports, and their outputs merged into the formation's:
/// trajectory.csv, events.csv, received.csv and summary.json.
fn collect_outputs(
    sc: &Scenario,
    out: &Path,
    running: &[Running],
    exits: &[AgentExit],
) -> Result<(Vec<AgentReport>, Value)> {
    let mut per_agent = Vec::new();
    let mut summaries = Vec::new();
    for r in running {
        let report = std::fs::read_to_string(r.dir.join("runtime.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<AgentReport>(&t).ok());
        let summary = std::fs::read_to_string(r.dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<skein_sim::Summary>(&t).ok());
        if let Some(rep) = report {
            per_agent.push(rep);
        }
        summaries.push((r.uav, summary));
    }
    // Time order, then UAV order where the second column is a UAV (events.csv's is
    // the sender, so it stays in the order written).
    for (file, by_uav) in [
        ("trajectory.csv", true),
        ("events.csv", false),
        ("received.csv", true),
    ] {
        let inputs: Vec<PathBuf> = running.iter().map(|r| r.dir.join(file)).collect();
        merge_csv(&inputs, &out.join(file), by_uav)?;
    }
    let summary = merge_summaries(sc, &summaries, exits)?;
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    std::fs::write(out.join("summary.json"), text)?;
    Ok((per_agent, summary))
}

/// runtime.json: every agent's loop timing and latency together, and the wire.
fn launch_report(
    sc: &Scenario,
    epoch_ns: u64,
    exits: Vec<AgentExit>,
    per_agent: Vec<AgentReport>,
    wire: BTreeMap<u32, WireCount>,
    stray: WireCount,
    vehicles: Option<Value>,
) -> LaunchReport {
    let mut timing = LoopTiming::default();
    let mut latency = LogHistogram::default();
    for a in &per_agent {
        timing.merge(&a.timing);
        latency.merge(&a.latency);
    }
    LaunchReport {
        scenario: sc.name.clone(),
        agents: exits.len(),
        epoch_unix_ns: epoch_ns,
        period_s: 1.0 / sc.sim.plant_rate_hz as f64,
        exits,
        deadline_miss_ratio: timing.miss_ratio(),
        start_lateness: timing.start_lateness.summary(),
        compute: timing.compute.summary(),
        timing,
        latency: latency.summary(),
        published: per_agent.iter().map(|a| (a.uav, a.published)).collect(),
        wire,
        wire_unattributed: stray,
        per_agent,
        vehicles,
    }
}

fn exit_of(uav: u32, status: std::process::ExitStatus, killed_at: Option<f64>) -> AgentExit {
    match (killed_at, status.code()) {
        (Some(t), _) => AgentExit {
            uav,
            outcome: AgentOutcome::Killed,
            exit_code: status.code(),
            detail: Some(format!(
                "killed by the launcher at t = {t:.2} s (fault injection)"
            )),
        },
        (None, Some(0)) => AgentExit {
            uav,
            outcome: AgentOutcome::Completed,
            exit_code: Some(0),
            detail: None,
        },
        (None, code) => AgentExit {
            uav,
            outcome: AgentOutcome::Failed,
            exit_code: code,
            detail: Some(match code {
                Some(c) => format!("exited with status {c} (see agents/uav-{uav}/agent.log)"),
                None => format!("ended by a signal: {status} (see agents/uav-{uav}/agent.log)"),
            }),
        },
    }
}

fn kill_all(running: &mut [Running]) {
    for r in running {
        let _ = r.child.kill();
        let _ = r.child.wait();
    }
}

fn agent_log_tail(out: &Path, uav: u32) -> String {
    let path = out
        .join("agents")
        .join(format!("uav-{uav}"))
        .join("agent.log");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(20)..].join("\n")
}
