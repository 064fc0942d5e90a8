//! What the simulation thread runs, behind one trait: the live twin ([`LiveTwin`], the scene's
//! [`Rig`]), a rig log played at its own timestamps ([`LogPlayer`]), and the live rig mirrored
//! through the bridge ([`super::mirror::Mirror`]).
//!
//! The thread owns the transport (speed, pause, step, the clock); a source moves to the time it
//! is asked for and says what it shows: the 3D view, the latest sample, trends, statistics,
//! alarms.

use super::record::{Recorder, Recording};
use super::rig::{PlcCycle, Rig, RunError};
use super::trends::{AlarmKind, Alarms, RunStats, TREND_EVERY_CYCLES, TrendPoint, Trends, measured_view};
use crate::bridge::{BridgeStats, Frame};
use crate::control::{Plc, PlcOutput};
use crate::data::channels::{N, Sample, ix};
use crate::data::csvlog::Log;
use crate::identify::replay::{N_OUT, Prediction};
use crate::identify::stream::StreamPoint;
use crate::scene::Scene;
use crate::sim::drive::rpm_per_mps;
use crate::sim::multibody::PlantKind;
use crate::sim::view::RigView;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Which source the simulation thread runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// The live twin.
    Live,
    /// A rig log.
    Replay,
    /// The live rig through the bridge, the model beside it.
    Mirror,
}

/// How far [`Source::advance_to`] got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Advance {
    /// At the time asked for.
    Reached,
    /// Stopped at the deadline before it; call again.
    Deadline,
    /// At the end of the source (a log played to its end): the transport pauses.
    Ended,
}

/// A command only some sources understand (the others ignore it).
#[derive(Debug, Clone)]
pub enum SourceCommand {
    /// The model's prediction for the log being replayed.
    SetPrediction(Option<Arc<Prediction>>),
    /// Move the replay's playhead to this log time, s.
    Seek(f64),
    /// Loop the replay at its end.
    SetLoop(bool),
    /// Acknowledge alarms: clears latched ones.
    AckAlarms,
    /// Record the mirrored rig's frames to this MCAP file.
    StartRecording(std::path::PathBuf),
    /// Finish the recording.
    StopRecording,
    /// Write to the rig (the guard has let it through).
    WriteRig(WriteRequest),
}

/// The replay transport's state.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStatus {
    /// The log's source (file).
    pub name: String,
    /// Playhead, log time, s.
    pub t_s: f64,
    /// First and last log time, s.
    pub range_s: (f64, f64),
    /// Sample index at the playhead.
    pub index: usize,
    /// Looping at the end.
    pub looping: bool,
    /// Whether the model's prediction is loaded.
    pub has_prediction: bool,
}

/// A source of rig states the simulation thread runs.
pub trait Source: Send {
    /// Which kind it is.
    fn kind(&self) -> SourceKind;
    /// Its time (simulated, log or rig time), s.
    fn time(&self) -> f64;
    /// Moves to time `to` (s), stopping at `deadline` if given; `steps` counts plant steps.
    fn advance_to(&mut self, to: f64, deadline: Option<Instant>, steps: &AtomicU64) -> Advance;
    /// Whether the thread's clock paces it (false: the rig sets the pace and [`Source::poll`]
    /// takes what arrived).
    fn paced(&self) -> bool {
        true
    }
    /// Takes what arrived from outside; returns whether anything changed.
    fn poll(&mut self) -> bool {
        false
    }
    /// Back to its start (a log to its first sample, the model beside a rig to the next
    /// samples' equilibrium). The live twin is rebuilt by the thread instead.
    fn rewind(&mut self) {}
    /// A source-specific command.
    fn command(&mut self, _cmd: SourceCommand) {}
    /// The 3D view's data.
    fn view(&self) -> RigView;
    /// The latest measured sample.
    fn sample(&self) -> Sample;
    /// The PLC program's latest output (the live twin only).
    fn controller(&self) -> PlcOutput {
        PlcOutput::default()
    }
    /// Trend history.
    fn trends(&self) -> Trends {
        Trends::default()
    }
    /// Hookload statistics after the ramp.
    fn stats(&self) -> RunStats {
        RunStats::default()
    }
    /// Alarms.
    fn alarms(&self) -> Alarms {
        Alarms::default()
    }
    /// The replay transport, when replaying.
    fn replay(&self) -> Option<ReplayStatus> {
        None
    }
    /// The mirrored rig, when mirroring.
    fn mirror(&self) -> Option<MirrorStatus> {
        None
    }
}

// ---------------------------------------------------------------------------------------------
// What the mirror of the live rig shows (its source is `super::mirror`)

pub use crate::bridge::arm::{RigWrite, WriteRequest};

/// The state of the link to the rig.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkState {
    /// Loading the config and opening the source; no frame yet.
    Connecting,
    /// Frames arriving.
    Connected,
    /// No frame for [`super::mirror::PEER_QUIET`]; the source keeps trying.
    Reconnecting,
    /// The source ended (a replay at its end).
    Ended,
    /// The source could not be opened or failed; the message says why.
    Failed(String),
}

impl LinkState {
    /// HMI text.
    pub fn label(&self) -> String {
        match self {
            LinkState::Connecting => "connecting".into(),
            LinkState::Connected => "connected".into(),
            LinkState::Reconnecting => "disconnected, reconnecting".into(),
            LinkState::Ended => "source ended".into(),
            LinkState::Failed(e) => format!("failed: {e}"),
        }
    }
}

/// Running RMS of one residual (NaN samples skipped).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualRms {
    /// Samples counted.
    pub n: u64,
    /// RMS of model − measured, log units.
    pub rms: f64,
    sum_sq: f64,
}

impl ResidualRms {
    /// Counts one residual (NaN skipped).
    pub fn add(&mut self, r: f64) {
        if r.is_finite() {
            self.n += 1;
            self.sum_sq += r * r;
            self.rms = (self.sum_sq / self.n as f64).sqrt();
        }
    }
}

/// What the HMI shows of the mirror (part of the snapshot).
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorStatus {
    /// The bridge config file.
    pub config: String,
    /// Link state.
    pub link: LinkState,
    /// The source, as it describes itself.
    pub source: String,
    /// Whether the source has a write path (OPC UA).
    pub writable: bool,
    /// Frames received.
    pub frames: u64,
    /// The source's counters with the latest frame.
    pub stats: BridgeStats,
    /// The latest frame.
    pub last_frame: Option<Frame>,
    /// Whether the model runs (its starting equilibrium is known).
    pub model_started: bool,
    /// Whether the model diverged (it stays stopped until restarted).
    pub model_diverged: bool,
    /// Rig time the model has reached, s.
    pub model_t_s: Option<f64>,
    /// Times the model restarted (rig restart, lost link, operator).
    pub model_restarts: u64,
    /// Running RMS of model − measured since the model started, in the order of
    /// [`crate::identify::replay::OUT_CHANNELS`].
    pub residuals: [ResidualRms; N_OUT],
    /// The latest evaluated sample (measured and model).
    pub last_point: Option<StreamPoint>,
    /// Recording: file and frames written.
    pub recording: Option<(String, u64)>,
    /// The last recording message (started, finished, failed).
    pub record_note: Option<String>,
    /// The last write outcome reported by the reader.
    pub write_note: Option<String>,
    /// Writes the bridge's writer refused so far (decided when each was to leave).
    pub writes_refused: u64,
    /// While a live peer sends nothing: how long, the reconnects and the last problem, as
    /// `crowntwin bridge` says it (cleared by the next frame).
    pub quiet: Option<String>,
}

impl MirrorStatus {
    /// The link for the HMI: its state, and while the peer is quiet, the notice.
    pub fn link_text(&self) -> String {
        match &self.quiet {
            Some(q) => format!("{} — {q}", self.link.label()),
            None => self.link.label(),
        }
    }
}

/// Called after every PLC cycle of the live twin (instrumentation and tests).
pub type CycleProbe = Arc<dyn Fn(&PlcCycle) + Send + Sync>;

// ---------------------------------------------------------------------------------------------
// The live twin

/// The live twin: the scene's [`Rig`], with the trends, statistics and alarms the HMI shows,
/// and (when asked) the run's [`Recording`] as `crowntwin run` records it.
pub struct LiveTwin {
    rig: Rig,
    last: Option<PlcCycle>,
    trends: Trends,
    history_s: f64,
    stats: RunStats,
    alarms: Alarms,
    sat_cycles: u32,
    unsat_cycles: u32,
    cycles: u64,
    rpm_per_mps: f64,
    recorder: Option<Recorder>,
    probe: Option<CycleProbe>,
    /// Why the twin stopped (a diverged plant, a failed sensor term), once it did.
    fault: Option<super::rig::Fault>,
    /// The rows PLC Log would write: the run's figures are counted on them, as `crowntwin run`
    /// counts its own (`runtime::run`), so the two agree on the same scene.
    rows: super::record::RowSampler,
    /// The step the scene ends at (its `duration_s`, rounded to steps as `crowntwin run` does).
    end_steps: u64,
}

impl LiveTwin {
    /// The live twin of `scene` on the plant `kind`, run by the scene's controller; on the
    /// reduced plant, with the reason, when the multibody twin cannot be built for the scene.
    /// A controller that cannot be built is an error.
    pub fn new(scene: &Scene, kind: PlantKind, history_s: f64) -> Result<(LiveTwin, Option<String>), RunError> {
        let (rig, refused) = match Rig::new(scene, kind) {
            Ok(r) => (r, None),
            Err(RunError::Multibody { cause: source, .. }) => (
                Rig::new(scene, PlantKind::Reduced)?,
                Some(format!("multibody plant refused, running the reduced model: {source}")),
            ),
            Err(e) => return Err(e),
        };
        let rpm_per_mps = rpm_per_mps(rig.drive_params());
        Ok((
            LiveTwin {
                rig,
                last: None,
                trends: Trends::default(),
                history_s,
                stats: RunStats::default(),
                alarms: Alarms::default(),
                sat_cycles: 0,
                unsat_cycles: 0,
                cycles: 0,
                rpm_per_mps,
                recorder: None,
                probe: None,
                fault: None,
                rows: super::record::RowSampler::new(scene.file.sensors.seed),
                end_steps: (scene.file.scene.duration_s / scene.file.scene.step_s).round() as u64,
            },
            refused,
        ))
    }

    /// Records every PLC cycle from now on as `crowntwin run` does (the recording starts with
    /// the twin: turn it on before the first step for a run's log).
    pub fn record(&mut self, scene: &Scene) {
        self.recorder = Some(Recorder::new(scene, &self.rig));
    }

    /// What was recorded so far (None without [`LiveTwin::record`]).
    pub fn recording(&self) -> Option<&Recording> {
        self.recorder.as_ref().map(Recorder::recording)
    }

    /// Calls `probe` after every PLC cycle.
    pub fn set_probe(&mut self, probe: Option<CycleProbe>) {
        self.probe = probe;
    }

    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Swaps the PLC program (retuned by the operator, `scene` now holding its section);
    /// clears the controller alarm. A recording that has no sample yet starts again with the
    /// new controller in its metadata; a later one keeps the metadata of its start.
    pub fn set_plc(&mut self, plc: Plc, scene: &Scene) {
        self.rig.set_plc(plc);
        if self.recorder.as_ref().is_some_and(|r| r.recording().log.is_empty()) {
            self.recorder = Some(Recorder::new(scene, &self.rig));
        }
        let t = self.rig.time();
        self.alarms
            .set(AlarmKind::Controller, false, t, || "controller rebuilt".into());
    }

    /// Raises the controller alarm (a retuning the PLC refused).
    pub fn controller_alarm(&mut self, text: String) {
        let t = self.rig.time();
        self.alarms.set(AlarmKind::Controller, true, t, || text);
    }

    fn cycle(&mut self, c: PlcCycle) {
        self.cycles += 1;
        if let Some(r) = self.recorder.as_mut() {
            r.push(&c);
        }
        let (t, s, out, o) = (c.t_s, &c.sample, &c.control, &c.outputs);
        let setpoint = out.setpoint_n.is_finite().then_some(out.setpoint_n);
        if let Some(row) = self.rows.push(&c)
            && row.sample.t_s >= self.rig.ramp_s()
        {
            self.stats.add(row.sample.v[ix::HOOK], setpoint);
        }
        if self.cycles.is_multiple_of(TREND_EVERY_CYCLES) {
            self.trends.push(
                TrendPoint {
                    t_s: t,
                    heave_m: s.v[ix::HEAVE],
                    stroke_m: s.v[ix::STROKE],
                    stroke_rate_mps: s.v[ix::SPEED] / self.rpm_per_mps,
                    hook_n: s.v[ix::HOOK],
                    rack_n: s.v[ix::RACK],
                    p_air_bar: s.v[ix::P_AIR],
                    p_fluid_bar: s.v[ix::P_FLUID],
                    friction_n: o.friction_n,
                    setpoint_n: setpoint.unwrap_or(f64::NAN),
                    torque_sp_nm: out.torque_sp_nm,
                    model: [f64::NAN; N_OUT],
                },
                self.history_s,
            );
        }
        self.check_alarms(&c);
        if let Some(p) = &self.probe {
            p(&c);
        }
        self.last = Some(c);
    }

    fn check_alarms(&mut self, c: &PlcCycle) {
        let t = c.t_s;
        super::trends::stroke_end_alarm(&mut self.alarms, t, c.outputs.stroke_m, c.outputs.end_stop);
        // Saturation: raised after 5 cycles (10 ms) in a row, cleared after 50 cycles without.
        if c.drive.saturated || c.control.saturated {
            self.sat_cycles += 1;
            self.unsat_cycles = 0;
        } else {
            self.unsat_cycles += 1;
            self.sat_cycles = 0;
        }
        let sat_active = self.alarms.is_active(AlarmKind::DriveSaturation);
        if !sat_active && self.sat_cycles >= 5 {
            self.alarms.set(AlarmKind::DriveSaturation, true, t, || {
                "the torque limit clips the command".into()
            });
        } else if sat_active && self.unsat_cycles >= 50 {
            self.alarms.set(AlarmKind::DriveSaturation, false, t, || {
                "command within the limits".into()
            });
        }
        // The PLC's own guards dropped it to follow: the alarm of the same kind, latched.
        if let Some(a) = c.control.alarm {
            use crate::control::safety::Alarm;
            let kind = match a {
                Alarm::Instability { .. } => AlarmKind::Instability,
                Alarm::Saturation { .. } => AlarmKind::DriveSaturation,
                Alarm::StrokeEnd { .. } => AlarmKind::StrokeEnd,
                // A non-finite measurement: the program's own fault (the drive went safe).
                Alarm::NonFinite { .. } => AlarmKind::Controller,
            };
            self.alarms.set(kind, true, t, || a.to_string());
        }
    }
}

impl Source for LiveTwin {
    fn kind(&self) -> SourceKind {
        SourceKind::Live
    }

    fn time(&self) -> f64 {
        self.rig.time()
    }

    fn advance_to(&mut self, to: f64, deadline: Option<Instant>, steps: &AtomicU64) -> Advance {
        // The scene ends at its duration (the step `crowntwin run` stops at).
        let target = (((to / self.rig.step_s()) + 1e-6).floor().max(0.0) as u64).min(self.end_steps);
        let mut n = 0u32;
        if self.fault.is_some() || self.rig.steps() >= self.end_steps {
            // A diverged plant or a failed sensor term stops the twin where it failed; the
            // scene's end stops it there.
            return Advance::Ended;
        }
        while self.rig.steps() < target {
            if let Some(c) = self.rig.step() {
                self.cycle(c);
            }
            if let Some(f) = self.rig.fault() {
                let t = self.rig.time();
                let msg = f.to_string();
                self.alarms.set(AlarmKind::Controller, true, t, || msg);
                self.fault = Some(f);
                return Advance::Ended;
            }
            steps.fetch_add(1, Ordering::Relaxed);
            n += 1;
            if n.is_multiple_of(256) && deadline.is_some_and(|d| Instant::now() >= d) {
                return Advance::Deadline;
            }
        }
        if self.rig.steps() >= self.end_steps {
            return Advance::Ended;
        }
        Advance::Reached
    }

    fn command(&mut self, cmd: SourceCommand) {
        if matches!(cmd, SourceCommand::AckAlarms) {
            let t = self.rig.time();
            self.alarms
                .set(AlarmKind::Instability, false, t, || "acknowledged".into());
            self.alarms
                .set(AlarmKind::Controller, false, t, || "acknowledged".into());
        }
    }

    fn view(&self) -> RigView {
        let o = self.rig.outputs();
        RigView {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            lift_n: o.lift_n,
            friction_n: o.friction_n,
            rack_n: o.rack_force_n,
            hook_n: o.hook_n,
            p_air_pa: o.p_air_pa,
            p_fluid_pa: o.p_fluid_pa,
            stuck: o.stuck,
            time_s: self.rig.time(),
            ..RigView::default().posed(o.heave_m, o.stroke_m)
        }
    }

    fn sample(&self) -> Sample {
        self.last.map_or(Sample { t_s: 0.0, v: [0.0; N] }, |c| c.sample)
    }

    fn controller(&self) -> PlcOutput {
        self.last.map(|c| c.control).unwrap_or_default()
    }

    fn trends(&self) -> Trends {
        self.trends.clone()
    }

    fn stats(&self) -> RunStats {
        self.stats
    }

    fn alarms(&self) -> Alarms {
        self.alarms.clone()
    }
}

// ---------------------------------------------------------------------------------------------
// The log player

/// A rig log played at its own timestamps, with the model's prediction beside it.
pub struct LogPlayer {
    log: Arc<Log>,
    pred: Option<Arc<Prediction>>,
    t: f64,
    range: (f64, f64),
    looping: bool,
}

impl LogPlayer {
    /// A player at the log's first sample.
    pub fn new(log: Arc<Log>) -> LogPlayer {
        let range = match (log.t.first(), log.t.last()) {
            (Some(&a), Some(&b)) => (a, b),
            _ => (0.0, 0.0),
        };
        LogPlayer {
            log,
            pred: None,
            t: range.0,
            range,
            looping: false,
        }
    }

    fn index(&self) -> usize {
        let n = self.log.t.len();
        self.log
            .t
            .partition_point(|&x| x <= self.t)
            .saturating_sub(1)
            .min(n.saturating_sub(1))
    }

    fn value(&self, c: usize, i: usize) -> f64 {
        self.log.col(c).and_then(|v| v.get(i).copied()).unwrap_or(f64::NAN)
    }
}

impl Source for LogPlayer {
    fn kind(&self) -> SourceKind {
        SourceKind::Replay
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn advance_to(&mut self, t: f64, _deadline: Option<Instant>, _steps: &AtomicU64) -> Advance {
        let (a, b) = self.range;
        if t <= b {
            self.t = t.max(a);
            return Advance::Reached;
        }
        if self.looping && b > a {
            self.t = a + (t - a) % (b - a);
            Advance::Reached
        } else {
            self.t = b;
            Advance::Ended
        }
    }

    fn rewind(&mut self) {
        self.t = self.range.0;
    }

    fn command(&mut self, cmd: SourceCommand) {
        match cmd {
            SourceCommand::SetPrediction(p) => self.pred = p,
            SourceCommand::Seek(t) => {
                if t.is_finite() {
                    self.t = t.clamp(self.range.0, self.range.1);
                }
            }
            SourceCommand::SetLoop(l) => self.looping = l,
            SourceCommand::AckAlarms
            | SourceCommand::StartRecording(_)
            | SourceCommand::StopRecording
            | SourceCommand::WriteRig(_) => {}
        }
    }

    fn view(&self) -> RigView {
        let i = self.index();
        // Friction and sliding come from the model's prediction (the rig cannot measure them).
        let model = match &self.pred {
            Some(p) if i < p.len => Some((
                p.friction.get(i).copied().unwrap_or(0.0),
                p.stroke_rate.get(i).copied().unwrap_or(0.0),
            )),
            _ => None,
        };
        measured_view(|c| self.value(c, i), self.t, model)
    }

    fn sample(&self) -> Sample {
        let i = self.index();
        Sample {
            t_s: self.t,
            v: std::array::from_fn(|c| self.value(c, i)),
        }
    }

    fn replay(&self) -> Option<ReplayStatus> {
        Some(ReplayStatus {
            name: self.log.source.clone(),
            t_s: self.t,
            range_s: self.range,
            index: self.index(),
            looping: self.looping,
            has_prediction: self.pred.is_some(),
        })
    }
}
