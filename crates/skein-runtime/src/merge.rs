//! The formation's outputs from its agents' own: the CSV files merged in time
//! order, and one summary.json with the formation's status and metrics.

use crate::agent::{AgentExit, AgentOutcome};
use anyhow::{bail, Context, Result};
use serde_json::Value;
use skein_sim::{Outcome, Scenario, Summary, UavSummary};
use std::io::Write as _;
use std::path::{Path, PathBuf};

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

/// The formation's status: the first agent that did not complete (in UAV order);
/// an agent the launcher killed does not count against it, and one that failed
/// without a summary of its own is `agent_failed`.
fn formation_outcome(
    summaries: &[(u32, Option<Summary>)],
    exits: &[AgentExit],
) -> (Outcome, Option<String>) {
    for ((uav, s), exit) in summaries.iter().zip(exits) {
        match (s, exit.outcome) {
            (_, AgentOutcome::Killed) => {}
            (Some(s), _) if s.status != Outcome::Completed => {
                return (s.status, s.status_detail.clone());
            }
            (Some(_), AgentOutcome::Completed) => {}
            (_, outcome) => {
                let detail = format!(
                    "UAV {uav}: agent {outcome}: {}",
                    exit.detail.clone().unwrap_or_default()
                );
                return (Outcome::AgentFailed, Some(detail));
            }
        }
    }
    (Outcome::Completed, None)
}

/// summary.json of the whole formation from the agents' own: the same schema as
/// `skein run` writes, plus `runtime`. Formation-wide numbers are recomputed from
/// the UAVs' (steady-state RMS over UAVs of their RMS, which equals the engine's
/// pooled RMS when the UAVs have the same number of samples, as they do in a
/// completed run).
pub fn merge_summaries(
    sc: &Scenario,
    summaries: &[(u32, Option<Summary>)],
    exits: &[AgentExit],
) -> Result<Value> {
    let Some(template) = summaries.iter().find_map(|(_, s)| s.clone()) else {
        bail!("no agent wrote a summary (see agents/*/agent.log)");
    };
    let mut merged = template;
    let uavs: Vec<UavSummary> = summaries
        .iter()
        .filter_map(|(_, s)| s.as_ref())
        .flat_map(|s| s.uavs.iter().cloned())
        .collect();
    let present = summaries.iter().filter_map(|(_, s)| s.as_ref());
    merged.simulated_s = present.clone().map(|s| s.simulated_s).fold(0.0, f64::max);
    merged.plant_steps = present.map(|s| s.plant_steps).max().unwrap_or(0);
    (merged.status, merged.status_detail) = formation_outcome(summaries, exits);
    if let Some(f) = merged.formation.as_mut() {
        let maxes: Vec<f64> = uavs
            .iter()
            .filter_map(|u| u.formation_error_ss_max_m)
            .collect();
        let rms: Vec<f64> = uavs
            .iter()
            .filter_map(|u| u.formation_error_ss_rms_m)
            .collect();
        let tx: u64 = uavs.iter().filter_map(|u| u.transmissions).sum();
        f.formation_error_ss_max_m =
            (!maxes.is_empty()).then(|| maxes.iter().copied().fold(0.0, f64::max));
        f.formation_error_ss_rms_m = (!rms.is_empty())
            .then(|| (rms.iter().map(|r| r * r).sum::<f64>() / rms.len() as f64).sqrt());
        f.transmissions_total = tx;
        f.transmissions_per_uav_per_s =
            tx as f64 / (sc.uavs.len() as f64 * merged.simulated_s.max(1e-9));
    }
    merged.uavs = uavs;
    let mut doc = serde_json::to_value(&merged)?;
    doc["runtime"] = Value::from("distributed (skein launch); see runtime.json");
    Ok(doc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_sim::Simulation;

    fn scenario() -> Scenario {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/pair-hover-self.toml");
        skein_io::load_scenario(&path).unwrap()
    }

    /// A member's summary as an agent writes it (from a member engine that has
    /// not run), with the status and the UAV's numbers given.
    fn member(id: u32, status: Outcome, rms: f64, tx: u64) -> Summary {
        let mut s = Simulation::member(scenario(), id).unwrap().summary();
        s.status = status;
        s.simulated_s = 10.0;
        s.plant_steps = 10_000;
        let u = &mut s.uavs[0];
        u.formation_error_ss_max_m = Some(2.0 * rms);
        u.formation_error_ss_rms_m = Some(rms);
        u.transmissions = Some(tx);
        s
    }

    fn exit(uav: u32, outcome: AgentOutcome) -> AgentExit {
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
                (1, Some(member(1, Outcome::Completed, 0.03, 40))),
                (2, Some(member(2, Outcome::Completed, 0.04, 60))),
            ],
            &[
                exit(1, AgentOutcome::Completed),
                exit(2, AgentOutcome::Completed),
            ],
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
        let ok = Some(member(1, Outcome::Completed, 0.03, 40));
        let failed = merge_summaries(
            &sc,
            &[(1, ok.clone()), (2, None)],
            &[
                exit(1, AgentOutcome::Completed),
                exit(2, AgentOutcome::Failed),
            ],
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
            &[
                exit(1, AgentOutcome::Completed),
                exit(2, AgentOutcome::Killed),
            ],
        )
        .unwrap();
        assert_eq!(killed["status"], "completed");
        let crashed = merge_summaries(
            &sc,
            &[(1, ok), (2, Some(member(2, Outcome::Collision, 0.1, 3)))],
            &[
                exit(1, AgentOutcome::Completed),
                exit(2, AgentOutcome::Failed),
            ],
        )
        .unwrap();
        assert_eq!(crashed["status"], "collision");
        assert!(merge_summaries(&sc, &[(1, None)], &[exit(1, AgentOutcome::Failed)]).is_err());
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
