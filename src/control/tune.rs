//! Tuning the friction estimator the way the thesis did on the rig (§7.2): "By using PLC Log, it
//! was possible to see the hookload and the calculated force from the LuGre friction estimator
//! simultaneously without activating the control. Hence, the estimator was tuned to resemble the
//! shape of the hookload before it was inverted and used for feed forward control."
//!
//! From a passive (follow) log: the estimator F̂(θ) runs on the velocity source the PLC will use
//! (MRU, encoder or fused) and θ = (σ0, Fc, Fs, σ2, σ1) plus a constant c are chosen by
//! Levenberg–Marquardt to minimise Σ (WT002 − (c − F̂))² after the ramp: while the drive only
//! follows, the hookload is a constant less the friction (eq. 3.56 with F_rack ≈ 0). vs
//! stays at its starting value (it was "relatively unchanged" between April and May, §7.2).
//!
//! Why it matters: the MRU's heave filter leads the true heave (≈ 0.35 s at wave 2), so an
//! estimator with the seal's own presliding stiffness reverses far too early; the fit trades
//! bristle stiffness for timing, as hand tuning against the hookload would.

use super::friction::{LugreEstimator, LugreParams};
use super::velocity::{VelocityEstimator, VelocityParams, VelocitySource};
use crate::data::channels::ix;
use crate::data::csvlog::Log;

/// Errors tuning the estimator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TuneError {
    /// The log lacks a channel.
    #[error("the log has no {0} channel")]
    Missing(&'static str),
    /// Too little data after the ramp.
    #[error("not enough data: only {0} samples after the ramp; need at least 200")]
    TooShort(usize),
    /// The stroke reverses too seldom for friction's shape to be seen.
    #[error(
        "not enough data: the velocity reverses {0} time(s) after the ramp (|v| beyond {REVERSAL_MPS} m/s either way); the friction's shape needs at least {MIN_REVERSALS} reversals (two wave periods)"
    )]
    TooFewReversals(usize),
}

/// Velocity either side of zero that counts as a reversal of the stroke, m/s (beyond the
/// LuGre Stribeck velocity and the MRU's noise).
pub const REVERSAL_MPS: f64 = 0.01;
/// Fewest reversals a tuning needs: the Coulomb level, the Stribeck peak and the presliding
/// slope each show at a reversal, in both directions.
pub const MIN_REVERSALS: usize = 4;

/// Reversals of `v` (sign changes between |v| > [`REVERSAL_MPS`]).
fn reversals(v: &[f64]) -> usize {
    let mut last = 0i8;
    let mut n = 0;
    for &x in v {
        let s = if x > REVERSAL_MPS {
            1
        } else if x < -REVERSAL_MPS {
            -1
        } else {
            0
        };
        if s != 0 {
            if last != 0 && s != last {
                n += 1;
            }
            last = s;
        }
    }
    n
}

/// Result of a tuning.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneResult {
    /// The tuned parameters.
    pub params: LugreParams,
    /// The constant c, N.
    pub offset_n: f64,
    /// RMS of WT002 − (c − F̂) with the starting parameters (c fitted), N.
    pub rms_start_n: f64,
    /// The same with the tuned parameters, N.
    pub rms_tuned_n: f64,
    /// Iterations taken.
    pub iterations: usize,
}

/// A tuning with what it was tuned on. Its text view is a comment line with the figures and
/// the `[controller.lugre]` block to paste into a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuned {
    /// The log tuned on (its file).
    pub log: String,
    /// The velocity source the estimator runs on.
    pub source: VelocitySource,
    /// The tuning.
    pub result: TuneResult,
}

impl std::fmt::Display for Tuned {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.result;
        let p = &r.params;
        writeln!(
            f,
            "# LuGre estimator tuned on {} ({} velocity): hookload − (c − F̂) RMS {:.1} N → {:.1} N, c = {:.0} N, {} iterations",
            self.log,
            self.source.as_str(),
            r.rms_start_n,
            r.rms_tuned_n,
            r.offset_n,
            r.iterations
        )?;
        writeln!(f, "[controller.lugre]")?;
        writeln!(f, "sigma0 = {:.4e}", p.sigma0)?;
        writeln!(f, "sigma1 = {:.4e}", p.sigma1)?;
        writeln!(f, "sigma2 = {:.1}", p.sigma2)?;
        writeln!(f, "fc = {:.1}", p.fc)?;
        writeln!(f, "fs = {:.1}", p.fs)?;
        writeln!(f, "vs = {}", p.vs)
    }
}

struct Data {
    dt: Vec<f64>,
    v: Vec<f64>,
    p2: Vec<f64>,
    hook: Vec<f64>,
    use_from: usize,
}

fn velocities(log: &Log, source: VelocitySource, vp: VelocityParams) -> Result<Data, TuneError> {
    let col = |c: usize, name: &'static str| log.col(c).ok_or(TuneError::Missing(name));
    let mru = col(ix::MRU_VEL, "mru_vel_mps")?;
    let stroke = col(ix::STROKE, "gt001_stroke_m")?;
    let hook = col(ix::HOOK, "wt002_hook_N")?;
    let p2 = col(ix::P_FLUID, "pt002_fluid_bar")?;
    let mut est = VelocityEstimator::new(source, vp);
    let mut d = Data {
        dt: Vec::new(),
        v: Vec::new(),
        p2: Vec::new(),
        hook: Vec::new(),
        use_from: 0,
    };
    for i in 0..log.len() {
        let dt = if i == 0 {
            0.015
        } else {
            (log.t[i] - log.t[i - 1]).max(1e-4)
        };
        d.dt.push(dt);
        d.v.push(est.update(stroke[i], mru[i], dt));
        d.p2.push(p2[i] * 1e5);
        d.hook.push(hook[i]);
    }
    Ok(d)
}

/// Number of tuned parameters.
const NP: usize = 5;

/// θ = [ln σ0, Fc, Fs − Fc, σ2, σ1] → parameters.
fn params_of(base: &LugreParams, th: &[f64; NP]) -> LugreParams {
    LugreParams {
        sigma0: th[0].exp(),
        fc: th[1].max(1.0),
        fs: th[1].max(1.0) + th[2].max(0.0),
        sigma2: th[3].max(0.0),
        sigma1: th[4].max(0.0),
        ..*base
    }
}

/// Residuals hook − (c − F̂) with the best c for these parameters; returns (residuals, c).
fn residuals(d: &Data, p: &LugreParams) -> (Vec<f64>, f64) {
    let mut est = LugreEstimator::new(*p);
    let mut f = Vec::with_capacity(d.v.len());
    for i in 0..d.v.len() {
        f.push(est.update(d.v[i], d.p2[i], d.dt[i]));
    }
    let n = (d.v.len() - d.use_from) as f64;
    let c = (d.use_from..d.v.len()).map(|i| d.hook[i] + f[i]).sum::<f64>() / n;
    ((d.use_from..d.v.len()).map(|i| d.hook[i] - (c - f[i])).collect(), c)
}

fn rms(r: &[f64]) -> f64 {
    (r.iter().map(|x| x * x).sum::<f64>() / r.len().max(1) as f64).sqrt()
}

/// Solves (A + λ·diag(A))·x = b by Gaussian elimination with partial pivoting.
#[allow(clippy::needless_range_loop)] // Gaussian elimination, written as the algebra
fn solve(a: &[[f64; NP]; NP], b: &[f64; NP], lam: f64) -> Option<[f64; NP]> {
    let mut m = [[0.0; NP + 1]; NP];
    for i in 0..NP {
        m[i][..NP].copy_from_slice(&a[i]);
        m[i][i] += lam * a[i][i].max(1e-12);
        m[i][NP] = b[i];
    }
    for c in 0..NP {
        let piv = (c..NP).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
        if m[piv][c].abs() < 1e-300 {
            return None;
        }
        m.swap(c, piv);
        for r in 0..NP {
            if r != c {
                let f = m[r][c] / m[c][c];
                for k in c..=NP {
                    m[r][k] -= f * m[c][k];
                }
            }
        }
    }
    let mut x = [0.0; NP];
    for i in 0..NP {
        x[i] = m[i][NP] / m[i][i];
    }
    Some(x)
}

/// Tunes the estimator on a passive log (see the module docs).
pub fn tune_estimator(
    log: &Log,
    source: VelocitySource,
    vp: VelocityParams,
    start: &LugreParams,
    ramp_s: f64,
) -> Result<TuneResult, TuneError> {
    let mut d = velocities(log, source, vp)?;
    d.use_from = log.t.iter().position(|&t| t >= ramp_s).unwrap_or(log.len());
    let n_used = log.len() - d.use_from;
    if n_used < 200 {
        return Err(TuneError::TooShort(n_used));
    }
    let rev = reversals(&d.v[d.use_from..]);
    if rev < MIN_REVERSALS {
        return Err(TuneError::TooFewReversals(rev));
    }
    let mut th = [
        start.sigma0.ln(),
        start.fc,
        (start.fs - start.fc).max(0.0),
        start.sigma2,
        start.sigma1,
    ];
    let (r0, _) = residuals(&d, &params_of(start, &th));
    let rms_start = rms(&r0);
    let mut r = r0;
    let mut cost = r.iter().map(|x| x * x).sum::<f64>();
    let mut lam = 1e-2;
    let steps = [0.02, 2.0, 2.0, 20.0, 50.0];
    let mut iterations = 0;
    for _ in 0..60 {
        iterations += 1;
        // Forward-difference Jacobian of the residuals.
        let mut jac: Vec<[f64; NP]> = vec![[0.0; NP]; r.len()];
        for k in 0..NP {
            let mut t2 = th;
            t2[k] += steps[k];
            let (rk, _) = residuals(&d, &params_of(start, &t2));
            for i in 0..r.len() {
                jac[i][k] = (rk[i] - r[i]) / steps[k];
            }
        }
        let mut a = [[0.0; NP]; NP];
        let mut g = [0.0; NP];
        for (row, &ri) in jac.iter().zip(&r) {
            for i in 0..NP {
                g[i] -= row[i] * ri;
                for j in 0..NP {
                    a[i][j] += row[i] * row[j];
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let Some(dx) = solve(&a, &g, lam) else { break };
            let mut t2 = th;
            for k in 0..NP {
                t2[k] += dx[k];
            }
            t2[0] = t2[0].clamp(1e3f64.ln(), 1e8f64.ln());
            t2[1] = t2[1].clamp(1.0, 3000.0);
            t2[2] = t2[2].clamp(0.0, 3000.0);
            t2[3] = t2[3].clamp(0.0, 2e4);
            t2[4] = t2[4].clamp(0.0, 1e5);
            let (r2, _) = residuals(&d, &params_of(start, &t2));
            let c2 = r2.iter().map(|x| x * x).sum::<f64>();
            if c2 < cost {
                let rel = (cost - c2) / cost;
                th = t2;
                r = r2;
                cost = c2;
                lam = (lam * 0.3).max(1e-9);
                improved = rel > 1e-7;
                break;
            }
            lam *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let params = params_of(start, &th);
    let (rf, c) = residuals(&d, &params);
    Ok(TuneResult {
        params,
        offset_n: c,
        rms_start_n: rms_start,
        rms_tuned_n: rms(&rf),
        iterations,
    })
}
