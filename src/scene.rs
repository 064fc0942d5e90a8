//! Scenario files (`scenes/*.toml`): the rig (air pressure, drill string), the model file, the
//! wave, the duration, the control mode, sensors and outputs.
//!
//! ```toml
//! [scene]
//! name = "follow_wave3_6bar_steel"
//! duration_s = 300.0
//! model = "../models/thesis.toml"   # relative to this file, or "thesis" for the embedded one
//! [rig]
//! air_pressure_bar = 6.0
//! drill_string = "steel"            # steel | rubber | rigid
//! [wave]
//! kind = "wave3"                    # still | wave1 | wave2 | wave3 | sine | jonswap | log
//! [controller]                      # see crate::control::config; `[control]` also reads
//! mode = "follow"
//! ```

use crate::data::input::InputError;
use crate::data::output::OutputError;
use crate::sim::effects::EffectId;
use crate::sim::model::{Model, ModelError, ParamRef, Section};
use crate::sim::params::BoundError;
use crate::sim::sensors::SensorConfig;
use crate::sim::waves::{Irregular, Wave};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The thesis's model, embedded.
pub const THESIS_MODEL: &str = include_str!("../scenes/models/thesis.toml");
/// The default scene, embedded (what `crowntwin` runs without a scene).
pub const DEFAULT_SCENE: &str = include_str!("../scenes/default.toml");

/// Problems with a scene file, by source; each names the file and prints its cause (none is
/// returned as a `source`, so an error chain shows each once).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file cannot be read (not a regular file, too large, unreadable).
    #[error("{file}: {}", cause.detail())]
    Read {
        /// The scene file.
        file: String,
        /// Why.
        cause: InputError,
    },
    /// The TOML does not parse, or a key is unknown or of the wrong type (the parser's message,
    /// with line and column).
    #[error("{file}: {cause}")]
    Toml {
        /// The scene file.
        file: String,
        /// The parser's error.
        cause: toml::de::Error,
    },
    /// A key the section does not have (a typo, or a setting of another section).
    #[error("{file}: line {line}: unknown key '{key}' in {section} (allowed: {})", allowed.join(", "))]
    UnknownKey {
        /// The scene file.
        file: String,
        /// The key as written.
        key: String,
        /// The section it is in (`[controller.safety]`, or `the top level`).
        section: String,
        /// 1-based line of the key (of the section's header for `[wave]`, whose keys depend
        /// on its kind).
        line: usize,
        /// The keys the section has.
        allowed: Vec<String>,
    },
    /// A number is outside its range (the error names the key and the limit).
    #[error("{file}: {cause}")]
    Range {
        /// The scene file.
        file: String,
        /// The key, its value and the limit (printed, not returned as the source).
        cause: BoundError,
    },
    /// A model the scene names cannot be loaded.
    #[error("{file}: {}{cause}", key.map(|k| format!("{k}: ")).unwrap_or_default())]
    Model {
        /// The scene file.
        file: String,
        /// The key naming the model (`model`, `controller.design_model`); none for the
        /// embedded thesis model.
        key: Option<&'static str>,
        /// Why.
        cause: ModelError,
    },
    /// The drill-string preset cannot be applied to the model.
    #[error("{file}: {cause}")]
    Preset {
        /// The scene file.
        file: String,
        /// Why.
        cause: ModelError,
    },
    /// `[controller]` is wrong.
    #[error("{file}: {cause}")]
    Controller {
        /// The scene file.
        file: String,
        /// The controller's own check.
        cause: crate::control::ControlError,
    },
    /// `[wave]` cannot be built (its log).
    #[error("{file}: {cause}")]
    Wave {
        /// The scene file.
        file: String,
        /// Why (printed, not returned as the source).
        cause: WaveError,
    },
    /// The scene cannot be written: refused by the output rule, or the file system refused.
    #[error("{file}: {cause}")]
    Write {
        /// The file being written.
        file: String,
        /// Why.
        cause: OutputError,
    },
    /// The scene cannot be written as TOML.
    #[error("{file}: {cause}")]
    Serialize {
        /// The file being written.
        file: String,
        /// The serialiser's error.
        cause: toml::ser::Error,
    },
}

impl SceneError {
    /// The scene file (or the file being written) the error is about.
    pub fn file(&self) -> &str {
        match self {
            SceneError::Read { file, .. }
            | SceneError::Toml { file, .. }
            | SceneError::UnknownKey { file, .. }
            | SceneError::Range { file, .. }
            | SceneError::Model { file, .. }
            | SceneError::Preset { file, .. }
            | SceneError::Controller { file, .. }
            | SceneError::Wave { file, .. }
            | SceneError::Write { file, .. }
            | SceneError::Serialize { file, .. } => file,
        }
    }
}

/// `[scene]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneHeader {
    /// Name, used for output file titles.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Model file (relative to the scene file) or `thesis` for the embedded one.
    #[serde(default = "default_model")]
    pub model: String,
    /// Integration step, s.
    #[serde(default = "default_step")]
    pub step_s: f64,
}

fn default_model() -> String {
    "thesis".into()
}
fn default_step() -> f64 {
    crate::sim::plant::DEFAULT_STEP_S
}

/// Drill string presets (§7.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DrillString {
    /// Steel rod and wires, ≈ 1.3e6 N/m.
    Steel,
    /// Fibre-reinforced rubber hose, ≈ 8e4 N/m.
    Rubber,
    /// Keep the model's own string parameters.
    Model,
}

impl DrillString {
    /// (stiffness N/m, damping N·s/m) of the preset; damping argued for ζ ≈ 0.04 (steel) and
    /// ζ ≈ 0.1 (rubber, a lossier material) with ≈ 220 kg moving.
    pub fn params(self) -> Option<(f64, f64)> {
        match self {
            DrillString::Steel => Some((1.3e6, 200.0)),
            DrillString::Rubber => Some((8.0e4, 900.0)),
            DrillString::Model => None,
        }
    }

    /// `model` with the preset's string stiffness and damping (the one place a preset is
    /// applied); unchanged for [`DrillString::Model`] or a model without a compliant string.
    pub fn apply(self, model: &Model) -> Result<Model, ModelError> {
        let mut m = model.clone();
        if let Some((k, d)) = self.params()
            && m.has(EffectId::StringCompliance)
        {
            let sec = Section::Effect(EffectId::StringCompliance);
            m.set(ParamRef { section: sec, index: 0 }, k)?;
            m.set(ParamRef { section: sec, index: 1 }, d)?;
        }
        Ok(m)
    }
}

/// `[rig]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// Air pressure setting (gauge), bar.
    pub air_pressure_bar: f64,
    /// Drill string.
    #[serde(default = "default_string")]
    pub drill_string: DrillString,
    /// Stroke at the start, m.
    #[serde(default = "default_stroke")]
    pub stroke_m: f64,
}

fn default_string() -> DrillString {
    DrillString::Steel
}
fn default_stroke() -> f64 {
    0.5
}

/// `[wave]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum WaveSection {
    /// No motion.
    Still,
    /// Thesis wave 1.
    Wave1 {
        /// Start-up ramp, s.
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    /// Thesis wave 2.
    Wave2 {
        /// Start-up ramp, s.
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    /// Thesis wave 3.
    Wave3 {
        /// Start-up ramp, s.
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    /// A sine.
    Sine {
        /// Amplitude, m (model scale).
        amplitude_m: f64,
        /// Frequency, Hz.
        freq_hz: f64,
        /// Start-up ramp, s.
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    /// JONSWAP irregular sea, amplitudes scaled 1:7 as the thesis did.
    Jonswap {
        /// Significant heave at full scale, m (0.2–2 m is the thesis's range).
        hs_full_m: f64,
        /// Peak period, s (5–15 s).
        tp_s: f64,
        /// Peak enhancement.
        #[serde(default = "default_gamma")]
        gamma: f64,
        /// Seed of the phases.
        #[serde(default)]
        seed: u64,
        /// Number of components.
        #[serde(default = "default_components")]
        components: usize,
        /// Start-up ramp, s.
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    /// Heave taken from a rig log's `heave_cmd_m`.
    Log {
        /// Log file (relative to the scene file).
        path: String,
    },
}

fn default_ramp() -> f64 {
    10.0
}
fn default_gamma() -> f64 {
    3.3
}
fn default_components() -> usize {
    200
}

/// The `[controller]` section: see [`crate::control::ControllerSection`].
pub use crate::control::ControllerSection;
/// Control modes: see [`crate::control::Mode`].
pub use crate::control::Mode;

/// `[output]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Write run.csv.
    pub csv: bool,
    /// Write run.mcap.
    pub mcap: bool,
    /// Write the PNG figures.
    pub plots: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            csv: true,
            mcap: true,
            plots: false,
        }
    }
}

/// A scene file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// `[scene]`.
    pub scene: SceneHeader,
    /// `[rig]`.
    pub rig: RigSection,
    /// `[wave]`.
    pub wave: WaveSection,
    /// `[controller]` (the older spelling `[control]` is read the same way; follow when absent).
    #[serde(alias = "control", default)]
    pub controller: ControllerSection,
    /// `[sensors]`.
    #[serde(default)]
    pub sensors: SensorConfig,
    /// `[output]`.
    #[serde(default)]
    pub output: OutputSection,
}

/// A scene ready to run: the file plus its resolved model and wave.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The parsed file.
    pub file: SceneFile,
    /// Where it came from.
    pub source: String,
    /// The model, with the drill-string preset applied.
    pub model: Model,
    /// The heave input.
    pub wave: Wave,
    /// Start-up ramp, s (RMS figures are taken after it).
    pub ramp_s: f64,
    /// The model the controller was designed with (`controller.design_model`, or the plant's).
    pub design_model: Model,
    /// The plant model as its file has it, before the drill-string preset.
    pub base_model: Model,
    /// The folder relative paths resolve against (the scene file's).
    pub dir: Option<PathBuf>,
}

impl Scene {
    /// The same scene on another plant model: the drill-string preset is applied to it, and a
    /// design model that was the plant's (no `controller.design_model`) follows it.
    pub fn with_plant_model(&self, model: &Model, model_name: &str) -> Result<Scene, SceneError> {
        let m = self
            .file
            .rig
            .drill_string
            .apply(model)
            .map_err(|cause| SceneError::Preset {
                file: self.source.clone(),
                cause,
            })?;
        let mut out = self.clone();
        if self.file.controller.design_model.is_none() {
            out.design_model = m.clone();
        }
        out.model = m;
        out.base_model = model.clone();
        out.file.scene.model = model_name.to_string();
        Ok(out)
    }

    /// The same scene with another `[rig]` and `[wave]` (the operator's settings): the
    /// drill-string preset is applied to the model file's parameters, the wave built as
    /// [`Scene::parse`] builds it, and a design model that was the plant's follows it.
    pub fn with_rig(&self, rig: &RigSection, wave: &WaveSection) -> Result<Scene, SceneError> {
        let mut f = self.file.clone();
        f.rig = rig.clone();
        f.wave = wave.clone();
        let file = || self.source.clone();
        check_rig(&f).map_err(|cause| SceneError::Range { file: file(), cause })?;
        let model = rig
            .drill_string
            .apply(&self.base_model)
            .map_err(|cause| SceneError::Preset { file: file(), cause })?;
        let (w, ramp_s) =
            wave_of(&f.wave, self.dir.as_deref()).map_err(|cause| SceneError::Wave { file: file(), cause })?;
        let mut out = self.clone();
        if f.controller.design_model.is_none() {
            out.design_model = model.clone();
        }
        out.file = f;
        out.model = model;
        out.wave = w;
        out.ramp_s = ramp_s;
        Ok(out)
    }

    /// The same scene with another `[controller]` (the operator's tuning), validated as a
    /// scene file's; the design model stays the scene's.
    pub fn with_controller(&self, c: &ControllerSection) -> Result<Scene, SceneError> {
        c.validate().map_err(|cause| SceneError::Controller {
            file: self.source.clone(),
            cause,
        })?;
        let mut out = self.clone();
        out.file.controller = c.clone();
        Ok(out)
    }

    /// Writes the scene as a scene file at `path` that [`Scene::load`] reads back to the same
    /// scene: relative paths (model, design model, wave log) become absolute so the file runs
    /// from wherever it is saved, and a plant model that is no file (a fitted one) is written
    /// beside it (`<name>.model.toml`). Returns the files written. Under the output rule
    /// (`crate::data::output::Policy`): neither file may exist yet (the app has no `--force`;
    /// an existing name is refused, never replaced) and each is written atomically.
    pub fn save(&self, path: &Path) -> Result<Vec<PathBuf>, SceneError> {
        let err = |cause: OutputError| SceneError::Write {
            file: path.display().to_string(),
            cause,
        };
        let policy = crate::data::output::Policy::new(self.input_files(), false);
        policy.file(path).map_err(err)?;
        let absolute = |p: &str| -> Option<String> {
            let full = self.dir.as_deref().map_or_else(|| PathBuf::from(p), |d| d.join(p));
            std::fs::canonicalize(full).ok().map(|c| c.display().to_string())
        };
        let mut f = self.file.clone();
        let mut written = Vec::new();
        if f.scene.model != "thesis" {
            match absolute(&f.scene.model) {
                Some(a) => f.scene.model = a,
                None => {
                    let mp = path.with_extension("model.toml");
                    policy.write(&mp, self.base_model.to_toml().as_bytes()).map_err(err)?;
                    f.scene.model = mp
                        .file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
                    written.push(mp);
                }
            }
        }
        if let Some(d) = f.controller.design_model.as_mut()
            && d.as_str() != "thesis"
            && let Some(a) = absolute(d)
        {
            *d = a;
        }
        if let WaveSection::Log { path: lp } = &mut f.wave
            && let Some(a) = absolute(lp)
        {
            *lp = a;
        }
        let text = toml::to_string(&f).map_err(|cause| SceneError::Serialize {
            file: path.display().to_string(),
            cause,
        })?;
        policy.write(path, text.as_bytes()).map_err(err)?;
        written.push(path.to_path_buf());
        Ok(written)
    }

    /// The files this scene reads: the scene file itself (when it is one), its plant model,
    /// its design model and its wave log (what an output must never replace).
    pub fn input_files(&self) -> Vec<PathBuf> {
        let resolve = |p: &str| self.dir.as_deref().map_or_else(|| PathBuf::from(p), |d| d.join(p));
        let mut v = Vec::new();
        if self.dir.is_some() {
            v.push(PathBuf::from(&self.source));
        }
        if self.file.scene.model != "thesis" {
            v.push(resolve(&self.file.scene.model));
        }
        if let Some(d) = self.file.controller.design_model.as_deref()
            && d != "thesis"
        {
            v.push(resolve(d));
        }
        if let WaveSection::Log { path } = &self.file.wave {
            v.push(resolve(path));
        }
        v
    }

    /// Loads a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = crate::data::input::read_text(path).map_err(|cause| SceneError::Read {
            file: file.clone(),
            cause,
        })?;
        Scene::parse(&text, &file, path.parent())
    }

    /// The embedded default scene.
    pub fn default_scene() -> Result<Scene, SceneError> {
        Scene::parse(DEFAULT_SCENE, "<embedded default scene>", None)
    }

    /// Parses scene TOML; relative paths resolve against `dir`.
    pub fn parse(text: &str, file: &str, dir: Option<&Path>) -> Result<Scene, SceneError> {
        let f = || file.to_string();
        let model_err = |key: Option<&'static str>| move |cause| SceneError::Model { file: f(), key, cause };
        let sf: SceneFile = toml::from_str(text).map_err(|cause| match unknown_key(text, &cause) {
            Some((key, section, line, allowed)) => SceneError::UnknownKey {
                file: f(),
                key,
                section,
                line,
                allowed,
            },
            None => SceneError::Toml { file: f(), cause },
        })?;
        let resolve = |p: &str| -> PathBuf { dir.map_or_else(|| PathBuf::from(p), |d| d.join(p)) };
        let range = |cause| SceneError::Range { file: f(), cause };
        check_bounds(&sf).map_err(range)?;
        check_rig(&sf).map_err(range)?;
        let base_model = if sf.scene.model == "thesis" {
            Model::parse(THESIS_MODEL, "<embedded thesis model>").map_err(model_err(None))?
        } else {
            Model::load(&resolve(&sf.scene.model)).map_err(model_err(Some("model")))?
        };
        let model = sf
            .rig
            .drill_string
            .apply(&base_model)
            .map_err(|cause| SceneError::Preset { file: f(), cause })?;
        sf.controller
            .validate()
            .map_err(|cause| SceneError::Controller { file: f(), cause })?;
        let design_model = match sf.controller.design_model.as_deref() {
            None => model.clone(),
            Some("thesis") => Model::parse(THESIS_MODEL, "<embedded thesis model>").map_err(model_err(None))?,
            Some(p) => Model::load(&resolve(p)).map_err(model_err(Some("controller.design_model")))?,
        };
        let (wave, ramp_s) = wave_of(&sf.wave, dir).map_err(|cause| SceneError::Wave { file: f(), cause })?;
        Ok(Scene {
            file: sf,
            source: file.to_string(),
            model,
            wave,
            ramp_s,
            design_model,
            base_model,
            dir: dir.map(Path::to_path_buf),
        })
    }
}

/// An unknown key in the parser's error: the key, the section (from the table header above
/// it), its line and the keys allowed. None for any other parse error.
fn unknown_key(text: &str, e: &toml::de::Error) -> Option<(String, String, usize, Vec<String>)> {
    // serde's wording: "unknown field `k`, expected one of `a`, `b`" / "expected `a`" /
    // "there are no fields".
    let rest = e.message().strip_prefix("unknown field `")?;
    let (key, expected) = rest.split_once('`')?;
    let allowed = expected.split('`').skip(1).step_by(2).map(str::to_string).collect();
    let at = e.span()?.start.min(text.len());
    let line = text[..at].matches('\n').count() + 1;
    // The header at or above the error's line (for `[wave]` the error points at the header).
    let end = text[at..].find('\n').map_or(text.len(), |k| at + k);
    let section = text[..end]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.split(']').next().unwrap_or(l).trim_start_matches('[').trim())
        .map_or_else(|| "the top level".to_string(), |s| format!("[{s}]"));
    Some((key.to_string(), section, line, allowed))
}

/// Why `[wave]` cannot give a heave signal.
#[derive(Debug, thiserror::Error)]
pub enum WaveError {
    /// The wave's log cannot be read, or its heave channel has a gap or a missing value.
    #[error("wave log: {cause}")]
    Log {
        /// Why (printed, not returned as the source).
        cause: crate::data::LoadError,
    },
    /// The wave's log has no heave channel.
    #[error("wave log: {cause}")]
    NoHeave {
        /// The log's error naming the channel.
        cause: crate::data::csvlog::LogError,
    },
    /// A parameter of the sea state is out of its range.
    #[error(transparent)]
    Bound(#[from] BoundError),
}

/// The `[rig]` section's bounds.
fn check_rig(sf: &SceneFile) -> Result<(), BoundError> {
    if !(0.0..=25.0).contains(&sf.rig.air_pressure_bar) {
        return Err(BoundError::new(
            "rig.air_pressure_bar",
            sf.rig.air_pressure_bar,
            "[0, 25] bar (the transmitters' range)",
        ));
    }
    if !(0.0..=crate::sim::rig::STROKE_M).contains(&sf.rig.stroke_m) {
        return Err(BoundError::new(
            "rig.stroke_m",
            sf.rig.stroke_m,
            format!("the stroke [0, {}] m", crate::sim::rig::STROKE_M),
        ));
    }
    Ok(())
}

/// Longest scene [s]: a year of rig time, as long as the bridge records a live rig
/// (`bridge::config::MAX_DURATION_S`). `crowntwin run` streams its outputs, so memory does not
/// bound a run; its length is bounded by the disk (about 3.5 GB of CSV and MCAP a simulated day
/// at the log's 15 ms) and a run that keeps every row by `runtime::MAX_KEPT_DURATION_S`.
pub const MAX_DURATION_S: f64 = 3.2e7;
/// Smallest integration step [s].
pub const MIN_STEP_S: f64 = 1e-5;
/// Largest integration step [s].
pub const MAX_STEP_S: f64 = 0.01;

/// Bounds on every number of a scene that sizes a loop, an allocation or a filter, checked
/// before anything is built from them. The message names the field and the limit.
pub fn check_bounds(sf: &SceneFile) -> Result<(), BoundError> {
    let h = &sf.scene;
    if !(h.duration_s > 0.0 && h.duration_s <= MAX_DURATION_S) {
        return Err(BoundError::new(
            "scene.duration_s",
            h.duration_s,
            format!("(0, {MAX_DURATION_S:e}] s"),
        ));
    }
    if !(MIN_STEP_S..=MAX_STEP_S).contains(&h.step_s) {
        return Err(BoundError::new(
            "scene.step_s",
            h.step_s,
            format!("[{MIN_STEP_S:e}, {MAX_STEP_S}] s"),
        ));
    }
    let ramp = |r: f64| -> Result<(), BoundError> {
        if (0.0..=3600.0).contains(&r) {
            Ok(())
        } else {
            Err(BoundError::new("wave.ramp_s", r, "[0, 3600] s"))
        }
    };
    match &sf.wave {
        WaveSection::Still | WaveSection::Log { .. } => {}
        WaveSection::Wave1 { ramp_s } | WaveSection::Wave2 { ramp_s } | WaveSection::Wave3 { ramp_s } => ramp(*ramp_s)?,
        WaveSection::Sine {
            amplitude_m,
            freq_hz,
            ramp_s,
        } => {
            if !(amplitude_m.is_finite() && amplitude_m.abs() <= 1.0) {
                return Err(BoundError::new(
                    "wave.amplitude_m",
                    amplitude_m,
                    "[-1, 1] m (model scale)",
                ));
            }
            if !(0.0..=20.0).contains(freq_hz) {
                return Err(BoundError::new("wave.freq_hz", freq_hz, "[0, 20] Hz"));
            }
            ramp(*ramp_s)?;
        }
        WaveSection::Jonswap {
            hs_full_m,
            tp_s,
            gamma,
            components,
            ramp_s,
            ..
        } => {
            crate::sim::waves::check_jonswap(*hs_full_m, *tp_s, *gamma, *components)?;
            ramp(*ramp_s)?;
        }
    }
    let c = &sf.controller;
    crate::control::safety::check_params(&c.safety).map_err(|e| e.within("controller.safety"))?;
    let sc = &c.schedule;
    for (name, v, lo, hi) in [
        ("ident_window_s", sc.ident_window_s, 1e-3, 10.0),
        ("ident_bias_delay_s", sc.ident_bias_delay_s, 0.0, 60.0),
        ("probe_s", sc.probe_s, 0.0, MAX_DURATION_S),
    ] {
        if !(lo..=hi).contains(&v) {
            return Err(BoundError::new(name, v, format!("[{lo}, {hi}] s")).within("controller.schedule"));
        }
    }
    if !(1..=10_000).contains(&sc.ident_memory) {
        return Err(BoundError::new(
            "controller.schedule.ident_memory",
            sc.ident_memory,
            "1..=10000",
        ));
    }
    // The MRU's high-pass period (sim::sensors::Mru): 0 or NaN gives NaN heave channels.
    let mru = sf.sensors.mru_period_s;
    if !(1.0..=1e4).contains(&mru) {
        return Err(BoundError::new("sensors.mru_period_s", mru, "[1, 10000] s"));
    }
    Ok(())
}

/// The heave input of a `[wave]` section and its start-up ramp, s; a log's path resolves
/// against `dir`.
fn wave_of(wave: &WaveSection, dir: Option<&Path>) -> Result<(Wave, f64), WaveError> {
    Ok(match wave {
        WaveSection::Still => (Wave::Still, 0.0),
        WaveSection::Wave1 { ramp_s } => (Wave::Wave1, *ramp_s),
        WaveSection::Wave2 { ramp_s } => (Wave::Wave2, *ramp_s),
        WaveSection::Wave3 { ramp_s } => (Wave::Wave3, *ramp_s),
        WaveSection::Sine {
            amplitude_m,
            freq_hz,
            ramp_s,
        } => (
            Wave::Sine {
                amplitude_m: *amplitude_m,
                freq_hz: *freq_hz,
            },
            *ramp_s,
        ),
        WaveSection::Jonswap {
            hs_full_m,
            tp_s,
            gamma,
            seed,
            components,
            ramp_s,
        } => {
            crate::sim::waves::check_jonswap(*hs_full_m, *tp_s, *gamma, *components)?;
            (
                Wave::Irregular(Irregular::jonswap(*hs_full_m, *tp_s, *gamma, *components, *seed)),
                *ramp_s,
            )
        }
        WaveSection::Log { path } => {
            let p = dir.map_or_else(|| PathBuf::from(path), |d| d.join(path));
            let log = crate::data::load_log(&p).map_err(|cause| WaveError::Log { cause })?;
            let z = log
                .require(crate::data::channels::ix::HEAVE)
                .map_err(|cause| WaveError::NoHeave { cause })?
                .to_vec();
            crate::data::check_channels(&log, &[crate::data::channels::ix::HEAVE])
                .map_err(|cause| WaveError::Log { cause })?;
            (Wave::Log { t: log.t.clone(), z }, 10.0)
        }
    })
}

#[cfg(test)]
mod bound_tests {
    use super::*;

    fn scene(extra_header: &str, wave: &str) -> String {
        format!(
            "[scene]\nname = \"t\"\nduration_s = 10.0\n{extra_header}\n[rig]\nair_pressure_bar = 6.0\n[wave]\n{wave}\n"
        )
    }

    #[test]
    fn sizes_durations_and_non_finite_waves_are_refused_by_name() {
        let cases = [
            (scene("step_s = 1e-300", "kind = \"wave1\""), "scene.step_s"),
            (scene("", "kind = \"wave1\"\nramp_s = nan"), "wave.ramp_s"),
            (
                scene("", "kind = \"sine\"\namplitude_m = nan\nfreq_hz = 0.1"),
                "wave.amplitude_m",
            ),
            (
                scene(
                    "",
                    "kind = \"jonswap\"\nhs_full_m = 1.0\ntp_s = 8.0\ncomponents = 1000000000000",
                ),
                "wave.components",
            ),
            (
                scene("", "kind = \"jonswap\"\nhs_full_m = inf\ntp_s = 8.0"),
                "wave.hs_full_m",
            ),
        ];
        for (text, field) in cases {
            let e = Scene::parse(&text, "s.toml", None)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains(field), "{field}: {e}");
        }
        let big = scene("", "kind = \"wave1\"").replace("duration_s = 10.0", "duration_s = 1e12");
        let e = Scene::parse(&big, "s.toml", None)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("scene.duration_s"), "{e}");
        let window = scene("", "kind = \"wave1\"")
            + "[controller]\nmode = \"follow\"\n[controller.schedule]\nident_window_s = 1e300\n";
        let e = Scene::parse(&window, "s.toml", None)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("ident_window_s"), "{e}");
        assert!(Scene::parse(&scene("", "kind = \"wave1\""), "s.toml", None).is_ok());
    }

    #[test]
    fn an_unknown_key_names_itself_its_section_its_line_and_the_keys_allowed() {
        let text = scene("", "kind = \"wave1\"") + "[controller]\nmode = \"follow\"\n[controller.safety]\nhold = 1.0\n";
        let e = Scene::parse(&text, "s.toml", None).err().expect("refused");
        let SceneError::UnknownKey {
            key,
            section,
            line,
            allowed,
            ..
        } = &e
        else {
            panic!("{e:?}")
        };
        assert_eq!((key.as_str(), section.as_str()), ("hold", "[controller.safety]"));
        assert_eq!(*line, text.lines().position(|l| l.starts_with("hold")).unwrap() + 1);
        assert!(allowed.iter().any(|k| k == "hold_s"), "{allowed:?}");
        let m = e.to_string();
        assert!(
            m.contains("s.toml") && m.contains("'hold'") && m.contains("hold_s"),
            "{m}"
        );
        // A wave's keys depend on its kind: the section is still named.
        let e = Scene::parse(&scene("", "kind = \"wave1\"\nrampx = 3.0"), "s.toml", None)
            .err()
            .expect("refused");
        assert!(
            matches!(&e, SceneError::UnknownKey { key, section, allowed, .. }
                if key == "rampx" && section == "[wave]" && allowed == &["ramp_s".to_string()]),
            "{e:?}"
        );
        // Not a key: the parser's own message.
        let e = Scene::parse(&scene("", "kind = \"wave9\""), "s.toml", None)
            .err()
            .expect("refused");
        assert!(matches!(e, SceneError::Toml { .. }), "{e:?}");
    }
}
