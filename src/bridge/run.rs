//! Entry points: [`run_bridge`] (`crowntwin bridge`), [`run_rig_sim`] / [`RigSim`]
//! (`crowntwin rig-sim`), and the arming guard for writes to the rig.

use std::path::Path;
use std::time::{Duration, Instant};

use super::clock::unix_now_ns;
use super::config::{BridgeConfig, ReplayConfig, RigSimConfig, RigSimSource, SourceConfig};
use super::record::{McapRecorder, RecordSummary};
use super::replay::{Paced, open_log};
use super::udp::{UdpSender, UdpSource};
use super::{BridgeError, BridgeStats, Frame, FrameSource, Mode, StopFlag};

/// Largest torque setpoint accepted [Nm]: 1.6 kN max rack force (RIG.md §1) through the
/// 50 mm pinion (r = 0.025 m) and gear 50: 1600 · 0.025 / 50 = 0.8 Nm.
pub const MAX_TORQUE_SP_NM: f64 = 1600.0 * 0.025 / 50.0;

/// Something that can write to the rig (the OPC UA client does).
pub trait RigWriter {
    /// Write the drive torque setpoint [Nm].
    fn write_setpoint(&mut self, torque_nm: f64) -> Result<(), BridgeError>;
    /// Write the control mode.
    fn write_mode(&mut self, mode: Mode) -> Result<(), BridgeError>;
}

/// Read-only unless armed: every write to the rig goes through here.
///
/// A write needs all of: `armed` (the `--arm` flag), `confirm()` (the GUI confirmation),
/// no alarm bit in the latest rig frame, no alarm shown by the twin, and a finite setpoint
/// within ±[`MAX_TORQUE_SP_NM`].
#[derive(Debug, Clone, Default)]
pub struct ArmGuard {
    armed: bool,
    confirmed: bool,
    rig_alarms: u32,
    twin_alarm: bool,
    refused: u64,
}

impl ArmGuard {
    /// A guard; `armed` comes from `--arm` only.
    pub fn new(armed: bool) -> Self {
        ArmGuard {
            armed,
            ..ArmGuard::default()
        }
    }
    /// The operator confirmed (GUI dialog).
    pub fn confirm(&mut self) {
        self.confirmed = true;
    }
    /// Withdraw the confirmation.
    pub fn revoke(&mut self) {
        self.confirmed = false;
    }
    /// Track the latest frame's alarm word.
    pub fn observe(&mut self, f: &Frame) {
        self.rig_alarms = f.alarms;
    }
    /// The twin shows (or clears) an alarm of its own (residuals, diagnosis).
    pub fn set_twin_alarm(&mut self, active: bool) {
        self.twin_alarm = active;
    }
    /// Writes refused so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Whether the process was started armed (`--arm`).
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Why a write would be refused now even with the operator's confirmation, if it would:
    /// not armed, a rig alarm, or a twin alarm (the GUI asks for the confirmation only after).
    pub fn ready(&self) -> Result<(), BridgeError> {
        if !self.armed {
            return Err(BridgeError::Refused(
                "bridge is read-only; start it with --arm to write".into(),
            ));
        }
        if self.rig_alarms != 0 {
            return Err(BridgeError::Refused(format!(
                "rig alarm active (bits {:#010x})",
                self.rig_alarms
            )));
        }
        if self.twin_alarm {
            return Err(BridgeError::Refused("twin alarm active".into()));
        }
        Ok(())
    }

    /// Why a write would be refused now, if it would.
    pub fn check(&self) -> Result<(), BridgeError> {
        self.ready()?;
        if !self.confirmed {
            return Err(BridgeError::Refused("armed but not confirmed by the operator".into()));
        }
        Ok(())
    }

    /// Write a torque setpoint if allowed.
    pub fn write_setpoint(&mut self, w: &mut dyn RigWriter, torque_nm: f64) -> Result<(), BridgeError> {
        let r = self.check().and_then(|()| {
            if torque_nm.is_finite() && torque_nm.abs() <= MAX_TORQUE_SP_NM {
                Ok(())
            } else {
                Err(BridgeError::Refused(format!(
                    "setpoint {torque_nm} Nm outside ±{MAX_TORQUE_SP_NM} Nm"
                )))
            }
        });
        match r {
            Ok(()) => w.write_setpoint(torque_nm),
            Err(e) => {
                self.refused += 1;
                Err(e)
            }
        }
    }

    /// Write the control mode if allowed.
    pub fn write_mode(&mut self, w: &mut dyn RigWriter, mode: Mode) -> Result<(), BridgeError> {
        match self.check() {
            Ok(()) => w.write_mode(mode),
            Err(e) => {
                self.refused += 1;
                Err(e)
            }
        }
    }
}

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

/// `crowntwin bridge --config bridge.toml [--record OUT.mcap] [--arm]`: read the configured
/// source, record it, and hand each frame to `on_frame` (the GUI, the model beside it).
///
/// Ends when the source ends, `stop` is raised, or `duration_s` / `max_frames` is reached.
/// If the source fails, the recording is finished first (nothing recorded is lost) and then
/// the error is returned.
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
    mut source: Box<dyn FrameSource>,
    record: Option<&Path>,
    stop: StopFlag,
    on_frame: &mut dyn FnMut(&Frame, &BridgeStats),
) -> Result<BridgeSummary, BridgeError> {
    let mut rec = match record {
        Some(p) => Some(McapRecorder::create(p, cfg.record.clone())?),
        None => None,
    };
    let start = Instant::now();
    let mut frames = 0u64;
    let result = loop {
        if stop.is_stopped()
            || cfg.max_frames.is_some_and(|m| frames >= m)
            || cfg.duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d)
        {
            break Ok(());
        }
        let f = match source.next() {
            Ok(Some(f)) => f,
            Ok(None) => break Ok(()),
            Err(e) => break Err(e),
        };
        frames += 1;
        let stats = source.stats();
        if let Some(r) = rec.as_mut() {
            let now = unix_now_ns().max(0) as u64;
            if let Err(e) = r.write_frame(&f, now).and_then(|()| r.maybe_write_stats(&stats, now)) {
                break Err(e);
            }
        }
        on_frame(&f, &stats);
    };
    let stats = source.stats();
    let recording = match rec {
        Some(r) => Some(r.finish()?),
        None => None,
    };
    result.map(|()| BridgeSummary {
        frames,
        stats,
        recording,
    })
}

/// The source a rig-simulator config names: its `[replay]` log (repeating if asked) or the
/// plant running its `[plant]` scene. Unpaced: [`RigSim::start`] paces it.
pub fn rig_sim_source(cfg: &RigSimConfig) -> Result<Box<dyn FrameSource>, BridgeError> {
    match cfg.source {
        RigSimSource::Replay => replay_source(&cfg.replay),
        RigSimSource::Plant => {
            if cfg.plant.scene.as_os_str().is_empty() {
                return Err(BridgeError::Config {
                    path: "[plant]".into(),
                    message: "source = \"plant\" needs [plant] scene = \"path/to/scene.toml\"".into(),
                });
            }
            Ok(Box::new(super::plant::PlantSource::load(&cfg.plant.scene)?))
        }
    }
}

fn replay_source(cfg: &ReplayConfig) -> Result<Box<dyn FrameSource>, BridgeError> {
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
                        || cfg
                            .duration_s
                            .is_some_and(|d| start.elapsed() >= Duration::from_secs_f64(d.max(0.0)))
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
