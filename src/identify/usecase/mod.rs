//! The identification use cases, each one function with a typed result whose text view is its
//! `Display` and whose JSON view is its `Serialize`; the command line and the HMI call the same
//! functions, so they follow the same rules and give the same errors.
//!
//! - [`compare`]: replay logs through a model without fitting and measure where it fails.
//! - [`fit_model`]: fit a model's parameters to logs, with the rules a fitted model must pass
//!   before it is kept: it carries every log to its end with a finite held-out error, and it
//!   is never written over the model it started from.
//! - [`diagnose_start`]: find the effect a model is missing, from a start chosen from
//!   effect ids or a model file.

pub mod compare;
pub mod diagnose_start;
pub mod fit_model;

pub use compare::{CompareError, Comparison, ModelInfo, compare, compare_files};
pub use diagnose_start::{DiagnoseRunError, DiagnoseStart, Diagnosed, diagnose_files, diagnose_logs};
pub use fit_model::{FitError, FitParams, FittedModel, fit_files, fit_model, save_fitted};

use crate::identify::fit::{self, FitOptions};
use crate::identify::metrics::{self, MetricsOptions};
use crate::identify::replay::{Experiment, Prediction};
use crate::identify::report::Replay;
use crate::sim::model::Model;
use crate::sim::plant::Diverged;

/// What a report shows of `model` on `exps` ([`Replay`]): its prediction over each whole log and
/// their metrics, with the model's default fit options (the split every report states).
pub fn replay_for_report(model: &Model, exps: &[Experiment]) -> Replay {
    let opts = FitOptions::for_model(model);
    let preds = fit::predict_all(model, exps, &opts);
    let metrics = metrics::analyse(exps, &preds, &opts, &MetricsOptions::default());
    Replay { preds, metrics }
}

/// A model whose replay of a log stopped short: the log, the time and the cause.
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "model {model} diverges on {log} at t = {at_s:.3} s (log time, after {samples_done} of {samples} samples){}",
    cause.as_ref().map(|c| format!(": {c}")).unwrap_or_default()
)]
pub struct Divergence {
    /// The model (its file, or its name).
    pub model: String,
    /// The log's name.
    pub log: String,
    /// Log time where the replay stopped, s.
    pub at_s: f64,
    /// Samples replayed.
    pub samples_done: usize,
    /// Samples of the log.
    pub samples: usize,
    /// Why the plant stopped, when it says.
    pub cause: Option<Diverged>,
}

/// `Err` for the first log on which the prediction stopped short (the model, named `model`,
/// diverged there).
pub fn check_divergence(model: &str, exps: &[Experiment], preds: &[Prediction]) -> Result<(), Divergence> {
    for (exp, pred) in exps.iter().zip(preds) {
        if pred.diverged {
            return Err(Divergence {
                model: model.to_string(),
                log: exp.name.clone(),
                at_s: exp.t.get(pred.len).or(exp.t.last()).copied().unwrap_or(f64::NAN),
                samples_done: pred.len,
                samples: exp.t.len(),
                cause: pred.cause.clone(),
            });
        }
    }
    Ok(())
}
