//! Helpers shared by the integration tests.
#![allow(dead_code)]

use crowntwin::sim::model::Model;
use crowntwin::sim::plant::{Inputs, Outputs, Plant, RigSetup};
use crowntwin::sim::waves::Wave;
use std::path::PathBuf;

/// The crate root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared/data` beside the checkout (tests read the rig logs from there, never a copy).
pub fn shared_data() -> PathBuf {
    root().join("../shared/data")
}

/// The thesis model.
pub fn thesis() -> Model {
    Model::load(&root().join("scenes/models/thesis.toml")).expect("thesis model loads")
}

/// Runs a plant on a wave (rack force 0) for `secs` at step `h`, recording outputs every `every` s.
pub fn simulate(model: &Model, setup: &RigSetup, wave: &Wave, secs: f64, h: f64, every: f64) -> Vec<Outputs> {
    let mut p = Plant::new(model, setup, h);
    let steps = (secs / h).round() as usize;
    let rec = (every / h).round() as usize;
    let mut out = Vec::new();
    for k in 1..=steps {
        let t = k as f64 * h;
        let (z, v) = wave.at(t, 10.0);
        p.step(&Inputs {
            heave_m: z,
            heave_vel_mps: v,
            rack_force_n: 0.0,
        });
        if k % rec == 0 {
            out.push(*p.outputs());
        }
    }
    out
}

/// A log of `secs` seconds made by the plant `truth` on `wave` (scene TOML) at `bar`: passive
/// (follow mode), the full sensor chain and PLC Log sampling, noise seeded by `seed`.
pub fn make_log(truth: &Model, wave: &str, bar: f64, secs: f64, seed: u64) -> crowntwin::data::csvlog::Log {
    let text = format!(
        "[scene]\nname = 'synthetic'\nduration_s = {secs}\n[rig]\nair_pressure_bar = {bar}\ndrill_string = 'model'\n[wave]\n{wave}\n[control]\nmode = 'follow'\n[sensors]\nseed = {seed}\n"
    );
    let mut scene = crowntwin::scene::Scene::parse(&text, "synthetic", Some(&root().join("scenes"))).unwrap();
    scene.model = truth.clone();
    crowntwin::headless::try_run(&scene, |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .log
}

/// Wall time of a diagnosis's phases, read off its progress messages: the starting fit, the
/// vocabulary's rounds (candidates and the accepted refits) and discovery.
#[derive(Debug, Default, Clone, Copy)]
pub struct Phases {
    /// Until the first round's candidates, s.
    pub start_s: f64,
    /// The vocabulary's rounds, s.
    pub rounds_s: f64,
    /// Discovery (`identify::discover`), s.
    pub discover_s: f64,
}

/// Records the time of every progress message of a diagnosis.
#[derive(Debug)]
pub struct Timeline {
    t0: std::time::Instant,
    marks: std::sync::Mutex<Vec<(f64, String)>>,
}

impl Timeline {
    /// Starts the clock.
    pub fn new() -> Timeline {
        Timeline {
            t0: std::time::Instant::now(),
            marks: std::sync::Mutex::new(Vec::new()),
        }
    }
    /// The progress callback (printed with the time when `DIAGNOSE_PROGRESS` is set).
    pub fn mark(&self, msg: &str) {
        let t = self.t0.elapsed().as_secs_f64();
        if std::env::var_os("DIAGNOSE_PROGRESS").is_some() {
            eprintln!("  {t:6.1} s  {msg}");
        }
        self.marks.lock().unwrap().push((t, msg.to_string()));
    }
    /// The phases, the diagnosis having ended now.
    pub fn phases(&self) -> Phases {
        let end = self.t0.elapsed().as_secs_f64();
        let marks = self.marks.lock().unwrap();
        let at = |p: &str| marks.iter().find(|m| m.1.starts_with(p)).map(|m| m.0);
        let first = at("trying").unwrap_or(end);
        let disc = at("testing what the vocabulary").unwrap_or(end);
        Phases {
            start_s: first,
            rounds_s: disc - first,
            discover_s: end - disc,
        }
    }
}

/// The diagnosis method of the sweep and demo tests: the default, or the slower baseline method
/// with `DIAGNOSE_METHOD=previous` (to print both tables on one machine), or finite-difference
/// Jacobians at every iteration with `DIAGNOSE_METHOD=full` (the measurement behind
/// `DiagnoseOptions`' default).
pub fn diagnose_options() -> crowntwin::identify::diagnose::DiagnoseOptions {
    use crowntwin::identify::diagnose::DiagnoseOptions;
    match std::env::var("DIAGNOSE_METHOD").as_deref() {
        Ok("previous") => crowntwin::identify::bench::previous_diagnose(),
        Ok("full") => DiagnoseOptions {
            jacobian: crowntwin::identify::fit::JacobianUpdate::Full,
            ..DiagnoseOptions::default()
        },
        _ => DiagnoseOptions::default(),
    }
}
