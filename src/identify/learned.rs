//! Missing terms learned as functions, fitted inside the replay: when no term of a closed list
//! explains what the vocabulary leaves, estimate the missing term as an unknown smooth function
//! of the rig's state and show its shape (`shape`).
//!
//! # The functions
//! Each family is a table term (`sim::effects::table`, linear interpolation: the tensor
//! product of degree-1 B-splines on a grid over the range the logs visit, 1 %–99 % quantiles),
//! started at zero — the fitted model's behaviour:
//! - a force on the crown block f(v) (9 points, dense near v = 0 where seal laws bend),
//!   f(s, v) (12 points along the stroke × 4 in the stroke rate: retracting fast/slow,
//!   extending slow/fast — a friction along the rod by direction), f(p2), f(hook), f(t);
//! - a flow into the cylinder node q(p2), q(v);
//! - a sensor map per measured channel, y = x + g(x) ([`SENSOR_POINTS`] points over the range of
//!   the readings and of the model's values of the channel: the map's argument is the truth,
//!   whose range is wider than the readings' where a transmitter clips or compresses — a map
//!   over the readings alone would hold its edge value over the clipped part and could not
//!   bend there). Its visits are the model's values too.
//!
//! A table is an honest basis here: its coefficients are values of the function, so bounds,
//! a roughness penalty and the uncertainty band read directly, it is a model-file term the user
//! can load, refit and edit (`model_toml`), and with a few points per axis (6–12) a Jacobian
//! costs one replay per point. Piecewise-linear rather than cubic: no overshoot between points
//! where the data are thin, and each value moves the function only between its neighbours.
//! A neural network would need hundreds of weights and an iterative optimiser through the
//! replay; the table's Levenberg–Marquardt-like fit takes seconds.
//!
//! # Fitting inside the replay
//! The string, the hydraulics and the sensors filter a force before a channel sees it, so the
//! function is not regressed on one-step residuals: a column of the Jacobian is the replay's
//! response to one value (a probe of [`probe`] of the value's natural size, one replay over
//! the training part; a sensor map's columns are exact without a replay, the map acting on the
//! channel's prediction only). The vocabulary's fitted parameters (`fit::default_params`) join
//! with their own columns, unpenalised, so the function is what the vocabulary cannot do.
//! The fit minimises ‖r + Jθ‖² + λ·‖D c‖² (D: second divided differences of the values along
//! each penalised axis — along the stroke only for f(s, v), whose four stroke-rate points are
//! directions and speeds, not a smooth axis), first on the linearised system, then by chord
//! iterations through the replay (the same J, the true residual, a step halved while the
//! penalised cost rises): [`CHORD_ITER`] replays.
//!
//! # Identifiable terms
//! A table can do what the vocabulary already does: a constant force over the stroke is what a
//! change of the fitted mass does to the static load, a force linear in v is the viscous
//! friction, an odd step in v the Coulomb level, a constant reading error a sensor offset. Left
//! in, such directions of the values are fitted against the vocabulary's parameters through a
//! near-null direction of the joint problem: the pair (table, parameter) moves far along it
//! at almost no cost, noise decides where, and the table grows large while the function it adds
//! beyond the vocabulary is small (on a rig log, a learned f(s, v) of ≈ 1 500 N traded against
//! the mass passed the held-out test). The table is therefore restricted to what the vocabulary
//! cannot make, judged by the replay itself rather than by a list of forms per axis (which
//! would have to know every vocabulary effect and what it does through the string and the
//! hydraulics): with A the table's columns and P_V the projection onto the span of the
//! vocabulary's columns, the directions u of the values with
//! Aᵀ(I − P_V)A u = μ AᵀA u are the generalised eigenvectors, μ ∈ [0, 1] the share of the
//! direction's effect on the channels that no vocabulary parameter can make. Directions with
//! μ < [`MU_MIN`] (three quarters or more of their effect is the vocabulary's) are removed; the
//! rest are the coordinates the fit moves (θ = Uφ). The vocabulary's parameters still join the
//! fit, so a direction partly theirs is shared as least squares shares it. What the shape then
//! shows is the part of the missing function the vocabulary cannot take: for a damping on
//! extension only, c·max(v, 0) = c·v/2 + c·|v|/2, the viscous friction takes c/2 and the table
//! the even part.
//!
//! # Choosing the smoothness, and which family
//! λ is chosen by block cross-validation on the linearised system, as the structure test does:
//! the training part is cut into 5 s blocks, the fit on the odd blocks is scored on the even
//! ones and the other way round, over λ = 10^k·tr(JᵀJ)/tr(DᵀD), k = −6…2. The out-of-fold gain
//! (against the vocabulary's own parameters refitted the same way, so a baseline that stopped
//! short of its minimum does not count as the function's) ranks the families; the best
//! [`KEEP`] whose out-of-fold gain reaches the screen's margin are fitted through the replay
//! and scored on the held-out part by `diagnose`'s block test.
//!
//! # Uncertainty
//! The values' covariance is the block sandwich H⁻¹(Σ_b g_b g_bᵀ)H⁻¹, H = JᵀJ + λP, g_b the
//! block's score Jᵀr: residuals come in runs (a wave period), so the score is summed over each
//! 5 s block before its outer product (a cluster-robust covariance); it is what the band shows.

use crate::identify::fit::{self, FitOptions, split_of};
use crate::identify::init::stroke_rate;
use crate::identify::replay::{Experiment, N_OUT, Prediction, SENSOR_SCALE, out_name};
use crate::identify::shape::{self, Shape, Visits};
use crate::identify::significance::{BLOCK_S, MIN_RELATIVE_GAIN, SCREEN_MARGIN};
use crate::sim::effects::custom::{CustomEffect, CustomKind, var};
use crate::sim::effects::table::{self, Interpolation, TableSpec};
use crate::sim::expr::Dimension;
use crate::sim::model::{Model, ParamRef, Section};
use rayon::prelude::*;

/// Families fitted through the replay after the cross-validated screen.
pub const KEEP: usize = 2;
/// Points of a sensor map over the channel's range (its columns cost no replay).
pub const SENSOR_POINTS: usize = 9;
/// Chord iterations through the replay.
pub const CHORD_ITER: usize = 4;
/// The share of a direction of a table's values whose replay response the vocabulary's own
/// parameters cannot make, below which the direction is the vocabulary's (see the module doc).
pub const MU_MIN: f64 = 0.25;
/// λ = 10^k · tr(JᵀJ)/tr(DᵀD) for k in this range.
const LOG_LAMBDA: std::ops::RangeInclusive<i32> = -6..=2;

/// A family of learned terms: what the table reads and where it acts.
#[derive(Debug, Clone)]
pub struct Family {
    /// The term's name.
    pub name: String,
    /// Where it acts.
    pub kind: CustomKind,
    /// The axes: state and grid (SI).
    pub axes: Vec<(String, Vec<f64>)>,
    /// Whether each axis carries the roughness penalty.
    pub smooth: Vec<bool>,
    /// The natural size of a value (SI), for probes and bounds.
    pub size: f64,
    /// What it models, in words.
    pub description: String,
}

/// The probe of a value's column, as a fraction of its natural size.
pub fn probe(f: &Family) -> f64 {
    0.05 * f.size
}

impl Family {
    /// The family's table term, every value 0.
    pub fn effect(&self) -> Option<CustomEffect> {
        let (unit, dim, truth) = match &self.kind {
            CustomKind::Force => ("N", Dimension::FORCE, None),
            CustomKind::Flow => ("m^3/s", Dimension::FLOW, None),
            CustomKind::Sensor { channel, .. } => {
                let d = crate::sim::effects::custom::SENSOR_CHANNELS
                    .iter()
                    .find(|c| c.0 == channel)?
                    .1;
                (
                    if d == Dimension::PRESSURE {
                        "Pa"
                    } else if d == Dimension::LENGTH {
                        "m"
                    } else {
                        "N"
                    },
                    d,
                    Some(d),
                )
            }
        };
        let axes = self
            .axes
            .iter()
            .map(|(s, g)| table::axis(s, g.clone(), None, truth).ok())
            .collect::<Option<Vec<_>>>()?;
        let n: usize = axes.iter().map(|a| a.grid.len()).product();
        let spec = TableSpec {
            axes,
            interpolation: Interpolation::Linear,
            values: vec![0.0; n],
            unit: unit.to_string(),
            factor: 1.0,
            dim,
            min: -40.0 * self.size,
            max: 40.0 * self.size,
        };
        CustomEffect::new_table(&self.name, self.kind.clone(), &self.description, spec).ok()
    }
}

/// The states of every sample of the logs (measured where measured), for ranges and visits.
pub fn sample_states(exps: &[Experiment]) -> Vec<[f64; var::N]> {
    let mut out = Vec::new();
    for e in exps {
        let rate = stroke_rate(e);
        let t0 = e.t.first().copied().unwrap_or(0.0);
        for i in 0..e.t.len() {
            let mut x = [f64::NAN; var::N];
            x[var::T] = e.t[i] - t0;
            x[var::V] = rate[i];
            let m = |k: usize| e.measured[k].as_ref().map_or(f64::NAN, |v| v[i]);
            x[var::S] = m(3);
            x[var::P2] = m(2) * 1e5;
            x[var::PT002] = x[var::P2];
            x[var::PT001] = m(1) * 1e5;
            x[var::HOOK] = m(0);
            x[var::RACK] = e.rack[i];
            out.push(x);
        }
    }
    out
}

fn quantiles(mut v: Vec<f64>, lo: f64, hi: f64) -> Option<(f64, f64)> {
    v.retain(|x| x.is_finite());
    if v.len() < 100 {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize];
    let (a, b) = (q(lo), q(hi));
    (b > a).then_some((a, b))
}

fn even(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n).map(|i| a + (b - a) * i as f64 / (n - 1) as f64).collect()
}

/// The model's value of channel `k` at every sample of the logs (SI; NaN past a prediction's
/// end), in the order of [`sample_states`]: the truth `x` a sensor map reads.
pub fn predicted_channel(exps: &[Experiment], preds: &[Prediction], k: usize) -> Vec<f64> {
    let si = if out_name(k).ends_with("_bar") { 1e5 } else { 1.0 };
    exps.iter()
        .zip(preds)
        .flat_map(|(e, p)| (0..e.t.len()).map(move |i| if i < p.len { p.out[k][i] * si } else { f64::NAN }))
        .collect()
}

/// The families over the range the logs visit (see the module doc). `truth[k]` is the model's
/// value of channel k at every sample ([`predicted_channel`]): a sensor map is a function of the
/// truth, whose range is wider than the readings' where the sensor compresses or clips.
pub fn families(exps: &[Experiment], states: &[[f64; var::N]], truth: &[Vec<f64>]) -> Vec<Family> {
    let col = |k: usize| states.iter().map(|s| s[k]).collect::<Vec<f64>>();
    let mut f = Vec::new();
    let force = |name: &str, axes: Vec<(String, Vec<f64>)>, smooth: Vec<bool>, what: &str| Family {
        name: name.to_string(),
        kind: CustomKind::Force,
        axes,
        smooth,
        size: 100.0,
        description: format!("learned force on the crown block, {what} (up +)"),
    };
    if let Some((a, b)) = quantiles(col(var::V), 0.01, 0.99) {
        let vm = a.abs().max(b.abs());
        let g: Vec<f64> = [-1.0, -0.55, -0.25, -0.08, 0.0, 0.08, 0.25, 0.55, 1.0]
            .iter()
            .map(|x| x * vm)
            .collect();
        f.push(force(
            "learned_force_v",
            vec![("v".into(), g)],
            vec![true],
            "a function of the stroke rate",
        ));
        if let Some((s0, s1)) = quantiles(col(var::S), 0.01, 0.99) {
            let gv = vec![-vm, -0.1 * vm, 0.1 * vm, vm];
            f.push(force(
                "learned_force_s_v",
                vec![("s".into(), even(s0, s1, 12)), ("v".into(), gv)],
                vec![true, false],
                "a function of the stroke by direction",
            ));
        }
        f.push(Family {
            name: "learned_flow_v".into(),
            kind: CustomKind::Flow,
            axes: vec![("v".into(), even(-vm, vm, 9))],
            smooth: vec![true],
            size: 1e-6,
            description: "learned flow into the cylinders, a function of the stroke rate (in +)".into(),
        });
    }
    if let Some((a, b)) = quantiles(col(var::P2), 0.01, 0.99) {
        f.push(force(
            "learned_force_p2",
            vec![("p2".into(), even(a, b, 7))],
            vec![true],
            "a function of the cylinder pressure",
        ));
        f.push(Family {
            name: "learned_flow_p2".into(),
            kind: CustomKind::Flow,
            axes: vec![("p2".into(), even(a, b, 7))],
            smooth: vec![true],
            size: 1e-6,
            description: "learned flow into the cylinders, a function of the cylinder pressure (in +)".into(),
        });
    }
    if let Some((a, b)) = quantiles(col(var::HOOK), 0.01, 0.99) {
        f.push(force(
            "learned_force_hook",
            vec![("hook".into(), even(a, b, 7))],
            vec![true],
            "a function of the hook load",
        ));
    }
    if let Some((_, b)) = quantiles(col(var::T), 0.0, 1.0) {
        f.push(force(
            "learned_force_t",
            vec![("t".into(), even(0.0, b, 6))],
            vec![true],
            "a function of time in the run",
        ));
    }
    for k in 0..N_OUT {
        if !exps.iter().any(|e| e.measured[k].is_some()) {
            continue;
        }
        let name = out_name(k);
        let si = if name.ends_with("_bar") { 1e5 } else { 1.0 };
        let vals: Vec<f64> = exps
            .iter()
            .filter_map(|e| e.measured[k].as_ref())
            .flat_map(|m| m.iter().map(|x| x * si))
            .collect();
        let range = quantiles(vals, 0.01, 0.99);
        let model = truth.get(k).and_then(|t| quantiles(t.clone(), 0.01, 0.99));
        let range = match (range, model) {
            (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
            (r, m) => r.or(m),
        };
        if let Some((a, b)) = range {
            f.push(Family {
                name: format!("learned_{}", name.to_ascii_lowercase()),
                kind: CustomKind::Sensor {
                    channel: name.to_string(),
                    lag: None,
                },
                axes: vec![("x".into(), even(a, b, SENSOR_POINTS))],
                smooth: vec![true],
                size: 2.0 * SENSOR_SCALE[k] * si,
                description: format!("learned reading error of {name} over its range (reading − truth)"),
            });
        }
    }
    f
}

/// Where each training residual comes from: its channel, its block and the prediction's value
/// there (the channel's truth for a sensor map, SI).
struct Rows {
    channel: Vec<u8>,
    block: Vec<u32>,
    truth: Vec<f64>,
    blocks: usize,
}

fn rows(exps: &[Experiment], preds: &[Prediction], opts: &FitOptions) -> Rows {
    let mut r = Rows {
        channel: Vec::new(),
        block: Vec::new(),
        truth: Vec::new(),
        blocks: 0,
    };
    for (e, p) in exps.iter().zip(preds) {
        let sp = split_of(e, opts);
        let t0 = e.t.get(sp.start).copied().unwrap_or(0.0);
        let last = (sp.start..sp.split)
            .map(|i| ((e.t[i] - t0) / BLOCK_S) as usize)
            .max()
            .unwrap_or(0);
        for (k, meas) in e.measured.iter().enumerate() {
            if meas.is_none() {
                continue;
            }
            let si = if out_name(k).ends_with("_bar") { 1e5 } else { 1.0 };
            for i in sp.start..sp.split {
                r.channel.push(k as u8);
                r.block.push((r.blocks + ((e.t[i] - t0) / BLOCK_S) as usize) as u32);
                r.truth.push(if i < p.len { p.out[k][i] * si } else { f64::NAN });
            }
        }
        r.blocks += last + 1;
    }
    r
}

/// Second divided differences of a table's values along its penalised axes (rows of D).
fn roughness(f: &Family) -> Vec<Vec<(usize, f64)>> {
    let shape: Vec<usize> = f.axes.iter().map(|a| a.1.len()).collect();
    let flat = |i: usize, j: usize| if shape.len() == 1 { i } else { i * shape[1] + j };
    let mut rows = Vec::new();
    for (a, (_, g)) in f.axes.iter().enumerate() {
        if !f.smooth[a] || g.len() < 3 {
            continue;
        }
        let mean_h = (g[g.len() - 1] - g[0]) / (g.len() - 1) as f64;
        let others = if shape.len() == 1 { 1 } else { shape[1 - a] };
        for o in 0..others {
            for i in 1..g.len() - 1 {
                let (h0, h1) = (g[i] - g[i - 1], g[i + 1] - g[i]);
                let c = 2.0 * mean_h * mean_h / (h0 + h1);
                let idx = |q: usize| if a == 0 { flat(q, o) } else { flat(o, q) };
                rows.push(vec![
                    (idx(i - 1), c / h0),
                    (idx(i), -c / h0 - c / h1),
                    (idx(i + 1), c / h1),
                ]);
            }
        }
    }
    rows
}

/// Column `j` of the identifiable coordinates: Σ_a cols_a · U[a][j].
fn combine(cols: &[Vec<f64>], basis: &[Vec<f64>], j: usize) -> Vec<f64> {
    let n = cols.iter().map(|c| c.len()).max().unwrap_or(0);
    let mut out = vec![0.0; n];
    for (c, u) in cols.iter().zip(basis) {
        if u[j] != 0.0 {
            for (o, x) in out.iter_mut().zip(c) {
                *o += u[j] * x;
            }
        }
    }
    out
}

/// An orthonormal basis of the span of `cols` (modified Gram–Schmidt, twice; columns whose
/// remainder is below 1e-8 of their norm are dependent and dropped).
fn orthonormal(cols: &[&[f64]]) -> Vec<Vec<f64>> {
    let mut q: Vec<Vec<f64>> = Vec::new();
    for c in cols {
        let n0 = c.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n0 == 0.0 || !n0.is_finite() {
            continue;
        }
        let mut v: Vec<f64> = c.to_vec();
        for _ in 0..2 {
            for b in &q {
                let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
                for (x, y) in v.iter_mut().zip(b) {
                    *x -= d * y;
                }
            }
        }
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 1e-8 * n0 {
            v.iter_mut().for_each(|x| *x /= n);
            q.push(v);
        }
    }
    q
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations: (values, vectors as
/// columns of the returned matrix).
fn symmetric_eigen(a: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let mut m = a.to_vec();
    let mut v = vec![vec![0.0; n]; n];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| m[i][j] * m[i][j])
            .sum();
        let diag: f64 = (0..n).map(|i| m[i][i] * m[i][i]).sum();
        if off <= 1e-24 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if m[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * c;
                for k in 0..n {
                    let (mkp, mkq) = (m[k][p], m[k][q]);
                    m[k][p] = c * mkp - sn * mkq;
                    m[k][q] = sn * mkp + c * mkq;
                }
                for k in 0..n {
                    let (mpk, mqk) = (m[p][k], m[q][k]);
                    m[p][k] = c * mpk - sn * mqk;
                    m[q][k] = sn * mpk + c * mqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - sn * vq;
                    row[q] = sn * vp + c * vq;
                }
            }
        }
    }
    ((0..n).map(|i| m[i][i]).collect(), v)
}

/// The identifiable coordinates of a table's values (see the module doc, "Identifiable
/// terms"): with A the table's unit-norm columns (the values no sample moves left out), V the
/// vocabulary's and P_V the projection onto their span, the directions u of the values solve
/// Aᵀ(I − P_V)A u = μ AᵀA u; μ is the share of the direction's replay response that the
/// vocabulary cannot make. The directions with μ ≥ [`MU_MIN`] are kept, scaled so that uᵀAᵀAu = 1;
/// the returned U (values × kept) maps φ to the values' scaled coordinates θ = Uφ.
fn identifiable(cols: &[Vec<f64>], norms: &[f64], vocab: &[&[f64]]) -> Option<Vec<Vec<f64>>> {
    let active: Vec<usize> = (0..cols.len())
        .filter(|&a| norms[a] > 0.0 && norms[a].is_finite())
        .collect();
    let na = active.len();
    if na == 0 {
        return None;
    }
    let q = orthonormal(vocab);
    let mut m = vec![vec![0.0; na]; na];
    for i in 0..na {
        for j in 0..=i {
            let v: f64 = cols[active[i]].iter().zip(&cols[active[j]]).map(|(x, y)| x * y).sum();
            m[i][j] = v;
            m[j][i] = v;
        }
    }
    let proj: Vec<Vec<f64>> = q
        .iter()
        .map(|b| {
            active
                .iter()
                .map(|&a| b.iter().zip(&cols[a]).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect();
    let mut mp = m.clone();
    for i in 0..na {
        for j in 0..na {
            mp[i][j] -= proj.iter().map(|r| r[i] * r[j]).sum::<f64>();
        }
    }
    // M = LLᵀ (a small ridge: neighbouring values' columns are nearly alike), C = L⁻¹ Mp L⁻ᵀ.
    let mut ridged = m.clone();
    for (i, row) in ridged.iter_mut().enumerate() {
        row[i] += 1e-9;
    }
    let l = fit::cholesky(&ridged)?;
    // X = L⁻¹ Mp (forward substitution per column), C = L⁻¹ Xᵀ.
    let lower = |b: &[f64]| -> Vec<f64> {
        let mut y = vec![0.0; na];
        for i in 0..na {
            let s: f64 = (0..i).map(|k| l[i][k] * y[k]).sum();
            y[i] = (b[i] - s) / l[i][i];
        }
        y
    };
    let x: Vec<Vec<f64>> = (0..na)
        .map(|j| lower(&(0..na).map(|i| mp[i][j]).collect::<Vec<_>>()))
        .collect();
    // x[j] = column j of L⁻¹Mp; C = L⁻¹ (L⁻¹Mp)ᵀ.
    let cc: Vec<Vec<f64>> = (0..na)
        .map(|i| lower(&(0..na).map(|j| x[j][i]).collect::<Vec<_>>()))
        .collect();
    let mut c = vec![vec![0.0; na]; na];
    for i in 0..na {
        for j in 0..na {
            c[i][j] = 0.5 * (cc[i][j] + cc[j][i]);
        }
    }
    let (mu, w) = symmetric_eigen(&c);
    let keep: Vec<usize> = (0..na).filter(|&i| mu[i] >= MU_MIN).collect();
    // u = L⁻ᵀ w (back substitution).
    let upper = |b: &[f64]| -> Vec<f64> {
        let mut y = vec![0.0; na];
        for i in (0..na).rev() {
            let s: f64 = (i + 1..na).map(|k| l[k][i] * y[k]).sum();
            y[i] = (b[i] - s) / l[i][i];
        }
        y
    };
    let mut u = vec![vec![0.0; keep.len()]; cols.len()];
    for (j, &e) in keep.iter().enumerate() {
        let we: Vec<f64> = (0..na).map(|i| w[i][e]).collect();
        let ue = upper(&we);
        for (i, &a) in active.iter().enumerate() {
            u[a][j] = ue[i];
        }
    }
    Some(u)
}

/// [`fit::solve_spd`], refusing a solution that overflowed.
fn solve_spd(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    crate::identify::fit::solve_spd(a, b).filter(|x| x.iter().all(|v| v.is_finite()))
}

/// [`fit::invert_spd`], refusing an inverse that overflowed.
fn inverse(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    crate::identify::fit::invert_spd(a).filter(|m| m.iter().flatten().all(|v| v.is_finite()))
}

/// Sufficient statistics of the linearised problem per fold (block parity) and channel:
/// JᵀJ, Jᵀr and rᵀr, columns scaled to unit norm.
struct Stats {
    g: [[Vec<Vec<f64>>; N_OUT]; 2],
    b: [[Vec<f64>; N_OUT]; 2],
    s: [[f64; N_OUT]; 2],
}

fn stats(cols: &[&[f64]], r: &[f64], rows: &Rows) -> Stats {
    let p = cols.len();
    let mut st = Stats {
        g: std::array::from_fn(|_| std::array::from_fn(|_| vec![vec![0.0; p]; p])),
        b: std::array::from_fn(|_| std::array::from_fn(|_| vec![0.0; p])),
        s: [[0.0; N_OUT]; 2],
    };
    let mut j = vec![0.0; p];
    for i in 0..r.len() {
        let f = (rows.block[i] % 2) as usize;
        let k = rows.channel[i] as usize;
        for (q, c) in cols.iter().enumerate() {
            j[q] = c[i];
        }
        st.s[f][k] += r[i] * r[i];
        let (g, b) = (&mut st.g[f][k], &mut st.b[f][k]);
        for a in 0..p {
            if j[a] == 0.0 {
                continue;
            }
            b[a] += j[a] * r[i];
            for c in 0..=a {
                g[a][c] += j[a] * j[c];
            }
        }
    }
    for f in 0..2 {
        for k in 0..N_OUT {
            for a in 0..p {
                for c in 0..a {
                    st.g[f][k][c][a] = st.g[f][k][a][c];
                }
            }
        }
    }
    st
}

fn sum_over(m: &[Vec<Vec<f64>>], p: usize) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; p]; p];
    for g in m {
        for a in 0..p {
            for c in 0..p {
                out[a][c] += g[a][c];
            }
        }
    }
    out
}

/// Minimiser of ‖r + Jθ‖² + λθᵀPθ from the statistics (G, b), with a tiny ridge.
fn penalised(g: &[Vec<f64>], b: &[f64], pen: &[Vec<f64>], lambda: f64) -> Option<Vec<f64>> {
    let p = b.len();
    let mut a = g.to_vec();
    for i in 0..p {
        for j in 0..p {
            a[i][j] += lambda * pen[i][j];
        }
        a[i][i] += 1e-9 * a[i][i].max(1e-12);
    }
    let neg: Vec<f64> = b.iter().map(|x| -x).collect();
    solve_spd(&a, &neg)
}

/// ‖r + Jθ‖² on statistics (G, b, s).
fn ss(g: &[Vec<f64>], b: &[f64], s: f64, th: &[f64]) -> f64 {
    let p = th.len();
    let mut q = s;
    for a in 0..p {
        q += 2.0 * th[a] * b[a];
        for c in 0..p {
            q += th[a] * g[a][c] * th[c];
        }
    }
    q.max(0.0)
}

/// Two-fold cross-validated sums of squares per channel of the penalised fit at λ.
fn cv(st: &Stats, pen: &[Vec<f64>], lambda: f64) -> Option<[f64; N_OUT]> {
    let p = pen.len();
    let mut out = [0.0; N_OUT];
    for f in 0..2 {
        let g = sum_over(&st.g[f], p);
        let b: Vec<f64> = (0..p).map(|a| st.b[f].iter().map(|v| v[a]).sum()).collect();
        let th = penalised(&g, &b, pen, lambda)?;
        let o = 1 - f;
        for k in 0..N_OUT {
            out[k] += ss(&st.g[o][k], &st.b[o][k], st.s[o][k], &th);
        }
    }
    Some(out)
}

/// What the screen found for one family.
pub struct Screened {
    /// The family.
    pub family: Family,
    /// Its table term (values 0).
    pub effect: CustomEffect,
    /// Out-of-fold gain over the vocabulary refitted alone: overall, averaged over channels.
    pub cv_gain: (f64, f64),
    /// The chosen λ (in the scaled coordinates).
    pub lambda: f64,
    /// The columns of the identifiable coordinates φ (unit norm).
    cols: Vec<Vec<f64>>,
    /// θ = Uφ: the scaled values (value = θ / norm) of each identifiable coordinate.
    basis: Vec<Vec<f64>>,
    norms: Vec<f64>,
    pen: Vec<Vec<f64>>,
}

/// A learned term fitted through the replay.
pub struct Learned {
    /// The model with the term (and the vocabulary's parameters moved with it).
    pub model: Model,
    /// The family.
    pub family: Family,
    /// Out-of-fold gain of the screen.
    pub cv_gain: (f64, f64),
    /// Covariance of the term's values (SI, in the order of its parameters).
    pub cov: Vec<Vec<f64>>,
    /// Its shape over the range the logs visit.
    pub shape: Shape,
}

/// The replay's columns of a table term's values added to `base` (∂r/∂c, SI).
fn value_columns(
    base: &Model,
    fam: &Family,
    e: &CustomEffect,
    exps: &[Experiment],
    opts: &FitOptions,
    r0: &[f64],
    rows: &Rows,
) -> Vec<Vec<f64>> {
    let Some(t) = e.table() else { return Vec::new() };
    if let CustomKind::Sensor { channel, .. } = &fam.kind {
        // The map acts on its channel's prediction only: y = x + Σ w_k(x) c_k, so its column
        // is w_k(x) over the channel's scale on that channel's rows, 0 elsewhere.
        let Some(k) = (0..N_OUT).find(|&k| out_name(k) == channel) else {
            return Vec::new();
        };
        let si = if channel.ends_with("_bar") { 1e5 } else { 1.0 };
        let mut cols = vec![vec![0.0; r0.len()]; e.params.len()];
        for i in 0..r0.len() {
            if rows.channel[i] as usize != k || !rows.truth[i].is_finite() {
                continue;
            }
            for (g, w) in t.weights_at(&[rows.truth[i]]) {
                cols[t.slots[g]][i] = w / (si * SENSOR_SCALE[k]);
            }
        }
        return cols;
    }
    let mut with = base.clone();
    with.custom.push(e.clone());
    let c = with.custom.len() - 1;
    let h = probe(fam);
    (0..e.params.len())
        .into_par_iter()
        .map(|j| {
            let mut m = with.clone();
            let _ = m.set(
                ParamRef {
                    section: Section::Custom(c),
                    index: j,
                },
                h,
            );
            let r = fit::training_residuals(&m, exps, opts);
            if r.len() != r0.len() {
                return vec![0.0; r0.len()];
            }
            r.iter().zip(r0).map(|(a, b)| (a - b) / h).collect()
        })
        .collect()
}

/// The vocabulary's parameters that join every family's fit, and their columns at `base`.
pub fn vocabulary_columns(
    base: &Model,
    exps: &[Experiment],
    opts: &FitOptions,
    r0: &[f64],
) -> (Vec<ParamRef>, Vec<Vec<f64>>) {
    let params: Vec<ParamRef> = fit::default_params(base)
        .into_iter()
        .filter(|p| base.get(*p).is_some())
        .collect();
    let shared = fit::shared_columns(base, exps, opts, &params, r0);
    shared.cols.into_iter().unzip()
}

/// The screen of every family (see the module doc), best out-of-fold gain first.
pub fn screen(
    base: &Model,
    exps: &[Experiment],
    opts: &FitOptions,
    preds: &[Prediction],
    r0: &[f64],
    vocab: &(Vec<ParamRef>, Vec<Vec<f64>>),
    progress: &(dyn Fn(&str) + Sync),
) -> Vec<Screened> {
    let states = sample_states(exps);
    let truth: Vec<Vec<f64>> = (0..N_OUT).map(|k| predicted_channel(exps, preds, k)).collect();
    let fams = families(exps, &states, &truth);
    let rows = rows(exps, preds, opts);
    if rows.channel.len() != r0.len() {
        return Vec::new();
    }
    progress(&format!(
        "learning the missing term as a function: {} families, {} values",
        fams.len(),
        fams.iter()
            .map(|f| f.axes.iter().map(|a| a.1.len()).product::<usize>())
            .sum::<usize>()
    ));
    let vnorm: Vec<f64> = vocab
        .1
        .iter()
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect();
    let vcols: Vec<Vec<f64>> = vocab
        .1
        .iter()
        .zip(&vnorm)
        .filter(|(_, n)| **n > 0.0 && n.is_finite())
        .map(|(c, n)| c.iter().map(|x| x / n).collect())
        .collect();
    let vref: Vec<&[f64]> = vcols.iter().map(|c| c.as_slice()).collect();
    // The vocabulary alone, refitted on the same folds: the baseline of every family's gain.
    let vstats = stats(&vref, r0, &rows);
    let zero = vec![vec![0.0; vref.len()]; vref.len()];
    let base_ss = cv(&vstats, &zero, 0.0).unwrap_or_else(|| {
        let mut s = [0.0; N_OUT];
        for f in 0..2 {
            for k in 0..N_OUT {
                s[k] += vstats.s[f][k];
            }
        }
        s
    });
    drop(vstats);
    let mut out: Vec<Screened> = fams
        .into_par_iter()
        .filter_map(|fam| {
            let e = fam.effect()?;
            let raw = value_columns(base, &fam, &e, exps, opts, r0, &rows);
            let norms: Vec<f64> = raw
                .iter()
                .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
                .collect();
            if norms.iter().all(|n| *n == 0.0) {
                return None;
            }
            let cols: Vec<Vec<f64>> = raw
                .iter()
                .zip(&norms)
                .map(|(c, n)| {
                    if *n > 0.0 {
                        c.iter().map(|x| x / n).collect()
                    } else {
                        c.clone()
                    }
                })
                .collect();
            // The identifiable part of the table (see the module doc): directions of its values
            // whose replay response the vocabulary's own parameters cannot make.
            let basis = identifiable(&cols, &norms, &vref)?;
            let pt = basis.first().map_or(0, |r| r.len());
            if pt == 0 {
                return None;
            }
            let tcols: Vec<Vec<f64>> = (0..pt).map(|j| combine(&cols, &basis, j)).collect();
            drop(cols);
            let all: Vec<&[f64]> = tcols.iter().map(|c| c.as_slice()).chain(vref.iter().copied()).collect();
            let p = all.len();
            let st = stats(&all, r0, &rows);
            // The penalty on the values' scaled coordinates (value = θ / norm), then on the
            // identifiable coordinates φ (θ = Uφ): UᵀPU; the vocabulary unpenalised.
            let t = e.table()?;
            let nv = norms.len();
            let mut pen_t = vec![vec![0.0; nv]; nv];
            for row in roughness(&fam) {
                for &(a, wa) in &row {
                    for &(b, wb) in &row {
                        let (sa, sb) = (t.slots[a], t.slots[b]);
                        let (na, nb) = (norms[sa].max(1e-300), norms[sb].max(1e-300));
                        if norms[sa] > 0.0 && norms[sb] > 0.0 {
                            pen_t[sa][sb] += wa * wb / (na * nb);
                        }
                    }
                }
            }
            let mut pen = vec![vec![0.0; p]; p];
            for i in 0..pt {
                for j in 0..pt {
                    let mut q = 0.0;
                    for a in 0..nv {
                        if basis[a][i] == 0.0 {
                            continue;
                        }
                        for c in 0..nv {
                            q += basis[a][i] * pen_t[a][c] * basis[c][j];
                        }
                    }
                    pen[i][j] = q;
                }
            }
            let g = sum_over(&st.g[0], p);
            let tr_g: f64 = (0..pt).map(|a| g[a][a]).sum::<f64>() * 2.0;
            let tr_p: f64 = (0..pt).map(|a| pen[a][a]).sum::<f64>().max(1e-300);
            let scale = tr_g / tr_p;
            let (lambda, best) = LOG_LAMBDA
                .filter_map(|k| {
                    let l = 10f64.powi(k) * scale;
                    cv(&st, &pen, l).map(|s| (l, s))
                })
                .min_by(|a, b| a.1.iter().sum::<f64>().total_cmp(&b.1.iter().sum::<f64>()))?;
            let tb: f64 = base_ss.iter().sum();
            let present: Vec<usize> = (0..N_OUT).filter(|&k| base_ss[k] > 0.0).collect();
            let overall = 1.0 - best.iter().sum::<f64>() / tb.max(1e-300);
            let channel =
                present.iter().map(|&k| 1.0 - best[k] / base_ss[k]).sum::<f64>() / present.len().max(1) as f64;
            Some(Screened {
                family: fam,
                effect: e,
                cv_gain: (overall, channel),
                lambda,
                cols: tcols,
                basis,
                norms,
                pen,
            })
        })
        .collect();
    out.sort_by(|a, b| b.cv_gain.0.max(b.cv_gain.1).total_cmp(&a.cv_gain.0.max(a.cv_gain.1)));
    for s in &out {
        progress(&format!(
            "  {}: out-of-fold gain {:.1} % (channels {:.1} %), λ {:.2e}",
            s.family.name,
            100.0 * s.cv_gain.0,
            100.0 * s.cv_gain.1,
            s.lambda
        ));
    }
    out
}

/// Whether a screened family can reach the held-out test's gain (with the screen's margin).
pub fn promising(s: &Screened) -> bool {
    let need = MIN_RELATIVE_GAIN / SCREEN_MARGIN;
    s.cv_gain.0 >= need || s.cv_gain.1 >= need
}

/// Fits a screened family through the replay: the linearised penalised step, then chord
/// iterations (see the module doc).
pub fn fit_through_replay(
    s: &Screened,
    base: &Model,
    exps: &[Experiment],
    opts: &FitOptions,
    r0: &[f64],
    vocab: &(Vec<ParamRef>, Vec<Vec<f64>>),
) -> Option<Learned> {
    let pt = s.cols.len();
    let vnorm: Vec<f64> = vocab
        .1
        .iter()
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect();
    let vkeep: Vec<usize> = (0..vnorm.len())
        .filter(|&i| vnorm[i] > 0.0 && vnorm[i].is_finite())
        .collect();
    let vcols: Vec<Vec<f64>> = vkeep
        .iter()
        .map(|&i| vocab.1[i].iter().map(|x| x / vnorm[i]).collect())
        .collect();
    let all: Vec<&[f64]> = s
        .cols
        .iter()
        .map(|c| c.as_slice())
        .chain(vcols.iter().map(|c| c.as_slice()))
        .collect();
    let p = all.len();
    // Whole-training normal equations.
    let mut g = vec![vec![0.0; p]; p];
    for a in 0..p {
        for c in 0..=a {
            let v: f64 = all[a].iter().zip(all[c]).map(|(x, y)| x * y).sum();
            g[a][c] = v;
            g[c][a] = v;
        }
    }
    let jt = |r: &[f64]| -> Vec<f64> { all.iter().map(|c| c.iter().zip(r).map(|(x, y)| x * y).sum()).collect() };
    let mut model = base.clone();
    model.custom.push(s.effect.clone());
    let ci = model.custom.len() - 1;
    let start: Vec<f64> = vkeep.iter().map(|&i| base.get(vocab.0[i]).unwrap_or(0.0)).collect();
    // θ (scaled coordinates) → the model: value c_a = θ_a / norm_a; vocabulary x = x0 + θ/norm.
    let apply = |th: &[f64]| -> Model {
        let mut m = model.clone();
        for a in 0..s.norms.len() {
            let ta: f64 = (0..pt).map(|j| s.basis[a][j] * th[j]).sum();
            let v = if s.norms[a] > 0.0 { ta / s.norms[a] } else { 0.0 };
            let info = &m.custom[ci].params[a];
            let v = v.clamp(info.min, info.max);
            let _ = m.set(
                ParamRef {
                    section: Section::Custom(ci),
                    index: a,
                },
                v,
            );
        }
        for (q, &i) in vkeep.iter().enumerate() {
            let r = vocab.0[i];
            if let Some(info) = m.param_info(r) {
                let x = (start[q] + th[pt + q] / vnorm[i]).clamp(info.min, info.max);
                let _ = m.set(r, x);
            }
        }
        m
    };
    let pen_cost = |th: &[f64]| -> f64 {
        let mut q = 0.0;
        for a in 0..pt {
            for c in 0..pt {
                q += th[a] * s.pen[a][c] * th[c];
            }
        }
        s.lambda * q
    };
    let sq = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
    let mut th = vec![0.0; p];
    let mut r = r0.to_vec();
    let mut phi = sq(&r);
    for _ in 0..=CHORD_ITER {
        // Gradient of the penalised objective at θ with the fixed J: Jᵀr + λPθ.
        let mut grad = jt(&r);
        for a in 0..pt {
            grad[a] += s.lambda * (0..pt).map(|c| s.pen[a][c] * th[c]).sum::<f64>();
        }
        let Some(delta) = penalised(&g, &grad, &s.pen_full(p), s.lambda) else {
            break;
        };
        let mut step = 1.0;
        let mut moved = false;
        for _ in 0..3 {
            let cand: Vec<f64> = th.iter().zip(&delta).map(|(a, d)| a + step * d).collect();
            let m = apply(&cand);
            let rc = fit::training_residuals(&m, exps, opts);
            if rc.len() == r.len() {
                let pc = sq(&rc) + pen_cost(&cand);
                if pc < phi {
                    th = cand;
                    r = rc;
                    phi = pc;
                    moved = true;
                    break;
                }
            }
            step *= 0.5;
        }
        if !moved {
            break;
        }
    }
    if th.iter().take(pt).all(|x| *x == 0.0) {
        return None;
    }
    let fitted = apply(&th);
    // Block sandwich covariance of θ, then of the values (SI).
    let rws_blocks = block_of_rows(exps, opts, r.len());
    let nb = rws_blocks.iter().copied().max().map_or(0, |m| m + 1);
    let mut score = vec![vec![0.0; p]; nb];
    for (i, &b) in rws_blocks.iter().enumerate() {
        for a in 0..p {
            score[b][a] += all[a][i] * r[i];
        }
    }
    let mut meat = vec![vec![0.0; p]; p];
    for sb in &score {
        for a in 0..p {
            for c in 0..p {
                meat[a][c] += sb[a] * sb[c];
            }
        }
    }
    let pen = s.pen_full(p);
    let mut h = g.clone();
    for a in 0..p {
        for c in 0..p {
            h[a][c] += s.lambda * pen[a][c];
        }
        h[a][a] += 1e-9 * h[a][a].max(1e-12);
    }
    let cov_th = inverse(&h).map(|hi| {
        let mut t1 = vec![vec![0.0; p]; p];
        for a in 0..p {
            for c in 0..p {
                t1[a][c] = (0..p).map(|k| hi[a][k] * meat[k][c]).sum();
            }
        }
        let mut out = vec![vec![0.0; p]; p];
        for a in 0..p {
            for c in 0..p {
                out[a][c] = (0..p).map(|k| t1[a][k] * hi[k][c]).sum();
            }
        }
        out
    });
    // Back to the values: cov(c) = D⁻¹U cov(φ) UᵀD⁻¹, D the columns' norms.
    let nv = s.norms.len();
    let cov: Vec<Vec<f64>> = match cov_th {
        Some(ct) => {
            let uc: Vec<Vec<f64>> = (0..nv)
                .map(|a| {
                    (0..pt)
                        .map(|j| (0..pt).map(|i| s.basis[a][i] * ct[i][j]).sum())
                        .collect()
                })
                .collect();
            (0..nv)
                .map(|a| {
                    (0..nv)
                        .map(|c| {
                            let (na, nc) = (s.norms[a], s.norms[c]);
                            if na > 0.0 && nc > 0.0 {
                                (0..pt).map(|j| uc[a][j] * s.basis[c][j]).sum::<f64>() / (na * nc)
                            } else {
                                0.0
                            }
                        })
                        .collect()
                })
                .collect()
        }
        None => vec![vec![0.0; nv]; nv],
    };
    let mut visits = sample_states(exps);
    if let CustomKind::Sensor { channel, .. } = &s.family.kind
        && let Some(k) = (0..N_OUT).find(|&k| out_name(k) == channel)
    {
        // The map reads the truth: the fitted model's value of the channel, where measured.
        let preds = fit::predict_all(&fitted, exps, opts);
        let truth = predicted_channel(exps, &preds, k);
        let measured = exps
            .iter()
            .flat_map(|e| (0..e.t.len()).map(move |_| e.measured[k].is_some()));
        for ((st, x), m) in visits.iter_mut().zip(truth).zip(measured) {
            st[var::X] = if m { x } else { f64::NAN };
        }
    }
    let shape = shape::of_table(&fitted.custom[ci], Some(&cov), &Visits { states: &visits })?;
    Some(Learned {
        model: fitted,
        family: s.family.clone(),
        cv_gain: s.cv_gain,
        cov,
        shape,
    })
}

impl Screened {
    /// The penalty over every coordinate (the vocabulary's unpenalised).
    fn pen_full(&self, p: usize) -> Vec<Vec<f64>> {
        let pt = self.pen.len().min(p);
        let mut out = vec![vec![0.0; p]; p];
        for a in 0..pt {
            for c in 0..pt {
                out[a][c] = self.pen[a][c];
            }
        }
        out
    }
}

/// The 5 s block of every training residual (the order of `fit::training_residuals`).
fn block_of_rows(exps: &[Experiment], opts: &FitOptions, n: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(n);
    let mut next = 0;
    for e in exps {
        let sp = split_of(e, opts);
        let t0 = e.t.get(sp.start).copied().unwrap_or(0.0);
        let mut last = 0;
        for meas in &e.measured {
            if meas.is_none() {
                continue;
            }
            for i in sp.start..sp.split {
                let b = ((e.t[i] - t0) / BLOCK_S) as usize;
                last = last.max(b);
                out.push(next + b);
            }
        }
        next += last + 1;
    }
    out.resize(n, next);
    out
}
