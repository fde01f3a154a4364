//! Simulated vehicles on MAVLink in real time (`skein serve`, and `skein launch
//! --mavlink`): the scenario's UAVs, each its own MAVLink system, flown by their
//! scenario controllers (`auto`) or holding until a link takes over (`hold`).

use crate::stats::LoopTiming;
use anyhow::{anyhow, Context, Result};
use skein_io::{write_summary_atomic, CsvTrajectoryWriter};
use skein_mavlink::server::{Endpoint, ServerOptions, StreamSet, VehicleServer};
use skein_sim::{Scenario, Simulation, VehicleMode};
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// How `skein serve` lays out the vehicles' links.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Links {
    /// PX4 multi-vehicle SITL's: UAV i (0-based, in scenario order) sends its
    /// offboard stream to `host:base_port + i` and its ground-station stream to
    /// `host:gcs_port` (see [`Endpoint::px4_sitl`]).
    Px4 { gcs_port: u16 },
    /// Each UAV listens on `host:base_port + i` and serves whoever writes.
    Udpin,
}

/// Each UAV's links.
pub fn endpoints(
    scenario: &Scenario,
    links: Links,
    host: &str,
    base_port: u16,
) -> Result<Vec<Vec<Endpoint>>> {
    (0..scenario.uavs.len())
        .map(|i| match links {
            Links::Px4 { gcs_port } => {
                Endpoint::px4_sitl(i, host, base_port, gcs_port).map_err(|e| anyhow!(e))
            }
            Links::Udpin => {
                let port = u16::try_from(base_port as usize + i)
                    .map_err(|_| anyhow!("UAV {}: port beyond 65535", i + 1))?;
                Endpoint::parse(&format!("udpin:{host}:{port}"), StreamSet::Onboard)
                    .map(|e| vec![e])
                    .map_err(|e| anyhow!(e))
            }
        })
        .collect()
}

/// Runs the vehicles from `epoch` (an `Instant`) to the end of the scenario or
/// `stop`, writing trajectory.csv, summary.json (the true states: the formation as
/// flown), modes.csv and runtime.json into `out`.
pub fn serve(
    scenario: Scenario,
    mode: VehicleMode,
    options: ServerOptions,
    epoch: Instant,
    out: &Path,
    stop: Arc<AtomicBool>,
) -> Result<serde_json::Value> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let period_s = 1.0 / scenario.sim.plant_rate_hz as f64;
    let pacer = crate::realtime::Pacer::new(epoch, period_s);
    let mut sim = Simulation::new(scenario)
        .map_err(|e| anyhow!("{e}"))?
        .with_mode(mode);
    let mut server = VehicleServer::new(&mut sim, options).map_err(|e| anyhow!(e))?;
    let mut writer = CsvTrajectoryWriter::create_with_events(
        &out.join("trajectory.csv"),
        &out.join("events.csv"),
    )?;
    let mut modes = std::io::BufWriter::new(std::fs::File::create(out.join("modes.csv"))?);
    writeln!(modes, "t_s,uav,from,to,reason")?;
    crate::realtime::tighten_timer_slack();
    let mut timing = LoopTiming::default();
    let mut tick: u64 = 0;
    let result: Result<()> = (|| {
        loop {
            if stop.load(Ordering::SeqCst) {
                sim.interrupt();
                break;
            }
            let (start, late_s) = pacer.wait(tick);
            let t = sim.time_s();
            server.tick(&mut sim);
            let going = sim.step(&mut writer)?;
            for c in server.take_mode_changes() {
                writeln!(
                    modes,
                    "{},{},{},{},\"{}\"",
                    c.t_s,
                    c.uav,
                    c.from.name(),
                    c.to.name(),
                    c.reason.replace('"', "'")
                )?;
            }
            timing.record(t, period_s, late_s, start.elapsed().as_secs_f64());
            tick += 1;
            if !going {
                break;
            }
        }
        Ok(())
    })();
    let summary = sim.summary();
    writer.finish()?;
    modes.flush()?;
    write_summary_atomic(&out.join("summary.json"), &summary)?;
    let links: Vec<serde_json::Value> = server
        .counters()
        .into_iter()
        .map(|(uav, c)| {
            serde_json::json!({
                "uav": uav, "received": c.received, "sent": c.sent, "setpoints": c.setpoints,
                "setpoints_refused": c.setpoints_refused, "setpoints_disarmed": c.setpoints_disarmed,
                "commands": c.commands, "commands_refused": c.commands_refused,
                "peers": c.peers,
            })
        })
        .collect();
    let report = serde_json::json!({
        "status": summary.status,
        "timing": timing,
        "deadline_miss_ratio": timing.miss_ratio(),
        "links": links,
    });
    std::fs::write(
        out.join("runtime.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    result?;
    Ok(report)
}
