//! `orifice`: flow restriction between the cylinders (node 2) and the accumulator (node 1).
//!
//!   Qa = ko·√|p2 − p1|·sign(p2 − p1)                                  (eq. 3.35)
//!
//! Qa > 0 flows from the cylinders into the accumulator. Near Δp = 0 the square root has an
//! infinite slope; it is regularised as Qa = ko·Δp/(Δp² + Δp_lin²)^¼, equal to eq. 3.35 for
//! |Δp| ≫ Δp_lin and linear below. Without this effect the two nodes are one (hard piping).
//! Missing, it leaves PT002 − PT001 ∝ v·|v| and an extra velocity-squared hookload term.

use super::{CandidateStart, DataQuantity, EffectId, EffectSpec, FromData, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "ko",
    dim: Dim::OrificeCoefficient,
    min: 1e-7,
    max: 1e-3,
    default: 1e-5,
    source: "Fig. 3.10 (ko)",
    description: "orifice constant: all restrictions between cylinders and accumulator",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::Orifice,
    physics: "flow restriction between cylinders and accumulator",
    signature: "PT002 − PT001 ∝ v·|v|; extra velocity-squared hookload term",
    params: PARAMS,
    states: &["p2 (cylinder node pressure, separate from the accumulator)"],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["ko"],
        scanned: &["ko"],
        refit_beside_candidate: &["ko"],
        from_data: &[FromData {
            key: "ko",
            quantity: DataQuantity::OrificeConstant,
            factor: 1.0,
        }],
        // Wide open: the two nodes nearly one, as in hard piping.
        candidate_start: CandidateStart::Neutral(&[("ko", 3e-4)]),
        replaces: &[],
    },
};

/// Pressure below which the orifice law is linearised, Pa (0.2 mbar: far below the 14-bit
/// resolution of the pressure transmitters, 1.5 mbar).
pub const DP_LIN_PA: f64 = 20.0;

/// The orifice law.
#[derive(Debug, Clone, Copy)]
pub struct Orifice {
    /// ko, m³/(s·√Pa).
    pub ko: f64,
}

impl Orifice {
    /// Flow from node 2 to node 1 and its derivative with respect to Δp = p2 − p1.
    #[inline]
    pub fn flow(&self, dp: f64) -> (f64, f64) {
        let r2 = dp * dp + DP_LIN_PA * DP_LIN_PA;
        let r = r2.sqrt();
        let q4 = r.sqrt(); // (Δp² + Δp_lin²)^¼
        let q = self.ko * dp / q4;
        // d/dΔp [Δp·r^(-1/2)] = r^(-1/2) − ½·Δp²·r^(-5/2)... with r = (Δp²+c²)^(1/2):
        // d r/dΔp = Δp/r, so d/dΔp = r^(-1/2) − ½ Δp · r^(-3/2) · Δp/r.
        let dq = self.ko * (1.0 / q4 - 0.5 * dp * dp / (q4 * r2));
        (q, dq)
    }
}
