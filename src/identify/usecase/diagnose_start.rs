//! Diagnose: the physical effect a model is missing, found on logs
//! ([`crate::identify::diagnose`]), from a start chosen as effect ids (values guessed from the
//! logs) or a whole model (its values and custom effects, refitted). The diagnosis's text view
//! is `Display` on [`Diagnosed`]; its JSON view is the [`Diagnosis`] itself. Logs too short
//! for the block test are refused (`identify::evidence::check_diagnose`), and a verdict of
//! "nothing missing" says what size of effect the test could have seen
//! ([`crate::identify::evidence::Power`]). The report's folder follows the output rule
//! ([`crate::data::output::Policy`]).

use super::fmt_rms;
use crate::data::LoadError;
use crate::data::output::{OutputError, Policy};
use crate::identify::diagnose::{self, DiagnoseError, DiagnoseOptions, Diagnosis};
use crate::identify::discover::Unexplained;
use crate::identify::replay::Experiment;
use crate::identify::report::{self, ReportError};
use crate::sim::effects::{self, EffectId};
use crate::sim::model::{Model, ModelError};
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a diagnosis was not made.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseRunError {
    /// The starting effects do not parse.
    #[error("{0}")]
    Effects(String),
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
}

impl Serialize for Diagnosed {
    /// The diagnosis (the report's file is in the text view only).
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.diagnosis.serialize(s)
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
        Some(dir) => Some(report::diagnosis_report(&diagnosis, exps, dir)?),
        None => None,
    };
    Ok(Diagnosed {
        diagnosis,
        report,
        notes: Vec::new(),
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

fn names(v: &[EffectId]) -> String {
    v.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ")
}

impl fmt::Display for Diagnosed {
    /// The report written, then the diagnosis ([`Diagnosis`]'s text view).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.report {
            writeln!(f, "wrote {file}")?;
        }
        write!(f, "{}", self.diagnosis)
    }
}

impl fmt::Display for Diagnosis {
    /// The start, the baseline, every round's candidates ranked, the evidence for each effect
    /// added, the verdict and the final model.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = self;
        writeln!(f, "start: {}", names(&d.start_effects))?;
        writeln!(f, "baseline held-out RMS: {}", fmt_rms(&d.baseline.heldout_rms))?;
        for (i, r) in d.rounds.iter().enumerate() {
            writeln!(
                f,
                "round {}: model [{}], held-out cost {:.3}",
                i + 1,
                names(&r.effects),
                r.heldout_cost
            )?;
            for c in &r.candidates {
                writeln!(
                    f,
                    "  {:<22} cost {:>8.3}  gain {:>6.1} %  per channel {:>6.1} %  t {:>6.1}  {}  {}",
                    c.effect.as_str(),
                    c.heldout_cost,
                    100.0 * c.gain,
                    100.0 * c.channel_gain,
                    c.t_stat,
                    if c.significant { "real" } else { "-" },
                    fmt_rms(&c.heldout_rms)
                )?;
            }
        }
        for ev in &d.evidence {
            writeln!(f, "evidence for {} ({}):", ev.effect, ev.signature)?;
            for m in ev.metrics.iter().take(3) {
                writeln!(
                    f,
                    "  {:<60} {:>10.4} -> {:>10.4} ({:.0} % removed)",
                    m.name,
                    m.before,
                    m.after,
                    100.0 * m.removed
                )?;
            }
        }
        // An empty verdict means "nothing of at least the size the test can see" only where
        // the blocks had the power to see it.
        let power = &d.verdict.power;
        if power.sufficient {
            writeln!(f, "missing: [{}]", names(&d.verdict.missing))?;
            if d.verdict.missing.is_empty() {
                writeln!(f, "  ({})", power.describe())?;
            }
        } else {
            writeln!(
                f,
                "missing: not enough data to tell (found: [{}]); {}",
                names(&d.verdict.missing),
                power.describe()
            )?;
        }
        if let Some(u) = &d.verdict.unexplained {
            if !u.structured && !power.sufficient {
                writeln!(f, "unexplained: not enough data to tell whether structure remains")?;
            } else {
                write!(f, "{u}")?;
            }
        }
        writeln!(
            f,
            "final model: [{}], held-out RMS: {}",
            names(&d.verdict.final_effects),
            fmt_rms(&d.verdict.final_heldout_rms)
        )?;
        writeln!(f, "wall time {:.1} s", d.wall_seconds)
    }
}

impl fmt::Display for Unexplained {
    /// The unexplained part of a verdict, in words: whether structure remains, the terms tried
    /// outside the vocabulary and the one proposed.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let u = self;
        if !u.structured {
            return writeln!(f, "unexplained: nothing structured remains beyond the sensors' noise");
        }
        writeln!(f, "residual structure: {}", u.signature)?;
        for t in &u.tried {
            writeln!(
                f,
                "  term {} {:<26} screened {:>8.3}  gain {:>7}  t {:>6}  {}",
                t.step,
                t.name,
                t.screened_gain,
                t.gain.map_or("-".into(), |g| format!("{:.1} %", 100.0 * g)),
                t.t_stat.map_or("-".into(), |t| format!("{t:.1}")),
                if t.significant { "real" } else { "" }
            )?;
        }
        if !u.significant {
            return writeln!(
                f,
                "unexplained: structured, but no term outside the vocabulary removes it on held-out data"
            );
        }
        for p in &u.terms {
            let params: Vec<String> = p
                .params
                .iter()
                .map(|(k, v)| format!("{k} = {v:.4} ± {:.4}", p.std_err.get(k).copied().unwrap_or(f64::NAN)))
                .collect();
            writeln!(
                f,
                "unexplained: significant; proposed {} term {}: {}  [{}]  (gain {:.0} %, t {:.1})",
                p.kind,
                p.name,
                p.expression,
                params.join(", "),
                100.0 * p.gain,
                p.t_stat
            )?;
        }
        if let Some(p) = &u.proposal {
            writeln!(f, "with the proposal, held-out RMS: {}", fmt_rms(&p.heldout_rms))?;
        }
        Ok(())
    }
}
