//! Clocks that need not agree. Every agent exchanges small signed clock frames
//! with the UAVs it talks to (in- and out-neighbours), NTP's symmetric mode over
//! Zenoh: each frame carries its send time and, for every peer heard since the
//! last one, that peer's send time and this agent's receive time. From the four
//! timestamps of a round trip a peer's clock offset and the round trip time follow
//! (`offset = ((T2 − T1) + (T3 − T4)) / 2`); the estimate kept is the offset of the
//! sample with the shortest round trip among the last [`WINDOW`] (NTP's clock
//! filter: the least-delayed sample has the least asymmetry).
//!
//! The formation's time is agreed by average consensus on corrections: each agent
//! moves its correction `c_i` towards `θ_ij + c_j` for its peers (θ_ij the offset
//! of j's clock from i's), so at the fixed point `clock_i + c_i` is the same on
//! every agent of a connected formation (the mean of their clocks). The agent runs
//! its simulation on `host clock + c_i`: stamps, promises, the leader's reference
//! and the detection of denial all live on the agreed time. Pure: times come in as
//! arguments (docs/runtime.md, "Clocks").

use skein_law::{DecodeError, Payload, PayloadReader, PayloadWriter};
use std::collections::{BTreeMap, VecDeque};

/// Samples kept per peer for the minimum-delay filter.
pub const WINDOW: usize = 128;
/// The most echoes one frame carries (the payload's 256 bytes).
pub const MAX_ECHOES: usize = 8;
/// An echo's `offset_ns` when the sender has no estimate of that peer yet.
const NO_ESTIMATE: i64 = i64::MIN;
/// The consensus gain per update (of the mean disagreement with the peers).
const GAIN: f64 = 0.5;

/// One peer's frame seen: its send time, and our receive time (both ns, each on
/// its own host clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Echo {
    pub peer: u32,
    pub peer_sent_ns: i64,
    pub received_ns: i64,
    /// The sender's estimate of that peer's clock minus its own (ns), so that the
    /// two ends of a link use one antisymmetric offset ([`ClockSync`]).
    pub offset_ns: i64,
}

/// A clock frame's contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClockMessage {
    /// Its send time on the sender's host clock (ns since the Unix epoch).
    pub sent_ns: i64,
    /// The sender's current correction (ns).
    pub correction_ns: i64,
    pub echoes: Vec<Echo>,
}

impl ClockMessage {
    pub fn encode(&self) -> Result<Payload, DecodeError> {
        let mut w = PayloadWriter::new();
        w.u64(self.sent_ns as u64)
            .u64(self.correction_ns as u64)
            .u8(self.echoes.len() as u8);
        for e in &self.echoes {
            w.u32(e.peer)
                .u64(e.peer_sent_ns as u64)
                .u64(e.received_ns as u64)
                .u64(e.offset_ns as u64);
        }
        w.finish()
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut r = PayloadReader::new(bytes);
        let sent_ns = r.u64()? as i64;
        let correction_ns = r.u64()? as i64;
        let n = r.u8()? as usize;
        let mut echoes = Vec::with_capacity(n.min(MAX_ECHOES));
        for _ in 0..n {
            echoes.push(Echo {
                peer: r.u32()?,
                peer_sent_ns: r.u64()? as i64,
                received_ns: r.u64()? as i64,
                offset_ns: r.u64()? as i64,
            });
        }
        r.finish()?;
        Ok(Self {
            sent_ns,
            correction_ns,
            echoes,
        })
    }
}

/// One round trip: the peer's clock minus ours, and the round trip's network time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub offset_ns: f64,
    pub rtt_ns: f64,
}

#[derive(Debug, Clone, Default)]
struct Peer {
    samples: VecDeque<Sample>,
    total_samples: u64,
    correction_ns: f64,
    /// Their estimate of our clock minus theirs.
    their_estimate_ns: Option<f64>,
    /// Their latest frame, to echo in our next one.
    pending: Option<Echo>,
}

impl Peer {
    fn estimate(&self) -> Option<Sample> {
        self.samples
            .iter()
            .copied()
            .min_by(|a, b| a.rtt_ns.total_cmp(&b.rtt_ns))
    }

    /// The link's offset as both ends agree on it: the mean of our estimate and
    /// the negated one of theirs (without it the two ends' errors would not cancel
    /// and the formation's agreed time would drift by their sum at every update).
    fn link_offset_ns(&self) -> Option<f64> {
        let ours = self.estimate()?.offset_ns;
        Some(
            self.their_estimate_ns
                .map_or(ours, |theirs| (ours - theirs) / 2.0),
        )
    }
}

/// What an agent knows of its peers' clocks (runtime.json's `clock.peers`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PeerEstimate {
    /// The peer's host clock minus this agent's (ms).
    pub offset_ms: f64,
    /// The round trip of the sample it comes from (ms).
    pub rtt_ms: f64,
    pub samples: u64,
}

/// An agent's clock synchronisation with its peers.
#[derive(Debug, Clone)]
pub struct ClockSync {
    me: u32,
    peers: BTreeMap<u32, Peer>,
    correction_ns: f64,
}

impl ClockSync {
    pub fn new(me: u32, peers: impl IntoIterator<Item = u32>) -> Self {
        Self {
            me,
            peers: peers
                .into_iter()
                .filter(|&p| p != me)
                .map(|p| (p, Peer::default()))
                .collect(),
            correction_ns: 0.0,
        }
    }

    /// A frame from `peer`, received at `received_ns` on this host's clock.
    pub fn receive(&mut self, peer: u32, msg: &ClockMessage, received_ns: i64) {
        let me = self.me;
        let Some(p) = self.peers.get_mut(&peer) else {
            return;
        };
        p.correction_ns = msg.correction_ns as f64;
        p.pending = Some(Echo {
            peer,
            peer_sent_ns: msg.sent_ns,
            received_ns,
            offset_ns: NO_ESTIMATE,
        });
        if let Some(e) = msg.echoes.iter().find(|e| e.peer == me) {
            p.their_estimate_ns = (e.offset_ns != NO_ESTIMATE).then_some(e.offset_ns as f64);
            // T1: our send, T2: their receive, T3: their send, T4: our receive.
            let (t1, t2, t3, t4) = (
                e.peer_sent_ns as f64,
                e.received_ns as f64,
                msg.sent_ns as f64,
                received_ns as f64,
            );
            let rtt_ns = (t4 - t1) - (t3 - t2);
            if rtt_ns >= 0.0 {
                if p.samples.len() == WINDOW {
                    p.samples.pop_front();
                }
                p.samples.push_back(Sample {
                    offset_ns: ((t2 - t1) + (t3 - t4)) / 2.0,
                    rtt_ns,
                });
                p.total_samples += 1;
            }
        }
    }

    /// The frame to send now (`now_ns` on this host's clock), echoing what came in
    /// since the last one; then one consensus step on the correction.
    pub fn outgoing(&mut self, now_ns: i64) -> ClockMessage {
        let echoes = self
            .peers
            .values_mut()
            .filter_map(|p| {
                let estimate = p
                    .estimate()
                    .map_or(NO_ESTIMATE, |s| s.offset_ns.round() as i64);
                p.pending.take().map(|e| Echo {
                    offset_ns: estimate,
                    ..e
                })
            })
            .take(MAX_ECHOES)
            .collect();
        let msg = ClockMessage {
            sent_ns: now_ns,
            correction_ns: self.correction_ns.round() as i64,
            echoes,
        };
        self.update();
        msg
    }

    /// c ← c + κ · mean over peers with an estimate of (θ_j + c_j − c).
    fn update(&mut self) {
        let c = self.correction_ns;
        let (sum, n) = self
            .peers
            .values()
            .filter_map(|p| p.link_offset_ns().map(|o| o + p.correction_ns - c))
            .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
        if n > 0 {
            self.correction_ns += GAIN * sum / n as f64;
        }
    }

    /// The correction to add to this host's clock for the formation's time (ns).
    pub fn correction_ns(&self) -> f64 {
        self.correction_ns
    }

    /// Whether every peer has given at least `n` samples.
    pub fn has_samples(&self, n: u64) -> bool {
        self.peers.values().all(|p| p.total_samples >= n)
    }

    /// The current estimate of each peer's clock.
    pub fn estimates(&self) -> BTreeMap<u32, PeerEstimate> {
        self.peers
            .iter()
            .filter_map(|(&id, p)| {
                p.estimate().map(|s| {
                    (
                        id,
                        PeerEstimate {
                            offset_ms: s.offset_ns * 1e-6,
                            rtt_ms: s.rtt_ns * 1e-6,
                            samples: p.total_samples,
                        },
                    )
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Agents with host clocks `offsets_ns` off true time, on a graph of
    /// bidirectional `edges`, exchanging a frame each way every `period_ns` with
    /// one-way delays drawn by `delay(k)`; returns them after `rounds`.
    fn simulate(
        offsets_ns: &[i64],
        edges: &[(usize, usize)],
        rounds: usize,
        delay: impl Fn(usize) -> i64,
    ) -> Vec<ClockSync> {
        let n = offsets_ns.len();
        let peers = |i: usize| {
            edges
                .iter()
                .filter_map(move |&(a, b)| match () {
                    _ if a == i => Some(b as u32),
                    _ if b == i => Some(a as u32),
                    _ => None,
                })
                .collect::<Vec<_>>()
        };
        let mut s: Vec<ClockSync> = (0..n).map(|i| ClockSync::new(i as u32, peers(i))).collect();
        let mut k = 0;
        for round in 0..rounds {
            let t = round as i64 * 20_000_000;
            // Each agent sends at a slightly different true time.
            for i in 0..n {
                let sent_true = t + i as i64 * 1_000_000;
                let msg = s[i].outgoing(sent_true + offsets_ns[i]);
                for j in peers(i) {
                    let j = j as usize;
                    k += 1;
                    let arrival_true = sent_true + delay(k);
                    s[j].receive(i as u32, &msg, arrival_true + offsets_ns[j]);
                }
            }
        }
        s
    }

    #[test]
    fn offsets_are_estimated_and_the_formation_agrees_on_time() {
        // A ring of five, host 3 a second behind, one-way delays 20–40 ms, uneven.
        let offsets = [0, 3_000_000, 0, -1_000_000_000, 7_000_000];
        let ring = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0)];
        // Uniform in [20, 40) ms (splitmix64 of the frame's number).
        let delay = |k: usize| {
            let mut z = (k as u64).wrapping_add(0x9e37_79b9_7f4a_7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            20_000_000 + ((z ^ (z >> 31)) % 20_000_000) as i64
        };
        let s = simulate(&offsets, &ring, 300, delay);
        let mut worst_ms: f64 = 0.0;
        for (i, si) in s.iter().enumerate() {
            for (&j, e) in &si.estimates() {
                let truth_ms = (offsets[j as usize] - offsets[i]) as f64 * 1e-6;
                worst_ms = worst_ms.max((e.offset_ms - truth_ms).abs());
                assert!(
                    (e.offset_ms - truth_ms).abs() < 1.5,
                    "{i} of {j}: {} ms vs {truth_ms} ms",
                    e.offset_ms
                );
            }
        }
        // The agreed time: clock_i + c_i equal on every agent, to within 1 ms.
        let agreed: Vec<f64> = s
            .iter()
            .zip(offsets)
            .map(|(si, o)| o as f64 + si.correction_ns())
            .collect();
        let spread = agreed.iter().cloned().fold(f64::MIN, f64::max)
            - agreed.iter().cloned().fold(f64::MAX, f64::min);
        // No drift: the agreed time is the mean of the clocks, to within 1.5 ms.
        let mean_clock = offsets.iter().sum::<i64>() as f64 / offsets.len() as f64;
        let mean_agreed = agreed.iter().sum::<f64>() / agreed.len() as f64;
        assert!(
            (mean_agreed - mean_clock).abs() < 1.5e6,
            "{mean_agreed} vs {mean_clock}"
        );
        eprintln!(
            "worst offset error {worst_ms:.3} ms, agreed-time spread {:.3} ms",
            spread * 1e-6
        );
        assert!(spread < 1.5e6, "spread {spread} ns: {agreed:?}");
    }

    #[test]
    fn a_frame_round_trips_and_garbage_is_refused() {
        let m = ClockMessage {
            sent_ns: 1_700_000_000_123_456_789,
            correction_ns: -200_000_000,
            echoes: vec![Echo {
                peer: 4,
                peer_sent_ns: 1,
                received_ns: -2,
                offset_ns: NO_ESTIMATE,
            }],
        };
        let p = m.encode().unwrap();
        assert_eq!(ClockMessage::decode(p.as_bytes()).unwrap(), m);
        assert!(ClockMessage::decode(&p.as_bytes()[..p.len() - 1]).is_err());
        let mut long = p.as_bytes().to_vec();
        long.push(0);
        assert!(ClockMessage::decode(&long).is_err());
    }
}
