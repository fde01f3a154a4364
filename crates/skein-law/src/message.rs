//! What a law sends: its own typed message ([`LawMessage`]) in at most
//! [`MAX_PAYLOAD_BYTES`] bytes, behind a [`Header`] the engine fills in (sender,
//! sequence number, time, kind). An [`Envelope`] is what every network of Skein
//! carries; a law sees only [`Received`] values of its own message type.

/// The largest payload a law's message may take (bytes).
pub const MAX_PAYLOAD_BYTES: usize = 256;

/// Bytes a message takes on the air besides its payload: the wire frame's
/// header (30) and its HMAC-SHA256 tag (32) (docs/wire.md). The radio energy
/// charges `FRAME_OVERHEAD_BYTES + payload` per message.
pub const FRAME_OVERHEAD_BYTES: usize = 30 + 32;

/// Why a message was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// A trigger instant: the sender updated its held control (a law without
    /// triggers sends every message as one).
    Trigger,
    /// Monitoring data (the paper's event trigger): no control update.
    Monitor,
}

impl MessageKind {
    /// Its name in events.csv, the MCAP log and Python.
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Trigger => "trigger",
            MessageKind::Monitor => "monitor",
        }
    }

    /// The kind named `name` (the inverse of [`MessageKind::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        [MessageKind::Trigger, MessageKind::Monitor]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

impl std::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the engine writes around a law's message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header {
    /// The sending UAV's id.
    pub sender: u32,
    /// Increases by one per message of this sender (from 1); receivers may drop
    /// older ones.
    pub seq: u64,
    /// The sender's time at which the contents hold (s).
    pub stamp_s: f64,
    pub kind: MessageKind,
}

/// A law's message as bytes: at most [`MAX_PAYLOAD_BYTES`], held inline (no
/// allocation per message).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Payload {
    len: u16,
    bytes: [u8; MAX_PAYLOAD_BYTES],
}

impl Payload {
    /// The empty payload.
    pub const EMPTY: Payload = Payload {
        len: 0,
        bytes: [0; MAX_PAYLOAD_BYTES],
    };

    /// A copy of `bytes`, if they fit.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut p = Self::EMPTY;
        p.push(bytes)?;
        Ok(p)
    }

    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len as usize]
    }

    pub fn len(&self) -> usize {
        self.len as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn push(&mut self, b: &[u8]) -> Result<(), DecodeError> {
        let at = self.len as usize;
        let end = at + b.len();
        if end > MAX_PAYLOAD_BYTES {
            return Err(DecodeError::TooLong { bytes: end });
        }
        self.bytes[at..end].copy_from_slice(b);
        self.len = end as u16;
        Ok(())
    }
}

impl std::fmt::Debug for Payload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Payload({} bytes)", self.len)
    }
}

impl Default for Payload {
    fn default() -> Self {
        Self::EMPTY
    }
}

/// Why a payload could not be written or read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("message of {bytes} bytes, more than the {MAX_PAYLOAD_BYTES} a law may send")]
    TooLong { bytes: usize },
    #[error("payload ends at byte {at}, {wanted} more expected")]
    Truncated { at: usize, wanted: usize },
    #[error("{extra} bytes left after the message")]
    TrailingBytes { extra: usize },
    #[error("non-finite number at byte {at}")]
    NonFinite { at: usize },
    #[error("invalid value at byte {at}")]
    Invalid { at: usize },
}

/// Writes a payload, little-endian. Every number a law sends goes through here, so
/// that an outside decoder reads it with `struct.unpack("<…")`.
#[derive(Debug, Default)]
pub struct PayloadWriter {
    payload: Payload,
    overflow: Option<usize>,
}

impl PayloadWriter {
    pub fn new() -> Self {
        Self::default()
    }

    fn put(&mut self, b: &[u8]) {
        if let Some(size) = &mut self.overflow {
            *size += b.len();
        } else if self.payload.push(b).is_err() {
            self.overflow = Some(self.payload.len() + b.len());
        }
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.put(&v.to_le_bytes());
        self
    }

    pub fn f64s(&mut self, vs: &[f64]) -> &mut Self {
        for &v in vs {
            self.f64(v);
        }
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.put(&v.to_le_bytes());
        self
    }

    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.put(&v.to_le_bytes());
        self
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.put(&[v]);
        self
    }

    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.put(b);
        self
    }

    /// The payload written, or [`DecodeError::TooLong`] with the size it would have.
    pub fn finish(self) -> Result<Payload, DecodeError> {
        match self.overflow {
            Some(bytes) => Err(DecodeError::TooLong { bytes }),
            None => Ok(self.payload),
        }
    }
}

/// Reads a payload written by [`PayloadWriter`]; every number read is checked
/// finite, and [`PayloadReader::finish`] checks nothing is left over.
#[derive(Debug)]
pub struct PayloadReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> PayloadReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let end = self.at + N;
        let Some(b) = self.bytes.get(self.at..end) else {
            return Err(DecodeError::Truncated {
                at: self.bytes.len(),
                wanted: end - self.bytes.len(),
            });
        };
        self.at = end;
        Ok(b.try_into().expect("N bytes"))
    }

    /// A finite f64.
    pub fn f64(&mut self) -> Result<f64, DecodeError> {
        let at = self.at;
        let v = f64::from_le_bytes(self.take()?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DecodeError::NonFinite { at })
        }
    }

    /// `N` finite f64s.
    pub fn f64s<const N: usize>(&mut self) -> Result<[f64; N], DecodeError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.take()?))
    }

    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.take()?))
    }

    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take::<1>()?[0])
    }

    /// Where the next read starts (for [`DecodeError::Invalid`]).
    pub fn position(&self) -> usize {
        self.at
    }

    /// Ok when every byte was read.
    pub fn finish(self) -> Result<(), DecodeError> {
        match self.bytes.len() - self.at {
            0 => Ok(()),
            extra => Err(DecodeError::TrailingBytes { extra }),
        }
    }
}

/// A law's own message: a typed value with a byte layout of its own, of at most
/// [`MAX_PAYLOAD_BYTES`]. `decode` is given the header too, for a law whose
/// message type keeps the sender or time in it.
pub trait LawMessage: Clone + Send + 'static {
    /// Writes the message.
    fn encode(&self, w: &mut PayloadWriter);
    /// Reads a message written by `encode` (arbitrary bytes must give an error,
    /// never a panic).
    fn decode(header: &Header, r: &mut PayloadReader<'_>) -> Result<Self, DecodeError>;
}

/// The message of a law that sends none.
impl LawMessage for () {
    fn encode(&self, _w: &mut PayloadWriter) {}
    fn decode(_header: &Header, _r: &mut PayloadReader<'_>) -> Result<Self, DecodeError> {
        Ok(())
    }
}

/// A vector of numbers, for laws whose message is a few floats.
impl<const N: usize> LawMessage for [f64; N] {
    fn encode(&self, w: &mut PayloadWriter) {
        w.f64s(self);
    }
    fn decode(_header: &Header, r: &mut PayloadReader<'_>) -> Result<Self, DecodeError> {
        r.f64s()
    }
}

/// One message as every network carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    pub header: Header,
    pub payload: Payload,
}

impl Envelope {
    /// Bytes on the air: the frame's overhead and the payload.
    pub fn air_bytes(&self) -> usize {
        FRAME_OVERHEAD_BYTES + self.payload.len()
    }

    /// The message inside, checked complete.
    pub fn open<M: LawMessage>(&self) -> Result<M, DecodeError> {
        let mut r = PayloadReader::new(self.payload.as_bytes());
        let m = M::decode(&self.header, &mut r)?;
        r.finish()?;
        Ok(m)
    }

    /// The envelope of `message` under `header`.
    pub fn seal<M: LawMessage>(header: Header, message: &M) -> Result<Self, DecodeError> {
        let mut w = PayloadWriter::new();
        message.encode(&mut w);
        Ok(Self {
            header,
            payload: w.finish()?,
        })
    }
}

/// A message a law was handed: who sent it, when, and its contents.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    pub header: Header,
    pub message: M,
}

/// A message a law asks to broadcast to its receivers.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing<M> {
    pub kind: MessageKind,
    pub message: M,
}

impl<M> Outgoing<M> {
    /// A message at a trigger instant (the usual kind).
    pub fn trigger(message: M) -> Self {
        Self {
            kind: MessageKind::Trigger,
            message,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn header() -> Header {
        Header {
            sender: 3,
            seq: 7,
            stamp_s: 1.5,
            kind: MessageKind::Trigger,
        }
    }

    #[test]
    fn a_message_too_long_is_refused_with_its_size() {
        let big = [0.0f64; 33];
        let err = Envelope::seal(header(), &big).unwrap_err();
        assert_eq!(err, DecodeError::TooLong { bytes: 264 });
        let fits = [1.0f64; 32];
        let e = Envelope::seal(header(), &fits).unwrap();
        assert_eq!(e.payload.len(), MAX_PAYLOAD_BYTES);
        assert_eq!(e.air_bytes(), 62 + 256);
        assert_eq!(e.open::<[f64; 32]>().unwrap(), fits);
    }

    #[test]
    fn short_long_and_non_finite_payloads_are_errors() {
        let e = Envelope::seal(header(), &[1.0f64, 2.0]).unwrap();
        assert!(matches!(
            e.open::<[f64; 3]>(),
            Err(DecodeError::Truncated { .. })
        ));
        assert_eq!(
            e.open::<[f64; 1]>(),
            Err(DecodeError::TrailingBytes { extra: 8 })
        );
        let nan = Envelope::seal(header(), &[1.0, f64::NAN]).unwrap();
        assert_eq!(
            nan.open::<[f64; 2]>(),
            Err(DecodeError::NonFinite { at: 8 })
        );
    }

    proptest! {
        #[test]
        fn floats_round_trip_exactly(v in proptest::array::uniform6(-1e300f64..1e300)) {
            let e = Envelope::seal(header(), &v).unwrap();
            prop_assert_eq!(e.open::<[f64; 6]>().unwrap(), v);
        }

        #[test]
        fn arbitrary_bytes_never_panic_the_reader(b in proptest::collection::vec(any::<u8>(), 0..300)) {
            if let Ok(p) = Payload::from_bytes(&b) {
                let e = Envelope { header: header(), payload: p };
                let _ = e.open::<[f64; 4]>();
            } else {
                prop_assert!(b.len() > MAX_PAYLOAD_BYTES);
            }
        }
    }
}
