//! Compare: logs replayed through a model without fitting, and where it fails — per output
//! channel RMS, NRMSE fit %, bias and max error on the held-out part and the training part,
//! by regime, the residuals' whiteness and spectra ([`crate::identify::metrics`]). A model
//! that diverges on a log is an error, never a table of what came before it or of NaN; logs
//! with too few held-out samples for the figures are refused
//! ([`crate::identify::evidence::check_heldout`]). The report's folder follows the output rule
//! ([`crate::data::output::Policy`]): checked before the work, never holding an input, new or
//! empty unless `force`.

use super::{Divergence, check_divergence};
use crate::data::LoadError;
use crate::data::output::{OutputError, Policy};
use crate::identify::evidence::{self, NotEnoughData};
use crate::identify::metrics::{self, Metrics, MetricsOptions, SegmentMetrics};
use crate::identify::replay::{Experiment, N_OUT, out_name};
use crate::identify::report::{self, ReportError};
use crate::identify::{fit, load_experiments_noted};
use crate::sim::model::{Model, ModelError};
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a comparison was not made.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The model file cannot be used.
    #[error("cannot use the model")]
    Model(#[source] ModelError),
    /// A log cannot be read or prepared for replay.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The model diverges on a log.
    #[error(transparent)]
    Diverged(#[from] Divergence),
    /// The model ran to the end of the logs but its held-out error is not finite.
    #[error("model {model} diverges on these logs: no finite held-out error to report")]
    HeldoutNotFinite {
        /// The model (its file, or its name).
        model: String,
    },
    /// The logs are too short for held-out figures.
    #[error(transparent)]
    NotEnoughData(#[from] NotEnoughData),
    /// The report's folder is refused by the output rule or cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The HTML report could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// The model compared.
#[derive(Debug, Clone, Serialize)]
pub struct ModelInfo {
    /// Its name.
    pub name: String,
    /// Its file, when it came from one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Its effect ids.
    pub effects: Vec<String>,
}

/// A model compared with logs.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// The model.
    pub model: ModelInfo,
    /// The logs' names.
    pub logs: Vec<String>,
    /// How each log's replay starts: at rest, or in the motion its first samples show.
    pub starts: Vec<crate::identify::replay::LogStart>,
    /// Every metric.
    pub metrics: Metrics,
    /// The HTML report written, when one was asked for.
    #[serde(skip)]
    pub report: Option<String>,
    /// What the user must know about the logs compared together (they disagree on the rig,
    /// [`crate::identify::load_experiments_noted`]).
    #[serde(skip)]
    pub notes: Vec<String>,
}

/// Replays `exps` through `model` (from the file `model_file`, when it came from one) and
/// measures where it fails; writes `report.html` with its figures into `report_dir` if given.
pub fn compare(
    model: &Model,
    model_file: Option<&Path>,
    exps: &[Experiment],
    report_dir: Option<&Path>,
) -> Result<Comparison, CompareError> {
    let label = model_file.map_or_else(|| model.name.clone(), |p| p.display().to_string());
    let opts = fit::FitOptions::for_model(model);
    evidence::check_heldout(exps, &opts)?;
    let preds = fit::predict_all(model, exps, &opts);
    check_divergence(&label, exps, &preds)?;
    let m = metrics::analyse(exps, &preds, &opts, &MetricsOptions::default());
    if let Some(h) = m.pooled_segment("heldout")
        && h.channels.values().any(|e| !e.rms.is_finite())
    {
        return Err(CompareError::HeldoutNotFinite { model: label });
    }
    let report = match report_dir {
        Some(dir) => Some(report::compare_report(
            model,
            exps,
            report::Replay {
                preds,
                metrics: m.clone(),
            },
            dir,
        )?),
        None => None,
    };
    Ok(Comparison {
        model: ModelInfo {
            name: model.name.clone(),
            file: model_file.map(|p| p.display().to_string()),
            effects: model.effect_ids().iter().map(|e| e.as_str().to_string()).collect(),
        },
        logs: exps.iter().map(|e| e.name.clone()).collect(),
        starts: crate::identify::replay::log_starts(exps),
        metrics: m,
        report,
        notes: Vec::new(),
    })
}

/// [`compare`] of the model file `model_path` on the log files `logs`; the report's folder
/// `report_dir`, if given, is checked first under the output rule (`force`: write into an
/// existing non-empty folder).
pub fn compare_files(
    logs: &[PathBuf],
    model_path: &Path,
    report_dir: Option<&Path>,
    force: bool,
) -> Result<Comparison, CompareError> {
    if let Some(dir) = report_dir {
        Policy::new(logs.iter().map(PathBuf::as_path).chain([model_path]), force).folder(dir)?;
    }
    let model = Model::load(model_path).map_err(CompareError::Model)?;
    let (exps, notes) = load_experiments_noted(logs)?;
    let mut c = compare(&model, Some(model_path), &exps, report_dir)?;
    c.notes = notes;
    Ok(c)
}

fn segment_table(f: &mut fmt::Formatter<'_>, s: &SegmentMetrics) -> fmt::Result {
    writeln!(f, "{} ({} samples, {:.1} s):", s.segment, s.samples, s.duration_s)?;
    writeln!(
        f,
        "  {:<18} {:>12} {:>8} {:>12} {:>12}",
        "channel", "RMS", "fit %", "bias", "max |e|"
    )?;
    for ch in (0..N_OUT).map(out_name) {
        if let Some(e) = s.channels.get(ch) {
            writeln!(
                f,
                "  {:<18} {:>12.5} {:>8.1} {:>12.5} {:>12.5}",
                ch, e.rms, e.fit_pct, e.bias, e.max_abs
            )?;
        }
    }
    Ok(())
}

impl fmt::Display for Comparison {
    /// The held-out and training tables per channel, the held-out error by regime, the
    /// residuals' whiteness per log, and the report written.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.metrics;
        writeln!(
            f,
            "model {} [{}], {} log(s), replayed without fitting",
            self.model.name,
            self.model.effects.join(", "),
            self.logs.len()
        )?;
        crate::identify::replay::fmt_starts(f, &self.starts)?;
        for seg in ["heldout", "training"] {
            if let Some(s) = m.pooled_segment(seg) {
                segment_table(f, s)?;
            }
        }
        if let Some(h) = m.pooled_segment("heldout") {
            writeln!(f, "held-out by regime, RMS (fit %):")?;
            let chans: Vec<&str> = (0..N_OUT)
                .map(out_name)
                .filter(|c| h.channels.contains_key(*c))
                .collect();
            let mut head = format!("  {:<30} {:>7}", "regime", "samples");
            for ch in &chans {
                head.push_str(&format!(" {ch:>22}"));
            }
            writeln!(f, "{head}")?;
            for r in &h.regimes {
                let mut line = format!("  {:<30} {:>7}", r.name, r.samples);
                for ch in &chans {
                    let cell = r
                        .channels
                        .get(*ch)
                        .map_or("-".to_string(), |e| format!("{:.4} ({:.0})", e.rms, e.fit_pct));
                    line.push_str(&format!(" {cell:>22}"));
                }
                writeln!(f, "{line}")?;
            }
        }
        for e in &m.experiments {
            let Some(r) = &e.residuals else { continue };
            writeln!(f, "whiteness (held-out) of {}:", e.name)?;
            for c in &r.channels {
                let peak = c
                    .spectrum
                    .peaks
                    .first()
                    .map_or("-".to_string(), |p| format!("{:.2} Hz", p.freq_hz));
                writeln!(
                    f,
                    "  {:<18} ACF outside 99 % band {:>5.1} %, top residual peak {}",
                    c.channel,
                    100.0 * c.autocorrelation.outside_fraction,
                    peak
                )?;
            }
        }
        if let Some(file) = &self.report {
            writeln!(f, "wrote {file}")?;
        }
        Ok(())
    }
}
