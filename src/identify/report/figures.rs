//! The report's figures, per log: overlays of measured and model outputs, residuals against
//! time, stroke rate and pressure, spectra, whiteness and cross-correlations, as series and
//! panels for `plots::stacked`.

use super::html::short;
use super::{BLACK, GREY, Variant, WINDOW_S};
use crate::identify::fit::{FitOptions, split_of};
use crate::identify::init::stroke_rate;
use crate::identify::metrics;
use crate::identify::replay::{Experiment, OUT_CHANNELS, out_name};
use plotters::style::RGBColor;

/// A series owning its data.
pub(super) struct Line {
    pub(super) name: String,
    pub(super) x: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) color: RGBColor,
    pub(super) points: bool,
}

/// A panel owning its series.
pub(super) struct OwnedPanel {
    pub(super) ylabel: String,
    pub(super) series: Vec<Line>,
}

/// A figure to render.
pub(super) struct Job {
    pub(super) log: usize,
    pub(super) file: String,
    pub(super) title: String,
    pub(super) caption: String,
    pub(super) xlabel: String,
    pub(super) panels: Vec<OwnedPanel>,
    pub(super) panel_h: u32,
}

fn line(name: &str, x: Vec<f64>, y: Vec<f64>, color: RGBColor, points: bool) -> Line {
    Line {
        name: name.to_string(),
        x,
        y,
        color,
        points,
    }
}

/// A vertical marker from the panel's lowest to its highest value at x.
fn marker(name: &str, x: f64, series: &[Line]) -> Line {
    let ys = series.iter().flat_map(|s| s.y.iter()).filter(|v| v.is_finite());
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |a, &v| (a.0.min(v), a.1.max(v)));
    line(name, vec![x, x], vec![lo, hi], GREY, false)
}

pub(super) fn figure_jobs(variants: &[Variant], exps: &[Experiment]) -> Vec<Job> {
    let mut jobs = Vec::new();
    for (li, exp) in exps.iter().enumerate() {
        let tag = format!("log{}", li + 1);
        let nm = short(&exp.name);
        let opts = FitOptions::for_model(variants[0].model);
        let sp = split_of(exp, &opts);
        let usable = |v: &Variant| v.preds.get(li).map_or(0, |p| p.len.min(exp.t.len()));
        let ks: Vec<usize> = (0..OUT_CHANNELS.len()).filter(|&k| exp.measured[k].is_some()).collect();
        let t_split = exp.t.get(sp.split).copied().unwrap_or(f64::NAN);
        let v_rate = stroke_rate(exp);
        let ylabel = |k: usize| format!("{} [{}]", out_name(k), metrics::out_unit(k));
        let rlabel = |k: usize| format!("residual {} [{}]", out_name(k), metrics::out_unit(k));

        // Overlays.
        let overlay = |a: usize, b: usize, file: &str, what: &str| -> Job {
            let panels = ks
                .iter()
                .map(|&k| {
                    let meas = exp.measured[k].as_deref().unwrap_or(&[]);
                    let mut series = vec![line(
                        "measured",
                        exp.t[a..b].to_vec(),
                        meas[a..b].to_vec(),
                        BLACK,
                        false,
                    )];
                    for v in variants {
                        let u = usable(v).min(b);
                        if let Some(p) = v.preds.get(li) {
                            let lo = a.min(u);
                            series.push(line(
                                &v.label,
                                exp.t[lo..u].to_vec(),
                                p.out[k][lo..u].to_vec(),
                                v.color,
                                false,
                            ));
                        }
                    }
                    OwnedPanel {
                        ylabel: ylabel(k),
                        series,
                    }
                })
                .collect();
            Job {
                log: li,
                file: format!("{tag}_{file}.png"),
                title: format!("{nm}: measured vs model, {what}"),
                caption: format!("Measured (black) and model outputs, {what}."),
                xlabel: "time [s]".into(),
                panels,
                panel_h: 200,
            }
        };
        let w_end = exp.index_at(t_split + WINDOW_S).min(sp.end);
        jobs.push(overlay(
            sp.split,
            w_end,
            "overlay_heldout",
            &format!("first {WINDOW_S:.0} s of the held-out part"),
        ));
        jobs.push(overlay(0, exp.t.len(), "overlay_whole", "whole log"));

        // Residual against time, the whole log, split marked.
        let residual = |v: &Variant, k: usize, a: usize, b: usize| -> Vec<f64> {
            let meas = exp.measured[k].as_deref().unwrap_or(&[]);
            let u = usable(v).min(b);
            match v.preds.get(li) {
                Some(p) => (a..b)
                    .map(|i| if i < u { meas[i] - p.out[k][i] } else { f64::NAN })
                    .collect(),
                None => vec![f64::NAN; b.saturating_sub(a)],
            }
        };
        let panels = ks
            .iter()
            .map(|&k| {
                let mut series: Vec<Line> = variants
                    .iter()
                    .map(|v| line(&v.label, exp.t.clone(), residual(v, k, 0, exp.t.len()), v.color, false))
                    .collect();
                series.push(marker("training | held-out", t_split, &series));
                OwnedPanel {
                    ylabel: rlabel(k),
                    series,
                }
            })
            .collect();
        jobs.push(Job {
            log: li,
            file: format!("{tag}_residual_time.png"),
            title: format!("{nm}: residual (measured − model) against time"),
            caption: "Residual against time over the whole log; the grey line marks the start of the held-out part. \
                      A residual that grows or shrinks through the run points at friction drift."
                .into(),
            xlabel: "time [s]".into(),
            panels,
            panel_h: 180,
        });

        // Residual against stroke rate, stroke and pressure (held-out points + binned means).
        let against = |x: &[f64], bin: usize, file: &str, xlabel: &str, caption: &str| -> Job {
            let panels = ks
                .iter()
                .map(|&k| {
                    let mut series = Vec::new();
                    for v in variants {
                        let e = residual(v, k, sp.split, sp.end);
                        series.push(line(&v.label, x[sp.split..sp.end].to_vec(), e, v.color, true));
                    }
                    for (vi, v) in variants.iter().enumerate() {
                        let ca = v
                            .metrics
                            .experiments
                            .get(li)
                            .and_then(|e| e.residuals.as_ref())
                            .and_then(|r| r.channels.iter().find(|c| c.channel == out_name(k)));
                        if let Some(b) = ca.and_then(|c| c.binned.get(bin)) {
                            let dark = RGBColor(v.color.0 / 2, v.color.1 / 2, v.color.2 / 2);
                            let name = format!("binned mean, {}", v.label);
                            series.push(line(&name, b.centers.clone(), b.mean.clone(), dark, false));
                            // ± one standard deviation for the last model (the final one).
                            if vi + 1 == variants.len() {
                                for sign in [-1.0, 1.0] {
                                    let y = b.mean.iter().zip(&b.std).map(|(m, s)| m + sign * s).collect();
                                    let name = if sign > 0.0 { "± std" } else { "" };
                                    series.push(line(name, b.centers.clone(), y, GREY, false));
                                }
                            }
                        }
                    }
                    OwnedPanel {
                        ylabel: rlabel(k),
                        series,
                    }
                })
                .collect();
            Job {
                log: li,
                file: format!("{tag}_{file}.png"),
                title: format!("{nm}: held-out residual against {xlabel}"),
                caption: caption.to_string(),
                xlabel: xlabel.to_string(),
                panels,
                panel_h: 180,
            }
        };
        jobs.push(against(
            &v_rate,
            0,
            "residual_velocity",
            "stroke rate [m/s]",
            "Held-out residual against stroke rate (from the heave command), with binned means (dark lines) ± one standard deviation (grey, final model). A jump at v = 0 \
             is missing Coulomb friction; a loop near v = 0 is presliding hysteresis (LuGre); a straight slope is viscous \
             friction; a parabola-like v·|v| shape is the orifice.",
        ));
        if let Some(s) = &exp.measured[3] {
            jobs.push(against(
                s,
                1,
                "residual_stroke",
                "stroke [m]",
                "Held-out residual against the measured stroke: a smooth function of stroke is the equalizer; a loop is gas \
                 heat transfer.",
            ));
        }
        if let Some(p) = &exp.measured[2] {
            jobs.push(against(
                p,
                2,
                "residual_pressure",
                "fluid pressure PT002 [bar]",
                "Held-out residual against the measured fluid pressure: a slope is pressure-dependent friction.",
            ));
        }

        // Spectra, whiteness, cross-correlations from the metrics.
        let analysis = |v: &Variant, k: usize| {
            v.metrics
                .experiments
                .get(li)
                .and_then(|e| e.residuals.as_ref())
                .and_then(|r| r.channels.iter().find(|c| c.channel == out_name(k)))
                .cloned()
        };
        let panels = ks
            .iter()
            .map(|&k| {
                let series = variants
                    .iter()
                    .filter_map(|v| {
                        let c = analysis(v, k)?;
                        let keep: Vec<usize> = (0..c.spectrum.freqs_hz.len())
                            .filter(|&i| c.spectrum.freqs_hz[i] > 0.0)
                            .collect();
                        let f = keep.iter().map(|&i| c.spectrum.freqs_hz[i]).collect();
                        let db = keep
                            .iter()
                            .map(|&i| 20.0 * c.spectrum.amps[i].max(1e-12).log10())
                            .collect();
                        Some(line(&v.label, f, db, v.color, false))
                    })
                    .collect();
                OwnedPanel {
                    ylabel: format!("{} [dB {}]", out_name(k), metrics::out_unit(k)),
                    series,
                }
            })
            .collect();
        jobs.push(Job {
            log: li,
            file: format!("{tag}_spectrum.png"),
            title: format!("{nm}: held-out residual amplitude spectrum, Hann window (Fig. 7.6)"),
            caption: "Residual spectra: wave harmonics below 1 Hz; a peak near 9 Hz (steel) or 3 Hz (rubber) is the string's \
                      ringing the model lacks."
                .into(),
            xlabel: "frequency [Hz]".into(),
            panels,
            panel_h: 170,
        });
        let corr_panels =
            |pick: &dyn Fn(&metrics::ChannelAnalysis) -> Option<metrics::Correlation>| -> Vec<OwnedPanel> {
                ks.iter()
                    .map(|&k| {
                        let mut series = Vec::new();
                        let mut band = None;
                        for v in variants {
                            if let Some(c) = analysis(v, k).and_then(|a| pick(&a)) {
                                band = Some((
                                    c.band,
                                    c.lags_s.first().copied().unwrap_or(0.0),
                                    c.lags_s.last().copied().unwrap_or(1.0),
                                ));
                                series.push(line(&v.label, c.lags_s, c.r, v.color, false));
                            }
                        }
                        if let Some((b, l0, l1)) = band {
                            series.push(line("99 % band", vec![l0, l1], vec![b, b], GREY, false));
                            series.push(line("", vec![l0, l1], vec![-b, -b], GREY, false));
                        }
                        OwnedPanel {
                            ylabel: format!("r, {}", out_name(k)),
                            series,
                        }
                    })
                    .collect()
            };
        jobs.push(Job {
            log: li,
            file: format!("{tag}_whiteness.png"),
            title: format!("{nm}: residual autocorrelation (held-out) with the 99 % band"),
            caption:
                "Whiteness test as MATLAB resid: a white residual stays inside ±2.58/√N at about 99 % of the lags."
                    .into(),
            xlabel: "lag [s]".into(),
            panels: corr_panels(&|a| Some(a.autocorrelation.clone())),
            panel_h: 160,
        });
        let signals: Vec<String> = variants
            .iter()
            .find_map(|v| v.metrics.experiments.get(li).and_then(|e| e.residuals.as_ref()))
            .and_then(|r| r.channels.first())
            .map(|c| c.cross.iter().map(|x| x.with.clone()).collect())
            .unwrap_or_default();
        for sig in signals {
            let s2 = sig.clone();
            jobs.push(Job {
                log: li,
                file: format!("{tag}_cross_{sig}.png"),
                title: format!("{nm}: cross-correlation of the residual with {sig} (held-out)"),
                caption: format!(
                    "Cross-correlation of each residual at t + τ with {sig} at t, 99 % band. Correlation outside the band means \
                     the residual still depends on {sig}: the model misses how it responds to it."
                ),
                xlabel: "lag τ [s]".into(),
                panels: corr_panels(&move |a| a.cross.iter().find(|c| c.with == s2).cloned()),
                panel_h: 160,
            });
        }
    }
    jobs
}
