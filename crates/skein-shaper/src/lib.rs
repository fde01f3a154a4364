//! The namespace harness's link shaper, as a pure core: which packets a host's
//! egress drops, duplicates and delays, by destination, with exactly the link
//! model the simulator uses ([`skein_net::LinkModel`], through
//! [`skein_net::SimNetwork`]): so a scenario's `[network]` impairments and the
//! shaped real network are one model. The binary (`skein-shaper`, Linux) holds
//! each packet's NFQUEUE verdict until this core releases it.
//!
//! Pure: time comes in as an argument (seconds since the shaper started); no
//! clocks, sockets or printing here.

use serde::{Deserialize, Serialize};
use skein_net::{GilbertElliott, LinkModel, LinkOutcome, SimNetwork};
use std::collections::{BTreeMap, HashMap};
use std::net::Ipv4Addr;

/// One directed link's impairments, as the harness's configuration file writes
/// them. Delay: `delay_ms` plus a uniform draw in `[0, jitter_ms]` per packet
/// (independent per packet, so packets closer together than the jitter can
/// reorder; "30 ± 10 ms" is `delay_ms = 20, jitter_ms = 20`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSpec {
    pub delay_ms: f64,
    pub jitter_ms: f64,
    /// Independent loss probability per packet, [0, 1].
    pub loss: f64,
    /// Gilbert–Elliott bursty loss on top of `loss`.
    pub burst: Option<BurstSpec>,
    /// Probability that a packet is sent twice.
    pub duplicate: f64,
    /// Probability that a packet is held back a further `reorder_delay_ms`.
    pub reorder: f64,
    pub reorder_delay_ms: f64,
}

/// Two-state bursty loss, switching per packet (see [`GilbertElliott`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BurstSpec {
    pub p_good_to_bad: f64,
    pub p_bad_to_good: f64,
    pub loss_bad: f64,
}

/// A host's shaping: a default for every destination and per-destination overrides.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShaperConfig {
    /// The destinations shaped (IPv4); a packet to any other address passes at once.
    pub destinations: Vec<Ipv4Addr>,
    #[serde(default)]
    pub default: LinkSpec,
    /// Per destination (its address as the key), replacing `default`.
    #[serde(default)]
    pub links: BTreeMap<Ipv4Addr, LinkSpec>,
    #[serde(default)]
    pub seed: u64,
}

impl LinkSpec {
    /// The simulator's model of this link; an error names the field.
    pub fn model(&self) -> Result<LinkModel, String> {
        let ms = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v * 1e-3)
            } else {
                Err(format!("`{name}` must be a finite number ≥ 0, got {v}"))
            }
        };
        let p = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(format!("`{name}` must be a probability in [0, 1], got {v}"))
            }
        };
        let burst = match self.burst {
            None => None,
            Some(b) => Some(GilbertElliott {
                p_good_to_bad: p("burst.p_good_to_bad", b.p_good_to_bad)?,
                p_bad_to_good: p("burst.p_bad_to_good", b.p_bad_to_good)?,
                loss_bad: p("burst.loss_bad", b.loss_bad)?,
            }),
        };
        Ok(LinkModel {
            latency_s: ms("delay_ms", self.delay_ms)?,
            jitter_s: ms("jitter_ms", self.jitter_ms)?,
            loss: p("loss", self.loss)?,
            burst,
            duplicate: p("duplicate", self.duplicate)?,
            reorder: p("reorder", self.reorder)?,
            reorder_delay_s: ms("reorder_delay_ms", self.reorder_delay_ms)?,
        })
    }

    /// The long-run loss fraction this link applies.
    pub fn mean_loss(&self) -> f64 {
        let burst = self.burst.map_or(0.0, |b| {
            b.loss_bad * b.p_good_to_bad / (b.p_good_to_bad + b.p_bad_to_good)
        });
        1.0 - (1.0 - self.loss) * (1.0 - burst)
    }
}

/// What the shaper did on one destination.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LinkCounts {
    pub packets: u64,
    pub dropped: u64,
    pub duplicated: u64,
}

/// What became of a packet handed to [`Shaper::offer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    /// Not to a shaped destination: accept it now.
    Pass,
    /// Lost on its link: drop it now.
    Drop,
    /// Held: [`Shaper::due`] releases it (`copies` times: 2 for a duplicate).
    Held { copies: u32 },
}

/// A release: the packet `id`, and whether this is a second copy of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Release {
    pub id: u64,
    pub copy: bool,
}

/// One host's egress shaping.
#[derive(Debug, Clone)]
pub struct Shaper {
    node_of: HashMap<Ipv4Addr, usize>,
    destinations: Vec<Ipv4Addr>,
    net: SimNetwork<u64>,
    counts: Vec<LinkCounts>,
    released: HashMap<u64, u32>,
}

impl Shaper {
    /// Node 0 is this host, node k + 1 its k-th destination; each link has its own
    /// seeded stream (as in the simulator).
    pub fn new(cfg: &ShaperConfig) -> Result<Self, String> {
        let mut links = Vec::new();
        let mut node_of = HashMap::new();
        for (k, &dst) in cfg.destinations.iter().enumerate() {
            if node_of.insert(dst, k + 1).is_some() {
                return Err(format!("destination {dst} is listed twice"));
            }
            let spec = cfg.links.get(&dst).unwrap_or(&cfg.default);
            let model = spec.model().map_err(|e| format!("link to {dst}: {e}"))?;
            links.push((0, k + 1, model));
        }
        if let Some(a) = cfg.links.keys().find(|a| !node_of.contains_key(a)) {
            return Err(format!("links: {a} is not among the destinations"));
        }
        Ok(Self {
            node_of,
            destinations: cfg.destinations.clone(),
            net: SimNetwork::new(cfg.destinations.len() + 1, &links, cfg.seed),
            counts: vec![LinkCounts::default(); cfg.destinations.len()],
            released: HashMap::new(),
        })
    }

    /// Packet `id` to `dst` leaves this host at `now_s`.
    pub fn offer(&mut self, now_s: f64, id: u64, dst: Ipv4Addr) -> Fate {
        let Some(&node) = self.node_of.get(&dst) else {
            return Fate::Pass;
        };
        let before = self.net.in_flight();
        let c = &mut self.counts[node - 1];
        c.packets += 1;
        match self.net.relay(now_s, 0, node, &id) {
            Some(LinkOutcome::Delivered) => {
                let copies = (self.net.in_flight() - before) as u32;
                if copies > 1 {
                    c.duplicated += 1;
                }
                Fate::Held { copies }
            }
            _ => {
                c.dropped += 1;
                Fate::Drop
            }
        }
    }

    /// The packets due by `now_s`, in release order.
    pub fn due(&mut self, now_s: f64) -> Vec<Release> {
        self.net
            .arrivals(now_s)
            .into_iter()
            .map(|(_, id)| {
                let n = self.released.entry(id).or_insert(0);
                *n += 1;
                let copy = *n > 1;
                Release { id, copy }
            })
            .collect()
    }

    /// Forgets a packet all of whose copies were released.
    pub fn forget(&mut self, id: u64) {
        self.released.remove(&id);
    }

    /// When the next held packet is due.
    pub fn next_due_s(&self) -> Option<f64> {
        self.net.next_arrival_s()
    }

    /// Per destination, what was done.
    pub fn counts(&self) -> BTreeMap<Ipv4Addr, LinkCounts> {
        self.destinations
            .iter()
            .copied()
            .zip(self.counts.iter().copied())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shaper(spec: LinkSpec) -> Shaper {
        Shaper::new(&ShaperConfig {
            destinations: vec![Ipv4Addr::new(10, 77, 0, 2)],
            default: spec,
            links: BTreeMap::new(),
            seed: 5,
        })
        .unwrap()
    }

    const DST: Ipv4Addr = Ipv4Addr::new(10, 77, 0, 2);

    #[test]
    fn delays_are_the_delay_plus_a_uniform_jitter() {
        let mut s = shaper(LinkSpec {
            delay_ms: 20.0,
            jitter_ms: 20.0,
            ..Default::default()
        });
        let mut delays = Vec::new();
        for k in 0..20_000u64 {
            let t = k as f64 * 1e-3;
            assert_eq!(s.offer(t, k, DST), Fate::Held { copies: 1 });
            let at = s.next_due_s().unwrap();
            for r in s.due(at) {
                delays.push((r.id, at));
            }
        }
        // Drain: release times against offer times.
        while let Some(at) = s.next_due_s() {
            for r in s.due(at) {
                delays.push((r.id, at));
            }
        }
        let d: Vec<f64> = delays
            .iter()
            .map(|&(id, at)| at - id as f64 * 1e-3)
            .collect();
        assert_eq!(d.len(), 20_000);
        let min = d.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = d.iter().cloned().fold(0.0, f64::max);
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        assert!(min >= 0.020 - 1e-12 && max <= 0.040 + 1e-12, "{min} {max}");
        assert!((mean - 0.030).abs() < 3e-4, "{mean}");
    }

    #[test]
    fn loss_and_duplication_have_their_rates_and_unknown_hosts_pass() {
        let spec = LinkSpec {
            loss: 0.05,
            burst: Some(BurstSpec {
                p_good_to_bad: 0.01,
                p_bad_to_good: 0.2,
                loss_bad: 0.5,
            }),
            duplicate: 0.02,
            ..Default::default()
        };
        let mut s = shaper(spec);
        let n = 100_000u64;
        for k in 0..n {
            if let Fate::Held { .. } = s.offer(k as f64, k, DST) {
                let copies = s.due(k as f64).len();
                assert!(copies == 1 || copies == 2);
                s.forget(k);
            }
        }
        let c = s.counts()[&DST];
        let loss = c.dropped as f64 / n as f64;
        assert!(
            (loss - spec.mean_loss()).abs() < 0.004,
            "{loss} vs {}",
            spec.mean_loss()
        );
        let dup = c.duplicated as f64 / (n - c.dropped) as f64;
        assert!((dup - 0.02).abs() < 0.003, "{dup}");
        assert_eq!(s.offer(0.0, 1, Ipv4Addr::new(10, 77, 0, 9)), Fate::Pass);
    }

    #[test]
    fn a_bad_configuration_names_the_field() {
        let cfg = ShaperConfig {
            destinations: vec![DST],
            default: LinkSpec {
                loss: 1.5,
                ..Default::default()
            },
            ..Default::default()
        };
        let e = Shaper::new(&cfg).unwrap_err();
        assert!(e.contains("10.77.0.2") && e.contains("`loss`"), "{e}");
        let text = r#"{"destinations": ["10.77.0.2"], "default": {"delay_ms": 5, "jiter_ms": 1}}"#;
        let e = serde_json::from_str::<ShaperConfig>(text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("jiter_ms"), "{e}");
    }
}
