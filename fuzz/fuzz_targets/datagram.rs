//! Any bytes into the datagram decoder: no panic; whatever decodes re-encodes to the same bytes.
#![no_main]

use crowntwin::bridge::datagram::{decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(d) = decode(data) {
        assert_eq!(&encode(&d)[..], data);
    }
});
