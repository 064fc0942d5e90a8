//! `friction_drift`: the friction level changes slowly over time (wear-in, lubrication; §7.2
//! saw −200 N in a month). crowntwin adds ΔF(t) = rate·t to the Coulomb and breakaway levels
//! of the seal law (as `pressure_friction` does), t from the start of the run. Missing, it
//! leaves a residual that grows or shrinks through the run.

use super::{CandidateStart, EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "rate",
    dim: Dim::ForceRate,
    min: -5.0,
    max: 5.0,
    default: 0.0,
    source: "none in the thesis; 0 = no drift, fitted from data",
    description: "rate of change of the seal friction level",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::FrictionDrift,
    physics: "friction level changes slowly over time",
    signature: "residual that grows or shrinks through the run",
    params: PARAMS,
    states: &[],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["rate"],
        scanned: &["rate"],
        refit_beside_candidate: &[],
        from_data: &[],
        // No drift.
        candidate_start: CandidateStart::Neutral(&[("rate", 0.0)]),
        replaces: &[],
    },
};
