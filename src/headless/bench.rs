//! Benchmarks: the bare plants' real-time factors, the diagnosis's wall time, the MPC's PLC
//! cycle time in the loop, and the bridge's UDP path (`crowntwin bench`).

use crate::bridge::BridgeError;
use crate::runtime::{MAX_KEPT_DURATION_S, RunError};
use crate::scene::{Scene, SceneError, THESIS_MODEL};
use crate::sim::bench::time_twin;
use crate::sim::model::{Model, ModelError};
use crate::sim::multibody::{MultibodyError, PlantKind};
use crate::sim::plant::DEFAULT_STEP_S;
use crate::sim::waves::Wave;
use std::path::{Path, PathBuf};

/// What `crowntwin bench` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchTarget {
    /// The reduced model, wave 3, 6 bar, thesis model.
    Plant,
    /// The multibody twin's real-time factor against the reduced model's.
    Multibody,
    /// The diagnosis on two April logs, the thesis model as the start (the baseline method and the default).
    Diagnose,
    /// A fit of the thesis model on one April log (the baseline method and the default).
    Fit,
    /// A custom force term against the same law built in (the thesis model's viscous friction).
    Custom,
    /// A controller's PLC cycle time in the loop (the MPC scene by default).
    Mpc,
    /// UDP datagrams over loopback: loss and one-way latency.
    Bridge,
}

/// How a benchmark runs.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Simulated seconds (plant, multibody, mpc; 300 by default), or the bridge run's duration
    /// (10 s by default).
    pub seconds: Option<f64>,
    /// Datagrams per second of the bridge run.
    pub rate_hz: f64,
    /// Repetitions (the median is reported).
    pub repeat: usize,
    /// Scene whose PLC cycle `mpc` times.
    pub scene: PathBuf,
    /// The April rig logs' folder (`diagnose`).
    pub april: PathBuf,
}

/// Problems running a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// `--seconds` is not a positive number.
    #[error("--seconds {0}: must be a positive number")]
    Seconds(f64),
    /// `--seconds` of a simulated run is out of range.
    #[error("--seconds {0}: must be in (0, {MAX_KEPT_DURATION_S:e}] simulated seconds")]
    SimSeconds(f64),
    /// `--repeat` is out of range.
    #[error("--repeat {0}: must be 1..={MAX_REPEAT}")]
    Repeat(usize),
    /// The thesis model cannot be read.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The scene cannot be loaded.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The run cannot be built.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The multibody twin cannot be built.
    #[error(transparent)]
    Multibody(#[from] MultibodyError),
    /// The bridge benchmark failed.
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    /// The diagnosis failed (its logs or its fit).
    #[error("diagnose: {message}")]
    Diagnose {
        /// What went wrong.
        message: String,
    },
}

/// Most repetitions of a benchmark.
pub const MAX_REPEAT: usize = 1000;

impl BenchOptions {
    /// Bounds the sizes taken from arguments before anything is allocated or looped on: the
    /// simulated seconds of a plant run (the bridge bench bounds its own duration and rate) and
    /// the repetitions.
    pub fn check(&self, target: BenchTarget) -> Result<(), BenchError> {
        if let Some(s) = self.seconds
            && !matches!(target, BenchTarget::Bridge)
            && !(s > 0.0 && s <= MAX_KEPT_DURATION_S)
        {
            return Err(BenchError::SimSeconds(s));
        }
        if !(1..=MAX_REPEAT).contains(&self.repeat) {
            return Err(BenchError::Repeat(self.repeat));
        }
        Ok(())
    }
}

/// Runs a benchmark ([`BenchOptions::check`] first); returns its one-line report.
pub fn run_bench(target: BenchTarget, opts: &BenchOptions) -> Result<String, BenchError> {
    opts.check(target)?;
    if let Some(s) = opts.seconds
        && !(s.is_finite() && s > 0.0)
    {
        return Err(BenchError::Seconds(s));
    }
    let repeat = opts.repeat.max(1);
    let seconds = opts.seconds.unwrap_or(300.0);
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[0], v[v.len() - 1])
    };
    let h = DEFAULT_STEP_S;
    match target {
        BenchTarget::Bridge => {
            let secs = opts.seconds.unwrap_or(10.0);
            let r = crate::bridge::bench::bench_udp(opts.rate_hz, crate::bridge::bench::bench_duration(secs)?)?;
            Ok(r.to_string())
        }
        BenchTarget::Plant => {
            // The previous scheme beside the new one in the same run (ratios, not
            // absolute times, mean something on a shared machine).
            let model = Model::parse(THESIS_MODEL, "thesis")?;
            let b = crate::sim::bench::bench_plant(&model, &Wave::Wave3, 6.0, seconds, 30.0, repeat);
            let mut lines = Vec::new();
            for (name, r) in [
                ("old (previous default)", &b.old),
                ("new (default, the replay's, fit's and diagnosis's step)", &b.new),
                ("new at a scene's step", &b.scene),
            ] {
                lines.push(format!(
                    "plant {name} ({:?}, step {} ms, wave {}), thesis model ({}), wave 3, {seconds} s at 6 bar, one core: {:.0}x real time with the wave generator (median of {}; min {:.0}x, max {:.0}x), {:.0}x the plant alone; hookload RMS error vs h = 31.25 µs over the first {} s: {:.3} N",
                    r.scheme,
                    r.step_s * 1e3,
                    if r.sampled { "sampled" } else { "evaluated" },
                    effects(&model),
                    r.median(),
                    r.rtf.len(),
                    r.rtf[0],
                    r.rtf[r.rtf.len() - 1],
                    r.median_plant(),
                    b.accuracy_seconds,
                    r.hook_error_n
                ));
            }
            lines.push(format!(
                "new / old: {:.2}x with the wave generator, {:.2}x the plant alone; at a scene's step {:.2}x ({:.2}x)",
                b.ratio(),
                b.ratio_plant(),
                b.scene.median() / b.old.median(),
                b.scene.median_plant() / b.old.median_plant()
            ));
            Ok(lines.join("\n"))
        }
        BenchTarget::Multibody => {
            // The multibody twin against the reduced model on the same wave, alternating runs.
            let model = Model::parse(THESIS_MODEL, "thesis")?;
            let (mut red, mut mb) = (Vec::new(), Vec::new());
            for _ in 0..repeat {
                red.push(time_twin(PlantKind::Reduced, &model, &Wave::Wave3, 6.0, seconds, h)?.0);
                mb.push(time_twin(PlantKind::Multibody, &model, &Wave::Wave3, 6.0, seconds, h)?.0);
            }
            let ((r, ..), (m, ..)) = (median(red), median(mb));
            Ok(format!(
                "wave 3, {seconds} s at 6 bar, step {} ms, thesis model, one core (median of {repeat}): reduced {r:.0}x real time, multibody {m:.1}x real time; the multibody is {:.0}x slower",
                h * 1e3,
                r / m
            ))
        }
        BenchTarget::Custom => {
            let model = Model::parse(THESIS_MODEL, "thesis")?;
            let (a, b, r) = crate::sim::bench::bench_custom_term(&model, &Wave::Wave3, seconds, repeat);
            Ok(format!(
                "viscous friction built in vs the custom force `-kv * v`, thesis model, wave 3, {seconds} s, step {} ms, one core (median of {repeat}): built in {a:.0}x real time, custom {b:.0}x; the custom term's run takes {r:.3}x the built-in one's time",
                h * 1e3
            ))
        }
        BenchTarget::Diagnose | BenchTarget::Fit => bench_identify(target, &opts.april, repeat),
        BenchTarget::Mpc => bench_cycle(&opts.scene, seconds, repeat),
    }
}

fn effects(model: &Model) -> String {
    model
        .effect_ids()
        .iter()
        .map(|e| e.as_str())
        .collect::<Vec<_>>()
        .join(",")
}

/// The diagnosis on two April logs (120 s and 300 s), or a fit on the 120 s one, the thesis
/// model as the start: the previous method beside the new one, with the work each did.
fn bench_identify(target: BenchTarget, april: &Path, repeat: usize) -> Result<String, BenchError> {
    use crate::identify::{bench, load_experiments};
    let mut logs = vec![april.join("passive_wave2_6bar.csv")];
    if target == BenchTarget::Diagnose {
        logs.push(april.join("passive_wave3_6bar.csv"));
    }
    let exps = load_experiments(&logs).map_err(|e| BenchError::Diagnose { message: e.to_string() })?;
    let model = Model::parse(THESIS_MODEL, "thesis")?;
    let c = if target == BenchTarget::Fit {
        bench::bench_fit(&model, &exps, repeat)
    } else {
        bench::bench_diagnose(&exps, &model.effect_ids(), repeat)
            .map_err(|e| BenchError::Diagnose { message: e.to_string() })?
    };
    let mut lines = vec![format!(
        "{}, thesis model, april {:?}, {} threads:",
        if target == BenchTarget::Fit { "fit" } else { "diagnose" },
        logs.iter().filter_map(|p| p.file_name()).collect::<Vec<_>>(),
        rayon::current_num_threads()
    )];
    for (name, r) in [("old", &c.old), ("new", &c.new)] {
        lines.push(format!(
            "  {name} ({}): {:.2} s wall (median of {}); {}; {}",
            r.method,
            r.median(),
            r.walls.len(),
            r.outcome,
            bench::describe_work(&r.work)
        ));
    }
    lines.push(format!("  old / new: {:.2}x", c.speedup()));
    Ok(lines.join("\n"))
}

/// A scene's controller in the loop (the MPC on the richer plant, wave 3 at 6 bar, steel, by
/// default): wall time of every PLC cycle (observer every cycle, one RTI solve every model
/// step of 4 ms).
fn bench_cycle(path: &Path, seconds: f64, repeat: usize) -> Result<String, BenchError> {
    let mut scene = Scene::load(path)?;
    scene.file.scene.duration_s = seconds.min(scene.file.scene.duration_s).max(1.0);
    let mut all = Vec::new();
    let mut rms = f64::NAN;
    for _ in 0..repeat {
        let (out, times) = crate::runtime::run_timed(&scene)?;
        rms = out.summary.hookload_rms_setpoint_n.unwrap_or(f64::NAN);
        all.extend(times);
    }
    let budget = scene.file.controller.cycle_s;
    let every: Vec<f64> = all.iter().map(|x| x.0).collect();
    let solves: Vec<f64> = all.iter().filter(|x| x.1).map(|x| x.0).collect();
    let holds: Vec<f64> = all.iter().filter(|x| !x.1).map(|x| x.0).collect();
    let (p50, p99, max) = percentiles(&every);
    let (s50, s99, smax) = percentiles(&solves);
    let (h50, h99, _) = percentiles(&holds);
    Ok(format!(
        "{} ({} s, {} PLC cycles, repeat {}): cycles with an RTI solve ({}): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; cycles holding the plan ({}): p50 {:.1} µs, p99 {:.1} µs; all cycles p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; budget {:.0} µs per cycle (solve p99 = {:.1} % of it); hookload RMS about the setpoint {:.1} N",
        path.display(),
        scene.file.scene.duration_s,
        every.len(),
        repeat,
        solves.len(),
        s50 * 1e6,
        s99 * 1e6,
        smax * 1e6,
        holds.len(),
        h50 * 1e6,
        h99 * 1e6,
        p50 * 1e6,
        p99 * 1e6,
        max * 1e6,
        budget * 1e6,
        100.0 * s99 / budget,
        rms
    ))
}

/// Percentiles of a sample (nearest rank), for timing reports: (p50, p99, max).
pub fn percentiles(x: &[f64]) -> (f64, f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    (at(0.5), at(0.99), v[v.len() - 1])
}
