//! `lugre`: dynamic seal friction with a presliding (bristle) state z (eq. 3.37–3.39).
//!
//!   ż = v − |v|·z / g(v),   g(v) = Fc/σ0 + (Fs − Fc)/σ0 · e^(−|v/vs|)      (eq. 3.38, 3.39)
//!   F = σ0·z + σ1·ż                                                          (eq. 3.37)
//!
//! v = stroke rate (extending +); F opposes v and enters the crown-block balance as −F. The
//! σ2·v term of eq. 3.37 is `viscous_friction`, kp·p2 is `pressure_friction`. `lugre`
//! supersedes `coulomb_friction` and `stribeck` (it contains the Stribeck curve). For a
//! constant v over a step the bristle equation is linear in z and is integrated exactly.

use super::{BaseValues, CandidateStart, DataQuantity, EffectId, EffectSpec, FromData, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[
    ParamSpec {
        key: "sigma0",
        dim: Dim::Stiffness,
        min: 1e3,
        max: 1e8,
        default: 1.5e6,
        source: "not in the thesis; a presliding range of ≈0.3 mm for ≈500 N, read off the reversals",
        description: "bristle stiffness σ0",
    },
    ParamSpec {
        key: "sigma1",
        dim: Dim::Damping,
        min: 0.0,
        max: 1e6,
        default: 1.0e4,
        source: "not in the thesis; near-critical for σ0 and the moving mass",
        description: "bristle damping σ1",
    },
    ParamSpec {
        key: "fc",
        dim: Dim::Force,
        min: 0.0,
        max: 3000.0,
        default: 350.0,
        source: "Table 3.2 (Fc)",
        description: "Coulomb friction level",
    },
    ParamSpec {
        key: "fs",
        dim: Dim::Force,
        min: 0.0,
        max: 4000.0,
        default: 500.0,
        source: "Table 3.2 (Fs)",
        description: "static (breakaway) friction level",
    },
    ParamSpec {
        key: "vs",
        dim: Dim::Velocity,
        min: 1e-5,
        max: 0.1,
        default: 0.002,
        source: "Table 3.2 (vL)",
        description: "Stribeck velocity",
    },
];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::Lugre,
    physics: "dynamic friction with a presliding (bristle) state; includes the Stribeck curve",
    signature: "a lag/loop in friction-versus-velocity near zero speed; timing error at reversals",
    params: PARAMS,
    states: &["lugre.z"],
    supersedes: &[EffectId::CoulombFriction, EffectId::Stribeck],
    ident: IdentSpec {
        fitted: &["sigma0", "fc", "fs", "vs"],
        scanned: &["sigma0", "vs"],
        refit_beside_candidate: &["fc", "fs"],
        from_data: &[
            FromData {
                key: "fc",
                quantity: DataQuantity::SealLevel,
                factor: 1.0,
            },
            FromData {
                key: "fs",
                quantity: DataQuantity::SealLevel,
                factor: 1.1,
            },
        ],
        candidate_start: CandidateStart::FromBase(start_from_static_laws),
        replaces: &[EffectId::CoulombFriction, EffectId::Stribeck],
    },
};

/// Bristle stiffness σ0 at which a diagnosis starts `lugre` in place of the static laws, N/m:
/// a presliding range Fc/σ0 of a few hundredths of a millimetre, so the bristles act as the
/// Coulomb law did.
pub const STIFF_BRISTLES: f64 = 1e7;

/// Where a diagnosis starts `lugre` in place of `coulomb_friction` (and `stribeck`) of a base
/// model: the same sliding level Fc, the same breakaway level Fs = Fc + (Fs − Fc) and Stribeck
/// velocity (eq. 3.19 and eq. 3.39 share them), stiff bristles. None where the base has no
/// Coulomb level (the start then comes from the measurements).
pub fn start_from_static_laws(base: BaseValues<'_>) -> Option<Vec<(&'static str, f64)>> {
    let fc = base(EffectId::CoulombFriction, "fc")?;
    let excess = base(EffectId::Stribeck, "excess").unwrap_or(0.0);
    let mut v = vec![("fc", fc), ("fs", fc + excess), ("sigma0", STIFF_BRISTLES)];
    if let Some(vl) = base(EffectId::Stribeck, "vl") {
        v.push(("vs", vl));
    }
    Some(v)
}

/// The LuGre law.
#[derive(Debug, Clone, Copy)]
pub struct Lugre {
    /// σ0, N/m.
    pub sigma0: f64,
    /// σ1, N·s/m.
    pub sigma1: f64,
    /// Fc, N.
    pub fc: f64,
    /// Fs, N.
    pub fs: f64,
    /// vs, m/s.
    pub vs: f64,
    /// The smoothed breakaway excess max(Fs − Fc, 0) of [`Lugre::level`], N, computed once
    /// from `fc` and `fs` (it is a constant of the law, and the square root is the costliest
    /// part of the level after the exponential).
    excess: f64,
}

impl Lugre {
    /// Reads the parameters in `PARAMS` order.
    pub fn new(v: &[f64]) -> Self {
        let (fc, fs) = (v[2], v[3]);
        let d = fs - fc;
        Lugre {
            sigma0: v[0],
            sigma1: v[1],
            fc,
            fs,
            vs: v[4],
            excess: 0.5 * (d + (d * d + 25.0).sqrt()),
        }
    }

    /// σ0·g(v) of eq. 3.39 in newtons, with `extra` (pressure, drift) added to both levels.
    /// The breakaway excess Fs − Fc is taken through a smooth max with 0 (width 5 N): the
    /// level never rises with speed (that is `viscous_friction`'s job), and a fit that tries
    /// Fs just below Fc still sees a gradient.
    #[inline]
    pub fn level(&self, v: f64, extra: f64) -> f64 {
        let fc = (self.fc + extra).max(1.0);
        fc + self.excess * (-(v / self.vs).abs()).exp()
    }

    /// Advances z over `h` at constant v; returns (z', ż) with ż the mean rate over the step.
    ///
    /// ż = v − a·z with a = |v|·σ0/level: z' = z∞ + (z − z∞)·e^(−a·h), z∞ = sign(v)·level/σ0.
    #[inline]
    pub fn advance(&self, z: f64, v: f64, extra: f64, h: f64) -> (f64, f64) {
        self.advance_at_level(z, v, self.level(v, extra), h)
    }

    /// [`Lugre::advance`] with the level σ0·g(v) already known (`lvl = self.level(v, extra)`):
    /// the plant keeps the level of the step's stroke rate for the next step's bristle force.
    #[inline]
    pub fn advance_at_level(&self, z: f64, v: f64, lvl: f64, h: f64) -> (f64, f64) {
        let a = v.abs() * self.sigma0 / lvl;
        let z_new = if a * h < 1e-9 {
            z + v * h
        } else {
            let z_inf = v.signum() * lvl / self.sigma0;
            z_inf + (z - z_inf) * (-a * h).exp()
        };
        (z_new, (z_new - z) / h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// In place of the static laws, lugre takes their sliding level, their breakaway level
    /// Fc + (Fs − Fc) and their Stribeck velocity; a base without a Coulomb level gives no start.
    #[test]
    fn start_from_static_laws_keeps_their_levels() {
        let base = |e: EffectId, k: &str| match (e, k) {
            (EffectId::CoulombFriction, "fc") => Some(260.0),
            (EffectId::Stribeck, "excess") => Some(150.0),
            (EffectId::Stribeck, "vl") => Some(0.004),
            _ => None,
        };
        let v = start_from_static_laws(&base).unwrap();
        assert_eq!(
            v,
            vec![("fc", 260.0), ("fs", 410.0), ("sigma0", STIFF_BRISTLES), ("vs", 0.004)]
        );
        let coulomb_only = |e: EffectId, k: &str| base(e, k).filter(|_| e == EffectId::CoulombFriction);
        let v = start_from_static_laws(&coulomb_only).unwrap();
        assert_eq!(v, vec![("fc", 260.0), ("fs", 260.0), ("sigma0", STIFF_BRISTLES)]);
        assert!(start_from_static_laws(&|_, _| None).is_none());
    }
}
