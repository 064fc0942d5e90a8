//! The statistics of a fit's end: standard errors from (JᵀJ)⁻¹·σ², inflated for the residuals'
//! autocorrelation, the correlation matrix, and the warnings for parameters the data cannot
//! identify (at a bound, relative standard error above 50 %, correlation above 0.95).

use super::coord::Coord;
use super::linalg::{invert_spd, normal_equations};
use super::objective::cost;
use super::{Estimate, FitResult};
use crate::sim::model::{Model, ParamRef};

#[allow(clippy::too_many_arguments)]
pub(super) fn finish(
    model: Model,
    params: &[ParamRef],
    coords: &[Coord],
    theta: &[f64],
    jac: &[Vec<f64>],
    r: &[f64],
    iterations: usize,
    mut warnings: Vec<String>,
) -> FitResult {
    let np = params.len();
    let nr = r.len();
    let mut std_err = vec![f64::NAN; np];
    let mut corr = vec![vec![f64::NAN; np]; np];
    if np > 0 && jac.len() == np && nr > np {
        let (jtj, _) = normal_equations(jac, r);
        if let Some(inv) = invert_spd(&jtj) {
            // σ² from the residuals, inflated by the autocorrelation time of the residuals.
            let sigma2 = 2.0 * cost(r) / (nr - np) as f64;
            let inflate = autocorrelation_inflation(r);
            for i in 0..np {
                let x = coords[i].to_x(theta[i]);
                std_err[i] = (inv[i][i] * sigma2 * inflate).sqrt() * coords[i].dx_dtheta(x);
                for j in 0..np {
                    corr[i][j] = inv[i][j] / (inv[i][i] * inv[j][j]).sqrt();
                }
            }
        } else {
            warnings.push("JᵀJ is singular: some parameters do not affect the outputs at all".into());
        }
    }
    let mut estimates = Vec::new();
    for i in 0..np {
        let Some(s) = model.param_info(params[i]) else { continue };
        let value = model.get(params[i]).unwrap_or(f64::NAN);
        let tol = 1e-6
            * if (s.max - s.min).is_finite() {
                s.max - s.min
            } else {
                100.0 * s.typical
            };
        let at_bound = (value - s.min).abs() < tol || (s.max - value).abs() < tol;
        let name = s.name.clone();
        if at_bound {
            warnings.push(format!(
                "{name} = {value:e} is at a bound of [{:e}, {:e}]",
                s.min, s.max
            ));
        }
        if std_err[i].is_finite() && value != 0.0 && std_err[i] > 0.5 * value.abs() {
            warnings.push(format!(
                "{name} is poorly identified: standard error {:.2e} vs value {value:.3e}",
                std_err[i]
            ));
        }
        estimates.push(Estimate {
            name,
            value,
            std_err: std_err[i],
            unit: s.unit.clone(),
            at_bound,
        });
    }
    for i in 0..np {
        for j in i + 1..np {
            if corr[i][j].abs() > 0.95 {
                warnings.push(format!(
                    "{} and {} are {:.2} correlated: the data cannot tell them apart",
                    model.param_name(params[i]),
                    model.param_name(params[j]),
                    corr[i][j]
                ));
            }
        }
    }
    FitResult {
        model,
        estimates,
        correlation: corr,
        train_cost: cost(r) / nr.max(1) as f64,
        iterations,
        warnings,
    }
}

/// N / N_eff for autocorrelated residuals: 1 + 2·Σρ_k summed while ρ_k > 0.05 (up to lag 200).
fn autocorrelation_inflation(r: &[f64]) -> f64 {
    let n = r.len();
    if n < 10 {
        return 1.0;
    }
    let mean = r.iter().sum::<f64>() / n as f64;
    let var = r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    if var <= 0.0 {
        return 1.0;
    }
    let mut s = 0.0;
    for k in 1..200.min(n / 2) {
        let rho = (0..n - k).map(|i| (r[i] - mean) * (r[i + k] - mean)).sum::<f64>() / (n as f64 * var);
        if rho < 0.05 {
            break;
        }
        s += rho;
    }
    1.0 + 2.0 * s
}
