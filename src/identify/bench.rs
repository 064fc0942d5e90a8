//! Benchmarks of the fit and the diagnosis: the previous method against the new one in the same
//! run, alternating, with the results side by side (held-out figures, verdicts) so a faster
//! method that changes the answer shows it. For the fit the previous method is a
//! finite-difference Jacobian at every Levenberg–Marquardt iteration, the new one
//! Broyden-updated Jacobians; for the diagnosis the previous method is
//! [`previous_diagnose`] (that Jacobian and every candidate refitted in full), the new
//! one the default (Broyden and the screened search, `diagnose::Search::Screened`).
//!
//! The previous methods are kept in the library for these ratios only, and nothing else uses
//! them by default: the finite-difference Jacobian at every iteration (`JacobianUpdate::Full`),
//! the step scaled as a whole to the trust region (`TrustRegion::Scaled`) and every candidate
//! refitted from its neutral start (`diagnose::Search::Exhaustive`).

use crate::identify::diagnose::{self, DiagnoseError, DiagnoseOptions};
use crate::identify::fit::{self, FitOptions, JacobianUpdate, Work, WorkCount};
use crate::identify::init::initial_guess;
use crate::identify::replay::Experiment;
use crate::sim::effects::EffectId;
use crate::sim::model::Model;
use std::time::Instant;

/// The default method: a finite-difference Jacobian every fifth
/// iteration, Broyden in between.
pub const NEW_JACOBIAN: JacobianUpdate = JacobianUpdate::Broyden { refresh: 5 };

/// The baseline of `crowntwin bench diagnose`: a finite-difference Jacobian at every
/// Levenberg–Marquardt iteration, every candidate refitted in full, steps scaled to the trust
/// region, discovery without the learned search.
pub fn previous_diagnose() -> DiagnoseOptions {
    DiagnoseOptions {
        jacobian: JacobianUpdate::Full,
        discover: true,
        learn: false,
        search: diagnose::Search::Exhaustive,
        trust_region: fit::TrustRegion::Scaled,
        work: Work::default(),
    }
}

/// One method's runs.
#[derive(Debug, Clone)]
pub struct MethodRuns {
    /// The method, in words.
    pub method: String,
    /// Wall seconds of the repeats, sorted.
    pub walls: Vec<f64>,
    /// Work of the last repeat (replays and thread-seconds by purpose).
    pub work: WorkCount,
    /// What the method found in its last repeat: for a fit the iterations and the held-out
    /// RMS per channel (hookload N, PT001 bar, PT002 bar, stroke m, WOB N), for a diagnosis
    /// the verdict.
    pub outcome: String,
}

impl MethodRuns {
    /// Median wall time, s.
    pub fn median(&self) -> f64 {
        self.walls[self.walls.len() / 2]
    }
}

/// Old and new method, benchmarked together.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The previous method.
    pub old: MethodRuns,
    /// The new method.
    pub new: MethodRuns,
}

impl Comparison {
    /// Median wall time of the old method over the new one's (the speed-up).
    pub fn speedup(&self) -> f64 {
        self.old.median() / self.new.median()
    }
}

/// `crowntwin fit`'s work on `exps` from `model`: starting values from the data, the fit of
/// the model's default parameters, held-out figures. Returns (wall s, work, outcome).
fn fit_once(model: &Model, exps: &[Experiment], jacobian: JacobianUpdate) -> (f64, WorkCount, String) {
    let work = Work::default();
    let t = Instant::now();
    let mut m = model.clone();
    initial_guess(&mut m, exps);
    let opts = FitOptions {
        jacobian,
        work: work.clone(),
        ..FitOptions::for_model(&m)
    };
    let res = fit::fit(&m, exps, &opts, |_, _| {});
    let preds = fit::predict_all(&res.model, exps, &opts);
    let (rms, _) = fit::heldout_rms(exps, &preds, &opts);
    let wall = t.elapsed().as_secs_f64();
    let outcome = format!(
        "{} iterations, held-out hookload {:.2} N, PT001 {:.2} mbar, PT002 {:.2} mbar, stroke {:.3} mm, WOB {:.2} N",
        res.iterations,
        rms[0],
        rms[1] * 1e3,
        rms[2] * 1e3,
        rms[3] * 1e3,
        rms[4]
    );
    (wall, work.snapshot(), outcome)
}

/// Runs `once` for both methods (`methods`: old, new, with their names) `repeat` times,
/// alternating.
fn compare<M: Clone, E>(
    repeat: usize,
    methods: [(M, String); 2],
    mut once: impl FnMut(M) -> Result<(f64, WorkCount, String), E>,
) -> Result<Comparison, E> {
    let mut runs: Vec<(M, MethodRuns)> = methods
        .into_iter()
        .map(|(m, method)| {
            (
                m,
                MethodRuns {
                    method,
                    walls: Vec::new(),
                    work: WorkCount::default(),
                    outcome: String::new(),
                },
            )
        })
        .collect();
    for _ in 0..repeat.max(1) {
        for (m, r) in runs.iter_mut() {
            let (wall, work, outcome) = once(m.clone())?;
            r.walls.push(wall);
            r.work = work;
            r.outcome = outcome;
        }
    }
    let mut runs: Vec<MethodRuns> = runs.into_iter().map(|(_, r)| r).collect();
    for r in runs.iter_mut() {
        r.walls.sort_by(f64::total_cmp);
    }
    let new = runs.pop().expect("two methods");
    let old = runs.pop().expect("two methods");
    Ok(Comparison { old, new })
}

/// The fit benchmark: `model` fitted to `exps` as `crowntwin fit` does, by both methods.
pub fn bench_fit(model: &Model, exps: &[Experiment], repeat: usize) -> Comparison {
    let methods = [JacobianUpdate::Full, NEW_JACOBIAN].map(|j| (j, format!("{j:?}")));
    let Ok(c) = compare::<_, std::convert::Infallible>(repeat, methods, |j| Ok(fit_once(model, exps, j)));
    c
}

/// The diagnosis benchmark: `crowntwin diagnose` ([`diagnose::diagnose_with`], discovery
/// included) from `start`, by the previous method and the default.
pub fn bench_diagnose(exps: &[Experiment], start: &[EffectId], repeat: usize) -> Result<Comparison, DiagnoseError> {
    let methods = [
        (
            previous_diagnose(),
            "previous: Full Jacobians, every candidate refitted, steps scaled to the trust region".to_string(),
        ),
        (
            DiagnoseOptions::default(),
            "default: Broyden Jacobians, screened search, box trust region".to_string(),
        ),
    ];
    compare(repeat, methods, |dopts| {
        let work = Work::default();
        let dopts = DiagnoseOptions {
            work: work.clone(),
            ..dopts
        };
        let t = Instant::now();
        let d = diagnose::diagnose_with(exps, start, &|_| {}, &dopts)?;
        let wall = t.elapsed().as_secs_f64();
        Ok((wall, work.snapshot(), outcome_of(&d)))
    })
}

/// A diagnosis's answer in one line: the verdict, whether discovery found structure and a
/// term, and the held-out figures.
pub fn outcome_of(d: &diagnose::Diagnosis) -> String {
    let u = d.verdict.unexplained.as_ref();
    format!(
        "verdict {:?}, unexplained structured {} significant {}, held-out hookload {:.2} -> {:.2} N, final held-out cost {:.4}",
        d.verdict.missing.iter().map(|e| e.as_str()).collect::<Vec<_>>(),
        u.is_some_and(|u| u.structured),
        u.is_some_and(|u| u.significant),
        d.baseline.heldout_rms.get("wt002_hook_N").copied().unwrap_or(f64::NAN),
        d.verdict
            .final_heldout_rms
            .get("wt002_hook_N")
            .copied()
            .unwrap_or(f64::NAN),
        d.verdict.final_heldout_cost
    )
}

/// A work count as text: replays and thread-seconds by purpose.
pub fn describe_work(w: &WorkCount) -> String {
    format!(
        "scans {} evaluations / {:.1} s, Jacobian columns {} / {:.1} s, trial steps {} / {:.1} s, predictions {} / {:.1} s (thread-seconds)",
        w.scan.0, w.scan.1, w.jacobian.0, w.jacobian.1, w.trial.0, w.trial.1, w.predict.0, w.predict.1
    )
}
