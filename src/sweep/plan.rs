//! A sweep's plan: every cell written out as a file that runs on its own (`cells/<id>.toml`,
//! a scene `crowntwin run` reproduces, or a diagnosis group), with the files it reads copied
//! beside it (`cells/files/`), and `cells/plan.json` listing the cells and their axes.
//!
//! A cell's id is a hash of what it runs (its file's text and its axis labels), so a resumed
//! sweep finds the rows of the cells it already ran even when the spec gained values, and a
//! cell that changed is run again.

use super::SweepError;
use super::spec::{CellScene, PATH_KEYS};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use toml::Value;

/// What a cell runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CellKind {
    /// A scene (`crowntwin run`).
    Scene,
    /// A diagnosis of a group of logs (`crowntwin diagnose`).
    Diagnose,
}

/// One cell of a plan.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlanCell {
    /// Stable id (16 hex digits).
    pub id: String,
    /// Position in the sweep's order.
    pub index: usize,
    /// The cell's file in the cells folder.
    pub file: String,
    /// Axis values, in the order of [`Plan::axes`] (null where an axis does not apply, e.g.
    /// Hs of a thesis wave).
    pub axes: Vec<serde_json::Value>,
}

/// The operability limit of the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Limit {
    /// Column the limit applies to.
    pub metric: String,
    /// The limit, N.
    #[serde(rename = "limit_N")]
    pub limit_n: f64,
}

/// `cells/plan.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plan {
    /// Sweep name.
    pub name: String,
    /// What the cells run.
    pub kind: CellKind,
    /// Axis names (columns before the metrics).
    pub axes: Vec<String>,
    /// The cells in order.
    pub cells: Vec<PlanCell>,
    /// The report's limit, when the spec gives one.
    pub limit: Option<Limit>,
}

/// FNV-1a, 64 bit: a stable hash (the std hasher may change between Rust releases).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |e| SweepError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes `text` to `path` atomically: a temporary file in the same folder, then a rename, so
/// a killed process leaves the old file or the new one, never half of one.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), SweepError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, text).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Copies a file a cell reads into `cells/files/` under a name from its content, and returns
/// the path to write in the cell (relative to the cells folder).
pub fn copy_input(src: &Path, cells_dir: &Path) -> Result<String, SweepError> {
    let bytes = crate::data::input::read(src, crate::data::input::Kind::Log)?;
    let stem = src
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = src
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let name = format!("{stem}-{:08x}{ext}", fnv1a(&bytes) as u32);
    let files = cells_dir.join("files");
    std::fs::create_dir_all(&files).map_err(io(&files))?;
    let dst = files.join(&name);
    if !dst.exists() {
        let tmp = files.join(format!(".{name}.{}.tmp", std::process::id()));
        std::fs::write(&tmp, &bytes).map_err(io(&tmp))?;
        std::fs::rename(&tmp, &dst).map_err(io(&dst))?;
    }
    Ok(format!("files/{name}"))
}

fn json_of(v: &Value) -> serde_json::Value {
    match v {
        Value::String(s) => serde_json::Value::String(s.clone()),
        Value::Integer(i) => serde_json::Value::from(*i),
        Value::Float(x) if x.is_finite() => serde_json::Value::from(*x),
        Value::Float(_) => serde_json::Value::Null,
        Value::Boolean(b) => serde_json::Value::Bool(*b),
        other => serde_json::Value::String(other.to_string()),
    }
}

/// The id of a cell from its file's text and its axis values.
pub fn cell_id(text: &str, axes: &[serde_json::Value]) -> String {
    let mut key = text.to_string();
    for a in axes {
        key.push('\u{1f}');
        key.push_str(&a.to_string());
    }
    format!("{:016x}", fnv1a(key.as_bytes()))
}

/// Writes the scene cells of a sweep into `cells_dir` and returns the plan (also written as
/// `plan.json`). Cells whose file is already there with the same text are left as they are.
pub fn write_scene_plan(
    name: &str,
    cells: &[CellScene],
    limit: Option<Limit>,
    cells_dir: &Path,
) -> Result<Plan, SweepError> {
    std::fs::create_dir_all(cells_dir).map_err(io(cells_dir))?;
    let axes: Vec<String> = cells
        .first()
        .map(|c| c.axes.iter().map(|(n, _)| n.clone()).collect())
        .unwrap_or_default();
    let mut seen = BTreeSet::new();
    let mut out = Vec::with_capacity(cells.len());
    for (index, c) in cells.iter().enumerate() {
        let mut scene = c.scene.clone();
        for key in PATH_KEYS {
            let (sec, field) = key.split_once('.').unwrap_or((key, ""));
            let Some(t) = scene.get_mut(sec).and_then(Value::as_table_mut) else {
                continue;
            };
            if let Some(p) = t.get(field).and_then(Value::as_str).filter(|p| *p != "thesis") {
                let rel = copy_input(Path::new(p), cells_dir)?;
                t.insert(field.to_string(), Value::String(rel));
            }
        }
        let values: Vec<serde_json::Value> = c.axes.iter().map(|(_, v)| json_of(v)).collect();
        // The id does not depend on the scene's name; the name then carries the id.
        let body = toml::to_string(&scene).map_err(|e| SweepError::Spec {
            what: format!("cell {index}"),
            message: e.to_string(),
        })?;
        let id = cell_id(&body, &values);
        if !seen.insert(id.clone()) {
            return Err(SweepError::Spec {
                what: format!("cell {index}"),
                message: "it is the same scene as an earlier cell (an axis lists a value twice?)".into(),
            });
        }
        if let Some(t) = scene.get_mut("scene").and_then(Value::as_table_mut) {
            t.insert("name".into(), Value::String(format!("{name}_{id}")));
            let desc = c
                .axes
                .iter()
                .map(|(n, v)| format!("{n} = {}", super::spec::label(v)))
                .collect::<Vec<_>>()
                .join(", ");
            t.insert(
                "description".into(),
                Value::String(format!("sweep {name}, cell {index}: {desc}")),
            );
        }
        let text = format!(
            "# Cell {index} of sweep {name} (written by `crowntwin sweep`; `crowntwin run` reproduces it).\n{}",
            toml::to_string(&scene).map_err(|e| SweepError::Spec {
                what: format!("cell {index}"),
                message: e.to_string(),
            })?
        );
        let file = format!("{id}.toml");
        let path = cells_dir.join(&file);
        if crate::data::input::read_text(&path).ok().as_deref() != Some(text.as_str()) {
            write_atomic(&path, &text)?;
        }
        out.push(PlanCell {
            id,
            index,
            file,
            axes: values,
        });
    }
    let plan = Plan {
        name: name.to_string(),
        kind: CellKind::Scene,
        axes,
        cells: out,
        limit,
    };
    write_plan(&plan, cells_dir)?;
    Ok(plan)
}

/// Writes `plan.json` into the cells folder.
pub fn write_plan(plan: &Plan, cells_dir: &Path) -> Result<(), SweepError> {
    let text = serde_json::to_string_pretty(plan).map_err(|e| SweepError::Spec {
        what: "plan".into(),
        message: e.to_string(),
    })?;
    write_atomic(&cells_dir.join("plan.json"), &(text + "\n"))
}

/// Reads `plan.json` from a cells folder.
pub fn read_plan(cells_dir: &Path) -> Result<Plan, SweepError> {
    let p: PathBuf = cells_dir.join("plan.json");
    let text = crate::data::input::read_text(&p)?;
    serde_json::from_str(&text).map_err(|e| SweepError::Spec {
        what: p.display().to_string(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // FNV-1a 64-bit test vectors (Fowler, Noll, Vo: "" and "a").
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
