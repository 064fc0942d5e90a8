//! What the fits cost, counted by purpose (scans, Jacobian columns, trial steps, whole-log
//! predictions).

use super::FitOptions;
use super::objective::training_residuals;
use crate::identify::replay::Experiment;
use crate::sim::model::Model;
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::Relaxed;

/// What fits have cost, by purpose: replays of every log (one per objective evaluation) and
/// the time spent in them (summed over threads, so with two cores busy it grows twice as fast
/// as the wall clock). A handle to shared counters (relaxed atomics, a few nanoseconds per
/// replay): a fit counts into its options' [`FitOptions::work`], and clones count into the same
/// counters, so the caller that gave the options reads what the fits cost with
/// [`Work::snapshot`] ([`WorkCount::since`] between two readings). [`FitOptions::for_model`]
/// starts a fresh one.
#[derive(Debug, Clone, Default)]
pub struct Work(pub(super) Arc<Counters>);

/// The counters of a [`Work`], one per purpose.
#[derive(Debug, Default)]
pub(super) struct Counters {
    pub(super) scan: Counter,
    pub(super) jacobian: Counter,
    pub(super) trial: Counter,
    pub(super) predict: Counter,
}

#[derive(Debug, Default)]
pub(super) struct Counter {
    evals: AtomicU64,
    nanos: AtomicU64,
}

impl Counter {
    pub(super) fn add(&self, since: std::time::Instant) {
        self.evals.fetch_add(1, Relaxed);
        self.nanos.fetch_add(since.elapsed().as_nanos() as u64, Relaxed);
    }
    fn get(&self) -> (u64, f64) {
        (self.evals.load(Relaxed), self.nanos.load(Relaxed) as f64 * 1e-9)
    }
}

/// A reading of a [`Work`]: for each purpose, objective evaluations (each replays every log once)
/// and the seconds spent in them summed over threads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct WorkCount {
    /// Coarse scans before a fit ([`scan_start`]): evaluations, thread-seconds.
    pub scan: (u64, f64),
    /// Jacobian columns of Levenberg–Marquardt.
    pub jacobian: (u64, f64),
    /// Trial steps of Levenberg–Marquardt (and each fit's starting evaluation).
    pub trial: (u64, f64),
    /// Whole-log predictions for held-out figures ([`predict_all`]).
    pub predict: (u64, f64),
}

impl WorkCount {
    /// The work done between `earlier` and this reading.
    pub fn since(&self, earlier: &WorkCount) -> WorkCount {
        let d = |a: (u64, f64), b: (u64, f64)| (a.0 - b.0, a.1 - b.1);
        WorkCount {
            scan: d(self.scan, earlier.scan),
            jacobian: d(self.jacobian, earlier.jacobian),
            trial: d(self.trial, earlier.trial),
            predict: d(self.predict, earlier.predict),
        }
    }
}

impl Work {
    /// The counts now.
    pub fn snapshot(&self) -> WorkCount {
        WorkCount {
            scan: self.0.scan.get(),
            jacobian: self.0.jacobian.get(),
            trial: self.0.trial.get(),
            predict: self.0.predict.get(),
        }
    }
}

/// [`training_residuals`] counted under `counter`.
pub(super) fn counted_residuals(counter: &Counter, model: &Model, exps: &[Experiment], opts: &FitOptions) -> Vec<f64> {
    let t = std::time::Instant::now();
    let r = training_residuals(model, exps, opts);
    counter.add(t);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fit counts into its options' `Work`: the caller's clone reads the same counters, and a
    /// fresh `Work` (another fit's) stays at zero.
    #[test]
    fn clones_count_together_and_fresh_ones_apart() {
        let caller = Work::default();
        let fits = caller.clone();
        let other = Work::default();
        let t = std::time::Instant::now();
        fits.0.scan.add(t);
        fits.0.scan.add(t);
        fits.0.predict.add(t);
        let r = caller.snapshot();
        assert_eq!((r.scan.0, r.jacobian.0, r.trial.0, r.predict.0), (2, 0, 0, 1));
        assert!(r.scan.1 >= 0.0 && r.scan.1.is_finite());
        assert_eq!(other.snapshot(), WorkCount::default());
        assert_eq!(r.since(&r), WorkCount::default());
    }
}
