//! The wire decoder on arbitrary bytes: it must reject or decode, never panic, and
//! whatever it accepts must encode back to the same bytes (a version-1 frame to
//! the same header and payload, as version 2).
#![no_main]

use libfuzzer_sys::fuzz_target;
use skein_wire::{Codec, Receiver};

fuzz_target!(|data: &[u8]| {
    let codec = Codec::new(0x5eed_0001, b"fuzzing-key-0123456789").expect("long enough");
    if let Ok(msg) = codec.decode(data) {
        let again = codec.encode(&msg);
        if data[2] == skein_wire::VERSION {
            assert_eq!(again, data);
        } else {
            assert_eq!(again.len(), data.len());
            assert_eq!(again[3..30], data[3..30]);
        }
    }
    let mut r = Receiver::new(codec);
    let _ = r.accept(data);
    let _ = r.accept(data);
    assert!(r.accepted() <= 1);
});
