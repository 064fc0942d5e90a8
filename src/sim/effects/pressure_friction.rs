//! `pressure_friction`: seal friction levels grow with cylinder pressure.
//!
//! The kp·|p| term of eq. 3.19 (and kp·p2 of eq. 3.37): the seals press harder on the rod the
//! higher the pressure behind them. crowntwin adds ΔF = kp·p2 (gauge) to the Coulomb and
//! breakaway levels of whichever seal law the model has (`coulomb_friction`, `lugre`); with
//! neither it acts as a Coulomb term of its own. Missing, it leaves a friction level that
//! differs between runs at different pressure, and within a run with the stroke.

use super::{CandidateStart, EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "kp",
    dim: Dim::ForcePerPressure,
    min: 0.0,
    max: 3e-3,
    default: 1e-4,
    source: "Table 3.2 (kp = 10, read as N/bar)",
    description: "friction level added per pascal of cylinder gauge pressure",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::PressureFriction,
    physics: "seal friction levels grow with cylinder pressure",
    signature: "friction level differs between runs at different pressure, and within a run with the stroke",
    params: PARAMS,
    states: &[],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["kp"],
        scanned: &["kp"],
        refit_beside_candidate: &[],
        from_data: &[],
        // No pressure term.
        candidate_start: CandidateStart::Neutral(&[("kp", 0.0)]),
        replaces: &[],
    },
};
