//! The custom-effects editor of *Model vs measurement* (docs/custom-effects.md), driven through
//! the real HMI by accessible names with egui_kittest, its clock mocked: a term is written (the
//! expression pasted), a bad expression shows the library's error with its column and Fit is
//! refused; the good term, ticked and fitted on a log made with it hidden, brings the held-out
//! hookload error down to the load cell's noise and finds the drag's amplitude; *Save model*
//! writes a file the CLI's loader reads back to the bit.

#![cfg(feature = "gui")]

mod common;
use common::{root, thesis};
use crowntwin::app::{AppConfig, CrownApp, Tab};
use crowntwin::clock::ManualClock;
use crowntwin::scene::Scene;
use crowntwin::sim::model::Model;
use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(600);

/// The scored rod of `tests/custom_effects.rs`: a drag of amplitude `a` (N, opposing the stroke
/// rate: −smooth_sign(v), docs/rig.md §3 up +) on a Gaussian stretch of the stroke around 0.55 m.
const DRAG: &str = "-a * smooth_sign(v, 1[mm/s]) * exp(-((s - s0) / w)^2)";
const TRUE_A: f64 = 120.0;

/// A 90 s follow-mode log of wave 2 at 6 bar made by the thesis model plus the scored rod
/// (120 N): the rig the app's thesis model does not know.
fn log_with_hidden_drag(dir: &std::path::Path) -> std::path::PathBuf {
    let term = format!(
        "[[custom]]\nname = \"scored_rod\"\nkind = \"force\"\nexpression = \"{DRAG}\"\n[custom.params]\na = {{ value = {TRUE_A}, unit = \"N\" }}\ns0 = \"0.55 m\"\nw = \"40 mm\"\n"
    );
    let truth = Model::parse(&format!("{}\n{term}", thesis().to_toml()), "truth").unwrap_or_else(|e| panic!("{e}"));
    let text = "[scene]\nname = 'scored'\nduration_s = 90\n[rig]\nair_pressure_bar = 6\ndrill_string = 'model'\n[wave]\nkind = 'wave2'\n[controller]\nmode = 'follow'\n[sensors]\nseed = 7\n";
    let mut scene = Scene::parse(text, "scored", Some(&root().join("scenes"))).unwrap_or_else(|e| panic!("{e}"));
    scene.model = truth;
    let log = crowntwin::headless::try_run(&scene, |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .log;
    let path = dir.join("scored_rod.csv");
    log.write_csv(&path).unwrap_or_else(|e| panic!("{e}"));
    path
}

/// Frames until `done` holds for the app (background jobs run on real threads).
fn wait_for(h: &mut Harness<'_, CrownApp>, what: &str, done: impl Fn(&CrownApp) -> bool) {
    let deadline = Instant::now() + LONG;
    while !done(h.state()) {
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}; error: {:?}",
            h.state().bench.error
        );
        h.run_steps(1);
        std::thread::sleep(Duration::from_millis(5));
    }
    h.run_steps(2);
}

fn set(h: &mut Harness<'_, CrownApp>, label: &str, text: &str) {
    h.get_by_label(label).set_text_value_accesskit(text);
    h.run_steps(2);
}

#[test]
fn write_a_term_tick_it_fit_it_and_see_the_step() {
    let dir = std::path::Path::new("out/test-app-custom");
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{e}"));
    let log = log_with_hidden_drag(dir);

    // The app on the thesis model (no custom term), on the software renderer for one image.
    let rs = egui_kittest::wgpu::create_render_state(
        egui_kittest::wgpu::default_wgpu_setup(),
        eframe::egui_wgpu::RendererOptions::PREDICTABLE,
    );
    let mut cfg = AppConfig::new(Some(rs.clone()));
    cfg.clock = ManualClock::new().shared();
    cfg.max_lag = None;
    cfg.log_dirs = vec![];
    let scene = Scene::default_scene().unwrap_or_else(|e| panic!("{e}"));
    let app = CrownApp::new(&scene, cfg).unwrap_or_else(|e| panic!("{e}"));
    let mut h = Harness::builder()
        .with_size([1024.0, 700.0])
        .with_pixels_per_point(1.0)
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(|ui, app: &mut CrownApp| app.ui(ui), app);
    h.run_steps(1);
    h.get_by_label("Model vs measurement").click();
    h.run_steps(1);
    assert_eq!(h.state().tab, Tab::Replay);
    set(&mut h, "Log file", &log.display().to_string());
    h.get_by_label("Open").click();
    wait_for(&mut h, "the first replay", |a| a.bench.history.len() == 1);
    let base = h.state().bench.history[0].clone();

    // Write the term: name, the expression pasted (with a typo), three parameters. The shape
    // (centre, width) is pinned by equal bounds: only the amplitude is fitted.
    h.get_by_label("Add term").click_accesskit();
    h.run_steps(2);
    set(&mut h, "term_1 name", "scored_rod");
    let typo = DRAG.replace("(v,", "(vel,");
    let expr = h.get_by_label("scored_rod expression");
    expr.set_text_value_accesskit("");
    expr.focus();
    h.run_steps(2);
    h.event(egui::Event::Paste(typo.clone()));
    h.run_steps(2);
    assert_eq!(
        h.state().bench.editor.terms[0].expression,
        typo,
        "the paste lands in the box"
    );
    for (k, (name, value, unit, min, max)) in [
        ("a", "0", "N", "-500", "500"),
        ("s0", "0.55", "m", "0.55", "0.55"),
        ("w", "40", "mm", "40", "40"),
    ]
    .into_iter()
    .enumerate()
    {
        h.get_by_label("add a parameter to scored_rod").click_accesskit();
        h.run_steps(2);
        set(&mut h, &format!("scored_rod parameter #{} name", k + 1), name);
        for (field, v) in [("value", value), ("unit", unit), ("min", min), ("max", max)] {
            set(&mut h, &format!("scored_rod.{name} {field}"), v);
        }
    }

    // The library's error, live under the box, with the column of the unknown name.
    let column = typo.find("vel").map(|i| i + 1).unwrap_or(0);
    let node = h.get_by_label_contains("unknown variable 'vel'");
    let text = node
        .accesskit_node()
        .label()
        .or_else(|| node.value())
        .unwrap_or_default();
    assert!(text.contains(&format!("column {column}")), "{text}");
    assert!(h.query_by_label_contains("^").is_some(), "a caret under the column");
    // The editor with the error, scrolled into view (tolerance as in app_hmi).
    h.get_by_label("add a parameter to scored_rod").scroll_to_me();
    h.run_steps(2);
    h.remove_cursor();
    h.run_steps(1);
    h.snapshot_options(
        "app_custom_editor",
        &egui_kittest::SnapshotOptions::new()
            .threshold(0.6)
            .max_failed_pixels(400),
    );
    // Ticked with the typo: neither replayed nor fitted.
    h.get_by_label("include scored_rod").click_accesskit();
    h.run_steps(2);
    h.get_by_label("Fit").click_accesskit();
    h.run_steps(2);
    let st = h.state();
    assert!(!st.bench.busy(), "Fit is refused");
    let err = st.bench.error.clone().unwrap_or_default();
    assert!(
        err.starts_with("Fit refused") && err.contains("'scored_rod'") && err.contains(&format!("column {column}")),
        "{err}"
    );
    assert_eq!(st.bench.history.len(), 1, "nothing was replayed");

    // Fixed: the term builds, Compare replays it (at zero amplitude it changes nothing).
    set(&mut h, "scored_rod expression", DRAG);
    assert!(h.query_by_label_contains("ok: force term, 3 parameters").is_some());
    h.get_by_label("Compare").click_accesskit();
    wait_for(&mut h, "the replay with the term", |a| a.bench.history.len() == 2);
    let ticked = h.state().bench.history[1].clone();
    assert_eq!(ticked.label, "+ scored_rod");
    assert_eq!(ticked.custom, vec!["scored_rod".to_string()]);
    assert!(
        (ticked.rms[0] - base.rms[0]).abs() < 1e-9 * base.rms[0],
        "a zero drag leaves the hookload as it was: {} vs {}",
        ticked.rms[0],
        base.rms[0]
    );

    // Fit: in the background, the fitted value and its standard error back in the editor.
    h.get_by_label("Fit").click_accesskit();
    h.run_steps(2);
    assert!(h.state().bench.busy(), "the fit runs in the background");
    wait_for(&mut h, "the fit", |a| a.bench.fit.is_some());
    let st = h.state();
    let hist = &st.bench.history;
    assert_eq!(hist.len(), 3);
    assert_eq!(hist[2].label, "fit");
    let est = st
        .bench
        .fit
        .as_ref()
        .and_then(|f| f.estimates.iter().find(|e| e.name == "scored_rod.a"))
        .cloned()
        .unwrap_or_else(|| panic!("scored_rod.a is estimated"));
    let a = &st.bench.editor.terms[0].params[0];
    let shown_a: f64 = a.value.parse().unwrap_or(f64::NAN);
    eprintln!(
        "scored_rod.a = {:.1} ± {:.1} N (truth {TRUE_A} N, editor shows {} ± {:?}); held-out hookload {:.1} → {:.1} N",
        est.value, est.std_err, a.value, a.std_err, hist[1].rms[0], hist[2].rms[0]
    );
    // The drag's amplitude within three standard errors or 10 %.
    assert!(
        (est.value - TRUE_A).abs() < (3.0 * est.std_err).max(0.1 * TRUE_A),
        "{est:?}"
    );
    assert!(
        (shown_a - est.value).abs() < 1e-6 * est.value.abs(),
        "editor {shown_a} vs fit {}",
        est.value
    );
    assert!(
        a.std_err.is_some_and(|s| (s - est.std_err).abs() < 1e-9 * est.std_err),
        "{:?}",
        a.std_err
    );
    // The step: the unexplained drag (up to 120 N where the rod is scored) leaves a hookload
    // residual well above the load cell's 4.5 N noise; with it fitted the error falls by at
    // least half and to the floor of replaying a 15 ms PLC log (the noise plus the rack-force
    // spikes at reversals 15 ms sampling of WT001 does not resolve, < 12 N as in app_hmi).
    assert!(
        hist[2].rms[0] < 0.5 * hist[1].rms[0] && hist[2].rms[0] < 12.0,
        "held-out hookload RMS {} N before, {} N after the fit",
        hist[1].rms[0],
        hist[2].rms[0]
    );

    // An edit is named in the history.
    set(&mut h, "scored_rod.a value", "60");
    h.get_by_label("Compare").click_accesskit();
    wait_for(&mut h, "the replay of the edit", |a| a.bench.history.len() == 4);
    assert_eq!(h.state().bench.history[3].label, "edited scored_rod (a)");
    set(&mut h, "scored_rod.a value", &format!("{}", est.value));

    // Save: the library's writer; its loader (what `crowntwin compare/fit --model` reads)
    // gives the model under test back.
    let saved = dir.join("fitted.toml");
    let _ = std::fs::remove_file(&saved);
    set(&mut h, "Model file", &saved.display().to_string());
    h.get_by_label("Save model").click_accesskit();
    h.run_steps(2);
    let want = h.state().bench.model_under_test().unwrap_or_else(|e| panic!("{e}"));
    let got = Model::load(&saved).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(got, want);
    assert_eq!(got.custom.len(), 1);
    let a = got.get(got.param_ref("scored_rod.a").unwrap_or_else(|e| panic!("{e}")));
    assert_eq!(a, Some(est.value), "the fitted amplitude is in the file");
}
