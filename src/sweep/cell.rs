//! Running one cell: its file → the run (or the diagnosis) → one row.

pub use super::fleet::DiagnosisMetrics;
use super::plan::{CellKind, Plan, PlanCell};
use crate::data::channels::ix;
use crate::data::csvlog::Log;
use crate::dsp;
use crate::runtime::{RunError, RunOutput};
use crate::scene::Scene;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Length of the main cylinders' stroke between the mechanical end stops, m (docs/rig.md §1:
/// 1.27 m; GT001 reads 0 fully retracted).
pub const STROKE_LENGTH_M: f64 = 1.27;

/// Figures of a scene cell, taken after the scene's start-up ramp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneMetrics {
    /// Controller id as the PLC reports it (`follow`, `ffb+lugre@mru`, ...).
    pub controller_id: String,
    /// Mean hookload (WT002), N.
    #[serde(rename = "hookload_mean_N")]
    pub hookload_mean_n: f64,
    /// RMS of the hookload about its mean (Table 7.2's passive figure), N.
    #[serde(rename = "hookload_rms_N")]
    pub hookload_rms_n: f64,
    /// RMS of the hookload about the setpoint (Tables 7.1/7.2's active figure; absent without
    /// a setpoint), N.
    #[serde(rename = "hookload_rms_setpoint_N")]
    pub hookload_rms_setpoint_n: Option<f64>,
    /// The tables' figure: about the setpoint when there is one, about the mean otherwise
    /// (§7.2), N.
    #[serde(rename = "hookload_rms_table_N")]
    pub hookload_rms_table_n: f64,
    /// Peak-to-peak hookload, N.
    #[serde(rename = "hookload_p2p_N")]
    pub hookload_p2p_n: f64,
    /// Weight-on-bit variation: RMS of WT003 about its mean, N.
    #[serde(rename = "wob_rms_N")]
    pub wob_rms_n: f64,
    /// Peak-to-peak WT003, N.
    #[serde(rename = "wob_p2p_N")]
    pub wob_p2p_n: f64,
    /// Lowest stroke (GT001), m.
    pub stroke_min_m: f64,
    /// Highest stroke, m.
    pub stroke_max_m: f64,
    /// Stroke range used, m.
    pub stroke_range_m: f64,
    /// Margin to the nearer end stop: min(stroke_min, 1.27 m − stroke_max), m.
    pub end_stop_margin_m: f64,
    /// Share of PLC cycles in which a limit clipped the drive's command.
    pub saturation_share: f64,
    /// Alarms the PLC raised.
    pub alarms: Vec<String>,
}

/// One row: a cell's id and what its run gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The cell's id.
    pub id: String,
    /// A scene cell's figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<SceneMetrics>,
    /// A diagnosis cell's figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<DiagnosisMetrics>,
    /// Why the cell gave no figures (its scene or logs cannot be read, its controller cannot
    /// be built): a property of the cell, so it is a row, not a retry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Wall time of the cell, s (not part of the comparison between engines).
    pub wall_s: f64,
}

/// The one place a sweep runs a scene: the rig runtime's runner, as `crowntwin run`.
fn run_scene(scene: &Scene) -> Result<RunOutput, RunError> {
    crate::runtime::run_scene(scene, |_| {})
}

fn after_ramp(log: &Log, ramp_s: f64, c: usize) -> Vec<f64> {
    log.col(c).map_or_else(Vec::new, |col| {
        (0..log.len()).filter(|&i| log.t[i] >= ramp_s).map(|i| col[i]).collect()
    })
}

fn p2p(x: &[f64]) -> f64 {
    let (_, _, lo, hi) = dsp::stats(x);
    hi - lo
}

/// The figures of a run.
pub fn scene_metrics(scene: &Scene, out: &RunOutput) -> SceneMetrics {
    let s = &out.summary;
    let ramp = scene.ramp_s;
    let hook = after_ramp(&out.log, ramp, ix::HOOK);
    let wob = after_ramp(&out.log, ramp, ix::WOB);
    let stroke = after_ramp(&out.log, ramp, ix::STROKE);
    let (_, wob_rms, _, _) = dsp::stats(&wob);
    let (_, _, s_min, s_max) = dsp::stats(&stroke);
    SceneMetrics {
        controller_id: s.controller.clone(),
        hookload_mean_n: s.hookload_mean_n,
        hookload_rms_n: s.hookload_rms_n,
        hookload_rms_setpoint_n: s.hookload_rms_setpoint_n,
        hookload_rms_table_n: crate::headless::table_figure(s),
        hookload_p2p_n: p2p(&hook),
        wob_rms_n: wob_rms,
        wob_p2p_n: p2p(&wob),
        stroke_min_m: s_min,
        stroke_max_m: s_max,
        stroke_range_m: s_max - s_min,
        end_stop_margin_m: s_min.min(STROKE_LENGTH_M - s_max),
        saturation_share: s.saturation_fraction,
        alarms: s.alarms.clone(),
    }
}

/// Runs a scene cell file.
fn scene_row(id: &str, path: &Path) -> Row {
    let wall = Instant::now();
    let result = Scene::load(path).map_err(|e| e.to_string()).and_then(|scene| {
        run_scene(&scene)
            .map(|o| scene_metrics(&scene, &o))
            .map_err(|e| e.to_string())
    });
    let (scene, error) = match result {
        Ok(m) => (Some(m), None),
        Err(e) => (None, Some(e)),
    };
    Row {
        id: id.to_string(),
        scene,
        diagnosis: None,
        error,
        wall_s: wall.elapsed().as_secs_f64(),
    }
}

/// Runs a diagnosis cell file.
fn diagnosis_row(id: &str, path: &Path) -> Row {
    let wall = Instant::now();
    let result = super::fleet::diagnose_group(path);
    let (diagnosis, error) = match result {
        Ok(m) => (Some(m), None),
        Err(e) => (None, Some(e.to_string())),
    };
    Row {
        id: id.to_string(),
        scene: None,
        diagnosis,
        error,
        wall_s: wall.elapsed().as_secs_f64(),
    }
}

/// Runs one cell of a plan whose files are in `cells_dir`.
pub fn run_cell(plan: &Plan, cells_dir: &Path, cell: &PlanCell) -> Row {
    let path = cells_dir.join(&cell.file);
    match plan.kind {
        CellKind::Scene => scene_row(&cell.id, &path),
        CellKind::Diagnose => diagnosis_row(&cell.id, &path),
    }
}
