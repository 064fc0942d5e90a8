//! A model = core + a set of effect ids + parameters, read from and written to TOML.
//!
//! ```toml
//! [model]
//! name = "thesis"
//! effects = ["lugre", "viscous_friction", "orifice", "equalizer", "string_compliance"]
//!
//! [core]
//! mass = 220.0            # SI unit of the parameter (kg) ...
//!
//! [lugre]
//! fc = "350 N"            # ... or a string with a unit
//! ```
//! Unknown sections, effect ids or keys, bad units and out-of-bound values are errors that
//! name the file, the key and the allowed range.

use crate::sim::effects::custom::CustomEffect;
use crate::sim::effects::{EffectId, UnknownEffect};
use crate::sim::expr::UnitError;
use crate::sim::params::{Dim, ParamSpec};
use std::collections::BTreeMap;
use std::path::Path;

/// Standard atmosphere, Pa: gauge + this = absolute (the gas law needs absolute pressure).
pub const P_ATM_PA: f64 = 1.01325e5;
/// Gravity, m/s².
pub const GRAVITY: f64 = 9.81;

/// Core parameters (always present, docs/rig.md §3), in the order `Core` reads them.
pub const CORE_PARAMS: &[ParamSpec] = &[
    ParamSpec {
        key: "mass",
        dim: Dim::Mass,
        min: 10.0,
        max: 2000.0,
        default: 220.0,
        source: "not in the thesis; the mean hookload against pressure gives the weight (≈2.16 kN)",
        description: "moving mass: crown block, rods, travelling block and hook (its weight is m·g)",
    },
    ParamSpec {
        key: "area_main",
        dim: Dim::Area,
        min: 1e-4,
        max: 0.05,
        default: 0.0056549,
        source: "docs/rig.md §1: A1 = 2·π·0.03² (both plunger cylinders)",
        description: "plunger area of the two main cylinders together",
    },
    ParamSpec {
        key: "bulk_modulus",
        dim: Dim::Pressure,
        min: 1e8,
        max: 1e10,
        default: 3.3e9,
        source: "Fig. 3.10 (β)",
        description: "effective bulk modulus of the fluid",
    },
    ParamSpec {
        key: "cyl_volume",
        dim: Dim::Volume,
        min: 1e-4,
        max: 0.2,
        default: 0.007,
        source: "Fig. 3.10 (V20)",
        description: "fluid volume of the cylinder node at zero stroke",
    },
    ParamSpec {
        key: "acc_fluid_volume",
        dim: Dim::Volume,
        min: 1e-4,
        max: 0.2,
        default: 0.050,
        source: "Fig. 3.10 (V10)",
        description: "fluid volume of the accumulator node",
    },
    ParamSpec {
        key: "gas_volume",
        dim: Dim::Volume,
        min: 0.005,
        max: 0.5,
        default: 0.045,
        source: "Fig. 3.10 (V0); the air vessels hold ≈0.048 m³ (§2.1)",
        description: "air volume at the start of a run (set pressure, starting stroke)",
    },
    ParamSpec {
        key: "polytropic_n",
        dim: Dim::One,
        min: 1.0,
        max: 1.67,
        default: 1.4,
        source: "§3.3: n = 1.4 adiabatic",
        description: "polytropic exponent of the air (the adiabatic exponent when gas_heat_transfer is on)",
    },
];

/// Index of each core parameter in [`CORE_PARAMS`].
pub mod core_ix {
    /// mass
    pub const MASS: usize = 0;
    /// area_main
    pub const AREA_MAIN: usize = 1;
    /// bulk_modulus
    pub const BULK: usize = 2;
    /// cyl_volume
    pub const CYL_VOLUME: usize = 3;
    /// acc_fluid_volume
    pub const ACC_FLUID_VOLUME: usize = 4;
    /// gas_volume
    pub const GAS_VOLUME: usize = 5;
    /// polytropic_n
    pub const POLY_N: usize = 6;
}

/// Errors reading or editing a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{file}: cannot read: {cause}")]
    Io {
        /// The file.
        file: String,
        /// The cause (printed, not returned as the source).
        cause: std::io::Error,
    },
    /// The file is not a regular file, too large or unreadable.
    #[error(transparent)]
    Input(#[from] crate::data::input::InputError),
    /// The file could not be written.
    #[error(transparent)]
    Output(#[from] crate::data::output::OutputError),
    /// The TOML does not parse.
    #[error("{file}: not valid TOML: {message}")]
    Toml {
        /// The file.
        file: String,
        /// Parser message (with line and column).
        message: String,
    },
    /// Two effects that cannot be in one model: one supersedes the other.
    #[error("'{effect}' cannot be combined with '{with}' (lugre supersedes coulomb_friction and stribeck)")]
    Incompatible {
        /// The effect refused.
        effect: EffectId,
        /// The effect in the model it cannot be combined with.
        with: EffectId,
    },
    /// A parameter name that names no parameter (the message says why and which there are).
    #[error("'{name}': {message}")]
    UnknownParam {
        /// The name as given.
        name: String,
        /// Why it names none, with the known ones.
        message: String,
    },
    /// A parameter the model does not hold (its effect or custom term is not in it).
    #[error("{name}: {what}")]
    Absent {
        /// The parameter's dotted name.
        name: String,
        /// What the model lacks.
        what: String,
    },
    /// A value a parameter cannot take.
    #[error("{name}: {cause}")]
    Value {
        /// The parameter's dotted name.
        name: String,
        /// Why (printed, not returned as the source).
        cause: crate::sim::params::ValueError,
    },
    /// A parameter's value is not a number in its SI unit nor a number with a unit of its
    /// dimension.
    #[error("{file}: {key}: {cause}")]
    Unit {
        /// The file.
        file: String,
        /// Dotted key (`lugre.fc`).
        key: String,
        /// What is wrong with the value (printed, not returned as the source).
        cause: UnitError,
    },
    /// A key is wrong: unknown, out of range, wrong type.
    #[error("{file}: {key}: {message}")]
    Key {
        /// The file.
        file: String,
        /// Dotted key (`lugre.sigma0`).
        key: String,
        /// What is wrong, with the allowed range where there is one.
        message: String,
    },
}

/// Where a fitted or edited parameter lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Section {
    /// A core parameter.
    Core,
    /// A parameter of an effect.
    Effect(EffectId),
    /// A parameter of the model's custom effect at this index of [`Model::custom`].
    Custom(usize),
}

/// A parameter address: section and index, printed as `core.mass` or `lugre.sigma0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ParamRef {
    /// The section.
    pub section: Section,
    /// Index into the section's spec list.
    pub index: usize,
}

/// What a parameter is, whichever section holds it: its dotted name, SI unit and bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamInfo {
    /// Dotted name: `core.mass`, `lugre.fc`, or `<custom effect>.<parameter>`.
    pub name: String,
    /// SI unit (custom parameters: the unit the file gives, values still SI).
    pub unit: String,
    /// Lower bound, SI (−∞ for an unbounded custom parameter).
    pub min: f64,
    /// Upper bound, SI (+∞ for an unbounded custom parameter).
    pub max: f64,
    /// A typical size of a change, SI: 1 % of the range, or for an unbounded custom parameter
    /// its value or one of the unit it is written in.
    pub typical: f64,
}

impl ParamRef {
    /// The vocabulary's spec of a core or effect parameter (None for a custom one: see
    /// [`Model::param_info`]).
    pub fn spec(&self) -> Option<&'static ParamSpec> {
        match self.section {
            Section::Core => CORE_PARAMS.get(self.index),
            Section::Effect(e) => e.spec().params.get(self.index),
            Section::Custom(_) => None,
        }
    }

    /// Parses `core.mass`, `lugre.sigma0` (the vocabulary's parameters; custom ones are
    /// named through [`Model::param_ref`]).
    pub fn parse(s: &str) -> Result<ParamRef, ModelError> {
        let unknown = |message: String| ModelError::UnknownParam {
            name: s.to_string(),
            message,
        };
        let (sec, key) = s
            .split_once('.')
            .ok_or_else(|| unknown("expected section.key, e.g. lugre.fc".into()))?;
        let (section, specs): (Section, &[ParamSpec]) = if sec == "core" {
            (Section::Core, CORE_PARAMS)
        } else {
            let e: EffectId = sec.parse().map_err(|e: UnknownEffect| unknown(e.to_string()))?;
            (Section::Effect(e), e.spec().params)
        };
        let index = specs.iter().position(|p| p.key == key).ok_or_else(|| {
            let keys: Vec<&str> = specs.iter().map(|p| p.key).collect();
            unknown(format!("no parameter '{key}' in [{sec}] (known: {})", keys.join(", ")))
        })?;
        Ok(ParamRef { section, index })
    }
}

/// A model of the rig: the core's parameters and a set of effects with theirs (SI values).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Short name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Core values, in [`CORE_PARAMS`] order.
    pub core: Vec<f64>,
    /// Effects in the model with their values, in each spec's order.
    pub effects: BTreeMap<EffectId, Vec<f64>>,
    /// Custom effects (`[[custom]]` tables): terms outside the vocabulary, in file order.
    pub custom: Vec<CustomEffect>,
}

impl Default for Model {
    fn default() -> Self {
        Model::new("core", &[]).expect("the empty effect set is valid")
    }
}

impl Model {
    /// The core with the given effects, every parameter at its default.
    pub fn new(name: &str, effects: &[EffectId]) -> Result<Model, ModelError> {
        let mut m = Model {
            name: name.to_string(),
            description: String::new(),
            core: CORE_PARAMS.iter().map(|p| p.default).collect(),
            effects: BTreeMap::new(),
            custom: Vec::new(),
        };
        for &e in effects {
            m.add_effect(e)?;
        }
        Ok(m)
    }

    /// The model's effect ids in registry order.
    pub fn effect_ids(&self) -> Vec<EffectId> {
        self.effects.keys().copied().collect()
    }

    /// Whether the model holds an effect.
    pub fn has(&self, e: EffectId) -> bool {
        self.effects.contains_key(&e)
    }

    /// Adds an effect at its defaults; refuses one that a present effect supersedes.
    pub fn add_effect(&mut self, e: EffectId) -> Result<(), ModelError> {
        if let Some(&with) = self.effects.keys().find(|&&o| !o.compatible_with(e)) {
            return Err(ModelError::Incompatible { effect: e, with });
        }
        self.effects.entry(e).or_insert_with(|| e.spec().defaults());
        Ok(())
    }

    /// Removes an effect.
    pub fn remove_effect(&mut self, e: EffectId) {
        self.effects.remove(&e);
    }

    /// Value of a parameter (None if its effect is not in the model).
    pub fn get(&self, r: ParamRef) -> Option<f64> {
        match r.section {
            Section::Core => self.core.get(r.index).copied(),
            Section::Effect(e) => self.effects.get(&e).and_then(|v| v.get(r.index).copied()),
            Section::Custom(c) => self.custom.get(c).and_then(|e| e.params.get(r.index)).map(|p| p.value),
        }
    }

    /// Dotted name of a parameter (`core.mass`, `lugre.fc`, `scored_rod.k`).
    pub fn param_name(&self, r: ParamRef) -> String {
        match (r.section, r.spec()) {
            (Section::Core, Some(s)) => format!("core.{}", s.key),
            (Section::Effect(e), Some(s)) => format!("{}.{}", e.as_str(), s.key),
            (Section::Custom(c), _) => match self.custom.get(c) {
                Some(e) => format!("{}.{}", e.name, e.params.get(r.index).map_or("?", |p| p.name.as_str())),
                None => format!("custom#{c}.{}", r.index),
            },
            _ => format!("?{}", r.index),
        }
    }

    /// Name, unit and bounds of a parameter, or None if the model has no such parameter.
    pub fn param_info(&self, r: ParamRef) -> Option<ParamInfo> {
        let name = self.param_name(r);
        match r.section {
            Section::Custom(c) => self.custom.get(c)?.params.get(r.index).map(|p| ParamInfo {
                name,
                // Values are SI: the unit of the parameter's dimension, not the file's unit.
                unit: p.dim.to_string(),
                min: p.min,
                max: p.max,
                typical: if (p.max - p.min).is_finite() {
                    0.01 * (p.max - p.min)
                } else {
                    p.value.abs().max(p.factor)
                },
            }),
            _ => r.spec().map(|s| ParamInfo {
                name,
                unit: s.unit().to_string(),
                min: s.min,
                max: s.max,
                typical: 0.01 * (s.max - s.min),
            }),
        }
    }

    /// The parameter a dotted name means: the vocabulary's (`lugre.fc`) or a custom effect's
    /// (`scored_rod.k`).
    pub fn param_ref(&self, name: &str) -> Result<ParamRef, ModelError> {
        if let Some((term, key)) = name.split_once('.') {
            if let Some(c) = self.custom.iter().position(|e| e.name == term) {
                let e = &self.custom[c];
                return e
                    .param_index(key)
                    .map(|index| ParamRef {
                        section: Section::Custom(c),
                        index,
                    })
                    .ok_or_else(|| {
                        let keys: Vec<&str> = e.params.iter().map(|p| p.name.as_str()).collect();
                        ModelError::UnknownParam {
                            name: name.to_string(),
                            message: format!(
                                "custom effect '{term}' has no parameter '{key}' (known: {})",
                                keys.join(", ")
                            ),
                        }
                    });
            }
        }
        ParamRef::parse(name)
    }

    /// Sets a parameter, checking its bounds.
    pub fn set(&mut self, r: ParamRef, v: f64) -> Result<(), ModelError> {
        let name = self.param_name(r);
        if let Section::Custom(c) = r.section {
            let p = self
                .custom
                .get_mut(c)
                .and_then(|e| e.params.get_mut(r.index))
                .ok_or_else(|| ModelError::Absent {
                    name: name.clone(),
                    what: "the model has no such custom parameter".into(),
                })?;
            p.check(v).map_err(|cause| ModelError::Value { name, cause })?;
            p.value = v;
            return Ok(());
        }
        let spec = r.spec().ok_or_else(|| ModelError::Absent {
            name: name.clone(),
            what: "no such parameter".into(),
        })?;
        spec.check(v).map_err(|cause| ModelError::Value {
            name: name.clone(),
            cause,
        })?;
        let slot = match r.section {
            Section::Core => self.core.get_mut(r.index),
            Section::Effect(e) => self.effects.get_mut(&e).and_then(|vals| vals.get_mut(r.index)),
            Section::Custom(_) => None,
        };
        match slot {
            Some(s) => {
                *s = v;
                Ok(())
            }
            None => Err(ModelError::Absent {
                what: format!("the model has no effect '{}'", name.split('.').next().unwrap_or("")),
                name,
            }),
        }
    }

    /// Every parameter of the model.
    pub fn params(&self) -> Vec<ParamRef> {
        let mut v: Vec<ParamRef> = (0..CORE_PARAMS.len())
            .map(|index| ParamRef {
                section: Section::Core,
                index,
            })
            .collect();
        for &e in self.effects.keys() {
            v.extend((0..e.spec().params.len()).map(|index| ParamRef {
                section: Section::Effect(e),
                index,
            }));
        }
        for (c, e) in self.custom.iter().enumerate() {
            v.extend((0..e.params.len()).map(|index| ParamRef {
                section: Section::Custom(c),
                index,
            }));
        }
        v
    }

    /// Reads a model file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let file = path.display().to_string();
        let text = crate::data::input::read_text(path)?;
        Model::parse(&text, &file)
    }

    /// Parses model TOML; `file` names the source in errors.
    pub fn parse(text: &str, file: &str) -> Result<Model, ModelError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| ModelError::Toml {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        let key_err = |key: &str, message: String| ModelError::Key {
            file: file.to_string(),
            key: key.to_string(),
            message,
        };

        let header = match table.get("model") {
            Some(toml::Value::Table(t)) => t.clone(),
            Some(_) => return Err(key_err("model", "must be a table".into())),
            None => return Err(key_err("model", "missing [model] table with name and effects".into())),
        };
        let mut name = "model".to_string();
        let mut description = String::new();
        let mut effects = Vec::new();
        for (k, v) in &header {
            match (k.as_str(), v) {
                ("name", toml::Value::String(s)) => name = s.clone(),
                ("description", toml::Value::String(s)) => description = s.clone(),
                ("effects", toml::Value::Array(a)) => {
                    for item in a {
                        let s = item
                            .as_str()
                            .ok_or_else(|| key_err("model.effects", "must be a list of effect id strings".into()))?;
                        effects.push(
                            s.parse::<EffectId>()
                                .map_err(|m| key_err("model.effects", m.to_string()))?,
                        );
                    }
                }
                _ => {
                    return Err(key_err(
                        &format!("model.{k}"),
                        "unknown key or wrong type (expected name, description, effects)".into(),
                    ));
                }
            }
        }
        effects.sort();
        effects.dedup();
        let mut model = Model::new(&name, &[]).map_err(|m| key_err("model.effects", m.to_string()))?;
        model.description = description;
        for &e in &effects {
            model
                .add_effect(e)
                .map_err(|m| key_err("model.effects", m.to_string()))?;
        }

        match table.get("custom") {
            None => {}
            Some(toml::Value::Array(a)) => {
                for (i, item) in a.iter().enumerate() {
                    let t = item
                        .as_table()
                        .ok_or_else(|| key_err("custom", "must be [[custom]] tables".into()))?;
                    let c = CustomEffect::from_toml(t, i)
                        .map_err(|e| key_err(&format!("custom[{}]", i + 1), e.to_string()))?;
                    if model.custom.iter().any(|o| o.name == c.name) {
                        return Err(key_err(
                            &format!("custom[{}]", i + 1),
                            format!("a second custom effect named '{}'", c.name),
                        ));
                    }
                    model.custom.push(c);
                }
            }
            Some(_) => return Err(key_err("custom", "must be [[custom]] tables".into())),
        }

        for (section, value) in &table {
            if section == "model" || section == "custom" {
                continue;
            }
            let toml::Value::Table(t) = value else {
                return Err(key_err(section, "must be a table of parameters".into()));
            };
            let (sec, specs): (Section, &[ParamSpec]) = if section == "core" {
                (Section::Core, CORE_PARAMS)
            } else {
                let e: EffectId = section
                    .parse()
                    .map_err(|m: UnknownEffect| key_err(section, m.to_string()))?;
                if !model.has(e) {
                    return Err(key_err(
                        section,
                        format!("parameters for '{e}', which is not in model.effects"),
                    ));
                }
                (Section::Effect(e), e.spec().params)
            };
            for (k, v) in t {
                let dotted = format!("{section}.{k}");
                let index = specs.iter().position(|p| p.key == k).ok_or_else(|| {
                    let keys: Vec<&str> = specs.iter().map(|p| p.key).collect();
                    key_err(
                        &dotted,
                        format!("unknown parameter (known in [{section}]: {})", keys.join(", ")),
                    )
                })?;
                let spec = &specs[index];
                let si = value_to_si(v, spec).map_err(|cause| ModelError::Unit {
                    file: file.to_string(),
                    key: dotted.clone(),
                    cause,
                })?;
                spec.check(si).map_err(|m| key_err(&dotted, m.to_string()))?;
                model
                    .set(ParamRef { section: sec, index }, si)
                    .map_err(|m| key_err(&dotted, m.to_string()))?;
            }
        }
        Ok(model)
    }

    /// Writes the model as TOML with every parameter, its unit and range as comments.
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        s.push_str("# crowntwin model file: core + effects (docs/rig.md §3, §6). Values in SI units unless a unit string is given.\n");
        s.push_str("[model]\n");
        s.push_str(&format!("name = {}\n", toml_str(&self.name)));
        if !self.description.is_empty() {
            s.push_str(&format!("description = {}\n", toml_str(&self.description)));
        }
        let ids: Vec<String> = self.effects.keys().map(|e| format!("\"{}\"", e.as_str())).collect();
        s.push_str(&format!("effects = [{}]\n", ids.join(", ")));
        let mut section = |title: &str, specs: &[ParamSpec], vals: &[f64]| {
            s.push_str(&format!("\n[{title}]\n"));
            for (p, v) in specs.iter().zip(vals) {
                s.push_str(&format!(
                    "{} = {:e}  # {} in [{:e}, {:e}]: {}\n",
                    p.key,
                    v,
                    p.unit(),
                    p.min,
                    p.max,
                    p.description
                ));
            }
        };
        section("core", CORE_PARAMS, &self.core);
        for (e, vals) in &self.effects {
            section(e.as_str(), e.spec().params, vals);
        }
        for c in &self.custom {
            s.push_str(&c.to_toml());
        }
        s
    }

    /// Writes the model file ([`Model::load`] reads back the same model, to the bit),
    /// atomically (`crate::data::output::write_bytes`), replacing `path`.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        Ok(crate::data::output::write_bytes(path, self.to_toml().as_bytes(), true)?)
    }
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// Converts a TOML value (number, or "number unit" string) to SI for a spec.
pub fn value_to_si(v: &toml::Value, spec: &ParamSpec) -> Result<f64, UnitError> {
    match v {
        toml::Value::Float(f) => Ok(*f),
        toml::Value::Integer(i) => Ok(*i as f64),
        toml::Value::String(s) => {
            let s = s.trim();
            let split = s
                .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
                .unwrap_or(s.len());
            let (num, unit) = s.split_at(split);
            let x: f64 = num
                .trim()
                .parse()
                .map_err(|_| UnitError::NotANumber { text: s.to_string() })?;
            spec.dim.to_si(x, unit).map_err(|cause| UnitError::InValue {
                value: s.to_string(),
                cause: Box::new(cause),
            })
        }
        _ => Err(UnitError::WrongType { si_unit: spec.unit() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Rng;

    #[test]
    fn every_model_survives_write_then_load_to_the_bit() {
        // Random values anywhere in each parameter's range (log-uniform where the range spans
        // decades), every effect that combines with the ones drawn before it, names and
        // descriptions with quotes, backslashes and newlines: load(write(m)) == m.
        let mut rng = Rng::new(15);
        let draw = |rng: &mut Rng, p: &ParamSpec| {
            let u = rng.uniform();
            if p.min > 0.0 && p.max / p.min > 100.0 {
                (p.min.ln() + u * (p.max.ln() - p.min.ln())).exp().clamp(p.min, p.max)
            } else {
                p.min + u * (p.max - p.min)
            }
        };
        for round in 0..200 {
            let mut m = Model::new(&format!("m{round} \"q\" \\ x"), &[]).unwrap();
            m.description = format!("line one\nline \"two\" {round}");
            for (i, p) in CORE_PARAMS.iter().enumerate() {
                m.core[i] = draw(&mut rng, p);
            }
            for e in EffectId::ALL {
                if rng.uniform() < 0.5 && m.add_effect(e).is_ok() {
                    let vals: Vec<f64> = e.spec().params.iter().map(|p| draw(&mut rng, p)).collect();
                    m.effects.insert(e, vals);
                }
            }
            let dir = std::env::temp_dir().join(format!("crowntwin-model-rt-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("model.toml");
            m.save(&path).unwrap();
            let back = Model::load(&path).unwrap_or_else(|e| panic!("{e}\n{}", m.to_toml()));
            assert_eq!(back, m, "{}", m.to_toml());
        }
    }

    #[test]
    fn round_trip_and_errors() {
        let m = Model::new("t", &[EffectId::Lugre, EffectId::Orifice]).unwrap();
        let back = Model::parse(&m.to_toml(), "mem").unwrap();
        assert_eq!(m, back);
        let bad = "[model]\neffects=[\"lugre\"]\n[lugre]\nfc = \"3 kg\"\n";
        let e = Model::parse(bad, "f.toml").unwrap_err().to_string();
        assert!(
            e.contains("f.toml") && e.contains("lugre.fc") && e.contains("kg"),
            "{e}"
        );
        // The cause is typed: the value, the unit and the dimension wanted.
        let bad = "[model]\neffects=[\"lugre\"]\n[lugre]\nfc = \"3 kg\"\n";
        match Model::parse(bad, "f.toml").unwrap_err() {
            ModelError::Unit {
                key,
                cause: UnitError::InValue { value, cause, .. },
                ..
            } => {
                assert_eq!((key.as_str(), value.as_str()), ("lugre.fc", "3 kg"));
                assert!(matches!(*cause, UnitError::Mismatch { .. }), "{cause:?}");
            }
            e => panic!("{e:?}"),
        }
        // A unit of the grammar beyond any former list: kN*s/m for a damping.
        let ok = "[model]\neffects=[\"viscous_friction\"]\n[viscous_friction]\nkv = \"1.2 kN*s/m\"\n";
        let m = Model::parse(ok, "f.toml").unwrap();
        let c = m.param_ref("viscous_friction.kv").unwrap();
        assert!((m.get(c).unwrap() - 1200.0).abs() < 1e-9);
        let bad = "[model]\neffects=[\"lugre\"]\n[lugre]\nfc = 1e9\n";
        let e = Model::parse(bad, "f.toml").unwrap_err().to_string();
        assert!(e.contains("lugre.fc") && e.contains("[0, 3000]"), "{e}");
        let bad = "[model]\neffects=[\"lugre\", \"coulomb_friction\"]\n";
        assert!(
            Model::parse(bad, "f.toml")
                .unwrap_err()
                .to_string()
                .contains("supersedes")
        );
        let bad = "[model]\neffects=[\"magic\"]\n";
        assert!(
            Model::parse(bad, "f.toml")
                .unwrap_err()
                .to_string()
                .contains("unknown effect id 'magic'")
        );
        let custom = "[model]\neffects=[\"orifice\"]\n[[custom]]\nname = \"leak\"\nkind = \"flow\"\nexpression = \"-c * p2\"\nparams = { c = \"1e-12 m^3/(s*Pa)\" }\n";
        let m = Model::parse(custom, "f.toml").unwrap();
        assert_eq!(m.custom.len(), 1);
        assert_eq!(
            Model::parse(&m.to_toml(), "mem").unwrap(),
            m,
            "custom effects round-trip"
        );
        let twice = format!("{custom}[[custom]]\nname = \"leak\"\nkind = \"flow\"\nexpression = \"0\"\n");
        let e = Model::parse(&twice, "f.toml").unwrap_err().to_string();
        assert!(
            e.contains("custom[2]") && e.contains("second custom effect named 'leak'"),
            "{e}"
        );
        let bad = custom.replace("p2", "p9");
        let e = Model::parse(&bad, "f.toml").unwrap_err().to_string();
        assert!(
            e.contains("f.toml") && e.contains("'leak'") && e.contains("unknown variable 'p9'"),
            "{e}"
        );
        let ok = "[model]\neffects=[\"orifice\"]\n[core]\ngas_volume = \"48 L\"\n";
        let m = Model::parse(ok, "f.toml").unwrap();
        assert!((m.core[core_ix::GAS_VOLUME] - 0.048).abs() < 1e-12);
    }
}
