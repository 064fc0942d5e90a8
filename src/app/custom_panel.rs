//! The custom-effects editor of *Model vs measurement* (egui only; the drafts, the model they
//! make and the checks are [`super::custom_editor`]'s and the library's). Every input has an
//! accessible name that says which term and parameter it edits (the UI tests drive it by name).

use super::CrownApp;
use super::custom_editor::{ParamDraft, TermDraft, TermKind, caret_line};
use crate::sim::effects::custom::{SENSOR_CHANNELS, STATE_VARS};
use eframe::egui::{self, Color32, RichText};

const RED: Color32 = Color32::from_rgb(0xff, 0x50, 0x40);
const GREEN: Color32 = Color32::from_rgb(0x40, 0xd0, 0x60);

/// What the user asked for this frame (applied after the drafts are drawn).
enum Action {
    Tick(usize, bool),
    RemoveTerm(usize),
    AddParam(usize),
    RemoveParam(usize, usize),
}

/// The term's name in accessible names (its position while it has none).
fn term_label(t: &TermDraft, i: usize) -> String {
    match t.name.trim() {
        "" => format!("term #{}", i + 1),
        n => n.to_string(),
    }
}

fn param_label(term: &str, p: &ParamDraft, k: usize) -> String {
    match p.name.trim() {
        "" => format!("{term} parameter #{}", k + 1),
        n => format!("{term}.{n}"),
    }
}

/// A single-line text box of width `w` with an accessible name and a stable id.
fn field(
    ui: &mut egui::Ui,
    text: &mut String,
    w: f32,
    salt: impl std::hash::Hash + std::fmt::Debug,
    name: String,
    hint: &str,
) {
    ui.add(
        egui::TextEdit::singleline(text)
            .id_salt(salt)
            .desired_width(w)
            .hint_text(hint),
    )
    .accessible_name(name);
}

impl CrownApp {
    /// The editor: the terms, Compare, Add term, import, save, and the variables as help.
    pub(super) fn custom_effects_ui(&mut self, ui: &mut egui::Ui) {
        let mut actions = Vec::new();
        let n = self.bench.editor.terms.len();
        if n == 0 {
            ui.label(
                RichText::new("none yet: Add term, or paste [[custom]] tables")
                    .small()
                    .weak(),
            );
        }
        for i in 0..n {
            let t = &mut self.bench.editor.terms[i];
            let label = term_label(t, i);
            let status = t.build();
            let head = format!(
                "{} {} ({})",
                if t.included { "[x]" } else { "[ ]" },
                label,
                t.kind.as_str()
            );
            egui::CollapsingHeader::new(RichText::new(head).strong())
                .id_salt(("custom-term", i))
                .default_open(true)
                .show(ui, |ui| {
                    let mut on = t.included;
                    if ui
                        .checkbox(&mut on, "in the model")
                        .accessible_name(format!("include {label}"))
                        .on_hover_text("tick: the term is replayed, fitted and saved with the model")
                        .changed()
                    {
                        actions.push(Action::Tick(i, on));
                    }
                    ui.horizontal(|ui| {
                        ui.label("Name");
                        field(
                            ui,
                            &mut t.name,
                            150.0,
                            ("ct-name", i),
                            format!("{label} name"),
                            "snake_case",
                        );
                    });
                    let is_table = t.is_table();
                    ui.horizontal(|ui| {
                        ui.label("Kind");
                        if is_table {
                            // A table's values are in the unit of its kind: the kind is the table's.
                            ui.label(RichText::new(format!("{} (a table term)", t.kind.as_str())).strong());
                            return;
                        }
                        egui::ComboBox::from_id_salt(("ct-kind", i))
                            .selected_text(t.kind.as_str())
                            .width(80.0)
                            .show_ui(ui, |ui| {
                                for k in TermKind::ALL {
                                    ui.selectable_value(&mut t.kind, k, k.as_str())
                                        .on_hover_text(k.meaning());
                                }
                            })
                            .response
                            .accessible_name(format!("{label} kind"));
                    });
                    if t.kind == TermKind::Sensor && !is_table {
                        ui.horizontal(|ui| {
                            ui.label("Channel");
                            egui::ComboBox::from_id_salt(("ct-channel", i))
                                .selected_text(t.channel.as_str())
                                .width(140.0)
                                .show_ui(ui, |ui| {
                                    for (c, _) in SENSOR_CHANNELS {
                                        ui.selectable_value(&mut t.channel, (*c).to_string(), *c);
                                    }
                                })
                                .response
                                .accessible_name(format!("{label} channel"));
                        });
                        ui.horizontal(|ui| {
                            ui.label("Lag");
                            field(
                                ui,
                                &mut t.lag,
                                80.0,
                                ("ct-lag", i),
                                format!("{label} lag"),
                                "time constant",
                            );
                        });
                    }
                    ui.label(RichText::new(t.kind.meaning()).small().weak());
                    if is_table {
                        ui.add(
                            egui::Label::new(RichText::new(t.expression.as_str()).monospace())
                                .wrap(),
                        );
                        ui.label(
                            RichText::new(
                                "a grid of values over the states named, interpolated between them and held at the edges; its values are the parameters below",
                            )
                            .small()
                            .weak(),
                        );
                    } else {
                    ui.add(
                        egui::TextEdit::multiline(&mut t.expression)
                            .id_salt(("ct-expr", i))
                            .code_editor()
                            .desired_rows(2)
                            .desired_width(f32::INFINITY)
                            .hint_text("expression, e.g. -a * smooth_sign(v, 1[mm/s])"),
                    )
                    .accessible_name(format!("{label} expression"));
                    }
                    // The library's verdict, live: the column and a caret under it.
                    match &status {
                        Ok(e) => {
                            ui.label(
                                RichText::new(format!(
                                    "ok: {} term, {}",
                                    e.kind.as_str(),
                                    crate::identify::explain::plural(e.params.len(), "parameter", "parameters")
                                ))
                                    .color(GREEN)
                                    .small(),
                            );
                        }
                        Err(e) => match e.column() {
                            Some(c) => {
                                ui.label(RichText::new(format!("Error at column {c}: {}", e.what())).color(RED));
                                ui.add(
                                    egui::Label::new(
                                        RichText::new(caret_line(&t.expression, c)).monospace().color(RED),
                                    )
                                    .wrap_mode(egui::TextWrapMode::Extend),
                                );
                            }
                            None => {
                                ui.label(RichText::new(format!("Error: {e}")).color(RED));
                            }
                        },
                    }
                    ui.label(RichText::new("Parameters (values and bounds in the unit; empty bound: none)").small());
                    egui::Grid::new(("ct-params", i))
                        .num_columns(6)
                        .spacing([3.0, 2.0])
                        .show(ui, |ui| {
                            for h in ["name", "value", "unit", "min", "max", ""] {
                                ui.label(RichText::new(h).small().weak());
                            }
                            ui.end_row();
                            for (k, p) in t.params.iter_mut().enumerate() {
                                let pl = param_label(&label, p, k);
                                field(ui, &mut p.name, 34.0, ("ct-pn", i, k), format!("{pl} name"), "");
                                field(ui, &mut p.value, 48.0, ("ct-pv", i, k), format!("{pl} value"), "");
                                field(ui, &mut p.unit, 36.0, ("ct-pu", i, k), format!("{pl} unit"), "1");
                                field(ui, &mut p.min, 38.0, ("ct-pmin", i, k), format!("{pl} min"), "-inf");
                                field(ui, &mut p.max, 38.0, ("ct-pmax", i, k), format!("{pl} max"), "inf");
                                if !is_table
                                    && ui
                                    .small_button("x")
                                    .accessible_name(format!("remove {pl}"))
                                    .on_hover_text("remove the parameter")
                                    .clicked()
                                {
                                    actions.push(Action::RemoveParam(i, k));
                                }
                                ui.end_row();
                            }
                        });
                    for p in &t.params {
                        if let Some(se) = p.std_err {
                            ui.label(
                                RichText::new(format!(
                                    "fitted {} = {} ± {} {}",
                                    p.name,
                                    p.value,
                                    crate::identify::explain::num(se),
                                    crate::identify::explain::unit_text(&p.unit)
                                ))
                                    .small(),
                            );
                        }
                    }
                    ui.horizontal(|ui| {
                        if !is_table
                            && ui
                            .small_button("+ parameter")
                            .accessible_name(format!("add a parameter to {label}"))
                            .clicked()
                        {
                            actions.push(Action::AddParam(i));
                        }
                        if ui
                            .small_button("remove term")
                            .accessible_name(format!("remove {label}"))
                            .clicked()
                        {
                            actions.push(Action::RemoveTerm(i));
                        }
                    });
                });
        }
        for a in actions {
            match a {
                Action::Tick(i, on) => self.bench.set_custom(i, on),
                Action::RemoveTerm(i) => {
                    let was_in = self.bench.editor.terms.get(i).is_some_and(|t| t.included);
                    let name = self.bench.editor.terms.get(i).map(|t| t.name.clone());
                    if i < self.bench.editor.terms.len() {
                        self.bench.editor.terms.remove(i);
                    }
                    if was_in && let Some(n) = name {
                        self.bench.replay(&format!("- {}", n.trim()));
                    }
                }
                Action::AddParam(i) => {
                    if let Some(t) = self.bench.editor.terms.get_mut(i) {
                        t.params.push(ParamDraft::default());
                    }
                }
                Action::RemoveParam(i, k) => {
                    if let Some(t) = self.bench.editor.terms.get_mut(i)
                        && k < t.params.len()
                    {
                        t.params.remove(k);
                    }
                }
            }
        }
        ui.horizontal(|ui| {
            if ui
                .button("Add term")
                .on_hover_text("a new custom effect (force 0, not ticked)")
                .clicked()
            {
                self.bench.editor.add_term();
            }
            if ui
                .button("Compare")
                .on_hover_text("replay the model with the terms as edited; the history names what changed")
                .clicked()
            {
                self.bench.compare();
            }
        });
        egui::CollapsingHeader::new("Paste [[custom]] tables")
            .id_salt("ct-import")
            .default_open(false)
            .show(ui, |ui| {
                ui.add(
                    egui::TextEdit::multiline(&mut self.bench.import_text)
                        .code_editor()
                        .desired_rows(4)
                        .desired_width(f32::INFINITY)
                        .hint_text("[[custom]] tables or a whole model file (e.g. diagnose's model_toml)"),
                )
                .accessible_name("custom terms to import");
                if ui.button("Import terms").clicked() {
                    self.bench.import_terms();
                }
            });
        ui.horizontal(|ui| {
            let l = ui.label("Model file");
            ui.add(egui::TextEdit::singleline(&mut self.bench.save_path).desired_width(ui.available_width() - 90.0))
                .labelled_by(l.id);
            if ui
                .button("Save model")
                .on_hover_text(
                    "write core, effects and the ticked custom terms: crowntwin compare/fit/run --model reads it",
                )
                .clicked()
            {
                self.bench.save_model();
            }
        });
        super::panels::where_it_goes(ui, &self.bench.save_path);
        egui::CollapsingHeader::new("Variables of expressions")
            .id_salt("ct-vars")
            .default_open(false)
            .show(ui, |ui| {
                egui::Grid::new("ct-vars-grid")
                    .num_columns(3)
                    .striped(true)
                    .show(ui, |ui| {
                        for v in STATE_VARS {
                            ui.label(RichText::new(v.name).monospace());
                            // `x` has the dimension of the sensor term's channel.
                            let unit = if v.name == "x" {
                                "channel".to_string()
                            } else {
                                v.dim.to_string()
                            };
                            ui.label(RichText::new(unit).small());
                            ui.label(RichText::new(v.description).small());
                            ui.end_row();
                        }
                    });
                ui.label(
                    RichText::new(
                        "+ - * / ^, comparisons, && || !; abs sign sqrt exp ln log10 sin cos tan tanh atan step min \
                         max atan2 pow smooth_sign clamp if; numbers with units 0.01[m/s], 6[bar]; pi, g",
                    )
                    .small()
                    .weak(),
                );
            });
    }
}
