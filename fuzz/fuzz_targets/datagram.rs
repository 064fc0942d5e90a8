//! Any bytes into the datagram decoder: no panic; whatever decodes re-encodes to the same bytes.
//! A second pass fixes the CRC of 132-byte inputs so the fields behind the CRC gate are fuzzed too.
#![no_main]

use crowntwin::bridge::datagram::{DATAGRAM_LEN, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(d) = decode(data) {
        assert_eq!(&encode(&d)[..], data);
    }
    if data.len() == DATAGRAM_LEN {
        let mut b = data.to_vec();
        let crc = crc32fast::hash(&b[..DATAGRAM_LEN - 4]);
        b[DATAGRAM_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
        if let Ok(d) = decode(&b) {
            assert_eq!(&encode(&d)[..], &b[..]);
        }
    }
});
