//! Where a model fails: error figures and residual analysis of a replay against the log.
//!
//! Everything here is a pure function of the experiments and the model's predictions
//! ([`Prediction`], from `fit::predict_all`); nothing simulates. Conventions:
//!
//! - **Residual** e = y − ŷ (measured minus model), as MATLAB `resid`: a positive bias means
//!   the model reads low.
//! - **NRMSE fit %** exactly as MATLAB `compare`: fit = 100·(1 − ‖y − ŷ‖ / ‖y − mean(y)‖).
//!   100 % is a perfect model, 0 % is no better than the measured mean, negative is worse.
//!   Pooled over several logs (or a regime's scattered samples within one log), the
//!   denominator is Σ‖y_g − mean(y_g)‖² over the logs g, so runs at different pressures do not
//!   inflate it with the difference of their means.
//! - **Segments**: `heldout` = [split, end), `training` = [start, split) and `whole` =
//!   [start, end) of each log, with the split of [`split_of`] (the same as fitting uses).
//!   Samples the prediction does not reach (a diverged simulation) are left out and counted
//!   in [`ExperimentMetrics::predicted`].
//! - **Regimes** use the stroke rate v of [`stroke_rate`] (from the heave command, as the
//!   diagnosis does: independent of the model, so before/after compare the same samples):
//!   near-zero |v| < 2 cm/s vs sliding, extending v > 0 vs retracting v < 0, stroke bins
//!   over the measured stroke's range, first vs second half (by time) of the segment.
//! - **Whiteness** (as MATLAB `resid`): the log is irregular, so residuals, inputs and states
//!   are first resampled linearly onto a uniform grid at the log's median step
//!   ([`dsp::resample`]); correlations are normalised (mean removed) and compared with the
//!   99 % band ±2.58/√N of a white residual. The same band is used for the cross-correlations
//!   (residual at t + τ against the signal at t; τ > 0 means the signal leads the residual).
//! - **Spectrum**: single-sided Hann-window amplitude spectrum of the uniform residual
//!   ([`dsp::amplitude_spectrum`], as the thesis's Fig. 7.6).

use crate::data::channels::CHANNELS;
use crate::dsp;
use crate::identify::fit::{FitOptions, split_of};
use crate::identify::init::stroke_rate;
use crate::identify::replay::{Experiment, N_OUT, OUT_CHANNELS, Prediction, out_name};
use serde::Serialize;
use std::collections::BTreeMap;

/// Normal quantile of the two-sided 99 % band (MATLAB `resid`'s default confidence).
pub const Z99: f64 = 2.58;

/// Index of the fluid pressure PT002 in the output channels.
const K_FLUID: usize = 2;
/// Index of the stroke GT001 in the output channels.
const K_STROKE: usize = 3;

/// Unit of output k (log units).
pub fn out_unit(k: usize) -> &'static str {
    CHANNELS[OUT_CHANNELS[k]].unit
}

/// Settings of the analysis.
#[derive(Debug, Clone, Serialize)]
pub struct MetricsOptions {
    /// Stroke rates below this magnitude are "near zero" (reversals), m/s.
    pub near_zero_mps: f64,
    /// Number of equal-width stroke bins over the measured stroke range.
    pub stroke_bins: usize,
    /// Largest lag of the auto- and cross-correlations, s.
    pub max_lag_s: f64,
    /// Number of bins of the residual-against-variable curves.
    pub residual_bins: usize,
    /// Highest frequency kept in the residual spectra, Hz (capped at Nyquist).
    pub spectrum_max_hz: f64,
    /// Number of spectral peaks listed per channel.
    pub spectrum_peaks: usize,
}

impl Default for MetricsOptions {
    fn default() -> Self {
        MetricsOptions {
            near_zero_mps: 0.02,
            stroke_bins: 5,
            max_lag_s: 2.0,
            residual_bins: 20,
            spectrum_max_hz: 25.0,
            spectrum_peaks: 5,
        }
    }
}

/// Error figures of one output channel over a set of samples (log units).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct ErrorStats {
    /// Samples compared.
    pub n: usize,
    /// RMS of the residual.
    pub rms: f64,
    /// NRMSE fit, % (MATLAB `compare`).
    pub fit_pct: f64,
    /// Mean residual (measured − model).
    pub bias: f64,
    /// Largest |residual|.
    pub max_abs: f64,
}

/// Error figures of y against ŷ (one group).
pub fn error_stats(y: &[f64], yhat: &[f64]) -> ErrorStats {
    error_stats_pooled(&[(y, yhat)])
}

/// Error figures pooled over groups (logs); each group's own mean enters the NRMSE
/// denominator. Non-finite pairs are skipped; with no samples every figure is NaN.
pub fn error_stats_pooled(groups: &[(&[f64], &[f64])]) -> ErrorStats {
    let (mut n, mut se, mut sum_e, mut sd, mut max_abs) = (0usize, 0.0, 0.0, 0.0, 0.0f64);
    for (y, yhat) in groups {
        let pairs: Vec<(f64, f64)> = y
            .iter()
            .zip(yhat.iter())
            .map(|(a, b)| (*a, *b))
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let ybar = pairs.iter().map(|p| p.0).sum::<f64>() / pairs.len() as f64;
        for (a, b) in pairs {
            let e = a - b;
            n += 1;
            se += e * e;
            sum_e += e;
            sd += (a - ybar).powi(2);
            max_abs = max_abs.max(e.abs());
        }
    }
    if n == 0 {
        return ErrorStats {
            n,
            rms: f64::NAN,
            fit_pct: f64::NAN,
            bias: f64::NAN,
            max_abs: f64::NAN,
        };
    }
    let fit_pct = if sd > 0.0 {
        100.0 * (1.0 - se.sqrt() / sd.sqrt())
    } else {
        f64::NAN
    };
    ErrorStats {
        n,
        rms: (se / n as f64).sqrt(),
        fit_pct,
        bias: sum_e / n as f64,
        max_abs,
    }
}

/// NRMSE fit % of ŷ against y (MATLAB `compare`).
pub fn nrmse_fit(y: &[f64], yhat: &[f64]) -> f64 {
    error_stats(y, yhat).fit_pct
}

/// The error figures of one regime (a subset of a segment's samples).
#[derive(Debug, Clone, Serialize)]
pub struct Regime {
    /// Label, e.g. `near zero |v| < 0.02 m/s`, `stroke 0.30–0.36 m`.
    pub name: String,
    /// Which split it belongs to: `speed`, `direction`, `stroke` or `time`.
    pub kind: String,
    /// Samples in the regime (over every log).
    pub samples: usize,
    /// Error figures per output channel, keyed by channel name.
    pub channels: BTreeMap<String, ErrorStats>,
}

/// Error figures of one segment (held-out, training or whole) overall and by regime.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentMetrics {
    /// `heldout`, `training` or `whole`.
    pub segment: String,
    /// Samples (over every log).
    pub samples: usize,
    /// Duration, s (over every log).
    pub duration_s: f64,
    /// Error figures per output channel, keyed by channel name.
    pub channels: BTreeMap<String, ErrorStats>,
    /// The same split by regime.
    pub regimes: Vec<Regime>,
}

/// A normalised correlation function with its 99 % band.
#[derive(Debug, Clone, Serialize)]
pub struct Correlation {
    /// The other signal (`residual` for the autocorrelation).
    pub with: String,
    /// Lags, s.
    pub lags_s: Vec<f64>,
    /// Normalised correlation at each lag.
    pub r: Vec<f64>,
    /// Half-width of the 99 % band of a white residual, ±2.58/√N.
    pub band: f64,
    /// Uniform samples used.
    pub n: usize,
    /// Share of lags outside the band (lag 0 left out of the autocorrelation).
    pub outside_fraction: f64,
    /// Largest |r| (lag 0 left out of the autocorrelation).
    pub max_abs: f64,
    /// Lag of the largest |r|, s.
    pub lag_of_max_s: f64,
}

/// A peak of a spectrum.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Peak {
    /// Frequency, Hz.
    pub freq_hz: f64,
    /// Amplitude, log units.
    pub amp: f64,
}

/// Single-sided amplitude spectrum (Hann window).
#[derive(Debug, Clone, Serialize)]
pub struct Spectrum {
    /// Frequencies, Hz.
    pub freqs_hz: Vec<f64>,
    /// Amplitudes, log units (a sine of amplitude A shows as A).
    pub amps: Vec<f64>,
    /// The largest local maxima, largest first (0 Hz left out).
    pub peaks: Vec<Peak>,
}

/// The residual binned against a variable: mean ± std per bin.
#[derive(Debug, Clone, Serialize)]
pub struct Binned {
    /// The variable (`stroke_rate_mps`, `stroke_m`, `fluid_pressure_bar`, `time_s`).
    pub variable: String,
    /// Bin centres.
    pub centers: Vec<f64>,
    /// Mean residual per bin (NaN, printed null, where a bin is empty).
    pub mean: Vec<f64>,
    /// Standard deviation of the residual per bin.
    pub std: Vec<f64>,
    /// Samples per bin.
    pub count: Vec<usize>,
}

/// Residual analysis of one output channel on the held-out part of one log.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelAnalysis {
    /// Channel name.
    pub channel: String,
    /// Unit.
    pub unit: String,
    /// Autocorrelation of the residual, lags 0..max.
    pub autocorrelation: Correlation,
    /// Cross-correlation of the residual with the heave command, the rack force, the stroke
    /// rate and the stroke, lags −max..max.
    pub cross: Vec<Correlation>,
    /// Amplitude spectrum of the residual.
    pub spectrum: Spectrum,
    /// Residual against stroke rate, stroke, fluid pressure and time.
    pub binned: Vec<Binned>,
}

/// Residual analysis of one log's held-out part.
#[derive(Debug, Clone, Serialize)]
pub struct ResidualAnalysis {
    /// Segment analysed (`heldout`).
    pub segment: String,
    /// Step of the uniform grid, s (the log's median step).
    pub dt_s: f64,
    /// Uniform samples.
    pub n: usize,
    /// Per output channel present in the log.
    pub channels: Vec<ChannelAnalysis>,
}

/// Metrics of one log.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentMetrics {
    /// The log.
    pub name: String,
    /// Samples in the log.
    pub samples: usize,
    /// Samples the model predicted (less than `samples` if it diverged).
    pub predicted: usize,
    /// Whether the simulation diverged.
    pub diverged: bool,
    /// Time of the training/held-out split, s (log time).
    pub split_t_s: f64,
    /// Held-out, training and whole-log figures.
    pub segments: Vec<SegmentMetrics>,
    /// Residual analysis of the held-out part; None when it is too short (< 64 samples).
    pub residuals: Option<ResidualAnalysis>,
}

/// Every metric of a model against a set of logs (the `compare --json` output).
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Settings used.
    pub options: MetricsOptions,
    /// Held-out, training and whole figures pooled over every log.
    pub pooled: Vec<SegmentMetrics>,
    /// Per log.
    pub experiments: Vec<ExperimentMetrics>,
}

impl Metrics {
    /// The pooled segment named `segment` (`heldout`, `training`, `whole`).
    pub fn pooled_segment(&self, segment: &str) -> Option<&SegmentMetrics> {
        self.pooled.iter().find(|s| s.segment == segment)
    }
}

impl ExperimentMetrics {
    /// The segment named `segment`.
    pub fn segment(&self, segment: &str) -> Option<&SegmentMetrics> {
        self.segments.iter().find(|s| s.segment == segment)
    }
}

/// Per-log signals the analysis needs, computed once.
struct Ctx<'a> {
    exp: &'a Experiment,
    pred: &'a Prediction,
    /// Stroke rate (from the heave command), m/s.
    v: Vec<f64>,
    /// Stroke: measured, else predicted, m.
    stroke: Vec<f64>,
    /// Fluid pressure: measured, else predicted, bar.
    pressure: Vec<f64>,
    /// Last sample usable + 1 (log length capped by the prediction).
    usable: usize,
}

impl<'a> Ctx<'a> {
    fn new(exp: &'a Experiment, pred: &'a Prediction) -> Ctx<'a> {
        let usable = pred
            .len
            .min(exp.t.len())
            .min(pred.out.iter().map(|o| o.len()).min().unwrap_or(0));
        let pick = |k: usize| -> Vec<f64> {
            match &exp.measured[k] {
                Some(m) => m.clone(),
                None => {
                    let mut p = pred.out[k][..usable].to_vec();
                    p.resize(exp.t.len(), f64::NAN);
                    p
                }
            }
        };
        Ctx {
            exp,
            pred,
            v: stroke_rate(exp),
            stroke: pick(K_STROKE),
            pressure: pick(K_FLUID),
            usable,
        }
    }

    fn residual(&self, k: usize, i: usize) -> Option<f64> {
        let m = self.exp.measured[k].as_ref()?;
        if i >= self.usable {
            return None;
        }
        Some(m[i] - self.pred.out[k][i])
    }
}

fn segment_range(exp: &Experiment, sp: crate::identify::fit::Split, segment: &str, usable: usize) -> (usize, usize) {
    let (a, b) = match segment {
        "heldout" => (sp.split, sp.end),
        "training" => (sp.start, sp.split),
        _ => (sp.start, sp.end),
    };
    let b = b.min(usable).min(exp.t.len());
    (a.min(b), b)
}

/// Samples of each log selected by a predicate on the sample index.
type Selection = Vec<Vec<usize>>;

/// Whether sample i of a log (whose segment is the index range r) belongs to a regime.
type InRegime<'p> = &'p dyn Fn(&Ctx, usize, (usize, usize)) -> bool;

fn stats_of(ctxs: &[Ctx], sel: &Selection) -> BTreeMap<String, ErrorStats> {
    let mut out = BTreeMap::new();
    for k in 0..N_OUT {
        if !ctxs.iter().any(|c| c.exp.measured[k].is_some()) {
            continue;
        }
        let groups: Vec<(Vec<f64>, Vec<f64>)> = ctxs
            .iter()
            .zip(sel)
            .filter_map(|(c, idx)| {
                let m = c.exp.measured[k].as_ref()?;
                let idx: Vec<usize> = idx.iter().copied().filter(|&i| i < c.usable).collect();
                Some((
                    idx.iter().map(|&i| m[i]).collect(),
                    idx.iter().map(|&i| c.pred.out[k][i]).collect(),
                ))
            })
            .collect();
        let refs: Vec<(&[f64], &[f64])> = groups.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
        out.insert(out_name(k).to_string(), error_stats_pooled(&refs));
    }
    out
}

fn segment_metrics(ctxs: &[Ctx], opts: &FitOptions, mo: &MetricsOptions, segment: &str) -> SegmentMetrics {
    let ranges: Vec<(usize, usize)> = ctxs
        .iter()
        .map(|c| segment_range(c.exp, split_of(c.exp, opts), segment, c.usable))
        .collect();
    let all: Selection = ranges.iter().map(|&(a, b)| (a..b).collect()).collect();
    let samples = all.iter().map(|v| v.len()).sum();
    let duration_s = ctxs
        .iter()
        .zip(&ranges)
        .map(|(c, &(a, b))| if b > a { c.exp.t[b - 1] - c.exp.t[a] } else { 0.0 })
        .sum();
    let channels = stats_of(ctxs, &all);
    let mut regimes = Vec::new();
    let mut add = |name: String, kind: &str, pred: InRegime| {
        let sel: Selection = ctxs
            .iter()
            .zip(&ranges)
            .map(|(c, &r)| (r.0..r.1).filter(|&i| pred(c, i, r)).collect())
            .collect();
        let samples = sel.iter().map(|v| v.len()).sum();
        regimes.push(Regime {
            name,
            kind: kind.to_string(),
            samples,
            channels: stats_of(ctxs, &sel),
        });
    };
    let vz = mo.near_zero_mps;
    add(format!("near zero |v| < {vz} m/s"), "speed", &|c, i, _| {
        c.v[i].abs() < vz
    });
    add(format!("sliding |v| ≥ {vz} m/s"), "speed", &|c, i, _| {
        c.v[i].abs() >= vz
    });
    add("extending v > 0".into(), "direction", &|c, i, _| c.v[i] > 0.0);
    add("retracting v < 0".into(), "direction", &|c, i, _| c.v[i] < 0.0);
    let (mut s0, mut s1) = (f64::INFINITY, f64::NEG_INFINITY);
    for (c, &(a, b)) in ctxs.iter().zip(&ranges) {
        for &s in &c.stroke[a..b] {
            if s.is_finite() {
                s0 = s0.min(s);
                s1 = s1.max(s);
            }
        }
    }
    let nb = mo.stroke_bins.max(1);
    if s1 > s0 {
        let w = (s1 - s0) / nb as f64;
        for j in 0..nb {
            let lo = s0 + j as f64 * w;
            let hi = lo + w;
            let last = j + 1 == nb;
            add(format!("stroke {lo:.3}–{hi:.3} m"), "stroke", &move |c, i, _| {
                let s = c.stroke[i];
                s >= lo && (s < hi || (last && s <= hi))
            });
        }
    }
    let mid = |c: &Ctx, r: (usize, usize)| {
        if r.1 > r.0 {
            0.5 * (c.exp.t[r.0] + c.exp.t[r.1 - 1])
        } else {
            0.0
        }
    };
    add("first half".into(), "time", &|c, i, r| c.exp.t[i] < mid(c, r));
    add("second half".into(), "time", &|c, i, r| c.exp.t[i] >= mid(c, r));
    SegmentMetrics {
        segment: segment.to_string(),
        samples,
        duration_s,
        channels,
        regimes,
    }
}

/// Normalised autocorrelation of a uniformly sampled residual at lags 0..=max_lag (mean
/// removed; r[0] = 1). A constant or empty signal gives zeros.
pub fn autocorrelation(e: &[f64], max_lag: usize) -> Vec<f64> {
    let n = e.len();
    let mean = e.iter().sum::<f64>() / n.max(1) as f64;
    let d: Vec<f64> = e.iter().map(|x| x - mean).collect();
    let r0: f64 = d.iter().map(|x| x * x).sum();
    (0..=max_lag)
        .map(|k| {
            if r0 <= 0.0 || k >= n {
                return 0.0;
            }
            d[..n - k].iter().zip(&d[k..]).map(|(a, b)| a * b).sum::<f64>() / r0
        })
        .collect()
}

/// Normalised cross-correlation r(τ) = Σ e(t+τ)·u(t) / √(Σe²·Σu²) (means removed) at lags
/// τ = −max_lag..=max_lag samples, in that order.
pub fn cross_correlation(e: &[f64], u: &[f64], max_lag: usize) -> Vec<f64> {
    let n = e.len().min(u.len());
    let me = e[..n].iter().sum::<f64>() / n.max(1) as f64;
    let mu = u[..n].iter().sum::<f64>() / n.max(1) as f64;
    let de: Vec<f64> = e[..n].iter().map(|x| x - me).collect();
    let du: Vec<f64> = u[..n].iter().map(|x| x - mu).collect();
    let norm = (de.iter().map(|x| x * x).sum::<f64>() * du.iter().map(|x| x * x).sum::<f64>()).sqrt();
    let ml = max_lag as isize;
    (-ml..=ml)
        .map(|tau| {
            if norm <= 0.0 || tau.unsigned_abs() >= n {
                return 0.0;
            }
            let k = tau.unsigned_abs();
            let s: f64 = if tau >= 0 {
                de[k..].iter().zip(&du[..n - k]).map(|(a, b)| a * b).sum()
            } else {
                de[..n - k].iter().zip(&du[k..]).map(|(a, b)| a * b).sum()
            };
            s / norm
        })
        .collect()
}

/// Half-width of the 99 % band of a white residual's correlation with N samples: 2.58/√N.
pub fn confidence_band_99(n: usize) -> f64 {
    Z99 / (n.max(1) as f64).sqrt()
}

fn correlation(with: &str, lags: Vec<isize>, r: Vec<f64>, n: usize, dt: f64) -> Correlation {
    let band = confidence_band_99(n);
    let judged: Vec<(isize, f64)> = lags
        .iter()
        .zip(&r)
        .filter(|(l, _)| !(with == "residual" && **l == 0))
        .map(|(l, v)| (*l, *v))
        .collect();
    let outside = judged.iter().filter(|(_, v)| v.abs() > band).count();
    let (lag_max, max_abs) = judged.iter().fold(
        (0isize, 0.0f64),
        |acc, &(l, v)| if v.abs() > acc.1 { (l, v.abs()) } else { acc },
    );
    Correlation {
        with: with.to_string(),
        lags_s: lags.iter().map(|&l| l as f64 * dt).collect(),
        r,
        band,
        n,
        outside_fraction: if judged.is_empty() {
            0.0
        } else {
            outside as f64 / judged.len() as f64
        },
        max_abs,
        lag_of_max_s: lag_max as f64 * dt,
    }
}

/// Autocorrelation of a uniform residual with its band, lags 0..=max_lag at step dt.
pub fn whiteness(e: &[f64], max_lag: usize, dt: f64) -> Correlation {
    let max_lag = max_lag.min(e.len().saturating_sub(1));
    correlation(
        "residual",
        (0..=max_lag as isize).collect(),
        autocorrelation(e, max_lag),
        e.len(),
        dt,
    )
}

/// Cross-correlation of a uniform residual with signal `u` (named `with`) and its band.
pub fn cross_whiteness(with: &str, e: &[f64], u: &[f64], max_lag: usize, dt: f64) -> Correlation {
    let n = e.len().min(u.len());
    let max_lag = max_lag.min(n.saturating_sub(1));
    let ml = max_lag as isize;
    correlation(with, (-ml..=ml).collect(), cross_correlation(e, u, max_lag), n, dt)
}

/// Hann-window amplitude spectrum of a uniform residual up to `max_hz`, with its
/// `n_peaks` largest local maxima.
pub fn residual_spectrum(e: &[f64], dt: f64, max_hz: f64, n_peaks: usize) -> Spectrum {
    let (f, a) = dsp::amplitude_spectrum(e, dt);
    let keep = f.iter().take_while(|&&x| x <= max_hz).count();
    let (freqs_hz, amps) = (f[..keep].to_vec(), a[..keep].to_vec());
    let mut peaks: Vec<Peak> = (1..keep.saturating_sub(1))
        .filter(|&i| amps[i] >= amps[i - 1] && amps[i] > amps[i + 1])
        .map(|i| Peak {
            freq_hz: freqs_hz[i],
            amp: amps[i],
        })
        .collect();
    peaks.sort_by(|x, y| y.amp.total_cmp(&x.amp));
    peaks.truncate(n_peaks);
    Spectrum { freqs_hz, amps, peaks }
}

/// Mean ± std of `e` in `bins` equal-width bins of `x` over its finite range.
pub fn binned(variable: &str, x: &[f64], e: &[f64], bins: usize) -> Binned {
    let bins = bins.max(1);
    let pairs: Vec<(f64, f64)> = x
        .iter()
        .zip(e)
        .map(|(a, b)| (*a, *b))
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .collect();
    let x0 = pairs.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let x1 = pairs.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let mut out = Binned {
        variable: variable.to_string(),
        centers: Vec::new(),
        mean: Vec::new(),
        std: Vec::new(),
        count: Vec::new(),
    };
    if pairs.is_empty() {
        return out;
    }
    let w = if x1 > x0 { (x1 - x0) / bins as f64 } else { 1.0 };
    let mut s = vec![0.0; bins];
    let mut s2 = vec![0.0; bins];
    let mut c = vec![0usize; bins];
    for (a, b) in &pairs {
        let j = (((a - x0) / w) as usize).min(bins - 1);
        s[j] += b;
        s2[j] += b * b;
        c[j] += 1;
    }
    for j in 0..bins {
        out.centers.push(x0 + (j as f64 + 0.5) * w);
        out.count.push(c[j]);
        if c[j] == 0 {
            out.mean.push(f64::NAN);
            out.std.push(f64::NAN);
        } else {
            let m = s[j] / c[j] as f64;
            out.mean.push(m);
            out.std.push((s2[j] / c[j] as f64 - m * m).max(0.0).sqrt());
        }
    }
    out
}

/// Median step of a time vector, s.
pub fn median_step(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if d.is_empty() {
        return f64::NAN;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

fn residual_analysis(c: &Ctx, opts: &FitOptions, mo: &MetricsOptions) -> Option<ResidualAnalysis> {
    let (a, b) = segment_range(c.exp, split_of(c.exp, opts), "heldout", c.usable);
    if b < a + 64 {
        return None;
    }
    let t = &c.exp.t[a..b];
    let dt = median_step(t);
    if !dt.is_finite() {
        return None;
    }
    let uni = |x: &[f64]| dsp::resample(t, x, dt);
    let others: Vec<(&str, Vec<f64>)> = vec![
        ("heave_cmd_m", uni(&c.exp.heave[a..b])),
        ("wt001_rack_N", uni(&c.exp.rack[a..b])),
        ("stroke_rate_mps", uni(&c.v[a..b])),
        ("gt001_stroke_m", uni(&c.stroke[a..b])),
    ];
    let max_lag = ((mo.max_lag_s / dt).round() as usize).max(1);
    let mut channels = Vec::new();
    let mut n_uni = 0;
    for k in 0..N_OUT {
        if c.exp.measured[k].is_none() {
            continue;
        }
        let e: Vec<f64> = (a..b).map(|i| c.residual(k, i).unwrap_or(f64::NAN)).collect();
        let eu = uni(&e);
        n_uni = eu.len();
        let ml = max_lag.min(eu.len() / 4);
        let cross = others
            .iter()
            .map(|(name, u)| cross_whiteness(name, &eu, u, ml, dt))
            .collect();
        let binned = vec![
            binned("stroke_rate_mps", &c.v[a..b], &e, mo.residual_bins),
            binned("stroke_m", &c.stroke[a..b], &e, mo.residual_bins),
            binned("fluid_pressure_bar", &c.pressure[a..b], &e, mo.residual_bins),
            binned("time_s", t, &e, mo.residual_bins),
        ];
        channels.push(ChannelAnalysis {
            channel: out_name(k).to_string(),
            unit: out_unit(k).to_string(),
            autocorrelation: whiteness(&eu, ml, dt),
            cross,
            spectrum: residual_spectrum(&eu, dt, mo.spectrum_max_hz.min(0.5 / dt), mo.spectrum_peaks),
            binned,
        });
    }
    Some(ResidualAnalysis {
        segment: "heldout".into(),
        dt_s: dt,
        n: n_uni,
        channels,
    })
}

/// Every metric of the predictions `preds` (one per experiment, e.g. from
/// `fit::predict_all`) against the experiments, with the split of `opts`.
pub fn analyse(exps: &[Experiment], preds: &[Prediction], opts: &FitOptions, mo: &MetricsOptions) -> Metrics {
    let ctxs: Vec<Ctx> = exps.iter().zip(preds).map(|(e, p)| Ctx::new(e, p)).collect();
    const SEGMENTS: [&str; 3] = ["heldout", "training", "whole"];
    let pooled = SEGMENTS.iter().map(|s| segment_metrics(&ctxs, opts, mo, s)).collect();
    let experiments = ctxs
        .iter()
        .map(|c| {
            let one = std::slice::from_ref(c);
            let sp = split_of(c.exp, opts);
            ExperimentMetrics {
                name: c.exp.name.clone(),
                samples: c.exp.t.len(),
                predicted: c.usable,
                diverged: c.pred.diverged,
                split_t_s: c.exp.t.get(sp.split).copied().unwrap_or(f64::NAN),
                segments: SEGMENTS.iter().map(|s| segment_metrics(one, opts, mo, s)).collect(),
                residuals: residual_analysis(c, opts, mo),
            }
        })
        .collect();
    Metrics {
        options: mo.clone(),
        pooled,
        experiments,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_model_fits_100_and_mean_fits_0() {
        let y: Vec<f64> = (0..100).map(|i| (i as f64 * 0.1).sin()).collect();
        assert!((nrmse_fit(&y, &y) - 100.0).abs() < 1e-12);
        let m = y.iter().sum::<f64>() / y.len() as f64;
        assert!(nrmse_fit(&y, &vec![m; y.len()]).abs() < 1e-9);
    }
}
