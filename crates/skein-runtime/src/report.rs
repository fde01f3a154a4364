//! What an agent reports: its runtime.json (wall-clock, network, clock and
//! denial record) and how an agent process ended.

use crate::clock::PeerEstimate;
use crate::stats::{LogHistogram, LoopTiming};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A failsafe as it happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailsafeEvent {
    pub t_s: f64,
    pub cause: String,
    /// The mode asked of the autopilot (`hold` or `land`).
    pub action: String,
}

/// The MAVLink side of an agent's report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleLinkReport {
    pub address: String,
    pub messages_received: u64,
    pub setpoints_sent: u64,
    pub failsafes: Vec<FailsafeEvent>,
    /// The autopilot's mode at the end, as its heartbeat said.
    pub final_mode: Option<String>,
    /// Its AUTOPILOT_VERSION, if it offered one.
    #[serde(default)]
    pub autopilot: Option<skein_mavlink::identity::AutopilotIdentity>,
    /// Its latest HOME_POSITION, if it offered one (asked again after arming).
    #[serde(default)]
    pub home: Option<skein_mavlink::identity::HomeReport>,
    /// What the bridge found wrong with what the autopilot said about itself
    /// (also printed): no SET_POSITION_TARGET_LOCAL_NED capability, a home far
    /// from the UAV's start in the scenario.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// What the scenario's receiving-side models did to accepted messages.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Injection {
    /// Passed to the controller (after the link's scripted latency).
    pub delivered: u64,
    /// Dropped by the link's loss model.
    pub lost: u64,
    /// Dropped by the attack (or a scripted radio outage).
    pub jammed: u64,
}

/// An agent's wall-clock and network record (its `runtime.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentReport {
    pub uav: u32,
    /// As summary.json's status (`completed`, `collision`, `interrupted`, ...).
    pub status: skein_sim::Outcome,
    pub epoch_unix_ns: u64,
    pub period_s: f64,
    pub simulated_s: f64,
    /// The control thread's timer slack was cut to 1 ns (Linux).
    pub timer_slack_tightened: bool,
    /// `SCHED_FIFO <priority>` when granted, `refused: <why>` when asked and refused,
    /// null when not asked.
    pub realtime: Option<String>,
    pub timing: LoopTiming,
    /// Frames this agent put on the wire.
    pub published: u64,
    /// Frames published per wire sequence number range: first and last.
    pub first_seq: Option<u64>,
    pub last_seq: Option<u64>,
    /// Frames that came in on its subscriptions.
    pub received: u64,
    pub accepted: u64,
    /// Rejected frames by reason (docs/wire.md), plus `wrong_key` for an authentic
    /// frame published under another UAV's key expression.
    pub rejected: BTreeMap<crate::refusal::Refusal, u64>,
    pub injection: Injection,
    /// Arrival time (on the shared clock) minus the sender's timestamp.
    pub latency: LogHistogram,
    /// With `--vehicle`: the link to the autopilot.
    pub vehicle: Option<VehicleLinkReport>,
    /// The clock synchronisation with the peers (crate::clock).
    pub clock: ClockReport,
    /// When the law considered itself cut off: `[from_s, to_s]` on the formation's
    /// time (`to_s` the end of the run if it still was).
    pub denied: Vec<[f64; 2]>,
}

/// runtime.json's `clock`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClockReport {
    /// The offset injected into this host's clock (`--clock-offset-ms`), if any.
    pub injected_offset_ms: f64,
    /// The correction added to the host clock when the run started, and at its end
    /// (ms): the formation's time is host clock + correction.
    pub correction_at_start_ms: f64,
    pub correction_ms: f64,
    /// Clock frames sent and accepted; rejected ones by reason.
    pub frames_sent: u64,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    /// Each peer's host clock minus this one's, as estimated.
    pub peers: BTreeMap<u32, PeerEstimate>,
}

/// How an agent process ended (runtime.json's `exits[].outcome`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentOutcome {
    /// Exit status 0.
    Completed,
    /// Any other exit.
    Failed,
    /// Fault injection: the launcher killed it (`--kill`).
    Killed,
    /// Killed by the launcher after the deadline.
    TimedOut,
}

impl std::fmt::Display for AgentOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AgentOutcome::Completed => "completed",
            AgentOutcome::Failed => "failed",
            AgentOutcome::Killed => "killed",
            AgentOutcome::TimedOut => "timed_out",
        })
    }
}

/// How an agent process ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentExit {
    pub uav: u32,
    pub outcome: AgentOutcome,
    pub exit_code: Option<i32>,
    pub detail: Option<String>,
}

/// Writes an agent's runtime.json through a temporary file.
pub fn write_report(path: &std::path::Path, report: &AgentReport) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(report)? + "\n";
    std::fs::write(&tmp, text).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

/// Opens or closes a span of denial as the law's view changes.
pub(crate) fn record_denial(spans: &mut Vec<[f64; 2]>, denied: bool, t_s: f64) {
    let open = spans.last().is_some_and(|d| d[1].is_nan());
    if denied && !open {
        spans.push([t_s, f64::NAN]);
    } else if !denied && open {
        if let Some(d) = spans.last_mut() {
            d[1] = t_s;
        }
    }
}
