//! What the fits cost, counted by purpose (scans, Jacobian columns, trial steps, whole-log
//! predictions).

use super::FitOptions;
use super::objective::training_residuals;
use crate::identify::replay::Experiment;
use crate::sim::model::Model;
use serde::Serialize;

/// What the fits of this process have cost so far, by purpose: replays of every log (one per
/// objective evaluation) and the time spent in them (summed over threads, so with two cores
/// busy it grows twice as fast as the wall clock). Process-wide counters (relaxed atomics, a
/// few nanoseconds per replay): take a [`Work::snapshot`] before and after a fit or diagnosis
/// and subtract ([`WorkCount::since`]).
#[derive(Debug)]
pub struct Work {
    pub(super) scan: Counter,
    pub(super) jacobian: Counter,
    pub(super) trial: Counter,
    pub(super) predict: Counter,
}

#[derive(Debug)]
pub(super) struct Counter {
    evals: std::sync::atomic::AtomicU64,
    nanos: std::sync::atomic::AtomicU64,
}

impl Counter {
    const fn new() -> Counter {
        Counter {
            evals: std::sync::atomic::AtomicU64::new(0),
            nanos: std::sync::atomic::AtomicU64::new(0),
        }
    }
    pub(super) fn add(&self, since: std::time::Instant) {
        use std::sync::atomic::Ordering::Relaxed;
        self.evals.fetch_add(1, Relaxed);
        self.nanos.fetch_add(since.elapsed().as_nanos() as u64, Relaxed);
    }
    fn get(&self) -> (u64, f64) {
        use std::sync::atomic::Ordering::Relaxed;
        (self.evals.load(Relaxed), self.nanos.load(Relaxed) as f64 * 1e-9)
    }
}

/// A reading of [`WORK`]: for each purpose, objective evaluations (each replays every log once)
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
            scan: self.scan.get(),
            jacobian: self.jacobian.get(),
            trial: self.trial.get(),
            predict: self.predict.get(),
        }
    }
}

/// The process's fit work counters.
pub static WORK: Work = Work {
    scan: Counter::new(),
    jacobian: Counter::new(),
    trial: Counter::new(),
    predict: Counter::new(),
};

/// [`training_residuals`] counted under `counter`.
pub(super) fn counted_residuals(counter: &Counter, model: &Model, exps: &[Experiment], opts: &FitOptions) -> Vec<f64> {
    let t = std::time::Instant::now();
    let r = training_residuals(model, exps, opts);
    counter.add(t);
    r
}
