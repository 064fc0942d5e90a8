//! Loss and latency of the live paths on loopback (`crowntwin bench bridge`,
//! `benches/bridge_udp.rs`).
//!
//! The sender paces itself on an absolute schedule (tick k at k / rate), stamps each datagram
//! with its wall clock, and the receiver subtracts that from its own wall clock: on one machine
//! the two clocks are the same clock, so this is the one-way latency including both sockets,
//! the kernel and the scheduling of both threads.

use std::time::{Duration, Instant};

use super::udp::{UdpSender, UdpSenderConfig, UdpSource, UdpSourceConfig};
use super::{BridgeError, BridgeStats, Frame, FrameSource, Mode, N_CHANNELS, StopFlag};

/// Result of one loopback run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchReport {
    /// `udp` or `opcua`.
    pub path: String,
    /// Frames offered per second.
    pub rate_hz: f64,
    /// Planned duration [s].
    pub duration_s: f64,
    /// Frames sent.
    pub sent: u64,
    /// Distinct frames received.
    pub received: u64,
    /// sent − received.
    pub lost: u64,
    /// Latency percentiles [µs].
    pub p50_us: f64,
    /// 99th percentile [µs].
    pub p99_us: f64,
    /// Largest latency [µs].
    pub max_us: f64,
    /// Receiver counters at the end.
    pub stats: BridgeStats,
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {:.0} Hz for {:.0} s: sent {}, received {}, lost {} ({:.4} %), latency p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; malformed {}, duplicates {}, out of order {}",
            self.path,
            self.rate_hz,
            self.duration_s,
            self.sent,
            self.received,
            self.lost,
            if self.sent > 0 {
                100.0 * self.lost as f64 / self.sent as f64
            } else {
                0.0
            },
            self.p50_us,
            self.p99_us,
            self.max_us,
            self.stats.malformed,
            self.stats.duplicates,
            self.stats.out_of_order
        )
    }
}

/// A synthetic frame k of a `rate_hz` stream: wave 2 (docs/rig.md §2) on every channel, so values
/// differ from frame to frame.
pub fn synthetic_frame(k: u64, rate_hz: f64) -> Frame {
    // Frame 0 is at 1/rate, not 0, so that it differs from a server's initial zeros.
    let t = (k + 1) as f64 / rate_hz;
    let z = 0.26 * (std::f64::consts::TAU * 0.08 * t).sin();
    let mut values = [0.0; N_CHANNELS];
    for (i, v) in values.iter_mut().enumerate() {
        *v = z * (i as f64 + 1.0) + (k + 1) as f64 * 1e-6;
    }
    Frame {
        t_s: t,
        values,
        mode: Mode::Follow,
        alarms: 0,
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn sender_loop(
    rate_hz: f64,
    n: u64,
    mut send: impl FnMut(&Frame) -> Result<(), BridgeError>,
) -> Result<u64, BridgeError> {
    let start = Instant::now();
    let period = 1.0 / rate_hz;
    for k in 0..n {
        let due = start + Duration::from_secs_f64(k as f64 * period);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        send(&synthetic_frame(k, rate_hz))?;
    }
    Ok(n)
}

fn report(
    path: &str,
    rate_hz: f64,
    duration_s: f64,
    sent: u64,
    mut lat_us: Vec<f64>,
    received: u64,
    stats: BridgeStats,
) -> BenchReport {
    lat_us.sort_by(f64::total_cmp);
    BenchReport {
        path: path.into(),
        rate_hz,
        duration_s,
        sent,
        received,
        lost: sent.saturating_sub(received),
        p50_us: percentile(&lat_us, 0.5),
        p99_us: percentile(&lat_us, 0.99),
        max_us: lat_us.last().copied().unwrap_or(f64::NAN),
        stats,
    }
}

/// Longest benchmark run [s].
pub const MAX_BENCH_S: f64 = 3600.0;
/// Most frames in one benchmark run (their latencies are kept: 8 bytes each).
pub const MAX_BENCH_FRAMES: f64 = 1e7;

/// A benchmark duration from seconds: finite, in (0, [`MAX_BENCH_S`]] (`--seconds`).
pub fn bench_duration(seconds: f64) -> Result<Duration, BridgeError> {
    if seconds.is_finite() && seconds > 0.0 && seconds <= MAX_BENCH_S {
        Ok(Duration::from_secs_f64(seconds))
    } else {
        Err(BridgeError::Config {
            path: "<bench>".into(),
            message: format!("--seconds {seconds} must be in (0, {MAX_BENCH_S}]"),
        })
    }
}

fn check_frames(rate_hz: f64, duration: Duration) -> Result<u64, BridgeError> {
    let n = (rate_hz * duration.as_secs_f64()).round();
    if n <= MAX_BENCH_FRAMES {
        Ok(n as u64)
    } else {
        Err(BridgeError::Config {
            path: "<bench>".into(),
            message: format!("rate × seconds = {n:e} frames; at most {MAX_BENCH_FRAMES:e} per run"),
        })
    }
}

fn check_rate(rate_hz: f64) -> Result<(), BridgeError> {
    if rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 100_000.0 {
        Ok(())
    } else {
        Err(BridgeError::Config {
            path: "<bench>".into(),
            message: format!("rate {rate_hz} Hz must be in (0, 100000]"),
        })
    }
}

/// Run the UDP path at `rate_hz` for `duration` on loopback (ephemeral port).
pub fn bench_udp(rate_hz: f64, duration: Duration) -> Result<BenchReport, BridgeError> {
    check_rate(rate_hz)?;
    bench_duration(duration.as_secs_f64())?;
    check_frames(rate_hz, duration)?;
    let stop = StopFlag::new();
    let mut src = UdpSource::bind(
        UdpSourceConfig {
            bind: "127.0.0.1:0".into(),
            ..UdpSourceConfig::default()
        },
        stop.clone(),
    )?;
    let addr = src.local_addr()?;
    let n = check_frames(rate_hz, duration)?;
    let mut tx = UdpSender::new(&UdpSenderConfig {
        target: addr.to_string(),
        ..UdpSenderConfig::default()
    })?;
    let stop2 = stop.clone();
    let sender = std::thread::spawn(move || {
        let r = sender_loop(rate_hz, n, |f| tx.send(f).map(|_| ()));
        // Let the last datagrams land, then stop the receiver.
        std::thread::sleep(Duration::from_millis(300));
        stop2.stop();
        r
    });
    let mut lat = Vec::with_capacity(n as usize);
    let mut received = 0u64;
    while let Some(r) = src.next_received()? {
        received += 1;
        if let Some(l) = r.latency_s() {
            lat.push(l * 1e6);
        }
    }
    let sent = sender
        .join()
        .map_err(|_| BridgeError::PeerGone("sender thread panicked".into()))??;
    Ok(report(
        "udp",
        rate_hz,
        duration.as_secs_f64(),
        sent,
        lat,
        received,
        src.stats(),
    ))
}

/// Run the OPC UA path: frames published at `rate_hz` on the rig simulator's server, received
/// by the client subscribed at `publish_interval_ms`. Latency = time the frame is handed to the
/// consumer − its source timestamp.
/// `atomic` uses the `Rig.frame` array node, else the 14 per-channel tags.
#[cfg(feature = "bridge")]
pub fn bench_opcua(
    rate_hz: f64,
    duration: Duration,
    publish_interval_ms: u64,
    atomic: bool,
    pki_root: &std::path::Path,
) -> Result<BenchReport, BridgeError> {
    use super::config::{OpcUaClientConfig, OpcUaServerConfig};
    use super::opcua::{OpcUaRigServer, OpcUaSource};
    check_rate(rate_hz)?;
    bench_duration(duration.as_secs_f64())?;
    check_frames(rate_hz, duration)?;

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| BridgeError::io("tokio runtime", e))?;
    let server = rt.block_on(OpcUaRigServer::start(&OpcUaServerConfig {
        bind: "127.0.0.1:0".into(),
        pki_dir: pki_root.join("server"),
        security: vec!["none".into()],
        ..OpcUaServerConfig::default()
    }))?;
    let mut map = server.tag_map().clone();
    if atomic {
        map.frame = Some(super::tagmap::NodeRef::String(server.namespace(), "Rig.frame".into()));
    }
    let stop = StopFlag::new();
    let mut client = OpcUaSource::connect(
        OpcUaClientConfig {
            endpoint: server.endpoint_url(),
            pki_dir: pki_root.join("client"),
            // Loopback benchmark of the unsecured path (the server offers only none).
            trust_server_certs: true,
            security: "none".into(),
            min_security: "none".into(),
            publish_interval_ms,
            // One second of values per item: enough to ride out a scheduling hiccup.
            queue_size: (rate_hz.ceil() as u32).clamp(8, 1000),
            ..OpcUaClientConfig::default()
        },
        map,
        stop.clone(),
    )?;
    // Wait for the subscription: the initial values arrive first.
    let t0 = Instant::now();
    while client.stats().delivered == 0 {
        if t0.elapsed() > Duration::from_secs(15) {
            return Err(BridgeError::OpcUa("no initial notification within 15 s".into()));
        }
        let _ = client.next_timed_for(Duration::from_millis(100))?;
    }
    // Let any further initial notifications pass.
    while client.next_timed_for(Duration::from_millis(300))?.is_some() {}
    let n = check_frames(rate_hz, duration)?;
    let server = std::sync::Arc::new(server);
    let srv = server.clone();
    let stop2 = stop.clone();
    let sender = std::thread::spawn(move || {
        let r = sender_loop(rate_hz, n, |f| srv.publish(f));
        std::thread::sleep(Duration::from_millis(500 + 3 * publish_interval_ms));
        stop2.stop();
        r
    });
    let mut lat = Vec::with_capacity(n as usize);
    let mut seen = std::collections::BTreeSet::new();
    while let Some(tf) = client.next_timed()? {
        let k = (tf.frame.t_s * rate_hz).round() - 1.0;
        // Latency as the consumer sees it: the frame handed over, minus its source timestamp
        // (includes the per-tag hold for a split scan).
        let now = super::clock::unix_now_ns();
        if k >= 0.0 && (k as u64) < n && seen.insert(k as u64) && tf.source_unix_ns != 0 {
            lat.push((now - tf.source_unix_ns) as f64 * 1e-3);
        }
    }
    let sent = sender
        .join()
        .map_err(|_| BridgeError::PeerGone("publisher thread panicked".into()))??;
    Ok(report(
        if atomic { "opcua-frame" } else { "opcua-tags" },
        rate_hz,
        duration.as_secs_f64(),
        sent,
        lat,
        seen.len() as u64,
        client.stats(),
    ))
}
