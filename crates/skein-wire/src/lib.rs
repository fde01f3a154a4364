//! Skein's wire format, version 2 (docs/wire.md): one law's message in a
//! compact little-endian frame, authenticated with HMAC-SHA256 under a
//! per-formation key. Version 2 is version 1 with a payload of any law's
//! message (0–256 bytes); version-1 frames (the paper's 152-byte payload) are
//! still read.
//!
//! ```text
//! offset size  field
//!      0    2  magic "SK"
//!      2    1  format version (2; 1 is still read)
//!      3    1  kind: 0 trigger, 1 monitor
//!      4    4  formation id (u32)
//!      8    4  sender (u32)
//!     12    8  sequence number (u64)
//!     20    8  timestamp: sender's time since the formation's epoch (f64, s)
//!     28    2  payload length n (u16, at most 256; 152 in version 1)
//!     30    n  payload: the law's message (the paper's: δ̂ (6 f64), z (6), held
//!              feedback (3), output error (3), next due (1))
//!   30+n   32  HMAC-SHA256 over bytes 0..30+n
//! ```
//!
//! Pure: bytes in, values out. The [`Receiver`] keeps, per sender, the highest
//! sequence number accepted, and rejects replays; every rejection has a counted
//! reason.

use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;
use skein_law::{Envelope, Header, MessageKind, Payload, MAX_PAYLOAD_BYTES};

pub const MAGIC: [u8; 2] = *b"SK";
/// Version 2: the payload is any law's message, 0 to 256 bytes.
pub const VERSION: u8 = 2;
pub const HEADER_BYTES: usize = 30;
/// The paper's message (`StateMessage`): 19 f64, and the only payload of version 1.
pub const PAPER_PAYLOAD_BYTES: usize = 19 * 8;
const V1_PAYLOAD_BYTES: usize = PAPER_PAYLOAD_BYTES;
pub const MAC_BYTES: usize = 32;
/// A frame of the paper's message.
pub const FRAME_BYTES: usize = HEADER_BYTES + PAPER_PAYLOAD_BYTES + MAC_BYTES;
const _: () = assert!(HEADER_BYTES + MAC_BYTES == skein_law::FRAME_OVERHEAD_BYTES);
/// Keys shorter than this are refused.
pub const MIN_KEY_BYTES: usize = 16;

type HmacSha256 = Hmac<Sha256>;

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, thiserror::Error)]
pub enum Reject {
    #[error("truncated frame")]
    Truncated,
    #[error("oversized frame")]
    Oversized,
    #[error("bad magic")]
    BadMagic,
    #[error("unsupported format version")]
    WrongVersion,
    #[error("unknown message kind")]
    UnknownKind,
    #[error("payload length does not match the version")]
    BadLength,
    #[error("message of another formation")]
    WrongFormation,
    #[error("authentication failed (forged or tampered)")]
    BadMac,
    #[error("non-finite number in the payload")]
    NonFinite,
    #[error("replayed or out-of-date sequence number")]
    Replayed,
}

impl Reject {
    pub const ALL: [Reject; 10] = [
        Reject::Truncated,
        Reject::Oversized,
        Reject::BadMagic,
        Reject::WrongVersion,
        Reject::UnknownKind,
        Reject::BadLength,
        Reject::WrongFormation,
        Reject::BadMac,
        Reject::NonFinite,
        Reject::Replayed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Reject::Truncated => "truncated",
            Reject::Oversized => "oversized",
            Reject::BadMagic => "bad_magic",
            Reject::WrongVersion => "wrong_version",
            Reject::UnknownKind => "unknown_kind",
            Reject::BadLength => "bad_length",
            Reject::WrongFormation => "wrong_formation",
            Reject::BadMac => "bad_mac",
            Reject::NonFinite => "non_finite",
            Reject::Replayed => "replayed",
        }
    }
}

/// A key that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the formation key has {0} bytes; at least {MIN_KEY_BYTES} are needed")]
pub struct KeyTooShort(pub usize);

/// The per-formation key and id.
#[derive(Clone)]
pub struct Codec {
    formation_id: u32,
    key: Vec<u8>,
}

impl std::fmt::Debug for Codec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the key.
        f.debug_struct("Codec")
            .field("formation_id", &self.formation_id)
            .finish_non_exhaustive()
    }
}

/// The formation id of a formation name (FNV-1a, 32 bits): stable across
/// platforms and languages.
pub fn formation_id(name: &str) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    for b in name.bytes() {
        h ^= b as u32;
        h = h.wrapping_mul(0x0100_0193);
    }
    h
}

fn mac(key: &[u8], bytes: &[u8]) -> [u8; MAC_BYTES] {
    let mut m =
        <HmacSha256 as KeyInit>::new_from_slice(key).expect("HMAC takes keys of any length");
    m.update(bytes);
    m.finalize().into_bytes().into()
}

impl Codec {
    pub fn new(formation_id: u32, key: &[u8]) -> Result<Self, KeyTooShort> {
        if key.len() < MIN_KEY_BYTES {
            return Err(KeyTooShort(key.len()));
        }
        Ok(Self {
            formation_id,
            key: key.to_vec(),
        })
    }

    pub fn formation_id(&self) -> u32 {
        self.formation_id
    }

    /// The frame of `msg`.
    pub fn encode(&self, msg: &Envelope) -> Vec<u8> {
        let h = &msg.header;
        let payload = msg.payload.as_bytes();
        let mut b = Vec::with_capacity(HEADER_BYTES + payload.len() + MAC_BYTES);
        b.extend_from_slice(&MAGIC);
        b.push(VERSION);
        b.push(match h.kind {
            MessageKind::Trigger => 0,
            MessageKind::Monitor => 1,
        });
        b.extend_from_slice(&self.formation_id.to_le_bytes());
        b.extend_from_slice(&h.sender.to_le_bytes());
        b.extend_from_slice(&h.seq.to_le_bytes());
        b.extend_from_slice(&h.stamp_s.to_le_bytes());
        b.extend_from_slice(&(payload.len() as u16).to_le_bytes());
        b.extend_from_slice(payload);
        let tag = mac(&self.key, &b);
        b.extend_from_slice(&tag);
        debug_assert_eq!(b.len(), msg.air_bytes());
        b
    }

    /// Checks and decodes a frame (without replay protection: see [`Receiver`]).
    /// The payload is the law's to read: a receiving law refuses one that is not
    /// its message.
    pub fn decode(&self, frame: &[u8]) -> Result<Envelope, Reject> {
        if frame.len() < HEADER_BYTES {
            return Err(Reject::Truncated);
        }
        if frame[0..2] != MAGIC {
            return Err(Reject::BadMagic);
        }
        let len = u16::from_le_bytes([frame[28], frame[29]]) as usize;
        match frame[2] {
            // Version 1 carried the paper's 152-byte payload only.
            1 if len != V1_PAYLOAD_BYTES => return Err(Reject::BadLength),
            1 | VERSION => {}
            _ => return Err(Reject::WrongVersion),
        }
        if len > MAX_PAYLOAD_BYTES {
            return Err(Reject::BadLength);
        }
        let end = HEADER_BYTES + len;
        if frame.len() < end + MAC_BYTES {
            return Err(Reject::Truncated);
        }
        if frame.len() > end + MAC_BYTES {
            return Err(Reject::Oversized);
        }
        let mut m = <HmacSha256 as KeyInit>::new_from_slice(&self.key).expect("any key length");
        m.update(&frame[..end]);
        m.verify_slice(&frame[end..]).map_err(|_| Reject::BadMac)?;
        let u32_at = |o: usize| u32::from_le_bytes(frame[o..o + 4].try_into().expect("4 bytes"));
        let u64_at = |o: usize| u64::from_le_bytes(frame[o..o + 8].try_into().expect("8 bytes"));
        if u32_at(4) != self.formation_id {
            return Err(Reject::WrongFormation);
        }
        let kind = match frame[3] {
            0 => MessageKind::Trigger,
            1 => MessageKind::Monitor,
            _ => return Err(Reject::UnknownKind),
        };
        let stamp_s = f64::from_le_bytes(frame[20..28].try_into().expect("8 bytes"));
        if !stamp_s.is_finite() {
            return Err(Reject::NonFinite);
        }
        Ok(Envelope {
            header: Header {
                sender: u32_at(8),
                seq: u64_at(12),
                stamp_s,
                kind,
            },
            payload: Payload::from_bytes(&frame[HEADER_BYTES..end])
                .map_err(|_| Reject::BadLength)?,
        })
    }
}

/// A decoder with replay protection and counters.
#[derive(Debug, Clone)]
pub struct Receiver {
    codec: Codec,
    last_seq: std::collections::BTreeMap<u32, u64>,
    accepted: u64,
    rejected: std::collections::BTreeMap<Reject, u64>,
}

impl Receiver {
    pub fn new(codec: Codec) -> Self {
        Self {
            codec,
            last_seq: Default::default(),
            accepted: 0,
            rejected: Default::default(),
        }
    }

    /// Accepts a frame once: authentic, well formed, and newer than anything
    /// accepted from its sender.
    pub fn accept(&mut self, frame: &[u8]) -> Result<Envelope, Reject> {
        let r = self.codec.decode(frame).and_then(|m| {
            if (self.last_seq.get(&m.header.sender)).is_some_and(|&s| m.header.seq <= s) {
                Err(Reject::Replayed)
            } else {
                Ok(m)
            }
        });
        match r {
            Ok(m) => {
                self.last_seq.insert(m.header.sender, m.header.seq);
                self.accepted += 1;
            }
            Err(e) => *self.rejected.entry(e).or_insert(0) += 1,
        }
        r
    }

    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Rejections by reason.
    pub fn rejected(&self) -> &std::collections::BTreeMap<Reject, u64> {
        &self.rejected
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use skein_formation::StateMessage;

    fn sealed(m: &StateMessage) -> Envelope {
        Envelope::seal(m.header(), m).unwrap()
    }

    fn opened(e: Envelope) -> StateMessage {
        e.open::<StateMessage>().unwrap()
    }

    const KEY: &[u8] = b"0123456789abcdef-test-key";

    fn msg(seq: u64) -> StateMessage {
        StateMessage {
            sender: 7,
            seq,
            stamp_s: 12.5,
            kind: MessageKind::Trigger,
            delta_hat: [0.1, -0.2, 0.3, 0.01, 0.02, -0.03],
            z: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            feedback_mps2: [0.5, -0.5, 0.25],
            output_error_m: [1e-3, -2e-3, 3e-3],
            next_due_s: 13.0,
        }
    }

    fn codec() -> Codec {
        Codec::new(formation_id("pair"), KEY).unwrap()
    }

    #[test]
    fn round_trip_and_the_frame_size() {
        let c = codec();
        let f = c.encode(&sealed(&msg(3)));
        assert_eq!(f.len(), FRAME_BYTES);
        assert_eq!(FRAME_BYTES as f64, skein_vehicle::energy::MESSAGE_BYTES);
        assert_eq!(opened(c.decode(&f).unwrap()), msg(3));
    }

    #[test]
    fn every_reason_is_caught() {
        let c = codec();
        let good = c.encode(&sealed(&msg(1)));
        assert_eq!(c.decode(&good[..10]), Err(Reject::Truncated));
        assert_eq!(c.decode(&good[..FRAME_BYTES - 1]), Err(Reject::Truncated));
        let mut long = good.clone();
        long.push(0);
        assert_eq!(c.decode(&long), Err(Reject::Oversized));
        let mut b = good.clone();
        b[0] = b'X';
        assert_eq!(c.decode(&b), Err(Reject::BadMagic));
        let mut b = good.clone();
        b[2] = 3;
        assert_eq!(c.decode(&b), Err(Reject::WrongVersion));
        let mut b = good.clone();
        b[28] = 0;
        // A payload length of 0 in a frame of 152 bytes' payload: too long for it.
        assert_eq!(c.decode(&b), Err(Reject::Oversized));
        b[28..30].copy_from_slice(&300u16.to_le_bytes());
        assert_eq!(c.decode(&b), Err(Reject::BadLength));
        // Tampering anywhere breaks the MAC.
        for i in [3, 9, 13, 21, 40, 150, 181, 182, 213] {
            let mut b = good.clone();
            b[i] ^= 0x01;
            assert_eq!(c.decode(&b), Err(Reject::BadMac), "byte {i}");
        }
        // A forger without the key.
        let forger = Codec::new(formation_id("pair"), b"not-the-right-key!!").unwrap();
        assert_eq!(
            c.decode(&forger.encode(&sealed(&msg(1)))),
            Err(Reject::BadMac)
        );
        // Authentic but for another formation.
        let other = Codec::new(formation_id("other"), KEY).unwrap();
        assert_eq!(
            c.decode(&other.encode(&sealed(&msg(1)))),
            Err(Reject::WrongFormation)
        );
        // Authentic but non-finite: the timestamp here, the payload by the law.
        let mut m = msg(1);
        m.z[2] = f64::NAN;
        let e = c.decode(&c.encode(&sealed(&m))).unwrap();
        assert_eq!(
            e.open::<StateMessage>(),
            Err(skein_law::DecodeError::NonFinite { at: 64 })
        );
        let mut m = msg(1);
        m.stamp_s = f64::INFINITY;
        assert_eq!(c.decode(&c.encode(&sealed(&m))), Err(Reject::NonFinite));
        let mut b = good.clone();
        b[3] = 9;
        // Re-sign so only the kind is wrong.
        let tag = mac(KEY, &b[..HEADER_BYTES + PAPER_PAYLOAD_BYTES]);
        b[HEADER_BYTES + PAPER_PAYLOAD_BYTES..].copy_from_slice(&tag);
        assert_eq!(c.decode(&b), Err(Reject::UnknownKind));
        assert_eq!(Reject::ALL.len(), 10);
    }

    /// Re-signs `b` after an edit of its header.
    fn resigned(mut b: Vec<u8>) -> Vec<u8> {
        let end = b.len() - MAC_BYTES;
        let tag = mac(KEY, &b[..end]);
        b[end..].copy_from_slice(&tag);
        b
    }

    #[test]
    fn any_law_payload_up_to_256_bytes_travels_and_version_1_is_still_read() {
        let c = codec();
        let h = msg(4).header();
        for n in [0usize, 1, 8, 16, 256 / 8] {
            let vals: Vec<f64> = (0..n).map(|k| k as f64 * 0.5).collect();
            let mut w = skein_law::PayloadWriter::new();
            w.f64s(&vals);
            let e = Envelope {
                header: h,
                payload: w.finish().unwrap(),
            };
            let f = c.encode(&e);
            assert_eq!(f.len(), HEADER_BYTES + 8 * n + MAC_BYTES);
            assert_eq!(c.decode(&f).unwrap(), e);
        }
        // A length past 256 is refused before anything else is believed.
        let mut b = c.encode(&sealed(&msg(1)));
        b[28..30].copy_from_slice(&257u16.to_le_bytes());
        assert_eq!(c.decode(&b), Err(Reject::BadLength));
        // A version-1 frame: the paper's 152 bytes only.
        let mut v1 = c.encode(&sealed(&msg(1)));
        v1[2] = 1;
        let v1 = resigned(v1);
        assert_eq!(opened(c.decode(&v1).unwrap()), msg(1));
        let mut short = c.encode(&Envelope {
            header: h,
            payload: skein_law::Payload::from_bytes(&[0; 8]).unwrap(),
        });
        short[2] = 1;
        assert_eq!(c.decode(&resigned(short)), Err(Reject::BadLength));
    }

    #[test]
    fn replays_are_rejected_and_counted() {
        let c = codec();
        let mut r = Receiver::new(c.clone());
        let f1 = c.encode(&sealed(&msg(1)));
        let f2 = c.encode(&sealed(&msg(2)));
        assert!(r.accept(&f1).is_ok());
        assert!(r.accept(&f2).is_ok());
        assert_eq!(r.accept(&f1), Err(Reject::Replayed));
        assert_eq!(r.accept(&f2), Err(Reject::Replayed));
        assert_eq!(r.accept(&f2[..5]), Err(Reject::Truncated));
        assert_eq!(r.accepted(), 2);
        assert_eq!(r.rejected()[&Reject::Replayed], 2);
        assert_eq!(r.rejected_total(), 3);
    }

    #[test]
    fn short_keys_are_refused_and_the_key_is_never_printed() {
        assert_eq!(Codec::new(1, b"short").unwrap_err(), KeyTooShort(5));
        let dbg = format!("{:?}", codec());
        assert!(!dbg.contains("0123456789"));
    }

    #[test]
    fn formation_ids_are_fnv1a() {
        // Reference values of 32-bit FNV-1a.
        assert_eq!(formation_id(""), 0x811c_9dc5);
        assert_eq!(formation_id("a"), 0xe40c_292c);
        assert_eq!(formation_id("foobar"), 0xbf9c_f968);
    }

    proptest! {
        #[test]
        fn decoding_arbitrary_bytes_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
            let _ = codec().decode(&bytes);
        }

        #[test]
        fn finite_messages_round_trip(vals in prop::array::uniform19(-1e6..1e6f64), seq in any::<u64>(), sender in any::<u32>()) {
            let c = codec();
            let m = StateMessage {
                sender, seq, stamp_s: vals[0], kind: MessageKind::Monitor,
                delta_hat: vals[0..6].try_into().unwrap(), z: vals[6..12].try_into().unwrap(),
                feedback_mps2: vals[12..15].try_into().unwrap(), output_error_m: vals[15..18].try_into().unwrap(),
                next_due_s: vals[18],
            };
            prop_assert_eq!(opened(c.decode(&c.encode(&sealed(&m))).unwrap()), m);
        }
    }
}
