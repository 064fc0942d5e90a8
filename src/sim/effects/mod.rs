//! The effect vocabulary of docs/rig.md §6: one file per effect id, and a registry keyed by id.
//!
//! An effect is a term a model either has or lacks. Each has a stable snake_case id, its
//! parameters (SI unit, bounds, description, thesis default), the states it adds and one law
//! it contributes at one port of the plant (seal friction force, friction level, flow between
//! fluid nodes, lift, gas energy, crown-block compliance). The plant ([`crate::sim::plant`])
//! is compiled from a model: core + a set of effect ids + their parameters.
//!
//! What the identification needs of an effect is part of its spec too ([`IdentSpec`]): the
//! parameters a fit estimates and those it scans first, the ones a diagnosis refits beside a new
//! candidate, the starting values read off the measurements, where a diagnosis starts the effect
//! when it tries it, and the effects it takes the place of. Adding an effect is its own file
//! (parameters, law, spec), a variant of [`EffectId`] with its entries in this file's tables
//! (`ALL`, `spec`, its id), and its law in the plant; `identify` reads the spec, unedited.

pub mod accumulator_friction;
pub mod coulomb_friction;
pub mod custom;
pub mod equalizer;
pub mod friction_drift;
pub mod gas_heat_transfer;
pub mod lugre;
pub mod orifice;
pub mod pressure_friction;
pub mod state;
pub mod stribeck;
pub mod string_compliance;
pub mod table;
pub mod viscous_friction;

use crate::sim::params::ParamSpec;
use std::fmt;
use std::str::FromStr;

/// Identifier of an effect (docs/rig.md §6). The order here is the registry order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum EffectId {
    /// Constant-magnitude seal friction opposing the stroke rate.
    CoulombFriction,
    /// Breakaway level above the Coulomb level at low speed (static map).
    Stribeck,
    /// Dynamic friction with a presliding (bristle) state.
    Lugre,
    /// Force proportional to stroke rate.
    ViscousFriction,
    /// Seal friction level grows with cylinder pressure.
    PressureFriction,
    /// Seal friction of the free accumulator piston.
    AccumulatorFriction,
    /// Flow restriction between cylinders and accumulator.
    Orifice,
    /// Gas temperature relaxes to ambient (between adiabatic and isothermal).
    GasHeatTransfer,
    /// Eccentric-hub equalizing cylinders.
    Equalizer,
    /// Finite stiffness and damping of wires and drill string; the crown block moves.
    StringCompliance,
    /// Friction level changes slowly over time.
    FrictionDrift,
}

/// Static description of an effect.
#[derive(Debug)]
pub struct EffectSpec {
    /// The effect this describes.
    pub id: EffectId,
    /// The physics in one line.
    pub physics: &'static str,
    /// What it leaves in data when a model lacks it (docs/rig.md §6).
    pub signature: &'static str,
    /// Its parameters, in the order the plant reads them.
    pub params: &'static [ParamSpec],
    /// Names of the states it adds to the plant.
    pub states: &'static [&'static str],
    /// Effects it supersedes: a model may not hold both.
    pub supersedes: &'static [EffectId],
    /// What identification needs of it (fitted and scanned parameters, starting values).
    pub ident: IdentSpec,
}

/// What the identification (`identify`: fit, diagnosis, starting values) needs of an effect.
/// Every key names one of the effect's own parameters (checked by the registry's tests).
#[derive(Debug)]
pub struct IdentSpec {
    /// The parameters a fit estimates by default, in the order the fit takes them (the order
    /// matters to Levenberg–Marquardt in the last digits). Empty: the effect's parameters are
    /// measured, not fitted.
    pub fitted: &'static [&'static str],
    /// Of `fitted`, those whose cost is far from quadratic over their range (a sliding/
    /// presliding switch, a time constant): each is scanned coarsely before Levenberg–Marquardt.
    pub scanned: &'static [&'static str],
    /// Of `fitted`, those a diagnosis refits beside another effect's candidate: the levels that
    /// trade off against a new term (a seal law's level, the viscous slope, the orifice).
    pub refit_beside_candidate: &'static [&'static str],
    /// Starting values read off the measurements before a fit (`key ← factor · quantity`).
    pub from_data: &'static [FromData],
    /// How a diagnosis starts the effect when it tries it as a candidate.
    pub candidate_start: CandidateStart,
    /// Effects it takes the place of when a diagnosis tries it on a model that holds them (a
    /// subset of `supersedes`).
    pub replaces: &'static [EffectId],
}

impl IdentSpec {
    /// An effect whose parameters are all measured: nothing fitted, started at its defaults.
    pub const MEASURED: IdentSpec = IdentSpec {
        fitted: &[],
        scanned: &[],
        refit_beside_candidate: &[],
        from_data: &[],
        candidate_start: CandidateStart::Defaults,
        replaces: &[],
    };
}

/// A starting value read off the measurements: parameter `key` ← `factor` · `quantity`.
#[derive(Debug, Clone, Copy)]
pub struct FromData {
    /// The parameter's key.
    pub key: &'static str,
    /// The quantity read off the measurements.
    pub quantity: DataQuantity,
    /// Factor on the quantity.
    pub factor: f64,
}

/// A quantity the starting values read off the measurements with the crown block's
/// quasi-static balance (docs/rig.md §3 with z̈_c ≈ 0; `identify::init`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataQuantity {
    /// The seal friction level, N: least squares of the balance's friction on sign(v) where the
    /// stroke slides.
    SealLevel,
    /// The viscous slope, N·s/m: the same least squares, its term in v.
    ViscousSlope,
    /// The orifice constant, m³/(s·√Pa): PT002 − PT001 against Q·|Q| (eq. 3.35).
    OrificeConstant,
}

/// A base model's parameter values as a start reads them: (effect, key) → value, None where
/// the base lacks the effect.
pub type BaseValues<'a> = &'a dyn Fn(EffectId, &str) -> Option<f64>;

/// How a diagnosis starts an effect it adds to a base model as a candidate, so that the refit
/// begins at the base's behaviour and can only improve on it.
#[derive(Debug, Clone, Copy)]
pub enum CandidateStart {
    /// These (key, value) pairs, at which the effect leaves the model's behaviour as it was
    /// (its other parameters at their defaults) wherever the stroke slides; around a reversal
    /// a term with dynamics of its own may still differ (tests/diagnose_synthetic.rs).
    Neutral(&'static [(&'static str, f64)]),
    /// Its starting values read off the measurements (`from_data`): a seal law added where
    /// the model has none.
    FromData,
    /// Values computed from the base model's parameters (those of the effects it replaces);
    /// from the measurements, as [`CandidateStart::FromData`], where the function finds none.
    FromBase(fn(BaseValues<'_>) -> Option<Vec<(&'static str, f64)>>),
    /// At its defaults (an effect with no neutral values, whose parameters are measured).
    Defaults,
}

impl EffectId {
    /// Every effect, in registry order.
    pub const ALL: [EffectId; 11] = [
        EffectId::CoulombFriction,
        EffectId::Stribeck,
        EffectId::Lugre,
        EffectId::ViscousFriction,
        EffectId::PressureFriction,
        EffectId::AccumulatorFriction,
        EffectId::Orifice,
        EffectId::GasHeatTransfer,
        EffectId::Equalizer,
        EffectId::StringCompliance,
        EffectId::FrictionDrift,
    ];

    /// The stable id used in model files, the GUI and `diagnose` output.
    pub fn as_str(self) -> &'static str {
        self.spec().id_str()
    }

    /// The effect's specification.
    pub fn spec(self) -> &'static EffectSpec {
        match self {
            EffectId::CoulombFriction => &coulomb_friction::SPEC,
            EffectId::Stribeck => &stribeck::SPEC,
            EffectId::Lugre => &lugre::SPEC,
            EffectId::ViscousFriction => &viscous_friction::SPEC,
            EffectId::PressureFriction => &pressure_friction::SPEC,
            EffectId::AccumulatorFriction => &accumulator_friction::SPEC,
            EffectId::Orifice => &orifice::SPEC,
            EffectId::GasHeatTransfer => &gas_heat_transfer::SPEC,
            EffectId::Equalizer => &equalizer::SPEC,
            EffectId::StringCompliance => &string_compliance::SPEC,
            EffectId::FrictionDrift => &friction_drift::SPEC,
        }
    }

    /// Whether a model holding `self` may also hold `other`.
    pub fn compatible_with(self, other: EffectId) -> bool {
        !self.spec().supersedes.contains(&other) && !other.spec().supersedes.contains(&self)
    }
}

impl EffectSpec {
    fn id_str(&self) -> &'static str {
        match self.id {
            EffectId::CoulombFriction => "coulomb_friction",
            EffectId::Stribeck => "stribeck",
            EffectId::Lugre => "lugre",
            EffectId::ViscousFriction => "viscous_friction",
            EffectId::PressureFriction => "pressure_friction",
            EffectId::AccumulatorFriction => "accumulator_friction",
            EffectId::Orifice => "orifice",
            EffectId::GasHeatTransfer => "gas_heat_transfer",
            EffectId::Equalizer => "equalizer",
            EffectId::StringCompliance => "string_compliance",
            EffectId::FrictionDrift => "friction_drift",
        }
    }

    /// Index of a parameter key.
    pub fn param_index(&self, key: &str) -> Option<usize> {
        self.params.iter().position(|p| p.key == key)
    }

    /// Default values of the parameters.
    pub fn defaults(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.default).collect()
    }
}

impl fmt::Display for EffectId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is no effect id of the registry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown effect id '{id}' (known: {})", known.join(", "))]
pub struct UnknownEffect {
    /// The name as given.
    pub id: String,
    /// The registry's ids.
    pub known: Vec<&'static str>,
}

impl FromStr for EffectId {
    type Err = UnknownEffect;
    fn from_str(s: &str) -> Result<Self, UnknownEffect> {
        EffectId::ALL
            .iter()
            .copied()
            .find(|e| e.as_str() == s)
            .ok_or_else(|| UnknownEffect {
                id: s.to_string(),
                known: EffectId::ALL.iter().map(|e| e.as_str()).collect(),
            })
    }
}

impl serde::Serialize for EffectId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> serde::Deserialize<'de> for EffectId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Why a running plant (or its sensor terms) cannot take a model's values: the model is not
/// the one it was compiled from.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RetuneError {
    /// The plant holds an effect the model does not.
    #[error("the plant holds effect '{effect}', the model does not")]
    EffectMissing {
        /// The effect.
        effect: EffectId,
    },
    /// The model holds an effect the plant was compiled without.
    #[error("the plant was compiled without effect '{effect}'")]
    EffectAdded {
        /// The effect.
        effect: EffectId,
    },
    /// Other numbers of custom force and flow terms.
    #[error(
        "the plant was compiled with {} custom force and {} flow terms, the model has {} and {}",
        plant.0, plant.1, model.0, model.1
    )]
    CustomTerms {
        /// The plant's (forces, flows).
        plant: (usize, usize),
        /// The model's (forces, flows).
        model: (usize, usize),
    },
    /// A sensor term of the plant's model that the model lacks.
    #[error("the model has no sensor term '{name}'")]
    NoSensorTerm {
        /// The term's name.
        name: String,
    },
}

/// Parses a comma-separated list of effect ids (`lugre,orifice`), sorted and deduplicated.
pub fn parse_list(s: &str) -> Result<Vec<EffectId>, UnknownEffect> {
    let mut v = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        v.push(part.parse::<EffectId>()?);
    }
    v.sort();
    v.dedup();
    Ok(v)
}

/// Smooth sign: v/√(v² + ε²). Used where the stroke rate is prescribed (rigid string) and a
/// static friction map must stay bounded and continuous at reversal; ε is far below the
/// velocities the wave produces except in the instant of reversal.
#[inline]
pub fn smooth_sign(v: f64, eps: f64) -> f64 {
    v / (v * v + eps * eps).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn has_key(e: EffectId, key: &str) -> bool {
        e.spec().param_index(key).is_some()
    }

    /// Every key an effect's identification spec names is one of its own parameters: fitted
    /// keys are parameters (each once), scanned and refitted ones are fitted, starting values
    /// lie within the parameter's bounds, and an effect replaces only effects it supersedes.
    #[test]
    fn identification_specs_name_only_their_own_parameters() {
        for e in EffectId::ALL {
            let s = &e.spec().ident;
            for (i, k) in s.fitted.iter().enumerate() {
                assert!(has_key(e, k), "{e}: fitted '{k}' is not a parameter");
                assert!(!s.fitted[..i].contains(k), "{e}: '{k}' fitted twice");
            }
            for k in s.scanned.iter().chain(s.refit_beside_candidate) {
                assert!(s.fitted.contains(k), "{e}: '{k}' is scanned or refitted but not fitted");
            }
            for d in s.from_data {
                assert!(
                    has_key(e, d.key),
                    "{e}: start from data for '{}', not a parameter",
                    d.key
                );
                assert!(
                    d.factor.is_finite() && d.factor > 0.0,
                    "{e}: factor {} for '{}'",
                    d.factor,
                    d.key
                );
            }
            let within = |k: &str, v: f64| {
                let p = &e.spec().params[e
                    .spec()
                    .param_index(k)
                    .unwrap_or_else(|| panic!("{e}: '{k}' is not a parameter"))];
                assert!(
                    v >= p.min && v <= p.max,
                    "{e}: start {k} = {v} outside [{}, {}]",
                    p.min,
                    p.max
                );
            };
            match s.candidate_start {
                CandidateStart::Neutral(values) => values.iter().for_each(|&(k, v)| within(k, v)),
                CandidateStart::FromData => {
                    assert!(
                        !s.from_data.is_empty(),
                        "{e}: starts from data but reads nothing off it"
                    )
                }
                CandidateStart::FromBase(start) => {
                    // From the effects it replaces at their defaults (a start beyond the bounds
                    // is clamped to them; at the defaults it must not need to be).
                    let base = |o: EffectId, k: &str| {
                        let p = o.spec().params.iter().find(|p| p.key == k);
                        p.filter(|_| s.replaces.contains(&o)).map(|p| p.default)
                    };
                    let values = start(&base).unwrap_or_else(|| panic!("{e}: no start from the effects it replaces"));
                    values.iter().for_each(|&(k, v)| within(k, v));
                }
                CandidateStart::Defaults => {}
            }
            for r in s.replaces {
                assert!(
                    e.spec().supersedes.contains(r),
                    "{e} replaces {r} but does not supersede it"
                );
            }
        }
    }
}
