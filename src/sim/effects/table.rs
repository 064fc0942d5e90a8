//! Table terms: a custom effect whose value is a grid of numbers over one or two named states,
//! interpolated — a shape without a formula. Its values are the term's parameters (fittable,
//! editable, written back like any custom parameter).
//!
//! ```toml
//! [[custom]]
//! name = "seal_by_direction"
//! kind = "force"                        # force | flow | sensor, as an expression term
//! description = "drag on extension only"
//! [custom.table]
//! over = ["v"]                          # one or two states (state::STATE_VARS, or dp = p2 − p1)
//! interpolation = "linear"              # linear | cubic
//! unit = "N"                            # unit of the values (N, m^3/s, or the channel's)
//! grid = { v = [-0.3, -0.05, 0.0, 0.05, 0.3] }   # strictly increasing, SI unless grid_units
//! grid_units = { v = "m/s" }            # optional
//! values = [0, 0, 0, -50, -300]         # 2-D: one row per point of the first state
//! min = -5000                           # optional bounds of every value, in `unit`
//! max = 5000
//! ```
//!
//! Meaning and sign convention (docs/rig.md §3 and §6, as `custom`'s expression terms):
//! - **force**: the table's value is a force on the crown block, N, **positive up**; a drag
//!   opposing extension (v > 0) has negative values at v > 0.
//! - **flow**: a volume flow into the cylinders' fluid node, m³/s, positive in.
//! - **sensor**: the table holds the reading's *deviation* from the truth: the channel reads
//!   y = x + T(state) (in the channel's SI unit), so an all-zero table reads the truth. Its
//!   axes may be `x` (the channel's truth) or any state.
//!
//! Interpolation (argued): `linear` is the tensor product of degree-1 B-splines (hat
//! functions) on the grid — continuous, no overshoot between points, each value moving the
//! function only between its neighbours; `cubic` is the tensor product of cubic Hermite pieces
//! whose slopes are the three-point finite differences of the values (Catmull–Rom on a
//! non-uniform grid): C¹, it passes through every value, and its slope is local (four values per
//! axis), so it stays linear in the values. Both are linear in the values: the term's value is
//! Σ w_k(state)·c_k, which is what lets a fit treat the values as parameters and an uncertainty
//! propagate as wᵀ C w. Outside the grid the edge value is held (no extrapolation of a slope).

use crate::sim::expr::{self, Dimension, UnitError};

/// The derived state a table may read besides `state::STATE_VARS`: the pressure difference
/// across the accumulator line, p2 − p1, Pa.
pub const DP: &str = "dp";
/// Index used for [`DP`] (past the state values).
const DP_INDEX: usize = usize::MAX;

/// How a table is interpolated between its grid points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Piecewise linear along each axis (bilinear over two).
    Linear,
    /// Cubic Hermite with three-point slopes along each axis.
    Cubic,
}

impl Interpolation {
    /// The word in model files.
    pub fn as_str(self) -> &'static str {
        match self {
            Interpolation::Linear => "linear",
            Interpolation::Cubic => "cubic",
        }
    }
}

/// One axis of a table.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The state's name (`s`, `v`, `p2`, `x`, `dp`, …).
    pub state: String,
    /// Index into the state values (state::var), or the derived `dp`.
    index: usize,
    /// Grid points, SI, strictly increasing.
    pub grid: Vec<f64>,
    /// The unit the grid is written in (the state's SI unit unless `grid_units` gives one).
    pub unit: String,
    /// Factor from that unit to SI.
    pub factor: f64,
}

impl Axis {
    /// The state's value in `vars`.
    #[inline]
    fn read(&self, vars: &[f64; super::state::var::N]) -> f64 {
        use super::state::var;
        if self.index == DP_INDEX {
            vars[var::P2] - vars[var::P1]
        } else {
            vars[self.index]
        }
    }

    /// Interpolation weights of a point on this axis: up to four (grid index, weight) pairs.
    pub fn weights(&self, x: f64, interp: Interpolation) -> ([(usize, f64); 4], usize) {
        let g = &self.grid;
        let n = g.len();
        let mut out = [(0usize, 0.0f64); 4];
        if n == 1 || !(x > g[0]) {
            out[0] = (0, 1.0);
            return (out, 1);
        }
        if x >= g[n - 1] {
            out[0] = (n - 1, 1.0);
            return (out, 1);
        }
        let i = g.partition_point(|&q| q <= x) - 1;
        let h = g[i + 1] - g[i];
        let u = (x - g[i]) / h;
        match interp {
            Interpolation::Linear => {
                out[0] = (i, 1.0 - u);
                out[1] = (i + 1, u);
                (out, 2)
            }
            Interpolation::Cubic => {
                // Hermite basis on [g_i, g_{i+1}] with slopes m_i, m_{i+1} linear in the values.
                let (h00, h10, h01, h11) = (
                    2.0 * u * u * u - 3.0 * u * u + 1.0,
                    u * u * u - 2.0 * u * u + u,
                    -2.0 * u * u * u + 3.0 * u * u,
                    u * u * u - u * u,
                );
                let mut w = [0.0f64; 4]; // over indices i-1, i, i+1, i+2
                w[1] += h00;
                w[2] += h01;
                // Slope at a grid point j as weights over j-1, j, j+1 (one-sided at the ends).
                let slope = |j: usize| -> [(isize, f64); 3] {
                    if j == 0 {
                        let d = g[1] - g[0];
                        [(0, -1.0 / d), (1, 1.0 / d), (0, 0.0)]
                    } else if j == n - 1 {
                        let d = g[j] - g[j - 1];
                        [(-1, -1.0 / d), (0, 1.0 / d), (0, 0.0)]
                    } else {
                        let (a, b) = (g[j] - g[j - 1], g[j + 1] - g[j]);
                        // m = (b·Δ₋/a + a·Δ₊/b)/(a + b), Δ₋ = y_j − y_{j−1}, Δ₊ = y_{j+1} − y_j.
                        let s = a + b;
                        [(-1, -b / (a * s)), (0, b / (a * s) - a / (b * s)), (1, a / (b * s))]
                    }
                };
                for (base, hk) in [(i, h10 * h), (i + 1, h11 * h)] {
                    for (off, c) in slope(base) {
                        let j = base as isize + off - (i as isize - 1);
                        w[j as usize] += hk * c;
                    }
                }
                let mut k = 0;
                for (slot, wj) in w.iter().enumerate() {
                    let j = i as isize - 1 + slot as isize;
                    if *wj != 0.0 && j >= 0 && (j as usize) < n {
                        out[k] = (j as usize, *wj);
                        k += 1;
                    }
                }
                (out, k)
            }
        }
    }
}

/// A table term's grid and interpolation (its values are the custom effect's parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// One or two axes.
    pub axes: Vec<Axis>,
    /// How it is interpolated.
    pub interpolation: Interpolation,
    /// For grid point k (row-major over the axes), the index of its value among the effect's
    /// parameters.
    pub slots: Vec<usize>,
}

/// Name of the parameter holding grid point `idx` (one index per axis).
pub fn value_name(idx: &[usize]) -> String {
    match idx {
        [i] => format!("c{i}"),
        [i, j] => format!("c{i}_{j}"),
        _ => unreachable!("tables have one or two axes"),
    }
}

impl Table {
    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.grid.len()).product()
    }

    /// Whether it has no point (never, for a table that was built).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of a grid point.
    pub fn flat(&self, idx: &[usize]) -> usize {
        match idx {
            [i] => *i,
            [i, j] => i * self.axes[1].grid.len() + j,
            _ => 0,
        }
    }

    /// Interpolation weights at a state: (grid point, weight) pairs, row-major.
    pub fn weights_at(&self, point: &[f64]) -> Vec<(usize, f64)> {
        let (w0, n0) = self.axes[0].weights(point[0], self.interpolation);
        if self.axes.len() == 1 {
            return w0[..n0].to_vec();
        }
        let (w1, n1) = self.axes[1].weights(point[1], self.interpolation);
        let m = self.axes[1].grid.len();
        let mut v = Vec::with_capacity(n0 * n1);
        for &(i, a) in &w0[..n0] {
            for &(j, b) in &w1[..n1] {
                v.push((i * m + j, a * b));
            }
        }
        v
    }

    /// The table's value at the state `vars`, its grid values read through `slots` from `params`.
    #[inline]
    pub fn eval(&self, vars: &[f64; super::state::var::N], params: &[f64]) -> f64 {
        let x0 = self.axes[0].read(vars);
        let (w0, n0) = self.axes[0].weights(x0, self.interpolation);
        if self.axes.len() == 1 {
            return w0[..n0].iter().map(|&(i, w)| w * params[self.slots[i]]).sum();
        }
        let x1 = self.axes[1].read(vars);
        let (w1, n1) = self.axes[1].weights(x1, self.interpolation);
        let m = self.axes[1].grid.len();
        let mut s = 0.0;
        for &(i, a) in &w0[..n0] {
            for &(j, b) in &w1[..n1] {
                s += a * b * params[self.slots[i * m + j]];
            }
        }
        s
    }

    /// The states the table reads, as written in an expression's place ("table(s, v)").
    pub fn signature(&self) -> String {
        let names: Vec<&str> = self.axes.iter().map(|a| a.state.as_str()).collect();
        format!("table({})", names.join(", "))
    }
}

/// What the table's definition says, before it becomes parameters: the axes, interpolation,
/// the values (SI, row-major), the values' unit, factor and dimension and their bounds (SI).
#[derive(Debug, Clone)]
pub struct TableSpec {
    /// Axes.
    pub axes: Vec<Axis>,
    /// Interpolation.
    pub interpolation: Interpolation,
    /// Values, SI, row-major over the axes.
    pub values: Vec<f64>,
    /// Unit of the values as written.
    pub unit: String,
    /// Its factor to SI.
    pub factor: f64,
    /// Its dimension.
    pub dim: Dimension,
    /// Bounds of every value, SI.
    pub min: f64,
    /// Upper bound, SI.
    pub max: f64,
}

/// Why an axis of a table cannot be built; each names the state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AxisError {
    /// `x` outside a sensor term.
    #[error("'x' (the true channel value) exists only in sensor terms")]
    TruthOutsideSensor,
    /// A name that is no state a term reads.
    #[error("unknown state '{state}' (known: {})", known.join(", "))]
    UnknownState {
        /// The name as given.
        state: String,
        /// The states a term of this kind reads.
        known: Vec<&'static str>,
    },
    /// The grid's unit does not parse (printed, not returned as the source).
    #[error("{0}")]
    Unit(UnitError),
    /// The grid's unit is not of the state's dimension.
    #[error("unit '{unit}' is not a unit of {state}")]
    WrongUnit {
        /// The unit.
        unit: String,
        /// The state.
        state: String,
    },
    /// Fewer than two grid points.
    #[error("the grid of {state} needs at least two points (it has {points})")]
    TooFewPoints {
        /// The state.
        state: String,
        /// The points given.
        points: usize,
    },
    /// A grid point that is not a finite number.
    #[error("point {point} of the grid of {state} is not a finite number")]
    NotFinite {
        /// The state.
        state: String,
        /// 1-based point.
        point: usize,
    },
    /// A grid that does not increase.
    #[error("the grid of {state} must be strictly increasing (point {} is not above point {point})", point + 1)]
    NotIncreasing {
        /// The state.
        state: String,
        /// 1-based point the next one is not above.
        point: usize,
    },
}

/// Builds an axis over a named state (checked against the states a term of this kind reads).
/// `truth` is the dimension of a sensor term's `x` (None for forces and flows).
pub fn axis(state: &str, grid: Vec<f64>, unit: Option<&str>, truth: Option<Dimension>) -> Result<Axis, AxisError> {
    use super::state::STATE_VARS;
    let sensor = truth.is_some();
    let (index, dim) = if state == DP {
        (DP_INDEX, Dimension::PRESSURE)
    } else {
        match STATE_VARS.iter().position(|v| v.name == state) {
            Some(i) if STATE_VARS[i].name == "x" => match truth {
                Some(d) => (i, d),
                None => return Err(AxisError::TruthOutsideSensor),
            },
            Some(i) => (i, STATE_VARS[i].dim),
            None => {
                let known: Vec<&'static str> = STATE_VARS
                    .iter()
                    .map(|v| v.name)
                    .filter(|n| sensor || *n != "x")
                    .chain([DP])
                    .collect();
                return Err(AxisError::UnknownState {
                    state: state.to_string(),
                    known,
                });
            }
        }
    };
    let (factor, unit) = match unit {
        Some(u) => {
            let (f, d) = expr::parse_unit(u).map_err(AxisError::Unit)?;
            if d != dim {
                return Err(AxisError::WrongUnit {
                    unit: u.to_string(),
                    state: state.to_string(),
                });
            }
            (f, u.to_string())
        }
        None => (1.0, String::new()),
    };
    if grid.len() < 2 {
        return Err(AxisError::TooFewPoints {
            state: state.to_string(),
            points: grid.len(),
        });
    }
    let grid: Vec<f64> = grid.into_iter().map(|g| g * factor).collect();
    if let Some(k) = grid.iter().position(|g| !g.is_finite()) {
        return Err(AxisError::NotFinite {
            state: state.to_string(),
            point: k + 1,
        });
    }
    if let Some(k) = grid.windows(2).position(|w| w[1] <= w[0]) {
        return Err(AxisError::NotIncreasing {
            state: state.to_string(),
            point: k + 1,
        });
    }
    Ok(Axis {
        state: state.to_string(),
        index,
        grid,
        unit,
        factor,
    })
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn numbers(v: &toml::Value, what: &str) -> Result<Vec<f64>, String> {
    let a = v
        .as_array()
        .ok_or_else(|| format!("{what} must be an array of numbers"))?;
    a.iter()
        .enumerate()
        .map(|(i, x)| number(x).ok_or_else(|| format!("{what}: item {} is not a number", i + 1)))
        .collect()
}

/// Reads a `[custom.table]`; `want` is the dimension of the term's kind (for a sensor, the
/// channel's, which is also `truth`, the dimension of its `x`). Errors name the key (`table.grid.v`, `table.values[2]`).
pub fn from_toml(t: &toml::Table, want: Dimension, truth: Option<Dimension>) -> Result<TableSpec, (String, String)> {
    let err = |k: &str, m: String| (format!("table.{k}"), m);
    for k in t.keys() {
        if ![
            "over",
            "interpolation",
            "unit",
            "grid",
            "grid_units",
            "values",
            "min",
            "max",
        ]
        .contains(&k.as_str())
        {
            return Err(err(
                k,
                "unknown key (expected over, interpolation, unit, grid, grid_units, values, min, max)".into(),
            ));
        }
    }
    let over: Vec<String> = match t.get("over") {
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|x| x.as_str().map(str::to_string))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| err("over", "must be an array of state names".into()))?,
        Some(toml::Value::String(s)) => vec![s.clone()],
        Some(_) => return Err(err("over", "must be an array of state names".into())),
        None => {
            return Err(err(
                "over",
                "missing (one or two state names, e.g. [\"s\", \"v\"])".into(),
            ));
        }
    };
    if over.is_empty() || over.len() > 2 {
        return Err(err(
            "over",
            format!("names {} states; a table has one or two", over.len()),
        ));
    }
    if over.len() == 2 && over[0] == over[1] {
        return Err(err("over", format!("names '{}' twice", over[0])));
    }
    let interpolation = match t.get("interpolation").map(|v| v.as_str()) {
        None | Some(Some("linear")) => Interpolation::Linear,
        Some(Some("cubic")) => Interpolation::Cubic,
        Some(Some(o)) => return Err(err("interpolation", format!("'{o}' is not linear or cubic"))),
        Some(None) => return Err(err("interpolation", "must be a string (linear or cubic)".into())),
    };
    let unit = match t.get("unit") {
        None => return Err(err("unit", "missing (the unit of the values, e.g. \"N\")".into())),
        Some(toml::Value::String(u)) => u.clone(),
        Some(_) => return Err(err("unit", "must be a string".into())),
    };
    let (factor, dim) = expr::parse_unit(&unit).map_err(|m| err("unit", m.to_string()))?;
    if dim != want {
        return Err(err("unit", format!("'{unit}' is not a unit of this kind's values")));
    }
    let grid = match t.get("grid") {
        Some(toml::Value::Table(g)) => g,
        Some(_) => {
            return Err(err(
                "grid",
                "must be a table of arrays, e.g. { v = [-0.2, 0, 0.2] }".into(),
            ));
        }
        None => return Err(err("grid", "missing (one array of points per state of `over`)".into())),
    };
    let units = match t.get("grid_units") {
        None => None,
        Some(toml::Value::Table(g)) => Some(g),
        Some(_) => return Err(err("grid_units", "must be a table of unit strings".into())),
    };
    for k in grid.keys() {
        if !over.contains(k) {
            return Err(err(&format!("grid.{k}"), format!("'{k}' is not in over")));
        }
    }
    let mut axes = Vec::new();
    for s in &over {
        let g = grid.get(s).ok_or_else(|| err(&format!("grid.{s}"), "missing".into()))?;
        let pts = numbers(g, &format!("grid.{s}")).map_err(|m| err(&format!("grid.{s}"), m))?;
        let u = match units.and_then(|u| u.get(s)) {
            None => None,
            Some(toml::Value::String(u)) => Some(u.as_str()),
            Some(_) => return Err(err(&format!("grid_units.{s}"), "must be a unit string".into())),
        };
        axes.push(axis(s, pts, u, truth).map_err(|m| err(&format!("grid.{s}"), m.to_string()))?);
    }
    let shape: Vec<usize> = axes.iter().map(|a| a.grid.len()).collect();
    let raw = t.get("values").ok_or_else(|| err("values", "missing".into()))?;
    let values: Vec<f64> = if shape.len() == 1 {
        let v = numbers(raw, "values").map_err(|m| err("values", m))?;
        if v.len() != shape[0] {
            return Err(err(
                "values",
                format!("has {} values for the {} points of {}", v.len(), shape[0], over[0]),
            ));
        }
        v
    } else {
        let rows = raw.as_array().ok_or_else(|| {
            err(
                "values",
                "must be an array of rows (one per point of the first state)".into(),
            )
        })?;
        if rows.len() != shape[0] {
            return Err(err(
                "values",
                format!("has {} rows for the {} points of {}", rows.len(), shape[0], over[0]),
            ));
        }
        let mut v = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            let row = numbers(r, &format!("values[{}]", i + 1)).map_err(|m| err("values", m))?;
            if row.len() != shape[1] {
                return Err(err(
                    &format!("values[{}]", i + 1),
                    format!("has {} values for the {} points of {}", row.len(), shape[1], over[1]),
                ));
            }
            v.extend(row);
        }
        v
    };
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(err("values", format!("value {} is not a finite number", k + 1)));
    }
    let bound = |k: &str| -> Result<Option<f64>, (String, String)> {
        t.get(k)
            .map(|v| number(v).ok_or_else(|| err(k, "must be a number".into())))
            .transpose()
    };
    let (min, max) = (bound("min")?, bound("max")?);
    let min = min.map_or(f64::NEG_INFINITY, |m| m * factor);
    let max = max.map_or(f64::INFINITY, |m| m * factor);
    if min > max {
        return Err(err("min", "is above max".into()));
    }
    let values: Vec<f64> = values.iter().map(|v| v * factor).collect();
    if let Some(k) = values.iter().position(|v| *v < min || *v > max) {
        return Err(err(
            "values",
            format!("value {} ({}) is outside [min, max]", k + 1, values[k] / factor),
        ));
    }
    Ok(TableSpec {
        axes,
        interpolation,
        values,
        unit,
        factor,
        dim,
        min,
        max,
    })
}

/// Writes a table (values from the effect's parameters, SI) as a `[custom.table]`.
pub fn to_toml(table: &Table, values_si: &[f64], unit: &str, factor: f64, min: f64, max: f64) -> String {
    let q = |s: &str| toml::Value::String(s.to_string()).to_string();
    let num = |x: f64| format!("{x:e}");
    let mut s = String::from("[custom.table]\n");
    let over: Vec<String> = table.axes.iter().map(|a| q(&a.state)).collect();
    s.push_str(&format!("over = [{}]\n", over.join(", ")));
    s.push_str(&format!("interpolation = {}\n", q(table.interpolation.as_str())));
    s.push_str(&format!("unit = {}\n", q(unit)));
    let grids: Vec<String> = table
        .axes
        .iter()
        .map(|a| {
            let pts: Vec<String> = a.grid.iter().map(|g| num(g / a.factor)).collect();
            format!("{} = [{}]", a.state, pts.join(", "))
        })
        .collect();
    s.push_str(&format!("grid = {{ {} }}\n", grids.join(", ")));
    let units: Vec<String> = table
        .axes
        .iter()
        .filter(|a| !a.unit.is_empty())
        .map(|a| format!("{} = {}", a.state, q(&a.unit)))
        .collect();
    if !units.is_empty() {
        s.push_str(&format!("grid_units = {{ {} }}\n", units.join(", ")));
    }
    let v: Vec<String> = (0..table.len())
        .map(|k| num(values_si[table.slots[k]] / factor))
        .collect();
    if table.axes.len() == 1 {
        s.push_str(&format!("values = [{}]\n", v.join(", ")));
    } else {
        let m = table.axes[1].grid.len();
        let rows: Vec<String> = v.chunks(m).map(|r| format!("  [{}]", r.join(", "))).collect();
        s.push_str(&format!("values = [\n{},\n]\n", rows.join(",\n")));
    }
    if min.is_finite() {
        s.push_str(&format!("min = {}\n", num(min / factor)));
    }
    if max.is_finite() {
        s.push_str(&format!("max = {}\n", num(max / factor)));
    }
    s
}
