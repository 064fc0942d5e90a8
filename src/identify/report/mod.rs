//! Self-contained HTML reports with PNG figures for `diagnose` and `compare`.
//!
//! A report is a folder: `report.html` (inline CSS, no scripts, no network) and the PNG
//! figures it references by relative path, written beside it, plus `metrics.json` with every
//! number behind the figures. Figures, per log: measured vs model overlays (a 40 s window of
//! the held-out part and the whole log), the residual against time, stroke rate (the
//! velocity-reversal loop), stroke and fluid pressure, residual spectra (Hann), whiteness
//! (autocorrelation with the 99 % band) and the cross-correlation of the residual with the
//! inputs and states. A diagnosis report shows the fitted starting model ("before") and the
//! final model ("after") side by side, the candidate ranking of every round, the evidence
//! for each effect added and the final parameters with standard errors and correlations.
//!
//! The report draws and writes; it replays nothing. The caller gives the predictions of every
//! model shown ([`Replay`], one per model of [`diagnosis_models`] for a diagnosis), so a
//! report costs no replay of its own. The parts: `html` (the page's sections and tables) and
//! `figures` (the figures' series, panels and captions).

mod figures;
mod html;

use crate::identify::diagnose::Diagnosis;
use crate::identify::metrics::Metrics;
use crate::identify::replay::{Experiment, Prediction};
use crate::plots::{self, Panel};
use crate::sim::model::Model;
use figures::figure_jobs;
use html::{
    CSS, errors_html, esc, evidence_html, fit_html, logs_html, model_params_html, rounds_html, short, split_html,
    unexplained_html,
};
use plotters::style::RGBColor;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// Length of the held-out overlay window, s.
pub const WINDOW_S: f64 = 40.0;

const BLACK: RGBColor = RGBColor(20, 20, 20);
const GREY: RGBColor = RGBColor(150, 150, 150);
const BEFORE: RGBColor = RGBColor(230, 120, 20);
const AFTER: RGBColor = RGBColor(31, 119, 180);
const PROPOSAL: RGBColor = RGBColor(44, 160, 44);

/// What a report shows of one model, computed by its caller (the report replays nothing): the
/// model's prediction over each whole log (`fit::predict_all` with `FitOptions::for_model`) and
/// their metrics (`metrics::analyse` with the same options and `MetricsOptions::default()`).
#[derive(Debug, Clone)]
pub struct Replay {
    /// Per experiment, the prediction over the whole log.
    pub preds: Vec<Prediction>,
    /// The metrics of those predictions.
    pub metrics: Metrics,
}

/// One model shown in a report.
struct Variant<'a> {
    label: String,
    color: RGBColor,
    model: &'a Model,
    preds: Vec<Prediction>,
    metrics: Metrics,
}

impl<'a> Variant<'a> {
    fn new(label: String, color: RGBColor, model: &'a Model, replay: Replay) -> Variant<'a> {
        Variant {
            label,
            color,
            model,
            preds: replay.preds,
            metrics: replay.metrics,
        }
    }
}

/// Problems writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file or folder cannot be written.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file or folder.
        path: std::path::PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// A figure cannot be drawn or written (the error names its file).
    #[error(transparent)]
    Figure(crate::plots::PlotError),
    /// The metrics cannot be serialised.
    #[error("metrics.json: {0}")]
    Json(serde_json::Error),
    /// The replays given are not one per model the report shows.
    #[error("the report shows {expected} models and was given the replays of {given}")]
    Replays {
        /// Models the report shows ([`diagnosis_models`]).
        expected: usize,
        /// Replays given.
        given: usize,
    },
}

impl From<serde_json::Error> for ReportError {
    fn from(e: serde_json::Error) -> Self {
        ReportError::Json(e)
    }
}

/// The models a diagnosis report shows, in order: the fitted start ("before") and the final
/// model ("after") when an effect was found missing, else the final model alone; then the
/// model with discovery's proposal, when there is one. [`diagnosis_report`] takes one
/// [`Replay`] of each, in this order.
pub fn diagnosis_models(d: &Diagnosis) -> Vec<&Model> {
    let mut v = Vec::new();
    if !d.verdict.missing.is_empty() {
        v.push(&d.models.0);
    }
    v.push(&d.models.1);
    if let Some(m) = d.verdict.unexplained.as_ref().and_then(|u| u.model.as_ref()) {
        v.push(m);
    }
    v
}

/// Writes `report.html` for a diagnosis into `dir`, from the replays of the models it shows
/// (`replays`: one per model of [`diagnosis_models`], in its order); returns the report's path.
pub fn diagnosis_report(
    d: &Diagnosis,
    exps: &[Experiment],
    replays: Vec<Replay>,
    dir: &Path,
) -> Result<String, ReportError> {
    let names = |v: &[crate::sim::effects::EffectId]| v.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ");
    let models = diagnosis_models(d);
    if replays.len() != models.len() {
        return Err(ReportError::Replays {
            expected: models.len(),
            given: replays.len(),
        });
    }
    let mut roles: Vec<(String, RGBColor)> = Vec::new();
    if d.verdict.missing.is_empty() {
        roles.push(("fitted model".into(), AFTER));
    } else {
        roles.push(("before (start, fitted)".into(), BEFORE));
        roles.push((format!("after (+ {})", names(&d.verdict.missing)), AFTER));
    }
    if let Some(m) = d.verdict.unexplained.as_ref().and_then(|u| u.model.as_ref()) {
        let terms: Vec<&str> = m.custom.iter().map(|c| c.name.as_str()).collect();
        roles.push((format!("with the proposal (+ {})", terms.join(", ")), PROPOSAL));
    }
    let variants: Vec<Variant> = roles
        .into_iter()
        .zip(models)
        .zip(replays)
        .map(|(((label, color), model), replay)| Variant::new(label, color, model, replay))
        .collect();
    let mut body = String::new();
    let _ = write!(
        body,
        "<h1>crowntwin diagnosis</h1>{}<div class=\"verdict\"><b>Missing:</b> {}<br><b>Final model:</b> {}<br>\
         <b>Started from:</b> {}<br>Wall time {:.1} s.</div>",
        logs_html(exps),
        if !d.verdict.power.sufficient {
            format!("not enough data to tell — {}", esc(&d.verdict.power.describe()))
        } else if d.verdict.missing.is_empty() {
            format!(
                "nothing — no candidate effect gave a real held-out improvement; {}",
                esc(&d.verdict.power.describe())
            )
        } else {
            esc(&names(&d.verdict.missing))
        },
        esc(&names(&d.verdict.final_effects)),
        esc(&names(&d.start_effects)),
        d.wall_seconds
    );
    body.push_str(&split_html());
    body.push_str(&errors_html(&variants));
    body.push_str(&rounds_html(d));
    body.push_str(&evidence_html(d));
    if let Some(u) = &d.verdict.unexplained {
        body.push_str(&unexplained_html(u));
    }
    body.push_str("<h2>Final parameters</h2>");
    body.push_str(&fit_html(&d.final_fit));
    finish(
        &variants,
        exps,
        dir,
        "crowntwin diagnosis",
        body,
        serde_json::json!({ "diagnosis": d }),
    )
}

/// Writes the `report.html` of a model replayed without fitting into `dir`, from its replay;
/// returns the report's path.
pub fn compare_report(model: &Model, exps: &[Experiment], replay: Replay, dir: &Path) -> Result<String, ReportError> {
    compare_body(vec![Variant::new("model".into(), AFTER, model, replay)], exps, dir)
}

fn model_label(model: &Model) -> String {
    let effects: Vec<&str> = model.effect_ids().iter().map(|e| e.as_str()).collect();
    format!("{} [{}]", model.name, effects.join(", "))
}

fn compare_body(variants: Vec<Variant>, exps: &[Experiment], dir: &Path) -> Result<String, ReportError> {
    let mut body = String::new();
    let _ = write!(body, "<h1>crowntwin compare</h1>{}", logs_html(exps));
    let _ = write!(
        body,
        "<p><b>Model:</b> {} (replayed, not fitted).</p>",
        esc(&model_label(variants[0].model))
    );
    body.push_str(&split_html());
    body.push_str(&errors_html(&variants));
    body.push_str("<h2>Model parameters</h2>");
    body.push_str(&model_params_html(variants[0].model));
    let json = serde_json::json!({ "model": model_label(variants[0].model), "metrics": &variants[0].metrics });
    finish(&variants, exps, dir, "crowntwin compare", body, json)
}

fn finish(
    variants: &[Variant],
    exps: &[Experiment],
    dir: &Path,
    title: &str,
    mut body: String,
    json: serde_json::Value,
) -> Result<String, ReportError> {
    std::fs::create_dir_all(dir).map_err(|cause| ReportError::Io {
        path: dir.to_path_buf(),
        cause,
    })?;
    let jobs = figure_jobs(variants, exps);
    let rendered: Vec<Result<(), ReportError>> = jobs
        .par_iter()
        .map(|j| {
            let p = dir.join(&j.file);
            let panels: Vec<Panel> = j
                .panels
                .iter()
                .map(|op| Panel {
                    ylabel: op.ylabel.clone(),
                    series: op
                        .series
                        .iter()
                        .map(|s| (s.name.as_str(), s.x.as_slice(), s.y.as_slice(), s.color, s.points))
                        .collect(),
                })
                .collect();
            plots::stacked(&p, &j.title, &j.xlabel, &panels, j.panel_h).map_err(ReportError::Figure)
        })
        .collect();
    for r in rendered {
        r?;
    }
    body.push_str("<h2>Figures</h2>");
    let mut current = usize::MAX;
    for j in &jobs {
        if j.log != current {
            current = j.log;
            let _ = write!(body, "<h3>Log {}: {}</h3>", j.log + 1, esc(&short(&exps[j.log].name)));
        }
        let _ = write!(
            body,
            "<figure><img src=\"{f}\" alt=\"{c}\"><figcaption>{c}</figcaption></figure>",
            f = esc(&j.file),
            c = esc(&j.caption)
        );
    }
    let html = format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{CSS}</style></head>\
         <body>{body}<footer>Written by crowntwin {}. Residual = measured − model. Figures are PNG files beside this page; \
         every number is in metrics.json.</footer></body></html>\n",
        esc(title),
        env!("CARGO_PKG_VERSION")
    );
    let p = dir.join("report.html");
    crate::data::output::write_bytes(&p, html.as_bytes(), true).map_err(|e| ReportError::Io {
        path: p.clone(),
        cause: std::io::Error::other(e.to_string()),
    })?;
    let jp = dir.join("metrics.json");
    let text = serde_json::to_string(&json)?;
    crate::data::output::write_bytes(&jp, text.as_bytes(), true).map_err(|e| ReportError::Io {
        path: jp.clone(),
        cause: std::io::Error::other(e.to_string()),
    })?;
    Ok(p.display().to_string())
}
