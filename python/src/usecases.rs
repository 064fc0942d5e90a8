//! `compare`, `fit` and `diagnose`: the library's use cases (crowntwin::identify::usecase),
//! their results serialised with serde_json exactly as the command line's `--json` prints
//! them, with the models they produce beside the text.

use super::{LogArg, PyModel, experiments_noted, interruptible, message};
use crate::{CrowntwinError, LogError, ModelError, SimulationError};
use crowntwin::identify::diagnose::DiagnoseOptions;
use crowntwin::identify::usecase::{self, CompareError, DiagnoseRunError, DiagnoseStart, FitError, FitParams};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde::Serialize;

fn json<T: Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| CrowntwinError::new_err(format!("cannot serialise the result: {e}")))
}

fn compare_err(e: CompareError) -> PyErr {
    let m = message(&e);
    match e {
        CompareError::Load(_) | CompareError::NotEnoughData(_) => LogError::new_err(m),
        CompareError::Model(_) => ModelError::new_err(m),
        CompareError::Diverged(_) | CompareError::HeldoutNotFinite { .. } => SimulationError::new_err(m),
        _ => CrowntwinError::new_err(m),
    }
}

fn fit_err(e: FitError) -> PyErr {
    let m = message(&e);
    match e {
        FitError::Load(_) | FitError::NotEnoughData(_) => LogError::new_err(m),
        FitError::Param(_) | FitError::Model(_) => ModelError::new_err(m),
        FitError::NotConverged { .. } | FitError::HeldoutNotFinite { .. } => SimulationError::new_err(m),
        _ => CrowntwinError::new_err(m),
    }
}

fn diagnose_err(e: DiagnoseRunError) -> PyErr {
    let m = message(&e);
    match e {
        DiagnoseRunError::Load(_) => LogError::new_err(m),
        DiagnoseRunError::Effects(_) | DiagnoseRunError::Model(_) => ModelError::new_err(m),
        _ => CrowntwinError::new_err(m),
    }
}

/// Replays logs through a model without fitting and measures where it fails. Returns
/// (`crowntwin compare --json`'s structure as JSON text, the notes on the logs).
#[pyfunction]
pub fn compare(py: Python<'_>, model: &Bound<'_, PyAny>, logs: Vec<LogArg>) -> PyResult<(String, Vec<String>)> {
    let (model, file) = super::model_and_file(model)?;
    interruptible(py, move |stop| {
        let (exps, notes) = experiments_noted(logs)?;
        let mut c = stop
            .run(|| usecase::compare(&model, file.as_deref(), &exps, None))?
            .map_err(compare_err)?;
        c.notes = notes.clone();
        Ok((json(&c)?, notes))
    })
}

/// Fits a model's parameters to logs (`params`: the names to free; None: the identifiable
/// ones from a first guess; "custom": the custom terms'), with the rules a fitted model must
/// pass. Returns (`crowntwin fit --json`'s structure as JSON text, the fitted model, the notes
/// on the logs).
#[pyfunction]
#[pyo3(signature = (model, logs, params = None, custom_only = false))]
pub fn fit(
    py: Python<'_>,
    model: &Bound<'_, PyAny>,
    logs: Vec<LogArg>,
    params: Option<Vec<String>>,
    custom_only: bool,
) -> PyResult<(String, PyModel, Vec<String>)> {
    let (model, _) = super::model_and_file(model)?;
    let which = match (params, custom_only) {
        (Some(_), true) => return Err(PyValueError::new_err("give params or custom_only, not both")),
        (Some(p), false) => FitParams::Named(p),
        (None, true) => FitParams::CustomTerms,
        (None, false) => FitParams::Identifiable,
    };
    interruptible(py, move |stop| {
        let (exps, notes) = experiments_noted(logs)?;
        let mut f = stop
            .run(|| usecase::fit_model(&model, &exps, &which, |_, _| {}))?
            .map_err(fit_err)?;
        f.notes = notes.clone();
        Ok((
            json(&f)?,
            PyModel {
                model: f.fit.model.clone(),
            },
            notes,
        ))
    })
}

/// Finds the effect a model is missing (`crowntwin diagnose --json`'s structure as JSON
/// text), from the effect ids `effects` or the model `model`; with the fitted starting model,
/// the final one and the notes on the logs.
#[pyfunction]
#[pyo3(signature = (logs, effects = None, model = None, discover = true))]
pub fn diagnose(
    py: Python<'_>,
    logs: Vec<LogArg>,
    effects: Option<Vec<String>>,
    model: Option<&Bound<'_, PyAny>>,
    discover: bool,
) -> PyResult<(String, PyModel, PyModel, Vec<String>)> {
    let start = match (effects, model) {
        (Some(_), Some(_)) => return Err(PyValueError::new_err("give effects or model, not both")),
        (_, Some(m)) => DiagnoseStart::Model(super::model_and_file(m)?.0),
        (e, None) => DiagnoseStart::from_args(&e.unwrap_or_default().join(","), None).map_err(diagnose_err)?,
    };
    let opts = DiagnoseOptions {
        discover,
        ..Default::default()
    };
    interruptible(py, move |stop| {
        let (exps, notes) = experiments_noted(logs)?;
        let mut d = stop
            .run(|| usecase::diagnose_logs(&exps, start, &opts, &|_| {}, None))?
            .map_err(diagnose_err)?;
        d.notes = notes.clone();
        let (a, b) = d.diagnosis.models.clone();
        Ok((json(&d)?, PyModel { model: a }, PyModel { model: b }, notes))
    })
}
