//! A supervisor's SIGTERM to the `skein` wrapper's own PID (what systemd sends)
//! stops `skein serve` and `skein launch` cleanly: the process is the runtime
//! (exec), its outputs are complete, its ports free, no agent left behind.

mod common;

use common::{scenario, skein, temp_dir};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The runtime beside the `skein` binary (`cargo test --workspace` builds it).
fn runtime_built() -> bool {
    let beside = Path::new(env!("CARGO_BIN_EXE_skein")).with_file_name("skein-runtime");
    skein_testkit::have(
        beside.is_file(),
        "no skein-runtime beside skein",
        "cargo build -p skein-runtime; cargo test --workspace builds it",
    )
}

fn sigterm(child: &Child) {
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
}

fn wait_for_exit(child: &mut Child, within: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + within;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            Instant::now() < deadline,
            "still running {within:?} after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn udp_port_free(port: u16) -> bool {
    std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok()
}

#[test]
fn sigterm_to_skein_serve_stops_the_runtime_and_frees_its_ports() {
    if !runtime_built() {
        return;
    }
    let out = temp_dir("sigterm-serve");
    // PX4 SITL's layout: each vehicle binds offboard base + 40 + i and ground
    // station gcs + 4020 + i.
    let (base, gcs) = (25540, 25550);
    let bound = [base + 40, base + 41, gcs + 4020, gcs + 4021];
    let mut child = skein()
        .args(["serve"])
        .arg(scenario("pair-hover-self.toml"))
        .args([
            "--base-port",
            &base.to_string(),
            "--gcs-port",
            &gcs.to_string(),
            "--mode",
            "hold",
            "--duration",
            "60",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while bound.iter().any(|p| udp_port_free(*p)) {
        assert!(
            Instant::now() < deadline,
            "skein serve never bound its ports"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // The wrapper's PID is the runtime's: nothing is left to hold the ports.
    let comm = std::fs::read_to_string(format!("/proc/{}/comm", child.id())).unwrap();
    assert_eq!(comm.trim(), "skein-runtime");
    sigterm(&child);
    let status = wait_for_exit(&mut child, Duration::from_secs(10));
    // It exited (not killed by the signal): serve ends a stop request normally.
    assert_eq!(status.code(), Some(0), "{status:?}");
    assert!(bound.iter().all(|p| udp_port_free(*p)));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");
    assert!(
        std::fs::read_to_string(out.join("trajectory.csv"))
            .unwrap()
            .lines()
            .count()
            > 2
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn sigterm_to_skein_launch_stops_every_agent_and_merges_their_outputs() {
    if !runtime_built() {
        return;
    }
    let out = temp_dir("sigterm-launch");
    let mut child = skein()
        .args(["launch"])
        .arg(scenario("pair-hover-self.toml"))
        .args(["--duration", "60", "--quiet", "--out"])
        .arg(&out)
        .spawn()
        .unwrap();
    // Running once both agents have logged rows.
    let deadline = Instant::now() + Duration::from_secs(30);
    let rows = |uav: u32| {
        std::fs::read_to_string(out.join(format!("agents/uav-{uav}/trajectory.csv")))
            .map_or(0, |t| t.lines().count())
    };
    while rows(1) < 3 || rows(2) < 3 {
        assert!(Instant::now() < deadline, "the agents never started");
        std::thread::sleep(Duration::from_millis(100));
    }
    sigterm(&child);
    let status = wait_for_exit(&mut child, Duration::from_secs(20));
    assert!(!status.success());
    for uav in [1, 2] {
        let s =
            std::fs::read_to_string(out.join(format!("agents/uav-{uav}/summary.json"))).unwrap();
        assert!(s.contains("\"interrupted\""), "UAV {uav}: {s}");
    }
    assert!(
        out.join("summary.json").exists(),
        "the launcher merged the outputs"
    );
    // No agent of this launch is left running.
    let left = Command::new("pgrep")
        .args(["-f", &out.display().to_string()])
        .output()
        .unwrap();
    assert!(
        left.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&left.stdout)
    );
    std::fs::remove_dir_all(&out).unwrap();
}
