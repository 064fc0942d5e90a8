//! The simulation thread: commands in over a bounded channel, immutable snapshots out.
//!
//! ```text
//!  UI thread                                  simulation thread
//!  ─────────                                  ─────────────────
//!  SimHandle::send ──try_send──► [bounded] ──► apply at a step boundary
//!      (full: kept in the handle's outbox,      step the source (the scene's Rig: plant,
//!       retried next frame; never blocks)      drive, sensors, PLC at its cycle) until
//!                                              sim time = speed × clock time
//!  SimHandle::latest ◄──Arc clone── slot ◄── try_lock, swap Arc<Snapshot> (never waits)
//! ```
//!
//! The thread owns a [`Source`] behind one transport (speed, pause, step, reset): the live twin
//! ([`LiveTwin`]: the scene's [`super::Rig`], the same composition `crowntwin run` steps), a log
//! player, or the live rig mirrored through the bridge. The scene is the truth: the twin runs
//! the scene's controller at its cycle with its design model, its wave and its plant, and the
//! operator's edits are edits of the scene's own sections ([`RigSettings`],
//! [`ControllerSection`]). Pacing reads a [`Clock`]: sim time advances by `speed × Δclock`, so
//! with a [`crate::clock::ManualClock`] every run takes exactly the same steps.

use super::mirror::{Mirror, MirrorStatus, WriteRequest};
use super::record::Recording;
use super::rig::RunError;
use super::source::{Advance, CycleProbe, LiveTwin, LogPlayer, ReplayStatus, Source, SourceCommand, SourceKind};
use super::trends::{Alarms, RunStats, Trends};
use crate::clock::Clock;
use crate::control::{ControllerSection, PlcOutput};
use crate::data::channels::Sample;
use crate::data::csvlog::Log;
use crate::identify::replay::Prediction;
use crate::scene::{RigSection, Scene, WaveSection};
use crate::sim::effects::EffectId;
use crate::sim::model::Model;
use crate::sim::multibody::PlantKind;
use crate::sim::view::RigView;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------------------------
// Settings

/// How the rig is set up, as the scene file has it: changing any of these restarts the twin.
#[derive(Debug, Clone, PartialEq)]
pub struct RigSettings {
    /// The scene's `[rig]` (air pressure, drill string, stroke at the start).
    pub rig: RigSection,
    /// The scene's `[wave]`.
    pub wave: WaveSection,
    /// The plant the live twin steps: the reduced model or the rapier multibody twin.
    pub plant: PlantKind,
}

impl RigSettings {
    /// The settings of a scene, on the reduced plant.
    pub fn of_scene(scene: &Scene) -> RigSettings {
        RigSettings {
            rig: scene.file.rig.clone(),
            wave: scene.file.wave.clone(),
            plant: PlantKind::Reduced,
        }
    }
}

/// Errors starting the simulation thread.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene's rig cannot be built (its controller).
    #[error(transparent)]
    Run(#[from] RunError),
    /// The operating system refused the thread.
    #[error("cannot start the simulation thread: {0}")]
    Thread(std::io::Error),
    /// The thread stopped (it is gone, or the handle was dropped).
    #[error("the simulation thread has stopped")]
    Stopped,
    /// The thread did not answer in time.
    #[error("the simulation did not answer within {0:?}")]
    Timeout(Duration),
}

/// Options of the simulation thread.
#[derive(Clone)]
pub struct SimOptions {
    /// The clock pacing the simulation.
    pub clock: Arc<dyn Clock>,
    /// If the simulation falls this far behind its clock target (clock time), it drops the
    /// deficit and counts an overrun instead of trying to catch up; None: always catch up
    /// (deterministic tests).
    pub max_lag: Option<Duration>,
    /// Snapshots are published at most this often (clock time) while running.
    pub publish_every: Duration,
    /// Trend history kept, s of simulated time.
    pub history_s: f64,
    /// Capacity of the command channel.
    pub queue: usize,
    /// Initial speed (× real time).
    pub speed: f64,
    /// Start paused.
    pub paused: bool,
    /// Record the live twin's run as `crowntwin run` records it, from each (re)start
    /// ([`Command::TakeRecording`]).
    pub record: bool,
    /// Called after every PLC cycle of the live twin (instrumentation, tests).
    pub probe: Option<CycleProbe>,
    /// The operator's arming (`--arm`), read by the bridge's writer when a write leaves.
    pub arm: crate::bridge::arm::ArmSwitch,
}

impl SimOptions {
    /// 60 Hz snapshots, 120 s of trends, real time, no recording.
    pub fn new(clock: Arc<dyn Clock>) -> SimOptions {
        SimOptions {
            clock,
            max_lag: Some(Duration::from_millis(250)),
            publish_every: Duration::from_millis(16),
            history_s: 120.0,
            queue: 64,
            speed: 1.0,
            paused: false,
            record: false,
            probe: None,
            arm: crate::bridge::arm::ArmSwitch::new(false),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Commands and snapshots

/// What the UI asks of the simulation. Applied between steps, in order.
#[derive(Debug)]
pub enum Command {
    /// New rig settings: restarts the live twin.
    SetRig(RigSettings),
    /// A new `[controller]` section: rebuilds the PLC program (the live twin keeps running).
    SetControl(ControllerSection),
    /// New plant model for the live twin (e.g. a fitted one): restarts it.
    SetModel(Box<Model>),
    /// Write the scene as it runs now (rig, wave, tuned controller) as a scene file.
    SaveScene(PathBuf),
    /// Simulation speed, × real time.
    SetSpeed(f64),
    /// Pause or run.
    SetPaused(bool),
    /// Advance by this much simulated time now (meant for while paused).
    Step {
        /// Simulated seconds.
        seconds: f64,
    },
    /// Restart the source from its beginning (the live twin from its setup, a log from its
    /// start, the model beside a mirrored rig from the next samples' equilibrium).
    Reset,
    /// Replay a rig log (the source becomes the log player, paused at its start).
    Replay(Arc<Log>),
    /// The model's prediction for the log being replayed (friction and stroke rate for the view).
    SetPrediction(Option<Arc<Prediction>>),
    /// Move the replay's playhead to this log time, s.
    Seek(f64),
    /// Loop the replay at its end.
    SetLoop(bool),
    /// Back to the live twin (restarts it; a mirrored rig is disconnected).
    GoLive,
    /// Mirror the live rig through this bridge config file (UDP, OPC UA or replay source).
    Connect(PathBuf),
    /// Record the mirrored rig's frames to this MCAP file.
    StartRecording(PathBuf),
    /// Finish the recording.
    StopRecording,
    /// Write to the rig: a request the operator confirmed; the bridge's writer decides on it
    /// when it sends it ([`crate::bridge::arm::WritePath`]).
    WriteRig(WriteRequest),
    /// Acknowledge alarms: clears latched ones.
    AckAlarms,
    /// Reply with the live twin's recording so far (with [`SimOptions::record`]; None
    /// otherwise or while another source runs).
    TakeRecording(SyncSender<Option<Recording>>),
    /// Reply with a snapshot once every earlier command is applied and the simulation has
    /// caught up with its clock (tests, and the CLI's `--exit-after`).
    Sync(SyncSender<Arc<Snapshot>>),
    /// Stop the thread.
    Shutdown,
}

/// What the simulation publishes: everything the UI shows of it, immutable.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Publication counter.
    pub seq: u64,
    /// Source.
    pub source: SourceKind,
    /// Simulated (or log) time, s.
    pub t_s: f64,
    /// Plant steps taken since the thread started.
    pub steps: u64,
    /// Commands applied since the thread started.
    pub commands_applied: u64,
    /// Clock time, s.
    pub clock_s: f64,
    /// Speed asked for, × real time.
    pub speed: f64,
    /// Achieved simulated seconds per clock second over the last second (0 when paused).
    pub realtime_factor: f64,
    /// Times the simulation fell behind its clock and dropped the deficit.
    pub overruns: u64,
    /// Paused.
    pub paused: bool,
    /// The 3D view's data.
    pub view: RigView,
    /// The latest measured sample.
    pub sample: Sample,
    /// The PLC program's latest output (live twin).
    pub controller: PlcOutput,
    /// Whether the drive saturation alarm is active.
    pub drive_saturated: bool,
    /// Trend history.
    pub trends: Trends,
    /// Hookload statistics after the ramp (live).
    pub stats: RunStats,
    /// The start-up ramp, s (statistics start after it).
    pub ramp_s: f64,
    /// Alarms.
    pub alarms: Alarms,
    /// Rig settings in force.
    pub setup: RigSettings,
    /// The `[controller]` section in force.
    pub control: ControllerSection,
    /// Effects of the live plant model.
    pub effects: Vec<EffectId>,
    /// Replay state, when replaying.
    pub replay: Option<ReplayStatus>,
    /// The mirrored rig, when mirroring.
    pub mirror: Option<MirrorStatus>,
    /// The last error (a rejected command), with the command counter when it happened.
    pub error: Option<(u64, String)>,
    /// The last note (a scene saved), with the command counter when it happened.
    pub note: Option<(u64, String)>,
    /// Scene name.
    pub scene: String,
    /// The scene's duration, s: the live twin ends (paused) there, as `crowntwin run` does.
    pub duration_s: f64,
}

// ---------------------------------------------------------------------------------------------
// The thread

struct Shared {
    slot: Mutex<Arc<Snapshot>>,
    steps: AtomicU64,
    applied: AtomicU64,
    stop: AtomicBool,
}

/// The source the thread runs: the live twin (typed, it is retuned) or another.
enum Running {
    Live(Box<LiveTwin>),
    Other(Box<dyn Source>),
}

impl Running {
    fn source(&self) -> &dyn Source {
        match self {
            Running::Live(l) => l.as_ref(),
            Running::Other(s) => s.as_ref(),
        }
    }
    fn source_mut(&mut self) -> &mut dyn Source {
        match self {
            Running::Live(l) => l.as_mut(),
            Running::Other(s) => s.as_mut(),
        }
    }
}

struct SimThread {
    rx: Receiver<Command>,
    shared: Arc<Shared>,
    opts: SimOptions,
    /// The scene as it runs now: the operator's rig, wave, model and controller applied.
    scene: Scene,
    setup: RigSettings,
    running: Running,
    speed: f64,
    paused: bool,
    anchor_clock: Duration,
    anchor_t: f64,
    rate: VecDeque<(Duration, f64)>,
    overruns: u64,
    seq: u64,
    last_publish: Option<Duration>,
    dirty: bool,
    syncs: Vec<SyncSender<Arc<Snapshot>>>,
    error: Option<(u64, String)>,
    note: Option<(u64, String)>,
}

impl SimThread {
    /// The live twin of the scene as it runs now.
    fn live_twin(&self) -> Result<(LiveTwin, Option<String>), RunError> {
        let (mut twin, refused) = LiveTwin::new(&self.scene, self.setup.plant, self.opts.history_s)?;
        if self.opts.record {
            twin.record(&self.scene);
        }
        twin.set_probe(self.opts.probe.clone());
        Ok((twin, refused))
    }

    /// The number the command being applied will have.
    fn next_command(&self) -> u64 {
        self.shared.applied.load(Ordering::Relaxed) + 1
    }

    /// Restarts the live twin on the scene; an error leaves the running source.
    fn restart_live(&mut self) -> Result<(), RunError> {
        let (twin, refused) = self.live_twin()?;
        if let Some(e) = refused {
            self.error = Some((self.next_command(), e));
            self.setup.plant = twin.rig().plant_kind();
        }
        self.running = Running::Live(Box::new(twin));
        self.reanchor();
        Ok(())
    }

    fn time(&self) -> f64 {
        self.running.source().time()
    }

    fn reanchor(&mut self) {
        self.anchor_clock = self.opts.clock.now();
        self.anchor_t = self.time();
        self.rate.clear();
    }

    fn fail(&mut self, e: impl std::fmt::Display) {
        self.error = Some((self.next_command(), e.to_string()));
    }

    /// A new scene (rig, wave or model changed): the twin restarts on it; refused, the old
    /// scene keeps running.
    fn switch_scene(&mut self, scene: Scene, setup: RigSettings) {
        let (old_scene, old_setup) = (
            std::mem::replace(&mut self.scene, scene),
            std::mem::replace(&mut self.setup, setup),
        );
        if let Err(e) = self.restart_live() {
            self.scene = old_scene;
            self.setup = old_setup;
            self.fail(e);
        }
    }

    fn set_control(&mut self, c: ControllerSection) {
        let built = self
            .scene
            .with_controller(&c)
            .map_err(|e| e.to_string())
            .and_then(|s| super::rig::build_plc(&s).map(|plc| (s, plc)).map_err(|e| e.to_string()));
        match built {
            Ok((scene, plc)) => {
                if let Running::Live(l) = &mut self.running {
                    l.set_plc(plc, &scene);
                }
                self.scene = scene;
            }
            Err(e) => {
                if let Running::Live(l) = &mut self.running {
                    l.controller_alarm(e.clone());
                }
                self.fail(e);
            }
        }
    }

    fn save_scene(&mut self, path: &std::path::Path) {
        match self.scene.save(path) {
            Ok(files) => {
                let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
                self.note = Some((self.next_command(), format!("saved {}", names.join(", "))));
            }
            Err(e) => self.fail(e),
        }
    }

    fn apply(&mut self, cmd: Command) -> bool {
        match cmd {
            Command::SetRig(r) => match self.scene.with_rig(&r.rig, &r.wave) {
                Ok(scene) => self.switch_scene(scene, r),
                Err(e) => self.fail(e),
            },
            Command::SetControl(c) => self.set_control(c),
            Command::SetModel(m) => match self.scene.with_plant_model(&m, "fitted") {
                Ok(scene) => {
                    let setup = self.setup.clone();
                    self.switch_scene(scene, setup)
                }
                Err(e) => self.fail(e),
            },
            Command::SaveScene(path) => self.save_scene(&path),
            Command::SetSpeed(s) => {
                if s.is_finite() && s > 0.0 {
                    self.speed = s.min(1000.0);
                }
                self.reanchor();
            }
            Command::SetPaused(p) => {
                self.paused = p;
                self.reanchor();
            }
            Command::Step { seconds } => {
                if seconds.is_finite() && seconds > 0.0 {
                    let to = self.time() + seconds.min(60.0);
                    self.advance_to(to, None);
                }
                self.reanchor();
            }
            Command::Reset => match &mut self.running {
                Running::Live(_) => {
                    if let Err(e) = self.restart_live() {
                        self.fail(e);
                    }
                }
                Running::Other(s) => {
                    s.rewind();
                    self.reanchor();
                }
            },
            Command::Replay(log) => {
                self.running = Running::Other(Box::new(LogPlayer::new(log)));
                self.paused = true;
                self.reanchor();
            }
            Command::SetPrediction(pred) => self.running.source_mut().command(SourceCommand::SetPrediction(pred)),
            Command::Seek(t) => {
                self.running.source_mut().command(SourceCommand::Seek(t));
                self.reanchor();
            }
            Command::SetLoop(l) => self.running.source_mut().command(SourceCommand::SetLoop(l)),
            Command::GoLive => {
                if !matches!(self.running, Running::Live(_))
                    && let Err(e) = self.restart_live()
                {
                    self.fail(e);
                }
            }
            Command::Connect(path) => {
                match Mirror::start(
                    &path,
                    self.scene.model.clone(),
                    self.opts.clock.clone(),
                    self.opts.history_s,
                    self.opts.arm.clone(),
                ) {
                    Ok(m) => {
                        // The old source (and a previous mirror's reader) goes first.
                        self.running = Running::Other(Box::new(m));
                        self.paused = false;
                        self.reanchor();
                    }
                    Err(e) => self.fail(e),
                }
            }
            Command::StartRecording(path) => self.running.source_mut().command(SourceCommand::StartRecording(path)),
            Command::StopRecording => self.running.source_mut().command(SourceCommand::StopRecording),
            Command::WriteRig(w) => self.running.source_mut().command(SourceCommand::WriteRig(w)),
            Command::AckAlarms => {
                self.running.source_mut().command(SourceCommand::AckAlarms);
                self.error = None;
            }
            Command::TakeRecording(reply) => {
                let rec = match &self.running {
                    Running::Live(l) => l.recording().cloned(),
                    Running::Other(_) => None,
                };
                let _ = reply.send(rec);
            }
            Command::Sync(reply) => {
                self.syncs.push(reply);
            }
            Command::Shutdown => return false,
        }
        self.shared.applied.fetch_add(1, Ordering::Relaxed);
        self.dirty = true;
        true
    }

    /// Steps the source up to time `to`, stopping at `deadline` (real time) if given. Returns
    /// whether it got there.
    fn advance_to(&mut self, to: f64, deadline: Option<Instant>) -> bool {
        let src = self.running.source_mut();
        if !src.paced() {
            // The rig sets the pace: frames are taken as they come (`run`).
            return true;
        }
        match src.advance_to(to, deadline, &self.shared.steps) {
            Advance::Reached => true,
            Advance::Deadline => false,
            Advance::Ended => {
                self.paused = true;
                true
            }
        }
    }

    fn snapshot(&mut self) -> Arc<Snapshot> {
        self.seq += 1;
        let now = self.opts.clock.now();
        let rtf = match (self.rate.front(), self.rate.back()) {
            (Some(a), Some(b)) if !self.paused && b.0 > a.0 => (b.1 - a.1) / (b.0 - a.0).as_secs_f64(),
            _ => 0.0,
        };
        let src = self.running.source();
        let alarms = src.alarms();
        Arc::new(Snapshot {
            seq: self.seq,
            source: src.kind(),
            t_s: src.time(),
            steps: self.shared.steps.load(Ordering::Relaxed),
            commands_applied: self.shared.applied.load(Ordering::Relaxed),
            clock_s: now.as_secs_f64(),
            speed: self.speed,
            realtime_factor: rtf,
            overruns: self.overruns,
            paused: self.paused,
            view: src.view(),
            sample: src.sample(),
            controller: src.controller(),
            drive_saturated: alarms.is_active(super::trends::AlarmKind::DriveSaturation),
            trends: src.trends(),
            stats: src.stats(),
            ramp_s: self.scene.ramp_s,
            alarms,
            setup: self.setup.clone(),
            control: self.scene.file.controller.clone(),
            effects: self.scene.model.effect_ids(),
            replay: src.replay(),
            mirror: src.mirror(),
            error: self.error.clone(),
            note: self.note.clone(),
            scene: self.scene.file.scene.name.clone(),
            duration_s: self.scene.file.scene.duration_s,
        })
    }

    /// Publishes without waiting: if the UI holds the slot, try again next round.
    fn try_publish(&mut self) -> bool {
        let snap = self.snapshot();
        match self.shared.slot.try_lock() {
            Ok(mut g) => {
                *g = snap;
                true
            }
            Err(TryLockError::Poisoned(p)) => {
                *p.into_inner() = snap;
                true
            }
            Err(TryLockError::WouldBlock) => {
                self.seq -= 1;
                false
            }
        }
    }

    fn run(mut self) {
        // Catching up is split into slices so commands are seen at least every 20 ms.
        let slice = Duration::from_millis(20);
        'outer: loop {
            if self.shared.stop.load(Ordering::Relaxed) {
                break;
            }
            while let Ok(cmd) = self.rx.try_recv() {
                if !self.apply(cmd) {
                    break 'outer;
                }
            }
            let now = self.opts.clock.now();
            let mut caught_up = true;
            if !self.running.source().paced() {
                if self.running.source_mut().poll() {
                    self.dirty = true;
                }
            } else if !self.paused {
                let target = self.anchor_t + self.speed * (now.saturating_sub(self.anchor_clock)).as_secs_f64();
                let before = self.time();
                caught_up = self.advance_to(target, Some(Instant::now() + slice));
                let t = self.time();
                if t != before {
                    self.dirty = true;
                }
                if let Some(max_lag) = self.opts.max_lag
                    && (target - t) / self.speed > max_lag.as_secs_f64()
                {
                    // Too slow for this speed: drop the deficit rather than run away.
                    self.overruns += 1;
                    self.anchor_clock = now;
                    self.anchor_t = t;
                    caught_up = true;
                }
                match self.rate.back_mut() {
                    Some(b) if b.0 == now => b.1 = t,
                    _ => self.rate.push_back((now, t)),
                }
                while self.rate.len() > 2 && self.rate.front().is_some_and(|f| now - f.0 > Duration::from_secs(1)) {
                    self.rate.pop_front();
                }
            }
            let due = self
                .last_publish
                .is_none_or(|p| now.saturating_sub(p) >= self.opts.publish_every || !self.opts.clock.is_real());
            if (self.dirty && due) || (!self.syncs.is_empty() && caught_up) {
                if !self.syncs.is_empty() && caught_up {
                    let snap = self.snapshot();
                    match self.shared.slot.lock() {
                        Ok(mut g) => *g = snap.clone(),
                        Err(p) => *p.into_inner() = snap.clone(),
                    }
                    for s in self.syncs.drain(..) {
                        let _ = s.send(snap.clone());
                    }
                    self.dirty = false;
                    self.last_publish = Some(now);
                } else if self.try_publish() {
                    self.dirty = false;
                    self.last_publish = Some(now);
                }
            }
            if !caught_up {
                continue;
            }
            // Idle until the next command or a short tick.
            let wait = if self.paused {
                Duration::from_millis(10)
            } else {
                Duration::from_millis(2)
            };
            match self.rx.recv_timeout(wait) {
                Ok(cmd) => {
                    if !self.apply(cmd) {
                        break;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
    }
}

/// The UI's end of the simulation thread.
pub struct SimHandle {
    tx: SyncSender<Command>,
    shared: Arc<Shared>,
    outbox: VecDeque<Command>,
    last: Arc<Snapshot>,
    thread: Option<JoinHandle<()>>,
}

impl SimHandle {
    /// Starts the simulation thread on the live twin of `scene` (its controller, cycle, design
    /// model, wave and plant) on the plant `setup.plant`; a controller that cannot be built is
    /// an error.
    pub fn spawn(scene: &Scene, plant: PlantKind, opts: SimOptions) -> Result<SimHandle, SimError> {
        let (tx, rx) = std::sync::mpsc::sync_channel(opts.queue.max(1));
        let setup = RigSettings {
            plant,
            ..RigSettings::of_scene(scene)
        };
        // A placeholder until the first restart (the log player needs no build).
        let placeholder = Running::Other(Box::new(LogPlayer::new(Arc::new(Log::new("")))));
        let mut th = SimThread {
            rx,
            shared: Arc::new(Shared {
                slot: Mutex::new(Arc::new(empty_snapshot(scene, &setup))),
                steps: AtomicU64::new(0),
                applied: AtomicU64::new(0),
                stop: AtomicBool::new(false),
            }),
            speed: opts.speed,
            paused: opts.paused,
            opts,
            scene: scene.clone(),
            setup,
            running: placeholder,
            anchor_clock: Duration::ZERO,
            anchor_t: 0.0,
            rate: VecDeque::new(),
            overruns: 0,
            seq: 0,
            last_publish: None,
            dirty: true,
            syncs: Vec::new(),
            error: None,
            note: None,
        };
        th.restart_live()?;
        let first = th.snapshot();
        if let Ok(mut g) = th.shared.slot.lock() {
            *g = first.clone();
        }
        let shared = th.shared.clone();
        let thread = std::thread::Builder::new()
            .name("crowntwin-sim".into())
            .spawn(move || th.run())
            .map_err(SimError::Thread)?;
        Ok(SimHandle {
            tx,
            shared,
            outbox: VecDeque::new(),
            last: first,
            thread: Some(thread),
        })
    }

    /// Queues a command without blocking: if the channel is full it waits in the handle's
    /// outbox, sent in order by later calls of [`Self::send`] or [`Self::flush`].
    pub fn send(&mut self, cmd: Command) {
        self.outbox.push_back(cmd);
        self.flush();
    }

    /// Sends what waits in the outbox, as far as the channel takes it (never blocks).
    pub fn flush(&mut self) {
        while let Some(cmd) = self.outbox.pop_front() {
            match self.tx.try_send(cmd) {
                Ok(()) => {}
                Err(TrySendError::Full(cmd)) => {
                    self.outbox.push_front(cmd);
                    return;
                }
                Err(TrySendError::Disconnected(_)) => {
                    self.outbox.clear();
                    return;
                }
            }
        }
    }

    /// Commands waiting in the outbox.
    pub fn pending(&self) -> usize {
        self.outbox.len()
    }

    /// The newest snapshot (the previous one if the simulation is publishing right now).
    pub fn latest(&mut self) -> Arc<Snapshot> {
        match self.shared.slot.try_lock() {
            Ok(g) => self.last = g.clone(),
            Err(TryLockError::Poisoned(p)) => self.last = p.into_inner().clone(),
            Err(TryLockError::WouldBlock) => {}
        }
        self.last.clone()
    }

    /// Plant steps taken so far (read without a snapshot).
    pub fn steps(&self) -> u64 {
        self.shared.steps.load(Ordering::Relaxed)
    }

    /// Commands applied so far.
    pub fn commands_applied(&self) -> u64 {
        self.shared.applied.load(Ordering::Relaxed)
    }

    /// Sends everything waiting (blocking), then waits until the simulation has applied it and
    /// caught up with its clock; returns that snapshot. For tests and the CLI, not the UI loop.
    pub fn sync(&mut self, timeout: Duration) -> Result<Arc<Snapshot>, SimError> {
        let deadline = Instant::now() + timeout;
        while let Some(cmd) = self.outbox.pop_front() {
            self.tx.send(cmd).map_err(|_| SimError::Stopped)?;
        }
        let (rtx, rrx) = std::sync::mpsc::sync_channel(1);
        self.tx.send(Command::Sync(rtx)).map_err(|_| SimError::Stopped)?;
        let left = deadline.saturating_duration_since(Instant::now());
        let snap = rrx.recv_timeout(left).map_err(|_| SimError::Timeout(timeout))?;
        self.last = snap.clone();
        Ok(snap)
    }

    /// Sends everything waiting (blocking), then asks for the live twin's recording (with
    /// [`SimOptions::record`]). For tests and tools, not the UI loop.
    pub fn recording(&mut self, timeout: Duration) -> Result<Option<Recording>, SimError> {
        while let Some(cmd) = self.outbox.pop_front() {
            self.tx.send(cmd).map_err(|_| SimError::Stopped)?;
        }
        let (rtx, rrx) = std::sync::mpsc::sync_channel(1);
        self.tx
            .send(Command::TakeRecording(rtx))
            .map_err(|_| SimError::Stopped)?;
        rrx.recv_timeout(timeout).map_err(|_| SimError::Timeout(timeout))
    }

    /// Holds the snapshot slot as a stalled reader would (tests: the simulation must keep
    /// stepping while the UI sits on it).
    pub fn hold_snapshot_slot(&self) -> MutexGuard<'_, Arc<Snapshot>> {
        match self.shared.slot.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        }
    }
}

impl Drop for SimHandle {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        let _ = self.tx.try_send(Command::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn empty_snapshot(scene: &Scene, setup: &RigSettings) -> Snapshot {
    Snapshot {
        seq: 0,
        source: SourceKind::Live,
        t_s: 0.0,
        steps: 0,
        commands_applied: 0,
        clock_s: 0.0,
        speed: 1.0,
        realtime_factor: 0.0,
        overruns: 0,
        paused: false,
        view: RigView::default(),
        sample: Sample {
            t_s: 0.0,
            v: [0.0; crate::data::channels::N],
        },
        controller: PlcOutput::default(),
        drive_saturated: false,
        trends: Trends::default(),
        stats: RunStats::default(),
        ramp_s: scene.ramp_s,
        alarms: Alarms::default(),
        setup: setup.clone(),
        control: scene.file.controller.clone(),
        effects: scene.model.effect_ids(),
        replay: None,
        mirror: None,
        error: None,
        note: None,
        scene: scene.file.scene.name.clone(),
        duration_s: scene.file.scene.duration_s,
    }
}
