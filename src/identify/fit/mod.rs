//! Parameter estimation: bounded nonlinear least squares (Levenberg–Marquardt) over chosen
//! parameters of any model, on several logs jointly, with a time-based training/validation
//! split.
//!
//! Why not the `levenberg-marquardt` crate: it has no box constraints, and its Jacobian is a
//! user callback evaluated serially; here every Jacobian column is a full simulation of every
//! log, so the columns run in parallel (rayon) and bounds are handled by the parameter map
//! (log-scale for positive parameters spanning decades) plus projection of each step.
//!
//! Residuals: (model − measured)/scale for every output channel, with the fixed sensor scales
//! of [`SENSOR_SCALE`] (10 N, 0.05 bar, 0.5 mm), on the training part of each log (after its
//! first `skip_s` seconds). Standard errors come from (JᵀJ)⁻¹·σ², inflated for the residuals'
//! autocorrelation (effective sample size), and a warning is raised for parameters that the
//! data cannot identify (correlation above 0.95, relative standard error above 50 %, or at a
//! bound).
//!
//! The parts, each its own job: [`solver`] (Levenberg–Marquardt and the coarse scans),
//! [`objective`] (the residual vector, its split and its channel sums, whole-log predictions),
//! [`stats`] (standard errors, correlations and the identifiability warnings of a fit's end),
//! [`linalg`] (normal equations, Cholesky) and [`work`] (what the fits cost, counted).

mod coord;
mod linalg;
mod objective;
mod solver;
mod stats;
mod work;

pub(crate) use linalg::{cholesky, invert_spd, solve_spd};
pub use objective::{
    Split, channel_sums, gains, heldout_rms, predict_all, residual_layout, residuals_into, split_of, training_residuals,
};
pub use solver::{evaluate, fit, fit_with, gauss_newton_prediction, scan_start, scan_start_residuals, shared_columns};
pub use work::{Work, WorkCount};

use crate::identify::replay::{OUT_CHANNELS, REPLAY_STEP_S};
use crate::sim::effects::EffectId;
use crate::sim::model::{Model, ParamRef, Section, core_ix};
use serde::Serialize;

/// Iterations over which `FitOptions::progress_tol` measures a fit's progress.
pub const PROGRESS_WINDOW: usize = 5;

/// Levenberg–Marquardt iterations a fit takes at most ([`FitOptions::for_model`]).
pub const MAX_ITER: usize = 25;

/// Options of a fit.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// Parameters to estimate.
    pub params: Vec<ParamRef>,
    /// Fraction of each log (by time) used for training; the rest is held out.
    pub train_fraction: f64,
    /// Seconds at the start of each log left out of the objective.
    pub skip_s: f64,
    /// Maximum Levenberg–Marquardt iterations.
    pub max_iter: usize,
    /// Integration step, s.
    pub step_s: f64,
    /// How the Jacobian is kept between iterations.
    pub jacobian: JacobianUpdate,
    /// Stop when a fresh finite-difference Jacobian's Gauss–Newton model predicts that the
    /// undamped step removes less than this fraction of the cost (0: off, the stall test alone
    /// stops). See [`fit_with`].
    pub predicted_tol: f64,
    /// Stop when the last [`PROGRESS_WINDOW`] iterations together removed less than this
    /// fraction of the cost (0: off). See [`fit_with`].
    pub progress_tol: f64,
    /// Abandon the fit when it cannot reach a given gain over a baseline (see [`GiveUp`]).
    pub give_up: Option<GiveUp>,
    /// How a step is kept within the trust region and the bounds.
    pub trust_region: TrustRegion,
    /// Where the fit counts its replays and their time, by purpose (a fresh [`Work`] from
    /// [`FitOptions::for_model`]; options that share one count together).
    pub work: Work,
}

/// How a Levenberg–Marquardt step is kept within MAX_STEP per coordinate and the bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrustRegion {
    /// A box of MAX_STEP in every coordinate, its radius halved at each failed trial, the
    /// quadratic model minimised over it with the bounds by active set (`box_step`): a
    /// coordinate pinned at a bound or in a flat direction is held at its edge and the others
    /// take their own step (the default).
    #[default]
    Box,
    /// The whole step scaled down until no coordinate moves more than MAX_STEP, then clamped
    /// to the bounds, the previous method (see `identify::bench`).
    Scaled,
}

/// Finite-difference Jacobian columns at one point, in SI units (∂r/∂x for each parameter x),
/// so that several candidate models that share those parameters can take them (a screen's
/// Gauss–Newton prediction, [`gauss_newton_prediction`]).
#[derive(Debug, Clone, Default)]
pub struct SharedColumns {
    /// (parameter, ∂r/∂x at the point).
    pub cols: Vec<(ParamRef, Vec<f64>)>,
}

/// A baseline a fit must beat by a margin to be worth finishing: the training sum of squares
/// of the baseline per output channel ([`channel_sums`]), and the least gain worth it as a
/// fraction of the baseline's cost, overall or averaged over the measured channels (the two
/// gains of `diagnose`'s held-out test, here on the training part).
///
/// At every fresh finite-difference Jacobian, the fit takes the Gauss–Newton model's
/// unconstrained, undamped minimum ‖r + Jδ‖² — what the linearised model says the whole
/// parameter set can still remove, bounds and trust region ignored (both only ever shorten a
/// step) — and splits it by channel. If even that leaves both gains below `min_gain`, the fit
/// stops ([`FitEnd::GaveUp`]).
#[derive(Debug, Clone)]
pub struct GiveUp {
    /// Baseline training sum of squares per output channel.
    pub base: [f64; OUT_CHANNELS.len()],
    /// Least gain worth finishing the fit for (fraction).
    pub min_gain: f64,
}

impl GiveUp {
    /// Whether a fit whose Gauss–Newton model predicts the residual `predicted` (laid out as
    /// [`residual_layout`] says) is abandoned: both gains over the baseline below `min_gain`.
    pub fn abandons(&self, layout: &[(usize, usize, usize)], predicted: &[f64]) -> bool {
        self.abandons_sums(&channel_sums(layout, predicted))
    }

    /// The rule against a baseline that may have stopped short of its minimum: the reference is
    /// the residual the baseline's own parameters could still reach by themselves, to first
    /// order (the Gauss–Newton minimum over their columns `baseline_cols` at the baseline's
    /// residual `r_base`), so a candidate is credited only with what it removes beyond that
    /// (`diagnose::round_screened` argues it). With no usable columns, the baseline itself.
    pub fn beyond_baseline_minimum(
        baseline_cols: &[&[f64]],
        r_base: &[f64],
        layout: &[(usize, usize, usize)],
        min_gain: f64,
    ) -> GiveUp {
        let reachable = gauss_newton_prediction(baseline_cols, r_base);
        GiveUp {
            base: channel_sums(layout, reachable.as_deref().unwrap_or(r_base)),
            min_gain,
        }
    }

    /// [`GiveUp::abandons`] from the predicted residual's channel sums of squares.
    pub fn abandons_sums(&self, sums: &[f64; OUT_CHANNELS.len()]) -> bool {
        let (overall, channel) = gains(&self.base, sums);
        overall < self.min_gain && channel < self.min_gain
    }
}

/// How a fit ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitEnd {
    /// Converged (no descent on a fresh Jacobian, stalled, or the predicted decrease below
    /// `predicted_tol`) or at the iteration limit.
    Done,
    /// Abandoned by the [`GiveUp`] rule at the iteration given (0: before any step).
    GaveUp(usize),
}

/// How Levenberg–Marquardt gets its Jacobian at each iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JacobianUpdate {
    /// Forward differences at every iteration (one replay of every log per parameter), the
    /// previous default (see `identify::bench`).
    Full,
    /// Forward differences at the first iteration and every `refresh`-th after, Broyden's
    /// rank-one update (the secant condition J·Δθ = Δr of the step just taken) in between.
    /// An iteration that fails to improve, or stalls, on an updated Jacobian is retried on a
    /// fresh one, so the fit stops only where a finite-difference Jacobian finds no descent
    /// (the same stopping test as [`JacobianUpdate::Full`]); the standard errors use a fresh
    /// Jacobian at the final point. Each updated iteration costs one replay instead of
    /// parameters + 1.
    Broyden {
        /// Iterations between finite-difference Jacobians.
        refresh: usize,
    },
}

/// The default of a fit: [`JacobianUpdate::Broyden`] with a finite-difference Jacobian every
/// fifth iteration. With the default plant scheme its held-out figures on the April
/// log are `Full`'s to the printed precision (`crowntwin bench fit`: hookload 7.24 N, PT001
/// 3.87 mbar, PT002 10.09 mbar, stroke 0.062 mm, WOB 7.19 N) at 102 replays instead of 229. The
/// diagnosis takes the same default (see `diagnose::DiagnoseOptions`).
impl Default for JacobianUpdate {
    fn default() -> Self {
        JacobianUpdate::Broyden { refresh: 5 }
    }
}

impl FitOptions {
    /// Defaults for a model: its identifiable parameters (see [`default_params`]).
    pub fn for_model(model: &Model) -> FitOptions {
        FitOptions {
            params: default_params(model),
            train_fraction: 0.7,
            skip_s: 2.0,
            max_iter: MAX_ITER,
            step_s: REPLAY_STEP_S,
            jacobian: JacobianUpdate::default(),
            predicted_tol: 0.0,
            progress_tol: 0.0,
            give_up: None,
            trust_region: TrustRegion::default(),
            work: Work::default(),
        }
    }
}

/// The parameters worth fitting for each part of a model (the ones the data can carry).
pub fn default_params(model: &Model) -> Vec<ParamRef> {
    let mut v = vec![
        ParamRef {
            section: Section::Core,
            index: core_ix::MASS,
        },
        ParamRef {
            section: Section::Core,
            index: core_ix::GAS_VOLUME,
        },
    ];
    for &e in model.effects.keys() {
        v.extend(effect_params(e));
    }
    // Every parameter of a custom effect is fitted unless its bounds pin it (min = max): the
    // user wrote the term to have it estimated.
    for (c, e) in model.custom.iter().enumerate() {
        v.extend(
            e.params
                .iter()
                .enumerate()
                .filter(|(_, p)| p.min < p.max)
                .map(|(index, _)| ParamRef {
                    section: Section::Custom(c),
                    index,
                }),
        );
    }
    v
}

/// The fitted parameters of one effect (its spec's `ident.fitted`, in that order).
pub fn effect_params(e: EffectId) -> Vec<ParamRef> {
    effect_keys(e, e.spec().ident.fitted)
}

/// Parameters of effect `e` named by `keys`, in that order.
pub(crate) fn effect_keys(e: EffectId, keys: &[&str]) -> Vec<ParamRef> {
    keys.iter()
        .filter_map(|k| {
            e.spec().param_index(k).map(|index| ParamRef {
                section: Section::Effect(e),
                index,
            })
        })
        .collect()
}

/// Parameters whose cost is far from quadratic over their range (a sliding/presliding
/// switch, a time constant): before Levenberg–Marquardt each is scanned coarsely (an effect's
/// spec's `ident.scanned`).
pub fn scanned(r: ParamRef) -> bool {
    match (r.section, r.spec()) {
        (Section::Effect(e), Some(s)) => e.spec().ident.scanned.contains(&s.key),
        _ => false,
    }
}

/// One estimated parameter.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// Dotted name.
    pub name: String,
    /// Value, SI.
    pub value: f64,
    /// Standard error, SI.
    pub std_err: f64,
    /// SI unit.
    pub unit: String,
    /// Whether it ended on a bound.
    pub at_bound: bool,
}

/// Result of a fit.
#[derive(Debug, Clone, Serialize)]
pub struct FitResult {
    /// The model with the estimates.
    #[serde(skip)]
    pub model: Model,
    /// Estimates.
    pub estimates: Vec<Estimate>,
    /// Correlation matrix of the estimates.
    pub correlation: Vec<Vec<f64>>,
    /// Final training cost ½‖r‖² per residual.
    pub train_cost: f64,
    /// Levenberg–Marquardt iterations taken.
    pub iterations: usize,
    /// Identifiability and convergence warnings.
    pub warnings: Vec<String>,
}
