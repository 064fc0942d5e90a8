//! The effect vocabulary of docs/rig.md §6: one file per effect id, and a registry keyed by id.
//!
//! An effect is a term a model either has or lacks. Each has a stable snake_case id, its
//! parameters (SI unit, bounds, description, thesis default), the states it adds and one law
//! it contributes at one port of the plant (seal friction force, friction level, flow between
//! fluid nodes, lift, gas energy, crown-block compliance). The plant ([`crate::sim::plant`])
//! is compiled from a model: core + a set of effect ids + their parameters.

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
