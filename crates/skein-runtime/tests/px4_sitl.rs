//! `skein-runtime serve` as a drop-in for PX4 SITL, tried with the clients
//! people already have, unchanged: MAVSDK-Python's published examples
//! (takeoff_and_land, offboard_velocity_ned, mission) on PX4's offboard port,
//! the calls of MAVSDK 4's own examples (takeoff_and_land, mission) on its
//! native binding,
//! MAVProxy on the ground-station port (both vehicles' parameters, a
//! three-waypoint mission flown), and pymavlink for every microservice and
//! refusal (tests/px4_clients/refusals.py). Each test has its own ports; the
//! clients come from the CI's virtual environment (mavsdk-grpc, mavsdk 4,
//! MAVProxy).

mod common;

use common::{python_with, read_json, scenario};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn out_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn client(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/px4_clients")
        .join(file)
}

/// Both vehicles of pair-hover-self on the ground, disarmed, on PX4 SITL's
/// layout from `base` (offboard) and `gcs` (ground station).
fn serve(base: u16, gcs: u16, out: &Path, params: &[&str]) -> Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_skein-runtime"));
    cmd.arg("serve")
        .arg(scenario("pair-hover-self.toml"))
        .args(["--mode", "hold", "--base-port", &base.to_string()])
        .args(["--gcs-port", &gcs.to_string(), "--duration", "170"])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    for p in params {
        cmd.args(["--param", p]);
    }
    cmd.spawn().unwrap()
}

/// Runs `cmd` to completion within `limit`; past it, kills its whole process
/// group (MAVSDK-Python's mavsdk_server child too, which would otherwise hold
/// its gRPC port for the next example).
fn run_within(mut cmd: Command, limit: Duration) -> Output {
    use std::os::unix::process::CommandExt;
    let child = cmd
        .process_group(0)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let start = Instant::now();
    let watchdog = std::thread::spawn(move || {
        while start.elapsed() < limit {
            std::thread::sleep(Duration::from_millis(200));
            if !Path::new(&format!("/proc/{pid}")).exists() {
                return;
            }
        }
        let _ = Command::new("kill")
            .args(["--", &format!("-{pid}")])
            .status();
    });
    let out = child.wait_with_output().unwrap();
    let _ = watchdog.join();
    out
}

/// Stops the vehicles (SIGTERM, as a supervisor would) and reads their outputs.
fn stop(mut vehicles: Child, out: &Path) -> (String, serde_json::Value) {
    let _ = Command::new("kill")
        .args(["-TERM", &vehicles.id().to_string()])
        .status();
    let _ = vehicles.wait();
    let modes = std::fs::read_to_string(out.join("modes.csv")).unwrap();
    (modes, read_json(&out.join("summary.json")))
}

/// MAVSDK-Python starts its mavsdk_server on gRPC port 50051: one gRPC example
/// at a time. (MAVSDK 4's native binding has no server: its examples run beside
/// them; the test harness's two threads bound the load.)
static ONE_GRPC_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// MAVSDK-Python's gRPC API (mavsdk-grpc), which its published examples use.
const MAVSDK_GRPC: &str = "mavsdk_grpc";
/// MAVSDK 4's native binding (the `mavsdk` package from 4.0 on).
const MAVSDK_4: &str = "mavsdk.asyncio";

/// Runs a MAVSDK example (`module`: the MAVSDK package it needs) against fresh
/// vehicles; leaves them `linger` more (an example may end as soon as it has
/// sent its last command).
fn fly_example(
    module: &str,
    example: &str,
    base: u16,
    params: &[&str],
    linger: Duration,
) -> (String, serde_json::Value, PathBuf) {
    let Some(python) = python_with(module) else {
        return (String::new(), serde_json::Value::Null, PathBuf::new());
    };
    let _one = (module == MAVSDK_GRPC).then(|| {
        ONE_GRPC_AT_A_TIME
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    });
    let out = out_dir(&format!("px4-{example}"));
    let vehicles = serve(base, base + 10, &out, params);
    let mut cmd = Command::new(python);
    cmd.arg(client(example)).arg(base.to_string());
    let run = run_within(cmd, Duration::from_secs(150));
    let printed = String::from_utf8_lossy(&run.stdout).to_string();
    std::thread::sleep(linger);
    let (modes, summary) = stop(vehicles, &out);
    assert!(
        run.status.success(),
        "{example}: {:?}\n{printed}\n{}\nmodes:\n{modes}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(summary["status"], "interrupted", "{summary}");
    (modes, summary, out)
}

/// UAV 1's trajectory: (x, y, z) [m] per logged row.
fn track(out: &Path) -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (u, x, y, z) = (col("uav"), col("x_m"), col("y_m"), col("z_m"));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[u] == "1")
        .map(|f| [x, y, z].map(|k| f[k].parse().unwrap()))
        .collect()
}

/// The largest height UAV 1 reached, and its last height.
fn heights(out: &Path) -> (f64, f64) {
    let zs: Vec<f64> = track(out).iter().map(|p| p[2]).collect();
    (zs.iter().cloned().fold(0.0, f64::max), *zs.last().unwrap())
}

#[test]
fn mavsdk_takeoff_and_land_runs_unchanged() {
    let (modes, _, out) = fly_example(
        MAVSDK_GRPC,
        "takeoff_and_land.py",
        31540,
        &[],
        Duration::from_secs(8),
    );
    if modes.is_empty() {
        return;
    }
    assert!(modes.contains("hold,takeoff"), "{modes}");
    assert!(
        modes.contains("takeoff,hold,\"take-off altitude reached\""),
        "{modes}"
    );
    assert!(modes.contains(",land,"), "{modes}");
    // MIS_TAKEOFF_ALT's 2.5 m, then down on the ground.
    let (top, last) = heights(&out);
    assert!((2.2..2.9).contains(&top), "{top}");
    assert!(last < 0.05, "{last}");
}

#[test]
fn mavsdk_offboard_velocity_ned_runs_unchanged() {
    let (modes, _, out) = fly_example(
        MAVSDK_GRPC,
        "offboard_velocity_ned.py",
        32540,
        &[],
        Duration::ZERO,
    );
    if modes.is_empty() {
        return;
    }
    assert!(modes.contains("hold,offboard"), "{modes}");
    assert!(modes.contains("offboard,hold"), "{modes}");
    // 4 s up at 2 m/s: about 8 m (less the velocity loop's lag).
    let (top, _) = heights(&out);
    assert!((6.0..9.0).contains(&top), "{top}");
}

#[test]
fn mavsdk_mission_runs_unchanged_and_returns_home() {
    // A lower return height than PX4's 60 m default keeps the test short.
    let (modes, _, out) = fly_example(
        MAVSDK_GRPC,
        "mission.py",
        33540,
        &["RTL_RETURN_ALT=30"],
        Duration::ZERO,
    );
    if modes.is_empty() {
        return;
    }
    assert!(modes.contains("hold,mission"), "{modes}");
    assert!(modes.contains("mission,rtl"), "{modes}");
    let (top, last) = heights(&out);
    assert!((29.0..31.5).contains(&top), "{top}");
    assert!(last < 0.05, "{last}");
}

#[test]
fn mavsdk4_takeoff_and_land_example_calls_work() {
    let (modes, _, out) = fly_example(
        MAVSDK_4,
        "mavsdk4_takeoff_and_land.py",
        38540,
        &[],
        Duration::from_secs(10),
    );
    if modes.is_empty() {
        return;
    }
    assert!(modes.contains("hold,takeoff"), "{modes}");
    assert!(modes.contains(",land,"), "{modes}");
    // The example lands 2 s after the take-off command, on its way up.
    let (top, last) = heights(&out);
    assert!((0.5..2.9).contains(&top), "{top}");
    assert!(last < 0.05, "{last}");
}

#[test]
fn mavsdk4_mission_example_calls_work_with_its_camera_and_gimbal_items() {
    // A lower return height than PX4's 60 m default keeps the test short.
    let (modes, _, out) = fly_example(
        MAVSDK_4,
        "mavsdk4_mission.py",
        39540,
        &["RTL_RETURN_ALT=12"],
        Duration::ZERO,
    );
    if modes.is_empty() {
        return;
    }
    // Started, paused (hold) at item 2, continued, then the return: these changes
    // in this order (a client's retried request may add a repeat between them).
    let mut rest = modes.as_str();
    for change in [
        "hold,mission",
        "mission,hold",
        "hold,mission",
        "mission,rtl",
    ] {
        let at = rest
            .find(change)
            .unwrap_or_else(|| panic!("{change} not after the changes before it: {modes}"));
        rest = &rest[at + change.len()..];
    }
    // Every waypoint of the example (to 1e-9°, 0.1 mm) flown through, 10 m
    // above home, then home.
    let geo = skein_mavlink::frames::GeoOrigin::default();
    let flown = track(&out);
    for (lat, lon) in [
        (47.398170327, 8.545649022),
        (47.398241338, 8.545536011),
        (47.398139364, 8.545384616),
        (47.398058617, 8.545461804),
        (47.398100366, 8.545696914),
        (47.398001890, 8.545557618),
    ] {
        let w = geo.local_enu(lat, lon, geo.alt_m + 10.0);
        let closest = flown
            .iter()
            .map(|p| ((p[0] - w.x).hypot(p[1] - w.y), (p[2] - w.z).abs()))
            .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        assert!(
            closest.0 < 1.5 && closest.1 < 1.0,
            "({lat}, {lon}): {closest:?}"
        );
    }
    let last = flown.last().unwrap();
    // UAV 1 starts (and so has home) at (−2, 1).
    assert!(
        (last[0] + 2.0).hypot(last[1] - 1.0) < 0.5 && last[2] < 0.05,
        "{last:?}"
    );
}

#[test]
fn pymavlink_sees_every_microservice_and_each_refusal() {
    let Some(python) = python_with("pymavlink") else {
        return;
    };
    let out = out_dir("px4-refusals");
    let vehicles = serve(34540, 34550, &out, &[]);
    let mut cmd = Command::new(python);
    cmd.arg(client("refusals.py")).arg("34540");
    let run = run_within(cmd, Duration::from_secs(120));
    let (modes, _) = stop(vehicles, &out);
    assert!(
        run.status.success(),
        "{}\n{}\nmodes:\n{modes}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&run.stdout).trim()).unwrap();
    eprintln!("refusals.py: {report}");
    assert_eq!(report["disarmed_after_landing"], true);
    assert!(report["reposition_s"].as_f64().unwrap() < 20.0, "{report}");
    let runtime = read_json(&out.join("runtime.json"));
    // The client's link was learned, and the refusals counted.
    assert!(!runtime["links"][0]["commands_refused"]
        .as_object()
        .unwrap()
        .is_empty());
}

#[test]
fn mavproxy_fetches_both_vehicles_parameters_and_flies_a_mission() {
    let Some(python) = python_with("MAVProxy") else {
        return;
    };
    let mavproxy = python.parent().unwrap().join("mavproxy.py");
    let out = out_dir("px4-mavproxy");
    let vehicles = serve(35540, 35550, &out, &[]);
    let mut cmd = Command::new(&python);
    cmd.arg(client("mavproxy_mission.py"))
        .arg(&mavproxy)
        .arg("35550")
        .arg(&out);
    let run = run_within(cmd, Duration::from_secs(160));
    let (modes, _) = stop(vehicles, &out);
    let printed = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{printed}\nmodes:\n{modes}");
    assert!(printed.contains("\"vehicle_2_params\""), "{printed}");
    assert!(modes.contains("hold,mission"), "{modes}");
    let (top, last) = heights(&out);
    assert!((4.5..5.8).contains(&top), "{top}");
    assert!(last < 0.05, "{last}");
}
