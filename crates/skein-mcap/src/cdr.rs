//! The OMG CDR encoding ROS 2 messages travel in (XCDR1, little endian): a
//! 4-byte encapsulation header, then each primitive aligned to its own size from
//! the start of the payload; strings as a `u32` length counting the terminating
//! NUL, the bytes, the NUL; sequences as a `u32` count and their elements; fixed
//! arrays as their elements alone. Pure: values in, bytes out.

/// `CDR_LE`: the representation identifier of little-endian plain CDR.
const ENCAPSULATION_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// One message being encoded.
#[derive(Debug, Clone)]
pub struct Cdr {
    buf: Vec<u8>,
}

impl Default for Cdr {
    fn default() -> Self {
        Self::new()
    }
}

impl Cdr {
    pub fn new() -> Self {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&ENCAPSULATION_LE);
        Self { buf }
    }

    /// Pads to a multiple of `n` bytes from the start of the payload (after the
    /// encapsulation header).
    fn align(&mut self, n: usize) {
        let offset = self.buf.len() - ENCAPSULATION_LE.len();
        let pad = (n - offset % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A sequence's length (its elements follow).
    pub fn len(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_is_aligned_from_the_payload_not_the_buffer() {
        // std_msgs/Header { stamp: { sec: 1, nanosec: 2 }, frame_id: "ab" } then a
        // float64: 4 + 4 + (4 + 3) bytes = 15, padded to 16 before the float64.
        let mut c = Cdr::new();
        c.i32(1).u32(2).string("ab").f64(0.5);
        let b = c.finish();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(&b[4..8], &1i32.to_le_bytes());
        assert_eq!(&b[8..12], &2u32.to_le_bytes());
        assert_eq!(&b[12..16], &3u32.to_le_bytes());
        assert_eq!(&b[16..19], b"ab\0");
        assert_eq!(b[19], 0, "padding");
        assert_eq!(&b[20..28], &0.5f64.to_le_bytes());
        assert_eq!(b.len(), 28);
    }

    #[test]
    fn sequences_carry_their_length_and_fixed_arrays_do_not() {
        let mut c = Cdr::new();
        c.len(2).f64s(&[1.0, 2.0]).f64s(&[3.0]);
        let b = c.finish();
        assert_eq!(&b[4..8], &2u32.to_le_bytes());
        // The first float64 at payload offset 8 (4 bytes of padding after the length).
        assert_eq!(&b[12..20], &1.0f64.to_le_bytes());
        assert_eq!(b.len(), 4 + 8 + 24);
    }
}
