//! The status bar along the window's bottom edge: the running job's phase, elapsed time,
//! estimate and a *Cancel* button, or the last notice or error. One line of fixed height whose
//! texts are cut to the room they have (the whole text on hover): nothing else moves when a
//! message is long.

use super::CrownApp;
use eframe::egui::{self, Color32, RichText};

/// Seconds as "42 s" or "3 min 05 s".
pub fn duration_text(s: f64) -> String {
    if !s.is_finite() || s < 0.0 {
        return "–".into();
    }
    let r = s.round() as u64;
    if r < 60 {
        format!("{r} s")
    } else {
        format!("{} min {:02} s", r / 60, r % 60)
    }
}

/// A label cut to `width` (the whole text on hover).
fn cut(ui: &mut egui::Ui, width: f32, text: RichText, hover: &str) {
    let size = egui::vec2(width.max(10.0), ui.available_height());
    ui.allocate_ui_with_layout(size, egui::Layout::left_to_right(egui::Align::Center), |ui| {
        ui.set_min_size(size);
        ui.add(egui::Label::new(text).truncate()).on_hover_text(hover);
    });
}

impl CrownApp {
    pub(super) fn status_bar(&mut self, ui: &mut egui::Ui) {
        let running = self.bench.running();
        ui.horizontal_centered(|ui| {
            if let Some(r) = running.iter().find(|r| r.cancellable).or(running.first()) {
                ui.spinner();
                let phase = if r.cancelling {
                    format!("{}: stopping…", r.title)
                } else {
                    format!("{}: {}", r.title, r.progress.message)
                };
                let est = match r.remaining_s {
                    Some(s) => format!(
                        "{} elapsed, about {} left",
                        duration_text(r.elapsed_s),
                        duration_text(s)
                    ),
                    None => format!("{} elapsed", duration_text(r.elapsed_s)),
                };
                // Right to left: the button, the bar, the times, then the phase in what is left.
                ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                    let cancel = ui.add_enabled(r.cancellable && !r.cancelling, egui::Button::new("Cancel"));
                    let cancel = if r.cancellable {
                        cancel.on_hover_text(
                            "stop the work within a replay step; the model and the history stay as they were",
                        )
                    } else {
                        cancel
                            .on_disabled_hover_text("loading and replaying take a second or two and cannot be stopped")
                    };
                    if cancel.clicked() {
                        self.bench.cancel();
                    }
                    match r.progress.fraction {
                        Some(f) => {
                            ui.add(egui::ProgressBar::new(f as f32).desired_width(120.0).show_percentage());
                        }
                        None => {
                            ui.add_sized([120.0, 14.0], egui::Label::new(""));
                        }
                    }
                    ui.add_sized([230.0, 14.0], egui::Label::new(RichText::new(est).small()).truncate());
                    ui.with_layout(egui::Layout::left_to_right(egui::Align::Center), |ui| {
                        let w = ui.available_width();
                        cut(ui, w, RichText::new(&phase).small(), &phase);
                    });
                });
            } else if let Some(e) = &self.bench.error {
                let w = ui.available_width();
                let text = format!("Error: {e}");
                cut(
                    ui,
                    w,
                    RichText::new(&text).small().color(Color32::from_rgb(0xff, 0x50, 0x50)),
                    &text,
                );
            } else if let Some(n) = &self.bench.notice {
                let w = ui.available_width();
                cut(ui, w, RichText::new(n).small(), n);
            } else {
                ui.label(RichText::new("ready").small().weak());
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_in_seconds_and_minutes() {
        assert_eq!(duration_text(4.4), "4 s");
        assert_eq!(duration_text(65.0), "1 min 05 s");
        assert_eq!(duration_text(f64::NAN), "–");
    }
}
