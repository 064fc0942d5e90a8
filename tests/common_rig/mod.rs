//! A scene run with every plant step recorded: the exact inputs the plant saw (platform heave
//! and velocity, the drive's force) and its outputs, beside the rig log the PLC Log wrote.
//! The loop is `headless::RigLoop` + `headless::run`'s logging step for step; the tests check
//! that its log is the one `headless::run` writes, so the recording is the run's.

#![allow(dead_code)]

use crowntwin::control::Measurements;
use crowntwin::data::channels::{CHANNELS, Sample, ix};
use crowntwin::data::csvlog::Log;
use crowntwin::headless;
use crowntwin::scene::Scene;
use crowntwin::sim::drive::Drive;
use crowntwin::sim::plant::{Inputs, Outputs, Plant, RigSetup};
use crowntwin::sim::sensors::{Logger, Sensors, Truth};
use crowntwin::sim::waves::WaveSampler;

/// One plant step of the run.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    /// Inputs of the step.
    pub inputs: Inputs,
    /// Outputs at its end.
    pub out: Outputs,
}

/// A recorded run.
pub struct Recorded {
    /// The rig log.
    pub log: Log,
    /// Plant step, s.
    pub h: f64,
    /// PLC cycle, s.
    pub cycle_s: f64,
    /// Steps 1..=n (index 0 is step 1, ending at t = h).
    pub steps: Vec<Step>,
    /// The set-up the plant started from.
    pub setup: RigSetup,
    /// Outputs at t = 0.
    pub out0: Outputs,
    /// For each log sample, the plant step whose end the sample shows (the latest PLC cycle at
    /// or before the stamp).
    pub step_of_sample: Vec<usize>,
}

impl Recorded {
    /// Outputs at the end of step k (k = 0: the start).
    pub fn out_at(&self, k: usize) -> Outputs {
        if k == 0 { self.out0 } else { self.steps[k - 1].out }
    }
}

/// Runs `scene` recording every step.
pub fn record(scene: &Scene) -> Recorded {
    record_with_noise(scene, scene.file.sensors.seed)
}

/// [`record`] with the sensors' noise drawn from `noise_seed` (the drive's friction drift and
/// the logger's timing stay the scene's).
pub fn record_with_noise(scene: &Scene, noise_seed: u64) -> Recorded {
    record_with(scene, noise_seed, true)
}

/// [`record_with_noise`]; `speed_noise` false: the drive-speed channel reads the true motor
/// speed (the PLC's friction compensation then looks up the true speed), every other sensor
/// as the scene says (the same draws: the speed's noise is drawn and dropped).
pub fn record_with(scene: &Scene, noise_seed: u64, speed_noise: bool) -> Recorded {
    let f = &scene.file;
    let h = f.scene.step_s;
    let mut plc = headless::build_plc(scene).unwrap_or_else(|e| panic!("{e}"));
    let setup = RigSetup {
        air_pressure_pa: f.rig.air_pressure_bar * 1e5,
        stroke_m: f.rig.stroke_m,
        heave_m: scene.wave.at(0.0, scene.ramp_s).0,
        rack_force_n: 0.0,
        drive_inertia_kg: plc.drive().reflected_inertia_kg(),
    };
    let mut plant = Plant::new(&scene.model, &setup, h);
    let out0 = *plant.outputs();
    let plc_every = ((plc.cycle_s() / h).round() as u64).max(1);
    let mut drive = Drive::new(
        *plc.drive(),
        (f.sensors.seed as f64 * 0.618_034).fract() * std::f64::consts::TAU,
    );
    let mut sensors = Sensors::new(crowntwin::sim::sensors::SensorConfig {
        seed: noise_seed,
        ..f.sensors
    });
    let mut logger = Logger::new(f.sensors.seed);
    let mut log = Log::new(&scene.source);
    let (mut torque_sp, mut measured_rpm) = (0.0, 0.0);
    let steps_n = (f.scene.duration_s / h).round() as usize;
    let mut steps = Vec::with_capacity(steps_n);
    let mut step_of_sample = Vec::new();
    let mut prev: Option<(Sample, usize)> = None;
    // The heave as the runtime samples it.
    let mut wave = WaveSampler::new(scene.wave.clone(), scene.ramp_s, h);
    for k in 1..=steps_n as u64 {
        let t = k as f64 * h;
        let (z, zd) = wave.at_step(k);
        let d = drive.step(torque_sp, measured_rpm, plant.outputs().stroke_rate_mps, t, h);
        let inputs = Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: d.force_n,
        };
        plant.step(&inputs);
        let o = *plant.outputs();
        steps.push(Step { inputs, out: o });
        if !k.is_multiple_of(plc_every) {
            continue;
        }
        let mut sample = sensors.read(&Truth::of_plant(t, (z, zd), &o, d.speed_rpm, torque_sp));
        if !speed_noise {
            sample.v[ix::SPEED] = d.speed_rpm;
        }
        measured_rpm = sample.v[ix::SPEED];
        let out = plc.cycle(&Measurements::from_sample(&sample));
        torque_sp = out.torque_sp_nm;
        sample.v[ix::TORQUE_SP] = torque_sp + drive.compensation_nm(measured_rpm);
        if let Some(stamp) = logger.due(t) {
            let (s, ks) = match &prev {
                Some((ps, pk)) if stamp < t - 1e-9 => (*ps, *pk),
                _ => (sample, k as usize),
            };
            let mut v = s.v;
            for (x, c) in v.iter_mut().zip(CHANNELS.iter()) {
                let scale = 10f64.powi(c.decimals as i32);
                *x = (*x * scale).round() / scale;
            }
            log.push(&Sample { t_s: stamp, v });
            step_of_sample.push(ks);
        }
        prev = Some((sample, k as usize));
    }
    Recorded {
        log,
        h,
        cycle_s: plc.cycle_s(),
        steps,
        setup,
        out0,
        step_of_sample,
    }
}

/// A scene from TOML text (relative paths against `scenes/thesis`).
pub fn scene_from(text: &str) -> Scene {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/thesis");
    Scene::parse(text, "test scene", Some(&dir)).unwrap_or_else(|e| panic!("{e}"))
}

/// A thesis scene, shortened to `secs`.
pub fn thesis_scene(name: &str, secs: f64) -> Scene {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenes/thesis/{name}.toml"));
    let mut s = Scene::load(&p).unwrap_or_else(|e| panic!("{e}"));
    s.file.scene.duration_s = secs;
    s
}
