//! Hardware bridge: mirror live rig data into the twin, record it, never lose it.
//!
//! # Pieces
//! - [`Frame`] and [`CHANNELS`]: one sample of the rig, the 11 channels of the rig log in
//!   log order and units (docs/rig.md §7).
//! - [`FrameSource`]: the one trait every source implements — the UDP stream
//!   ([`udp::UdpSource`]), the OPC UA client ([`opcua::OpcUaSource`], feature `bridge`),
//!   rig-log CSV and MCAP replay ([`replay`]) and the twin's own plant ([`plant`]).
//! - [`datagram`]: the binary 2 ms datagram (layout documented there).
//! - [`record`]: crash-tolerant MCAP recording and recovery of truncated files.
//! - [`tagmap`]: the OPC UA tag map (node ids, scale/offset, units, modes).
//! - [`clock`]: mockable clocks and the rig↔PC clock-offset estimator.
//! - [`arm`]: the write path — [`arm::RigWriter`], the arming guard, the setpoint limiter.
//! - [`run`]: the entry points [`run_bridge`] and [`run_rig_sim`].
//! - [`bench`]: loss/latency measurement of the UDP and OPC UA paths.
//!
//! # Why a blocking pull trait
//! `FrameSource::next` blocks until the next frame (or end of stream) and returns it by value.
//! The consumers — the simulation loop, the recorder, a GUI worker thread — own their loops
//! (the "caller owns the loop" rule of the architecture), and a pull API gives them
//! back-pressure and a deterministic order for free. Replay and the plant are naturally
//! synchronous; the UDP path is a plain `std::net` socket with a read timeout (no runtime, lowest
//! latency); only the OPC UA client is async, and it runs on its own tokio runtime behind a
//! bounded channel, so async never leaks into the rest of the twin and `--no-default-features`
//! builds the bridge minus OPC UA without tokio. A live source never returns `Ok(None)` on a
//! quiet peer: it reconnects with backoff and keeps waiting until its [`StopFlag`] is raised.
//!
//! # Safety
//! Everything is read-only unless a [`run::ArmGuard`] is armed (`--arm`) *and* the latest frame
//! shows no alarm. Servers and senders bind to loopback unless configured otherwise.

#![deny(missing_docs)]

pub mod arm;
pub mod bench;
pub mod clock;
pub mod config;
pub mod datagram;
#[cfg(feature = "bridge")]
pub mod opcua;
pub mod record;
pub mod replay;
pub mod run;
pub mod tagmap;
pub mod udp;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::control::{self, safety::Alarm};
pub use config::{BridgeConfig, RigSimConfig, RigSimSource, SourceConfig};
pub use run::{ArmGuard, BridgeSummary, RigSimSummary, run_bridge, run_rig_sim};

/// Number of measured channels in a frame.
pub const N_CHANNELS: usize = crate::data::channels::N;

/// The 11 channels of the rig log, in log order, with their units (docs/rig.md §7): the
/// names and units of the one channel table, [`crate::data::channels::CHANNELS`].
pub const CHANNELS: [(&str, &str); N_CHANNELS] = {
    let mut a = [("", ""); N_CHANNELS];
    let mut i = 0;
    while i < N_CHANNELS {
        a[i] = (
            crate::data::channels::CHANNELS[i].name,
            crate::data::channels::CHANNELS[i].unit,
        );
        i += 1;
    }
    a
};

/// Index of a channel name in [`CHANNELS`], if it is one.
pub fn channel_index(name: &str) -> Option<usize> {
    CHANNELS.iter().position(|(n, _)| *n == name)
}

/// Control mode of the PLC (docs/rig.md §4, the log's `control_mode`, §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Mode {
    /// Passive: constant-tension setpoint 0, the drive only cancels its own friction.
    #[default]
    Follow = 0,
    /// PI feedback on hookload only.
    Fb = 1,
    /// LuGre feed-forward only.
    Ff = 2,
    /// Feedback and feed-forward combined.
    Ffb = 3,
}

impl Mode {
    /// Decode the wire value; `None` for anything else.
    pub fn from_u8(v: u8) -> Option<Mode> {
        match v {
            0 => Some(Mode::Follow),
            1 => Some(Mode::Fb),
            2 => Some(Mode::Ff),
            3 => Some(Mode::Ffb),
            _ => None,
        }
    }

    /// The log's spelling (`follow`, `fb`, `ff`, `ffb`): the crate's one [`control::Mode`]'s.
    pub fn as_str(self) -> &'static str {
        control::Mode::from(self).as_str()
    }

    /// Parse the log's spelling.
    pub fn parse(s: &str) -> Option<Mode> {
        match s.trim().to_ascii_lowercase().as_str() {
            "follow" | "passive" => Some(Mode::Follow),
            "fb" => Some(Mode::Fb),
            "ff" => Some(Mode::Ff),
            "ffb" => Some(Mode::Ffb),
            _ => None,
        }
    }
}

/// One sample of the rig: rig-clock time, the 11 channels in [`CHANNELS`] order and units,
/// the control mode and the PLC alarm word.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Frame {
    /// Rig clock [s] (time since the PLC logger started).
    pub t_s: f64,
    /// Channel values in [`CHANNELS`] order and units.
    pub values: [f64; N_CHANNELS],
    /// Control mode.
    pub mode: Mode,
    /// PLC alarm bits; 0 = no alarm.
    pub alarms: u32,
}

impl Frame {
    /// Value of a channel by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        channel_index(name).map(|i| self.values[i])
    }

    /// The hookload (WT002, the load cell under the crown block), N.
    pub fn hookload_n(&self) -> f64 {
        self.values[crate::data::channels::ix::HOOK]
    }

    /// True when any alarm bit is set.
    pub fn alarm_active(&self) -> bool {
        self.alarms != 0
    }
}

/// Errors of the bridge. Network and file problems come back as values, never as panics.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// An I/O operation failed.
    #[error("{context}: {cause}")]
    Io {
        /// What was being done.
        context: String,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// A configuration or tag-map file is invalid.
    #[error("config {path}: {message}")]
    Config {
        /// File (or `<inline>`).
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A rig-log CSV file is malformed.
    #[error("{path}:{line}: {message}")]
    Csv {
        /// File.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A datagram could not be decoded.
    #[error("datagram: {0}")]
    Datagram(datagram::DecodeError),
    /// An MCAP file could not be written or read.
    #[error("mcap {context}: {message}")]
    Mcap {
        /// What was being done.
        context: String,
        /// The mcap crate's message.
        message: String,
    },
    /// OPC UA failure (connect, subscribe, serve).
    #[error("opc ua: {0}")]
    OpcUa(String),
    /// A write to the rig was refused by the arming guard.
    #[error("write refused: {0}")]
    Refused(String),
    /// A feature is not compiled in.
    #[error("{0} is not available: crowntwin was built without the `bridge` feature")]
    Unavailable(&'static str),
    /// The simulated plant a rig simulator serves cannot go on (it diverged, or a sensor term
    /// read a non-finite value): it stops instead of serving NaNs.
    #[error("simulated plant: {0}")]
    Plant(Box<dyn std::error::Error + Send + Sync>),
    /// A live source delivered no frame in the whole run.
    #[error(
        "no frame from {peer} in {waited_s:.1} s ({reconnects} reconnects, {peer_timeouts} peer timeouts){}",
        problem.as_ref().map(|p| format!("; last problem: {p}")).unwrap_or_default()
    )]
    NoFrames {
        /// The source.
        peer: String,
        /// How long the run waited, s.
        waited_s: f64,
        /// Reconnects counted.
        reconnects: u64,
        /// Peer timeouts counted.
        peer_timeouts: u64,
        /// The source's last problem.
        problem: Option<String>,
    },
    /// The peer stayed away longer than the configured limit.
    #[error("peer gone: {0}")]
    PeerGone(String),
    /// An input file is not a regular file, too large or unreadable.
    #[error(transparent)]
    Input(#[from] crate::data::input::InputError),
    /// An output file could not be written (exists, same as the input, file system).
    #[error(transparent)]
    Output(#[from] crate::data::output::OutputError),
    /// The recording failed while the mirror went on; what it saved is listed.
    #[error("recording stopped after {frames} frames in {files:?} (the mirror went on: {mirrored} frames): {cause}")]
    Recording {
        /// Frames written before the failure.
        frames: u64,
        /// Frames the mirror handed on in all.
        mirrored: u64,
        /// Files written.
        files: Vec<std::path::PathBuf>,
        /// The first error (a later one while finishing does not replace it).
        cause: Box<BridgeError>,
    },
}

impl From<datagram::DecodeError> for BridgeError {
    fn from(e: datagram::DecodeError) -> Self {
        BridgeError::Datagram(e)
    }
}

impl BridgeError {
    /// Shorthand for an [`BridgeError::Io`] with context.
    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        BridgeError::Io {
            context: context.into(),
            cause: source,
        }
    }
}

/// A pull source of frames: live (UDP, OPC UA), replayed (CSV, MCAP) or simulated.
///
/// `next` blocks until the next frame is available and returns `Ok(None)` at the end of the
/// stream (end of file, or the source's [`StopFlag`] was raised). Live sources handle peer loss
/// themselves (reconnect with backoff) and keep counting in [`BridgeStats`].
pub trait FrameSource: Send {
    /// The next frame, or `None` at end of stream.
    fn next(&mut self) -> Result<Option<Frame>, BridgeError>;

    /// A snapshot of the source's counters.
    fn stats(&self) -> BridgeStats {
        BridgeStats::default()
    }

    /// Human-readable description (`udp 127.0.0.1:40000`, `csv run.csv`, ...).
    fn describe(&self) -> String;

    /// Whether frames come from a peer over the network (UDP, OPC UA) rather than a file or the
    /// twin's own plant: a live source that never delivers a frame is a failed run.
    fn is_live(&self) -> bool {
        false
    }

    /// The source's latest connection problem, if it has one now (the OPC UA client's last
    /// connect or session error).
    fn problem(&self) -> Option<String> {
        None
    }

    /// The write path to the rig, for a source that has one (the OPC UA client); every write
    /// still goes through a [`run::ArmGuard`].
    fn as_writer(&mut self) -> Option<&mut dyn arm::RigWriter> {
        None
    }

    /// The next frame if one arrives within `wait`, for a reader with other work between
    /// frames (the HMI's queued writes, which must not wait for a quiet rig). The default
    /// blocks as [`FrameSource::next`]; the OPC UA client (the source with a write path) waits
    /// at most `wait`.
    fn next_within(&mut self, wait: std::time::Duration) -> Result<Pull, BridgeError> {
        let _ = wait;
        Ok(match self.next()? {
            Some(f) => Pull::Frame(f),
            None => Pull::End,
        })
    }
}

/// What [`FrameSource::next_within`] got.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pull {
    /// A frame.
    Frame(Frame),
    /// Nothing within the wait; the stream goes on.
    Quiet,
    /// End of stream (or stopped).
    End,
}

impl FrameSource for Box<dyn FrameSource> {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        (**self).next()
    }
    fn stats(&self) -> BridgeStats {
        (**self).stats()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn is_live(&self) -> bool {
        (**self).is_live()
    }
    fn problem(&self) -> Option<String> {
        (**self).problem()
    }
    fn as_writer(&mut self) -> Option<&mut dyn arm::RigWriter> {
        (**self).as_writer()
    }
    fn next_within(&mut self, wait: std::time::Duration) -> Result<Pull, BridgeError> {
        (**self).next_within(wait)
    }
}

/// A frame source over an in-memory list (tests, and a handy adapter).
#[derive(Debug, Clone, Default)]
pub struct VecSource {
    frames: std::collections::VecDeque<Frame>,
}

impl VecSource {
    /// A source that yields `frames` in order, then ends.
    pub fn new(frames: Vec<Frame>) -> Self {
        VecSource { frames: frames.into() }
    }
}

impl FrameSource for VecSource {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        Ok(self.frames.pop_front())
    }
    fn describe(&self) -> String {
        format!("memory ({} frames left)", self.frames.len())
    }
}

/// A cloneable stop request shared between a source and whoever runs it (Ctrl-C, a test).
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A new, lowered flag.
    pub fn new() -> Self {
        StopFlag::default()
    }
    /// Raise the flag: sources return `Ok(None)` soon after.
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    /// Whether the flag is raised.
    pub fn is_stopped(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Snapshot of a source's counters (the "visible counter" of the HMI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct BridgeStats {
    /// Datagrams / notifications / rows read from the peer or file.
    pub received: u64,
    /// Frames handed to the consumer.
    pub delivered: u64,
    /// Inputs that failed to decode (length, magic, version, CRC, mode, NaN time, bad value type).
    pub malformed: u64,
    /// Datagrams whose sequence number had already been delivered.
    pub duplicates: u64,
    /// Datagrams that arrived after a newer one; dropped so rig time stays monotonic.
    pub out_of_order: u64,
    /// Datagrams delivered in order but older than the late threshold (latency above limit).
    pub late: u64,
    /// Sequence numbers never received (gaps), net of out-of-order arrivals that filled them.
    pub missing: u64,
    /// Times the peer went quiet longer than the peer timeout.
    pub peer_timeouts: u64,
    /// Successful (re)connections after the first, or new sender sessions on UDP.
    pub reconnects: u64,
    /// Latest rig→PC clock offset estimate, PC time minus rig time, in microseconds.
    pub clock_offset_us: i64,
    /// Datagrams from an address other than the configured peer (dropped).
    #[serde(default)]
    pub foreign: u64,
    /// Times the sequence tracker resynchronised on a jump (a spoofed or corrupt number).
    #[serde(default)]
    pub resyncs: u64,
}

/// Largest |PC − rig| clock offset shown as a number: beyond it the two clocks count from
/// different origins (the rig's from its start, the PC's from the calendar) and the difference
/// says nothing about latency.
pub const MAX_SHOWN_CLOCK_OFFSET_US: i64 = 3_600_000_000;

/// The clock offset in words: milliseconds, or that the clocks have different origins.
pub fn clock_offset_words(us: i64) -> String {
    if us.unsigned_abs() <= MAX_SHOWN_CLOCK_OFFSET_US as u64 {
        format!("{:.3} ms", us as f64 * 1e-3)
    } else {
        "not comparable (the rig's clock counts from its own start)".to_string()
    }
}

/// The counters in words, as the CLI prints them: what arrived, what was lost or refused
/// (only the counters that are not zero), the clock offset.
impl std::fmt::Display for BridgeStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} received, {} delivered", self.received, self.delivered)?;
        for (n, what) in [
            (self.missing, "lost"),
            (self.duplicates, "duplicated"),
            (self.out_of_order, "out of order"),
            (self.late, "late"),
            (self.malformed, "malformed"),
            (self.foreign, "from a foreign address"),
            (self.resyncs, "sequence resynchronisations"),
            (self.peer_timeouts, "peer timeouts"),
            (self.reconnects, "reconnects"),
        ] {
            if n > 0 {
                write!(f, ", {n} {what}")?;
            }
        }
        write!(f, "; clock offset {}", clock_offset_words(self.clock_offset_us))
    }
}

/// Shared atomic counters behind [`BridgeStats`], cheap to update from any thread.
#[derive(Debug, Default)]
pub struct StatsCounters {
    /// See [`BridgeStats::received`].
    pub received: AtomicU64,
    /// See [`BridgeStats::delivered`].
    pub delivered: AtomicU64,
    /// See [`BridgeStats::malformed`].
    pub malformed: AtomicU64,
    /// See [`BridgeStats::duplicates`].
    pub duplicates: AtomicU64,
    /// See [`BridgeStats::out_of_order`].
    pub out_of_order: AtomicU64,
    /// See [`BridgeStats::late`].
    pub late: AtomicU64,
    /// See [`BridgeStats::missing`].
    pub missing: AtomicU64,
    /// See [`BridgeStats::peer_timeouts`].
    pub peer_timeouts: AtomicU64,
    /// See [`BridgeStats::reconnects`].
    pub reconnects: AtomicU64,
    /// See [`BridgeStats::clock_offset_us`] (stored as the i64's bits).
    pub clock_offset_us: AtomicU64,
    /// See [`BridgeStats::foreign`].
    pub foreign: AtomicU64,
    /// See [`BridgeStats::resyncs`].
    pub resyncs: AtomicU64,
}

impl StatsCounters {
    /// Add one to a counter.
    pub fn bump(c: &AtomicU64) {
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Take a snapshot.
    pub fn snapshot(&self) -> BridgeStats {
        let l = |c: &AtomicU64| c.load(Ordering::Relaxed);
        BridgeStats {
            received: l(&self.received),
            delivered: l(&self.delivered),
            malformed: l(&self.malformed),
            duplicates: l(&self.duplicates),
            out_of_order: l(&self.out_of_order),
            late: l(&self.late),
            missing: l(&self.missing),
            peer_timeouts: l(&self.peer_timeouts),
            reconnects: l(&self.reconnects),
            clock_offset_us: l(&self.clock_offset_us) as i64,
            foreign: l(&self.foreign),
            resyncs: l(&self.resyncs),
        }
    }
}

/// Alarm bit of a PLC instability trip ([`Alarm::Instability`]).
pub const ALARM_INSTABILITY: u32 = 1 << 0;
/// Alarm bit of a PLC saturation trip ([`Alarm::Saturation`]).
pub const ALARM_SATURATION: u32 = 1 << 1;
/// Alarm bit of a PLC stroke-end trip ([`Alarm::StrokeEnd`]).
pub const ALARM_STROKE_END: u32 = 1 << 2;
/// Alarm bit of a non-finite measurement trip ([`Alarm::NonFinite`]).
pub const ALARM_NON_FINITE: u32 = 1 << 3;

/// The alarm word of a PLC's alarms (each kind one bit; they latch, as the PLC's trips do).
pub fn alarm_bits(alarms: &[Alarm]) -> u32 {
    alarms.iter().fold(0, |w, a| {
        w | match a {
            Alarm::Instability { .. } => ALARM_INSTABILITY,
            Alarm::Saturation { .. } => ALARM_SATURATION,
            Alarm::StrokeEnd { .. } => ALARM_STROKE_END,
            Alarm::NonFinite { .. } => ALARM_NON_FINITE,
        }
    })
}

/// The rig's modes are the thesis's four of the crate's one [`control::Mode`].
impl From<Mode> for control::Mode {
    fn from(m: Mode) -> control::Mode {
        match m {
            Mode::Follow => control::Mode::Follow,
            Mode::Fb => control::Mode::Fb,
            Mode::Ff => control::Mode::Ff,
            Mode::Ffb => control::Mode::Ffb,
        }
    }
}

/// A mode the rig's PLC has (the bridge's checked subset), or the mode back when it has not.
impl TryFrom<control::Mode> for Mode {
    type Error = control::Mode;
    fn try_from(m: control::Mode) -> Result<Mode, control::Mode> {
        match m {
            control::Mode::Follow => Ok(Mode::Follow),
            control::Mode::Fb => Ok(Mode::Fb),
            control::Mode::Ff => Ok(Mode::Ff),
            control::Mode::Ffb => Ok(Mode::Ffb),
            other => Err(other),
        }
    }
}
