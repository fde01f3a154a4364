//! The `skein-runtime` command as a library: the distributed runtime's commands
//! (also reachable as `skein agent`, `skein launch` and `skein serve`) over the
//! process's law registry. A crate with laws of its own gives its users this
//! executable with [`main_with`] (docs/controllers.md). See docs/runtime.md.

use crate::agent::{load_for_runtime, run_agent, AgentOptions, EpochSource};
use crate::launch::{launch, AgentOutcome, LaunchOptions};
use crate::network::ZenohOptions;
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use skein_sim::Outcome;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "skein-runtime",
    version,
    about = "Skein's distributed runtime over Zenoh"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// One UAV as its own real-time process (software in the loop).
    Agent(AgentArgs),
    /// The scenario's UAVs as simulated MAVLink vehicles in real time, UAV i on
    /// udpin:HOST:BASE_PORT+i with system id = its UAV id (for ground stations,
    /// pymavlink and the bridge).
    Serve(ServeArgs),
    /// Every UAV of the scenario as its own agent process on this machine.
    Launch(LaunchArgs),
}

#[derive(clap::Args)]
struct AgentArgs {
    scenario: PathBuf,
    /// The UAV to fly (its `id` in the scenario).
    #[arg(long)]
    uav: u32,
    /// The formation key file (hexadecimal, at least 16 bytes).
    #[arg(long)]
    key: PathBuf,
    /// Output directory (default out/<scenario>/agents/uav-<id>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447.
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/10.0.0.2:7447.
    #[arg(long)]
    connect: Vec<String>,
    /// Discover peers by UDP multicast scouting.
    #[arg(long)]
    multicast_scouting: bool,
    /// The formation's time zero, nanoseconds since the Unix epoch on the host
    /// clock (every agent of the formation gets the same value).
    #[arg(long, conflicts_with = "epoch_from_stdin")]
    epoch_unix_ns: Option<u64>,
    /// Print `ready` when on the network and read the epoch from stdin (what
    /// `skein launch` does).
    #[arg(long)]
    epoch_from_stdin: bool,
    /// Run for this long instead of the scenario's duration_s.
    #[arg(long)]
    duration: Option<f64>,
    /// Steady-state metrics from this time instead of sim.settle_s.
    #[arg(long)]
    settle: Option<f64>,
    /// Run the control loop under SCHED_FIFO at this priority (1–99; Linux,
    /// needs CAP_SYS_NICE or an rtprio limit). Refusal is reported, not fatal.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    realtime_priority: Option<i32>,
    #[command(flatten)]
    vehicle: VehicleArgs,
    /// Fault injection: this agent's host clock reads this many milliseconds off
    /// (negative: behind). The agents estimate and correct it (docs/runtime.md).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    clock_offset_ms: f64,
    #[command(flatten)]
    link: crate::profile::LinkArgs,
    /// The formation's certificate authority (PEM): with --tls-cert and
    /// --tls-key, `quic/` endpoints use mutual TLS, and only peers whose
    /// certificates it signed can join.
    #[arg(long, requires_all = ["tls_cert", "tls_key"])]
    tls_ca: Option<PathBuf>,
    /// This agent's certificate (PEM; common name `uav-<ID>`).
    #[arg(long, requires = "tls_ca")]
    tls_cert: Option<PathBuf>,
    /// This agent's private key (PEM).
    #[arg(long, requires = "tls_ca")]
    tls_key: Option<PathBuf>,
    /// Enforce the formation's access control (needs TLS): a peer whose
    /// certificate names UAV i may publish only under UAV i's key expressions and
    /// subscribe only to what UAV i listens to in the scenario's graph.
    #[arg(long, requires = "tls_ca")]
    access_control: bool,
}

#[derive(clap::Args)]
struct ServeArgs {
    scenario: PathBuf,
    /// `px4`: PX4 multi-vehicle SITL's ports, UAV i (0-based) sending its
    /// offboard stream to HOST:BASE_PORT+i and its ground-station stream to
    /// HOST:GCS_PORT, serving every client that answers; `udpin`: UAV i listens
    /// on HOST:BASE_PORT+i and serves whoever writes to it.
    #[arg(long, value_enum, default_value_t = LinksArg::Px4)]
    links: LinksArg,
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    #[arg(long, default_value_t = 14540)]
    base_port: u16,
    /// The ground-station port of `--links px4` (QGroundControl, MAVProxy).
    #[arg(long, default_value_t = 14550)]
    gcs_port: u16,
    /// `auto`: the UAVs fly their scenario controllers until a link takes one
    /// over; `hold`: they hold where they start (on the ground: disarmed, as
    /// PX4 SITL boots) until a link commands them.
    #[arg(long, value_enum, default_value_t = ServeMode::Auto)]
    mode: ServeMode,
    /// The rate of LOCAL_POSITION_NED, ATTITUDE and ATTITUDE_QUATERNION on the
    /// offboard links [Hz] (default PX4's: 30, 100, 50).
    #[arg(long)]
    telemetry_rate: Option<f64>,
    /// A PX4 parameter the vehicles start with (`NAME=VALUE`, repeatable; see
    /// docs/mavlink.md for the ones they honour).
    #[arg(long = "param", value_parser = parse_param)]
    params: Vec<(String, f32)>,
    /// MAVLink 2 signing key file (64 hexadecimal digits).
    #[arg(long)]
    mavlink_signing_key: Option<PathBuf>,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    duration: Option<f64>,
    #[arg(long)]
    settle: Option<f64>,
}

#[derive(clap::Args)]
struct LaunchArgs {
    scenario: PathBuf,
    /// Output directory (default out/<scenario>-launch).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The formation key file; a fresh key is drawn into <out>/formation.key if absent.
    #[arg(long)]
    key: Option<PathBuf>,
    /// The launcher's endpoint, which the agents connect to (default a free
    /// loopback port).
    #[arg(long)]
    listen: Option<String>,
    /// Let the agents discover each other by UDP multicast scouting too.
    #[arg(long)]
    multicast_scouting: bool,
    /// Fault injection: kill UAV ID's process at scenario time T seconds
    /// (`ID@T`, repeatable).
    #[arg(long, value_parser = parse_kill)]
    kill: Vec<(u32, f64)>,
    #[arg(long)]
    duration: Option<f64>,
    #[arg(long)]
    settle: Option<f64>,
    /// Seconds between the last agent ready and the formation's epoch.
    #[arg(long, default_value_t = 1.5)]
    start_margin: f64,
    /// Every agent's control loop under SCHED_FIFO at this priority (see `agent`).
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    realtime_priority: Option<i32>,
    /// Each agent flies a simulated vehicle over MAVLink on loopback (the
    /// launcher serves them, in hold until the agents arm them and switch them
    /// to offboard) instead of simulating its own plant.
    #[arg(long)]
    mavlink: bool,
    /// Print nothing but errors.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    link: crate::profile::LinkArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ServeMode {
    Auto,
    Hold,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LinksArg {
    Px4,
    Udpin,
}

fn parse_param(s: &str) -> Result<(String, f32), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("{s}: a parameter is NAME=VALUE"))?;
    let value: f32 = value
        .trim()
        .parse()
        .map_err(|_| format!("{s}: {value} is not a number"))?;
    Ok((name.trim().to_string(), value))
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FailsafeArg {
    Hold,
    Land,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OriginArg {
    Start,
    World,
}

#[derive(clap::Args)]
struct VehicleArgs {
    /// Fly a vehicle over MAVLink instead of simulating the plant:
    /// `mavlink:udpin:0.0.0.0:14540`, `mavlink:udpout:127.0.0.1:14541`.
    #[arg(long)]
    vehicle: Option<String>,
    /// Ask the autopilot to arm at the start.
    #[arg(long, requires = "vehicle")]
    arm: bool,
    /// Ask the autopilot to switch to offboard at the start.
    #[arg(long, requires = "vehicle")]
    offboard: bool,
    /// What to ask of the autopilot when the bridge stops commanding.
    #[arg(long, value_enum, default_value_t = FailsafeArg::Hold)]
    failsafe: FailsafeArg,
    /// Autopilot telemetry older than this triggers the failsafe [s].
    #[arg(long, default_value_t = 0.5)]
    telemetry_timeout: f64,
    /// Faster than this triggers the failsafe [m/s].
    #[arg(long, default_value_t = 15.0)]
    max_speed: f64,
    /// Farther than this from its slot triggers the failsafe [m].
    #[arg(long, default_value_t = 50.0)]
    max_slot_distance: f64,
    #[arg(long, default_value_t = 50.0)]
    setpoint_rate: f64,
    /// Where the autopilot's local NED origin is: the UAV's scenario start
    /// position (it booted there) or Skein's world origin.
    #[arg(long, value_enum, default_value_t = OriginArg::Start)]
    local_origin: OriginArg,
    /// MAVLink 2 signing key file (64 hexadecimal digits); unsigned frames are then refused.
    #[arg(long)]
    mavlink_signing_key: Option<PathBuf>,
}

fn signing(path: &Option<PathBuf>) -> Result<Option<skein_mavlink::link::Signing>> {
    path.as_ref()
        .map(|p| {
            skein_mavlink::link::read_signing_key(p)
                .map(|secret_key| skein_mavlink::link::Signing {
                    secret_key,
                    link_id: 1,
                })
                .map_err(|e| anyhow::anyhow!(e))
        })
        .transpose()
}

impl VehicleArgs {
    fn options(&self) -> Result<Option<crate::agent::VehicleLinkOptions>> {
        let Some(v) = &self.vehicle else {
            return Ok(None);
        };
        let address = v.strip_prefix("mavlink:").ok_or_else(|| {
            anyhow::anyhow!(
                "--vehicle {v}: expected mavlink:<connection>, e.g. mavlink:udpin:0.0.0.0:14540"
            )
        })?;
        Ok(Some(crate::agent::VehicleLinkOptions {
            address: address.to_string(),
            signing: signing(&self.mavlink_signing_key)?,
            arm: self.arm,
            offboard: self.offboard,
            failsafe: skein_mavlink::bridge::FailsafeConfig {
                action: match self.failsafe {
                    FailsafeArg::Hold => skein_mavlink::bridge::FailsafeAction::Hold,
                    FailsafeArg::Land => skein_mavlink::bridge::FailsafeAction::Land,
                },
                telemetry_timeout_s: self.telemetry_timeout,
                max_speed_mps: self.max_speed,
                max_slot_distance_m: self.max_slot_distance,
            },
            setpoint_rate_hz: self.setpoint_rate,
            local_origin: match self.local_origin {
                OriginArg::Start => skein_mavlink::server::LocalOrigin::Start,
                OriginArg::World => skein_mavlink::server::LocalOrigin::World,
            },
        }))
    }
}

fn parse_kill(s: &str) -> Result<(u32, f64), String> {
    let (id, t) = s
        .split_once('@')
        .ok_or_else(|| format!("`{s}`: expected ID@T, e.g. 3@20"))?;
    let id = id.parse().map_err(|_| format!("`{id}`: not a UAV id"))?;
    let t: f64 = t
        .parse()
        .map_err(|_| format!("`{t}`: not a time in seconds"))?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(format!("`{t}`: the kill time must be ≥ 0 s"));
    }
    Ok((id, t))
}

fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let handler = Arc::clone(&stop);
    // Failing to install the handler only loses the clean stop.
    let _ = ctrlc::set_handler(move || handler.store(true, Ordering::SeqCst));
    stop
}

/// The `skein-runtime` executable flying the laws of `registry`: it becomes the
/// process's registry, then the command line is parsed and run.
pub fn main_with(registry: skein_sim::laws::Registry) -> ExitCode {
    skein_sim::laws::install(registry);
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> Result<ExitCode> {
    match Cli::parse().command {
        Cmd::Agent(args) => agent_command(args),
        Cmd::Serve(args) => serve_command(args),
        Cmd::Launch(args) => launch_command(args),
    }
}

fn agent_command(args: AgentArgs) -> Result<ExitCode> {
    let AgentArgs {
        scenario,
        uav,
        key,
        out,
        listen,
        connect,
        multicast_scouting,
        epoch_unix_ns,
        epoch_from_stdin,
        duration,
        settle,
        realtime_priority,
        vehicle,
        clock_offset_ms,
        link,
        tls_ca,
        tls_cert,
        tls_key,
        access_control,
    } = args;
    let mut sc = load_for_runtime(&scenario, duration, settle)?;
    link.apply(&mut sc, crate::profile::LinkProfile::Lossy)?;
    let acl = if access_control {
        Some(crate::network::formation_acl(&sc.name, &acl_members(&sc)?))
    } else {
        None
    };
    let vehicle = vehicle.options()?;
    let epoch = match (epoch_unix_ns, epoch_from_stdin) {
        (Some(ns), _) => EpochSource::UnixNs(ns),
        (None, true) => EpochSource::Handshake,
        (None, false) => anyhow::bail!(
            "give the formation's epoch: --epoch-unix-ns N (the same for every agent) \
             or --epoch-from-stdin"
        ),
    };
    let out = out.unwrap_or_else(|| {
        PathBuf::from("out")
            .join(&sc.name)
            .join("agents")
            .join(format!("uav-{uav}"))
    });
    let key = crate::keys::read_key_file(&key)?;
    let report = run_agent(
        AgentOptions {
            scenario: sc,
            uav,
            out: out.clone(),
            key,
            zenoh: ZenohOptions {
                listen,
                connect,
                multicast_scouting,
                tls: match (tls_ca, tls_cert, tls_key) {
                    (Some(ca), Some(cert), Some(key)) => {
                        Some(crate::network::TlsFiles { ca, cert, key })
                    }
                    _ => None,
                },
                access_control: acl,
            },
            epoch,
            realtime_priority,
            vehicle,
            clock_offset_ns: (clock_offset_ms * 1e6).round() as i64,
        },
        stop_flag(),
    )
    .with_context(|| format!("UAV {uav}"))?;
    eprintln!(
        "UAV {uav}: {} at t = {:.3} s; {} ticks, {} deadline misses; published {}, \
         accepted {}, rejected {}; outputs in {}",
        report.status,
        report.simulated_s,
        report.timing.ticks,
        report.timing.deadline_misses,
        report.published,
        report.accepted,
        report.rejected.values().sum::<u64>(),
        out.display()
    );
    Ok(if report.status == Outcome::Completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Every UAV's sources and clock peers in the scenario's graph.
fn acl_members(sc: &skein_sim::Scenario) -> Result<Vec<crate::network::AclMember>> {
    let sim = skein_sim::Simulation::new(sc.clone()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let ids: Vec<u32> = sc.uavs.iter().map(|u| u.id).collect();
    let sources: Vec<Vec<u32>> = ids.iter().map(|&i| sim.sources_of(i)).collect();
    Ok(ids
        .iter()
        .zip(&sources)
        .map(|(&i, src)| {
            let mut peers = src.clone();
            peers.extend(
                ids.iter()
                    .zip(&sources)
                    .filter(|(_, s)| s.contains(&i))
                    .map(|(&j, _)| j),
            );
            peers.sort_unstable();
            peers.dedup();
            crate::network::AclMember {
                uav: i,
                sources: src.clone(),
                clock_peers: peers,
            }
        })
        .collect())
}

fn serve_command(args: ServeArgs) -> Result<ExitCode> {
    let ServeArgs {
        scenario,
        links,
        host,
        base_port,
        gcs_port,
        mode,
        telemetry_rate,
        params,
        mavlink_signing_key,
        out,
        duration,
        settle,
    } = args;
    let sc = load_for_runtime(&scenario, duration, settle)?;
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-serve", sc.name)));
    let layout = match links {
        LinksArg::Px4 => crate::vehicles::Links::Px4 { gcs_port },
        LinksArg::Udpin => crate::vehicles::Links::Udpin,
    };
    let endpoints = crate::vehicles::endpoints(&sc, layout, &host, base_port)?;
    for (u, links) in sc.uavs.iter().zip(&endpoints) {
        let described: Vec<String> = links
            .iter()
            .map(|e| match e.remote {
                Some(r) => format!("{} → {r} ({:?})", e.bind, e.streams),
                None => format!("listening on {} ({:?})", e.bind, e.streams),
            })
            .collect();
        eprintln!(
            "UAV {} (MAVLink system {}): {}",
            u.id,
            u.id,
            described.join("; ")
        );
    }
    let options = skein_mavlink::server::ServerOptions {
        endpoints,
        geo: skein_mavlink::frames::GeoOrigin::default(),
        local_origin: skein_mavlink::server::LocalOrigin::Start,
        pose_rate_hz: telemetry_rate,
        signing: signing(&mavlink_signing_key)?,
        battery_cells: 3,
        params,
    };
    let mode = match mode {
        ServeMode::Auto => skein_sim::VehicleMode::Auto,
        ServeMode::Hold => skein_sim::VehicleMode::Hold,
    };
    let report = crate::vehicles::serve(
        sc,
        mode,
        options,
        std::time::Instant::now(),
        &out,
        stop_flag(),
    )?;
    eprintln!(
        "{}: {}; outputs in {}",
        scenario.display(),
        report["status"],
        out.display()
    );
    Ok(match outcome_of(&report) {
        Some(Outcome::Completed | Outcome::Interrupted) => ExitCode::SUCCESS,
        _ => ExitCode::from(1),
    })
}

fn launch_command(args: LaunchArgs) -> Result<ExitCode> {
    let LaunchArgs {
        scenario,
        out,
        key,
        listen,
        multicast_scouting,
        kill,
        duration,
        settle,
        start_margin,
        realtime_priority,
        mavlink,
        quiet,
        link,
    } = args;
    let mut sc = load_for_runtime(&scenario, duration, settle)?;
    link.apply(&mut sc, crate::profile::LinkProfile::Scenario)?;
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-launch", sc.name)));
    let opts = LaunchOptions {
        scenario_path: scenario,
        scenario: sc,
        out: out.clone(),
        agent_exe: std::env::current_exe().context("locating this executable")?,
        key_file: key,
        listen,
        multicast_scouting,
        kills: kill,
        duration_s: duration,
        settle_s: settle,
        start_margin_s: start_margin,
        realtime_priority,
        mavlink,
        agent_args: link.to_args(crate::profile::LinkProfile::Scenario),
    };
    let (summary, report) = launch(&opts, stop_flag())?;
    if !quiet {
        print_launch(&summary, &report, &out);
    }
    Ok(if outcome_of(&summary) == Some(Outcome::Completed) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The typed `status` of a summary or report written as JSON.
fn outcome_of(v: &serde_json::Value) -> Option<Outcome> {
    serde_json::from_value(v["status"].clone()).ok()
}

fn print_launch(
    summary: &serde_json::Value,
    r: &crate::launch::LaunchReport,
    out: &std::path::Path,
) {
    let ms = |x: Option<f64>| x.map_or("-".into(), |v| format!("{:.3} ms", 1e3 * v));
    skein_io::say!(
        "{}: {} ({} agents, {} s simulated)",
        r.scenario,
        summary["status"],
        r.agents,
        summary["simulated_s"]
    );
    if let Some(d) = summary["status_detail"].as_str() {
        skein_io::say!("  {d}");
    }
    for e in &r.exits {
        if e.outcome != AgentOutcome::Completed {
            skein_io::say!(
                "  UAV {}: {} {}",
                e.uav,
                e.outcome,
                e.detail.clone().unwrap_or_default()
            );
        }
    }
    let f = &summary["formation"];
    if f.is_object() {
        skein_io::say!(
            "  formation error (steady state): max {} m, rms {} m; {} transmissions",
            f["formation_error_ss_max_m"],
            f["formation_error_ss_rms_m"],
            f["transmissions_total"]
        );
    }
    skein_io::say!(
        "  control loops: {} ticks, {} deadline misses ({:.4} %); start lateness p99 {}, max {}",
        r.timing.ticks,
        r.timing.deadline_misses,
        100.0 * r.deadline_miss_ratio,
        ms(r.start_lateness.p99_s),
        ms(r.start_lateness.max_s)
    );
    skein_io::say!(
        "  message latency: {} messages, p50 {}, p99 {}, max {}",
        r.latency.count,
        ms(r.latency.p50_s),
        ms(r.latency.p99_s),
        ms(r.latency.max_s)
    );
    let wire: u64 = r.wire.values().map(|w| w.accepted).sum();
    let published: u64 = r.published.values().sum();
    skein_io::say!("  frames published {published}, seen on the wire by the monitor {wire}");
    skein_io::say!("  outputs in {}", out.display());
}
