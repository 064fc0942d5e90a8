//! A scene run from start to end: the scene's [`Rig`] stepped for the scene's duration, its PLC
//! cycles recorded ([`Recorder`]), and the figures of the run ([`Summary`]).
//!
//! [`run_scene`] is the entry point every batch caller uses (the tables, the benchmarks,
//! sweeps): scene → [`RunOutput`] (every row kept) or the [`RunError`] that stopped it.
//! [`run_rig_into`] streams the rows instead (`crowntwin run`: its outputs are written as the
//! rows come, so memory does not grow with the run's length).

use super::record::{LoggedRow, Recording, RowSampler};
use super::rig::{PlcCycle, Rig, RunError};
use crate::control;
use crate::data::channels::ix;
use crate::data::csvlog::Log;
use crate::data::mcap_io::ExtraTopic;
use crate::scene::Scene;
use crate::sim::multibody::PlantKind;
use serde::Serialize;
use std::time::Instant;

/// The summary written to `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scene name.
    pub scene: String,
    /// Model effects.
    pub effects: Vec<String>,
    /// Controller id (`follow`, `ffb+lugre@mru`, `mpc+lugre@fused`, ...).
    pub controller: String,
    /// Which plant ran: `reduced` or `multibody`.
    pub plant: String,
    /// Hookload setpoint, N (absent without one).
    #[serde(rename = "setpoint_N", skip_serializing_if = "Option::is_none")]
    pub setpoint_n: Option<f64>,
    /// RMS of the hookload about the setpoint after the ramp (Table 7.1/7.2's active figures), N.
    #[serde(rename = "hookload_rms_setpoint_N", skip_serializing_if = "Option::is_none")]
    pub hookload_rms_setpoint_n: Option<f64>,
    /// RMS of the rack force command after the ramp, N.
    #[serde(rename = "rack_force_rms_N")]
    pub rack_force_rms_n: f64,
    /// Fraction of PLC cycles after the ramp in which a limit clipped the command.
    pub saturation_fraction: f64,
    /// Alarms the PLC raised (each drops it to follow).
    pub alarms: Vec<String>,
    /// Mean hookload after the start-up ramp (WT002 as logged), N.
    #[serde(rename = "hookload_mean_N")]
    pub hookload_mean_n: f64,
    /// RMS of the hookload about its mean after the ramp (as Table 7.2 for passive runs), N.
    #[serde(rename = "hookload_rms_N")]
    pub hookload_rms_n: f64,
    /// Minimum hookload after the ramp, N.
    #[serde(rename = "hookload_min_N")]
    pub hookload_min_n: f64,
    /// Maximum hookload after the ramp, N.
    #[serde(rename = "hookload_max_N")]
    pub hookload_max_n: f64,
    /// Mean air pressure after the ramp, bar.
    pub air_pressure_mean_bar: f64,
    /// Samples logged.
    pub samples: usize,
    /// Start-up ramp excluded from the statistics, s.
    pub ramp_s: f64,
    /// Simulated time, s.
    pub sim_seconds: f64,
    /// Wall time of the simulation, s.
    pub wall_seconds: f64,
    /// sim_seconds / wall_seconds.
    pub realtime_factor: f64,
    /// Integration step, s.
    pub step_s: f64,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// The rig log the run's PLC Log recorded.
    pub log: Log,
    /// Plant internals at the log's times.
    pub truth: ExtraTopic,
    /// Controller internals at the log's times (feed-forward, feedback, filtered hookload, ...).
    pub control: ExtraTopic,
    /// Alarms the PLC raised.
    pub alarms: Vec<control::safety::Alarm>,
    /// Figures.
    pub summary: Summary,
}

/// What a streamed run ends with: its figures and alarms (its rows went to the caller's sink
/// as they came).
#[derive(Debug, Clone)]
pub struct RunEnd {
    /// Alarms the PLC raised.
    pub alarms: Vec<control::safety::Alarm>,
    /// Figures.
    pub summary: Summary,
}

/// Longest run whose rows are all kept in memory [s] ([`run_scene`], [`run_rig`]: about
/// 250 bytes a row every 15 ms, 1.7 GB at this length). Longer runs stream their rows
/// ([`run_rig_into`], `crowntwin run`).
pub const MAX_KEPT_DURATION_S: f64 = 1e5;

/// The error a row sink returns (the writer's own error, kept as the cause).
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// Runs a scene on the reduced plant with its own controller; `progress` is called with the
/// fraction done now and then.
pub fn run_scene(scene: &Scene, progress: impl FnMut(f64)) -> Result<RunOutput, RunError> {
    run_scene_on(scene, PlantKind::Reduced, progress)
}

/// Runs a scene on the plant `kind` with its own controller.
pub fn run_scene_on(scene: &Scene, kind: PlantKind, progress: impl FnMut(f64)) -> Result<RunOutput, RunError> {
    run_rig(scene, Rig::new(scene, kind)?, progress, None)
}

/// Runs a scene and measures the wall time of every PLC cycle (`Plc::cycle`, the whole OB34
/// program with its estimators and solver), in seconds, with whether the MPC solved in that
/// cycle. The clock is read here, outside the control logic, which stays deterministic.
pub fn run_timed(scene: &Scene) -> Result<(RunOutput, Vec<(f64, bool)>), RunError> {
    let mut times = Vec::new();
    let out = run_rig(scene, Rig::new(scene, PlantKind::Reduced)?, |_| {}, Some(&mut times))?;
    Ok((out, times))
}

/// Steps `rig` for the scene's duration and keeps every row ([`run_rig_into`] into a
/// [`Recording`]); a scene longer than [`MAX_KEPT_DURATION_S`] is refused.
pub fn run_rig(
    scene: &Scene,
    rig: Rig,
    progress: impl FnMut(f64),
    timer: Option<&mut Vec<(f64, bool)>>,
) -> Result<RunOutput, RunError> {
    let d = scene.file.scene.duration_s;
    if d > MAX_KEPT_DURATION_S {
        return Err(RunError::TooLongToKeep {
            scene: scene.file.scene.name.clone(),
            duration_s: d,
            limit_s: MAX_KEPT_DURATION_S,
        });
    }
    let mut rec = Recording::new(scene, &rig);
    let end = run_rig_into(
        scene,
        rig,
        |r| {
            rec.push(r);
            Ok(())
        },
        progress,
        timer,
    )?;
    let Recording { log, truth, control } = rec;
    Ok(RunOutput {
        log,
        truth,
        control,
        alarms: end.alarms,
        summary: end.summary,
    })
}

/// Steps `rig` for the scene's duration and hands every row PLC Log writes to `sink` as it
/// comes, keeping none: memory does not grow with the run's length. The figures are computed
/// as the rows pass. A plant that diverges or a sensor term that reads a non-finite value stops
/// the run ([`RunError::Fault`], with the time and the state or term), as does a sink that
/// fails ([`RunError::Output`]).
pub fn run_rig_into(
    scene: &Scene,
    mut rig: Rig,
    mut sink: impl FnMut(&LoggedRow) -> Result<(), SinkError>,
    mut progress: impl FnMut(f64),
    mut timer: Option<&mut Vec<(f64, bool)>>,
) -> Result<RunEnd, RunError> {
    let f = &scene.file;
    let h = f.scene.step_s;
    let mut sampler = RowSampler::new(f.sensors.seed);
    let mut stats = Figures::new(scene);
    let steps = (f.scene.duration_s / h).round() as u64;
    let (mut force_sq, mut n_after, mut n_sat) = (0.0, 0u64, 0u64);
    let wall = Instant::now();
    let report_every = (steps / 100).max(1);
    for k in 1..=steps {
        let cycle = rig.step_with(|plc, meas| match timer.as_deref_mut() {
            Some(times) => {
                let before = plc.mpc().map_or(0, |m| m.solves());
                let c0 = Instant::now();
                let out = plc.cycle(meas);
                let el = c0.elapsed().as_secs_f64();
                times.push((el, plc.mpc().map_or(0, |m| m.solves()) > before));
                out
            }
            None => plc.cycle(meas),
        });
        if let Some(source) = rig.fault() {
            return Err(RunError::Fault {
                scene: f.scene.name.clone(),
                cause: source,
            });
        }
        if let Some(c) = cycle {
            let PlcCycle { t_s, control: out, .. } = c;
            if t_s >= scene.ramp_s {
                force_sq += out.force_cmd_n * out.force_cmd_n;
                n_after += 1;
                if out.saturated {
                    n_sat += 1;
                }
            }
            if let Some(row) = sampler.push(&c) {
                stats.push(&row);
                sink(&row).map_err(|source| RunError::Output {
                    scene: f.scene.name.clone(),
                    t_s: row.sample.t_s,
                    cause: source,
                })?;
            }
        }
        if k % report_every == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let plc = rig.plc();
    let alarms = plc.alarms().to_vec();
    let mut summary = stats.summary(scene, wall_s);
    summary.controller = plc.id().to_string();
    summary.plant = rig.plant_kind().as_str().into();
    summary.rack_force_rms_n = if n_after > 0 {
        (force_sq / n_after as f64).sqrt()
    } else {
        0.0
    };
    summary.saturation_fraction = if n_after > 0 {
        n_sat as f64 / n_after as f64
    } else {
        0.0
    };
    summary.alarms = alarms.iter().map(|a| a.to_string()).collect();
    Ok(RunEnd { alarms, summary })
}

/// Mean, variance (Welford), min and max of a stream.
#[derive(Debug, Clone, Copy)]
struct Moments {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Moments {
    fn new() -> Moments {
        Moments {
            n: 0,
            mean: 0.0,
            m2: 0.0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }

    fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    /// (mean, RMS about the mean, min, max); NaN for an empty stream (as `dsp::stats`).
    fn stats(&self) -> (f64, f64, f64, f64) {
        if self.n == 0 {
            return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
        }
        (self.mean, (self.m2 / self.n as f64).sqrt(), self.min, self.max)
    }
}

/// The hookload and pressure figures of a run, computed row by row (after the ramp).
struct Figures {
    ramp_s: f64,
    setpoint: Option<f64>,
    samples: u64,
    hook: Moments,
    p_air: Moments,
    sp_sq: f64,
}

impl Figures {
    fn new(scene: &Scene) -> Figures {
        let c = &scene.file.controller;
        Figures {
            ramp_s: scene.ramp_s,
            setpoint: if c.has_feedback() { c.setpoint_n } else { None },
            samples: 0,
            hook: Moments::new(),
            p_air: Moments::new(),
            sp_sq: 0.0,
        }
    }

    fn push(&mut self, r: &LoggedRow) {
        self.samples += 1;
        if r.sample.t_s < self.ramp_s {
            return;
        }
        let hook = r.sample.v[ix::HOOK];
        self.hook.push(hook);
        self.p_air.push(r.sample.v[ix::P_AIR]);
        if let Some(sp) = self.setpoint {
            self.sp_sq += (hook - sp) * (hook - sp);
        }
    }

    fn summary(&self, scene: &Scene, wall_s: f64) -> Summary {
        let f = &scene.file;
        let (mean, rms, min, max) = self.hook.stats();
        let (p_mean, ..) = self.p_air.stats();
        let n = self.hook.n;
        Summary {
            scene: f.scene.name.clone(),
            effects: scene
                .model
                .effect_ids()
                .iter()
                .map(|e| e.as_str().to_string())
                .collect(),
            controller: f.controller.id(),
            plant: PlantKind::Reduced.as_str().into(),
            setpoint_n: self.setpoint,
            hookload_rms_setpoint_n: self.setpoint.filter(|_| n > 0).map(|_| (self.sp_sq / n as f64).sqrt()),
            rack_force_rms_n: 0.0,
            saturation_fraction: 0.0,
            alarms: Vec::new(),
            hookload_mean_n: mean,
            hookload_rms_n: rms,
            hookload_min_n: min,
            hookload_max_n: max,
            air_pressure_mean_bar: p_mean,
            samples: self.samples as usize,
            ramp_s: scene.ramp_s,
            sim_seconds: f.scene.duration_s,
            wall_seconds: wall_s,
            realtime_factor: f.scene.duration_s / wall_s.max(1e-9),
            step_s: f.scene.step_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Moments;

    #[test]
    fn streamed_moments_match_the_two_pass_figures() {
        // A hookload-like series: a large mean with a small swing (the case where a
        // sum-of-squares formula loses digits).
        let x: Vec<f64> = (0..20_000)
            .map(|k| 1900.0 + 12.0 * (k as f64 * 0.013).sin() + 0.5 * (k as f64 * 1.7).cos())
            .collect();
        let mut m = Moments::new();
        for &v in &x {
            m.push(v);
        }
        let (mean, rms, min, max) = m.stats();
        let (mean2, rms2, min2, max2) = crate::dsp::stats(&x);
        assert!((mean - mean2).abs() < 1e-9 * mean2.abs(), "{mean} {mean2}");
        assert!((rms - rms2).abs() < 1e-9 * rms2, "{rms} {rms2}");
        assert_eq!((min, max), (min2, max2));
    }
}
