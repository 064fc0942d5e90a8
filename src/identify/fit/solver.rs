//! Levenberg–Marquardt over the optimiser's coordinates (log-scaled for positive parameters
//! spanning decades, each step kept within a box trust region and the bounds), Broyden's
//! update of the Jacobian, the Gauss–Newton predictions of the screen, and the coarse scans
//! before a fit.

use super::coord::Coord;
use super::linalg::{normal_equations, solve_spd};
use super::objective::{cost, residual_layout};
use super::stats::finish;
use super::work::counted_residuals;
use super::{FitEnd, FitOptions, FitResult, JacobianUpdate, PROGRESS_WINDOW, SharedColumns, TrustRegion, scanned};
use crate::identify::replay::Experiment;
use crate::sim::model::{Model, ParamRef};
use rayon::prelude::*;

/// Largest move of one optimiser coordinate per iteration.
const MAX_STEP: f64 = 0.7;

/// Coarse start: for each scanned parameter among `params` present in the model, evaluates
/// the training cost at values ×10^{−2…+1} (half decades, within bounds; for a parameter at
/// zero, 0.3 % to 30 % of its upper bound) and keeps the best, one parameter after another.
/// Returns the improved model.
pub fn scan_start(model: &Model, exps: &[Experiment], opts: &FitOptions, params: &[ParamRef]) -> Model {
    scan_start_residuals(model, exps, opts, params).0
}

/// [`scan_start`], and the training residuals of the model it returns.
pub fn scan_start_residuals(
    model: &Model,
    exps: &[Experiment],
    opts: &FitOptions,
    params: &[ParamRef],
) -> (Model, Vec<f64>) {
    let mut best = model.clone();
    let mut best_r = counted_residuals(&opts.work.0.scan, &best, exps, opts);
    let mut best_cost = cost(&best_r);
    for &p in params.iter().filter(|p| scanned(**p)) {
        let Some(x0) = best.get(p) else { continue };
        let Some(s) = best.param_info(p) else { continue };
        let trials: Vec<f64> = if x0 == 0.0 || x0 <= s.min {
            // At a neutral zero: a log grid towards the upper bound, and the lower one if
            // negative values are allowed (a drift may go either way).
            let mut v: Vec<f64> = [0.003, 0.01, 0.03, 0.1, 0.3].iter().map(|f| f * s.max).collect();
            if s.min < 0.0 {
                v.extend([0.003, 0.01, 0.03, 0.1, 0.3].iter().map(|f| f * s.min));
            }
            v
        } else {
            [-2.0f64, -1.5, -1.0, -0.5, 0.5, 1.0]
                .iter()
                .map(|k| (x0 * 10f64.powf(*k)).clamp(s.min, s.max))
                .filter(|v| (v - x0).abs() > 1e-12 * x0.abs())
                .collect()
        };
        let results: Vec<(f64, Model, Vec<f64>)> = trials
            .par_iter()
            .map(|&v| {
                let mut m = best.clone();
                let _ = m.set(p, v);
                let r = counted_residuals(&opts.work.0.scan, &m, exps, opts);
                (cost(&r), m, r)
            })
            .collect();
        for (c, m, r) in results {
            if c.is_finite() && c < best_cost {
                best_cost = c;
                best = m;
                best_r = r;
            }
        }
    }
    (best, best_r)
}

fn apply(model: &Model, params: &[ParamRef], coords: &[Coord], theta: &[f64]) -> Model {
    let mut m = model.clone();
    for ((p, c), th) in params.iter().zip(coords).zip(theta) {
        let x = c.to_x(*th);
        if let Some(s) = model.param_info(*p) {
            let _ = m.set(*p, x.clamp(s.min, s.max));
        }
    }
    m
}

/// Fits `opts.params` of `model` to the experiments; `progress(iter, cost)` after each iteration.
pub fn fit(model: &Model, exps: &[Experiment], opts: &FitOptions, progress: impl FnMut(usize, f64)) -> FitResult {
    fit_with(model, exps, opts, progress).0
}

/// `model` as it is, with its training residuals `r`, reported as a fit that took no step (no
/// standard errors): what a candidate the screen does not refit reports.
pub fn evaluate(model: &Model, r: &[f64], opts: &FitOptions) -> FitResult {
    let (params, coords): (Vec<ParamRef>, Vec<Coord>) = opts
        .params
        .iter()
        .filter_map(|&p| Some((p, Coord::new(&model.param_info(p)?, model.get(p)?))))
        .unzip();
    let theta: Vec<f64> = params
        .iter()
        .zip(&coords)
        .map(|(p, c)| c.to_theta(model.get(*p).unwrap_or(0.0)))
        .collect();
    finish(model.clone(), &params, &coords, &theta, &[], r, 0, Vec::new())
}

/// Finite-difference columns of the training residuals at `model` for `params` (those it has),
/// in parallel, with the step a fit takes, as ∂r/∂x in SI units; `r` is the residual at `model`.
pub fn shared_columns(
    model: &Model,
    exps: &[Experiment],
    opts: &FitOptions,
    params: &[ParamRef],
    r: &[f64],
) -> SharedColumns {
    let cols = params
        .par_iter()
        .filter_map(|&p| {
            let x = model.get(p)?;
            let info = model.param_info(p)?;
            let c = Coord::new(&info, x);
            let th = c.to_theta(x);
            let (step, dir) = fd_step(c, th);
            let mut m = model.clone();
            let _ = m.set(p, c.to_x(th + dir * step).clamp(info.min, info.max));
            let rj = counted_residuals(&opts.work.0.jacobian, &m, exps, opts);
            let scale = dir * step * c.dx_dtheta(x);
            (rj.len() == r.len()).then(|| (p, r.iter().zip(&rj).map(|(a, b)| (b - a) / scale).collect()))
        })
        .collect();
    SharedColumns { cols }
}

/// Forward-difference step in a coordinate and its direction (backwards at the upper bound).
fn fd_step(c: Coord, th: f64) -> (f64, f64) {
    let step = if c.log { 0.01 } else { 1e-3 * th.abs().max(1.0) };
    (step, if th + step > c.hi { -1.0 } else { 1.0 })
}

/// The residual the Gauss–Newton model predicts at its unconstrained, undamped minimum:
/// r + Jδ with (JᵀJ)δ = −Jᵀr (a 1e-9 relative ridge for conditioning); None if singular.
fn gauss_newton_residual(jac: &[Vec<f64>], r: &[f64], jtj: &[Vec<f64>], jtr: &[f64]) -> Option<Vec<f64>> {
    let mut a = jtj.to_vec();
    for (i, row) in a.iter_mut().enumerate() {
        row[i] += 1e-9 * row[i].max(1e-12);
    }
    let neg: Vec<f64> = jtr.iter().map(|x| -x).collect();
    let delta = solve_spd(&a, &neg)?;
    let mut p = r.to_vec();
    for (col, d) in jac.iter().zip(&delta) {
        for (pi, ji) in p.iter_mut().zip(col) {
            *pi += ji * d;
        }
    }
    p.iter().all(|x| x.is_finite()).then_some(p)
}

/// The residual the Gauss–Newton model with columns `cols` (∂r/∂x, any units) predicts at its
/// unconstrained minimum over those parameters, r + Jδ; None if the columns are degenerate.
/// The columns are scaled to unit norm first (the minimum does not depend on their units).
pub fn gauss_newton_prediction(cols: &[&[f64]], r: &[f64]) -> Option<Vec<f64>> {
    let scaled: Vec<Vec<f64>> = cols
        .iter()
        .filter_map(|c| {
            let n = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            (n > 0.0 && n.is_finite() && c.len() == r.len()).then(|| c.iter().map(|x| x / n).collect())
        })
        .collect();
    if scaled.is_empty() {
        return Some(r.to_vec());
    }
    let (jtj, jtr) = normal_equations(&scaled, r);
    gauss_newton_residual(&scaled, r, &jtj, &jtr)
}

/// [`fit`], and how it ended.
///
/// Two stops besides the stall test, both taken only on a fresh finite-difference Jacobian
/// (every iteration's with [`JacobianUpdate::Full`]), so that up to the stop the iterations
/// are exactly those of a fit without them:
/// - `predicted_tol`: when the Gauss–Newton model's own minimum lies less than
///   `predicted_tol`·cost below the current cost, no step can gain more than that to first
///   order (a damped or bounded step only gains less), so the iterations left would move the
///   fit's figures by about that fraction — at 1e-4, three orders below anything the
///   diagnosis's held-out test (a 15 % gain, t ≥ 3) can resolve.
/// - `give_up` (see [`GiveUp`]).
///
/// And one on the fit's own record, `progress_tol`: when the last [`PROGRESS_WINDOW`]
/// iterations together removed less than `progress_tol`·cost, the fit is creeping along a
/// valley that its quadratic model does not see (stick–slip friction makes the objective rough
/// below the finite-difference step, so a fresh Jacobian keeps predicting more than 10⁻⁴ while
/// the steps remove 10⁻⁵ each: on 300 s logs the accepted effect's full refit spent its last ten
/// of 25 iterations on 3·10⁻⁴ of the cost). At 10⁻³ per five iterations, what is left to gain
/// at that pace is two orders below the held-out test's 15 % gain. A creep can still end in a
/// drop (once, 2 % in the last three of 25 iterations, string_compliance's full refit at 300 s):
/// the stop is checked against the verdicts of the demos and of the synthetic sweep at 120–150 s
/// and 300 s, which are the same with it.
pub fn fit_with(
    model: &Model,
    exps: &[Experiment],
    opts: &FitOptions,
    mut progress: impl FnMut(usize, f64),
) -> (FitResult, FitEnd) {
    let params: Vec<ParamRef> = opts
        .params
        .iter()
        .copied()
        .filter(|p| model.get(*p).is_some())
        .collect();
    let np = params.len();
    let coords: Vec<Coord> = params
        .iter()
        .map(|p| match model.param_info(*p) {
            Some(info) => Coord::new(&info, model.get(*p).unwrap_or(0.0)),
            None => Coord {
                log: false,
                scale: 1.0,
                lo: f64::NEG_INFINITY,
                hi: f64::INFINITY,
            },
        })
        .collect();
    let mut theta: Vec<f64> = params
        .iter()
        .zip(&coords)
        .map(|(p, c)| c.to_theta(model.get(*p).unwrap_or(0.0)))
        .collect();
    let mut cur = apply(model, &params, &coords, &theta);
    let mut r = counted_residuals(&opts.work.0.trial, &cur, exps, opts);
    let nr = r.len().max(1);
    let mut c0 = cost(&r);
    let mut lambda = 0.1;
    let mut iterations = 0;
    // The cost after each iteration (the start first), for `progress_tol`.
    let mut record = vec![c0];
    let mut jac: Vec<Vec<f64>> = Vec::new();
    let mut stall = 0;
    let mut warnings = Vec::new();
    let mut end = FitEnd::Done;
    if np == 0 {
        let res = finish(cur, &params, &coords, &theta, &[], &r, 0, warnings);
        return (res, end);
    }
    let fd_column = |j: usize, theta: &[f64], r: &[f64]| -> Vec<f64> {
        let mut th = theta.to_vec();
        let (step, dir) = fd_step(coords[j], th[j]);
        th[j] += dir * step;
        let m = apply(model, &params, &coords, &th);
        let rj = counted_residuals(&opts.work.0.jacobian, &m, exps, opts);
        r.iter().zip(&rj).map(|(a, b)| (b - a) / (dir * step)).collect()
    };
    // Forward-difference Jacobian, columns in parallel.
    let jacobian_at = |theta: &[f64], r: &[f64]| -> Vec<Vec<f64>> {
        (0..np).into_par_iter().map(|j| fd_column(j, theta, r)).collect()
    };
    let layout = opts.give_up.as_ref().map(|_| residual_layout(exps, opts));
    // Broyden: whether `jac` is a finite-difference Jacobian at `theta`, and iterations since one.
    let (mut fresh, mut since_full) = (false, 0usize);
    let (broyden, refresh) = match opts.jacobian {
        JacobianUpdate::Full => (false, 1),
        JacobianUpdate::Broyden { refresh } => (true, refresh.max(1)),
    };
    for it in 0..opts.max_iter {
        iterations = it + 1;
        if !broyden || !fresh && (jac.is_empty() || since_full >= refresh) {
            jac = jacobian_at(&theta, &r);
            fresh = true;
            since_full = 0;
        }
        let (jtj, jtr) = normal_equations(&jac, &r);
        if fresh
            && (opts.give_up.is_some() || opts.predicted_tol > 0.0)
            && let Some(p) = gauss_newton_residual(&jac, &r, &jtj, &jtr)
        {
            if let (Some(g), Some(layout)) = (&opts.give_up, &layout)
                && g.abandons(layout, &p)
            {
                (iterations, end) = (it, FitEnd::GaveUp(it));
                break;
            }
            let decrease = c0 - cost(&p);
            if opts.predicted_tol > 0.0 && decrease < opts.predicted_tol * c0 {
                iterations = it;
                break;
            }
        }
        let lambda_start = lambda;
        // Whether this iteration's step comes from a finite-difference Jacobian at `theta`
        // (Broyden's update makes `jac` stale once the step is taken).
        let was_fresh = fresh;
        let mut improved = false;
        // Trust region: no coordinate moves more than MAX_STEP per iteration (a factor
        // e^0.7 ≈ 2 for log-scaled parameters, 70 % of the starting value otherwise), so a
        // poorly determined direction cannot throw the fit into a degenerate corner; the box's
        // radius halved with each failed trial, as the damping grows (see [`TrustRegion`]).
        let mut radius = MAX_STEP;
        for _ in 0..8 {
            let mut a = jtj.clone();
            for i in 0..np {
                a[i][i] += lambda * jtj[i][i].max(1e-9);
            }
            let neg: Vec<f64> = jtr.iter().map(|x| -x).collect();
            let step = match opts.trust_region {
                TrustRegion::Box => box_step(&a, &neg, &theta, &coords, radius),
                TrustRegion::Scaled => solve_spd(&a, &neg).map(|d| {
                    let biggest = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                    let shrink = if biggest > MAX_STEP { MAX_STEP / biggest } else { 1.0 };
                    d.iter().map(|x| shrink * x).collect()
                }),
            };
            let Some(delta) = step else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = theta
                .iter()
                .zip(&delta)
                .zip(&coords)
                .map(|((t, d), c)| (t + d).clamp(c.lo, c.hi))
                .collect();
            let m = apply(model, &params, &coords, &trial);
            let rt = counted_residuals(&opts.work.0.trial, &m, exps, opts);
            let ct = cost(&rt);
            if ct.is_finite() && ct < c0 {
                let rel = (c0 - ct) / c0.max(1e-300);
                if broyden {
                    broyden_update(&mut jac, &theta, &trial, &r, &rt);
                    fresh = false;
                    since_full += 1;
                }
                theta = trial;
                cur = m;
                r = rt;
                c0 = ct;
                lambda = (lambda / 3.0).max(1e-7);
                improved = true;
                stall = if rel < 1e-5 { stall + 1 } else { 0 };
                break;
            }
            lambda *= 4.0;
            radius *= 0.5;
        }
        progress(iterations, c0 / nr as f64);
        record.push(c0);
        if opts.progress_tol > 0.0
            && improved
            && record.len() > PROGRESS_WINDOW
            && record[record.len() - 1 - PROGRESS_WINDOW] - c0 < opts.progress_tol * c0
        {
            break;
        }
        if !improved || stall >= 3 {
            // Three steps in a row that removed less than 10⁻⁵ of the cost each, or a failed
            // one, end the fit when the last step came from a fresh Jacobian; from an updated
            // one, the fit decides on a fresh Jacobian first. (Before, a successful step always
            // left an updated Jacobian behind, so tiny steps never ended a Broyden fit: a fresh
            // Jacobian at every iteration, each step removing 10⁻⁹ of the cost, to the limit.)
            if broyden && !was_fresh {
                // The updated Jacobian may be what failed: decide on a fresh one.
                since_full = refresh;
                stall = stall.min(2);
                if !improved {
                    lambda = lambda_start;
                }
                continue;
            }
            break;
        }
    }
    if let FitEnd::GaveUp(_) = end {
        // An abandoned fit's standard errors are not wanted: no Jacobian for them.
        let res = finish(cur, &params, &coords, &theta, &[], &r, iterations, warnings);
        return (res, end);
    }
    if iterations >= opts.max_iter {
        warnings.push(format!("stopped at the iteration limit ({})", opts.max_iter));
    }
    if broyden && !fresh {
        jac = jacobian_at(&theta, &r);
    }
    (
        finish(cur, &params, &coords, &theta, &jac, &r, iterations, warnings),
        end,
    )
}

/// The damped Gauss–Newton step: the minimum of the quadratic model ½δᵀ·a·δ − negᵀ·δ over the
/// box that the bounds and the trust region leave each coordinate, |δ_i| ≤ `radius` and
/// θ_i + δ_i within its bounds (a rectangular trust region, as scipy's `dogbox`), by active
/// set: a coordinate whose step leaves its box is held at the box's edge and the others are
/// solved again for that, until every free one is inside. None if singular.
///
/// Why a box and not the whole step scaled to `radius` (the `Scaled` option): a coordinate pinned
/// at a bound, or one in a direction the data barely determine, can have a step of 10⁴–10⁶; the
/// scaled step then moved every other parameter by 10⁻⁵–10⁻⁷ of its own Gauss–Newton step and
/// the fit crept at 10⁻⁵ per iteration with a 46 % decrease predicted (a seal level at zero,
/// the Stribeck velocity in a flat direction; 300 s logs), twenty iterations to the limit.
fn box_step(a: &[Vec<f64>], neg: &[f64], theta: &[f64], coords: &[Coord], radius: f64) -> Option<Vec<f64>> {
    let np = neg.len();
    let lo: Vec<f64> = (0..np)
        .map(|i| (coords[i].lo - theta[i]).max(-radius).min(0.0))
        .collect();
    let hi: Vec<f64> = (0..np)
        .map(|i| (coords[i].hi - theta[i]).min(radius).max(0.0))
        .collect();
    let mut fixed: Vec<Option<f64>> = vec![None; np];
    loop {
        let free: Vec<usize> = (0..np).filter(|&i| fixed[i].is_none()).collect();
        let mut delta: Vec<f64> = fixed.iter().map(|f| f.unwrap_or(0.0)).collect();
        if free.is_empty() {
            return Some(delta);
        }
        let sub: Vec<Vec<f64>> = free.iter().map(|&i| free.iter().map(|&j| a[i][j]).collect()).collect();
        let rhs: Vec<f64> = free
            .iter()
            .map(|&i| neg[i] - (0..np).filter_map(|j| fixed[j].map(|d| a[i][j] * d)).sum::<f64>())
            .collect();
        let d = solve_spd(&sub, &rhs)?;
        for (&i, di) in free.iter().zip(&d) {
            delta[i] = *di;
        }
        let mut moved = false;
        for &i in &free {
            if delta[i] < lo[i] {
                fixed[i] = Some(lo[i]);
                moved = true;
            } else if delta[i] > hi[i] {
                fixed[i] = Some(hi[i]);
                moved = true;
            }
        }
        if !moved {
            return Some(delta);
        }
    }
}

/// Broyden's rank-one update of the Jacobian (columns `jac[j]`) for the step θ0 → θ1 that
/// changed the residuals r0 → r1: J += (Δr − J·Δθ)·Δθᵀ / (Δθᵀ·Δθ), the least change of J
/// that satisfies the secant condition J·Δθ = Δr.
fn broyden_update(jac: &mut [Vec<f64>], th0: &[f64], th1: &[f64], r0: &[f64], r1: &[f64]) {
    let d: Vec<f64> = th1.iter().zip(th0).map(|(a, b)| a - b).collect();
    let dd: f64 = d.iter().map(|x| x * x).sum();
    if dd <= 0.0 || !dd.is_finite() {
        return;
    }
    let mut u: Vec<f64> = r1.iter().zip(r0).map(|(a, b)| a - b).collect();
    for (col, dj) in jac.iter().zip(&d) {
        for (ui, ji) in u.iter_mut().zip(col) {
            *ui -= ji * dj;
        }
    }
    for (col, dj) in jac.iter_mut().zip(&d) {
        let w = dj / dd;
        for (ji, ui) in col.iter_mut().zip(&u) {
            *ji += ui * w;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::fit::{GiveUp, channel_sums, gains};
    use crate::identify::replay::N_OUT;

    fn free_coord() -> Coord {
        Coord {
            log: false,
            scale: 1.0,
            lo: -10.0,
            hi: 10.0,
        }
    }

    /// The quadratic model ½δᵀAδ − bᵀδ with A = [[2, 1], [1, 2]]: unconstrained minimum
    /// δ = A⁻¹b. With b = (3, −3) that is (3, −3), inside a radius of 5, so the box leaves it.
    /// With the second coordinate at its lower bound (θ = lo), its step −3 leaves the box and is
    /// held at 0; the first then minimises ½·2·δ₁² − 3·δ₁, δ₁ = 1.5 (not the 3 of the
    /// unconstrained step with the held coordinate merely clamped).
    #[test]
    fn box_step_holds_a_coordinate_at_its_bound_and_solves_the_rest() {
        let a = vec![vec![2.0, 1.0], vec![1.0, 2.0]];
        let b = [3.0, -3.0];
        let coords = [free_coord(), free_coord()];
        let d = box_step(&a, &b, &[0.0, 0.0], &coords, 5.0).unwrap();
        assert!((d[0] - 3.0).abs() < 1e-12 && (d[1] + 3.0).abs() < 1e-12, "{d:?}");
        let d = box_step(&a, &b, &[0.0, -10.0], &coords, 5.0).unwrap();
        assert!((d[0] - 1.5).abs() < 1e-12 && d[1] == 0.0, "{d:?}");
    }

    /// A direction the data barely determine (A₂₂ = 10⁻⁸) has an unconstrained step of 10⁸: it
    /// is held at the trust radius and the well-determined coordinate keeps its own minimum
    /// (0.5, or the radius when that is shorter) — where scaling the whole step to the radius
    /// would have moved it by 10⁻⁸ of that.
    #[test]
    fn box_step_holds_a_flat_direction_at_the_radius() {
        let a = vec![vec![1.0, 0.0], vec![0.0, 1e-8]];
        let b = [2.0, 1.0];
        let coords = [free_coord(), free_coord()];
        let d = box_step(&a, &b, &[0.0, 0.0], &coords, 0.7).unwrap();
        assert!((d[0] - 0.7).abs() < 1e-12, "{d:?}");
        assert!((d[1] - 0.7).abs() < 1e-12, "{d:?}");
        let a = vec![vec![1.0, 0.0], vec![0.0, 1e-8]];
        let b = [0.5, 1.0];
        let d = box_step(&a, &b, &[0.0, 0.0], &coords, 0.7).unwrap();
        assert!((d[0] - 0.5).abs() < 1e-12 && (d[1] - 0.7).abs() < 1e-12, "{d:?}");
    }

    /// A residual that is exactly linear in two candidates' amplitudes, r(a, b) = r₀ + a·g + b·h
    /// (g, h orthogonal shapes over 400 samples, the data hold a = −3 and b = −1): the
    /// Gauss–Newton prediction is then the exact optimum, so each candidate's screened gain is
    /// known by construction — A's share of the cost, 9/(9 + 1 + 0.5) ≈ 86 % (g and h have the
    /// same norm; the rest, 0.5, is a shape neither explains), B's 1/10.5 ≈ 9.5 %.
    fn case() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = 400;
        let g: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let h: Vec<f64> = (0..n).map(|i| if (i / 2) % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let e: Vec<f64> = (0..n)
            .map(|i| {
                if (i / 4) % 2 == 0 {
                    0.5f64.sqrt()
                } else {
                    -(0.5f64.sqrt())
                }
            })
            .collect();
        let r0 = (0..n).map(|i| -3.0 * g[i] - h[i] + e[i]).collect();
        (r0, g, h)
    }

    fn predicted_gain(r0: &[f64], col: &[f64], layout: &[(usize, usize, usize)], base: &[f64; N_OUT]) -> (f64, f64) {
        let jac = vec![col.to_vec()];
        let (jtj, jtr) = normal_equations(&jac, r0);
        let p = gauss_newton_residual(&jac, r0, &jtj, &jtr).expect("regular");
        gains(base, &channel_sums(layout, &p))
    }

    /// The screen ranks by what the whole step removes, not by what a truncated fit reached: A
    /// needs a = −3; a fit stopped 5 % of the way (a = −0.15) removes 1 − 0.95² = 9.75 % of A's
    /// share, 8.4 % of the cost, and would rank A below B's complete 9.5 %. The screen gives
    /// both their exact shares, A first, and abandons neither at a 5 % threshold.
    #[test]
    fn screen_takes_the_whole_gauss_newton_step() {
        let (r0, g, h) = case();
        let layout = [(0, 0, r0.len())];
        let base = channel_sums(&layout, &r0);
        let (a, _) = predicted_gain(&r0, &g, &layout, &base);
        let (b, _) = predicted_gain(&r0, &h, &layout, &base);
        assert!((a - 9.0 / 10.5).abs() < 1e-9, "{a}");
        assert!((b - 1.0 / 10.5).abs() < 1e-9, "{b}");
        assert!(a > b);
        let truncated: Vec<f64> = r0.iter().zip(&g).map(|(r, x)| r + 0.15 * x).collect();
        let (t, _) = gains(&base, &channel_sums(&layout, &truncated));
        assert!((t - 0.0975 * 9.0 / 10.5).abs() < 1e-9, "{t}");
        assert!(t < b, "the truncated fit ranks A below B");
        let rule = GiveUp { base, min_gain: 0.05 };
        for col in [&g, &h] {
            let jac = vec![col.clone()];
            let (jtj, jtr) = normal_equations(&jac, &r0);
            let p = gauss_newton_residual(&jac, &r0, &jtj, &jtr).expect("regular");
            assert!(!rule.abandons(&layout, &p));
        }
    }

    /// A baseline that stopped short: its own parameter (column h) could still remove h's share,
    /// 1/10.5 ≈ 9.5 % of the cost. A candidate whose own column k explains nothing (a shape
    /// orthogonal to the residual) predicts that 9.5 % through the shared column alone: kept
    /// against the baseline itself (above 5 %), abandoned against the baseline's own minimum
    /// (0 %). Candidate A (its own column g) removes 9/9.5 ≈ 95 % beyond that minimum: kept by both.
    #[test]
    fn screen_credits_only_the_gain_beyond_the_baselines_own_minimum() {
        let (r0, g, h) = case();
        let n = r0.len();
        let k: Vec<f64> = (0..n).map(|i| if (i / 8) % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let layout = [(0, 0, n)];
        let against_baseline = GiveUp {
            base: channel_sums(&layout, &r0),
            min_gain: 0.05,
        };
        let against_minimum = GiveUp::beyond_baseline_minimum(&[&h], &r0, &layout, 0.05);
        // Σr0² = n·(9 + 1 + 0.5); the baseline's own column removes h's n·1.
        assert!(
            (against_minimum.base[0] - 9.5 * n as f64).abs() < 1e-9 * n as f64,
            "{:?}",
            against_minimum.base
        );
        let empty = gauss_newton_prediction(&[&k, &h], &r0).expect("regular");
        assert!(
            !against_baseline.abandons(&layout, &empty),
            "the slack passes the old rule"
        );
        assert!(against_minimum.abandons(&layout, &empty), "and not the new one");
        let a = gauss_newton_prediction(&[&g, &h], &r0).expect("regular");
        let (overall, _) = gains(&against_minimum.base, &channel_sums(&layout, &a));
        assert!((overall - 9.0 / 9.5).abs() < 1e-9, "{overall}");
        assert!(!against_minimum.abandons(&layout, &a) && !against_baseline.abandons(&layout, &a));
    }

    /// A candidate that removes little of the whole cost but much of one channel's is kept by
    /// the channel-averaged gain, as the held-out test would accept it; one that removes little
    /// of every channel is abandoned.
    #[test]
    fn screen_keeps_a_one_channel_gain_and_drops_a_small_one() {
        // Two channels: hookload's residual is large (1000 samples of ±10), a pressure's small
        // (1000 of ±1, an alternating shape the candidate's column holds exactly).
        let n = 1000;
        let mut r0 = vec![0.0; 2 * n];
        let mut col = vec![0.0; 2 * n];
        for i in 0..n {
            r0[i] = if (i / 3) % 2 == 0 { 10.0 } else { -10.0 };
            r0[n + i] = if i % 2 == 0 { 1.0 } else { -1.0 };
            col[n + i] = if i % 2 == 0 { -1.0 } else { 1.0 };
        }
        let layout = [(0, 0, n), (1, n, 2 * n)];
        let base = channel_sums(&layout, &r0);
        // Overall: 1/101 ≈ 1 %; channel-averaged: (0 + 100 %)/2 = 50 %.
        let (overall, channel) = predicted_gain(&r0, &col, &layout, &base);
        assert!((overall - 1.0 / 101.0).abs() < 1e-9, "{overall}");
        assert!((channel - 0.5).abs() < 1e-9, "{channel}");
        let rule = GiveUp { base, min_gain: 0.05 };
        let jac = vec![col.clone()];
        let (jtj, jtr) = normal_equations(&jac, &r0);
        let p = gauss_newton_residual(&jac, &r0, &jtj, &jtr).expect("regular");
        assert!(!rule.abandons(&layout, &p));
        // A column that explains 2 % of the pressure's shape and nothing else: abandoned.
        let weak: Vec<f64> = (0..2 * n)
            .map(|i| if i >= n && i % 2 == 0 { -1.0 } else { 0.0 })
            .collect();
        let mut r_weak = r0.clone();
        for i in 0..n {
            // Only a small part of the pressure residual has the weak column's shape.
            r_weak[n + i] = if i % 2 == 0 {
                0.2
            } else if (i / 2) % 2 == 0 {
                1.0
            } else {
                -1.0
            };
        }
        let base_w = channel_sums(&layout, &r_weak);
        let rule = GiveUp {
            base: base_w,
            min_gain: 0.05,
        };
        let jac = vec![weak];
        let (jtj, jtr) = normal_equations(&jac, &r_weak);
        let p = gauss_newton_residual(&jac, &r_weak, &jtj, &jtr).expect("regular");
        let (o, c) = gains(&base_w, &channel_sums(&layout, &p));
        assert!(o < 0.05 && c < 0.05, "{o} {c}");
        assert!(rule.abandons(&layout, &p));
    }
}
