//! The `skein` binary's studies end to end: the tolerance map, seed campaigns
//! (thread-count independence, shards merged) and controller comparisons.

mod common;

use common::{read_json, scenario, skein, temp_dir};

#[test]
fn sweep_writes_the_tolerance_map() {
    let dir = temp_dir("sweep");
    let out = skein()
        .args(["sweep"])
        .arg(scenario("pair-dos-50.toml"))
        .args(["--periods", "2", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("tolerance.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("period_s,estimator,simulated_max_duty,exact_max_duty_double_integrator")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    let get = |name: &str, col: usize| -> f64 {
        rows.iter().find(|r| r[1] == name).unwrap()[col]
            .parse()
            .unwrap()
    };
    // The paper's estimator fails near half duty, the predictive one tolerates far more.
    assert!(get("paper", 2) < 0.6 && get("paper", 3) < 0.6);
    assert!(get("predictive", 2) > 0.8 && get("predictive", 3) > 0.8);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn seed_campaigns_are_identical_whatever_the_thread_count() {
    let run = |threads: &str, tag: &str| {
        let dir = temp_dir(tag);
        let out = skein()
            .args(["sweep"])
            .arg(scenario("pair-forest.toml"))
            .args(["--seeds", "6", "--first-seed", "40", "--quiet", "--out"])
            .arg(&dir)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        let runs = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
        let aggregate = std::fs::read_to_string(dir.join("aggregate.json")).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        (stdout, runs, aggregate)
    };
    let (stdout, runs1, agg1) = run("1", "campaign1");
    let (_, runs2, agg2) = run("2", "campaign2");
    assert_eq!(runs1, runs2);
    assert_eq!(agg1, agg2);
    let lines: Vec<&str> = runs1.lines().collect();
    assert_eq!(lines.len(), 7);
    assert!(lines[0].starts_with("run,seed,status,success,"));
    assert!(lines[1].starts_with("0,40,completed,true,"), "{}", lines[1]);
    assert!(lines[6].starts_with("5,45,"));
    let agg: serde_json::Value = serde_json::from_str(&agg1).unwrap();
    assert_eq!(agg["runs"], 6);
    assert_eq!(agg["collisions"], 0);
    assert_eq!(agg["success_rate"], 1.0);
    let clearance = &agg["metrics"]["min_obstacle_clearance_m"];
    assert_eq!(clearance["count"], 6);
    assert!(clearance["worst"].as_f64().unwrap() <= clearance["mean"].as_f64().unwrap());
    assert!(stdout.contains("success 6/6"), "{stdout}");
}

#[test]
fn merged_shards_equal_the_unsharded_campaign() {
    let dir = temp_dir("shards");
    let sweep = |extra: &[&str], out: &str| {
        let o = skein()
            .args(["sweep"])
            .arg(scenario("pair-hover-light.toml"))
            .args([
                "--seeds",
                "5",
                "--vary",
                "eta1=1.5:2.5:2",
                "--quiet",
                "--out",
            ])
            .arg(dir.join(out))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    sweep(&[], "full");
    for k in 0..3 {
        sweep(&["--shard", &format!("{k}/3")], &format!("shard{k}"));
    }
    // Shards in any order.
    let merge = |shards: &[&str]| {
        skein()
            .args(["merge", "--out"])
            .arg(dir.join("merged"))
            .args(shards.iter().map(|s| dir.join(s)))
            .output()
            .unwrap()
    };
    let o = merge(&["shard2", "shard0", "shard1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "runs.csv",
        "aggregate.json",
        "aggregate.csv",
        "campaign.json",
    ] {
        let a = std::fs::read(dir.join("full").join(f)).unwrap();
        let b = std::fs::read(dir.join("merged").join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the merged shards and the full campaign"
        );
    }
    let runs = std::fs::read_to_string(dir.join("full/runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 11, "2 values × 5 seeds + header");
    assert!(runs.lines().next().unwrap().starts_with("run,seed,eta1,"));
    let agg = read_json(&dir.join("full/aggregate.json"));
    assert_eq!(agg["groups"].as_array().unwrap().len(), 2);
    assert_eq!(agg["groups"][1]["params"]["eta1"], 2.5);
    // A missing shard is an error, not a smaller result.
    let o = merge(&["shard0", "shard1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_tabulates_energy_and_messages_per_controller() {
    let dir = temp_dir("compare");
    let o = skein()
        .args(["compare"])
        .arg(scenario("pair-hover-light.toml"))
        .args([
            "--controllers",
            "self,continuous,leader-follower",
            "--quiet",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc = read_json(&dir.join("compare.json"));
    let rows = doc["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 9, "3 controllers × (2 UAVs + all)");
    for r in rows {
        let parts: f64 = [
            "energy_rotor_shaft_j",
            "energy_drive_loss_j",
            "energy_avionics_j",
            "energy_radio_tx_j",
            "energy_radio_rx_j",
        ]
        .iter()
        .map(|k| r[*k].as_f64().unwrap())
        .sum();
        let total = r["energy_j"].as_f64().unwrap();
        assert!((parts - total).abs() < 1e-6 * total, "{r}");
        assert!(total > 1000.0);
    }
    let all = |c: &str| {
        rows.iter()
            .find(|r| r["controller"] == c && r["uav"] == "all")
            .unwrap()
    };
    // Continuous communication sends at the control rate; the self-trigger far less.
    let msgs = |c: &str| all(c)["messages_per_s"].as_f64().unwrap();
    assert!(
        msgs("continuous") > 10.0 * msgs("self"),
        "{} vs {}",
        msgs("continuous"),
        msgs("self")
    );
    assert!(msgs("leader-follower") > 0.0);
    for c in ["self", "continuous", "leader-follower"] {
        assert!(dir.join(c).join("trajectory.csv").exists());
        assert_eq!(all(c)["status"], "completed");
    }
    let md = std::fs::read_to_string(dir.join("compare.md")).unwrap();
    assert!(md.contains("| leader-follower | all |"));
    let csv = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
    assert!(csv.starts_with("controller,uav,status,energy_j,"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `skein sweep pair-forest --seeds 12 --quiet --out DIR [extra…]`.
fn forest_campaign(dir: &std::path::Path, extra: &[&str]) -> std::process::Child {
    skein()
        .args(["sweep"])
        .arg(scenario("pair-forest.toml"))
        .args(["--seeds", "12", "--quiet", "--out"])
        .arg(dir)
        .args(extra)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// The campaign in `b` has the same files, byte for byte, as the one in `a`.
fn assert_same_campaign(a: &std::path::Path, b: &std::path::Path, what: &str) {
    for f in [
        "runs.csv",
        "aggregate.csv",
        "aggregate.json",
        "campaign.json",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} ({what})"
        );
    }
}

#[test]
fn a_killed_campaign_resumes_with_the_runs_it_has_and_the_same_bytes() {
    let full = temp_dir("resume-full");
    assert!(forest_campaign(&full, &[]).wait().unwrap().success());
    // A campaign killed (SIGKILL) once its journal holds a few runs.
    let killed = temp_dir("resume-killed");
    let mut child = forest_campaign(&killed, &[]);
    let journal = killed.join("runs.journal.csv");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while std::fs::read_to_string(&journal).map_or(0, |t| t.lines().count()) < 4 {
        assert!(std::time::Instant::now() < deadline, "no runs journaled");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("runs.csv").exists());
    let kept = std::fs::read_to_string(&journal).unwrap().lines().count() - 1;
    // Resumed: only the missing runs are run, and the files are the full campaign's.
    let out = forest_campaign(&killed, &["--resume"])
        .wait_with_output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same_campaign(&full, &killed, &format!("after {kept} runs kept"));
    assert!(
        !journal.exists(),
        "the journal goes once runs.csv is written"
    );
    // Resuming a finished campaign runs nothing and changes nothing.
    assert!(forest_campaign(&killed, &["--resume"])
        .wait()
        .unwrap()
        .success());
    assert_eq!(
        std::fs::read(full.join("runs.csv")).unwrap(),
        std::fs::read(killed.join("runs.csv")).unwrap()
    );
    std::fs::remove_dir_all(&full).unwrap();
    std::fs::remove_dir_all(&killed).unwrap();
}

#[test]
fn a_cut_last_journal_line_is_run_again_and_another_campaign_is_refused() {
    let full = temp_dir("resume-cut-full");
    assert!(forest_campaign(&full, &[]).wait().unwrap().success());
    let cut = temp_dir("resume-cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::copy(full.join("campaign.json"), cut.join("campaign.json")).unwrap();
    // Five whole runs and half of the sixth, as a kill inside a write leaves it.
    let runs = std::fs::read_to_string(full.join("runs.csv")).unwrap();
    let lines: Vec<&str> = runs.lines().collect();
    let mut journal = lines[..6].join("\n") + "\n";
    journal.push_str(&lines[6][..lines[6].len() / 2]);
    std::fs::write(cut.join("runs.journal.csv"), journal).unwrap();
    let out = forest_campaign(&cut, &["--resume"])
        .wait_with_output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same_campaign(&full, &cut, "a cut last line");
    // A different campaign in the same directory is refused, naming the file.
    let other = skein()
        .args(["sweep"])
        .arg(scenario("pair-forest.toml"))
        .args(["--seeds", "5", "--quiet", "--resume", "--out"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(
        err.contains("campaign.json") && err.contains("another campaign"),
        "{err}"
    );
    std::fs::remove_dir_all(&full).unwrap();
    std::fs::remove_dir_all(&cut).unwrap();
}
