//! When is a held-out improvement real: the block test shared by the vocabulary's search
//! (`diagnose`), the search outside it (`discover`) and the residual's structure test
//! (`structure`).
//!
//! The held-out part of every log is cut into [`BLOCK_S`] blocks (longer than the residuals'
//! correlation time at the rig's 8–12 s wave periods' half-cycles); a candidate's improvement
//! per block is d_b = mean(e_base²) − mean(e_cand²) over every normalised output channel, and
//! the one-sided Diebold–Mariano statistic t = mean(d)/(sd(d)/√B) must reach [`T_CRIT`], with a
//! practical effect size of [`MIN_RELATIVE_GAIN`] (the argument is in `diagnose`'s module doc).

use crate::identify::fit::{FitOptions, split_of};
use crate::identify::replay::{Experiment, Prediction, SENSOR_SCALE};
use std::collections::BTreeMap;

/// Smallest held-out improvement worth an effect, as a fraction of the baseline's cost.
pub const MIN_RELATIVE_GAIN: f64 = 0.15;
/// Critical t-statistic of the block test.
pub const T_CRIT: f64 = 3.0;
/// Block length of the test, s.
pub const BLOCK_S: f64 = 5.0;
/// The screen's margin (`diagnose::Search::Screened`): a candidate's refit is abandoned when the
/// Gauss–Newton model predicts less than `MIN_RELATIVE_GAIN / SCREEN_MARGIN` of training gain.
pub const SCREEN_MARGIN: f64 = 3.0;

/// What the replay of a complete model leaves on held-out data, per channel (in the order of
/// `replay::out_name`: WT002, PT001, PT002, GT001, WT003), as a mean square over the channel's
/// sensor scale²: a term outside the vocabulary is missing physics only when it removes more
/// than this from at least one channel. Calibrated on two kinds of logs whose model is taken
/// as complete (docs/discovery-proof.md): the synthetic calibration set of
/// tests/cases/calibration.toml (both strings, passive and closed-loop, regular and JONSWAP
/// seas, 120–600 s), whose largest structured component is ≤ 0.20 in every channel but GT001
/// on the softer string, where it reaches 2.15 (the stroke's replay through a string of
/// 8e4 N/m); and the published rig demos (tests/diagnose_demos.rs), where the vocabulary's
/// final model leaves the hookload 1.2–1.5 times its noise, structured by the stroke and the
/// direction, and a learned f(s, v) removes 1.4 of it summed over the five channels (held-out
/// gain 22 %, t 13.9) — the rig's own limit of the model, not physics a user is to be told is
/// missing; with 1.0 in every channel (3.0 in GT001) neither demo alarms.
pub const REPLAY_FLOOR: [f64; 5] = [1.0, 1.0, 1.0, 3.0, 1.0];

/// Held-out RMS per output channel, keyed by channel name (log units).
pub type ChannelRms = BTreeMap<String, f64>;

/// The held-out blocks of a log, as sample ranges `i..j`: [`BLOCK_S`] each from the split to
/// the end, stopping at the first with fewer than 20 samples.
pub(crate) fn heldout_block_ranges(exp: &Experiment, opts: &FitOptions) -> Vec<(usize, usize)> {
    let sp = split_of(exp, opts);
    let mut out = Vec::new();
    let mut i = sp.split;
    while i < sp.end {
        let t_end = exp.t[i] + BLOCK_S;
        let j = exp.t.partition_point(|&t| t < t_end).min(sp.end);
        if j - i < 20 {
            break;
        }
        out.push((i, j));
        i = j;
    }
    out
}

/// Held-out squared normalised residuals summed over channels, per 5 s block.
pub(crate) fn block_costs(exps: &[Experiment], preds: &[Prediction], opts: &FitOptions) -> Vec<f64> {
    let mut blocks = Vec::new();
    for (exp, pred) in exps.iter().zip(preds) {
        for (i, j) in heldout_block_ranges(exp, opts) {
            let (mut s, mut n) = (0.0, 0usize);
            for (k, meas) in exp.measured.iter().enumerate() {
                let Some(meas) = meas else { continue };
                for q in i..j {
                    let e = if q < pred.len {
                        (pred.out[k][q] - meas[q]) / SENSOR_SCALE[k]
                    } else {
                        1e3
                    };
                    s += e * e;
                    n += 1;
                }
            }
            blocks.push(s / n.max(1) as f64);
        }
    }
    blocks
}

/// The block test of `cand` against `base` (block costs of the same blocks): (mean improvement,
/// t-statistic).
pub(crate) fn t_stat(base: &[f64], cand: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = base.iter().zip(cand).map(|(a, b)| a - b).collect();
    let n = d.len() as f64;
    if n < 2.0 {
        return (0.0, 0.0);
    }
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (
        mean,
        if var > 0.0 {
            mean / (var / n).sqrt()
        } else if mean > 0.0 {
            f64::INFINITY
        } else {
            0.0
        },
    )
}
