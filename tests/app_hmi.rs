//! The real HMI, driven by accessibility labels with egui_kittest, its clock mocked: commands
//! reach the simulation thread, a bad log shows an error, and two small image snapshots
//! (`tests/snapshots/`, `UPDATE_SNAPSHOTS=1 cargo test` to renew).

#![cfg(feature = "gui")]

use crowntwin::app::{AppConfig, CrownApp, Tab};
use crowntwin::control::Mode;
use crowntwin::data::channels::ix;
use crowntwin::runtime::clock::ManualClock;
use crowntwin::runtime::source::SourceKind;
use crowntwin::runtime::thread::Snapshot;
use crowntwin::scene::{Scene, WaveSection};
use crowntwin::sim::drive::{Drive, DriveParams};
use egui_kittest::kittest::Queryable;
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
    h.get_by_label("Pause").click();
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
    h.get_by_label("Apply control").click();
    let s = settle(&mut h);
    assert_eq!(s.control.mode, Mode::Ff);
    h.get_by_label("Step").click();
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
    h.get_by_label("wave 2").click();
    h.run_steps(2);
    h.get_by_label("Apply rig settings").click();
    let s = settle(&mut h);
    assert_eq!(s.setup.rig.air_pressure_bar, 7.0);
    assert!(matches!(s.setup.wave, WaveSection::Wave2 { .. }), "{:?}", s.setup.wave);
    assert_eq!(s.t_s, 0.0, "the twin restarted");
    // PT001 reads the new setting at rest (gauge, bar; transmitter noise 3 mbar).
    h.get_by_label("Step").click();
    let s = settle(&mut h);
    assert!(
        (s.sample.v[ix::P_AIR] - 7.0).abs() < 0.02,
        "PT001 {}",
        s.sample.v[ix::P_AIR]
    );

    // Run on to a picture with some motion, then pause for a still image.
    h.get_by_label("Run").click();
    settle(&mut h);
    clock.advance(Duration::from_secs(2));
    settle(&mut h);
    h.get_by_label("Pause").click();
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
    assert!(h.query_by_label_contains("Error:").is_some(), "the error is shown");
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
    h.get_by_label("Fit").click();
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
