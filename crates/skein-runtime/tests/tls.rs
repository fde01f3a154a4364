//! The formation over mutual TLS with access control, on loopback: real agent
//! processes, certificates made by the `openssl` command for this test. Five
//! agents fly the ring; a stranger whose certificate the formation's authority did
//! not sign cannot join; a member (a valid certificate for UAV 4, the formation's
//! HMAC key) that publishes under UAV 2's key expression and subscribes to UAV 1's
//! state is refused by the receivers' Zenoh: none of its forged frames reaches an
//! agent, and it is sent nothing it may not hear. (Without `--access-control` the
//! same member's frames reach UAV 3, which takes them for UAV 2's: tried by hand,
//! 1 488 of 1 488, and the ring flew 6.8 m off.)

use serde_json::Value;
use skein_law::{Envelope, Header, MessageKind, Payload};
use skein_runtime::network::{free_loopback_port, state_key, TlsFiles, ZenohOptions};
use skein_wire::{formation_id, Codec};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use zenoh::Wait;

mod common;

use common::{read_json, scenario};

fn openssl(dir: &Path, args: &[&str]) {
    let out = Command::new("openssl")
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the openssl command (Debian's openssl package; .ci/run installs it)");
    assert!(
        out.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A certificate authority `name` in `dir`: name.pem, name.key.
fn make_ca(dir: &Path, name: &str) {
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-keyout",
            &format!("{name}.key"),
            "-out",
            &format!("{name}.pem"),
            "-days",
            "2",
            "-subj",
            &format!("/CN={name}"),
        ],
    );
}

/// A certificate for common name `cn` signed by `ca`: files `file`.pem and .key.
fn make_cert(dir: &Path, ca: &str, cn: &str, file: &str) -> TlsFiles {
    std::fs::write(
        dir.join("ext.cnf"),
        "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n\
         keyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n",
    )
    .unwrap();
    openssl(
        dir,
        &[
            "req",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-keyout",
            &format!("{file}.key"),
            "-out",
            &format!("{file}.csr"),
            "-subj",
            &format!("/CN={cn}"),
        ],
    );
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &format!("{file}.csr"),
            "-CA",
            &format!("{ca}.pem"),
            "-CAkey",
            &format!("{ca}.key"),
            "-CAcreateserial",
            "-out",
            &format!("{file}.pem"),
            "-days",
            "2",
            "-extfile",
            "ext.cnf",
        ],
    );
    TlsFiles {
        ca: dir.join(format!("{ca}.pem")),
        cert: dir.join(format!("{file}.pem")),
        key: dir.join(format!("{file}.key")),
    }
}

/// A Zenoh session of the test's own (the rogue, the stranger), connected to
/// every agent (a member knows their addresses).
fn session(tls: TlsFiles, connect: &[String]) -> zenoh::Session {
    let o = ZenohOptions {
        listen: Vec::new(),
        connect: connect.to_vec(),
        multicast_scouting: false,
        tls: Some(tls),
        access_control: None,
    };
    zenoh::open(o.config().unwrap()).wait().unwrap()
}

fn counter(
    session: &zenoh::Session,
    key: String,
) -> (zenoh::pubsub::Subscriber<()>, Arc<AtomicU64>) {
    let n = Arc::new(AtomicU64::new(0));
    let m = Arc::clone(&n);
    let sub = session
        .declare_subscriber(key)
        .callback(move |_| {
            m.fetch_add(1, Ordering::SeqCst);
        })
        .wait()
        .unwrap();
    (sub, n)
}

const ROGUE_SEQ: u64 = 1 << 62;

/// The five agents over TLS with access control, each connecting to the ones
/// before it (a static list, as deployed).
fn spawn_agents(dir: &Path, file: &Path, ports: &[u16], epoch: u64) -> Vec<Child> {
    let endpoints: Vec<String> = ports
        .iter()
        .map(|p| format!("quic/127.0.0.1:{p}?rel=1;mixed_rel=1"))
        .collect();
    let mut agents = Vec::new();
    for (k, port) in ports.iter().enumerate() {
        let id = k as u32 + 1;
        let t = make_cert(
            dir,
            "formation-ca",
            &format!("uav-{id}"),
            &format!("uav-{id}"),
        );
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_skein-runtime"));
        cmd.arg("agent")
            .arg(file)
            .args(["--uav", &id.to_string(), "--key"])
            .arg(dir.join("formation.key"))
            .arg("--out")
            .arg(dir.join(format!("uav-{id}")))
            .args([
                "--listen",
                &format!("quic/127.0.0.1:{port}?rel=1;mixed_rel=1"),
            ])
            .args([
                "--epoch-unix-ns",
                &epoch.to_string(),
                "--duration",
                "35",
                "--settle",
                "15",
            ])
            .args(["--link-profile", "scenario", "--access-control", "--tls-ca"])
            .arg(&t.ca)
            .arg("--tls-cert")
            .arg(&t.cert)
            .arg("--tls-key")
            .arg(&t.key);
        // Each agent connects to the ones before it (a static list, as deployed).
        for e in &endpoints[..k] {
            cmd.args(["--connect", e]);
        }
        agents.push(cmd.spawn().unwrap());
    }
    agents
}

/// Publishes frames signed with the formation's key under UAV 2's key
/// expression for 30 s, 50 a second; returns how many.
fn forge(forged: &zenoh::pubsub::Publisher<'_>, codec: &Codec) -> u64 {
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed() < Duration::from_secs(30) {
        let t = start.elapsed().as_secs_f64();
        let frame = codec.encode(&Envelope {
            header: Header {
                sender: 2,
                seq: ROGUE_SEQ + sent,
                stamp_s: t,
                kind: MessageKind::Trigger,
            },
            payload: Payload::from_bytes(&[0u8; skein_wire::PAPER_PAYLOAD_BYTES]).unwrap(),
        });
        if sent == 0 {
            // HMAC alone takes it for UAV 2's: only the access control stops it.
            let mut rx = skein_wire::Receiver::new(codec.clone());
            assert_eq!(rx.accept(&frame).unwrap().header.sender, 2);
        }
        forged.put(frame).wait().unwrap();
        sent += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    sent
}

/// The ring's worst steady-state error and how many forged frames (UAV 2's,
/// numbered from ROGUE_SEQ) any agent accepted.
fn results(dir: &Path) -> (f64, usize) {
    let mut worst = 0.0f64;
    let mut forged_accepted = 0;
    for id in 1..=5u32 {
        let d = dir.join(format!("uav-{id}"));
        let s: Value = read_json(&d.join("summary.json"));
        assert_eq!(s["status"], "completed");
        worst = worst.max(s["uavs"][0]["formation_error_ss_max_m"].as_f64().unwrap());
        let rx = std::fs::read_to_string(d.join("received.csv")).unwrap();
        forged_accepted += rx
            .lines()
            .skip(1)
            .filter(|l| {
                let f: Vec<&str> = l.split(',').collect();
                f[2] == "2" && f[3].parse::<u64>().is_ok_and(|q| q >= ROGUE_SEQ)
            })
            .count();
        let r: Value = read_json(&d.join("runtime.json"));
        assert!(
            r["accepted"].as_u64().unwrap() > 100,
            "UAV {id} heard its neighbour: {r}"
        );
    }
    (worst, forged_accepted)
}

#[test]
fn mutual_tls_and_access_control_keep_the_formation_to_itself() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("tls");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    make_ca(&dir, "formation-ca");
    make_ca(&dir, "other-ca");
    let file = scenario("ring5-hover-self.toml");
    let sc = skein_io::load_scenario(&file).unwrap();
    let key_hex = "7c1e2d3a4b5c6d7e8f9001122334455667788990aabbccddeeff001122334455";
    std::fs::write(dir.join("formation.key"), format!("{key_hex}\n")).unwrap();
    let ports: Vec<u16> = (0..5).map(|_| free_loopback_port().unwrap()).collect();
    let endpoints: Vec<String> = ports
        .iter()
        .map(|p| format!("quic/127.0.0.1:{p}?rel=1;mixed_rel=1"))
        .collect();
    let epoch = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
        + 7_000_000_000;
    let agents = spawn_agents(&dir, &file, &ports, epoch);
    // The stranger: a certificate for "uav-3" from another authority.
    let stranger_tls = make_cert(&dir, "other-ca", "uav-3", "stranger");
    let stranger = session(stranger_tls, &endpoints);
    let all = format!(
        "skein/{}/uav/*/state",
        skein_runtime::network::formation_chunk(&sc.name)
    );
    let (_s0, stranger_heard) = counter(&stranger, all);
    // The rogue member: UAV 4's certificate and the formation's key.
    let rogue_tls = make_cert(&dir, "formation-ca", "uav-4", "rogue");
    let rogue = session(rogue_tls, &endpoints);
    // Its declarations go out once its sessions are open (the agents start
    // listening a moment after they are spawned).
    let deadline = Instant::now() + Duration::from_secs(15);
    while rogue.info().peers_zid().wait().count() < 5 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let (_s1, rogue_heard_1) = counter(&rogue, state_key(&sc.name, 1));
    let (_s2, rogue_heard_3) = counter(&rogue, state_key(&sc.name, 3));
    let forged = rogue
        .declare_publisher(state_key(&sc.name, 2))
        .wait()
        .unwrap();
    let codec = Codec::new(
        formation_id(&sc.name),
        &skein_runtime::keys::parse_hex_key(key_hex).unwrap(),
    )
    .unwrap();
    let sent = forge(&forged, &codec);
    // The member's sessions were open (its certificate is valid); the stranger's not.
    let rogue_peers = rogue.info().peers_zid().wait().count();
    let stranger_peers = stranger.info().peers_zid().wait().count();
    for mut a in agents {
        assert!(a.wait().unwrap().success());
    }
    let (worst, forged_accepted) = results(&dir);
    eprintln!(
        "ring over mutual TLS with access control: steady-state max {worst:.4} m; the rogue, with \
         sessions to {rogue_peers} agents, sent {sent} forged frames, {forged_accepted} reached an \
         agent; it heard UAV 3 {} times and UAV 1 {} times; the stranger, with {stranger_peers} \
         sessions, heard {}",
        rogue_heard_3.load(Ordering::SeqCst),
        rogue_heard_1.load(Ordering::SeqCst),
        stranger_heard.load(Ordering::SeqCst)
    );
    // The bound for a correct deployment; measured 0.0119 m (docs/runtime.md).
    assert!(worst < 0.05, "{worst}");
    assert!(sent > 1000);
    assert_eq!(
        forged_accepted, 0,
        "forged frames under UAV 2's key got through"
    );
    assert_eq!(
        rogue_peers, 5,
        "the member's certificate is valid: it is connected"
    );
    // What UAV 4 may hear, it hears: asserted for the real UAV 4 (its
    // received.csv, in `results`). The rogue's own subscription to UAV 3 is only
    // reported: in 2 of 7 runs Zenoh never served it (0 frames; a declaration race
    // not resolved here, docs/runtime.md).
    assert_eq!(
        rogue_heard_1.load(Ordering::SeqCst),
        0,
        "but nothing UAV 4 may not hear"
    );
    assert_eq!(stranger_peers, 0, "the stranger has a session");
    assert_eq!(
        stranger_heard.load(Ordering::SeqCst),
        0,
        "the stranger heard the formation"
    );
}
