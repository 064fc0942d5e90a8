//! Sweep specifications (`scenes/sweeps/*.toml`) and their expansion into cells.
//!
//! ```toml
//! [sweep]
//! name = "sea_states"
//! base = "../thesis/ffb_wave2_6bar_steel.toml"  # the base scene, relative to this file
//! duration_s = 40.0                             # optional: every cell's scene.duration_s
//!
//! [sea]                                         # optional: the sea-state axis
//! thesis = ["wave2"]                            # thesis waves 1–3 (§7.1)
//! [sea.jonswap]                                 # a JONSWAP grid (Hs × Tp × γ × seed)
//! hs_full_m = [0.5, 1.0, 1.5]                   # a list, or { from = 0.5, to = 2.0, n = 4 }
//! tp_s = { from = 6.0, to = 12.0, step = 2.0 }
//! gamma = [3.3]
//! seeds = [1, 2]
//!
//! [[controller]]                                # optional: the controller axis; each entry is
//! name = "passive"                              # merged over the base scene's [controller]
//! mode = "follow"
//! [[controller]]
//! name = "ffb"
//! mode = "ffb"
//!
//! [[axis]]                                      # any scene field, by its dotted TOML path
//! key = "rig.air_pressure_bar"
//! values = [6.0, 7.0]
//! [[axis]]
//! key = "scene.model"                           # plant model files, relative to this file
//! values = ["thesis", "../models/april_fitted.toml"]
//!
//! [report]
//! limit_N = 150.0                               # operability limit on the figure below
//! metric = "hookload_rms_table_N"               # the default: about the setpoint when active
//! ```
//!
//! Cells are the Cartesian product controller × sea state × axes (in that order, each axis in
//! the order written), so a spec expands to the same cells on every machine.

use super::SweepError;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// `[sweep]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepHeader {
    /// Name of the sweep (cell scene names and report titles).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The base scene file, relative to the spec.
    pub base: String,
    /// Simulated time of every cell, s (the base scene's when absent).
    #[serde(default)]
    pub duration_s: Option<f64>,
}

/// A list of values or a grid: `[a, b, c]`, `{ from, to, n }` (n points, ends included) or
/// `{ from, to, step }` (from, from + step, … up to `to`).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum Values {
    /// Values as written.
    List(Vec<Value>),
    /// A numeric grid.
    Grid(Grid),
}

/// A numeric grid of [`Values`].
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// First value.
    pub from: f64,
    /// Last value (included when the grid reaches it).
    pub to: f64,
    /// Number of points, ends included.
    #[serde(default)]
    pub n: Option<usize>,
    /// Spacing.
    #[serde(default)]
    pub step: Option<f64>,
}

/// Most values one axis may expand to (a typo such as `step = 1e-9` should not fill a disk).
pub const MAX_AXIS_VALUES: usize = 100_000;
/// Most cells a sweep may have: the product of its axes (controllers × sea states × every
/// `[[axis]]`), checked before a cell is built or a file written. Ten thousand 300 s runs are
/// about a day on this project's 2-core machines; a larger study is several sweeps.
pub const MAX_CELLS: usize = 10_000;

impl Values {
    /// The values, grids expanded.
    pub fn expand(&self, what: &str) -> Result<Vec<Value>, SweepError> {
        let bad = |message: String| SweepError::Spec {
            what: what.to_string(),
            message,
        };
        match self {
            Values::List(v) if v.is_empty() => Err(bad("an empty list of values".into())),
            Values::List(v) => Ok(v.clone()),
            Values::Grid(g) => {
                if !(g.from.is_finite() && g.to.is_finite()) {
                    return Err(bad("grid ends must be finite".into()));
                }
                let xs: Vec<f64> = match (g.n, g.step) {
                    (Some(1), None) => vec![g.from],
                    (Some(n), None) if (2..=MAX_AXIS_VALUES).contains(&n) => (0..n)
                        .map(|i| g.from + (g.to - g.from) * i as f64 / (n - 1) as f64)
                        .collect(),
                    (None, Some(s)) if s > 0.0 && s.is_finite() && g.to >= g.from => {
                        let count = ((g.to - g.from) / s + 1e-9).floor() as usize + 1;
                        if count > MAX_AXIS_VALUES {
                            return Err(bad(format!("the grid has {count} points (at most {MAX_AXIS_VALUES})")));
                        }
                        (0..count).map(|i| g.from + s * i as f64).collect()
                    }
                    _ => {
                        return Err(bad(
                            "a grid needs `n` (1 to 100000 points) or a positive `step` with to >= from, not both"
                                .into(),
                        ));
                    }
                };
                // Round to 12 significant digits so 0.1 steps give 0.3, not 0.30000000000000004
                // (the value is written into the cell's scene and its label).
                Ok(xs
                    .into_iter()
                    .map(|x| Value::Float(format!("{x:.12e}").parse().unwrap_or(x)))
                    .collect())
            }
        }
    }
}

/// `[sea.jonswap]`: a JONSWAP grid (docs/rig.md §2 / `sim::waves`: Hs at full scale, scaled 1:7).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JonswapAxis {
    /// Significant heave at full scale, m.
    pub hs_full_m: Values,
    /// Peak period, s.
    pub tp_s: Values,
    /// Peak enhancement γ (3.3 when absent).
    #[serde(default)]
    pub gamma: Option<Values>,
    /// Seeds of the phases (seed 0 when absent).
    #[serde(default)]
    pub seeds: Option<Values>,
    /// Start-up ramp, s.
    #[serde(default)]
    pub ramp_s: Option<f64>,
    /// Number of components.
    #[serde(default)]
    pub components: Option<usize>,
}

/// `[sea]`: the sea-state axis.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeaAxis {
    /// Thesis waves: `wave1`, `wave2`, `wave3` (or `still`).
    #[serde(default)]
    pub thesis: Vec<String>,
    /// A JONSWAP grid.
    #[serde(default)]
    pub jonswap: Option<JonswapAxis>,
}

/// `[[axis]]`: one scene field swept.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Dotted TOML path in the scene file (`rig.air_pressure_bar`, `controller.P`,
    /// `controller.lugre.sigma2`, `scene.model`, ...).
    pub key: String,
    /// The values.
    #[serde(flatten)]
    pub values: AxisValues,
}

/// An axis's values: `values = [...]` or `grid = { ... }`.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AxisValues {
    /// A list.
    Values(Vec<Value>),
    /// A numeric grid.
    Grid(Grid),
}

/// `[report]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportSection {
    /// Operability limit on `metric`, N.
    #[serde(rename = "limit_N")]
    pub limit_n: f64,
    /// Which column the limit applies to (see [`super::table::METRICS`]).
    #[serde(default = "default_metric")]
    pub metric: String,
}

fn default_metric() -> String {
    "hookload_rms_table_N".into()
}

/// A sweep spec file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// `[sweep]`.
    pub sweep: SweepHeader,
    /// `[sea]`.
    #[serde(default)]
    pub sea: Option<SeaAxis>,
    /// `[[controller]]`: each a `name` and keys merged over the base's `[controller]`.
    #[serde(default)]
    pub controller: Vec<Table>,
    /// `[[axis]]`.
    #[serde(default)]
    pub axis: Vec<Axis>,
    /// `[report]`.
    #[serde(default)]
    pub report: Option<ReportSection>,
}

/// A sea state: its axis columns and its `[wave]` table.
type SeaState = (Vec<(String, Value)>, Table);

/// A parsed spec with its base scene, ready to expand.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The file.
    pub file: SpecFile,
    /// The spec's folder (relative paths in the spec resolve against it).
    pub dir: PathBuf,
    /// The base scene as a TOML table, its relative paths made absolute.
    pub base: Table,
}

/// One cell before it is written out: its axis labels and its complete scene table.
#[derive(Debug, Clone)]
pub struct CellScene {
    /// (axis name, value) in column order.
    pub axes: Vec<(String, Value)>,
    /// The scene file of the cell (paths absolute).
    pub scene: Table,
}

/// Scene fields that hold file paths, relative to the file they are written in.
pub const PATH_KEYS: [&str; 3] = ["scene.model", "controller.design_model", "wave.path"];

/// Makes a path field absolute against `dir` (`thesis` stays the embedded model).
fn absolute(v: &Value, dir: &Path) -> Value {
    match v.as_str() {
        Some(s) if s != "thesis" && Path::new(s).is_relative() => Value::String(dir.join(s).display().to_string()),
        _ => v.clone(),
    }
}

fn get_path<'a>(t: &'a Table, key: &str) -> Option<&'a Value> {
    let mut parts = key.split('.');
    let mut cur = t.get(parts.next()?)?;
    for p in parts {
        cur = cur.as_table()?.get(p)?;
    }
    Some(cur)
}

/// A dotted key a sweep cannot set in its scene.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyPathError {
    /// An empty part (`a..b`, `.a`).
    #[error("`{key}` is not a dotted key")]
    NotDotted {
        /// The key.
        key: String,
    },
    /// A part that names a value, not a table.
    #[error("`{key}`: `{part}` is not a table in the scene")]
    NotATable {
        /// The key.
        key: String,
        /// The part.
        part: String,
    },
}

/// Sets a dotted key, creating tables on the way.
fn set_path(t: &mut Table, key: &str, v: Value) -> Result<(), KeyPathError> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(KeyPathError::NotDotted { key: key.to_string() });
    }
    let mut cur = t;
    for p in &parts[..parts.len() - 1] {
        let e = cur.entry(p.to_string()).or_insert_with(|| Value::Table(Table::new()));
        cur = e.as_table_mut().ok_or_else(|| KeyPathError::NotATable {
            key: key.to_string(),
            part: p.to_string(),
        })?;
    }
    cur.insert(parts[parts.len() - 1].to_string(), v);
    Ok(())
}

/// Deep merge: tables merge key by key, anything else replaces.
fn merge(into: &mut Table, from: &Table) {
    for (k, v) in from {
        match (into.get_mut(k), v) {
            (Some(Value::Table(a)), Value::Table(b)) => merge(a, b),
            _ => {
                into.insert(k.clone(), v.clone());
            }
        }
    }
}

/// A short label of a value for tables and file names.
pub fn label(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Float(x) => format!("{x}"),
        Value::Integer(i) => format!("{i}"),
        Value::Boolean(b) => format!("{b}"),
        other => other.to_string(),
    }
}

impl Spec {
    /// Loads a spec and its base scene.
    pub fn load(path: &Path) -> Result<Spec, SweepError> {
        let text = crate::data::input::read_text(path)?;
        let dir = path.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        Spec::parse(&text, &path.display().to_string(), &dir)
    }

    /// Parses spec TOML; relative paths resolve against `dir`.
    pub fn parse(text: &str, what: &str, dir: &Path) -> Result<Spec, SweepError> {
        let bad = |message: String| SweepError::Spec {
            what: what.to_string(),
            message,
        };
        let file: SpecFile = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        if file.sweep.name.is_empty()
            || !file
                .sweep
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
        {
            return Err(bad(format!(
                "sweep.name = {:?}: use letters, digits, '_' and '-' (it names files)",
                file.sweep.name
            )));
        }
        if let Some(d) = file.sweep.duration_s
            && !(d > 0.0 && d.is_finite())
        {
            return Err(bad(format!(
                "sweep.duration_s = {d} must be a positive number of seconds"
            )));
        }
        if let Some(r) = &file.report
            && !(r.limit_n > 0.0 && r.limit_n.is_finite())
        {
            return Err(bad(format!("report.limit_N = {} must be a positive force", r.limit_n)));
        }
        let base_path = dir.join(&file.sweep.base);
        let base_text = crate::data::input::read_text(&base_path)?;
        let mut base: Table = toml::from_str(&base_text).map_err(|e| SweepError::Spec {
            what: base_path.display().to_string(),
            message: e.to_string(),
        })?;
        // `[control]` is the older spelling of `[controller]`.
        if let Some(c) = base.remove("control")
            && !base.contains_key("controller")
        {
            base.insert("controller".into(), c);
        }
        let base_dir = base_path.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        for key in PATH_KEYS {
            if let Some(v) = get_path(&base, key).map(|v| absolute(v, &base_dir)) {
                set_path(&mut base, key, v).map_err(|e| bad(e.to_string()))?;
            }
        }
        let mut names = std::collections::BTreeSet::new();
        for c in &file.controller {
            match c.get("name").and_then(Value::as_str) {
                Some(n) if names.insert(n.to_string()) => {}
                Some(n) => return Err(bad(format!("two controllers are named {n:?}"))),
                None => return Err(bad("every [[controller]] needs a `name`".into())),
            }
        }
        for a in &file.axis {
            if a.key.starts_with("wave.") && file.sea.is_some() {
                return Err(bad(format!("axis `{}` and [sea] both set the wave", a.key)));
            }
        }
        let spec = Spec {
            file,
            dir: dir.to_path_buf(),
            base,
        };
        // The cell count is bounded before anything is expanded or written.
        spec.cell_count().map_err(|e| match e {
            SweepError::Spec { message, .. } => bad(message),
            e => e,
        })?;
        Ok(spec)
    }

    /// The sea states: (label, `[wave]` table, JONSWAP Hs/Tp/γ/seed when it is one).
    fn sea_states(&self) -> Result<Vec<SeaState>, SweepError> {
        let Some(sea) = &self.file.sea else {
            return Ok(vec![(Vec::new(), Table::new())]);
        };
        let mut out = Vec::new();
        let cols = |kind: &str, hs: Value, tp: Value, g: Value, seed: Value| {
            vec![
                ("sea".to_string(), Value::String(kind.to_string())),
                ("hs_full_m".to_string(), hs),
                ("tp_s".to_string(), tp),
                ("gamma".to_string(), g),
                ("seed".to_string(), seed),
            ]
        };
        let nan = || Value::Float(f64::NAN);
        for w in &sea.thesis {
            if !["still", "wave1", "wave2", "wave3"].contains(&w.as_str()) {
                return Err(SweepError::Spec {
                    what: "sea.thesis".into(),
                    message: format!("{w:?} is not a thesis wave (wave1, wave2, wave3, still)"),
                });
            }
            let mut t = Table::new();
            t.insert("kind".into(), Value::String(w.clone()));
            out.push((cols(w, nan(), nan(), nan(), nan()), t));
        }
        if let Some(j) = &sea.jonswap {
            let hs = j.hs_full_m.expand("sea.jonswap.hs_full_m")?;
            let tp = j.tp_s.expand("sea.jonswap.tp_s")?;
            let gs = match &j.gamma {
                Some(g) => g.expand("sea.jonswap.gamma")?,
                None => vec![Value::Float(3.3)],
            };
            let seeds = match &j.seeds {
                Some(s) => s.expand("sea.jonswap.seeds")?,
                None => vec![Value::Integer(0)],
            };
            let num = |v: &Value, what: &str| -> Result<Value, SweepError> {
                match v {
                    Value::Float(_) => Ok(v.clone()),
                    Value::Integer(i) => Ok(Value::Float(*i as f64)),
                    _ => Err(SweepError::Spec {
                        what: what.into(),
                        message: format!("{v} is not a number"),
                    }),
                }
            };
            for h in &hs {
                for p in &tp {
                    for g in &gs {
                        for s in &seeds {
                            let seed = match s {
                                Value::Integer(i) if *i >= 0 => Value::Integer(*i),
                                Value::Float(x) if *x >= 0.0 && x.fract() == 0.0 => Value::Integer(*x as i64),
                                other => {
                                    return Err(SweepError::Spec {
                                        what: "sea.jonswap.seeds".into(),
                                        message: format!("{other} is not a non-negative integer"),
                                    });
                                }
                            };
                            let (h, p, g) = (
                                num(h, "sea.jonswap.hs_full_m")?,
                                num(p, "sea.jonswap.tp_s")?,
                                num(g, "sea.jonswap.gamma")?,
                            );
                            let mut t = Table::new();
                            t.insert("kind".into(), Value::String("jonswap".into()));
                            t.insert("hs_full_m".into(), h.clone());
                            t.insert("tp_s".into(), p.clone());
                            t.insert("gamma".into(), g.clone());
                            t.insert("seed".into(), seed.clone());
                            if let Some(r) = j.ramp_s {
                                t.insert("ramp_s".into(), Value::Float(r));
                            }
                            if let Some(c) = j.components {
                                t.insert("components".into(), Value::Integer(c as i64));
                            }
                            out.push((cols("jonswap", h, p, g, seed), t));
                        }
                    }
                }
            }
        }
        if out.is_empty() {
            return Err(SweepError::Spec {
                what: "[sea]".into(),
                message: "no sea state: give `thesis = [...]` or `[sea.jonswap]`".into(),
            });
        }
        Ok(out)
    }

    /// The number of cells, the product of the axes' lengths, or an error naming each axis's
    /// length when it is above [`MAX_CELLS`] (computed without building a cell).
    pub fn cell_count(&self) -> Result<usize, SweepError> {
        let mut factors: Vec<(String, usize)> = Vec::new();
        if !self.file.controller.is_empty() {
            factors.push(("controller".into(), self.file.controller.len()));
        }
        if let Some(sea) = &self.file.sea {
            let mut n = sea.thesis.len();
            if let Some(j) = &sea.jonswap {
                let len = |v: Option<&Values>, what: &str| v.map_or(Ok(1), |v| v.expand(what).map(|x| x.len()));
                let k = [
                    len(Some(&j.hs_full_m), "sea.jonswap.hs_full_m")?,
                    len(Some(&j.tp_s), "sea.jonswap.tp_s")?,
                    len(j.gamma.as_ref(), "sea.jonswap.gamma")?,
                    len(j.seeds.as_ref(), "sea.jonswap.seeds")?,
                ]
                .iter()
                .fold(1usize, |a, &b| a.saturating_mul(b));
                n = n.saturating_add(k);
            }
            factors.push(("sea states".into(), n));
        }
        for a in &self.file.axis {
            let values = match &a.values {
                AxisValues::Values(v) => Values::List(v.clone()),
                AxisValues::Grid(g) => Values::Grid(*g),
            };
            factors.push((
                format!("axis {}", a.key),
                values.expand(&format!("axis {}", a.key))?.len(),
            ));
        }
        let total = factors.iter().fold(1usize, |a, (_, n)| a.saturating_mul(*n));
        if total > MAX_CELLS {
            let parts: Vec<String> = factors.iter().map(|(k, n)| format!("{k}: {n}")).collect();
            return Err(SweepError::Spec {
                what: "sweep".into(),
                message: format!(
                    "{} cells ({}), more than the {MAX_CELLS} a sweep may have; split it or use fewer values",
                    if total == usize::MAX {
                        ">1.8e19".to_string()
                    } else {
                        total.to_string()
                    },
                    parts.join(" × ")
                ),
            });
        }
        Ok(total)
    }

    /// Every cell, in order (at most [`MAX_CELLS`], checked first).
    pub fn cells(&self) -> Result<Vec<CellScene>, SweepError> {
        self.cell_count()?;
        let mut base = self.base.clone();
        if let Some(d) = self.file.sweep.duration_s {
            set_path(&mut base, "scene.duration_s", Value::Float(d)).map_err(|m| SweepError::Spec {
                what: "sweep.duration_s".into(),
                message: m.to_string(),
            })?;
        }
        // Start from one cell: the base; each axis multiplies the list.
        let mut cells = vec![CellScene {
            axes: Vec::new(),
            scene: base,
        }];
        if !self.file.controller.is_empty() {
            let mut next = Vec::new();
            for c in &cells {
                for ctl in &self.file.controller {
                    let mut ctl = ctl.clone();
                    let name = ctl.remove("name").unwrap_or_else(|| Value::String(String::new()));
                    if let Some(v) = ctl.get("design_model").map(|v| absolute(v, &self.dir)) {
                        ctl.insert("design_model".into(), v);
                    }
                    let mut cell = c.clone();
                    let sec = cell
                        .scene
                        .entry("controller".to_string())
                        .or_insert_with(|| Value::Table(Table::new()));
                    match sec.as_table_mut() {
                        Some(t) => merge(t, &ctl),
                        None => {
                            return Err(SweepError::Spec {
                                what: "base scene".into(),
                                message: "[controller] is not a table".into(),
                            });
                        }
                    }
                    cell.axes.push(("controller".into(), name));
                    next.push(cell);
                }
            }
            cells = next;
        }
        let seas = self.sea_states()?;
        if self.file.sea.is_some() {
            let mut next = Vec::with_capacity(cells.len() * seas.len());
            for c in &cells {
                for (cols, wave) in &seas {
                    let mut cell = c.clone();
                    cell.scene.insert("wave".into(), Value::Table(wave.clone()));
                    cell.axes.extend(cols.iter().cloned());
                    next.push(cell);
                }
            }
            cells = next;
        }
        for a in &self.file.axis {
            let values = match &a.values {
                AxisValues::Values(v) => Values::List(v.clone()),
                AxisValues::Grid(g) => Values::Grid(*g),
            }
            .expand(&format!("axis {}", a.key))?;
            let is_path = PATH_KEYS.contains(&a.key.as_str());
            let mut next = Vec::with_capacity(cells.len() * values.len());
            for c in &cells {
                for v in &values {
                    let mut cell = c.clone();
                    let written = if is_path { absolute(v, &self.dir) } else { v.clone() };
                    set_path(&mut cell.scene, &a.key, written).map_err(|m| SweepError::Spec {
                        what: format!("axis {}", a.key),
                        message: m.to_string(),
                    })?;
                    cell.axes.push((a.key.clone(), v.clone()));
                    next.push(cell);
                }
            }
            cells = next;
        }
        Ok(cells)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_expand_with_both_ends() {
        let g = Values::Grid(Grid {
            from: 0.5,
            to: 2.0,
            n: Some(4),
            step: None,
        });
        let v: Vec<f64> = g.expand("t").unwrap().iter().map(|v| v.as_float().unwrap()).collect();
        assert_eq!(v, vec![0.5, 1.0, 1.5, 2.0]);
        let s = Values::Grid(Grid {
            from: 0.1,
            to: 0.3,
            n: None,
            step: Some(0.1),
        });
        let v: Vec<f64> = s.expand("t").unwrap().iter().map(|v| v.as_float().unwrap()).collect();
        assert_eq!(v, vec![0.1, 0.2, 0.3]);
        let bad = Values::Grid(Grid {
            from: 0.0,
            to: 1.0,
            n: None,
            step: Some(1e-12),
        });
        assert!(bad.expand("t").is_err());
    }

    #[test]
    fn merge_keeps_untouched_keys() {
        let mut a: Table = toml::from_str("mode = 'ffb'\nP = 0.4\n[lugre]\nsigma2 = 1500.0\nfc = 265.0").unwrap();
        let b: Table = toml::from_str("mode = 'fb'\n[lugre]\nsigma2 = 900.0").unwrap();
        merge(&mut a, &b);
        assert_eq!(a["mode"].as_str(), Some("fb"));
        assert_eq!(a["P"].as_float(), Some(0.4));
        assert_eq!(a["lugre"]["sigma2"].as_float(), Some(900.0));
        assert_eq!(a["lugre"]["fc"].as_float(), Some(265.0));
    }
}
