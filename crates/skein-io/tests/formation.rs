//! The formation controller end to end: scenario files in, the acceptance
//! numbers out.

mod common;
use common::{load, run, scenarios_dir};
use skein_sim::Outcome;

use skein_formation::{SelfTriggerRule, TriggerMode};
use skein_io::parse_scenario;
use skein_sim::record::MemoryRecorder;
use skein_sim::{Simulation, Summary};
use std::path::Path;

fn ss_max(s: &Summary) -> f64 {
    s.formation
        .as_ref()
        .unwrap()
        .formation_error_ss_max_m
        .unwrap()
}

fn ss_rms(s: &Summary) -> f64 {
    s.formation
        .as_ref()
        .unwrap()
        .formation_error_ss_rms_m
        .unwrap()
}

#[test]
fn hover_pair_meets_the_paper_and_saves_messages() {
    let base = load("pair-hover-self.toml");
    // Seeds 1-10 of each schedule; the file's own seed (3) is among them.
    let over_seeds = |mode: TriggerMode| -> Vec<Summary> {
        (1..=10)
            .map(|seed| {
                let mut s = base.clone();
                s.seed = seed;
                s.controller.formation.trigger.mode = mode;
                run(s)
            })
            .collect()
    };
    assert!((1..=10).contains(&base.seed), "seed {}", base.seed);
    let own_seed = |runs: &[Summary]| runs[(base.seed - 1) as usize].clone();
    let self_runs = over_seeds(base.controller.formation.trigger.mode);
    let periodic_runs = over_seeds(TriggerMode::Periodic { rate_hz: 100.0 });
    let (predictive, periodic) = (own_seed(&self_runs), own_seed(&periodic_runs));
    assert_eq!(predictive.status, Outcome::Completed);
    assert!(
        ss_max(&predictive) < 0.03,
        "hover error {}",
        ss_max(&predictive)
    );
    let (fp, fq) = (
        predictive.formation.as_ref().unwrap(),
        periodic.formation.as_ref().unwrap(),
    );
    assert!(
        fp.transmissions_total as f64 <= 0.10 * fq.transmissions_total as f64,
        "{} messages against {} at 100 Hz",
        fp.transmissions_total,
        fq.transmissions_total
    );
    // At the periodic schedule's error, over seeds: one seed's maximum is one
    // realisation of a chaotic take-off (seed 3 with PX4's default mixer:
    // 0.0172 against 0.0136 m), the mean over seeds 1-10 is 1.07× periodic
    // (docs/control.md).
    let mean = |runs: &[Summary]| runs.iter().map(ss_max).sum::<f64>() / runs.len() as f64;
    let (mean_self, mean_periodic) = (mean(&self_runs), mean(&periodic_runs));
    assert!(
        mean_self <= 1.15 * mean_periodic,
        "{mean_self} vs {mean_periodic}"
    );
    for u in &predictive.uavs {
        assert!(
            u.min_inter_event_s.unwrap() >= 0.01 - 1e-9,
            "UAV {}: {:?}",
            u.id,
            u.min_inter_event_s
        );
    }
}

/// Light turbulence with the file's 6 rad/s disturbance observer: 0.023 m
/// steady-state max, 0.0098 m rms on its seed (docs/control.md; 0.034 and
/// 0.015 m at the calm files' 4 rad/s); the bounds within 3× of those.
#[test]
fn hover_pair_in_light_turbulence_holds_the_claim() {
    let s = run(load("pair-hover-light.toml"));
    assert_eq!(s.status, Outcome::Completed);
    assert!(ss_max(&s) <= 0.05, "max {}", ss_max(&s));
    assert!(ss_rms(&s) <= 0.025, "rms {}", ss_rms(&s));
}

#[test]
fn tracking_pair_stays_within_5_cm() {
    let s = run(load("pair-track-self.toml"));
    assert_eq!(s.status, Outcome::Completed);
    assert!(ss_max(&s) < 0.05, "tracking error {}", ss_max(&s));
}

#[test]
fn larger_formations_converge() {
    for file in ["ring5-hover-self.toml", "random20-hover-self.toml"] {
        let s = run(load(file));
        assert_eq!(s.status, Outcome::Completed, "{file}");
        assert!(ss_max(&s) < 0.05, "{file}: {}", ss_max(&s));
        assert!(
            s.formation.as_ref().unwrap().transmissions_per_uav_per_s < 25.0,
            "{file}"
        );
    }
}

#[test]
fn self_triggering_respects_h1_on_the_analysis_model() {
    // Double integrator, no noise, no disturbance, no latency: between the
    // self-triggered instants the event condition h1 never holds once the
    // saturated take-off transient is over.
    let mut s = load("pair-hover-self.toml");
    s.sim.plant = skein_sim::PlantKind::DoubleIntegrator;
    s.network.latency_s = 0.0;
    s.disturbance = Default::default();
    let summary = run(s);
    for u in &summary.uavs {
        assert_eq!(u.h1_violations_ss, Some(0), "UAV {}", u.id);
        assert!(u.triggers.unwrap() > 10);
    }
}

#[test]
fn every_trigger_rule_runs_and_the_paper_rule_is_honestly_measured() {
    let base = load("pair-hover-self.toml");
    for mode in [
        TriggerMode::Continuous,
        TriggerMode::Event { use_h2: false },
        TriggerMode::Event { use_h2: true },
        TriggerMode::SelfTriggered(SelfTriggerRule::Paper),
    ] {
        let mut s = base.clone();
        s.duration_s = 50.0;
        s.sim.settle_s = 30.0;
        s.controller.formation.trigger.mode = mode;
        let summary = run(s);
        assert_eq!(summary.status, Outcome::Completed, "{}", mode.name());
        assert!(
            ss_max(&summary) < 0.05,
            "{}: {}",
            mode.name(),
            ss_max(&summary)
        );
        let f = summary.formation.unwrap();
        match mode {
            // The event rule needs its neighbours' data every step: it costs a message
            // per UAV per control step, whatever its trigger count.
            TriggerMode::Event { .. } => {
                assert!((f.transmissions_per_uav_per_s - 1000.0).abs() < 1.0)
            }
            TriggerMode::Continuous => {
                assert!((f.transmissions_per_uav_per_s - 1000.0).abs() < 1.0)
            }
            // The paper's bound collapses to the dwell time: about 100 Hz.
            _ => assert!(
                f.transmissions_per_uav_per_s > 50.0,
                "{}",
                f.transmissions_per_uav_per_s
            ),
        }
    }
}

#[test]
fn transmissions_are_logged_as_events() {
    let mut s = load("pair-hover-self.toml");
    s.duration_s = 5.0;
    s.sim.settle_s = 1.0;
    s.network.loss = 0.2;
    let mut sim = Simulation::new(s).unwrap();
    let mut rec = MemoryRecorder::default();
    let Ok(summary) = sim.run(&mut rec, |_| true);
    let total = summary.formation.as_ref().unwrap().transmissions_total as usize;
    assert_eq!(rec.events.len(), total);
    assert!(rec
        .events
        .iter()
        .all(|e| e.kind == skein_sim::MessageKind::Trigger));
    let lost = rec.events.iter().filter(|e| !e.lost.is_empty()).count();
    assert!(
        lost > total / 10 && lost < total / 3,
        "{lost} of {total} lost"
    );
    assert!(rec
        .events
        .iter()
        .all(|e| e.receivers.len() + e.lost.len() == 1));
}

#[test]
fn graphs_the_leader_cannot_span_are_refused_naming_the_uavs() {
    let text = std::fs::read_to_string(scenarios_dir().join("ring5-hover-self.toml"))
        .unwrap()
        .replace(
            "topology = \"ring\"",
            "links = [[1, 2], [2, 3], [4, 5], [5, 4]]",
        );
    let err = parse_scenario(&text, Path::new("broken.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("broken.toml") && err.contains("network.links") && err.contains("4, 5"),
        "{err}"
    );
}

#[test]
fn a_low_gain_is_refused_unless_allowed() {
    let text = std::fs::read_to_string(scenarios_dir().join("pair-hover-self.toml")).unwrap();
    let low = text.replace("eta1 = 2.0", "eta1 = 1.0");
    let err = parse_scenario(&low, Path::new("low.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("controller.eta1") && err.contains("1.309"),
        "{err}"
    );
    let allowed = low.replace(
        "leader_feedforward = true",
        "leader_feedforward = true\nallow_low_gain = true",
    );
    let s = parse_scenario(&allowed, Path::new("low.toml")).unwrap();
    let sim = Simulation::new(s).unwrap();
    assert!(sim
        .summary()
        .warnings
        .iter()
        .any(|w| w.contains("below the sufficient condition")));
}

/// `n` UAVs hovering at 10 m on a grid `per_row` wide, 3 m apart, each at its
/// slot; UAV 1 hears the leader.
fn grid_of_uavs(n: usize, per_row: usize) -> String {
    (0..n)
        .map(|k| {
            let (x, y) = ((k % per_row) as f64 * 3.0, (k / per_row) as f64 * 3.0);
            format!(
                "[[uav]]\nid = {}\nstart_m = [{x}, {y}, 10.0]\noffset_m = [{x}, {y}, 0.0]\nleader_gain = {}\n",
                k + 1,
                if k == 0 { 1.0 } else { 0.0 }
            )
        })
        .collect()
}

#[test]
fn parallel_and_batched_stepping_give_the_same_run_as_sequential_single() {
    let text = String::from(
        "schema = 1\nname = \"par\"\nduration_s = 1.0\nseed = 9\n[leader]\nkind = \"hover\"\nposition_m = [0.0, 0.0, 10.0]\n[controller]\nkind = \"formation\"\nallow_low_gain = true\nallow_fast_design = true\n[network]\ntopology = \"random\"\nlatency_ms = 2.0\nloss = 0.1\n[disturbance]\nposition_noise_m = 0.01\nturbulence = \"light\"\n[attack]\nkind = \"windows\"\nwindows_s = [[0.4, 0.6]]\n",
    );
    let text = text + &grid_of_uavs(300, 20);
    let scenario = parse_scenario(&text, Path::new("par.toml")).unwrap();
    // Built once each (the design of 300 UAVs is most of a debug build's time).
    let run_with = |built: &Simulation, threshold: usize, single_plant: bool| {
        let mut sim = built.clone().with_parallel_threshold(threshold);
        sim.set_single_plant(single_plant);
        let mut rec = MemoryRecorder::default();
        let Ok(summary) = sim.run(&mut rec, |_| true);
        (summary, rec.rows, rec.events)
    };
    let built = Simulation::new(scenario.clone()).unwrap();
    let (s_par, rows_par, ev_par) = run_with(&built, 1, false);
    let (s_seq, rows_seq, ev_seq) = run_with(&built, usize::MAX, false);
    assert_eq!(s_par, s_seq);
    assert_eq!(rows_par, rows_seq);
    assert_eq!(ev_par, ev_seq);
    // The batched plant against the single one, sequentially: the same run.
    let (s_one, rows_one, ev_one) = run_with(&built, usize::MAX, true);
    assert_eq!(s_one, s_seq);
    assert_eq!(rows_one, rows_seq);
    assert_eq!(ev_one, ev_seq);
    assert!(!rows_par.is_empty() && !ev_par.is_empty());
    // The attack was detected (each UAV's own side judges it, in parallel on the
    // first path).
    let detections: u64 = s_par.uavs.iter().filter_map(|u| u.detections).sum();
    assert!(detections > 0, "no UAV detected the attack");
    // A run the divergence judge ends: the same UAV and instant either way.
    let mut tight = scenario.clone();
    tight.duration_s = 0.3;
    tight.sim.divergence_error_m = Some(0.001);
    let tight = Simulation::new(tight).unwrap();
    let (d_par, ..) = run_with(&tight, 1, false);
    let (d_seq, ..) = run_with(&tight, usize::MAX, false);
    assert_eq!(
        d_par.status,
        skein_sim::Outcome::Diverged,
        "{:?}",
        d_par.status_detail
    );
    assert_eq!(d_par, d_seq);
}

/// A lead set with a trigger that does not use it is flown without one and
/// says so; the predictive self-trigger takes it without a word.
#[test]
fn a_lead_the_trigger_cannot_use_is_reported() {
    let text = std::fs::read_to_string(scenarios_dir().join("pair-hover-self.toml"))
        .unwrap()
        .replace("eta1 = 2.0", "eta1 = 2.0\nhold_lead = 0.125");
    let warned = |text: &str| {
        let s = parse_scenario(text, Path::new("lead.toml")).unwrap();
        Simulation::new(s)
            .unwrap()
            .warnings()
            .iter()
            .any(|w| w.contains("controller.hold_lead = 0.125 has no effect"))
    };
    assert!(!warned(&text));
    let periodic = text.replace("trigger = \"self\"", "trigger = \"periodic\"");
    assert!(warned(&periodic));
}

/// The model rule flown beyond what its defaults hold warns, naming the field:
/// a 0.1 s dwell on the commanded ring of five (22.7 rad/s fastest mode: 2.3
/// rad, where it lost its formation) and ξ1 = 0.4 on the M300's ring of ten
/// (the chooser's design at the damping floor, 0.100); left out, neither warns.
#[test]
fn the_model_rule_beyond_its_measured_bounds_warns_naming_the_field() {
    let warnings = |file: &str, edits: &[(&str, &str)]| -> Vec<String> {
        let path = scenarios_dir().join(file);
        let mut text = std::fs::read_to_string(&path).unwrap();
        text = text.replace(
            "self_trigger_rule = \"predictive\"",
            "self_trigger_rule = \"model\"",
        );
        for (from, to) in edits {
            assert!(text.contains(from), "{file}: {from}");
            text = text.replace(from, to);
        }
        let s = parse_scenario(&text, &path).unwrap();
        Simulation::new(s).unwrap().warnings().to_vec()
    };
    let about = |w: &[String], key: &str| w.iter().any(|w| w.contains(key));
    let ring5 = warnings(
        "ring5-hover-self.toml",
        &[("xi1 = 0.2", "xi1 = 0.2\nmin_dwell_s = 0.1")],
    );
    assert!(
        about(&ring5, "controller.min_dwell_s = 0.1 spans 2.27 rad"),
        "{ring5:?}"
    );
    let ring5 = warnings("ring5-hover-self.toml", &[]);
    assert!(!about(&ring5, "controller.min_dwell_s"), "{ring5:?}");
    let m300 = [
        ("preset = \"iris\"", "preset = \"m300\""),
        ("xi1 = 0.2", "xi1 = 0.4"),
    ];
    let ring10 = warnings("ring10-hover-self.toml", &m300);
    assert!(
        about(&ring10, "controller.xi1 = 0.4 with the model rule"),
        "{ring10:?}"
    );
    let ring10 = warnings("ring10-hover-self.toml", &[m300[0], ("xi1 = 0.2\n", "")]);
    assert!(!about(&ring10, "controller.xi1"), "{ring10:?}");
}

/// Issue 30's saving with the model-based rule, on the shipped files' own seeds,
/// against periodic 100 Hz: the hover, the tracking pair (whose 60 s include the
/// take-off) and the ring of five each at most 5 messages per UAV per second (5 %
/// of periodic; measured 4.3, 4.6 and 3.9), each at no more than 1.1× the
/// periodic law's steady-state error (measured 0.89×, 0.78× and 0.96×;
/// docs/control.md). The rule's floor and dwell default to its own when the file
/// gives none, and its ξ1 is chosen with the design.
#[test]
fn the_model_rule_saves_95_percent_of_the_messages_at_the_periodic_error() {
    for (file, most_per_s) in [
        ("pair-hover-model.toml", 5.0),
        ("pair-track-model.toml", 5.0),
        ("ring5-hover-model.toml", 5.0),
    ] {
        let base = load(file);
        assert_eq!(
            base.controller.formation.trigger.mode,
            TriggerMode::SelfTriggered(SelfTriggerRule::Model)
        );
        let trigger = &base.controller.formation.trigger;
        assert_eq!(
            (trigger.floor, trigger.min_dwell_s),
            (
                skein_formation::trigger::DEFAULT_MODEL_FLOOR,
                skein_formation::trigger::DEFAULT_MODEL_MIN_DWELL_S
            )
        );
        assert!(
            base.controller.formation.choose.model_xi1,
            "{file}: ξ1 chosen"
        );
        let model = run(base.clone());
        assert_eq!(model.status, Outcome::Completed, "{file}");
        let mut periodic = base.clone();
        periodic.controller.formation.trigger.mode = TriggerMode::Periodic { rate_hz: 100.0 };
        let periodic = run(periodic);
        let f = model.formation.as_ref().unwrap();
        let rate = f.transmissions_total as f64 / (model.uavs.len() as f64 * base.duration_s);
        assert!(
            rate <= most_per_s,
            "{file}: {rate} messages per UAV per second"
        );
        assert!(
            rate >= 1.0,
            "{file}: {rate}: the heartbeat alone is 1 per second"
        );
        let (m, p) = (ss_max(&model), ss_max(&periodic));
        assert!(m <= 1.10 * p, "{file}: {m} against periodic {p}");
    }
}

/// Flies to its slot; the UAVs in `fail_ids` report a fault from `fail_after_s`
/// on (a law hosted in another language whose code raised).
#[derive(Debug, Clone)]
struct Faulty {
    id: u32,
    fails: bool,
    fail_after_s: f64,
    t_s: f64,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultyParams {
    fail_ids: Vec<u32>,
    fail_after_s: f64,
}

impl skein_law::Law for Faulty {
    type Message = ();

    fn step(
        &mut self,
        obs: &skein_law::Observation<'_>,
        _avoid: &mut skein_law::Avoid<'_, '_>,
    ) -> skein_law::Step<()> {
        self.t_s = obs.t_s;
        let e = obs.position_estimate_m - obs.slot.position_m;
        skein_law::Step::command(-2.0 * e - 2.0 * obs.velocity_estimate_mps)
    }

    fn fault(&self) -> Option<String> {
        (self.fails && self.t_s >= self.fail_after_s).then(|| format!("UAV {} gave up", self.id))
    }
}

impl skein_sim::laws::RegisteredLaw for Faulty {
    type Params = FaultyParams;

    fn new(
        p: &FaultyParams,
        _cx: &skein_sim::laws::LawContext<'_>,
        setup: &skein_sim::laws::LawSetup<'_>,
    ) -> Result<Self, String> {
        Ok(Self {
            id: setup.id(),
            fails: p.fail_ids.contains(&setup.id()),
            fail_after_s: p.fail_after_s,
            t_s: 0.0,
        })
    }
}

/// The judges of a large formation's control step (stepped in parallel, its
/// metric samples, law faults and divergence taken in the step's own pass
/// when no trajectory row is kept) end a run as the sequential engine does:
/// the first failed law by UAV order, at the same instant, with the same
/// summary, with a recorder that keeps rows and one that keeps nothing.
#[test]
fn a_large_formation_s_judges_in_its_control_pass_match_the_sequential_ones() {
    let mut registry = skein_sim::laws::Registry::builtin();
    registry.register::<Faulty>("faulty");
    skein_sim::laws::install(registry);
    let text = String::from(
        "schema = 1\nname = \"judged\"\nduration_s = 0.5\nseed = 4\n[leader]\nkind = \"hover\"\nposition_m = [0.0, 0.0, 10.0]\n[controller]\nkind = \"faulty\"\n[controller.params]\nfail_ids = [33, 17]\nfail_after_s = 0.2\n[network]\ntopology = \"random\"\nlatency_ms = 2.0\n[disturbance]\nposition_noise_m = 0.01\n",
    );
    let text = text + &grid_of_uavs(40, 8);
    let scenario = parse_scenario(&text, Path::new("judged.toml")).unwrap();
    let run_with = |scenario: &skein_sim::Scenario, threshold: usize, rows: bool| {
        let mut sim = Simulation::new(scenario.clone())
            .unwrap()
            .with_parallel_threshold(threshold);
        if rows {
            let mut rec = MemoryRecorder::default();
            let Ok(summary) = sim.run(&mut rec, |_| true);
            summary
        } else {
            let Ok(summary) = sim.run(&mut skein_sim::record::NullRecorder, |_| true);
            summary
        }
    };
    let sequential = run_with(&scenario, usize::MAX, false);
    assert_eq!(sequential.status, Outcome::LawFailed);
    let detail = sequential.status_detail.clone().unwrap_or_default();
    assert!(
        detail.starts_with("UAV 17's law failed at t = 0.2"),
        "{detail}"
    );
    for rows in [false, true] {
        assert_eq!(
            run_with(&scenario, 1, rows),
            sequential,
            "rows kept: {rows}"
        );
    }
    // No fault: the metrics sampled in the pass are the separate pass's, to
    // the bit, and a divergence ends the run at the same UAV and instant.
    let mut healthy = scenario.clone();
    healthy.controller.params = toml::from_str("fail_ids = []\nfail_after_s = 0.0").unwrap();
    let sequential = run_with(&healthy, usize::MAX, false);
    assert_eq!(sequential.status, Outcome::Completed);
    assert_eq!(run_with(&healthy, 1, false), sequential);
    let mut tight = healthy;
    tight.sim.divergence_error_m = Some(0.004);
    let sequential = run_with(&tight, usize::MAX, false);
    assert_eq!(
        sequential.status,
        Outcome::Diverged,
        "{:?}",
        sequential.status_detail
    );
    assert_eq!(run_with(&tight, 1, false), sequential);
}
