//! `viscous_friction`: force proportional to the stroke rate, F = kv·v (σ2 of eq. 3.37,
//! kv of eq. 3.19). Opposes v. Missing, it leaves a residual proportional to velocity.

use super::{CandidateStart, DataQuantity, EffectId, EffectSpec, FromData, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "kv",
    dim: Dim::Damping,
    min: -5000.0,
    max: 30000.0,
    default: 500.0,
    source: "Table 3.2 (kv, equalizer connected); Table 3.1 has −1000 without it",
    description: "viscous friction coefficient on the stroke rate (σ2 of eq. 3.37)",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::ViscousFriction,
    physics: "force proportional to stroke rate",
    signature: "residual proportional to velocity",
    params: PARAMS,
    states: &[],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["kv"],
        scanned: &["kv"],
        refit_beside_candidate: &["kv"],
        from_data: &[FromData {
            key: "kv",
            quantity: DataQuantity::ViscousSlope,
            factor: 1.0,
        }],
        // No viscous slope.
        candidate_start: CandidateStart::Neutral(&[("kv", 0.0)]),
        replaces: &[],
    },
};
