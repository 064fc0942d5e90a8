//! Replay: drive the model with a log's measured inputs (`heave_cmd_m`, `wt001_rack_N`),
//! start it from an equilibrium consistent with the first samples, and evaluate it at the
//! log's own irregular timestamps.

use crate::data::channels::{CHANNELS, ix};
use crate::data::csvlog::{Log, LogError};
use crate::sim::model::Model;
use crate::sim::plant::{Inputs, Plant, RigSetup};
use crate::sim::waves::interp_with_slope;

/// Output channels compared with the model, in this order.
pub const OUT_CHANNELS: [usize; 5] = [ix::HOOK, ix::P_AIR, ix::P_FLUID, ix::STROKE, ix::WOB];

/// Fixed scale of each output's sensor, in log units (the normalisation of residuals):
/// load cells 0.2 % of 5 kN = 10 N, pressure transmitters 0.2 % of 25 bar = 0.05 bar (§5.4),
/// wire encoder 0.5 mm (the 0.54 mm RMS measured in §7.2).
pub const SENSOR_SCALE: [f64; 5] = [10.0, 0.05, 0.05, 0.0005, 10.0];

/// Integration step used for replay and fitting, s: 2 ms keeps the hookload within 1 N of a
/// step-halved reference (tests/integration.rs) at half the cost of 1 ms.
pub const REPLAY_STEP_S: f64 = 2e-3;

/// Name of output k.
pub fn out_name(k: usize) -> &'static str {
    CHANNELS[OUT_CHANNELS[k]].name
}

/// A log prepared for replay: inputs, measured outputs and the starting equilibrium.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Name (the log's file).
    pub name: String,
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Heave command, m.
    pub heave: Vec<f64>,
    /// Rack force, N.
    pub rack: Vec<f64>,
    /// Measured outputs (log units) in [`OUT_CHANNELS`] order; None where the log lacks one.
    pub measured: [Option<Vec<f64>>; 5],
    /// Starting equilibrium.
    pub setup: RigSetup,
}

impl Experiment {
    /// Prepares a log. Needs heave, rack force, air pressure and stroke.
    pub fn from_log(log: &Log) -> Result<Experiment, LogError> {
        let heave = log.require(ix::HEAVE)?.to_vec();
        let rack = log.require(ix::RACK)?.to_vec();
        let p_air = log.require(ix::P_AIR)?;
        let stroke = log.require(ix::STROKE)?;
        if log.len() < 10 {
            return Err(LogError { file: log.source.clone(), line: 0, message: format!("{} samples is too short to replay", log.len()) });
        }
        // Equilibrium from the first 0.3 s (at least 5 samples): the rig is at rest before the ramp.
        let n0 = log.t.iter().take_while(|&&t| t < log.t[0] + 0.3).count().max(5).min(log.len());
        let mean = |x: &[f64]| x[..n0].iter().sum::<f64>() / n0 as f64;
        let setup = RigSetup {
            air_pressure_pa: mean(p_air) * 1e5,
            stroke_m: mean(stroke),
            heave_m: mean(&heave),
            rack_force_n: mean(&rack),
            drive_inertia_kg: 0.0,
        };
        let measured = std::array::from_fn(|k| log.col(OUT_CHANNELS[k]).map(|c| c.to_vec()));
        Ok(Experiment { name: log.source.clone(), t: log.t.clone(), heave, rack, measured, setup })
    }

    /// Index of the first sample at or after time `t`.
    pub fn index_at(&self, t: f64) -> usize {
        self.t.partition_point(|&x| x < t)
    }
}

/// The model's outputs and some states at the log's timestamps (up to the last one simulated).
#[derive(Debug, Clone, Default)]
pub struct Prediction {
    /// Outputs in [`OUT_CHANNELS`] order, log units.
    pub out: [Vec<f64>; 5],
    /// Stroke rate, m/s.
    pub stroke_rate: Vec<f64>,
    /// Seal friction, N.
    pub friction: Vec<f64>,
    /// Number of samples predicted (prefix of the log).
    pub len: usize,
    /// Whether the simulation blew up (non-finite state); the prediction stops there.
    pub diverged: bool,
}

/// Simulates `model` on `exp` from its start up to sample index `until` (exclusive).
pub fn simulate(model: &Model, exp: &Experiment, until: usize, h: f64) -> Prediction {
    let until = until.min(exp.t.len());
    let mut pred = Prediction::default();
    for v in pred.out.iter_mut() {
        v.reserve(until);
    }
    if until == 0 {
        return pred;
    }
    let mut plant = Plant::new(model, &exp.setup, h);
    let t0 = exp.t[0];
    let mut prev = *plant.outputs();
    let mut t_prev = t0;
    let mut i = 0;
    let mut k = 0usize;
    // The first sample is the equilibrium itself.
    while i < until && exp.t[i] <= t0 {
        push(&mut pred, &prev, &prev, 0.0);
        i += 1;
    }
    while i < until {
        k += 1;
        let t = t0 + k as f64 * h;
        let (z, zd) = interp_with_slope(&exp.t, &exp.heave, t);
        // The rack force is held between samples (the PLC's values are held).
        let j = exp.t.partition_point(|&x| x <= t).saturating_sub(1);
        plant.step(&Inputs { heave_m: z, heave_vel_mps: zd, rack_force_n: exp.rack[j] });
        let cur = *plant.outputs();
        if !(cur.hook_n.is_finite() && cur.p_fluid_pa.is_finite() && cur.stroke_m.is_finite()) {
            pred.diverged = true;
            break;
        }
        while i < until && exp.t[i] <= t {
            let a = ((exp.t[i] - t_prev) / h).clamp(0.0, 1.0);
            push(&mut pred, &prev, &cur, a);
            i += 1;
        }
        prev = cur;
        t_prev = t;
    }
    pred.len = pred.out[0].len();
    pred
}

fn push(pred: &mut Prediction, a: &crate::sim::plant::Outputs, b: &crate::sim::plant::Outputs, w: f64) {
    let l = |x: f64, y: f64| x + w * (y - x);
    pred.out[0].push(l(a.hook_n, b.hook_n));
    pred.out[1].push(l(a.p_air_pa, b.p_air_pa) * 1e-5);
    pred.out[2].push(l(a.p_fluid_pa, b.p_fluid_pa) * 1e-5);
    pred.out[3].push(l(a.stroke_m, b.stroke_m));
    pred.out[4].push(l(a.wob_n, b.wob_n));
    pred.stroke_rate.push(l(a.stroke_rate_mps, b.stroke_rate_mps));
    pred.friction.push(l(a.friction_n, b.friction_n));
}
