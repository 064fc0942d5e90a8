//! Benchmarks of the reduced plant: the previous default (the first-order scheme at 1 ms, the
//! wave evaluated at every step) against the default scheme (second order) at the PLC's 2 ms
//! cycle — the step of the replay, the fit and the diagnosis — and at a scene's 1 ms step, the
//! wave sampled by [`WaveSampler`], timed in the same run (alternating, so load on the machine
//! hits all alike), each with its hookload error against a fine reference.
//!
//! What is timed, two ways: [`Plant::step`] driven by the wave generator (its heave and heave
//! velocity at every step: the loop `crowntwin bench plant` has always timed, so figures compare
//! with earlier ones; evaluated, wave 3's three sines and cosines cost about a quarter of an
//! Euler step, sampled a few multiplications), and the plant alone on the same inputs computed
//! beforehand (what a replay or a fit pays per step, its inputs being interpolated from a log).
//! No sensors, no logger.

use crate::sim::model::Model;
use crate::sim::multibody::{MultibodyError, PlantKind, Twin};
use crate::sim::plant::{Inputs, Plant, RigSetup, Scheme};
use crate::sim::waves::{Wave, WaveSampler};
use std::time::Instant;

/// Ramp of the benchmark's wave, s (the platform's start-up, as the scenes).
const RAMP_S: f64 = 10.0;
/// Reference step for the accuracy figure, s (the convergence test's, 1/32 ms).
pub const REFERENCE_STEP_S: f64 = 3.125e-5;
/// The reduced model's step where it serves fitting: one PLC cycle, the step of the replay,
/// `fit` and `diagnose` (`identify::replay::REPLAY_STEP_S`, which `tests/integration.rs`
/// checks is this).
pub const REDUCED_STEP_S: f64 = 2e-3;

/// One scheme at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemeRun {
    /// Scheme.
    pub scheme: Scheme,
    /// Step, s.
    pub step_s: f64,
    /// Whether the wave was sampled ([`WaveSampler`]) rather than evaluated at every step.
    pub sampled: bool,
    /// Real-time factors of the repeats with the wave generator in the loop, sorted.
    pub rtf: Vec<f64>,
    /// Real-time factors of the plant alone (inputs computed beforehand), sorted.
    pub rtf_plant: Vec<f64>,
    /// Mean hookload over the run, N (the work cannot be optimised away; both schemes agree).
    pub hook_mean_n: f64,
    /// Hookload RMS error against [`REFERENCE_STEP_S`] over the accuracy window, N.
    pub hook_error_n: f64,
}

impl SchemeRun {
    /// Median real-time factor with the wave generator.
    pub fn median(&self) -> f64 {
        self.rtf[self.rtf.len() / 2]
    }

    /// Median real-time factor of the plant alone.
    pub fn median_plant(&self) -> f64 {
        self.rtf_plant[self.rtf_plant.len() / 2]
    }
}

/// The plant benchmark's result: the previous method and the new one.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantBench {
    /// Seconds simulated per timed run.
    pub seconds: f64,
    /// Seconds of the accuracy comparison (the first part of the same wave).
    pub accuracy_seconds: f64,
    /// First-order scheme at 1 ms, the wave evaluated (the previous default).
    pub old: SchemeRun,
    /// The default scheme (second order) at [`REDUCED_STEP_S`], one step per PLC cycle, the
    /// wave sampled: the reduced model as replay, fit and diagnosis run it.
    pub new: SchemeRun,
    /// The default scheme at a scene's default step (`sim::plant::DEFAULT_STEP_S`), the wave
    /// sampled: as `crowntwin run` steps the plant.
    pub scene: SchemeRun,
}

impl PlantBench {
    /// Median real-time factor of the new method over the old one's, with the wave generator.
    pub fn ratio(&self) -> f64 {
        self.new.median() / self.old.median()
    }

    /// The same for the plant alone.
    pub fn ratio_plant(&self) -> f64 {
        self.new.median_plant() / self.old.median_plant()
    }
}

/// The benchmarks' rig: at rest at `pressure_bar`, the default stroke, no rack force.
pub fn bench_setup(pressure_bar: f64) -> RigSetup {
    RigSetup {
        air_pressure_pa: pressure_bar * 1e5,
        ..Default::default()
    }
}

/// What the benchmark loops step: the reduced plant, or either twin of the runtime.
trait Stepped {
    fn advance(&mut self, inp: &Inputs);
    fn hook_n(&self) -> f64;
}

impl Stepped for Plant {
    #[inline]
    fn advance(&mut self, inp: &Inputs) {
        self.step(inp);
    }
    #[inline]
    fn hook_n(&self) -> f64 {
        self.outputs().hook_n
    }
}

impl Stepped for Twin {
    #[inline]
    fn advance(&mut self, inp: &Inputs) {
        self.step(inp);
    }
    #[inline]
    fn hook_n(&self) -> f64 {
        self.outputs().hook_n
    }
}

/// Steps a plant at `h` on `wave` (10 s ramp, no rack force) for `duration_s`, calling `each`
/// with the hookload after every step; the one loop every benchmark here times. `sampled`:
/// the wave through a [`WaveSampler`] (as the runtime steps it), else evaluated every step.
fn drive<P: Stepped>(
    plant: &mut P,
    h: f64,
    wave: &Wave,
    duration_s: f64,
    sampled: bool,
    mut each: impl FnMut(f64, f64),
) {
    let steps = (duration_s / h).round() as usize;
    let mut sampler = sampled.then(|| WaveSampler::new(wave.clone(), RAMP_S, h));
    for k in 1..=steps {
        let t = k as f64 * h;
        let (z, zd) = match &mut sampler {
            Some(s) => s.at_step(k as u64),
            None => wave.at(t, RAMP_S),
        };
        plant.advance(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: 0.0,
        });
        each(t, plant.hook_n());
    }
}

/// Real-time factor of `plant` stepped at `h` on `wave` for `duration_s`, the steps taken and
/// the mean hookload (so the work cannot be optimised away).
fn time_loop<P: Stepped>(plant: &mut P, h: f64, wave: &Wave, duration_s: f64, sampled: bool) -> (f64, usize, f64) {
    let mut acc = 0.0;
    let mut n = 0usize;
    let wall = Instant::now();
    drive(plant, h, wave, duration_s, sampled, |_, hook| {
        acc += hook;
        n += 1;
    });
    let wall_s = wall.elapsed().as_secs_f64();
    (duration_s / wall_s, n, acc / n.max(1) as f64)
}

/// Real-time factor of either twin (the reduced plant or the multibody one, as the runtime
/// steps them) at step `h` on `wave` at `pressure_bar` for `duration_s`: simulated seconds per
/// wall second, the steps taken and the mean hookload. The multibody benchmark's loop.
pub fn time_twin(
    kind: PlantKind,
    model: &Model,
    wave: &Wave,
    pressure_bar: f64,
    duration_s: f64,
    h: f64,
) -> Result<(f64, usize, f64), MultibodyError> {
    let mut twin = Twin::new(kind, model, &bench_setup(pressure_bar), h)?;
    Ok(time_loop(&mut twin, h, wave, duration_s, true))
}

/// Real-time factor of one run of `scheme` at step `h` (the wave `sampled` or evaluated at
/// every step), and the mean hookload.
pub fn time_plant(
    model: &Model,
    setup: &RigSetup,
    wave: &Wave,
    duration_s: f64,
    h: f64,
    scheme: Scheme,
    sampled: bool,
) -> (f64, f64) {
    let mut plant = Plant::with_scheme(model, setup, h, scheme);
    let (rtf, _, mean) = time_loop(&mut plant, h, wave, duration_s, sampled);
    (rtf, mean)
}

/// The inputs of [`time_plant`]'s loop, computed beforehand.
pub fn wave_inputs(wave: &Wave, duration_s: f64, h: f64) -> Vec<Inputs> {
    let steps = (duration_s / h).round() as usize;
    (1..=steps)
        .map(|k| {
            let (z, zd) = wave.at(k as f64 * h, RAMP_S);
            Inputs {
                heave_m: z,
                heave_vel_mps: zd,
                rack_force_n: 0.0,
            }
        })
        .collect()
}

/// Real-time factor of the plant alone on `inputs` (one per step of `h`), and the mean hookload.
pub fn time_plant_on(model: &Model, setup: &RigSetup, inputs: &[Inputs], h: f64, scheme: Scheme) -> (f64, f64) {
    let mut plant = Plant::with_scheme(model, setup, h, scheme);
    let mut acc = 0.0;
    let wall = Instant::now();
    for inp in inputs {
        plant.step(inp);
        acc += plant.outputs().hook_n;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    (inputs.len() as f64 * h / wall_s, acc / inputs.len().max(1) as f64)
}

/// Hookload of a run sampled every `every_s` (a multiple of both steps compared).
pub fn hook_trace(
    model: &Model,
    setup: &RigSetup,
    wave: &Wave,
    duration_s: f64,
    h: f64,
    scheme: Scheme,
    every_s: f64,
) -> Vec<f64> {
    let mut plant = Plant::with_scheme(model, setup, h, scheme);
    let stride = (every_s / h).round().max(1.0) as usize;
    let mut out = Vec::new();
    let mut k = 0usize;
    drive(&mut plant, h, wave, duration_s, false, |_, hook| {
        k += 1;
        if k % stride == 0 {
            out.push(hook);
        }
    });
    out
}

/// RMS of the difference of two traces over their common length.
pub fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n as f64).sqrt()
}

/// The plant benchmark: `repeat` alternating timed runs of each scheme over `seconds` of
/// `wave` at `pressure_bar`, and each scheme's hookload error against the reference over the
/// first `accuracy_seconds` (sampled every 4 ms, as the convergence test).
pub fn bench_plant(
    model: &Model,
    wave: &Wave,
    pressure_bar: f64,
    seconds: f64,
    accuracy_seconds: f64,
    repeat: usize,
) -> PlantBench {
    let setup = bench_setup(pressure_bar);
    let cases = [
        (Scheme::Euler, 1e-3, false),
        (Scheme::default(), REDUCED_STEP_S, true),
        (Scheme::default(), crate::sim::plant::DEFAULT_STEP_S, true),
    ];
    let inputs: Vec<Vec<Inputs>> = cases.iter().map(|&(_, h, _)| wave_inputs(wave, seconds, h)).collect();
    let mut rtf = [Vec::new(), Vec::new(), Vec::new()];
    let mut rtf_plant = [Vec::new(), Vec::new(), Vec::new()];
    let mut mean = [0.0; 3];
    for _ in 0..repeat.max(1) {
        for (i, &(scheme, h, sampled)) in cases.iter().enumerate() {
            let (r, m) = time_plant(model, &setup, wave, seconds, h, scheme, sampled);
            rtf[i].push(r);
            mean[i] = m;
            rtf_plant[i].push(time_plant_on(model, &setup, &inputs[i], h, scheme).0);
        }
    }
    let every = 4e-3;
    let reference = hook_trace(
        model,
        &setup,
        wave,
        accuracy_seconds,
        REFERENCE_STEP_S,
        Scheme::Euler,
        every,
    );
    let run = |i: usize| {
        let (scheme, h, sampled) = cases[i];
        let sorted = |v: &Vec<f64>| {
            let mut v = v.clone();
            v.sort_by(f64::total_cmp);
            v
        };
        SchemeRun {
            scheme,
            step_s: h,
            sampled,
            rtf: sorted(&rtf[i]),
            rtf_plant: sorted(&rtf_plant[i]),
            hook_mean_n: mean[i],
            hook_error_n: rms_diff(
                &hook_trace(model, &setup, wave, accuracy_seconds, h, scheme, every),
                &reference,
            ),
        }
    };
    PlantBench {
        seconds,
        accuracy_seconds,
        old: run(0),
        new: run(1),
        scene: run(2),
    }
}

/// The cost of a custom force term against the same law built in (the target: under 1.5×): the
/// thesis model's viscous friction `kv·v` (built in, implicit) against the model without it and
/// the custom force `-kv * v` (an interpreted expression, explicit), on the same precomputed wave
/// inputs, alternating the two runs `repeat` times. Returns (median built-in real-time factor,
/// median custom one, median of the per-pair ratios built-in/custom time).
pub fn bench_custom_term(model: &Model, wave: &Wave, duration_s: f64, repeat: usize) -> (f64, f64, f64) {
    use crate::sim::effects::EffectId;
    let h = crate::sim::plant::DEFAULT_STEP_S;
    let kv = model.effects.get(&EffectId::ViscousFriction).map_or(800.0, |v| v[0]);
    let mut builtin = model.clone();
    builtin.add_effect(EffectId::ViscousFriction).ok();
    let _ = builtin.set(
        crate::sim::model::ParamRef {
            section: crate::sim::model::Section::Effect(EffectId::ViscousFriction),
            index: 0,
        },
        kv,
    );
    let mut without = builtin.clone();
    without.remove_effect(EffectId::ViscousFriction);
    let text = format!(
        "{}\n[[custom]]\nname = \"drag\"\nkind = \"force\"\nexpression = \"-kv * v\"\nparams = {{ kv = \"{kv} N*s/m\" }}\n",
        without.to_toml()
    );
    let custom = Model::parse(&text, "bench").unwrap_or(without);
    let setup = bench_setup(6.0);
    let inputs = wave_inputs(wave, duration_s, h);
    let (mut a, mut b, mut r) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeat.max(1) {
        let (x, _) = time_plant_on(&builtin, &setup, &inputs, h, Scheme::default());
        let (y, _) = time_plant_on(&custom, &setup, &inputs, h, Scheme::default());
        a.push(x);
        b.push(y);
        r.push(x / y);
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (med(a), med(b), med(r))
}
