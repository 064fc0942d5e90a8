//! One rig runtime: every scene of `scenes/thesis/` and `scenes/beyond/`, 30 s of it, run
//! three ways — as `crowntwin run` runs it ([`runtime::run_scene`]), through the app's
//! simulation thread (headless, its clock mocked, as fast as it goes) and as the rig
//! simulator's plant source serves it — gives bitwise the same logged channels. The scenes run
//! on two worker threads (CI has two cores).

use crowntwin::bridge::FrameSource;
use crowntwin::clock::ManualClock;
use crowntwin::data::csvlog::Log;
use crowntwin::data::mcap_io::ExtraTopic;
use crowntwin::runtime::plant_source::PlantSource;
use crowntwin::runtime::thread::{SimHandle, SimOptions};
use crowntwin::runtime::{self, PlcLog, RunOutput};
use crowntwin::scene::Scene;
use crowntwin::sim::multibody::PlantKind;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

const SECONDS: f64 = 30.0;
const LONG: Duration = Duration::from_secs(600);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The scene files of both folders, sorted.
fn scene_files() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for dir in ["scenes/thesis", "scenes/beyond"] {
        let rd = std::fs::read_dir(root().join(dir)).unwrap_or_else(|e| panic!("{dir}: {e}"));
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "toml") {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

/// The scene, cut to its first 30 s.
fn short(path: &Path) -> Scene {
    let mut s = Scene::load(path).unwrap_or_else(|e| panic!("{e}"));
    s.file.scene.duration_s = SECONDS;
    s
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Bitwise equality of two logs: timestamps, every channel, metadata.
fn same_log(name: &str, a: &Log, b: &Log) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{name}: {} vs {} samples", a.len(), b.len()));
    }
    if bits(&a.t) != bits(&b.t) {
        return Err(format!("{name}: timestamps differ"));
    }
    for (c, (x, y)) in a.cols.iter().zip(&b.cols).enumerate() {
        match (x, y) {
            (Some(x), Some(y)) if bits(x) == bits(y) => {}
            (None, None) => {}
            _ => {
                let first =
                    (0..a.len()).find(|&i| x.as_ref().map(|v| v[i].to_bits()) != y.as_ref().map(|v| v[i].to_bits()));
                return Err(format!("{name}: channel {c} differs first at sample {first:?}"));
            }
        }
    }
    if a.meta != b.meta {
        return Err(format!("{name}: metadata differs: {:?} vs {:?}", a.meta, b.meta));
    }
    Ok(())
}

fn same_topic(name: &str, a: &ExtraTopic, b: &ExtraTopic) -> Result<(), String> {
    let rows =
        |t: &ExtraTopic| -> Vec<(u64, Vec<u64>)> { t.rows.iter().map(|(t, r)| (t.to_bits(), bits(r))).collect() };
    if a.fields != b.fields || rows(a) != rows(b) {
        return Err(format!("{name}: topic {} differs", a.topic));
    }
    Ok(())
}

/// `crowntwin run`'s output of the scene.
fn run(scene: &Scene) -> RunOutput {
    runtime::run_scene(scene, |_| {}).unwrap_or_else(|e| panic!("{e}"))
}

/// The scene through the app's simulation thread: 30 s of a mocked clock, caught up, the live
/// twin's recording.
fn through_app_thread(scene: &Scene) -> runtime::Recording {
    let clock = ManualClock::new();
    let mut opts = SimOptions::new(clock.shared());
    opts.max_lag = None;
    opts.record = true;
    let mut sim = SimHandle::spawn(scene, PlantKind::Reduced, opts).unwrap_or_else(|e| panic!("{e}"));
    clock.advance(Duration::from_secs_f64(SECONDS));
    let snap = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(snap.steps, (SECONDS / scene.file.scene.step_s).round() as u64);
    assert_eq!(
        snap.control, scene.file.controller,
        "the thread runs the scene's controller"
    );
    match sim.recording(LONG) {
        Ok(Some(r)) => r,
        other => panic!("no recording: {other:?}"),
    }
}

/// The scene as the rig simulator serves it: every frame, logged as PLC Log logs the PLC's
/// cycles.
fn through_plant_source(scene: &Scene) -> (Log, u64) {
    let mut src = PlantSource::new(scene).unwrap_or_else(|e| panic!("{e}"));
    let mut plc_log = PlcLog::new(scene.file.sensors.seed);
    let mut log = Log::new(&scene.source);
    let mut frames = 0;
    while let Some(f) = src.next().unwrap_or_else(|e| panic!("{e}")) {
        frames += 1;
        let s = crowntwin::data::channels::Sample {
            t_s: f.t_s,
            v: f.values,
        };
        if let Some((logged, _)) = plc_log.push(f.t_s, &s) {
            log.push(&logged);
        }
    }
    (log, frames)
}

/// Runs `check` on every scene on two worker threads; collects the failures.
fn every_scene(check: impl Fn(&Path) -> Result<(), String> + Sync) {
    let files = scene_files();
    assert!(files.len() >= 28, "{} scenes", files.len());
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(p) = files.get(i) else { break };
                    if let Err(e) = check(p)
                        && let Ok(mut f) = failures.lock()
                    {
                        f.push(e);
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap_or_default();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_app_thread_logs_bitwise_what_run_logs_on_every_scene() {
    every_scene(|p| {
        let scene = short(p);
        let name = scene.file.scene.name.clone();
        let a = run(&scene);
        let b = through_app_thread(&scene);
        // A log of a 30 s run at about 15 ms: some 2000 samples, not an empty comparison.
        if a.log.len() < 1800 {
            return Err(format!("{name}: only {} samples", a.log.len()));
        }
        same_log(&name, &a.log, &b.log)?;
        same_topic(&name, &a.truth, &b.truth)?;
        same_topic(&name, &a.control, &b.control)
    });
}

#[test]
fn the_rig_simulators_plant_source_serves_bitwise_what_run_logs_on_every_scene() {
    every_scene(|p| {
        let scene = short(p);
        let name = scene.file.scene.name.clone();
        let a = run(&scene);
        let (mut b, frames) = through_plant_source(&scene);
        // One frame per PLC cycle (OB34, the scene's cycle_s).
        let cycles = (SECONDS / scene.file.controller.cycle_s).round() as u64;
        if frames != cycles {
            return Err(format!("{name}: {frames} frames for {cycles} PLC cycles"));
        }
        b.meta = a.log.meta.clone();
        same_log(&name, &a.log, &b)
    });
}

#[test]
fn a_scene_tuned_and_saved_through_the_app_thread_is_what_run_reproduces() {
    // The MPC scene: its plant and design model are files relative to the scene, so the saved
    // file must still find them from elsewhere.
    let scene = short(&root().join("scenes/beyond/mpc_wave3_6bar_steel.toml"));
    let clock = ManualClock::new();
    let mut opts = SimOptions::new(clock.shared());
    opts.max_lag = None;
    opts.record = true;
    let mut sim = SimHandle::spawn(&scene, PlantKind::Reduced, opts).unwrap_or_else(|e| panic!("{e}"));
    let mut tuned = scene.file.controller.clone();
    tuned.setpoint_n = Some(1800.0);
    tuned.mpc.r_delta = 0.1;
    sim.send(crowntwin::runtime::thread::Command::SetControl(tuned.clone()));
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = dir.path().join("tuned.toml");
    sim.send(crowntwin::runtime::thread::Command::SaveScene(path.clone()));
    let snap = sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    assert!(snap.error.is_none(), "{:?}", snap.error);
    assert!(
        snap.note.as_ref().is_some_and(|n| n.1.contains("tuned.toml")),
        "{:?}",
        snap.note
    );
    // The saved file is the tuned scene: `crowntwin run` of it logs bitwise what the thread
    // logs running the tuned controller from the start.
    let saved = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(saved.file.controller.setpoint_n, Some(1800.0));
    assert_eq!(saved.file.controller.mpc.r_delta, 0.1);
    clock.advance(Duration::from_secs_f64(SECONDS));
    sim.sync(LONG).unwrap_or_else(|e| panic!("{e}"));
    let live = match sim.recording(LONG) {
        Ok(Some(r)) => r,
        other => panic!("no recording: {other:?}"),
    };
    let a = run(&saved);
    let mut b = live.log;
    // The thread's log names the scene file it was opened on.
    b.source = a.log.source.clone();
    same_log("saved mpc scene", &a.log, &b).unwrap_or_else(|e| panic!("{e}"));
}
