//! A readable term from a learned shape: the learned function (`learned`, shown by `shape`)
//! compressed into a short expression by sparse regression over a generated dictionary, to be
//! refitted inside the replay as a `[[custom]]` term (`discover`).
//!
//! # The dictionary
//! Over each axis z of the shape (its visited range [lo, hi], centre m, half-width h; m = 0 for
//! the stroke rate, whose sign matters), every atom is dimensionless, so its coefficient carries
//! the term's unit (N, m³/s, or the channel's unit) and reads as a size:
//! - powers u, u², u³ of u = (z − m)/h; for the stroke rate first the laws of a seal: the two
//!   directions max(v/h, 0) and min(v/h, 0), |v|/h, the smoothed sign tanh(v/w) (a dry
//!   friction) and a notch exp(−(v/w)²) at v = 0;
//! - hinges max((z − c)/h, 0) and min((z − c)/h, 0) — a damping on one direction only, a valve
//!   that opens past a pressure, a clipping —, over [`CENTRES`] centres c across the range (and
//!   c = 0 on the stroke rate);
//! - smooth steps and signs tanh((z − c)/w), widths w from 1 % to 40 % of the half-range (a
//!   friction's sign, a step along the rod, a stiffness that saturates);
//! - Gaussian bumps exp(−((z − c)/w)²) over the same centres and widths;
//! - periodic terms sin(2π z/λ), cos(2π z/λ) over [`WAVELENGTHS`] wavelengths from three grid
//!   spacings of the shape to twice its span (a friction periodic along the rod, an eccentric
//!   drum);
//! - on a map over (s, v): the atoms of each axis alone and the products of the stroke's atoms
//!   with the stroke rate's sign-like atoms (tanh(v/ε), max(v, 0), min(v, 0), v): a friction
//!   along the rod by direction.
//!
//! # The regression
//! The shape's values at its visited points are fitted with weights 1/σ² (σ its band, floored
//! at a tenth of the median so that a few tight points cannot decide alone), the columns scaled
//! to unit weighted norm. Sequentially thresholded least squares: a ridge-regularised fit,
//! every atom whose contribution is below τ·‖y‖ dropped, the rest refitted, ten times or until
//! the support stops changing. τ is chosen by held-out error with the one-standard-error rule:
//! the points are cut into [`FOLDS`]·2 contiguous stretches along the first axis, alternating
//! between folds, each fold's error scored by the fit on the others; among the thresholds whose
//! fit on every point holds at most [`MAX_ATOMS`] atoms, the one with the smallest held-out error
//! sets a bar one standard error (over the folds) above it, and the expression with the fewest
//! atoms within the bar wins, then the least complex (the data cannot tell it from the best,
//! and it is the one a reader can check). Atoms are first screened to the [`SCREEN`] (at most
//! half the points) most correlated with the values, the correlation weighed down by
//! [`COMPLEXITY_WEIGHT`] per step of the atom's complexity (a line, a direction or |v| 1; a
//! square, a sign or a hinge 2; a cube, a step or a bump at a level 3; a periodic term 4), so
//! that a physical law is not crowded out by a cosine that follows a few points as well; a
//! dictionary of hundreds of nearly alike bumps would make the first ridge fit the slowest step
//! without changing its winners. A result of
//! more than [`MAX_ATOMS`] atoms is not a readable term and none is returned. The chosen atoms'
//! centres, widths and wavelengths are then refined off the grid (a search around each, the
//! coefficients refitted at every trial), and the coefficients are those of the refined atoms.
//!
//! The expression is only a proposal: its coefficients start at the regression's values and
//! are refitted inside the replay with the vocabulary (`discover`), and it replaces the table
//! only when it keeps most of the table's held-out gain.

use crate::identify::shape::Shape;
use crate::sim::effects::custom::{CustomEffect, CustomKind, CustomParam};
use crate::sim::expr;

/// Centres of hinges, steps and bumps across an axis's range.
pub const CENTRES: usize = 9;
/// Wavelengths of the periodic atoms.
pub const WAVELENGTHS: usize = 24;
/// Folds of the threshold's choice.
pub const FOLDS: usize = 4;
/// Atoms kept by the correlation screen before the regression.
pub const SCREEN: usize = 160;
/// Most atoms a readable term holds.
pub const MAX_ATOMS: usize = 5;
/// The share of an atom's correlation with the values taken off per step of its complexity in
/// the screen's ranking.
pub const COMPLEXITY_WEIGHT: f64 = 0.05;

/// One axis of the function: its state's name in expressions, the unit its literals are
/// written in, the factor of that unit to SI, and its visited range (SI).
#[derive(Debug, Clone)]
pub struct Axis {
    /// The state (`v`, `s`, `p2`, `hook`, `t`, `x`).
    pub state: String,
    /// The unit of literals ("m/s", "bar", …).
    pub unit: String,
    /// Factor from `unit` to SI.
    pub factor: f64,
    /// Visited range, SI.
    pub lo: f64,
    /// Visited range, SI.
    pub hi: f64,
}

impl Axis {
    fn centre(&self) -> f64 {
        if self.state == "v" {
            0.0
        } else {
            0.5 * (self.lo + self.hi)
        }
    }
    fn half(&self) -> f64 {
        if self.state == "v" {
            self.lo.abs().max(self.hi.abs())
        } else {
            0.5 * (self.hi - self.lo)
        }
        .max(1e-300)
    }
    fn lit(&self, x: f64) -> String {
        format!("{}[{}]", num(x / self.factor), self.unit)
    }
}

/// A number written with 4 significant figures.
fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return "0".into();
    }
    let d = x.abs().log10().floor() as i32;
    if (-3..5).contains(&d) {
        let dec = (3 - d).max(0) as usize;
        let s = format!("{x:.dec$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{x:.3e}")
    }
}

/// One atom of the dictionary over one axis.
#[derive(Debug, Clone, PartialEq)]
enum Simple {
    Pow(i32),
    Pos(f64),
    Neg(f64),
    Abs,
    Step(f64, f64),
    Bump(f64, f64),
    Sin(f64),
    Cos(f64),
}

impl Simple {
    fn eval(&self, a: &Axis, z: f64) -> f64 {
        let (m, h) = (a.centre(), a.half());
        let u = (z - m) / h;
        match *self {
            Simple::Pow(k) => u.powi(k),
            Simple::Pos(c) => ((z - c) / h).max(0.0),
            Simple::Neg(c) => ((z - c) / h).min(0.0),
            Simple::Abs => (z / h).abs(),
            Simple::Step(c, w) => ((z - c) / w).tanh(),
            Simple::Bump(c, w) => (-((z - c) / w).powi(2)).exp(),
            Simple::Sin(l) => (2.0 * std::f64::consts::PI * z / l).sin(),
            Simple::Cos(l) => (2.0 * std::f64::consts::PI * z / l).cos(),
        }
    }

    fn expr(&self, a: &Axis) -> String {
        let (m, h) = (a.centre(), a.half());
        let z = a.state.as_str();
        let shifted = |c: f64| {
            if c == 0.0 {
                z.to_string()
            } else if c > 0.0 {
                format!("({z} - {})", a.lit(c))
            } else {
                format!("({z} + {})", a.lit(-c))
            }
        };
        let u = format!("{} / {}", shifted(m), a.lit(h));
        match *self {
            Simple::Pow(1) => format!("({u})"),
            Simple::Pow(k) => format!("({u})^{k}"),
            Simple::Pos(c) => format!("max({} / {}, 0)", shifted(c), a.lit(h)),
            Simple::Neg(c) => format!("min({} / {}, 0)", shifted(c), a.lit(h)),
            Simple::Abs => format!("abs({z} / {})", a.lit(h)),
            Simple::Step(c, w) => format!("tanh({} / {})", shifted(c), a.lit(w)),
            Simple::Bump(c, w) => format!("exp(-({} / {})^2)", shifted(c), a.lit(w)),
            Simple::Sin(l) => format!("sin(2 * pi * {z} / {})", a.lit(l)),
            Simple::Cos(l) => format!("cos(2 * pi * {z} / {})", a.lit(l)),
        }
    }
}

impl Simple {
    /// How hard the atom is to read, by the physical law it states: 1 for a line, a direction
    /// (max(v, 0), min(v, 0)) or |v|; 2 for a square, a sign-like step at v = 0 (a dry friction)
    /// or a hinge at a level (a valve opening, a clipping); 3 for a cube, a step or a bump at
    /// a level; 4 for a periodic term. The regression prefers the simpler of two atoms that
    /// carry the function as well (see the module doc).
    fn complexity(&self) -> u32 {
        match *self {
            Simple::Pow(1) | Simple::Abs => 1,
            Simple::Pos(c) | Simple::Neg(c) if c == 0.0 => 1,
            Simple::Pow(2) | Simple::Pos(_) | Simple::Neg(_) => 2,
            Simple::Step(c, _) | Simple::Bump(c, _) if c == 0.0 => 2,
            Simple::Pow(_) | Simple::Step(..) | Simple::Bump(..) => 3,
            Simple::Sin(_) | Simple::Cos(_) => 4,
        }
    }
}

/// An atom: a product of simple atoms over distinct axes (none: the constant).
#[derive(Debug, Clone, PartialEq)]
struct Atom(Vec<(usize, Simple)>);

impl Atom {
    fn eval(&self, axes: &[Axis], z: &[f64]) -> f64 {
        self.0.iter().map(|(a, s)| s.eval(&axes[*a], z[*a])).product()
    }
    /// The sum of its factors' complexities (the constant: 0).
    fn complexity(&self) -> u32 {
        self.0.iter().map(|(_, s)| s.complexity()).sum()
    }
    fn expr(&self, axes: &[Axis]) -> String {
        if self.0.is_empty() {
            return "1".into();
        }
        self.0
            .iter()
            .map(|(a, s)| s.expr(&axes[*a]))
            .collect::<Vec<_>>()
            .join(" * ")
    }
}

/// The simple atoms of one axis (see the module doc).
fn simple_atoms(a: &Axis, spacing: f64) -> Vec<Simple> {
    let (lo, hi, h) = (a.lo, a.hi, a.half());
    let span = hi - lo;
    let mut out = Vec::new();
    let mut centres: Vec<f64> = (0..CENTRES)
        .map(|i| lo + span * (i as f64 + 1.0) / (CENTRES as f64 + 1.0))
        .collect();
    let widths = [0.01, 0.04, 0.12, 0.4];
    if a.state == "v" && lo < 0.0 && hi > 0.0 {
        // The laws of a seal in the stroke rate first: the two directions (a damping on one
        // only), |v| (a damping alike both ways, or the even part of a one-way one), the sign
        // of v smoothed over a few widths (a dry friction) and a notch at v = 0.
        out.push(Simple::Pos(0.0));
        out.push(Simple::Neg(0.0));
        out.push(Simple::Abs);
        for w in widths {
            out.push(Simple::Step(0.0, w * h));
        }
        for w in &widths[..3] {
            out.push(Simple::Bump(0.0, w * h));
        }
        centres.retain(|c| c.abs() > 1e-6 * span);
    }
    out.extend([Simple::Pow(1), Simple::Pow(2), Simple::Pow(3)]);
    for &c in &centres {
        out.push(Simple::Pos(c));
        out.push(Simple::Neg(c));
    }
    for &c in &centres {
        for w in widths {
            out.push(Simple::Step(c, w * h));
        }
        for w in &widths[1..] {
            out.push(Simple::Bump(c, w * 2.0 * h));
        }
    }
    let (l0, l1) = ((3.0 * spacing).max(1e-3 * span), 2.0 * span);
    if l1 > l0 {
        for k in 0..WAVELENGTHS {
            let l = l0 * (l1 / l0).powf(k as f64 / (WAVELENGTHS - 1) as f64);
            out.push(Simple::Sin(l));
            out.push(Simple::Cos(l));
        }
    }
    out
}

/// The stroke rate's atoms that multiply another axis's (a direction, a speed).
fn direction_atoms(a: &Axis) -> Vec<Simple> {
    let h = a.half();
    vec![
        Simple::Pow(1),
        Simple::Pos(0.0),
        Simple::Neg(0.0),
        Simple::Step(0.0, 0.01 * h),
        Simple::Step(0.0, 0.04 * h),
        Simple::Step(0.0, 0.12 * h),
    ]
}

fn dictionary(axes: &[Axis], spacing: &[f64]) -> Vec<Atom> {
    let mut out = vec![Atom(Vec::new())];
    let per: Vec<Vec<Simple>> = axes.iter().zip(spacing).map(|(a, h)| simple_atoms(a, *h)).collect();
    for (i, atoms) in per.iter().enumerate() {
        out.extend(atoms.iter().map(|s| Atom(vec![(i, s.clone())])));
    }
    if axes.len() == 2
        && let Some(iv) = axes.iter().position(|a| a.state == "v")
    {
        let io = 1 - iv;
        for d in direction_atoms(&axes[iv]) {
            for s in &per[io] {
                let mut f = vec![(io, s.clone()), (iv, d.clone())];
                f.sort_by_key(|x| x.0);
                out.push(Atom(f));
            }
        }
    }
    out
}

/// Cholesky solve of A x = b (A symmetric positive definite; [`crate::identify::fit::solve_spd`]),
/// refusing a solution that overflowed.
fn solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    crate::identify::fit::solve_spd(a, b).filter(|x| x.iter().all(|v| v.is_finite()))
}

/// Weighted ridge least squares on the columns `support` of `x` over the rows `rows`.
fn ridge(x: &[Vec<f64>], y: &[f64], w: &[f64], rows: &[usize], support: &[usize]) -> Option<Vec<f64>> {
    let p = support.len();
    let mut a = vec![vec![0.0; p]; p];
    let mut b = vec![0.0; p];
    for &i in rows {
        for (q, &j) in support.iter().enumerate() {
            let xj = x[j][i] * w[i];
            b[q] += xj * y[i];
            for (r, &k) in support.iter().enumerate().take(q + 1) {
                a[q][r] += xj * x[k][i];
            }
        }
    }
    let tr: f64 = (0..p).map(|q| a[q][q]).sum::<f64>() / p.max(1) as f64;
    for q in 0..p {
        for r in 0..q {
            a[r][q] = a[q][r];
        }
        a[q][q] += 1e-6 * tr.max(1e-300);
    }
    solve(&a, &b)
}

/// Sequentially thresholded least squares at threshold `tau` (see the module doc): the support
/// and its coefficients.
fn stlsq(x: &[Vec<f64>], y: &[f64], w: &[f64], rows: &[usize], tau: f64) -> (Vec<usize>, Vec<f64>) {
    let ynorm = rows.iter().map(|&i| w[i] * y[i] * y[i]).sum::<f64>().sqrt();
    // The columns' norms over these rows (contribution = |ξ|·‖x_j‖).
    let norm = |j: usize| rows.iter().map(|&i| w[i] * x[j][i] * x[j][i]).sum::<f64>().sqrt();
    let mut support: Vec<usize> = (0..x.len()).filter(|&j| norm(j) > 0.0).collect();
    let mut coef = Vec::new();
    for _ in 0..10 {
        let Some(c) = ridge(x, y, w, rows, &support) else {
            return (Vec::new(), Vec::new());
        };
        let keep: Vec<usize> = (0..support.len())
            .filter(|&q| c[q].abs() * norm(support[q]) >= tau * ynorm)
            .collect();
        coef = c;
        if keep.len() == support.len() {
            break;
        }
        support = keep.iter().map(|&q| support[q]).collect();
        if support.is_empty() {
            coef.clear();
            break;
        }
    }
    if coef.len() != support.len() {
        coef = ridge(x, y, w, rows, &support).unwrap_or_default();
    }
    (support, coef)
}

/// A readable term: the expression's atoms and coefficients (SI, the term's unit).
#[derive(Debug, Clone)]
pub struct Term {
    /// Each atom's expression (dimensionless).
    pub atoms: Vec<String>,
    /// Each atom's coefficient, SI.
    pub coefs: Vec<f64>,
    /// The share of the function's weighted variation the term carries (visited points).
    pub explained: f64,
    /// The chosen threshold.
    pub tau: f64,
}

/// The function's points: per visited point its coordinates (SI), value (SI) and weight.
pub struct Points {
    /// The axes.
    pub axes: Vec<Axis>,
    /// The grid spacing of each axis, SI.
    pub spacing: Vec<f64>,
    /// Coordinates of each point, SI.
    pub z: Vec<Vec<f64>>,
    /// Value of each point, SI.
    pub y: Vec<f64>,
    /// Weight of each point (1/σ²).
    pub w: Vec<f64>,
    /// Index along the first axis (for the folds).
    pub i0: Vec<usize>,
    /// Points along the first axis.
    pub n0: usize,
}

/// Factor of a display unit of `shape` to SI.
fn si(unit: &str) -> f64 {
    match unit {
        "bar" => 1e5,
        "L/min" => 1e-3 / 60.0,
        "mm" => 1e-3,
        _ => 1.0,
    }
}

/// The unit literals of a state are written in (the shape's display unit).
fn literal_unit(unit: &str) -> String {
    if unit.is_empty() || unit == "SI" {
        "1".into()
    } else {
        unit.to_string()
    }
}

/// The visited points of a shape with their weights (see the module doc).
pub fn points(shape: &Shape) -> Option<Points> {
    let n: Vec<usize> = shape.axes.iter().map(|a| a.points.len()).collect();
    if n.is_empty() || n.contains(&0) || n.len() > 2 {
        return None;
    }
    let vf = si(&shape.unit);
    let total: usize = n.iter().product();
    let mut idx = Vec::new();
    for k in 0..total {
        if shape.visited.get(k).copied().unwrap_or(false)
            && let Some(Some(v)) = shape.value.get(k)
            && v.is_finite()
        {
            idx.push((k, *v));
        }
    }
    if idx.len() < 6 {
        return None;
    }
    let coord = |k: usize| -> Vec<usize> {
        if n.len() == 1 {
            vec![k]
        } else {
            vec![k / n[1], k % n[1]]
        }
    };
    let mut axes = Vec::new();
    let mut spacing = Vec::new();
    for (a, ax) in shape.axes.iter().enumerate() {
        let f = si(&ax.unit);
        let seen: Vec<f64> = idx.iter().map(|(k, _)| ax.points[coord(*k)[a]] * f).collect();
        let lo = seen.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = seen.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if hi <= lo {
            return None;
        }
        axes.push(Axis {
            state: ax.state.clone(),
            unit: literal_unit(&ax.unit),
            factor: f,
            lo,
            hi,
        });
        spacing.push((ax.points[ax.points.len() - 1] - ax.points[0]).abs() * f / (ax.points.len() - 1).max(1) as f64);
    }
    let sds: Vec<f64> = idx
        .iter()
        .map(|(k, _)| shape.band.get(*k).copied().flatten().map_or(f64::NAN, |b| b * vf))
        .collect();
    let mut finite: Vec<f64> = sds.iter().copied().filter(|s| s.is_finite() && *s > 0.0).collect();
    finite.sort_by(f64::total_cmp);
    let floor = finite.get(finite.len() / 2).map_or(1.0, |m| 0.1 * m);
    Some(Points {
        z: idx
            .iter()
            .map(|(k, _)| {
                let c = coord(*k);
                shape
                    .axes
                    .iter()
                    .enumerate()
                    .map(|(a, ax)| ax.points[c[a]] * si(&ax.unit))
                    .collect()
            })
            .collect(),
        y: idx.iter().map(|(_, v)| v * vf).collect(),
        w: sds
            .iter()
            .map(|s| {
                if s.is_finite() && *s > 0.0 {
                    1.0 / s.max(floor).powi(2)
                } else {
                    1.0 / floor.powi(2)
                }
            })
            .collect(),
        i0: idx.iter().map(|(k, _)| coord(*k)[0]).collect(),
        n0: n[0],
        axes,
        spacing,
    })
}

/// The sparse regression of the points over the dictionary (see the module doc); None when no
/// term of at most [`MAX_ATOMS`] atoms carries the function.
pub fn regress(p: &Points) -> Option<Term> {
    let dict = dictionary(&p.axes, &p.spacing);
    let np = p.y.len();
    let all: Vec<usize> = (0..np).collect();
    // Columns, scaled to unit weighted norm.
    let mut cols: Vec<(Atom, Vec<f64>, f64)> = dict
        .into_iter()
        .filter_map(|a| {
            let c: Vec<f64> = p.z.iter().map(|z| a.eval(&p.axes, z)).collect();
            let n = c.iter().zip(&p.w).map(|(x, w)| w * x * x).sum::<f64>().sqrt();
            (n > 1e-12 && n.is_finite()).then(|| (a, c.iter().map(|x| x / n).collect(), n))
        })
        .collect();
    // The screen: the constant always, then the atoms most correlated with the values.
    let ybar = p.y.iter().zip(&p.w).map(|(y, w)| w * y).sum::<f64>() / p.w.iter().sum::<f64>();
    // The weighted correlation of the atom's centred column with the centred values: the
    // constant carries the mean, so an atom that is mostly a mean (|v|, a hinge) is not ranked
    // down by it.
    let wsum: f64 = p.w.iter().sum();
    let corr = |c: &[f64]| {
        let xbar = c.iter().zip(&p.w).map(|(x, w)| w * x).sum::<f64>() / wsum;
        let (mut xy, mut xx) = (0.0, 0.0);
        for ((x, y), w) in c.iter().zip(&p.y).zip(&p.w) {
            xy += w * (x - xbar) * (y - ybar);
            xx += w * (x - xbar) * (x - xbar);
        }
        if xx > 1e-24 { (xy / xx.sqrt()).abs() } else { 0.0 }
    };
    let constant = cols.iter().position(|c| c.0.0.is_empty());
    // The correlation weighed by the atom's complexity (COMPLEXITY_WEIGHT per step): of two
    // atoms that follow the values alike, the physical law ranks before the cosine.
    let rank = |j: usize| corr(&cols[j].1) * (1.0 - COMPLEXITY_WEIGHT * cols[j].0.complexity() as f64).max(0.1);
    let ranks: Vec<f64> = (0..cols.len()).map(rank).collect();
    let mut order: Vec<usize> = (0..cols.len()).filter(|&j| Some(j) != constant).collect();
    order.sort_by(|&a, &b| ranks[b].total_cmp(&ranks[a]).then(a.cmp(&b)));
    // An atom that the higher-ranked ones already make (v = max(v, 0) + min(v, 0); its
    // remainder after them below 1e-6 of its norm) is left out, the constant first: the
    // regression would spread a coefficient over the alike.
    if let Some(c) = constant {
        order.insert(0, c);
    }
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let mut picked = Vec::with_capacity(order.len());
    for &j in &order {
        let mut r: Vec<f64> = cols[j].1.iter().zip(&p.w).map(|(x, w)| x * w.sqrt()).collect();
        for _ in 0..2 {
            for b in &basis {
                let d: f64 = r.iter().zip(b).map(|(x, y)| x * y).sum();
                r.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
            }
        }
        let n = r.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n < 1e-6 {
            continue;
        }
        r.iter_mut().for_each(|x| *x /= n);
        basis.push(r);
        picked.push(std::mem::replace(&mut cols[j], (Atom(Vec::new()), Vec::new(), 0.0)));
        if picked.len() > SCREEN.min(np / 2) {
            break;
        }
    }
    drop(basis);
    // At most half as many atoms as points: more would span every set of values.
    picked.truncate(SCREEN.min(np / 2) + usize::from(constant.is_some()));
    let cols = picked;
    let x: Vec<Vec<f64>> = cols.iter().map(|c| c.1.clone()).collect();
    let fold_of = |i: usize| (p.i0[i] * 2 * FOLDS / p.n0.max(1)) % FOLDS;
    let taus: Vec<f64> = (0..14).map(|k| 0.005 * 1.5f64.powi(k)).collect();
    let sse = |rows: &[usize], sup: &[usize], c: &[f64]| -> f64 {
        rows.iter()
            .map(|&i| {
                let f: f64 = sup.iter().zip(c).map(|(&j, cj)| cj * x[j][i]).sum();
                p.w[i] * (p.y[i] - f).powi(2)
            })
            .sum()
    };
    // Each threshold's held-out error per fold, then its sum and the sum's standard error.
    let folds: Vec<Vec<f64>> = taus
        .iter()
        .map(|&tau| {
            (0..FOLDS)
                .filter_map(|f| {
                    let train: Vec<usize> = (0..np).filter(|&i| fold_of(i) != f).collect();
                    let test: Vec<usize> = (0..np).filter(|&i| fold_of(i) == f).collect();
                    if test.is_empty() || train.len() < 3 {
                        return None;
                    }
                    let (sup, c) = stlsq(&x, &p.y, &p.w, &train, tau);
                    Some(sse(&test, &sup, &c))
                })
                .collect()
        })
        .collect();
    let scores: Vec<f64> = folds.iter().map(|e| e.iter().sum()).collect();
    // Only thresholds whose fit on every point is a readable term compete.
    let full: Vec<Vec<usize>> = taus.iter().map(|&tau| stlsq(&x, &p.y, &p.w, &all, tau).0).collect();
    let readable = |k: usize| !full[k].is_empty() && full[k].len() <= MAX_ATOMS;
    let kbest = (0..taus.len())
        .filter(|&k| readable(k))
        .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))?;
    let bar = scores[kbest] + one_se(&folds[kbest]);
    let complexity = |k: usize| full[k].iter().map(|&j| cols[j].0.complexity()).sum::<u32>();
    let k = (0..taus.len())
        .filter(|&k| readable(k) && scores[k] <= bar)
        .min_by(|&a, &b| {
            full[a]
                .len()
                .cmp(&full[b].len())
                .then(complexity(a).cmp(&complexity(b)))
                .then(scores[a].total_cmp(&scores[b]))
        })?;
    let sup = full[k].clone();
    let mut atoms: Vec<Atom> = sup.iter().map(|&j| cols[j].0.clone()).collect();
    let (coefs, left) = refine(p, &mut atoms)?;
    let total: f64 = (0..np).map(|i| p.w[i] * (p.y[i] - ybar).powi(2)).sum();
    Some(Term {
        atoms: atoms.iter().map(|a| a.expr(&p.axes)).collect(),
        coefs,
        explained: if total > 0.0 { 1.0 - left / total } else { 0.0 },
        tau: taus[k],
    })
}

/// The standard error of a sum of F per-fold errors: √F times the folds' standard deviation,
/// √(F/(F−1) · Σ(e_f − ē)²).
fn one_se(e: &[f64]) -> f64 {
    let f = e.len() as f64;
    if e.len() < 2 {
        return 0.0;
    }
    let m = e.iter().sum::<f64>() / f;
    (f / (f - 1.0) * e.iter().map(|x| (x - m).powi(2)).sum::<f64>()).sqrt()
}

/// Weighted least squares of the points on the atoms (unscaled): coefficients and the
/// weighted sum of squares left.
fn fit_atoms(p: &Points, atoms: &[Atom]) -> Option<(Vec<f64>, f64)> {
    let cols: Vec<Vec<f64>> = atoms
        .iter()
        .map(|a| p.z.iter().map(|z| a.eval(&p.axes, z)).collect())
        .collect();
    let rows: Vec<usize> = (0..p.y.len()).collect();
    let sup: Vec<usize> = (0..cols.len()).collect();
    let c = ridge(&cols, &p.y, &p.w, &rows, &sup)?;
    let left = rows
        .iter()
        .map(|&i| {
            let f: f64 = c.iter().zip(&cols).map(|(cj, col)| cj * col[i]).sum();
            p.w[i] * (p.y[i] - f).powi(2)
        })
        .sum();
    Some((c, left))
}

/// The chosen atoms' centres, widths and wavelengths refined off the dictionary's grid (two
/// passes of a search around each, the others held; a sine and a cosine of one wavelength move
/// together): the grid's spacing would otherwise leave a periodic term out of phase over a
/// few periods. Returns the coefficients and the weighted sum of squares left.
fn refine(p: &Points, atoms: &mut [Atom]) -> Option<(Vec<f64>, f64)> {
    let mut best = fit_atoms(p, atoms)?;
    for _ in 0..2 {
        for i in 0..atoms.len() {
            for cand in variants(p, &atoms[i]) {
                let mut trial = atoms.to_vec();
                let old = trial[i].clone();
                for t in trial.iter_mut() {
                    if *t == old || partner(t, &old) {
                        *t = moved(t, &old, &cand);
                    }
                }
                if let Some(f) = fit_atoms(p, &trial)
                    && f.1 < best.1
                {
                    best = f;
                    atoms.clone_from_slice(&trial);
                }
            }
        }
    }
    Some(best)
}

/// Whether `t` is the sine (cosine) partner of the cosine (sine) `a` of the same wavelength.
fn partner(t: &Atom, a: &Atom) -> bool {
    match (t.0.as_slice(), a.0.as_slice()) {
        ([(i, Simple::Sin(l))], [(j, Simple::Cos(m))]) | ([(i, Simple::Cos(l))], [(j, Simple::Sin(m))]) => {
            i == j && l == m
        }
        _ => false,
    }
}

/// `t` with the parameters `cand` gives its partner or itself in place of `old`'s.
fn moved(t: &Atom, old: &Atom, cand: &Atom) -> Atom {
    if t == old {
        return cand.clone();
    }
    let l = cand.0.iter().find_map(|(_, s)| match s {
        Simple::Sin(l) | Simple::Cos(l) => Some(*l),
        _ => None,
    });
    match (t.0.as_slice(), l) {
        ([(i, Simple::Sin(_))], Some(l)) => Atom(vec![(*i, Simple::Sin(l))]),
        ([(i, Simple::Cos(_))], Some(l)) => Atom(vec![(*i, Simple::Cos(l))]),
        _ => t.clone(),
    }
}

/// The neighbours of an atom's parameters that `refine` tries.
fn variants(p: &Points, a: &Atom) -> Vec<Atom> {
    let mut out = Vec::new();
    for (q, (ax, s)) in a.0.iter().enumerate() {
        let axis = &p.axes[*ax];
        let step = (axis.hi - axis.lo) / (CENTRES as f64 + 1.0);
        let mut put = |n: Simple| {
            let mut b = a.clone();
            b.0[q].1 = n;
            out.push(b);
        };
        match *s {
            Simple::Sin(l) | Simple::Cos(l) => {
                for k in -15..=15 {
                    let f = 1.0 + 0.01 * k as f64;
                    put(if matches!(s, Simple::Sin(_)) {
                        Simple::Sin(l * f)
                    } else {
                        Simple::Cos(l * f)
                    });
                }
            }
            Simple::Step(c, w) | Simple::Bump(c, w) => {
                // A sign or a notch of the stroke rate stays at v = 0; only its width moves.
                let ks = if c == 0.0 && axis.state == "v" { 0..=0 } else { -5..=5 };
                for k in ks {
                    for f in [0.7, 0.85, 1.0, 1.2, 1.4] {
                        let (c2, w2) = (c + 0.2 * step * k as f64, w * f);
                        put(if matches!(s, Simple::Step(..)) {
                            Simple::Step(c2, w2)
                        } else {
                            Simple::Bump(c2, w2)
                        });
                    }
                }
            }
            Simple::Pos(c) | Simple::Neg(c) if c != 0.0 => {
                for k in -10..=10 {
                    let c2 = c + 0.1 * step * k as f64;
                    put(if matches!(s, Simple::Pos(_)) {
                        Simple::Pos(c2)
                    } else {
                        Simple::Neg(c2)
                    });
                }
            }
            _ => {}
        }
    }
    out
}

/// The unit a term's coefficients are written in, by kind.
fn coef_unit(kind: &CustomKind) -> &'static str {
    match kind {
        CustomKind::Force => "N",
        CustomKind::Flow => "m^3/s",
        CustomKind::Sensor { channel, .. } => {
            if channel.ends_with("_bar") {
                "bar"
            } else if channel.ends_with("_m") {
                "mm"
            } else {
                "N"
            }
        }
    }
}

/// The term as a custom effect of `kind`: `c1 * atom1 + c2 * atom2 + …` (a sensor's reading
/// `x + …`), each coefficient a fittable parameter started at the regression's value and
/// bounded at 20 times the largest size it may take.
pub fn effect(name: &str, kind: CustomKind, description: &str, term: &Term) -> Option<CustomEffect> {
    let unit = coef_unit(&kind);
    let (factor, dim) = expr::parse_unit(unit).ok()?;
    let size = term.coefs.iter().fold(0.0f64, |a, c| a.max(c.abs())).max(1e-300);
    let params: Vec<CustomParam> = term
        .coefs
        .iter()
        .enumerate()
        .map(|(i, c)| CustomParam {
            name: format!("c{}", i + 1),
            value: *c,
            min: -20.0 * size,
            max: 20.0 * size,
            unit: unit.to_string(),
            factor,
            dim,
        })
        .collect();
    let sum = term
        .atoms
        .iter()
        .enumerate()
        .map(|(i, a)| {
            if a == "1" {
                format!("c{}", i + 1)
            } else {
                format!("c{} * {a}", i + 1)
            }
        })
        .collect::<Vec<_>>()
        .join(" + ");
    let expression = if matches!(kind, CustomKind::Sensor { .. }) {
        format!("x + {sum}")
    } else {
        sum
    };
    CustomEffect::new(name, kind, &expression, description, params).ok()
}
