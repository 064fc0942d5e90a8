//! `gas_heat_transfer`: the gas temperature relaxes to ambient with a time constant.
//!
//! Without it the gas is polytropic, p·V^n = const (eq. 3.26, n = 1.4 adiabatic, §3.3).
//! With it the air is an ideal gas of fixed mass with the energy balance
//!   m·cv·Ṫ = −p·V̇ + h·A·(T_amb − T)  ⇒  Ṫ = −(γ − 1)·T·V̇/V + (T_amb − T)/τ,
//! and p = p_ref·(V_ref/V)·(T/T_ref); γ is the core's exponent n. Between adiabatic (τ → ∞)
//! and isothermal (τ → 0). Missing, it leaves a pressure-versus-stroke loop and a slow
//! pressure drift after a stroke change.

use super::{CandidateStart, EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[ParamSpec {
    key: "tau",
    dim: Dim::Time,
    min: 0.2,
    max: 1e4,
    default: 20.0,
    source: "not in the thesis; steel air vessels of this size relax in tens of seconds",
    description: "thermal time constant of the air in the accumulator and pressure vessels",
}];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::GasHeatTransfer,
    physics: "gas temperature relaxes to ambient with a time constant",
    signature: "pressure-versus-stroke loop (hysteresis), slow pressure drift after a stroke change",
    params: PARAMS,
    states: &["gas.temperature"],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["tau"],
        scanned: &["tau"],
        refit_beside_candidate: &[],
        from_data: &[],
        // A time constant far beyond a wave period: the gas nearly adiabatic.
        candidate_start: CandidateStart::Neutral(&[("tau", 1e4)]),
        replaces: &[],
    },
};
