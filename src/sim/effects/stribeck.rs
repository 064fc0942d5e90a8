//! `stribeck`: breakaway level Fs above the Coulomb level at low speed (static map).
//!
//! Eq. 3.19: F = Fc + (Fs − Fc)·exp(−(|v|/vL)^a) (+ kv·v + kp·|p|, which are the separate
//! effects `viscous_friction` and `pressure_friction`). This effect is the (Fs − Fc) term; its
//! sign follows the friction's. Missing, it leaves overshoot spikes right after reversals.

use super::{CandidateStart, EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[
    ParamSpec {
        key: "excess",
        dim: Dim::Force,
        min: 0.0,
        max: 3000.0,
        default: 150.0,
        source: "Table 3.2: Fs − Fc = 500 − 350 N",
        description: "breakaway level above the Coulomb level, Fs − Fc",
    },
    ParamSpec {
        key: "vl",
        dim: Dim::Velocity,
        min: 1e-5,
        max: 0.1,
        default: 0.002,
        source: "Table 3.2 (vL)",
        description: "Stribeck velocity: speed over which the breakaway excess decays",
    },
    ParamSpec {
        key: "exponent",
        dim: Dim::One,
        min: 0.5,
        max: 2.0,
        default: 1.0,
        source: "Table 3.2 (av)",
        description: "curvature exponent a of the Stribeck decay",
    },
];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::Stribeck,
    physics: "breakaway level Fs above Fc at low speed (static map)",
    signature: "overshoot spikes right after reversals",
    params: PARAMS,
    states: &[],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["excess", "vl"],
        scanned: &["excess", "vl"],
        refit_beside_candidate: &["excess"],
        from_data: &[],
        // No breakaway excess: the Coulomb level alone.
        candidate_start: CandidateStart::Neutral(&[("excess", 0.0)]),
        replaces: &[],
    },
};

/// The Stribeck excess law.
#[derive(Debug, Clone, Copy)]
pub struct Stribeck {
    /// Fs − Fc, N.
    pub excess_n: f64,
    /// vL, m/s.
    pub vl_mps: f64,
    /// a, 1.
    pub exponent: f64,
}

impl Stribeck {
    /// Reads the parameters in `PARAMS` order.
    pub fn new(v: &[f64]) -> Self {
        Stribeck {
            excess_n: v[0],
            vl_mps: v[1],
            exponent: v[2],
        }
    }

    /// Magnitude of the excess at speed |v|: (Fs − Fc)·exp(−(|v|/vL)^a) (eq. 3.19).
    #[inline]
    pub fn excess_at(&self, speed: f64) -> f64 {
        let x = speed / self.vl_mps;
        let e = if self.exponent == 1.0 { x } else { x.powf(self.exponent) };
        self.excess_n * (-e).exp()
    }
}
