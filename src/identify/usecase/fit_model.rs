//! Fit: a model's parameters estimated on logs (bounded Levenberg–Marquardt on the training
//! part of each log, [`crate::identify::fit`]), with the rules a fitted model passes before it
//! is kept:
//!
//! - it carries every log to its end (a fit whose model diverges on a log is refused), and its
//!   held-out RMS is finite on every channel;
//! - the logs hold enough training samples for the parameters freed
//!   ([`crate::identify::evidence::check_fit`]), checked before the work;
//! - it is never written over a log or the model it started from (the same file by identity,
//!   not by name), nor over an existing file unless asked: the output rule
//!   ([`crate::data::output::Policy`]), checked before the work and written atomically.
//!
//! [`fit_model`] fits a model in memory; [`fit_files`] is the command line's fit of a model
//! file on log files into another file, checked before the work; [`save_fitted`] is the save of
//! a fitted model under the same rule.

use super::{Divergence, check_divergence};
use crate::data::LoadError;
use crate::data::output::{OutputError, Policy};
use crate::identify::evidence::{self, NotEnoughData};
use crate::identify::fit::{self, FitOptions, FitResult};
use crate::identify::replay::{Experiment, N_OUT, OUT_CHANNELS, Prediction, out_name};
use crate::identify::{init, load_experiments_noted};
use crate::sim::model::{Model, ModelError, ParamRef, Section};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Which parameters a fit frees, and from which start.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum FitParams {
    /// The model's identifiable parameters ([`fit::default_params`]: core mass and gas volume,
    /// the effects' fitted parameters, every custom term's parameters not pinned by its
    /// bounds), from a first guess out of the logs ([`init::initial_guess`]).
    #[default]
    Identifiable,
    /// The parameters named (`core.mass`, `lugre.fc`, `term.a`), from the model's values.
    Named(Vec<String>),
    /// Only the custom terms' parameters not pinned by their bounds, from the model's values.
    CustomTerms,
}

/// Why a fit was not made or not kept.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// A parameter name does not name a parameter of the model.
    #[error(transparent)]
    Param(ModelError),
    /// A log cannot be read or prepared for replay.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The model file cannot be read or written.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The output is an input (a log or the starting model), exists without `force`, or
    /// cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The logs are too short for the parameters freed.
    #[error(transparent)]
    NotEnoughData(#[from] NotEnoughData),
    /// The fitted model diverges on a log.
    #[error("the fit did not converge{}", not_written(out))]
    NotConverged {
        /// The file the fitted model was for, not written.
        out: Option<PathBuf>,
        /// Where it diverges.
        #[source]
        source: Divergence,
    },
    /// The fitted model ran to the end of the logs, but its held-out error is not finite.
    #[error("the fitted model diverges on these logs (held-out RMS {rms:?}){}", not_written(out))]
    HeldoutNotFinite {
        /// Held-out RMS per output channel ([`OUT_CHANNELS`] order).
        rms: [f64; N_OUT],
        /// The file the fitted model was for, not written.
        out: Option<PathBuf>,
    },
}

fn not_written(out: &Option<PathBuf>) -> String {
    out.as_ref()
        .map(|p| format!("; {} not written", p.display()))
        .unwrap_or_default()
}

impl FitError {
    /// The same refusal, naming `out` as the file not written.
    fn for_file(self, out: &Path) -> FitError {
        match self {
            FitError::NotConverged { mut source, .. } => {
                source.model = out.display().to_string();
                FitError::NotConverged {
                    out: Some(out.to_path_buf()),
                    source,
                }
            }
            FitError::HeldoutNotFinite { rms, .. } => FitError::HeldoutNotFinite {
                rms,
                out: Some(out.to_path_buf()),
            },
            e => e,
        }
    }
}

/// A fitted model that passed the rules: its estimates and its held-out error.
#[derive(Debug, Clone, Serialize)]
pub struct FittedModel {
    /// Estimates, correlations, warnings, iterations; the fitted model in `fit.model`.
    pub fit: FitResult,
    /// Held-out RMS per output channel, keyed by channel name (log units; NaN, as JSON null,
    /// where no log has the channel).
    pub heldout_rms: BTreeMap<String, f64>,
    /// Normalised held-out cost (mean squared residual in sensor-noise units).
    pub heldout_normalised_mse: f64,
    /// Wall time of the fit and its checks, s.
    pub wall_seconds: f64,
    /// The fitted model's prediction of each log.
    #[serde(skip)]
    pub preds: Vec<Prediction>,
    /// Where the fitted model was written, when it was.
    #[serde(skip)]
    pub saved: Option<PathBuf>,
    /// What the user must know about the logs fitted together (they disagree on the rig,
    /// [`crate::identify::load_experiments_noted`]).
    #[serde(skip)]
    pub notes: Vec<String>,
}

impl FittedModel {
    /// Held-out RMS per output channel in [`OUT_CHANNELS`] order.
    pub fn heldout_rms_array(&self) -> [f64; N_OUT] {
        std::array::from_fn(|k| self.heldout_rms.get(out_name(k)).copied().unwrap_or(f64::NAN))
    }
}

/// The parameters `which` selects for `model`, and whether they start from a first guess out
/// of the logs ([`FitParams::Identifiable`]).
fn select(model: &Model, which: &FitParams) -> Result<(Vec<ParamRef>, bool), FitError> {
    let default = fit::default_params(model);
    match which {
        FitParams::Identifiable => Ok((default, true)),
        FitParams::Named(names) if names.is_empty() => select(model, &FitParams::Identifiable),
        FitParams::Named(names) => Ok((
            names
                .iter()
                .map(|p| model.param_ref(p))
                .collect::<Result<_, _>>()
                .map_err(FitError::Param)?,
            false,
        )),
        FitParams::CustomTerms => Ok((
            default
                .into_iter()
                .filter(|p| matches!(p.section, Section::Custom(_)))
                .collect(),
            false,
        )),
    }
}

/// Fits `which` parameters of `model` to `exps`; `progress` is called with each iteration and
/// its cost. Logs too short for the parameters are refused before the work; the fitted model
/// is refused when it diverges on a log or its held-out error is not finite.
pub fn fit_model(
    model: &Model,
    exps: &[Experiment],
    which: &FitParams,
    progress: impl FnMut(usize, f64),
) -> Result<FittedModel, FitError> {
    let mut model = model.clone();
    let mut opts = FitOptions::for_model(&model);
    let (params, guess) = select(&model, which)?;
    opts.params = params;
    evidence::check_fit(exps, &opts)?;
    if guess {
        init::initial_guess(&mut model, exps);
    }
    let t0 = std::time::Instant::now();
    let res = fit::fit(&model, exps, &opts, progress);
    let preds = fit::predict_all(&res.model, exps, &opts);
    // The fitted model must carry every log to its end.
    let name = format!("{} (fitted)", res.model.name);
    check_divergence(&name, exps, &preds).map_err(|source| FitError::NotConverged { out: None, source })?;
    let (rms, norm) = fit::heldout_rms(exps, &preds, &opts);
    if rms.iter().any(|r| !r.is_finite()) {
        return Err(FitError::HeldoutNotFinite { rms, out: None });
    }
    Ok(FittedModel {
        fit: res,
        heldout_rms: (0..OUT_CHANNELS.len())
            .map(|k| (out_name(k).to_string(), rms[k]))
            .collect(),
        heldout_normalised_mse: norm,
        wall_seconds: t0.elapsed().as_secs_f64(),
        preds,
        saved: None,
        notes: Vec::new(),
    })
}

/// Writes the fitted model `model` to `out` under the output rule `policy` (made from the
/// inputs: the logs and the model file it started from, which are never written over; an
/// existing file replaced only with `force`), atomically.
pub fn save_fitted(model: &Model, policy: &Policy, out: &Path) -> Result<(), FitError> {
    policy.write(out, model.to_toml().as_bytes())?;
    Ok(())
}

/// Fits the model file `model_path` to the log files `logs` ([`fit_model`]) and writes the
/// fitted model to `out`. `out` is checked before the work: never a log or the starting model,
/// an existing file only with `force`, its folder writable.
pub fn fit_files(
    logs: &[PathBuf],
    model_path: &Path,
    which: &FitParams,
    out: &Path,
    force: bool,
    progress: impl FnMut(usize, f64),
) -> Result<FittedModel, FitError> {
    let policy = Policy::new(logs.iter().map(PathBuf::as_path).chain([model_path]), force);
    policy.file(out)?;
    let (exps, notes) = load_experiments_noted(logs)?;
    let model = Model::load(model_path)?;
    let mut fitted = fit_model(&model, &exps, which, progress).map_err(|e| e.for_file(out))?;
    save_fitted(&fitted.fit.model, &policy, out)?;
    fitted.saved = Some(out.to_path_buf());
    fitted.notes = notes;
    Ok(fitted)
}

impl fmt::Display for FittedModel {
    /// Each estimate with its standard error (flagged when it ended on its bound), the
    /// warnings, the held-out RMS per channel, the iterations, the wall time and the file
    /// written.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", crate::identify::explain::EstimatesText(&self.fit))?;
        for (k, r) in self.heldout_rms_array().iter().enumerate() {
            writeln!(f, "held-out RMS {:<18} {:.4}", out_name(k), r)?;
        }
        write!(f, "{} iterations, {:.1} s", self.fit.iterations, self.wall_seconds)?;
        if let Some(p) = &self.saved {
            write!(f, "; wrote {}", p.display())?;
        }
        writeln!(f)
    }
}
