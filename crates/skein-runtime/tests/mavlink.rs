//! The MAVLink side on loopback: agents flying simulated vehicles through the
//! bridge, the failsafes on a real link, and pymavlink against the simulated
//! vehicles. Real time; one test at a time.

use serde_json::Value;
use skein_runtime::agent::load_for_runtime;
use skein_sim::{NullRecorder, Simulation};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;

use common::{python_with, read_json, scenario};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_skein-runtime")
}

fn out_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn free_udp_ports(n: usize) -> u16 {
    // n consecutive free ports, as `serve` numbers them.
    'search: for _ in 0..50 {
        let first = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let base = first.local_addr().unwrap().port();
        if base as usize + n > 65535 {
            continue;
        }
        drop(first);
        for k in 0..n as u16 {
            if std::net::UdpSocket::bind(("127.0.0.1", base + k)).is_err() {
                continue 'search;
            }
        }
        return base;
    }
    panic!("no {n} consecutive free UDP ports");
}

fn serve(file: &str, base: u16, mode: &str, out: &Path, duration: f64) -> Child {
    Command::new(exe())
        .arg("serve")
        .arg(scenario(file))
        .args([
            "--links",
            "udpin",
            "--base-port",
            &base.to_string(),
            "--mode",
            mode,
        ])
        .arg("--out")
        .arg(out)
        .args([
            "--duration",
            &duration.to_string(),
            "--settle",
            &(duration / 2.0).to_string(),
        ])
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// One agent flying vehicle `port` over MAVLink, on its own (no Zenoh peers).
fn agent(file: &str, uav: u32, port: u16, out: &Path, duration: f64) -> Child {
    let key = out.join("formation.key");
    std::fs::write(&key, "42".repeat(32)).unwrap();
    let epoch = skein_runtime::agent::unix_now_ns() + 500_000_000;
    Command::new(exe())
        .arg("agent")
        .arg(scenario(file))
        .args(["--uav", &uav.to_string()])
        .arg("--key")
        .arg(&key)
        .arg("--out")
        .arg(out.join(format!("uav-{uav}")))
        .args([
            "--listen",
            "tcp/127.0.0.1:0",
            "--epoch-unix-ns",
            &epoch.to_string(),
        ])
        .args([
            "--duration",
            &duration.to_string(),
            "--settle",
            &(duration / 2.0).to_string(),
        ])
        .args([
            "--vehicle",
            &format!("mavlink:udpout:127.0.0.1:{port}"),
            "--arm",
            "--offboard",
        ])
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn two_agents_fly_simulated_vehicles_over_mavlink_to_formation() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("mavlink-pair");
    let (duration, settle) = (40.0, 10.0);
    let status = Command::new(exe())
        .arg("launch")
        .arg(scenario("pair-hover-self.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--mavlink", "--quiet", "--duration", &duration.to_string()])
        .args(["--settle", &settle.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    // The formation as flown: the simulated vehicles' true states.
    let flown = read_json(&out.join("vehicles/summary.json"));
    assert_eq!(flown["status"], "completed", "{}", flown["status_detail"]);
    let rms = flown["formation"]["formation_error_ss_rms_m"]
        .as_f64()
        .unwrap();
    let sc = load_for_runtime(
        &scenario("pair-hover-self.toml"),
        Some(duration),
        Some(settle),
    )
    .unwrap();
    let mut sim = Simulation::new(sc).unwrap();
    let Ok(s) = sim.run(&mut NullRecorder, |_| true);
    let reference = s.formation.unwrap().formation_error_ss_rms_m.unwrap();
    eprintln!("over MAVLink: rms {rms:.5} m, skein run {reference:.5} m");
    assert!(
        (0.8..=1.2).contains(&(rms / reference)),
        "{rms} vs {reference}"
    );
    let rt = read_json(&out.join("runtime.json"));
    for a in rt["per_agent"].as_array().unwrap() {
        let v = &a["vehicle"];
        assert_eq!(v["failsafes"], serde_json::json!([]), "{v}");
        assert_eq!(v["final_mode"], "offboard");
        assert!(v["setpoints_sent"].as_u64().unwrap() > 40 * 45);
    }
    for l in rt["vehicles"]["links"].as_array().unwrap() {
        assert_eq!(l["setpoints_refused"], serde_json::json!({}));
        assert!(l["setpoints"].as_u64().unwrap() > 40 * 45, "{l}");
    }
    let modes = std::fs::read_to_string(out.join("vehicles/modes.csv")).unwrap();
    assert_eq!(
        modes
            .lines()
            .filter(|l| l.contains("hold,offboard"))
            .count(),
        2,
        "{modes}"
    );
}

#[test]
fn lost_telemetry_trips_the_failsafe() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("mavlink-lost-telemetry");
    let base = free_udp_ports(2);
    let mut vehicles = serve(
        "pair-hover-self.toml",
        base,
        "hold",
        &out.join("vehicles"),
        30.0,
    );
    // UAV 1 hears the leader itself: without its neighbour it still flies.
    let mut a = agent("pair-hover-self.toml", 1, base, &out, 8.0);
    std::thread::sleep(Duration::from_secs(4));
    vehicles.kill().unwrap();
    let _ = vehicles.wait();
    let t_killed = Instant::now();
    assert!(a.wait().unwrap().success());
    assert!(t_killed.elapsed() < Duration::from_secs(10));
    let r = read_json(&out.join("uav-1/runtime.json"));
    let f = r["vehicle"]["failsafes"].as_array().unwrap();
    // At least one failsafe, and every one for the lost telemetry (nothing else
    // went wrong); how often it is recorded is the bridge's timing, not the test's.
    assert!(!f.is_empty(), "no failsafe");
    assert!(
        f.iter()
            .all(|x| x["cause"].as_str().unwrap().contains("telemetry lost")),
        "{f:?}"
    );
    assert_eq!(f[0]["action"], "hold");
    let t = f[0]["t_s"].as_f64().unwrap();
    assert!((3.0..6.0).contains(&t), "tripped at {t}");
}

#[test]
fn stale_neighbours_trip_the_failsafe_and_the_vehicle_holds() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("mavlink-stale");
    // UAV 2 reaches the leader only through UAV 1; UAV 1's agent is killed at 8 s.
    let status = Command::new(exe())
        .arg("launch")
        .arg(scenario("pair-hover-self.toml"))
        .arg("--out")
        .arg(&out)
        .args([
            "--mavlink",
            "--quiet",
            "--duration",
            "16",
            "--settle",
            "8",
            "--kill",
            "1@8",
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let r = read_json(&out.join("agents/uav-2/runtime.json"));
    let f = r["vehicle"]["failsafes"].as_array().unwrap();
    // At least one failsafe, every one for the stale neighbour (the only fault
    // injected).
    assert!(!f.is_empty(), "no failsafe");
    assert!(
        f.iter().all(|x| x["cause"]
            .as_str()
            .unwrap()
            .contains("neighbour data stale")),
        "{f:?}"
    );
    let t = f[0]["t_s"].as_f64().unwrap();
    assert!((8.0..12.0).contains(&t), "tripped at {t}");
    assert_eq!(r["vehicle"]["final_mode"], "hold", "{}", r["vehicle"]);
    // Vehicle 2 was asked to hold; vehicle 1, whose setpoints stopped with its
    // agent, fell back to hold by itself.
    let modes = std::fs::read_to_string(out.join("vehicles/modes.csv")).unwrap();
    let of = |uav: &str| -> Vec<&str> {
        modes
            .lines()
            .filter(|l| l.split(',').nth(1) == Some(uav))
            .collect()
    };
    assert!(
        of("2")
            .iter()
            .any(|l| l.contains("offboard,hold") && l.contains("MAVLink command")),
        "{modes}"
    );
    assert!(
        of("1")
            .iter()
            .any(|l| l.contains("offboard,hold") && l.contains("setpoints stopped")),
        "{modes}"
    );
    // Both vehicles still in the air and not far from where they were.
    let flown = read_json(&out.join("vehicles/summary.json"));
    assert_eq!(flown["status"], "completed");
    for u in flown["uavs"].as_array().unwrap() {
        assert!(u["formation_error_final_m"].as_f64().unwrap() < 1.0, "{u}");
    }
}

#[test]
fn pymavlink_sees_every_vehicle_and_moves_one() {
    let Some(python) = python_with("pymavlink") else {
        return;
    };
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("mavlink-pymavlink");
    let base = free_udp_ports(2);
    let mut vehicles = serve(
        "pair-hover-self.toml",
        base,
        "auto",
        &out.join("vehicles"),
        40.0,
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pymavlink_check.py");
    let output = Command::new(&python)
        .arg(&script)
        .args([&base.to_string(), "2"])
        .env("MAVLINK20", "1")
        .output()
        .unwrap();
    let _ = vehicles.kill();
    let _ = vehicles.wait();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let r: Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(r["systems"], serde_json::json!([1, 2]), "{r}");
    for v in r["vehicles"].as_array().unwrap() {
        assert!(v["battery_remaining"].as_i64().unwrap() > 50, "{v}");
        assert!(v["relative_alt_m"].as_f64().unwrap() > 3.0, "{v}");
        assert_eq!(v["autopilot"], "PX4");
    }
    let moved = r["moved_north_m"].as_f64().unwrap();
    assert!(moved > 2.0, "{r}");
    assert_eq!(r["ack"], 0, "MAV_RESULT_ACCEPTED: {r}");
    assert_eq!(r["ack_without_setpoints"], 2, "MAV_RESULT_DENIED: {r}");
    assert_eq!(
        r["modes_while_streaming"],
        serde_json::json!(["OFFBOARD"]),
        "{r}"
    );
    assert_eq!(r["mode_after_stop"], "LOITER", "{r}");
}

/// The agent command lines docs/mavlink.md gives for flying `skein serve` on PX4
/// SITL's layout (vehicle i sends to BASE+i; the bridge listens there, `udpin`),
/// both agents on one Zenoh network and one epoch; the bridge reads each
/// vehicle's AUTOPILOT_VERSION and HOME_POSITION.
#[test]
fn agents_fly_serve_on_the_px4_layout_and_read_its_identity_and_home() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("mavlink-px4-layout");
    let (base, gcs) = (36540u16, 36550u16);
    let (duration, settle) = (30.0, 15.0);
    let mut vehicles = Command::new(exe())
        .arg("serve")
        .arg(scenario("pair-hover-self.toml"))
        .args(["--mode", "hold", "--base-port", &base.to_string()])
        .args(["--gcs-port", &gcs.to_string()])
        .args(["--duration", &(duration + 15.0).to_string()])
        .arg("--out")
        .arg(out.join("vehicles"))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let key = out.join("formation.key");
    std::fs::write(&key, "42".repeat(32)).unwrap();
    let zenoh = format!(
        "tcp/127.0.0.1:{}",
        skein_runtime::network::free_loopback_port().unwrap()
    );
    let epoch = skein_runtime::agent::unix_now_ns() + 3_000_000_000;
    let agents: Vec<Child> = [(1u32, "--listen"), (2, "--connect")]
        .into_iter()
        .map(|(uav, role)| {
            Command::new(exe())
                .arg("agent")
                .arg(scenario("pair-hover-self.toml"))
                .args(["--uav", &uav.to_string()])
                .arg("--key")
                .arg(&key)
                .arg("--out")
                .arg(out.join(format!("uav-{uav}")))
                .args([role, &zenoh, "--epoch-unix-ns", &epoch.to_string()])
                .args(["--duration", &duration.to_string()])
                .args(["--settle", &settle.to_string()])
                .args([
                    "--vehicle",
                    &format!("mavlink:udpin:127.0.0.1:{}", base + uav as u16 - 1),
                    "--arm",
                    "--offboard",
                ])
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut a in agents {
        assert!(a.wait().unwrap().success());
    }
    let _ = Command::new("kill")
        .args(["-TERM", &vehicles.id().to_string()])
        .status();
    let _ = vehicles.wait();

    let sc = load_for_runtime(&scenario("pair-hover-self.toml"), None, None).unwrap();
    for u in &sc.uavs {
        let r = read_json(&out.join(format!("uav-{}/runtime.json", u.id)));
        let v = &r["vehicle"];
        assert_eq!(v["failsafes"], serde_json::json!([]), "{v}");
        assert_eq!(v["final_mode"], "offboard", "{v}");
        assert_eq!(v["warnings"], serde_json::json!([]), "{v}");
        let id = &v["autopilot"];
        assert_eq!(id["autopilot"], "px4", "{id}");
        assert_eq!(
            id["flight_sw_version"],
            format!("{} official", env!("CARGO_PKG_VERSION"))
        );
        assert_eq!(id["flight_custom_version"], "skein");
        assert_eq!(id["uid"], u.id);
        assert_eq!(id["takes_local_ned_setpoints"], true);
        assert!(
            id["capabilities"]
                .as_array()
                .unwrap()
                .contains(&"MISSION_INT".into()),
            "{id}"
        );
        // Home: set where the vehicle armed, on the ground at its start.
        let home = &v["home"]["position_m"];
        let at = |k: usize| home[k].as_f64().unwrap();
        let off = ((at(0) - u.start_m.x).powi(2) + (at(1) - u.start_m.y).powi(2)).sqrt();
        eprintln!("UAV {}: home {home} ({off:.3} m from its start)", u.id);
        // docs/mavlink.md: 0.3 mm from the start (the bound is within 3× of it).
        assert!(off < 1e-3 && at(2).abs() < 1e-3, "{home}");
        let lat = v["home"]["latitude_deg"].as_f64().unwrap();
        assert!((lat - 47.397742).abs() < 1e-4, "{lat}");
        // And it flew: the formation as the agent saw it.
        let s = read_json(&out.join(format!("uav-{}/summary.json", u.id)));
        assert_eq!(s["status"], "completed", "{}", s["status_detail"]);
        let err = s["uavs"][0]["formation_error_final_m"].as_f64().unwrap();
        eprintln!("UAV {}: final formation error {err:.4} m", u.id);
        // docs/mavlink.md: 3.4 and 5.5 mm; the bound is within 3× of the larger.
        assert!(err < 0.015, "{s}");
    }
}
