//! Custom effects: physics outside the vocabulary of docs/rig.md §6, written in the model file as an
//! expression over the plant's documented states (see [`crate::sim::expr`] for the syntax).
//!
//! ```toml
//! [[custom]]
//! name = "scored_rod"                # snake_case, unique in the model
//! kind = "force"                     # force | flow | sensor
//! expression = "-k * sign(v) * exp(-((s - s0) / w)^2)"
//! description = "extra seal drag on a damaged stretch of rod"
//! [custom.params]
//! k = { value = 80, unit = "N", min = 0, max = 1000 }
//! s0 = "0.5 m"                       # a value with its unit (bounds: the whole real line)
//! w = { value = 50, unit = "mm", min = 5, max = 500 }
//! ```
//!
//! Sign convention (docs/rig.md §3 and §6):
//! - **force**: a force on the crown block, **positive up** (it enters
//!   m·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack **+ F_custom**). A drag that opposes the
//!   stroke rate is therefore written with `-sign(v)`.
//! - **flow**: a volume flow **into the cylinders' fluid node**, m³/s, positive in (it enters
//!   ṗ2 = β/V2·(−Qa − A1·v − A2·ẋ_eq **+ Q_custom**)). A leak out of the cylinders is `-c * p2`.
//! - **sensor**: what a channel reads given the truth `x` (in the channel's SI unit: N, Pa, m),
//!   e.g. `x * (1 + gain) + offset + drift * t`; an optional `lag` names a time-constant
//!   parameter of a first-order lag applied after the expression.
//!
//! Parameters are SI inside; bounds are given in the parameter's own unit.

use crate::sim::effects::RetuneError;
use crate::sim::effects::table::{self, Table, TableSpec};
use crate::sim::expr::{self, Dimension, ExprError, Program, Symbol};

pub use super::state::{STATE_VARS, StateVar, var};

/// The string under `k` of a `[[custom]]` table named `name` (None when absent).
fn string_key(t: &toml::Table, name: &str, k: &str) -> Result<Option<String>, CustomError> {
    match t.get(k) {
        None => Ok(None),
        Some(toml::Value::String(s)) => Ok(Some(s.clone())),
        Some(_) => Err(CustomError::Key {
            name: name.to_string(),
            key: k.to_string(),
            message: "must be a string".into(),
        }),
    }
}

/// Where a custom effect acts.
#[derive(Debug, Clone, PartialEq)]
pub enum CustomKind {
    /// A force on the crown block, N, up +.
    Force,
    /// A flow into the cylinders' fluid node, m³/s, into +.
    Flow,
    /// What a log channel reads given its true value `x`.
    Sensor {
        /// The channel's name as in the rig log (`wt002_hook_N`).
        channel: String,
        /// Index of the time-constant parameter of a first-order lag after the expression.
        lag: Option<usize>,
    },
}

impl CustomKind {
    /// The kind's word in model files.
    pub fn as_str(&self) -> &'static str {
        match self {
            CustomKind::Force => "force",
            CustomKind::Flow => "flow",
            CustomKind::Sensor { .. } => "sensor",
        }
    }
}

/// The channels a sensor term may map, with the dimension of their truth.
pub const SENSOR_CHANNELS: &[(&str, Dimension)] = &[
    ("gt001_stroke_m", Dimension::LENGTH),
    ("pt001_air_bar", Dimension::PRESSURE),
    ("pt002_fluid_bar", Dimension::PRESSURE),
    ("wt001_rack_N", Dimension::FORCE),
    ("wt002_hook_N", Dimension::FORCE),
    ("wt003_wob_N", Dimension::FORCE),
];

/// One parameter of a custom effect.
#[derive(Debug, Clone, PartialEq)]
pub struct CustomParam {
    /// Name, as used in the expression.
    pub name: String,
    /// Value, SI.
    pub value: f64,
    /// Lower bound, SI (−∞ when none is given).
    pub min: f64,
    /// Upper bound, SI (+∞ when none is given).
    pub max: f64,
    /// The unit as written in the file (values are shown in it).
    pub unit: String,
    /// Factor from that unit to SI.
    pub factor: f64,
    /// Dimension.
    pub dim: Dimension,
}

impl CustomParam {
    /// Checks a value (SI) against the bounds.
    pub fn check(&self, v: f64) -> Result<(), crate::sim::params::ValueError> {
        use crate::sim::params::ValueError;
        if !v.is_finite() {
            return Err(ValueError::NotFinite { value: v });
        }
        if v < self.min || v > self.max {
            return Err(ValueError::Outside {
                value: v / self.factor,
                min: self.min / self.factor,
                max: self.max / self.factor,
                unit: self.unit.clone(),
            });
        }
        Ok(())
    }
}

/// A custom effect: a named, compiled term of one kind.
#[derive(Debug, Clone)]
pub struct CustomEffect {
    /// Name (snake_case, unique in a model).
    pub name: String,
    /// Where it acts.
    pub kind: CustomKind,
    /// The expression as written.
    pub expression: String,
    /// Free text.
    pub description: String,
    /// Its parameters, in the order the expression's program reads them (a table term: its
    /// values, named `c<i>` or `c<i>_<j>` after their grid point, see [`table`]).
    pub params: Vec<CustomParam>,
    form: Form,
}

/// How a custom effect computes its value.
#[derive(Debug, Clone)]
enum Form {
    /// A compiled expression.
    Expression(Program),
    /// A grid of values interpolated over one or two states (`sim::effects::table`).
    Table(Table),
}

impl PartialEq for CustomEffect {
    fn eq(&self, o: &Self) -> bool {
        self.name == o.name
            && self.kind == o.kind
            && self.expression == o.expression
            && self.description == o.description
            && self.params == o.params
            && self.table() == o.table()
    }
}

/// An error in a custom effect's definition.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CustomError {
    /// A key of the definition is missing or wrong.
    #[error("custom effect '{name}': {key}: {message}")]
    Key {
        /// The effect's name (or its position when it has none).
        name: String,
        /// The key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The expression does not compile.
    #[error("custom effect '{name}': expression: {cause}")]
    Expression {
        /// The effect's name.
        name: String,
        /// What and where.
        cause: ExprError,
    },
}

/// The checks every custom effect's name and kind pass: a snake_case name outside the
/// vocabulary, a known channel for a sensor term. Returns the dimension of the term's value
/// and, for a sensor term, of its truth `x`.
fn check_header(name: &str, kind: &CustomKind) -> Result<(Dimension, Option<Dimension>), CustomError> {
    let key_err = |key: &str, message: String| CustomError::Key {
        name: name.to_string(),
        key: key.to_string(),
        message,
    };
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
    {
        return Err(key_err("name", "must be snake_case (a–z, 0–9, _)".into()));
    }
    if name.parse::<super::EffectId>().is_ok() {
        return Err(key_err(
            "name",
            "is an effect of the vocabulary; list it in model.effects".into(),
        ));
    }
    match kind {
        CustomKind::Force => Ok((Dimension::FORCE, None)),
        CustomKind::Flow => Ok((Dimension::FLOW, None)),
        CustomKind::Sensor { channel, .. } => {
            let d = SENSOR_CHANNELS
                .iter()
                .find(|(c, _)| c == channel)
                .map(|(_, d)| *d)
                .ok_or_else(|| {
                    let known: Vec<&str> = SENSOR_CHANNELS.iter().map(|(c, _)| *c).collect();
                    key_err(
                        "channel",
                        format!("unknown channel '{channel}' (known: {})", known.join(", ")),
                    )
                })?;
            Ok((d, Some(d)))
        }
    }
}

impl CustomEffect {
    /// Builds and compiles a custom effect.
    /// Parameters are kept sorted by name (the order of a model file's table), so that two
    /// definitions of the same term compare equal.
    pub fn new(
        name: &str,
        kind: CustomKind,
        expression: &str,
        description: &str,
        mut params: Vec<CustomParam>,
    ) -> Result<CustomEffect, CustomError> {
        let mut kind = kind;
        if let CustomKind::Sensor { lag: Some(l), .. } = &mut kind {
            let lag_name = params.get(*l).map(|p| p.name.clone());
            params.sort_by(|a, b| a.name.cmp(&b.name));
            if let Some(n) = lag_name {
                *l = params.iter().position(|p| p.name == n).unwrap_or(*l);
            }
        } else {
            params.sort_by(|a, b| a.name.cmp(&b.name));
        }
        let key_err = |key: &str, message: String| CustomError::Key {
            name: name.to_string(),
            key: key.to_string(),
            message,
        };
        let (want, x_dim) = check_header(name, &kind)?;
        for (i, p) in params.iter().enumerate() {
            if STATE_VARS.iter().any(|v| v.name == p.name) || ["pi", "g"].contains(&p.name.as_str()) {
                return Err(key_err(
                    &format!("params.{}", p.name),
                    "shadows a state variable or constant; rename it".into(),
                ));
            }
            if params[..i].iter().any(|q| q.name == p.name) {
                return Err(key_err(&format!("params.{}", p.name), "is given twice".into()));
            }
            if p.min > p.max {
                return Err(key_err(&format!("params.{}", p.name), "min is above max".into()));
            }
            p.check(p.value)
                .map_err(|m| key_err(&format!("params.{}", p.name), m.to_string()))?;
        }
        if let CustomKind::Sensor { lag: Some(l), .. } = &kind {
            let p = params
                .get(*l)
                .ok_or_else(|| key_err("lag", "names no parameter".into()))?;
            if p.dim != Dimension::TIME || p.min < 0.0 {
                return Err(key_err(
                    "lag",
                    format!("'{}' must be a time ≥ 0 (unit s or ms)", p.name),
                ));
            }
        }
        // `x` exists in sensor terms only; it is the last state variable, so leaving it out
        // keeps every other variable's index.
        let vars: Vec<Symbol> = STATE_VARS
            .iter()
            .filter_map(|v| match (v.name, x_dim) {
                ("x", None) => None,
                ("x", Some(d)) => Some(Symbol {
                    name: "x".into(),
                    dim: d,
                }),
                _ => Some(Symbol {
                    name: v.name.to_string(),
                    dim: v.dim,
                }),
            })
            .collect();
        let syms: Vec<Symbol> = params
            .iter()
            .map(|p| Symbol {
                name: p.name.clone(),
                dim: p.dim,
            })
            .collect();
        let program = expr::compile_as(expression, &vars, &syms, want).map_err(|source| {
            if x_dim.is_none() && source.message.starts_with("unknown variable 'x'") {
                key_err(
                    "expression",
                    "'x' (the true channel value) exists only in sensor terms".into(),
                )
            } else {
                CustomError::Expression {
                    name: name.to_string(),
                    cause: source,
                }
            }
        })?;
        Ok(CustomEffect {
            name: name.to_string(),
            kind,
            expression: expression.to_string(),
            description: description.to_string(),
            params,
            form: Form::Expression(program),
        })
    }

    /// Builds a table term (`sim::effects::table`): its values become its parameters, named
    /// after their grid point, bounded by the table's bounds.
    pub fn new_table(
        name: &str,
        kind: CustomKind,
        description: &str,
        spec: TableSpec,
    ) -> Result<CustomEffect, CustomError> {
        let key_err = |key: &str, message: String| CustomError::Key {
            name: name.to_string(),
            key: key.to_string(),
            message,
        };
        let (want, x_dim) = check_header(name, &kind)?;
        if let CustomKind::Sensor { lag: Some(_), .. } = kind {
            return Err(key_err("lag", "a table term has no lag".into()));
        }
        if spec.dim != want {
            return Err(key_err(
                "table.unit",
                format!("'{}' is not a unit of this kind's values", spec.unit),
            ));
        }
        if spec.axes.is_empty() || spec.axes.len() > 2 {
            return Err(key_err("table.over", "a table has one or two states".into()));
        }
        for a in &spec.axes {
            if a.state == "x" && x_dim.is_none() {
                return Err(key_err(
                    "table.over",
                    "'x' (the true channel value) exists only in sensor terms".into(),
                ));
            }
        }
        let shape: Vec<usize> = spec.axes.iter().map(|a| a.grid.len()).collect();
        let n: usize = shape.iter().product();
        if spec.values.len() != n {
            return Err(key_err(
                "table.values",
                format!("has {} values for a grid of {n} points", spec.values.len()),
            ));
        }
        let mut names = Vec::with_capacity(n);
        for k in 0..n {
            let idx: Vec<usize> = if shape.len() == 1 {
                vec![k]
            } else {
                vec![k / shape[1], k % shape[1]]
            };
            names.push(table::value_name(&idx));
        }
        let mut params: Vec<CustomParam> = names
            .iter()
            .zip(&spec.values)
            .map(|(nm, &v)| CustomParam {
                name: nm.clone(),
                value: v,
                min: spec.min,
                max: spec.max,
                unit: spec.unit.clone(),
                factor: spec.factor,
                dim: spec.dim,
            })
            .collect();
        params.sort_by(|a, b| a.name.cmp(&b.name));
        for p in &params {
            p.check(p.value)
                .map_err(|m| key_err(&format!("table.values ({})", p.name), m.to_string()))?;
        }
        let slots = names
            .iter()
            .map(|nm| params.iter().position(|p| &p.name == nm).unwrap_or(0))
            .collect();
        let t = Table {
            axes: spec.axes,
            interpolation: spec.interpolation,
            slots,
        };
        Ok(CustomEffect {
            name: name.to_string(),
            kind,
            expression: t.signature(),
            description: description.to_string(),
            params,
            form: Form::Table(t),
        })
    }

    /// The grid of a table term (None for an expression term).
    pub fn table(&self) -> Option<&Table> {
        match &self.form {
            Form::Table(t) => Some(t),
            Form::Expression(_) => None,
        }
    }

    /// Reads one `[[custom]]` table of a model file.
    pub fn from_toml(t: &toml::Table, position: usize) -> Result<CustomEffect, CustomError> {
        let name = match t.get("name") {
            Some(toml::Value::String(s)) => s.clone(),
            _ => {
                return Err(CustomError::Key {
                    name: format!("#{}", position + 1),
                    key: "name".into(),
                    message: "missing (a snake_case name is required)".into(),
                });
            }
        };
        let key_err = |key: &str, message: String| CustomError::Key {
            name: name.clone(),
            key: key.to_string(),
            message,
        };
        let get_str = |k: &str| string_key(t, &name, k);
        for k in t.keys() {
            if ![
                "name",
                "kind",
                "expression",
                "description",
                "params",
                "channel",
                "lag",
                "table",
            ]
            .contains(&k.as_str())
            {
                return Err(key_err(
                    k,
                    "unknown key (expected name, kind, expression, description, params, channel, lag, table)".into(),
                ));
            }
        }
        if let Some(tv) = t.get("table") {
            return Self::table_from_toml(t, tv, &name);
        }
        let expression = get_str("expression")?.ok_or_else(|| key_err("expression", "missing (or a table)".into()))?;
        let description = get_str("description")?.unwrap_or_default();
        let mut params = Vec::new();
        match t.get("params") {
            None => {}
            Some(toml::Value::Table(p)) => {
                for (k, v) in p {
                    params.push(param_from_toml(k, v).map_err(|m| key_err(&format!("params.{k}"), m.to_string()))?);
                }
            }
            Some(_) => return Err(key_err("params", "must be a table".into())),
        }
        let kind = match get_str("kind")?.as_deref() {
            Some("force") => CustomKind::Force,
            Some("flow") => CustomKind::Flow,
            Some("sensor") => {
                let channel =
                    get_str("channel")?.ok_or_else(|| key_err("channel", "a sensor term names its channel".into()))?;
                let lag = match get_str("lag")? {
                    None => None,
                    Some(l) => {
                        let i = params
                            .iter()
                            .position(|p| p.name == l)
                            .ok_or_else(|| key_err("lag", format!("names '{l}', which is not in params")))?;
                        // A time constant is never negative: its lower bound is at least 0.
                        params[i].min = params[i].min.max(0.0);
                        Some(i)
                    }
                };
                CustomKind::Sensor { channel, lag }
            }
            Some(other) => {
                return Err(key_err(
                    "kind",
                    format!("'{other}' is not a kind (force, flow, sensor)"),
                ));
            }
            None => return Err(key_err("kind", "missing (force, flow or sensor)".into())),
        };
        if !matches!(kind, CustomKind::Sensor { .. }) {
            for k in ["channel", "lag"] {
                if t.contains_key(k) {
                    return Err(key_err(k, "only sensor terms have it".into()));
                }
            }
        }
        CustomEffect::new(&name, kind, &expression, &description, params)
    }

    /// A `[[custom]]` with a `[custom.table]` instead of an expression.
    fn table_from_toml(t: &toml::Table, tv: &toml::Value, name: &str) -> Result<CustomEffect, CustomError> {
        let key_err = |key: &str, message: String| CustomError::Key {
            name: name.to_string(),
            key: key.to_string(),
            message,
        };
        let get_str = |k: &str| string_key(t, name, k);
        for k in ["expression", "params", "lag"] {
            if t.contains_key(k) {
                return Err(key_err(
                    k,
                    "a table term has none (its values are its parameters)".into(),
                ));
            }
        }
        let tt = tv
            .as_table()
            .ok_or_else(|| key_err("table", "must be a table ([custom.table])".into()))?;
        let kind = match get_str("kind")?.as_deref() {
            Some("force") => CustomKind::Force,
            Some("flow") => CustomKind::Flow,
            Some("sensor") => CustomKind::Sensor {
                channel: get_str("channel")?
                    .ok_or_else(|| key_err("channel", "a sensor term names its channel".into()))?,
                lag: None,
            },
            Some(other) => {
                return Err(key_err(
                    "kind",
                    format!("'{other}' is not a kind (force, flow, sensor)"),
                ));
            }
            None => return Err(key_err("kind", "missing (force, flow or sensor)".into())),
        };
        if kind == CustomKind::Force || kind == CustomKind::Flow {
            if t.contains_key("channel") {
                return Err(key_err("channel", "only sensor terms have it".into()));
            }
        }
        let (want, x_dim) = check_header(name, &kind)?;
        let spec = table::from_toml(tt, want, x_dim).map_err(|(k, m)| key_err(&k, m))?;
        let description = get_str("description")?.unwrap_or_default();
        CustomEffect::new_table(name, kind, &description, spec)
    }

    /// Writes the effect as a `[[custom]]` table of a model file (values in their own units).
    pub fn to_toml(&self) -> String {
        let q = |s: &str| toml::Value::String(s.to_string()).to_string();
        let mut s = String::from("\n[[custom]]\n");
        s.push_str(&format!("name = {}\n", q(&self.name)));
        s.push_str(&format!("kind = {}\n", q(self.kind.as_str())));
        if let CustomKind::Sensor { channel, lag } = &self.kind {
            s.push_str(&format!("channel = {}\n", q(channel)));
            if let Some(l) = lag {
                s.push_str(&format!("lag = {}\n", q(&self.params[*l].name)));
            }
        }
        if let Form::Table(t) = &self.form {
            if !self.description.is_empty() {
                s.push_str(&format!("description = {}\n", q(&self.description)));
            }
            let values: Vec<f64> = self.params.iter().map(|p| p.value).collect();
            let (unit, factor, min, max) = self
                .params
                .first()
                .map_or(("1", 1.0, f64::NEG_INFINITY, f64::INFINITY), |p| {
                    (p.unit.as_str(), p.factor, p.min, p.max)
                });
            s.push_str(&table::to_toml(t, &values, unit, factor, min, max));
            return s;
        }
        s.push_str(&format!("expression = {}\n", q(&self.expression)));
        if !self.description.is_empty() {
            s.push_str(&format!("description = {}\n", q(&self.description)));
        }
        if !self.params.is_empty() {
            s.push_str("[custom.params]\n");
            for p in &self.params {
                let mut fields = vec![
                    format!("value = {:e}", p.value / p.factor),
                    format!("unit = {}", q(&p.unit)),
                ];
                if p.min.is_finite() {
                    fields.push(format!("min = {:e}", p.min / p.factor));
                }
                if p.max.is_finite() {
                    fields.push(format!("max = {:e}", p.max / p.factor));
                }
                s.push_str(&format!("{} = {{ {} }}\n", p.name, fields.join(", ")));
            }
        }
        s
    }

    /// The term's value for the state `vars` ([`var`] order) and the current parameter values.
    #[inline]
    pub fn eval(&self, vars: &[f64; var::N]) -> f64 {
        let program = match &self.form {
            Form::Expression(p) => p,
            Form::Table(t) => return self.eval_table(t, vars),
        };
        // Parameters are few; a small stack copy keeps `params` free to be edited by a fit.
        let mut p = [0.0f64; 16];
        for (slot, q) in p.iter_mut().zip(&self.params) {
            *slot = q.value;
        }
        if self.params.len() <= 16 {
            program.eval(vars, &p[..self.params.len()])
        } else {
            let v: Vec<f64> = self.params.iter().map(|q| q.value).collect();
            program.eval(vars, &v)
        }
    }

    /// A table term's value; a sensor table adds to the truth (y = x + T, see `table`).
    fn eval_table(&self, t: &Table, vars: &[f64; var::N]) -> f64 {
        let mut p = [0.0f64; 128];
        let v = if self.params.len() <= p.len() {
            for (slot, q) in p.iter_mut().zip(&self.params) {
                *slot = q.value;
            }
            t.eval(vars, &p[..self.params.len()])
        } else {
            let v: Vec<f64> = self.params.iter().map(|q| q.value).collect();
            t.eval(vars, &v)
        };
        match self.kind {
            CustomKind::Sensor { .. } => vars[var::X] + v,
            _ => v,
        }
    }

    /// Index of a parameter by name.
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }
}

/// A custom effect's parameter that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// `value`, `min` or `max` is not a number.
    #[error("{what} must be a number")]
    NotNumber {
        /// Which.
        what: &'static str,
    },
    /// A string value that does not start with a number.
    #[error("'{text}' is not a number with a unit (e.g. \"80 N\")")]
    NotANumber {
        /// The value as written.
        text: String,
    },
    /// A key of the table form other than value, unit, min, max.
    #[error("unknown key '{key}' (expected value, unit, min, max)")]
    UnknownKey {
        /// The key.
        key: String,
    },
    /// The table form without `value`.
    #[error("missing value")]
    MissingValue,
    /// `unit` is not a string.
    #[error("unit must be a string")]
    UnitNotString,
    /// Neither a number, a string nor a table.
    #[error("expected a number, \"value unit\" or {{ value, unit, min, max }}")]
    WrongType,
    /// The unit does not parse (printed, not returned as the source).
    #[error("{0}")]
    Unit(expr::UnitError),
}

/// One parameter: `"80 N"`, a bare number (dimensionless), or `{ value, unit, min, max }`.
fn param_from_toml(name: &str, v: &toml::Value) -> Result<CustomParam, ParamError> {
    let number = |v: &toml::Value, what: &'static str| -> Result<f64, ParamError> {
        match v {
            toml::Value::Float(f) => Ok(*f),
            toml::Value::Integer(i) => Ok(*i as f64),
            _ => Err(ParamError::NotNumber { what }),
        }
    };
    let (value, unit, min, max) = match v {
        toml::Value::Float(_) | toml::Value::Integer(_) => (number(v, "value")?, "1".to_string(), None, None),
        toml::Value::String(s) => {
            let s = s.trim();
            let split = s
                .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
                .unwrap_or(s.len());
            let (num, unit) = s.split_at(split);
            let x: f64 = num
                .trim()
                .parse()
                .map_err(|_| ParamError::NotANumber { text: s.to_string() })?;
            (x, unit.trim().to_string(), None, None)
        }
        toml::Value::Table(t) => {
            for k in t.keys() {
                if !["value", "unit", "min", "max"].contains(&k.as_str()) {
                    return Err(ParamError::UnknownKey { key: k.clone() });
                }
            }
            let value = number(t.get("value").ok_or(ParamError::MissingValue)?, "value")?;
            let unit = match t.get("unit") {
                None => "1".to_string(),
                Some(toml::Value::String(u)) => u.clone(),
                Some(_) => return Err(ParamError::UnitNotString),
            };
            let min = t.get("min").map(|m| number(m, "min")).transpose()?;
            let max = t.get("max").map(|m| number(m, "max")).transpose()?;
            (value, unit, min, max)
        }
        _ => return Err(ParamError::WrongType),
    };
    let (factor, dim) = expr::parse_unit(if unit.is_empty() { "1" } else { &unit }).map_err(ParamError::Unit)?;
    Ok(CustomParam {
        name: name.to_string(),
        value: value * factor,
        min: min.map_or(f64::NEG_INFINITY, |m| m * factor),
        max: max.map_or(f64::INFINITY, |m| m * factor),
        unit: if unit.is_empty() { "1".into() } else { unit },
        factor,
        dim,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(s: &str) -> toml::Table {
        let t: toml::Table = s.parse().unwrap();
        t["custom"].as_array().unwrap()[0].as_table().unwrap().clone()
    }

    #[test]
    fn a_force_term_reads_converts_and_round_trips() {
        let t = table(
            r#"
            [[custom]]
            name = "scored_rod"
            kind = "force"
            expression = "-k * sign(v) * exp(-((s - s0) / w)^2)"
            [custom.params]
            k = { value = 80, unit = "N", min = 0, max = 1000 }
            s0 = "0.5 m"
            w = { value = 50, unit = "mm", min = 5, max = 500 }
            "#,
        );
        let e = CustomEffect::from_toml(&t, 0).unwrap();
        assert_eq!(e.params[2].value, 0.05, "mm converted to SI");
        let mut x = [0.0; var::N];
        x[var::S] = 0.5;
        x[var::V] = 0.1;
        // At the centre of the scored stretch, moving up: 80 N downwards (opposing v, up +).
        assert!((e.eval(&x) + 80.0).abs() < 1e-12);
        let back = CustomEffect::from_toml(&table(&e.to_toml()), 0).unwrap();
        assert_eq!(back, e);
    }

    #[test]
    fn a_leak_and_a_sensor_gain() {
        let leak = CustomEffect::new(
            "leak",
            CustomKind::Flow,
            "-c * p2",
            "",
            vec![param_from_toml("c", &toml::Value::String("1e-12 m^3/(s*Pa)".into())).unwrap()],
        )
        .unwrap();
        let mut x = [0.0; var::N];
        x[var::P2] = 7e5;
        assert!((leak.eval(&x) + 7e-7).abs() < 1e-20);
        let t = table(
            r#"
            [[custom]]
            name = "hook_cell"
            kind = "sensor"
            channel = "wt002_hook_N"
            expression = "x * (1 + gain) + offset + drift * t"
            lag = "tau"
            [custom.params]
            gain = { value = 0.03, min = -0.2, max = 0.2 }
            offset = "12 N"
            drift = "0.1 N/s"
            tau = "20 ms"
            "#,
        );
        let e = CustomEffect::from_toml(&t, 0).unwrap();
        assert_eq!(
            e.kind,
            CustomKind::Sensor {
                channel: "wt002_hook_N".into(),
                lag: Some(3)
            }
        );
        let mut x = [0.0; var::N];
        x[var::X] = 2000.0;
        x[var::T] = 10.0;
        assert!((e.eval(&x) - (2060.0 + 12.0 + 1.0)).abs() < 1e-9);
    }

    #[test]
    fn bad_definitions_name_the_term_and_the_key() {
        let cases = [
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"k * vel\"\nparams = { k = \"1 N\" }",
                "unknown variable 'vel'",
            ),
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"k * v\"\nparams = { k = \"1 N\" }",
                "a N is needed",
            ),
            (
                "name = \"a\"\nkind = \"flow\"\nexpression = \"k\"\nparams = { k = \"1 N\" }",
                "a m^3/s is needed",
            ),
            ("name = \"a\"\nkind = \"torque\"\nexpression = \"0\"", "not a kind"),
            ("name = \"a\"\nkind = \"force\"", "expression: missing"),
            (
                "name = \"Bad Name\"\nkind = \"force\"\nexpression = \"0\"",
                "snake_case",
            ),
            ("name = \"lugre\"\nkind = \"force\"\nexpression = \"0\"", "vocabulary"),
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"k\"\nparams = { k = \"1 furlong\" }",
                "unknown unit",
            ),
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"k\"\nparams = { k = { value = 5, unit = \"N\", max = 1 } }",
                "outside",
            ),
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"s\"\nparams = { s = \"1 N\" }",
                "shadows",
            ),
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"x\"",
                "only in sensor terms",
            ),
            (
                "name = \"a\"\nkind = \"sensor\"\nchannel = \"wt009\"\nexpression = \"x\"",
                "unknown channel",
            ),
            (
                "name = \"a\"\nkind = \"sensor\"\nchannel = \"wt002_hook_N\"\nexpression = \"x\"\nlag = \"tau\"",
                "not in params",
            ),
            (
                "name = \"a\"\nkind = \"force\"\nexpression = \"0\"\ncolour = \"red\"",
                "unknown key",
            ),
        ];
        for (body, want) in cases {
            let t: toml::Table = body.parse().unwrap();
            let e = CustomEffect::from_toml(&t, 0).unwrap_err().to_string();
            assert!(e.contains(want), "{body}\n→ {e}");
            assert!(e.contains("custom effect '"), "names the term: {e}");
        }
    }
}

/// The model's sensor terms: what each mapped channel reads given its truth (docs/rig.md §6), with
/// the state of their lags. Used where a reading is made from the truth: the simulated rig's
/// sensors and the replay's prediction of what a channel shows.
#[derive(Debug, Clone, Default)]
pub struct SensorTerms {
    terms: Vec<SensorTerm>,
}

#[derive(Debug, Clone)]
struct SensorTerm {
    /// Index of the channel in the rig log ([`crate::data::channels::ix`]).
    channel: usize,
    effect: CustomEffect,
    /// Lag state: the last reading and its time (None before the first).
    last: Option<(f64, f64)>,
}

/// SI factor of a channel's log unit (bar → Pa; the others are SI).
fn si_factor(channel: usize) -> f64 {
    use crate::data::channels::ix;
    if channel == ix::P_AIR || channel == ix::P_FLUID {
        1e5
    } else {
        1.0
    }
}

/// A sensor term that gave a non-finite reading: the term, its expression, the reading, the
/// time and the true value it read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("custom effect '{name}' ({expression}) read {reading} at t = {t:.4} s from a true value of {truth}")]
pub struct SensorFault {
    /// The custom effect's name.
    pub name: String,
    /// Its expression.
    pub expression: String,
    /// The reading it gave.
    pub reading: f64,
    /// Time, s.
    pub t: f64,
    /// The true value, SI.
    pub truth: f64,
}

impl SensorTerms {
    /// The sensor terms among a model's custom effects (`Model::custom`), in file order.
    pub fn of(custom: &[CustomEffect]) -> SensorTerms {
        let terms = custom
            .iter()
            .filter_map(|e| match &e.kind {
                CustomKind::Sensor { channel, .. } => crate::data::channels::index_of(channel).map(|c| SensorTerm {
                    channel: c,
                    effect: e.clone(),
                    last: None,
                }),
                _ => None,
            })
            .collect();
        SensorTerms { terms }
    }

    /// Takes the parameter values of the sensor terms of `custom` (the effects these terms
    /// were made from, values changed), keeping each term's lag state. `Err` when `custom`
    /// lacks one of the terms.
    pub fn retune(&mut self, custom: &[CustomEffect]) -> Result<(), RetuneError> {
        for t in &mut self.terms {
            let e = custom
                .iter()
                .find(|e| e.name == t.effect.name && e.kind == t.effect.kind)
                .ok_or_else(|| RetuneError::NoSensorTerm {
                    name: t.effect.name.clone(),
                })?;
            t.effect = e.clone();
        }
        Ok(())
    }

    /// Whether there are none (the readings are the truth).
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Maps the truth of each mapped channel in `values` (log units, indexed by log channel) to
    /// its reading at time `vars[var::T]`, in file order (a second term on a channel maps the
    /// first's reading). `vars` holds the state; its `x` is set per term. A lag is the exact
    /// first-order response over the time since the last call, y' = x + (y − x)·e^(−Δt/τ).
    /// Returns the first term that gave a non-finite reading.
    pub fn apply(&mut self, vars: &mut [f64; var::N], values: &mut [f64]) -> Result<(), SensorFault> {
        let t = vars[var::T];
        for term in &mut self.terms {
            let Some(slot) = values.get_mut(term.channel) else {
                continue;
            };
            let f = si_factor(term.channel);
            vars[var::X] = *slot * f;
            let mut y = term.effect.eval(vars);
            if let CustomKind::Sensor { lag: Some(l), .. } = term.effect.kind {
                let tau = term.effect.params[l].value;
                if let Some((y_last, t_last)) = term.last {
                    let dt = (t - t_last).max(0.0);
                    if tau > 0.0 {
                        y += (y_last - y) * (-dt / tau).exp();
                    }
                }
            }
            if !y.is_finite() {
                return Err(SensorFault {
                    name: term.effect.name.clone(),
                    expression: term.effect.expression.clone(),
                    reading: y,
                    t,
                    truth: vars[var::X],
                });
            }
            term.last = Some((y, t));
            *slot = y / f;
        }
        Ok(())
    }
}
