//! The objective of a fit: the normalised residuals of every measured channel on the training
//! part of each log, where each log splits, the residuals' layout and channel sums, and the
//! whole-log predictions and held-out RMS of a model.

use super::FitOptions;
use crate::identify::replay::{Experiment, OUT_CHANNELS, Prediction, SENSOR_SCALE, simulate};
use crate::sim::model::Model;
use rayon::prelude::*;

/// Where a log splits into training and held-out samples.
#[derive(Debug, Clone, Copy)]
pub struct Split {
    /// First sample of the objective.
    pub start: usize,
    /// First held-out sample.
    pub split: usize,
    /// One past the last sample.
    pub end: usize,
}

/// The split of an experiment.
pub fn split_of(exp: &Experiment, opts: &FitOptions) -> Split {
    let t0 = exp.t[0];
    let t1 = exp.t[exp.t.len() - 1];
    Split {
        start: exp.index_at(t0 + opts.skip_s),
        split: exp.index_at(t0 + opts.train_fraction * (t1 - t0)),
        end: exp.t.len(),
    }
}

/// Normalised residuals of a prediction over samples [a, b), appended to `r`. Samples the
/// prediction does not reach (divergence) count as a large residual.
pub fn residuals_into(exp: &Experiment, pred: &Prediction, a: usize, b: usize, r: &mut Vec<f64>) {
    for (k, meas) in exp.measured.iter().enumerate() {
        let Some(meas) = meas else { continue };
        let scale = SENSOR_SCALE[k];
        for i in a..b {
            let e = if i < pred.len {
                (pred.out[k][i] - meas[i]) / scale
            } else {
                1e3
            };
            r.push(e);
        }
    }
}

/// The objective: residual vector of `model` on the training parts of `exps`.
pub fn training_residuals(model: &Model, exps: &[Experiment], opts: &FitOptions) -> Vec<f64> {
    let parts: Vec<Vec<f64>> = exps
        .par_iter()
        .map(|exp| {
            let sp = split_of(exp, opts);
            let pred = simulate(model, exp, sp.split, opts.step_s);
            let mut r = Vec::new();
            residuals_into(exp, &pred, sp.start, sp.split, &mut r);
            r
        })
        .collect();
    parts.concat()
}

pub(super) fn cost(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|x| x * x).sum::<f64>()
}

/// Where each output channel's training residuals sit in [`training_residuals`]' vector:
/// (channel, first index, one past the last).
pub fn residual_layout(exps: &[Experiment], opts: &FitOptions) -> Vec<(usize, usize, usize)> {
    let mut v = Vec::new();
    let mut at = 0;
    for exp in exps {
        let sp = split_of(exp, opts);
        let n = sp.split.saturating_sub(sp.start);
        for (k, meas) in exp.measured.iter().enumerate() {
            if meas.is_some() {
                v.push((k, at, at + n));
                at += n;
            }
        }
    }
    v
}

/// Sum of squared residuals per output channel of a training residual vector.
pub fn channel_sums(layout: &[(usize, usize, usize)], r: &[f64]) -> [f64; OUT_CHANNELS.len()] {
    let mut s = [0.0; OUT_CHANNELS.len()];
    for &(k, a, b) in layout {
        s[k] += r.get(a..b).map_or(0.0, |x| x.iter().map(|v| v * v).sum::<f64>());
    }
    s
}

/// The two gains of `sums` over a baseline's `base` (channel sums of squares): overall, and
/// averaged over the channels the baseline has.
pub fn gains(base: &[f64; OUT_CHANNELS.len()], sums: &[f64; OUT_CHANNELS.len()]) -> (f64, f64) {
    let present: Vec<usize> = (0..OUT_CHANNELS.len())
        .filter(|&k| base[k] > 0.0 && base[k].is_finite())
        .collect();
    let tb: f64 = present.iter().map(|&k| base[k]).sum();
    let ts: f64 = present.iter().map(|&k| sums[k]).sum();
    let overall = if tb > 0.0 { 1.0 - ts / tb } else { 0.0 };
    let channel = present.iter().map(|&k| 1.0 - sums[k] / base[k]).sum::<f64>() / present.len().max(1) as f64;
    (overall, channel)
}

/// Outputs of the model on the held-out parts, for reports: per experiment, the prediction
/// over the whole log.
pub fn predict_all(model: &Model, exps: &[Experiment], opts: &FitOptions) -> Vec<Prediction> {
    let t = std::time::Instant::now();
    let p = exps
        .par_iter()
        .map(|e| simulate(model, e, e.t.len(), opts.step_s))
        .collect();
    opts.work.0.predict.add(t);
    p
}

/// Held-out RMS per output channel (log units) and the normalised held-out cost (mean of
/// squared normalised residuals over every channel), from whole-log predictions.
pub fn heldout_rms(exps: &[Experiment], preds: &[Prediction], opts: &FitOptions) -> ([f64; OUT_CHANNELS.len()], f64) {
    let mut se = [0.0; OUT_CHANNELS.len()];
    let mut n = [0usize; OUT_CHANNELS.len()];
    for (exp, pred) in exps.iter().zip(preds) {
        let sp = split_of(exp, opts);
        for (k, meas) in exp.measured.iter().enumerate() {
            let Some(meas) = meas else { continue };
            for i in sp.split..sp.end {
                let e = if i < pred.len {
                    pred.out[k][i] - meas[i]
                } else {
                    1e3 * SENSOR_SCALE[k]
                };
                se[k] += e * e;
                n[k] += 1;
            }
        }
    }
    let rms: [f64; OUT_CHANNELS.len()] = std::array::from_fn(|k| {
        if n[k] > 0 {
            (se[k] / n[k] as f64).sqrt()
        } else {
            f64::NAN
        }
    });
    let present: Vec<usize> = (0..OUT_CHANNELS.len()).filter(|&k| n[k] > 0).collect();
    let norm = present.iter().map(|&k| (rms[k] / SENSOR_SCALE[k]).powi(2)).sum::<f64>() / present.len().max(1) as f64;
    (rms, norm)
}
