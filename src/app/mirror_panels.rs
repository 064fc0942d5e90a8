//! The live rig's panels: bridge source, counters, model residuals, recording, and the guarded
//! write path with its confirmation dialog.

use super::plots::{self, Series, colour};
use super::{CrownApp, LiveSource};
use crate::bridge::Mode;
use crate::bridge::run::MAX_TORQUE_SP_NM;
use crate::identify::replay::{N_OUT, out_name};
use crate::runtime::mirror::{LinkState, MirrorStatus, RigWrite, WriteRequest};
use crate::runtime::thread::{Command, Snapshot};
use crate::runtime::trends::{AlarmKind, TrendPoint};
use eframe::egui::{self, Color32, RichText};
use std::sync::Arc;

const RED: Color32 = Color32::from_rgb(0xff, 0x50, 0x40);
const AMBER: Color32 = Color32::from_rgb(0xff, 0xb0, 0x20);
const GREEN: Color32 = Color32::from_rgb(0x40, 0xd0, 0x60);

/// Units of the residual channels ([`crate::identify::replay::OUT_CHANNELS`] order).
const RESIDUAL_UNITS: [&str; N_OUT] = ["N", "bar", "bar", "m", "N"];

/// The colour of a link state.
fn link_colour(l: &LinkState) -> Color32 {
    match l {
        LinkState::Connected => GREEN,
        LinkState::Connecting | LinkState::Reconnecting | LinkState::Ended => AMBER,
        LinkState::Failed(_) => RED,
    }
}

/// Whether the twin shows an alarm (any of the HMI's alarms).
pub(super) fn twin_alarm(snap: &Snapshot) -> bool {
    AlarmKind::ALL.iter().any(|k| snap.alarms.is_active(*k))
}

fn section(ui: &mut egui::Ui, title: &str) {
    ui.add_space(6.0);
    ui.label(RichText::new(title).strong().size(15.0));
    ui.separator();
}

impl CrownApp {
    /// Keeps the arming guard on the latest rig frame and the twin's alarms.
    pub(super) fn observe_rig(&mut self, snap: &Snapshot) {
        if let Some(f) = snap.mirror.as_ref().and_then(|m| m.last_frame) {
            self.rig.guard.observe(&f);
        }
        self.rig.guard.set_twin_alarm(twin_alarm(snap));
    }

    /// The operator asks for a write: refused now (not armed, an alarm, no rig), or the
    /// confirmation dialog opens. The write buttons call it; so can a test, where a disabled
    /// button cannot be clicked.
    pub fn request_write(&mut self, w: RigWrite) {
        let snap = self.snap.clone();
        self.observe_rig(&snap);
        let connected = snap.mirror.as_ref().is_some_and(|m| m.link == LinkState::Connected);
        let verdict = self.rig.guard.ready().map_err(|e| e.to_string()).and_then(|()| {
            if connected {
                Ok(())
            } else {
                Err("write refused: the rig is not connected".to_string())
            }
        });
        match verdict {
            Ok(()) => {
                self.rig.confirming = Some(w);
                self.rig.note = None;
            }
            Err(e) => self.rig.note = Some(e),
        }
    }

    /// The confirmation dialog of a pending write.
    pub(super) fn confirm_dialog(&mut self, ui: &mut egui::Ui) {
        let Some(w) = self.rig.confirming else { return };
        let mut answer = None;
        egui::Modal::new(egui::Id::unique("crowntwin-confirm-write")).show(ui.ctx(), |ui| {
            ui.label(RichText::new("Write to the rig?").strong().size(16.0));
            ui.label(format!("{} will be sent to the PLC.", w.describe()));
            ui.horizontal(|ui| {
                if ui.button("Confirm write").clicked() {
                    answer = Some(true);
                }
                if ui.button("Cancel").clicked() {
                    answer = Some(false);
                }
            });
        });
        let Some(yes) = answer else { return };
        self.rig.confirming = None;
        if !yes {
            self.rig.note = Some(format!("{} cancelled", w.describe()));
            return;
        }
        // The dialog only requests: the bridge's writer decides when the write leaves (armed
        // then, this confirmation fresh, no alarm) and reports the outcome in the snapshot.
        self.send(Command::WriteRig(WriteRequest {
            write: w,
            confirmed_at: std::time::Instant::now(),
        }));
        self.rig.note = Some(format!("{} requested", w.describe()));
    }

    /// Twin or rig, and the bridge config to connect with.
    pub(super) fn source_section(&mut self, ui: &mut egui::Ui, snap: &Arc<Snapshot>) {
        section(ui, "Source");
        ui.horizontal(|ui| {
            let mut src = self.rig.source;
            ui.radio_value(&mut src, LiveSource::Twin, "twin")
                .on_hover_text("the simulated rig");
            ui.radio_value(&mut src, LiveSource::Rig, "rig (bridge)")
                .on_hover_text("the live rig through the bridge, the model beside it");
            if src != self.rig.source {
                self.rig.source = src;
                if src == LiveSource::Twin && snap.mirror.is_some() {
                    self.disconnect(snap);
                }
            }
        });
        if let Some(k) = &self.rig.kept {
            // What happened and what happens next, where the operator is looking.
            let rig_t = k.t_s;
            ui.add(
                egui::Label::new(
                    RichText::new(format!(
                        "Disconnected from the rig at rig t {rig_t:.1} s: the trends show its last {:.0} s, kept. The live twin restarted on {} from t = 0; Connect mirrors the rig again.",
                        self.window_s,
                        snap.scene
                    ))
                    .color(AMBER)
                    .small(),
                )
                .wrap(),
            );
            if ui
                .button("Clear the rig's trends")
                .on_hover_text("show the twin's trends again")
                .clicked()
            {
                self.rig.kept = None;
            }
        }
        if self.rig.source == LiveSource::Twin {
            return;
        }
        ui.horizontal(|ui| {
            let l = ui.label("Bridge config");
            ui.add(
                egui::TextEdit::singleline(&mut self.rig.config)
                    .desired_width(150.0)
                    .hint_text("scenes/bridge/*.toml"),
            )
            .labelled_by(l.id);
        });
        ui.horizontal(|ui| {
            if ui
                .button("Connect")
                .on_hover_text("open the bridge source (UDP, OPC UA or replay)")
                .clicked()
            {
                self.rig.kept = None;
                self.send(Command::Connect(self.rig.config.clone().into()));
            }
            if ui
                .add_enabled(snap.mirror.is_some(), egui::Button::new("Disconnect"))
                .on_hover_text("stop mirroring: the rig's trends stay on screen, the live twin restarts on its scene")
                .on_disabled_hover_text("not connected to a rig")
                .clicked()
            {
                self.disconnect(snap);
            }
        });
        if let Some((_, e)) = &snap.error {
            ui.label(RichText::new(e).color(RED).small());
        }
    }

    /// Stops mirroring the rig: its last snapshot (trends, counters) is kept on screen, the
    /// simulation goes back to the live twin.
    pub fn disconnect(&mut self, snap: &Arc<Snapshot>) {
        if snap.mirror.is_some() {
            self.rig.kept = Some(snap.clone());
        }
        self.send(Command::GoLive);
        self.rig.source = LiveSource::Twin;
    }

    /// The mirrored rig's state, counters, model, recording and writes.
    pub(super) fn mirror_controls(&mut self, ui: &mut egui::Ui, m: &MirrorStatus) {
        section(ui, "Live rig");
        ui.label(
            RichText::new(format!("Link: {}", m.link_text()))
                .color(link_colour(&m.link))
                .strong(),
        );
        if !m.source.is_empty() {
            ui.label(RichText::new(&m.source).small().weak());
        }
        let s = &m.stats;
        egui::Grid::new("bridge-counters")
            .num_columns(2)
            .striped(true)
            .show(ui, |ui| {
                let mut row = |k: &str, v: String| {
                    ui.label(RichText::new(k).small());
                    ui.label(v);
                    ui.end_row();
                };
                row("received", format!("{}", s.received));
                row("lost", format!("{}", s.missing));
                row("duplicated", format!("{}", s.duplicates));
                row("out of order", format!("{}", s.out_of_order));
                row("late", format!("{}", s.late));
                row("malformed", format!("{}", s.malformed));
                row("peer timeouts", format!("{}", s.peer_timeouts));
                row("reconnects", format!("{}", s.reconnects));
                row("clock offset", crate::bridge::clock_offset_words(s.clock_offset_us));
                row("frames shown", format!("{}", m.frames));
                if let Some(f) = &m.last_frame {
                    row("rig mode", f.mode.as_str().to_string());
                    row("rig alarms", format!("{:#010x}", f.alarms));
                }
            });

        section(ui, "Model beside the rig");
        let state = match (m.model_started, m.model_diverged, m.model_t_s) {
            (_, true, _) => RichText::new("model diverged (restart it)").color(RED),
            (true, false, Some(t)) => RichText::new(format!(
                "model at {t:.2} s ({:.0} ms behind the rig)",
                1e3 * (m.last_frame.map_or(t, |f| f.t_s) - t)
            )),
            _ => RichText::new("model waits for the first 0.3 s of data"),
        };
        ui.label(state);
        egui::Grid::new("residual-rms")
            .num_columns(3)
            .striped(true)
            .show(ui, |ui| {
                ui.label(RichText::new("residual").small());
                ui.label(RichText::new("RMS").small());
                ui.label(RichText::new("samples").small());
                ui.end_row();
                for (k, r) in m.residuals.iter().enumerate() {
                    ui.label(RichText::new(out_name(k)).small());
                    ui.label(if r.n > 0 && r.rms.is_finite() {
                        format!("{:.4} {}", r.rms, RESIDUAL_UNITS[k])
                    } else {
                        "–".to_string()
                    });
                    ui.label(format!("{}", r.n));
                    ui.end_row();
                }
            });
        if ui
            .button("Restart model")
            .on_hover_text("start the model again from the next samples' equilibrium")
            .clicked()
        {
            self.send(Command::Reset);
        }

        section(ui, "Recording");
        ui.horizontal(|ui| {
            let l = ui.label("Recording file");
            ui.add(egui::TextEdit::singleline(&mut self.rig.record_path).desired_width(ui.available_width()))
                .labelled_by(l.id);
        });
        super::panels::where_it_goes(ui, &self.rig.record_path);
        match &m.recording {
            Some((path, n)) => {
                ui.label(format!("recording {n} frames to {path}"));
                if ui.button("Stop recording").clicked() {
                    self.send(Command::StopRecording);
                }
            }
            None => {
                if ui
                    .button("Record")
                    .on_hover_text("record every frame to MCAP")
                    .clicked()
                {
                    self.send(Command::StartRecording(self.rig.record_path.clone().into()));
                }
            }
        }
        if let Some(n) = &m.record_note {
            ui.label(RichText::new(n).small());
        }

        section(ui, "Write to the rig");
        let guard_text = if self.rig.guard.armed() {
            RichText::new("armed (--arm): each write is confirmed, refused under an alarm").color(AMBER)
        } else {
            RichText::new("read-only: start with --arm to write").weak()
        };
        ui.label(guard_text.small());
        if !m.writable {
            ui.label(
                RichText::new("this source has no write path (OPC UA has)")
                    .small()
                    .weak(),
            );
        }
        // Read-only (no --arm): the writes cannot act, and say why. Armed, a write is
        // requested and the guard decides (an alarm, no link: refused with the reason beside).
        let blocked: Option<&str> =
            (!self.rig.guard.armed()).then_some("read-only: start crowntwin gui with --arm to write to the rig");
        ui.horizontal(|ui| {
            let l = ui.label("Torque setpoint");
            ui.add(
                egui::DragValue::new(&mut self.rig.setpoint_nm)
                    .speed(0.005)
                    .range(-MAX_TORQUE_SP_NM..=MAX_TORQUE_SP_NM)
                    .suffix(" Nm")
                    .max_decimals(3),
            )
            .labelled_by(l.id);
            if ui
                .add_enabled(blocked.is_none(), egui::Button::new("Write setpoint"))
                .on_disabled_hover_text(blocked.unwrap_or_default())
                .on_hover_text("write the torque setpoint to the PLC (asks for confirmation)")
                .clicked()
            {
                self.request_write(RigWrite::Setpoint(self.rig.setpoint_nm));
            }
        });
        ui.horizontal(|ui| {
            for mode in [Mode::Follow, Mode::Fb, Mode::Ff, Mode::Ffb] {
                ui.radio_value(&mut self.rig.mode, mode, mode.as_str());
            }
            if ui
                .add_enabled(blocked.is_none(), egui::Button::new("Write mode"))
                .on_disabled_hover_text(blocked.unwrap_or_default())
                .on_hover_text("write the mode to the PLC (asks for confirmation)")
                .clicked()
            {
                self.request_write(RigWrite::Mode(self.rig.mode));
            }
        });
        if let Some(n) = &self.rig.note {
            ui.label(RichText::new(n).small());
        }
        if let Some(n) = &m.write_note {
            ui.label(RichText::new(format!("bridge: {n}")).small());
        }
    }

    /// Measured against the model, and the residuals, over the trend window.
    pub(super) fn mirror_trends(&mut self, ui: &mut egui::Ui, snap: &Snapshot, (t0, t1): (f64, f64)) {
        let pts = snap.trends.since(t0);
        let h = ((ui.available_height() - 16.0) / 4.0 - 6.0).max(60.0);
        let ser = |name: &str, c: Color32, f: &dyn Fn(&TrendPoint) -> f64| Series::from_trends(name, c, &pts, f);
        plots::time_plot(
            ui,
            "mirror-hook",
            "N",
            h,
            (t0, t1),
            true,
            vec![
                ser("WT002 hookload", colour::HOOK, &|p| p.hook_n),
                ser("model", colour::MODEL, &|p| p.model[0]),
            ],
            None,
        );
        plots::time_plot(
            ui,
            "mirror-resid",
            "N",
            h,
            (t0, t1),
            true,
            vec![
                ser("hookload residual (model - measured)", colour::FRICTION, &|p| {
                    p.model[0] - p.hook_n
                }),
                ser("WT001 rack force", colour::RACK, &|p| p.rack_n),
            ],
            None,
        );
        plots::time_plot(
            ui,
            "mirror-pressure",
            "bar",
            h,
            (t0, t1),
            true,
            vec![
                ser("PT001 air", colour::AIR, &|p| p.p_air_bar),
                ser("PT002 fluid", colour::FLUID, &|p| p.p_fluid_bar),
                ser("model air", colour::MODEL, &|p| p.model[1]),
                ser("model fluid", Color32::from_rgb(0xff, 0xe0, 0x80), &|p| p.model[2]),
            ],
            None,
        );
        plots::time_plot(
            ui,
            "mirror-stroke",
            "m",
            h,
            (t0, t1),
            true,
            vec![
                ser("GT001 stroke", colour::STROKE, &|p| p.stroke_m),
                ser("model stroke", colour::MODEL, &|p| p.model[3]),
                ser("heave", colour::HEAVE, &|p| p.heave_m),
            ],
            None,
        );
    }

    /// Residual RMS over the window beside the running figures.
    pub(super) fn mirror_residuals(&self, ui: &mut egui::Ui, m: &MirrorStatus, pts: &[TrendPoint]) {
        ui.label(RichText::new("Residuals (model - measured)").strong());
        // The first four outputs of OUT_CHANNELS (WT003 is not trended).
        let measured = |p: &TrendPoint| [p.hook_n, p.p_air_bar, p.p_fluid_bar, p.stroke_m];
        egui::Grid::new("mirror-rms")
            .num_columns(3)
            .striped(true)
            .show(ui, |ui| {
                ui.label(RichText::new("channel").small());
                ui.label(RichText::new("window RMS").small());
                ui.label(RichText::new("since start").small());
                ui.end_row();
                for k in 0..4 {
                    let r: Vec<f64> = pts
                        .iter()
                        .map(|p| p.model[k] - measured(p)[k])
                        .filter(|r| r.is_finite())
                        .collect();
                    let w = (!r.is_empty()).then(|| (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt());
                    let shown = |v: Option<f64>| match v.filter(|v| v.is_finite()) {
                        Some(v) => format!("{v:.4} {}", RESIDUAL_UNITS[k]),
                        None => "no samples yet".to_string(),
                    };
                    ui.label(RichText::new(out_name(k)).small());
                    ui.label(shown(w));
                    ui.label(shown((m.residuals[k].n > 0).then_some(m.residuals[k].rms)));
                    ui.end_row();
                }
            });
    }
}
