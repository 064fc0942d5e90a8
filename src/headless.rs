//! Headless scenario runs: scene → plant + drive + sensors + logger → rig log, MCAP, summary.
//!
//! Rates: the plant steps at the scene's step (1 ms); the PLC cycle (OB34, 2 ms) reads the
//! sensors and commands the drive with zero-order hold; PLC Log samples ≈ every 15 ms,
//! irregular, holding the PLC's latest values.

use crate::data::channels::{CHANNELS, Sample, ix};
use crate::data::csvlog::Log;
use crate::data::mcap_io::{self, ExtraTopic};
use crate::dsp;
use crate::scene::{Mode, Scene};
use crate::sim::drive::{Drive, DriveOutput, DriveParams};
use crate::sim::plant::{Inputs, Outputs, Plant, RigSetup};
use crate::sim::sensors::{Logger, Sensors, Truth};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// PLC cycle (OB34), s.
pub const PLC_CYCLE_S: f64 = 0.002;

/// The summary written to `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scene name.
    pub scene: String,
    /// Model effects.
    pub effects: Vec<String>,
    /// Controller id.
    pub controller: String,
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
    /// Figures.
    pub summary: Summary,
}

const TRUTH_FIELDS: [(&str, &str); 12] = [
    ("hook_true_N", "N"),
    ("friction_N", "N"),
    ("lift_N", "N"),
    ("eq_force_N", "N"),
    ("stroke_rate_mps", "m/s"),
    ("crown_m", "m"),
    ("p_acc_bar", "bar"),
    ("gas_volume_m3", "m^3"),
    ("gas_temp_K", "K"),
    ("bristle_m", "m"),
    ("stuck", "1"),
    ("rack_drive_N", "N"),
];

fn truth_row(o: &Outputs, d: &DriveOutput) -> Vec<f64> {
    vec![
        o.hook_n,
        o.friction_n,
        o.lift_n,
        o.eq_force_n,
        o.stroke_rate_mps,
        o.crown_m,
        o.p_acc_pa * 1e-5,
        o.gas_volume_m3,
        o.gas_temp_k,
        o.bristle_m,
        if o.stuck { 1.0 } else { 0.0 },
        d.force_n,
    ]
}

/// Runs a scene; `progress` is called with the fraction done now and then.
pub fn run(scene: &Scene, mut progress: impl FnMut(f64)) -> RunOutput {
    let f = &scene.file;
    let h = f.scene.step_s;
    let drive_params = DriveParams::default();
    let setup = RigSetup {
        air_pressure_pa: f.rig.air_pressure_bar * 1e5,
        stroke_m: f.rig.stroke_m,
        heave_m: scene.wave.at(0.0, scene.ramp_s).0,
        rack_force_n: 0.0,
        drive_inertia_kg: drive_params.reflected_inertia_kg(),
    };
    let mut plant = Plant::new(&scene.model, &setup, h);
    let mut drive = Drive::new(
        drive_params,
        (f.sensors.seed as f64 * 0.618_034).fract() * std::f64::consts::TAU,
    );
    let mut sensors = Sensors::new(f.sensors);
    let mut logger = Logger::new(f.sensors.seed);
    let mut log = Log::new(&scene.source);
    log.meta = vec![
        (
            "rig".into(),
            "crowntwin simulation of the scaled CMC 1:7 on Stewart platform".into(),
        ),
        ("scene".into(), f.scene.name.clone()),
        ("wave".into(), format!("{:?}", f.wave).to_lowercase()),
        ("air_pressure_set_bar".into(), format!("{}", f.rig.air_pressure_bar)),
        (
            "drill_string".into(),
            format!("{:?}", f.rig.drill_string).to_lowercase(),
        ),
        ("control_mode".into(), format!("{:?}", f.control.mode).to_lowercase()),
        (
            "model_effects".into(),
            scene
                .model
                .effect_ids()
                .iter()
                .map(|e| e.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        ),
        ("sampling".into(), "PLC log, about 15 ms, irregular".into()),
    ];
    let mut truth = ExtraTopic {
        topic: "/sim/truth".into(),
        fields: TRUTH_FIELDS
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
        rows: Vec::new(),
    };

    let steps = (f.scene.duration_s / h).round() as usize;
    let plc_every = ((PLC_CYCLE_S / h).round() as usize).max(1);
    let mut torque_sp = 0.0;
    let mut measured_rpm = 0.0;
    let mut prev: Option<(Sample, Vec<f64>)> = None;
    let wall = Instant::now();
    let report_every = (steps / 100).max(1);
    for k in 1..=steps {
        let t = k as f64 * h;
        let (z, zd) = scene.wave.at(t, scene.ramp_s);
        let drive_out = drive.step(torque_sp, measured_rpm, plant.outputs().stroke_rate_mps, t, h);
        plant.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: drive_out.force_n,
        });
        if k % plc_every == 0 {
            let o = plant.outputs();
            let sample = sensors.read(&Truth {
                t_s: t,
                heave_m: z,
                heave_vel_mps: zd,
                stroke_m: o.stroke_m,
                stroke_rate_mps: o.stroke_rate_mps,
                p_air_pa: o.p_air_pa,
                p_fluid_pa: o.p_fluid_pa,
                rack_n: o.rack_force_n,
                hook_n: o.hook_n,
                wob_n: o.wob_n,
                motor_rpm: drive_out.speed_rpm,
                torque_sp_nm: torque_sp,
            });
            measured_rpm = sample.v[ix::SPEED];
            torque_sp = match f.control.mode {
                Mode::Follow => 0.0,
            };
            let row = truth_row(o, &drive_out);
            if let Some(stamp) = logger.due(t) {
                // PLC Log holds the PLC's latest values at its own timestamp.
                let (s, r) = match &prev {
                    Some((ps, pr)) if stamp < t - 1e-9 => (*ps, pr.clone()),
                    _ => (sample, row.clone()),
                };
                // PLC Log writes each channel at its own resolution.
                let mut v = s.v;
                for (x, c) in v.iter_mut().zip(CHANNELS.iter()) {
                    let scale = 10f64.powi(c.decimals as i32);
                    *x = (*x * scale).round() / scale;
                }
                log.push(&Sample { t_s: stamp, v });
                truth.rows.push((stamp, r));
            }
            prev = Some((sample, row));
        }
        if k % report_every == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let summary = summarize(scene, &log, wall_s);
    RunOutput { log, truth, summary }
}

fn summarize(scene: &Scene, log: &Log, wall_s: f64) -> Summary {
    let f = &scene.file;
    let after: Vec<usize> = (0..log.len()).filter(|&i| log.t[i] >= scene.ramp_s).collect();
    let pick = |c: usize| -> Vec<f64> {
        log.col(c)
            .map_or_else(Vec::new, |col| after.iter().map(|&i| col[i]).collect())
    };
    let (mean, rms, min, max) = dsp::stats(&pick(ix::HOOK));
    let (p_mean, ..) = dsp::stats(&pick(ix::P_AIR));
    Summary {
        scene: f.scene.name.clone(),
        effects: scene
            .model
            .effect_ids()
            .iter()
            .map(|e| e.as_str().to_string())
            .collect(),
        controller: format!("{:?}", f.control.mode).to_lowercase(),
        hookload_mean_n: mean,
        hookload_rms_n: rms,
        hookload_min_n: min,
        hookload_max_n: max,
        air_pressure_mean_bar: p_mean,
        samples: log.len(),
        ramp_s: scene.ramp_s,
        sim_seconds: f.scene.duration_s,
        wall_seconds: wall_s,
        realtime_factor: f.scene.duration_s / wall_s.max(1e-9),
        step_s: f.scene.step_s,
    }
}

/// Writes a run's outputs into `dir`: run.csv, run.mcap, summary.json (as the scene asks).
pub fn write_outputs(scene: &Scene, out: &RunOutput, dir: &Path) -> Result<Vec<String>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let mut written = Vec::new();
    if scene.file.output.csv {
        let p = dir.join("run.csv");
        out.log.write_csv(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        written.push(p.display().to_string());
    }
    if scene.file.output.mcap {
        let p = dir.join("run.mcap");
        mcap_io::write_log(&out.log, std::slice::from_ref(&out.truth), &p).map_err(|e| e.to_string())?;
        written.push(p.display().to_string());
    }
    let p = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&out.summary).map_err(|e| e.to_string())?;
    std::fs::write(&p, json + "\n").map_err(|e| format!("{}: {e}", p.display()))?;
    written.push(p.display().to_string());
    Ok(written)
}

/// Real-time factor of the bare reduced model (no sensors, no logger) on a wave: simulated
/// seconds per wall second, and the steps taken.
pub fn bench_plant(
    model: &crate::sim::model::Model,
    wave: &crate::sim::waves::Wave,
    pressure_bar: f64,
    duration_s: f64,
    h: f64,
) -> (f64, usize, f64) {
    let setup = RigSetup {
        air_pressure_pa: pressure_bar * 1e5,
        ..Default::default()
    };
    let mut plant = Plant::new(model, &setup, h);
    let steps = (duration_s / h).round() as usize;
    let wall = Instant::now();
    let mut acc = 0.0;
    for k in 1..=steps {
        let t = k as f64 * h;
        let (z, zd) = wave.at(t, 10.0);
        plant.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: 0.0,
        });
        acc += plant.outputs().hook_n;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    (duration_s / wall_s, steps, acc / steps as f64)
}
