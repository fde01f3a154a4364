//! `skein launch`: one agent process per UAV on this machine, started together on
//! a shared epoch, supervised (a failed agent is reported, never hidden), an
//! independent monitor counting every frame on the wire, and the agents' outputs
//! merged into what `skein run` writes plus runtime.json.

use crate::agent::{unix_now_ns, AgentReport};
use crate::network::{all_states_key, sender_of_key, ZenohOptions};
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
}

/// How an agent process ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentExit {
    pub uav: u32,
    /// `completed` (exit 0), `failed` (other exit), `killed` (fault injection),
    /// `timed_out` (killed by the launcher after the deadline), `lost` (no report).
    pub outcome: &'static str,
    pub exit_code: Option<i32>,
    pub detail: Option<String>,
}

/// Frames seen by the launcher's independent subscriber, per sender.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct WireCount {
    pub accepted: u64,
    pub rejected: BTreeMap<String, u64>,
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

/// Starts, supervises and collects the formation. Returns the merged summary and
/// the launch report (both also written to `out`).
pub fn launch(opts: &LaunchOptions, stop: Arc<AtomicBool>) -> Result<(Value, LaunchReport)> {
    let sc = &opts.scenario;
    let out = &opts.out;
    std::fs::create_dir_all(out.join("agents"))
        .with_context(|| format!("{}: cannot create", out.display()))?;
    std::fs::copy(&opts.scenario_path, out.join("scenario.toml"))
        .with_context(|| format!("{}: cannot copy", opts.scenario_path.display()))?;
    for &(id, t) in &opts.kills {
        if !sc.uavs.iter().any(|u| u.id == id) {
            bail!("--kill {id}@{t}: no UAV {id} in the scenario");
        }
    }
    let key_file = match &opts.key_file {
        Some(k) => k.clone(),
        None => {
            let k = out.join("formation.key");
            crate::keys::write_key_file(&k, &crate::keys::generate_hex_key()?)?;
            k
        }
    };
    let key = crate::keys::read_key_file(&key_file)?;
    let codec = Codec::new(formation_id(&sc.name), &key).map_err(|e| anyhow!("{e}"))?;

    // The monitor: an independent subscriber to every UAV's key, on the launcher's
    // own session, which is also the agents' meeting point.
    let listen = match &opts.listen {
        Some(l) => l.clone(),
        None => format!("tcp/127.0.0.1:{}", crate::network::free_loopback_port()?),
    };
    let zopts = ZenohOptions {
        listen: vec![listen.clone()],
        connect: Vec::new(),
        multicast_scouting: opts.multicast_scouting,
    };
    let session = zenoh::open(zopts.config()?)
        .wait()
        .map_err(|e| anyhow!("zenoh: cannot open the launcher's session on {listen}: {e}"))?;
    let monitor = Arc::new(Mutex::new((
        Receiver::new(codec),
        BTreeMap::<u32, WireCount>::new(),
        WireCount::default(),
    )));
    let m = Arc::clone(&monitor);
    let subscriber = session
        .declare_subscriber(all_states_key(&sc.name))
        .callback(move |sample| {
            let frame = sample.payload().to_bytes();
            let key_sender = sender_of_key(sample.key_expr().as_str());
            let mut g = m.lock().expect("monitor lock");
            let (receiver, per_sender, stray) = &mut *g;
            match (receiver.accept(&frame), key_sender) {
                (Ok(msg), Some(k)) if k == msg.sender => {
                    per_sender.entry(k).or_default().accepted += 1;
                }
                (Ok(_), _) => *stray.rejected.entry("wrong_key".into()).or_insert(0) += 1,
                (Err(r), _) => *stray.rejected.entry(r.name().into()).or_insert(0) += 1,
            }
        })
        .wait()
        .map_err(|e| anyhow!("zenoh: cannot subscribe the monitor: {e}"))?;

    // With --mavlink: one free UDP port per simulated vehicle.
    let vehicle_ports: Vec<u16> = if opts.mavlink {
        sc.uavs
            .iter()
            .map(|_| {
                std::net::UdpSocket::bind("127.0.0.1:0")
                    .and_then(|s| s.local_addr())
                    .map(|a| a.port())
            })
            .collect::<std::io::Result<_>>()?
    } else {
        Vec::new()
    };
    // Start every agent; each says `ready` once it is on the network.
    let mut running = Vec::new();
    let (ready_tx, ready_rx) = mpsc::channel::<(u32, Result<()>)>();
    for u in &sc.uavs {
        let dir = out.join("agents").join(format!("uav-{}", u.id));
        std::fs::create_dir_all(&dir)?;
        let log = std::fs::File::create(dir.join("agent.log"))?;
        let mut cmd = Command::new(&opts.agent_exe);
        cmd.arg("agent")
            .arg(&opts.scenario_path)
            .args(["--uav", &u.id.to_string()])
            .arg("--out")
            .arg(&dir)
            .arg("--key")
            .arg(&key_file)
            .args(["--connect", &listen])
            .args(["--listen", "tcp/127.0.0.1:0"])
            .arg("--epoch-from-stdin");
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
        if let Some(port) = vehicle_ports.get(running.len()) {
            cmd.args(["--vehicle", &format!("mavlink:udpout:127.0.0.1:{port}")])
                .args(["--arm", "--offboard"]);
        }
        let mut child = cmd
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
    let ready_deadline = Instant::now() + Duration::from_secs(60);
    while waiting > 0 {
        let left = ready_deadline.saturating_duration_since(Instant::now());
        match ready_rx.recv_timeout(left) {
            Ok((_, Ok(()))) => waiting -= 1,
            Ok((id, Err(e))) => {
                kill_all(&mut running);
                let log = agent_log_tail(out, id);
                bail!("agent for UAV {id} did not start: {e}\n{log}");
            }
            Err(_) => {
                kill_all(&mut running);
                bail!("agents not ready within 60 s");
            }
        }
    }
    // Everyone is on the network: a common epoch a little ahead, so the Zenoh
    // peers finish connecting to each other before the first message.
    let epoch_ns = unix_now_ns() + (opts.start_margin_s * 1e9) as u64;
    for r in &mut running {
        let stdin = r.child.stdin.as_mut().expect("piped");
        writeln!(stdin, "{epoch_ns}").context("sending the epoch")?;
    }
    let epoch = Instant::now() + Duration::from_nanos(epoch_ns.saturating_sub(unix_now_ns()));
    let vehicles = if opts.mavlink {
        let sc = sc.clone();
        let out = out.join("vehicles");
        let stop = Arc::clone(&stop);
        let options = skein_mavlink::server::ServerOptions {
            endpoints: vehicle_ports
                .iter()
                .map(|p| format!("udpin:127.0.0.1:{p}"))
                .collect(),
            geo: skein_mavlink::frames::GeoOrigin::default(),
            local_origin: skein_mavlink::server::LocalOrigin::Start,
            telemetry_rate_hz: 50.0,
            signing: None,
            battery_cells: 3,
        };
        Some(std::thread::spawn(move || {
            crate::vehicles::serve(sc, skein_sim::VehicleMode::Hold, options, epoch, &out, stop)
        }))
    } else {
        None
    };
    let duration = opts.duration_s.unwrap_or(sc.duration_s);
    let give_up = epoch + Duration::from_secs_f64(duration + 30.0 + 0.01 * duration);

    // Supervise.
    loop {
        let now = Instant::now();
        let t = now.saturating_duration_since(epoch).as_secs_f64();
        let mut alive = 0;
        for r in &mut running {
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
                    outcome: "timed_out",
                    exit_code: None,
                    detail: Some(format!("still running {:.0} s after the epoch", t)),
                });
            }
        }
        if alive == 0 {
            break;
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
        std::thread::sleep(Duration::from_millis(20));
    }
    // Frames still in flight to the monitor.
    std::thread::sleep(Duration::from_millis(300));
    let vehicles_report = match vehicles {
        Some(h) => Some(
            h.join()
                .map_err(|_| anyhow!("the vehicle server panicked"))?
                .context("the simulated MAVLink vehicles")?,
        ),
        None => None,
    };
    drop(subscriber);
    let _ = session.close().wait();
    let (_, wire, stray) = Arc::try_unwrap(monitor)
        .map_err(|_| anyhow!("monitor still in use"))?
        .into_inner()
        .expect("monitor lock");

    let exits: Vec<AgentExit> = running
        .iter()
        .map(|r| r.exit.clone().expect("set"))
        .collect();
    let mut per_agent = Vec::new();
    let mut summaries = Vec::new();
    for r in &running {
        let report = std::fs::read_to_string(r.dir.join("runtime.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<AgentReport>(&t).ok());
        let summary = std::fs::read_to_string(r.dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok());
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
    let summary = merge_summaries(sc, &summaries, &exits)?;
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    std::fs::write(out.join("summary.json"), text)?;

    let mut timing = LoopTiming::default();
    let mut latency = LogHistogram::default();
    for a in &per_agent {
        timing.merge(&a.timing);
        latency.merge(&a.latency);
    }
    let report = LaunchReport {
        scenario: sc.name.clone(),
        agents: running.len(),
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
        vehicles: vehicles_report,
    };
    let text = serde_json::to_string_pretty(&report)? + "\n";
    std::fs::write(out.join("runtime.json"), text)?;
    Ok((summary, report))
}

fn exit_of(uav: u32, status: std::process::ExitStatus, killed_at: Option<f64>) -> AgentExit {
    match (killed_at, status.code()) {
        (Some(t), _) => AgentExit {
            uav,
            outcome: "killed",
            exit_code: status.code(),
            detail: Some(format!(
                "killed by the launcher at t = {t:.2} s (fault injection)"
            )),
        },
        (None, Some(0)) => AgentExit {
            uav,
            outcome: "completed",
            exit_code: Some(0),
            detail: None,
        },
        (None, code) => AgentExit {
            uav,
            outcome: "failed",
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

/// Merges CSV files with the same header, rows ordered by their first column (time)
/// and then, if `by_uav`, by their second; rows of one file keep their order. A
/// missing file (an agent that never started) contributes nothing; a half-written
/// last line (an agent killed mid-write) is dropped.
pub fn merge_csv(inputs: &[PathBuf], output: &Path, by_uav: bool) -> Result<()> {
    let mut header: Option<String> = None;
    let mut rows: Vec<(f64, u64, usize, usize, String)> = Vec::new();
    for (file_index, path) in inputs.iter().enumerate() {
        let Ok(text) = std::fs::read_to_string(path) else {
            continue;
        };
        let complete = text.ends_with('\n');
        let mut lines: Vec<&str> = text.lines().collect();
        if !complete {
            lines.pop();
        }
        let Some((h, body)) = lines.split_first() else {
            continue;
        };
        match &header {
            None => header = Some(h.to_string()),
            Some(existing) if existing != h => {
                bail!("{}: header differs from the other agents'", path.display())
            }
            Some(_) => {}
        }
        for (line_index, line) in body.iter().enumerate() {
            let mut f = line.split(',');
            let t: f64 = f.next().and_then(|x| x.parse().ok()).unwrap_or(f64::NAN);
            let second: u64 = if by_uav {
                f.next().and_then(|x| x.parse().ok()).unwrap_or(0)
            } else {
                0
            };
            rows.push((t, second, file_index, line_index, line.to_string()));
        }
    }
    rows.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then(a.1.cmp(&b.1))
            .then(a.2.cmp(&b.2))
            .then(a.3.cmp(&b.3))
    });
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(output)
            .with_context(|| format!("{}: cannot create", output.display()))?,
    );
    if let Some(h) = header {
        writeln!(w, "{h}")?;
    }
    for r in rows {
        writeln!(w, "{}", r.4)?;
    }
    w.flush()?;
    Ok(())
}

/// summary.json of the whole formation from the agents' own: the same schema as
/// `skein run` writes. Formation-wide numbers are recomputed from the UAVs'
/// (steady-state RMS over UAVs of their RMS, which equals the engine's pooled RMS
/// when the UAVs have the same number of samples, as they do in a completed run).
pub fn merge_summaries(
    sc: &Scenario,
    summaries: &[(u32, Option<Value>)],
    exits: &[AgentExit],
) -> Result<Value> {
    let Some(template) = summaries.iter().find_map(|(_, s)| s.clone()) else {
        bail!("no agent wrote a summary (see agents/*/agent.log)");
    };
    let mut merged = template;
    let uavs: Vec<Value> = summaries
        .iter()
        .filter_map(|(_, s)| s.as_ref())
        .flat_map(|s| s["uavs"].as_array().cloned().unwrap_or_default())
        .collect();
    let nums =
        |field: &str| -> Vec<f64> { uavs.iter().filter_map(|u| u[field].as_f64()).collect() };
    let simulated_s = summaries
        .iter()
        .filter_map(|(_, s)| s.as_ref()?["simulated_s"].as_f64())
        .fold(0.0, f64::max);
    let plant_steps: u64 = summaries
        .iter()
        .filter_map(|(_, s)| s.as_ref()?["plant_steps"].as_u64())
        .max()
        .unwrap_or(0);
    // The formation's status: the first agent that did not complete (in UAV order),
    // an agent the launcher killed does not count against it.
    let mut status = Value::from("completed");
    let mut detail = Value::Null;
    for ((uav, s), exit) in summaries.iter().zip(exits) {
        match (s, exit.outcome) {
            (_, "killed") => {}
            (Some(s), _) if s["status"] != "completed" => {
                status = s["status"].clone();
                detail = s["status_detail"].clone();
                break;
            }
            (Some(_), "completed") => {}
            (_, outcome) => {
                status = Value::from("agent_failed");
                detail = Value::from(format!(
                    "UAV {uav}: agent {outcome}: {}",
                    exit.detail.clone().unwrap_or_default()
                ));
                break;
            }
        }
    }
    merged["status"] = status;
    merged["status_detail"] = detail;
    merged["simulated_s"] = simulated_s.into();
    merged["plant_steps"] = plant_steps.into();
    if let Some(f) = merged.get_mut("formation").filter(|f| f.is_object()) {
        let maxes = nums("formation_error_ss_max_m");
        let rms = nums("formation_error_ss_rms_m");
        let tx: u64 = uavs
            .iter()
            .filter_map(|u| u["transmissions"].as_u64())
            .sum();
        f["formation_error_ss_max_m"] = if maxes.is_empty() {
            Value::Null
        } else {
            maxes.iter().copied().fold(0.0, f64::max).into()
        };
        f["formation_error_ss_rms_m"] = if rms.is_empty() {
            Value::Null
        } else {
            (rms.iter().map(|r| r * r).sum::<f64>() / rms.len() as f64)
                .sqrt()
                .into()
        };
        f["transmissions_total"] = tx.into();
        f["transmissions_per_uav_per_s"] =
            (tx as f64 / (sc.uavs.len() as f64 * simulated_s.max(1e-9))).into();
    }
    merged["uavs"] = Value::Array(uavs);
    merged["runtime"] = Value::from("distributed (skein launch); see runtime.json");
    Ok(merged)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn scenario() -> Scenario {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/pair-hover-self.toml");
        skein_io::load_scenario(&path).unwrap()
    }

    fn member(id: u32, status: &str, rms: f64, tx: u64) -> Value {
        json!({
            "status": status, "status_detail": null, "simulated_s": 10.0, "plant_steps": 10000,
            "formation": {"formation_error_ss_max_m": 0.0, "formation_error_ss_rms_m": 0.0,
                          "transmissions_total": 0, "transmissions_per_uav_per_s": 0.0},
            "uavs": [{"id": id, "formation_error_ss_max_m": 2.0 * rms,
                      "formation_error_ss_rms_m": rms, "transmissions": tx}],
        })
    }

    fn exit(uav: u32, outcome: &'static str) -> AgentExit {
        AgentExit {
            uav,
            outcome,
            exit_code: None,
            detail: Some("why".into()),
        }
    }

    #[test]
    fn formation_numbers_are_recomputed_from_the_uavs() {
        let s = merge_summaries(
            &scenario(),
            &[
                (1, Some(member(1, "completed", 0.03, 40))),
                (2, Some(member(2, "completed", 0.04, 60))),
            ],
            &[exit(1, "completed"), exit(2, "completed")],
        )
        .unwrap();
        assert_eq!(s["status"], "completed");
        let f = &s["formation"];
        assert_eq!(f["transmissions_total"], 100);
        assert!((f["formation_error_ss_rms_m"].as_f64().unwrap() - 0.035355339).abs() < 1e-8);
        assert_eq!(f["formation_error_ss_max_m"], 0.08);
        assert!((f["transmissions_per_uav_per_s"].as_f64().unwrap() - 5.0).abs() < 1e-12);
        assert_eq!(s["uavs"].as_array().unwrap().len(), 2);
    }

    #[test]
    fn a_failed_agent_is_the_formations_status_a_killed_one_is_not() {
        let sc = scenario();
        let ok = Some(member(1, "completed", 0.03, 40));
        let failed = merge_summaries(
            &sc,
            &[(1, ok.clone()), (2, None)],
            &[exit(1, "completed"), exit(2, "failed")],
        )
        .unwrap();
        assert_eq!(failed["status"], "agent_failed");
        assert!(failed["status_detail"]
            .as_str()
            .unwrap()
            .starts_with("UAV 2: agent failed"));
        let killed = merge_summaries(
            &sc,
            &[(1, ok.clone()), (2, None)],
            &[exit(1, "completed"), exit(2, "killed")],
        )
        .unwrap();
        assert_eq!(killed["status"], "completed");
        let crashed = merge_summaries(
            &sc,
            &[(1, ok), (2, Some(member(2, "collision", 0.1, 3)))],
            &[exit(1, "completed"), exit(2, "failed")],
        )
        .unwrap();
        assert_eq!(crashed["status"], "collision");
        assert!(merge_summaries(&sc, &[(1, None)], &[exit(1, "lost")]).is_err());
    }

    #[test]
    fn csv_merge_orders_by_time_then_uav_and_drops_half_lines() {
        let dir = std::env::temp_dir().join(format!("skein-merge-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let a = dir.join("a.csv");
        let b = dir.join("b.csv");
        std::fs::write(&a, "t_s,uav,x\n0,2,a0\n0.5,2,a1\n1,2,half").unwrap();
        std::fs::write(&b, "t_s,uav,x\n0,1,b0\n1,1,b1\n").unwrap();
        let out = dir.join("out.csv");
        merge_csv(&[a.clone(), b.clone(), dir.join("missing.csv")], &out, true).unwrap();
        assert_eq!(
            std::fs::read_to_string(&out).unwrap(),
            "t_s,uav,x\n0,1,b0\n0,2,a0\n0.5,2,a1\n1,1,b1\n"
        );
        std::fs::write(&b, "time,uav,x\n").unwrap();
        assert!(merge_csv(&[a, b], &out, true).is_err());
    }
}
