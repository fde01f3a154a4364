//! `skein-runtime serve` as a drop-in for PX4 SITL, tried with the clients
//! people already have, unchanged: MAVSDK-Python's published examples
//! (takeoff_and_land, offboard_velocity_ned, mission) on PX4's offboard port,
//! MAVProxy on the ground-station port (both vehicles' parameters, a
//! three-waypoint mission flown), and pymavlink for every microservice and
//! refusal (tests/px4_clients/refusals.py). Each test has its own ports; the
//! clients come from the CI's virtual environment (mavsdk-grpc, MAVProxy).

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

/// MAVSDK-Python starts its mavsdk_server on gRPC port 50051: one example at a time.
static ONE_MAVSDK_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs a MAVSDK example against fresh vehicles; leaves them `linger` more
/// (an example may end as soon as it has sent its last command).
fn fly_example(
    example: &str,
    base: u16,
    params: &[&str],
    linger: Duration,
) -> (String, serde_json::Value, PathBuf) {
    let Some(python) = python_with("mavsdk_grpc") else {
        return (String::new(), serde_json::Value::Null, PathBuf::new());
    };
    let _one = ONE_MAVSDK_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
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

/// The largest height UAV 1 reached, and its last height.
fn heights(out: &Path) -> (f64, f64) {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (u, z) = (
        header.iter().position(|h| *h == "uav").unwrap(),
        header.iter().position(|h| *h == "z_m").unwrap(),
    );
    let zs: Vec<f64> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[u] == "1")
        .map(|f| f[z].parse().unwrap())
        .collect();
    (zs.iter().cloned().fold(0.0, f64::max), *zs.last().unwrap())
}

#[test]
fn mavsdk_takeoff_and_land_runs_unchanged() {
    let (modes, _, out) = fly_example("takeoff_and_land.py", 31540, &[], Duration::from_secs(8));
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
    let (modes, _, out) = fly_example("offboard_velocity_ned.py", 32540, &[], Duration::ZERO);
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
    let (modes, _, out) = fly_example("mission.py", 33540, &["RTL_RETURN_ALT=30"], Duration::ZERO);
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
