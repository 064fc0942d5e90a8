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
use crate::identify::replay::{Experiment, N_OUT, Prediction, SENSOR_SCALE};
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
pub const REPLAY_FLOOR: [f64; N_OUT] = [1.0, 1.0, 1.0, 3.0, 1.0];

/// The number of held-out blocks of each log ([`heldout_block_ranges`]), in the order of
/// [`block_costs`]'s blocks.
pub(crate) fn block_counts(exps: &[Experiment], opts: &FitOptions) -> Vec<usize> {
    exps.iter().map(|e| heldout_block_ranges(e, opts).len()).collect()
}

/// The standard normal upper tail 1 − Φ(z) (Abramowitz and Stegun 7.1.26 for erfc, absolute
/// error below 1.5e-7).
fn upper_tail(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly =
        t * (0.254_829_592 + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-x * x).exp();
    if z >= 0.0 { 0.5 * erfc } else { 1.0 - 0.5 * erfc }
}

/// The critical t of the block test read on each of `logs` logs apart, so that the largest of
/// them is accepted as often by chance as one test at [`T_CRIT`] (Šidák: a per-log tail of
/// 1 − (1 − α)^(1/L), α the tail of [`T_CRIT`]); [`T_CRIT`] for one log. A term that acts in a
/// range of operation only one log visits (a transmitter that clips at the top of one log's
/// pressure swing) improves that log's blocks and leaves the others' at zero: the pooled t
/// is then √(q/(1 − q))·√B for a share q of improved blocks, however large the improvement.
pub fn t_crit_per_log(logs: usize) -> f64 {
    if logs <= 1 {
        return T_CRIT;
    }
    let alpha = upper_tail(T_CRIT);
    let target = 1.0 - (1.0 - alpha).powf(1.0 / logs as f64);
    let (mut lo, mut hi) = (T_CRIT, T_CRIT + 3.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if upper_tail(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The block test on each log's blocks apart (`counts` blocks each, in order; logs with fewer
/// than `min_blocks` blocks are not read alone): the largest t.
pub(crate) fn t_stat_per_log(base: &[f64], cand: &[f64], counts: &[usize], min_blocks: usize) -> f64 {
    let mut at = 0;
    let mut best = f64::NEG_INFINITY;
    for &n in counts {
        let end = (at + n).min(base.len()).min(cand.len());
        if end - at.min(end) >= min_blocks {
            best = best.max(t_stat(&base[at..end], &cand[at..end]).1);
        }
        at = end;
    }
    best
}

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
