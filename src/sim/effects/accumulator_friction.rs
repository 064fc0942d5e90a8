//! `accumulator_friction`: seal friction of the free accumulator piston.
//!
//! The 4 kg piston separates the fluid (node 1) from the air. Its inertia is negligible
//! (§3.2: 0.32 N at the platform's largest acceleration), so it is a force balance
//! (p1 − p_air)·A = F_f with Coulomb seal friction F_f: the piston stays put while
//! |p1 − p_air| ≤ Δp_f = F_f/A and slides otherwise. The sliding piston carries the flow
//! Q_p = G·dz(p1 − p_air) (dead zone of half-width Δp_f, smoothed), with G the conductance
//! of a freely sliding piston, large enough that the split stays within a few Pa of Δp_f.
//! Without this effect p1 = p_air. Missing, it leaves the air (PT001) and fluid (PT002)
//! pressures split by a direction-dependent step, and extra hookload steps.

use super::{CandidateStart, EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "dp",
    dim: Dim::Pressure,
    min: 0.0,
    max: 1e5,
    default: 3000.0,
    source: "not in the thesis (\"low-friction seals\"); ≈100 N on a ≈0.03 m² piston",
    description: "pressure difference across the piston while it slides (seal friction / piston area)",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::AccumulatorFriction,
    physics: "seal friction of the free accumulator piston",
    signature: "PT001/PT002 split by a direction-dependent step; extra hookload steps",
    params: PARAMS,
    states: &["p1 (accumulator fluid pressure, separate from the air)"],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["dp"],
        scanned: &["dp"],
        refit_beside_candidate: &[],
        from_data: &[],
        // No split between the piston's two sides.
        candidate_start: CandidateStart::Neutral(&[("dp", 0.0)]),
        replaces: &[],
    },
};

/// Conductance of the sliding piston, m³/(s·Pa): 1 mbar beyond the breakaway split carries
/// 1e-3 m³/s, more than the largest flow the waves produce.
pub const SLIDE_CONDUCTANCE: f64 = 1e-5;

/// Width over which the dead zone's corners are rounded, Pa.
const CORNER_PA: f64 = 5.0;

/// The piston-friction law.
#[derive(Debug, Clone, Copy)]
pub struct AccumulatorFriction {
    /// Δp_f, Pa.
    pub dp_pa: f64,
}

impl AccumulatorFriction {
    /// Flow through the piston (fluid node 1 → gas side, m³/s) for Δ = p1 − p_air, and its
    /// derivative: G·dz(Δ), a dead zone of half-width Δp_f with rounded corners.
    #[inline]
    pub fn flow(&self, d: f64) -> (f64, f64) {
        // softplus-like rounding: dz(x) = ½[(x−a) + √((x−a)²+c²)] − ½[(−x−a) + √((x+a)²+c²)]
        let a = self.dp_pa;
        let c2 = CORNER_PA * CORNER_PA;
        let up = d - a;
        let dn = d + a;
        let ru = (up * up + c2).sqrt();
        let rd = (dn * dn + c2).sqrt();
        let f = 0.5 * ((up + ru) - (-dn + rd));
        let df = 0.5 * ((1.0 + up / ru) + (1.0 - dn / rd));
        (SLIDE_CONDUCTANCE * f, SLIDE_CONDUCTANCE * df)
    }
}
