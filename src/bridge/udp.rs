//! The fast UDP stream: a receiving [`UdpSource`] and a sending [`UdpSender`], plain `std::net`.
//!
//! One frame per datagram ([`super::datagram`]). The receiver classifies every datagram:
//! malformed (counted, dropped), duplicate (dropped), out of order (arrived after a newer one:
//! dropped, so the consumer sees monotonic rig time; it un-counts a gap it fills), late (in
//! order but older than `late_ms`: counted and delivered — the data are still true), and new
//! session (sender restarted: the sequence tracker resets and `reconnects` counts it).
//! UDP has no connection; "peer gone" means no valid datagram for `peer_timeout_ms`, and the
//! next valid datagram after that counts as a reconnect. The socket stays bound throughout, so
//! resuming needs no backoff on this side.
//!
//! Trust: datagrams are taken only from the configured `peer` address (by default only from
//! loopback senders); others are counted as `foreign` and dropped. A sequence number far ahead
//! of the stream (a spoofed or corrupt datagram that passed the CRC) must not lock the genuine
//! stream out: a datagram more than the tracker's window behind the newest resynchronises the
//! tracker on it ([`SeqVerdict::Resync`]) and the bogus gap is taken back from `missing`. All
//! counter arithmetic saturates.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::clock::{ClockOffsetEstimator, unix_now_ns};
use super::datagram::{self, DATAGRAM_LEN, Datagram};
use super::{BridgeError, BridgeStats, Frame, FrameSource, StatsCounters, StopFlag};

/// Settings of a UDP receiver (`[source.udp]` in `bridge.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UdpSourceConfig {
    /// Local address to listen on; loopback by default. Port 0 picks a free port.
    pub bind: String,
    /// No valid datagram for this long = peer gone (counted) [ms].
    pub peer_timeout_ms: u64,
    /// A datagram whose one-way latency exceeds this is counted as late [ms].
    pub late_ms: f64,
    /// Give up (error) after the peer has been gone this long [s]; `None` waits forever.
    pub give_up_after_s: Option<f64>,
    /// Window of the min-filter clock-offset estimator [s].
    pub offset_window_s: f64,
    /// The only sender accepted: `"IP"` or `"IP:PORT"`. `None` accepts loopback senders only.
    pub peer: Option<String>,
}

impl Default for UdpSourceConfig {
    fn default() -> Self {
        UdpSourceConfig {
            bind: "127.0.0.1:47800".into(),
            peer_timeout_ms: 500,
            late_ms: 20.0,
            give_up_after_s: None,
            offset_window_s: 10.0,
            peer: None,
        }
    }
}

/// Largest `peer_timeout_ms` (1 h).
pub const MAX_PEER_TIMEOUT_MS: u64 = 3_600_000;
/// Largest `offset_window_s` (1 h; the estimator keeps one sample per datagram in its window).
pub const MAX_OFFSET_WINDOW_S: f64 = 3600.0;

/// Which senders a [`UdpSource`] accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerFilter {
    /// Loopback addresses only.
    Loopback,
    /// One IP, any port.
    Ip(std::net::IpAddr),
    /// One IP and port.
    Addr(SocketAddr),
}

impl PeerFilter {
    /// Whether a datagram from `from` is accepted.
    pub fn accepts(&self, from: &SocketAddr) -> bool {
        match self {
            PeerFilter::Loopback => from.ip().is_loopback(),
            PeerFilter::Ip(ip) => from.ip() == *ip,
            PeerFilter::Addr(a) => from == a,
        }
    }
}

impl UdpSourceConfig {
    /// Checks every bound and parses the peer; errors name the field and the limit.
    pub fn validate(&self) -> Result<PeerFilter, BridgeError> {
        let bad = |message: String| BridgeError::Config {
            path: "[udp]".into(),
            message,
        };
        if !(1..=MAX_PEER_TIMEOUT_MS).contains(&self.peer_timeout_ms) {
            return Err(bad(format!(
                "peer_timeout_ms = {} must be in 1..={MAX_PEER_TIMEOUT_MS}",
                self.peer_timeout_ms
            )));
        }
        if !(self.late_ms.is_finite() && self.late_ms >= 0.0) {
            return Err(bad(format!("late_ms = {} must be a finite number ≥ 0", self.late_ms)));
        }
        if let Some(g) = self.give_up_after_s
            && !(g.is_finite() && g >= 0.0)
        {
            return Err(bad(format!("give_up_after_s = {g} must be a finite number ≥ 0")));
        }
        if !(self.offset_window_s > 0.0 && self.offset_window_s <= MAX_OFFSET_WINDOW_S) {
            return Err(bad(format!(
                "offset_window_s = {} must be in (0, {MAX_OFFSET_WINDOW_S}] s",
                self.offset_window_s
            )));
        }
        match &self.peer {
            None => Ok(PeerFilter::Loopback),
            Some(p) => {
                if let Ok(a) = p.parse::<SocketAddr>() {
                    Ok(PeerFilter::Addr(a))
                } else if let Ok(ip) = p.parse::<std::net::IpAddr>() {
                    Ok(PeerFilter::Ip(ip))
                } else {
                    Err(bad(format!("peer = {p:?} is not an IP address or IP:PORT")))
                }
            }
        }
    }
}

/// What the sequence tracker says about a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqVerdict {
    /// First datagram of the first session: deliver.
    First,
    /// Next in order (possibly after `gap` missing ones): deliver.
    InOrder {
        /// Sequence numbers skipped.
        gap: u64,
    },
    /// A new sender session: deliver, tracker reset.
    NewSession,
    /// Already seen: drop.
    Duplicate,
    /// Older than the newest seen and not seen before: drop.
    OutOfOrder {
        /// Whether it filled a gap that had been counted missing.
        filled_gap: bool,
    },
    /// Far behind the newest (beyond the window): the newest was bogus; the tracker restarts
    /// here and the datagram is delivered. `undo_gap` is the gap the bogus jump had counted.
    Resync {
        /// Missing count to take back.
        undo_gap: u64,
    },
}

/// Sequence bookkeeping over a 128-datagram window (256 ms at 2 ms).
#[derive(Debug, Clone, Default)]
pub struct SeqTracker {
    session: Option<u32>,
    hi: u64,
    /// bit i set = sequence `hi - i` seen.
    seen: u128,
    /// Gap counted by the last jump beyond the window (taken back on a resync).
    last_jump_gap: u64,
}

impl SeqTracker {
    /// Classify and record one datagram.
    pub fn accept(&mut self, session: u32, seq: u64) -> SeqVerdict {
        match self.session {
            None => {
                self.reset(session, seq);
                SeqVerdict::First
            }
            Some(s) if s != session => {
                self.reset(session, seq);
                SeqVerdict::NewSession
            }
            Some(_) => {
                if seq > self.hi {
                    let d = seq - self.hi;
                    self.seen = if d >= 128 { 0 } else { self.seen << d };
                    self.seen |= 1;
                    self.hi = seq;
                    self.last_jump_gap = if d >= 128 { d - 1 } else { 0 };
                    SeqVerdict::InOrder { gap: d - 1 }
                } else {
                    let back = self.hi - seq;
                    if back >= 128 {
                        let undo_gap = std::mem::take(&mut self.last_jump_gap);
                        self.reset(session, seq);
                        SeqVerdict::Resync { undo_gap }
                    } else if self.seen & (1u128 << back) != 0 {
                        SeqVerdict::Duplicate
                    } else {
                        self.seen |= 1u128 << back;
                        SeqVerdict::OutOfOrder { filled_gap: true }
                    }
                }
            }
        }
    }

    fn reset(&mut self, session: u32, seq: u64) {
        self.session = Some(session);
        self.hi = seq;
        self.seen = 1;
        self.last_jump_gap = 0;
    }
}

/// A datagram as received, with the PC receive time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// The decoded datagram.
    pub datagram: Datagram,
    /// PC wall clock at receive, ns since the UNIX epoch.
    pub rx_unix_ns: i64,
}

impl Received {
    /// One-way latency [s] from the sender's stamp, if the sender stamped it.
    pub fn latency_s(&self) -> Option<f64> {
        (self.datagram.sent_unix_ns != 0)
            .then(|| self.rx_unix_ns.saturating_sub(self.datagram.sent_unix_ns) as f64 * 1e-9)
    }
}

/// Receives the datagram stream and yields frames in order.
#[derive(Debug)]
pub struct UdpSource {
    socket: UdpSocket,
    cfg: UdpSourceConfig,
    stop: StopFlag,
    tracker: SeqTracker,
    missing: u64,
    stats: Arc<StatsCounters>,
    offset: ClockOffsetEstimator,
    last_valid: Instant,
    peer_lost: bool,
    peer: PeerFilter,
    buf: Vec<u8>,
}

impl UdpSource {
    /// Bind the receiving socket.
    pub fn bind(cfg: UdpSourceConfig, stop: StopFlag) -> Result<Self, BridgeError> {
        let peer = cfg.validate()?;
        let socket = UdpSocket::bind(&cfg.bind).map_err(|e| BridgeError::io(format!("bind udp {}", cfg.bind), e))?;
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(|e| BridgeError::io("udp read timeout", e))?;
        Ok(UdpSource {
            socket,
            offset: ClockOffsetEstimator::new(cfg.offset_window_s),
            cfg,
            stop,
            tracker: SeqTracker::default(),
            missing: 0,
            stats: Arc::new(StatsCounters::default()),
            last_valid: Instant::now(),
            peer_lost: false,
            peer,
            buf: vec![0u8; 2048],
        })
    }

    /// The bound local address (useful with port 0).
    pub fn local_addr(&self) -> Result<SocketAddr, BridgeError> {
        self.socket
            .local_addr()
            .map_err(|e| BridgeError::io("udp local_addr", e))
    }

    /// Shared counters (for a GUI that reads them while another thread pulls frames).
    pub fn counters(&self) -> Arc<StatsCounters> {
        self.stats.clone()
    }

    /// Current clock-offset estimate, PC minus rig [s].
    pub fn clock_offset_s(&self) -> Option<f64> {
        self.offset.offset()
    }

    /// The next in-order datagram with its receive time; `None` when stopped.
    pub fn next_received(&mut self) -> Result<Option<Received>, BridgeError> {
        loop {
            match self.receive_until(None)? {
                Polled::Got(r) => return Ok(Some(r)),
                Polled::Stopped => return Ok(None),
                Polled::Quiet => continue,
            }
        }
    }

    /// Receives until a datagram is delivered, the stop flag is raised, or `deadline` passes.
    fn receive_until(&mut self, deadline: Option<Instant>) -> Result<Polled, BridgeError> {
        loop {
            if self.stop.is_stopped() {
                return Ok(Polled::Stopped);
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return Ok(Polled::Quiet);
            }
            let (n, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(x) => x,
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                    self.check_peer()?;
                    continue;
                }
                // A signal (Ctrl-C, SIGTERM) interrupted the wait: look at the stop flag.
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // ICMP port-unreachable echoes and similar transient errors: keep listening.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(BridgeError::io("udp recv", e)),
            };
            let rx_unix_ns = unix_now_ns();
            if !self.peer.accepts(&from) {
                StatsCounters::bump(&self.stats.foreign);
                continue;
            }
            StatsCounters::bump(&self.stats.received);
            let d = match datagram::decode(&self.buf[..n]) {
                Ok(d) => d,
                Err(_) => {
                    StatsCounters::bump(&self.stats.malformed);
                    self.check_peer()?;
                    continue;
                }
            };
            match self.tracker.accept(d.session, d.seq) {
                SeqVerdict::First => {}
                SeqVerdict::InOrder { gap } => self.missing = self.missing.saturating_add(gap),
                SeqVerdict::NewSession => {
                    StatsCounters::bump(&self.stats.reconnects);
                    self.peer_lost = false;
                    // A new rig session has a new clock origin.
                    self.offset = ClockOffsetEstimator::new(self.cfg.offset_window_s);
                }
                SeqVerdict::Resync { undo_gap } => {
                    self.missing = self.missing.saturating_sub(undo_gap);
                    StatsCounters::bump(&self.stats.resyncs);
                }
                SeqVerdict::Duplicate => {
                    StatsCounters::bump(&self.stats.duplicates);
                    continue;
                }
                SeqVerdict::OutOfOrder { filled_gap } => {
                    if filled_gap {
                        self.missing = self.missing.saturating_sub(1);
                        self.store_missing();
                    }
                    StatsCounters::bump(&self.stats.out_of_order);
                    continue;
                }
            }
            self.store_missing();
            self.last_valid = Instant::now();
            if self.peer_lost {
                self.peer_lost = false;
                StatsCounters::bump(&self.stats.reconnects);
            }
            let off = self.offset.update(d.frame.t_s, rx_unix_ns as f64 * 1e-9);
            self.stats
                .clock_offset_us
                .store((off * 1e6) as i64 as u64, std::sync::atomic::Ordering::Relaxed);
            let r = Received {
                datagram: d,
                rx_unix_ns,
            };
            // Latency from the sender's stamp when present, else from the offset estimate
            // (which is the minimum-delay sample, so this is delay above the best one).
            let lat = r.latency_s().unwrap_or(rx_unix_ns as f64 * 1e-9 - d.frame.t_s - off);
            if lat * 1e3 > self.cfg.late_ms {
                StatsCounters::bump(&self.stats.late);
            }
            StatsCounters::bump(&self.stats.delivered);
            return Ok(Polled::Got(r));
        }
    }

    fn store_missing(&self) {
        self.stats
            .missing
            .store(self.missing, std::sync::atomic::Ordering::Relaxed);
    }

    fn check_peer(&mut self) -> Result<(), BridgeError> {
        let quiet = self.last_valid.elapsed();
        if !self.peer_lost && quiet > Duration::from_millis(self.cfg.peer_timeout_ms) {
            self.peer_lost = true;
            StatsCounters::bump(&self.stats.peer_timeouts);
        }
        if let Some(g) = self.cfg.give_up_after_s
            && self.peer_lost
            && quiet.as_secs_f64() > g
        {
            return Err(BridgeError::PeerGone(format!(
                "no valid datagram on {} for {:.1} s",
                self.cfg.bind,
                quiet.as_secs_f64()
            )));
        }
        Ok(())
    }
}

/// What one bounded receive got.
enum Polled {
    Got(Received),
    Quiet,
    Stopped,
}

impl FrameSource for UdpSource {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        Ok(self.next_received()?.map(|r| r.datagram.frame))
    }
    fn next_within(&mut self, wait: Duration) -> Result<super::Pull, BridgeError> {
        Ok(match self.receive_until(Some(Instant::now() + wait))? {
            Polled::Got(r) => super::Pull::Frame(r.datagram.frame),
            Polled::Quiet => super::Pull::Quiet,
            Polled::Stopped => super::Pull::End,
        })
    }
    fn stats(&self) -> BridgeStats {
        self.stats.snapshot()
    }
    fn is_live(&self) -> bool {
        true
    }
    fn describe(&self) -> String {
        match self.socket.local_addr() {
            Ok(a) => format!("udp {a}"),
            Err(_) => format!("udp {}", self.cfg.bind),
        }
    }
}

/// Settings of a UDP sender (`[udp]` in `rig-sim.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UdpSenderConfig {
    /// Local address of the sending socket.
    pub bind: String,
    /// Where to send.
    pub target: String,
    /// Allow a target outside 127.0.0.0/8 / ::1. Off by default: nothing leaves the machine.
    pub allow_remote: bool,
}

impl Default for UdpSenderConfig {
    fn default() -> Self {
        UdpSenderConfig {
            bind: "127.0.0.1:0".into(),
            target: "127.0.0.1:47800".into(),
            allow_remote: false,
        }
    }
}

/// Sends frames as datagrams with a fresh session id and consecutive sequence numbers.
#[derive(Debug)]
pub struct UdpSender {
    socket: UdpSocket,
    target: SocketAddr,
    session: u32,
    seq: u64,
}

/// A session id that differs between sender starts (time and process id mixed, splitmix64).
pub fn fresh_session_id() -> u32 {
    let mut z = (unix_now_ns() as u64) ^ ((std::process::id() as u64) << 32);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as u32
}

impl UdpSender {
    /// Bind the sending socket and resolve the target (refused if not loopback, unless allowed).
    pub fn new(cfg: &UdpSenderConfig) -> Result<Self, BridgeError> {
        let target: SocketAddr = cfg.target.parse().map_err(|e| BridgeError::Config {
            path: "<udp>".into(),
            message: format!("target {:?}: {e}", cfg.target),
        })?;
        if !target.ip().is_loopback() && !cfg.allow_remote {
            return Err(BridgeError::Config {
                path: "<udp>".into(),
                message: format!("target {target} is not loopback; set allow_remote = true to send there"),
            });
        }
        let socket = UdpSocket::bind(&cfg.bind).map_err(|e| BridgeError::io(format!("bind udp {}", cfg.bind), e))?;
        Ok(UdpSender {
            socket,
            target,
            session: fresh_session_id(),
            seq: 0,
        })
    }

    /// Send one frame; returns the sequence number used.
    pub fn send(&mut self, frame: &Frame) -> Result<u64, BridgeError> {
        let seq = self.seq;
        let d = Datagram {
            session: self.session,
            seq,
            sent_unix_ns: unix_now_ns(),
            frame: *frame,
        };
        self.send_raw(&datagram::encode(&d))?;
        self.seq = self.seq.wrapping_add(1);
        Ok(seq)
    }

    /// Send raw bytes (tests inject malformed, duplicated and reordered datagrams with it).
    pub fn send_raw(&self, bytes: &[u8]) -> Result<(), BridgeError> {
        match self.socket.send_to(bytes, self.target) {
            Ok(_) => Ok(()),
            // Nobody listening yet: UDP drops it, like a real wire would.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(BridgeError::io(format!("udp send to {}", self.target), e)),
        }
    }

    /// This sender's session id.
    pub fn session(&self) -> u32 {
        self.session
    }

    /// The next sequence number.
    pub fn next_seq(&self) -> u64 {
        self.seq
    }

    /// Size of one datagram on the wire.
    pub const fn datagram_len() -> usize {
        DATAGRAM_LEN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracker_classifies() {
        let mut t = SeqTracker::default();
        assert_eq!(t.accept(7, 10), SeqVerdict::First);
        assert_eq!(t.accept(7, 11), SeqVerdict::InOrder { gap: 0 });
        assert_eq!(t.accept(7, 11), SeqVerdict::Duplicate);
        assert_eq!(t.accept(7, 14), SeqVerdict::InOrder { gap: 2 });
        assert_eq!(t.accept(7, 12), SeqVerdict::OutOfOrder { filled_gap: true });
        assert_eq!(t.accept(7, 12), SeqVerdict::Duplicate);
        assert_eq!(t.accept(7, 10), SeqVerdict::Duplicate);
        assert_eq!(t.accept(7, 1000), SeqVerdict::InOrder { gap: 985 });
        // 986 behind the newest: the jump to 1000 was bogus, start again at 14.
        assert_eq!(t.accept(7, 14), SeqVerdict::Resync { undo_gap: 985 });
        assert_eq!(t.accept(7, 15), SeqVerdict::InOrder { gap: 0 });
        assert_eq!(t.accept(8, 0), SeqVerdict::NewSession);
        assert_eq!(t.accept(8, 1), SeqVerdict::InOrder { gap: 0 });
    }

    #[test]
    fn a_spoofed_maximum_sequence_does_not_lock_out_the_stream() {
        let mut t = SeqTracker::default();
        assert_eq!(t.accept(1, 0), SeqVerdict::First);
        assert_eq!(t.accept(1, u64::MAX), SeqVerdict::InOrder { gap: u64::MAX - 1 });
        assert_eq!(t.accept(1, 1), SeqVerdict::Resync { undo_gap: u64::MAX - 1 });
        for k in 2..200 {
            assert_eq!(t.accept(1, k), SeqVerdict::InOrder { gap: 0 });
        }
    }
}
