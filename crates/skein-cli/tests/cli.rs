//! The `skein` binary end to end: outputs, determinism, partial outputs, errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod common;

use common::{read_json, run_to, scenario, skein, temp_dir};

/// Starts `skein run` on a 20 000 s version of the example and returns once its
/// trajectory has grown past `min_bytes`.
fn start_long_run(
    dir: &Path,
    log_rate_hz: u32,
    min_bytes: u64,
    stdout: Stdio,
) -> (std::process::Child, PathBuf) {
    let long = dir.join("long.toml");
    let text = std::fs::read_to_string(scenario("single-waypoints.toml"))
        .unwrap()
        .replace("duration_s = 30.0", "duration_s = 20000.0")
        .replace("log_rate_hz = 50", &format!("log_rate_hz = {log_rate_hz}"));
    std::fs::write(&long, text).unwrap();
    let out = dir.join("out");
    let child = skein()
        .arg("run")
        .arg(&long)
        .arg("--out")
        .arg(&out)
        .stdout(stdout)
        .spawn()
        .unwrap();
    let csv = out.join("trajectory.csv");
    for _ in 0..400 {
        std::thread::sleep(std::time::Duration::from_millis(25));
        if std::fs::metadata(&csv)
            .map(|m| m.len() > min_bytes)
            .unwrap_or(false)
        {
            break;
        }
    }
    (child, out)
}

#[test]
fn run_writes_trajectory_and_summary() {
    let dir = temp_dir("run");
    let out = run_to(&dir, &scenario("single-waypoints.toml"), &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        stdout.contains("completed") && stdout.contains("UAV 1"),
        "{stdout}"
    );
    let summary = read_json(&dir.join("summary.json"));
    for key in ["schema", "scenario", "seed", "status", "duration_s", "uavs"] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(summary["status"], "completed");
    let uav = &summary["uavs"][0];
    for key in [
        "id",
        "formation_error_ss_max_m",
        "formation_error_ss_rms_m",
        "convergence_time_s",
        "roll_pitch_settle_s",
        "yaw_settle_s",
    ] {
        assert!(uav.get(key).is_some(), "uav summary lacks {key}");
    }
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    // 30 s at 50 Hz plus the t = 0 and t = 30 s rows.
    assert_eq!(lines.len(), 1 + 1501);
    assert!(lines[0].starts_with("t_s,uav,x_m,y_m,z_m"));
    assert!(dir.join("scenario.toml").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn same_seed_gives_byte_identical_outputs() {
    let (a, b, c) = (temp_dir("det-a"), temp_dir("det-b"), temp_dir("det-c"));
    let file = scenario("single-waypoints-light.toml");
    assert!(run_to(&a, &file, &["--quiet"]).status.success());
    assert!(run_to(&b, &file, &["--quiet"]).status.success());
    assert!(run_to(&c, &file, &["--quiet", "--seed", "8"])
        .status
        .success());
    for name in ["trajectory.csv", "summary.json"] {
        let x = std::fs::read(a.join(name)).unwrap();
        let y = std::fs::read(b.join(name)).unwrap();
        assert!(x == y, "{name} differs between identical runs");
        let z = std::fs::read(c.join(name)).unwrap();
        assert!(x != z, "{name} does not depend on the seed");
    }
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn a_killed_run_leaves_a_valid_partial_trajectory() {
    // `kill PID` (SIGTERM) mid-run: the run stops at a row boundary, keeps every row
    // written so far and still writes its summary.
    let dir = temp_dir("kill");
    let (mut child, out) = start_long_run(&dir, 1000, 300_000, Stdio::null());
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    child.wait().unwrap();
    let csv = out.join("trajectory.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.ends_with('\n'), "partial file ends mid-row");
    let mut lines = text.lines();
    let columns = lines.next().unwrap().split(',').count();
    let mut rows = 0;
    for line in lines {
        assert_eq!(line.split(',').count(), columns, "{line}");
        for field in line.split(',') {
            assert!(field.parse::<f64>().is_ok(), "{field}");
        }
        rows += 1;
    }
    // At least the 300 kB that were on disk when the signal was sent (rows ≤ 800 B).
    assert!(rows > 375, "only {rows} rows");
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["status"], "interrupted");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ctrl_c_ends_the_run_with_a_summary() {
    let dir = temp_dir("sigint");
    let (mut child, out) = start_long_run(&dir, 50, 200_000, Stdio::piped());
    let csv = out.join("trajectory.csv");
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let result = child.wait().unwrap();
    assert_eq!(result.code(), Some(1));
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["status"], "interrupted");
    let simulated = summary["simulated_s"].as_f64().unwrap();
    let csv = std::fs::read_to_string(&csv).unwrap();
    assert!(csv.ends_with('\n'));
    // The summary's time is where the trajectory ends (within one 50 Hz log
    // interval), and the run had passed the 200 kB (≥ 250 rows of ≤ 800 B, 5 s at
    // 50 Hz) that were on disk when the signal was sent.
    let last_t: f64 = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (simulated - last_t).abs() <= 0.02 + 1e-9,
        "{simulated} against {last_t}"
    );
    assert!(simulated >= 5.0, "{simulated}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// An attitude loop far faster than the motors can follow does not settle its
/// step: refused naming the field, before anything is written. (It went unstable
/// in flight and ended `attitude_limit`; with the rate shaping it would limit-cycle
/// and complete 0.96 m off its slot.)
#[test]
fn an_unstable_attitude_design_is_refused_naming_the_field() {
    let dir = temp_dir("unstable");
    let file = dir.join("unstable.toml");
    let text = std::fs::read_to_string(scenario("hover-yaw.toml"))
        .unwrap()
        .replace(
            "preset = \"iris\"",
            "preset = \"iris\"\nattitude_natural_freq_radps = 300.0\nattitude_damping_ratio = 0.05",
        )
        .replace("start_m = [0.0, 0.0, 0.0]", "start_m = [0.0, 0.0, 10.0]");
    std::fs::write(&file, text).unwrap();
    let out = run_to(&dir.join("out"), &file, &[]);
    assert_ne!(out.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("vehicle.attitude_natural_freq_radps")
            && stderr.contains("does not settle"),
        "{stderr}"
    );
    assert!(!dir.join("out/summary.json").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The plain potential field stops in front of the trap's wall for good: the run
/// completes, short of its goal, and exits 1 (it said 0 before issue 31).
#[test]
fn a_run_that_ends_short_of_its_goal_exits_1() {
    let dir = temp_dir("short-of-goal");
    let file = dir.join("trap.toml");
    let text = std::fs::read_to_string(scenario("pair-trap.toml")).unwrap();
    std::fs::write(&file, text.replace("escape = true", "escape = false")).unwrap();
    let out = run_to(&dir.join("out"), &file, &["--quiet"]);
    assert_eq!(out.status.code(), Some(1));
    let summary = read_json(&dir.join("out/summary.json"));
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["avoidance"]["reached_goal"], false);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A formation whose loop cannot hold (a 0.2 s dwell between triggers) drifts
/// away from its slots: before, such a run said `completed` at thousands of metres
/// (issue 31). It ends `diverged` at the bound, says why, exits 1 and keeps what it
/// wrote; a bound the file sets is used instead.
#[test]
fn a_formation_that_leaves_its_slots_ends_diverged_naming_the_bound() {
    let dir = temp_dir("diverging");
    let file = dir.join("diverging.toml");
    let text = std::fs::read_to_string(scenario("pair-hover-self.toml"))
        .unwrap()
        .replace("xi1 = 0.2", "xi1 = 0.2\nmin_dwell_s = 0.2");
    std::fs::write(&file, &text).unwrap();
    let out = run_to(&dir.join("out"), &file, &[]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = read_json(&dir.join("out/summary.json"));
    assert_eq!(summary["status"], "diverged");
    let detail = summary["status_detail"].as_str().unwrap();
    assert!(detail.contains("from its slot"), "{detail}");
    // 3 × the initial 10.55 m of the pair's take-off.
    assert!(detail.contains("the divergence bound 31.65 m"), "{detail}");
    assert!(detail.contains("sim.divergence_error_m"), "{detail}");
    assert!(summary["simulated_s"].as_f64().unwrap() < 10.0);
    let csv = std::fs::read_to_string(dir.join("out/trajectory.csv")).unwrap();
    assert!(csv.lines().count() > 10 && csv.ends_with('\n'));
    // The file's own bound.
    let text = text.replace(
        "settle_s = 40.0",
        "settle_s = 40.0\ndivergence_error_m = 60.0",
    );
    std::fs::write(&file, &text).unwrap();
    let out = run_to(&dir.join("out2"), &file, &[]);
    assert_eq!(out.status.code(), Some(1));
    let summary = read_json(&dir.join("out2/summary.json"));
    let detail = summary["status_detail"].as_str().unwrap();
    assert!(
        detail.contains("past the bound sim.divergence_error_m = 60 m"),
        "{detail}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_files_get_errors_naming_file_and_field() {
    let dir = temp_dir("bad");
    let cases = [
        (
            "mass_scale = 1.1",
            "mass_scale = -1.0",
            "disturbance.mass_scale",
        ),
        (
            "speed_mps = 2.0",
            "speed_mps = \"fast\"",
            "leader.speed_mps",
        ),
        ("seed = 7", "seed = 7\nunknown_key = 1", "unknown_key"),
        (
            "position_noise_m = 0.01",
            "position_noise_m = nan",
            "disturbance.position_noise_m",
        ),
        (
            "log_rate_hz = 50",
            "log_rate_hz = 50\ndivergence_error_m = -3.0",
            "sim.divergence_error_m",
        ),
        // Beyond the vehicle (issue 31): a wind the iris cannot hold.
        (
            "wind_mps = [2.0, 0.0, 0.0]",
            "wind_mps = [45.0, 0.0, 0.0]",
            "disturbance.wind_mps",
        ),
    ];
    for (i, (from, to, field)) in cases.iter().enumerate() {
        let file = dir.join(format!("bad{i}.toml"));
        let text = std::fs::read_to_string(scenario("single-waypoints.toml"))
            .unwrap()
            .replace(from, to);
        std::fs::write(&file, text).unwrap();
        let out = skein().arg("validate").arg(&file).output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(
            err.contains(&format!("bad{i}.toml")) && err.contains(field),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = skein()
        .arg("validate")
        .arg(dir.join("missing.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let ok = skein()
        .arg("validate")
        .arg(scenario("single-waypoints.toml"))
        .output()
        .unwrap();
    assert!(ok.status.success());
    let listing = String::from_utf8(ok.stdout).unwrap();
    assert!(
        listing.contains("envelope of the iris (a file may ask 80 %): sustained 6 %"),
        "{listing}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn help_explains_every_subcommand() {
    let out = skein().arg("--help").output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    for cmd in ["run", "validate", "bench", "vehicles"] {
        assert!(text.contains(cmd), "{text}");
        let sub = skein().args([cmd, "--help"]).output().unwrap();
        assert!(sub.status.success());
    }
}

#[test]
fn bench_prints_both_rates_and_their_ratio() {
    let out = skein()
        .args(["bench", "--seconds", "0.1", "--campaign-seeds", "2"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("plant-only") && text.contains("full stack") && text.contains("ratio"),
        "{text}"
    );
    for what in ["plant batched", "campaign", "real time", "10000"] {
        assert!(text.contains(what), "{what}: {text}");
    }
}

#[test]
fn bench_json_has_every_figure_as_a_rate_and_a_ratio() {
    let out = skein()
        .args(["bench", "--seconds", "0.1", "--uavs", "3,17", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v["scale"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for (row, n) in rows.iter().zip([3, 17]) {
        assert_eq!(row["uavs"], n);
        let batched = row["agent_steps_per_s"].as_f64().unwrap();
        let single = row["single_plant_agent_steps_per_s"].as_f64().unwrap();
        let ratio = row["batched_over_single"].as_f64().unwrap();
        assert!(batched > 0.0 && single > 0.0);
        assert!((ratio - batched / single).abs() < 1e-9 * ratio);
        assert!(row["real_time"].as_f64().unwrap() > 0.0);
    }
    assert!(v["kernel"].is_string() && v["threads"].as_u64().unwrap() >= 1);
}

#[test]
fn vehicles_doc_matches_the_command() {
    let out = skein().arg("vehicles").output().unwrap();
    assert!(out.status.success());
    let listing = String::from_utf8(out.stdout).unwrap();
    assert!(listing.contains("iris") && listing.contains("m300"));
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/vehicles.md"),
    )
    .unwrap();
    assert!(
        doc.contains(listing.trim_end()),
        "docs/vehicles.md is out of date: regenerate it from `skein vehicles`"
    );
}

#[test]
fn design_prints_the_contract_fields() {
    let out = skein()
        .arg("design")
        .arg(scenario("pair-hover-self.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "P",
        "K1",
        "H",
        "eig_M",
        "eta1_min",
        "tau2_s",
        "closed_loop_max_real_eig",
        "riccati_residual",
    ] {
        assert!(d.get(key).is_some(), "design lacks {key}");
    }
    assert_eq!(d["P"].as_array().unwrap().len(), 6);
    assert_eq!(d["K1"].as_array().unwrap().len(), 3);
    let eig = d["eig_M"].as_array().unwrap();
    assert!((eig[0]["re"].as_f64().unwrap() - 0.381966).abs() < 1e-5);
    assert!(eig[0].get("im").is_some());
    assert!((d["eta1_min"].as_f64().unwrap() - 1.309017).abs() < 1e-5);
    assert!(d["riccati_residual"].as_f64().unwrap() < 1e-9);
    // A PID scenario has no graph to design for: a clear error, not a panic.
    let bad = skein()
        .arg("design")
        .arg(scenario("single-waypoints.toml"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("leader_gain"));
}

#[test]
fn formation_runs_write_events() {
    let dir = temp_dir("events");
    let file = dir.join("short.toml");
    let text = std::fs::read_to_string(scenario("pair-hover-self.toml"))
        .unwrap()
        .replace("duration_s = 100.0", "duration_s = 5.0")
        .replace("settle_s = 40.0", "settle_s = 2.0");
    std::fs::write(&file, text).unwrap();
    let out = run_to(&dir.join("out"), &file, &["--quiet"]);
    assert!(out.status.success());
    let events = std::fs::read_to_string(dir.join("out/events.csv")).unwrap();
    let mut lines = events.lines();
    assert_eq!(lines.next(), Some("t_s,sender,kind,receivers,lost"));
    let rows: Vec<&str> = lines.collect();
    let summary = read_json(&dir.join("out/summary.json"));
    assert_eq!(
        rows.len() as u64,
        summary["formation"]["transmissions_total"]
            .as_u64()
            .unwrap()
    );
    assert!(rows.iter().all(|r| r.split(',').count() == 5));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Finds Debian's chromium (installed by .ci/run where missing).
fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .map(|n| Path::new("/usr/bin").join(n))
        .find(|p| p.exists())
}

#[test]
fn run_plots_and_the_report_renders_in_headless_chromium() {
    let dir = temp_dir("report");
    let o = run_to(
        &dir,
        &scenario("pair-field-paper.toml"),
        &["--quiet", "--plots"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in [
        "paths",
        "position",
        "attitude",
        "trajectory_3d",
        "formation_error",
        "transmissions",
    ] {
        let svg = std::fs::read_to_string(dir.join("figures").join(format!("{name}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.len() > 5000, "{name}.svg");
        let png = std::fs::read(dir.join("figures").join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}.png");
        assert!(png.len() > 10_000, "{name}.png is nearly empty");
    }
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    // Self-contained: nothing fetched from anywhere.
    for needle in ["src=\"http", "href=\"http", "<link", "@import", "url(http"] {
        assert!(!html.contains(needle), "report.html references {needle}");
    }
    assert_eq!(html.matches("<figure class=\"skein-figure\"").count(), 6);
    let browser = chromium();
    if !skein_testkit::have(
        browser.is_some(),
        "the report test's browser check needs chromium in /usr/bin",
        "apt-get install chromium; .ci/run does",
    ) {
        return;
    }
    let browser = browser.expect("checked above");
    let profile = dir.join("chromium-profile");
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", dir.join("report.html").display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dom = String::from_utf8_lossy(&out.stdout);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        dom.contains("data-figures=\"6\" data-rendered=\"6\""),
        "not every figure rendered"
    );
    // The page's own log line arrives: console output is captured...
    assert!(
        log.contains("skein-report: 6 of 6 figures rendered"),
        "{log}"
    );
    // ...and nothing else reached the console (no errors or warnings).
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert_eq!(console.len(), 1, "{console:#?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn paper_writes_every_figure_and_the_report() {
    let dir = temp_dir("paper");
    let o = skein()
        .args(["paper", "--quiet", "--scenarios"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios"))
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in [
        "fig2-4_obstacle_paths",
        "fig5_position",
        "fig6_attitude",
        "fig7_trajectory_3d",
        "fig8_formation_error",
        "fig9_energy",
    ] {
        for ext in ["svg", "png"] {
            let f = dir.join("figures").join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&f)
                    .map(|m| m.len() > 5000)
                    .unwrap_or(false),
                "{}",
                f.display()
            );
        }
    }
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("§3.2.3 Energy (Fig 9)"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn agent_and_launch_say_how_to_get_the_runtime_when_it_is_missing() {
    // A copy of `skein` alone in a directory: no skein-runtime beside it, and a
    // PATH without one.
    let dir = temp_dir("no-runtime");
    let lonely = dir.join("skein");
    std::fs::copy(env!("CARGO_BIN_EXE_skein"), &lonely).unwrap();
    for command in ["agent", "launch"] {
        // A test thread that forks while the copy's write handle is still open
        // leaves it open in its child for a moment: executing the copy then fails
        // with ETXTBSY ("Text file busy"). Retry for that, and only that.
        let mut attempts = 0;
        let out = loop {
            match Command::new(&lonely)
                .args([command, "scenarios/pair-hover-self.toml"])
                .env("PATH", &dir)
                .output()
            {
                Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy && attempts < 100 => {
                    attempts += 1;
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                other => break other.unwrap(),
            }
        };
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!(
                "`skein {command}` needs the skein-runtime executable"
            )) && err.contains("cargo build --release -p skein-runtime"),
            "{err}"
        );
    }
}

/// `skein … | head`: a reader that goes away stops the report, not the command
/// (it panicked on the broken pipe, before it had written its files).
#[test]
fn a_closed_stdout_does_not_stop_a_command() {
    let dir = temp_dir("closed-stdout");
    for args in [
        vec!["vehicles".to_string()],
        vec![
            "run".into(),
            scenario("single-waypoints.toml").display().to_string(),
            "--out".into(),
            dir.join("out").display().to_string(),
        ],
    ] {
        let mut child = skein()
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The reader is gone before the first line.
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    let summary = std::fs::read_to_string(dir.join("out/summary.json")).unwrap();
    assert!(summary.contains("\"completed\""), "{summary}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unregistered_law_and_parameters_a_law_does_not_take_exit_2_naming_the_field() {
    let dir = temp_dir("laws");
    let base = std::fs::read_to_string(scenario("pair-hover-self.toml")).unwrap();
    let cases = [
        (
            base.replace("kind = \"formation\"", "kind = \"consensus2\""),
            "field `controller.kind`: no law named `consensus2` is registered (registered: formation, leader-follower, pid)",
        ),
        (
            base.replace(
                "leader_feedforward = true",
                "leader_feedforward = true\n\n[controller.params]\nk_p_per_s2 = 1.0",
            ),
            "field `controller.params.k_p_per_s2`: unknown field `k_p_per_s2`",
        ),
    ];
    for (i, (text, message)) in cases.iter().enumerate() {
        let file = dir.join(format!("law{i}.toml"));
        std::fs::write(&file, text).unwrap();
        for command in ["validate", "run"] {
            let mut cmd = skein();
            cmd.arg(command).arg(&file);
            if command == "run" {
                cmd.arg("--out").arg(dir.join("out"));
            }
            let out = cmd.output().unwrap();
            let err = String::from_utf8(out.stderr).unwrap();
            assert_eq!(out.status.code(), Some(2), "{command}: {err}");
            assert!(err.contains(message), "{command}: {err}");
        }
    }
}
