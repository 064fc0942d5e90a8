//! Parameter specifications: SI unit, bounds, description and thesis default.
//!
//! Every parameter of the core and of each effect is described by a [`ParamSpec`]. Values are
//! stored in SI units inside crowntwin; a model file may give a value as a bare number (taken
//! in the parameter's SI unit) or as a string with a unit (`"6 bar"`, `"350 N"`), which is
//! converted if its dimension matches and refused otherwise.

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

    /// Units accepted for this dimension with their factor to SI.
    fn units(self) -> &'static [(&'static str, f64)] {
        match self {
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

    /// Converts `value unit` to SI, or says which units this dimension accepts.
    pub fn to_si(self, value: f64, unit: &str) -> Result<f64, String> {
        let unit = unit.trim();
        for (u, f) in self.units() {
            if *u == unit {
                return Ok(value * f);
            }
        }
        let accepted: Vec<&str> = self.units().iter().map(|(u, _)| *u).filter(|u| !u.is_empty()).collect();
        Err(format!(
            "unit '{unit}' is not a unit of this parameter (accepted: {})",
            accepted.join(", ")
        ))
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
