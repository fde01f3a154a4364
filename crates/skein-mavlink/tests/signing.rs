//! MAVLink 2 signing on a real UDP link: a signed link talks to a peer with the
//! same key, and refuses unsigned frames and frames signed with another key.

use mavlink::dialects::common::MavMessage;
use mavlink::MavConnection;
use skein_mavlink::link::{header, open, Signing};
use skein_mavlink::messages::companion_heartbeat;
use std::time::Duration;

mod common;

use common::free_port;

fn key(byte: u8) -> Option<Signing> {
    Some(Signing {
        secret_key: [byte; 32],
        link_id: 1,
    })
}

/// How many of 5 heartbeats from a client with `client` signing reach a server
/// with `server` signing.
fn heard(server: Option<Signing>, client: Option<Signing>) -> usize {
    let port = free_port();
    let (_srv, rx) = open(&format!("udpin:127.0.0.1:{port}"), server).unwrap();
    let (cli, _) = open(&format!("udpout:127.0.0.1:{port}"), client).unwrap();
    for _ in 0..5 {
        cli.send(&header(200), &MavMessage::HEARTBEAT(companion_heartbeat()))
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    rx.try_iter()
        .filter(|m| matches!(m.message, MavMessage::HEARTBEAT(_)))
        .count()
}

#[test]
fn signed_links_talk_only_with_the_same_key() {
    assert_eq!(heard(None, None), 5, "unsigned to unsigned");
    assert_eq!(heard(key(7), key(7)), 5, "same key");
    assert_eq!(heard(key(7), key(8)), 0, "another key");
    assert_eq!(heard(key(7), None), 0, "unsigned to a signed link");
}

#[test]
fn signing_key_files_are_checked() {
    let dir = std::env::temp_dir().join(format!("skein-mavkey-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.key");
    std::fs::write(&good, format!("{}\n", "0a".repeat(32))).unwrap();
    assert_eq!(
        skein_mavlink::link::read_signing_key(&good).unwrap(),
        [10u8; 32]
    );
    let short = dir.join("short.key");
    std::fs::write(&short, "0a0b").unwrap();
    let e = skein_mavlink::link::read_signing_key(&short).unwrap_err();
    assert!(e.contains("64 hexadecimal digits"), "{e}");
    let bad = dir.join("bad.key");
    std::fs::write(&bad, "zz".repeat(32)).unwrap();
    assert!(skein_mavlink::link::read_signing_key(&bad)
        .unwrap_err()
        .contains("character 0"));
}
