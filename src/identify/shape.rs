//! The shape of a learned missing term: the function a table term holds, over the range the
//! logs cover, with its uncertainty band, the regions the logs never visited marked as such
//! (not extrapolated), and what it does in words.
//!
//! - **Points.** Each axis is sampled at [`POINTS_1D`] (one axis) or [`POINTS_2D`] (per axis of
//!   two) evenly spaced points over the table's grid; the value at a point is the table's
//!   interpolation there (`sim::effects::table`), so it is Σ w_k c_k, linear in the values.
//! - **Band.** One standard error, √(wᵀ C w), with C the values' covariance from the fit (the
//!   penalised Gauss–Newton covariance, `learned`): what the logs pin down, wide where few
//!   samples fall.
//! - **Visited.** A point is visited when at least [`MIN_VISITS`] samples of the logs (and
//!   [`MIN_SHARE`] of them) fall in its cell (half-way to its neighbours); elsewhere value and
//!   band are not given (JSON `null`): the fit has no data there, only the roughness penalty.
//! - **Words.** Read off the visited points: for a function of the stroke rate, its level and
//!   slope on extension and on retraction; along the stroke, a periodic component (the best of
//!   a grid of wavelengths, when it carries most of the variation) or where it is largest; for
//!   a sensor, where over its range it reads high or low. Sizes are rounded to two figures.

use crate::sim::effects::custom::{CustomEffect, CustomKind, var};
use serde::Serialize;
use std::fmt::Write as _;

/// Points of a one-axis shape.
pub const POINTS_1D: usize = 41;
/// Points per axis of a two-axis shape.
pub const POINTS_2D: usize = 21;
/// Samples a point's cell needs to count as visited.
pub const MIN_VISITS: usize = 20;
/// Share of the samples a point's cell needs to count as visited.
pub const MIN_SHARE: f64 = 0.002;

/// One axis of a shape.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ShapeAxis {
    /// The state (`v`, `s`, `p2`, `hook`, `t`, `x`, …).
    pub state: String,
    /// What it is, in words ("stroke rate").
    pub label: String,
    /// The unit of `points`.
    pub unit: String,
    /// Where the function is given, in `unit`.
    pub points: Vec<f64>,
}

/// A learned function, for plots and the verdict.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Shape {
    /// The term's name (as in the verdict's `model_toml`).
    pub term: String,
    /// force | flow | sensor.
    pub kind: String,
    /// For a sensor term, its channel.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// What the value is ("force on the crown block, up +"; "reading − truth").
    pub quantity: String,
    /// Unit of `value` and `band`.
    pub unit: String,
    /// One or two axes.
    pub axes: Vec<ShapeAxis>,
    /// Value at every point, row-major (the first axis slowest); None where not visited.
    pub value: Vec<Option<f64>>,
    /// One standard error at every point; None where not visited.
    pub band: Vec<Option<f64>>,
    /// Whether the logs visited the point.
    pub visited: Vec<bool>,
    /// What the function does, in words.
    pub words: String,
    /// Held-out gain of the model with the term (fraction of the cost).
    pub gain: f64,
    /// Block t-statistic of that gain.
    pub t_stat: f64,
    /// Whether the term passed the held-out test.
    pub significant: bool,
}

/// The samples a shape is drawn over: per log sample, the state values (custom::var order;
/// `x` the channel's truth as measured, SI).
pub struct Visits<'a> {
    /// Per sample, the state.
    pub states: &'a [[f64; var::N]],
}

fn label(state: &str) -> &'static str {
    match state {
        "v" => "stroke rate (extending +)",
        "s" => "stroke",
        "p2" => "cylinder pressure PT002",
        "hook" => "hook load",
        "t" => "time in the run",
        "x" => "the channel's true value",
        "dp" => "p2 − p1",
        _ => "state",
    }
}

/// Display unit and factor (display = SI / factor) of a state.
fn state_unit(state: &str, channel: Option<&str>) -> (&'static str, f64) {
    match state {
        "v" => ("m/s", 1.0),
        "s" => ("m", 1.0),
        "p2" | "p1" | "pt001" | "pt002" | "dp" => ("bar", 1e5),
        "hook" | "rack" => ("N", 1.0),
        "t" => ("s", 1.0),
        "x" => channel_unit(channel.unwrap_or("")),
        _ => ("SI", 1.0),
    }
}

fn channel_unit(channel: &str) -> (&'static str, f64) {
    if channel.ends_with("_bar") {
        ("bar", 1e5)
    } else if channel.ends_with("_m") {
        ("m", 1.0)
    } else {
        ("N", 1.0)
    }
}

/// Value unit and factor of a term's kind.
fn value_unit(kind: &CustomKind) -> (&'static str, f64, &'static str) {
    match kind {
        CustomKind::Force => ("N", 1.0, "force on the crown block, up +"),
        CustomKind::Flow => ("L/min", 1e-3 / 60.0, "flow into the cylinders, in +"),
        CustomKind::Sensor { channel, .. } => {
            let (u, f) = channel_unit(channel);
            (u, f, "reading − truth")
        }
    }
}

/// The shape of a table term `e`, its values' covariance `cov` (SI², in the order of
/// `e.params`; None: no band), over the samples `visits`.
pub fn of_table(e: &CustomEffect, cov: Option<&[Vec<f64>]>, visits: &Visits<'_>) -> Option<Shape> {
    let t = e.table()?;
    let channel = match &e.kind {
        CustomKind::Sensor { channel, .. } => Some(channel.clone()),
        _ => None,
    };
    let (vunit, vfac, quantity) = value_unit(&e.kind);
    let n = if t.axes.len() == 1 { POINTS_1D } else { POINTS_2D };
    let pts: Vec<Vec<f64>> = t
        .axes
        .iter()
        .map(|a| {
            let (lo, hi) = (a.grid[0], a.grid[a.grid.len() - 1]);
            (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
        })
        .collect();
    let axes: Vec<ShapeAxis> = t
        .axes
        .iter()
        .zip(&pts)
        .map(|(a, p)| {
            let (u, f) = state_unit(&a.state, channel.as_deref());
            ShapeAxis {
                state: a.state.clone(),
                label: label(&a.state).to_string(),
                unit: u.to_string(),
                points: p.iter().map(|x| x / f).collect(),
            }
        })
        .collect();
    // Visits per cell (each point's cell reaches half-way to its neighbours).
    let cell = |a: usize, x: f64| -> Option<usize> {
        let p = &pts[a];
        let h = (p[n - 1] - p[0]) / (n - 1) as f64;
        let i = ((x - p[0]) / h + 0.5).floor();
        (i >= 0.0 && (i as usize) < n && h > 0.0).then_some(i as usize)
    };
    let read = |s: &[f64; var::N], a: usize| -> f64 {
        let st = &t.axes[a].state;
        if st == "dp" {
            s[var::P2] - s[var::P1]
        } else {
            crate::sim::effects::custom::STATE_VARS
                .iter()
                .position(|v| v.name == st)
                .map_or(f64::NAN, |i| s[i])
        }
    };
    let total = pts.iter().map(|_| n).product::<usize>();
    let mut count = vec![0usize; total];
    for s in visits.states {
        let mut k = 0;
        let mut ok = true;
        for a in 0..t.axes.len() {
            match cell(a, read(s, a)) {
                Some(i) => k = k * n + i,
                None => ok = false,
            }
        }
        if ok {
            count[k] += 1;
        }
    }
    let need = MIN_VISITS.max((MIN_SHARE * visits.states.len() as f64) as usize);
    let values: Vec<f64> = e.params.iter().map(|p| p.value).collect();
    let mut value = Vec::with_capacity(total);
    let mut band = Vec::with_capacity(total);
    let mut visited = Vec::with_capacity(total);
    for k in 0..total {
        let point: Vec<f64> = if t.axes.len() == 1 {
            vec![pts[0][k]]
        } else {
            vec![pts[0][k / n], pts[1][k % n]]
        };
        let w = t.weights_at(&point);
        let v: f64 = w.iter().map(|&(g, wg)| wg * values[t.slots[g]]).sum();
        let sd = cov.map(|c| {
            let mut s = 0.0;
            for &(g, wg) in &w {
                for &(h, wh) in &w {
                    s += wg * wh * c[t.slots[g]][t.slots[h]];
                }
            }
            s.max(0.0).sqrt()
        });
        let seen = count[k] >= need;
        visited.push(seen);
        value.push(seen.then_some(v / vfac));
        band.push(if seen { sd.map(|x| x / vfac) } else { None });
    }
    let mut shape = Shape {
        term: e.name.clone(),
        kind: e.kind.as_str().to_string(),
        channel,
        quantity: quantity.to_string(),
        unit: vunit.to_string(),
        axes,
        value,
        band,
        visited,
        words: String::new(),
        gain: f64::NAN,
        t_stat: f64::NAN,
        significant: false,
    };
    shape.words = words(&shape);
    Some(shape)
}

/// Two significant figures.
fn fig(x: f64) -> String {
    if !x.is_finite() || x == 0.0 {
        return "0".into();
    }
    let d = x.abs().log10().floor() as i32;
    let q = 10f64.powi(d - 1);
    let r = (x / q).round() * q;
    if d >= 1 {
        let s = format!("{r:.0}");
        if r.abs() >= 1000.0 {
            // Thin-space thousands as the rest of the reports write them.
            let neg = r < 0.0;
            let digits: String = s.trim_start_matches('-').to_string();
            let mut out = String::new();
            for (i, c) in digits.chars().enumerate() {
                if i > 0 && (digits.len() - i) % 3 == 0 {
                    out.push(' ');
                }
                out.push(c);
            }
            return if neg { format!("-{out}") } else { out };
        }
        s
    } else {
        format!("{r:.*}", (1 - d) as usize)
    }
}

/// A least-squares line y ≈ a + b·x.
fn line(xy: &[(f64, f64)]) -> (f64, f64) {
    let n = xy.len() as f64;
    if n < 2.0 {
        return (xy.first().map_or(0.0, |p| p.1), 0.0);
    }
    let mx = xy.iter().map(|p| p.0).sum::<f64>() / n;
    let my = xy.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - b * mx, b)
}

/// Share of the variation of a profile a sinusoid of the best wavelength carries, and that
/// wavelength and amplitude: (share, wavelength, amplitude). Wavelengths from three grid
/// spacings to the profile's span, 40 steps; the fit includes a mean and a slope.
fn periodic(xy: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if xy.len() < 8 {
        return None;
    }
    let x0 = xy[0].0;
    let span = xy[xy.len() - 1].0 - x0;
    let h = span / (xy.len() - 1) as f64;
    let (a0, b0) = line(xy);
    let rest: Vec<(f64, f64)> = xy.iter().map(|p| (p.0, p.1 - a0 - b0 * p.0)).collect();
    let total: f64 = rest.iter().map(|p| p.1 * p.1).sum();
    if total <= 0.0 {
        return None;
    }
    let mut best: Option<(f64, f64, f64)> = None;
    for k in 0..40 {
        let lam = 3.0 * h * (span / (3.0 * h)).powf(k as f64 / 39.0);
        let w = 2.0 * std::f64::consts::PI / lam;
        let (mut ss, mut cc, mut sc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, y) in &rest {
            let (s, c) = (w * (x - x0)).sin_cos();
            ss += s * s;
            cc += c * c;
            sc += s * c;
            ys += y * s;
            yc += y * c;
        }
        let det = ss * cc - sc * sc;
        if det.abs() < 1e-12 {
            continue;
        }
        let a = (ys * cc - yc * sc) / det;
        let b = (yc * ss - ys * sc) / det;
        let explained = a * ys + b * yc;
        let share = explained / total;
        if best.is_none_or(|q| share > q.0) {
            best = Some((share, lam, (a * a + b * b).sqrt()));
        }
    }
    best
}

/// The shape in words (see the module doc).
pub fn words(sh: &Shape) -> String {
    let u = &sh.unit;
    let seen = |k: usize| sh.value[k];
    let ax0 = &sh.axes[0];
    let mut w = String::new();
    if sh.axes.len() == 1 {
        let xy: Vec<(f64, f64)> = (0..ax0.points.len())
            .filter_map(|k| seen(k).map(|v| (ax0.points[k], v)))
            .collect();
        if xy.is_empty() {
            return "the logs visit too little of its range to say".into();
        }
        let peak = xy
            .iter()
            .fold((0.0, 0.0), |a, p| if p.1.abs() > f64::abs(a.1) { *p } else { a });
        match ax0.state.as_str() {
            "v" => {
                let ext: Vec<(f64, f64)> = xy.iter().copied().filter(|p| p.0 > 0.0).collect();
                let ret: Vec<(f64, f64)> = xy.iter().copied().filter(|p| p.0 < 0.0).collect();
                let side = |pts: &[(f64, f64)], name: &str, sign: f64| -> String {
                    if pts.is_empty() {
                        return format!("{name}: not visited");
                    }
                    let (a, b) = line(pts);
                    let top = pts.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
                    let tiny = 0.15 * peak.1.abs();
                    if top < tiny {
                        return format!("{name} ≈ 0");
                    }
                    // Opposing the motion: the force's sign against the rate's.
                    let mean = pts.iter().map(|p| p.1).sum::<f64>() / pts.len() as f64;
                    let verb = if mean * sign < 0.0 { "opposes" } else { "aids" };
                    if a.abs() > 0.5 * top {
                        format!("{verb} {name} with ≈ {} {u} at any speed", fig(mean.abs()))
                    } else {
                        format!("{verb} {name}, ≈ {} {u} per m/s", fig(b.abs()))
                    }
                };
                if sh.kind == "force" {
                    let _ = write!(
                        w,
                        "{}; {}",
                        side(&ext, "extension", 1.0),
                        side(&ret, "retraction", -1.0)
                    );
                } else {
                    let (_, b) = line(&xy);
                    let _ = write!(
                        w,
                        "≈ {} {u} per m/s of stroke rate, largest {} {u} at {} m/s",
                        fig(b),
                        fig(peak.1),
                        fig(peak.0)
                    );
                }
            }
            "x" => {
                let n = xy.len();
                let third = (n / 3).max(1);
                let mean = |p: &[(f64, f64)]| p.iter().map(|q| q.1).sum::<f64>() / p.len().max(1) as f64;
                let (lo, mid, hi) = (mean(&xy[..third]), mean(&xy[third..n - third]), mean(&xy[n - third..]));
                let ch = sh.channel.as_deref().unwrap_or("the channel");
                let word = |d: f64| if d > 0.0 { "high" } else { "low" };
                let scale = peak.1.abs();
                let big = |d: f64| d.abs() > 0.4 * scale;
                let (dl, dh) = (lo - mid, hi - mid);
                let _ = if big(dl) && big(dh) && dl.signum() == dh.signum() {
                    write!(
                        w,
                        "{ch} reads {} at both ends of its range (≈ {} {u} against its middle)",
                        word(dl),
                        fig((dl + dh) / 2.0)
                    )
                } else {
                    let (a, b) = line(&xy);
                    let span = xy[n - 1].0 - xy[0].0;
                    if (b * span).abs() > 0.5 * (hi - lo).abs().max(1e-300) && (b * span).abs() > scale {
                        write!(
                            w,
                            "{ch} reads {} by ≈ {} % of the reading (offset ≈ {} {u})",
                            word(b),
                            fig(100.0 * b.abs()),
                            fig(a)
                        )
                    } else if big(dh) {
                        write!(w, "{ch} reads {} at the top of its range (≈ {} {u})", word(dh), fig(dh))
                    } else if big(dl) {
                        write!(
                            w,
                            "{ch} reads {} at the bottom of its range (≈ {} {u})",
                            word(dl),
                            fig(dl)
                        )
                    } else {
                        write!(
                            w,
                            "{ch} reads {} by ≈ {} {u}, largest at {} {}",
                            word(mid),
                            fig(peak.1.abs()),
                            fig(peak.0),
                            ax0.unit
                        )
                    }
                };
            }
            _ => {
                let (_, b) = line(&xy);
                let span = xy[xy.len() - 1].0 - xy[0].0;
                if let Some((share, lam, amp)) = periodic(&xy).filter(|p| p.0 > 0.6) {
                    let _ = write!(
                        w,
                        "periodic along {} with ≈ {} {} period, amplitude ≈ {} {u} ({:.0} % of its variation)",
                        label(&ax0.state),
                        fig(lam),
                        ax0.unit,
                        fig(amp),
                        100.0 * share
                    );
                } else if (b * span).abs() > peak.1.abs() {
                    let _ = write!(
                        w,
                        "grows with {} at ≈ {} {u} per {}",
                        label(&ax0.state),
                        fig(b),
                        ax0.unit
                    );
                } else {
                    let _ = write!(
                        w,
                        "largest, ≈ {} {u}, at {} = {} {}",
                        fig(peak.1),
                        ax0.state,
                        fig(peak.0),
                        ax0.unit
                    );
                }
            }
        }
        return w;
    }
    // Two axes: along the first, per sign of the second when the second is the stroke rate.
    let ax1 = &sh.axes[1];
    let m = ax1.points.len();
    let profile = |pick: &dyn Fn(f64) -> bool| -> Vec<(f64, f64)> {
        (0..ax0.points.len())
            .filter_map(|i| {
                let vals: Vec<f64> = (0..m)
                    .filter(|&j| pick(ax1.points[j]))
                    .filter_map(|j| seen(i * m + j))
                    .collect();
                (!vals.is_empty()).then(|| (ax0.points[i], vals.iter().sum::<f64>() / vals.len() as f64))
            })
            .collect()
    };
    let dirs: Vec<(&str, Vec<(f64, f64)>, f64)> = if ax1.state == "v" {
        vec![
            ("extending", profile(&|v| v > 0.0), 1.0),
            ("retracting", profile(&|v| v < 0.0), -1.0),
        ]
    } else {
        vec![("", profile(&|_| true), 0.0)]
    };
    let top = dirs
        .iter()
        .flat_map(|d| d.1.iter().map(|p| p.1.abs()))
        .fold(0.0, f64::max);
    let mut parts = Vec::new();
    for (name, xy, sign) in &dirs {
        if xy.is_empty() {
            parts.push(format!("{name}: not visited"));
            continue;
        }
        let mean = xy.iter().map(|p| p.1).sum::<f64>() / xy.len() as f64;
        let amp = xy.iter().map(|p| (p.1 - mean).abs()).fold(0.0, f64::max);
        let size = xy.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        let mut s = String::new();
        if !name.is_empty() {
            s.push_str(name);
            s.push_str(": ");
        }
        if size < 0.15 * top {
            s.push_str("≈ 0");
        } else {
            if *sign != 0.0 && sh.kind == "force" && mean.abs() > 0.3 * size {
                let verb = if mean * sign < 0.0 {
                    "opposes the motion"
                } else {
                    "aids the motion"
                };
                let _ = write!(s, "{verb} with ≈ {} {u} on average", fig(mean.abs()));
            } else {
                let _ = write!(s, "≈ {} {u} on average", fig(mean));
            }
            if let Some((share, lam, a)) = periodic(xy).filter(|p| p.0 > 0.6 && amp > 0.3 * size) {
                let _ = write!(
                    s,
                    ", periodic along {} with ≈ {} {} period and ≈ {} {u} amplitude ({:.0} % of its variation)",
                    label(&ax0.state),
                    fig(lam),
                    ax0.unit,
                    fig(a),
                    100.0 * share
                );
            } else if amp > 0.3 * size {
                let peak = xy.iter().fold((0.0, 0.0), |a, p| {
                    if (p.1 - mean).abs() > f64::abs(a.1 - mean) {
                        *p
                    } else {
                        a
                    }
                });
                let _ = write!(
                    s,
                    ", most ({} {u}) at {} = {} {}",
                    fig(peak.1),
                    ax0.state,
                    fig(peak.0),
                    ax0.unit
                );
            }
        }
        parts.push(s);
    }
    parts.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape_1d(state: &str, kind: &str, xs: &[f64], f: impl Fn(f64) -> f64) -> Shape {
        Shape {
            term: "t".into(),
            kind: kind.into(),
            channel: (kind == "sensor").then(|| "wt002_hook_N".to_string()),
            quantity: String::new(),
            unit: "N".into(),
            axes: vec![ShapeAxis {
                state: state.into(),
                label: String::new(),
                unit: "m/s".into(),
                points: xs.to_vec(),
            }],
            value: xs.iter().map(|&x| Some(f(x))).collect(),
            band: vec![None; xs.len()],
            visited: vec![true; xs.len()],
            words: String::new(),
            gain: 0.0,
            t_stat: 0.0,
            significant: true,
        }
    }

    #[test]
    fn words_of_a_damping_on_extension_only() {
        let xs: Vec<f64> = (0..41).map(|i| -0.4 + 0.02 * i as f64).collect();
        let w = words(&shape_1d("v", "force", &xs, |v| -1000.0 * v.max(0.0)));
        assert!(w.contains("opposes extension, ≈ 1 000 N per m/s"), "{w}");
        assert!(w.contains("retraction ≈ 0"), "{w}");
    }

    #[test]
    fn words_of_a_periodic_friction_and_a_sensor() {
        let xs: Vec<f64> = (0..41).map(|i| 0.25 + 0.0125 * i as f64).collect();
        let w = words(&shape_1d("s", "force", &xs, |s| {
            30.0 * (2.0 * std::f64::consts::PI * s / 0.12).sin()
        }));
        assert!(
            w.contains("periodic") && (w.contains("0.12") || w.contains("0.13") || w.contains("0.11")),
            "{w}"
        );
        let xs: Vec<f64> = (0..41).map(|i| 1000.0 + 50.0 * i as f64).collect();
        let w = words(&shape_1d("x", "sensor", &xs, |x| 1e-5 * (x - 2000.0).powi(2)));
        assert!(w.contains("reads high at both ends"), "{w}");
    }
}
