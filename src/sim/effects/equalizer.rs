//! `equalizer`: the eccentric-hub equalizing cylinders (§2.1, §3.3).
//!
//! The two equalizing cylinders (A2 for both) sit on the cylinder pressure p2 and pull the
//! crown block through hubs with the stroke-dependent gearing k(s) = r2/r1:
//!   f_eq = p2·A2·k(s)                                                     (eq. 3.42, 3.15)
//!   k(s) = −0.4380 s⁴ + 1.4809 s³ − 2.0204 s² + 1.3912 s + 0.1385          (eq. 3.16)
//!   ẋ_eq = k(s)·ṡ  ⇒  x_eq(s) = 0.0005 + ∫₀ˢ k dσ                          (eq. 3.41, 3.43)
//! f_eq is up + on the crown block. The thesis fitted x_eq(s) separately (eq. 3.14) and
//! found the two hub powers unequal (Fig. 3.5); taking x_eq as the integral of k makes the
//! power on the two sides equal by construction, f_eq·ṡ = p2·A2·ẋ_eq (eq. 3.43). Eq. 3.14
//! and this integral differ by < 6 % of the equalizer's flow. Missing, it leaves a hookload
//! error that is a smooth function of stroke.

use super::{EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "area",
    dim: Dim::Area,
    min: 0.0,
    max: 0.01,
    default: 0.002287,
    source: "docs/rig.md §1 (A2, both equalizing cylinders)",
    description: "piston area of the two equalizing cylinders together",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::Equalizer,
    physics: "eccentric-hub equalizing cylinders",
    signature: "hookload error that is a smooth function of stroke",
    params: PARAMS,
    states: &[],
    supersedes: &[],
    // The hub geometry is measured (§2.2); its area would only trade off against the mass.
    ident: IdentSpec::MEASURED,
};

/// Stroke range over which the hub polynomials hold, m (the main stroke, 1.27 m).
const S_MAX: f64 = crate::sim::rig::STROKE_M;

/// Gearing k(s) = r2/r1 (eq. 3.16), stroke clamped to the hubs' range.
#[inline]
pub fn gearing(s: f64) -> f64 {
    let s = s.clamp(0.0, S_MAX);
    (((-0.4380 * s + 1.4809) * s - 2.0204) * s + 1.3912) * s + 0.1385
}

/// Equalizer cylinder stroke x_eq(s) = 0.0005 + ∫₀ˢ k(σ) dσ, m; linear beyond the range.
#[inline]
pub fn stroke(s: f64) -> f64 {
    stroke_and_gearing(s).0
}

/// x_eq(s) and k(s) together (the plant needs both at every step; one clamp, the gearing
/// polynomial once).
#[inline]
pub fn stroke_and_gearing(s: f64) -> (f64, f64) {
    let sc = s.clamp(0.0, S_MAX);
    let x =
        ((((-0.4380 / 5.0 * sc + 1.4809 / 4.0) * sc - 2.0204 / 3.0) * sc + 1.3912 / 2.0) * sc + 0.1385) * sc + 0.0005;
    let k = gearing(sc);
    (x + k * (s - sc), k)
}
