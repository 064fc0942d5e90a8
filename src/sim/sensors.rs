//! Sensor models producing the rig-log channels (`data::channels`) from the plant's state, and
//! the PLC Log sampler (§5, §7.1).
//!
//! - Load cells WT001–WT003: ±5 kN on a 14-bit 4–20 mA input (0.61 N steps), noise 4.5 N RMS
//!   (the logs at rest).
//! - Pressure transmitters PT001/PT002: 0–25 bar on 14 bits (1.5 mbar steps), noise 2.8 mbar.
//! - Wire encoder GT001: 12 bits per 334.1 mm drum turn (0.082 mm steps, §5.5), noise 0.02 mm.
//! - MRU: a heave filter (second-order high-pass on the double-integrated acceleration, period
//!   100 s, ζ = 1/√2). On wave 3 its error is 15 mm RMS, the 15.2 mm §7.2 measured, with the
//!   phase lead and overshoot at reversals of Fig. 7.2; noise 0.02 mm, 0.03 mm/s.
//! - Drive speed (0.1 rpm, noise 2 rpm) and the torque setpoint as the PLC sends it.
//!
//! Noise and quantisation are switchable; noise is seeded.

use crate::data::channels::{N, Sample, ix};
use crate::sim::effects::custom::SensorTerms;
use crate::sim::rng::Rng;
use std::f64::consts::{FRAC_1_SQRT_2, TAU};

/// What sensors see of the rig at one PLC cycle.
#[derive(Debug, Clone, Copy, Default)]
pub struct Truth {
    /// Time, s.
    pub t_s: f64,
    /// Platform heave, m.
    pub heave_m: f64,
    /// Platform heave velocity, m/s.
    pub heave_vel_mps: f64,
    /// Stroke, m.
    pub stroke_m: f64,
    /// Stroke rate, m/s.
    pub stroke_rate_mps: f64,
    /// Air pressure (gauge), Pa.
    pub p_air_pa: f64,
    /// Fluid pressure at the cylinders (gauge), Pa.
    pub p_fluid_pa: f64,
    /// Rack force at WT001, N.
    pub rack_n: f64,
    /// Hook tension, N.
    pub hook_n: f64,
    /// Force at the floor, N.
    pub wob_n: f64,
    /// Motor speed, rpm.
    pub motor_rpm: f64,
    /// Torque setpoint, Nm.
    pub torque_sp_nm: f64,
    /// The plant's state as custom effects read it ([`crate::sim::effects::custom::var`]): what a
    /// sensor term may depend on besides its channel's truth.
    pub vars: [f64; crate::sim::effects::custom::var::N],
}

impl Truth {
    /// What the sensors see at time `t_s`: the platform's heave and velocity, the plant's
    /// outputs, the drive's motor speed and the torque setpoint the PLC holds.
    pub fn of_plant(
        t_s: f64,
        (heave_m, heave_vel_mps): (f64, f64),
        o: &crate::sim::plant::Outputs,
        motor_rpm: f64,
        torque_sp_nm: f64,
    ) -> Truth {
        Truth {
            t_s,
            heave_m,
            heave_vel_mps,
            stroke_m: o.stroke_m,
            stroke_rate_mps: o.stroke_rate_mps,
            p_air_pa: o.p_air_pa,
            p_fluid_pa: o.p_fluid_pa,
            rack_n: o.rack_force_n,
            hook_n: o.hook_n,
            wob_n: o.wob_n,
            motor_rpm,
            torque_sp_nm,
            vars: o.custom_vars(heave_vel_mps),
        }
    }
}

/// Sensor options.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Add measurement noise.
    pub noise: bool,
    /// Quantise to the 14-bit inputs and the encoder's steps.
    pub quantize: bool,
    /// Seed of the noise.
    pub seed: u64,
    /// MRU heave-filter period, s.
    pub mru_period_s: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            noise: true,
            quantize: true,
            seed: 1,
            mru_period_s: 100.0,
        }
    }
}

/// Step of the load cells' 14-bit input over ±5 kN, N.
pub const LOAD_LSB_N: f64 = 10_000.0 / 16384.0;
/// Step of the pressure transmitters' 14-bit input over 0–25 bar, bar.
pub const PRESSURE_LSB_BAR: f64 = 25.0 / 16384.0;
/// Step of the wire encoder (12 bits per 334.1 mm drum turn, §5.5), m.
pub const ENCODER_LSB_M: f64 = 0.3341 / 4096.0;
/// Load cells' noise, N RMS (the rig logs at rest).
pub const LOAD_NOISE_N: f64 = 4.5;
/// Pressure transmitters' noise, bar RMS.
pub const PRESSURE_NOISE_BAR: f64 = 0.0028;
/// Wire encoder's noise, m RMS.
pub const ENCODER_NOISE_M: f64 = 2e-5;
/// Drive speed's noise, rpm RMS.
pub const SPEED_NOISE_RPM: f64 = 2.0;

/// What a channel's sensor cannot tell apart, in log units: the RMS of its noise and of its
/// quantisation (a step q adds q/√12), with noise and quantisation on. None for channels that
/// are not sensors of the plant (commands, the MRU, the drive).
pub fn noise_floor(channel: usize) -> Option<f64> {
    let f = |sigma: f64, lsb: f64| (sigma * sigma + lsb * lsb / 12.0).sqrt();
    match channel {
        ix::HOOK | ix::RACK | ix::WOB => Some(f(LOAD_NOISE_N, LOAD_LSB_N)),
        ix::P_AIR | ix::P_FLUID => Some(f(PRESSURE_NOISE_BAR, PRESSURE_LSB_BAR)),
        ix::STROKE => Some(f(ENCODER_NOISE_M, ENCODER_LSB_M)),
        _ => None,
    }
}

/// The MRU's heave filter: y = z − G(s)·z with G = (2ζω0 s + ω0²)/(s² + 2ζω0 s + ω0²), i.e.
/// the high-pass H(s) = s²/(s² + 2ζω0 s + ω0²) applied to the true heave.
#[derive(Debug, Clone, Copy)]
pub struct Mru {
    w0: f64,
    zeta: f64,
    x1: f64,
    x2: f64,
}

impl Mru {
    /// A filter of period `period_s` at rest.
    pub fn new(period_s: f64) -> Mru {
        Mru {
            w0: TAU / period_s,
            zeta: FRAC_1_SQRT_2,
            x1: 0.0,
            x2: 0.0,
        }
    }

    /// Advances by dt with true heave z and velocity v; returns (heave, velocity) estimates.
    pub fn update(&mut self, z: f64, v: f64, dt: f64) -> (f64, f64) {
        let (w0, zeta) = (self.w0, self.zeta);
        let x2dot = -w0 * w0 * self.x1 - 2.0 * zeta * w0 * self.x2 + z;
        self.x2 += dt * x2dot;
        self.x1 += dt * self.x2;
        let low = w0 * w0 * self.x1 + 2.0 * zeta * w0 * self.x2;
        let low_dot = w0 * w0 * self.x2 + 2.0 * zeta * w0 * x2dot;
        (z - low, v - low_dot)
    }
}

/// The sensors of the rig.
#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorConfig,
    rng: Rng,
    mru: Mru,
    last_t: Option<f64>,
    /// The model's sensor terms (custom effects of kind sensor): the truth they map is what
    /// the noise and the 14-bit inputs then act on.
    terms: SensorTerms,
    fault: Option<String>,
}

impl Sensors {
    /// Sensors with options.
    pub fn new(cfg: SensorConfig) -> Sensors {
        Sensors {
            cfg,
            rng: Rng::new(cfg.seed),
            mru: Mru::new(cfg.mru_period_s),
            last_t: None,
            terms: SensorTerms::default(),
            fault: None,
        }
    }

    /// Sensors whose channels read through the model's sensor terms (a gain error, an offset,
    /// a lag: custom effects of kind sensor, docs/rig.md §6).
    pub fn with_terms(cfg: SensorConfig, terms: SensorTerms) -> Sensors {
        Sensors {
            terms,
            ..Sensors::new(cfg)
        }
    }

    /// The first sensor term that read a non-finite value (the reading is then NaN, which the
    /// PLC's safety layer trips on), if any.
    pub fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }

    fn noise(&mut self, sigma: f64) -> f64 {
        if self.cfg.noise { sigma * self.rng.gauss() } else { 0.0 }
    }

    fn q(&self, x: f64, lsb: f64, lo: f64, hi: f64) -> f64 {
        if self.cfg.quantize {
            ((x / lsb).round() * lsb).clamp(lo, hi)
        } else {
            x
        }
    }

    /// Reads every channel (log units) at one PLC cycle.
    pub fn read(&mut self, tr: &Truth) -> Sample {
        let dt = self.last_t.map_or(0.0, |t0| (tr.t_s - t0).max(0.0));
        self.last_t = Some(tr.t_s);
        let (mh, mv) = self.mru.update(tr.heave_m, tr.heave_vel_mps, dt);
        let mut v = [0.0; N];
        v[ix::HEAVE] = tr.heave_m;
        v[ix::MRU_HEAVE] = mh + self.noise(2e-5);
        v[ix::MRU_VEL] = mv + self.noise(3e-5);
        // What each transducer sees: the truth, through the model's sensor terms if any.
        let mut x = [0.0; N];
        x[ix::STROKE] = tr.stroke_m;
        x[ix::P_AIR] = tr.p_air_pa * 1e-5;
        x[ix::P_FLUID] = tr.p_fluid_pa * 1e-5;
        x[ix::RACK] = tr.rack_n;
        x[ix::HOOK] = tr.hook_n;
        x[ix::WOB] = tr.wob_n;
        if !self.terms.is_empty() {
            let mut vars = tr.vars;
            vars[crate::sim::effects::custom::var::T] = tr.t_s;
            if let Err(e) = self.terms.apply(&mut vars, &mut x) {
                self.fault.get_or_insert(e.to_string());
            }
        }
        let s = x[ix::STROKE] + self.noise(ENCODER_NOISE_M);
        v[ix::STROKE] = self.q(s, ENCODER_LSB_M, 0.0, 5.0);
        let pa = x[ix::P_AIR] + self.noise(PRESSURE_NOISE_BAR);
        let pf = x[ix::P_FLUID] + self.noise(PRESSURE_NOISE_BAR);
        v[ix::P_AIR] = self.q(pa, PRESSURE_LSB_BAR, 0.0, 25.0);
        v[ix::P_FLUID] = self.q(pf, PRESSURE_LSB_BAR, 0.0, 25.0);
        let (r, hk, wb) = (
            x[ix::RACK] + self.noise(LOAD_NOISE_N),
            x[ix::HOOK] + self.noise(LOAD_NOISE_N),
            x[ix::WOB] + self.noise(LOAD_NOISE_N),
        );
        v[ix::RACK] = self.q(r, LOAD_LSB_N, -5000.0, 5000.0);
        v[ix::HOOK] = self.q(hk, LOAD_LSB_N, -5000.0, 5000.0);
        v[ix::WOB] = self.q(wb, LOAD_LSB_N, -5000.0, 5000.0);
        v[ix::SPEED] = tr.motor_rpm + self.noise(SPEED_NOISE_RPM);
        v[ix::TORQUE_SP] = tr.torque_sp_nm;
        Sample { t_s: tr.t_s, v }
    }
}

/// PLC Log's sampler: about every 15 ms, irregular (12–18 ms), now and then a sample missing
/// (§7.1, the rig logs). Values are held from the PLC's cycle.
#[derive(Debug, Clone)]
pub struct Logger {
    rng: Rng,
    next_t: f64,
}

impl Logger {
    /// A logger whose first sample falls in the first 20 ms.
    pub fn new(seed: u64) -> Logger {
        let mut rng = Rng::new(seed ^ 0x5EED_1065);
        let next_t = 0.012 + 0.008 * rng.uniform();
        Logger { rng, next_t }
    }

    /// Whether a sample is due at time `t`; if so, returns its timestamp (0.1 ms resolution)
    /// and schedules the next.
    pub fn due(&mut self, t: f64) -> Option<f64> {
        if t + 1e-12 < self.next_t {
            return None;
        }
        let stamp = (self.next_t * 1e4).round() * 1e-4;
        loop {
            self.next_t += 0.012 + 0.006 * self.rng.uniform();
            // About one sample in 600 is lost by the logger.
            if self.rng.uniform() > 1.0 / 600.0 {
                break;
            }
        }
        Some(stamp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::waves::Wave;

    #[test]
    fn mru_error_on_wave3_is_what_the_thesis_measured() {
        // §7.2: MRU RMS error 15.2 mm on wave 3.
        let mut mru = Mru::new(100.0);
        let dt = 0.002;
        let (mut se, mut n) = (0.0, 0);
        for i in 0..(300.0 / dt) as usize {
            let t = i as f64 * dt;
            let (z, v) = Wave::Wave3.at(t, 10.0);
            let (zh, _) = mru.update(z, v, dt);
            if t > 10.0 {
                se += (zh - z).powi(2);
                n += 1;
            }
        }
        let rms_mm = 1000.0 * (se / n as f64).sqrt();
        assert!((rms_mm - 15.2).abs() < 1.5, "MRU error {rms_mm} mm");
    }

    #[test]
    fn quantisation_steps_are_the_14_bit_ones() {
        let mut s = Sensors::new(SensorConfig {
            noise: false,
            quantize: true,
            seed: 0,
            mru_period_s: 100.0,
        });
        let r = s.read(&Truth {
            hook_n: 1904.9,
            p_air_pa: 6.0059e5,
            stroke_m: 0.5,
            ..Default::default()
        });
        let k = r.v[ix::HOOK] / LOAD_LSB_N;
        assert!((k - k.round()).abs() < 1e-9);
        assert!((LOAD_LSB_N - 0.6104).abs() < 1e-3 && (PRESSURE_LSB_BAR - 0.001526).abs() < 1e-5);
    }

    #[test]
    fn logger_samples_about_every_15_ms() {
        let mut lg = Logger::new(3);
        let mut stamps = Vec::new();
        for i in 0..60_000 {
            if let Some(t) = lg.due(i as f64 * 0.002) {
                stamps.push(t);
            }
        }
        let dts: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
        let mean = dts.iter().sum::<f64>() / dts.len() as f64;
        assert!((mean - 0.015).abs() < 0.001, "mean {mean}");
        assert!(dts.iter().all(|&d| d > 0.0));
    }
}
