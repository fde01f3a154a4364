//! The distributed runtime on loopback: real processes, real Zenoh sockets. The
//! formations run in real time, so the tests take their scenario's duration; they
//! run one at a time (a shared lock) to keep the 2-core machine's load honest.

use serde_json::Value;
use skein_runtime::agent::load_for_runtime;
use skein_sim::{NullRecorder, Simulation};
use skein_wire::{formation_id, Codec};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;
use zenoh::Wait;

mod common;

use common::{python_with, read_json, scenario};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

struct Launched {
    summary: Value,
    runtime: Value,
    out: PathBuf,
}

fn launch(file: &str, out: &Path, duration: f64, settle: f64, extra: &[&str]) -> Launched {
    let _ = std::fs::remove_dir_all(out);
    let status = Command::new(env!("CARGO_BIN_EXE_skein-runtime"))
        .arg("launch")
        .arg(scenario(file))
        .arg("--out")
        .arg(out)
        .args([
            "--duration",
            &duration.to_string(),
            "--settle",
            &settle.to_string(),
        ])
        .args(extra)
        .status()
        .unwrap();
    let summary = read_json(&out.join("summary.json"));
    let runtime = read_json(&out.join("runtime.json"));
    assert!(
        status.success() || summary["status"] != "completed",
        "{status}"
    );
    Launched {
        summary,
        runtime,
        out: out.to_path_buf(),
    }
}

/// The simulator's steady-state formation error on the same scenario.
fn simulated_rms(file: &str, duration: f64, settle: f64) -> f64 {
    let sc = load_for_runtime(&scenario(file), Some(duration), Some(settle)).unwrap();
    let mut sim = Simulation::new(sc).unwrap();
    let Ok(s) = sim.run(&mut NullRecorder, |_| true);
    s.formation.unwrap().formation_error_ss_rms_m.unwrap()
}

fn out_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

/// Every frame a sender reported publishing was seen on the wire by the monitor,
/// and what the agents report as transmissions is what they published.
fn check_wire(l: &Launched) {
    let published = l.runtime["published"].as_object().unwrap();
    let wire = l.runtime["wire"].as_object().unwrap();
    assert!(!published.is_empty());
    for (uav, n) in published {
        let seen = wire.get(uav).map_or(0, |w| w["accepted"].as_u64().unwrap());
        assert_eq!(
            seen,
            n.as_u64().unwrap(),
            "UAV {uav}: published {n}, on the wire {seen}"
        );
    }
    for u in l.summary["uavs"].as_array().unwrap() {
        let id = u["id"].to_string();
        assert_eq!(u["transmissions"], published[&id], "UAV {id}");
    }
}

fn check_against_simulator(l: &Launched, file: &str, duration: f64, settle: f64) {
    assert_eq!(
        l.summary["status"], "completed",
        "{}",
        l.summary["status_detail"]
    );
    let rms = l.summary["formation"]["formation_error_ss_rms_m"]
        .as_f64()
        .unwrap();
    let sim = simulated_rms(file, duration, settle);
    let ratio = rms / sim;
    eprintln!("{file}: distributed rms {rms:.5} m, simulator {sim:.5} m, ratio {ratio:.3}");
    assert!(
        (0.8..=1.2).contains(&ratio),
        "{file}: rms {rms} vs simulator {sim}"
    );
    // The merged trajectory holds every UAV, in time order.
    let text = std::fs::read_to_string(l.out.join("trajectory.csv")).unwrap();
    let n = l.summary["uavs"].as_array().unwrap().len();
    let rows = text.lines().count() - 1;
    let expected = (duration * 50.0) as usize * n;
    assert!(rows >= expected, "{rows} rows, expected ≥ {expected}");
}

#[test]
fn two_agents_fly_the_pair_like_the_simulator() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // A steady-state window long enough (35 s) that the RMS is a stable statistic:
    // over 20 seeds the simulator's varies by ±9 % (one σ) on a 20 s window.
    let l = launch("pair-hover-self.toml", &out_dir("pair"), 45.0, 10.0, &[]);
    check_against_simulator(&l, "pair-hover-self.toml", 45.0, 10.0);
    check_wire(&l);
    assert!(l.runtime["latency"]["count"].as_u64().unwrap() > 100);
    assert!(l.runtime["timing"]["ticks"].as_u64().unwrap() >= 2 * 45_000);
}

#[test]
fn five_agents_fly_the_ring_like_the_simulator() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let l = launch("ring5-hover-self.toml", &out_dir("ring5"), 40.0, 15.0, &[]);
    check_against_simulator(&l, "ring5-hover-self.toml", 40.0, 15.0);
    check_wire(&l);
}

#[test]
fn a_killed_agent_is_survived() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let l = launch(
        "ring5-hover-self.toml",
        &out_dir("ring5-kill"),
        25.0,
        15.0,
        &["--kill", "3@12"],
    );
    let exits = l.runtime["exits"].as_array().unwrap();
    let killed: Vec<&Value> = exits.iter().filter(|e| e["outcome"] == "killed").collect();
    assert_eq!(killed.len(), 1);
    assert_eq!(killed[0]["uav"], 3);
    assert_eq!(
        l.summary["status"], "completed",
        "{}",
        l.summary["status_detail"]
    );
    let uavs = l.summary["uavs"].as_array().unwrap();
    assert_eq!(uavs.len(), 4, "the killed agent writes no summary");
    for u in uavs {
        // Nobody fell or ran away; UAV 4, whose only in-neighbour was UAV 3, noticed.
        assert!(u["formation_error_final_m"].as_f64().unwrap() < 0.5, "{u}");
        if u["id"] == 4 {
            assert!(u["lost_leader_s"].as_f64().unwrap() > 5.0, "{u}");
        }
    }
}

#[test]
fn forged_tampered_and_replayed_frames_are_rejected() {
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let port = skein_runtime::network::free_loopback_port().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out = out_dir("pair-forged");
    let key_file = out_dir("pair-forged.key");
    std::fs::write(&key_file, "11".repeat(32)).unwrap();
    let sc = load_for_runtime(&scenario("pair-hover-self.toml"), None, None).unwrap();
    let name = sc.name.clone();

    // The attacker: on the formation's network, without the key, from the start.
    let ep = endpoint.clone();
    let attacker = std::thread::spawn(move || {
        let opts = skein_runtime::network::ZenohOptions {
            listen: Vec::new(),
            connect: vec![ep],
            multicast_scouting: false,
            tls: None,
            access_control: None,
        };
        let session = zenoh::open(opts.config().unwrap()).wait().unwrap();
        let captured = std::sync::Arc::new(Mutex::new(Vec::<Vec<u8>>::new()));
        let c = std::sync::Arc::clone(&captured);
        let _sub = session
            .declare_subscriber(skein_runtime::network::state_key(&name, 1))
            .callback(move |s| c.lock().unwrap().push(s.payload().to_bytes().into_owned()))
            .wait()
            .unwrap();
        let target = skein_runtime::network::state_key(&name, 1);
        let forger = Codec::new(formation_id(&name), b"not-the-formation-key").unwrap();
        // Wait until UAV 1 has spoken, then act as UAV 1 towards UAV 2.
        for _ in 0..400 {
            if captured.lock().unwrap().len() >= 3 {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let genuine = captured.lock().unwrap()[0].clone();
        let mut tampered = captured.lock().unwrap()[1].clone();
        tampered[40] ^= 0x01; // one bit of δ̂
        let mut forged_msg = Codec::new(formation_id(&name), &[0x11; 32])
            .unwrap()
            .decode(&genuine)
            .unwrap();
        forged_msg.header.seq += 1_000_000;
        let forged = forger.encode(&forged_msg);
        for frame in [forged, tampered, genuine] {
            session.put(&target, frame).wait().unwrap();
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = session.close().wait();
    });
    let l = launch(
        "pair-hover-self.toml",
        &out,
        8.0,
        4.0,
        &["--listen", &endpoint, "--key", key_file.to_str().unwrap()],
    );
    attacker.join().unwrap();
    assert_eq!(
        l.summary["status"], "completed",
        "{}",
        l.summary["status_detail"]
    );
    let uav2 = read_json(&out.join("agents/uav-2/runtime.json"));
    assert_eq!(uav2["rejected"]["bad_mac"], 2, "{}", uav2["rejected"]);
    assert_eq!(uav2["rejected"]["replayed"], 1, "{}", uav2["rejected"]);
    let stray = &l.runtime["wire_unattributed"]["rejected"];
    assert_eq!(stray["bad_mac"], 2, "{stray}");
    assert_eq!(stray["replayed"], 1, "{stray}");
    // The rest of the wire is still accounted for exactly.
    check_wire(&l);
}

#[test]
fn the_documented_decoder_is_the_listeners() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let doc = std::fs::read_to_string(root.join("docs/wire.md")).unwrap();
    let start = doc.find("```python\n").unwrap() + 10;
    let snippet = &doc[start..start + doc[start..].find("```").unwrap()];
    let tool = std::fs::read_to_string(root.join("tools/skein-listen.py")).unwrap();
    assert!(
        tool.contains(snippet),
        "tools/skein-listen.py must carry docs/wire.md's decoder verbatim"
    );
}

#[test]
fn a_python_zenoh_subscriber_decodes_every_message() {
    let Some(python) = python_with("zenoh") else {
        return;
    };
    let _g = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let port = skein_runtime::network::free_loopback_port().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out = out_dir("pair-python");
    let key_file = out_dir("pair-python.key");
    std::fs::write(&key_file, "5a".repeat(32)).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (duration, margin) = (10.0, 3.0);
    // Started first; it connects to the launcher's endpoint once that is up (the
    // launcher leaves `margin` seconds between its agents being ready and the epoch).
    let listener = Command::new(&python)
        .arg(root.join("tools/skein-listen.py"))
        .args([
            "--connect",
            &endpoint,
            "--formation",
            "pair-hover-self",
            "--json",
        ])
        .arg("--key")
        .arg(&key_file)
        .args(["--seconds", &(duration + 12.0).to_string()])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let l = launch(
        "pair-hover-self.toml",
        &out,
        duration,
        5.0,
        &[
            "--listen",
            &endpoint,
            "--key",
            key_file.to_str().unwrap(),
            "--start-margin",
            &margin.to_string(),
        ],
    );
    let output = listener.wait_with_output().unwrap();
    assert!(output.status.success());
    let seen: Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(l.summary["status"], "completed");
    assert_eq!(seen["rejected"], serde_json::json!({}), "{seen}");
    assert_eq!(
        seen["accepted"], l.runtime["published"],
        "python saw {seen}"
    );
    check_wire(&l);
}
