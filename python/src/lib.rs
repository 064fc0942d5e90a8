//! `crowntwin._native`: the crowntwin library for Python. The package `crowntwin`
//! (python/crowntwin/) wraps these functions into NumPy arrays and Python classes; every rule
//! (what a log, a model or a scene may hold, what an error says) is the library's.
//!
//! Arrays cross as bytes of native-endian f64 (NumPy's `tobytes` / `frombuffer`): no copy
//! through Python floats. Results that the command line prints with `--json` cross as the
//! same serde_json text, which the package turns into Python objects with `json.loads`.
//!
//! Long calls run on a worker thread with the GIL released; the calling thread checks for
//! signals every [`POLL`] and, on Ctrl-C, raises `KeyboardInterrupt` at once. The work stops
//! too: the simulations stepped here at their next step, the library's replays (compare, fit,
//! diagnose) through its cancel token within a replay step.

use crowntwin::cosim::{CoSim, Config, InputMode, OUTPUT_CHANNELS, vr};
use crowntwin::data::channels::{self, CHANNELS, N, TIME};
use crowntwin::data::csvlog::{Log, REQUIRED};
use crowntwin::data::{self, MAX_ABS_VALUE, MAX_TIME_S};
use crowntwin::identify::cancel;
use crowntwin::identify::fit::{self, FitOptions};
use crowntwin::identify::replay::{Experiment, OUT_CHANNELS};
use crowntwin::runtime::record::TRUTH_FIELDS;
use crowntwin::scene::Scene;
use crowntwin::sim::model::{Model, Section};
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

mod usecases;

pyo3::create_exception!(
    crowntwin,
    CrowntwinError,
    PyException,
    "An error of the crowntwin library (its message names what and where)."
);
pyo3::create_exception!(
    crowntwin,
    LogError,
    CrowntwinError,
    "A rig log cannot be read or replayed."
);
pyo3::create_exception!(
    crowntwin,
    ModelError,
    CrowntwinError,
    "A model, a parameter value or a custom effect is refused."
);
pyo3::create_exception!(crowntwin, SceneError, CrowntwinError, "A scene cannot be read or run.");
pyo3::create_exception!(
    crowntwin,
    SimulationError,
    CrowntwinError,
    "A simulation stopped: a diverging plant, a refused input."
);

/// How often a waiting call looks for Ctrl-C.
const POLL: Duration = Duration::from_millis(50);

/// The error's message and its causes, as the command line prints them (`a: b: c`): the
/// library's errors print their cause or return it as their source, never both, so each cause
/// appears once.
fn message(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

fn log_err(e: &dyn std::error::Error) -> PyErr {
    LogError::new_err(message(e))
}

fn model_err(e: impl std::fmt::Display) -> PyErr {
    ModelError::new_err(e.to_string())
}

/// Raised when the caller was interrupted: a flag the loops stepped here read, and the
/// library's cancel token, which stops a replay within its step (identify::cancel).
#[derive(Clone, Default)]
struct Stop(Arc<AtomicBool>, cancel::Token);

impl Stop {
    fn raised(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    fn raise(&self) {
        self.0.store(true, Ordering::Relaxed);
        self.1.cancel();
    }

    /// Runs library work that replays logs (predictions, fits, diagnoses) so that the token
    /// stops it: `KeyboardInterrupt` when it did.
    fn run<R: Send>(&self, work: impl FnOnce() -> R + Send) -> PyResult<R> {
        cancel::run(&self.1, 0, work).map_err(|_| interrupted())
    }
}

/// Runs `work` on a worker thread with the GIL released and waits for it, looking for
/// signals every [`POLL`]. On Ctrl-C (or any signal handler that raises) the stop flag is
/// raised and the exception returns at once; the worker's result, when it comes, is dropped.
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    work: impl FnOnce(Stop) -> PyResult<T> + Send + 'static,
) -> PyResult<T> {
    let stop = Stop::default();
    let (tx, rx) = mpsc::channel();
    let s = stop.clone();
    std::thread::Builder::new()
        .name("crowntwin-py".into())
        .spawn(move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(s)));
            let _ = tx.send(r);
        })
        .map_err(|e| CrowntwinError::new_err(format!("cannot start a worker thread: {e}")))?;
    py.detach(move || {
        loop {
            match rx.recv_timeout(POLL) {
                Ok(Ok(r)) => return r,
                Ok(Err(_)) => {
                    return Err(CrowntwinError::new_err(
                        "internal error: the library panicked (please report it with the inputs)",
                    ));
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(CrowntwinError::new_err(
                        "internal error: the worker thread ended without a result",
                    ));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        stop.raise();
                        return Err(e);
                    }
                }
            }
        }
    })
}

fn interrupted() -> PyErr {
    PyKeyboardInterrupt::new_err("interrupted")
}

// ---------------------------------------------------------------------------------------------
// Arrays

fn to_bytes<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyBytes> {
    let mut b = Vec::with_capacity(v.len() * 8);
    for x in v {
        b.extend_from_slice(&x.to_ne_bytes());
    }
    PyBytes::new(py, &b)
}

fn from_bytes(name: &str, b: &[u8]) -> PyResult<Vec<f64>> {
    if b.len() % 8 != 0 {
        return Err(PyValueError::new_err(format!(
            "{name}: {} bytes is not a whole number of float64 values",
            b.len()
        )));
    }
    Ok(b.chunks_exact(8)
        .map(|c| f64::from_ne_bytes(c.try_into().unwrap_or([0; 8])))
        .collect())
}

/// A log as the package's `Log` is built from: source, metadata, time, the present channels
/// with their unit and meaning, and the file's columns that are no channel.
fn log_dict<'py>(py: Python<'py>, log: &Log) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("source", &log.source)?;
    d.set_item(
        "meta",
        PyList::new(py, log.meta.iter().map(|(k, v)| (k.as_str(), v.as_str())))?,
    )?;
    d.set_item("t", to_bytes(py, &log.t))?;
    let cols = PyList::empty(py);
    for (i, c) in CHANNELS.iter().enumerate() {
        if let Some(v) = &log.cols[i] {
            cols.append((c.name, c.unit, c.description, to_bytes(py, v)))?;
        }
    }
    d.set_item("columns", cols)?;
    d.set_item("unknown", PyList::new(py, &log.unknown)?)?;
    Ok(d)
}

/// A rig log from arrays, with the rules a log file is held to (docs/rig.md §7): time finite,
/// strictly increasing, within ±[`MAX_TIME_S`]; every value finite and within ±[`MAX_ABS_VALUE`]
/// or NaN (not measured); the columns a log must have; every column as long as the time.
fn log_of_arrays(
    source: &str,
    meta: Vec<(String, String)>,
    t: Vec<f64>,
    cols: Vec<(String, Vec<f64>)>,
) -> PyResult<Log> {
    let bad = |m: String| LogError::new_err(format!("{source}: {m}"));
    if t.is_empty() {
        return Err(bad("no samples".into()));
    }
    let mut last = f64::NEG_INFINITY;
    for (k, &x) in t.iter().enumerate() {
        if !x.is_finite() || x.abs() > MAX_TIME_S {
            return Err(bad(format!(
                "{} at sample {k} is {x}: not a finite time within ±{MAX_TIME_S:e} s",
                TIME.name
            )));
        }
        if x <= last {
            return Err(bad(format!(
                "time goes backwards or repeats at sample {k}: {x} s after {last} s"
            )));
        }
        last = x;
    }
    let mut log = Log {
        source: source.to_string(),
        meta,
        t,
        cols: std::array::from_fn(|_| None),
        unknown: Vec::new(),
    };
    for (name, v) in cols {
        let Some(i) = channels::index_of(&name) else {
            let known: Vec<&str> = CHANNELS.iter().map(|c| c.name).collect();
            return Err(bad(format!(
                "'{name}' is no rig-log channel (known: {})",
                known.join(", ")
            )));
        };
        if v.len() != log.t.len() {
            return Err(bad(format!(
                "'{name}' has {} values for {} times",
                v.len(),
                log.t.len()
            )));
        }
        if let Some((k, x)) = v
            .iter()
            .enumerate()
            .find(|(_, x)| !x.is_nan() && !(x.is_finite() && x.abs() <= MAX_ABS_VALUE))
        {
            return Err(bad(format!(
                "{x} in '{name}' at t = {} s is beyond ±{MAX_ABS_VALUE:e} or not finite: not a rig measurement",
                log.t[k]
            )));
        }
        if log.cols[i].is_some() {
            return Err(bad(format!("'{name}' given twice")));
        }
        log.cols[i] = Some(v);
    }
    for req in REQUIRED {
        if req != TIME.name && channels::index_of(req).is_some_and(|i| log.cols[i].is_none()) {
            return Err(bad(format!("missing required column '{req}'")));
        }
    }
    Ok(log)
}

/// A log argument: a file's path, or a log built in Python (`Log` of the package, as a dict
/// `{source, meta, t, columns: {name: bytes}}`).
enum LogArg {
    Path(PathBuf),
    Arrays(Log),
}

impl<'a, 'py> FromPyObject<'a, 'py> for LogArg {
    type Error = PyErr;

    fn extract(ob: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(d) = ob.cast::<PyDict>() {
            let get = |k: &str| -> PyResult<Bound<'py, PyAny>> {
                d.get_item(k)?
                    .ok_or_else(|| PyValueError::new_err(format!("log dict without '{k}'")))
            };
            let source: String = get("source")?.extract()?;
            let meta: Vec<(String, String)> = get("meta")?.extract()?;
            let t = from_bytes("t", &get("t")?.extract::<Vec<u8>>()?)?;
            let mut cols = Vec::new();
            let c = get("columns")?;
            let c = c.cast::<PyDict>()?;
            for (k, v) in c.iter() {
                let name: String = k.extract()?;
                let b: Vec<u8> = v.extract()?;
                let v = from_bytes(&name, &b)?;
                cols.push((name, v));
            }
            return Ok(LogArg::Arrays(log_of_arrays(&source, meta, t, cols)?));
        }
        Ok(LogArg::Path(ob.extract()?))
    }
}

/// Logs prepared for replay, as `compare`, `fit` and `diagnose` load files: each replayable,
/// the same log never twice; with the notes a user must see (logs of different rigs).
fn experiments_noted(logs: Vec<LogArg>) -> PyResult<(Vec<Experiment>, Vec<String>)> {
    if logs.is_empty() {
        return Err(PyValueError::new_err("no logs given"));
    }
    let loaded = logs.into_iter().map(|a| match a {
        LogArg::Path(p) => data::load_replayable(&p),
        LogArg::Arrays(log) => data::check_replayable(&log).map(|_| log),
    });
    crowntwin::identify::prepare_experiments(loaded).map_err(|e| log_err(&e))
}

// ---------------------------------------------------------------------------------------------
// Logs

/// Reads a rig log: the PLC logger's CSV, a run's MCAP or a bridge recording (by extension).
#[pyfunction]
fn load_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let log = py.detach(|| data::load_log(&path)).map_err(|e| log_err(&e))?;
    log_dict(py, &log)
}

/// Checks a log built from arrays as a log file is checked, and gives it back as read.
#[pyfunction]
fn check_log<'py>(py: Python<'py>, log: LogArg) -> PyResult<Bound<'py, PyDict>> {
    match log {
        LogArg::Arrays(l) => log_dict(py, &l),
        LogArg::Path(p) => load_log(py, p),
    }
}

/// The rig-log channels: (name, unit, meaning), time first.
#[pyfunction]
fn channel_table() -> Vec<(&'static str, &'static str, &'static str)> {
    std::iter::once(&TIME)
        .chain(CHANNELS.iter())
        .map(|c| (c.name, c.unit, c.description))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Models

/// A plant model: the core, effects of the vocabulary and custom effects (docs/rig.md §3, §6).
#[pyclass(name = "Model", module = "crowntwin")]
#[derive(Clone)]
struct PyModel {
    model: Model,
}

#[pymethods]
impl PyModel {
    /// Parses model TOML (`file` names it in errors).
    #[staticmethod]
    #[pyo3(signature = (text, file = "<python>"))]
    fn parse(text: &str, file: &str) -> PyResult<PyModel> {
        Model::parse(text, file)
            .map(|model| PyModel { model })
            .map_err(|e| ModelError::new_err(message(&e)))
    }

    /// Reads a model file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyModel> {
        Model::load(&path)
            .map(|model| PyModel { model })
            .map_err(|e| ModelError::new_err(message(&e)))
    }

    /// The core with the given effects (ids of docs/rig.md §6), every parameter at its default.
    #[staticmethod]
    #[pyo3(signature = (name = "core", effects = Vec::new()))]
    fn new(name: &str, effects: Vec<String>) -> PyResult<PyModel> {
        let ids = effects
            .iter()
            .map(|e| e.parse::<crowntwin::sim::effects::EffectId>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(model_err)?;
        Model::new(name, &ids).map(|model| PyModel { model }).map_err(model_err)
    }

    /// The model as TOML ([`Model::parse`] reads back the same model).
    fn to_toml(&self) -> String {
        self.model.to_toml()
    }

    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }

    #[setter]
    fn set_name(&mut self, name: String) {
        self.model.name = name;
    }

    /// Effect ids of the vocabulary in the model.
    #[getter]
    fn effects(&self) -> Vec<String> {
        self.model.effect_ids().iter().map(|e| e.as_str().to_string()).collect()
    }

    /// Names of the custom effects.
    #[getter]
    fn custom(&self) -> Vec<String> {
        self.model.custom.iter().map(|c| c.name.clone()).collect()
    }

    /// Every parameter: (name, value SI, unit, min, max, description).
    fn params(&self) -> Vec<(String, f64, String, f64, f64, String)> {
        let m = &self.model;
        m.params()
            .into_iter()
            .filter_map(|r| {
                let info = m.param_info(r)?;
                let description = match (r.section, r.spec()) {
                    (Section::Custom(c), _) => {
                        let e = &m.custom[c];
                        format!("custom effect {}: {}", e.name, e.expression)
                    }
                    (_, Some(s)) => s.description.to_string(),
                    _ => String::new(),
                };
                Some((
                    info.name,
                    m.get(r).unwrap_or(f64::NAN),
                    info.unit,
                    info.min,
                    info.max,
                    description,
                ))
            })
            .collect()
    }

    /// A parameter's value, SI (`core.mass`, `lugre.fc`, `<custom>.<parameter>`).
    fn get(&self, name: &str) -> PyResult<f64> {
        let r = self.model.param_ref(name).map_err(model_err)?;
        self.model
            .get(r)
            .ok_or_else(|| ModelError::new_err(format!("{name}: not in the model")))
    }

    /// Sets a parameter (SI); refused out of its bounds or not finite.
    fn set(&mut self, name: &str, value: f64) -> PyResult<()> {
        let r = self.model.param_ref(name).map_err(model_err)?;
        self.model.set(r, value).map_err(model_err)
    }

    /// Adds an effect of the vocabulary at its defaults.
    fn add_effect(&mut self, id: &str) -> PyResult<()> {
        let e = id.parse().map_err(model_err)?;
        self.model.add_effect(e).map_err(model_err)
    }

    /// Removes an effect of the vocabulary.
    fn remove_effect(&mut self, id: &str) -> PyResult<()> {
        let e = id.parse().map_err(model_err)?;
        self.model.remove_effect(e);
        Ok(())
    }

    /// A copy with the custom effect `table` (a `[[custom]]` table as JSON: name, kind,
    /// expression, params, ...; docs/custom-effects.md) added, checked as a model file's.
    fn with_custom_json(&self, table: &str) -> PyResult<PyModel> {
        let v: serde_json::Value =
            serde_json::from_str(table).map_err(|e| ModelError::new_err(format!("custom effect: {e}")))?;
        let t = match json_to_toml(&v)? {
            toml::Value::Table(t) => t,
            _ => return Err(ModelError::new_err("custom effect: expected a table")),
        };
        let mut doc = toml::Table::new();
        doc.insert("custom".into(), toml::Value::Array(vec![toml::Value::Table(t)]));
        let text = toml::to_string(&doc).map_err(|e| ModelError::new_err(format!("custom effect: {e}")))?;
        self.with_custom_toml(&text)
    }

    /// A copy with the `[[custom]]` tables of `text` (TOML) added, checked as a model file's.
    fn with_custom_toml(&self, text: &str) -> PyResult<PyModel> {
        let whole = format!("{}\n{}\n", self.model.to_toml(), text);
        let name = format!("model {}", self.model.name);
        Model::parse(&whole, &name)
            .map(|model| PyModel { model })
            .map_err(|e| ModelError::new_err(message(&e)))
    }

    fn __repr__(&self) -> String {
        let mut s = format!("Model({:?}, effects={:?}", self.model.name, self.effects());
        if !self.model.custom.is_empty() {
            s.push_str(&format!(", custom={:?}", self.custom()));
        }
        s + ")"
    }
}

fn json_to_toml(v: &serde_json::Value) -> PyResult<toml::Value> {
    use serde_json::Value as J;
    Ok(match v {
        J::Null => return Err(ModelError::new_err("custom effect: None is not a TOML value")),
        J::Bool(b) => toml::Value::Boolean(*b),
        J::Number(n) => match n.as_i64() {
            Some(i) => toml::Value::Integer(i),
            None => toml::Value::Float(n.as_f64().unwrap_or(f64::NAN)),
        },
        J::String(s) => toml::Value::String(s.clone()),
        J::Array(a) => toml::Value::Array(a.iter().map(json_to_toml).collect::<PyResult<_>>()?),
        J::Object(o) => toml::Value::Table(
            o.iter()
                .map(|(k, v)| Ok((k.clone(), json_to_toml(v)?)))
                .collect::<PyResult<_>>()?,
        ),
    })
}

/// A model argument: a `Model`, or a model file's path (with the path, as the command line
/// names the model it loaded).
fn model_and_file(m: &Bound<'_, PyAny>) -> PyResult<(Model, Option<PathBuf>)> {
    if let Ok(pm) = m.cast::<PyModel>() {
        return Ok((pm.borrow().model.clone(), None));
    }
    let p: PathBuf = m.extract()?;
    let model = Model::load(&p).map_err(|e| ModelError::new_err(message(&e)))?;
    Ok((model, Some(p)))
}

fn model_of(m: &Bound<'_, PyAny>) -> PyResult<Model> {
    if let Ok(pm) = m.cast::<PyModel>() {
        return Ok(pm.borrow().model.clone());
    }
    let p: PathBuf = m.extract()?;
    Model::load(&p).map_err(|e| ModelError::new_err(message(&e)))
}

// ---------------------------------------------------------------------------------------------
// Runs

/// Outputs of [`simulate`] in order: the FMU's output channels, then the `/sim/truth` fields.
#[pyfunction]
fn simulate_outputs() -> Vec<(String, String)> {
    OUTPUT_CHANNELS
        .iter()
        .map(|&c| (CHANNELS[c].name.to_string(), CHANNELS[c].unit.to_string()))
        .chain(TRUTH_FIELDS.iter().map(|(n, u)| (format!("truth.{n}"), u.to_string())))
        .collect()
}

/// The plant of `model` driven by given inputs at the times `t` (the FMU's plant,
/// crowntwin::cosim): the inputs at t_k hold over [t_k, t_k+1) (the heave extrapolated by its
/// velocity and acceleration unless `hold`), the outputs are read at every t_k. `drive` is the
/// rack force (mode 0, N) or the motor's torque setpoint (mode 1, Nm). Returns the outputs of
/// [`simulate_outputs`] as arrays. With `at_end` the inputs at t_k apply over the step ending
/// at t_k instead (those at t_0 set the start up): the convention of `crowntwin fmu
/// --reference`'s input files.
#[pyfunction]
#[pyo3(signature = (model, t, heave, heave_vel, heave_acc, drive, mode, air_pressure_pa, stroke_m, internal_step, drive_inertia_kg, hold, at_end))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyAny>,
    t: Vec<u8>,
    heave: Vec<u8>,
    heave_vel: Vec<u8>,
    heave_acc: Vec<u8>,
    drive: Vec<u8>,
    mode: i32,
    air_pressure_pa: f64,
    stroke_m: f64,
    internal_step: f64,
    drive_inertia_kg: f64,
    hold: bool,
    at_end: bool,
) -> PyResult<Vec<Bound<'py, PyBytes>>> {
    let model = model_of(model)?;
    let t = from_bytes("t", &t)?;
    let inputs = [
        ("heave", from_bytes("heave", &heave)?),
        ("heave_vel", from_bytes("heave_vel", &heave_vel)?),
        ("heave_acc", from_bytes("heave_acc", &heave_acc)?),
        ("drive", from_bytes("drive", &drive)?),
    ];
    if t.is_empty() {
        return Err(PyValueError::new_err("t: no samples"));
    }
    for (name, v) in &inputs {
        if v.len() != t.len() {
            return Err(PyValueError::new_err(format!(
                "{name} has {} values for {} times",
                v.len(),
                t.len()
            )));
        }
    }
    if let Some(k) = (1..t.len()).find(|&k| !(t[k] > t[k - 1])) {
        return Err(PyValueError::new_err(format!(
            "t must increase: t[{k}] = {} after t[{}] = {}",
            t[k],
            k - 1,
            t[k - 1]
        )));
    }
    let mode = match mode {
        0 => InputMode::RackForce,
        1 => InputMode::TorqueSetpoint,
        m => {
            return Err(PyValueError::new_err(format!(
                "mode {m}: 0 (rack force) or 1 (torque setpoint)"
            )));
        }
    };
    let config = Config {
        internal_step_s: internal_step,
        air_pressure_pa,
        stroke_m,
        drive_inertia_kg,
        mode,
        hold_inputs: hold,
    };
    let cols = interruptible(py, move |stop| {
        let sim_err = |e: crowntwin::cosim::CoSimError| SimulationError::new_err(e.to_string());
        let mut c = CoSim::new(&model);
        // The set-up's bounds are the FMU's (its parameters setup.*, drive_inertia).
        for (r, v) in [
            (vr::AIR_PRESSURE, air_pressure_pa),
            (vr::STROKE, stroke_m),
            (vr::DRIVE_INERTIA, drive_inertia_kg),
        ] {
            c.set_real(r, v).map_err(sim_err)?;
        }
        c.set_config(config).map_err(sim_err)?;
        let drive_vr = if mode == InputMode::RackForce {
            vr::RACK
        } else {
            vr::TORQUE_SP
        };
        let set = |c: &mut CoSim, k: usize| -> PyResult<()> {
            for (r, (name, v)) in [vr::HEAVE, vr::HEAVE_VEL, vr::HEAVE_ACC, drive_vr]
                .into_iter()
                .zip(&inputs)
            {
                c.set_real(r, v[k])
                    .map_err(|e| SimulationError::new_err(format!("{name} at t = {} s: {e}", t[k])))?;
            }
            Ok(())
        };
        let n_out = OUTPUT_CHANNELS.len() + TRUTH_FIELDS.len();
        let mut cols: Vec<Vec<f64>> = (0..n_out).map(|_| Vec::with_capacity(t.len())).collect();
        let record = |c: &CoSim, cols: &mut Vec<Vec<f64>>| {
            let (ch, tr) = c.outputs();
            for (col, x) in cols.iter_mut().zip(ch.iter().chain(tr.iter())) {
                col.push(*x);
            }
        };
        set(&mut c, 0)?;
        c.initialize(t[0]).map_err(sim_err)?;
        record(&c, &mut cols);
        for k in 1..t.len() {
            if stop.raised() {
                return Err(interrupted());
            }
            if at_end {
                set(&mut c, k)?;
            }
            c.do_step(t[k - 1], t[k] - t[k - 1])
                .map_err(|e| SimulationError::new_err(format!("step to t = {} s: {e}", t[k])))?;
            record(&c, &mut cols);
            if !at_end {
                set(&mut c, k)?;
            }
        }
        Ok(cols)
    })?;
    Ok(cols.iter().map(|c| to_bytes(py, c)).collect())
}

/// Runs a scene (a file, or scene TOML text with `dir` for its relative paths) as
/// `crowntwin run` does, its rows kept: the rig log, the `/sim/truth` and `/control` topics
/// and the summary (as JSON text, summary.json's).
#[pyfunction]
#[pyo3(signature = (path = None, text = None, dir = None, seconds = None))]
fn run_scene<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    text: Option<String>,
    dir: Option<PathBuf>,
    seconds: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let scene_err = |e: &dyn std::error::Error| SceneError::new_err(message(e));
    let mut scene = match (&path, &text) {
        (Some(p), None) => Scene::load(p).map_err(|e| scene_err(&e))?,
        (None, Some(t)) => Scene::parse(t, "<python>", dir.as_deref()).map_err(|e| scene_err(&e))?,
        (None, None) => Scene::default_scene().map_err(|e| scene_err(&e))?,
        (Some(_), Some(_)) => return Err(PyValueError::new_err("give a scene's path or its text, not both")),
    };
    if let Some(s) = seconds {
        let max = crowntwin::runtime::MAX_KEPT_DURATION_S;
        if !(s.is_finite() && s > 0.0 && s <= max) {
            return Err(PyValueError::new_err(format!(
                "seconds = {s}: a run kept in memory lasts more than 0 and at most {max:e} s"
            )));
        }
        scene.file.scene.duration_s = s;
    }
    let d = scene.file.scene.duration_s;
    let max = crowntwin::runtime::MAX_KEPT_DURATION_S;
    if d > max {
        return Err(SceneError::new_err(format!(
            "scene.duration_s = {d} s: a run kept in memory lasts at most {max:e} s (run it with the command line to stream it)"
        )));
    }
    let out = interruptible(py, move |stop| {
        let r = crowntwin::runtime::run::run_scene(&scene, |_| {
            if stop.raised() {
                std::panic::resume_unwind(Box::new(Interrupted));
            }
        });
        r.map_err(|e| SceneError::new_err(message(&e)))
    })?;
    let d = PyDict::new(py);
    d.set_item("log", log_dict(py, &out.log)?)?;
    for (key, topic) in [("truth", &out.truth), ("control", &out.control)] {
        let td = PyDict::new(py);
        let t: Vec<f64> = topic.rows.iter().map(|(t, _)| *t).collect();
        td.set_item("t", to_bytes(py, &t))?;
        let cols = PyList::empty(py);
        for (j, (name, unit)) in topic.fields.iter().enumerate() {
            let v: Vec<f64> = topic
                .rows
                .iter()
                .map(|(_, r)| r.get(j).copied().unwrap_or(f64::NAN))
                .collect();
            cols.append((name.as_str(), unit.as_str(), to_bytes(py, &v)))?;
        }
        td.set_item("columns", cols)?;
        d.set_item(key, td)?;
    }
    let summary = serde_json::to_string(&out.summary).map_err(|e| CrowntwinError::new_err(e.to_string()))?;
    d.set_item("summary", summary)?;
    d.set_item("alarms", PyList::new(py, out.alarms.iter().map(|a| a.to_string()))?)?;
    Ok(d)
}

/// The payload a progress callback unwinds with when the caller was interrupted.
struct Interrupted;

/// Replays logs through a model as `compare` does (no fitting): per log its name, the sample
/// times and the model's outputs (hookload, air and fluid pressure, stroke, WOB) at them.
#[pyfunction]
fn replay<'py>(py: Python<'py>, model: &Bound<'py, PyAny>, logs: Vec<LogArg>) -> PyResult<Bound<'py, PyList>> {
    let model = model_of(model)?;
    let preds = interruptible(py, move |stop| {
        let (exps, _) = experiments_noted(logs)?;
        let opts = FitOptions::for_model(&model);
        let preds = stop.run(|| fit::predict_all(&model, &exps, &opts))?;
        Ok((exps, preds))
    })?;
    let (exps, preds) = preds;
    let out = PyList::empty(py);
    for (e, p) in exps.iter().zip(&preds) {
        let d = PyDict::new(py);
        d.set_item("name", &e.name)?;
        d.set_item("t", to_bytes(py, &e.t[..p.len.min(e.t.len())]))?;
        let cols = PyList::empty(py);
        for (k, &c) in OUT_CHANNELS.iter().enumerate() {
            cols.append((
                CHANNELS[c].name,
                CHANNELS[c].unit,
                to_bytes(py, &p.out[k][..p.len.min(p.out[k].len())]),
            ))?;
        }
        d.set_item("columns", cols)?;
        d.set_item("diverged", p.diverged)?;
        d.set_item("cause", p.cause.as_ref().map(|c| c.to_string()))?;
        out.append(d)?;
    }
    Ok(out)
}

/// The library's version (the crate's).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CrowntwinError", py.get_type::<CrowntwinError>())?;
    m.add("LogError", py.get_type::<LogError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("SceneError", py.get_type::<SceneError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add_class::<PyModel>()?;
    m.add_function(wrap_pyfunction!(load_log, m)?)?;
    m.add_function(wrap_pyfunction!(check_log, m)?)?;
    m.add_function(wrap_pyfunction!(channel_table, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_outputs, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(run_scene, m)?)?;
    m.add_function(wrap_pyfunction!(replay, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(usecases::compare, m)?)?;
    m.add_function(wrap_pyfunction!(usecases::fit, m)?)?;
    m.add_function(wrap_pyfunction!(usecases::diagnose, m)?)?;
    m.add("N_CHANNELS", N)?;
    Ok(())
}
