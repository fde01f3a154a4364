//! `skein compare SCENARIO --controllers A,B,…`: the same scenario, seed and
//! disturbances under several controllers, side by side: energy per UAV and its
//! parts, formation error, messages and inter-event times (compare.csv,
//! compare.md, compare.json), and each run's own outputs in a subdirectory.

use anyhow::{Context, Result};
use serde_json::json;
use skein_formation::{SelfTriggerRule, TriggerMode};
use skein_sim::Outcome;
use skein_sim::{ControllerKind, Scenario, Summary};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The controllers `skein compare` knows: the paper's law under each trigger,
/// the baselines, and any law the process registered, by its name.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum CompareController {
    /// The paper's formation law, Skein's predictive self-trigger.
    SelfPredictive,
    /// The paper's formation law, the paper's self-trigger (Eqs 25–28).
    SelfPaper,
    /// The formation law with the model-based rule (own estimate fed back live).
    SelfModel,
    /// The paper's formation law, event trigger (Eqs 19–20).
    Event,
    /// The paper's formation law, periodic messages at periodic_rate_hz.
    Periodic,
    /// The paper's formation law with continuous communication.
    Continuous,
    /// Conventional leader–follower, the parent's state sent every control step.
    LeaderFollower,
    /// Each UAV's PID on the pre-planned reference, no communication.
    Pid,
    /// A registered law (a user's): the scenario's `[controller.params]` when the
    /// file names this law, else its defaults.
    Law(ControllerKind),
}

impl std::str::FromStr for CompareController {
    type Err = String;

    fn from_str(name: &str) -> Result<Self, String> {
        use CompareController::*;
        let fixed = [
            SelfPredictive,
            SelfPaper,
            SelfModel,
            Event,
            Periodic,
            Continuous,
            LeaderFollower,
            Pid,
        ];
        if let Some(c) = fixed.into_iter().find(|c| c.name() == name) {
            return Ok(c);
        }
        ControllerKind::named(name).map(Law).ok_or_else(|| {
            let registered = skein_sim::laws::registry().names().join(", ");
            format!(
                "`{name}` is neither one of {} nor a registered law ({registered})",
                fixed.map(|c| c.name()).join(", ")
            )
        })
    }
}

use skein_formation::trigger::DEFAULT_PERIODIC_RATE_HZ;

impl CompareController {
    /// The name on the command line, in the tables and as the run's directory.
    pub fn name(self) -> &'static str {
        match self {
            CompareController::SelfPredictive => "self",
            CompareController::SelfPaper => "self-paper",
            CompareController::SelfModel => "self-model",
            CompareController::Event => "event",
            CompareController::Periodic => "periodic",
            CompareController::Continuous => "continuous",
            CompareController::LeaderFollower => "leader-follower",
            CompareController::Pid => "pid",
            CompareController::Law(kind) => kind.name(),
        }
    }

    /// What it is, for compare.json.
    pub fn description(self) -> std::borrow::Cow<'static, str> {
        match self {
            CompareController::Law(kind) => format!("the registered law `{kind}`").into(),
            fixed => fixed.fixed_description().into(),
        }
    }

    fn fixed_description(self) -> &'static str {
        match self {
            CompareController::SelfPredictive => {
                "the paper's formation law, Skein's predictive self-trigger"
            }
            CompareController::SelfPaper => {
                "the paper's formation law, the paper's self-trigger (Eqs 25–28)"
            }
            CompareController::SelfModel => {
                "the formation law with the model-based rule: own estimate fed back live, a message when it leaves what the neighbours extrapolate (the file's trigger_floor, else the rule's own)"
            }
            CompareController::Event => {
                "the paper's formation law, event trigger (Eqs 19–20), monitoring every step"
            }
            CompareController::Periodic => {
                "the paper's formation law, periodic messages at periodic_rate_hz"
            }
            CompareController::Continuous => {
                "the paper's formation law with continuous communication (every control step)"
            }
            CompareController::LeaderFollower => {
                "conventional leader–follower: PID following the parent's state, sent every control step"
            }
            CompareController::Pid => "each UAV's PID on the pre-planned reference, no communication",
            CompareController::Law(_) => "a registered law",
        }
    }

    /// The scenario under this controller.
    pub fn apply(self, base: &Scenario) -> Scenario {
        let mut s = base.clone();
        let periodic = match base.controller.formation.trigger.mode {
            TriggerMode::Periodic { rate_hz } => rate_hz,
            _ => DEFAULT_PERIODIC_RATE_HZ,
        };
        // Parameters belong to the file's own law.
        if let CompareController::Law(kind) = self {
            if kind != base.controller.kind {
                s.controller.params = Default::default();
            }
            s.controller.kind = kind;
            return s;
        }
        s.controller.params = Default::default();
        let formation = |s: &mut Scenario, mode| {
            s.controller.kind = ControllerKind::FORMATION;
            // The floor as the file gives it, else the rule's own.
            s.controller.formation.fly_trigger(mode);
        };
        match self {
            CompareController::SelfPredictive => formation(
                &mut s,
                TriggerMode::SelfTriggered(SelfTriggerRule::Predictive),
            ),
            CompareController::SelfPaper => {
                formation(&mut s, TriggerMode::SelfTriggered(SelfTriggerRule::Paper))
            }
            CompareController::SelfModel => {
                formation(&mut s, TriggerMode::SelfTriggered(SelfTriggerRule::Model))
            }
            CompareController::Event => formation(&mut s, TriggerMode::Event { use_h2: false }),
            CompareController::Periodic => {
                formation(&mut s, TriggerMode::Periodic { rate_hz: periodic })
            }
            CompareController::Continuous => formation(&mut s, TriggerMode::Continuous),
            CompareController::LeaderFollower => {
                s.controller.kind = ControllerKind::LEADER_FOLLOWER
            }
            CompareController::Pid => s.controller.kind = ControllerKind::PID,
            CompareController::Law(_) => unreachable!("handled above"),
        }
        s
    }
}

#[derive(clap::Args)]
pub struct Args {
    pub scenario: PathBuf,
    /// Comma-separated: self, self-paper, self-model, event, periodic, continuous,
    /// leader-follower, pid, or any registered law's name.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "self,continuous,leader-follower"
    )]
    pub controllers: Vec<CompareController>,
    /// Output directory [default: out/<scenario name>-compare].
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub quiet: bool,
}

impl Args {
    pub fn exec(self) -> Result<ExitCode> {
        compare(&self.scenario, &self.controllers, self.out, self.quiet)
    }
}

/// Which UAV a row is about: one, or the formation as a whole (`all`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RowUav {
    Uav(u32),
    All,
}

impl serde::Serialize for RowUav {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RowUav::Uav(id) => s.collect_str(id),
            RowUav::All => s.serialize_str("all"),
        }
    }
}

/// One row of the table: a UAV (or `all`) under one controller. Its fields are
/// compare.csv's columns and compare.json's keys.
#[derive(Debug, Clone, serde::Serialize)]
struct Row {
    controller: &'static str,
    uav: RowUav,
    status: Outcome,
    energy_j: f64,
    energy_rotor_shaft_j: f64,
    energy_drive_loss_j: f64,
    energy_avionics_j: f64,
    energy_radio_tx_j: f64,
    energy_radio_rx_j: f64,
    mean_power_w: f64,
    formation_error_ss_max_m: Option<f64>,
    formation_error_ss_rms_m: Option<f64>,
    formation_error_max_m: Option<f64>,
    transmissions: u64,
    messages_per_s: f64,
    triggers: Option<u64>,
    min_inter_event_s: Option<f64>,
    mean_inter_event_s: Option<f64>,
}

/// The rows of one controller's run: each UAV, then `all`.
fn rows(label: &'static str, s: &Summary) -> Vec<Row> {
    let per_s = |n: f64| n / s.simulated_s.max(1e-9);
    let mut out: Vec<Row> = s
        .uavs
        .iter()
        .map(|u| Row {
            controller: label,
            uav: RowUav::Uav(u.id),
            status: s.status,
            energy_j: u.energy_j,
            energy_rotor_shaft_j: u.energy_rotor_shaft_j,
            energy_drive_loss_j: u.energy_drive_loss_j,
            energy_avionics_j: u.energy_avionics_j,
            energy_radio_tx_j: u.energy_radio_tx_j,
            energy_radio_rx_j: u.energy_radio_rx_j,
            mean_power_w: u.mean_power_w,
            formation_error_ss_max_m: u.formation_error_ss_max_m,
            formation_error_ss_rms_m: u.formation_error_ss_rms_m,
            formation_error_max_m: Some(u.formation_error_max_m),
            transmissions: u.transmissions.unwrap_or(0),
            messages_per_s: per_s(u.transmissions.unwrap_or(0) as f64),
            triggers: u.triggers,
            min_inter_event_s: u.min_inter_event_s,
            mean_inter_event_s: u.mean_inter_event_s,
        })
        .collect();
    let sum = |f: &dyn Fn(&skein_sim::UavSummary) -> f64| s.uavs.iter().map(f).sum::<f64>();
    let max = |f: &dyn Fn(&skein_sim::UavSummary) -> Option<f64>| {
        s.uavs
            .iter()
            .filter_map(f)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    let transmissions = sum(&|u| u.transmissions.unwrap_or(0) as f64);
    out.push(Row {
        controller: label,
        uav: RowUav::All,
        status: s.status,
        energy_j: sum(&|u| u.energy_j),
        energy_rotor_shaft_j: sum(&|u| u.energy_rotor_shaft_j),
        energy_drive_loss_j: sum(&|u| u.energy_drive_loss_j),
        energy_avionics_j: sum(&|u| u.energy_avionics_j),
        energy_radio_tx_j: sum(&|u| u.energy_radio_tx_j),
        energy_radio_rx_j: sum(&|u| u.energy_radio_rx_j),
        mean_power_w: sum(&|u| u.mean_power_w),
        formation_error_ss_max_m: max(&|u| u.formation_error_ss_max_m),
        formation_error_ss_rms_m: s
            .formation
            .as_ref()
            .and_then(|f| f.formation_error_ss_rms_m),
        formation_error_max_m: max(&|u| Some(u.formation_error_max_m)),
        transmissions: transmissions as u64,
        messages_per_s: per_s(transmissions),
        triggers: Some(s.uavs.iter().map(|u| u.triggers.unwrap_or(0)).sum::<u64>()),
        min_inter_event_s: s
            .uavs
            .iter()
            .filter_map(|u| u.min_inter_event_s)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x)))),
        mean_inter_event_s: None,
    });
    out
}

const COLUMNS: [&str; 18] = [
    "controller",
    "uav",
    "status",
    "energy_j",
    "energy_rotor_shaft_j",
    "energy_drive_loss_j",
    "energy_avionics_j",
    "energy_radio_tx_j",
    "energy_radio_rx_j",
    "mean_power_w",
    "formation_error_ss_max_m",
    "formation_error_ss_rms_m",
    "formation_error_max_m",
    "transmissions",
    "messages_per_s",
    "triggers",
    "min_inter_event_s",
    "mean_inter_event_s",
];

fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn md_num(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.digits$}"))
}

pub fn compare(
    path: &Path,
    controllers: &[CompareController],
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<ExitCode> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let base = skein_io::parse_scenario(&text, path)?;
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-compare", base.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let scenarios: Vec<Scenario> = controllers.iter().map(|c| c.apply(&base)).collect();
    let mut table: Vec<Row> = Vec::new();
    let mut all_completed = true;
    for (c, scenario) in controllers.iter().zip(scenarios) {
        let label = c.name();
        let dir = out.join(label);
        let copy = format!("# skein compare ran this file with controller \"{label}\"\n{text}");
        let outputs = crate::ops::Outputs { quiet, mcap: false };
        let (summary, wall_s) = crate::ops::run_scenario(scenario, path, &copy, &dir, outputs)
            .with_context(|| format!("controller {label}"))?;
        all_completed &= summary.status == Outcome::Completed;
        if !quiet {
            eprintln!(
                "{label}: {} in {wall_s:.1} s ({})",
                summary.status,
                dir.display()
            );
        }
        table.extend(rows(label, &summary));
    }

    // The rows as JSON values, for compare.csv's cells and compare.json (numbers
    // as serde_json writes them, keys in its order).
    let values = serde_json::to_value(&table)?;
    let values = values.as_array().map_or(&[][..], Vec::as_slice);
    let mut csv = COLUMNS.join(",") + "\n";
    for r in values {
        let line: Vec<String> = COLUMNS.iter().map(|c| cell(&r[*c])).collect();
        let _ = writeln!(csv, "{}", line.join(","));
    }
    std::fs::write(out.join("compare.csv"), csv).context("cannot write compare.csv")?;

    let reference = table
        .iter()
        .find(|r| r.uav == RowUav::All)
        .map(|r| r.energy_j);
    let mut md = format!(
        "Scenario `{}` (seed {}), {} s, {} plant, vehicle {}.\n\n| controller | UAV | energy [J] | rotor shafts [J] | drive losses [J] | avionics [J] | radio tx / rx [J] | mean power [W] | energy vs {} | steady-state error max / rms [m] | messages / s | mean inter-event [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        base.name,
        base.seed,
        base.duration_s,
        base.sim.plant.name(),
        base.vehicle_preset.name(),
        controllers.first().map_or("", |c| c.name()),
    );
    for r in &table {
        let ratio = match (r.uav, reference) {
            (RowUav::All, Some(r0)) => format!("{:+.2} %", 100.0 * (r.energy_j / r0 - 1.0)),
            _ => String::new(),
        };
        let uav = match r.uav {
            RowUav::Uav(id) => id.to_string(),
            RowUav::All => "all".to_string(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} / {} | {} | {ratio} | {} / {} | {} | {} |",
            r.controller,
            uav,
            md_num(Some(r.energy_j), 0),
            md_num(Some(r.energy_rotor_shaft_j), 0),
            md_num(Some(r.energy_drive_loss_j), 0),
            md_num(Some(r.energy_avionics_j), 0),
            md_num(Some(r.energy_radio_tx_j), 2),
            md_num(Some(r.energy_radio_rx_j), 2),
            md_num(Some(r.mean_power_w), 1),
            md_num(r.formation_error_ss_max_m, 3),
            md_num(r.formation_error_ss_rms_m, 3),
            md_num(Some(r.messages_per_s), 1),
            md_num(r.mean_inter_event_s, 3),
        );
    }
    std::fs::write(out.join("compare.md"), &md).context("cannot write compare.md")?;
    let doc = json!({
        "scenario": base.name,
        "seed": base.seed,
        "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        "descriptions": controllers.iter().map(|c| c.description()).collect::<Vec<_>>(),
        "rows": values,
    });
    std::fs::write(
        out.join("compare.json"),
        serde_json::to_string_pretty(&doc)? + "\n",
    )
    .context("cannot write compare.json")?;
    if !quiet {
        skein_io::say!("{md}");
        skein_io::say!(
            "wrote {}/compare.csv, compare.md, compare.json and one directory per controller",
            out.display()
        );
    }
    Ok(if all_completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_csv_columns_are_the_row_fields() {
        let summary: Summary =
            serde_json::from_str(include_str!("../../tests/data/compare-summary.json")).unwrap();
        let rows = rows("self", &summary);
        assert_eq!(rows.len(), summary.uavs.len() + 1);
        let value = serde_json::to_value(&rows[0]).unwrap();
        let mut keys: Vec<&str> = value
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut columns = COLUMNS.to_vec();
        keys.sort_unstable();
        columns.sort_unstable();
        assert_eq!(keys, columns);
        assert_eq!(value["uav"], "1");
        assert_eq!(serde_json::to_value(&rows[2]).unwrap()["uav"], "all");
    }

    /// `self-model` against a file written for the rules on z: the model rule's
    /// own floor where the file leaves the floor out (as the parser and Python's
    /// `compare` resolve it), the file's where it sets one, and back; the dwell,
    /// the model rule's chosen ξ1 and the predictive rule's chosen lead too.
    #[test]
    fn each_rule_gets_its_own_floor_and_dwell_unless_the_file_sets_them() {
        use skein_formation::trigger::{
            DEFAULT_FLOOR, DEFAULT_MIN_DWELL_S, DEFAULT_MODEL_FLOOR, DEFAULT_MODEL_MIN_DWELL_S,
        };
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/pair-hover-self.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let held = skein_io::parse_scenario(&text, &path).unwrap();
        let floor = |s: &Scenario| s.controller.formation.trigger.floor;
        let dwell = |s: &Scenario| s.controller.formation.trigger.min_dwell_s;
        assert_eq!(
            (floor(&held), dwell(&held)),
            (DEFAULT_FLOOR, DEFAULT_MIN_DWELL_S)
        );
        let model = CompareController::SelfModel.apply(&held);
        assert_eq!(
            (floor(&model), dwell(&model)),
            (DEFAULT_MODEL_FLOOR, DEFAULT_MODEL_MIN_DWELL_S)
        );
        let back = CompareController::SelfPredictive.apply(&model);
        assert_eq!(
            (floor(&back), dwell(&back)),
            (DEFAULT_FLOOR, DEFAULT_MIN_DWELL_S)
        );
        let set = text.replace(
            "clip_ratio = 2.0",
            "clip_ratio = 2.0\ntrigger_floor = 0.02\nmin_dwell_s = 0.03",
        );
        let set = skein_io::parse_scenario(&set, &path).unwrap();
        let set_model = CompareController::SelfModel.apply(&set);
        assert_eq!((floor(&set_model), dwell(&set_model)), (0.02, 0.03));
        // ξ1: the file's (0.2) kept; left out, the model rule's chosen with the
        // design, and the paper's default again for the rules on z.
        let chosen = |s: &Scenario| s.controller.formation.choose.model_xi1;
        assert!(!chosen(&model));
        let open = skein_io::parse_scenario(&text.replace("xi1 = 0.2\n", ""), &path).unwrap();
        assert!(!chosen(&open));
        let open_model = CompareController::SelfModel.apply(&open);
        assert!(chosen(&open_model));
        assert!(!chosen(
            &CompareController::SelfPredictive.apply(&open_model)
        ));
        // The predictive rule's lead: chosen where the file leaves it out,
        // whichever rule the file flies; never for the other rules; the file's
        // kept.
        let lead = |s: &Scenario| s.controller.formation.choose.hold_lead;
        assert!(lead(&held) && !lead(&model));
        let model_file = skein_io::parse_scenario(
            &text.replace(
                "self_trigger_rule = \"predictive\"",
                "self_trigger_rule = \"model\"",
            ),
            &path,
        )
        .unwrap();
        assert!(!lead(&model_file));
        assert!(lead(&CompareController::SelfPredictive.apply(&model_file)));
        let given = skein_io::parse_scenario(
            &text.replace("clip_ratio = 2.0", "clip_ratio = 2.0\nhold_lead = 0.25"),
            &path,
        )
        .unwrap();
        let given_back =
            CompareController::SelfPredictive.apply(&CompareController::SelfModel.apply(&given));
        assert!(!lead(&given_back));
        assert_eq!(given_back.controller.formation.gains.hold_lead, 0.25);
    }
}
