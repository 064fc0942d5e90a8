//! The real HMI, driven by accessibility labels with egui_kittest, its clock mocked: commands
//! reach the simulation thread, a bad log shows an error, the Workbench's fit and save keep
//! the command line's rules (a diverging start refused, the starting model file never written
//! over), and two small image snapshots (`tests/snapshots/`, `UPDATE_SNAPSHOTS=1 cargo test` to
//! renew).

#![cfg(feature = "gui")]

use crowntwin::app::{AppConfig, CrownApp, Tab};
use crowntwin::clock::ManualClock;
use crowntwin::control::Mode;
use crowntwin::data::channels::ix;
use crowntwin::runtime::source::SourceKind;
use crowntwin::runtime::thread::Snapshot;
use crowntwin::scene::{Scene, WaveSection};
use crowntwin::sim::drive::{Drive, DriveParams};
use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::{Harness, SnapshotOptions};
use std::sync::Arc;
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(120);

fn scene(toml: Option<&str>) -> Scene {
    let r = match toml {
        Some(t) => Scene::parse(t, "test scene", None),
        None => Scene::default_scene(),
    };
    r.unwrap_or_else(|e| panic!("{e}"))
}

/// The tolerance of the image snapshots, in one place: software rasterisers (lavapipe, llvmpipe)
/// agree to the bit; a few hundred anti-aliased edge pixels may differ elsewhere.
fn snapshot_options() -> SnapshotOptions {
    SnapshotOptions::new().threshold(0.6).max_failed_pixels(400)
}

fn harness<'a>(app: CrownApp, rs: eframe::egui_wgpu::RenderState, size: [f32; 2]) -> Harness<'a, CrownApp> {
    Harness::builder()
        .with_size(size)
        .with_pixels_per_point(1.0)
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(|ui, app: &mut CrownApp| app.ui(ui), app)
}

fn render_state() -> eframe::egui_wgpu::RenderState {
    egui_kittest::wgpu::create_render_state(
        egui_kittest::wgpu::default_wgpu_setup(),
        eframe::egui_wgpu::RendererOptions::PREDICTABLE,
    )
}

fn app(scene: &Scene, clock: ManualClock, rs: Option<eframe::egui_wgpu::RenderState>, speed: f64) -> CrownApp {
    let mut cfg = AppConfig::new(rs);
    cfg.clock = clock.shared();
    cfg.max_lag = None;
    cfg.speed = speed;
    cfg.log_dirs = vec![];
    CrownApp::new(scene, cfg).unwrap_or_else(|e| panic!("{e}"))
}

/// Frames, then wait until the simulation has applied what the frames sent.
fn settle(h: &mut Harness<'_, CrownApp>) -> Arc<Snapshot> {
    h.run_steps(2);
    let s = h.state_mut().sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    h.run_steps(2);
    s
}

/// Clicks the widget labelled `label` through accesskit: the left panel's lower controls sit
/// under the status bar in a 600 px window until scrolled to.
fn press(h: &mut Harness<'_, CrownApp>, label: &str) {
    h.get_by_label(label).click_accesskit();
}

#[test]
fn hmi_commands_reach_the_simulation() {
    let clock = ManualClock::new();
    let rs = render_state();
    let mut h = harness(
        app(&scene(None), clock.clone(), Some(rs.clone()), 10.0),
        rs,
        [1024.0, 600.0],
    );
    // 2 s at 10× real time.
    clock.advance(Duration::from_secs(2));
    let s = settle(&mut h);
    assert!((s.t_s - 20.0).abs() < 1e-9 && !s.paused);

    // Pause.
    press(&mut h, "Pause");
    let s = settle(&mut h);
    assert!(s.paused, "Pause reached the simulation");
    clock.advance(Duration::from_secs(1));
    let s = settle(&mut h);
    assert!((s.t_s - 20.0).abs() < 1e-9, "paused: time stands at {}", s.t_s);

    // Mode: pick the friction feed-forward, apply, step: the PLC runs it every cycle, and the
    // torque setpoint in the samples is the program's plus the drive's friction compensation
    // (docs/rig.md §4), as the rig logs it.
    h.get_by_label("Mode").click();
    h.run_steps(2);
    h.get_by_label(Mode::Ff.label()).click();
    h.run_steps(2);
    press(&mut h, "Apply control");
    let s = settle(&mut h);
    assert_eq!(s.control.mode, Mode::Ff);
    // The change is marked on the trends where it took effect, named.
    let marks = &h.state().marks;
    assert_eq!(marks.len(), 1, "{marks:?}");
    assert!((marks[0].t_s - 20.0).abs() < 1e-9, "{marks:?}");
    assert!(marks[0].label.starts_with("mode follow -> ff"), "{marks:?}");
    press(&mut h, "Step");
    let s = settle(&mut h);
    assert!((s.t_s - 20.02).abs() < 1e-9, "one 20 ms step: t = {}", s.t_s);
    assert!(
        s.controller.active && s.controller.ff_n != 0.0,
        "the feed-forward runs in the PLC cycle: {:?}",
        s.controller
    );
    let compensation = Drive::new(DriveParams::default(), 0.0).compensation_nm(s.sample.v[ix::SPEED]);
    assert_eq!(
        s.sample.v[ix::TORQUE_SP],
        s.controller.torque_sp_nm + compensation,
        "the logged torque setpoint carries the drive's friction compensation"
    );

    // Air pressure and wave, then apply: the twin restarts at the new setting.
    h.get_by_role_and_label(eframe::egui::accesskit::Role::Slider, "Air pressure")
        .set_value_accesskit(7.0);
    h.run_steps(2);
    press(&mut h, "wave 2");
    h.run_steps(2);
    press(&mut h, "Apply rig settings");
    let s = settle(&mut h);
    assert_eq!(s.setup.rig.air_pressure_bar, 7.0);
    assert!(matches!(s.setup.wave, WaveSection::Wave2 { .. }), "{:?}", s.setup.wave);
    assert_eq!(s.t_s, 0.0, "the twin restarted");
    assert!(h.state().marks.is_empty(), "the marks went with the old run");
    // PT001 reads the new setting at rest (gauge, bar; transmitter noise 3 mbar).
    press(&mut h, "Step");
    let s = settle(&mut h);
    assert!(
        (s.sample.v[ix::P_AIR] - 7.0).abs() < 0.02,
        "PT001 {}",
        s.sample.v[ix::P_AIR]
    );

    // Run on to a picture with some motion, then pause for a still image.
    press(&mut h, "Run");
    settle(&mut h);
    clock.advance(Duration::from_secs(2));
    settle(&mut h);
    press(&mut h, "Pause");
    let s = settle(&mut h);
    assert!(s.paused && (s.t_s - 20.02).abs() < 1e-9, "t = {}", s.t_s);
    h.remove_cursor();
    h.run_steps(1);
    h.snapshot_options("app_live", &snapshot_options());
}

#[test]
fn model_vs_measurement_opens_a_log_and_reports_a_bad_one() {
    // A fixed relative folder (ignored by git): the paths are shown on screen, so they must
    // not change between runs for the image snapshot.
    let dir = std::path::Path::new("out/test-app-hmi");
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{e}"));
    // A short synthetic rig log from the library's own headless run.
    let sc = scene(Some(
        "[scene]\nname = \"short\"\nduration_s = 24.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave2\"\nramp_s = 4.0\n[control]\nmode = \"follow\"\n",
    ));
    let out = crowntwin::runtime::run_scene(&sc, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let good = dir.join("short.csv");
    out.log.write_csv(&good).unwrap_or_else(|e| panic!("{e}"));
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "this is not a rig log\n1,2,3\n").unwrap_or_else(|e| panic!("{e}"));

    let clock = ManualClock::new();
    let rs = render_state();
    let mut h = harness(
        app(&scene(None), clock.clone(), Some(rs.clone()), 1.0),
        rs,
        [1024.0, 600.0],
    );
    h.run_steps(1);
    h.get_by_label("Model vs measurement").click();
    h.run_steps(2);
    assert_eq!(h.state().tab, Tab::Replay);

    // A bad file: an error on screen, no panic.
    h.get_by_label("Log file")
        .set_text_value_accesskit(&bad.display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    wait_for(&mut h, |a| a.bench.error.is_some());
    assert!(
        h.query_all_by_label_contains("Error:").next().is_some(),
        "the error is shown (beside the log and in the status bar)"
    );
    let missing = dir.join("missing.mcap");
    h.get_by_label("Log file")
        .set_text_value_accesskit(&missing.display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    wait_for(&mut h, |a| {
        a.bench.error.as_deref().is_some_and(|e| e.contains("missing.mcap"))
    });

    // A good one: loaded, replayed through the model, its RMS in the history.
    h.get_by_label("Log file")
        .set_text_value_accesskit(&good.display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    wait_for(&mut h, |a| a.bench.eval.is_some());
    let s = settle(&mut h);
    assert_eq!(s.source, SourceKind::Replay);
    let hist = &h.state().bench.history;
    assert_eq!(hist.len(), 1);
    // The log is the thesis model's own output: replaying the same model leaves little more
    // than the load cell's noise (4.5 N RMS) and the logger's resolution in the hookload.
    assert!(hist[0].rms[0] < 20.0, "held-out hookload RMS {} N", hist[0].rms[0]);

    // Transport: seek, play at 1×, the playhead moves with the mocked clock.
    h.get_by_role_and_label(eframe::egui::accesskit::Role::Slider, "Position")
        .set_value_accesskit(12.0);
    let s = settle(&mut h);
    let t = s.replay.as_ref().map_or(f64::NAN, |r| r.t_s);
    assert!((t - 12.0).abs() < 1e-9, "seek: {t}");
    h.get_by_label("Play").click();
    settle(&mut h);
    clock.advance(Duration::from_millis(1500));
    settle(&mut h);
    h.get_by_label("Pause").click();
    let s = settle(&mut h);
    let t = s.replay.as_ref().map_or(f64::NAN, |r| r.t_s);
    assert!((t - 13.5).abs() < 1e-9, "played 1.5 s: {t}");

    // Tick an effect off: the model is replayed again and the history grows.
    h.get_by_label("string_compliance").click();
    wait_for(&mut h, |a| a.bench.history.len() == 2);
    let hist = &h.state().bench.history;
    assert!(
        !hist[1]
            .effects
            .contains(&crowntwin::sim::effects::EffectId::StringCompliance)
    );
    h.remove_cursor();
    h.run_steps(1);
    h.snapshot_options("app_replay", &snapshot_options());
}

/// Frames until `done` holds for the app (background jobs run on real threads).
fn wait_for(h: &mut Harness<'_, CrownApp>, done: impl Fn(&CrownApp) -> bool) {
    let deadline = Instant::now() + LONG;
    while !done(h.state()) {
        assert!(
            Instant::now() < deadline,
            "timed out; error: {:?}",
            h.state().bench.error
        );
        h.run_steps(1);
        std::thread::sleep(Duration::from_millis(5));
    }
    h.run_steps(2);
}

#[test]
fn fit_runs_in_the_background_and_adds_a_step_to_the_history() {
    let dir = std::path::Path::new("out/test-app-fit");
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{e}"));
    let sc = scene(Some(
        "[scene]\nname = \"fit\"\nduration_s = 20.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave2\"\nramp_s = 4.0\n[control]\nmode = \"follow\"\n",
    ));
    let out = crowntwin::runtime::run_scene(&sc, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let log = dir.join("fit.csv");
    out.log.write_csv(&log).unwrap_or_else(|e| panic!("{e}"));
    let clock = ManualClock::new();
    // No renderer: the 3D view shows why, and no image is taken.
    let mut h = Harness::builder()
        .with_size([1024.0, 600.0])
        .build_ui_state(|ui, app: &mut CrownApp| app.ui(ui), app(&sc, clock, None, 1.0));
    h.run_steps(1);
    h.get_by_label("Model vs measurement").click();
    h.run_steps(1);
    h.get_by_label("Log file")
        .set_text_value_accesskit(&log.display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    wait_for(&mut h, |a| a.bench.history.len() == 1);
    let before = h.state().bench.history[0].clone();
    press(&mut h, "Fit");
    h.run_steps(1);
    assert!(
        h.state().bench.busy(),
        "the fit runs in the background while the UI draws"
    );
    wait_for(&mut h, |a| a.bench.fit.is_some());
    let hist = &h.state().bench.history;
    assert_eq!(hist.len(), 2);
    assert_eq!(hist[1].label, "fit");
    // The log came from the same model structure: after the fit the held-out hookload error
    // is at the floor of replaying a 15 ms PLC log (the load cell's 4.5 N RMS noise plus the
    // rack-force spikes at reversals that 15 ms sampling of WT001 does not resolve), and no
    // worse than before the fit.
    assert!(
        hist[1].rms[0] < 12.0 && hist[1].rms[0] <= 1.02 * before.rms[0],
        "held-out hookload RMS {} N after the fit, {} N before",
        hist[1].rms[0],
        before.rms[0]
    );
    assert!(
        hist[1].cost < before.cost,
        "the fit lowers the held-out cost: {} -> {}",
        before.cost,
        hist[1].cost
    );
}

/// A diagnosis with the demo's figures (two rounds, lugre added, a structured residual that no
/// term outside the vocabulary removes), built by hand so the evidence view's image depends on
/// nothing but the view.
fn demo_diagnosis() -> crowntwin::identify::diagnose::Diagnosis {
    use crowntwin::identify::diagnose::*;
    use crowntwin::identify::discover::{Tried, Unexplained};
    use crowntwin::identify::shape::{Shape, ShapeAxis};
    use crowntwin::identify::structure::{ChannelStructure, Group, GroupTest, Map, Structure};
    use crowntwin::sim::effects::EffectId as E;
    let rms = |h: f64, pa: f64, pf: f64| -> ChannelRms {
        [("pt001_air_bar", pa), ("pt002_fluid_bar", pf), ("wt002_hook_N", h)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect()
    };
    let cand = |e: E, replaces: Vec<E>, cost: f64, gain: f64, cg: f64, t: f64, h: f64| Candidate {
        effect: e,
        replaces,
        heldout_rms: rms(h, 0.0034, 0.0063),
        heldout_cost: cost,
        gain,
        channel_gain: cg,
        t_stat: t,
        significant: t >= T_CRIT && (gain >= MIN_RELATIVE_GAIN || cg >= MIN_RELATIVE_GAIN),
        params: Default::default(),
    };
    let start = vec![E::CoulombFriction, E::ViscousFriction, E::Orifice];
    let after = vec![E::Lugre, E::ViscousFriction, E::Orifice];
    let r1 = Round {
        effects: start.clone(),
        heldout_rms: rms(33.6, 0.0034, 0.0063),
        heldout_cost: 25.0,
        candidates: vec![
            cand(E::Lugre, vec![E::CoulombFriction], 17.7, 0.29, 0.08, 4.0, 25.9),
            cand(E::Stribeck, vec![], 23.9, 0.044, 0.023, 1.2, 32.5),
        ],
    };
    let r2 = Round {
        effects: after.clone(),
        heldout_rms: rms(15.5, 0.0031, 0.0055),
        heldout_cost: 4.2,
        candidates: vec![cand(E::AccumulatorFriction, vec![], 4.19, 0.004, 0.058, 0.9, 15.6)],
    };
    let metric = |name: &str, before: f64, after: f64| SignatureMetric {
        name: name.into(),
        before,
        after,
        removed: 1.0 - after / before,
    };
    let map = |k: f64| Map {
        stroke_edges: vec![0.40, 0.45, 0.50, 0.55],
        rate_edges: vec![-0.1, -0.03, 0.0, 0.03, 0.1],
        mean: vec![
            vec![1.3 * k, 0.4 * k, -0.2 * k, -1.2 * k],
            vec![1.0 * k, 0.1 * k, f64::NAN, -0.9 * k],
            vec![0.6 * k, 0.0, -0.1 * k, -0.5 * k],
        ],
    };
    let structure = Structure {
        significant: true,
        channels: vec![ChannelStructure {
            channel: "pt002_fluid_bar".into(),
            rms: 1.1,
            groups: vec![GroupTest {
                group: Group::StrokeRate,
                t: 5.5,
                gain: 0.54,
                significant: true,
                cells: vec![],
            }],
        }],
        signature: "pt002_fluid_bar: residual RMS 1.1× the noise floor follows the stroke rate".into(),
        blocks: 12,
    };
    let model = crowntwin::sim::model::Model::new("demo", &after).unwrap_or_else(|e| panic!("{e}"));
    Diagnosis {
        start_effects: start,
        baseline: Baseline {
            heldout_rms: rms(33.6, 0.0034, 0.0063),
            heldout_cost: 25.0,
        },
        candidates: r1.candidates.clone(),
        rounds: vec![r1, r2],
        evidence: vec![Evidence {
            effect: E::Lugre,
            signature: "a loop in friction against velocity near zero speed".into(),
            metrics: vec![
                metric("friction-level residual (residual·sign v), mean |N|", 1.275, 0.514),
                metric("hookload residual near reversal (|v| < 2 cm/s), RMS N", 50.2, 22.2),
            ],
        }],
        verdict: Verdict {
            missing: vec![E::Lugre],
            final_effects: after,
            final_heldout_rms: rms(15.5, 0.0031, 0.0055),
            final_heldout_cost: 4.2,
            // Twelve held-out blocks of similar cost: a test with the power to see an effect.
            power: crowntwin::identify::evidence::Power::of(
                &[4.0, 4.4, 3.9, 4.1, 4.3, 4.0, 4.2, 4.5, 3.8, 4.1, 4.4, 4.0],
                &rms(15.5, 0.0031, 0.0055),
            ),
            unexplained: Some(Unexplained {
                significant: false,
                structured: true,
                signature: structure.signature.clone(),
                proposal: None,
                terms: vec![],
                model_toml: None,
                tried: vec![Tried {
                    step: 1,
                    name: "rack_dead_zone".into(),
                    kind: "force".into(),
                    screened_gain: 0.05,
                    gain: None,
                    t_stat: None,
                    significant: false,
                }],
                // A learned damping on extension only, the logs never at the fastest
                // retraction: the curve breaks there instead of extrapolating.
                shapes: vec![{
                    let v: Vec<f64> = (0..9).map(|i| -0.2 + 0.05 * i as f64).collect();
                    let visited: Vec<bool> = (0..9).map(|i| i > 0).collect();
                    let on = |i: usize, x: f64| visited[i].then_some(x);
                    Shape {
                        term: "learned_f_v".into(),
                        kind: "force".into(),
                        channel: None,
                        quantity: "force on the crown block, up +".into(),
                        unit: "N".into(),
                        axes: vec![ShapeAxis {
                            state: "v".into(),
                            label: "stroke rate (extending +)".into(),
                            unit: "m/s".into(),
                            points: v.clone(),
                        }],
                        value: v.iter().enumerate().map(|(i, x)| on(i, -1000.0 * x.max(0.0))).collect(),
                        band: (0..9).map(|i| on(i, 12.0)).collect(),
                        visited,
                        words: "opposes extension only, about 1000 N per m/s; retraction about 0".into(),
                        gain: 0.31,
                        t_stat: 5.2,
                        significant: true,
                    }
                }],
                summary: "structured, but no term outside the vocabulary removes it on held-out data".into(),
                structure,
                map: Some(("pt002_fluid_bar".into(), map(1.0))),
                map_after: Some(map(0.4)),
                model: None,
                fit: None,
                preds: None,
            }),
        },
        final_fit: crowntwin::identify::fit::FitResult {
            model: model.clone(),
            estimates: vec![],
            correlation: vec![],
            train_cost: 1.0,
            iterations: 7,
            warnings: vec![],
        },
        wall_seconds: 6.5,
        models: (model.clone(), model),
    }
}

#[test]
fn the_evidence_view_shows_each_round_and_its_show_me_names_the_regime() {
    use crowntwin::app::evidence::{Asked, evidence_ui};
    use crowntwin::identify::explain::{NEAR_REVERSAL_MPS, Regime};
    let d = demo_diagnosis();
    // The history rows name what each step added and why.
    let steps = d.steps();
    assert_eq!(steps.len(), 2);
    assert!(steps[0].label.contains("fitted start"), "{}", steps[0].label);
    assert_eq!(
        steps[1].label,
        "diagnose round 1: + lugre (replacing coulomb_friction), gain 29 %, t 4.0"
    );
    assert!(
        (steps[1].heldout_rms["wt002_hook_N"] - 15.5).abs() < 1e-12,
        "after round 1: round 2's start"
    );
    // The CLI's text is the same library text.
    let text = d.to_string();
    assert!(
        text.contains("→ nothing added; the best candidate, accumulator_friction, is not real"),
        "{text}"
    );
    assert!(
        text.contains("hookload residual near reversal (|v| < 2 cm/s), RMS N: 50.20 → 22.20 (56 % removed)"),
        "{text}"
    );

    let rs = render_state();
    let mut h = Harness::builder()
        .with_size([760.0, 900.0])
        .with_pixels_per_point(1.0)
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(
            |ui, asked: &mut Option<Asked>| {
                if let Some(s) = evidence_ui(ui, &d) {
                    *asked = Some(s);
                }
            },
            None,
        );
    h.run_steps(2);
    assert!(h.query_by_label_contains("Missing: lugre").is_some());
    assert!(h.query_by_label_contains("Round 2: nothing added").is_some());
    assert!(
        h.query_by_label_contains("structured, but no term outside the vocabulary removes it")
            .is_some()
    );
    assert!(
        h.query_by_label_contains("learned_f_v (force term): opposes extension only")
            .is_some(),
        "the learned shape is said"
    );
    h.get_all_by_label("Show me")
        .next()
        .unwrap_or_else(|| panic!("no Show me"))
        .click();
    h.run_steps(1);
    assert_eq!(
        match h.state() {
            Some(Asked::Show(s)) => Some(s.regime),
            _ => None,
        },
        Some(Regime::Moving(NEAR_REVERSAL_MPS)),
        "lugre's evidence is the friction level while sliding"
    );
    h.remove_cursor();
    h.run_steps(1);
    h.snapshot_options("app_evidence", &snapshot_options());
}

/// The demo diagnosis with an alarm outside the vocabulary and no compact term: the learned
/// function of stroke and stroke rate proposed as a table term (its model file in
/// `model_toml`), the logs never at the fastest retraction in the upper stroke.
fn table_diagnosis() -> (crowntwin::identify::diagnose::Diagnosis, String) {
    use crowntwin::identify::discover::Proposal;
    use crowntwin::identify::shape::{Shape, ShapeAxis};
    let mut d = demo_diagnosis();
    let (s, v): ([f64; 3], [f64; 5]) = ([0.40, 0.48, 0.56], [-0.1, -0.05, 0.0, 0.05, 0.1]);
    // Unvisited: the fastest retraction at the two upper strokes.
    let visited: Vec<bool> = (0..15).map(|k| !(k / 5 >= 1 && k % 5 == 0)).collect();
    let truth = |i: usize, j: usize| -800.0 * v[j].max(0.0) * (1.0 + s[i]);
    let values: Vec<f64> = (0..15).map(|k| (truth(k / 5, k % 5) * 10.0).round() / 10.0).collect();
    let rows: Vec<String> = values.chunks(5).map(|r| format!("{r:?}")).collect();
    let term = format!(
        "[[custom]]\nname = \"learned_f_sv\"\nkind = \"force\"\ndescription = \"learned over s and v\"\n[custom.table]\nover = [\"s\", \"v\"]\nunit = \"N\"\ngrid = {{ s = {s:?}, v = {v:?} }}\nvalues = [{}]\n",
        rows.join(", ")
    );
    let base = crowntwin::sim::model::Model::new("demo", &d.verdict.final_effects).unwrap_or_else(|e| panic!("{e}"));
    let with = crowntwin::sim::model::Model::parse(&format!("{}\n{term}", base.to_toml()), "test")
        .unwrap_or_else(|e| panic!("{e}"));
    let model_toml = with.to_toml();
    let u = d
        .verdict
        .unexplained
        .as_mut()
        .unwrap_or_else(|| panic!("no unexplained"));
    u.significant = true;
    u.summary = "structure beyond what the vocabulary leaves; no compact term found for it, the learned function is proposed as a table term".into();
    u.terms = vec![Proposal {
        kind: "force".into(),
        name: "learned_f_sv".into(),
        channel: None,
        expression: with.custom[0].expression.clone(),
        description: "learned over s and v".into(),
        params: Default::default(),
        std_err: Default::default(),
        heldout_rms: d.verdict.final_heldout_rms.clone(),
        heldout_cost: 3.0,
        gain: 0.28,
        channel_gain: 0.2,
        t_stat: 4.4,
        toml: term.clone(),
    }];
    u.model_toml = Some(model_toml.clone());
    u.shapes = vec![Shape {
        term: "learned_f_sv".into(),
        kind: "force".into(),
        channel: None,
        quantity: "force on the crown block, up +".into(),
        unit: "N".into(),
        axes: vec![
            ShapeAxis {
                state: "s".into(),
                label: "stroke".into(),
                unit: "m".into(),
                points: s.to_vec(),
            },
            ShapeAxis {
                state: "v".into(),
                label: "stroke rate (extending +)".into(),
                unit: "m/s".into(),
                points: v.to_vec(),
            },
        ],
        value: (0..15).map(|k| visited[k].then_some(values[k])).collect(),
        band: (0..15).map(|k| visited[k].then_some(6.0)).collect(),
        visited,
        words: "opposes extension only, growing with the stroke".into(),
        gain: 0.28,
        t_stat: 4.4,
        significant: true,
    }];
    (d, model_toml)
}

#[test]
fn a_proposed_table_term_is_drawn_as_a_map_and_accepted_into_the_working_model() {
    use crowntwin::app::evidence::{Asked, evidence_ui};
    use crowntwin::app::workbench::{Workbench, load};
    let (d, model_toml) = table_diagnosis();
    let rs = render_state();
    let shown = d.clone();
    let mut h = Harness::builder()
        .with_size([900.0, 1300.0])
        .with_pixels_per_point(1.0)
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(
            move |ui, asked: &mut Option<Asked>| {
                if let Some(s) = evidence_ui(ui, &shown) {
                    *asked = Some(s);
                }
            },
            None,
        );
    h.run_steps(2);
    assert!(
        h.query_by_label_contains("something outside the vocabulary is missing; proposed learned_f_sv")
            .is_some()
    );
    assert!(
        h.query_by_label_contains("map over s × v").is_some(),
        "the 2-D shape has its map"
    );
    h.get_by_label("Accept").click();
    h.run_steps(1);
    assert_eq!(h.state().as_ref(), Some(&Asked::Accept));
    h.remove_cursor();
    h.run_steps(1);
    h.snapshot_options("app_evidence_table", &snapshot_options());

    // Too few held-out blocks: the verdict says it cannot tell, in words, where it is shown.
    let mut thin = demo_diagnosis();
    thin.verdict.power = crowntwin::identify::evidence::Power::of(&[4.0, 9.0], &thin.verdict.final_heldout_rms);
    if let Some(u) = thin.verdict.unexplained.as_mut() {
        u.structured = false;
    }
    let mut h = Harness::builder()
        .with_size([760.0, 600.0])
        .with_pixels_per_point(1.0)
        .build_ui(move |ui| {
            evidence_ui(ui, &thin);
        });
    h.run_steps(2);
    assert!(
        h.query_by_label_contains("Missing: not enough data to tell (found: lugre)")
            .is_some()
    );
    assert!(
        h.query_by_label_contains("the test could not see a missing effect of any size")
            .is_some()
    );
    assert!(
        h.query_by_label_contains("Unexplained: not enough data to tell whether structure remains")
            .is_some()
    );

    // Accept: the proposal's model file becomes the working model, its table term ticked, a
    // history row names it, and Fit can start at once.
    let dir = std::path::Path::new("out/test-app-hmi-accept");
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{e}"));
    let sc = scene(Some(
        "[scene]\nname = \"short\"\nduration_s = 24.0\n[rig]\nair_pressure_bar = 6.0\n[wave]\nkind = \"wave2\"\nramp_s = 4.0\n[control]\nmode = \"follow\"\n",
    ));
    let out = crowntwin::runtime::run_scene(&sc, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let log = dir.join("short.csv");
    out.log.write_csv(&log).unwrap_or_else(|e| panic!("{e}"));
    let mut bench = Workbench::new(d.models.1.clone(), &[]);
    bench.loaded = Some(load(&log).unwrap_or_else(|e| panic!("{e}")));
    bench.diagnosis = Some(Arc::new(d));
    bench.accept_proposal();
    assert_eq!(bench.error, None);
    let t = bench
        .editor
        .terms
        .iter()
        .find(|t| t.name == "learned_f_sv")
        .unwrap_or_else(|| panic!("the term is in the editor"));
    assert!(t.included && t.is_table(), "ticked, as a table term");
    let under_test = bench.model_under_test().unwrap_or_else(|e| panic!("{e}"));
    let expected = crowntwin::sim::model::Model::parse(&model_toml, "expected").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        under_test.to_toml(),
        expected.to_toml(),
        "the model under test is the proposal's"
    );
    let deadline = Instant::now() + LONG;
    while bench.history.is_empty() {
        assert!(Instant::now() < deadline, "no replay row; error {:?}", bench.error);
        bench.poll();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(bench.history[0].label, "accept learned_f_sv (table) from the diagnosis");
    assert_eq!(bench.history[0].custom, vec!["learned_f_sv".to_string()]);
    // An edit of a grid value reaches the model; a value outside the table's grid is refused.
    let k = bench
        .editor
        .terms
        .iter()
        .position(|t| t.name == "learned_f_sv")
        .unwrap_or_else(|| panic!("no term"));
    bench.editor.terms[k].params[0].value = "-12.5".into();
    let m = bench.model_under_test().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.custom[0].params[0].value, -12.5);
    bench.editor.terms[k].params[0].name = "not_a_point".into();
    let e = bench.model_under_test().err().unwrap_or_default();
    assert!(e.contains("not a grid point"), "{e}");
    bench.editor.terms[k].params[0].name = m.custom[0].params[0].name.clone();
    bench.start_fit();
    assert_eq!(bench.error, None);
    assert!(bench.busy(), "Fit starts at once on the accepted model");
    bench.cancel();
    while bench.busy() {
        assert!(Instant::now() < deadline, "the fit did not stop");
        bench.poll();
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The README's diagnosis demo done in the HMI as a user does it — both demo logs (one open,
/// one added to the diagnosis), the README's start set ticked, *Diagnose* pressed, frames drawn
/// at the app's own pace while the job runs — and by the command line's use case on the same
/// logs: the same verdict. Prints both wall times (docs/hmi.md quotes them). Ignored: it
/// diagnoses twice (about 30 s on two cores); run it with
/// `cargo test --release --test app_hmi -- --ignored --nocapture hmi_diagnosis`.
/// The process's CPU time (user + system), s, from /proc (Linux; None elsewhere): beside the
/// wall time it tells the work done from the waiting on a loaded machine.
fn cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux this runs on.
    Some(ticks / 100.0)
}

#[test]
#[ignore]
fn hmi_diagnosis_of_the_readme_demo_matches_the_cli() {
    use crowntwin::identify::diagnose::DiagnoseOptions;
    use crowntwin::identify::usecase;
    use crowntwin::sim::effects::EffectId;
    let dir = std::path::Path::new("../shared/data/diagnosis/demo_hysteresis");
    let logs = [dir.join("run_wave2_6bar.csv"), dir.join("run_wave3_6bar.csv")];
    let start = "coulomb_friction,viscous_friction,orifice,equalizer,string_compliance";
    let ids = crowntwin::sim::effects::parse_list(start).unwrap_or_else(|e| panic!("{e}"));

    // The HMI, on the wall clock, the renderer the tests use.
    let rs = render_state();
    let mut cfg = AppConfig::new(Some(rs.clone()));
    cfg.log_dirs = vec![];
    let mut h = harness(
        CrownApp::new(&scene(None), cfg).unwrap_or_else(|e| panic!("{e}")),
        rs,
        [1280.0, 720.0],
    );
    h.run_steps(1);
    h.get_by_label("Model vs measurement").click();
    h.run_steps(1);
    h.get_by_label("Log file")
        .set_text_value_accesskit(&logs[0].display().to_string());
    h.run_steps(1);
    h.get_by_label("Open").click();
    wait_for(&mut h, |a| a.bench.eval.is_some());
    h.state_mut().bench.add_also(&logs[1].display().to_string());
    // As a user does it: untick what is not in the start set (lugre), then tick what is
    // (coulomb_friction; the two frictions exclude each other).
    for want in [false, true] {
        for e in EffectId::ALL {
            if ids.contains(&e) == want && h.state().bench.model.has(e) != want {
                h.state_mut().bench.set_effect(e, want);
            }
        }
    }
    assert_eq!(h.state().bench.error, None);
    wait_for(&mut h, |a| !a.bench.running().iter().any(|r| r.title == "replay"));
    assert_eq!(h.state().bench.model.effect_ids(), ids, "the README's start set");
    let (t0, c0) = (Instant::now(), cpu_s());
    h.get_by_label("Diagnose").click_accesskit();
    h.run_steps(1);
    assert!(
        h.state().bench.busy(),
        "the diagnosis runs: {:?}",
        h.state().bench.error
    );
    while h.state().bench.busy() {
        assert!(t0.elapsed() < Duration::from_secs(600), "the diagnosis did not end");
        // The app's pace while a job runs with the replay paused: four frames a second.
        std::thread::sleep(Duration::from_millis(250));
        h.run_steps(1);
    }
    let hmi_s = t0.elapsed().as_secs_f64();
    let hmi_cpu = cpu_s().zip(c0).map(|(b, a)| b - a);
    let hmi = h
        .state()
        .bench
        .diagnosis
        .clone()
        .unwrap_or_else(|| panic!("no diagnosis: {:?}", h.state().bench.error));

    // The command line's use case (what `crowntwin diagnose LOG LOG --effects …` calls).
    let (t0, c0) = (Instant::now(), cpu_s());
    let cli = usecase::diagnose_files(&logs, start, None, &DiagnoseOptions::default(), &|_| {}, None, false)
        .unwrap_or_else(|e| panic!("{e}"))
        .diagnosis;
    let cli_s = t0.elapsed().as_secs_f64();
    let cli_cpu = cpu_s().zip(c0).map(|(b, a)| b - a);
    let cpu = |c: Option<f64>| c.map_or("unknown".into(), |c| format!("{c:.1} s"));
    println!(
        "README demo diagnosis: HMI wall {hmi_s:.1} s (library {:.1} s), CPU {}; CLI use case wall {cli_s:.1} s (library {:.1} s), CPU {}",
        hmi.wall_seconds,
        cpu(hmi_cpu),
        cli.wall_seconds,
        cpu(cli_cpu)
    );
    assert_eq!(hmi.verdict.missing, cli.verdict.missing);
    assert_eq!(hmi.verdict.final_effects, cli.verdict.final_effects);
    for (k, v) in &cli.verdict.final_heldout_rms {
        let w = hmi.verdict.final_heldout_rms[k];
        assert!((w - v).abs() <= 1e-9 * v.abs().max(1.0), "{k}: HMI {w} vs CLI {v}");
    }
}

#[test]
fn the_twin_ends_at_the_scene_duration_with_the_figures_of_crowntwin_run() {
    // The thesis's ffb case cut to 30 s: the HMI's twin runs it to its end and stops there,
    // and its figures are those `crowntwin run` prints for the same scene.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut sc = Scene::load(&root.join("scenes/thesis/ffb_wave3_6bar_steel.toml")).unwrap_or_else(|e| panic!("{e}"));
    sc.file.scene.duration_s = 30.0;
    let run = crowntwin::runtime::run_scene(&sc, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let clock = ManualClock::new();
    let rs = render_state();
    let mut h = harness(app(&sc, clock.clone(), Some(rs.clone()), 20.0), rs, [1024.0, 600.0]);
    // 2 s at 20× would be 40 s: the twin stops at 30 s.
    clock.advance(Duration::from_secs(2));
    let s = settle(&mut h);
    assert!(
        s.paused && (s.t_s - 30.0).abs() < 1e-9,
        "t {} paused {}",
        s.t_s,
        s.paused
    );
    assert!(h.query_by_label_contains("ENDED at 30 s").is_some());
    assert!(
        h.get_by_label("Run").accesskit_node().is_disabled(),
        "Run cannot go past the end"
    );
    let want = run.summary.hookload_rms_setpoint_n.unwrap_or(f64::NAN);
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    assert!(
        rel(s.stats.hook_err_rms_n, want) < 1e-9,
        "RMS about the setpoint: HMI {} vs run {want}",
        s.stats.hook_err_rms_n
    );
    assert!(rel(s.stats.hook_rms_n, run.summary.hookload_rms_n) < 1e-9);
    assert!(rel(s.stats.hook_mean_n, run.summary.hookload_mean_n) < 1e-9);
    // A step past the end does nothing; Reset runs the scene again from 0.
    press(&mut h, "Reset");
    let s = settle(&mut h);
    assert!(s.t_s < 1.0, "reset: t {}", s.t_s);
}

/// The Workbench's fit obeys `crowntwin fit`'s rules on a start that diverges: the thesis
/// model with a custom force that is finite until 1.5 s into the log and the log of a
/// logarithm of a negative after (docs/rig.md §6: a term that goes non-finite stops the
/// plant). The command line refuses (an error exit, the divergence named, no fitted file, the
/// starting model file untouched); the Workbench's *Fit* on the same model and log is refused
/// too, saying why, its working model unchanged. A save through the HMI never replaces the
/// starting model file (the output rule without `--force`).
#[test]
fn the_workbench_fit_refuses_a_diverging_start_as_the_cli_does_and_never_saves_over_the_start() {
    use crowntwin::app::workbench::{Workbench, load};
    use crowntwin::sim::model::Model;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let log = root.join("../shared/data/rig/may/follow_wave2_6bar_steel.csv");
    let thesis = std::fs::read_to_string(root.join("scenes/models/thesis.toml")).unwrap_or_else(|e| panic!("{e}"));
    let start = d.path().join("start.toml");
    let text = format!(
        "{thesis}\n[[custom]]\nname = \"bad_force\"\nkind = \"force\"\nexpression = \"1[N] * ln(1.5 - t / 1[s])\"\n"
    );
    std::fs::write(&start, &text).unwrap_or_else(|e| panic!("{e}"));
    let before = std::fs::read(&start).unwrap_or_else(|e| panic!("{e}"));

    // The command line.
    let fitted = d.path().join("fitted.toml");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_crowntwin"))
        .arg("fit")
        .arg(&log)
        .arg("--model")
        .arg(&start)
        .arg("--out")
        .arg(&fitted)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let cli_err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        o.status.code().is_some_and(|c| c != 0 && c != 101),
        "the CLI refuses, without a panic: {o:?}"
    );
    assert!(
        cli_err.contains("diverge") && cli_err.contains("bad_force"),
        "{cli_err}"
    );
    assert!(!fitted.exists(), "no fitted model is written");
    assert_eq!(
        std::fs::read(&start).ok(),
        Some(before.clone()),
        "the start file is untouched"
    );

    // The Workbench, on the same model and log.
    let model = Model::load(&start).unwrap_or_else(|e| panic!("{e}"));
    let mut bench = Workbench::new(model.clone(), &[]);
    bench.loaded = Some(load(&log).unwrap_or_else(|e| panic!("{e}")));
    bench.start_fit();
    assert_eq!(bench.error, None);
    assert!(bench.busy(), "the fit starts");
    let deadline = Instant::now() + LONG;
    while bench.busy() {
        assert!(Instant::now() < deadline, "the fit did not end");
        bench.poll();
        std::thread::sleep(Duration::from_millis(5));
    }
    let hmi_err = bench.error.clone().unwrap_or_default();
    assert!(
        hmi_err.starts_with("Fit refused") && hmi_err.contains("diverge") && hmi_err.contains("bad_force"),
        "the HMI refuses, naming the cause: {hmi_err:?} (the CLI said {cli_err:?})"
    );
    // The same cause, word for word: the term, the time and the state where it failed.
    let cause = cli_err
        .split_once("custom effect")
        .map(|(_, c)| c.trim_end())
        .unwrap_or_else(|| panic!("the CLI names the term: {cli_err}"));
    assert!(hmi_err.contains(cause), "HMI {hmi_err:?} vs CLI {cli_err:?}");
    assert!(bench.fit.is_none(), "no fit is kept");
    assert_eq!(bench.model.to_toml(), model.to_toml(), "the working model is unchanged");

    // A save onto the starting model file is refused and leaves it as it was; a new file is
    // written with the working model, and a second save there is refused too.
    bench.save_path = start.display().to_string();
    bench.save_model();
    let e = bench.error.clone().unwrap_or_default();
    assert!(e.contains("exists"), "{e:?}");
    assert_eq!(std::fs::read(&start).ok(), Some(before), "the start file is untouched");
    let saved = d.path().join("saved.toml");
    bench.save_path = saved.display().to_string();
    bench.save_model();
    assert_eq!(bench.error, None);
    let back = Model::load(&saved).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        back.to_toml(),
        model.to_toml(),
        "the saved file holds the working model"
    );
    let first = std::fs::read(&saved).unwrap_or_else(|e| panic!("{e}"));
    bench.save_model();
    assert!(
        bench.error.as_deref().is_some_and(|e| e.contains("exists")),
        "{:?}",
        bench.error
    );
    assert_eq!(std::fs::read(&saved).ok(), Some(first));
}
