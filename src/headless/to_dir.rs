//! Running a scene into an output folder: the rig log, MCAP and summary streamed as the rows
//! come, then the figures and the off-screen frames of the 3D view when asked for
//! ([`run_to_dir`]); and one still of the 3D view at a time ([`render_still`]). The result's
//! text view is its `Display`, its JSON view its `Serialize`. Both follow the output rule
//! ([`crate::data::output::Policy`]): the outputs are checked before the run, never one of the
//! scene's files, an existing non-empty folder or file only with `force`.

use super::outputs::{OutputError, RunWriter};
use crate::data::output::{OutputError as PolicyError, Policy};
#[cfg(feature = "render")]
use crate::render::playback::FramesError;
#[cfg(feature = "render")]
use crate::render::{OffscreenRenderer, OrbitCamera, RenderError};
use crate::runtime::{self, MAX_KEPT_DURATION_S, Recording, Rig, RunError, Summary};
use crate::scene::Scene;
use crate::sim::multibody::PlantKind;
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Most frames per second of simulated time a run renders.
pub const MAX_FPS: f64 = 1000.0;
/// Most frames one run renders (each one is a PNG file).
pub const MAX_FRAMES: f64 = 1e6;

/// Off-screen frames of the 3D view, one PNG per frame (`frame_00000.png`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct FramesRequest {
    /// Folder of the frames.
    pub dir: PathBuf,
    /// Frames per second of simulated time.
    pub fps: f64,
    /// Frame size, pixels (width, height).
    pub size: (u32, u32),
}

/// What a run into a folder writes besides its rig log, MCAP and summary.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRequest {
    /// Output folder.
    pub out: PathBuf,
    /// Also write the PNG figures (hookload loops and spectrum); the scene's `output.plots`
    /// asks for them too.
    pub plots: bool,
    /// Also render the 3D view into PNG frames.
    pub frames: Option<FramesRequest>,
    /// The plant stepped.
    pub plant: PlantKind,
    /// Write into an existing non-empty output folder (and frames folder), replacing files of
    /// the same names.
    pub force: bool,
}

impl RunRequest {
    /// A run of the reduced plant into `out`, without figures or frames.
    pub fn new(out: impl Into<PathBuf>) -> RunRequest {
        RunRequest {
            out: out.into(),
            plots: false,
            frames: None,
            plant: PlantKind::Reduced,
            force: false,
        }
    }
}

/// The run folder of the bare `crowntwin` command: `out/run` (under the working directory, as
/// `crowntwin run`'s default `--out`), or the first free `out/run.1`, `out/run.2`, ... (a
/// repeated run never writes over an earlier one). A folder is free when it is missing or empty.
pub fn default_run_folder() -> PathBuf {
    let base = Path::new("out/run");
    let free = |p: &Path| std::fs::read_dir(p).map_or(true, |mut d| d.next().is_none());
    if free(base) {
        return base.to_path_buf();
    }
    (1u32..10_000)
        .map(|k| PathBuf::from(format!("out/run.{k}")))
        .find(|p| free(p))
        .unwrap_or_else(|| base.to_path_buf())
}

/// Why a run into a folder stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunToDirError {
    /// The frame rate is out of range or gives too many frames.
    #[error(
        "--fps {fps} must be in (0, {MAX_FPS}] and give at most {MAX_FRAMES:e} frames over the scene's duration ({frames:e})"
    )]
    FrameCount {
        /// Frames per second asked for.
        fps: f64,
        /// Frames it gives over the scene.
        frames: f64,
    },
    /// Figures and frames keep every row in memory: the scene is too long for that.
    #[error(
        "scene.duration_s = {duration_s} s: --plots/--frames keep every row in memory and allow at most {max_s:e} s; run without them to stream the outputs"
    )]
    TooLongToKeep {
        /// The scene's duration, s.
        duration_s: f64,
        /// The longest run kept in memory, s.
        max_s: f64,
    },
    /// The rig could not be built or stopped.
    #[error(transparent)]
    Run(#[from] RunError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// An output folder is refused by the output rule (an input, not empty without `force`, or
    /// not writable).
    #[error(transparent)]
    Refused(#[from] PolicyError),
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Plots(crate::plots::PlotError),
    /// The off-screen renderer could not start or draw.
    #[cfg(feature = "render")]
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A frame could not be rendered or written.
    #[cfg(feature = "render")]
    #[error(transparent)]
    Frames(#[from] FramesError),
    /// Frames or stills were asked of a build without the 3D view.
    #[error("{NO_RENDER}")]
    NoRenderer,
}

/// What a build without the `render` feature says when asked for the 3D view.
pub const NO_RENDER: &str = "the 3D view is not available: crowntwin was built without the `render` feature";

/// What a run into a folder did: its figures and every file it wrote.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// The run's figures (`summary.json`).
    pub summary: Summary,
    /// The scene's duration, s.
    pub duration_s: f64,
    /// The platform's start-up ramp left out of the figures, s.
    pub ramp_s: f64,
    /// What was written, one entry per file or folder.
    pub written: Vec<String>,
}

/// Runs `scene` on `req.plant` into `req.out`: the rows stream into the outputs as they come;
/// figures and frames need them all, so only then are they kept too (bounded by
/// [`MAX_KEPT_DURATION_S`]). `progress` is called with the fraction done now and then.
pub fn run_to_dir(scene: &Scene, req: &RunRequest, mut progress: impl FnMut(f64)) -> Result<RunReport, RunToDirError> {
    let duration_s = scene.file.scene.duration_s;
    if let Some(f) = &req.frames {
        // Every frame is rendered and written: bound the count before the outputs are tried
        // and the run starts.
        let n = duration_s * f.fps;
        if !(f.fps > 0.0 && f.fps <= MAX_FPS && n <= MAX_FRAMES) {
            return Err(RunToDirError::FrameCount { fps: f.fps, frames: n });
        }
    }
    let policy = Policy::new(scene.input_files(), req.force);
    policy.folder(&req.out)?;
    if let Some(f) = &req.frames {
        policy.folder(&f.dir)?;
    }
    let plots = req.plots || scene.file.output.plots;
    let keep = plots || req.frames.is_some();
    let rig = Rig::new(scene, req.plant)?;
    let mut kept = keep.then(|| Recording::new(scene, &rig));
    if keep && duration_s > MAX_KEPT_DURATION_S {
        return Err(RunToDirError::TooLongToKeep {
            duration_s,
            max_s: MAX_KEPT_DURATION_S,
        });
    }
    let meta = runtime::record::metadata(scene, &rig);
    let mut writer = RunWriter::create(scene, &meta, &req.out)?;
    let end = runtime::run_rig_into(
        scene,
        rig,
        |row| {
            if let Some(k) = kept.as_mut() {
                k.push(row);
            }
            writer.row(row).map_err(Into::into)
        },
        &mut progress,
        None,
    )?;
    let mut written = writer.finish(scene, &end.summary)?;
    if let Some(rec) = &kept {
        if plots {
            let files = crate::plots::run_figures(&rec.log, &req.out, &scene.file.scene.name, scene.ramp_s)
                .map_err(RunToDirError::Plots)?;
            written.extend(files);
        }
        if let Some(f) = &req.frames {
            written.push(write_frames(rec, f)?);
        }
    }
    Ok(RunReport {
        summary: end.summary,
        duration_s,
        ramp_s: scene.ramp_s,
        written,
    })
}

/// Renders the kept run into `f.dir`, one PNG per frame; says what it wrote.
#[cfg(feature = "render")]
fn write_frames(rec: &Recording, f: &FramesRequest) -> Result<String, RunToDirError> {
    let mut renderer = OffscreenRenderer::new()?;
    let files = crate::render::playback::write_frames(
        &mut renderer,
        &rec.log,
        Some(&rec.truth),
        &OrbitCamera::default(),
        f.size,
        f.fps,
        &f.dir,
    )?;
    Ok(format!("{} frames in {}", files.len(), f.dir.display()))
}

#[cfg(not(feature = "render"))]
fn write_frames(_: &Recording, _: &FramesRequest) -> Result<String, RunToDirError> {
    Err(RunToDirError::NoRenderer)
}

impl fmt::Display for RunReport {
    /// The run's figures in words, its alarms and the files written, one per line.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.summary;
        if !s.hookload_mean_n.is_finite() {
            // The figures are taken after the platform's start-up ramp; a scene that ends before
            // it has none.
            writeln!(
                f,
                "{} ({} plant): no hookload figures: the scene's {} s end within the platform's {} s start-up ramp; {:.0} s simulated in {:.2} s ({:.0}x real time)",
                s.scene, s.plant, self.duration_s, self.ramp_s, s.sim_seconds, s.wall_seconds, s.realtime_factor
            )?;
        } else {
            writeln!(
                f,
                "{} ({} plant): hookload mean {:.0} N, RMS {:.1} N, min {:.0} N, max {:.0} N; {:.0} s simulated in {:.2} s ({:.0}x real time)",
                s.scene,
                s.plant,
                s.hookload_mean_n,
                s.hookload_rms_n,
                s.hookload_min_n,
                s.hookload_max_n,
                s.sim_seconds,
                s.wall_seconds,
                s.realtime_factor
            )?;
        }
        if let (Some(sp), Some(rms)) = (s.setpoint_n, s.hookload_rms_setpoint_n) {
            writeln!(
                f,
                "controller {}: RMS about the setpoint {sp:.0} N: {rms:.1} N; rack force {:.0} N RMS",
                s.controller, s.rack_force_rms_n
            )?;
        } else {
            writeln!(f, "controller {}", s.controller)?;
        }
        for a in &s.alarms {
            writeln!(f, "ALARM: {a}")?;
        }
        for w in &self.written {
            writeln!(f, "wrote {w}")?;
        }
        Ok(())
    }
}

/// Why a still of the 3D view was not made.
#[derive(Debug, thiserror::Error)]
pub enum StillError {
    /// The time is not a time of the scene.
    #[error("--time {t}: must be a time in seconds, ≥ 0")]
    BadTime {
        /// The time asked for, s.
        t: f64,
    },
    /// The time is after the scene's end.
    #[error("--time {t}: the scene lasts {duration_s} s")]
    AfterEnd {
        /// The time asked for, s.
        t: f64,
        /// The scene's duration, s.
        duration_s: f64,
    },
    /// The scene did not run to the time.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The off-screen renderer could not start or draw.
    #[cfg(feature = "render")]
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A still was asked of a build without the 3D view.
    #[error("{NO_RENDER}")]
    NoRenderer,
    /// The PNG file is refused by the output rule or cannot be written.
    #[error(transparent)]
    Output(#[from] PolicyError),
}

/// A still of the 3D view written to a PNG file.
#[derive(Debug, Clone, Serialize)]
pub struct Still {
    /// Scene name.
    pub scene: String,
    /// Simulated time shown, s.
    pub time_s: f64,
    /// The crown block's stroke shown, m.
    pub stroke_m: f64,
    /// The hookload shown, N.
    pub hook_n: f64,
    /// The PNG file.
    pub file: PathBuf,
    /// Image size, pixels (width, height).
    pub size: (u32, u32),
    /// The graphics adapter that drew it.
    pub adapter: String,
}

/// Runs `scene` up to `t` (plus one log interval, so a sample at `t` exists) and renders its 3D
/// view at `t` off-screen into the PNG file `out` (checked first: never a scene's file, an
/// existing file only with `force`).
pub fn render_still(scene: &Scene, t: f64, out: &Path, force: bool, (w, h): (u32, u32)) -> Result<Still, StillError> {
    let policy = Policy::new(scene.input_files(), force);
    policy.file(out)?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(StillError::BadTime { t });
    }
    let duration_s = scene.file.scene.duration_s;
    if t > duration_s {
        return Err(StillError::AfterEnd { t, duration_s });
    }
    if !cfg!(feature = "render") {
        return Err(StillError::NoRenderer);
    }
    let mut scene = scene.clone();
    scene.file.scene.duration_s = (t + 0.05).min(duration_s);
    let result = runtime::run_scene(&scene, |_| {})?;
    draw_still(&scene, &result, t, out, &policy, (w, h))
}

/// Draws the still at `t` of a run and writes it.
#[cfg(feature = "render")]
fn draw_still(
    scene: &Scene,
    result: &runtime::RunOutput,
    t: f64,
    out: &Path,
    policy: &Policy,
    (w, h): (u32, u32),
) -> Result<Still, StillError> {
    let view = crate::render::playback::view_at(&result.log, Some(&result.truth), t);
    let mut renderer = OffscreenRenderer::new()?;
    let png = renderer.render_png(&view, &OrbitCamera::default(), w, h)?;
    policy.write(out, &png)?;
    Ok(Still {
        scene: scene.file.scene.name.clone(),
        time_s: t,
        stroke_m: view.stroke_m,
        hook_n: view.hook_n,
        file: out.to_path_buf(),
        size: (w, h),
        adapter: renderer.adapter_info().name.clone(),
    })
}

#[cfg(not(feature = "render"))]
fn draw_still(
    _: &Scene,
    _: &runtime::RunOutput,
    _: f64,
    _: &Path,
    _: &Policy,
    _: (u32, u32),
) -> Result<Still, StillError> {
    Err(StillError::NoRenderer)
}

impl fmt::Display for Still {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: t = {} s, stroke {:.3} m, hookload {:.0} N; wrote {} ({}x{}, {})",
            self.scene,
            self.time_s,
            self.stroke_m,
            self.hook_n,
            self.file.display(),
            self.size.0,
            self.size.1,
            self.adapter
        )
    }
}
