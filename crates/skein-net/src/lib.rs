//! A simulated network: messages sent on directed links arrive after the link's
//! latency unless the link loses them. Every link has its own seeded generator, so
//! adding a link never changes what another link does, and delivery order is
//! deterministic (by arrival time, then by send order).
//!
//! Pure: time comes in as an argument; nothing here reads a clock or a socket.

pub mod attack;

pub use attack::{AttackError, AttackModel, AttackSchedule};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Latency and impairments of one directed link.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkModel {
    pub latency_s: f64,
    /// Extra delay drawn uniformly in [0, jitter_s] per message (it can reorder).
    pub jitter_s: f64,
    /// Probability that a message is lost, independently of the others, [0, 1].
    pub loss: f64,
    /// Bursty loss (Gilbert–Elliott), on top of the independent loss.
    pub burst: Option<GilbertElliott>,
    /// Probability that a message is delivered twice.
    pub duplicate: f64,
    /// Probability that a message is held back by `reorder_delay_s` (arrives out of order).
    pub reorder: f64,
    pub reorder_delay_s: f64,
}

/// Two-state bursty loss: a good and a bad state, switching per message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GilbertElliott {
    /// Probability per message of entering the bad state from the good one.
    pub p_good_to_bad: f64,
    /// Probability per message of leaving the bad state.
    pub p_bad_to_good: f64,
    /// Loss probability in the bad state.
    pub loss_bad: f64,
}

impl GilbertElliott {
    /// Long-run fraction of messages lost to bursts.
    pub fn mean_loss(&self) -> f64 {
        self.loss_bad * self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)
    }
}

#[derive(Debug, Clone)]
struct Link {
    to: usize,
    model: LinkModel,
    rng: ChaCha8Rng,
    /// Gilbert–Elliott state: true while in the bad state.
    bad: bool,
}

/// A message in flight, as the queue orders it: its arrival, its place in
/// sending order (which breaks ties), and the slot of [`SimNetwork`]'s parcels
/// that holds its receiver and payload. The queue's sifts move these 24 bytes,
/// not the payload.
#[derive(Debug, Clone)]
struct InFlight {
    at_s: f64,
    order: u64,
    slot: usize,
}

impl PartialEq for InFlight {
    fn eq(&self, other: &Self) -> bool {
        self.at_s == other.at_s && self.order == other.order
    }
}
impl Eq for InFlight {}
impl PartialOrd for InFlight {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for InFlight {
    // BinaryHeap is a max-heap: reverse so the earliest arrival pops first.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .at_s
            .total_cmp(&self.at_s)
            .then(other.order.cmp(&self.order))
    }
}

/// Which receivers a broadcast will reach, which links lost it and which were jammed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SendReport {
    pub delivered: Vec<usize>,
    pub lost: Vec<usize>,
    /// Links denied by the attack at send time.
    pub jammed: Vec<usize>,
}

/// What became of one message on one link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkOutcome {
    /// Queued for delivery after the link's latency.
    Delivered,
    /// Lost to the link's loss model.
    Lost,
    /// Denied by the attack or by a dead radio at either end.
    Jammed,
}

/// Directed links between nodes `0..n` and the messages in flight on them.
#[derive(Debug, Clone)]
pub struct SimNetwork<M> {
    out_links: Vec<Vec<Link>>,
    in_flight: BinaryHeap<InFlight>,
    /// Receiver and payload of each message in flight, by slot; a delivered
    /// message's slot is reused (`free_slots`).
    parcels: Vec<Option<(usize, M)>>,
    free_slots: Vec<usize>,
    sent: u64,
    attack: AttackSchedule,
    /// Links the attack jams, as (from, to); None: every link.
    attacked_links: Option<std::collections::HashSet<(usize, usize)>>,
    /// Per node: windows during which its radio is dead (sends and hears nothing).
    silent: Vec<Vec<(f64, f64)>>,
}

impl<M: Clone> SimNetwork<M> {
    /// `links` are `(from, to, model)` over node indices; `seed` seeds every link.
    pub fn new(nodes: usize, links: &[(usize, usize, LinkModel)], seed: u64) -> Self {
        let mut out_links: Vec<Vec<Link>> = (0..nodes).map(|_| Vec::new()).collect();
        for &(from, to, model) in links {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            // One stream per directed link.
            rng.set_stream(((from as u64) << 32) | to as u64);
            out_links[from].push(Link {
                to,
                model,
                rng,
                bad: false,
            });
        }
        Self {
            out_links,
            in_flight: BinaryHeap::new(),
            parcels: Vec::new(),
            free_slots: Vec::new(),
            sent: 0,
            attack: AttackSchedule::default(),
            attacked_links: None,
            silent: vec![Vec::new(); nodes],
        }
    }

    /// Radio outages: `(node, start_s, end_s)`, the node neither sends nor receives.
    pub fn with_silences(mut self, windows: &[(usize, f64, f64)]) -> Self {
        for &(node, a, b) in windows {
            self.silent[node].push((a, b));
        }
        self
    }

    /// Whether `node`'s radio is dead at `t_s`.
    pub fn is_silent(&self, node: usize, t_s: f64) -> bool {
        self.silent[node].iter().any(|&(a, b)| t_s >= a && t_s < b)
    }

    /// Jams the network (or only `links`, as (from, to) node pairs) during the
    /// schedule's windows.
    pub fn with_attack(
        mut self,
        attack: AttackSchedule,
        links: Option<Vec<(usize, usize)>>,
    ) -> Self {
        self.attack = attack;
        self.attacked_links = links.map(|l| l.into_iter().collect());
        self
    }

    /// Whether the link from → to is jammed at `t_s`.
    pub fn is_jammed(&self, t_s: f64, from: usize, to: usize) -> bool {
        self.attack.is_attacked(t_s)
            && self
                .attacked_links
                .as_ref()
                .is_none_or(|set| set.contains(&(from, to)))
    }

    pub fn attack(&self) -> &AttackSchedule {
        &self.attack
    }

    /// Broadcasts `msg` from `from` at time `t_s` on all of its outgoing links.
    pub fn broadcast(&mut self, t_s: f64, from: usize, msg: &M) -> SendReport {
        let mut report = SendReport::default();
        for k in 0..self.out_links[from].len() {
            let to = self.out_links[from][k].to;
            match self.transmit(t_s, from, k, msg) {
                LinkOutcome::Delivered => report.delivered.push(to),
                LinkOutcome::Lost => report.lost.push(to),
                LinkOutcome::Jammed => report.jammed.push(to),
            }
        }
        report
    }

    /// Sends `msg` on the one link `from → to` at `t_s`, through the same attack,
    /// outage and impairment models as [`broadcast`](Self::broadcast). The
    /// distributed runtime calls it on the receiving side, with the time a message
    /// came off the real network, to inject the scenario's attacks there. `None`:
    /// there is no such link.
    pub fn relay(&mut self, t_s: f64, from: usize, to: usize, msg: &M) -> Option<LinkOutcome> {
        let k = self.out_links.get(from)?.iter().position(|l| l.to == to)?;
        Some(self.transmit(t_s, from, k, msg))
    }

    /// One message on the `k`-th outgoing link of `from`.
    fn transmit(&mut self, t_s: f64, from: usize, k: usize, msg: &M) -> LinkOutcome {
        let silent = |windows: &[(f64, f64)]| windows.iter().any(|&(a, b)| t_s >= a && t_s < b);
        let to = self.out_links[from][k].to;
        if silent(&self.silent[from]) || silent(&self.silent[to]) || self.is_jammed(t_s, from, to) {
            return LinkOutcome::Jammed;
        }
        let link = &mut self.out_links[from][k];
        let m = link.model;
        let mut lost = m.loss > 0.0 && link.rng.random::<f64>() < m.loss;
        if let Some(ge) = m.burst {
            let flip = link.rng.random::<f64>();
            link.bad = if link.bad {
                flip >= ge.p_bad_to_good
            } else {
                flip < ge.p_good_to_bad
            };
            lost |= link.bad && link.rng.random::<f64>() < ge.loss_bad;
        }
        if lost {
            return LinkOutcome::Lost;
        }
        let copies = if m.duplicate > 0.0 && link.rng.random::<f64>() < m.duplicate {
            2
        } else {
            1
        };
        for _ in 0..copies {
            let mut delay = m.latency_s;
            if m.jitter_s > 0.0 {
                delay += m.jitter_s * link.rng.random::<f64>();
            }
            if m.reorder > 0.0 && link.rng.random::<f64>() < m.reorder {
                delay += m.reorder_delay_s;
            }
            self.sent += 1;
            let parcel = Some((to, msg.clone()));
            let slot = match self.free_slots.pop() {
                Some(slot) => {
                    self.parcels[slot] = parcel;
                    slot
                }
                None => {
                    self.parcels.push(parcel);
                    self.parcels.len() - 1
                }
            };
            self.in_flight.push(InFlight {
                at_s: t_s + delay,
                order: self.sent,
                slot,
            });
        }
        LinkOutcome::Delivered
    }

    /// Removes and returns every message that has arrived by `t_s`, in arrival order.
    pub fn arrivals(&mut self, t_s: f64) -> Vec<(usize, M)> {
        let mut out = Vec::new();
        while self.in_flight.peek().is_some_and(|m| m.at_s <= t_s + 1e-12) {
            let m = self.in_flight.pop().expect("peeked");
            let (to, msg) = self.parcels[m.slot]
                .take()
                .expect("a slot in flight holds its parcel");
            self.free_slots.push(m.slot);
            // A dead radio hears nothing that arrives while it is dead.
            if !self.silent[to]
                .iter()
                .any(|&(a, b)| m.at_s >= a && m.at_s < b)
            {
                out.push((to, msg));
            }
        }
        out
    }

    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// When the next message in flight arrives, if any (for a caller that sleeps
    /// until then: the NFQUEUE shaper of the namespace harness).
    pub fn next_arrival_s(&self) -> Option<f64> {
        self.in_flight.peek().map(|m| m.at_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_arrive_after_the_latency_in_order() {
        let model = LinkModel {
            latency_s: 0.002,
            loss: 0.0,
            ..Default::default()
        };
        let mut net = SimNetwork::new(
            3,
            &[
                (0, 1, model),
                (
                    0,
                    2,
                    LinkModel {
                        latency_s: 0.001,
                        loss: 0.0,
                        ..Default::default()
                    },
                ),
            ],
            1,
        );
        let r = net.broadcast(0.0, 0, &"a");
        assert_eq!(r.delivered, vec![1, 2]);
        net.broadcast(0.0005, 0, &"b");
        assert!(net.arrivals(0.0009).is_empty());
        assert_eq!(net.arrivals(0.0015), vec![(2, "a"), (2, "b")]);
        assert_eq!(net.arrivals(0.01), vec![(1, "a"), (1, "b")]);
        assert_eq!(net.in_flight(), 0);
    }

    #[test]
    fn bursty_loss_has_its_mean_and_comes_in_bursts() {
        let ge = GilbertElliott {
            p_good_to_bad: 0.03,
            p_bad_to_good: 0.07,
            loss_bad: 1.0,
        };
        let model = LinkModel {
            burst: Some(ge),
            ..Default::default()
        };
        let mut net = SimNetwork::new(2, &[(0, 1, model)], 8);
        let lost: Vec<bool> = (0..200_000)
            .map(|k| !net.broadcast(k as f64, 0, &k).lost.is_empty())
            .collect();
        let rate = lost.iter().filter(|&&l| l).count() as f64 / lost.len() as f64;
        assert!(
            (rate - ge.mean_loss()).abs() < 0.02,
            "{rate} vs {}",
            ge.mean_loss()
        );
        // Mean burst length 1/p_bad_to_good ≈ 14 messages, far above independent loss.
        let bursts = lost.windows(2).filter(|w| w[1] && !w[0]).count() as f64;
        let mean_burst = lost.iter().filter(|&&l| l).count() as f64 / bursts;
        assert!(mean_burst > 10.0, "{mean_burst}");
    }

    #[test]
    fn jitter_reorders_and_duplicates_arrive_twice() {
        let model = LinkModel {
            latency_s: 0.001,
            jitter_s: 0.01,
            duplicate: 0.2,
            ..Default::default()
        };
        let mut net = SimNetwork::new(2, &[(0, 1, model)], 2);
        for k in 0..1000u32 {
            net.broadcast(k as f64 * 0.001, 0, &k);
        }
        let got: Vec<u32> = net.arrivals(10.0).into_iter().map(|(_, m)| m).collect();
        assert!(got.len() > 1100 && got.len() < 1300, "{}", got.len());
        assert!(got.windows(2).any(|w| w[1] < w[0]), "no reordering");
    }

    /// Messages taken as they arrive (their slots reused by later sends) come
    /// out as they do when all are taken at the end, each delivered copy once,
    /// to its receiver.
    #[test]
    fn slots_reused_while_others_fly_keep_the_arrival_order() {
        let model = LinkModel {
            latency_s: 0.002,
            jitter_s: 0.02,
            loss: 0.1,
            duplicate: 0.1,
            ..Default::default()
        };
        let links = [(0, 1, model), (0, 2, model), (1, 2, model)];
        let mut polled = SimNetwork::new(3, &links, 5);
        let mut at_end = SimNetwork::new(3, &links, 5);
        let (mut got, mut delivered) = (Vec::new(), 0);
        for k in 0..3000u32 {
            let (t, from) = (k as f64 * 0.001, (k % 2) as usize);
            let report = polled.broadcast(t, from, &k);
            assert_eq!(report, at_end.broadcast(t, from, &k));
            delivered += report.delivered.len();
            got.extend(polled.arrivals(t));
        }
        got.extend(polled.arrivals(100.0));
        let want = at_end.arrivals(100.0);
        assert_eq!(got, want);
        // Duplicates are extra copies of delivered messages.
        assert!(got.len() >= delivered && got.len() < delivered + delivered / 5);
        assert!(polled.parcels.len() < 200, "{} slots", polled.parcels.len());
        assert_eq!(at_end.parcels.len(), want.len());
    }

    #[test]
    fn loss_is_seeded_and_close_to_its_rate() {
        let model = LinkModel {
            latency_s: 0.0,
            loss: 0.3,
            ..Default::default()
        };
        let run = |seed| {
            let mut net = SimNetwork::new(2, &[(0, 1, model)], seed);
            (0..10_000)
                .map(|k| net.broadcast(k as f64, 0, &k).lost.len())
                .collect::<Vec<_>>()
        };
        let a = run(4);
        assert_eq!(a, run(4));
        assert_ne!(a, run(5));
        let rate = a.iter().sum::<usize>() as f64 / a.len() as f64;
        assert!((rate - 0.3).abs() < 0.02, "{rate}");
    }
}
