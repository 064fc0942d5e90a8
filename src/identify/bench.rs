//! Benchmarks of the fit and the diagnosis: the previous method (a finite-difference
//! Jacobian at every Levenberg–Marquardt iteration) against Broyden-updated Jacobians, in the
//! same run, alternating, with the results side by side (held-out figures, verdicts) so a
//! faster method that changes the answer shows it.

use crate::identify::diagnose::{self, DiagnoseError, DiagnoseOptions};
use crate::identify::fit::{self, FitOptions, JacobianUpdate, WORK, WorkCount};
use crate::identify::init::initial_guess;
use crate::identify::replay::Experiment;
use crate::sim::effects::EffectId;
use crate::sim::model::Model;
use std::time::Instant;

/// The new method (the default since issue 13): a finite-difference Jacobian every fifth
/// iteration, Broyden in between.
pub const NEW_JACOBIAN: JacobianUpdate = JacobianUpdate::Broyden { refresh: 5 };

/// One method's runs.
#[derive(Debug, Clone)]
pub struct MethodRuns {
    /// The Jacobian method.
    pub jacobian: JacobianUpdate,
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
    /// Finite-difference Jacobian at every iteration.
    pub old: MethodRuns,
    /// [`NEW_JACOBIAN`].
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
    let before = WORK.snapshot();
    let t = Instant::now();
    let mut m = model.clone();
    initial_guess(&mut m, exps);
    let opts = FitOptions {
        jacobian,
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
    (wall, WORK.snapshot().since(&before), outcome)
}

/// Runs `once` for both methods `repeat` times, alternating.
fn compare<E>(
    repeat: usize,
    mut once: impl FnMut(JacobianUpdate) -> Result<(f64, WorkCount, String), E>,
) -> Result<Comparison, E> {
    let methods = [JacobianUpdate::Full, NEW_JACOBIAN];
    let mut runs: Vec<MethodRuns> = methods
        .iter()
        .map(|&jacobian| MethodRuns {
            jacobian,
            walls: Vec::new(),
            work: WorkCount::default(),
            outcome: String::new(),
        })
        .collect();
    for _ in 0..repeat.max(1) {
        for r in runs.iter_mut() {
            let (wall, work, outcome) = once(r.jacobian)?;
            r.walls.push(wall);
            r.work = work;
            r.outcome = outcome;
        }
    }
    for r in runs.iter_mut() {
        r.walls.sort_by(f64::total_cmp);
    }
    let new = runs.pop().expect("two methods");
    let old = runs.pop().expect("two methods");
    Ok(Comparison { old, new })
}

/// The fit benchmark: `model` fitted to `exps` as `crowntwin fit` does, by both methods.
pub fn bench_fit(model: &Model, exps: &[Experiment], repeat: usize) -> Comparison {
    let Ok(c) = compare::<std::convert::Infallible>(repeat, |j| Ok(fit_once(model, exps, j)));
    c
}

/// The diagnosis benchmark: [`diagnose::diagnose_with`] from `start` by both methods.
pub fn bench_diagnose(exps: &[Experiment], start: &[EffectId], repeat: usize) -> Result<Comparison, DiagnoseError> {
    compare(repeat, |jacobian| {
        let before = WORK.snapshot();
        let t = Instant::now();
        let d = diagnose::diagnose_with(
            exps,
            start,
            &|_| {},
            &DiagnoseOptions {
                jacobian,
                discover: false,
            },
        )?;
        let wall = t.elapsed().as_secs_f64();
        let outcome = format!(
            "verdict {:?}, final held-out cost {:.4}",
            d.verdict.missing.iter().map(|e| e.as_str()).collect::<Vec<_>>(),
            d.verdict.final_heldout_cost
        );
        Ok((wall, WORK.snapshot().since(&before), outcome))
    })
}

/// A work count as text: replays and thread-seconds by purpose.
pub fn describe_work(w: &WorkCount) -> String {
    format!(
        "scans {} evaluations / {:.1} s, Jacobian columns {} / {:.1} s, trial steps {} / {:.1} s, predictions {} / {:.1} s (thread-seconds)",
        w.scan.0, w.scan.1, w.jacobian.0, w.jacobian.1, w.trial.0, w.trial.1, w.predict.0, w.predict.1
    )
}
