//! The binary datagram of the fast 2 ms stream (one frame per UDP datagram).
//!
//! All fields little-endian, 132 bytes, no padding:
//!
//! | offset | size | type      | field |
//! |-------:|-----:|-----------|-------|
//! | 0      | 4    | `[u8; 4]` | magic `b"CTWN"` |
//! | 4      | 1    | `u8`      | version, `1` |
//! | 5      | 1    | `u8`      | mode: 0 follow, 1 fb, 2 ff, 3 ffb |
//! | 6      | 1    | `u8`      | channel count, `11` |
//! | 7      | 1    | `u8`      | flags, reserved: must be `0` in version 1 |
//! | 8      | 4    | `u32`     | session id: random per sender start; a new id = sender restarted |
//! | 12     | 4    | `u32`     | PLC alarm bits (0 = no alarm) |
//! | 16     | 8    | `u64`     | sequence number, +1 per datagram within a session |
//! | 24     | 8    | `f64`     | rig time `t_s` [s] (PLC clock) |
//! | 32     | 8    | `i64`     | sender wall clock at send, ns since the UNIX epoch (0 = unknown) |
//! | 40     | 88   | `11 × f64`| channels in [`CHANNELS`](super::CHANNELS) order and units |
//! | 128    | 4    | `u32`     | CRC-32 (IEEE 802.3, the zlib polynomial) of bytes 0..128 |
//!
//! f64 rather than f32 so that a frame survives the wire bit for bit (the loss tests compare
//! sent and recorded frames exactly); at 500 Hz the stream is 66 kB/s.
//!
//! [`decode`] never panics: any byte string gives either a frame or a [`DecodeError`].

use super::{CHANNELS, Frame, Mode, N_CHANNELS};
use crate::data::{MAX_ABS_VALUE, MAX_TIME_S};

/// Magic bytes at offset 0.
pub const MAGIC: [u8; 4] = *b"CTWN";
/// Layout version at offset 4.
pub const VERSION: u8 = 1;
/// Size of a datagram in bytes.
pub const DATAGRAM_LEN: usize = 132;
const CRC_OFFSET: usize = 128;

/// A frame as it travels on the wire, with the stream bookkeeping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Datagram {
    /// Sender session id (random per sender start).
    pub session: u32,
    /// Sequence number within the session.
    pub seq: u64,
    /// Sender wall-clock time at send, ns since the UNIX epoch; 0 when unknown.
    pub sent_unix_ns: i64,
    /// The frame.
    pub frame: Frame,
}

/// Why a byte string is not a valid datagram.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Wrong size.
    #[error("length {0}, expected {DATAGRAM_LEN}")]
    Length(usize),
    /// Wrong magic.
    #[error("bad magic {0:02x?}")]
    Magic([u8; 4]),
    /// Unknown layout version.
    #[error("unsupported version {0}")]
    Version(u8),
    /// Channel count is not 11.
    #[error("channel count {0}, expected {N_CHANNELS}")]
    ChannelCount(u8),
    /// CRC mismatch.
    #[error("crc {got:08x}, computed {want:08x}")]
    Crc {
        /// CRC in the datagram.
        got: u32,
        /// CRC computed over the bytes.
        want: u32,
    },
    /// Reserved flags byte is not 0.
    #[error("reserved flags {0:#04x} set")]
    Flags(u8),
    /// Mode byte is not 0..=3.
    #[error("unknown mode {0}")]
    Mode(u8),
    /// Rig time is NaN, infinite or beyond ±[`MAX_TIME_S`] (no rig log could hold it).
    #[error("rig time is not finite or beyond ±{MAX_TIME_S:e} s")]
    Time,
    /// A channel is infinite or beyond ±[`MAX_ABS_VALUE`] (NaN is "not measured" and passes):
    /// not a rig measurement, and a recording holding it could not be read back.
    #[error("channel {} is infinite or beyond ±{MAX_ABS_VALUE:e}", CHANNELS[*.0].0)]
    Value(usize),
}

/// Encode a datagram into a fixed-size buffer.
pub fn encode(d: &Datagram) -> [u8; DATAGRAM_LEN] {
    let mut b = [0u8; DATAGRAM_LEN];
    b[0..4].copy_from_slice(&MAGIC);
    b[4] = VERSION;
    b[5] = d.frame.mode as u8;
    b[6] = N_CHANNELS as u8;
    b[7] = 0;
    b[8..12].copy_from_slice(&d.session.to_le_bytes());
    b[12..16].copy_from_slice(&d.frame.alarms.to_le_bytes());
    b[16..24].copy_from_slice(&d.seq.to_le_bytes());
    b[24..32].copy_from_slice(&d.frame.t_s.to_le_bytes());
    b[32..40].copy_from_slice(&d.sent_unix_ns.to_le_bytes());
    for (i, v) in d.frame.values.iter().enumerate() {
        let o = 40 + 8 * i;
        b[o..o + 8].copy_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&b[..CRC_OFFSET]);
    b[CRC_OFFSET..].copy_from_slice(&crc.to_le_bytes());
    b
}

fn arr<const N: usize>(b: &[u8], o: usize) -> [u8; N] {
    let mut a = [0u8; N];
    if let Some(s) = b.get(o..o + N) {
        a.copy_from_slice(s);
    }
    a
}

/// Decode and validate a datagram.
pub fn decode(b: &[u8]) -> Result<Datagram, DecodeError> {
    if b.len() != DATAGRAM_LEN {
        return Err(DecodeError::Length(b.len()));
    }
    let magic: [u8; 4] = arr(b, 0);
    if magic != MAGIC {
        return Err(DecodeError::Magic(magic));
    }
    if b[4] != VERSION {
        return Err(DecodeError::Version(b[4]));
    }
    if b[6] as usize != N_CHANNELS {
        return Err(DecodeError::ChannelCount(b[6]));
    }
    let got = u32::from_le_bytes(arr(b, CRC_OFFSET));
    let want = crc32fast::hash(&b[..CRC_OFFSET]);
    if got != want {
        return Err(DecodeError::Crc { got, want });
    }
    if b[7] != 0 {
        return Err(DecodeError::Flags(b[7]));
    }
    let mode = Mode::from_u8(b[5]).ok_or(DecodeError::Mode(b[5]))?;
    let t_s = f64::from_le_bytes(arr(b, 24));
    if !(t_s.is_finite() && t_s.abs() <= MAX_TIME_S) {
        return Err(DecodeError::Time);
    }
    let mut values = [0.0; N_CHANNELS];
    for (i, v) in values.iter_mut().enumerate() {
        *v = f64::from_le_bytes(arr(b, 40 + 8 * i));
        if !(v.is_nan() || crate::data::plausible(*v)) {
            return Err(DecodeError::Value(i));
        }
    }
    Ok(Datagram {
        session: u32::from_le_bytes(arr(b, 8)),
        seq: u64::from_le_bytes(arr(b, 16)),
        sent_unix_ns: i64::from_le_bytes(arr(b, 32)),
        frame: Frame {
            t_s,
            values,
            mode,
            alarms: u32::from_le_bytes(arr(b, 12)),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Datagram {
        let mut values = [0.0; N_CHANNELS];
        for (i, v) in values.iter_mut().enumerate() {
            *v = i as f64 * 1.25 - 3.0;
        }
        Datagram {
            session: 0xDEAD_BEEF,
            seq: 42,
            sent_unix_ns: 1_700_000_000_000_000_000,
            frame: Frame {
                t_s: 12.5,
                values,
                mode: Mode::Ffb,
                alarms: 0b101,
            },
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let d = sample();
        let b = encode(&d);
        assert_eq!(b.len(), DATAGRAM_LEN);
        assert_eq!(decode(&b), Ok(d));
    }

    #[test]
    fn absurd_times_and_values_are_refused_and_nan_is_not_measured() {
        let mut d = sample();
        d.frame.t_s = 1e300;
        assert_eq!(decode(&encode(&d)), Err(DecodeError::Time));
        let mut d = sample();
        d.frame.values[7] = f64::INFINITY;
        assert_eq!(decode(&encode(&d)), Err(DecodeError::Value(7)));
        d.frame.values[7] = -2e6;
        assert_eq!(decode(&encode(&d)), Err(DecodeError::Value(7)));
        d.frame.values[7] = f64::NAN;
        let back = decode(&encode(&d)).expect("NaN is a channel not measured");
        assert!(back.frame.values[7].is_nan());
    }

    #[test]
    fn every_single_bit_flip_is_rejected() {
        // CRC-32 detects all single-bit errors.
        let b = encode(&sample());
        for byte in 0..DATAGRAM_LEN {
            for bit in 0..8 {
                let mut c = b;
                c[byte] ^= 1 << bit;
                assert!(decode(&c).is_err(), "flip at {byte}:{bit} accepted");
            }
        }
    }

    #[test]
    fn wrong_lengths_are_rejected() {
        let b = encode(&sample());
        assert_eq!(decode(&b[..131]), Err(DecodeError::Length(131)));
        assert_eq!(decode(&[]), Err(DecodeError::Length(0)));
    }
}
