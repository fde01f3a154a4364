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
        let list = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
        if !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", list(&self.connect))?;
        }
        Ok(c)
    }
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

/// A TCP port on the loopback interface that was free a moment ago.
pub fn free_loopback_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}

#[cfg(test)]
mod tests {
    use super::*;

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
        };
        let c = o.config().unwrap();
        let text = format!("{c}");
        assert!(text.contains("7999") && text.contains("7998"), "{text}");
    }
}
