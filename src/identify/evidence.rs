//! How much a set of logs can say: the checks `compare`, `fit` and `diagnose` make before
//! their statistics, and the power a diagnosis's "nothing is missing" rests on.
//!
//! - A fit estimates `p` parameters from the training parts: it needs at least
//!   [`SAMPLES_PER_PARAM`] samples a parameter (fewer, and the normal equations are singular or
//!   the standard errors meaningless).
//! - Held-out figures (RMS, fit %, whiteness) need at least [`MIN_HELDOUT_SAMPLES`] held-out
//!   samples in every log (the block test's own minimum a block).
//! - The diagnosis's block test (`diagnose`: Diebold–Mariano over [`BLOCK_S`] blocks, accepted at
//!   t ≥ [`T_CRIT`]) needs at least [`MIN_BLOCKS`] held-out blocks: with fewer, a t-statistic has
//!   one or two degrees of freedom and nothing can be accepted, so "nothing is missing" would be
//!   said of any model.
//! - Its power ([`Power`]): an effect the model lacks leaves, on each block, a share of the
//!   baseline's block cost; the candidate that adds it removes that share, d_b = g·c_b, whose
//!   t-statistic over n blocks is √n·mean(c)/sd(c) whatever g. When that is below [`T_CRIT`]
//!   the blocks vary too much for the test to see any missing effect; when it is above, the
//!   test sees every effect that removes at least [`MIN_RELATIVE_GAIN`] of the held-out cost,
//!   i.e. a residual component of RMS √0.15·r in a channel whose held-out RMS is r
//!   (r² − a² = (1 − g)·r²). That RMS is the size the report states.

use crate::identify::fit::{FitOptions, split_of};
use crate::identify::replay::{Experiment, N_OUT, out_name};
use crate::identify::significance::{BLOCK_S, MIN_RELATIVE_GAIN, T_CRIT, heldout_block_ranges};
use serde::Serialize;
use std::collections::BTreeMap;

/// Fewest training samples a fitted parameter needs.
pub const SAMPLES_PER_PARAM: usize = 10;
/// Fewest held-out samples of a log for its held-out figures.
pub const MIN_HELDOUT_SAMPLES: usize = 20;
/// Fewest held-out blocks ([`BLOCK_S`] each) for the diagnosis's block test.
pub const MIN_BLOCKS: usize = 4;

/// The logs cannot support the statistics asked for; the message says what is short and what
/// is needed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("not enough data: {0}")]
pub struct NotEnoughData(pub String);

/// Held-out samples of an experiment.
fn heldout(exp: &Experiment, opts: &FitOptions) -> (usize, f64) {
    let sp = split_of(exp, opts);
    let n = sp.end.saturating_sub(sp.split);
    let dur = match (exp.t.get(sp.split), exp.t.last()) {
        (Some(a), Some(b)) if n > 0 => b - a,
        _ => 0.0,
    };
    (n, dur)
}

/// Every log has at least [`MIN_HELDOUT_SAMPLES`] held-out samples (what `compare` reports on).
pub fn check_heldout(exps: &[Experiment], opts: &FitOptions) -> Result<(), NotEnoughData> {
    for e in exps {
        let (n, dur) = heldout(e, opts);
        if n < MIN_HELDOUT_SAMPLES {
            return Err(NotEnoughData(format!(
                "{}: its held-out part (the last {:.0} % of the log) has {n} samples ({dur:.3} s); held-out figures need at least {MIN_HELDOUT_SAMPLES}",
                e.name,
                100.0 * (1.0 - opts.train_fraction)
            )));
        }
    }
    Ok(())
}

/// Training samples of all experiments.
pub fn training_samples(exps: &[Experiment], opts: &FitOptions) -> usize {
    exps.iter()
        .map(|e| {
            let sp = split_of(e, opts);
            sp.split.saturating_sub(sp.start)
        })
        .sum()
}

/// A fit of `opts.params` has [`SAMPLES_PER_PARAM`] training samples a parameter and every log
/// its held-out part ([`check_heldout`]).
pub fn check_fit(exps: &[Experiment], opts: &FitOptions) -> Result<(), NotEnoughData> {
    let p = opts.params.len();
    let n = training_samples(exps, opts);
    if n < SAMPLES_PER_PARAM * p.max(1) {
        return Err(NotEnoughData(format!(
            "{n} training samples (after the first {} s of each log, before the held-out part) for {p} parameter(s); a fit needs at least {SAMPLES_PER_PARAM} a parameter ({})",
            opts.skip_s,
            SAMPLES_PER_PARAM * p.max(1)
        )));
    }
    check_heldout(exps, opts)
}

/// Held-out blocks the diagnosis's test will have (the rule of `significance::block_costs`: blocks
/// of [`BLOCK_S`] with at least 20 samples, from the split to the end of each log).
pub fn heldout_blocks(exps: &[Experiment], opts: &FitOptions) -> usize {
    exps.iter().map(|e| heldout_block_ranges(e, opts).len()).sum()
}

/// A diagnosis can run: [`check_fit`] and at least [`MIN_BLOCKS`] held-out blocks.
pub fn check_diagnose(exps: &[Experiment], opts: &FitOptions) -> Result<(), NotEnoughData> {
    check_fit(exps, opts)?;
    let n = heldout_blocks(exps, opts);
    if n < MIN_BLOCKS {
        let held: f64 = exps.iter().map(|e| heldout(e, opts).1).sum();
        return Err(NotEnoughData(format!(
            "the held-out parts ({held:.1} s in all) hold {n} complete {BLOCK_S} s block(s); the block test needs at least {MIN_BLOCKS} ({:.0} s held out, i.e. logs of about {:.0} s in all), or it could not see a missing effect of any size",
            MIN_BLOCKS as f64 * BLOCK_S,
            MIN_BLOCKS as f64 * BLOCK_S / (1.0 - opts.train_fraction)
        )));
    }
    Ok(())
}

/// What the diagnosis's test could have seen (module header).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Power {
    /// Held-out blocks of the test.
    pub blocks: usize,
    /// Their length, s.
    pub block_s: f64,
    /// The t-statistic a missing effect proportional to the block costs would reach:
    /// √n·mean/sd of the final model's block costs.
    pub max_t: f64,
    /// Whether the test could see a missing effect at all (`max_t ≥ T_CRIT` with at least
    /// [`MIN_BLOCKS`] blocks).
    pub sufficient: bool,
    /// Smallest share of the held-out cost an effect must remove to be accepted.
    pub detectable_gain: f64,
    /// The smallest missing component the test sees, per channel: RMS in the channel's log
    /// unit (√gain × the final model's held-out RMS).
    pub detectable_rms: BTreeMap<String, f64>,
}

impl Power {
    /// The power of the test on the final model's block costs `blocks` and held-out RMS.
    pub fn of(blocks: &[f64], final_rms: &BTreeMap<String, f64>) -> Power {
        let n = blocks.len();
        let max_t = if n >= 2 {
            let mean = blocks.iter().sum::<f64>() / n as f64;
            let var = blocks.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
            if var > 0.0 {
                mean / (var / n as f64).sqrt()
            } else if mean > 0.0 {
                f64::INFINITY
            } else {
                0.0
            }
        } else {
            0.0
        };
        let detectable_rms = final_rms
            .iter()
            .map(|(k, r)| (k.clone(), MIN_RELATIVE_GAIN.sqrt() * r))
            .collect();
        Power {
            blocks: n,
            block_s: BLOCK_S,
            max_t,
            sufficient: n >= MIN_BLOCKS && max_t >= T_CRIT,
            detectable_gain: MIN_RELATIVE_GAIN,
            detectable_rms,
        }
    }

    /// The power in words (what "nothing is missing" rests on).
    pub fn describe(&self) -> String {
        if !self.sufficient {
            return format!(
                "the test could not see a missing effect of any size: {} held-out blocks of {} s whose costs vary too much (a missing effect would reach t = {:.1}, under the {T_CRIT} needed); give longer or more logs",
                self.blocks, self.block_s, self.max_t
            );
        }
        let sizes: Vec<String> = (0..N_OUT)
            .map(out_name)
            .filter_map(|c| self.detectable_rms.get(c).map(|r| format!("{c} {r:.4}")))
            .collect();
        format!(
            "the test ({} held-out blocks of {} s) would have seen an effect removing ≥ {:.0} % of the held-out error, i.e. a missing component of RMS ≥ {}",
            self.blocks,
            self.block_s,
            100.0 * self.detectable_gain,
            sizes.join(", ")
        )
    }
}
