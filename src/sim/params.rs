//! Parameter specifications: SI unit, bounds, description and thesis default.
//!
//! Every parameter of the core and of each effect is described by a [`ParamSpec`]. Values are
//! stored in SI units inside crowntwin; a model file may give a value as a bare number (taken
//! in the parameter's SI unit) or as a string with a unit (`"6 bar"`, `"350 N"`), which is
//! converted if its dimension matches and refused otherwise.

use crate::sim::expr::{self, Dimension, UnitError};
use std::fmt;

/// Physical dimension of a parameter, used to check units written in model files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dim {
    /// Dimensionless.
    One,
    /// Force, N.
    Force,
    /// Pressure, Pa.
    Pressure,
    /// Length, m.
    Length,
    /// Velocity, m/s.
    Velocity,
    /// Mass, kg.
    Mass,
    /// Time, s.
    Time,
    /// Volume, m³.
    Volume,
    /// Area, m².
    Area,
    /// Stiffness, N/m.
    Stiffness,
    /// Damping, N·s/m.
    Damping,
    /// Force per pressure, N/Pa.
    ForcePerPressure,
    /// Force rate, N/s.
    ForceRate,
    /// Orifice coefficient, m³/(s·√Pa).
    OrificeCoefficient,
    /// Angle, rad.
    Angle,
}

impl Dim {
    /// The SI unit written after values of this dimension.
    pub fn si_unit(self) -> &'static str {
        match self {
            Dim::One => "1",
            Dim::Force => "N",
            Dim::Pressure => "Pa",
            Dim::Length => "m",
            Dim::Velocity => "m/s",
            Dim::Mass => "kg",
            Dim::Time => "s",
            Dim::Volume => "m^3",
            Dim::Area => "m^2",
            Dim::Stiffness => "N/m",
            Dim::Damping => "N*s/m",
            Dim::ForcePerPressure => "N/Pa",
            Dim::ForceRate => "N/s",
            Dim::OrificeCoefficient => "m^3/(s*Pa^0.5)",
            Dim::Angle => "rad",
        }
    }

    /// The dimension in the unit grammar of [`expr::parse_unit`], the one table of units.
    /// An angle is dimensionless there (radians), like a ratio; [`Dim::to_si`] tells the two
    /// apart by the unit's spelling.
    pub fn dimension(self) -> Dimension {
        match self {
            Dim::One | Dim::Angle => Dimension::ONE,
            Dim::Force => Dimension::FORCE,
            Dim::Pressure => Dimension::PRESSURE,
            Dim::Length => Dimension::LENGTH,
            Dim::Velocity => Dimension::VELOCITY,
            Dim::Mass => Dimension::MASS,
            Dim::Time => Dimension::TIME,
            Dim::Volume => Dimension::VOLUME,
            Dim::Area | Dim::ForcePerPressure => Dimension::LENGTH.mul(Dimension::LENGTH),
            Dim::Stiffness => Dimension::FORCE.div(Dimension::LENGTH),
            Dim::Damping => Dimension::FORCE.div(Dimension::VELOCITY),
            Dim::ForceRate => Dimension::FORCE.div(Dimension::TIME),
            Dim::OrificeCoefficient => Dimension::FLOW.div(Dimension::PRESSURE.powf(0.5).expect("√Pa")),
        }
    }

    /// The dimension in words, for messages.
    pub fn name(self) -> &'static str {
        match self {
            Dim::One => "a plain ratio",
            Dim::Force => "a force",
            Dim::Pressure => "a pressure",
            Dim::Length => "a length",
            Dim::Velocity => "a velocity",
            Dim::Mass => "a mass",
            Dim::Time => "a time",
            Dim::Volume => "a volume",
            Dim::Area => "an area",
            Dim::Stiffness => "a stiffness",
            Dim::Damping => "a damping",
            Dim::ForcePerPressure => "a force per pressure",
            Dim::ForceRate => "a force rate",
            Dim::OrificeCoefficient => "an orifice coefficient",
            Dim::Angle => "an angle",
        }
    }

    /// A few spellings of this dimension's units, for messages and the HMI (every one parses
    /// to this dimension: a test holds them to it). Any other spelling of the grammar works too.
    pub fn examples(self) -> &'static [&'static str] {
        match self {
            Dim::One => &["1", "-"],
            Dim::Force => &["N", "kN"],
            Dim::Pressure => &["Pa", "kPa", "bar", "mbar", "MPa"],
            Dim::Length => &["m", "mm", "cm"],
            Dim::Velocity => &["m/s", "mm/s"],
            Dim::Mass => &["kg", "g"],
            Dim::Time => &["s", "ms", "min", "h"],
            Dim::Volume => &["m^3", "m3", "L"],
            Dim::Area => &["m^2", "m2", "mm^2", "cm^2"],
            Dim::Stiffness => &["N/m", "kN/m", "N/mm"],
            Dim::Damping => &["N*s/m", "Ns/m", "kN*s/m"],
            Dim::ForcePerPressure => &["N/Pa", "N/bar"],
            Dim::ForceRate => &["N/s", "N/min"],
            Dim::OrificeCoefficient => &["m^3/(s*Pa^0.5)", "m3/s/sqrt(Pa)"],
            Dim::Angle => &["rad", "deg"],
        }
    }

    /// Converts `value unit` to SI: the unit is read by [`expr::parse_unit`]'s grammar and must
    /// have this dimension. The empty unit is dimensionless.
    ///
    /// Angle and ratio: both are dimensionless, but an angle unit (`rad`, `deg`) is refused for
    /// a [`Dim::One`] parameter (`"2 deg"` for an exponent would silently mean 0.035), while a
    /// [`Dim::Angle`] parameter takes any dimensionless unit (`1` = 1 rad).
    pub fn to_si(self, value: f64, unit: &str) -> Result<f64, UnitError> {
        let unit = unit.trim();
        let expected = || format!("{} ({})", self.name(), self.si_unit());
        let u = expr::Unit::parse(unit).map_err(|cause| UnitError::NotParsed {
            cause: Box::new(cause),
            expected: expected(),
            examples: self.examples(),
        })?;
        if u.dim != self.dimension() {
            return Err(UnitError::Mismatch {
                text: unit.to_string(),
                found: u.dim,
                expected: expected(),
                examples: self.examples(),
            });
        }
        if self == Dim::One && u.angle {
            return Err(UnitError::AngleForRatio { text: unit.to_string() });
        }
        Ok(value * u.factor)
    }
}

/// A setting outside its range: the key, the value and the range allowed (scene files, sea
/// states, safety limits).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value} must be in {allowed}")]
pub struct BoundError {
    /// Dotted key (`wave.tp_s`).
    pub key: String,
    /// The value as written.
    pub value: String,
    /// The range allowed, with its unit and, where it helps, why (`[1, 60] s`).
    pub allowed: String,
}

impl BoundError {
    /// `key = value` is outside `allowed`.
    pub fn new(key: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> BoundError {
        BoundError {
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// The same error with its key inside `section` (`controller.safety` + `hold_s`).
    pub fn within(mut self, section: &str) -> BoundError {
        self.key = format!("{section}.{}", self.key);
        self
    }
}

/// A value a parameter cannot take.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValueError {
    /// Not a finite number.
    #[error("value {value} is not a finite number")]
    NotFinite {
        /// The value.
        value: f64,
    },
    /// Outside the parameter's bounds (all in `unit`).
    #[error("value {value} {unit} is outside the allowed range [{min}, {max}] {unit}")]
    OutOfRange {
        /// The value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// The unit of the three.
        unit: String,
    },
    /// Outside a custom parameter's bounds (all in the unit its file gives).
    #[error("value {value} {unit} is outside [{min}, {max}] {unit}")]
    Outside {
        /// The value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// The file's unit of the three.
        unit: String,
    },
}

/// Description of one parameter.
#[derive(Debug, Clone, Copy)]
pub struct ParamSpec {
    /// Key in the model file, unique within its section.
    pub key: &'static str,
    /// Physical dimension (gives the SI unit).
    pub dim: Dim,
    /// Lower bound, SI.
    pub min: f64,
    /// Upper bound, SI.
    pub max: f64,
    /// Default value, SI (the thesis value where the thesis gives one).
    pub default: f64,
    /// Where the default comes from (thesis table/equation, or the argument for it).
    pub source: &'static str,
    /// What the parameter means.
    pub description: &'static str,
}

impl ParamSpec {
    /// The SI unit of this parameter.
    pub fn unit(&self) -> &'static str {
        self.dim.si_unit()
    }

    /// Checks a value against the bounds.
    pub fn check(&self, v: f64) -> Result<(), ValueError> {
        if !v.is_finite() {
            return Err(ValueError::NotFinite { value: v });
        }
        if v < self.min || v > self.max {
            return Err(ValueError::OutOfRange {
                value: v,
                min: self.min,
                max: self.max,
                unit: self.unit().to_string(),
            });
        }
        Ok(())
    }
}

impl fmt::Display for ParamSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} [{}] in [{}, {}], default {} ({}): {}",
            self.key,
            self.unit(),
            self.min,
            self.max,
            self.default,
            self.source,
            self.description
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Dim; 15] = [
        Dim::One,
        Dim::Force,
        Dim::Pressure,
        Dim::Length,
        Dim::Velocity,
        Dim::Mass,
        Dim::Time,
        Dim::Volume,
        Dim::Area,
        Dim::Stiffness,
        Dim::Damping,
        Dim::ForcePerPressure,
        Dim::ForceRate,
        Dim::OrificeCoefficient,
        Dim::Angle,
    ];

    /// The spellings each dimension accepted with a per-dimension list of its own, before the
    /// unit grammar read them all, with the factors that list gave.
    fn former_lists(d: Dim) -> &'static [(&'static str, f64)] {
        match d {
            Dim::One => &[("1", 1.0), ("", 1.0), ("-", 1.0)],
            Dim::Force => &[("N", 1.0), ("kN", 1e3)],
            Dim::Pressure => &[("Pa", 1.0), ("kPa", 1e3), ("bar", 1e5), ("mbar", 1e2), ("MPa", 1e6)],
            Dim::Length => &[("m", 1.0), ("mm", 1e-3), ("cm", 1e-2)],
            Dim::Velocity => &[("m/s", 1.0), ("mm/s", 1e-3)],
            Dim::Mass => &[("kg", 1.0), ("g", 1e-3)],
            Dim::Time => &[("s", 1.0), ("ms", 1e-3), ("min", 60.0), ("h", 3600.0)],
            Dim::Volume => &[("m^3", 1.0), ("m3", 1.0), ("L", 1e-3), ("l", 1e-3)],
            Dim::Area => &[("m^2", 1.0), ("m2", 1.0), ("mm^2", 1e-6), ("cm^2", 1e-4)],
            Dim::Stiffness => &[("N/m", 1.0), ("kN/m", 1e3), ("N/mm", 1e3), ("MN/m", 1e6)],
            Dim::Damping => &[("N*s/m", 1.0), ("Ns/m", 1.0), ("N s/m", 1.0), ("kN*s/m", 1e3)],
            Dim::ForcePerPressure => &[("N/Pa", 1.0), ("N/bar", 1e-5)],
            Dim::ForceRate => &[("N/s", 1.0), ("N/min", 1.0 / 60.0), ("N/h", 1.0 / 3600.0)],
            Dim::OrificeCoefficient => &[("m^3/(s*Pa^0.5)", 1.0), ("m3/s/sqrt(Pa)", 1.0)],
            Dim::Angle => &[("rad", 1.0), ("deg", std::f64::consts::PI / 180.0)],
        }
    }

    #[test]
    fn every_former_spelling_converts_with_its_former_factor() {
        for d in ALL {
            for &(unit, factor) in former_lists(d) {
                let si = d.to_si(2.5, unit).unwrap_or_else(|e| panic!("{d:?} '{unit}': {e}"));
                let want = 2.5 * factor;
                // The grammar multiplies prefixes and powers (mm^2 = 1e-3², N/bar = 1/1e5):
                // the same factor to within a few rounding steps.
                assert!(
                    (si - want).abs() <= 4.0 * f64::EPSILON * want.abs(),
                    "{d:?} '{unit}': {si} vs {want}"
                );
            }
        }
    }

    #[test]
    fn examples_are_units_of_their_dimension() {
        for d in ALL {
            assert!(!d.examples().is_empty());
            for u in d.examples().iter().chain([&d.si_unit()]) {
                assert!(d.to_si(1.0, u).is_ok(), "{d:?} '{u}'");
            }
        }
    }

    #[test]
    fn compound_units_of_the_grammar_are_accepted() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(Dim::Damping.to_si(2.0, "kN s/m").unwrap(), 2e3));
        assert!(close(Dim::Damping.to_si(2.0, "kNs/m").unwrap(), 2e3));
        assert!(close(Dim::Stiffness.to_si(3.0, "kN/mm").unwrap(), 3e6));
        assert!(close(Dim::Velocity.to_si(6.0, "m/min").unwrap(), 0.1));
        assert!(close(Dim::ForcePerPressure.to_si(1.0, "m^2").unwrap(), 1.0));
        assert!(close(
            Dim::OrificeCoefficient.to_si(1.0, "L/min/sqrt(bar)").unwrap(),
            1e-3 / 60.0 / 1e5f64.sqrt()
        ));
        assert!(close(Dim::One.to_si(5.0, "mm/m").unwrap(), 5e-3));
    }

    #[test]
    fn a_wrong_unit_names_the_expected_dimension_and_examples() {
        let e = Dim::Pressure.to_si(6.0, "kN").unwrap_err();
        assert!(matches!(e, UnitError::Mismatch { .. }), "{e:?}");
        let m = e.to_string();
        assert!(
            m.contains("'kN'") && m.contains("a pressure (Pa)") && m.contains("bar"),
            "{m}"
        );
        let m = Dim::Length.to_si(1.0, "parsec").unwrap_err().to_string();
        assert!(
            m.contains("unknown unit 'parsec'") && m.contains("a length (m)") && m.contains("mm"),
            "{m}"
        );
        let m = Dim::Damping.to_si(1.0, "N/").unwrap_err().to_string();
        assert!(m.contains("column 3") && m.contains("N*s/m"), "{m}");
    }

    #[test]
    fn an_angle_is_not_a_ratio_but_a_ratio_may_be_an_angle() {
        for u in ["deg", "rad", "deg/s*s"] {
            let e = Dim::One.to_si(2.0, u).unwrap_err();
            assert!(matches!(e, UnitError::AngleForRatio { .. }), "{u}: {e:?}");
        }
        assert_eq!(Dim::Angle.to_si(2.0, "1").unwrap(), 2.0);
        assert_eq!(Dim::Angle.to_si(180.0, "deg").unwrap(), std::f64::consts::PI);
        assert!(Dim::Angle.to_si(1.0, "m").is_err());
    }
}
