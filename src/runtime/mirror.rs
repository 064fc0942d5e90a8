//! The live rig mirrored in the HMI: a bridge source (UDP, OPC UA or replay, from a bridge
//! config file) read on a thread of its own, the model beside it, residuals, recording and
//! the guarded write path.
//!
//! ```text
//!  reader thread                         simulation thread (the Mirror source)
//!  ─────────────                         ──────────────────────────────────
//!  BridgeConfig::load, open_source       Mirror::poll, every loop (≈ 2 ms):
//!  loop: source.next() ──Feed::Frame──►    frame → 3D view, readouts, alarms, recorder
//!        writes queued ◄──WriteRequest──   frame → StreamReplay (model, 50 ms behind)
//!        (between frames)                  evaluated sample → trend point, residual RMS
//! ```
//!
//! The reader blocks in the source (a lost peer: the UDP source keeps listening, the OPC UA
//! client reconnects with backoff), never the UI and never the simulation thread. The link
//! shows *disconnected, reconnecting* when no frame came for [`PEER_QUIET`] of the app's clock.

use super::source::{Advance, Source, SourceCommand, SourceKind};
pub use super::source::{LinkState, MirrorStatus, ResidualRms, RigWrite, WriteRequest};
use super::trends::{AlarmKind, Alarms, TrendPoint, Trends, measured_view, stroke_end_alarm};
use crate::bridge::arm::{ArmSwitch, WritePath};
use crate::bridge::config::BridgeConfig;
use crate::bridge::record::{McapRecorder, RecorderConfig};
use crate::bridge::run::{QUIET_NOTICE, open_source, quiet_message};
use crate::bridge::{BridgeStats, Frame, FrameSource, Pull, StopFlag};
use crate::clock::Clock;
use crate::data::channels::{N, Sample, ix};
use crate::identify::replay::{N_OUT, REPLAY_STEP_S};
use crate::identify::stream::{StreamPoint, StreamReplay};
use crate::sim::drive::rpm_per_mps;
use crate::sim::model::Model;
use crate::sim::view::RigView;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// No frame for this long (app clock) shows the link as disconnected.
pub const PEER_QUIET: Duration = Duration::from_secs(1);
/// How long the reader waits for a frame before it looks at the write queue again.
const WRITE_POLL: Duration = Duration::from_millis(50);
/// Frames in flight between the reader and the simulation thread (16 s at 500 Hz).
const FEED_QUEUE: usize = 8192;
/// Trend points are kept every this much rig time, s (as the live twin's 10 ms).
const TREND_EVERY_S: f64 = 0.01;

enum Feed {
    Opened {
        describe: String,
        writable: bool,
        record: RecorderConfig,
    },
    Frame(Frame, BridgeStats),
    /// A write's outcome, and the writes refused so far.
    Wrote(String, u64),
    /// A live peer is quiet: the bridge's own notice (how long, reconnects, last problem).
    Quiet(String),
    Ended,
    Failed(String),
}

/// The mirror: owned by the simulation thread.
pub struct Mirror {
    feed: Option<Receiver<Feed>>,
    writes: SyncSender<WriteRequest>,
    arm: ArmSwitch,
    stop: StopFlag,
    reader: Option<JoinHandle<()>>,
    clock: std::sync::Arc<dyn Clock>,
    status: MirrorStatus,
    record_cfg: RecorderConfig,
    recorder: Option<(PathBuf, McapRecorder)>,
    last_frame_clock: Option<Duration>,
    model: StreamReplay,
    pending: std::collections::VecDeque<Frame>,
    points: Vec<StreamPoint>,
    trends: Trends,
    history_s: f64,
    last_trend_t: f64,
    alarms: Alarms,
    rpm_per_mps: f64,
}

fn reader(cfg_path: PathBuf, stop: StopFlag, feed: SyncSender<Feed>, writes: Receiver<WriteRequest>, arm: ArmSwitch) {
    let opened = BridgeConfig::load(&cfg_path).and_then(|cfg| open_source(&cfg, stop.clone()).map(|s| (s, cfg.record)));
    let (mut source, record) = match opened {
        Ok(s) => s,
        Err(e) => {
            let _ = feed.send(Feed::Failed(e.to_string()));
            return;
        }
    };
    let writable = source.as_writer().is_some();
    if feed
        .send(Feed::Opened {
            describe: source.describe(),
            writable,
            record,
        })
        .is_err()
    {
        return;
    }
    // Where the write leaves: each request is decided when it is sent, on the latest frame
    // this thread received and the arming at that moment.
    let mut path = WritePath::new(arm);
    // A quiet live peer is said as `crowntwin bridge` says it (bridge::run::quiet_message),
    // after QUIET_NOTICE and then every second while it stays quiet.
    let mut last_frame = std::time::Instant::now();
    let mut last_notice: Option<std::time::Instant> = None;
    let mut frames = 0u64;
    loop {
        let mut notes = Vec::new();
        while let Ok(w) = writes.try_recv() {
            if let Err(e) = path.request(w) {
                notes.push(e.to_string());
            }
        }
        if path.pending() > 0 {
            let describe = source.describe();
            for (r, res) in path.send_pending(source.as_writer()) {
                notes.push(match res {
                    Ok(()) => format!("wrote {}", r.write.describe()),
                    Err(e) => format!("{} not sent ({describe}): {e}", r.write.describe()),
                });
            }
        }
        for note in notes {
            if feed.send(Feed::Wrote(note, path.refused())).is_err() {
                return;
            }
        }
        // A bounded wait, so a write confirmed while the rig is quiet goes out at once.
        let msg = match source.next_within(WRITE_POLL) {
            Ok(Pull::Frame(f)) => {
                path.observe(&f);
                frames += 1;
                last_frame = std::time::Instant::now();
                last_notice = None;
                Feed::Frame(f, source.stats())
            }
            Ok(Pull::Quiet) => {
                let quiet = last_frame.elapsed();
                let due = last_notice.is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
                if !source.is_live() || quiet < QUIET_NOTICE || !due {
                    continue;
                }
                last_notice = Some(std::time::Instant::now());
                Feed::Quiet(quiet_message(&*source, quiet, frames))
            }
            Ok(Pull::End) if stop.is_stopped() => return,
            Ok(Pull::End) => Feed::Ended,
            Err(e) => Feed::Failed(e.to_string()),
        };
        let last = !matches!(msg, Feed::Frame(..) | Feed::Quiet(..));
        if feed.send(msg).is_err() || last {
            return;
        }
    }
}

/// The bridge's reader thread could not be started.
#[derive(Debug, thiserror::Error)]
#[error("cannot start the bridge thread: {cause}")]
pub struct MirrorStartError {
    /// The operating system's refusal (printed, not returned as the source).
    pub cause: std::io::Error,
}

impl Mirror {
    /// Starts reading the bridge config at `config` (on a new thread) with `model` beside it;
    /// writes leave through that thread, decided on `arm` when they are sent.
    pub fn start(
        config: &Path,
        model: Model,
        clock: std::sync::Arc<dyn Clock>,
        history_s: f64,
        arm: ArmSwitch,
    ) -> Result<Mirror, MirrorStartError> {
        let (feed_tx, feed_rx) = std::sync::mpsc::sync_channel(FEED_QUEUE);
        let (write_tx, write_rx) = std::sync::mpsc::sync_channel(4);
        let stop = StopFlag::new();
        let path = config.to_path_buf();
        let stop2 = stop.clone();
        let reader = std::thread::Builder::new()
            .name("crowntwin-bridge".into())
            .spawn({
                let arm = arm.clone();
                move || reader(path, stop2, feed_tx, write_rx, arm)
            })
            .map_err(|cause| MirrorStartError { cause })?;
        let drive = super::rig::drive_params();
        Ok(Mirror {
            feed: Some(feed_rx),
            writes: write_tx,
            arm,
            stop,
            reader: Some(reader),
            clock,
            status: MirrorStatus {
                config: config.display().to_string(),
                link: LinkState::Connecting,
                source: String::new(),
                writable: false,
                frames: 0,
                stats: BridgeStats::default(),
                last_frame: None,
                model_started: false,
                model_diverged: false,
                model_t_s: None,
                model_restarts: 0,
                residuals: [ResidualRms::default(); N_OUT],
                last_point: None,
                recording: None,
                record_note: None,
                write_note: None,
                writes_refused: 0,
                quiet: None,
            },
            record_cfg: RecorderConfig::default(),
            recorder: None,
            last_frame_clock: None,
            // The drive in the loop (WT001 when the frames lack the setpoint or speed): on the
            // twin's own plant 1.9 × the load cells' noise against 5.9 × with WT001 as the input
            // (tests/identify_stream.rs).
            model: StreamReplay::with_drive(model, REPLAY_STEP_S),
            pending: std::collections::VecDeque::new(),
            points: Vec::new(),
            trends: Trends::default(),
            history_s,
            last_trend_t: f64::NEG_INFINITY,
            alarms: Alarms::default(),
            rpm_per_mps: rpm_per_mps(&drive),
        })
    }

    /// Takes what the reader delivered; returns whether anything changed.
    pub fn poll(&mut self) -> bool {
        let mut changed = false;
        loop {
            let msg = match self.feed.as_ref().map(|f| f.try_recv()) {
                Some(Ok(m)) => m,
                Some(Err(TryRecvError::Empty)) | None => break,
                Some(Err(TryRecvError::Disconnected)) => {
                    self.feed = None;
                    break;
                }
            };
            changed = true;
            match msg {
                Feed::Opened {
                    describe,
                    writable,
                    record,
                } => {
                    self.status.source = describe;
                    self.status.writable = writable;
                    self.record_cfg = record;
                }
                Feed::Frame(f, stats) => self.frame(f, stats),
                Feed::Wrote(note, refused) => {
                    self.status.write_note = Some(note);
                    self.status.writes_refused = refused;
                }
                Feed::Quiet(note) => self.status.quiet = Some(note),
                Feed::Ended => self.status.link = LinkState::Ended,
                Feed::Failed(e) => self.status.link = LinkState::Failed(e),
            }
        }
        // A quiet peer: the recording's open chunk still reaches the disk on its timer.
        if let Some((_, rec)) = self.recorder.as_mut()
            && let Err(e) = rec.tick()
        {
            let note = format!("recording stopped: {e}");
            self.stop_recording();
            self.status.record_note = Some(note);
        }
        let quiet = self
            .last_frame_clock
            .is_some_and(|t| self.clock.now().saturating_sub(t) > PEER_QUIET);
        if quiet && self.status.link == LinkState::Connected {
            self.status.link = LinkState::Reconnecting;
            changed = true;
        }
        changed
    }

    fn frame(&mut self, f: Frame, stats: BridgeStats) {
        // A frame after the bridge reconnected, or after the link went quiet: the rig may have
        // run on meanwhile, so the model starts again from the samples that follow (in the
        // motion they show, `identify::replay::Start`) instead of bridging the gap.
        let rejoined = self.status.frames > 0
            && (stats.reconnects > self.status.stats.reconnects || self.status.link == LinkState::Reconnecting);
        self.status.frames += 1;
        self.status.stats = stats;
        self.status.quiet = None;
        self.last_frame_clock = Some(self.clock.now());
        if matches!(self.status.link, LinkState::Connecting | LinkState::Reconnecting) {
            self.status.link = LinkState::Connected;
        }
        if let Some((path, rec)) = self.recorder.as_mut() {
            let now = crate::bridge::clock::unix_now_ns().max(0) as u64;
            match rec
                .write_frame(&f, now)
                .and_then(|()| rec.maybe_write_stats(&stats, now))
            {
                Ok(()) => self.status.recording = Some((path.display().to_string(), rec.frames())),
                Err(e) => {
                    let note = format!("recording stopped: {e}");
                    self.stop_recording();
                    self.status.record_note = Some(note);
                }
            }
        }
        let t = f.t_s;
        if self.status.last_frame.is_some_and(|p| t < p.t_s) {
            // The rig restarted: its clock starts again, and so do the trends.
            self.trends = Trends::default();
            self.last_trend_t = f64::NEG_INFINITY;
        }
        let v: [f64; N] = f.values;
        stroke_end_alarm(&mut self.alarms, t, v[ix::STROKE], false);
        // The writer refuses while the twin shows an alarm: it reads this when a write leaves.
        self.arm
            .set_twin_alarm(AlarmKind::ALL.iter().any(|k| self.alarms.is_active(*k)));
        self.status.last_frame = Some(f);
        if rejoined && self.model.started() {
            self.restart_model();
        }
        let restarts = self.model.restarts();
        self.pending.push_back(f);
        self.points.clear();
        self.model.push(t, &v, &mut self.points);
        if self.model.restarts() != restarts {
            // The samples still waiting belong to the rig's run before the restart.
            self.pending.drain(..self.pending.len() - 1);
        }
        let points = std::mem::take(&mut self.points);
        for p in &points {
            self.evaluated(p);
        }
        self.points = points;
        self.status.model_started = self.model.started();
        self.status.model_diverged = self.model.diverged();
        self.status.model_t_s = self.model.model_time();
        self.status.model_restarts = self.model.restarts();
    }

    /// A sample the model has reached: residuals and the trend point (with its frame).
    fn evaluated(&mut self, p: &StreamPoint) {
        for (k, r) in self.status.residuals.iter_mut().enumerate() {
            r.add(p.residual(k));
        }
        self.status.last_point = Some(*p);
        while self.pending.front().is_some_and(|f| f.t_s < p.t_s) {
            self.pending.pop_front();
        }
        let Some(f) = self.pending.pop_front() else { return };
        if p.t_s - self.last_trend_t < TREND_EVERY_S - 1e-9 {
            return;
        }
        self.last_trend_t = p.t_s;
        let v = &f.values;
        self.trends.push(
            TrendPoint {
                t_s: p.t_s,
                heave_m: v[ix::HEAVE],
                stroke_m: v[ix::STROKE],
                stroke_rate_mps: v[ix::SPEED] / self.rpm_per_mps,
                hook_n: v[ix::HOOK],
                rack_n: v[ix::RACK],
                p_air_bar: v[ix::P_AIR],
                p_fluid_bar: v[ix::P_FLUID],
                friction_n: p.friction_n,
                setpoint_n: f64::NAN,
                torque_sp_nm: v[ix::TORQUE_SP],
                model: p.model,
            },
            self.history_s,
        );
    }

    /// Rig time of the latest frame, s.
    pub fn time(&self) -> f64 {
        self.status.last_frame.map_or(0.0, |f| f.t_s)
    }

    /// Starts recording every frame to an MCAP file (the bridge's recorder and its settings).
    pub fn start_recording(&mut self, path: &Path) {
        self.stop_recording();
        match McapRecorder::create(path, self.record_cfg.clone()) {
            Ok(r) => {
                // An existing file is never replaced: the recorder may have taken NAME.k.mcap.
                let path = r.files().first().cloned().unwrap_or_else(|| path.to_path_buf());
                self.status.recording = Some((path.display().to_string(), 0));
                self.status.record_note = Some(format!("recording to {}", path.display()));
                self.recorder = Some((path, r));
            }
            Err(e) => self.status.record_note = Some(format!("cannot record: {e}")),
        }
    }

    /// Finishes the recording, if one runs.
    pub fn stop_recording(&mut self) {
        let Some((path, rec)) = self.recorder.take() else {
            return;
        };
        self.status.recording = None;
        self.status.record_note = Some(match rec.finish() {
            Ok(s) => format!("recorded {} frames to {}", s.frames, path.display()),
            Err(e) => format!("recording {} not finished cleanly: {e}", path.display()),
        });
    }

    /// Queues a write request for the reader, which decides on it when it sends it (between
    /// frames).
    pub fn write(&mut self, req: WriteRequest) {
        let w = req.write;
        self.status.write_note = Some(match self.writes.try_send(req) {
            Ok(()) => format!("{} queued", w.describe()),
            Err(_) => format!("{} not sent: writes are still pending", w.describe()),
        });
    }

    /// Restarts the model from the next samples (at rest or in the motion they show); the app
    /// calls it on a reconnect, and so does the mirror itself when frames come back after the
    /// bridge reconnected or the link went quiet.
    pub fn restart_model(&mut self) {
        self.model.restart();
        self.status.residuals = [ResidualRms::default(); N_OUT];
        self.pending.clear();
    }

    /// The status for the snapshot.
    pub fn status(&self) -> &MirrorStatus {
        &self.status
    }

    /// Trend history.
    pub fn trends(&self) -> &Trends {
        &self.trends
    }

    /// Alarms the twin raises on the measurement.
    pub fn alarms(&self) -> &Alarms {
        &self.alarms
    }

    /// The latest frame as the 3D view shows it; friction and sliding from the model.
    pub fn view(&self) -> RigView {
        let Some(f) = self.status.last_frame else {
            return RigView::default();
        };
        let model = self.status.last_point.map(|p| (p.friction_n, p.stroke_rate_mps));
        measured_view(|c| f.values[c], f.t_s, model)
    }
}

impl Source for Mirror {
    fn kind(&self) -> SourceKind {
        SourceKind::Mirror
    }

    fn time(&self) -> f64 {
        Mirror::time(self)
    }

    fn advance_to(&mut self, _to: f64, _deadline: Option<Instant>, _steps: &std::sync::atomic::AtomicU64) -> Advance {
        // The rig sets the pace: frames are taken as they come ([`Source::poll`]).
        Advance::Reached
    }

    fn paced(&self) -> bool {
        false
    }

    fn poll(&mut self) -> bool {
        Mirror::poll(self)
    }

    fn rewind(&mut self) {
        self.restart_model();
    }

    fn command(&mut self, cmd: SourceCommand) {
        match cmd {
            SourceCommand::StartRecording(p) => self.start_recording(&p),
            SourceCommand::StopRecording => self.stop_recording(),
            SourceCommand::WriteRig(w) => self.write(w),
            SourceCommand::SetPrediction(_)
            | SourceCommand::Seek(_)
            | SourceCommand::SetLoop(_)
            | SourceCommand::AckAlarms => {}
        }
    }

    fn view(&self) -> RigView {
        Mirror::view(self)
    }

    fn sample(&self) -> Sample {
        self.status.last_frame.map_or(
            Sample {
                t_s: 0.0,
                v: [f64::NAN; N],
            },
            |f| Sample {
                t_s: f.t_s,
                v: f.values,
            },
        )
    }

    fn trends(&self) -> Trends {
        self.trends.clone()
    }

    fn alarms(&self) -> Alarms {
        self.alarms.clone()
    }

    fn mirror(&self) -> Option<MirrorStatus> {
        Some(self.status.clone())
    }
}

impl Drop for Mirror {
    fn drop(&mut self) {
        self.stop_recording();
        self.stop.stop();
        // Unblocks a reader waiting on a full queue.
        self.feed = None;
        if let Some(t) = self.reader.take() {
            let _ = t.join();
        }
    }
}
