//! Expressions of custom effects: parsed, checked for physical dimension, compiled once to a
//! flat postfix program and evaluated without allocation.
//!
//! A custom effect (docs/rig.md §6, "the vocabulary is not closed") is written in the model file as
//! an expression over the plant's documented states and the effect's own parameters, e.g.
//! `-k * sign(v) * exp(-((s - s0) / w)^2)`. The expression is compiled when the model is built,
//! so a typo, an unknown variable or a wrong unit is an error at load time that names the term
//! and the column, never a NaN in the run.
//!
//! Syntax (precedence from low to high):
//! - `a || b`, `a && b`, `!a`: logic on conditions;
//! - `a < b`, `<=`, `>`, `>=`, `==`, `!=`: comparisons (both sides of one dimension), give a condition;
//! - `a + b`, `a - b` (one dimension), `a * b`, `a / b`, `-a`, `a ^ b` (right-associative; `b`
//!   dimensionless, and a constant when `a` has a dimension);
//! - numbers `3`, `2.5e-3`, with a unit `0.01[m/s]`, `6[bar]` (converted to SI); a bare `0` fits
//!   any dimension, any other bare number is dimensionless;
//! - functions: `abs sign sqrt exp ln log10 sin cos tan tanh atan` (one argument), `min max atan2
//!   pow` (two), `clamp(x, lo, hi)`, `if(cond, a, b)`, `step(x)` (1 for x > 0, else 0),
//!   `smooth_sign(x, eps)` (x/√(x²+eps²));
//! - constants `pi`, `g` (9.81 m/s²).
//!
//! Units: SI base dimensions kg, m, s, K with half-integer exponents (√Pa appears in orifice laws).

use std::fmt;

/// Physical dimension as exponents of (kg, m, s, K), each stored doubled so that square roots
/// stay exact (`Pa^0.5` is kg^½·m^−½·s^−1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Dimension([i8; 4]);

impl Dimension {
    /// Dimensionless.
    pub const ONE: Dimension = Dimension([0, 0, 0, 0]);
    /// Mass, kg.
    pub const MASS: Dimension = Dimension([2, 0, 0, 0]);
    /// Length, m.
    pub const LENGTH: Dimension = Dimension([0, 2, 0, 0]);
    /// Time, s.
    pub const TIME: Dimension = Dimension([0, 0, 2, 0]);
    /// Temperature, K.
    pub const TEMPERATURE: Dimension = Dimension([0, 0, 0, 2]);
    /// Velocity, m/s.
    pub const VELOCITY: Dimension = Dimension([0, 2, -2, 0]);
    /// Force, N = kg·m/s².
    pub const FORCE: Dimension = Dimension([2, 2, -4, 0]);
    /// Pressure, Pa = kg/(m·s²).
    pub const PRESSURE: Dimension = Dimension([2, -2, -4, 0]);
    /// Volume, m³.
    pub const VOLUME: Dimension = Dimension([0, 6, 0, 0]);
    /// Volume flow, m³/s.
    pub const FLOW: Dimension = Dimension([0, 6, -2, 0]);

    /// The product of two dimensions.
    pub fn mul(self, o: Dimension) -> Dimension {
        Dimension(std::array::from_fn(|i| self.0[i] + o.0[i]))
    }

    /// The quotient of two dimensions.
    pub fn div(self, o: Dimension) -> Dimension {
        Dimension(std::array::from_fn(|i| self.0[i] - o.0[i]))
    }

    /// The product, if every exponent stays within ±[`MAX_EXPONENT`] (no wrapping: `m*m*...*m`
    /// a hundred times is an error, not a wrong dimension).
    pub fn checked_mul(self, o: Dimension) -> Option<Dimension> {
        Dimension::combine(self, o, 1)
    }

    /// The quotient, within ±[`MAX_EXPONENT`] like [`Dimension::checked_mul`].
    pub fn checked_div(self, o: Dimension) -> Option<Dimension> {
        Dimension::combine(self, o, -1)
    }

    fn combine(a: Dimension, b: Dimension, sign: i16) -> Option<Dimension> {
        let mut e = [0i8; 4];
        for i in 0..4 {
            let x = i16::from(a.0[i]) + sign * i16::from(b.0[i]);
            if x.abs() > 2 * MAX_EXPONENT {
                return None;
            }
            e[i] = x as i8;
        }
        Some(Dimension(e))
    }

    /// This dimension to the power `p`, if the result has half-integer exponents within
    /// ±[`MAX_EXPONENT`].
    pub fn powf(self, p: f64) -> Option<Dimension> {
        let mut e = [0i8; 4];
        for i in 0..4 {
            let x = f64::from(self.0[i]) * p;
            if (x - x.round()).abs() > 1e-9 || x.abs() > f64::from(2 * MAX_EXPONENT) {
                return None;
            }
            e[i] = x.round() as i8;
        }
        Some(Dimension(e))
    }

    /// Whether dimensionless.
    pub fn is_one(self) -> bool {
        self == Dimension::ONE
    }
}

impl fmt::Display for Dimension {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let named = [
            (Dimension::ONE, "1"),
            (Dimension::FORCE, "N"),
            (Dimension::PRESSURE, "Pa"),
            (Dimension::LENGTH, "m"),
            (Dimension::VELOCITY, "m/s"),
            (Dimension::TIME, "s"),
            (Dimension::MASS, "kg"),
            (Dimension::VOLUME, "m^3"),
            (Dimension::FLOW, "m^3/s"),
            (Dimension::TEMPERATURE, "K"),
            (Dimension::FORCE.div(Dimension::LENGTH), "N/m"),
            (Dimension::FORCE.div(Dimension::VELOCITY), "N*s/m"),
            (Dimension::FORCE.div(Dimension::PRESSURE), "m^2"),
            (Dimension::FORCE.div(Dimension::TIME), "N/s"),
        ];
        if let Some((_, n)) = named.iter().find(|(d, _)| d == self) {
            return f.write_str(n);
        }
        let mut parts = Vec::new();
        for (i, b) in ["kg", "m", "s", "K"].iter().enumerate() {
            let e = self.0[i];
            if e == 0 {
                continue;
            }
            if e == 2 {
                parts.push((*b).to_string());
            } else if e % 2 == 0 {
                parts.push(format!("{b}^{}", e / 2));
            } else {
                parts.push(format!("{b}^{}", f64::from(e) / 2.0));
            }
        }
        f.write_str(&parts.join("*"))
    }
}

/// Largest magnitude of a dimension's exponent (kg^50 ... kg^-50); stored doubled in an `i8`,
/// so no product or power of two checked dimensions can wrap.
pub const MAX_EXPONENT: i16 = 50;
/// The deepest nesting of parentheses in a unit (`m^3/(s*Pa^0.5)` has one).
pub const MAX_UNIT_NESTING: usize = 8;
/// The longest unit text, characters.
pub const MAX_UNIT_LEN: usize = 256;
/// The longest expression, characters. The parser recurses into parentheses, calls and unary
/// chains (each bounded below) and folds and compiles the tree recursively; a bounded length
/// bounds the tree's depth (a chain of `n` binary operators is `n` deep), so no thread's stack
/// can overflow, whatever the expression.
pub const MAX_EXPR_LEN: usize = 4096;

/// A named unit: its spelling, factor to SI, dimension, and whether it measures an angle.
struct NamedUnit {
    name: &'static str,
    factor: f64,
    dim: Dimension,
    /// `rad`, `deg`: dimensionless like a ratio, but not to be read as one (see [`Unit::angle`]).
    angle: bool,
}

const fn named(name: &'static str, factor: f64, dim: Dimension) -> NamedUnit {
    NamedUnit {
        name,
        factor,
        dim,
        angle: false,
    }
}

/// The one table of named units: custom effects' expressions and tables, and every parameter
/// of a model file ([`crate::sim::params::Dim::to_si`]), read units through it. Compound units
/// (`N*s/m`, `m^3/(s*Pa^0.5)`, `kN/m`) are built from these by the grammar of [`parse_unit`].
const UNITS: &[NamedUnit] = &[
    named("1", 1.0, Dimension::ONE),
    named("-", 1.0, Dimension::ONE),
    NamedUnit {
        name: "rad",
        factor: 1.0,
        dim: Dimension::ONE,
        angle: true,
    },
    NamedUnit {
        name: "deg",
        factor: std::f64::consts::PI / 180.0,
        dim: Dimension::ONE,
        angle: true,
    },
    named("kg", 1.0, Dimension::MASS),
    named("g", 1e-3, Dimension::MASS),
    named("m", 1.0, Dimension::LENGTH),
    named("cm", 1e-2, Dimension::LENGTH),
    named("mm", 1e-3, Dimension::LENGTH),
    named("um", 1e-6, Dimension::LENGTH),
    named("s", 1.0, Dimension::TIME),
    named("ms", 1e-3, Dimension::TIME),
    named("min", 60.0, Dimension::TIME),
    named("h", 3600.0, Dimension::TIME),
    named("Hz", 1.0, Dimension([0, 0, -2, 0])),
    named("K", 1.0, Dimension::TEMPERATURE),
    named("N", 1.0, Dimension::FORCE),
    named("kN", 1e3, Dimension::FORCE),
    named("MN", 1e6, Dimension::FORCE),
    named("Pa", 1.0, Dimension::PRESSURE),
    named("kPa", 1e3, Dimension::PRESSURE),
    named("MPa", 1e6, Dimension::PRESSURE),
    named("bar", 1e5, Dimension::PRESSURE),
    named("mbar", 1e2, Dimension::PRESSURE),
    named("L", 1e-3, Dimension::VOLUME),
    named("l", 1e-3, Dimension::VOLUME),
    named("J", 1.0, Dimension([2, 4, -4, 0])),
    named("W", 1.0, Dimension([2, 4, -6, 0])),
];

/// The spellings of [`UNITS`], comma-separated (for messages).
fn known_units() -> String {
    UNITS.iter().map(|u| u.name).collect::<Vec<_>>().join(", ")
}

/// A unit that does not parse, is not of the dimension a parameter needs, or a value that is
/// not a number with a unit. Each variant names the text and, where it applies, the column
/// (1-based, in the unit's text).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitError {
    /// More than [`MAX_UNIT_LEN`] characters.
    #[error("unit '{head}...': {len} characters, more than the {MAX_UNIT_LEN} a unit may have")]
    TooLong {
        /// The first characters.
        head: String,
        /// Its length, characters.
        len: usize,
    },
    /// A character where none may be.
    #[error("unit '{text}': unexpected '{found}' at column {column}")]
    Unexpected {
        /// The unit.
        text: String,
        /// The character.
        found: char,
        /// Its column.
        column: usize,
    },
    /// An operator with no unit after it (`N/`).
    #[error("unit '{text}': a unit is missing at column {column}")]
    Missing {
        /// The unit.
        text: String,
        /// Where one was expected.
        column: usize,
    },
    /// A name that is no unit (nor two units written together, like `Ns`).
    #[error("unit '{text}': unknown unit '{name}' at column {column} (known: {known})", known = known_units())]
    Unknown {
        /// The unit.
        text: String,
        /// The name.
        name: String,
        /// Its column.
        column: usize,
    },
    /// A product or quotient whose dimension has an exponent beyond ±[`MAX_EXPONENT`].
    #[error("unit '{text}': an exponent beyond ±{MAX_EXPONENT} at column {column}")]
    ExponentRange {
        /// The unit.
        text: String,
        /// Where.
        column: usize,
    },
    /// An exponent after `^` that is not a number.
    #[error("unit '{text}': bad exponent '{exponent}' at column {column}")]
    BadExponent {
        /// The unit.
        text: String,
        /// The exponent as written.
        exponent: String,
        /// Its column.
        column: usize,
    },
    /// A power (`^p`, `sqrt`) that leaves a dimension with other than half-integer exponents or
    /// one beyond ±[`MAX_EXPONENT`].
    #[error("unit '{text}': exponent {power} gives a fractional dimension or one beyond ±{MAX_EXPONENT}")]
    BadPower {
        /// The unit.
        text: String,
        /// The power.
        power: f64,
    },
    /// Parentheses nested deeper than [`MAX_UNIT_NESTING`].
    #[error("unit '{text}': parentheses nest deeper than {MAX_UNIT_NESTING} levels at column {column}")]
    TooDeep {
        /// The unit.
        text: String,
        /// The column of the parenthesis.
        column: usize,
    },
    /// A `(` never closed.
    #[error("unit '{text}': missing ')' at column {column}")]
    MissingParen {
        /// The unit.
        text: String,
        /// Where it was expected.
        column: usize,
    },
    /// A unit that parses but is not of the dimension wanted.
    #[error("unit '{text}' has the dimension {found}, not {expected} (e.g. {examples})", examples = .examples.join(", "))]
    Mismatch {
        /// The unit.
        text: String,
        /// Its dimension.
        found: Dimension,
        /// What was wanted, in words with its SI unit (`a pressure (Pa)`).
        expected: String,
        /// Units of the wanted dimension.
        examples: &'static [&'static str],
    },
    /// An angle unit given to a plain ratio: dimensionless both, but `"2 deg"` for an exponent
    /// would silently mean 0.035.
    #[error("unit '{text}' is an angle, and this parameter is a plain ratio (write no unit, or 1)")]
    AngleForRatio {
        /// The unit.
        text: String,
    },
    /// A unit that does not parse where a parameter of a known dimension wanted one.
    #[error("{cause}; expected {expected} (e.g. {examples})", examples = .examples.join(", "))]
    NotParsed {
        /// Why it does not parse (printed, not returned as the source).
        cause: Box<UnitError>,
        /// What was wanted, in words with its SI unit.
        expected: String,
        /// Units of the wanted dimension.
        examples: &'static [&'static str],
    },
    /// A string value that does not start with a number.
    #[error("'{text}' is not a number with a unit (e.g. \"6 bar\")")]
    NotANumber {
        /// The value as written.
        text: String,
    },
    /// A value that is neither a number nor a string.
    #[error("expected a number in {si_unit} or a string with a unit")]
    WrongType {
        /// The parameter's SI unit.
        si_unit: &'static str,
    },
    /// A `"number unit"` value whose unit is wrong.
    #[error("'{value}': {cause}")]
    InValue {
        /// The value as written.
        value: String,
        /// What is wrong with its unit, which names the dimension wanted (printed, not
        /// returned as the source).
        cause: Box<UnitError>,
    },
}

/// A parsed unit: factor to SI, dimension, and whether an angle unit is in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    /// Factor to SI (`bar` → 1e5).
    pub factor: f64,
    /// Dimension.
    pub dim: Dimension,
    /// Whether `rad` or `deg` appears in it. Angles are dimensionless here (as in `sin(x)`),
    /// so this is what tells an angle from a ratio.
    pub angle: bool,
}

impl Unit {
    const ONE: Unit = Unit {
        factor: 1.0,
        dim: Dimension::ONE,
        angle: false,
    };

    /// Parses a unit (see [`parse_unit`]).
    pub fn parse(text: &str) -> Result<Unit, UnitError> {
        let toks: Vec<char> = text.chars().collect();
        if toks.len() > MAX_UNIT_LEN {
            return Err(UnitError::TooLong {
                head: toks[..16].iter().collect(),
                len: toks.len(),
            });
        }
        let mut p = UnitParser {
            t: &toks,
            i: 0,
            text,
            nest: 0,
        };
        p.skip_ws();
        if p.i >= toks.len() {
            return Ok(Unit::ONE);
        }
        let r = p.product()?;
        p.skip_ws();
        if p.i < toks.len() {
            return Err(UnitError::Unexpected {
                text: text.to_string(),
                found: toks[p.i],
                column: p.i + 1,
            });
        }
        Ok(r)
    }
}

/// Parses a unit: its factor to SI and its dimension.
///
/// Grammar: named units ([`UNITS`]: `N`, `bar`, `mm`, ...), joined by `*`, `.`, `·` or a space
/// (product) and `/` (quotient, left to right: `m3/s/sqrt(Pa)` is m³·s⁻¹·Pa^−½); `^p` powers
/// (`p` a number; the dimension must keep half-integer exponents); parentheses; `sqrt(...)`;
/// `m2`, `m3` (a name and a digit 2 or 3) for powers; two named units written together where the
/// pair is not itself a name (`Ns` = N·s, `kNs`; `ms` stays the millisecond). The empty text,
/// `1` and `-` are dimensionless.
pub fn parse_unit(text: &str) -> Result<(f64, Dimension), UnitError> {
    Unit::parse(text).map(|u| (u.factor, u.dim))
}

struct UnitParser<'a> {
    t: &'a [char],
    i: usize,
    text: &'a str,
    /// Parentheses open (bounded: the parser recurses into them).
    nest: usize,
}

impl UnitParser<'_> {
    fn skip_ws(&mut self) {
        while self.i < self.t.len() && self.t[self.i] == ' ' {
            self.i += 1;
        }
    }

    fn product(&mut self) -> Result<Unit, UnitError> {
        let mut u = self.power()?;
        loop {
            self.skip_ws();
            let mul = match self.t.get(self.i) {
                Some('*') | Some('.') | Some('·') => {
                    self.i += 1;
                    true
                }
                Some('/') => {
                    self.i += 1;
                    false
                }
                // "N s/m": a space between two units multiplies.
                Some(c) if (c.is_alphabetic() || *c == '(') && self.i > 0 && self.t[self.i - 1] == ' ' => true,
                _ => return Ok(u),
            };
            let v = self.power()?;
            let d = if mul {
                u.dim.checked_mul(v.dim)
            } else {
                u.dim.checked_div(v.dim)
            };
            u = Unit {
                factor: if mul { u.factor * v.factor } else { u.factor / v.factor },
                dim: self.checked(d)?,
                angle: u.angle || v.angle,
            };
        }
    }

    fn checked(&self, d: Option<Dimension>) -> Result<Dimension, UnitError> {
        d.ok_or_else(|| UnitError::ExponentRange {
            text: self.text.to_string(),
            column: self.i.min(self.t.len()),
        })
    }

    fn raise(&self, u: Unit, p: f64) -> Result<Unit, UnitError> {
        let dim = u.dim.powf(p).ok_or_else(|| UnitError::BadPower {
            text: self.text.to_string(),
            power: p,
        })?;
        Ok(Unit {
            factor: u.factor.powf(p),
            dim,
            angle: u.angle,
        })
    }

    fn power(&mut self) -> Result<Unit, UnitError> {
        let u = self.atom()?;
        self.skip_ws();
        if self.t.get(self.i) == Some(&'^') {
            self.i += 1;
            self.skip_ws();
            let start = self.i;
            while self.i < self.t.len() && (self.t[self.i].is_ascii_digit() || "+-.".contains(self.t[self.i])) {
                self.i += 1;
            }
            let s: String = self.t[start..self.i].iter().collect();
            let p: f64 = s.parse().map_err(|_| UnitError::BadExponent {
                text: self.text.to_string(),
                exponent: s.clone(),
                column: start + 1,
            })?;
            return self.raise(u, p);
        }
        Ok(u)
    }

    fn group(&mut self) -> Result<Unit, UnitError> {
        if self.nest >= MAX_UNIT_NESTING {
            return Err(UnitError::TooDeep {
                text: self.text.to_string(),
                column: self.i + 1,
            });
        }
        self.i += 1;
        self.nest += 1;
        let r = self.product();
        self.nest -= 1;
        let r = r?;
        self.skip_ws();
        if self.t.get(self.i) != Some(&')') {
            return Err(UnitError::MissingParen {
                text: self.text.to_string(),
                column: self.i + 1,
            });
        }
        self.i += 1;
        Ok(r)
    }

    fn atom(&mut self) -> Result<Unit, UnitError> {
        self.skip_ws();
        if self.t.get(self.i) == Some(&'(') {
            return self.group();
        }
        let start = self.i;
        while self.i < self.t.len() && (self.t[self.i].is_alphanumeric() || self.t[self.i] == '-') {
            // '-' only as the whole unit "-" (dimensionless).
            if self.t[self.i] == '-' && self.i > start {
                break;
            }
            self.i += 1;
            if self.t[start] == '-' {
                break;
            }
        }
        let name: String = self.t[start..self.i].iter().collect();
        if name.is_empty() {
            return Err(UnitError::Missing {
                text: self.text.to_string(),
                column: start + 1,
            });
        }
        if name == "sqrt" {
            let save = self.i;
            self.skip_ws();
            if self.t.get(self.i) == Some(&'(') {
                let inner = self.group()?;
                return self.raise(inner, 0.5);
            }
            self.i = save;
        }
        if let Some(u) = lookup(&name) {
            return Ok(u);
        }
        // Two units written together ("Ns", "kNs"), if exactly one split makes two.
        let mut splits = name
            .char_indices()
            .skip(1)
            .filter_map(|(k, _)| Some((lookup(&name[..k])?, lookup(&name[k..])?)));
        if let (Some((a, b)), None) = (splits.next(), splits.next()) {
            let dim = self.checked(a.dim.checked_mul(b.dim))?;
            return Ok(Unit {
                factor: a.factor * b.factor,
                dim,
                angle: a.angle || b.angle,
            });
        }
        Err(UnitError::Unknown {
            text: self.text.to_string(),
            name,
            column: start + 1,
        })
    }
}

/// A named unit, or a named unit with a trailing 2 or 3 (`m3`: m³).
fn lookup(name: &str) -> Option<Unit> {
    let of = |n: &NamedUnit| Unit {
        factor: n.factor,
        dim: n.dim,
        angle: n.angle,
    };
    if let Some(n) = UNITS.iter().find(|n| n.name == name) {
        return Some(of(n));
    }
    let (base, exp) = split_trailing_digit(name)?;
    let n = UNITS.iter().find(|n| n.name == base)?;
    Some(Unit {
        factor: n.factor.powf(exp),
        dim: n.dim.powf(exp)?,
        angle: n.angle,
    })
}

fn split_trailing_digit(name: &str) -> Option<(&str, f64)> {
    let last = name.chars().last()?;
    if name.len() >= 2 && (last == '2' || last == '3') && name[..name.len() - 1].chars().all(char::is_alphabetic) {
        Some((&name[..name.len() - 1], f64::from(last.to_digit(10)?)))
    } else {
        None
    }
}

/// A name an expression may use: a state variable of the plant or a parameter of the effect.
#[derive(Debug, Clone)]
pub struct Symbol {
    /// The name as written in expressions.
    pub name: String,
    /// Its dimension.
    pub dim: Dimension,
}

/// An error in an expression: what, and the byte column where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message} at column {column} of `{expression}`")]
pub struct ExprError {
    /// What is wrong.
    pub message: String,
    /// 1-based column in the expression.
    pub column: usize,
    /// The expression.
    pub expression: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tok {
    Num(f64),
    Ident(usize, usize),
    Unit(usize, usize),
    Op(&'static str),
    LParen,
    RParen,
    Comma,
    End,
}

fn lex(src: &str) -> Result<Vec<(Tok, usize)>, (String, usize)> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        let start = i;
        if c.is_ascii_digit() || (c == b'.' && i + 1 < b.len() && b[i + 1].is_ascii_digit()) {
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
                    j += 1;
                }
                if j < b.len() && b[j].is_ascii_digit() {
                    i = j;
                    while i < b.len() && b[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let v: f64 = src[start..i]
                .parse()
                .map_err(|_| (format!("bad number '{}'", &src[start..i]), start))?;
            out.push((Tok::Num(v), start));
            continue;
        }
        if c.is_ascii_alphabetic() || c == b'_' {
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            out.push((Tok::Ident(start, i), start));
            continue;
        }
        if c == b'[' {
            let close = src[i..]
                .find(']')
                .ok_or_else(|| ("a unit opened with '[' is not closed".to_string(), start))?;
            out.push((Tok::Unit(i + 1, i + close), start));
            i += close + 1;
            continue;
        }
        // Bytes, not a `str` slice: the character here may be wider than one byte.
        let two = b.get(i..i + 2).unwrap_or(&[]);
        let op2 = ["<=", ">=", "==", "!=", "&&", "||", "**"]
            .iter()
            .find(|o| o.as_bytes() == two);
        if let Some(o) = op2 {
            out.push((Tok::Op(if *o == "**" { "^" } else { o }), start));
            i += 2;
            continue;
        }
        let tok = match c {
            b'+' => Tok::Op("+"),
            b'-' => Tok::Op("-"),
            b'*' => Tok::Op("*"),
            b'/' => Tok::Op("/"),
            b'^' => Tok::Op("^"),
            b'<' => Tok::Op("<"),
            b'>' => Tok::Op(">"),
            b'!' => Tok::Op("!"),
            b'(' => Tok::LParen,
            b')' => Tok::RParen,
            b',' => Tok::Comma,
            _ => {
                let ch = src[i..].chars().next().unwrap_or('?');
                return Err((format!("unexpected character '{ch}'"), start));
            }
        };
        out.push((tok, start));
        i += 1;
    }
    out.push((Tok::End, src.len()));
    Ok(out)
}

/// One-argument functions.
#[derive(Debug, Clone, Copy, PartialEq)]
enum F1 {
    Abs,
    Sign,
    Sqrt,
    Exp,
    Ln,
    Log10,
    Sin,
    Cos,
    Tan,
    Tanh,
    Atan,
    Step,
}

/// Two-argument functions.
#[derive(Debug, Clone, Copy, PartialEq)]
enum F2 {
    Min,
    Max,
    Atan2,
    Pow,
    SmoothSign,
}

#[derive(Debug, Clone)]
enum Node {
    Num(f64),
    Var(usize),
    Param(usize),
    Neg(Box<Node>),
    Not(Box<Node>),
    Bin(&'static str, Box<Node>, Box<Node>),
    Call1(F1, Box<Node>),
    Call2(F2, Box<Node>, Box<Node>),
    Clamp(Box<Node>, Box<Node>, Box<Node>),
    If(Box<Node>, Box<Node>, Box<Node>),
}

/// The type of a subexpression: a number of a dimension, a bare zero (fits any dimension), a
/// bare dimensionless literal, or a condition.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Ty {
    Num(Dimension),
    Zero,
    Cond,
}

impl Ty {
    fn dim(self) -> Option<Dimension> {
        match self {
            Ty::Num(d) => Some(d),
            Ty::Zero => Some(Dimension::ONE),
            Ty::Cond => None,
        }
    }
}

struct Parser<'a> {
    src: &'a str,
    toks: Vec<(Tok, usize)>,
    i: usize,
    vars: &'a [Symbol],
    params: &'a [Symbol],
    /// Which variables and parameters are used.
    used_vars: Vec<bool>,
    /// Nesting of parentheses and calls (bounded: the parser recurses).
    nest: usize,
    /// Depth of the unary/power recursion (`- - - x`, `2^2^2`), bounded like the nesting.
    chain: usize,
}

/// The deepest nesting of parentheses and function calls an expression may have.
pub const MAX_NESTING: usize = 24;
/// Most unary operators and powers chained (`- - x`, `a^b^c`), parentheses included.
pub const MAX_CHAIN: usize = 256;

type PResult = Result<(Node, Ty), (String, usize)>;

impl Parser<'_> {
    fn peek(&self) -> Tok {
        self.toks[self.i].0
    }

    fn pos(&self) -> usize {
        self.toks[self.i].1
    }

    fn bump(&mut self) -> Tok {
        let t = self.toks[self.i].0;
        if self.i + 1 < self.toks.len() {
            self.i += 1;
        }
        t
    }

    fn expect(&mut self, t: Tok, what: &str) -> Result<(), (String, usize)> {
        if self.peek() == t {
            self.bump();
            Ok(())
        } else {
            Err((format!("expected {what}"), self.pos()))
        }
    }

    fn or(&mut self) -> PResult {
        let mut l = self.and()?;
        while self.peek() == Tok::Op("||") {
            let p = self.pos();
            self.bump();
            let r = self.and()?;
            l = (Node::Bin("||", Box::new(cond(l, p)?), Box::new(cond(r, p)?)), Ty::Cond);
        }
        Ok(l)
    }

    fn and(&mut self) -> PResult {
        let mut l = self.cmp()?;
        while self.peek() == Tok::Op("&&") {
            let p = self.pos();
            self.bump();
            let r = self.cmp()?;
            l = (Node::Bin("&&", Box::new(cond(l, p)?), Box::new(cond(r, p)?)), Ty::Cond);
        }
        Ok(l)
    }

    fn cmp(&mut self) -> PResult {
        let l = self.add()?;
        if let Tok::Op(o @ ("<" | "<=" | ">" | ">=" | "==" | "!=")) = self.peek() {
            let p = self.pos();
            self.bump();
            let r = self.add()?;
            same_dim(l.1, r.1, &format!("the two sides of '{o}'"), p)?;
            return Ok((Node::Bin(o, Box::new(l.0), Box::new(r.0)), Ty::Cond));
        }
        Ok(l)
    }

    fn add(&mut self) -> PResult {
        let mut l = self.mul()?;
        while let Tok::Op(o @ ("+" | "-")) = self.peek() {
            let p = self.pos();
            self.bump();
            let r = self.mul()?;
            let ty = same_dim(l.1, r.1, &format!("the two sides of '{o}'"), p)?;
            l = (Node::Bin(o, Box::new(l.0), Box::new(r.0)), ty);
        }
        Ok(l)
    }

    fn mul(&mut self) -> PResult {
        let mut l = self.unary()?;
        while let Tok::Op(o @ ("*" | "/")) = self.peek() {
            let p = self.pos();
            self.bump();
            let r = self.unary()?;
            let (a, b) = (num(l.1, p, o)?, num(r.1, p, o)?);
            let ty = if l.1 == Ty::Zero && o == "*" {
                Ty::Zero
            } else {
                let d = if o == "*" { a.checked_mul(b) } else { a.checked_div(b) };
                Ty::Num(d.ok_or_else(|| {
                    (
                        format!("{a} {o} {b}: an exponent of the dimension beyond ±{MAX_EXPONENT}"),
                        p,
                    )
                })?)
            };
            l = (Node::Bin(o, Box::new(l.0), Box::new(r.0)), ty);
        }
        Ok(l)
    }

    fn unary(&mut self) -> PResult {
        // Each unary operator and each exponent recurses: a chain of them is bounded like the
        // nesting (a long one would overflow the stack).
        self.chain += 1;
        if self.chain > MAX_CHAIN {
            return Err((
                format!("more than {MAX_CHAIN} unary operators and powers in a row"),
                self.pos(),
            ));
        }
        let r = self.unary_inner();
        self.chain -= 1;
        r
    }

    fn unary_inner(&mut self) -> PResult {
        match self.peek() {
            Tok::Op("-") => {
                let p = self.pos();
                self.bump();
                let (n, t) = self.unary()?;
                num(t, p, "-")?;
                Ok((Node::Neg(Box::new(n)), t))
            }
            Tok::Op("+") => {
                self.bump();
                self.unary()
            }
            Tok::Op("!") => {
                let p = self.pos();
                self.bump();
                let x = self.unary()?;
                Ok((Node::Not(Box::new(cond(x, p)?)), Ty::Cond))
            }
            _ => self.pow(),
        }
    }

    fn pow(&mut self) -> PResult {
        let base = self.primary()?;
        if self.peek() != Tok::Op("^") {
            return Ok(base);
        }
        let p = self.pos();
        self.bump();
        let ex = self.unary()?;
        let bd = num(base.1, p, "^")?;
        let ed = num(ex.1, p, "^")?;
        if !ed.is_one() {
            return Err((format!("the exponent of '^' must be dimensionless, it is {ed}"), p));
        }
        let ty = if bd.is_one() {
            Ty::Num(Dimension::ONE)
        } else {
            let Node::Num(k) = fold(&ex.0) else {
                return Err((
                    format!("a quantity of dimension {bd} can only be raised to a constant power"),
                    p,
                ));
            };
            Ty::Num(
                bd.powf(k)
                    .ok_or_else(|| (format!("{bd} to the power {k} is not a dimension"), p))?,
            )
        };
        Ok((Node::Bin("^", Box::new(base.0), Box::new(ex.0)), ty))
    }

    fn args(&mut self, name: &str, n: usize) -> Result<Vec<(Node, Ty, usize)>, (String, usize)> {
        self.expect(Tok::LParen, &format!("'(' after function '{name}'"))?;
        let mut v = Vec::new();
        if self.peek() != Tok::RParen {
            loop {
                let p = self.pos();
                let (a, t) = self.or()?;
                v.push((a, t, p));
                if self.peek() == Tok::Comma {
                    self.bump();
                    continue;
                }
                break;
            }
        }
        let p = self.pos();
        self.expect(Tok::RParen, "')' or ','")?;
        if v.len() != n {
            return Err((format!("'{name}' takes {n} argument(s), {} given", v.len()), p));
        }
        Ok(v)
    }

    fn primary(&mut self) -> PResult {
        let p = self.pos();
        if matches!(self.peek(), Tok::LParen | Tok::Ident(..)) {
            self.nest += 1;
            if self.nest > MAX_NESTING {
                return Err((format!("the expression nests deeper than {MAX_NESTING} levels"), p));
            }
            let r = self.primary_inner(p);
            self.nest -= 1;
            return r;
        }
        self.primary_inner(p)
    }

    fn primary_inner(&mut self, p: usize) -> PResult {
        match self.bump() {
            Tok::Num(v) => {
                if let Tok::Unit(a, b) = self.peek() {
                    self.bump();
                    let (f, d) = parse_unit(&self.src[a..b]).map_err(|e| (e.to_string(), a))?;
                    return Ok((Node::Num(v * f), Ty::Num(d)));
                }
                Ok((Node::Num(v), if v == 0.0 { Ty::Zero } else { Ty::Num(Dimension::ONE) }))
            }
            Tok::LParen => {
                let r = self.or()?;
                self.expect(Tok::RParen, "')'")?;
                Ok(r)
            }
            Tok::Ident(a, b) => {
                let name = &self.src[a..b];
                if self.peek() == Tok::LParen {
                    return self.call(name, p);
                }
                if let Some(i) = self.params.iter().position(|s| s.name == name) {
                    return Ok((Node::Param(i), Ty::Num(self.params[i].dim)));
                }
                if let Some(i) = self.vars.iter().position(|s| s.name == name) {
                    self.used_vars[i] = true;
                    return Ok((Node::Var(i), Ty::Num(self.vars[i].dim)));
                }
                match name {
                    "pi" => return Ok((Node::Num(std::f64::consts::PI), Ty::Num(Dimension::ONE))),
                    "g" => {
                        return Ok((Node::Num(9.81), Ty::Num(Dimension::VELOCITY.div(Dimension::TIME))));
                    }
                    _ => {}
                }
                let mut known: Vec<&str> = self.vars.iter().map(|s| s.name.as_str()).collect();
                known.extend(self.params.iter().map(|s| s.name.as_str()));
                Err((
                    format!(
                        "unknown variable '{name}' (variables and parameters: {})",
                        known.join(", ")
                    ),
                    p,
                ))
            }
            Tok::Unit(..) => Err(("a unit in '[...]' must follow a number".into(), p)),
            Tok::End => Err(("the expression ends too early".into(), p)),
            t => Err((format!("unexpected {}", describe(t)), p)),
        }
    }

    fn call(&mut self, name: &str, p: usize) -> PResult {
        let f1 = match name {
            "abs" => Some(F1::Abs),
            "sign" => Some(F1::Sign),
            "sqrt" => Some(F1::Sqrt),
            "exp" => Some(F1::Exp),
            "ln" => Some(F1::Ln),
            "log10" => Some(F1::Log10),
            "sin" => Some(F1::Sin),
            "cos" => Some(F1::Cos),
            "tan" => Some(F1::Tan),
            "tanh" => Some(F1::Tanh),
            "atan" => Some(F1::Atan),
            "step" => Some(F1::Step),
            _ => None,
        };
        if let Some(f) = f1 {
            let mut a = self.args(name, 1)?;
            let (x, t, ap) = a.remove(0);
            let d = num(t, ap, name)?;
            let ty = match f {
                F1::Abs => t,
                F1::Sign | F1::Step => Ty::Num(Dimension::ONE),
                F1::Sqrt => Ty::Num(
                    d.powf(0.5)
                        .ok_or_else(|| (format!("sqrt of {d} is not a dimension"), ap))?,
                ),
                _ => {
                    if !d.is_one() {
                        return Err((format!("'{name}' needs a dimensionless argument, it is {d}"), ap));
                    }
                    Ty::Num(Dimension::ONE)
                }
            };
            return Ok((Node::Call1(f, Box::new(x)), ty));
        }
        let f2 = match name {
            "min" => Some(F2::Min),
            "max" => Some(F2::Max),
            "atan2" => Some(F2::Atan2),
            "pow" => Some(F2::Pow),
            "smooth_sign" => Some(F2::SmoothSign),
            _ => None,
        };
        if let Some(f) = f2 {
            let mut a = self.args(name, 2)?;
            let (y, ty2, p2) = a.remove(1);
            let (x, ty1, p1) = a.remove(0);
            let ty = match f {
                F2::Min | F2::Max => same_dim(ty1, ty2, &format!("the arguments of '{name}'"), p2)?,
                F2::Atan2 => {
                    same_dim(ty1, ty2, "the arguments of 'atan2'", p2)?;
                    Ty::Num(Dimension::ONE)
                }
                F2::SmoothSign => {
                    same_dim(ty1, ty2, "the arguments of 'smooth_sign'", p2)?;
                    Ty::Num(Dimension::ONE)
                }
                F2::Pow => {
                    let bd = num(ty1, p1, "pow")?;
                    let ed = num(ty2, p2, "pow")?;
                    if !ed.is_one() {
                        return Err((format!("the exponent of 'pow' must be dimensionless, it is {ed}"), p2));
                    }
                    let d = if bd.is_one() {
                        Dimension::ONE
                    } else {
                        let Node::Num(k) = fold(&y) else {
                            return Err((format!("{bd} can only be raised to a constant power"), p2));
                        };
                        bd.powf(k)
                            .ok_or_else(|| (format!("{bd} to the power {k} is not a dimension"), p2))?
                    };
                    return Ok((Node::Bin("^", Box::new(x), Box::new(y)), Ty::Num(d)));
                }
            };
            return Ok((Node::Call2(f, Box::new(x), Box::new(y)), ty));
        }
        match name {
            "clamp" => {
                let mut a = self.args(name, 3)?;
                let (hi, th, ph) = a.remove(2);
                let (lo, tl, pl) = a.remove(1);
                let (x, tx, _) = a.remove(0);
                let t = same_dim(tx, tl, "the value and the lower bound of 'clamp'", pl)?;
                let t = same_dim(t, th, "the value and the upper bound of 'clamp'", ph)?;
                Ok((Node::Clamp(Box::new(x), Box::new(lo), Box::new(hi)), t))
            }
            "if" => {
                let mut a = self.args(name, 3)?;
                let (b, tb, pb) = a.remove(2);
                let (t_, tt, _) = a.remove(1);
                let (c, tc, pc) = a.remove(0);
                let c = cond((c, tc), pc)?;
                let t = same_dim(tt, tb, "the two branches of 'if'", pb)?;
                Ok((Node::If(Box::new(c), Box::new(t_), Box::new(b)), t))
            }
            _ => Err((
                format!(
                    "unknown function '{name}' (functions: abs, sign, sqrt, exp, ln, log10, sin, cos, tan, tanh, \
                     atan, step, min, max, atan2, pow, smooth_sign, clamp, if)"
                ),
                p,
            )),
        }
    }
}

fn describe(t: Tok) -> String {
    match t {
        Tok::Op(o) => format!("operator '{o}'"),
        Tok::RParen => "')'".into(),
        Tok::Comma => "','".into(),
        _ => "token".into(),
    }
}

fn cond(x: (Node, Ty), p: usize) -> Result<Node, (String, usize)> {
    match x.1 {
        Ty::Cond => Ok(x.0),
        _ => Err(("a condition (a comparison such as 'v > 0') is needed here".into(), p)),
    }
}

fn num(t: Ty, p: usize, op: &str) -> Result<Dimension, (String, usize)> {
    t.dim().ok_or_else(|| {
        (
            format!("'{op}' needs a number, not a condition (write if(cond, a, b) to turn a condition into a value)"),
            p,
        )
    })
}

fn same_dim(a: Ty, b: Ty, what: &str, p: usize) -> Result<Ty, (String, usize)> {
    match (a, b) {
        (Ty::Cond, _) | (_, Ty::Cond) => Err((format!("{what} must be numbers, not conditions"), p)),
        (Ty::Zero, t) | (t, Ty::Zero) => Ok(t),
        (Ty::Num(x), Ty::Num(y)) if x == y => Ok(a),
        (Ty::Num(x), Ty::Num(y)) => {
            let hint = if x.is_one() || y.is_one() {
                " (give a number its unit, e.g. 0.01[m/s])"
            } else {
                ""
            };
            Err((format!("{what} differ in dimension: {x} against {y}{hint}"), p))
        }
    }
}

/// Folds constant subexpressions (for exponents and for the program).
fn fold(n: &Node) -> Node {
    let prog = match compile_node(n) {
        Some(p) => p,
        None => return n.clone(),
    };
    if prog.iter().any(|o| matches!(o, Op::Var(_) | Op::Param(_))) {
        return n.clone();
    }
    let p = Program {
        depth: stack_depth(&prog),
        ops: prog,
        n_vars: 0,
        n_params: 0,
        used_vars: Vec::new(),
        dim: Dimension::ONE,
    };
    match p.eval_checked(&[], &[]) {
        Some(v) => Node::Num(v),
        None => n.clone(),
    }
}

/// An operation of the postfix program.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Const(f64),
    Var(u16),
    Param(u16),
    Neg,
    Not,
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Powi(i32),
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
    And,
    Or,
    F1(F1),
    F2(F2),
    Clamp,
    Select,
}

fn compile_node(n: &Node) -> Option<Vec<Op>> {
    let mut v = Vec::new();
    emit(n, &mut v)?;
    Some(v)
}

fn emit(n: &Node, out: &mut Vec<Op>) -> Option<()> {
    match n {
        Node::Num(x) => out.push(Op::Const(*x)),
        Node::Var(i) => out.push(Op::Var(u16::try_from(*i).ok()?)),
        Node::Param(i) => out.push(Op::Param(u16::try_from(*i).ok()?)),
        Node::Neg(a) => {
            emit(a, out)?;
            out.push(Op::Neg);
        }
        Node::Not(a) => {
            emit(a, out)?;
            out.push(Op::Not);
        }
        Node::Bin(o, a, b) => {
            emit(a, out)?;
            // Integer powers by repeated multiplication (exact and fast): `v^2`, `x^3`. The
            // exponent is a literal here when it is constant (`compile` folds the tree first);
            // compiling it a second time to find out would double the work at every level of a
            // power tower (`a^b^c^…`: 2^n).
            if *o == "^"
                && let Node::Num(k) = **b
                && k.fract() == 0.0
                && k.abs() <= 16.0
            {
                out.push(Op::Powi(k as i32));
                return Some(());
            }
            emit(b, out)?;
            out.push(match *o {
                "+" => Op::Add,
                "-" => Op::Sub,
                "*" => Op::Mul,
                "/" => Op::Div,
                "^" => Op::Pow,
                "<" => Op::Lt,
                "<=" => Op::Le,
                ">" => Op::Gt,
                ">=" => Op::Ge,
                "==" => Op::Eq,
                "!=" => Op::Ne,
                "&&" => Op::And,
                "||" => Op::Or,
                _ => return None,
            });
        }
        Node::Call1(f, a) => {
            emit(a, out)?;
            out.push(Op::F1(*f));
        }
        Node::Call2(f, a, b) => {
            emit(a, out)?;
            emit(b, out)?;
            out.push(Op::F2(*f));
        }
        Node::Clamp(x, lo, hi) => {
            emit(x, out)?;
            emit(lo, out)?;
            emit(hi, out)?;
            out.push(Op::Clamp);
        }
        Node::If(c, a, b) => {
            emit(c, out)?;
            emit(a, out)?;
            emit(b, out)?;
            out.push(Op::Select);
        }
    }
    Some(())
}

/// Folds every constant subtree of a node into one number.
fn fold_tree(n: Node) -> Node {
    let is_const = |n: &Node| matches!(n, Node::Num(_));
    let n = match n {
        Node::Neg(a) => Node::Neg(Box::new(fold_tree(*a))),
        Node::Not(a) => Node::Not(Box::new(fold_tree(*a))),
        Node::Bin(o, a, b) => Node::Bin(o, Box::new(fold_tree(*a)), Box::new(fold_tree(*b))),
        Node::Call1(f, a) => Node::Call1(f, Box::new(fold_tree(*a))),
        Node::Call2(f, a, b) => Node::Call2(f, Box::new(fold_tree(*a)), Box::new(fold_tree(*b))),
        Node::Clamp(a, b, c) => Node::Clamp(
            Box::new(fold_tree(*a)),
            Box::new(fold_tree(*b)),
            Box::new(fold_tree(*c)),
        ),
        Node::If(a, b, c) => Node::If(
            Box::new(fold_tree(*a)),
            Box::new(fold_tree(*b)),
            Box::new(fold_tree(*c)),
        ),
        leaf => leaf,
    };
    let all_const = match &n {
        Node::Neg(a) | Node::Not(a) | Node::Call1(_, a) => is_const(a),
        Node::Bin(_, a, b) | Node::Call2(_, a, b) => is_const(a) && is_const(b),
        Node::Clamp(a, b, c) | Node::If(a, b, c) => is_const(a) && is_const(b) && is_const(c),
        _ => false,
    };
    if all_const {
        if let Node::Num(v) = fold(&n) {
            return Node::Num(v);
        }
    }
    n
}

/// Stack depth a program needs.
fn stack_depth(ops: &[Op]) -> usize {
    let (mut d, mut max) = (0i32, 0i32);
    for o in ops {
        d += match o {
            Op::Const(_) | Op::Var(_) | Op::Param(_) => 1,
            Op::Neg | Op::Not | Op::F1(_) | Op::Powi(_) => 0,
            Op::Clamp | Op::Select => -2,
            _ => -1,
        };
        max = max.max(d);
    }
    max.max(0) as usize
}

/// The most stack slots an expression may use (a bound that keeps evaluation on the stack).
pub const MAX_DEPTH: usize = 32;

/// A compiled expression.
#[derive(Debug, Clone)]
pub struct Program {
    ops: Vec<Op>,
    depth: usize,
    n_vars: usize,
    n_params: usize,
    used_vars: Vec<bool>,
    dim: Dimension,
}

/// Parses, checks and compiles `src` over the variables `vars` and the parameters `params`.
pub fn compile(src: &str, vars: &[Symbol], params: &[Symbol]) -> Result<Program, ExprError> {
    let err = |(message, at): (String, usize)| ExprError {
        message,
        column: at + 1,
        expression: src.to_string(),
    };
    let len = src.chars().count();
    if len > MAX_EXPR_LEN {
        return Err(ExprError {
            message: format!("{len} characters, more than the {MAX_EXPR_LEN} an expression may have"),
            column: MAX_EXPR_LEN + 1,
            expression: src.chars().take(64).collect::<String>() + "...",
        });
    }
    let toks = lex(src).map_err(err)?;
    let mut p = Parser {
        src,
        toks,
        i: 0,
        vars,
        params,
        used_vars: vec![false; vars.len()],
        nest: 0,
        chain: 0,
    };
    let (node, ty) = p.or().map_err(err)?;
    if p.peek() != Tok::End {
        return Err(err((
            format!("unexpected {} after the expression", describe(p.peek())),
            p.pos(),
        )));
    }
    let dim = match ty {
        Ty::Num(d) => d,
        Ty::Zero => Dimension::ONE,
        Ty::Cond => {
            return Err(err((
                "the expression is a condition; a term must give a number (use if(cond, a, b))".into(),
                0,
            )));
        }
    };
    let node = fold_tree(node);
    let ops = compile_node(&node).ok_or_else(|| err(("too many variables or parameters".into(), 0)))?;
    let depth = stack_depth(&ops);
    if depth > MAX_DEPTH {
        return Err(err((
            format!("the expression nests too deeply ({depth} > {MAX_DEPTH} stack slots)"),
            0,
        )));
    }
    Ok(Program {
        ops,
        depth,
        n_vars: vars.len(),
        n_params: params.len(),
        used_vars: p.used_vars,
        dim: if ty == Ty::Zero { Dimension::ONE } else { dim },
    })
}

/// Compiles `src` and requires its result to be of dimension `want`.
pub fn compile_as(src: &str, vars: &[Symbol], params: &[Symbol], want: Dimension) -> Result<Program, ExprError> {
    let p = compile(src, vars, params)?;
    // A bare zero fits any dimension.
    if p.dim != want && !(p.ops == [Op::Const(0.0)]) {
        return Err(ExprError {
            message: format!("the expression gives {}, a {} is needed", p.dim, want),
            column: 1,
            expression: src.to_string(),
        });
    }
    Ok(p)
}

#[inline]
fn b(x: bool) -> f64 {
    if x { 1.0 } else { 0.0 }
}

impl Program {
    /// The dimension of the result.
    pub fn dimension(&self) -> Dimension {
        self.dim
    }

    /// Whether the expression reads variable `i`.
    pub fn uses_var(&self, i: usize) -> bool {
        self.used_vars.get(i).copied().unwrap_or(false)
    }

    /// Number of operations (a measure of its cost).
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// Whether the program is empty (never, for a compiled expression).
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// Evaluates with the variables and parameters in the order they were compiled with.
    /// Panics in debug builds only if the slices are shorter than at compile time; in release
    /// a missing value reads as NaN (and a non-finite result is the caller's error to report).
    #[inline]
    pub fn eval(&self, vars: &[f64], params: &[f64]) -> f64 {
        debug_assert!(vars.len() >= self.n_vars && params.len() >= self.n_params);
        let mut st = [0.0f64; MAX_DEPTH];
        let mut sp = 0usize;
        for op in &self.ops {
            match *op {
                Op::Const(c) => {
                    st[sp] = c;
                    sp += 1;
                }
                Op::Var(i) => {
                    st[sp] = vars.get(i as usize).copied().unwrap_or(f64::NAN);
                    sp += 1;
                }
                Op::Param(i) => {
                    st[sp] = params.get(i as usize).copied().unwrap_or(f64::NAN);
                    sp += 1;
                }
                Op::Neg => st[sp - 1] = -st[sp - 1],
                Op::Not => st[sp - 1] = b(st[sp - 1] == 0.0),
                Op::Powi(k) => st[sp - 1] = st[sp - 1].powi(k),
                Op::F1(f) => {
                    let x = st[sp - 1];
                    st[sp - 1] = match f {
                        F1::Abs => x.abs(),
                        // sign(0) = 0: a friction law with sign(v) exerts nothing at rest.
                        F1::Sign => {
                            if x > 0.0 {
                                1.0
                            } else if x < 0.0 {
                                -1.0
                            } else {
                                0.0
                            }
                        }
                        F1::Sqrt => x.sqrt(),
                        F1::Exp => x.exp(),
                        F1::Ln => x.ln(),
                        F1::Log10 => x.log10(),
                        F1::Sin => x.sin(),
                        F1::Cos => x.cos(),
                        F1::Tan => x.tan(),
                        F1::Tanh => x.tanh(),
                        F1::Atan => x.atan(),
                        F1::Step => b(x > 0.0),
                    };
                }
                Op::Clamp => {
                    sp -= 2;
                    let (x, lo, hi) = (st[sp - 1], st[sp], st[sp + 1]);
                    st[sp - 1] = x.max(lo).min(hi);
                }
                Op::Select => {
                    sp -= 2;
                    let (c, a, bb) = (st[sp - 1], st[sp], st[sp + 1]);
                    st[sp - 1] = if c != 0.0 { a } else { bb };
                }
                binop => {
                    sp -= 1;
                    let (x, y) = (st[sp - 1], st[sp]);
                    st[sp - 1] = match binop {
                        Op::Add => x + y,
                        Op::Sub => x - y,
                        Op::Mul => x * y,
                        Op::Div => x / y,
                        Op::Pow => x.powf(y),
                        Op::Lt => b(x < y),
                        Op::Le => b(x <= y),
                        Op::Gt => b(x > y),
                        Op::Ge => b(x >= y),
                        Op::Eq => b(x == y),
                        Op::Ne => b(x != y),
                        Op::And => b(x != 0.0 && y != 0.0),
                        Op::Or => b(x != 0.0 || y != 0.0),
                        Op::F2(f) => match f {
                            F2::Min => x.min(y),
                            F2::Max => x.max(y),
                            F2::Atan2 => x.atan2(y),
                            F2::Pow => x.powf(y),
                            F2::SmoothSign => x / (x * x + y * y).sqrt(),
                        },
                        _ => f64::NAN,
                    };
                }
            }
        }
        st[0]
    }

    fn eval_checked(&self, vars: &[f64], params: &[f64]) -> Option<f64> {
        if self.depth > MAX_DEPTH {
            return None;
        }
        let v = self.eval(vars, params);
        v.is_finite().then_some(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn syms() -> (Vec<Symbol>, Vec<Symbol>) {
        let vars = vec![
            Symbol {
                name: "s".into(),
                dim: Dimension::LENGTH,
            },
            Symbol {
                name: "v".into(),
                dim: Dimension::VELOCITY,
            },
            Symbol {
                name: "p2".into(),
                dim: Dimension::PRESSURE,
            },
            Symbol {
                name: "t".into(),
                dim: Dimension::TIME,
            },
        ];
        let params = vec![
            Symbol {
                name: "k".into(),
                dim: Dimension::FORCE,
            },
            Symbol {
                name: "s0".into(),
                dim: Dimension::LENGTH,
            },
            Symbol {
                name: "w".into(),
                dim: Dimension::LENGTH,
            },
            Symbol {
                name: "c".into(),
                dim: Dimension::FORCE.div(Dimension::PRESSURE),
            },
        ];
        (vars, params)
    }

    #[test]
    fn evaluates_a_scored_rod_force_as_written_by_hand() {
        let (v, p) = syms();
        let prog = compile_as("-k * sign(v) * exp(-((s - s0) / w)^2)", &v, &p, Dimension::FORCE).unwrap();
        let (s, vel) = (0.52f64, 0.1);
        let (k, s0, w) = (80.0f64, 0.5f64, 0.05f64);
        let want = -k * 1.0 * (-((s - s0) / w).powi(2)).exp();
        let got = prog.eval(&[s, vel, 6e5, 1.0], &[k, s0, w, 0.0]);
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        // Reversed motion reverses the force; at rest it is zero (sign(0) = 0).
        assert!((prog.eval(&[s, -vel, 6e5, 1.0], &[k, s0, w, 0.0]) + want).abs() < 1e-12);
        assert_eq!(prog.eval(&[s, 0.0, 6e5, 1.0], &[k, s0, w, 0.0]), 0.0);
    }

    #[test]
    fn dimensions_are_checked() {
        let (v, p) = syms();
        // Pressure-dependent friction: c·p2 is a force.
        assert!(compile_as("-c * p2 * sign(v)", &v, &p, Dimension::FORCE).is_ok());
        // Adding a force and a pressure is refused, naming both.
        let e = compile_as("k + p2", &v, &p, Dimension::FORCE).unwrap_err();
        assert!(e.message.contains("N against Pa"), "{e}");
        assert_eq!(e.column, 3);
        // A force where a flow is needed.
        let e = compile_as("k", &v, &p, Dimension::FLOW).unwrap_err();
        assert!(e.message.contains("a m^3/s is needed"), "{e}");
        // exp of a length.
        let e = compile_as("k * exp(s)", &v, &p, Dimension::FORCE).unwrap_err();
        assert!(e.message.contains("dimensionless argument"), "{e}");
        // A bare number compared with a velocity, and the fix with a unit.
        let e = compile("if(v > 0.01, k, 0)", &v, &p).unwrap_err();
        assert!(e.message.contains("0.01[m/s]"), "{e}");
        let ok = compile_as("if(v > 10[mm/s], k, 0)", &v, &p, Dimension::FORCE).unwrap();
        assert_eq!(ok.eval(&[0.0, 0.011, 0.0, 0.0], &[5.0, 0.0, 0.0, 0.0]), 5.0);
        assert_eq!(ok.eval(&[0.0, 0.009, 0.0, 0.0], &[5.0, 0.0, 0.0, 0.0]), 0.0);
        // sqrt of a pressure is a half-integer dimension; times an orifice coefficient, a flow.
        let vars = vec![Symbol {
            name: "dp".into(),
            dim: Dimension::PRESSURE,
        }];
        let pars = vec![Symbol {
            name: "ko".into(),
            dim: parse_unit("m^3/(s*Pa^0.5)").unwrap().1,
        }];
        let q = compile_as("ko * sqrt(abs(dp)) * sign(dp)", &vars, &pars, Dimension::FLOW).unwrap();
        assert!((q.eval(&[-4e4], &[1e-5]) + 1e-5 * 200.0).abs() < 1e-15);
    }

    #[test]
    fn errors_name_what_and_where() {
        let (v, p) = syms();
        let e = compile("k * sgn(v)", &v, &p).unwrap_err();
        assert!(e.message.contains("unknown function 'sgn'") && e.column == 5, "{e}");
        let e = compile("k * vel", &v, &p).unwrap_err();
        assert!(e.message.contains("unknown variable 'vel'") && e.column == 5, "{e}");
        assert!(e.message.contains("s, v, p2, t"), "lists the known names: {e}");
        let e = compile("k * (s - s0", &v, &p).unwrap_err();
        assert!(e.message.contains("expected ')'"), "{e}");
        let e = compile("k * $", &v, &p).unwrap_err();
        assert!(e.message.contains("unexpected character '$'") && e.column == 5, "{e}");
        let e = compile("max(k)", &v, &p).unwrap_err();
        assert!(e.message.contains("takes 2 argument"), "{e}");
        let e = compile("v > 0", &v, &p).unwrap_err();
        assert!(e.message.contains("condition"), "{e}");
        let e = compile("k * 3[furlong]", &v, &p).unwrap_err();
        assert!(e.message.contains("unknown unit 'furlong'"), "{e}");
        let e = compile("s ^ w", &v, &p).unwrap_err();
        assert!(e.message.contains("dimensionless"), "{e}");
        let e = compile("", &v, &p).unwrap_err();
        assert!(e.message.contains("ends too early"), "{e}");
        let deep = format!("{}k{}", "(k+".repeat(40), ")".repeat(40));
        assert!(compile(&deep, &v, &p).unwrap_err().message.contains("nests deeper"));
        // Wide but shallow: the evaluation stack bound holds too.
        let wide = format!("{}k{}", "k+(".repeat(20), ")".repeat(20));
        assert!(compile(&wide, &v, &p).is_ok());
        let nasty = "(".repeat(100_000);
        assert!(compile(&nasty, &v, &p).is_err(), "no stack overflow");
    }

    #[test]
    fn logic_and_branches() {
        let (v, p) = syms();
        let prog = compile_as(
            "if(s > s0 && v < 0 || !(t < 10[s]), k, -k) + clamp(c * p2, 0, k) + min(k, 0) * 0",
            &v,
            &p,
            Dimension::FORCE,
        )
        .unwrap();
        let par = [2.0, 0.5, 0.1, 1e-5];
        assert_eq!(prog.eval(&[0.6, -0.1, 0.0, 0.0], &par), 2.0);
        assert_eq!(prog.eval(&[0.4, -0.1, 0.0, 0.0], &par), -2.0);
        assert_eq!(prog.eval(&[0.4, 0.1, 0.0, 11.0], &par), 2.0);
        // clamp(1e-5 · 1e5 Pa = 1 N, 0, 2) adds 1 N.
        assert_eq!(prog.eval(&[0.4, 0.1, 1e5, 0.0], &par), -1.0);
    }

    #[test]
    fn constants_fold_and_integer_powers_are_exact() {
        let (v, p) = syms();
        let prog = compile_as("k * (2 * 3 + 1) * (s / s0)^2", &v, &p, Dimension::FORCE).unwrap();
        assert!(prog.len() <= 8, "folded: {prog:?}");
        assert_eq!(
            prog.eval(&[0.3, 0.0, 0.0, 0.0], &[1.0, 0.1, 0.0, 0.0]),
            7.0 * (0.3f64 / 0.1).powi(2)
        );
        assert!(prog.uses_var(0) && !prog.uses_var(1));
    }

    #[test]
    fn units_parse_to_si() {
        assert_eq!(parse_unit("bar").unwrap(), (1e5, Dimension::PRESSURE));
        let (f, d) = parse_unit("N*s/m").unwrap();
        assert_eq!((f, d), (1.0, Dimension::FORCE.div(Dimension::VELOCITY)));
        assert_eq!(parse_unit("N s/m").unwrap().1, d);
        assert_eq!(
            parse_unit("kN/m").unwrap(),
            (1e3, Dimension::FORCE.div(Dimension::LENGTH))
        );
        let (f, d) = parse_unit("L/min").unwrap();
        assert!((f - 1e-3 / 60.0).abs() < 1e-18 && d == Dimension::FLOW);
        assert_eq!(parse_unit("m3").unwrap().1, Dimension::VOLUME);
        assert_eq!(parse_unit("1").unwrap().1, Dimension::ONE);
        assert!(parse_unit("N/").is_err());
        assert!(parse_unit("parsec").unwrap_err().to_string().contains("unknown unit"));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        /// Any sequence of the grammar's tokens compiles or is an error with a column; the
        /// dimension of what compiles stays within ±MAX_EXPONENT (never wrapped).
        #[test]
        fn any_token_soup_compiles_or_errs(toks in proptest::collection::vec(0usize..24, 0..400)) {
            const T: [&str; 24] = [
                "s", "v", "k", "1", "2.5", "[N]", "[m/s]", "+", "-", "*", "/", "^", "(", ")", ",",
                "abs(", "sqrt(", "if(", "clamp(", "<", "&&", "!", "pi", "0",
            ];
            let src: String = toks.iter().map(|&i| T[i]).collect::<Vec<_>>().join(" ");
            let (vars, params) = syms();
            match compile(&src, &vars, &params) {
                Ok(p) => {
                    let d = p.dimension();
                    proptest::prop_assert!(d.0.iter().all(|e| i16::from(*e).abs() <= 2 * MAX_EXPONENT));
                }
                Err(e) => proptest::prop_assert!(e.column >= 1),
            }
        }

        /// Any unit text of unit names, operators, exponents and parentheses (nested at random
        /// depth, far beyond the limit too) parses within the exponent bound or is an error.
        #[test]
        fn any_unit_parses_within_bounds_or_errs(toks in proptest::collection::vec(0usize..12, 0..300), depth in 0usize..2000) {
            const T: [&str; 12] = ["m", "kg", "s", "N", "Pa", "*", "/", "^2", "^0.5", "^-3", " ", "bar"];
            let body: String = toks.iter().map(|&i| T[i]).collect();
            let text = format!("{}{body}{}", "(".repeat(depth), ")".repeat(depth));
            if let Ok((f, d)) = parse_unit(&text) {
                proptest::prop_assert!(depth <= MAX_UNIT_NESTING);
                proptest::prop_assert!(d.0.iter().all(|e| i16::from(*e).abs() <= 2 * MAX_EXPONENT));
                proptest::prop_assert!(!f.is_nan() || body.is_empty());
            }
        }
    }

    #[test]
    fn deep_or_long_texts_fail_on_a_small_stack() {
        // A sweep worker or an app job: 256 KiB of stack must be enough for any text.
        let h = std::thread::Builder::new()
            .stack_size(256 * 1024)
            .spawn(|| {
                let (vars, params) = syms();
                let deep = format!("{}s{}", "(".repeat(100_000), ")".repeat(100_000));
                let long = format!("s{}", " + s".repeat(100_000));
                let unit = format!("{}N{}", "(".repeat(100_000), ")".repeat(100_000));
                (
                    compile(&deep, &vars, &params).is_err(),
                    compile(&long, &vars, &params).is_err(),
                    parse_unit(&unit).is_err(),
                    compile(&format!("s{}", "*s".repeat(60)), &vars, &params).is_err(),
                )
            })
            .expect("spawn");
        assert_eq!(h.join().expect("no overflow"), (true, true, true, true));
    }

    #[test]
    fn a_tower_of_powers_compiles_in_linear_time() {
        // Each level's constant overflows, so nothing folds: the tower reaches the compiler
        // whole. 30 levels (within the 32 stack slots a program may use) would take 2^30
        // steps if each compiled its exponent twice.
        let (vars, params) = syms();
        let tower = vec!["6666"; 30].join("^");
        let p = compile(&tower, &vars, &params).expect("a number");
        assert!(p.eval(&[0.0; 4], &[0.0; 4]).is_infinite());
        let p = compile("s^2 * v^(1+2)", &vars, &params).expect("powers");
        assert_eq!(p.eval(&[3.0, 2.0, 0.0, 0.0], &[0.0; 4]), 72.0);
    }

    #[test]
    fn a_character_wider_than_a_byte_is_named_not_sliced() {
        let (vars, params) = syms();
        for text in [
            "\u{fffd}\u{fffd} 0.5[m]",
            "s \u{2212} 1[m]",
            "k\u{b7}v",
            "s + \u{1f30a}",
            "é",
        ] {
            let e = compile(text, &vars, &params).expect_err(text).to_string();
            assert!(e.contains("unexpected character"), "{text}: {e}");
        }
    }
}
