//! The simulation thread and the UI never wait for each other. Clocks are mocked and the
//! checks count steps, frames and commands, not milliseconds.

#![cfg(feature = "gui")]

use crowntwin::app::{AppConfig, CrownApp};
use crowntwin::clock::ManualClock;
use crowntwin::control::{ControllerSection, Mode};
use crowntwin::runtime::thread::{Command, RigSettings, SimHandle, SimOptions, Snapshot};
use crowntwin::scene::Scene;
use crowntwin::sim::effects::EffectId;
use crowntwin::sim::multibody::PlantKind;
use eframe::egui;
use std::sync::mpsc::{Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(120);

fn scene() -> Scene {
    match Scene::default_scene() {
        Ok(s) => s,
        Err(e) => panic!("embedded scene: {e}"),
    }
}

#[test]
fn the_simulation_keeps_its_real_time_factor_while_the_ui_stalls() {
    let clock = ManualClock::new();
    let mut opts = SimOptions::new(clock.shared());
    opts.max_lag = None;
    opts.speed = 10.0;
    let mut sim = match SimHandle::spawn(&scene(), PlantKind::Reduced, opts) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let s0 = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s0.steps, 0);
    {
        // The UI freezes in the middle of reading a snapshot: it holds the slot.
        let _stalled_reader = sim.hold_snapshot_slot();
        clock.advance(Duration::from_secs(2));
        // 2 s of clock at 10× real time is 20 s of simulation: 20 000 plant steps of 1 ms.
        let deadline = Instant::now() + LONG;
        while sim.steps() < 20_000 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(sim.steps(), 20_000, "the simulation must not wait for a stalled UI");
    }
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.steps, 20_000);
    assert!((s.t_s - 20.0).abs() < 1e-9, "t = {}", s.t_s);
    assert!((s.realtime_factor - 10.0).abs() < 1e-9, "rtf {}", s.realtime_factor);
    // Trends: one point every 10 ms of simulated time.
    assert_eq!(s.trends.len(), 2000);
}

/// The gate of a stalled simulation: it says when it entered, then waits to be released.
type Gate = Arc<Mutex<Option<(SyncSender<()>, Receiver<()>)>>>;

#[test]
fn the_ui_keeps_drawing_and_queueing_while_the_simulation_is_stalled() {
    let (release, gate) = std::sync::mpsc::sync_channel::<()>(0);
    let (entered_tx, entered) = std::sync::mpsc::sync_channel::<()>(1);
    let clock = ManualClock::new();
    let mut cfg = AppConfig::new(None);
    cfg.clock = clock.shared();
    // A probe that blocks the simulation thread at the end of its first PLC cycle until released.
    let gate: Gate = Arc::new(Mutex::new(Some((entered_tx, gate))));
    cfg.probe = Some(Arc::new(move |_cycle| {
        let g = gate.lock().ok().and_then(|mut g| g.take());
        if let Some((entered, release)) = g {
            let _ = entered.send(());
            // Returns when the test drops the sender.
            let _ = release.recv();
        }
    }));
    cfg.max_lag = None;
    cfg.log_dirs = vec![];
    let mut app = CrownApp::new(&scene(), cfg).unwrap_or_else(|e| panic!("{e}"));
    // Declared after the app so that a failing assertion releases the simulation before the
    // app (and its simulation thread) is dropped.
    let release = release;
    let applied0 = app.sim.commands_applied();
    app.sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    // The first PLC cycle blocks the simulation thread.
    clock.advance(Duration::from_millis(100));
    entered
        .recv_timeout(LONG)
        .unwrap_or_else(|e| panic!("the PLC cycle never ran: {e}"));
    let stuck_at = app.sim.steps();
    // Step 2 (the first PLC cycle, 2 ms) is under way: one step done.
    assert_eq!(stuck_at, 1, "the simulation stalls in its first PLC cycle");

    let ctx = egui::Context::default();
    let frames = 120;
    let mut sent = 0u64;
    for i in 0..frames {
        // Two commands per frame: far more than the channel's 64 places.
        app.send(Command::SetSpeed(1.0 + (i % 5) as f64));
        app.send(Command::SetSpeed(2.0));
        sent += 2;
        ctx.run_ui(egui::RawInput::default(), |ui| app.ui(ui))
            .drop_without_applying_deltas();
    }
    // egui may run a pass twice (e.g. the first frame's sizing pass): at least one ui per frame.
    assert!(
        app.perf.frames >= frames,
        "every frame was drawn while the simulation was stalled"
    );
    assert_eq!(app.sim.steps(), stuck_at, "the simulation really was stalled");
    assert!(
        app.sim.pending() > 0,
        "commands beyond the channel wait in the outbox, not in the UI thread"
    );

    drop(release);
    let s = app.sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    // A sync, every SetSpeed in order (the last one wins), the final sync.
    assert_eq!(
        s.commands_applied - applied0,
        1 + sent + 1,
        "{} applied",
        s.commands_applied
    );
    assert_eq!(s.speed, 2.0);
    assert_eq!(app.sim.pending(), 0);
}

#[test]
fn the_live_twin_steps_the_multibody_plant_when_chosen_and_says_when_it_cannot() {
    let clock = ManualClock::new();
    let mut opts = SimOptions::new(clock.shared());
    opts.max_lag = None;
    let sc = scene();
    let mut sim = match SimHandle::spawn(&sc, PlantKind::Reduced, opts) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut rig = RigSettings::of_scene(&sc);
    rig.plant = PlantKind::Multibody;
    sim.send(Command::SetRig(rig.clone()));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.setup.plant, PlantKind::Multibody);
    assert!(s.error.is_none(), "{:?}", s.error);
    // The reduced twin beside it, on the same clock.
    let mut opts = SimOptions::new(clock.shared());
    opts.max_lag = None;
    let mut reduced = match SimHandle::spawn(&sc, PlantKind::Reduced, opts) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    reduced.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    // 3 s of the scene: the rapier twin moves with the platform and carries the string's
    // tension as the reduced model does.
    clock.advance(Duration::from_secs(3));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    let r = reduced.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((s.steps, r.steps), (3000, 3000));
    assert!(
        (s.view.hook_n - r.view.hook_n).abs() < 0.03 * r.view.hook_n.abs(),
        "hookload multibody {} N, reduced {} N",
        s.view.hook_n,
        r.view.hook_n
    );
    assert!(
        (s.view.stroke_m - r.view.stroke_m).abs() < 0.005,
        "stroke multibody {} m, reduced {} m",
        s.view.stroke_m,
        r.view.stroke_m
    );

    // Seal friction as a static Coulomb map: the multibody cannot apply it as a force, so the
    // twin says why and runs the reduced model.
    let mut model = sc.model.clone();
    model.remove_effect(EffectId::Lugre);
    model
        .add_effect(EffectId::CoulombFriction)
        .unwrap_or_else(|e| panic!("{e}"));
    sim.send(Command::SetModel(Box::new(model)));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.setup.plant, PlantKind::Reduced);
    let e = s.error.as_ref().map(|e| e.1.clone()).unwrap_or_default();
    assert!(e.contains("multibody plant refused") && e.contains("lugre"), "{e}");
}

/// RMS of the hookload about the setpoint over the last `secs` of the trends.
fn rms_last(s: &Snapshot, secs: f64, setpoint: f64) -> f64 {
    let pts: Vec<_> = s
        .trends
        .iter()
        .filter(|p| p.t_s > s.t_s - secs)
        .map(|p| p.hook_n - setpoint)
        .collect();
    assert!(pts.len() > 100, "{} trend points", pts.len());
    (pts.iter().map(|e| e * e).sum::<f64>() / pts.len() as f64).sqrt()
}

#[test]
fn the_hmi_runs_the_plc_controllers_and_retunes_them_live() {
    // The real controllers (crate::control's PLC program) through the default factory, on the
    // default scene (wave 3, 6 bar, steel).
    let clock = ManualClock::new();
    let mut opts = SimOptions::new(clock.shared());
    opts.max_lag = None;
    let sc = scene();
    let mut sim = match SimHandle::spawn(&sc, PlantKind::Reduced, opts) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(sim.latest().control, sc.file.controller, "the scene's controller runs");
    // Every mode of the PLC program builds against the scene (the HMI lists them all).
    for mode in Mode::ALL {
        sim.send(Command::SetControl(ControllerSection {
            mode,
            setpoint_n: Some(1860.0),
            ..sc.file.controller.clone()
        }));
        let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.error.is_none(), "{}: {:?}", mode.as_str(), s.error);
        assert_eq!(s.control.mode, mode);
    }
    sim.send(Command::SetControl(sc.file.controller.clone()));
    clock.advance(Duration::from_secs(40));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    let mean = s.trends.iter().filter(|p| p.t_s > 10.0).map(|p| p.hook_n).sum::<f64>()
        / s.trends.iter().filter(|p| p.t_s > 10.0).count() as f64;
    let passive = rms_last(&s, 30.0, mean);

    // Feed-forward + PI at the mean load (the thesis's rig gains on steel, P 0.4, Ti 100 ms).
    let ffb = ControllerSection {
        mode: Mode::Ffb,
        setpoint_n: Some(mean),
        ..sc.file.controller.clone()
    };
    sim.send(Command::SetControl(ffb.clone()));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.error.is_none(), "{:?}", s.error);
    clock.advance(Duration::from_secs(40));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    let active = rms_last(&s, 30.0, mean);
    assert!(
        active < 0.4 * passive,
        "ffb {active:.0} N RMS vs passive {passive:.0} N (Table 7.2: about a third)"
    );

    // Retuned live: a quarter of the gain. The controller is rebuilt and keeps the rig stable.
    let mut weak = ffb.clone();
    weak.p = 0.1;
    sim.send(Command::SetControl(weak.clone()));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.control, weak);
    clock.advance(Duration::from_secs(40));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    let retuned = rms_last(&s, 30.0, mean);
    assert!(
        retuned.is_finite() && retuned < passive,
        "P 0.1: {retuned:.0} N RMS (passive {passive:.0} N)"
    );
    assert!(
        (retuned - active).abs() > 1.0,
        "the new gain acts: {retuned:.1} vs {active:.1} N"
    );

    // A setting the PLC refuses (a negative gain) is an error and leaves the running controller.
    let mut bad = weak.clone();
    bad.p = -1.0;
    sim.send(Command::SetControl(bad));
    let s = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.error.is_some(), "P = -1 must be refused");
    assert_eq!(s.control, weak);
}
