//! Entry points: [`mirror`] (`crowntwin bridge`) over [`run_bridge`], [`run_rig_sim`] / [`RigSim`]
//! (`crowntwin rig-sim`), and the arming guard for writes to the rig.

use std::path::Path;
use std::time::{Duration, Instant};

use super::clock::unix_now_ns;
use super::config::{BridgeConfig, ReplayConfig, RigSimConfig, SourceConfig};
use super::record::{McapRecorder, RecordSummary};
use super::replay::{Paced, open_log};
use super::udp::{UdpSender, UdpSource};
use super::{BridgeError, BridgeStats, Frame, FrameSource, Pull, StopFlag};

pub use super::arm::{ArmGuard, MAX_TORQUE_SP_NM, RigWriter};

/// Open the source a bridge config names.
pub fn open_source(cfg: &BridgeConfig, stop: StopFlag) -> Result<Box<dyn FrameSource>, BridgeError> {
    match cfg.source {
        SourceConfig::Udp => Ok(Box::new(UdpSource::bind(cfg.udp.clone(), stop)?)),
        SourceConfig::Replay => Ok(Box::new(Paced::new(
            open_log(&cfg.replay.path)?,
            cfg.replay.speed,
            stop,
        )?)),
        #[cfg(feature = "bridge")]
        SourceConfig::Opcua => {
            let map = super::tagmap::TagMap::load(&cfg.opcua.tagmap)?;
            Ok(Box::new(super::opcua::OpcUaSource::connect(
                cfg.opcua.clone(),
                map,
                stop,
            )?))
        }
        #[cfg(not(feature = "bridge"))]
        SourceConfig::Opcua => Err(BridgeError::Unavailable("the OPC UA client")),
    }
}

/// What a bridge run did.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeSummary {
    /// Frames received.
    pub frames: u64,
    /// Final counters of the source.
    pub stats: BridgeStats,
    /// The recording, if one was made.
    pub recording: Option<RecordSummary>,
}

/// Longest wait for a frame before the bridge looks at its clock, stop flag and recording
/// (a quiet peer still ends the run on time and still gets its frames onto the disk).
pub const POLL: Duration = Duration::from_millis(100);

/// A live source quiet this long is reported (on stderr, with its counters and last problem),
/// and again every [`QUIET_REPEAT`] while it stays quiet: a peer that cannot be reached or
/// stopped answering is said within seconds, never a silent wait.
pub const QUIET_NOTICE: Duration = Duration::from_secs(2);
/// Interval of the repeated notice while a live source stays quiet.
pub const QUIET_REPEAT: Duration = Duration::from_secs(10);

/// The quiet notice for `source`, quiet for `quiet`.
pub fn quiet_message(source: &dyn FrameSource, quiet: Duration, frames: u64) -> String {
    let s = source.stats();
    format!(
        "{}: no frame for {:.1} s ({}; {} reconnects, {} peer timeouts){}",
        source.describe(),
        quiet.as_secs_f64(),
        if frames == 0 {
            "none received yet".to_string()
        } else {
            format!("{frames} received before")
        },
        s.reconnects,
        s.peer_timeouts,
        source.problem().map(|p| format!("; {p}")).unwrap_or_default()
    )
}

/// `crowntwin bridge --config bridge.toml [--record OUT.mcap] [--arm]`: read the configured
/// source, record it, and hand each frame to `on_frame` (the GUI, the model beside it).
///
/// Ends when the source ends, `stop` is raised, or `duration_s` / `max_frames` is reached —
/// checked at least every [`POLL`], also while the peer is quiet. The recording
/// ([`McapRecorder::create`]: never over an existing file) closes a chunk on its timer while
/// the peer is quiet. If the recording fails (disk full), the mirror goes on without it and
/// the run ends with [`BridgeError::Recording`] carrying the first error; if the source fails,
/// the recording is finished first (nothing recorded is lost) and then the error is returned.
pub fn run_bridge(
    cfg: BridgeConfig,
    record: Option<&Path>,
    stop: StopFlag,
    on_frame: &mut dyn FnMut(&Frame, &BridgeStats),
) -> Result<BridgeSummary, BridgeError> {
    let source = open_source(&cfg, stop.clone())?;
    run_bridge_with(cfg, source, record, stop, on_frame)
}

/// [`run_bridge`] with an already opened source.
pub fn run_bridge_with(
    cfg: BridgeConfig,
    source: Box<dyn FrameSource>,
    record: Option<&Path>,
    stop: StopFlag,
    on_frame: &mut dyn FnMut(&Frame, &BridgeStats),
) -> Result<BridgeSummary, BridgeError> {
    let rec = match record {
        Some(p) => Some(McapRecorder::create(p, cfg.record.clone())?),
        None => None,
    };
    run_bridge_recording(cfg, source, rec, stop, on_frame)
}

/// [`run_bridge_with`] with an already created recorder (e.g. one made with
/// [`McapRecorder::create_replacing`] for `--force`).
pub fn run_bridge_recording(
    cfg: BridgeConfig,
    mut source: Box<dyn FrameSource>,
    mut rec: Option<McapRecorder>,
    stop: StopFlag,
    on_frame: &mut dyn FnMut(&Frame, &BridgeStats),
) -> Result<BridgeSummary, BridgeError> {
    cfg.validate()?;
    let start = Instant::now();
    let mut frames = 0u64;
    let mut rec_failed: Option<BridgeError> = None;
    let mut failed_files = Vec::new();
    let mut failed_frames = 0;
    let mut last_frame = Instant::now();
    let mut next_notice = QUIET_NOTICE;
    let result = loop {
        if stop.is_stopped()
            || cfg.max_frames.is_some_and(|m| frames >= m)
            || cfg.duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d)
        {
            break Ok(());
        }
        let wait = match cfg.duration_s {
            Some(d) => POLL.min(Duration::from_secs_f64(
                (d - start.elapsed().as_secs_f64()).clamp(0.0, 1.0),
            )),
            None => POLL,
        };
        let pulled = source.next_within(wait);
        if source.is_live() && !matches!(pulled, Ok(Pull::Frame(_))) && last_frame.elapsed() >= next_notice {
            eprintln!("{}", quiet_message(source.as_ref(), last_frame.elapsed(), frames));
            next_notice = last_frame.elapsed() + QUIET_REPEAT;
        }
        let written = match pulled {
            Ok(Pull::Frame(f)) => {
                if source.is_live() && last_frame.elapsed() >= QUIET_NOTICE && frames > 0 {
                    eprintln!(
                        "{}: frames again after {:.1} s",
                        source.describe(),
                        last_frame.elapsed().as_secs_f64()
                    );
                }
                last_frame = Instant::now();
                next_notice = QUIET_NOTICE;
                frames += 1;
                let stats = source.stats();
                let w = rec.as_mut().map(|r| {
                    let now = unix_now_ns().max(0) as u64;
                    r.write_frame(&f, now).and_then(|()| r.maybe_write_stats(&stats, now))
                });
                on_frame(&f, &stats);
                w
            }
            Ok(Pull::Quiet) => rec.as_mut().map(McapRecorder::tick),
            Ok(Pull::End) => break Ok(()),
            Err(e) => break Err(e),
        };
        if let Some(Err(e)) = written
            && let Some(r) = rec.take()
        {
            // The disk refused: keep mirroring, keep the first error, close what we can.
            eprintln!("recording stopped: {e}; the mirror goes on");
            failed_frames = r.frames();
            failed_files = r.files().to_vec();
            let _ = r.finish();
            rec_failed = Some(e);
        }
    };
    let stats = source.stats();
    let recording = match rec {
        Some(r) => match r.finish() {
            Ok(s) => Some(s),
            // The source's error, if any, is the one to report; the recording's comes second.
            Err(e) if result.is_ok() => return Err(e),
            Err(_) => None,
        },
        None => None,
    };
    result?;
    if frames == 0 && source.is_live() {
        return Err(BridgeError::NoFrames {
            peer: source.describe(),
            waited_s: start.elapsed().as_secs_f64(),
            reconnects: stats.reconnects,
            peer_timeouts: stats.peer_timeouts,
            problem: source.problem(),
        });
    }
    if let Some(cause) = rec_failed {
        return Err(BridgeError::Recording {
            frames: failed_frames,
            mirrored: frames,
            files: failed_files,
            cause: Box::new(cause),
        });
    }
    Ok(BridgeSummary {
        frames,
        stats,
        recording,
    })
}

/// What `crowntwin bridge` is asked: a config file, where to record, and the command line's
/// `--arm` and `--force`.
#[derive(Debug, Clone)]
pub struct MirrorRequest {
    /// The bridge configuration file.
    pub config: std::path::PathBuf,
    /// Record to this MCAP file (an existing one is kept and the next free `NAME.k.mcap` taken,
    /// unless `force`).
    pub record: Option<std::path::PathBuf>,
    /// Allow writes to the rig (or the config's `armed`).
    pub arm: bool,
    /// Replace an existing recording file.
    pub force: bool,
}

/// What a bridge run reports while it runs ([`mirror`]): its text view is the line the
/// command line prints.
#[derive(Debug)]
pub enum MirrorStatus<'a> {
    /// The source is open: its description (a port given as 0 shows the one the system chose).
    Mirroring(String),
    /// The recording's first file.
    RecordingTo(&'a Path),
    /// The latest frame and the source's counters, at most once a second.
    Frame(&'a Frame, &'a BridgeStats),
}

impl std::fmt::Display for MirrorStatus<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MirrorStatus::Mirroring(s) => write!(f, "mirroring {s}"),
            MirrorStatus::RecordingTo(p) => write!(f, "recording to {}", p.display()),
            MirrorStatus::Frame(frame, stats) => {
                write!(
                    f,
                    "t {:.2} s  hookload {:.0} N  {}",
                    frame.t_s,
                    frame.hookload_n(),
                    stats
                )
            }
        }
    }
}

/// What a bridge run did, in words: the frames and counters, then the recording.
impl std::fmt::Display for BridgeSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} frames; {}", self.frames, self.stats)?;
        if let Some(r) = &self.recording {
            write!(f, "\nrecording: {r}")?;
        }
        Ok(())
    }
}

/// `crowntwin bridge`: loads the config, checks the recording under the output rule (never
/// the config, the tag map or the replayed log; checked before the source is opened, so
/// nothing is read from a file about to be replaced), opens the source and the recording and
/// runs [`run_bridge_recording`] until the source ends or `stop` is raised. `status` hears the
/// source, the recording's file and, at most once a second, the latest frame.
pub fn mirror(
    req: &MirrorRequest,
    stop: StopFlag,
    status: &mut dyn FnMut(&MirrorStatus<'_>),
) -> Result<BridgeSummary, BridgeError> {
    let mut cfg = BridgeConfig::load(&req.config)?;
    cfg.armed |= req.arm;
    let policy =
        crate::data::output::Policy::new(std::iter::once(req.config.clone()).chain(cfg.input_files()), req.force);
    if let Some(p) = &req.record {
        policy.file_numbered(p)?;
    }
    let source = open_source(&cfg, stop.clone())?;
    status(&MirrorStatus::Mirroring(source.describe()));
    let rec = match &req.record {
        Some(p) => Some(McapRecorder::create_under(p, cfg.record.clone(), &policy)?),
        None => None,
    };
    if let Some(f) = rec.as_ref().and_then(|r| r.files().first()) {
        status(&MirrorStatus::RecordingTo(f));
    }
    let mut last = Instant::now();
    run_bridge_recording(cfg, source, rec, stop, &mut |frame, stats| {
        if last.elapsed().as_secs_f64() >= 1.0 {
            last = Instant::now();
            status(&MirrorStatus::Frame(frame, stats));
        }
    })
}

/// The source of a rig simulator's `[replay]`: its log, repeating if asked (unpaced).
pub fn replay_source(cfg: &ReplayConfig) -> Result<Box<dyn FrameSource>, BridgeError> {
    let first = open_log(&cfg.path)?;
    if cfg.repeat {
        Ok(Box::new(Repeat {
            path: cfg.path.clone(),
            inner: first,
            t_shift: 0.0,
            last_t: 0.0,
            loops: 0,
        }))
    } else {
        Ok(first)
    }
}

/// Replays a log over and over, shifting time so it stays monotonic.
struct Repeat {
    path: std::path::PathBuf,
    inner: Box<dyn FrameSource>,
    t_shift: f64,
    last_t: f64,
    loops: u64,
}

impl FrameSource for Repeat {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        for _ in 0..2 {
            if let Some(mut f) = self.inner.next()? {
                f.t_s += self.t_shift;
                self.last_t = f.t_s;
                return Ok(Some(f));
            }
            self.inner = open_log(&self.path)?;
            self.t_shift = self.last_t + 0.015;
            self.loops += 1;
        }
        Ok(None)
    }
    fn stats(&self) -> BridgeStats {
        self.inner.stats()
    }
    fn describe(&self) -> String {
        format!("{} (repeat {})", self.inner.describe(), self.loops)
    }
}

/// What a simulator run served.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigSimSummary {
    /// Frames served.
    pub frames: u64,
    /// UDP datagrams sent.
    pub udp_sent: u64,
    /// OPC UA publishes.
    pub opcua_published: u64,
}

/// What the simulator served, in words.
impl std::fmt::Display for RigSimSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "served {} frames: {} UDP datagrams sent, {} OPC UA publishes",
            self.frames, self.udp_sent, self.opcua_published
        )
    }
}

/// A running rig simulator (UDP sender and/or OPC UA server) fed by any frame source.
pub struct RigSim {
    thread: Option<std::thread::JoinHandle<Result<RigSimSummary, BridgeError>>>,
    stop: StopFlag,
    udp_session: Option<u32>,
    #[cfg(feature = "bridge")]
    opcua: Option<std::sync::Arc<super::opcua::OpcUaRigServer>>,
    #[cfg(feature = "bridge")]
    _rt: Option<tokio::runtime::Runtime>,
}

impl RigSim {
    /// Start serving `source` (paced at [`RigSimConfig::speed`] × real time).
    pub fn start(cfg: RigSimConfig, source: Box<dyn FrameSource>, stop: StopFlag) -> Result<RigSim, BridgeError> {
        cfg.validate()?;
        let mut paced = Paced::new(source, cfg.speed(), stop.clone())?;
        let mut udp = if cfg.udp.enabled {
            Some(UdpSender::new(&cfg.udp.sender)?)
        } else {
            None
        };
        let udp_session = udp.as_ref().map(UdpSender::session);
        #[cfg(feature = "bridge")]
        let (rt, opcua) = if cfg.opcua.enabled {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .thread_name("crowntwin-rig-sim")
                .enable_all()
                .build()
                .map_err(|e| BridgeError::io("tokio runtime", e))?;
            let server = rt.block_on(super::opcua::OpcUaRigServer::start(&cfg.opcua))?;
            (Some(rt), Some(std::sync::Arc::new(server)))
        } else {
            (None, None)
        };
        #[cfg(not(feature = "bridge"))]
        if cfg.opcua.enabled {
            return Err(BridgeError::Unavailable("the OPC UA server"));
        }
        #[cfg(feature = "bridge")]
        let server = opcua.clone();
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name("rig-sim".into())
            .spawn(move || {
                let start = Instant::now();
                let mut s = RigSimSummary::default();
                loop {
                    if stop2.is_stopped()
                        || cfg.max_frames.is_some_and(|m| s.frames >= m)
                        || cfg.duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d)
                    {
                        break;
                    }
                    let Some(f) = paced.next()? else { break };
                    s.frames += 1;
                    if let Some(u) = udp.as_mut() {
                        u.send(&f)?;
                        s.udp_sent += 1;
                    }
                    #[cfg(feature = "bridge")]
                    if let Some(srv) = server.as_ref() {
                        srv.publish(&f)?;
                        s.opcua_published += 1;
                    }
                }
                Ok(s)
            })
            .map_err(|e| BridgeError::io("spawn rig-sim thread", e))?;
        Ok(RigSim {
            thread: Some(thread),
            stop,
            udp_session,
            #[cfg(feature = "bridge")]
            opcua,
            #[cfg(feature = "bridge")]
            _rt: rt,
        })
    }

    /// The OPC UA endpoint URL, if serving OPC UA.
    pub fn opcua_endpoint(&self) -> Option<String> {
        #[cfg(feature = "bridge")]
        {
            self.opcua.as_ref().map(|s| s.endpoint_url())
        }
        #[cfg(not(feature = "bridge"))]
        {
            None
        }
    }

    /// The OPC UA server (writes received, tag map), if serving OPC UA.
    #[cfg(feature = "bridge")]
    pub fn opcua_server(&self) -> Option<&super::opcua::OpcUaRigServer> {
        self.opcua.as_deref()
    }

    /// Session id of the UDP stream, if sending.
    pub fn udp_session(&self) -> Option<u32> {
        self.udp_session
    }

    /// Whether the serving thread has ended (source exhausted or error).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Wait for the end of the source (or the stop flag) and shut the servers down.
    pub fn join(mut self) -> Result<RigSimSummary, BridgeError> {
        let r = match self.thread.take() {
            Some(t) => t
                .join()
                .unwrap_or_else(|_| Err(BridgeError::OpcUa("rig-sim thread panicked".into()))),
            None => Ok(RigSimSummary::default()),
        };
        self.shutdown();
        r
    }

    /// Stop serving now (like pulling the plug: clients see the peer go away).
    pub fn stop(self) -> Result<RigSimSummary, BridgeError> {
        self.stop.stop();
        self.join()
    }

    fn shutdown(&mut self) {
        #[cfg(feature = "bridge")]
        if let Some(s) = self.opcua.take() {
            s.shutdown();
        }
    }
}

impl Drop for RigSim {
    fn drop(&mut self) {
        self.stop.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.shutdown();
    }
}

/// `crowntwin rig-sim --config ...`: serve `source` until it ends or `stop` is raised.
pub fn run_rig_sim(
    cfg: RigSimConfig,
    source: Box<dyn FrameSource>,
    stop: StopFlag,
) -> Result<RigSimSummary, BridgeError> {
    RigSim::start(cfg, source, stop)?.join()
}
