//! The HMI's panels. Every input has an accessible label (the UI tests drive it by label).

use super::plots::{self, Series, colour};
use super::workbench::FitScope;
use super::{CrownApp, FramePerf, LiveSource, Tab};
use crate::control::Mode;
use crate::control::config::FilterKind;
use crate::data::channels::ix;
use crate::identify::replay::{N_OUT, out_name};
use crate::runtime::mirror::LinkState;
use crate::runtime::source::SourceKind;
use crate::runtime::thread::{Command, Snapshot};
use crate::runtime::trends::{AlarmKind, TrendPoint};
use crate::scene::{DrillString, WaveSection};
use crate::sim::effects::EffectId;
use crate::sim::multibody::PlantKind;
use eframe::egui::{self, Color32, RichText};

const RED: Color32 = Color32::from_rgb(0xff, 0x50, 0x40);
const AMBER: Color32 = Color32::from_rgb(0xff, 0xb0, 0x20);
const GREEN: Color32 = Color32::from_rgb(0x40, 0xd0, 0x60);

/// A labelled drag value (label tied to the widget for accessibility).
fn drag(ui: &mut egui::Ui, label: &str, v: &mut f64, speed: f64, range: std::ops::RangeInclusive<f64>, suffix: &str) {
    ui.horizontal(|ui| {
        let l = ui.label(label);
        ui.add(
            egui::DragValue::new(v)
                .speed(speed)
                .range(range)
                .suffix(suffix)
                .max_decimals(4),
        )
        .labelled_by(l.id);
    });
}

/// Columns of the given width fractions side by side, each clipped to its own rect.
fn columns_with<R>(ui: &mut egui::Ui, fractions: &[f32], add: impl FnOnce(&mut [egui::Ui]) -> R) -> R {
    let rect = ui.available_rect_before_wrap();
    let gap = 10.0;
    let total = (rect.width() - gap * (fractions.len().max(1) as f32 - 1.0)).max(1.0);
    let mut x = rect.left();
    let mut cols: Vec<egui::Ui> = fractions
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let w = total * f;
            let r = egui::Rect::from_min_size(egui::pos2(x, rect.top()), egui::vec2(w, rect.height()));
            x += w + gap;
            let mut c = ui.new_child(
                egui::UiBuilder::new()
                    .id_salt(("crowntwin-column", i))
                    .max_rect(r)
                    .layout(egui::Layout::top_down(egui::Align::Min)),
            );
            c.set_clip_rect(r.intersect(ui.clip_rect()));
            c
        })
        .collect();
    let out = add(&mut cols);
    // The whole rect: the panel keeps its size whatever the columns hold.
    ui.allocate_rect(rect, egui::Sense::hover());
    out
}

/// Where a save field writes, under it: an absolute path as it is, a relative one said to be
/// under the folder the app was started from, the whole path on hover.
pub(super) fn where_it_goes(ui: &mut egui::Ui, path: &str) {
    let p = std::path::Path::new(path.trim());
    if path.trim().is_empty() {
        return;
    }
    let (text, full) = if p.is_absolute() {
        (format!("writes {}", p.display()), p.to_path_buf())
    } else {
        (
            format!("writes {} under the folder the app started in", p.display()),
            std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p)),
        )
    };
    ui.add(egui::Label::new(RichText::new(text).small().weak()).wrap())
        .on_hover_text(full.display().to_string());
}

/// Whether the live twin stopped at the scene's duration.
fn live_ended(snap: &Snapshot) -> bool {
    // The end is the step nearest the duration (`crowntwin run` rounds it so): within half a step.
    snap.source == SourceKind::Live && snap.paused && snap.t_s >= snap.duration_s - 0.5 * crate::scene::MAX_STEP_S
}

fn section(ui: &mut egui::Ui, title: &str) {
    ui.add_space(6.0);
    ui.label(RichText::new(title).strong().size(15.0));
    ui.separator();
}

impl CrownApp {
    pub(super) fn top_bar(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        ui.horizontal(|ui| {
            ui.label(RichText::new("crowntwin").strong().size(17.0));
            ui.label(RichText::new("CMC 1:7 heave compensator twin").weak());
            ui.separator();
            let mut tab = self.tab;
            ui.selectable_value(&mut tab, Tab::Live, "Live twin");
            ui.selectable_value(&mut tab, Tab::Replay, "Model vs measurement");
            self.set_tab(tab);
            ui.separator();
            if let Some(m) = &snap.mirror {
                let c = if m.link == LinkState::Connected { GREEN } else { AMBER };
                ui.label(RichText::new(format!("LIVE RIG: {}", m.link_text())).color(c).strong());
                ui.label(format!("rig t {:.2} s · {} frames", snap.t_s, m.frames));
            } else {
                let state = if live_ended(snap) {
                    RichText::new(format!("ENDED at {:.0} s", snap.duration_s))
                        .color(AMBER)
                        .strong()
                } else if snap.paused {
                    RichText::new("PAUSED").color(AMBER).strong()
                } else {
                    RichText::new("RUNNING").color(GREEN).strong()
                };
                ui.label(state).on_hover_text(if live_ended(snap) {
                    "the scene's duration_s: the twin stops there, as crowntwin run does; Reset runs it again"
                } else {
                    "the state of the twin"
                });
                ui.label(format!(
                    "t {:.2} s · {:.1}× real time (asked {:.1}×)",
                    snap.t_s, snap.realtime_factor, snap.speed
                ));
            }
            let (fm, _) = FramePerf::summary(&self.perf.intervals_ms);
            ui.label(RichText::new(format!("frame {fm:.1} ms · 3D {:.1} ms", self.viewport.last_ms)).weak());
            if snap.overruns > 0 {
                ui.label(RichText::new(format!("{} overruns", snap.overruns)).color(AMBER));
            }
            let active: Vec<&str> = AlarmKind::ALL
                .iter()
                .filter(|k| snap.alarms.is_active(**k))
                .map(|k| k.label())
                .collect();
            if !active.is_empty() {
                ui.label(
                    RichText::new(format!("ALARM: {}", active.join(", ")))
                        .color(RED)
                        .strong(),
                );
            }
        });
    }

    pub(super) fn live_controls(&mut self, ui: &mut egui::Ui, snap: &std::sync::Arc<Snapshot>) {
        self.source_section(ui, snap);
        if let Some(m) = &snap.mirror {
            self.mirror_controls(ui, m);
            return;
        }
        if self.rig.source == LiveSource::Rig {
            return;
        }
        section(ui, "Control");
        let c = &mut self.control_edit;
        egui::ComboBox::from_label("Mode")
            .selected_text(c.mode.as_str())
            .width(170.0)
            .show_ui(ui, |ui| {
                for m in Mode::ALL {
                    if ui.add(egui::Button::selectable(c.mode == m, m.label())).clicked() {
                        c.mode = m;
                    }
                }
            });
        let m = c.mode;
        ui.add_enabled_ui(m.uses_setpoint(), |ui| {
            // A mode with a loop needs a setpoint: the thesis's simulation setpoint to start from.
            let mut sp = c.setpoint_n.unwrap_or(2600.0);
            drag(ui, "Setpoint", &mut sp, 10.0, 0.0..=5000.0, " N");
            if m.uses_setpoint() {
                c.setpoint_n = Some(sp);
            }
        });
        ui.add_enabled_ui(m.uses_feedback(), |ui| {
            drag(ui, "Gain P", &mut c.p, 0.01, 0.0..=5.0, "");
            drag(ui, "Integral time Ti", &mut c.ti_s, 0.005, 0.001..=10.0, " s");
            let mut filter = c.filter == FilterKind::Chebyshev;
            if ui.checkbox(&mut filter, "Chebyshev hookload filter (5 Hz)").changed() {
                c.filter = if filter {
                    FilterKind::Chebyshev
                } else {
                    FilterKind::None
                };
            }
        });
        ui.add_enabled_ui(m.uses_feed_forward(), |ui| {
            egui::CollapsingHeader::new("Friction estimator (LuGre, FB3002)")
                .default_open(false)
                .show(ui, |ui| {
                    let e = &mut c.lugre;
                    drag(ui, "Coulomb level Fc", &mut e.fc, 1.0, 0.0..=2000.0, " N");
                    drag(ui, "Static level Fs", &mut e.fs, 1.0, 0.0..=3000.0, " N");
                    drag(ui, "Stribeck velocity vs", &mut e.vs, 1e-4, 1e-5..=0.1, " m/s");
                    drag(ui, "Bristle stiffness σ0", &mut e.sigma0, 1e4, 1e3..=1e8, " N/m");
                    drag(ui, "Bristle damping σ1", &mut e.sigma1, 10.0, 0.0..=1e5, " N·s/m");
                    drag(ui, "Viscous σ2", &mut e.sigma2, 10.0, 0.0..=1e5, " N·s/m");
                });
        });
        ui.label(
            RichText::new(format!(
                "PLC cycle {:.0} ms; {}",
                c.cycle_s * 1e3,
                c.design_model
                    .as_deref()
                    .map_or("designed on the plant's model".to_string(), |d| format!(
                        "design model {d}"
                    ))
            ))
            .weak()
            .small(),
        );
        let changed = self.control_edit != snap.control;
        if ui
            .add_enabled(changed, egui::Button::new("Apply control"))
            .on_hover_text("send mode, setpoint, gains, filter and estimator to the PLC (the scene's [controller])")
            .clicked()
        {
            self.apply_control(self.control_edit.clone());
        }
        if let Some((_, e)) = &snap.error {
            ui.label(RichText::new(e).color(RED).small());
        }
        ui.horizontal(|ui| {
            let l = ui.label("Scene file");
            ui.add(egui::TextEdit::singleline(&mut self.save_path).desired_width(ui.available_width()))
                .labelled_by(l.id);
        });
        where_it_goes(ui, &self.save_path);
        if ui
            .button("Save scene")
            .on_hover_text("write the scene as it runs (rig, wave, tuned controller): `crowntwin run` reproduces it")
            .clicked()
        {
            self.send(Command::SaveScene(self.save_path.clone().into()));
        }
        if let Some((_, n)) = &snap.note {
            ui.label(RichText::new(n).small());
        }

        section(ui, "Rig");
        ui.add(
            egui::Slider::new(&mut self.rig_edit.rig.air_pressure_bar, 2.0..=10.0)
                .step_by(0.1)
                .suffix(" bar")
                .text("Air pressure"),
        );
        ui.horizontal(|ui| {
            ui.label("Drill string");
            ui.radio_value(&mut self.rig_edit.rig.drill_string, DrillString::Steel, "steel")
                .on_hover_text("steel rod and wires, k ~ 1.3e6 N/m");
            ui.radio_value(&mut self.rig_edit.rig.drill_string, DrillString::Rubber, "rubber")
                .on_hover_text("rubber hose, k ~ 8e4 N/m");
        });
        ui.horizontal(|ui| {
            ui.label("Plant");
            ui.radio_value(&mut self.rig_edit.plant, PlantKind::Reduced, "reduced")
                .on_hover_text("the reduced model (thousands of times real time)");
            ui.radio_value(&mut self.rig_edit.plant, PlantKind::Multibody, "multibody")
                .on_hover_text("the rapier multibody twin on the same hydraulics (needs LuGre and a compliant string)");
        });
        let ramp_s = wave_ramp(&self.rig_edit.wave);
        ui.horizontal_wrapped(|ui| {
            let w = &mut self.rig_edit.wave;
            let choices = [
                ("wave 1", WaveSection::Wave1 { ramp_s }),
                ("wave 2", WaveSection::Wave2 { ramp_s }),
                ("wave 3", WaveSection::Wave3 { ramp_s }),
                (
                    "irregular",
                    WaveSection::Jonswap {
                        hs_full_m: 1.0,
                        tp_s: 10.0,
                        gamma: 3.3,
                        seed: 1,
                        components: 200,
                        ramp_s,
                    },
                ),
                ("still", WaveSection::Still),
            ];
            for (label, to) in choices {
                let is = std::mem::discriminant(&*w) == std::mem::discriminant(&to);
                if ui.radio(is, label).clicked() && !is {
                    *w = to;
                }
            }
        });
        match &mut self.rig_edit.wave {
            WaveSection::Jonswap { hs_full_m, tp_s, .. } => {
                ui.add(
                    egui::Slider::new(hs_full_m, 0.2..=2.0)
                        .suffix(" m")
                        .text("Hs (full scale)"),
                );
                ui.add(egui::Slider::new(tp_s, 5.0..=15.0).suffix(" s").text("Peak period Tp"));
            }
            WaveSection::Sine {
                amplitude_m, freq_hz, ..
            } => {
                ui.label(RichText::new(format!("scene wave: sine {amplitude_m} m {freq_hz} Hz")).small());
            }
            WaveSection::Log { path } => {
                ui.label(RichText::new(format!("scene wave: heave of {path}")).small());
            }
            _ => {}
        }
        let rig_changed = self.rig_edit != snap.setup;
        if ui
            .add_enabled(rig_changed, egui::Button::new("Apply rig settings"))
            .on_hover_text("restarts the twin with this pressure, string and wave")
            .clicked()
        {
            self.send(Command::SetRig(self.rig_edit.clone()));
        }

        section(ui, "Simulation");
        let r = ui.add(
            egui::Slider::new(&mut self.speed_edit, 0.1..=20.0)
                .logarithmic(true)
                .suffix("×")
                .text("Speed"),
        );
        if r.changed() {
            self.send(Command::SetSpeed(self.speed_edit));
        }
        let ended = live_ended(snap);
        if ended {
            ui.label(
                RichText::new(format!(
                    "The scene ended at its duration, {:.0} s (its figures are final, as crowntwin run's); Reset runs it again.",
                    snap.duration_s
                ))
                .color(AMBER),
            );
        }
        ui.horizontal(|ui| {
            let label = if snap.paused { "Run" } else { "Pause" };
            if ui
                .add_enabled(!ended, egui::Button::new(label))
                .on_disabled_hover_text("the scene ended at its duration; Reset runs it again")
                .clicked()
            {
                self.send(Command::SetPaused(!snap.paused));
            }
            if ui
                .add_enabled(!ended, egui::Button::new("Step"))
                .on_disabled_hover_text("the scene ended at its duration; Reset runs it again")
                .on_hover_text("advance by the step size")
                .clicked()
            {
                self.send(Command::Step {
                    seconds: self.step_ms * 1e-3,
                });
            }
            if ui
                .button("Reset")
                .on_hover_text("restart the twin from t = 0")
                .clicked()
            {
                self.send(Command::Reset);
            }
        });
        drag(ui, "Step size", &mut self.step_ms, 1.0, 2.0..=5000.0, " ms");

        section(ui, "Display");
        ui.add(
            egui::Slider::new(&mut self.window_s, 5.0..=120.0)
                .suffix(" s")
                .text("Trend window"),
        );
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.viewport.options.show_forces, "Force arrows");
            ui.checkbox(&mut self.viewport.options.show_hud, "HUD");
        });
        ui.label(
            RichText::new(format!(
                "{} · effects: {}",
                snap.scene,
                snap.effects.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ")
            ))
            .small()
            .weak(),
        );
    }

    fn window(&self, snap: &Snapshot) -> (f64, f64) {
        let t1 = snap.t_s.max(self.window_s.min(snap.t_s.max(1.0)));
        (t1 - self.window_s, t1)
    }

    pub(super) fn live_trends(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        let (t0, t1) = self.window(snap);
        if snap.mirror.is_some() {
            self.mirror_trends(ui, snap, (t0, t1));
            return;
        }
        if let Some(kept) = self.rig.kept.clone() {
            ui.label(
                RichText::new(format!(
                    "the rig's trends, kept when it was disconnected at rig t {:.1} s",
                    kept.t_s
                ))
                .color(AMBER),
            );
            let w = self.window(&kept);
            self.mirror_trends(ui, &kept, w);
            return;
        }
        let pts = snap.trends.since(t0);
        let follow = !snap.paused;
        let h = ((ui.available_height() - 16.0) / 4.0 - 6.0).max(60.0);
        let sp_present = pts.iter().any(|p| p.setpoint_n.is_finite());
        let mut hook = vec![Series::from_trends("WT002 hookload", colour::HOOK, &pts, |p| p.hook_n)];
        if sp_present {
            hook.push(Series::from_trends("setpoint", colour::SETPOINT, &pts, |p| {
                p.setpoint_n
            }));
        }
        let marks = self.marks.clone();
        plots::time_plot_marked(ui, "live-hook", "N", h, (t0, t1), follow, hook, None, &marks, true);
        plots::time_plot_marked(
            ui,
            "live-rack",
            "N",
            h,
            (t0, t1),
            follow,
            vec![Series::from_trends("WT001 rack force", colour::RACK, &pts, |p| {
                p.rack_n
            })],
            None,
            &marks,
            false,
        );
        plots::time_plot_marked(
            ui,
            "live-pressure",
            "bar",
            h,
            (t0, t1),
            follow,
            vec![
                Series::from_trends("PT001 air", colour::AIR, &pts, |p| p.p_air_bar),
                Series::from_trends("PT002 fluid", colour::FLUID, &pts, |p| p.p_fluid_bar),
            ],
            None,
            &marks,
            false,
        );
        plots::time_plot_marked(
            ui,
            "live-stroke",
            "m",
            h,
            (t0, t1),
            follow,
            vec![
                Series::from_trends("GT001 stroke", colour::STROKE, &pts, |p| p.stroke_m),
                Series::from_trends("heave", colour::HEAVE, &pts, |p| p.heave_m),
            ],
            None,
            &marks,
            false,
        );
    }

    pub(super) fn live_bottom(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        let (t0, _) = self.window(snap);
        let pts: Vec<TrendPoint> = snap.trends.since(t0);
        let h = ui.available_height() - 4.0;
        columns_with(ui, &[0.36, 0.30, 0.34], |cols| {
            // §6.4: hookload and friction against stroke rate.
            let mean = if pts.is_empty() {
                0.0
            } else {
                pts.iter().map(|p| p.hook_n).sum::<f64>() / pts.len() as f64
            };
            let xy = |f: &dyn Fn(&TrendPoint) -> f64| -> Vec<[f64; 2]> {
                pts.iter().map(|p| [1e3 * p.stroke_rate_mps, f(p)]).collect()
            };
            cols[0].label(RichText::new("hookload and friction vs stroke rate (window)").small());
            plots::xy_plot(
                &mut cols[0],
                "xy-hook-friction",
                h - 22.0,
                vec![
                    Series {
                        name: "hookload - mean".into(),
                        colour: colour::HOOK,
                        points: xy(&|p| p.hook_n - mean),
                    },
                    Series {
                        name: "seal friction (twin)".into(),
                        colour: colour::FRICTION,
                        points: xy(&|p| p.friction_n),
                    },
                ],
            );
            let ui = &mut cols[1];
            if let Some(m) = &snap.mirror {
                self.mirror_residuals(ui, m, &pts);
                self.alarm_column(&mut cols[2], snap);
                return;
            }
            ui.label(RichText::new("Hookload").strong());
            let hooks: Vec<f64> = pts.iter().map(|p| p.hook_n).collect();
            let (wm, wr, wmin, wmax) = crate::dsp::stats(&hooks);
            egui::Grid::new("rms-grid").num_columns(2).striped(true).show(ui, |ui| {
                let mut row = |k: &str, v: String| {
                    ui.label(RichText::new(k).small());
                    ui.label(v);
                    ui.end_row();
                };
                if hooks.is_empty() || !wm.is_finite() {
                    row("window", "no samples yet".to_string());
                } else {
                    row("window mean", format!("{wm:.0} N"));
                    row("window RMS", format!("{wr:.1} N"));
                    row("window min/max", format!("{wmin:.0}/{wmax:.0} N"));
                }
                let st = &snap.stats;
                if st.n > 0 {
                    row("mean after ramp", format!("{:.0} N", st.hook_mean_n));
                    row("RMS after ramp", format!("{:.1} N", st.hook_rms_n));
                } else {
                    row("after ramp", format!("ramp until {:.0} s", snap.ramp_s));
                }
                if st.hook_err_rms_n.is_finite() {
                    row("RMS about setpoint", format!("{:.1} N", st.hook_err_rms_n));
                }
                row("torque setpoint", format!("{:.3} Nm", snap.sample.v[ix::TORQUE_SP]));
                row(
                    "PT001/PT002",
                    format!("{:.3}/{:.3} bar", snap.sample.v[ix::P_AIR], snap.sample.v[ix::P_FLUID]),
                );
            });
            self.alarm_column(&mut cols[2], snap);
        });
    }

    fn alarm_column(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        ui.horizontal(|ui| {
            ui.label(RichText::new("Alarms").strong());
            if ui.small_button("Acknowledge").clicked() {
                self.sim.send(Command::AckAlarms);
            }
        });
        for k in AlarmKind::ALL {
            let on = snap.alarms.is_active(k);
            let text = k.label().to_string();
            ui.horizontal(|ui| {
                let c = if on { RED } else { Color32::from_gray(70) };
                let (r, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                ui.painter().circle_filled(r.center(), 5.0, c);
                ui.label(RichText::new(text).color(if on { RED } else { ui.visuals().text_color() }));
            });
        }
        egui::ScrollArea::vertical()
            .id_salt("alarm-log")
            .max_height(80.0)
            .stick_to_bottom(true)
            .show(ui, |ui| {
                for e in snap.alarms.log.iter().rev().take(20).rev() {
                    let c = if e.raised { RED } else { Color32::GRAY };
                    ui.label(
                        RichText::new(format!(
                            "{:8.2} s {} {}: {}",
                            e.t_s,
                            if e.raised { "raised" } else { "cleared" },
                            e.kind.label(),
                            e.text
                        ))
                        .color(c)
                        .small(),
                    );
                }
            });
    }

    pub(super) fn replay_controls(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        section(ui, "Rig log");
        ui.horizontal(|ui| {
            let l = ui.label("Log file");
            ui.add(
                egui::TextEdit::singleline(&mut self.bench.path)
                    .desired_width(150.0)
                    .hint_text("path to .csv or .mcap"),
            )
            .labelled_by(l.id);
            if ui.button("Open").clicked() {
                self.bench.open();
            }
        });
        if !self.bench.found.is_empty() {
            let mut pick: Option<String> = None;
            egui::ComboBox::from_label("Rig logs found")
                .selected_text("choose…")
                .width(170.0)
                .show_ui(ui, |ui| {
                    for p in &self.bench.found {
                        let name = p.display().to_string();
                        if ui.button(log_label(p)).clicked() {
                            pick = Some(name);
                        }
                    }
                });
            if let Some(p) = pick {
                self.bench.path = p;
                self.bench.open();
            }
        }
        self.also_logs_ui(ui);
        // Wrapped to the panel's width (the status bar has the running job and the last note).
        if let Some(e) = &self.bench.error {
            ui.add(egui::Label::new(RichText::new(format!("Error: {e}")).color(RED)).wrap());
        }
        if let Some(n) = &self.bench.notice {
            ui.add(egui::Label::new(RichText::new(n).small()).wrap());
        }

        section(ui, "Transport");
        let rs = snap.replay.clone();
        ui.add_enabled_ui(rs.is_some(), |ui| {
            ui.horizontal(|ui| {
                let label = if snap.paused { "Play" } else { "Pause" };
                if ui.button(label).clicked() {
                    self.send(Command::SetPaused(!snap.paused));
                }
                if ui.button("Rewind").clicked() {
                    self.send(Command::Reset);
                }
                let mut looping = rs.as_ref().is_some_and(|r| r.looping);
                if ui.checkbox(&mut looping, "Loop").changed() {
                    self.send(Command::SetLoop(looping));
                }
            });
            let r = ui.add(
                egui::Slider::new(&mut self.speed_edit, 0.1..=20.0)
                    .logarithmic(true)
                    .suffix("×")
                    .text("Speed"),
            );
            if r.changed() {
                self.send(Command::SetSpeed(self.speed_edit));
            }
            if let Some(r) = &rs {
                let mut t = r.t_s;
                let (a, b) = r.range_s;
                let resp = ui.add(
                    egui::Slider::new(&mut t, a..=b.max(a + 1e-3))
                        .suffix(" s")
                        .text("Position"),
                );
                if resp.changed() {
                    self.send(Command::Seek(t));
                }
                ui.label(RichText::new(format!("sample {} · {}", r.index, r.name)).small().weak());
            }
        });

        section(ui, "Model");
        let busy = self.bench.busy();
        ui.add_enabled_ui(self.bench.loaded.is_some() && !busy, |ui| {
            for e in EffectId::ALL {
                let mut on = self.bench.model.has(e);
                let r = ui.checkbox(&mut on, e.as_str()).on_hover_text(e.spec().physics);
                if r.changed() {
                    self.bench.set_effect(e, on);
                }
            }
            let mut only = self.bench.fit_scope == FitScope::CustomOnly;
            if ui
                .checkbox(&mut only, "Fit only the custom terms")
                .on_hover_text("free only the ticked custom terms' parameters, from their values; else the model's identifiable parameters from a guess out of the log")
                .changed()
            {
                self.bench.fit_scope = if only { FitScope::CustomOnly } else { FitScope::All };
            }
            ui.horizontal(|ui| {
                if ui
                    .button("Fit")
                    .on_hover_text("fit the model (with its ticked custom terms) to the log")
                    .clicked()
                {
                    self.bench.start_fit();
                }
                if ui
                    .button("Diagnose")
                    .on_hover_text(format!(
                        "find the effect the model is missing, starting from the ticked effects (and custom terms), on the open log{}",
                        match self.bench.also.len() {
                            0 => String::new(),
                            n => format!(" and {}", crate::identify::explain::plural(n, "more", "more")),
                        }
                    ))
                    .clicked()
                {
                    self.bench.start_diagnose();
                }
            });
            // A refusal next to the button that met it (the message is also at the top).
            if let Some(e) = self.bench.error.as_deref().filter(|e| e.contains(" refused: ")) {
                ui.label(RichText::new(e).color(RED).small());
            }
            if ui
                .button("Use this model in the live twin")
                .on_hover_text("restart the live twin with the model above")
                .clicked()
            {
                match self.bench.model_under_test() {
                    Ok(m) => self.send(Command::SetModel(Box::new(m))),
                    Err(e) => self.bench.error = Some(format!("live twin refused: {e}")),
                }
            }
        });
        section(ui, "Custom effects");
        // Writing, importing and saving terms needs no log; ticking one replays it when a log is
        // loaded.
        ui.add_enabled_ui(!busy, |ui| self.custom_effects_ui(ui));
        ui.add_space(8.0);
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.viewport.options.show_forces, "Force arrows");
            ui.checkbox(&mut self.viewport.options.show_hud, "HUD");
        });
        ui.add(
            egui::Slider::new(&mut self.window_s, 5.0..=120.0)
                .suffix(" s")
                .text("Trend window"),
        );
    }

    /// The logs *Diagnose* takes besides the open one (`crowntwin diagnose LOG LOG …`).
    fn also_logs_ui(&mut self, ui: &mut egui::Ui) {
        ui.label(RichText::new("Diagnose also on").strong());
        let mut remove = None;
        for (k, p) in self.bench.also.iter().enumerate() {
            ui.horizontal(|ui| {
                let name = p.display().to_string();
                if ui
                    .small_button("x")
                    .accessible_name(format!("remove {name} from the diagnosis"))
                    .on_hover_text("diagnose without this log")
                    .clicked()
                {
                    remove = Some(k);
                }
                ui.add(egui::Label::new(RichText::new(name).small()).truncate())
                    .on_hover_text(p.display().to_string());
            });
        }
        if let Some(k) = remove {
            self.bench.also.remove(k);
        }
        if self.bench.also.is_empty() {
            ui.label(
                RichText::new("only the open log; add more to diagnose them together")
                    .small()
                    .weak(),
            );
        }
        let mut pick: Option<String> = None;
        ui.horizontal(|ui| {
            if ui
                .button("Add the typed log")
                .on_hover_text("diagnose the log in the Log field together with the open one")
                .clicked()
            {
                pick = Some(self.bench.path.clone());
            }
            if !self.bench.found.is_empty() {
                egui::ComboBox::from_id_salt("also-found")
                    .selected_text("add one found…")
                    .width(130.0)
                    .show_ui(ui, |ui| {
                        for p in &self.bench.found {
                            if ui.button(log_label(p)).clicked() {
                                pick = Some(p.display().to_string());
                            }
                        }
                    })
                    .response
                    .accessible_name("add a log found to the diagnosis");
            }
        });
        if let Some(p) = pick {
            self.bench.add_also(&p);
        }
    }

    pub(super) fn replay_trends(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        let Some(l) = &self.bench.loaded else {
            ui.label("no log loaded");
            return;
        };
        let log = l.log.clone();
        let pred = self.bench.eval.as_ref().map(|e| e.pred.clone());
        let t = snap.t_s;
        // The window ends just after the playhead, but never before the log's first window.
        let first = log.t.first().copied().unwrap_or(0.0);
        let t1 = (t + 0.05 * self.window_s).max(first + self.window_s);
        let t0 = t1 - self.window_s;
        let a = log.t.partition_point(|&x| x < t0);
        let b = log.t.partition_point(|&x| x <= t1);
        let meas = |c: usize| -> Vec<[f64; 2]> {
            log.col(c)
                .map(|v| {
                    (a..b)
                        .filter_map(|i| Some([log.t[i], *v.get(i)?]))
                        .filter(|p| p[1].is_finite())
                        .collect()
                })
                .unwrap_or_default()
        };
        let model = |k: usize| -> Vec<[f64; 2]> {
            pred.as_ref()
                .map(|p| {
                    (a..b.min(p.len))
                        .filter_map(|i| p.out[k].get(i).map(|&y| [log.t[i], y]))
                        .collect()
                })
                .unwrap_or_default()
        };
        let s = |name: &str, colour: Color32, points: Vec<[f64; 2]>| Series {
            name: name.into(),
            colour,
            points,
        };
        let follow = !snap.paused;
        let h = ((ui.available_height() - 16.0) / 4.0 - 6.0).max(60.0);
        let ph = Some(t);
        plots::time_plot(
            ui,
            "rp-hook",
            "N",
            h,
            (t0, t1),
            follow,
            vec![
                s("WT002 measured", colour::HOOK, meas(ix::HOOK)),
                s("model", colour::MODEL, model(0)),
            ],
            ph,
        );
        let resid: Vec<[f64; 2]> = match (&pred, log.col(ix::HOOK)) {
            (Some(p), Some(m)) => (a..b.min(p.len))
                .filter_map(|i| Some([log.t[i], p.out[0].get(i)? - m.get(i)?]))
                .collect(),
            _ => Vec::new(),
        };
        plots::time_plot(
            ui,
            "rp-resid",
            "N",
            h,
            (t0, t1),
            follow,
            vec![
                s("hookload residual (model - measured)", colour::FRICTION, resid),
                s("WT001 rack force", colour::RACK, meas(ix::RACK)),
            ],
            ph,
        );
        plots::time_plot(
            ui,
            "rp-pressure",
            "bar",
            h,
            (t0, t1),
            follow,
            vec![
                s("PT001 air", colour::AIR, meas(ix::P_AIR)),
                s("PT002 fluid", colour::FLUID, meas(ix::P_FLUID)),
                s("model air", colour::MODEL, model(1)),
                s("model fluid", Color32::from_rgb(0xff, 0xe0, 0x80), model(2)),
            ],
            ph,
        );
        plots::time_plot(
            ui,
            "rp-stroke",
            "m",
            h,
            (t0, t1),
            follow,
            vec![
                s("GT001 stroke", colour::STROKE, meas(ix::STROKE)),
                s("model stroke", colour::MODEL, model(3)),
                s("heave", colour::HEAVE, meas(ix::HEAVE)),
            ],
            ph,
        );
    }

    pub(super) fn replay_bottom_empty(&mut self, ui: &mut egui::Ui) {
        ui.vertical_centered(|ui| {
            ui.add_space(20.0);
            ui.label("Open a rig log (CSV or MCAP) on the left to compare the model with the measurement.");
        });
    }

    pub(super) fn replay_bottom(&mut self, ui: &mut egui::Ui, snap: &Snapshot) {
        let h = ui.available_height() - 4.0;
        let (log, pred) = match (&self.bench.loaded, &self.bench.eval) {
            (Some(l), e) => (l.log.clone(), e.as_ref().map(|e| e.pred.clone())),
            _ => return,
        };
        columns_with(ui, &[0.25, 0.54, 0.21], |cols| {
            // Residual and measured hookload against the model's stroke rate, over the window.
            let t = snap.t_s;
            let a = log.t.partition_point(|&x| x < t - self.window_s);
            let b = log.t.partition_point(|&x| x <= t);
            let mut series = Vec::new();
            if let (Some(p), Some(m)) = (&pred, log.col(ix::HOOK)) {
                let b = b.min(p.len).min(m.len());
                let a = a.min(b);
                let mean = if b > a {
                    m[a..b].iter().sum::<f64>() / (b - a) as f64
                } else {
                    0.0
                };
                // Only the regime's samples while *Show me* is on.
                let mask = self.focus.as_ref().map(|f| f.mask.clone());
                let keep = |i: usize| mask.as_ref().is_none_or(|m| m.get(i).copied().unwrap_or(false));
                let xy = |f: &dyn Fn(usize) -> Option<f64>| -> Vec<[f64; 2]> {
                    (a..b)
                        .filter(|&i| keep(i))
                        .filter_map(|i| Some([1e3 * p.stroke_rate.get(i).copied()?, f(i)?]))
                        .collect()
                };
                series.push(Series {
                    name: "measured hookload - mean".into(),
                    colour: colour::HOOK,
                    points: xy(&|i| Some(m[i] - mean)),
                });
                series.push(Series {
                    name: "residual".into(),
                    colour: colour::FRICTION,
                    points: xy(&|i| Some(p.out[0].get(i)? - m[i])),
                });
                series.push(Series {
                    name: "model friction".into(),
                    colour: colour::MODEL,
                    points: xy(&|i| p.friction.get(i).copied()),
                });
            }
            let mut clear = false;
            match &self.focus {
                Some(f) => {
                    cols[0].horizontal(|ui| {
                        ui.label(RichText::new(format!("{}: {}", f.show.what, f.show.regime)).small())
                            .on_hover_text("only these samples are drawn");
                        clear = ui.small_button("Show all").clicked();
                    });
                }
                None => {
                    cols[0].label(RichText::new("vs model stroke rate (window)").small());
                }
            }
            if clear {
                self.focus = None;
            }
            plots::xy_plot(&mut cols[0], "xy-replay", h - 22.0, series);

            let ui = &mut cols[1];
            ui.label(RichText::new("Held-out RMS of each step").strong());
            // The channels some step has, in the units an engineer reads them in.
            const SHOWN: [(&str, &str, f64, usize); N_OUT] = [
                ("WT002", "N", 1.0, 1),
                ("PT001", "mbar", 1e3, 1),
                ("PT002", "mbar", 1e3, 1),
                ("GT001", "mm", 1e3, 2),
                ("WT003", "N", 1.0, 1),
            ];
            let small = |t: String| RichText::new(t).small();
            let present: Vec<usize> = (0..N_OUT)
                .filter(|&k| self.bench.history.iter().any(|s| s.rms[k].is_finite()))
                .collect();
            egui::ScrollArea::both()
                .id_salt("rms-history")
                .max_height(h - 24.0)
                .stick_to_bottom(true)
                .show(ui, |ui| {
                    egui::Grid::new("rms-history-grid")
                        .striped(true)
                        .spacing([5.0, 2.0])
                        .num_columns(3 + present.len())
                        .show(ui, |ui| {
                            // The label last: numbers stay in view, a long label runs on.
                            ui.label(small("#".into()));
                            ui.label(small("step".into()))
                                .on_hover_text("what changed: + / - a ticked effect or term, edited, fit");
                            for &k in &present {
                                let (name, unit, _, _) = SHOWN[k];
                                ui.label(small(format!("{name}\n{unit}")).color(plots::HISTORY_COLOURS[k]))
                                    .on_hover_text(out_name(k));
                            }
                            ui.label(small("cost".into()));
                            ui.end_row();
                            for (i, s) in self.bench.history.iter().enumerate() {
                                ui.label(small(format!("{}", i + 1)));
                                let mut model: Vec<&str> = s.effects.iter().map(|e| e.as_str()).collect();
                                model.extend(s.custom.iter().map(|c| c.as_str()));
                                // Cut to its column (the whole label and the model on hover).
                                ui.allocate_ui_with_layout(
                                    egui::vec2(80.0, 14.0),
                                    egui::Layout::left_to_right(egui::Align::Center),
                                    |ui| ui.add(egui::Label::new(small(s.label.clone())).truncate()),
                                )
                                .inner
                                .on_hover_text(format!(
                                    "{}\nmodel: {}",
                                    s.label,
                                    model.join(", ")
                                ));
                                for &k in &present {
                                    let (_, _, f, d) = SHOWN[k];
                                    let v = s.rms[k] * f;
                                    ui.label(small(if v.is_finite() {
                                        format!("{v:.d$}")
                                    } else {
                                        "–".into()
                                    }));
                                }
                                ui.label(small(format!("{:.2}", s.cost)));
                                ui.end_row();
                            }
                        });
                });
            let ui = &mut cols[2];
            plots::history_plot(ui, (h * 0.55).max(60.0), &self.bench.history);
            if let Some(d) = &self.bench.diagnosis {
                use crate::identify::explain::{NOT_ENOUGH_DATA, names};
                let verdict = match (d.can_tell(), d.verdict.missing.is_empty()) {
                    (true, true) => "nothing missing from the vocabulary".to_string(),
                    (true, false) => format!("missing: {}", names(&d.verdict.missing)),
                    (false, true) => format!("missing: {NOT_ENOUGH_DATA}"),
                    (false, false) => format!("missing: {NOT_ENOUGH_DATA} (found: {})", names(&d.verdict.missing)),
                };
                ui.label(RichText::new(verdict).strong());
                if d.unexplained_untold() {
                    ui.label(
                        RichText::new(format!("unexplained: {NOT_ENOUGH_DATA} whether structure remains")).small(),
                    );
                } else if let Some(u) = &d.verdict.unexplained {
                    ui.label(RichText::new(format!("unexplained: {}", u.verdict())).small());
                }
                if ui.small_button("Diagnosis evidence").clicked() {
                    self.centre = super::Centre::Evidence;
                }
            } else if let Some(f) = &self.bench.fit {
                egui::ScrollArea::vertical().id_salt("fit-estimates").show(ui, |ui| {
                    for e in f.estimates.iter().take(12) {
                        let text = RichText::new(format!(
                            "{} = {} ± {} {}{}",
                            e.name,
                            crate::identify::explain::num(e.value),
                            crate::identify::explain::num(e.std_err),
                            crate::identify::explain::unit_text(&e.unit),
                            if e.at_bound { " (on its bound)" } else { "" }
                        ))
                        .small();
                        let l = ui.label(if e.at_bound { text.color(Color32::from_rgb(0xff, 0x9f, 0x40)) } else { text });
                        if e.at_bound {
                            l.on_hover_text("the fit stopped on this parameter's bound: the log does not pin it, or the bound is wrong");
                        }
                    }
                    for w in &f.warnings {
                        ui.label(RichText::new(format!("warning: {w}")).small().color(Color32::from_rgb(0xff, 0x9f, 0x40)));
                    }
                });
            }
        });
        if snap.source != SourceKind::Replay {
            ui.label("replay not running");
        }
    }
}

/// The start-up ramp of a wave section, s (10 s for the ones without).
fn wave_ramp(w: &WaveSection) -> f64 {
    match w {
        WaveSection::Wave1 { ramp_s }
        | WaveSection::Wave2 { ramp_s }
        | WaveSection::Wave3 { ramp_s }
        | WaveSection::Sine { ramp_s, .. }
        | WaveSection::Jonswap { ramp_s, .. } => *ramp_s,
        WaveSection::Still | WaveSection::Log { .. } => 10.0,
    }
}

/// A found log as the pickers list it: its folder and file name (`demo_hysteresis/run.csv`).
fn log_label(p: &std::path::Path) -> String {
    let name = |q: Option<&std::ffi::OsStr>| q.map(|f| f.to_string_lossy().to_string()).unwrap_or_default();
    format!(
        "{}/{}",
        name(p.parent().and_then(|d| d.file_name())),
        name(p.file_name())
    )
}
