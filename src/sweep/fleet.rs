//! Fleet diagnosis: a manifest of rigs, each a group of logs diagnosed jointly
//! ([`crate::identify::diagnose`]), one cell per rig.
//!
//! ```toml
//! [fleet]
//! name = "public_rigs"
//! [[rig]]
//! name = "demo_hysteresis"
//! effects = ["coulomb_friction", "viscous_friction", "orifice", "equalizer", "string_compliance"]
//! logs = ["../../../shared/data/diagnosis/demo_hysteresis/*.csv"]   # relative to this file
//! ```
//! A `*` in a log's file name (not in its folders) matches any run of characters; matches are
//! taken in name order.

use super::SweepError;
use super::plan::{CellKind, Plan, PlanCell, cell_id, copy_input, write_atomic, write_plan};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// `[fleet]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetHeader {
    /// Name (report title).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
}

/// `[[rig]]`: one rig's logs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigGroup {
    /// Rig name (the row's label).
    pub name: String,
    /// Effects the diagnosis starts from (docs/rig.md §6 ids); the bare core when empty.
    #[serde(default)]
    pub effects: Vec<String>,
    /// Log files (CSV or MCAP), relative to the manifest.
    pub logs: Vec<String>,
}

/// A fleet manifest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// `[fleet]`.
    pub fleet: FleetHeader,
    /// `[[rig]]`.
    pub rig: Vec<RigGroup>,
}

/// A group's cell file (`cells/<id>.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupCell {
    /// Rig name.
    pub rig: String,
    /// Starting effects.
    pub effects: Vec<String>,
    /// Logs, relative to the cell file.
    pub logs: Vec<String>,
}

/// The files a log pattern names: the path itself, or with a `*` in the file name the files of
/// that folder that match, in name order.
pub fn expand_pattern(pattern: &Path) -> Result<Vec<PathBuf>, SweepError> {
    let name = pattern
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let Some((pre, post)) = name.split_once('*') else {
        return Ok(vec![pattern.to_path_buf()]);
    };
    let dir = pattern.parent().unwrap_or(Path::new("."));
    let rd = std::fs::read_dir(dir).map_err(|e| SweepError::Io {
        path: dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut out: Vec<PathBuf> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy())
                .is_some_and(|n| n.len() >= pre.len() + post.len() && n.starts_with(pre) && n.ends_with(post))
        })
        .collect();
    out.sort();
    if out.is_empty() {
        return Err(SweepError::Spec {
            what: pattern.display().to_string(),
            message: "no file matches".into(),
        });
    }
    Ok(out)
}

/// Whether a TOML text is a fleet manifest (it has `[fleet]`).
pub fn is_manifest(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| t.contains_key("fleet"))
}

/// Writes one cell per rig into `cells_dir` and returns the plan.
pub fn write_fleet_plan(manifest_path: &Path, text: &str, cells_dir: &Path) -> Result<Plan, SweepError> {
    let what = manifest_path.display().to_string();
    let m: Manifest = toml::from_str(text).map_err(|e| SweepError::Spec {
        what: what.clone(),
        message: e.to_string(),
    })?;
    let dir = manifest_path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(cells_dir).map_err(|e| SweepError::Io {
        path: cells_dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut names = BTreeSet::new();
    let mut cells = Vec::new();
    for (index, g) in m.rig.iter().enumerate() {
        if !names.insert(g.name.clone()) {
            return Err(SweepError::Spec {
                what: what.clone(),
                message: format!("two rigs are named {:?}", g.name),
            });
        }
        crate::sim::effects::parse_list(&g.effects.join(",")).map_err(|e| SweepError::Spec {
            what: format!("rig {}", g.name),
            message: e.to_string(),
        })?;
        let mut logs = Vec::new();
        for l in &g.logs {
            for p in expand_pattern(&dir.join(l))? {
                logs.push(copy_input(&p, cells_dir)?);
            }
        }
        if logs.is_empty() {
            return Err(SweepError::Spec {
                what: format!("rig {}", g.name),
                message: "no logs".into(),
            });
        }
        let cell = GroupCell {
            rig: g.name.clone(),
            effects: g.effects.clone(),
            logs,
        };
        let body = toml::to_string(&cell).map_err(|e| SweepError::Spec {
            what: format!("rig {}", g.name),
            message: e.to_string(),
        })?;
        let axes = vec![serde_json::Value::String(g.name.clone())];
        let id = cell_id(&body, &axes);
        let text = format!(
            "# Rig {} of fleet {} (written by `crowntwin sweep`).\n{body}",
            g.name, m.fleet.name
        );
        let file = format!("{id}.toml");
        let path = cells_dir.join(&file);
        if crate::data::input::read_text(&path).ok().as_deref() != Some(text.as_str()) {
            write_atomic(&path, &text)?;
        }
        cells.push(PlanCell { id, index, file, axes });
    }
    let plan = Plan {
        name: m.fleet.name.clone(),
        kind: CellKind::Diagnose,
        axes: vec!["rig".into()],
        cells,
        limit: None,
    };
    write_plan(&plan, cells_dir)?;
    Ok(plan)
}

/// Figures of a diagnosis cell (one rig's logs diagnosed jointly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosisMetrics {
    /// Logs diagnosed.
    pub logs: usize,
    /// Effects the diagnosis started from.
    pub start_effects: Vec<String>,
    /// The verdict: effects found missing, in the order added (empty: nothing is missing).
    pub missing: Vec<String>,
    /// Effects of the final model.
    pub final_effects: Vec<String>,
    /// Held-out RMS per output channel of the fitted starting model (log units).
    pub baseline_heldout_rms: BTreeMap<String, f64>,
    /// Held-out RMS per output channel of the final model.
    pub final_heldout_rms: BTreeMap<String, f64>,
    /// Normalised held-out cost of the starting model.
    pub baseline_heldout_cost: f64,
    /// Normalised held-out cost of the final model.
    pub final_heldout_cost: f64,
}

/// Diagnoses one group cell file.
pub fn diagnose_group(path: &Path) -> Result<DiagnosisMetrics, SweepError> {
    let text = crate::data::input::read_text(path)?;
    let bad = |message: String| SweepError::Spec {
        what: path.display().to_string(),
        message,
    };
    let g: GroupCell = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let start = crate::sim::effects::parse_list(&g.effects.join(",")).map_err(|e| bad(e.to_string()))?;
    let logs: Vec<PathBuf> = g.logs.iter().map(|l| dir.join(l)).collect();
    let exps = crate::identify::load_experiments(&logs).map_err(|e| bad(e.to_string()))?;
    let d = crate::identify::diagnose::diagnose(&exps, &start, &|_| {}).map_err(|e| bad(e.to_string()))?;
    let names = |v: &[crate::sim::effects::EffectId]| v.iter().map(|e| e.as_str().to_string()).collect();
    Ok(DiagnosisMetrics {
        logs: logs.len(),
        start_effects: names(&d.start_effects),
        missing: names(&d.verdict.missing),
        final_effects: names(&d.verdict.final_effects),
        baseline_heldout_rms: d.baseline.heldout_rms.clone(),
        final_heldout_rms: d.verdict.final_heldout_rms.clone(),
        baseline_heldout_cost: d.baseline.heldout_cost,
        final_heldout_cost: d.verdict.final_heldout_cost,
    })
}
