//! Diagnose: the physical effect a model is missing, found on logs
//! ([`crate::identify::diagnose`]), from a start chosen as effect ids (values guessed from the
//! logs) or a whole model (its values and custom effects, refitted). The diagnosis's text view
//! is `Display` on [`Diagnosed`]; its JSON view is the [`Diagnosis`] itself. Logs too short
//! for the block test are refused (`identify::evidence::check_diagnose`), and a verdict of
//! "nothing missing" says what size of effect the test could have seen
//! ([`crate::identify::evidence::Power`]). The report's folder follows the output rule
//! ([`crate::data::output::Policy`]).

use crate::data::LoadError;
use crate::data::output::{OutputError, Policy};
use crate::identify::diagnose::{self, DiagnoseError, DiagnoseOptions, Diagnosis};
use crate::identify::replay::Experiment;
use crate::identify::report::{self, ReportError};
use crate::sim::effects::{self, EffectId};
use crate::sim::model::{Model, ModelError};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a diagnosis was not made.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseRunError {
    /// The starting effects do not parse.
    #[error(transparent)]
    Effects(#[from] crate::sim::effects::UnknownEffect),
    /// The starting model file cannot be used.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A log cannot be read or prepared for replay.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The diagnosis could not start.
    #[error(transparent)]
    Diagnose(#[from] DiagnoseError),
    /// The report's folder is refused by the output rule or cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The HTML report could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// Where a diagnosis starts.
#[derive(Debug, Clone)]
pub enum DiagnoseStart {
    /// These effects on the core model, their values guessed from the logs.
    Effects(Vec<EffectId>),
    /// This model as it is (its values and custom effects), refitted first.
    Model(Model),
}

impl DiagnoseStart {
    /// The command line's start: the model file `model` if given, else the comma-separated
    /// effect ids `effects` (none: the core model).
    pub fn from_args(effects: &str, model: Option<&Path>) -> Result<DiagnoseStart, DiagnoseRunError> {
        let ids = effects::parse_list(effects).map_err(DiagnoseRunError::Effects)?;
        Ok(match model {
            Some(p) => DiagnoseStart::Model(Model::load(p)?),
            None => DiagnoseStart::Effects(ids),
        })
    }

    /// The start for a model being edited: its effect ids (values guessed from the logs) when
    /// it has no custom terms, else the whole model, custom terms and all.
    pub fn of_model(model: &Model) -> DiagnoseStart {
        if model.custom.is_empty() {
            DiagnoseStart::Effects(model.effect_ids())
        } else {
            DiagnoseStart::Model(model.clone())
        }
    }
}

/// A diagnosis, with the report written for it.
#[derive(Debug)]
pub struct Diagnosed {
    /// The diagnosis.
    pub diagnosis: Diagnosis,
    /// The HTML report written, when one was asked for.
    pub report: Option<String>,
    /// What the user must know about the logs diagnosed together (they disagree on the rig,
    /// [`crate::identify::load_experiments_noted`]).
    pub notes: Vec<String>,
    /// How each log's replay starts: at rest, or in the motion its first samples show.
    pub starts: Vec<crate::identify::replay::LogStart>,
}

impl Serialize for Diagnosed {
    /// The diagnosis and how each log's replay starts (the report's file is in the text view
    /// only).
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct View<'a> {
            #[serde(flatten)]
            diagnosis: &'a Diagnosis,
            starts: &'a [crate::identify::replay::LogStart],
        }
        View {
            diagnosis: &self.diagnosis,
            starts: &self.starts,
        }
        .serialize(s)
    }
}

/// Diagnoses `exps` from `start` with `opts`; `progress(message)` reports; writes
/// `report.html` with its figures into `report_dir` if given.
pub fn diagnose_logs(
    exps: &[Experiment],
    start: DiagnoseStart,
    opts: &DiagnoseOptions,
    progress: &(dyn Fn(&str) + Sync),
    report_dir: Option<&Path>,
) -> Result<Diagnosed, DiagnoseRunError> {
    let diagnosis = match start {
        DiagnoseStart::Model(m) => diagnose::diagnose_model(exps, m, progress, opts)?,
        DiagnoseStart::Effects(ids) => diagnose::diagnose_with(exps, &ids, progress, opts)?,
    };
    let report = match report_dir {
        Some(dir) => {
            let replays = report::diagnosis_models(&diagnosis)
                .par_iter()
                .map(|m| super::replay_for_report(m, exps))
                .collect();
            Some(report::diagnosis_report(&diagnosis, exps, replays, dir)?)
        }
        None => None,
    };
    Ok(Diagnosed {
        diagnosis,
        report,
        notes: Vec::new(),
        starts: crate::identify::replay::log_starts(exps),
    })
}

/// The command line's diagnosis: the report's folder `report_dir` checked first under the
/// output rule (never holding a log or the model; `force`: an existing non-empty folder), the
/// start from `effects` or the model file `model` ([`DiagnoseStart::from_args`]), the log
/// files `logs` loaded, then [`diagnose_logs`].
pub fn diagnose_files(
    logs: &[PathBuf],
    effects: &str,
    model: Option<&Path>,
    opts: &DiagnoseOptions,
    progress: &(dyn Fn(&str) + Sync),
    report_dir: Option<&Path>,
    force: bool,
) -> Result<Diagnosed, DiagnoseRunError> {
    if let Some(dir) = report_dir {
        Policy::new(logs.iter().map(PathBuf::as_path).chain(model), force).folder(dir)?;
    }
    let start = DiagnoseStart::from_args(effects, model)?;
    let (exps, notes) = crate::identify::load_experiments_noted(logs)?;
    let mut d = diagnose_logs(&exps, start, opts, progress, report_dir)?;
    d.notes = notes;
    Ok(d)
}

impl fmt::Display for Diagnosed {
    /// The report written, then the diagnosis ([`Diagnosis`]'s text view,
    /// [`crate::identify::explain`], the same text the HMI's evidence view reads).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.report {
            writeln!(f, "wrote {file}")?;
        }
        crate::identify::replay::fmt_starts(f, &self.starts)?;
        writeln!(f, "{}", self.diagnosis)
    }
}
