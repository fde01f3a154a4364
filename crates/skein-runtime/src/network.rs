//! Zenoh configuration and key expressions. Everything a UAV publishes lives under
//! `skein/<formation>/uav/<id>/state`, one frame (docs/wire.md) per message.

use anyhow::{anyhow, Result};

/// How a process joins the Zenoh network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohOptions {
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (Zenoh's own default when empty).
    pub listen: Vec<String>,
    /// Endpoints to connect to, e.g. `tcp/192.168.1.10:7447`.
    pub connect: Vec<String>,
    /// UDP multicast scouting (automatic discovery on the LAN).
    pub multicast_scouting: bool,
    /// Mutual TLS for `quic/` endpoints: this agent's certificate and key, and the
    /// formation's certificate authority every peer's certificate must chain to.
    pub tls: Option<TlsFiles>,
    /// Zenoh's `access_control` section (see [`formation_acl`]).
    pub access_control: Option<serde_json::Value>,
}

/// PEM files of mutual TLS.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    pub ca: std::path::PathBuf,
    pub cert: std::path::PathBuf,
    pub key: std::path::PathBuf,
}

/// What one UAV may do on the formation's network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AclMember {
    pub uav: u32,
    /// The UAVs whose state it listens to (its in-neighbours).
    pub sources: Vec<u32>,
    /// The UAVs it exchanges clock frames with.
    pub clock_peers: Vec<u32>,
}

/// The formation's access control, as every agent's Zenoh enforces it on what
/// its peers send it and what it sends them. The subject of UAV i is the peer
/// whose TLS certificate's common name is `uav-<i>`; UAV i may publish only on
/// its own key expressions (state and clock), declare subscriptions only to its
/// in-neighbours' state and its clock peers' clock frames, and is sent nothing
/// else. Everything not allowed is denied (docs/runtime.md, "TLS and access
/// control").
pub fn formation_acl(formation: &str, members: &[AclMember]) -> serde_json::Value {
    use serde_json::json;
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for m in members {
        let i = m.uav;
        let own = vec![state_key(formation, i), clock_key(formation, i)];
        let mut hears: Vec<String> = m.sources.iter().map(|&j| state_key(formation, j)).collect();
        hears.extend(m.clock_peers.iter().map(|&j| clock_key(formation, j)));
        rules.push(
            json!({"id": format!("publish-{i}"), "messages": ["put"], "flows": ["ingress"],
            "permission": "allow", "key_exprs": own}),
        );
        if !hears.is_empty() {
            rules.push(
                json!({"id": format!("subscribe-{i}"), "messages": ["declare_subscriber"],
                "flows": ["ingress"], "permission": "allow", "key_exprs": hears}),
            );
            rules.push(
                json!({"id": format!("deliver-{i}"), "messages": ["put"], "flows": ["egress"],
                "permission": "allow", "key_exprs": hears}),
            );
        }
        subjects.push(json!({"id": format!("uav-{i}"), "cert_common_names": [format!("uav-{i}")]}));
        let mut r = vec![format!("publish-{i}"), "declarations".to_string()];
        if !hears.is_empty() {
            r.extend([format!("subscribe-{i}"), format!("deliver-{i}")]);
        }
        policies.push(json!({"rules": r, "subjects": [format!("uav-{i}")]}));
    }
    // Every member learns of every other's subscriptions (routing needs them).
    rules.push(
        json!({"id": "declarations", "messages": ["declare_subscriber"], "flows": ["egress"],
        "permission": "allow", "key_exprs": [format!("skein/{}/**", formation_chunk(formation))]}),
    );
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

impl ZenohOptions {
    /// Peer mode; gossip scouting on (peers learn of each other through any peer
    /// they reach), multicast scouting as chosen.
    pub fn config(&self) -> Result<zenoh::Config> {
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| anyhow!("zenoh configuration `{key}` = {value}: {e}"))
        };
        set(&mut c, "mode", "\"peer\"".into())?;
        set(
            &mut c,
            "scouting/multicast/enabled",
            self.multicast_scouting.to_string(),
        )?;
        for e in self.listen.iter().chain(&self.connect) {
            check_endpoint(e, self.tls.is_some())?;
        }
        let list = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
        if !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", list(&self.connect))?;
        }
        // A session handshake lost on a lossy link (UDP carries it without
        // retransmission) is abandoned after 1 s and tried again at once, every
        // 0.5–2 s, for as long as the agent runs (Zenoh's defaults wait 10 s).
        set(&mut c, "transport/unicast/open_timeout", "1000".into())?;
        set(&mut c, "transport/unicast/accept_timeout", "1000".into())?;
        set(&mut c, "connect/timeout_ms", "-1".into())?;
        set(
            &mut c,
            "connect/retry",
            r#"{"period_init_ms": 500, "period_max_ms": 2000, "period_increase_factor": 2}"#.into(),
        )?;
        if let Some(t) = &self.tls {
            for (f, what) in [
                (&t.ca, "--tls-ca"),
                (&t.cert, "--tls-cert"),
                (&t.key, "--tls-key"),
            ] {
                if !f.is_file() {
                    return Err(anyhow!("{what} {}: no such file", f.display()));
                }
            }
            let path = |p: &std::path::Path| {
                serde_json::to_string(&p.display().to_string()).expect("a string")
            };
            // The same certificate and key on both sides of every link.
            for (key, file) in [
                ("root_ca_certificate", &t.ca),
                ("listen_certificate", &t.cert),
                ("listen_private_key", &t.key),
                ("connect_certificate", &t.cert),
                ("connect_private_key", &t.key),
            ] {
                set(&mut c, &format!("transport/link/tls/{key}"), path(file))?;
            }
            set(&mut c, "transport/link/tls/enable_mtls", "true".into())?;
        }
        if let Some(acl) = &self.access_control {
            set(&mut c, "access_control", acl.to_string())?;
        }
        Ok(c)
    }
}

/// Refuses an endpoint the runtime does not fly on: Zenoh 1.10's `tls/` link
/// (TLS over TCP) reads and writes one rustls connection from two threads at once
/// (eclipse-zenoh/zenoh#2557, open), and an agent crashed with SIGILL in 3 of 11
/// runs of the TLS test; its TLS is QUIC's (`quic/`), whose streams are apart.
fn check_endpoint(endpoint: &str, tls: bool) -> Result<()> {
    let scheme = endpoint.split('/').next().unwrap_or_default();
    match scheme {
        "tls" => Err(anyhow!(
            "endpoint `{endpoint}`: the `tls/` transport is refused (Zenoh 1.10's TLS-over-TCP \
             link is unsound, eclipse-zenoh/zenoh#2557, and crashed agents in testing); use \
             `quic/HOST:PORT?rel=1;mixed_rel=1` with --tls-ca/--tls-cert/--tls-key \
             (docs/runtime.md, \"TLS and access control\")"
        )),
        "quic" if !tls => Err(anyhow!(
            "endpoint `{endpoint}`: `quic/` needs the formation's certificates \
             (--tls-ca, --tls-cert, --tls-key)"
        )),
        _ => Ok(()),
    }
}

/// A frame as it came off the network, stamped on arrival.
pub(crate) struct Inbound {
    /// The UAV whose key expression it came on.
    pub key_sender: u32,
    pub frame: Vec<u8>,
    pub arrived: std::time::SystemTime,
}

/// The formation's name as one key-expression chunk: letters, digits, `-`, `_`
/// and `.` kept, anything else (`/`, `*`, `$`, `#`, `?`, spaces) replaced by `_`.
pub fn formation_chunk(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "_".into()
    } else {
        s
    }
}

/// Where UAV `id` of `formation` publishes its messages.
pub fn state_key(formation: &str, id: u32) -> String {
    format!("skein/{}/uav/{id}/state", formation_chunk(formation))
}

/// Where UAV `id` of `formation` publishes its clock frames (crate::clock).
pub fn clock_key(formation: &str, id: u32) -> String {
    format!("skein/{}/uav/{id}/clock", formation_chunk(formation))
}

/// Every UAV's messages of `formation`.
pub fn all_states_key(formation: &str) -> String {
    format!("skein/{}/uav/*/state", formation_chunk(formation))
}

/// The UAV id in a state key, if it is one.
pub fn sender_of_key(key: &str) -> Option<u32> {
    let mut parts = key.split('/');
    match (
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
    ) {
        (Some("skein"), Some(_), Some("uav"), Some(id), Some("state"), None) => id.parse().ok(),
        _ => None,
    }
}

/// A port on the loopback interface that was free for both TCP and UDP a moment
/// ago, chosen below the kernel's ephemeral range: a port the kernel hands out
/// itself (`127.0.0.1:0`) can be given to another socket, a QUIC or TCP client's,
/// before the listener it was chosen for binds it ("Address already in use"
/// seen in the TLS test, where five agents' QUIC listeners and two client
/// sessions start together). Falls back to a kernel-chosen port where the range
/// leaves no room below it.
pub fn free_loopback_port() -> Result<u16> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    const LOWEST: u32 = 10_000;
    let ephemeral_lo = ephemeral_port_range().map_or(32_768, |(lo, _)| u32::from(lo));
    if ephemeral_lo > LOWEST + 1_000 {
        let span = ephemeral_lo - LOWEST;
        // Different processes start at different places, one process walks on
        // from its own start (taken once: a start drawn afresh on every call
        // let two calls of one process land on the same port).
        static START: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
        let start = *START.get_or_init(|| {
            std::process::id().wrapping_mul(7_919).wrapping_add(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.subsec_nanos()),
            )
        });
        for _ in 0..span {
            let n = NEXT.fetch_add(1, Ordering::Relaxed);
            let port = (LOWEST + start.wrapping_add(n) % span) as u16;
            let free = std::net::TcpListener::bind(("127.0.0.1", port)).is_ok()
                && std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok();
            if free {
                return Ok(port);
            }
        }
    }
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}

/// The kernel's ephemeral port range (Linux), where it numbers client sockets.
fn ephemeral_port_range() -> Option<(u16, u16)> {
    let text = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range").ok()?;
    let mut it = text.split_whitespace().map(|x| x.parse::<u16>().ok());
    Some((it.next()??, it.next()??))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each port is free for TCP and UDP and lies below the ephemeral range,
    /// and a process asking again gets another one.
    #[test]
    fn free_ports_are_free_for_both_protocols_and_outside_the_ephemeral_range() {
        let (lo, _) = ephemeral_port_range().expect("a Linux port range");
        let ports: Vec<u16> = (0..20).map(|_| free_loopback_port().unwrap()).collect();
        for &p in &ports {
            assert!(p < lo, "{p} is in the ephemeral range from {lo}");
            std::net::TcpListener::bind(("127.0.0.1", p)).unwrap();
            std::net::UdpSocket::bind(("127.0.0.1", p)).unwrap();
        }
        let mut unique = ports.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), ports.len(), "{ports:?}");
    }

    #[test]
    fn tls_over_tcp_is_refused_and_quic_needs_certificates() {
        let opts = |e: &str, tls: bool| ZenohOptions {
            listen: vec![e.into()],
            connect: Vec::new(),
            multicast_scouting: false,
            tls: tls.then(|| TlsFiles {
                ca: "/nonexistent/ca.pem".into(),
                cert: "/nonexistent/c.pem".into(),
                key: "/nonexistent/k.pem".into(),
            }),
            access_control: None,
        };
        let err = |e: &str, tls: bool| opts(e, tls).config().unwrap_err().to_string();
        assert!(err("tls/127.0.0.1:7447", true).contains("zenoh#2557"));
        assert!(err("quic/127.0.0.1:7447", false).contains("--tls-ca"));
        // With certificates named, a quic/ endpoint passes (to the file check).
        assert!(err("quic/127.0.0.1:7447", true).contains("--tls-ca /nonexistent/ca.pem"));
        assert!(opts("udp/127.0.0.1:7447?rel=1;mixed_rel=1", false)
            .config()
            .is_ok());
    }

    #[test]
    fn keys_are_well_formed() {
        assert_eq!(
            state_key("pair-hover-self", 2),
            "skein/pair-hover-self/uav/2/state"
        );
        assert_eq!(state_key("a/b *c", 0), "skein/a_b__c/uav/0/state");
        assert_eq!(all_states_key(""), "skein/_/uav/*/state");
        for name in ["pair", "x/y", "**", "$*#?"] {
            let k = state_key(name, 7);
            zenoh::key_expr::KeyExpr::try_from(k.clone()).unwrap();
            assert_eq!(sender_of_key(&k), Some(7));
        }
        assert_eq!(sender_of_key("skein/f/uav/x/state"), None);
        assert_eq!(sender_of_key("skein/f/uav/1/state/more"), None);
    }

    #[test]
    fn config_has_the_chosen_endpoints() {
        let o = ZenohOptions {
            listen: vec!["tcp/127.0.0.1:7999".into()],
            connect: vec!["tcp/127.0.0.1:7998".into()],
            multicast_scouting: false,
            tls: None,
            access_control: None,
        };
        let c = o.config().unwrap();
        let text = format!("{c}");
        assert!(text.contains("7999") && text.contains("7998"), "{text}");
    }

    #[test]
    fn the_formation_acl_is_a_valid_zenoh_configuration() {
        let members: Vec<AclMember> = (1..=3)
            .map(|i| AclMember {
                uav: i,
                sources: vec![if i == 1 { 3 } else { i - 1 }],
                clock_peers: (1..=3).filter(|&j| j != i).collect(),
            })
            .collect();
        let o = ZenohOptions {
            listen: vec![],
            connect: vec![],
            multicast_scouting: false,
            tls: None,
            access_control: Some(formation_acl("ring", &members)),
        };
        let text = format!("{}", o.config().unwrap());
        assert!(
            text.contains("uav-2") && text.contains("skein/ring/uav/1/state"),
            "{text}"
        );
    }
}
