//! Replay: drive the model with a log's measured inputs (`heave_cmd_m`, `wt001_rack_N`),
//! start it from an equilibrium consistent with the first samples, and evaluate it at the
//! log's own irregular timestamps.

use crate::data::channels::{CHANNELS, ix};
use crate::data::csvlog::{Log, LogError};
use crate::sim::model::Model;
use crate::sim::plant::{Inputs, Plant, RigSetup};

/// Output channels compared with the model, in this order.
pub const OUT_CHANNELS: [usize; 5] = [ix::HOOK, ix::P_AIR, ix::P_FLUID, ix::STROKE, ix::WOB];

/// Fixed scale of each output's sensor, in log units (the normalisation of residuals): the
/// sensor's noise floor, what it can tell apart. Load cells 5 N (4.6 N RMS at rest in the
/// rig logs), pressure transmitters 5 mbar (3 mbar RMS at rest, 1.5 mbar steps of the 14-bit
/// input), wire encoder 0.2 mm (2.5 steps of its 12-bit drum). With these, a residual of the
/// sensor's noise weighs the same in every channel, so effects that show mainly in the
/// pressures (accumulator friction, heat transfer, the orifice) or in the stroke (string
/// compliance) are not drowned by the hookload.
pub const SENSOR_SCALE: [f64; 5] = [5.0, 0.005, 0.005, 0.0002, 5.0];

/// Integration step used for replay and fitting, s: 2 ms keeps the hookload within 1 N of a
/// step-halved reference (tests/integration.rs) at half the cost of 1 ms.
pub const REPLAY_STEP_S: f64 = 2e-3;

/// Half width of the local quadratic fits that smooth the heave command, s.
pub const HEAVE_SMOOTH_HALF_S: f64 = 0.05;

/// The starting equilibrium is the mean of the first this many seconds of a log ...
pub const EQUILIBRIUM_S: f64 = 0.3;
/// ... and of at least this many samples.
pub const EQUILIBRIUM_MIN_SAMPLES: usize = 5;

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
    /// Heave command, m, smoothed (see [`smooth_quadratic`]).
    pub heave: Vec<f64>,
    /// Heave velocity at the samples, m/s, from the same local fits.
    pub heave_vel: Vec<f64>,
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
        let (heave, heave_vel) = smooth_quadratic(&log.t, log.require(ix::HEAVE)?, HEAVE_SMOOTH_HALF_S);
        // WT001 as logged. Its spikes at reversals are real forces on the crown block (the
        // drive's uncompensated friction inside the PLC's ±5 rpm dead band, §6.4): filtering
        // them out made the April and demo replays worse.
        let rack = log.require(ix::RACK)?.to_vec();
        let p_air = log.require(ix::P_AIR)?;
        let stroke = log.require(ix::STROKE)?;
        if log.len() < 10 {
            return Err(LogError {
                file: log.source.clone(),
                line: 0,
                message: format!("{} samples is too short to replay", log.len()),
            });
        }
        // Equilibrium from the first 0.3 s (at least 5 samples): the rig is at rest before the ramp.
        let n0 = log
            .t
            .iter()
            .take_while(|&&t| t < log.t[0] + EQUILIBRIUM_S)
            .count()
            .max(EQUILIBRIUM_MIN_SAMPLES)
            .min(log.len());
        let mean = |x: &[f64]| x[..n0].iter().sum::<f64>() / n0 as f64;
        let setup = RigSetup {
            air_pressure_pa: mean(p_air) * 1e5,
            stroke_m: mean(stroke),
            heave_m: mean(&heave),
            rack_force_n: mean(&rack),
            drive_inertia_kg: 0.0,
        };
        let measured = std::array::from_fn(|k| log.col(OUT_CHANNELS[k]).map(|c| c.to_vec()));
        Ok(Experiment {
            name: log.source.clone(),
            t: log.t.clone(),
            heave,
            heave_vel,
            rack,
            measured,
            setup,
        })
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
    let mut seg = 0usize;
    // The first sample is the equilibrium itself.
    while i < until && exp.t[i] <= t0 {
        push(&mut pred, &prev, &prev, 0.0);
        i += 1;
    }
    while i < until {
        k += 1;
        let t = t0 + k as f64 * h;
        while seg + 1 < exp.t.len() && exp.t[seg + 1] <= t {
            seg += 1;
        }
        let (z, zd) = hermite_at(&exp.t, &exp.heave, &exp.heave_vel, seg, t);
        // Between log samples the rack force is interpolated linearly: the logger holds the
        // PLC's latest value, so the sample is the force at its timestamp and a hold would
        // add half a sampling interval of lag (7.5 ms: 27° at the string's 10 Hz).
        let rack = if seg + 1 < exp.t.len() {
            let (t0, t1) = (exp.t[seg], exp.t[seg + 1]);
            exp.rack[seg] + (exp.rack[seg + 1] - exp.rack[seg]) * ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
        } else {
            exp.rack[exp.t.len() - 1]
        };
        plant.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: rack,
        });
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

/// Local quadratic least-squares fits over ±`half_s` seconds (Savitzky–Golay on an irregular
/// grid): smoothed values and derivatives. The logged heave command carries 10 µm steps (five
/// decimals), which as finite differences over 15 ms are ±0.7 mm/s of velocity noise — a
/// third of the seals' Stribeck velocity; the platform's motion itself is smooth.
pub fn smooth_quadratic(t: &[f64], y: &[f64], half_s: f64) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    let mut ys = vec![0.0; n];
    let mut ds = vec![0.0; n];
    let (mut lo, mut hi) = (0usize, 0usize);
    for i in 0..n {
        while t[lo] < t[i] - half_s {
            lo += 1;
        }
        while hi + 1 < n && t[hi + 1] <= t[i] + half_s {
            hi += 1;
        }
        (ys[i], ds[i]) = quadratic_at(t, y, i, lo, hi);
    }
    (ys, ds)
}

/// Value and derivative at sample `i` of the least-squares quadratic through samples
/// `lo..=hi`; with fewer than 4 samples (or a singular fit), the sample itself and the
/// central difference of its neighbours.
pub(crate) fn quadratic_at(t: &[f64], y: &[f64], i: usize, lo: usize, hi: usize) -> (f64, f64) {
    let n = t.len();
    // Normal equations of y ≈ a + b·x + c·x², x = t − t_i.
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for j in lo..=hi {
        let x = t[j] - t[i];
        let p = [1.0, x, x * x];
        for a in 0..3 {
            r[a] += p[a] * y[j];
            for b in 0..3 {
                m[a][b] += p[a] * p[b];
            }
        }
    }
    match solve3(m, r) {
        Some(c) if hi - lo >= 3 => (c[0], c[1]),
        _ => {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let d = if t[b] > t[a] {
                (y[b] - y[a]) / (t[b] - t[a])
            } else {
                0.0
            };
            (y[i], d)
        }
    }
}

fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if d.abs() < 1e-300 {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut a = m;
        for row in 0..3 {
            a[row][k] = r[row];
        }
        *o = det(a) / d;
    }
    Some(out)
}

/// Cubic Hermite interpolation of (t, y, dy/dt) at `x` in the segment starting at sample
/// `seg` (t[seg] ≤ x): value and derivative, held after the last sample.
#[inline]
pub fn hermite_at(t: &[f64], y: &[f64], d: &[f64], seg: usize, x: f64) -> (f64, f64) {
    let n = t.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    if seg + 1 >= n || x >= t[n - 1] {
        return (y[n - 1], 0.0);
    }
    let i = seg + 1;
    let (t0, t1) = (t[i - 1], t[i]);
    let hh = t1 - t0;
    if hh <= 0.0 {
        return (y[i], d[i]);
    }
    let s = (x - t0) / hh;
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    let v = h00 * y[i - 1] + h10 * hh * d[i - 1] + h01 * y[i] + h11 * hh * d[i];
    let dv = ((6.0 * s2 - 6.0 * s) * y[i - 1]
        + (3.0 * s2 - 4.0 * s + 1.0) * hh * d[i - 1]
        + (-6.0 * s2 + 6.0 * s) * y[i]
        + (3.0 * s2 - 2.0 * s) * hh * d[i])
        / hh;
    (v, dv)
}

/// The model's outputs in [`OUT_CHANNELS`] order (log units), stroke rate and friction,
/// interpolated a fraction `w` of the way from outputs `a` to `b`.
pub(crate) fn interpolate(
    a: &crate::sim::plant::Outputs,
    b: &crate::sim::plant::Outputs,
    w: f64,
) -> ([f64; 5], f64, f64) {
    let l = |x: f64, y: f64| x + w * (y - x);
    (
        [
            l(a.hook_n, b.hook_n),
            l(a.p_air_pa, b.p_air_pa) * 1e-5,
            l(a.p_fluid_pa, b.p_fluid_pa) * 1e-5,
            l(a.stroke_m, b.stroke_m),
            l(a.wob_n, b.wob_n),
        ],
        l(a.stroke_rate_mps, b.stroke_rate_mps),
        l(a.friction_n, b.friction_n),
    )
}

fn push(pred: &mut Prediction, a: &crate::sim::plant::Outputs, b: &crate::sim::plant::Outputs, w: f64) {
    let (out, rate, friction) = interpolate(a, b, w);
    for (v, x) in pred.out.iter_mut().zip(out) {
        v.push(x);
    }
    pred.stroke_rate.push(rate);
    pred.friction.push(friction);
}
