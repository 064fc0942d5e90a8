//! Physics nobody coded: after the vocabulary's search ends, is what remains still structured
//! beyond the sensors' noise, and which term — outside the vocabulary — removes it?
//!
//! 1. **Test.** The held-out residuals of every measured channel, over their sensor scales, go
//!    through [`structure::test`] (cross-fitted over blocks, argued there). Not significant:
//!    nothing to find, and nothing more is run.
//! 2. **Library.** [`propose::candidates`] writes custom effects of every kind (forces, flows,
//!    sensor terms; polynomial and not) started where the structure points.
//! 3. **Screen** (cheap, argued): every candidate starts neutral (its term is 0, or a sensor
//!    reads its truth), so the fitted model's training residual r₀ is every candidate's at its
//!    start. One replay per parameter, at a probe of 2 % of its range, gives the column
//!    J_j = ∂r/∂θ_j; the linearised least-squares step δ = −(JᵀJ)⁻¹Jᵀr₀ (clamped to the bounds)
//!    predicts what the candidate can remove, ‖r₀‖² − ‖r₀ + Jδ‖². The replay is inside: the
//!    columns carry what the string, the hydraulics and the sensors make of a term, not a
//!    one-step residual. Parameters whose column is zero at the start (a bump's centre and width
//!    while its amplitude is 0) keep the values the structure gave them. The linear prediction
//!    is an upper bound of the ranking's information only to first order, so not one but
//!    [`SCREEN_KEEP`] candidates go on.
//! 4. **Fit inside the replay.** The kept candidates are fitted (their own parameters, bounded
//!    Levenberg–Marquardt from the screened step) on the training part and scored on the
//!    held-out part as a vocabulary effect is (`diagnose`: the block Diebold–Mariano
//!    t ≥ [`T_CRIT`] and a gain of at least [`MIN_RELATIVE_GAIN`] overall or averaged over the
//!    channels), or by the same test on one log's blocks alone at the Šidák-adjusted
//!    [`t_crit_per_log`]: physics outside the vocabulary may act only in a range of operation
//!    one log visits (a clipping at the top of one log's pressure swing), and then the other
//!    logs' blocks, unchanged, dilute the pooled t whatever the improvement. The reported t is
//!    then the per-log t scaled to [`T_CRIT`]'s level. Only a candidate that passes becomes the
//!    proposal.
//! 5. **Sparse, stepwise.** The accepted term is refitted with the whole model; if the residual
//!    is still structured a second term is searched the same way, at most [`MAX_TERMS`]: forward
//!    stepwise selection with a held-out test at each step is the sparse-regression scheme here
//!    (the candidates' columns are nonlinear in their parameters, which rules out one
//!    L1-penalised regression over a fixed dictionary; the held-out block test is the guard
//!    against adding what only fits noise).
//!
//! 6. **Learned functions.** When no template removes the structure (or some is left), the
//!    missing term is learned as a function of the rig's state through the replay
//!    (`learned`: its identifiable part, what the vocabulary cannot make) and tested the same way;
//!    its shape is in `shapes`.
//!
//! `significant` in the verdict means that the residual is structured, that a term outside the
//! vocabulary (a template or a learned function) removes a real share of it on held-out data,
//! and that what it removes exceeds, in at least one channel, what a complete model's replay
//! leaves there ([`REPLAY_FLOOR`], calibrated on complete-model logs): a structure that no
//! physical term can reduce on held-out data, or that a term reduces only as far as a complete
//! model does, is the replay's own limit (the 15 ms log of a force with faster content, see
//! docs/replay.md; the stroke through the softer string), reported as a signature but not as
//! missing physics.
//!
//! Nothing reads names or metadata: the inputs are the logs' samples and the fitted model.

use crate::identify::fit::{self, FitOptions, JacobianUpdate, split_of};
use crate::identify::init::stroke_rate;
use crate::identify::learned;
use crate::identify::propose::{self, Context};
use crate::identify::replay::{Experiment, N_OUT, Prediction, SENSOR_SCALE, out_name};
use crate::identify::shape::Shape;
use crate::identify::significance::{
    ChannelRms, MIN_RELATIVE_GAIN, REPLAY_FLOOR, SCREEN_MARGIN, T_CRIT, block_costs, block_counts, t_crit_per_log,
    t_stat, t_stat_per_log,
};
use crate::identify::sparse;
use crate::identify::structure::{self, Map, Segment, Structure};
use crate::sim::effects::custom::{CustomEffect, CustomKind};
use crate::sim::model::{Model, ParamRef, Section};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// Candidates that go from the screen to a fit inside the replay.
pub const SCREEN_KEEP: usize = 4;
/// Terms a proposal may hold.
pub const MAX_TERMS: usize = 2;
/// Probe of the screening columns, as a fraction of a parameter's range.
const PROBE: f64 = 0.02;
/// The search's fits take Broyden-updated Jacobians (a fresh finite-difference one every fifth
/// iteration and before any stop): the held-out test decides, not the last 0.01 N of a fit.
const SEARCH_JACOBIAN: JacobianUpdate = JacobianUpdate::Broyden { refresh: 5 };

/// One proposed term: a custom effect in the model file's syntax, fitted.
#[derive(Debug, Clone, Serialize)]
pub struct Proposal {
    /// force | flow | sensor.
    pub kind: String,
    /// The term's name.
    pub name: String,
    /// For a sensor term, the channel it reads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The expression.
    pub expression: String,
    /// What it models, in words.
    pub description: String,
    /// Fitted parameters in their own units.
    pub params: BTreeMap<String, f64>,
    /// Their standard errors (same units), from the final fit.
    pub std_err: BTreeMap<String, f64>,
    /// Held-out RMS per channel of the final model with the proposal, fitted.
    pub heldout_rms: ChannelRms,
    /// Its normalised held-out cost.
    pub heldout_cost: f64,
    /// Held-out gain over the model without it (fraction of the cost).
    pub gain: f64,
    /// Held-out gain averaged over channels.
    pub channel_gain: f64,
    /// Block t-statistic of the held-out improvement.
    pub t_stat: f64,
    /// The `[[custom]]` table of the term.
    pub toml: String,
}

/// A candidate of the search, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct Tried {
    /// Search step (1 = first term).
    pub step: usize,
    /// The candidate's name.
    pub name: String,
    /// Its kind.
    pub kind: String,
    /// Cost the linearised step predicted it removes (training, normalised).
    pub screened_gain: f64,
    /// Held-out gain after its fit (None: screened out).
    pub gain: Option<f64>,
    /// Held-out block t-statistic after its fit.
    pub t_stat: Option<f64>,
    /// Whether it passed the test.
    pub significant: bool,
}

/// The `verdict.unexplained` object.
#[derive(Debug, Clone, Serialize)]
pub struct Unexplained {
    /// Something structured remains that a term outside the vocabulary removes.
    pub significant: bool,
    /// Whether the residual after the vocabulary is structured at all (see the module doc).
    pub structured: bool,
    /// What the residual follows, in words ("" when nothing).
    pub signature: String,
    /// The first proposed term (None when none passed).
    pub proposal: Option<Proposal>,
    /// Every proposed term, in the order added.
    pub terms: Vec<Proposal>,
    /// The whole final model with the proposal as custom effects (loadable as `--model`).
    pub model_toml: Option<String>,
    /// The candidates the search screened and fitted (templates and learned functions).
    pub tried: Vec<Tried>,
    /// The learned functions fitted through the replay (`learned`), the accepted one first:
    /// their shape over the range the logs cover, with its band and the unvisited regions.
    pub shapes: Vec<Shape>,
    /// The verdict on what is left, in words.
    pub summary: String,
    /// The structure test of the residual before the proposal.
    #[serde(skip)]
    pub structure: Structure,
    /// Residual map over stroke × stroke rate of the most structured channel, before.
    #[serde(skip)]
    pub map: Option<(String, Map)>,
    /// The same map after the proposal.
    #[serde(skip)]
    pub map_after: Option<Map>,
    /// The final model with the proposal (None when none).
    #[serde(skip)]
    pub model: Option<Model>,
    /// Its fit (estimates with standard errors).
    #[serde(skip)]
    pub fit: Option<fit::FitResult>,
    /// Its whole-log predictions.
    #[serde(skip)]
    pub preds: Option<Vec<Prediction>>,
}

/// The fitted model the search starts from: the vocabulary's final model and its scores.
pub struct Current<'a> {
    /// The model.
    pub model: &'a Model,
    /// Its whole-log predictions.
    pub preds: &'a [Prediction],
    /// Held-out RMS per channel.
    pub rms: [f64; N_OUT],
    /// Normalised held-out cost.
    pub cost: f64,
    /// Held-out block costs.
    pub blocks: &'a [f64],
    /// Fit only the candidate terms whose screened prediction can reach the held-out test's
    /// gain with a margin (`diagnose::Search::Screened`; see [`discover`]).
    pub screened: bool,
    /// Also learn the missing term as a function through the replay (`learned`) when no
    /// template removes the structure (on in `diagnose`'s default).
    pub learn: bool,
}

/// The held-out part of every experiment as the structure test takes it: residuals over the
/// sensor scales, and the measured states.
pub fn segments(exps: &[Experiment], preds: &[Prediction], opts: &FitOptions) -> Vec<Segment> {
    exps.iter()
        .zip(preds)
        .map(|(exp, pred)| {
            let sp = split_of(exp, opts);
            let range = sp.split..sp.end;
            let rate = stroke_rate(exp);
            let meas_or_pred = |k: usize, i: usize| match &exp.measured[k] {
                Some(m) => m[i],
                None if i < pred.len => pred.out[k][i],
                None => f64::NAN,
            };
            let residual = (0..N_OUT)
                .map(|k| {
                    range
                        .clone()
                        .map(|i| match &exp.measured[k] {
                            Some(m) if i < pred.len => (m[i] - pred.out[k][i]) / SENSOR_SCALE[k],
                            _ => f64::NAN,
                        })
                        .collect()
                })
                .collect();
            Segment {
                t: exp.t[range.clone()].to_vec(),
                stroke: range.clone().map(|i| meas_or_pred(3, i)).collect(),
                stroke_rate: rate[range.clone()].to_vec(),
                pressure: range.map(|i| meas_or_pred(2, i) * 1e5).collect(),
                residual,
            }
        })
        .collect()
}

fn names() -> Vec<&'static str> {
    (0..N_OUT).map(out_name).collect()
}

/// The operating range the data show.
pub fn context(exps: &[Experiment]) -> Context {
    let mut s: Vec<f64> = Vec::new();
    let (mut vmax, mut p, mut np, mut h, mut nh, mut dur) = (0.0f64, 0.0, 0usize, 0.0, 0usize, 0.0f64);
    for e in exps {
        if let Some(m) = &e.measured[3] {
            s.extend(m.iter().copied().filter(|x| x.is_finite()));
        }
        vmax = stroke_rate(e).iter().fold(vmax, |a, &v| a.max(v.abs()));
        if let Some(m) = &e.measured[2] {
            p += m.iter().sum::<f64>() * 1e5;
            np += m.len();
        }
        if let Some(m) = &e.measured[0] {
            h += m.iter().sum::<f64>();
            nh += m.len();
        }
        dur = dur.max(e.t.last().copied().unwrap_or(0.0) - e.t.first().copied().unwrap_or(0.0));
    }
    s.sort_by(f64::total_cmp);
    let q = |f: f64| s.get(((s.len() as f64 - 1.0) * f) as usize).copied().unwrap_or(0.5);
    Context {
        stroke_min_m: q(0.01),
        stroke_max_m: q(0.99),
        max_rate_mps: vmax,
        mean_pressure_pa: p / np.max(1) as f64,
        mean_hook_n: h / nh.max(1) as f64,
        duration_s: dur,
    }
}

/// The most structured channel (largest significant gain), for the map.
fn hottest(st: &Structure) -> Option<usize> {
    let names = names();
    st.channels
        .iter()
        .filter_map(|c| {
            let g = c
                .groups
                .iter()
                .filter(|g| g.significant)
                .map(|g| g.gain)
                .fold(f64::NAN, f64::max);
            g.is_finite().then_some((c.channel.as_str(), g))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .and_then(|(n, _)| names.iter().position(|x| *x == n))
}

fn refs(model: &Model, c: usize) -> Vec<ParamRef> {
    (0..model.custom[c].params.len())
        .filter(|&j| model.custom[c].params[j].min < model.custom[c].params[j].max)
        .map(|index| ParamRef {
            section: Section::Custom(c),
            index,
        })
        .collect()
}

/// The linearised screen of one candidate added to `base` (see the module doc): the predicted
/// training-cost reduction, the clamped step's parameter values and the predicted residual's
/// sums of squares per channel (`layout` as `fit::residual_layout`).
fn screen(
    base: &Model,
    cand: &CustomEffect,
    r0: &[f64],
    exps: &[Experiment],
    opts: &FitOptions,
    layout: &[(usize, usize, usize)],
) -> (f64, Model, [f64; N_OUT]) {
    let mut m = base.clone();
    m.custom.push(cand.clone());
    let c = m.custom.len() - 1;
    let params = refs(&m, c);
    let mut cols: Vec<(ParamRef, f64, Vec<f64>)> = Vec::new();
    for &p in &params {
        let info = &m.custom[c].params[p.index];
        let (x0, lo, hi) = (info.value, info.min, info.max);
        let mut h = PROBE * (hi - lo);
        if x0 + h > hi {
            h = -h;
        }
        if !h.is_finite() || h == 0.0 {
            continue;
        }
        let mut mp = m.clone();
        if mp.set(p, x0 + h).is_err() {
            continue;
        }
        let r = fit::training_residuals(&mp, exps, opts);
        if r.len() != r0.len() {
            continue;
        }
        let col: Vec<f64> = r.iter().zip(r0).map(|(a, b)| (a - b) / h).collect();
        if col.iter().all(|x| x.abs() < 1e-12) || col.iter().any(|x| !x.is_finite()) {
            continue;
        }
        cols.push((p, h, col));
    }
    let unchanged = fit::channel_sums(layout, r0);
    if cols.is_empty() {
        return (0.0, m, unchanged);
    }
    // Normal equations of min ‖r0 + J δ‖², a small ridge for conditioning.
    let n = cols.len();
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![0.0; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = cols[i].2.iter().zip(&cols[j].2).map(|(x, y)| x * y).sum();
            a[i][j] = s;
            a[j][i] = s;
        }
        b[i] = -cols[i].2.iter().zip(r0).map(|(x, y)| x * y).sum::<f64>();
    }
    for (i, row) in a.iter_mut().enumerate() {
        row[i] *= 1.0 + 1e-9;
        row[i] += 1e-300;
    }
    let Some(delta) = solve(a, b) else {
        return (0.0, m, unchanged);
    };
    let mut step = vec![0.0; n];
    for (i, (p, _, _)) in cols.iter().enumerate() {
        let info = &m.custom[c].params[p.index];
        let x = (info.value + delta[i]).clamp(info.min, info.max);
        step[i] = x - info.value;
    }
    let mut rr = r0.to_vec();
    for (i, (_, _, col)) in cols.iter().enumerate() {
        for (r, x) in rr.iter_mut().zip(col) {
            *r += x * step[i];
        }
    }
    let c0: f64 = r0.iter().map(|x| x * x).sum();
    let c1: f64 = rr.iter().map(|x| x * x).sum();
    for (i, (p, _, _)) in cols.iter().enumerate() {
        let x = m.custom[c].params[p.index].value + step[i];
        let _ = m.set(*p, x);
    }
    ((c0 - c1) / r0.len().max(1) as f64, m, fit::channel_sums(layout, &rr))
}

/// Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for k in 0..n {
        let p = (k..n).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))?;
        if a[p][k].abs() < 1e-300 {
            return None;
        }
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..n {
            let f = a[i][k] / a[k][k];
            for j in k..n {
                a[i][j] -= f * a[k][j];
            }
            b[i] -= f * b[k];
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|j| a[k][j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k][k];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// A scored model.
struct Scored {
    fit: fit::FitResult,
    preds: Vec<Prediction>,
    rms: [f64; N_OUT],
    cost: f64,
    blocks: Vec<f64>,
}

fn score(fit: fit::FitResult, exps: &[Experiment], opts: &FitOptions) -> Scored {
    let preds = fit::predict_all(&fit.model, exps, opts);
    let (rms, cost) = fit::heldout_rms(exps, &preds, opts);
    let blocks = block_costs(exps, &preds, opts);
    Scored {
        fit,
        preds,
        rms,
        cost,
        blocks,
    }
}

fn rms_map(rms: &[f64; N_OUT], exps: &[Experiment]) -> ChannelRms {
    (0..N_OUT)
        .filter(|&k| exps.iter().any(|e| e.measured[k].is_some()))
        .map(|k| (out_name(k).to_string(), rms[k]))
        .collect()
}

/// The held-out test of `cand` against `base` (as `diagnose` tests a vocabulary effect):
/// (gain, channel gain, t, significant).
/// Fewest held-out blocks of a log for its own block test (30 s: a log of 100 s or more).
pub const PER_LOG_MIN_BLOCKS: usize = 6;

fn test_against(
    base_rms: &[f64; N_OUT],
    base_cost: f64,
    base_blocks: &[f64],
    counts: &[usize],
    cand: &Scored,
) -> (f64, f64, f64, bool) {
    let (mean_d, pooled) = t_stat(base_blocks, &cand.blocks);
    // The pooled test, or the test on one log's blocks at the Šidák-adjusted critical value
    // (a term that acts only where one log goes).
    let per_log = t_stat_per_log(base_blocks, &cand.blocks, counts, PER_LOG_MIN_BLOCKS);
    let t = if pooled >= T_CRIT || counts.len() < 2 || per_log < t_crit_per_log(counts.len()) {
        pooled
    } else {
        T_CRIT * per_log / t_crit_per_log(counts.len())
    };
    let gain = mean_d / base_cost.max(1e-300);
    let present: Vec<usize> = (0..N_OUT)
        .filter(|&k| base_rms[k].is_finite() && base_rms[k] > 0.0)
        .collect();
    let channel_gain = present
        .iter()
        .map(|&k| 1.0 - (cand.rms[k] / base_rms[k]).powi(2))
        .sum::<f64>()
        / present.len().max(1) as f64;
    // Beyond what a complete model's replay leaves ([`REPLAY_FLOOR`]) in at least one channel.
    let beyond = present.iter().any(|&k| {
        let removed = (base_rms[k].powi(2) - cand.rms[k].powi(2)) / SENSOR_SCALE[k].powi(2);
        removed >= REPLAY_FLOOR[k]
    });
    let sig = t >= T_CRIT && (gain >= MIN_RELATIVE_GAIN || channel_gain >= MIN_RELATIVE_GAIN) && beyond;
    (gain, channel_gain, t, sig)
}

fn proposal_of(model: &Model, c: usize, fit: &fit::FitResult) -> Proposal {
    let e = &model.custom[c];
    let (kind, channel) = match &e.kind {
        CustomKind::Sensor { channel, .. } => ("sensor".to_string(), Some(channel.clone())),
        k => (k.as_str().to_string(), None),
    };
    let params = e.params.iter().map(|p| (p.name.clone(), p.value / p.factor)).collect();
    let std_err = e
        .params
        .iter()
        .filter_map(|p| {
            let full = format!("{}.{}", e.name, p.name);
            fit.estimates
                .iter()
                .find(|x| x.name == full)
                .map(|x| (p.name.clone(), x.std_err / p.factor))
        })
        .collect();
    Proposal {
        kind,
        name: e.name.clone(),
        channel,
        expression: e.expression.clone(),
        description: e.description.clone(),
        params,
        std_err,
        heldout_rms: ChannelRms::new(),
        heldout_cost: f64::NAN,
        gain: f64::NAN,
        channel_gain: f64::NAN,
        t_stat: f64::NAN,
        toml: e.to_toml(),
    }
}

/// Runs the test and, when the residual is structured, the search (see the module doc).
pub fn discover(
    exps: &[Experiment],
    cur: Current<'_>,
    opts: &FitOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Unexplained {
    let segs = segments(exps, cur.preds, opts);
    let st = structure::test(&segs, &names());
    let map = hottest(&st).map(|k| (out_name(k).to_string(), structure::map(&segs, k)));
    let mut out = Unexplained {
        significant: false,
        structured: st.significant,
        signature: st.signature.clone(),
        proposal: None,
        terms: Vec::new(),
        model_toml: None,
        tried: Vec::new(),
        shapes: Vec::new(),
        summary: if st.significant {
            String::new()
        } else {
            "nothing outside the vocabulary is missing: the residual is not structured beyond the sensors' noise".into()
        },
        structure: st.clone(),
        map,
        map_after: None,
        model: None,
        fit: None,
        preds: None,
    };
    if !st.significant {
        return out;
    }
    let ctx = context(exps);
    let mut base = Scored {
        fit: fit::FitResult {
            model: cur.model.clone(),
            estimates: Vec::new(),
            correlation: Vec::new(),
            train_cost: f64::NAN,
            iterations: 0,
            warnings: Vec::new(),
        },
        preds: cur.preds.to_vec(),
        rms: cur.rms,
        cost: cur.cost,
        blocks: cur.blocks.to_vec(),
    };
    let mut st_now = st;
    let mut accepted: Vec<(usize, f64, f64, f64)> = Vec::new();
    for step in 1..=MAX_TERMS {
        let used: Vec<String> = base.fit.model.custom.iter().map(|c| c.name.clone()).collect();
        let cands: Vec<CustomEffect> = propose::candidates(&ctx, &st_now)
            .into_iter()
            .filter(|c| !used.contains(&c.name))
            .collect();
        progress(&format!(
            "unexplained structure: screening {} candidate terms (step {step})",
            cands.len()
        ));
        let r0 = fit::training_residuals(&base.fit.model, exps, opts);
        let layout = fit::residual_layout(exps, opts);
        let reach = fit::GiveUp {
            base: fit::channel_sums(&layout, &r0),
            min_gain: MIN_RELATIVE_GAIN / SCREEN_MARGIN,
        };
        let mut screened: Vec<(f64, Model, &CustomEffect, [f64; N_OUT])> = cands
            .par_iter()
            .map(|c| {
                let (g, m, sums) = screen(&base.fit.model, c, &r0, exps, opts, &layout);
                (g, m, c, sums)
            })
            .collect();
        screened.sort_by(|a, b| b.0.total_cmp(&a.0));
        // Screened search: a term whose linearised step (the least-squares optimum of its own
        // parameters, the ones its fit moves) removes less than MIN_RELATIVE_GAIN /
        // SCREEN_MARGIN of the training error, overall and averaged over channels, is not fitted
        // (the argument of `diagnose::round_screened`; here the prediction is over exactly the
        // fitted parameters).
        let keep: Vec<(f64, Model, &CustomEffect)> = screened
            .iter()
            .filter(|s| s.0 > 0.0 && !(cur.screened && reach.abandons_sums(&s.3)))
            .take(SCREEN_KEEP)
            .map(|(g, m, c, _)| (*g, m.clone(), *c))
            .collect();
        progress(&format!(
            "fitting {} terms inside the replay: {}",
            keep.len(),
            keep.iter().map(|k| k.2.name.as_str()).collect::<Vec<_>>().join(", ")
        ));
        let fitted: Vec<(Scored, (f64, f64, f64, bool))> = keep
            .par_iter()
            .map(|(_, m, _)| {
                let c = m.custom.len() - 1;
                let mut o = opts.clone();
                o.params = refs(m, c);
                o.max_iter = 12;
                o.jacobian = SEARCH_JACOBIAN;
                let s = score(fit::fit(m, exps, &o, |_, _| {}), exps, &o);
                let t = test_against(&base.rms, base.cost, &base.blocks, &block_counts(exps, opts), &s);
                (s, t)
            })
            .collect();
        for (g, _, c, _) in &screened {
            let f = keep.iter().position(|k| k.2.name == c.name).map(|i| &fitted[i].1);
            out.tried.push(Tried {
                step,
                name: c.name.clone(),
                kind: c.kind.as_str().to_string(),
                screened_gain: *g,
                gain: f.map(|x| x.0),
                t_stat: f.map(|x| x.2),
                significant: f.is_some_and(|x| x.3),
            });
        }
        let Some((best, test)) = fitted
            .into_iter()
            .filter(|f| f.1.3)
            .min_by(|a, b| a.0.cost.total_cmp(&b.0.cost))
        else {
            break;
        };
        progress(&format!(
            "adding the term {}",
            best.fit.model.custom.last().map_or("", |c| c.name.as_str())
        ));
        // The accepted term refitted with the whole model (every default parameter, custom
        // ones included), kept only if it does not score worse than the term's own fit.
        let full = FitOptions {
            params: fit::default_params(&best.fit.model),
            jacobian: SEARCH_JACOBIAN,
            ..opts.clone()
        };
        let refit = score(fit::fit(&best.fit.model, exps, &full, |_, _| {}), exps, &full);
        let best = if refit.cost <= best.cost { refit } else { best };
        accepted.push((best.fit.model.custom.len() - 1, test.0, test.1, test.2));
        base = best;
        st_now = structure::test(&segments(exps, &base.preds, opts), &names());
        if !st_now.significant {
            break;
        }
    }
    // No template removes the structure (or some is left): learn the missing term as a
    // function through the replay (`learned`).
    let mut learned_terms: Vec<(usize, Vec<Vec<f64>>)> = Vec::new();
    if cur.learn && (accepted.is_empty() || st_now.significant) {
        let step = accepted.len() + 1;
        if let Some((scored, l, test)) = learn(exps, &base, opts, step, &mut out, progress)
            && test.3
        {
            match readable(exps, &base, &l, test, opts, step, &mut out, progress) {
                Some((sc, t)) => {
                    let c = sc.fit.model.custom.len() - 1;
                    progress(&format!(
                        "adding the readable term {}: {}",
                        sc.fit.model.custom[c].name, sc.fit.model.custom[c].expression
                    ));
                    accepted.push((c, t.0, t.1, t.2));
                    base = sc;
                }
                None => {
                    progress(&format!("adding the learned term {}", l.family.name));
                    let c = scored.fit.model.custom.len() - 1;
                    accepted.push((c, test.0, test.1, test.2));
                    learned_terms.push((c, l.cov));
                    base = scored;
                }
            }
        }
    }
    if accepted.is_empty() {
        out.summary = if out.shapes.is_empty() {
            "structured, but no term outside the vocabulary removes it on held-out data".into()
        } else {
            format!(
                "structured, but neither a template nor a learned function removes it on held-out data (best function: {}, held-out gain {:.0} %)",
                out.shapes[0].term,
                100.0 * out.shapes[0].gain
            )
        };
        return out;
    }
    let heldout = rms_map(&base.rms, exps);
    out.terms = accepted
        .iter()
        .map(|&(c, gain, channel_gain, t)| Proposal {
            heldout_rms: heldout.clone(),
            heldout_cost: base.cost,
            gain,
            channel_gain,
            t_stat: t,
            ..proposal_of(&base.fit.model, c, &base.fit)
        })
        .collect();
    for (c, cov) in &learned_terms {
        let e = &base.fit.model.custom[*c];
        if let Some(p) = out.terms.iter_mut().find(|p| p.name == e.name) {
            p.std_err = e
                .params
                .iter()
                .enumerate()
                .map(|(i, q)| (q.name.clone(), cov[i][i].max(0.0).sqrt() / q.factor))
                .collect();
        }
    }
    out.proposal = out.terms.first().cloned();
    out.significant = true;
    let compact: Vec<&str> = out
        .terms
        .iter()
        .filter(|p| {
            !learned_terms
                .iter()
                .any(|(c, _)| base.fit.model.custom[*c].name == p.name)
        })
        .map(|p| p.name.as_str())
        .collect();
    out.summary = if compact.len() == out.terms.len() {
        format!("missing physics outside the vocabulary: {}", compact.join(", "))
    } else {
        let shapes: Vec<String> = out
            .shapes
            .iter()
            .filter(|s| s.significant)
            .map(|s| format!("{} — {}", s.term, s.words))
            .collect();
        format!(
            "structure beyond what the vocabulary leaves{}; no compact term found for it, the learned function is proposed as a table term: {}",
            if compact.is_empty() {
                String::new()
            } else {
                format!(" (besides {})", compact.join(", "))
            },
            shapes.join("; ")
        )
    };
    out.model_toml = Some(base.fit.model.to_toml());
    out.map_after = out.map.as_ref().and_then(|(name, _)| {
        let k = names().iter().position(|x| x == name)?;
        Some(structure::map(&segments(exps, &base.preds, opts), k))
    });
    out.model = Some(base.fit.model.clone());
    out.fit = Some(base.fit);
    out.preds = Some(base.preds);
    out
}

/// The learned-function search (`learned`): screen every family by cross-validation on the
/// linearised system, fit the best through the replay, test on the held-out part as a template
/// is tested. Records the families in `out.tried` and the fitted shapes in `out.shapes` (best
/// first); returns the best fitted one with its test.
fn learn(
    exps: &[Experiment],
    base: &Scored,
    opts: &FitOptions,
    step: usize,
    out: &mut Unexplained,
    progress: &(dyn Fn(&str) + Sync),
) -> Option<(Scored, learned::Learned, (f64, f64, f64, bool))> {
    let r0 = fit::training_residuals(&base.fit.model, exps, opts);
    let vocab = learned::vocabulary_columns(&base.fit.model, exps, opts, &r0);
    let screened = learned::screen(&base.fit.model, exps, opts, &base.preds, &r0, &vocab, progress);
    let keep: Vec<&learned::Screened> = screened
        .iter()
        .filter(|s| learned::promising(s))
        .take(learned::KEEP)
        .collect();
    progress(&format!(
        "fitting {} learned functions inside the replay: {}",
        keep.len(),
        keep.iter()
            .map(|k| k.family.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let mut fitted: Vec<(Scored, learned::Learned, (f64, f64, f64, bool))> = keep
        .par_iter()
        .filter_map(|s| {
            let l = learned::fit_through_replay(s, &base.fit.model, exps, opts, &r0, &vocab)?;
            let r = fit::training_residuals(&l.model, exps, opts);
            let sc = score(fit::evaluate(&l.model, &r, opts), exps, opts);
            let t = test_against(&base.rms, base.cost, &base.blocks, &block_counts(exps, opts), &sc);
            progress(&format!(
                "{}: held-out gain {:.1} % (channels {:.1} %), t {:.2}",
                s.family.name,
                100.0 * t.0,
                100.0 * t.1,
                t.2
            ));
            Some((sc, l, t))
        })
        .collect();
    for s in &screened {
        let f = fitted.iter().find(|f| f.1.family.name == s.family.name).map(|f| f.2);
        out.tried.push(Tried {
            step,
            name: s.family.name.clone(),
            kind: s.family.kind.as_str().to_string(),
            screened_gain: s.cv_gain.0.max(s.cv_gain.1),
            gain: f.map(|x| x.0),
            t_stat: f.map(|x| x.2),
            significant: f.is_some_and(|x| x.3),
        });
    }
    // Best first: significant before not, then the lower held-out cost.
    fitted.sort_by(|a, b| b.2.3.cmp(&a.2.3).then(a.0.cost.total_cmp(&b.0.cost)));
    for (_, l, t) in &fitted {
        let mut sh = l.shape.clone();
        sh.gain = t.0;
        sh.t_stat = t.2;
        sh.significant = t.3;
        out.shapes.push(sh);
    }
    fitted.into_iter().next()
}

/// Share of the learned table's held-out gain a readable term must keep to replace it.
pub const READABLE_KEEP: f64 = 0.8;

/// A readable term from the learned function's shape (`sparse`): the expression the sparse
/// regression finds, added to `base` in place of the table and refitted inside the replay with
/// the vocabulary's parameters, kept when it passes the held-out test and keeps
/// [`READABLE_KEEP`] of the table's held-out gain. Records it in `out.tried`.
#[allow(clippy::too_many_arguments)]
fn readable(
    exps: &[Experiment],
    base: &Scored,
    l: &learned::Learned,
    table: (f64, f64, f64, bool),
    opts: &FitOptions,
    step: usize,
    out: &mut Unexplained,
    progress: &(dyn Fn(&str) + Sync),
) -> Option<(Scored, (f64, f64, f64, bool))> {
    let pts = sparse::points(&l.shape)?;
    let term = sparse::regress(&pts)?;
    let name = format!("{}_term", l.family.name.trim_start_matches("learned_"));
    let e = sparse::effect(
        &name,
        l.family.kind.clone(),
        &format!("{}: a compact form of the learned function", l.family.description),
        &term,
    )?;
    progress(&format!(
        "the learned function {} in {} atoms ({:.0} % of its variation): {}",
        l.family.name,
        term.atoms.len(),
        100.0 * term.explained,
        e.expression
    ));
    let mut m = base.fit.model.clone();
    m.custom.push(e);
    let mut o = opts.clone();
    o.params = fit::default_params(&m);
    o.max_iter = 12;
    o.jacobian = SEARCH_JACOBIAN;
    let sc = score(fit::fit(&m, exps, &o, |_, _| {}), exps, &o);
    let t = test_against(&base.rms, base.cost, &base.blocks, &block_counts(exps, opts), &sc);
    let keeps = t.0 >= READABLE_KEEP * table.0 || t.1 >= READABLE_KEEP * table.1;
    progress(&format!(
        "{name}: held-out gain {:.1} % (channels {:.1} %), t {:.2}; the table's {:.1} % ({:.1} %)",
        100.0 * t.0,
        100.0 * t.1,
        t.2,
        100.0 * table.0,
        100.0 * table.1
    ));
    out.tried.push(Tried {
        step,
        name: name.clone(),
        kind: l.family.kind.as_str().to_string(),
        screened_gain: term.explained,
        gain: Some(t.0),
        t_stat: Some(t.2),
        significant: t.3 && keeps,
    });
    (t.3 && keeps).then_some((sc, t))
}
