//! The report page's sections: the logs, the split, the error tables of every model shown, a
//! diagnosis's rounds, evidence, unexplained structure and learned shapes, the fit's and the
//! model's parameters.

use super::Variant;
use crate::identify::diagnose::{Candidate, Diagnosis};
use crate::identify::discover::Unexplained;
use crate::identify::fit::{FitOptions, FitResult};
use crate::identify::metrics::{Metrics, SegmentMetrics};
use crate::identify::replay::{Experiment, OUT_CHANNELS, out_name};
use crate::identify::structure::Map;
use crate::sim::model::Model;
use std::fmt::Write as _;
use std::path::Path;

pub(super) const CSS: &str = "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;margin-top:2em}h3{margin-top:1.5em}\
table{border-collapse:collapse;margin:0.6em 0;font-size:0.85em}th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}\
th{background:#f0f0f0}td.l,th.l{text-align:left}tr.added td{background:#e6f4ea;font-weight:bold}\
td.hi{background:#f8d0d0;font-weight:bold}td.ok{color:#176b2c}td.bad{color:#a11}\
.verdict{background:#eef4fb;border:1px solid #9bbbe0;padding:0.8em;margin:1em 0}\
figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}figcaption{font-size:0.85em;color:#555}\
.warn{color:#a11}footer{margin-top:3em;font-size:0.8em;color:#777}";

pub(super) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

pub(super) fn short(name: &str) -> String {
    Path::new(name)
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| name.to_string())
}

/// A number with about four significant digits; "–" when not finite.
fn num(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    let a = x.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-4..1e6).contains(&a) {
        return format!("{x:.3e}");
    }
    let digits = (3 - a.log10().floor() as i32).clamp(0, 7) as usize;
    format!("{x:.digits$}")
}

pub(super) fn logs_html(exps: &[Experiment]) -> String {
    let mut s = String::from("<p><b>Logs:</b></p><ul>");
    for (i, e) in exps.iter().enumerate() {
        let dur = e.t.last().copied().unwrap_or(0.0) - e.t.first().copied().unwrap_or(0.0);
        let _ = write!(
            s,
            "<li>{}: {} ({} samples, {:.1} s)</li>",
            i + 1,
            esc(&e.name),
            e.t.len(),
            dur
        );
    }
    s.push_str("</ul>");
    s
}

pub(super) fn split_html() -> String {
    let o = FitOptions::for_model(&Model::default());
    format!(
        "<p>Every figure is on the <b>held-out</b> part of each log (the last {:.0} % by time) unless it says \
         otherwise; training is the first {:.0} % after the first {:.0} s. Regimes use the stroke rate v from the heave \
         command; NRMSE fit % = 100·(1 − ‖y − ŷ‖/‖y − mean y‖) as MATLAB <code>compare</code>.</p>",
        100.0 * (1.0 - o.train_fraction),
        100.0 * o.train_fraction,
        o.skip_s
    )
}

/// The keys of a per-channel map in output-channel order (hookload first).
fn ordered<V>(m: &std::collections::BTreeMap<String, V>) -> Vec<String> {
    (0..OUT_CHANNELS.len())
        .map(out_name)
        .filter(|n| m.contains_key(*n))
        .map(String::from)
        .collect()
}

fn table(head: &[String], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table><tr>");
    for (i, h) in head.iter().enumerate() {
        let _ = write!(s, "<th{}>{}</th>", if i == 0 { " class=\"l\"" } else { "" }, h);
    }
    s.push_str("</tr>");
    for r in rows {
        s.push_str("<tr>");
        for (i, c) in r.iter().enumerate() {
            let _ = write!(s, "<td{}>{}</td>", if i == 0 { " class=\"l\"" } else { "" }, c);
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

fn seg_table(variants: &[Variant], seg: impl Fn(&Metrics) -> Option<&SegmentMetrics>) -> String {
    let Some(first) = seg(&variants[0].metrics) else {
        return String::new();
    };
    let cols = ["RMS", "fit %", "bias", "max |e|"];
    let mut s = format!(
        "<p>{} samples, {:.1} s.</p><table><tr><th class=\"l\" rowspan=\"2\">channel</th>",
        first.samples, first.duration_s
    );
    for v in variants {
        let _ = write!(s, "<th colspan=\"4\">{}</th>", esc(&v.label));
    }
    s.push_str("</tr><tr>");
    for _ in variants {
        for c in cols {
            let _ = write!(s, "<th>{c}</th>");
        }
    }
    s.push_str("</tr>");
    for ch in &ordered(&first.channels) {
        let _ = write!(s, "<tr><td class=\"l\">{}</td>", esc(ch));
        for v in variants {
            match seg(&v.metrics).and_then(|s| s.channels.get(ch)) {
                Some(e) => {
                    for x in [e.rms, e.fit_pct, e.bias, e.max_abs] {
                        let _ = write!(s, "<td>{}</td>", num(x));
                    }
                }
                None => s.push_str(&"<td>–</td>".repeat(4)),
            }
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

pub(super) fn errors_html(variants: &[Variant]) -> String {
    let mut s = String::from("<h2>Where the model fails</h2><h3>Held-out error per output channel (all logs)</h3>");
    s.push_str(&seg_table(variants, |m| m.pooled_segment("heldout")));
    s.push_str("<h3>Training part</h3>");
    s.push_str(&seg_table(variants, |m| m.pooled_segment("training")));
    // Regimes: RMS (fit %) per channel, before → after.
    s.push_str("<h3>Held-out error by regime: RMS (fit %)</h3>");
    if let Some(h0) = variants[0].metrics.pooled_segment("heldout") {
        let mut head = vec!["regime".to_string(), "samples".to_string()];
        let chans = ordered(&h0.channels);
        head.extend(chans.iter().map(|c| esc(c)));
        let mut rows = Vec::new();
        for (ri, reg) in h0.regimes.iter().enumerate() {
            let mut r = vec![esc(&reg.name), reg.samples.to_string()];
            for ch in &chans {
                let cells: Vec<String> = variants
                    .iter()
                    .map(|v| {
                        v.metrics
                            .pooled_segment("heldout")
                            .and_then(|h| h.regimes.get(ri))
                            .and_then(|g| g.channels.get(ch))
                            .map_or("–".into(), |e| format!("{} ({})", num(e.rms), num(e.fit_pct)))
                    })
                    .collect();
                r.push(cells.join(" → "));
            }
            rows.push(r);
        }
        s.push_str(&table(&head, &rows));
    }
    // Per log, when there are several.
    let n_logs = variants[0].metrics.experiments.len();
    if n_logs > 1 {
        for li in 0..n_logs {
            let _ = write!(
                s,
                "<h3>Held-out, log {}: {}</h3>",
                li + 1,
                esc(&short(&variants[0].metrics.experiments[li].name))
            );
            s.push_str(&seg_table(variants, |m| {
                m.experiments.get(li).and_then(|e| e.segment("heldout"))
            }));
        }
    }
    // Whiteness summary.
    s.push_str(
        "<h3>Whiteness and spectra (held-out)</h3><p>Share of autocorrelation lags outside the 99 % band (a white \
         residual has about 1 %), the largest cross-correlation with each input or state, and the largest residual \
         spectral peak.</p>",
    );
    let mut head = vec![
        "log / channel".to_string(),
        "model".to_string(),
        "ACF outside band".to_string(),
    ];
    let mut have_head = false;
    let mut rows = Vec::new();
    for (li, e0) in variants[0].metrics.experiments.iter().enumerate() {
        let Some(r0) = &e0.residuals else { continue };
        for (ci, ch) in r0.channels.iter().enumerate() {
            for v in variants {
                let Some(ca) = v
                    .metrics
                    .experiments
                    .get(li)
                    .and_then(|e| e.residuals.as_ref())
                    .and_then(|r| r.channels.get(ci))
                else {
                    continue;
                };
                if !have_head {
                    head.extend(ca.cross.iter().map(|c| format!("max |r| with {}", esc(&c.with))));
                    head.push("band".into());
                    head.push("top peak".into());
                    have_head = true;
                }
                let mut r = vec![
                    format!("{} {}", li + 1, esc(&ch.channel)),
                    esc(&v.label),
                    format!("{:.0} %", 100.0 * ca.autocorrelation.outside_fraction),
                ];
                r.extend(
                    ca.cross
                        .iter()
                        .map(|c| format!("{:.2} at {:.2} s", c.max_abs, c.lag_of_max_s)),
                );
                r.push(format!("±{:.3}", ca.autocorrelation.band));
                r.push(ca.spectrum.peaks.first().map_or("–".into(), |p| {
                    format!("{:.2} Hz, {} {}", p.freq_hz, num(p.amp), esc(&ca.unit))
                }));
                rows.push(r);
            }
        }
    }
    s.push_str(&table(&head, &rows));
    for v in variants {
        for e in &v.metrics.experiments {
            if e.diverged {
                let _ = write!(
                    s,
                    "<p class=\"warn\">{}: the simulation diverged on {} after {} of {} samples; the figures use the samples before.</p>",
                    esc(&v.label),
                    esc(&short(&e.name)),
                    e.predicted,
                    e.samples
                );
            }
        }
    }
    s
}

fn candidate_row(c: &Candidate, channels: &[String], added: bool) -> (Vec<String>, bool) {
    let mut r = vec![if c.replaces.is_empty() {
        esc(c.effect.as_str())
    } else {
        format!(
            "{} (replaces {})",
            esc(c.effect.as_str()),
            esc(&c.replaces.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", "))
        )
    }];
    r.extend(
        channels
            .iter()
            .map(|ch| c.heldout_rms.get(ch).map_or("–".into(), |v| num(*v))),
    );
    r.push(num(c.heldout_cost));
    r.push(format!("{:.1}", 100.0 * c.gain));
    r.push(format!("{:.1}", 100.0 * c.channel_gain));
    r.push(num(c.t_stat));
    r.push(if c.significant {
        "<span class=\"ok\">yes</span>".into()
    } else {
        "no".into()
    });
    r.push(esc(&c
        .params
        .iter()
        .map(|(k, v)| format!("{k} = {}", num(*v)))
        .collect::<Vec<_>>()
        .join(", ")));
    (r, added)
}

pub(super) fn rounds_html(d: &Diagnosis) -> String {
    let mut s = String::from(
        "<h2>Candidate ranking</h2><p>Each effect the model lacks, added and refitted, ranked by normalised held-out \
         cost (every output channel over its sensor scale). gain = share of the baseline's cost removed; per channel = \
         held-out MSE removed per channel relative to the baseline's, averaged; t = block t-statistic. Accepted \
         (green) when significant and best.</p>",
    );
    for (ri, round) in d.rounds.iter().enumerate() {
        let channels = ordered(&round.heldout_rms);
        let _ = write!(
            s,
            "<h3>Round {}: model [{}], held-out cost {}</h3>",
            ri + 1,
            esc(&round.effects.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ")),
            num(round.heldout_cost)
        );
        let mut head = vec!["effect".to_string()];
        head.extend(channels.iter().map(|c| format!("RMS {}", esc(c))));
        head.extend(
            [
                "cost",
                "gain %",
                "per channel %",
                "t",
                "significant",
                "fitted parameters",
            ]
            .map(String::from),
        );
        let mut base = vec!["<i>baseline (this round's model)</i>".to_string()];
        base.extend(
            channels
                .iter()
                .map(|ch| round.heldout_rms.get(ch).map_or("–".into(), |v| num(*v))),
        );
        base.push(num(round.heldout_cost));
        base.extend(std::iter::repeat_n(String::new(), 5));
        let added = d.verdict.missing.get(ri).copied();
        let mut rows = vec![(base, false)];
        for (ci, c) in round.candidates.iter().enumerate() {
            rows.push(candidate_row(c, &channels, ci == 0 && added == Some(c.effect)));
        }
        s.push_str("<table><tr>");
        for (i, h) in head.iter().enumerate() {
            let _ = write!(s, "<th{}>{h}</th>", if i == 0 { " class=\"l\"" } else { "" });
        }
        s.push_str("</tr>");
        for (r, added) in rows {
            s.push_str(if added { "<tr class=\"added\">" } else { "<tr>" });
            for (i, c) in r.iter().enumerate() {
                let l = i == 0 || i + 1 == r.len();
                let _ = write!(s, "<td{}>{c}</td>", if l { " class=\"l\"" } else { "" });
            }
            s.push_str("</tr>");
        }
        s.push_str("</table>");
    }
    s
}

pub(super) fn evidence_html(d: &Diagnosis) -> String {
    if d.evidence.is_empty() {
        return "<h2>Evidence</h2><p>No effect was added.</p>".into();
    }
    let mut s = String::from("<h2>Evidence for each effect added</h2>");
    for ev in &d.evidence {
        let _ = write!(
            s,
            "<h3>{}</h3><p>Signature when missing (docs/rig.md §6): {}</p>",
            esc(ev.effect.as_str()),
            esc(&ev.signature)
        );
        let head = ["signature metric (held-out)", "before", "after", "removed"].map(String::from);
        let rows: Vec<Vec<String>> = ev
            .metrics
            .iter()
            .map(|m| {
                let cls = if m.removed > 0.2 {
                    "ok"
                } else if m.removed < -0.2 {
                    "bad"
                } else {
                    ""
                };
                vec![
                    esc(&m.name),
                    num(m.before),
                    num(m.after),
                    format!("<span class=\"{cls}\">{:.0} %</span>", 100.0 * m.removed),
                ]
            })
            .collect();
        s.push_str(&table(&head, &rows));
    }
    s
}

/// What the vocabulary leaves: the structure test per channel, the residual map over stroke ×
/// stroke rate (before and after the proposal), the terms tried and the proposal.
pub(super) fn unexplained_html(u: &Unexplained) -> String {
    let mut s = String::from("<h2>What the vocabulary cannot name</h2>");
    if !u.structured {
        s.push_str(
            "<p>The residual after the vocabulary's search is not structured beyond the sensors' noise \
             (block cross-fitted test over stroke, stroke rate, stroke × direction, pressure and time, \
             every channel): nothing more to find.</p>",
        );
        return s;
    }
    let _ = write!(
        s,
        "<div class=\"verdict\"><b>Unexplained:</b> {}<br><b>Residual structure:</b> {}</div>",
        if u.significant {
            "significant — a term outside the vocabulary removes it on held-out data"
        } else {
            "structured, but no term of the library removes it on held-out data (the replay's own limit, or a term \
             the library lacks)"
        },
        esc(&u.signature)
    );
    let head = ["channel", "RMS / noise", "follows", "t", "explained (noise²)", "real"].map(String::from);
    let rows: Vec<Vec<String>> = u
        .structure
        .channels
        .iter()
        .flat_map(|c| {
            c.groups.iter().take(2).map(move |g| {
                vec![
                    esc(&c.channel),
                    format!("{:.2}", c.rms),
                    esc(g.group.words()),
                    format!("{:.1}", g.t),
                    format!("{:.2}", g.gain),
                    if g.significant {
                        "<span class=\"bad\">yes</span>".into()
                    } else {
                        "-".into()
                    },
                ]
            })
        })
        .collect();
    s.push_str(&table(&head, &rows));
    if let Some((ch, map)) = &u.map {
        let _ = write!(
            s,
            "<h3>Held-out residual of {} over stroke × stroke rate (mean, noise units)</h3>",
            esc(ch)
        );
        s.push_str(&map_html(map, u.map_after.as_ref()));
    }
    let head = ["step", "term", "kind", "screened gain", "held-out gain", "t", "real"].map(String::from);
    let rows: Vec<Vec<String>> = u
        .tried
        .iter()
        .map(|t| {
            vec![
                t.step.to_string(),
                esc(&t.name),
                esc(&t.kind),
                format!("{:.3}", t.screened_gain),
                t.gain.map_or("screened out".into(), |g| format!("{:.1} %", 100.0 * g)),
                t.t_stat.map_or("-".into(), |t| format!("{t:.1}")),
                if t.significant {
                    "<span class=\"ok\">yes</span>".into()
                } else {
                    "-".into()
                },
            ]
        })
        .collect();
    s.push_str("<h3>Terms tried (screened by a linearised step inside the replay, the best fitted)</h3>");
    s.push_str(&table(&head, &rows));
    for p in &u.terms {
        let params: Vec<String> = p
            .params
            .iter()
            .map(|(k, v)| {
                format!(
                    "{k} = {} ± {}",
                    num(*v),
                    num(p.std_err.get(k).copied().unwrap_or(f64::NAN))
                )
            })
            .collect();
        let _ = write!(
            s,
            "<h3>Proposed {} term <code>{}</code></h3><p>{}<br><code>{}</code><br>{}<br>held-out gain {:.0} % (t = {:.1})</p>\
             <pre>{}</pre>",
            esc(&p.kind),
            esc(&p.name),
            esc(&p.description),
            esc(&p.expression),
            esc(&params.join(", ")),
            100.0 * p.gain,
            p.t_stat,
            esc(&p.toml)
        );
    }
    if !u.summary.is_empty() {
        let _ = write!(s, "<p><b>In words:</b> {}</p>", esc(&u.summary));
    }
    for sh in &u.shapes {
        s.push_str(&shape_html(sh));
    }
    if u.significant {
        s.push_str("<p>The figures above overlay the model with the proposal (green) on the measurement and the models before it.</p>");
    }
    s
}

/// A learned function: one axis as a curve with its ±1 standard error band (unvisited ranges
/// greyed, not drawn), two axes as a coloured table (unvisited cells empty).
fn shape_html(sh: &crate::identify::shape::Shape) -> String {
    let mut s = format!(
        "<h3>Learned {} <code>{}</code>{}: {} ({})</h3><p>{}<br>held-out gain {:.0} % (t = {:.1}){}</p>",
        esc(&sh.kind),
        esc(&sh.term),
        sh.channel.as_ref().map_or(String::new(), |c| format!(" on {}", esc(c))),
        esc(&sh.quantity),
        esc(&sh.unit),
        esc(&sh.words),
        100.0 * sh.gain,
        sh.t_stat,
        if sh.significant { "" } else { " — not significant" }
    );
    if sh.axes.len() == 1 {
        let ax = &sh.axes[0];
        let (w, h, m) = (640.0, 260.0, 50.0);
        let pts: Vec<(f64, f64, f64)> = (0..ax.points.len())
            .filter_map(|k| Some((ax.points[k], sh.value[k]?, sh.band[k].unwrap_or(0.0))))
            .collect();
        if pts.is_empty() {
            s.push_str("<p>The logs visit too little of its range to draw it.</p>");
            return s;
        }
        let (x0, x1) = (ax.points[0], ax.points[ax.points.len() - 1]);
        let lo = pts.iter().map(|p| p.1 - p.2).fold(0.0f64, f64::min);
        let hi = pts.iter().map(|p| p.1 + p.2).fold(0.0f64, f64::max);
        let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 1.0, hi + 1.0) };
        let px = |x: f64| m + (w - 2.0 * m) * (x - x0) / (x1 - x0).max(1e-300);
        let py = |y: f64| h - m - (h - 2.0 * m) * (y - lo) / (hi - lo);
        let _ = write!(s, "<svg width=\"{w}\" height=\"{h}\" style=\"background:#fff\">");
        // Unvisited stretches.
        let step = (x1 - x0) / (ax.points.len().max(2) - 1) as f64;
        for (k, x) in ax.points.iter().enumerate() {
            if !sh.visited[k] {
                let _ = write!(
                    s,
                    "<rect x=\"{:.1}\" y=\"{m}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"#eee\"/>",
                    px(x - step / 2.0).max(m),
                    px(x0 + step) - px(x0),
                    h - 2.0 * m
                );
            }
        }
        let up: Vec<String> = pts
            .iter()
            .map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1 + p.2)))
            .collect();
        let down: Vec<String> = pts
            .iter()
            .rev()
            .map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1 - p.2)))
            .collect();
        let _ = write!(
            s,
            "<polygon points=\"{} {}\" fill=\"#9ecae1\" opacity=\"0.6\"/>",
            up.join(" "),
            down.join(" ")
        );
        let mid: Vec<String> = pts.iter().map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1))).collect();
        let _ = write!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#08519c\" stroke-width=\"2\"/>",
            mid.join(" ")
        );
        let _ = write!(
            s,
            "<line x1=\"{m}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#888\"/>",
            w - m,
            py(0.0),
            py(0.0)
        );
        let _ = write!(
            s,
            "<text x=\"{m}\" y=\"{:.1}\" font-size=\"12\">{} … {} {} ({})</text>\
             <text x=\"4\" y=\"{:.1}\" font-size=\"12\">{}</text><text x=\"4\" y=\"{:.1}\" font-size=\"12\">{}</text></svg>",
            h - 15.0,
            num(x0),
            num(x1),
            esc(&ax.unit),
            esc(&ax.label),
            m,
            num(hi),
            h - m,
            num(lo)
        );
        s.push_str("<p>Blue: the learned function, band ±1 standard error; grey: not visited by the logs.</p>");
        return s;
    }
    let (a0, a1) = (&sh.axes[0], &sh.axes[1]);
    let m = a1.points.len();
    let top = sh
        .value
        .iter()
        .flatten()
        .fold(0.0f64, |a, v| a.max(v.abs()))
        .max(1e-300);
    let _ = write!(
        s,
        "<table class=\"map\"><caption>{} ({}) over {} × {}</caption><tr><th>{} ({}) \\ {} ({})</th>",
        esc(&sh.quantity),
        esc(&sh.unit),
        esc(&a0.label),
        esc(&a1.label),
        esc(&a0.state),
        esc(&a0.unit),
        esc(&a1.state),
        esc(&a1.unit)
    );
    for x in &a1.points {
        let _ = write!(s, "<th>{}</th>", num(*x));
    }
    s.push_str("</tr>");
    for (i, x) in a0.points.iter().enumerate() {
        let _ = write!(s, "<tr><th>{}</th>", num(*x));
        for j in 0..m {
            match sh.value[i * m + j] {
                Some(v) => {
                    let a = (v.abs() / top).min(1.0);
                    let (r, g, b) = if v > 0.0 {
                        (255.0, 255.0 * (1.0 - a), 255.0 * (1.0 - a))
                    } else {
                        (255.0 * (1.0 - a), 255.0 * (1.0 - a), 255.0)
                    };
                    let _ = write!(
                        s,
                        "<td style=\"background: rgb({r:.0},{g:.0},{b:.0})\" title=\"± {}\">{}</td>",
                        num(sh.band[i * m + j].unwrap_or(f64::NAN)),
                        num(v)
                    );
                }
                None => s.push_str("<td></td>"),
            }
        }
        s.push_str("</tr>");
    }
    s.push_str("</table><p>Empty cells: not visited by the logs (not extrapolated); hover a cell for its ±1 standard error.</p>");
    s
}

/// A residual map as a coloured table, before and (when given) after.
fn map_html(before: &Map, after: Option<&Map>) -> String {
    let one = |m: &Map, title: &str| -> String {
        let mut s = format!(
            "<table class=\"map\"><caption>{}</caption><tr><th>stroke \\ rate (m/s)</th>",
            esc(title)
        );
        for w in m.rate_edges.windows(2) {
            let _ = write!(s, "<th>{:.3}…{:.3}</th>", w[0], w[1]);
        }
        s.push_str("</tr>");
        for (i, row) in m.mean.iter().enumerate() {
            let _ = write!(
                s,
                "<tr><th>{:.3}…{:.3} m</th>",
                m.stroke_edges[i],
                m.stroke_edges[i + 1]
            );
            for &x in row {
                if x.is_finite() {
                    let a = (x.abs() / 3.0).min(1.0);
                    let (r, g, b) = if x > 0.0 {
                        (255.0, 255.0 * (1.0 - a), 255.0 * (1.0 - a))
                    } else {
                        (255.0 * (1.0 - a), 255.0 * (1.0 - a), 255.0)
                    };
                    let _ = write!(s, "<td style=\"background: rgb({r:.0},{g:.0},{b:.0})\">{x:+.1}</td>");
                } else {
                    s.push_str("<td></td>");
                }
            }
            s.push_str("</tr>");
        }
        s.push_str("</table>");
        s
    };
    let mut s = one(before, "after the vocabulary");
    if let Some(a) = after {
        s.push_str(&one(a, "with the proposal"));
    }
    s
}

/// Parameter table with standard errors, the correlation matrix (|r| > 0.95 highlighted) and
/// the fit's warnings.
pub(super) fn fit_html(f: &FitResult) -> String {
    let head = ["parameter", "value", "std. error", "rel. error", "unit", "at bound"].map(String::from);
    let rows: Vec<Vec<String>> = f
        .estimates
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let rel = if e.value != 0.0 {
                e.std_err / e.value.abs()
            } else {
                f64::NAN
            };
            vec![
                format!("{} {}", i + 1, esc(&e.name)),
                num(e.value),
                num(e.std_err),
                if rel.is_finite() {
                    format!("{:.1} %", 100.0 * rel)
                } else {
                    "–".into()
                },
                esc(&e.unit),
                if e.at_bound {
                    "<span class=\"bad\">yes</span>".into()
                } else {
                    "no".into()
                },
            ]
        })
        .collect();
    let mut s = table(&head, &rows);
    let _ = write!(
        s,
        "<p>{} Levenberg–Marquardt iterations; training cost {}.</p>",
        f.iterations,
        num(f.train_cost)
    );
    let n = f.correlation.len();
    if n > 0 {
        s.push_str("<h3>Correlation of the estimates</h3><p>|r| &gt; 0.95 highlighted: the data cannot tell those parameters apart.</p><table><tr><th></th>");
        for j in 0..n {
            let _ = write!(s, "<th>{}</th>", j + 1);
        }
        s.push_str("</tr>");
        for (i, row) in f.correlation.iter().enumerate() {
            let name = f.estimates.get(i).map_or(String::new(), |e| e.name.clone());
            let _ = write!(s, "<tr><th class=\"l\">{} {}</th>", i + 1, esc(&name));
            for (j, r) in row.iter().enumerate() {
                let hi = i != j && r.abs() > 0.95;
                let _ = write!(
                    s,
                    "<td{}>{}</td>",
                    if hi { " class=\"hi\"" } else { "" },
                    if r.is_finite() { format!("{r:.2}") } else { "–".into() }
                );
            }
            s.push_str("</tr>");
        }
        s.push_str("</table>");
    }
    if f.warnings.is_empty() {
        s.push_str("<p>No identifiability warnings.</p>");
    } else {
        s.push_str("<h3>Warnings</h3><ul>");
        for w in &f.warnings {
            let _ = write!(s, "<li class=\"warn\">{}</li>", esc(w));
        }
        s.push_str("</ul>");
    }
    s
}

pub(super) fn model_params_html(m: &Model) -> String {
    let head = ["parameter", "value", "unit"].map(String::from);
    let rows: Vec<Vec<String>> = m
        .params()
        .into_iter()
        .map(|p| {
            let unit = m.param_info(p).map(|i| i.unit).unwrap_or_default();
            vec![esc(&m.param_name(p)), m.get(p).map_or("–".into(), num), esc(&unit)]
        })
        .collect();
    let mut s = table(&head, &rows);
    if !m.custom.is_empty() {
        // Custom effects (docs/rig.md §6): the term as the model file writes it.
        let head = ["custom effect", "kind", "expression"].map(String::from);
        let rows: Vec<Vec<String>> = m
            .custom
            .iter()
            .map(|c| {
                let kind = match &c.kind {
                    crate::sim::effects::custom::CustomKind::Sensor { channel, .. } => format!("sensor ({channel})"),
                    k => k.as_str().to_string(),
                };
                vec![esc(&c.name), esc(&kind), format!("<code>{}</code>", esc(&c.expression))]
            })
            .collect();
        s.push_str(&table(&head, &rows));
    }
    s
}
