//! Hidden-physics logs from crowntwin's own plant, for the proof and the calibration of the
//! discovery of physics outside the vocabulary.
//!
//! A discovery case (`tests/cases/discovery/*.toml`) is a truth model — the thesis model on a
//! drill string, plus `[[custom]]` terms whose form no template of `identify::propose` has —,
//! the logs it makes (wave, air pressure, length, sensor seed; passive or closed loop) and the
//! vocabulary effect, if any, that the start of the diagnosis also lacks. Its control is the
//! same logs (same seeds, same seas, same controller) made without the hidden terms: what a
//! complete model leaves on them is the floor a proposal is measured against. The calibration
//! set (`tests/cases/calibration.toml`) is logs whose model is complete.
//!
//! The files are read here only: the library never sees them. Logs go through the full sensor
//! chain (MRU, 14-bit inputs, noise, PLC Log sampling) as `common::make_log`'s do, and are made
//! once per test binary (the plant runs thousands of times faster than real time; the cache
//! keeps a log that several tests replay from being made twice).

#![allow(dead_code)]

use crowntwin::identify::replay::Experiment;
use crowntwin::scene::DrillString;
use crowntwin::sim::effects::EffectId;
use crowntwin::sim::model::Model;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Passive (the drive follows, `follow`) or closed loop (LuGre feed-forward and PI feedback on
/// the hookload, `ffb`, as the thesis's Table 7.2 scenes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// `follow`.
    Passive,
    /// `ffb`.
    Active,
}

impl Mode {
    fn parse(s: &str) -> Result<Mode, String> {
        match s {
            "follow" => Ok(Mode::Passive),
            "ffb" => Ok(Mode::Active),
            o => Err(format!("mode '{o}': expected 'follow' or 'ffb'")),
        }
    }
    /// The word of scene files.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Passive => "follow",
            Mode::Active => "ffb",
        }
    }
}

/// One log of a case: the sea, the air pressure, the length, the sensor seed and the mode.
#[derive(Debug, Clone)]
pub struct LogSpec {
    /// The `[wave]` table of the scene, as TOML lines.
    pub wave: String,
    /// A short name of the sea (`wave2`, `jonswap Hs 1.6 m Tp 11 s`).
    pub sea: String,
    /// Air pressure setting, bar gauge.
    pub bar: f64,
    /// Length, s.
    pub secs: f64,
    /// Seed of the sensors' noise.
    pub seed: u64,
    /// Passive or closed loop.
    pub mode: Mode,
}

/// A discovery case, as its file gives it.
#[derive(Debug, Clone)]
pub struct Case {
    /// The file's stem.
    pub name: String,
    /// force | flow | sensor (of the hidden term).
    pub kind: String,
    /// What is hidden, in words, at which level.
    pub hidden: String,
    /// The drill string.
    pub string: DrillString,
    /// A vocabulary effect the truth has and the start lacks.
    pub also_missing: Option<EffectId>,
    /// Whether the normal test run takes the case (short logs).
    pub ci: bool,
    /// Whether the vocabulary makes the hidden term on these logs (its fitted model reaches the
    /// control's floor): then nothing outside the vocabulary is missing and the diagnosis must
    /// add nothing.
    pub absorbed: bool,
    /// The logs.
    pub logs: Vec<LogSpec>,
    /// The hidden terms, `[[custom]]` tables of the model file.
    pub custom: String,
}

/// A set of complete-model logs diagnosed together.
#[derive(Debug, Clone)]
pub struct CalibrationSet {
    /// Its name.
    pub name: String,
    /// The drill string.
    pub string: DrillString,
    /// Whether the normal test run takes it.
    pub ci: bool,
    /// The logs.
    pub logs: Vec<LogSpec>,
}

fn string_of(s: &str) -> Result<DrillString, String> {
    match s {
        "steel" => Ok(DrillString::Steel),
        "rubber" => Ok(DrillString::Rubber),
        o => Err(format!("string '{o}': expected 'steel' or 'rubber'")),
    }
}

fn get_str<'a>(t: &'a toml::Table, key: &str) -> Result<&'a str, String> {
    t.get(key)
        .and_then(|v| v.as_str())
        .ok_or_else(|| format!("'{key}' missing or not a string"))
}

fn get_f64(t: &toml::Table, key: &str) -> Result<f64, String> {
    match t.get(key) {
        Some(toml::Value::Float(x)) => Ok(*x),
        Some(toml::Value::Integer(i)) => Ok(*i as f64),
        _ => Err(format!("'{key}' missing or not a number")),
    }
}

fn logs_of(t: &toml::Table) -> Result<Vec<LogSpec>, String> {
    let arr = t.get("log").and_then(|v| v.as_array()).ok_or("no [[log]] tables")?;
    arr.iter()
        .enumerate()
        .map(|(i, v)| {
            let l = v.as_table().ok_or(format!("log {}: not a table", i + 1))?;
            let ctx = |e: String| format!("log {}: {e}", i + 1);
            let wave = l
                .get("wave")
                .and_then(|w| w.as_table())
                .ok_or_else(|| ctx("'wave' missing or not a table".into()))?;
            let kind = get_str(wave, "kind").map_err(|e| ctx(format!("wave: {e}")))?;
            let sea = match kind {
                "jonswap" => format!(
                    "JONSWAP Hs {} m Tp {} s",
                    get_f64(wave, "hs_full_m").map_err(ctx)?,
                    get_f64(wave, "tp_s").map_err(ctx)?
                ),
                k => k.to_string(),
            };
            let secs = get_f64(l, "secs").map_err(ctx)?;
            if !(10.0..=3600.0).contains(&secs) {
                return Err(ctx(format!("secs {secs} outside 10–3600")));
            }
            Ok(LogSpec {
                wave: toml::to_string(wave).map_err(|e| ctx(e.to_string()))?,
                sea,
                bar: get_f64(l, "bar").map_err(ctx)?,
                secs,
                seed: get_f64(l, "seed").map_err(ctx)? as u64,
                mode: Mode::parse(l.get("mode").and_then(|m| m.as_str()).unwrap_or("follow")).map_err(ctx)?,
            })
        })
        .collect()
}

fn read_table(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse::<toml::Table>()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parse_case(path: &Path) -> Result<Case, String> {
    let t = read_table(path);
    let name = path.file_stem().unwrap().to_string_lossy().to_string();
    let c = t.get("case").and_then(|v| v.as_table()).ok_or("no [case] table")?;
    let kind = get_str(c, "kind")?.to_string();
    if !["force", "flow", "sensor"].contains(&kind.as_str()) {
        return Err(format!("kind '{kind}': expected force, flow or sensor"));
    }
    let also_missing = match c.get("also_missing").and_then(|v| v.as_str()) {
        None => None,
        Some(s) => Some(s.parse::<EffectId>().map_err(|e| format!("also_missing: {e}"))?),
    };
    let custom = t.get("custom").ok_or("no [[custom]] hidden term")?;
    let mut only = toml::Table::new();
    only.insert("custom".into(), custom.clone());
    Ok(Case {
        name,
        kind,
        hidden: get_str(c, "hidden")?.to_string(),
        string: string_of(get_str(c, "string")?)?,
        also_missing,
        ci: c.get("ci").and_then(|v| v.as_bool()).unwrap_or(false),
        absorbed: c.get("absorbed").and_then(|v| v.as_bool()).unwrap_or(false),
        logs: logs_of(&t)?,
        custom: toml::to_string(&only).map_err(|e| e.to_string())?,
    })
}

/// Every discovery case, by file name.
pub fn discovery_cases() -> Vec<Case> {
    let dir = root().join("tests/cases/discovery");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| parse_case(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .collect()
}

/// The calibration set: complete-model logs.
pub fn calibration_sets() -> Vec<CalibrationSet> {
    let path = root().join("tests/cases/calibration.toml");
    let t = read_table(&path);
    let sets = t
        .get("set")
        .and_then(|v| v.as_array())
        .unwrap_or_else(|| panic!("{}: no [[set]] tables", path.display()));
    sets.iter()
        .enumerate()
        .map(|(i, v)| {
            let parse = || -> Result<CalibrationSet, String> {
                let s = v.as_table().ok_or("not a table")?;
                Ok(CalibrationSet {
                    name: get_str(s, "name")?.to_string(),
                    string: string_of(get_str(s, "string")?)?,
                    ci: s.get("ci").and_then(|v| v.as_bool()).unwrap_or(false),
                    logs: logs_of(s)?,
                })
            };
            parse().unwrap_or_else(|e| panic!("{}: set {}: {e}", path.display(), i + 1))
        })
        .collect()
}

/// The thesis model on a drill string (its preset's stiffness and damping).
pub fn complete_model(string: DrillString) -> Model {
    let thesis = Model::load(&root().join("scenes/models/thesis.toml")).expect("thesis model loads");
    string.apply(&thesis).expect("drill-string preset applies")
}

impl Case {
    /// The complete model without the hidden terms: the control's truth.
    pub fn control(&self) -> Model {
        complete_model(self.string)
    }
    /// The truth: the control plus the hidden terms.
    pub fn truth(&self) -> Model {
        let text = format!("{}\n{}", self.control().to_toml(), self.custom);
        Model::parse(&text, &self.name).unwrap_or_else(|e| panic!("{}: the truth model: {e}", self.name))
    }
    /// The effects the diagnosis starts from: the complete model's, less `also_missing`.
    pub fn start(&self) -> Vec<EffectId> {
        self.control()
            .effect_ids()
            .into_iter()
            .filter(|e| Some(*e) != self.also_missing)
            .collect()
    }
    /// The case's logs (with the hidden terms) or the control's, prepared for replay.
    pub fn experiments(&self, hidden: bool) -> Vec<Arc<Experiment>> {
        let truth = if hidden { self.truth() } else { self.control() };
        let key = format!("{}:{}", self.name, if hidden { "case" } else { "control" });
        experiments(&key, &truth, &self.control(), &self.logs)
    }
}

impl CalibrationSet {
    /// The set's logs, prepared for replay.
    pub fn experiments(&self) -> Vec<Arc<Experiment>> {
        let m = complete_model(self.string);
        experiments(&format!("calibration:{}", self.name), &m, &m, &self.logs)
    }
}

/// The hookload setpoint of the closed-loop scenes at an air pressure (the May logs' metadata,
/// as `scenes/thesis/ffb_*`), N.
fn setpoint_n(bar: f64) -> f64 {
    // 1860 N at 6 bar, 2550 N at 7 bar: linear in the pressure (the lift is p·A).
    1860.0 + (bar - 6.0) * 690.0
}

/// A log made by the plant `truth` with the controller designed on `design`.
pub fn make_log(truth: &Model, design: &Model, string: f64, spec: &LogSpec) -> crowntwin::data::csvlog::Log {
    let control = match spec.mode {
        Mode::Passive => "[controller]\nmode = 'follow'\n".to_string(),
        Mode::Active => format!(
            "[controller]\nmode = 'ffb'\nsetpoint_N = {}\nP = {}\nTi_s = 0.1\nfilter = 'chebyshev'\nfeed_forward = 'lugre'\nvelocity_source = 'mru'\n\
             [controller.lugre]\nsigma0 = 1.5e6\nsigma1 = 2.0e3\nsigma2 = 1500.0\nfc = 265.0\nfs = 295.0\nvs = 0.002\n\
             [controller.chebyshev]\npoles = 2\nripple_percent = 1.0\ncutoff_hz = 5.0\n",
            setpoint_n(spec.bar),
            // The thesis's gains: 0.4 on steel, 0.05 on the softer rubber hose (§7.2).
            if string < 5e5 { 0.05 } else { 0.4 }
        ),
    };
    let text = format!(
        "[scene]\nname = 'synthetic'\nduration_s = {}\n[rig]\nair_pressure_bar = {}\ndrill_string = 'model'\n[wave]\n{}\n{control}[sensors]\nseed = {}\n",
        spec.secs, spec.bar, spec.wave, spec.seed
    );
    let mut scene = crowntwin::scene::Scene::parse(&text, "synthetic", Some(&root().join("scenes")))
        .unwrap_or_else(|e| panic!("{e}"));
    scene.model = truth.clone();
    scene.base_model = truth.clone();
    scene.design_model = design.clone();
    crowntwin::headless::try_run(&scene, |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .log
}

type Cache = Mutex<HashMap<String, Arc<OnceLock<Vec<Arc<Experiment>>>>>>;

/// The experiments of `specs` made by `truth`, made once per key in this process.
pub fn experiments(key: &str, truth: &Model, design: &Model, specs: &[LogSpec]) -> Vec<Arc<Experiment>> {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let slot = CACHE
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .entry(key.to_string())
        .or_default()
        .clone();
    slot.get_or_init(|| {
        let k = truth
            .effects
            .get(&EffectId::StringCompliance)
            .map_or(f64::INFINITY, |p| p[0]);
        specs
            .iter()
            .map(|s| {
                let mut log = make_log(truth, design, k, s);
                log.source = format!("{key}:{}_{}bar_{}s_seed{}", s.sea, s.bar, s.secs, s.seed);
                Arc::new(Experiment::from_log(&log).unwrap_or_else(|e| panic!("{key}: {e}")))
            })
            .collect()
    })
    .clone()
}

/// The experiments as the diagnosis takes them.
pub fn owned(exps: &[Arc<Experiment>]) -> Vec<Experiment> {
    exps.iter().map(|e| (**e).clone()).collect()
}

/// Where a case's figures and the command that reproduces them come from.
pub fn describe_logs(logs: &[LogSpec]) -> String {
    logs.iter()
        .map(|l| format!("{} {} bar {} s {}", l.sea, l.bar, l.secs, l.mode.as_str()))
        .collect::<Vec<_>>()
        .join(" + ")
}
