//! The agent's side of the clock synchronisation ([`crate::clock`]): its host
//! clock (with an injected offset, for tests), its signed clock frames on Zenoh,
//! the correction in effect and how a new one is slewed into the real-time loop.

use crate::clock::{ClockMessage, ClockSync};
use crate::network::Inbound;
use crate::realtime::Pacer;
use anyhow::{anyhow, Result};
use skein_law::{Envelope, Header, MessageKind};
use skein_wire::{Codec, Receiver};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use zenoh::Wait;

/// Clock frames before the epoch: one every 20 ms.
const PRE_EPOCH_PERIOD: Duration = Duration::from_millis(20);
/// The most a correction moves the real-time loop per exchange (10 per second
/// during the run: 5 ms/s, a 0.5 % rate change).
const MAX_SLEW_NS: f64 = 500_000.0;
/// Corrections smaller than this are not slewed in (the estimate's noise).
const SLEW_DEADBAND_NS: f64 = 50_000.0;

/// Nanoseconds since the Unix epoch of a system time.
fn unix_ns(t: SystemTime) -> i64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// One agent's clock.
pub(crate) struct AgentClock {
    /// Fault injection: the host clock reads this far off (ns).
    offset_ns: i64,
    sync: ClockSync,
    codec: Codec,
    receiver: Receiver,
    uav: u32,
    seq_base: u64,
    seq: u64,
    /// The correction the simulation's time runs on now (ns).
    applied_ns: f64,
    pub sent: u64,
    pub accepted: u64,
    pub rejected: u64,
}

impl AgentClock {
    pub fn new(uav: u32, peers: &[u32], codec: &Codec, offset_ns: i64, seq_base: u64) -> Self {
        Self {
            offset_ns,
            sync: ClockSync::new(uav, peers.iter().copied()),
            codec: codec.clone(),
            receiver: Receiver::new(codec.clone()),
            uav,
            seq_base,
            seq: 0,
            applied_ns: 0.0,
            sent: 0,
            accepted: 0,
            rejected: 0,
        }
    }

    /// This host's clock now (ns since the Unix epoch, as it reads).
    pub fn host_now_ns(&self) -> i64 {
        unix_ns(SystemTime::now()) + self.offset_ns
    }

    /// The formation's time of a system time, relative to `epoch_ns` (s).
    pub fn formation_s(&self, t: SystemTime, epoch_ns: u64) -> f64 {
        (unix_ns(t) + self.offset_ns - epoch_ns as i64) as f64 * 1e-9 + self.applied_ns * 1e-9
    }

    /// The instant at which the formation's time reads `epoch_ns`, with the
    /// correction in effect.
    pub fn instant_of(&self, epoch_ns: u64) -> Instant {
        let host_target = epoch_ns as i64 - self.applied_ns.round() as i64;
        let (now_i, now_ns) = (Instant::now(), self.host_now_ns());
        let ahead = host_target - now_ns;
        let d = Duration::from_nanos(ahead.unsigned_abs());
        if ahead >= 0 {
            now_i + d
        } else {
            now_i.checked_sub(d).unwrap_or(now_i)
        }
    }

    /// Takes in the peers' clock frames, then sends one.
    pub fn exchange(
        &mut self,
        inbound: &mpsc::Receiver<Inbound>,
        publisher: &zenoh::pubsub::Publisher<'_>,
    ) -> Result<()> {
        while let Ok(inb) = inbound.try_recv() {
            let msg = self.receiver.accept(&inb.frame).ok().and_then(|e| {
                (e.header.sender == inb.key_sender)
                    .then(|| ClockMessage::decode(e.payload.as_bytes()).ok())
                    .flatten()
            });
            match msg {
                Some(m) => {
                    self.accepted += 1;
                    let received = unix_ns(inb.arrived) + self.offset_ns;
                    self.sync.receive(inb.key_sender, &m, received);
                }
                None => self.rejected += 1,
            }
        }
        let msg = self.sync.outgoing(self.host_now_ns());
        self.seq += 1;
        let envelope = Envelope {
            header: Header {
                sender: self.uav,
                seq: self.seq_base + self.seq,
                stamp_s: 0.0,
                kind: MessageKind::Monitor,
            },
            payload: msg.encode().map_err(|e| anyhow!("clock frame: {e}"))?,
        };
        publisher
            .put(self.codec.encode(&envelope))
            .wait()
            .map_err(|e| anyhow!("zenoh: publishing a clock frame: {e}"))?;
        self.sent += 1;
        Ok(())
    }

    /// Exchanges clock frames until the formation's time is `lead` before
    /// `epoch_ns` (or `stop`); the correction found is the one the run starts on.
    pub fn settle_before(
        &mut self,
        epoch_ns: u64,
        lead: Duration,
        inbound: &mpsc::Receiver<Inbound>,
        publisher: &zenoh::pubsub::Publisher<'_>,
        stop: &AtomicBool,
    ) -> Result<()> {
        loop {
            self.exchange(inbound, publisher)?;
            let formation_now = self.host_now_ns() as f64 + self.sync.correction_ns();
            if formation_now + lead.as_nanos() as f64 >= epoch_ns as f64
                || stop.load(Ordering::SeqCst)
            {
                break;
            }
            std::thread::sleep(PRE_EPOCH_PERIOD);
        }
        self.applied_ns = self.sync.correction_ns();
        Ok(())
    }

    /// Moves the loop towards the current correction, at most [`MAX_SLEW_NS`].
    pub fn slew(&mut self, pacer: &mut Pacer) {
        let delta = self.sync.correction_ns() - self.applied_ns;
        if delta.abs() < SLEW_DEADBAND_NS {
            return;
        }
        let step = delta.clamp(-MAX_SLEW_NS, MAX_SLEW_NS);
        self.applied_ns += step;
        // A larger correction: the formation's time is later, every tick earlier.
        pacer.shift(-(step.round() as i64));
    }

    pub fn applied_ms(&self) -> f64 {
        self.applied_ns * 1e-6
    }

    pub fn injected_ms(&self) -> f64 {
        self.offset_ns as f64 * 1e-6
    }

    pub fn sync(&self) -> &ClockSync {
        &self.sync
    }
}
