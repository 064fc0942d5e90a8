//! The operator HMI (eframe/egui; feature `gui`): the rig's WinCC screen (thesis Fig. 6.21) and
//! what it could not do.
//!
//! - **Left**: mode, setpoint, PI gains, filter, friction-estimator parameters, air pressure,
//!   drill string, wave, simulation speed (0.1×–20×), pause / step / reset; or, in *Model vs
//!   measurement*, the log, the replay transport, the effects, *Fit* and *Diagnose*.
//! - **Centre**: the 3D rig ([`crate::render::RigRenderer`], orbit/pan/zoom with the mouse).
//! - **Right**: trends over a sliding window (hookload, rack force, PT001/PT002, stroke, heave),
//!   model against measurement when replaying.
//! - **Bottom**: the x-y plot of hookload and friction against stroke rate (§6.4), running RMS,
//!   alarms (stroke end, drive saturation, instability); the RMS history when replaying.
//!
//! The simulation runs on its own thread ([`sim`]): commands in over a bounded channel,
//! `Arc<Snapshot>`s out; neither side ever waits for the other. Every clock the app reads is a
//! [`clock::Clock`], so the UI tests (`tests/app_*.rs`, egui_kittest) mock it.

#![warn(missing_docs)]

pub mod custom_editor;
mod custom_panel;
pub mod evidence;
pub mod jobs;
mod mirror_panels;
mod panels;
pub mod plots;
mod status;
pub mod view3d;
pub mod workbench;

use crate::clock::{self, Clock};
use crate::control::ControllerSection;
use crate::runtime::source::{CycleProbe, SourceKind};
use crate::runtime::thread::{Command, RigSettings, SimError, SimHandle, SimOptions, Snapshot};
use crate::scene::Scene;
use crate::sim::multibody::PlantKind;
use eframe::egui;
use eframe::egui_wgpu;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// Which workspace the HMI shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    /// The live twin.
    Live,
    /// Model versus measurement (log replay, fit, diagnose).
    Replay,
}

/// What the centre of *Model vs measurement* shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Centre {
    /// The 3D rig.
    Rig3d,
    /// The last diagnosis's evidence ([`evidence::evidence_ui`]).
    Evidence,
}

/// The regime *Show me* put the trends and the x-y plot on.
#[derive(Debug, Clone)]
pub struct Focus {
    /// What was asked for.
    pub show: evidence::ShowMe,
    /// For each sample of the loaded log, whether it is in the regime (measured stroke and
    /// stroke rate).
    pub mask: Arc<Vec<bool>>,
    /// The log time the playhead was put at, s.
    pub t_s: f64,
}

/// Frame-time statistics (clock of the app; zero under a mocked clock).
#[derive(Debug, Clone, Default)]
pub struct FramePerf {
    last_start: Option<Duration>,
    /// Intervals between frame starts, ms (last 600).
    pub intervals_ms: VecDeque<f64>,
    /// Time spent in the app's `ui` per frame, ms (last 600).
    pub ui_ms: VecDeque<f64>,
    /// Frames drawn.
    pub frames: u64,
}

impl FramePerf {
    fn push(q: &mut VecDeque<f64>, v: f64) {
        if q.len() >= 600 {
            q.pop_front();
        }
        q.push_back(v);
    }

    /// Mean and 95th percentile of a series, ms.
    pub fn summary(q: &VecDeque<f64>) -> (f64, f64) {
        if q.is_empty() {
            return (0.0, 0.0);
        }
        let mut v: Vec<f64> = q.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let p95 = v[((v.len() as f64 * 0.95) as usize).min(v.len() - 1)];
        (mean, p95)
    }
}

/// How the app is set up.
pub struct AppConfig {
    /// The clock of the UI and the simulation.
    pub clock: Arc<dyn Clock>,
    /// Called after every PLC cycle of the live twin (instrumentation, tests).
    pub probe: Option<CycleProbe>,
    /// The plant the live twin starts on.
    pub plant: PlantKind,
    /// wgpu state for the 3D view (eframe's, or the test renderer's).
    pub render_state: Option<egui_wgpu::RenderState>,
    /// Folders searched for rig logs.
    pub log_dirs: Vec<PathBuf>,
    /// Initial speed, × real time.
    pub speed: f64,
    /// Start paused.
    pub paused: bool,
    /// Snapshot publication period.
    pub publish_every: Duration,
    /// Behind-clock tolerance of the simulation (None: always catch up).
    pub max_lag: Option<Duration>,
    /// Writes to the rig allowed at all (`crowntwin gui --arm`); each one still needs the
    /// operator's confirmation and no alarm.
    pub armed: bool,
    /// Mirror the live rig through this bridge config from the start (`--bridge`).
    pub bridge: Option<PathBuf>,
}

impl AppConfig {
    /// Wall clock, the reduced plant, real time, logs under `../shared/data`, `data`, `out`.
    pub fn new(render_state: Option<egui_wgpu::RenderState>) -> AppConfig {
        AppConfig {
            clock: Arc::new(clock::SystemClock::new()),
            probe: None,
            plant: PlantKind::Reduced,
            render_state,
            log_dirs: vec!["../shared/data".into(), "data".into(), "out".into()],
            speed: 1.0,
            paused: false,
            publish_every: Duration::from_millis(16),
            max_lag: Some(Duration::from_millis(250)),
            armed: false,
            bridge: None,
        }
    }
}

/// The HMI.
pub struct CrownApp {
    /// The simulation thread.
    pub sim: SimHandle,
    render_state: Option<egui_wgpu::RenderState>,
    viewport: view3d::Viewport3d,
    clock: Arc<dyn Clock>,
    /// Workspace shown.
    pub tab: Tab,
    /// The `[controller]` section being edited (the scene's, then the operator's tuning).
    pub control_edit: ControllerSection,
    /// Where *Save scene* writes the scene as it runs.
    pub save_path: String,
    /// Rig settings being edited.
    pub rig_edit: RigSettings,
    /// Speed slider, × real time.
    pub speed_edit: f64,
    /// Step size, ms.
    pub step_ms: f64,
    /// Trend window, s.
    pub window_s: f64,
    /// Model versus measurement.
    pub bench: workbench::Workbench,
    /// Frame timing.
    pub perf: FramePerf,
    /// Paint the window background (true); false when the integration clears to the panel
    /// colour itself ([`eframe::App::clear_color`]): one full-window layer less for a software
    /// rasteriser to fill.
    pub paint_background: bool,
    /// The live rig: bridge config, recording, guarded writes.
    pub rig: RigPanel,
    /// What the centre of *Model vs measurement* shows.
    pub centre: Centre,
    /// The regime the evidence's *Show me* put the views on (None: everything).
    pub focus: Option<Focus>,
    /// The operator's control changes in the live twin's run, marked on its trends.
    pub marks: Vec<plots::Mark>,
    /// A control change sent but not yet seen applied: the section and its label.
    pending_mark: Option<(ControllerSection, String)>,
    snap: Arc<Snapshot>,
}

/// What changed between two `[controller]` sections, in words ("P 0.45 -> 0.6, Ti 0.2 -> 0.1
/// s"); "control" when only fields the HMI does not name changed.
pub fn describe_control(before: &ControllerSection, after: &ControllerSection) -> String {
    let mut parts = Vec::new();
    if before.mode != after.mode {
        parts.push(format!("mode {} -> {}", before.mode.as_str(), after.mode.as_str()));
    }
    if before.setpoint_n != after.setpoint_n {
        let f = |v: Option<f64>| v.map_or("none".to_string(), |x| format!("{x:.0} N"));
        parts.push(format!("setpoint {} -> {}", f(before.setpoint_n), f(after.setpoint_n)));
    }
    if before.p != after.p {
        parts.push(format!("P {} -> {}", before.p, after.p));
    }
    if before.ti_s != after.ti_s {
        parts.push(format!("Ti {} -> {} s", before.ti_s, after.ti_s));
    }
    if before.filter != after.filter {
        parts.push(format!("filter {:?} -> {:?}", before.filter, after.filter).to_lowercase());
    }
    if before.lugre != after.lugre {
        parts.push("friction estimator".into());
    }
    if parts.is_empty() {
        "control".into()
    } else {
        parts.join(", ")
    }
}

/// What the live workspace shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveSource {
    /// The simulated twin.
    Twin,
    /// The real rig through the bridge, the model beside it.
    Rig,
}

/// The HMI's side of the live rig: what the operator edits, and the arming guard every write
/// to the rig goes through.
#[derive(Debug, Clone)]
pub struct RigPanel {
    /// Twin or rig.
    pub source: LiveSource,
    /// Bridge config file (`scenes/bridge/*.toml`).
    pub config: String,
    /// MCAP file to record to.
    pub record_path: String,
    /// Torque setpoint to write, Nm.
    pub setpoint_nm: f64,
    /// Mode to write.
    pub mode: crate::bridge::Mode,
    /// The guard: `--arm`, the confirmation, no rig alarm, no twin alarm.
    pub guard: crate::bridge::ArmGuard,
    /// A write waiting for the operator's confirmation (the dialog is open).
    pub confirming: Option<crate::runtime::mirror::RigWrite>,
    /// The guard's last verdict (refused, or sent).
    pub note: Option<String>,
    /// The last snapshot of the rig connection the operator closed: its trends stay on
    /// screen until cleared or a new connection starts.
    pub kept: Option<Arc<Snapshot>>,
}

impl RigPanel {
    fn new(armed: bool, bridge: Option<&std::path::Path>) -> RigPanel {
        RigPanel {
            source: if bridge.is_some() {
                LiveSource::Rig
            } else {
                LiveSource::Twin
            },
            config: bridge.map_or("scenes/bridge/loopback.toml".into(), |p| p.display().to_string()),
            record_path: "out/live.mcap".into(),
            setpoint_nm: 0.0,
            mode: crate::bridge::Mode::Follow,
            guard: crate::bridge::ArmGuard::new(armed),
            confirming: None,
            note: None,
            kept: None,
        }
    }
}

impl CrownApp {
    /// The HMI on a live twin of `scene`: its controller, cycle, design model, wave and plant.
    pub fn new(scene: &Scene, cfg: AppConfig) -> Result<CrownApp, SimError> {
        let rig_edit = RigSettings {
            plant: cfg.plant,
            ..RigSettings::of_scene(scene)
        };
        let model = scene.model.clone();
        let mut opts = SimOptions::new(cfg.clock.clone());
        opts.speed = cfg.speed;
        opts.paused = cfg.paused;
        opts.publish_every = cfg.publish_every;
        opts.max_lag = cfg.max_lag;
        opts.probe = cfg.probe;
        // One arming, shared by the dialog (which requests) and the bridge's writer (which decides).
        let rig_panel = RigPanel::new(cfg.armed, cfg.bridge.as_deref());
        opts.arm = rig_panel.guard.switch().clone();
        let control = scene.file.controller.clone();
        let mut sim = SimHandle::spawn(scene, cfg.plant, opts)?;
        if let Some(b) = &cfg.bridge {
            sim.send(Command::Connect(b.clone()));
        }
        let snap = sim.latest();
        Ok(CrownApp {
            sim,
            viewport: view3d::Viewport3d::new(cfg.render_state.as_ref()),
            render_state: cfg.render_state,
            clock: cfg.clock.clone(),
            tab: Tab::Live,
            control_edit: control,
            save_path: format!("out/{}_tuned.toml", scene.file.scene.name),
            rig_edit,
            speed_edit: cfg.speed,
            step_ms: 20.0,
            window_s: 30.0,
            bench: {
                let mut b = workbench::Workbench::new(model, &cfg.log_dirs);
                b.clock = cfg.clock.clone();
                b
            },
            perf: FramePerf::default(),
            paint_background: true,
            rig: rig_panel,
            centre: Centre::Rig3d,
            focus: None,
            marks: Vec::new(),
            pending_mark: None,
            snap,
        })
    }

    /// The snapshot the last frame showed.
    pub fn snapshot(&self) -> &Arc<Snapshot> {
        &self.snap
    }

    /// Sends a command to the simulation (never blocks).
    pub fn send(&mut self, cmd: Command) {
        self.sim.send(cmd);
    }

    /// Asks the live twin to run `section` from now on, marked on the trends when it is seen
    /// applied.
    pub fn apply_control(&mut self, section: ControllerSection) {
        let label = describe_control(&self.snap.control, &section);
        self.pending_mark = Some((section.clone(), label));
        self.send(Command::SetControl(section));
    }

    /// Marks a pending control change at the first snapshot that runs it; drops the marks of a
    /// run the twin restarted from (its time went back).
    fn update_marks(&mut self, snap: &Snapshot) {
        if snap.source != SourceKind::Live {
            return;
        }
        self.marks.retain(|m| m.t_s <= snap.t_s);
        if let Some((c, _)) = &self.pending_mark
            && *c == snap.control
            && let Some((_, label)) = self.pending_mark.take()
        {
            self.marks.push(plots::Mark { t_s: snap.t_s, label });
        }
    }

    /// Switches the workspace (and the simulation's source).
    pub fn set_tab(&mut self, tab: Tab) {
        if tab == self.tab {
            return;
        }
        self.tab = tab;
        match tab {
            Tab::Live => self.send(Command::GoLive),
            Tab::Replay => {
                if let Some(l) = &self.bench.loaded {
                    let log = l.log.clone();
                    let pred = self.bench.eval.as_ref().map(|e| e.pred.clone());
                    self.send(Command::Replay(log));
                    self.send(Command::SetPrediction(pred));
                }
            }
        }
    }

    /// Draws one frame of the HMI into `ui` (the whole window).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let start = self.clock.now();
        if let Some(prev) = self.perf.last_start {
            FramePerf::push(&mut self.perf.intervals_ms, (start - prev).as_secs_f64() * 1e3);
        }
        self.perf.last_start = Some(start);
        self.perf.frames += 1;
        if self.perf.frames == 1 {
            legible_text(ui.ctx());
        }

        let ch = self.bench.poll();
        if ch.diagnosed {
            self.centre = Centre::Evidence;
        }
        if ch.loaded.is_some() {
            self.focus = None;
        }
        if self.tab == Tab::Replay {
            if let Some(log) = ch.loaded {
                self.send(Command::Replay(log));
            }
            if let Some(p) = ch.prediction {
                self.send(Command::SetPrediction(Some(p)));
            }
        }
        self.sim.flush();
        self.snap = self.sim.latest();
        let snap = self.snap.clone();
        self.observe_rig(&snap);
        self.update_marks(&snap);

        if self.paint_background {
            let fill = ui.visuals().panel_fill;
            ui.painter().rect_filled(ui.max_rect(), 0.0, fill);
        }
        // Panels without a fill of their own: the background (or the clear colour) shows
        // through, so llvmpipe fills each pixel once less (it pays per textured fragment).
        let frame = egui::Frame::side_top_panel(ui.style()).fill(egui::Color32::TRANSPARENT);
        egui::Panel::top("crowntwin-top")
            .frame(frame)
            .show(ui, |ui| self.top_bar(ui, &snap));
        egui::Panel::bottom("crowntwin-status")
            .frame(frame)
            .resizable(false)
            .exact_size(24.0)
            .show(ui, |ui| self.status_bar(ui));
        egui::Panel::left("crowntwin-hmi")
            .frame(frame)
            .resizable(true)
            .default_size(285.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| match self.tab {
                    Tab::Live => self.live_controls(ui, &snap),
                    Tab::Replay => self.replay_controls(ui, &snap),
                });
            });
        egui::Panel::bottom("crowntwin-bottom")
            .frame(frame)
            .resizable(true)
            .default_size(200.0)
            .min_size(150.0)
            .show(ui, |ui| match (self.tab, snap.source) {
                (Tab::Replay, SourceKind::Replay) => self.replay_bottom(ui, &snap),
                (Tab::Replay, _) => self.replay_bottom_empty(ui),
                _ => self.live_bottom(ui, &snap),
            });
        egui::Panel::right("crowntwin-trends")
            .frame(frame)
            .resizable(true)
            .default_size(ui.available_width() * 0.38)
            .show(ui, |ui| match (self.tab, snap.source) {
                (Tab::Replay, SourceKind::Replay) => self.replay_trends(ui, &snap),
                _ => self.live_trends(ui, &snap),
            });
        self.confirm_dialog(ui);
        egui::CentralPanel::default().frame(egui::Frame::NONE).show(ui, |ui| {
            if self.tab == Tab::Replay && self.bench.diagnosis.is_some() {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.centre, Centre::Rig3d, "3D view");
                    ui.selectable_value(&mut self.centre, Centre::Evidence, "Diagnosis evidence");
                });
                if self.centre == Centre::Evidence {
                    self.evidence_centre(ui);
                    return;
                }
            }
            let t0 = self.clock.now();
            self.viewport.ui(ui, self.render_state.as_ref(), &snap.view);
            self.viewport.last_ms = self.clock.now().saturating_sub(t0).as_secs_f64() * 1e3;
        });

        if self.bench.busy() && !snap.paused {
            // A fit or diagnosis runs while the replay plays: ten frames a second keep the
            // motion readable; every frame would take the cores the job needs (a software
            // rasteriser fills each frame on all of them).
            ui.ctx().request_repaint_after(Duration::from_millis(100));
        } else if !snap.paused || self.sim.pending() > 0 {
            ui.ctx().request_repaint();
        } else if self.bench.busy() || !self.bench.running().is_empty() {
            // A background job shares the cores with the renderer (a software rasteriser
            // fills every frame on them): four frames a second keep its progress and elapsed
            // time moving without slowing it.
            ui.ctx().request_repaint_after(Duration::from_millis(250));
        } else {
            ui.ctx().request_repaint_after(Duration::from_millis(100));
        }
        let spent = self.clock.now().saturating_sub(start);
        FramePerf::push(&mut self.perf.ui_ms, spent.as_secs_f64() * 1e3);
    }
}

/// Smallest text size on screen, points: egui's small text (9 pt) is below what reads on an
/// operator screen, so the small style is raised to the body's size minus a half point.
pub const MIN_TEXT_PT: f32 = 12.0;

/// Raises egui's small text to [`MIN_TEXT_PT`] in every theme.
fn legible_text(ctx: &egui::Context) {
    ctx.all_styles_mut(|s| {
        s.text_styles
            .insert(egui::TextStyle::Small, egui::FontId::proportional(MIN_TEXT_PT));
    });
}

/// Options of the native window (`crowntwin gui`).
#[derive(Debug, Clone)]
pub struct GuiOptions {
    /// Window size, logical pixels.
    pub size: (f32, f32),
    /// Initial speed, × real time.
    pub speed: f64,
    /// Close after this many seconds (smoke tests).
    pub exit_after: Option<f64>,
    /// Save a screenshot of the window just before closing (PNG).
    pub screenshot: Option<PathBuf>,
    /// Write frame-time and real-time-factor figures (JSON) when closing.
    pub perf: Option<PathBuf>,
    /// Open this rig log in *Model vs measurement* at start.
    pub open_log: Option<PathBuf>,
    /// Mirror the live rig through this bridge config at start.
    pub bridge: Option<PathBuf>,
    /// Allow writes to the rig (each still confirmed, refused under an alarm).
    pub armed: bool,
}

impl Default for GuiOptions {
    fn default() -> Self {
        GuiOptions {
            size: (1280.0, 720.0),
            speed: 1.0,
            exit_after: None,
            screenshot: None,
            perf: None,
            open_log: None,
            bridge: None,
            armed: false,
        }
    }
}

impl GuiOptions {
    /// The command line's checks before the window opens: the files written when it closes
    /// (`--screenshot`, `--perf`) under the output rule (never one of the window's inputs: the
    /// scene `scene` and the files it reads, the log, the bridge config; an existing file only
    /// with `force`), a positive speed, and those files only with `--exit-after`.
    pub fn validate(&self, scene: Option<&std::path::Path>, force: bool) -> anyhow::Result<()> {
        let mut inputs: Vec<PathBuf> = self.open_log.iter().chain(self.bridge.iter()).cloned().collect();
        if let Some(s) = scene {
            inputs.push(s.to_path_buf());
            if let Ok(sc) = Scene::load(s) {
                inputs.extend(sc.input_files());
            }
        }
        let policy = crate::data::output::Policy::new(&inputs, force);
        for p in self.screenshot.iter().chain(self.perf.iter()) {
            policy.file(p)?;
        }
        if self.speed.is_nan() || self.speed <= 0.0 {
            anyhow::bail!("--speed must be a positive number (0.1–20)");
        }
        if (self.screenshot.is_some() || self.perf.is_some()) && self.exit_after.is_none() {
            anyhow::bail!("--screenshot and --perf are written when the window closes: give --exit-after SECONDS");
        }
        Ok(())
    }
}

/// Figures written by `--perf`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PerfReport {
    /// Frames drawn.
    pub frames: u64,
    /// Mean interval between frames, ms.
    pub frame_interval_mean_ms: f64,
    /// 95th percentile of the interval, ms.
    pub frame_interval_p95_ms: f64,
    /// Mean time in the app's ui code (including the 3D submit), ms.
    pub ui_mean_ms: f64,
    /// 95th percentile of the ui time, ms.
    pub ui_p95_ms: f64,
    /// CPU time of the last 3D frame, ms.
    pub render3d_last_ms: f64,
    /// Window size in physical pixels.
    pub size_px: [u32; 2],
    /// Speed asked for.
    pub speed: f64,
    /// Real-time factor the simulation achieved over the last second.
    pub realtime_factor: f64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Times the simulation fell behind and dropped the deficit.
    pub overruns: u64,
    /// wgpu adapter.
    pub adapter: String,
}

struct NativeApp {
    app: CrownApp,
    opts: GuiOptions,
    screenshot_requested: bool,
    done: Arc<std::sync::atomic::AtomicBool>,
    shot_error: Arc<std::sync::Mutex<Option<String>>>,
    size_px: [u32; 2],
}

impl NativeApp {
    fn write_perf(&self) {
        let Some(path) = &self.opts.perf else { return };
        let s = self.app.snapshot();
        let (im, ip) = FramePerf::summary(&self.app.perf.intervals_ms);
        let (um, up) = FramePerf::summary(&self.app.perf.ui_ms);
        let r = PerfReport {
            frames: self.app.perf.frames,
            frame_interval_mean_ms: im,
            frame_interval_p95_ms: ip,
            ui_mean_ms: um,
            ui_p95_ms: up,
            render3d_last_ms: self.app.viewport.last_ms,
            size_px: self.size_px,
            speed: s.speed,
            realtime_factor: s.realtime_factor,
            sim_time_s: s.t_s,
            wall_s: s.clock_s,
            overruns: s.overruns,
            adapter: self
                .app
                .render_state
                .as_ref()
                .map(|rs| {
                    let i = rs.adapter.get_info();
                    format!("{} ({:?})", i.name, i.backend)
                })
                .unwrap_or_default(),
        };
        match serde_json::to_string_pretty(&r) {
            Ok(j) => {
                if let Err(e) = crate::data::output::write_bytes(path, (j + "\n").as_bytes(), true) {
                    eprintln!("error: {e}");
                }
            }
            Err(e) => eprintln!("error: perf report: {e}"),
        }
    }
}

impl eframe::App for NativeApp {
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let r = ui.ctx().content_rect();
        let ppp = ui.ctx().pixels_per_point();
        self.size_px = [(r.width() * ppp).round() as u32, (r.height() * ppp).round() as u32];
        self.app.ui(ui);
        let Some(after) = self.opts.exit_after else { return };
        if self.app.clock.now().as_secs_f64() < after {
            return;
        }
        let done = self.done.load(std::sync::atomic::Ordering::SeqCst);
        match (&self.opts.screenshot, self.screenshot_requested, done) {
            (Some(path), false, _) => {
                self.screenshot_requested = true;
                let (path, done, err) = (path.clone(), self.done.clone(), self.shot_error.clone());
                ui.ctx().request_screenshot(move |img| {
                    if let Err(e) = save_png(&path, &img)
                        && let Ok(mut g) = err.lock()
                    {
                        *g = Some(e);
                    }
                    done.store(true, std::sync::atomic::Ordering::SeqCst);
                });
                ui.ctx().request_repaint();
            }
            (Some(_), true, false) => ui.ctx().request_repaint(),
            _ => {
                if let Ok(g) = self.shot_error.lock()
                    && let Some(e) = g.as_ref()
                {
                    eprintln!("error: screenshot: {e}");
                }
                self.write_perf();
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }
}

/// Writes an egui screenshot as PNG.
pub fn save_png(path: &std::path::Path, img: &egui::ColorImage) -> Result<(), String> {
    let [w, h] = img.size;
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w as u32, h as u32);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        let bytes: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_srgba_unmultiplied()).collect();
        wr.write_image_data(&bytes).map_err(|e| e.to_string())?;
        wr.finish().map_err(|e| e.to_string())?;
    }
    // Checked when the window opened (`crowntwin gui --screenshot`, the output rule); written
    // atomically here.
    crate::data::output::write_bytes(path, &png_bytes, true).map_err(|e| e.to_string())
}

/// Opens the HMI in a native window on `scene` (blocks until the window closes).
pub fn run_native(scene: Scene, opts: GuiOptions) -> anyhow::Result<()> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([opts.size.0, opts.size.1])
            .with_min_inner_size([800.0, 500.0])
            .with_title("crowntwin — CMC 1:7 digital twin"),
        ..Default::default()
    };

    eframe::run_native(
        "crowntwin",
        native,
        Box::new(move |cc| {
            let mut cfg = AppConfig::new(cc.wgpu_render_state.clone());
            cfg.speed = opts.speed.clamp(0.1, 20.0);
            cfg.armed = opts.armed;
            cfg.bridge = opts.bridge.clone();
            let mut app = CrownApp::new(&scene, cfg)?;
            app.paint_background = false;
            if let Some(log) = &opts.open_log {
                app.set_tab(Tab::Replay);
                app.bench.path = log.display().to_string();
                app.bench.open();
            }
            cc.egui_ctx.set_visuals(egui::Visuals::dark());
            Ok(Box::new(NativeApp {
                app,
                opts,
                screenshot_requested: false,
                done: Arc::new(std::sync::atomic::AtomicBool::new(false)),
                shot_error: Arc::new(std::sync::Mutex::new(None)),
                size_px: [0, 0],
            }))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the window could not run: {e}"))
}
