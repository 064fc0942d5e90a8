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
use crate::identify::explain::{NOT_ENOUGH_DATA, Outcome, Regime, RmsText, names, num, unit_of, why};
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

/// What the user asked for in the evidence view.
#[derive(Debug, Clone, PartialEq)]
pub enum Asked {
    /// *Show me*: put the trends and the x-y plot on a regime.
    Show(ShowMe),
    /// *Accept*: put the diagnosis's proposed terms (its `model_toml`) into the working model.
    Accept,
}

/// The library's text in the glyphs the HMI's fonts have (no arrows, no ∝).
pub fn plain(s: &str) -> String {
    s.replace('→', "->").replace('∝', "prop. to")
}

const GOOD: Color32 = Color32::from_rgb(0x60, 0xd0, 0x90);
const WEAK: Color32 = Color32::from_rgb(0xa0, 0xa0, 0xa0);
const AMBER: Color32 = Color32::from_rgb(0xff, 0x9f, 0x40);

fn show_me_button(ui: &mut egui::Ui, regime: Regime, what: String, out: &mut Option<Asked>) {
    if ui
        .button("Show me")
        .on_hover_text(format!("put the trends and the x-y plot on {regime}"))
        .clicked()
    {
        *out = Some(Asked::Show(ShowMe { regime, what }));
    }
}

/// The evidence view of `d`; gives what a *Show me* or *Accept* button asked for.
pub fn evidence_ui(ui: &mut egui::Ui, d: &Diagnosis) -> Option<Asked> {
    let mut out = None;
    // "Nothing is missing" holds only where the held-out blocks could have seen an effect.
    let verdict = match (d.can_tell(), d.verdict.missing.is_empty()) {
        (true, true) => "Nothing from the vocabulary is missing".to_string(),
        (true, false) => format!("Missing: {}", names(&d.verdict.missing)),
        (false, true) => format!("Missing: {NOT_ENOUGH_DATA}"),
        (false, false) => format!("Missing: {NOT_ENOUGH_DATA} (found: {})", names(&d.verdict.missing)),
    };
    ui.label(RichText::new(verdict).heading());
    if !d.can_tell() || d.verdict.missing.is_empty() {
        // What the verdict rests on: the size of effect the test could have seen, or why none.
        ui.add(
            egui::Label::new(
                RichText::new(plain(&d.verdict.power.describe())).color(if d.can_tell() { WEAK } else { AMBER }),
            )
            .wrap(),
        );
    }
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
        Some(_) if d.unexplained_untold() => {
            ui.add_space(6.0);
            ui.label(RichText::new("What the vocabulary leaves").strong());
            ui.label(RichText::new(format!("Unexplained: {NOT_ENOUGH_DATA} whether structure remains")).color(AMBER));
        }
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

fn unexplained_ui(ui: &mut egui::Ui, u: &Unexplained, out: &mut Option<Asked>) {
    ui.add_space(6.0);
    ui.label(RichText::new("What the vocabulary leaves").strong());
    ui.label(RichText::new(format!("Unexplained: {}", u.verdict())).color(if u.significant { AMBER } else { WEAK }));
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
        let params = p.params_text();
        if !params.trim().is_empty() {
            ui.label(plain(&params));
        }
        ui.label(format!(
            "held-out gain {:.0} %, t {:.1}; with it the held-out RMS is {}",
            100.0 * p.gain,
            p.t_stat,
            RmsText(&p.heldout_rms)
        ));
    }
    if u.significant && u.model_toml.is_some() && !u.terms.is_empty() {
        let names: Vec<&str> = u.terms.iter().map(|p| p.name.as_str()).collect();
        ui.add_space(4.0);
        ui.horizontal_wrapped(|ui| {
            if ui
                .button("Accept")
                .on_hover_text(format!(
                    "load the final model with {} (the diagnosis's model file, as `crowntwin compare --model` reads it) as the working model, the term ticked in Custom effects; Fit then refits it",
                    names.join(", ")
                ))
                .clicked()
            {
                *out = Some(Asked::Accept);
            }
            ui.label(RichText::new(format!("put {} into the working model", names.join(", "))).color(WEAK));
        });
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
                crate::identify::explain::unit_text(&sh.unit),
                100.0 * sh.gain,
                sh.t_stat,
                if sh.significant { "" } else { " (not significant)" }
            ))
            .color(WEAK),
        );
        let Some(x) = sh.axes.last() else { continue };
        let n = x.points.len();
        let rows = if sh.axes.len() == 2 { sh.axes[0].points.len() } else { 1 };
        // A function of two states: its map beside the curves.
        let map_w = if sh.axes.len() == 2 {
            shape_map_width(sh) + 12.0
        } else {
            0.0
        };
        ui.horizontal_top(|ui| {
            egui_plot::Plot::new(("learned-shape", k))
                .height(150.0)
                .width((ui.available_width() - map_w).clamp(200.0, 520.0))
                .x_axis_label(format!("{} [{}]", x.label, x.unit))
                .y_axis_label(crate::identify::explain::unit_text(&sh.unit))
                .legend(egui_plot::Legend::default())
                .allow_scroll(false)
                .allow_drag(false)
                .allow_zoom(false)
                .show(ui, |p| {
                    for r in 0..rows {
                        let name = match sh.axes.first() {
                            Some(a) if rows > 1 => format!("{} = {} {}", a.state, short(a.points[r]), a.unit),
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
            if sh.axes.len() == 2 {
                shape_map_ui(ui, sh);
            }
        });
    }
}

/// Cell size of a learned shape's map, px.
const SHAPE_CELL: f32 = 24.0;

/// A grid coordinate in at most three decimals, trailing zeros dropped ("-0.1", "0.48", "1500").
fn short(x: f64) -> String {
    let s = format!("{x:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}
/// Room for the first axis's labels left of a shape's map, px.
const SHAPE_LEFT: f32 = 64.0;

fn shape_map_width(sh: &Shape) -> f32 {
    SHAPE_LEFT + SHAPE_CELL * sh.axes.last().map_or(0, |a| a.points.len()) as f32
}

/// A learned function of two states as a map: the first state up, the second to the right,
/// one cell per grid point, colour = value (blue below zero, red above, on the largest |value|
/// visited), cells the logs never visited drawn dark and crossed (nothing extrapolated); hover
/// a cell for its value and band.
fn shape_map_ui(ui: &mut egui::Ui, sh: &Shape) {
    let (Some(ya), Some(xa)) = (sh.axes.first(), sh.axes.get(1)) else {
        return;
    };
    let (ny, nx) = (ya.points.len(), xa.points.len());
    if ny == 0 || nx == 0 || sh.value.len() < ny * nx {
        return;
    }
    let visited = |i: usize| sh.visited.get(i).copied().unwrap_or(false);
    let value = |i: usize| {
        sh.value
            .get(i)
            .copied()
            .flatten()
            .filter(|v| v.is_finite() && visited(i))
    };
    let scale = (0..ny * nx).filter_map(value).fold(0.0f64, |a, v| a.max(v.abs()));
    ui.vertical(|ui| {
        ui.label(
            RichText::new(format!(
                "map over {} × {} ({}: red +, blue −)",
                ya.state, xa.state, sh.unit
            ))
            .color(WEAK),
        );
        let size = egui::vec2(shape_map_width(sh), SHAPE_CELL * ny as f32 + 34.0);
        let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::hover());
        let p = ui.painter_at(rect);
        let text = ui.visuals().text_color();
        let font = egui::FontId::proportional(12.0);
        let x0 = rect.left() + SHAPE_LEFT;
        let y_of = |i: usize| rect.top() + SHAPE_CELL * (ny - i) as f32;
        for i in 0..ny {
            for j in 0..nx {
                let r = egui::Rect::from_min_size(
                    egui::pos2(x0 + SHAPE_CELL * j as f32, y_of(i + 1)),
                    egui::vec2(SHAPE_CELL - 1.0, SHAPE_CELL - 1.0),
                );
                match value(i * nx + j) {
                    Some(v) => {
                        p.rect_filled(r, 1.0, diverging(v / scale.max(1e-300)));
                    }
                    None => {
                        p.rect_filled(r, 1.0, Color32::from_gray(28));
                        let st = egui::Stroke::new(1.0, Color32::from_gray(110));
                        p.line_segment([r.left_top(), r.right_bottom()], st);
                        p.line_segment([r.right_top(), r.left_bottom()], st);
                    }
                }
            }
        }
        let (y_first, y_last) = (ya.points[0], ya.points[ny - 1]);
        p.text(
            egui::pos2(x0 - 4.0, y_of(0)),
            egui::Align2::RIGHT_BOTTOM,
            format!("{} {}", short(y_first), ya.unit),
            font.clone(),
            text,
        );
        p.text(
            egui::pos2(x0 - 4.0, y_of(ny)),
            egui::Align2::RIGHT_TOP,
            format!("{} {}", short(y_last), ya.unit),
            font.clone(),
            text,
        );
        p.text(
            egui::pos2(rect.left(), (y_of(0) + y_of(ny)) / 2.0),
            egui::Align2::LEFT_CENTER,
            ya.state.as_str(),
            font.clone(),
            text,
        );
        let y = y_of(0) + 2.0;
        p.text(
            egui::pos2(x0, y),
            egui::Align2::LEFT_TOP,
            short(xa.points[0]),
            font.clone(),
            text,
        );
        p.text(
            egui::pos2(x0 + SHAPE_CELL * nx as f32, y),
            egui::Align2::RIGHT_TOP,
            format!("{} {}", short(xa.points[nx - 1]), xa.unit),
            font.clone(),
            text,
        );
        p.text(
            egui::pos2(x0 + SHAPE_CELL * nx as f32 / 2.0, y + 15.0),
            egui::Align2::CENTER_TOP,
            xa.state.as_str(),
            font,
            text,
        );
        if let Some(pos) = resp.hover_pos() {
            let j = ((pos.x - x0) / SHAPE_CELL).floor();
            let i = ((y_of(0) - pos.y) / SHAPE_CELL).floor();
            if j >= 0.0 && i >= 0.0 && (j as usize) < nx && (i as usize) < ny {
                let (i, j) = (i as usize, j as usize);
                let at = format!(
                    "{} = {} {}, {} = {} {}",
                    ya.state,
                    short(ya.points[i]),
                    ya.unit,
                    xa.state,
                    short(xa.points[j]),
                    xa.unit
                );
                let k = i * nx + j;
                let what = match value(k) {
                    Some(v) => format!(
                        "{} ± {} {}",
                        num(v),
                        num(sh.band.get(k).copied().flatten().unwrap_or(0.0)),
                        sh.unit
                    ),
                    None => "not visited by the logs (no value drawn)".to_string(),
                };
                resp.on_hover_text(format!("{at}: {what}"));
            }
        }
    });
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
        let font = egui::FontId::proportional(12.0);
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
        match asked {
            Some(Asked::Show(s)) => self.show_me(s),
            Some(Asked::Accept) => {
                self.bench.accept_proposal();
                if self.bench.error.is_none() {
                    self.focus = None;
                }
            }
            None => {}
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
