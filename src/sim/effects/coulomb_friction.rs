//! `coulomb_friction`: constant-magnitude seal friction opposing the stroke rate.
//!
//! F = Fc·sign(v) (docs/rig.md §3, the Fc term of eq. 3.19), v = stroke rate (extending +), F
//! opposes v: it enters the crown-block balance as −F. Missing from a model it leaves a jump
//! of 2·Fc in hookload at every velocity reversal. With a compliant string the plant
//! integrates it as a set-valued stick/slip law (see `plant.rs`), so sticking is exact.

use super::{CandidateStart, DataQuantity, EffectId, EffectSpec, FromData, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "fc",
    dim: Dim::Force,
    min: 0.0,
    max: 3000.0,
    default: 350.0,
    source: "Table 3.2 (Fc, equalizer connected)",
    description: "Coulomb (sliding) friction level of the main cylinder seals, both cylinders together",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::CoulombFriction,
    physics: "constant-magnitude seal friction opposing the stroke rate",
    signature: "a jump of 2·Fc in hookload at every velocity reversal",
    params: PARAMS,
    states: &[],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["fc"],
        scanned: &[],
        refit_beside_candidate: &["fc"],
        from_data: &[FromData {
            key: "fc",
            quantity: DataQuantity::SealLevel,
            factor: 1.0,
        }],
        // Added where the model has no seal law: its level from the measurements.
        candidate_start: CandidateStart::FromData,
        replaces: &[],
    },
};
