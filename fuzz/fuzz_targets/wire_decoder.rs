//! The wire decoder on arbitrary bytes: it must reject or decode, never panic, and
//! whatever it accepts must encode back to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use skein_wire::{Codec, Receiver};

fuzz_target!(|data: &[u8]| {
    let codec = Codec::new(0x5eed_0001, b"fuzzing-key-0123456789").expect("long enough");
    if let Ok(msg) = codec.decode(data) {
        assert_eq!(codec.encode(&msg), data);
    }
    let mut r = Receiver::new(codec);
    let _ = r.accept(data);
    let _ = r.accept(data);
    assert!(r.accepted() <= 1);
});
