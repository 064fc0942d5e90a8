//! Which effect is missing: start from core + given effects, fit, try each effect of the
//! vocabulary the model lacks (refit), rank the candidates by held-out error over every
//! measured output, add the best when its improvement is real, repeat until nothing helps.
//!
//! # When is an improvement real?
//! Held-out data already guards against fitting noise, but residuals are strongly
//! autocorrelated (friction makes them come in runs over a wave period), so a small drop of
//! the held-out error can be chance or a parameter that merely bends to compensate. The test
//! is a Diebold–Mariano comparison on blocks: the held-out period is cut into 5 s blocks
//! (longer than the residuals' correlation time at these waves' 8–12 s periods half-cycles),
//! and for each block d_b = mean(e_base²) − mean(e_cand²) over every normalised output
//! channel. The best-ranked candidate is accepted when (a) its t-statistic over blocks
//! exceeds `T_CRIT` (≈ 3: a one-sided p < 0.005 even with few blocks), and (b) it removes at
//! least `MIN_RELATIVE_GAIN` of the normalised held-out cost, or of the held-out MSE averaged
//! over the channels each relative to the baseline's own error in that channel — a practical
//! effect size: a missing physical effect removes a visible share of the error in the
//! channels its physics touches (the pressures, or hookload and WOB, or the stroke), while a
//! spurious one bends a parameter to shave a little structural mismatch. Both guard against
//! overfitting; (b) also makes "nothing is missing" the answer when the model is complete and
//! every candidate only shaves the noise. Among significant candidates the simplest one that
//! the best does not beat significantly is taken (parsimony).

use crate::identify::fit::{self, FitOptions, FitResult, JacobianUpdate, TrustRegion, split_of};
use crate::identify::init::{candidate_start, initial_guess, stroke_rate};
use crate::identify::replay::{Experiment, N_OUT, Prediction, out_name};
pub use crate::identify::significance::{BLOCK_S, ChannelRms, MIN_RELATIVE_GAIN, SCREEN_MARGIN, T_CRIT};
pub(crate) use crate::identify::significance::{block_costs, t_stat};
use crate::sim::effects::EffectId;
use crate::sim::model::{Model, ParamRef};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// Most effects added in one diagnosis.
pub const MAX_ADDED: usize = 4;
/// The diagnosis's fits stop when a fresh Jacobian predicts less than this fraction of the
/// cost left to remove ([`Search::Screened`]; see `fit::fit_with`).
pub const PREDICTED_TOL: f64 = 1e-4;
/// The diagnosis's fits stop when their last `fit::PROGRESS_WINDOW` iterations removed less
/// than this fraction of the cost together ([`Search::Screened`]; see `fit::fit_with`).
pub const PROGRESS_TOL: f64 = 1e-3;
/// Why a diagnosis cannot run.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    /// No log was given.
    #[error("no logs to diagnose")]
    NoLogs,
    /// The logs are too short for the block test (`identify::evidence::check_diagnose`).
    #[error(transparent)]
    NotEnoughData(#[from] crate::identify::evidence::NotEnoughData),
    /// The starting effects do not make a model (e.g. two seal laws that exclude each other).
    #[error("the starting effects {effects:?} do not make a model")]
    StartModel {
        /// The starting effects as given.
        effects: Vec<EffectId>,
        /// What the model builder said.
        #[source]
        source: crate::sim::model::ModelError,
    },
}

/// For callers that still report errors as text (the app's background jobs): the error and
/// its causes, each once.
impl From<DiagnoseError> for String {
    fn from(e: DiagnoseError) -> String {
        let mut out = e.to_string();
        let mut cause = std::error::Error::source(&e);
        while let Some(c) = cause {
            out.push_str(": ");
            out.push_str(&c.to_string());
            cause = c.source();
        }
        out
    }
}

/// One candidate tried.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    /// Effect id.
    pub effect: EffectId,
    /// Effects it replaced (lugre replaces coulomb_friction and stribeck).
    pub replaces: Vec<EffectId>,
    /// Held-out RMS per channel.
    pub heldout_rms: ChannelRms,
    /// Normalised held-out cost (mean squared normalised residual over channels).
    pub heldout_cost: f64,
    /// Relative improvement of the normalised held-out cost over the baseline of its round.
    pub gain: f64,
    /// Held-out MSE removed per channel relative to the baseline's, averaged over channels.
    pub channel_gain: f64,
    /// Block t-statistic of the improvement.
    pub t_stat: f64,
    /// Whether the improvement is real (both criteria).
    pub significant: bool,
    /// Fitted parameters of the effect.
    pub params: BTreeMap<String, f64>,
}

/// The evidence for an effect that was added: residual signatures before and after.
#[derive(Debug, Clone, Serialize)]
pub struct Evidence {
    /// Effect id.
    pub effect: EffectId,
    /// What the effect leaves in data when missing (docs/rig.md §6).
    pub signature: String,
    /// Each signature metric: name, value before, value after, share removed.
    pub metrics: Vec<SignatureMetric>,
}

/// A residual signature measured before and after adding an effect.
#[derive(Debug, Clone, Serialize)]
pub struct SignatureMetric {
    /// What is measured.
    pub name: String,
    /// Before.
    pub before: f64,
    /// After.
    pub after: f64,
    /// 1 − after/before.
    pub removed: f64,
}

/// One round of the search.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    /// Effects of the model at the start of the round.
    pub effects: Vec<EffectId>,
    /// Held-out RMS of that model.
    pub heldout_rms: ChannelRms,
    /// Its normalised held-out cost.
    pub heldout_cost: f64,
    /// Candidates, best first.
    pub candidates: Vec<Candidate>,
}

/// `{"heldout_rms": {...}}`.
#[derive(Debug, Clone, Serialize)]
pub struct Baseline {
    /// Held-out RMS per channel.
    pub heldout_rms: ChannelRms,
    /// Normalised held-out cost.
    pub heldout_cost: f64,
}

/// The verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// Effects found missing, in the order added; empty if none.
    pub missing: Vec<EffectId>,
    /// Effects of the final model.
    pub final_effects: Vec<EffectId>,
    /// Held-out RMS of the final model.
    pub final_heldout_rms: ChannelRms,
    /// Its normalised held-out cost.
    pub final_heldout_cost: f64,
    /// What the vocabulary leaves unexplained: the residual's structure and a proposed term
    /// outside the vocabulary (`identify::discover`); None when discovery was not run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unexplained: Option<crate::identify::discover::Unexplained>,
    /// What the block test could have seen on the final model: an empty `missing` means
    /// "nothing missing of at least this size" only where `power.sufficient`.
    pub power: crate::identify::evidence::Power,
}

/// The whole diagnosis (the `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct Diagnosis {
    /// Effects the diagnosis started from.
    pub start_effects: Vec<EffectId>,
    /// The fitted starting model's held-out error.
    pub baseline: Baseline,
    /// Candidates of the first round, best first.
    pub candidates: Vec<Candidate>,
    /// Every round.
    pub rounds: Vec<Round>,
    /// For each effect added, the residual signatures it removed.
    pub evidence: Vec<Evidence>,
    /// The verdict.
    pub verdict: Verdict,
    /// Parameters of the final model with standard errors.
    pub final_fit: FitResult,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// The fitted starting model and the final model, for reports.
    #[serde(skip)]
    pub models: (Model, Model),
}

fn rms_map(rms: &[f64; N_OUT], exps: &[Experiment]) -> ChannelRms {
    (0..N_OUT)
        .filter(|&k| exps.iter().any(|e| e.measured[k].is_some()))
        .map(|k| (out_name(k).to_string(), rms[k]))
        .collect()
}

/// Candidates for a model: effects it lacks and may hold, each with the effects it replaces
/// there (its spec's `ident.replaces` the model holds: lugre replaces coulomb_friction/stribeck);
/// an effect a present one supersedes is not offered (coulomb_friction/stribeck beside lugre).
pub fn candidates_for(model: &Model) -> Vec<(EffectId, Vec<EffectId>)> {
    let mut v = Vec::new();
    for e in EffectId::ALL {
        if model.has(e) {
            continue;
        }
        let replaces: Vec<EffectId> = e
            .spec()
            .ident
            .replaces
            .iter()
            .copied()
            .filter(|r| model.has(*r))
            .collect();
        if model
            .effects
            .keys()
            .filter(|o| !replaces.contains(o))
            .all(|&o| o.compatible_with(e))
        {
            v.push((e, replaces));
        }
    }
    v
}

/// The parameters refitted with a candidate effect `e` in model `m`: its own fitted ones, the
/// mass and gas volume, and those of the other effects' parameters that trade off against a
/// new term (their specs' `ident.refit_beside_candidate`).
fn candidate_params(m: &Model, e: EffectId) -> Vec<crate::sim::model::ParamRef> {
    use crate::sim::model::{ParamRef, Section, core_ix};
    let mut v = fit::effect_params(e);
    v.push(ParamRef {
        section: Section::Core,
        index: core_ix::MASS,
    });
    v.push(ParamRef {
        section: Section::Core,
        index: core_ix::GAS_VOLUME,
    });
    for &other in m.effects.keys().filter(|&&o| o != e) {
        v.extend(fit::effect_keys(other, other.spec().ident.refit_beside_candidate));
    }
    v.sort();
    v.dedup();
    v
}

struct Fitted {
    fit: FitResult,
    preds: Vec<Prediction>,
    rms: [f64; N_OUT],
    cost: f64,
    blocks: Vec<f64>,
}

fn fit_and_score(model: &Model, exps: &[Experiment], opts: &FitOptions) -> Fitted {
    score(fit::fit(model, exps, opts, |_, _| {}), exps, opts)
}

fn score(fit: FitResult, exps: &[Experiment], opts: &FitOptions) -> Fitted {
    let preds = fit::predict_all(&fit.model, exps, opts);
    let (rms, cost) = fit::heldout_rms(exps, &preds, opts);
    let blocks = block_costs(exps, &preds, opts);
    Fitted {
        fit,
        preds,
        rms,
        cost,
        blocks,
    }
}

/// How the diagnosis runs its fits.
#[derive(Debug, Clone)]
pub struct DiagnoseOptions {
    /// The Jacobian of every fit (see [`JacobianUpdate`]).
    pub jacobian: JacobianUpdate,
    /// After the vocabulary's search, test the residual for structure and search for a term
    /// outside the vocabulary (`identify::discover`).
    pub discover: bool,
    /// Within discovery, also learn the missing term as a function through the replay when no
    /// template removes the structure (`identify::learned`).
    pub learn: bool,
    /// How each round's candidates are refitted.
    pub search: Search,
    /// How every fit keeps its steps within the trust region and the bounds.
    pub trust_region: TrustRegion,
    /// Where every fit of the diagnosis counts its work ([`crate::identify::fit::Work`]).
    pub work: crate::identify::fit::Work,
}

/// How a round refits its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// Every candidate from its neutral start, refitted to the iteration limit or the stall
    /// test, the slower previous method (see `identify::bench`).
    Exhaustive,
    /// The same ranking and test, cheaper, see [`round_screened`]: warm starts from
    /// the previous round, the baseline's Jacobian columns computed once per round and shared
    /// by every candidate's screen, candidates screened by their Gauss–Newton prediction and
    /// refitted only while they can still reach the test's gain, every fit (the starting one,
    /// the candidates', the accepted model's) stopped when a fresh Jacobian predicts less than
    /// [`PREDICTED_TOL`] of its cost left to remove, and discovery's candidate terms fitted only
    /// when their screen can reach the test's gain (`discover::Current::screened`).
    Screened,
}

/// The diagnosis takes `fit`'s default Jacobian ([`JacobianUpdate::Broyden`], a fresh
/// finite-difference one every fifth iteration and before any stop), the screened search and the
/// box trust region ([`TrustRegion::Box`]). With the box every hidden effect of the synthetic
/// sweep is found as itself, the three seal laws included: with the step scaled as a whole, fits
/// crept where a seal level sat at its bound or the Stribeck velocity in a flat direction (the
/// starting fit of hidden viscous_friction on 300 s logs went to its 25-iteration limit at 10⁻⁵
/// per iteration), and hidden coulomb_friction and stribeck gave lugre, lugre gave
/// coulomb_friction — and Broyden's update changed verdicts because of it. With the box, Broyden
/// and finite differences at every iteration give the same verdicts on the sweep (120–150 s and
/// 300 s logs) and both demos; Broyden's sweep took 216 s against 236 s at 300 s, 100.9 against
/// 105.3 s at 120–150 s. The previous method is `identify::bench::previous_diagnose`; `crowntwin bench diagnose`
/// runs both (docs/performance.md).
impl Default for DiagnoseOptions {
    fn default() -> Self {
        DiagnoseOptions {
            jacobian: JacobianUpdate::default(),
            discover: true,
            learn: true,
            search: Search::Screened,
            trust_region: TrustRegion::Box,
            work: Default::default(),
        }
    }
}

/// Runs the diagnosis from `start` effects on the experiments; `progress(message)` reports.
pub fn diagnose(
    exps: &[Experiment],
    start: &[EffectId],
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Diagnosis, DiagnoseError> {
    diagnose_with(exps, start, progress, &DiagnoseOptions::default())
}

/// [`diagnose`] with options.
pub fn diagnose_with(
    exps: &[Experiment],
    start: &[EffectId],
    progress: &(dyn Fn(&str) + Sync),
    dopts: &DiagnoseOptions,
) -> Result<Diagnosis, DiagnoseError> {
    if exps.is_empty() {
        return Err(DiagnoseError::NoLogs);
    }
    let mut model = Model::new("diagnosis", start).map_err(|source| DiagnoseError::StartModel {
        effects: start.to_vec(),
        source,
    })?;
    initial_guess(&mut model, exps);
    diagnose_model(exps, model, progress, dopts)
}

/// [`diagnose_with`] from a whole model (a model file's values, custom effects included) instead
/// of a list of effects with values guessed from the logs: the starting model is refitted, then
/// the search runs as from a list.
pub fn diagnose_model(
    exps: &[Experiment],
    model: Model,
    progress: &(dyn Fn(&str) + Sync),
    dopts: &DiagnoseOptions,
) -> Result<Diagnosis, DiagnoseError> {
    let wall = std::time::Instant::now();
    if exps.is_empty() {
        return Err(DiagnoseError::NoLogs);
    }
    let start = model.effect_ids();
    progress("fitting the starting model");
    let screened = dopts.search == Search::Screened;
    let tune = |o: FitOptions| FitOptions {
        jacobian: dopts.jacobian,
        predicted_tol: if screened { PREDICTED_TOL } else { 0.0 },
        progress_tol: if screened { PROGRESS_TOL } else { 0.0 },
        trust_region: dopts.trust_region,
        work: dopts.work.clone(),
        ..o
    };
    let opts = tune(FitOptions::for_model(&model));
    crate::identify::evidence::check_diagnose(exps, &opts)?;
    let model = fit::scan_start(&model, exps, &opts, &opts.params);
    let mut cur = fit_and_score(&model, exps, &opts);
    progress(&format!(
        "starting model fitted: {} iterations, training cost {:.4}, held-out cost {:.4}",
        cur.fit.iterations, cur.fit.train_cost, cur.cost
    ));
    let baseline = Baseline {
        heldout_rms: rms_map(&cur.rms, exps),
        heldout_cost: cur.cost,
    };
    let fitted_start = cur.fit.model.clone();
    let mut rounds = Vec::new();
    let mut missing = Vec::new();
    let mut evidence = Vec::new();
    // Each candidate's own fitted parameters from the last round it was tried in (warm starts).
    let mut warm: BTreeMap<EffectId, Vec<(ParamRef, f64)>> = BTreeMap::new();
    while missing.len() < MAX_ADDED {
        let base_model = cur.fit.model.clone();
        let cands = candidates_for(&base_model);
        if cands.is_empty() {
            break;
        }
        progress(&format!("trying {} candidates", cands.len()));
        let prepared: Vec<Prepared> = cands
            .iter()
            .map(|(e, replaces)| prepare(&base_model, *e, replaces, exps, tune))
            .collect();
        let mut tried: Vec<(Candidate, Fitted)> = if screened {
            round_screened(&base_model, &cur, &prepared, &warm, exps, progress)
        } else {
            prepared
                .par_iter()
                .map(|p| {
                    let m = fit::scan_start(&p.model, exps, &p.opts, &fit::effect_params(p.effect));
                    candidate_of(p, fit_and_score(&m, exps, &p.opts), &cur, exps)
                })
                .collect()
        };
        for (c, f) in &tried {
            let own = fit::effect_params(c.effect)
                .into_iter()
                .filter_map(|p| f.fit.model.get(p).map(|v| (p, v)))
                .collect();
            warm.insert(c.effect, own);
        }
        tried.sort_by(|a, b| a.0.heldout_cost.total_cmp(&b.0.heldout_cost));
        // Parsimony: a simpler significant candidate (fewer fitted parameters) goes first
        // when the best is not significantly better than it on the same blocks (e.g.
        // coulomb_friction before lugre when the data show no presliding).
        if let Some(best) = tried.first().filter(|b| b.0.significant) {
            let n_best = fit::effect_params(best.0.effect).len();
            let simpler = tried
                .iter()
                .enumerate()
                .skip(1)
                .filter(|(_, c)| c.0.significant && fit::effect_params(c.0.effect).len() < n_best)
                .filter(|(_, c)| t_stat(&c.1.blocks, &best.1.blocks).1 < T_CRIT)
                .min_by_key(|(_, c)| fit::effect_params(c.0.effect).len())
                .map(|(i, _)| i);
            for (c, f) in tried.iter().skip(1).filter(|c| c.0.significant) {
                progress(&format!(
                    "{} against {}: block t {:.2}",
                    best.0.effect,
                    c.effect,
                    t_stat(&f.blocks, &best.1.blocks).1
                ));
            }
            if let Some(i) = simpler {
                let c = tried.remove(i);
                tried.insert(0, c);
            }
        }
        let round = Round {
            effects: base_model.effect_ids(),
            heldout_rms: rms_map(&cur.rms, exps),
            heldout_cost: cur.cost,
            candidates: tried.iter().map(|(c, _)| c.clone()).collect(),
        };
        rounds.push(round);
        let Some((best, best_fit)) = tried.into_iter().next() else {
            break;
        };
        if !best.significant {
            break;
        }
        progress(&format!("adding {}", best.effect));
        // Full refit of the accepted model from the candidate's estimates.
        let full = tune(FitOptions::for_model(&best_fit.fit.model));
        let refit = fit_and_score(&best_fit.fit.model, exps, &full);
        progress(&format!(
            "{} refitted in full: {} iterations, training cost {:.4} (the candidate's {:.4}), held-out cost {:.4} (the candidate's {:.4})",
            best.effect, refit.fit.iterations, refit.fit.train_cost, best_fit.fit.train_cost, refit.cost, best_fit.cost
        ));
        let refit = if refit.cost <= best_fit.cost { refit } else { best_fit };
        evidence.push(signatures(best.effect, exps, &cur.preds, &refit.preds, &opts));
        missing.push(best.effect);
        warm.remove(&best.effect);
        cur = refit;
    }
    let unexplained = dopts.discover.then(|| {
        progress("testing what the vocabulary leaves for structure");
        crate::identify::discover::discover(
            exps,
            crate::identify::discover::Current {
                model: &cur.fit.model,
                preds: &cur.preds,
                rms: cur.rms,
                cost: cur.cost,
                blocks: &cur.blocks,
                screened,
                learn: dopts.learn,
            },
            &opts,
            progress,
        )
    });
    let final_effects = cur.fit.model.effect_ids();
    let final_heldout_rms = rms_map(&cur.rms, exps);
    let power = crate::identify::evidence::Power::of(&cur.blocks, &final_heldout_rms);
    let verdict = Verdict {
        missing,
        final_effects,
        final_heldout_rms,
        final_heldout_cost: cur.cost,
        unexplained,
        power,
    };
    let candidates = rounds.first().map(|r| r.candidates.clone()).unwrap_or_default();
    Ok(Diagnosis {
        start_effects: start,
        baseline,
        candidates,
        rounds,
        evidence,
        verdict,
        models: (fitted_start, cur.fit.model.clone()),
        final_fit: cur.fit,
        wall_seconds: wall.elapsed().as_secs_f64(),
    })
}

/// A candidate of a round ready to fit: the baseline with the effect added at its neutral
/// values, and the options of its refit.
struct Prepared {
    effect: EffectId,
    replaces: Vec<EffectId>,
    model: Model,
    opts: FitOptions,
}

fn prepare(
    base: &Model,
    e: EffectId,
    replaces: &[EffectId],
    exps: &[Experiment],
    tune: impl Fn(FitOptions) -> FitOptions,
) -> Prepared {
    let mut m = base.clone();
    for r in replaces {
        m.remove_effect(*r);
    }
    // Adding the effect cannot fail: incompatible ones were removed above. It starts from its
    // neutral values (the baseline's behaviour), so the refit can only improve on the
    // baseline; scans then look for its level.
    let _ = m.add_effect(e);
    candidate_start(&mut m, base, e, exps);
    // Refit the new effect with the parameters it trades off against (levels of the seal law,
    // viscous slope, mass, gas volume, orifice); the accepted candidate is refitted in full as
    // the next round's baseline.
    let mut o = tune(FitOptions::for_model(&m));
    o.params = candidate_params(&m, e);
    o.max_iter = 15;
    Prepared {
        effect: e,
        replaces: replaces.to_vec(),
        model: m,
        opts: o,
    }
}

/// A fitted candidate scored against the round's baseline `cur`.
fn candidate_of(p: &Prepared, f: Fitted, cur: &Fitted, exps: &[Experiment]) -> (Candidate, Fitted) {
    let (mean_d, t) = t_stat(&cur.blocks, &f.blocks);
    let gain = mean_d / cur.cost.max(1e-300);
    let present: Vec<usize> = (0..N_OUT)
        .filter(|&k| cur.rms[k].is_finite() && cur.rms[k] > 0.0)
        .collect();
    let channel_gain = present
        .iter()
        .map(|&k| 1.0 - (f.rms[k] / cur.rms[k]).powi(2))
        .sum::<f64>()
        / present.len().max(1) as f64;
    let params = fit::effect_params(p.effect)
        .into_iter()
        .filter_map(|q| f.fit.model.get(q).map(|v| (f.fit.model.param_name(q), v)))
        .collect();
    let c = Candidate {
        effect: p.effect,
        replaces: p.replaces.clone(),
        heldout_rms: rms_map(&f.rms, exps),
        heldout_cost: f.cost,
        gain,
        channel_gain,
        t_stat: t,
        significant: t >= T_CRIT && (gain >= MIN_RELATIVE_GAIN || channel_gain >= MIN_RELATIVE_GAIN),
        params,
    };
    (c, f)
}

/// One round of [`Search::Screened`]: what [`Search::Exhaustive`] ranks, at a fraction of the
/// replays.
///
/// 1. **Shared columns.** Every candidate starts from the baseline with only its own
///    parameters changed, so the baseline parameters' Jacobian columns at the baseline
///    (mass, gas volume, the seal levels, viscous slope, orifice) are computed once for the
///    round and shared by every candidate's screen; its own columns are replayed at its start.
/// 2. **Warm starts.** A candidate tried in the previous round starts from its own fitted
///    parameters of that round when their training cost is below its scanned neutral start's
///    — the baseline changed by one effect, so its level is usually close (one replay).
/// 3. **Screen and early stop.** The Gauss–Newton model over the candidate's parameters (its
///    own columns and the shared ones) predicts what the refit can remove; when even its
///    unconstrained minimum leaves less than `MIN_RELATIVE_GAIN / SCREEN_MARGIN` of training
///    gain, overall and averaged over the channels, the candidate is not refitted. The gain is
///    counted from what the baseline's own parameters among the candidate's could remove by
///    themselves (their Gauss–Newton minimum at the baseline, from the shared columns): that
///    much any refit of those parameters removes, with the effect or without it. A refit that
///    goes ahead is the exhaustive search's own fit, stopped only when a fresh Jacobian says
///    the same (`fit::GiveUp`): up to that point its iterations are exactly the exhaustive
///    search's.
///
/// Why counting from the baseline's own minimum: a baseline fit that stopped short of its
/// minimum hands every candidate's refit the same slack (on two 300 s logs, after
/// viscous_friction was added, four unrelated candidates all gained 14–17 % held-out by moving
/// the shared parameters on, and a spurious friction_drift was added); measured from the
/// baseline's own minimum they predict under 5 % and the round ends. With a converged baseline
/// that minimum is the baseline itself and nothing changes.
///
/// Why the screen cannot drop the winner: the winner must remove `MIN_RELATIVE_GAIN` (15 %) of
/// the held-out error (overall or averaged over channels); the prediction is what the whole
/// parameter set can remove to first order, from a start the scan already placed at the
/// effect's level, and the training and held-out parts are the same logs' same waves, so a
/// candidate predicted to remove under 5 % of the training error is three times short of the
/// test's gain beyond what the baseline alone could still reach. Two guards make a wrong drop
/// visible rather than silent: a dropped candidate is still scored on the held-out part where
/// it stopped, and it is refitted in full if that score alone is significant or ranks ahead of
/// a significant candidate — so every significant candidate and every one that could outrank
/// it are fully fitted, and the ranking, the parsimony rule and the test see for them exactly
/// what [`Search::Exhaustive`] gives; when no candidate is significant the round ends, as it
/// would. (Where the baseline stopped short, [`Search::Exhaustive`] can still add a candidate
/// whose whole gain is that slack; the screen does not.)
fn round_screened(
    base: &Model,
    cur: &Fitted,
    prepared: &[Prepared],
    warm: &BTreeMap<EffectId, Vec<(ParamRef, f64)>>,
    exps: &[Experiment],
    progress: &(dyn Fn(&str) + Sync),
) -> Vec<(Candidate, Fitted)> {
    let Some(o0) = prepared.first().map(|p| &p.opts) else {
        return Vec::new();
    };
    let r_base = fit::training_residuals(base, exps, o0);
    let layout = fit::residual_layout(exps, o0);
    let min_gain = MIN_RELATIVE_GAIN / SCREEN_MARGIN;
    let mut base_params: Vec<ParamRef> = prepared
        .iter()
        .flat_map(|p| {
            let own = fit::effect_params(p.effect);
            p.opts.params.iter().copied().filter(move |q| !own.contains(q))
        })
        .filter(|q| base.get(*q).is_some())
        .collect();
    base_params.sort();
    base_params.dedup();
    let shared = fit::shared_columns(base, exps, o0, &base_params, &r_base);
    let refit = |p: &Prepared, start: &Model, give_up: Option<fit::GiveUp>| -> (Candidate, Fitted, fit::FitEnd) {
        let o = FitOptions {
            give_up,
            ..p.opts.clone()
        };
        let (f, end) = fit::fit_with(start, exps, &o, |_, _| {});
        let (c, f) = candidate_of(p, score(f, exps, &o), cur, exps);
        (c, f, end)
    };
    let mut out: Vec<(Candidate, Fitted, Option<Model>)> = prepared
        .par_iter()
        .map(|p| {
            let own = fit::effect_params(p.effect);
            let (start, r) = fit::scan_start_residuals(&p.model, exps, &p.opts, &own);
            let (start, r) = match warm.get(&p.effect) {
                Some(values) => {
                    let mut m = p.model.clone();
                    for (q, v) in values {
                        let _ = m.set(*q, *v);
                    }
                    let rw = fit::training_residuals(&m, exps, &p.opts);
                    let ss = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
                    if rw.len() == r.len() && ss(&rw) < ss(&r) { (m, rw) } else { (start, r) }
                }
                None => (start, r),
            };
            // The screen: its own columns at its start, the baseline's shared ones.
            let mine = fit::shared_columns(&start, exps, &p.opts, &own, &r);
            let theirs: Vec<&[f64]> = shared
                .cols
                .iter()
                .filter(|c| p.opts.params.contains(&c.0) && start.get(c.0).is_some())
                .map(|c| c.1.as_slice())
                .collect();
            let cols: Vec<&[f64]> = mine.cols.iter().map(|c| c.1.as_slice()).chain(theirs.iter().copied()).collect();
            // The gain is the effect's own: measured from what the baseline's parameters among
            // the candidate's could still remove by themselves, to first order (their
            // Gauss–Newton minimum at the baseline). A baseline fit that stopped short of its
            // minimum (a stalled or iteration-limited fit) leaves that much to every candidate's
            // refit, which would otherwise read it as the effect's.
            let give_up = fit::GiveUp::beyond_baseline_minimum(&theirs, &r_base, &layout, min_gain);
            let keep = fit::gauss_newton_prediction(&cols, &r).is_none_or(|pred| !give_up.abandons(&layout, &pred));
            if !keep {
                progress(&format!(
                    "{}: not refitted, its Gauss–Newton prediction removes less than {:.0} % of the training error",
                    p.effect,
                    100.0 * give_up.min_gain
                ));
                let unfitted = fit::evaluate(&start, &r, &p.opts);
                let (c, f) = candidate_of(p, score(unfitted, exps, &p.opts), cur, exps);
                return (c, f, Some(start));
            }
            let (c, f, end) = refit(p, &start, Some(give_up));
            progress(&format!(
                "{}: refitted, {} iterations, training cost {:.4}, held-out gain {:.1} %, t {:.2}",
                p.effect,
                f.fit.iterations,
                f.fit.train_cost,
                100.0 * c.gain,
                c.t_stat
            ));
            let dropped = match end {
                fit::FitEnd::GaveUp(it) => {
                    progress(&format!(
                        "{}: refit stopped after {it} iterations, its Gauss–Newton prediction below {:.0} % of the training error",
                        p.effect,
                        100.0 * min_gain
                    ));
                    Some(start)
                }
                fit::FitEnd::Done => None,
            };
            (c, f, dropped)
        })
        .collect();
    // The guards: a dropped candidate that scores significant, or ranks ahead of a significant
    // one, is refitted in full (from the same start, without the screen). With no significant
    // candidate the round ends whatever the order (the first-ranked is not significant).
    loop {
        out.sort_by(|a, b| a.0.heldout_cost.total_cmp(&b.0.heldout_cost));
        // Ahead of the last significant candidate, a dropped one could, fitted, be the first.
        let last_significant = out.iter().rposition(|c| c.0.significant);
        let redo: Vec<usize> = out
            .iter()
            .enumerate()
            .filter(|(i, c)| c.2.is_some() && (c.0.significant || last_significant.is_some_and(|l| *i < l)))
            .map(|(i, _)| i)
            .collect();
        if redo.is_empty() {
            break;
        }
        let again: Vec<(usize, (Candidate, Fitted))> = redo
            .par_iter()
            .filter_map(|&i| {
                let p = prepared.iter().find(|p| p.effect == out[i].0.effect)?;
                let start = out[i].2.as_ref()?;
                progress(&format!(
                    "{}: refitted in full (it scores where the screen stopped it)",
                    p.effect
                ));
                let (c, f, _) = refit(p, start, None);
                Some((i, (c, f)))
            })
            .collect();
        for (i, (c, f)) in again {
            out[i] = (c, f, None);
        }
    }
    out.into_iter().map(|(c, f, _)| (c, f)).collect()
}

/// Residual signatures (docs/rig.md §6) on the held-out samples of every log, before and after.
fn signatures(
    effect: EffectId,
    exps: &[Experiment],
    before: &[Prediction],
    after: &[Prediction],
    opts: &FitOptions,
) -> Evidence {
    let measure = |preds: &[Prediction]| -> Vec<(String, f64)> { signature_values(exps, preds, opts) };
    let b = measure(before);
    let a = measure(after);
    let metrics = b
        .into_iter()
        .zip(a)
        .map(|((name, before), (_, after))| SignatureMetric {
            removed: if before > 0.0 { 1.0 - after / before } else { 0.0 },
            name,
            before,
            after,
        })
        .collect::<Vec<_>>();
    // Most removed first: the signature this effect explains.
    let mut metrics = metrics;
    metrics.sort_by(|x, y| y.removed.total_cmp(&x.removed));
    Evidence {
        effect,
        signature: effect.spec().signature.to_string(),
        metrics,
    }
}

/// The residual signatures of docs/rig.md §6, each as one number (larger = more of it).
pub fn signature_values(exps: &[Experiment], preds: &[Prediction], opts: &FitOptions) -> Vec<(String, f64)> {
    let mut acc: BTreeMap<&str, (f64, f64)> = BTreeMap::new();
    let mut add = |k: &'static str, v: f64, w: f64| {
        let e = acc.entry(k).or_insert((0.0, 0.0));
        e.0 += v * w;
        e.1 += w;
    };
    for (exp, pred) in exps.iter().zip(preds) {
        let sp = split_of(exp, opts);
        let v = stroke_rate(exp);
        let (Some(hook), Some(pa), Some(pf)) = (&exp.measured[0], &exp.measured[1], &exp.measured[2]) else {
            continue;
        };
        let idx: Vec<usize> = (sp.split..sp.end.min(pred.len)).collect();
        if idx.len() < 50 {
            continue;
        }
        let rh: Vec<f64> = idx.iter().map(|&i| pred.out[0][i] - hook[i]).collect();
        let n = idx.len() as f64;
        // Velocity-reversal loop: hookload residual RMS where |v| < 2 cm/s.
        let near: Vec<f64> = idx
            .iter()
            .zip(&rh)
            .filter(|(i, _)| v[**i].abs() < 0.02)
            .map(|(_, r)| *r)
            .collect();
        if !near.is_empty() {
            add(
                "hookload residual near reversal (|v| < 2 cm/s), RMS N",
                rms(&near),
                near.len() as f64,
            );
        }
        // Residual proportional to velocity: the least-squares slope times velocity RMS.
        let vv: Vec<f64> = idx.iter().map(|&i| v[i]).collect();
        let slope = dot(&vv, &rh) / dot(&vv, &vv).max(1e-12);
        add("hookload residual ∝ velocity, N", (slope * rms(&vv)).abs(), n);
        // PT001/PT002 split: residual of the measured split.
        let split_res: Vec<f64> = idx
            .iter()
            .map(|&i| (pred.out[2][i] - pred.out[1][i]) - (pf[i] - pa[i]))
            .collect();
        add("PT002 − PT001 split residual, RMS bar", rms(&split_res), n);
        // Air pressure residual (the gas law, heat transfer).
        let pres: Vec<f64> = idx.iter().map(|&i| pred.out[1][i] - pa[i]).collect();
        add("PT001 residual, RMS bar", rms(&pres), n);
        // Ringing: hookload residual power above 5 Hz (first differences emphasise it).
        let d: Vec<f64> = rh.windows(2).map(|w| w[1] - w[0]).collect();
        add("hookload residual first differences (ringing), RMS N", rms(&d), n);
        // Friction level by direction: residual times sign(v), its trend over time (drift).
        let sr: Vec<(f64, f64)> = idx
            .iter()
            .zip(&rh)
            .filter(|(i, _)| v[**i].abs() > 0.02)
            .map(|(i, r)| (exp.t[*i], r * v[*i].signum()))
            .collect();
        if sr.len() > 10 {
            let mt = sr.iter().map(|p| p.0).sum::<f64>() / sr.len() as f64;
            let mr = sr.iter().map(|p| p.1).sum::<f64>() / sr.len() as f64;
            add(
                "friction-level residual (residual·sign v), mean |N|",
                mr.abs(),
                sr.len() as f64,
            );
            let sl = sr.iter().map(|p| (p.0 - mt) * (p.1 - mr)).sum::<f64>()
                / sr.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>().max(1e-12);
            add(
                "friction-level drift over the held-out part, |N/s|·60 s",
                (sl * 60.0).abs(),
                sr.len() as f64,
            );
        }
        add("hookload residual, RMS N", rms(&rh), n);
    }
    acc.into_iter()
        .map(|(k, (s, w))| (k.to_string(), if w > 0.0 { s / w } else { 0.0 }))
        .collect()
}

fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
