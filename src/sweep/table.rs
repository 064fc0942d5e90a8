//! Rows on disk (`rows/<id>.json`, one file per cell, written atomically) and the table made
//! from them (`table.csv`, `table.json`).

use super::SweepError;
use super::cell::Row;
use super::plan::{CellKind, Plan, write_atomic};
use crate::identify::replay::N_OUT;
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Metric columns of a scene sweep, in table order (the names of [`super::cell::SceneMetrics`]).
pub const METRICS: [&str; 15] = [
    "controller_id",
    "hookload_mean_N",
    "hookload_rms_N",
    "hookload_rms_setpoint_N",
    "hookload_rms_table_N",
    "hookload_p2p_N",
    "wob_rms_N",
    "wob_p2p_N",
    "stroke_min_m",
    "stroke_max_m",
    "stroke_range_m",
    "end_stop_margin_m",
    "saturation_share",
    "alarms",
    "error",
];

/// The output channels a diagnosis reports held-out errors for (docs/rig.md §7's outputs).
pub const DIAGNOSIS_CHANNELS: [&str; N_OUT] = [
    "wt002_hook_N",
    "wt003_wob_N",
    "pt001_air_bar",
    "pt002_fluid_bar",
    "gt001_stroke_m",
];

/// Writes a row as `rows/<id>.json` (atomically: a killed sweep never leaves half a row).
pub fn write_row(rows_dir: &Path, row: &Row) -> Result<(), SweepError> {
    std::fs::create_dir_all(rows_dir).map_err(|e| SweepError::Io {
        path: rows_dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let text = serde_json::to_string(row).map_err(|e| SweepError::Spec {
        what: format!("row {}", row.id),
        message: e.to_string(),
    })?;
    write_atomic(&rows_dir.join(format!("{}.json", row.id)), &(text + "\n"))
}

/// Reads the rows in a folder, keyed by id (files that are not rows are skipped: a temporary
/// file of a killed writer, or anything else).
pub fn read_rows(rows_dir: &Path) -> BTreeMap<String, Row> {
    read_rows_noting(rows_dir).0
}

/// [`read_rows`], and the row files (`*.json`) that could not be read or parsed, each with its
/// reason (too large, not JSON, not a row). Their cells count as not run: a resumed sweep runs
/// them again and replaces the file.
pub fn read_rows_noting(rows_dir: &Path) -> (BTreeMap<String, Row>, Vec<(PathBuf, String)>) {
    let mut rows = BTreeMap::new();
    let mut unreadable = Vec::new();
    let Ok(rd) = std::fs::read_dir(rows_dir) else {
        return (rows, unreadable);
    };
    for p in rd.filter_map(|e| e.ok()).map(|e| e.path()) {
        if !p.extension().is_some_and(|x| x == "json")
            || p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'))
        {
            continue;
        }
        match crate::data::input::read_text(&p)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str::<Row>(&t).map_err(|e| format!("not a sweep row: {e}")))
        {
            Ok(r) => {
                rows.insert(r.id.clone(), r);
            }
            Err(why) => unreadable.push((p, why)),
        }
    }
    unreadable.sort();
    (rows, unreadable)
}

/// The table: one JSON object per planned cell in order, axes first, then the figures, then
/// `wall_s`; `None` for a cell that has no row yet.
pub fn records(plan: &Plan, rows: &BTreeMap<String, Row>) -> Vec<Option<Map<String, Value>>> {
    plan.cells
        .iter()
        .map(|c| {
            let row = rows.get(&c.id)?;
            let mut m = Map::new();
            m.insert("index".into(), Value::from(c.index));
            m.insert("id".into(), Value::String(c.id.clone()));
            for (name, v) in plan.axes.iter().zip(&c.axes) {
                m.insert(name.clone(), v.clone());
            }
            match plan.kind {
                CellKind::Scene => {
                    let figures = row
                        .scene
                        .as_ref()
                        .and_then(|s| serde_json::to_value(s).ok())
                        .and_then(|v| v.as_object().cloned())
                        .unwrap_or_default();
                    for k in METRICS {
                        let v = match k {
                            "error" => row.error.clone().map_or(Value::Null, Value::String),
                            "alarms" => figures
                                .get(k)
                                .and_then(Value::as_array)
                                .map(|a| {
                                    Value::String(a.iter().filter_map(Value::as_str).collect::<Vec<_>>().join("; "))
                                })
                                .unwrap_or(Value::Null),
                            _ => figures.get(k).cloned().unwrap_or(Value::Null),
                        };
                        m.insert(k.into(), v);
                    }
                }
                CellKind::Diagnose => {
                    let d = row.diagnosis.as_ref();
                    let list = |f: fn(&super::cell::DiagnosisMetrics) -> &Vec<String>| {
                        d.map_or(Value::Null, |d| Value::String(f(d).join(", ")))
                    };
                    m.insert("logs".into(), d.map_or(Value::Null, |d| Value::from(d.logs)));
                    m.insert("start_effects".into(), list(|d| &d.start_effects));
                    m.insert(
                        "verdict".into(),
                        d.map_or(Value::Null, |d| {
                            Value::String(if d.missing.is_empty() {
                                "nothing missing".into()
                            } else {
                                format!("missing: {}", d.missing.join(", "))
                            })
                        }),
                    );
                    m.insert("final_effects".into(), list(|d| &d.final_effects));
                    m.insert(
                        "baseline_heldout_cost".into(),
                        d.map_or(Value::Null, |d| Value::from(d.baseline_heldout_cost)),
                    );
                    m.insert(
                        "final_heldout_cost".into(),
                        d.map_or(Value::Null, |d| Value::from(d.final_heldout_cost)),
                    );
                    for ch in DIAGNOSIS_CHANNELS {
                        for (which, map) in [
                            ("baseline", d.map(|d| &d.baseline_heldout_rms)),
                            ("final", d.map(|d| &d.final_heldout_rms)),
                        ] {
                            let v = map.and_then(|m| m.get(ch)).map_or(Value::Null, |x| Value::from(*x));
                            m.insert(format!("heldout_rms_{which}_{ch}"), v);
                        }
                    }
                    m.insert("error".into(), row.error.clone().map_or(Value::Null, Value::String));
                }
            }
            m.insert("wall_s".into(), Value::from(row.wall_s));
            Some(m)
        })
        .collect()
}

/// Column names of the table, in order.
pub fn columns(plan: &Plan) -> Vec<String> {
    let mut c = vec!["index".to_string(), "id".to_string()];
    c.extend(plan.axes.iter().cloned());
    match plan.kind {
        CellKind::Scene => c.extend(METRICS.iter().map(|s| s.to_string())),
        CellKind::Diagnose => {
            for s in [
                "logs",
                "start_effects",
                "verdict",
                "final_effects",
                "baseline_heldout_cost",
                "final_heldout_cost",
            ] {
                c.push(s.into());
            }
            for ch in DIAGNOSIS_CHANNELS {
                c.push(format!("heldout_rms_baseline_{ch}"));
                c.push(format!("heldout_rms_final_{ch}"));
            }
            c.push("error".into());
        }
    }
    c.push("wall_s".into());
    c
}

fn csv_field(v: &Value) -> String {
    let s = match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        // serde_json writes the shortest text that reads back to the same f64.
        other => other.to_string(),
    };
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// The table as CSV (every planned cell that has a row, in order).
pub fn to_csv(plan: &Plan, recs: &[Option<Map<String, Value>>]) -> String {
    let cols = columns(plan);
    let mut out = cols.join(",");
    out.push('\n');
    for r in recs.iter().flatten() {
        let line: Vec<String> = cols
            .iter()
            .map(|c| csv_field(r.get(c).unwrap_or(&Value::Null)))
            .collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}

/// Writes `table.csv` and `table.json` into `dir`.
pub fn write_tables(plan: &Plan, recs: &[Option<Map<String, Value>>], dir: &Path) -> Result<(), SweepError> {
    write_atomic(&dir.join("table.csv"), &to_csv(plan, recs))?;
    let rows: Vec<&Map<String, Value>> = recs.iter().flatten().collect();
    let json = serde_json::json!({
        "name": plan.name,
        "kind": plan.kind,
        "columns": columns(plan),
        "rows": rows,
    });
    let text = serde_json::to_string_pretty(&json).map_err(|e| SweepError::Spec {
        what: "table.json".into(),
        message: e.to_string(),
    })?;
    write_atomic(&dir.join("table.json"), &(text + "\n"))
}
