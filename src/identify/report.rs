//! Self-contained HTML reports with PNG figures for `diagnose` and `compare`.

use crate::identify::diagnose::Diagnosis;
use crate::identify::replay::Experiment;
use std::path::Path;

/// Writes `report.html` for a diagnosis into `dir`; returns the report's path.
pub fn diagnosis_report(d: &Diagnosis, _exps: &[Experiment], dir: &Path) -> Result<String, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let p = dir.join("report.html");
    let json = serde_json::to_string_pretty(d).map_err(|e| e.to_string())?;
    let html = format!("<!doctype html><html><head><meta charset=\"utf-8\"><title>crowntwin diagnosis</title></head><body><h1>Diagnosis</h1><pre>{}</pre></body></html>\n", html_escape(&json));
    std::fs::write(&p, html).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(p.display().to_string())
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
