//! The diagnosis's evidence view: every round's candidates ranked (gain, t, held-out RMS per
//! channel), the outcome and why, the added effect's evidence in words and figures, the
//! residual's structure and its map over stroke × stroke rate before and after, the unexplained
//! verdict with the proposed terms and the learned shapes of the missing term (a curve with its
//! ±1σ band over the range the logs visited, nothing drawn where they never went). Every sentence is [`crate::identify::explain`]'s (the text
//! `crowntwin diagnose` prints); this module only lays it out. Each piece of evidence has a
//! *Show me* button that gives the regime it speaks of ([`ShowMe`]) for the trends and the x-y
//! plot.

use crate::identify::diagnose::{Candidate, Diagnosis};
use crate::identify::discover::Unexplained;
use crate::identify::explain::{Outcome, Regime, RmsText, names, num, unit_of, why};
use crate::identify::shape::Shape;
use crate::identify::structure::Map;
use eframe::egui::{self, Color32, RichText};

/// What *Show me* asked for: the samples to show and what they are evidence of.
#[derive(Debug, Clone, PartialEq)]
pub struct ShowMe {
    /// The regime.
    pub regime: Regime,
    /// What the regime is evidence of, in words.
    pub what: String,
}

/// The library's text in the glyphs the HMI's fonts have (no arrows, no ∝).
pub fn plain(s: &str) -> String {
    s.replace('→', "->").replace('∝', "prop. to")
}

const GOOD: Color32 = Color32::from_rgb(0x60, 0xd0, 0x90);
const WEAK: Color32 = Color32::from_rgb(0xa0, 0xa0, 0xa0);

fn show_me_button(ui: &mut egui::Ui, regime: Regime, what: String, out: &mut Option<ShowMe>) {
    if ui
        .button("Show me")
        .on_hover_text(format!("put the trends and the x-y plot on {regime}"))
        .clicked()
    {
        *out = Some(ShowMe { regime, what });
    }
}

/// The evidence view of `d`; gives what a *Show me* button asked for.
pub fn evidence_ui(ui: &mut egui::Ui, d: &Diagnosis) -> Option<ShowMe> {
    let mut out = None;
    let verdict = if d.verdict.missing.is_empty() {
        "Nothing from the vocabulary is missing".to_string()
    } else {
        format!("Missing: {}", names(&d.verdict.missing))
    };
    ui.label(RichText::new(verdict).heading());
    ui.label(format!(
        "started from [{}]; held-out RMS {} before, {} after",
        names(&d.start_effects),
        RmsText(&d.baseline.heldout_rms),
        RmsText(&d.verdict.final_heldout_rms)
    ));
    ui.label(
        RichText::new(format!(
            "final model [{}]; {} in {:.1} s",
            names(&d.verdict.final_effects),
            crate::identify::explain::plural(d.rounds.len(), "round", "rounds"),
            d.wall_seconds
        ))
        .color(WEAK),
    );
    for (i, r) in d.rounds.iter().enumerate() {
        let o = d.outcome(i);
        let head = match o {
            Outcome::Added(c) => format!("Round {}: + {}", i + 1, c.effect),
            Outcome::Ended(_) => format!("Round {}: nothing added", i + 1),
            Outcome::Empty => format!("Round {}: no candidate", i + 1),
        };
        egui::CollapsingHeader::new(RichText::new(head).strong())
            .id_salt(("round", i))
            .default_open(true)
            .show(ui, |ui| {
                ui.label(format!(
                    "model [{}], held-out cost {:.3}; {}",
                    names(&r.effects),
                    r.heldout_cost,
                    crate::identify::explain::plural(r.candidates.len(), "candidate", "candidates")
                ));
                candidates_grid(ui, i, &r.candidates);
                ui.label(RichText::new(plain(&format!("Outcome: {o}"))).color(match o {
                    Outcome::Added(_) => GOOD,
                    _ => WEAK,
                }));
                if let Some(ev) = d.evidence_of(i) {
                    ui.add_space(4.0);
                    ui.label(RichText::new(format!("Evidence for {}", ev.effect)).strong());
                    ui.label(plain(&format!("{} leaves, when missing: {}", ev.effect, ev.signature)));
                    egui::Grid::new(("evidence", i))
                        .striped(true)
                        .spacing([8.0, 2.0])
                        .show(ui, |ui| {
                            for h in ["residual signature", "before", "after", "removed"] {
                                ui.label(RichText::new(h).color(WEAK));
                            }
                            ui.end_row();
                            for m in ev.metrics.iter().take(4) {
                                ui.label(plain(&m.name));
                                ui.label(num(m.before));
                                ui.label(num(m.after));
                                ui.label(
                                    RichText::new(format!("{:.0} %", 100.0 * m.removed)).color(if m.removed > 0.3 {
                                        GOOD
                                    } else {
                                        WEAK
                                    }),
                                );
                                ui.end_row();
                            }
                        });
                    let regime = ev.regime();
                    ui.horizontal_wrapped(|ui| {
                        show_me_button(ui, regime, format!("the evidence for {}", ev.effect), &mut out);
                        ui.label(RichText::new(format!("on {regime}")).color(WEAK));
                    });
                }
            });
    }
    match &d.verdict.unexplained {
        Some(u) => unexplained_ui(ui, u, &mut out),
        None => {
            ui.label(RichText::new("The residual's structure was not tested (discovery off).").color(WEAK));
        }
    }
    out
}

fn candidates_grid(ui: &mut egui::Ui, round: usize, cands: &[Candidate]) {
    let channels: Vec<String> = cands
        .first()
        .map(|c| c.heldout_rms.keys().cloned().collect())
        .unwrap_or_default();
    egui::Grid::new(("candidates", round))
        .striped(true)
        .spacing([8.0, 2.0])
        .show(ui, |ui| {
            for h in ["#", "candidate", "gain", "per channel", "t", ""] {
                ui.label(RichText::new(h).color(WEAK));
            }
            for c in &channels {
                ui.label(RichText::new(format!("{c} ({})", unit_of(c))).color(WEAK));
            }
            ui.end_row();
            for (k, c) in cands.iter().enumerate() {
                ui.label(format!("{}", k + 1));
                let mut name = c.effect.to_string();
                if !c.replaces.is_empty() {
                    name.push_str(&format!(" (for {})", names(&c.replaces)));
                }
                ui.label(name).on_hover_text(plain(&why(c)));
                ui.label(format!("{:.1} %", 100.0 * c.gain));
                ui.label(format!("{:.1} %", 100.0 * c.channel_gain));
                ui.label(format!("{:.1}", c.t_stat));
                ui.label(if c.significant {
                    RichText::new("real").color(GOOD)
                } else {
                    RichText::new("–").color(WEAK)
                });
                for ch in &channels {
                    ui.label(c.heldout_rms.get(ch).map_or("–".into(), |v| num(*v)));
                }
                ui.end_row();
            }
        });
}

fn unexplained_ui(ui: &mut egui::Ui, u: &Unexplained, out: &mut Option<ShowMe>) {
    ui.add_space(6.0);
    ui.label(RichText::new("What the vocabulary leaves").strong());
    ui.label(
        RichText::new(format!("Unexplained: {}", u.verdict())).color(if u.significant {
            Color32::from_rgb(0xff, 0x9f, 0x40)
        } else {
            WEAK
        }),
    );
    if !u.structured {
        return;
    }
    ui.label(plain(&u.signature));
    egui::Grid::new("structure")
        .striped(true)
        .spacing([8.0, 2.0])
        .show(ui, |ui| {
            for h in ["channel", "RMS / noise", "follows best", "t", "explained"] {
                ui.label(RichText::new(h).color(WEAK));
            }
            ui.end_row();
            for c in &u.structure.channels {
                let Some(g) = c.groups.first() else { continue };
                ui.label(&c.channel);
                ui.label(format!("{:.1}×", c.rms));
                ui.label(if g.significant {
                    RichText::new(g.group.words())
                } else {
                    RichText::new("noise").color(WEAK)
                });
                ui.label(format!("{:.1}", g.t));
                ui.label(format!("{:.0} %", 100.0 * g.gain / (c.rms * c.rms).max(1e-12)));
                ui.end_row();
            }
        });
    if let Some((ch, before)) = &u.map {
        let scale = map_scale(before).max(u.map_after.as_ref().map_or(0.0, map_scale));
        ui.label(format!(
            "{ch} residual (measured − model, in noise units) over stroke × stroke rate; red: the model reads low"
        ));
        ui.horizontal(|ui| {
            map_ui(ui, "before", before, scale);
            if let Some(after) = &u.map_after {
                map_ui(ui, "after the proposal", after, scale);
            }
        });
        if let Some(regime) = u.regime() {
            ui.horizontal_wrapped(|ui| {
                show_me_button(ui, regime, format!("the largest {ch} residual cell"), out);
                ui.label(RichText::new(format!("on {regime}")).color(WEAK));
            });
        }
    }
    if !u.tried.is_empty() {
        egui::CollapsingHeader::new(format!(
            "{} tried outside the vocabulary",
            crate::identify::explain::plural(u.tried.len(), "term", "terms")
        ))
        .id_salt("tried")
        .show(ui, |ui| {
            egui::Grid::new("tried-grid")
                .striped(true)
                .spacing([8.0, 2.0])
                .show(ui, |ui| {
                    for h in ["step", "term", "kind", "screened", "gain", "t", ""] {
                        ui.label(RichText::new(h).color(WEAK));
                    }
                    ui.end_row();
                    for t in &u.tried {
                        ui.label(format!("{}", t.step));
                        ui.label(&t.name);
                        ui.label(&t.kind);
                        ui.label(format!("{:.3}", t.screened_gain));
                        ui.label(t.gain.map_or("screened out".into(), |g| format!("{:.1} %", 100.0 * g)));
                        ui.label(t.t_stat.map_or("–".into(), |t| format!("{t:.1}")));
                        ui.label(if t.significant { "real" } else { "" });
                        ui.end_row();
                    }
                });
        });
    }
    shapes_ui(ui, &u.shapes);
    for p in &u.terms {
        ui.add_space(4.0);
        ui.label(RichText::new(format!("Proposed {} term {}", p.kind, p.name)).strong());
        ui.label(RichText::new(plain(&p.expression)).monospace());
        if !p.description.is_empty() {
            ui.label(plain(&p.description));
        }
        ui.label(plain(&p.params_text()));
        ui.label(format!(
            "held-out gain {:.0} %, t {:.1}; with it the held-out RMS is {}",
            100.0 * p.gain,
            p.t_stat,
            RmsText(&p.heldout_rms)
        ));
    }
}

/// Colours of a shape's curves (one per point of its first axis).
const CURVES: [Color32; 6] = [
    Color32::from_rgb(0x60, 0xd0, 0x90),
    Color32::from_rgb(0xff, 0x9f, 0x40),
    Color32::from_rgb(0x6a, 0xa8, 0xff),
    Color32::from_rgb(0xe0, 0x6a, 0xd0),
    Color32::from_rgb(0xe8, 0xe0, 0x60),
    Color32::from_rgb(0xa0, 0xa0, 0xa0),
];

/// The learned functions: per shape its sentence, its figures, and a plot of the value with
/// its ±1σ band against the last axis (one curve per point of the first axis for a function of
/// two states). Points the logs never visited break the curve: nothing is extrapolated.
fn shapes_ui(ui: &mut egui::Ui, shapes: &[Shape]) {
    if shapes.is_empty() {
        return;
    }
    ui.add_space(6.0);
    ui.label(RichText::new("Learned shape of the missing term").strong());
    for (k, sh) in shapes.iter().enumerate() {
        ui.label(format!("{} ({} term): {}", sh.term, sh.kind, plain(&sh.words)));
        ui.label(
            RichText::new(format!(
                "{} in {}; held-out gain {:.0} %, t {:.1}{}",
                plain(&sh.quantity),
                sh.unit,
                100.0 * sh.gain,
                sh.t_stat,
                if sh.significant { "" } else { " (not significant)" }
            ))
            .color(WEAK),
        );
        let Some(x) = sh.axes.last() else { continue };
        let n = x.points.len();
        let rows = if sh.axes.len() == 2 { sh.axes[0].points.len() } else { 1 };
        egui_plot::Plot::new(("learned-shape", k))
            .height(150.0)
            .width(ui.available_width().min(520.0))
            .x_axis_label(format!("{} [{}]", x.label, x.unit))
            .y_axis_label(sh.unit.clone())
            .legend(egui_plot::Legend::default())
            .allow_scroll(false)
            .allow_drag(false)
            .allow_zoom(false)
            .show(ui, |p| {
                for r in 0..rows {
                    let name = match sh.axes.first() {
                        Some(a) if rows > 1 => format!("{} = {} {}", a.state, num(a.points[r]), a.unit),
                        _ => sh.term.clone(),
                    };
                    let colour = CURVES[r % CURVES.len()];
                    let at = |j: usize, s: f64| {
                        let i = r * n + j;
                        let v = sh.value.get(i).copied().flatten()?;
                        let b = sh.band.get(i).copied().flatten().unwrap_or(0.0);
                        sh.visited
                            .get(i)
                            .copied()
                            .unwrap_or(false)
                            .then_some([x.points[j], v + s * b])
                    };
                    for (s, width) in [(0.0, 2.0), (1.0, 0.7), (-1.0, 0.7)] {
                        // One line per visited run of points.
                        let mut run: Vec<[f64; 2]> = Vec::new();
                        for j in 0..=n {
                            match (j < n).then(|| at(j, s)).flatten() {
                                Some(pt) => run.push(pt),
                                None if run.is_empty() => {}
                                None => {
                                    let label = if s == 0.0 { name.clone() } else { String::new() };
                                    p.line(
                                        egui_plot::Line::new(
                                            label,
                                            egui_plot::PlotPoints::new(std::mem::take(&mut run)),
                                        )
                                        .color(colour)
                                        .width(width),
                                    );
                                }
                            }
                        }
                    }
                }
            });
    }
}

/// Largest finite |mean| of a map.
fn map_scale(m: &Map) -> f64 {
    m.mean
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(0.0, |a, v| a.max(v.abs()))
}

/// Diverging colour: blue (negative) – grey (0) – red (positive), `x` in [-1, 1].
fn diverging(x: f64) -> Color32 {
    let x = x.clamp(-1.0, 1.0) as f32;
    let g = 60.0;
    let (r, b) = if x >= 0.0 {
        (g + (230.0 - g) * x, g * (1.0 - x))
    } else {
        (g * (1.0 + x), g + (230.0 - g) * -x)
    };
    Color32::from_rgb(r as u8, (g * (1.0 - x.abs())) as u8, b as u8)
}

/// A residual map as coloured cells: stroke up, stroke rate to the right, the same `scale`
/// for maps drawn side by side.
pub fn map_ui(ui: &mut egui::Ui, title: &str, m: &Map, scale: f64) {
    ui.vertical(|ui| {
        ui.label(RichText::new(title).color(WEAK));
        let (ns, nr) = (m.mean.len(), m.mean.first().map_or(0, |r| r.len()));
        if ns == 0 || nr == 0 {
            ui.label("empty");
            return;
        }
        let cell = 26.0;
        let left = 52.0;
        let size = egui::vec2(left + cell * nr as f32, cell * ns as f32 + 30.0);
        let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::hover());
        let p = ui.painter_at(rect);
        let text = ui.visuals().text_color();
        let font = egui::FontId::proportional(11.0);
        let x0 = rect.left() + left;
        let y_of = |i: usize| rect.top() + cell * (ns - i) as f32;
        for (i, row) in m.mean.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let r = egui::Rect::from_min_size(
                    egui::pos2(x0 + cell * j as f32, y_of(i + 1)),
                    egui::vec2(cell - 1.0, cell - 1.0),
                );
                let c = if v.is_finite() {
                    diverging(v / scale.max(1e-12))
                } else {
                    Color32::from_gray(30)
                };
                p.rect_filled(r, 1.0, c);
            }
        }
        // Axis labels: the first and last edges of each axis, in mm and mm/s.
        let se = &m.stroke_edges;
        let re = &m.rate_edges;
        if let (Some(a), Some(b)) = (se.first(), se.last()) {
            p.text(
                egui::pos2(x0 - 4.0, y_of(0)),
                egui::Align2::RIGHT_BOTTOM,
                format!("{:.0} mm", 1e3 * a),
                font.clone(),
                text,
            );
            p.text(
                egui::pos2(x0 - 4.0, y_of(ns)),
                egui::Align2::RIGHT_TOP,
                format!("{:.0} mm", 1e3 * b),
                font.clone(),
                text,
            );
        }
        if let (Some(a), Some(b)) = (re.first(), re.last()) {
            let y = y_of(0) + 2.0;
            p.text(
                egui::pos2(x0, y),
                egui::Align2::LEFT_TOP,
                format!("{:+.0}", 1e3 * a),
                font.clone(),
                text,
            );
            p.text(
                egui::pos2(x0 + cell * nr as f32, y),
                egui::Align2::RIGHT_TOP,
                format!("{:+.0} mm/s", 1e3 * b),
                font.clone(),
                text,
            );
        }
        p.text(
            egui::pos2(rect.left(), rect.center().y - 15.0),
            egui::Align2::LEFT_CENTER,
            "stroke",
            font,
            text,
        );
        if let Some(pos) = resp.hover_pos() {
            let j = ((pos.x - x0) / cell).floor();
            let i = ((y_of(0) - pos.y) / cell).floor();
            if j >= 0.0 && i >= 0.0 && (j as usize) < nr && (i as usize) < ns {
                let (i, j) = (i as usize, j as usize);
                resp.on_hover_text(format!(
                    "stroke {:.0}–{:.0} mm, rate {:+.0} to {:+.0} mm/s: mean residual {} × noise",
                    1e3 * se[i],
                    1e3 * se[i + 1],
                    1e3 * re[j],
                    1e3 * re[j + 1],
                    num(m.mean[i][j])
                ));
            }
        }
    });
}

impl super::CrownApp {
    /// The centre of *Model vs measurement* while it shows the evidence.
    pub(super) fn evidence_centre(&mut self, ui: &mut egui::Ui) {
        let Some(d) = self.bench.diagnosis.clone() else { return };
        let mut asked = None;
        egui::ScrollArea::both().id_salt("evidence").show(ui, |ui| {
            ui.set_width(ui.available_width() - 8.0);
            asked = evidence_ui(ui, &d);
        });
        if let Some(s) = asked {
            self.show_me(s);
        }
    }

    /// Puts the trends and the x-y plot on `s`'s regime: the playhead (paused) at the end of
    /// the held-out window that holds the most of the regime's hookload residual, the x-y plot
    /// on the regime's samples only.
    pub fn show_me(&mut self, s: ShowMe) {
        let Some(l) = &self.bench.loaded else { return };
        let exp = &l.exp;
        let n = exp.t.len();
        let Some(stroke) = exp.measured[3].as_ref() else { return };
        let rate = crate::identify::init::stroke_rate(exp);
        let mask: Vec<bool> = (0..n).map(|i| s.regime.contains(stroke[i], rate[i])).collect();
        let opts = crate::identify::fit::FitOptions::for_model(&self.bench.model);
        let sp = crate::identify::fit::split_of(exp, &opts);
        // Weight of each sample: its squared hookload residual under the model on screen (1
        // where there is none), counted when in the regime.
        let pred = self.bench.eval.as_ref().map(|e| e.pred.clone());
        let w: Vec<f64> = (0..n)
            .map(|i| {
                if !mask[i] || i < sp.split {
                    return 0.0;
                }
                match (&pred, exp.measured[0].as_ref()) {
                    (Some(p), Some(m)) if i < p.len => (p.out[0][i] - m[i]).powi(2).min(1e12),
                    _ => 1.0,
                }
            })
            .collect();
        // The window (the trends' length) ending at each held-out sample: its weight.
        let win = self.window_s;
        let (mut a, mut sum, mut best) = (sp.split, 0.0, (f64::NEG_INFINITY, exp.t[n.saturating_sub(1)]));
        for b in sp.split..n {
            sum += w[b];
            while a < b && exp.t[b] - exp.t[a] > win {
                sum -= w[a];
                a += 1;
            }
            if exp.t[b] - exp.t[sp.split] >= win.min(exp.t[n - 1] - exp.t[sp.split]) && sum > best.0 {
                best = (sum, exp.t[b]);
            }
        }
        let t = best.1;
        self.send(crate::runtime::thread::Command::SetPaused(true));
        self.send(crate::runtime::thread::Command::Seek(t));
        self.focus = Some(super::Focus {
            show: s,
            mask: std::sync::Arc::new(mask),
            t_s: t,
        });
    }
}
