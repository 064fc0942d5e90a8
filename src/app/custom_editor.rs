//! The editor of custom effects in *Model vs measurement* (docs/rig.md §6, docs/custom-effects.md):
//! the terms as the user types them, which are ticked, the model they make, what changed between
//! two models (the RMS history's labels). No egui here: the panel in `panels.rs` only draws these
//! drafts, and the tests drive them without a window.
//!
//! Every check is the library's: a draft is turned into a [`CustomEffect`] with
//! [`CustomEffect::new`] (parse, dimensional analysis, kind, channel, bounds) and units are read
//! with [`expr::parse_unit`]; this module only reads the numbers out of the text boxes.

use crate::identify::fit::Estimate;
use crate::sim::effects::custom::{CustomEffect, CustomError, CustomKind, CustomParam};
use crate::sim::expr;
use crate::sim::model::Model;

/// Where a term acts (the kind of [`CustomKind`] without its channel).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TermKind {
    /// A force on the crown block, N, up +.
    Force,
    /// A flow into the cylinders' fluid node, m³/s, into +.
    Flow,
    /// What a log channel reads given its true value `x`.
    Sensor,
}

impl TermKind {
    /// Every kind, in the order the editor offers them.
    pub const ALL: [TermKind; 3] = [TermKind::Force, TermKind::Flow, TermKind::Sensor];

    /// The kind's word in model files.
    pub fn as_str(self) -> &'static str {
        match self {
            TermKind::Force => "force",
            TermKind::Flow => "flow",
            TermKind::Sensor => "sensor",
        }
    }

    /// What the term's value is, with its sign convention (docs/rig.md §3).
    pub fn meaning(self) -> &'static str {
        match self {
            TermKind::Force => "force on the crown block, N, up + (a drag: -a * smooth_sign(v, eps))",
            TermKind::Flow => "flow into the cylinders' fluid node, m^3/s, into + (a leak: -c * p2)",
            TermKind::Sensor => "what the channel reads given its true value x (SI: N, Pa, m)",
        }
    }
}

/// A number shown in the parameter's unit: at most 7 significant digits, no trailing zeros;
/// empty for an infinite bound.
pub fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        return String::new();
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (1e-3..1e6).contains(&a) {
        let decimals = (6 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.6e}");
        match s.split_once('e') {
            Some((m, e)) if m.contains('.') => format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.')),
            _ => s,
        }
    }
}

/// One parameter as typed: name, value, unit, bounds (values in the unit; an empty bound is
/// none), and the standard error of the last fit.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamDraft {
    /// Name, as used in the expression.
    pub name: String,
    /// Value, in `unit`.
    pub value: String,
    /// Unit (`N`, `mm`, `m^3/(s*Pa)`, `1`).
    pub unit: String,
    /// Lower bound, in `unit` (empty: none).
    pub min: String,
    /// Upper bound, in `unit` (empty: none).
    pub max: String,
    /// Standard error of the last fit, in `unit` (None: not fitted since the last edit).
    pub std_err: Option<f64>,
    /// The parameter these fields were filled from: a field still showing its text gives the
    /// library's exact value back (no rounding through the text box).
    origin: Option<CustomParam>,
}

impl Default for ParamDraft {
    fn default() -> Self {
        ParamDraft {
            name: String::new(),
            value: "0".into(),
            unit: "1".into(),
            min: String::new(),
            max: String::new(),
            std_err: None,
            origin: None,
        }
    }
}

impl ParamDraft {
    /// The fields of a library parameter, in its own unit.
    pub fn from_param(p: &CustomParam) -> ParamDraft {
        ParamDraft {
            name: p.name.clone(),
            value: fmt_num(p.value / p.factor),
            unit: p.unit.clone(),
            min: fmt_num(p.min / p.factor),
            max: fmt_num(p.max / p.factor),
            std_err: None,
            origin: Some(p.clone()),
        }
    }

    /// The parameter the fields give (SI values), or what is wrong with them.
    pub fn build(&self) -> Result<CustomParam, String> {
        let name = self.name.trim();
        if name.is_empty() {
            return Err("a parameter has no name".into());
        }
        let unit = if self.unit.trim().is_empty() {
            "1"
        } else {
            self.unit.trim()
        };
        let (factor, dim) = expr::parse_unit(unit).map_err(|e| format!("unit: {e}"))?;
        // The origin's exact SI value when the field still shows it in the same unit.
        let same_unit = self.origin.as_ref().filter(|o| o.unit == unit);
        let number = |text: &str, field: &str, exact: Option<f64>, empty: Option<f64>| -> Result<f64, String> {
            let t = text.trim();
            if let (Some(o), Some(x)) = (same_unit, exact)
                && t == fmt_num(x / o.factor)
            {
                return Ok(x);
            }
            if t.is_empty() {
                return empty.ok_or_else(|| format!("{field}: missing"));
            }
            let x: f64 = t.parse().map_err(|_| format!("{field}: '{t}' is not a number"))?;
            if !x.is_finite() {
                return Err(format!("{field}: '{t}' is not a finite number"));
            }
            Ok(x * factor)
        };
        let o = same_unit;
        Ok(CustomParam {
            name: name.to_string(),
            value: number(&self.value, "value", o.map(|o| o.value), None)?,
            min: number(&self.min, "min", o.map(|o| o.min), Some(f64::NEG_INFINITY))?,
            max: number(&self.max, "max", o.map(|o| o.max), Some(f64::INFINITY))?,
            unit: unit.to_string(),
            factor,
            dim,
        })
    }

    /// Shows a fitted value (SI) and its standard error (SI) in the parameter's unit.
    fn set_fitted(&mut self, p: &CustomParam, std_err: Option<f64>) {
        let mut d = ParamDraft::from_param(p);
        d.std_err = std_err.map(|s| s / p.factor);
        *self = d;
    }
}

/// What is wrong with a draft: the library's error, or a field the editor could not read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DraftError {
    /// A field of the draft (a parameter's number or unit, the lag, a second term of a name).
    #[error("custom effect '{term}': {key}: {message}")]
    Field {
        /// The term's name.
        term: String,
        /// The field (`params.a`, `lag`, `name`).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The library refused the term (expression, unit, kind, channel, bounds).
    #[error(transparent)]
    Term(#[from] CustomError),
}

impl DraftError {
    /// The 1-based column of the expression where it fails, when the expression is at fault.
    pub fn column(&self) -> Option<usize> {
        match self {
            DraftError::Term(CustomError::Expression { cause: source, .. }) => Some(source.column),
            _ => None,
        }
    }

    /// What fails at [`DraftError::column`] (the expression error's message), else the whole
    /// message.
    pub fn what(&self) -> String {
        match self {
            DraftError::Term(CustomError::Expression { cause: source, .. }) => source.message.clone(),
            e => e.to_string(),
        }
    }
}

/// Characters of the expression [`caret_line`] shows around the failing column.
pub const CARET_WINDOW: usize = 28;

/// The expression's line around a 1-based byte `column` (at most [`CARET_WINDOW`] characters,
/// `…` where cut) with a caret under the column: two monospace lines, for an error.
pub fn caret_line(expression: &str, column: usize) -> String {
    let mut byte = column.saturating_sub(1).min(expression.len());
    while !expression.is_char_boundary(byte) {
        byte -= 1;
    }
    // The line of the expression holding the column (a pasted expression may span lines).
    let start = expression[..byte].rfind('\n').map_or(0, |i| i + 1);
    let end = expression[byte..].find('\n').map_or(expression.len(), |i| byte + i);
    let line: Vec<char> = expression[start..end].chars().collect();
    let at = expression[start..byte].chars().count();
    // A window that keeps the column at most two thirds in.
    let from = at
        .saturating_sub(2 * CARET_WINDOW / 3)
        .min(line.len().saturating_sub(CARET_WINDOW));
    let to = (from + CARET_WINDOW).min(line.len());
    let (pre, post) = (if from > 0 { "…" } else { "" }, if to < line.len() { "…" } else { "" });
    let shown: String = line[from..to].iter().collect();
    format!("{pre}{shown}{post}\n{}^", " ".repeat(at - from + pre.chars().count()))
}

/// One custom effect as typed, and whether it is in the model under test.
#[derive(Debug, Clone, PartialEq)]
pub struct TermDraft {
    /// Ticked: in the model replayed, fitted and saved.
    pub included: bool,
    /// Name (snake_case, unique).
    pub name: String,
    /// Kind.
    pub kind: TermKind,
    /// A sensor term's channel (`wt002_hook_N`).
    pub channel: String,
    /// A sensor term's lag: the name of its time-constant parameter (empty: no lag).
    pub lag: String,
    /// The expression.
    pub expression: String,
    /// Free text.
    pub description: String,
    /// Parameters, in the order the user keeps them (a table term: its grid values).
    pub params: Vec<ParamDraft>,
    /// A table term's grid and interpolation as the library read them (None: an expression
    /// term). Its values are `params` (editable, fittable); its grid, states and kind are not
    /// edited here.
    pub table: Option<CustomEffect>,
}

impl TermDraft {
    /// A blank force term `0` named `name`, not ticked.
    pub fn new(name: &str) -> TermDraft {
        TermDraft {
            included: false,
            name: name.to_string(),
            kind: TermKind::Force,
            channel: "wt002_hook_N".into(),
            lag: String::new(),
            expression: "0".into(),
            description: String::new(),
            params: Vec::new(),
            table: None,
        }
    }

    /// The fields of a library term.
    pub fn from_effect(e: &CustomEffect, included: bool) -> TermDraft {
        let (kind, channel, lag) = match &e.kind {
            CustomKind::Force => (TermKind::Force, "wt002_hook_N".to_string(), String::new()),
            CustomKind::Flow => (TermKind::Flow, "wt002_hook_N".to_string(), String::new()),
            CustomKind::Sensor { channel, lag } => (
                TermKind::Sensor,
                channel.clone(),
                lag.and_then(|l| e.params.get(l))
                    .map(|p| p.name.clone())
                    .unwrap_or_default(),
            ),
        };
        TermDraft {
            included,
            name: e.name.clone(),
            kind,
            channel,
            lag,
            expression: e.expression.clone(),
            description: e.description.clone(),
            params: e.params.iter().map(ParamDraft::from_param).collect(),
            table: e.table().is_some().then(|| e.clone()),
        }
    }

    /// Whether this is a table term (a grid of values, no expression).
    pub fn is_table(&self) -> bool {
        self.table.is_some()
    }

    /// The library's term for these fields (compiled and checked), or the first error.
    pub fn build(&self) -> Result<CustomEffect, DraftError> {
        let name = self.name.trim();
        let field = |key: String, message: String| DraftError::Field {
            term: name.to_string(),
            key,
            message,
        };
        let mut params = Vec::with_capacity(self.params.len());
        for (i, p) in self.params.iter().enumerate() {
            let key = if p.name.trim().is_empty() {
                format!("params #{}", i + 1)
            } else {
                format!("params.{}", p.name.trim())
            };
            params.push(p.build().map_err(|m| field(key, m))?);
        }
        if let Some(orig) = &self.table {
            return table_with(orig, name, self.description.trim(), params).map_err(|(key, m)| field(key, m));
        }
        let kind = match self.kind {
            TermKind::Force => CustomKind::Force,
            TermKind::Flow => CustomKind::Flow,
            TermKind::Sensor => {
                let lag = match self.lag.trim() {
                    "" => None,
                    l => {
                        let i = params
                            .iter()
                            .position(|p| p.name == l)
                            .ok_or_else(|| field("lag".into(), format!("names '{l}', which is not a parameter")))?;
                        // A time constant is never negative (as the model file's reader has it).
                        params[i].min = params[i].min.max(0.0);
                        Some(i)
                    }
                };
                CustomKind::Sensor {
                    channel: self.channel.trim().to_string(),
                    lag,
                }
            }
        };
        Ok(CustomEffect::new(
            name,
            kind,
            &self.expression,
            self.description.trim(),
            params,
        )?)
    }
}

/// The table term `orig` renamed `name`, with `description` and the grid values `params`
/// (each named as one of its grid points, in its bounds): a table's grid and states are its
/// own, so values cannot be added or removed here. The failing key and why otherwise.
fn table_with(
    orig: &CustomEffect,
    name: &str,
    description: &str,
    params: Vec<CustomParam>,
) -> Result<CustomEffect, (String, String)> {
    if name.is_empty() {
        return Err(("name".into(), "a term needs a name".into()));
    }
    let mut e = orig.clone();
    e.name = name.to_string();
    e.description = description.to_string();
    if params.len() != orig.params.len() {
        return Err((
            "table.values".into(),
            format!(
                "a table term has one value per grid point ({}); values cannot be added or removed here",
                orig.params.len()
            ),
        ));
    }
    for p in params {
        let key = format!("params.{}", p.name);
        let Some(slot) = e.params.iter_mut().find(|q| q.name == p.name) else {
            return Err((key, "is not a grid point of the table".into()));
        };
        if p.dim != slot.dim {
            return Err((
                key,
                format!("unit '{}' is not a unit of the table's values ({})", p.unit, slot.unit),
            ));
        }
        if p.min > p.max {
            return Err((key, "min is above max".into()));
        }
        p.check(p.value).map_err(|m| (key, m.to_string()))?;
        *slot = p;
    }
    Ok(e)
}

/// The model's custom effects as the editor holds them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CustomEditor {
    /// The terms, ticked or not, in the order shown.
    pub terms: Vec<TermDraft>,
}

impl CustomEditor {
    /// The editor of a model's `[[custom]]` terms, each ticked.
    pub fn of_model(m: &Model) -> CustomEditor {
        CustomEditor {
            terms: m.custom.iter().map(|e| TermDraft::from_effect(e, true)).collect(),
        }
    }

    /// Adds a blank, unticked force term with a free name (`term_1`, `term_2`, …); its index.
    pub fn add_term(&mut self) -> usize {
        let name = (1..)
            .map(|k| format!("term_{k}"))
            .find(|n| !self.terms.iter().any(|t| t.name == *n))
            .unwrap_or_default();
        self.terms.push(TermDraft::new(&name));
        self.terms.len() - 1
    }

    /// Adds the terms of pasted model-file text: `[[custom]]` tables (a whole model file, e.g.
    /// `diagnose`'s `model_toml`, works too) or one table's keys, read by the library's reader.
    /// They come in unticked. Returns their names.
    pub fn import_toml(&mut self, text: &str) -> Result<Vec<String>, String> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| e.to_string().trim().to_string())?;
        let effects: Vec<CustomEffect> = match table.get("custom") {
            Some(toml::Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let t = v.as_table().ok_or("custom: must be [[custom]] tables")?;
                    CustomEffect::from_toml(t, i).map_err(|e| e.to_string())
                })
                .collect::<Result<_, String>>()?,
            Some(_) => return Err("custom: must be [[custom]] tables".into()),
            None if table.contains_key("expression") => {
                vec![CustomEffect::from_toml(&table, 0).map_err(|e| e.to_string())?]
            }
            None => return Err("no [[custom]] table (nor a term's name, kind and expression) in the text".into()),
        };
        for (i, e) in effects.iter().enumerate() {
            if self.terms.iter().any(|t| t.name.trim() == e.name) || effects[..i].iter().any(|o| o.name == e.name) {
                return Err(format!(
                    "a term named '{}' is already in the editor; rename one",
                    e.name
                ));
            }
        }
        let names = effects.iter().map(|e| e.name.clone()).collect();
        self.terms
            .extend(effects.iter().map(|e| TermDraft::from_effect(e, false)));
        Ok(names)
    }

    /// Adds, unticked, the terms whose names the editor does not have yet (e.g. a diagnosis's
    /// proposal); their names.
    pub fn add_new_terms(&mut self, effects: &[CustomEffect]) -> Vec<String> {
        let mut names = Vec::new();
        for e in effects {
            if !self.terms.iter().any(|t| t.name.trim() == e.name) {
                self.terms.push(TermDraft::from_effect(e, false));
                names.push(e.name.clone());
            }
        }
        names
    }

    /// The ticked terms built by the library, in order, or the first error (a second ticked
    /// term of one name is an error too).
    pub fn included(&self) -> Result<Vec<CustomEffect>, DraftError> {
        let mut out: Vec<CustomEffect> = Vec::new();
        for t in self.terms.iter().filter(|t| t.included) {
            let e = t.build()?;
            if out.iter().any(|o| o.name == e.name) {
                return Err(DraftError::Field {
                    term: e.name,
                    key: "name".into(),
                    message: "a second ticked term has this name".into(),
                });
            }
            out.push(e);
        }
        Ok(out)
    }

    /// `base` (core and vocabulary effects) with the ticked terms as its custom effects.
    pub fn apply(&self, base: &Model) -> Result<Model, DraftError> {
        let mut m = base.clone();
        m.custom = self.included()?;
        Ok(m)
    }

    /// Writes a fit's values back into the ticked terms (matched by name) and its standard
    /// errors (estimates named `term.param`); parameters the fit did not free lose theirs.
    pub fn write_back(&mut self, fitted: &Model, estimates: &[Estimate]) {
        for t in self.terms.iter_mut().filter(|t| t.included) {
            let Some(e) = fitted.custom.iter().find(|e| e.name == t.name.trim()) else {
                continue;
            };
            for d in &mut t.params {
                if let Some(p) = e.params.iter().find(|p| p.name == d.name.trim()) {
                    let full = format!("{}.{}", e.name, p.name);
                    let se = estimates.iter().find(|x| x.name == full).map(|x| x.std_err);
                    d.set_fitted(p, se);
                }
            }
        }
    }
}

/// What changed from `before` to `after`, in words for the RMS history: effects and terms ticked
/// (`+ orifice`, `- scored_rod`), terms edited (`edited scored_rod`), other parameters changed
/// (`edited parameters`); `unchanged` when nothing did.
pub fn describe_change(before: &Model, after: &Model) -> String {
    let mut parts = Vec::new();
    for e in after.effects.keys().filter(|e| !before.has(**e)) {
        parts.push(format!("+ {}", e.as_str()));
    }
    for e in before.effects.keys().filter(|e| !after.has(**e)) {
        parts.push(format!("- {}", e.as_str()));
    }
    for c in &after.custom {
        match before.custom.iter().find(|o| o.name == c.name) {
            None => parts.push(format!("+ {}", c.name)),
            Some(o) if o.kind != c.kind || o.expression != c.expression => {
                parts.push(format!("edited {}", c.name));
            }
            Some(o) if o.params != c.params => {
                let changed: Vec<&str> = c
                    .params
                    .iter()
                    .filter(|p| !o.params.contains(p))
                    .map(|p| p.name.as_str())
                    .collect();
                if changed.is_empty() {
                    parts.push(format!("edited {}", c.name));
                } else {
                    parts.push(format!("edited {} ({})", c.name, changed.join(", ")));
                }
            }
            Some(_) => {}
        }
    }
    for o in before
        .custom
        .iter()
        .filter(|o| !after.custom.iter().any(|c| c.name == o.name))
    {
        parts.push(format!("- {}", o.name));
    }
    let shared_differs = before.core != after.core
        || after
            .effects
            .iter()
            .any(|(e, v)| before.effects.get(e).is_some_and(|w| w != v));
    if shared_differs {
        parts.push("edited parameters".into());
    }
    if parts.is_empty() {
        "unchanged".into()
    } else {
        parts.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drag_term(a: &str) -> TermDraft {
        let mut t = TermDraft::new("scored_rod");
        t.included = true;
        t.expression = "-a * smooth_sign(v, 1[mm/s]) * exp(-((s - s0) / w)^2)".into();
        t.params = vec![
            ParamDraft {
                name: "a".into(),
                value: a.into(),
                unit: "N".into(),
                min: "-500".into(),
                max: "500".into(),
                ..ParamDraft::default()
            },
            ParamDraft {
                name: "s0".into(),
                value: "0.55".into(),
                unit: "m".into(),
                ..ParamDraft::default()
            },
            ParamDraft {
                name: "w".into(),
                value: "40".into(),
                unit: "mm".into(),
                min: "5".into(),
                max: "300".into(),
                ..ParamDraft::default()
            },
        ];
        t
    }

    #[test]
    fn a_draft_builds_the_library_term_and_its_toml_round_trips() {
        let e = drag_term("120").build().unwrap();
        let w = &e.params[e.param_index("w").unwrap()];
        assert_eq!(w.value, 0.04, "40 mm in SI");
        assert_eq!((w.min, w.max), (0.005, 0.3));
        let s0 = &e.params[e.param_index("s0").unwrap()];
        assert_eq!(
            (s0.min, s0.max),
            (f64::NEG_INFINITY, f64::INFINITY),
            "empty bounds: none"
        );
        // Back into fields and out again: the same term, to the bit.
        let again = TermDraft::from_effect(&e, true).build().unwrap();
        assert_eq!(again, e);
    }

    #[test]
    fn the_error_is_the_librarys_with_its_column() {
        let mut t = drag_term("120");
        t.expression = "-a * vel".into();
        let err = t.build().unwrap_err();
        assert_eq!(err.column(), Some(6), "{err}");
        assert!(err.what().contains("unknown variable 'vel'"), "{err}");
        assert_eq!(caret_line(&t.expression, 6), "-a * vel\n     ^");
        // A long expression: a window around the column, the caret still under it.
        let long = format!("{}bad{}", "a + ".repeat(20), " + a".repeat(20));
        let c = caret_line(&long, 81);
        let (l1, l2) = c.split_once('\n').unwrap();
        assert!(
            l1.starts_with('…') && l1.ends_with('…') && l1.chars().count() <= CARET_WINDOW + 2,
            "{c}"
        );
        let caret = l2.chars().count() - 1;
        assert_eq!(l1.chars().skip(caret).take(3).collect::<String>(), "bad", "{c}");
        // A wrong unit: a speed where a force is needed.
        t.expression = "a / 1[s] * v".into();
        assert!(t.build().unwrap_err().to_string().contains("N is needed"));
        // A field the editor reads: named with the term and the parameter.
        let mut t = drag_term("12o");
        t.expression = "a".into();
        let e = t.build().unwrap_err().to_string();
        assert!(
            e.contains("'scored_rod'") && e.contains("params.a") && e.contains("'12o'"),
            "{e}"
        );
        let mut t = drag_term("120");
        t.params[2].unit = "furlong".into();
        assert!(t.build().unwrap_err().to_string().contains("unknown unit"));
    }

    #[test]
    fn only_ticked_terms_enter_the_model_and_the_change_is_named() {
        let base = Model::default();
        let mut ed = CustomEditor::default();
        ed.terms.push(drag_term("120"));
        let mut bad = TermDraft::new("broken");
        bad.expression = "1 +".into();
        ed.terms.push(bad);
        let m = ed.apply(&base).unwrap();
        assert_eq!(m.custom.len(), 1, "the unticked broken term stays out");
        assert_eq!(describe_change(&base, &m), "+ scored_rod");
        ed.terms[1].included = true;
        assert!(ed.apply(&base).is_err(), "a ticked broken term refuses the model");
        ed.terms[1].included = false;
        ed.terms[0].params[0].value = "80".into();
        let m2 = ed.apply(&base).unwrap();
        assert_eq!(describe_change(&m, &m2), "edited scored_rod (a)");
        ed.terms[0].expression = "-a * sign(v)".into();
        ed.terms[0].params.truncate(1);
        assert_eq!(describe_change(&m2, &ed.apply(&base).unwrap()), "edited scored_rod");
        assert_eq!(describe_change(&m2, &base), "- scored_rod");
        assert_eq!(describe_change(&m2, &m2), "unchanged");
        let dup = ed.terms[0].clone();
        ed.terms.push(dup);
        assert!(ed.included().unwrap_err().to_string().contains("second ticked term"));
    }

    #[test]
    fn a_fit_writes_values_and_standard_errors_back_in_the_units() {
        let mut ed = CustomEditor::default();
        ed.terms.push(drag_term("0"));
        let mut fitted = ed.apply(&Model::default()).unwrap();
        let r = fitted.param_ref("scored_rod.w").unwrap();
        fitted.set(r, 0.0425).unwrap();
        let est = [Estimate {
            name: "scored_rod.w".into(),
            value: 0.0425,
            std_err: 0.0005,
            unit: "m".into(),
            at_bound: false,
        }];
        ed.write_back(&fitted, &est);
        let w = &ed.terms[0].params[2];
        assert_eq!(w.value, "42.5");
        assert!((w.std_err.unwrap() - 0.5).abs() < 1e-12, "in mm: {:?}", w.std_err);
        assert_eq!(ed.terms[0].params[0].std_err, None, "a not estimated");
        // The value shown gives the fitted SI value back exactly.
        assert_eq!(ed.apply(&Model::default()).unwrap(), fitted);
    }

    #[test]
    fn pasted_tables_come_in_unticked() {
        let mut ed = CustomEditor::default();
        let text = "[model]\nname = \"x\"\n[[custom]]\nname = \"leak\"\nkind = \"flow\"\nexpression = \"-c * p2\"\nparams = { c = \"1e-12 m^3/(s*Pa)\" }\n";
        assert_eq!(ed.import_toml(text).unwrap(), vec!["leak".to_string()]);
        assert!(!ed.terms[0].included);
        assert_eq!(ed.terms[0].params[0].value, "1e-12");
        assert!(ed.import_toml(text).unwrap_err().contains("already"));
        let one = "name = \"cell\"\nkind = \"sensor\"\nchannel = \"wt002_hook_N\"\nexpression = \"x * (1 + gain)\"\nparams = { gain = 0.03 }\n";
        ed.import_toml(one).unwrap();
        assert_eq!(ed.terms[1].kind, TermKind::Sensor);
        assert!(
            ed.import_toml("name = \"q\"\nkind = \"force\"\nexpression = \"k * vel\"")
                .unwrap_err()
                .contains("vel")
        );
        let mut other = CustomEditor::default();
        other.terms.push(drag_term("5"));
        let proposal = other.included().unwrap();
        assert_eq!(ed.add_new_terms(&proposal), vec!["scored_rod".to_string()]);
        assert!(ed.add_new_terms(&proposal).is_empty(), "a name already there is kept");
        assert!(!ed.terms[2].included);
        ed.terms.truncate(2);
        assert_eq!(ed.add_term(), 2);
        assert_eq!(ed.terms[2].name, "term_1");
    }

    #[test]
    fn numbers_are_short() {
        assert_eq!(fmt_num(0.55), "0.55");
        assert_eq!(fmt_num(120.0), "120");
        assert_eq!(fmt_num(1e-12), "1e-12");
        assert_eq!(fmt_num(-500.0), "-500");
        assert_eq!(fmt_num(f64::INFINITY), "");
        assert_eq!(fmt_num(0.05 / 1e-3), "50");
    }
}
