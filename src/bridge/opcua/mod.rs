//! OPC UA (async-opcua 0.19): the client [`OpcUaSource`] and the rig simulator's
//! [`OpcUaRigServer`].
//!
//! # Client
//! Runs on its own tokio runtime (one worker thread) and hands frames to the blocking
//! [`FrameSource::next`] through a bounded channel. It reads the server's endpoints, picks the
//! strongest one it supports for its identity — first by mode (SignAndEncrypt, Sign, None),
//! then by policy (Aes256Sha256RsaPss, Aes128Sha256RsaOaep, Basic256Sha256, Basic256,
//! Basic128Rsa15, None), the server's `security_level` breaking ties — refuses anything under
//! `min_security`, and subscribes to the tag map's nodes. Reconnection: when the connection is lost (or the first connection
//! fails) the client backs off exponentially (`retry_initial_ms` doubling to `retry_max_ms`),
//! then builds a fresh session and subscription. async-opcua's own session retry is switched
//! off so that there is one policy, and a restarted server (whose old session and subscriptions
//! are gone) is handled like a network drop. Every reconnect is counted.
//!
//! # Frames from tags
//! With a `[frame]` node the frame arrives atomically as `Double[14]` =
//! `[t_s, 11 channels, mode, alarms]`. With per-channel tags, values are grouped by source
//! timestamp (the rig simulator stamps all tags of one frame with one time, as a PLC does per
//! scan). A scan may arrive split over two notifications, so the newest group is held until a
//! newer timestamp arrives, or for `2 × publish_interval + 20 ms`; each group updates the latest
//! values (sample and hold — OPC UA reports only changes, and -0.0 is no change from 0.0) and
//! gives one frame. Nothing is emitted until every subscribed tag has reported once, and a value
//! with a bad status becomes NaN, never an old value.
//!
//! # Parts
//! [`client`] (the source: endpoint choice, session, subscription, reconnection, writes),
//! `assembly` (frames put together from the subscription's notifications), `nodes` (the rig
//! simulator's node set and its command nodes) and [`server`] (the rig simulator's server:
//! endpoints, identities, who may write, publishing).

mod assembly;
pub mod client;
mod nodes;
pub mod server;

pub use client::{OpcUaSource, choose_endpoint};
pub use nodes::{MAX_WRITE_LOG, ReceivedWrites};
pub use server::OpcUaRigServer;

use std::str::FromStr;

use opcua::types::{DateTime, NodeId};

/// The OPC UA value type of [`OpcUaSource::write_raw`].
pub use opcua::types::Variant;

use super::N_CHANNELS;
use super::tagmap::NodeRef;
use crate::bridge::{BridgeError, Frame};

/// Length of the atomic frame array: t_s, 11 channels, mode, alarms.
pub const FRAME_ARRAY_LEN: usize = N_CHANNELS + 3;

fn ua_err(context: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::OpcUa(format!("{context}: {e}"))
}

/// Convert a tag-map node reference to an OPC UA node id.
pub fn node_id(n: &NodeRef) -> Result<NodeId, BridgeError> {
    NodeId::from_str(&n.to_string()).map_err(|e| ua_err(&format!("node id {n}"), format!("{e:?}")))
}

/// DateTime (100 ns ticks since 1601) to ns since the UNIX epoch.
pub fn datetime_to_unix_ns(d: &DateTime) -> i64 {
    const EPOCH_DIFF_TICKS: i64 = 116_444_736_000_000_000;
    (d.ticks() - EPOCH_DIFF_TICKS).saturating_mul(100)
}

fn variant_f64(v: &Variant) -> Option<f64> {
    Some(match v {
        Variant::Double(x) => *x,
        Variant::Float(x) => *x as f64,
        Variant::Int16(x) => *x as f64,
        Variant::Int32(x) => *x as f64,
        Variant::Int64(x) => *x as f64,
        Variant::UInt16(x) => *x as f64,
        Variant::UInt32(x) => *x as f64,
        Variant::UInt64(x) => *x as f64,
        Variant::Byte(x) => *x as f64,
        Variant::SByte(x) => *x as f64,
        Variant::Boolean(x) => f64::from(u8::from(*x)),
        _ => return None,
    })
}

/// A frame with its OPC UA timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedFrame {
    /// The frame.
    pub frame: Frame,
    /// Source timestamp of its values, ns since the UNIX epoch (0 if absent).
    pub source_unix_ns: i64,
    /// PC receive time, ns since the UNIX epoch.
    pub rx_unix_ns: i64,
}

/// Create a self-signed X.509 user certificate (DER) and its private key (PEM), for
/// `user_cert`/`user_key` of a client and `x509_users` of the simulator.
pub fn create_user_certificate(
    common_name: &str,
    cert_path: &std::path::Path,
    key_path: &std::path::Path,
) -> Result<(), BridgeError> {
    let data = opcua::crypto::X509Data {
        key_size: 2048,
        common_name: common_name.into(),
        organization: "crowntwin".into(),
        organizational_unit: "rig operators".into(),
        country: "NO".into(),
        state: "Agder".into(),
        alt_host_names: vec![format!("urn:crowntwin:user:{common_name}")].into(),
        certificate_duration_days: 365,
    };
    opcua::crypto::CertificateStore::create_certificate_and_key(&data, true, cert_path, key_path)
        .map(|_| ())
        .map_err(|e| ua_err("create user certificate", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datetime_converts_to_unix_ns() {
        let d = DateTime::ymd_hms(1970, 1, 1, 0, 0, 1);
        assert_eq!(datetime_to_unix_ns(&d), 1_000_000_000);
    }
}
