//! Model versus measurement: open a rig log, replay the model on it, tick effects and custom
//! terms, fit, diagnose, save the model, and keep the held-out RMS of every step. All the numbers
//! come from [`crate::identify`]; this module only runs it in background jobs and keeps the
//! results. The custom terms being edited are [`CustomEditor`]'s; the model under test is
//! [`Workbench::model`] (core and vocabulary effects) with the editor's ticked terms.

use super::custom_editor::{CustomEditor, describe_change};
use super::jobs::{Job, Poll, Reporter};
use crate::clock::{Clock, SystemClock};
use crate::data::csvlog::Log;
use crate::identify::diagnose::{ChannelRms, DiagnoseOptions, Diagnosis};
use crate::identify::fit::{self, FitOptions, FitResult};
use crate::identify::replay::{Experiment, N_OUT, Prediction, REPLAY_STEP_S, out_name, simulate};
use crate::sim::effects::EffectId;
use crate::sim::model::{Model, Section};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One step of the model-building history: which model, its held-out error.
#[derive(Debug, Clone, PartialEq)]
pub struct RmsStep {
    /// What was done or changed ("replay", "+ scored_rod", "edited scored_rod (a)", "fit",
    /// "diagnose round 2: + orifice", …).
    pub label: String,
    /// Effects of the model.
    pub effects: Vec<EffectId>,
    /// Names of the model's custom effects.
    pub custom: Vec<String>,
    /// Held-out RMS per output channel in `identify::replay::OUT_CHANNELS` order (log units;
    /// NaN where the log lacks the channel).
    pub rms: [f64; N_OUT],
    /// Normalised held-out cost (mean squared residual in sensor-noise units).
    pub cost: f64,
}

/// A loaded log, ready for replay.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The log.
    pub log: Arc<Log>,
    /// The log prepared for replay.
    pub exp: Arc<Experiment>,
}

/// What the model run on the log gave.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// The model.
    pub model: Model,
    /// Its prediction at the log's timestamps.
    pub pred: Arc<Prediction>,
    /// The history entry for it.
    pub step: RmsStep,
}

/// Fit outcome.
pub struct Fitted {
    /// Fit result (estimates, warnings).
    pub fit: FitResult,
    /// The fitted model evaluated.
    pub eval: Evaluated,
}

/// Diagnosis outcome.
pub struct Diagnosed {
    /// The diagnosis.
    pub diagnosis: Arc<Diagnosis>,
    /// Its final model evaluated.
    pub eval: Evaluated,
    /// History entries: baseline, each round.
    pub steps: Vec<RmsStep>,
}

fn rms_array(m: &ChannelRms) -> [f64; N_OUT] {
    std::array::from_fn(|k| m.get(out_name(k)).copied().unwrap_or(f64::NAN))
}

/// Loads a log and prepares it (background work).
pub fn load(path: &Path) -> Result<Loaded, String> {
    let log = crate::data::load_replayable(path).map_err(|e| e.to_string())?;
    let exp = Experiment::from_log(&log).map_err(|e| e.to_string())?;
    Ok(Loaded {
        log: Arc::new(log),
        exp: Arc::new(exp),
    })
}

/// Replays `model` on the experiment and scores it on the held-out part.
pub fn evaluate(model: &Model, exp: &Experiment, label: &str) -> Evaluated {
    let pred = simulate(model, exp, exp.t.len(), REPLAY_STEP_S);
    let opts = FitOptions::for_model(model);
    let (rms, cost) = fit::heldout_rms(std::slice::from_ref(exp), std::slice::from_ref(&pred), &opts);
    Evaluated {
        model: model.clone(),
        pred: Arc::new(pred),
        step: RmsStep {
            label: label.to_string(),
            effects: model.effect_ids(),
            custom: model.custom.iter().map(|c| c.name.clone()).collect(),
            rms,
            cost,
        },
    }
}

/// Which parameters a fit frees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FitScope {
    /// The model's identifiable parameters from a guess out of the log (as `crowntwin fit`
    /// does without `--params`): core mass and gas volume, the effects' and every custom
    /// term's parameters not pinned by its bounds.
    #[default]
    All,
    /// Only the custom terms' parameters (not pinned by their bounds), from the model's values
    /// (as `crowntwin fit --params term.a,…`).
    CustomOnly,
}

/// Fits the model (see [`FitScope`]) through the library's fit use case
/// ([`crate::identify::usecase::fit_model`], the one `crowntwin fit` calls), so it obeys the
/// same rules: logs too short for the parameters and a fitted model that diverges on the log or
/// has no finite held-out error are refused, the model unchanged. The history row is labelled
/// `label`. Stops, with "cancelled", when the job is cancelled.
pub fn run_fit(model: &Model, exp: &Experiment, scope: FitScope, label: &str, r: &Reporter) -> Result<Fitted, String> {
    use crate::identify::usecase::{self, FitParams};
    let exps = std::slice::from_ref(exp);
    let which = match scope {
        FitScope::All => FitParams::Identifiable,
        FitScope::CustomOnly => FitParams::CustomTerms,
    };
    let max_iter = FitOptions::for_model(model).max_iter;
    let max = max_iter.max(1) as f64;
    r.report(Some(0.0), "fitting");
    let fitted = crate::identify::cancel::run(r.token(), 0, || {
        usecase::fit_model(model, exps, &which, |it, cost| {
            r.report(
                Some((it as f64 / max).min(1.0)),
                format!("iteration {it} of at most {max_iter}, cost {cost:.4}"),
            );
        })
    })
    .map_err(|_| "cancelled".to_string())?
    .map_err(|e| format!("Fit refused: {}; the model is unchanged", error_chain(&e)))?;
    // The use case replayed the fitted model on the log to check it: that replay is the view's.
    let fitted_model = fitted.fit.model.clone();
    let pred = fitted.preds.into_iter().next().unwrap_or_else(|| {
        simulate(
            &fitted_model,
            exp,
            exp.t.len(),
            FitOptions::for_model(&fitted_model).step_s,
        )
    });
    let eval = Evaluated {
        step: RmsStep {
            label: label.to_string(),
            effects: fitted_model.effect_ids(),
            custom: fitted_model.custom.iter().map(|c| c.name.clone()).collect(),
            rms: std::array::from_fn(|k| fitted.heldout_rms.get(out_name(k)).copied().unwrap_or(f64::NAN)),
            cost: fitted.heldout_normalised_mse,
        },
        model: fitted_model,
        pred: Arc::new(pred),
    };
    Ok(Fitted { fit: fitted.fit, eval })
}

/// An error and its causes ("the fit did not converge: model … diverges on …"): the library's
/// errors print their cause or return it as their source, never both, so each appears once.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}

/// Diagnoses the log starting from `model`'s effects (as `crowntwin diagnose`), or, when it has
/// custom terms, from the whole model with them, through the library's diagnose use case
/// ([`crate::identify::usecase::diagnose_logs`]).
pub fn run_diagnose(model: &Model, exp: &Experiment, r: &Reporter) -> Result<Diagnosed, String> {
    run_diagnose_on(model, std::slice::from_ref(exp), r)
}

/// [`run_diagnose`] on several logs at once (as `crowntwin diagnose LOG LOG …`): the first is
/// the one on screen, whose replay of the final model the view shows. History rows of a
/// diagnosis over several logs say so ("on 2 logs"): their held-out figures are over all of them.
pub fn run_diagnose_on(model: &Model, exps: &[Experiment], r: &Reporter) -> Result<Diagnosed, String> {
    let exp = exps.first().ok_or("no log to diagnose")?;
    let report = |m: &str| r.report(None, m.to_string());
    // The library's diagnose use case, with the start the command line would take for this
    // model (`DiagnoseStart::of_model`).
    let start = crate::identify::usecase::DiagnoseStart::of_model(model);
    let d = crate::identify::cancel::run(r.token(), 0, || {
        crate::identify::usecase::diagnose_logs(exps, start, &DiagnoseOptions::default(), &report, None)
    })
    .map_err(|_| "cancelled".to_string())?
    .map_err(|e| error_chain(&e))?
    .diagnosis;
    let custom: Vec<String> = model.custom.iter().map(|c| c.name.clone()).collect();
    // The library's rows: the fitted start, then each effect added, naming what and why.
    let steps = d
        .steps()
        .into_iter()
        .map(|st| RmsStep {
            label: if exps.len() > 1 {
                format!("{} (on {} logs)", st.label, exps.len())
            } else {
                st.label
            },
            effects: st.effects,
            custom: custom.clone(),
            rms: rms_array(&st.heldout_rms),
            cost: st.heldout_cost,
        })
        .collect();
    r.report(None, "replaying the final model");
    let eval = crate::identify::cancel::run(r.token(), 0, || {
        evaluate(&d.models.1, exp, "diagnose: final model replayed")
    })
    .map_err(|_| "cancelled".to_string())?;
    Ok(Diagnosed {
        diagnosis: Arc::new(d),
        eval,
        steps,
    })
}

/// The workbench's state (UI side).
pub struct Workbench {
    /// Path typed or picked.
    pub path: String,
    /// Logs found under the usual folders.
    pub found: Vec<PathBuf>,
    /// The loaded log.
    pub loaded: Option<Loaded>,
    /// More logs *Diagnose* takes besides the loaded one (as `crowntwin diagnose LOG LOG …`),
    /// read when the diagnosis starts.
    pub also: Vec<PathBuf>,
    /// The model under test without its custom terms' edits: core and vocabulary effects (its
    /// `custom` is the editor's ticked terms as of the last replay, fit or diagnosis).
    pub model: Model,
    /// The custom terms being edited; the ticked ones are in the model under test.
    pub editor: CustomEditor,
    /// Which parameters *Fit* frees.
    pub fit_scope: FitScope,
    /// Where *Save model* writes.
    pub save_path: String,
    /// Model-file text pasted to import `[[custom]]` terms from.
    pub import_text: String,
    /// Its latest evaluation.
    pub eval: Option<Evaluated>,
    /// History of steps.
    pub history: Vec<RmsStep>,
    /// The last fit.
    pub fit: Option<FitResult>,
    /// The last diagnosis.
    pub diagnosis: Option<Arc<Diagnosis>>,
    /// The last error (shown, never a panic).
    pub error: Option<String>,
    /// A notice (e.g. what a job finished).
    pub notice: Option<String>,
    /// The clock jobs are timed by (the app's).
    pub clock: Arc<dyn Clock>,
    /// Wall time of the last finished job of each kind on each log, s: the estimate of the next.
    last_wall: std::collections::BTreeMap<(String, String), f64>,
    load_job: Option<Job<Result<Loaded, String>>>,
    eval_job: Option<Job<Evaluated>>,
    fit_job: Option<Job<Result<Fitted, String>>>,
    diag_job: Option<Job<Result<Diagnosed, String>>>,
    rerun: Option<String>,
}

/// A running job as the status bar shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Running {
    /// What it is ("fit", "diagnose", …).
    pub title: String,
    /// Its last report.
    pub progress: super::jobs::Progress,
    /// Time since it started, s (the app's clock).
    pub elapsed_s: f64,
    /// Time it should still take, s: from its fraction done, or the last run of the same job on
    /// the same log; None when neither is known.
    pub remaining_s: Option<f64>,
    /// Whether it can be cancelled (fit, diagnose).
    pub cancellable: bool,
    /// Whether cancel was asked for.
    pub cancelling: bool,
}

/// What changed after [`Workbench::poll`], for the simulation thread.
#[derive(Debug, Default)]
pub struct Changes {
    /// A log was loaded: replay it.
    pub loaded: Option<Arc<Log>>,
    /// A new prediction for the replayed log.
    pub prediction: Option<Arc<Prediction>>,
    /// A diagnosis finished.
    pub diagnosed: bool,
}

impl Workbench {
    /// A workbench testing `model` (its custom terms in the editor, ticked); lists logs under
    /// `search` folders.
    pub fn new(model: Model, search: &[PathBuf]) -> Workbench {
        let editor = CustomEditor::of_model(&model);
        Workbench {
            path: String::new(),
            found: find_logs(search),
            loaded: None,
            also: Vec::new(),
            save_path: format!("out/{}_custom.toml", model.name),
            model,
            editor,
            fit_scope: FitScope::All,
            import_text: String::new(),
            eval: None,
            history: Vec::new(),
            fit: None,
            diagnosis: None,
            error: None,
            notice: None,
            clock: Arc::new(SystemClock::new()),
            last_wall: Default::default(),
            load_job: None,
            eval_job: None,
            fit_job: None,
            diag_job: None,
            rerun: None,
        }
    }

    /// The model under test: [`Workbench::model`] with the editor's ticked terms, or why a
    /// ticked term cannot be built (the library's error, with its column).
    pub fn model_under_test(&self) -> Result<Model, String> {
        self.editor.apply(&self.model).map_err(|e| e.to_string())
    }

    /// The model under test, kept as [`Workbench::model`]; on an error, says so (`what` was
    /// refused) and gives None.
    fn sync_model(&mut self, what: &str) -> Option<Model> {
        match self.model_under_test() {
            Ok(m) => {
                self.model = m.clone();
                Some(m)
            }
            Err(e) => {
                self.error = Some(format!("{what} refused: {e}"));
                None
            }
        }
    }

    /// Starts loading the log at `self.path`.
    pub fn open(&mut self) {
        let p = PathBuf::from(self.path.trim());
        if self.path.trim().is_empty() {
            self.error = Some("type the path of a rig log (.csv or .mcap) first".into());
            return;
        }
        self.error = None;
        match Job::spawn("load log", self.clock.now(), move |_| load(&p)) {
            Ok(j) => self.load_job = Some(j),
            Err(e) => self.error = Some(e),
        }
    }

    /// Adds the log at `path` to the logs *Diagnose* takes besides the loaded one (refused when
    /// empty, already there, or not a file).
    pub fn add_also(&mut self, path: &str) {
        let p = PathBuf::from(path.trim());
        if path.trim().is_empty() {
            self.error = Some("type or pick the path of a rig log to add first".into());
        } else if !p.is_file() {
            self.error = Some(format!("{}: no such file", p.display()));
        } else if self.also.contains(&p) || self.loaded.as_ref().is_some_and(|l| Path::new(&l.log.source) == p) {
            self.error = Some(format!("{} is already in the diagnosis", p.display()));
        } else {
            self.error = None;
            self.also.push(p);
        }
    }

    /// Ticks an effect on or off and replays.
    pub fn set_effect(&mut self, e: EffectId, on: bool) {
        if on {
            if let Err(msg) = self.model.add_effect(e) {
                self.error = Some(msg.to_string());
                return;
            }
        } else {
            self.model.remove_effect(e);
        }
        let label = format!("{} {}", if on { "+" } else { "-" }, e.as_str());
        self.replay(&label);
    }

    /// Ticks the editor's custom term `i` on or off and replays (refused, with the term's error,
    /// while a ticked term does not build).
    pub fn set_custom(&mut self, i: usize, on: bool) {
        let Some(t) = self.editor.terms.get_mut(i) else { return };
        t.included = on;
        let label = format!("{} {}", if on { "+" } else { "-" }, t.name.trim());
        self.replay(&label);
    }

    /// Replays the model under test with the change since the last evaluation as its label
    /// (the editor's *Compare*).
    pub fn compare(&mut self) {
        // A term that does not build: `replay` refuses with its error.
        let label = match (self.model_under_test(), &self.eval) {
            (Ok(m), Some(ev)) => describe_change(&ev.model, &m),
            _ => "replay".to_string(),
        };
        self.replay(&label);
    }

    /// Replays the model under test (queued if a replay is running).
    pub fn replay(&mut self, label: &str) {
        if self.loaded.is_none() {
            return;
        }
        let Some(m) = self.sync_model("replay") else { return };
        let Some(l) = &self.loaded else { return };
        if self.eval_job.is_some() {
            self.rerun = Some(label.to_string());
            return;
        }
        self.error = None;
        let (exp, label) = (l.exp.clone(), label.to_string());
        match Job::spawn("replay", self.clock.now(), move |r| {
            r.report(None, format!("replaying {} samples", exp.t.len()));
            evaluate(&m, &exp, &label)
        }) {
            Ok(j) => self.eval_job = Some(j),
            Err(e) => self.error = Some(e),
        }
    }

    /// Starts a fit of the model under test in the background ([`Workbench::fit_scope`]);
    /// refused while a ticked custom term does not build. Its history row says what changed
    /// since the last evaluation, then `fit`.
    pub fn start_fit(&mut self) {
        if self.loaded.is_none() {
            return;
        }
        let Some(m) = self.sync_model("Fit") else { return };
        let Some(l) = &self.loaded else { return };
        if self.fit_scope == FitScope::CustomOnly
            && !fit::default_params(&m)
                .iter()
                .any(|p| matches!(p.section, Section::Custom(_)))
        {
            self.error = Some("Fit refused: no ticked custom term has a free parameter".into());
            return;
        }
        self.error = None;
        let label = match self.eval.as_ref().map(|ev| describe_change(&ev.model, &m)) {
            Some(c) if c != "unchanged" => format!("{c}; fit"),
            _ => "fit".to_string(),
        };
        let (exp, scope) = (l.exp.clone(), self.fit_scope);
        match Job::spawn("fit", self.clock.now(), move |r| run_fit(&m, &exp, scope, &label, r)) {
            Ok(j) => self.fit_job = Some(j),
            Err(e) => self.error = Some(e),
        }
    }

    /// Starts a diagnosis from the model under test (its effects; with its custom terms when it
    /// has any).
    pub fn start_diagnose(&mut self) {
        if self.loaded.is_none() {
            return;
        }
        let Some(m) = self.sync_model("Diagnose") else { return };
        let Some(l) = &self.loaded else { return };
        self.error = None;
        let (log, exp, also) = (l.log.clone(), l.exp.clone(), self.also.clone());
        let job = move |r: &Reporter| {
            if also.is_empty() {
                return run_diagnose(&m, &exp, r);
            }
            // The library's reading of several logs (a log given twice, logs of different
            // rigs: refused or noted as `crowntwin diagnose` does).
            r.report(
                None,
                format!(
                    "reading {}",
                    crate::identify::explain::plural(also.len(), "more log", "more logs")
                ),
            );
            let logs = std::iter::once(Ok((*log).clone())).chain(also.iter().map(|p| crate::data::load_replayable(p)));
            let (exps, _notes) = crate::identify::prepare_experiments(logs).map_err(|e| e.to_string())?;
            run_diagnose_on(&m, &exps, r)
        };
        match Job::spawn("diagnose", self.clock.now(), job) {
            Ok(j) => self.diag_job = Some(j),
            Err(e) => self.error = Some(e),
        }
    }

    /// Writes the model under test (core, effects, the ticked custom terms) to
    /// [`Workbench::save_path`] with the library's writer: a file `crowntwin compare/fit/run
    /// --model` loads.
    pub fn save_model(&mut self) {
        let Some(m) = self.sync_model("Save") else { return };
        let path = PathBuf::from(self.save_path.trim());
        if self.save_path.trim().is_empty() {
            self.error = Some("type the path of the model file to write first".into());
            return;
        }
        // The output rule (data::output::Policy): an existing file is refused, never replaced
        // (the app has no --force), so neither the model it started from nor any other file is
        // written over; the folder is made and tried first. Written as `crowntwin fit` writes.
        let policy = crate::data::output::Policy::default();
        if let Err(e) = policy.file(&path) {
            self.error = Some(e.to_string());
            return;
        }
        match crate::identify::usecase::save_fitted(&m, &policy, &path) {
            Ok(()) => {
                self.error = None;
                self.notice = Some(format!(
                    "saved {} ({} custom term{}) to {}",
                    m.name,
                    m.custom.len(),
                    if m.custom.len() == 1 { "" } else { "s" },
                    path.display()
                ));
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Accepts the last diagnosis's proposal: its final model file (`model_toml`: the
    /// vocabulary's fitted model with the proposed `[[custom]]` or table terms, what `crowntwin
    /// compare --model` would load) becomes the working model, its terms ticked in the editor
    /// (a term of the same name replaced, the other terms unticked), and it is replayed; the
    /// history row names the terms. *Fit* refits it at once. Refused, with why, when there is no
    /// proposal or a job runs.
    pub fn accept_proposal(&mut self) {
        if self.busy() {
            self.error = Some("Accept refused: a fit or diagnosis is running".into());
            return;
        }
        let Some(u) = self.diagnosis.as_ref().and_then(|d| d.verdict.unexplained.as_ref()) else {
            self.error = Some("Accept refused: no diagnosis with a proposal".into());
            return;
        };
        let (Some(text), true) = (&u.model_toml, u.significant) else {
            self.error = Some("Accept refused: the diagnosis proposes no term".into());
            return;
        };
        let proposed: Vec<String> = u.terms.iter().map(|p| p.name.clone()).collect();
        let m = match Model::parse(text, "the diagnosis's proposed model") {
            Ok(m) => m,
            Err(e) => {
                self.error = Some(format!("Accept refused: {e}"));
                return;
            }
        };
        for t in &mut self.editor.terms {
            t.included = false;
        }
        for e in &m.custom {
            let draft = super::custom_editor::TermDraft::from_effect(e, true);
            match self.editor.terms.iter_mut().find(|t| t.name.trim() == e.name) {
                Some(t) => *t = draft,
                None => self.editor.terms.push(draft),
            }
        }
        let mut base = m;
        base.custom.clear();
        self.model = base;
        self.error = None;
        let kinds: Vec<String> = proposed
            .iter()
            .map(|n| {
                let table = self
                    .editor
                    .terms
                    .iter()
                    .find(|t| t.name.trim() == n)
                    .is_some_and(|t| t.is_table());
                format!("{n}{}", if table { " (table)" } else { "" })
            })
            .collect();
        self.notice = Some(format!(
            "accepted {} into the working model (ticked in Custom effects); Fit refits it",
            kinds.join(", ")
        ));
        self.replay(&format!("accept {} from the diagnosis", kinds.join(", ")));
    }

    /// Adds the `[[custom]]` terms of [`Workbench::import_text`] to the editor, unticked.
    pub fn import_terms(&mut self) {
        match self.editor.import_toml(&self.import_text) {
            Ok(names) => {
                self.error = None;
                self.notice = Some(format!("imported {} (tick to include)", names.join(", ")));
                self.import_text.clear();
            }
            Err(e) => self.error = Some(format!("import: {e}")),
        }
    }

    fn log_name(&self) -> String {
        self.loaded.as_ref().map(|l| l.log.source.clone()).unwrap_or_default()
    }

    /// The running jobs: what each is doing, since when, how long it should still take.
    pub fn running(&self) -> Vec<Running> {
        let now = self.clock.now();
        let log = self.log_name();
        let mut v = Vec::new();
        macro_rules! peek {
            ($j:expr, $cancel:expr) => {
                if let Some(j) = &$j {
                    let progress = j.progress();
                    let elapsed_s = now.saturating_sub(j.started).as_secs_f64();
                    let remaining_s = match progress.fraction {
                        Some(f) if f >= 0.05 && f < 1.0 => Some(elapsed_s * (1.0 - f) / f),
                        _ => self
                            .last_wall
                            .get(&(j.title.clone(), log.clone()))
                            .map(|w| (w - elapsed_s).max(0.0)),
                    };
                    v.push(Running {
                        title: j.title.clone(),
                        progress,
                        elapsed_s,
                        remaining_s,
                        cancellable: $cancel,
                        cancelling: j.cancelling(),
                    });
                }
            };
        }
        peek!(self.load_job, false);
        peek!(self.eval_job, false);
        peek!(self.fit_job, true);
        peek!(self.diag_job, true);
        v
    }

    /// Cancels the running fit and diagnosis (they stop at their next replay step, the model
    /// and the history unchanged).
    pub fn cancel(&mut self) {
        if let Some(j) = &self.fit_job {
            j.cancel();
        }
        if let Some(j) = &self.diag_job {
            j.cancel();
        }
    }

    fn finished(&mut self, title: &str, started: std::time::Duration) {
        let wall = self.clock.now().saturating_sub(started).as_secs_f64();
        let key = (title.to_string(), self.log_name());
        self.last_wall.insert(key, wall);
    }

    /// Whether a fit or diagnosis is running.
    pub fn busy(&self) -> bool {
        self.fit_job.is_some() || self.diag_job.is_some()
    }

    /// Collects finished jobs.
    pub fn poll(&mut self) -> Changes {
        let mut ch = Changes::default();
        if let Some(j) = &self.load_job {
            match j.poll() {
                Poll::Running(_) => {}
                Poll::Done(Ok(l)) => {
                    self.load_job = None;
                    self.notice = Some(format!("loaded {} ({} samples)", l.log.source, l.log.len()));
                    ch.loaded = Some(l.log.clone());
                    self.also.retain(|p| Path::new(&l.log.source) != p);
                    self.loaded = Some(l);
                    self.eval = None;
                    self.history.clear();
                    self.fit = None;
                    self.diagnosis = None;
                    self.replay("replay");
                }
                Poll::Done(Err(e)) => {
                    self.load_job = None;
                    self.error = Some(e);
                }
                Poll::Failed(e) => {
                    self.load_job = None;
                    self.error = Some(e);
                }
            }
        }
        if let Some(j) = &self.eval_job {
            match j.poll() {
                Poll::Running(_) => {}
                Poll::Done(ev) => {
                    self.eval_job = None;
                    ch.prediction = Some(ev.pred.clone());
                    self.history.push(ev.step.clone());
                    self.eval = Some(ev);
                    if let Some(label) = self.rerun.take() {
                        self.replay(&label);
                    }
                }
                Poll::Failed(e) => {
                    self.eval_job = None;
                    self.error = Some(e);
                }
            }
        }
        if let Some(j) = &self.fit_job {
            let started = j.started;
            match j.poll() {
                Poll::Running(_) => {}
                Poll::Done(Err(e)) => {
                    self.fit_job = None;
                    if e == "cancelled" {
                        self.notice = Some("fit cancelled; the model is unchanged".into());
                    } else {
                        self.error = Some(e);
                    }
                }
                Poll::Done(Ok(f)) => {
                    self.fit_job = None;
                    self.finished("fit", started);
                    self.model = f.eval.model.clone();
                    self.editor.write_back(&f.eval.model, &f.fit.estimates);
                    ch.prediction = Some(f.eval.pred.clone());
                    self.history.push(f.eval.step.clone());
                    let on_bound = f.fit.estimates.iter().filter(|e| e.at_bound).count();
                    self.notice = Some(format!(
                        "fit: {}{}",
                        crate::identify::explain::plural(f.fit.iterations, "iteration", "iterations"),
                        if on_bound > 0 {
                            format!(
                                "; {} on {} bound (see the estimates)",
                                crate::identify::explain::plural(on_bound, "parameter", "parameters"),
                                if on_bound == 1 { "its" } else { "their" }
                            )
                        } else {
                            String::new()
                        }
                    ));
                    self.eval = Some(f.eval);
                    self.fit = Some(f.fit);
                }
                Poll::Failed(e) => {
                    self.fit_job = None;
                    self.error = Some(e);
                }
            }
        }
        if let Some(j) = &self.diag_job {
            let started = j.started;
            match j.poll() {
                Poll::Running(_) => {}
                Poll::Done(Err(e)) if e == "cancelled" => {
                    self.diag_job = None;
                    self.notice = Some("diagnosis cancelled; the model is unchanged".into());
                }
                Poll::Done(Ok(d)) => {
                    self.diag_job = None;
                    self.finished("diagnose", started);
                    ch.diagnosed = true;
                    self.model = d.eval.model.clone();
                    self.editor.write_back(&d.eval.model, &d.diagnosis.final_fit.estimates);
                    ch.prediction = Some(d.eval.pred.clone());
                    self.history.extend(d.steps);
                    self.history.push(d.eval.step.clone());
                    let missing: Vec<&str> = d.diagnosis.verdict.missing.iter().map(|e| e.as_str()).collect();
                    let not_enough = crate::identify::explain::NOT_ENOUGH_DATA;
                    let mut notice = match (d.diagnosis.can_tell(), missing.is_empty()) {
                        (true, true) => "diagnose: no missing effect found".to_string(),
                        (true, false) => format!("diagnose: missing {}", missing.join(", ")),
                        (false, true) => format!("diagnose: {not_enough} what is missing (give longer or more logs)"),
                        (false, false) => format!(
                            "diagnose: {not_enough} what is missing; found {} anyway",
                            missing.join(", ")
                        ),
                    };
                    // A term outside the vocabulary it proposes goes into the editor, unticked:
                    // tick it and Fit to see its step in the history.
                    if let Some(u) = &d.diagnosis.verdict.unexplained
                        && u.significant
                        && let Some(m) = &u.model
                    {
                        let added = self.editor.add_new_terms(&m.custom);
                        if !added.is_empty() {
                            notice.push_str(&format!(
                                "; something outside the vocabulary: proposed {} (Accept in the evidence puts it into the model; it is also in the editor, unticked)",
                                added.join(", ")
                            ));
                        }
                    }
                    self.notice = Some(notice);
                    self.eval = Some(d.eval);
                    self.diagnosis = Some(d.diagnosis);
                }
                Poll::Done(Err(e)) | Poll::Failed(e) => {
                    self.diag_job = None;
                    self.error = Some(e);
                }
            }
        }
        ch
    }
}

/// Rig logs (`.csv`, `.mcap`) under the folders, up to three levels deep, sorted.
pub fn find_logs(dirs: &[PathBuf]) -> Vec<PathBuf> {
    fn walk(d: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                if depth > 0 {
                    walk(&p, depth - 1, out);
                }
            } else if matches!(p.extension().and_then(|x| x.to_str()), Some("csv" | "mcap")) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    for d in dirs {
        walk(d, 3, &mut out);
    }
    out.sort();
    out.dedup();
    out.truncate(200);
    out
}
