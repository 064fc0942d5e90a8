//! The thesis's Tables 7.1 and 7.2 (docs/rig.md §5): the cells (data, `scenes/tables.toml`), the
//! figure each reports, and the run of every cell beside the thesis's number and the May rig
//! log's (`crowntwin run --table`).

use crate::control::friction::LugreParams;
use crate::control::tune::{TuneError, tune_estimator};
use crate::control::velocity::VelocitySource;
use crate::data::channels::ix;
use crate::data::csvlog::Log;
use crate::dsp;
use crate::runtime::{RunError, Summary, run_scene};
use crate::scene::{Scene, SceneError};
use crate::sim::model::{Model, ModelError};
use crate::sim::multibody::PlantKind;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The cells of Tables 7.1 and 7.2 with the thesis's numbers, embedded.
pub const TABLES_TOML: &str = include_str!("../../scenes/tables.toml");

/// One cell of the thesis's Tables 7.1 and 7.2 (docs/rig.md §5).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableCell {
    /// Scene file stem in `scenes/thesis/`: `<mode>_wave<N>_<P>bar_<steel|rubber>`.
    pub scene: String,
    /// Which table.
    pub table: String,
    /// Row label.
    pub row: String,
    /// Column label.
    pub column: String,
    /// The thesis's hookload RMS, N.
    #[serde(rename = "thesis_N")]
    pub thesis_n: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TablesFile {
    cell: Vec<TableCell>,
}

/// Problems running the tables.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The table file cannot be read.
    #[error("scenes/tables.toml: {0}")]
    Cells(toml::de::Error),
    /// A cell's scene cannot be loaded.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The plant model cannot be loaded.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A cell's run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The estimator cannot be re-tuned.
    #[error("re-tuning the estimator: {0}")]
    Tune(TuneError),
    /// The tables' JSON is refused by the output rule or cannot be written.
    #[error(transparent)]
    Write(#[from] crate::data::output::OutputError),
    /// The tables were asked of another plant than the reduced one.
    #[error("--table runs the reduced plant; --plant {} takes one scene", .0.as_str())]
    Plant(PlantKind),
}

impl From<toml::de::Error> for TableError {
    fn from(e: toml::de::Error) -> Self {
        TableError::Cells(e)
    }
}

impl From<TuneError> for TableError {
    fn from(e: TuneError) -> Self {
        TableError::Tune(e)
    }
}

/// Every cell of Tables 7.1 and 7.2 with the thesis's numbers (§7.2). Table 7.2's "active"
/// is the combined feed-forward + feedback (`ffb`).
pub fn thesis_table() -> Result<Vec<TableCell>, TableError> {
    Ok(toml::from_str::<TablesFile>(TABLES_TOML)?.cell)
}

/// The figure a table cell reports: RMS about the setpoint when a setpoint is active, about the
/// mean otherwise (§7.2: "from the mean when passive, from the setpoint when active").
pub fn table_figure(s: &Summary) -> f64 {
    s.hookload_rms_setpoint_n.unwrap_or(s.hookload_rms_n)
}

/// The same figure from a rig log: about its `setpoint_N` metadata when it has one, after
/// `ramp_s`.
pub fn log_table_figure(log: &Log, ramp_s: f64) -> Option<f64> {
    let col = log.col(ix::HOOK)?;
    let x: Vec<f64> = (0..log.len()).filter(|&i| log.t[i] >= ramp_s).map(|i| col[i]).collect();
    if x.is_empty() {
        return None;
    }
    let sp = log
        .meta
        .iter()
        .find(|(k, _)| k == "setpoint_N")
        .and_then(|(_, v)| v.trim().parse::<f64>().ok());
    Some(match sp {
        Some(sp) => (x.iter().map(|v| (v - sp).powi(2)).sum::<f64>() / x.len() as f64).sqrt(),
        None => dsp::stats(&x).1,
    })
}

/// A reproduced cell.
#[derive(Debug, Clone)]
pub struct TableRow {
    /// The cell.
    pub cell: TableCell,
    /// The simulation's figure, N.
    pub sim_n: f64,
    /// The May rig log's figure, N (when the log is at hand).
    pub rig_n: Option<f64>,
    /// The run's summary.
    pub summary: Summary,
}

/// What `crowntwin run --table` runs.
#[derive(Debug, Clone)]
pub struct TableOptions {
    /// Plant model file.
    pub model: PathBuf,
    /// Folder of the cells' scenes.
    pub scenes: PathBuf,
    /// Folder of the May rig logs (cells without a log show none).
    pub rig: PathBuf,
    /// Re-tune the LuGre estimator of every scene on this plant's passive run (wave 2, 6 bar,
    /// steel) as §7.2 did on the rig, instead of the scene files' estimator.
    pub retune: bool,
}

impl TableOptions {
    /// The plant model the tables run when none is given: the model fitted to the April logs
    /// beside the scenes' folder (`<scenes>/../models/april_fitted.toml`) when it exists, else
    /// the thesis's model there (`<scenes>/../models/thesis.toml`).
    pub fn default_model(scenes: &Path) -> PathBuf {
        let models = scenes.parent().unwrap_or(Path::new("")).join("models");
        let fitted = models.join("april_fitted.toml");
        if fitted.exists() {
            fitted
        } else {
            models.join("thesis.toml")
        }
    }
}

/// The tables run on one plant.
#[derive(Debug, Clone)]
pub struct TableReport {
    /// The plant model's file.
    pub plant_model: String,
    /// The estimator re-tuned on the plant's passive run, when asked.
    pub retuned: Option<LugreParams>,
    /// Every cell, in the order of the table file.
    pub rows: Vec<TableRow>,
}

/// Runs every cell's scene once on the plant of `opts` (each scene in the order the cells name
/// them) and pairs it with the thesis's and the rig log's figure.
pub fn run_table(opts: &TableOptions) -> Result<TableReport, TableError> {
    let plant = Model::load(&opts.model)?;
    let name = opts.model.display().to_string();
    let retuned = if opts.retune {
        let passive =
            Scene::load(&opts.scenes.join("follow_wave2_6bar_steel.toml"))?.with_plant_model(&plant, &name)?;
        let r = run_scene(&passive, |_| {})?;
        let t = tune_estimator(
            &r.log,
            VelocitySource::Mru,
            Default::default(),
            &LugreParams::default(),
            passive.ramp_s,
        )?;
        Some(t.params)
    } else {
        None
    };
    let mut done: BTreeMap<String, (f64, Option<f64>, Summary)> = BTreeMap::new();
    let mut rows = Vec::new();
    for cell in thesis_table()? {
        if !done.contains_key(&cell.scene) {
            let mut scene =
                Scene::load(&opts.scenes.join(format!("{}.toml", cell.scene)))?.with_plant_model(&plant, &name)?;
            if let Some(p) = retuned {
                scene.file.controller.lugre = p;
            }
            let r = run_scene(&scene, |_| {})?;
            let rig_n = rig_figure(&opts.rig.join(format!("{}.csv", cell.scene)), scene.ramp_s);
            done.insert(cell.scene.clone(), (table_figure(&r.summary), rig_n, r.summary));
        }
        if let Some((sim_n, rig_n, s)) = done.get(&cell.scene) {
            rows.push(TableRow {
                cell,
                sim_n: *sim_n,
                rig_n: *rig_n,
                summary: s.clone(),
            });
        }
    }
    Ok(TableReport {
        plant_model: name,
        retuned,
        rows,
    })
}

/// What `crowntwin run --table` is asked: the tables' options, where to write `table.json`,
/// and the plant (only the reduced one runs the tables).
#[derive(Debug, Clone)]
pub struct TableRequest {
    /// Plant model file; [`TableOptions::default_model`] of the scenes' folder if `None`.
    pub model: Option<PathBuf>,
    /// Folder of the cells' scenes.
    pub scenes: PathBuf,
    /// Folder of the May rig logs.
    pub rig: PathBuf,
    /// Re-tune the estimator on the plant's passive run ([`TableOptions::retune`]).
    pub retune: bool,
    /// Output folder of `table.json` (new or empty, or any with `force`; never holding the model).
    pub out: PathBuf,
    /// Write into an existing non-empty folder.
    pub force: bool,
    /// The plant asked for.
    pub plant: PlantKind,
}

/// The tables run and written: the text view is the tables, then the file written.
#[derive(Debug, Clone)]
pub struct TableWritten {
    /// The tables.
    pub report: TableReport,
    /// The `table.json` written.
    pub json: PathBuf,
}

impl std::fmt::Display for TableWritten {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "{}", self.report.text().trim_end())?;
        writeln!(f, "wrote {}", self.json.display())
    }
}

/// `crowntwin run --table`: checks the plant and the output folder under the output rule
/// (never the folder of the plant model, an existing non-empty one only with `force`) before
/// the runs, runs the tables ([`run_table`]) and writes `table.json`.
pub fn run_table_to(req: &TableRequest) -> Result<TableWritten, TableError> {
    if req.plant != PlantKind::Reduced {
        return Err(TableError::Plant(req.plant));
    }
    let model = req
        .model
        .clone()
        .unwrap_or_else(|| TableOptions::default_model(&req.scenes));
    let policy = crate::data::output::Policy::new([&model], req.force);
    policy.folder(&req.out)?;
    let report = run_table(&TableOptions {
        model,
        scenes: req.scenes.clone(),
        rig: req.rig.clone(),
        retune: req.retune,
    })?;
    let json = report.write_json(&req.out, &policy)?;
    Ok(TableWritten { report, json })
}

/// The table figure of a rig log, when the log is there and readable.
fn rig_figure(path: &Path, ramp_s: f64) -> Option<f64> {
    if !path.exists() {
        return None;
    }
    crate::data::load_log(path)
        .ok()
        .and_then(|l| log_table_figure(&l, ramp_s))
}

impl TableReport {
    /// The tables as text: crowntwin / thesis / May rig log in every cell, and the alarms.
    pub fn text(&self) -> String {
        let mut o = String::new();
        if let Some(p) = &self.retuned {
            let _ = writeln!(
                o,
                "estimator re-tuned on this plant's passive wave 2 run (MRU): sigma0 {:.3e}, sigma1 {:.3e}, sigma2 {:.0}, Fc {:.0}, Fs {:.0} N",
                p.sigma0, p.sigma1, p.sigma2, p.fc, p.fs
            );
        }
        let _ = writeln!(
            o,
            "Hookload RMS (N): crowntwin / thesis §7.2 / May rig log; plant model {}",
            self.plant_model
        );
        let _ = writeln!(
            o,
            "(from the mean when passive or feed-forward only, from the setpoint when a setpoint is active)"
        );
        let fmt = |r: &TableRow| -> String {
            let rig = r.rig_n.map_or("-".to_string(), |v| format!("{v:.0}"));
            format!("{:>4.0} / {:>3.0} / {:>3}", r.sim_n, r.cell.thesis_n, rig)
        };
        let mut tables: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !tables.contains(&r.cell.table.as_str()) {
                tables.push(&r.cell.table);
            }
        }
        for table in tables {
            let t: Vec<&TableRow> = self.rows.iter().filter(|r| r.cell.table == table).collect();
            let (mut cols, mut rws): (Vec<&str>, Vec<&str>) = (Vec::new(), Vec::new());
            for r in &t {
                if !cols.contains(&r.cell.column.as_str()) {
                    cols.push(&r.cell.column);
                }
                if !rws.contains(&r.cell.row.as_str()) {
                    rws.push(&r.cell.row);
                }
            }
            let _ = writeln!(o);
            let _ = writeln!(
                o,
                "Table {table}{}",
                if table == "7.1" {
                    ": wave 2, 6 bar"
                } else {
                    ": steel string; active = feed-forward + feedback"
                }
            );
            let mut head = format!("{:<8}", "");
            for c in &cols {
                let _ = write!(head, "| {c:^18} ");
            }
            let _ = writeln!(o, "{head}");
            for rw in &rws {
                let mut line = format!("{rw:<8}");
                for c in &cols {
                    let cell = t.iter().find(|r| r.cell.row == *rw && r.cell.column == *c);
                    let _ = write!(line, "| {:^18} ", cell.map_or(String::new(), |r| fmt(r)));
                }
                let _ = writeln!(o, "{line}");
            }
        }
        let alarms: std::collections::BTreeSet<String> = self
            .rows
            .iter()
            .flat_map(|r| r.summary.alarms.iter().map(move |a| format!("{}: {a}", r.cell.scene)))
            .collect();
        for a in alarms {
            let _ = writeln!(o, "ALARM {a}");
        }
        o
    }

    /// The tables as JSON (`table.json`): every cell with its three figures and controller.
    pub fn json(&self) -> serde_json::Value {
        let cells: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "table": r.cell.table, "row": r.cell.row, "column": r.cell.column, "scene": r.cell.scene,
                    "crowntwin_N": r.sim_n, "thesis_N": r.cell.thesis_n, "rig_may_N": r.rig_n, "controller": r.summary.controller,
                })
            })
            .collect();
        serde_json::json!({ "plant_model": self.plant_model, "cells": cells })
    }

    /// Writes [`TableReport::json`] to `table.json` in the folder `out`, a folder checked with
    /// `policy` ([`crate::data::output::Policy::folder`]) before the run; gives the file.
    pub fn write_json(&self, out: &Path, policy: &crate::data::output::Policy) -> Result<PathBuf, TableError> {
        let p = out.join("table.json");
        let text = serde_json::to_string_pretty(&self.json()).unwrap_or_default() + "\n";
        policy.write_in_folder(&p, text.as_bytes())?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_file_holds_the_thesis_cells_and_each_names_a_scene() {
        let cells = thesis_table().unwrap_or_else(|e| panic!("{e}"));
        // Table 7.1: 2 strings × 4 modes; Table 7.2: 2 pressures × 3 waves × passive/active.
        assert_eq!(cells.iter().filter(|c| c.table == "7.1").count(), 8);
        assert_eq!(cells.iter().filter(|c| c.table == "7.2").count(), 12);
        // §7.2: passive wave 2 at 6 bar on steel, 355 N, in both tables.
        let w2: Vec<f64> = cells
            .iter()
            .filter(|c| c.scene == "follow_wave2_6bar_steel")
            .map(|c| c.thesis_n)
            .collect();
        assert_eq!(w2, vec![355.0, 355.0]);
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/thesis");
        for c in &cells {
            assert!(dir.join(format!("{}.toml", c.scene)).exists(), "{}", c.scene);
        }
    }
}
