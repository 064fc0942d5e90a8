//! Heave input (§2.2): the thesis's waves 1–3, a seeded irregular sea (JONSWAP), a plain sine,
//! and heave taken from a log. Heave z_p up +, m; all start through the Stewart platform's
//! start-up ramp (smootherstep over `ramp_s`, as the rig logs show: half amplitude at half
//! the ramp).

use crate::sim::params::BoundError;
use crate::sim::rng::Rng;
use std::f64::consts::TAU;

/// Full-scale to model scale (the rig is 1:7; amplitudes scale, periods are kept, §2.2).
pub const SCALE: f64 = 1.0 / 7.0;

/// Most components of an irregular sea (each is a sine evaluated every step).
pub const MAX_COMPONENTS: usize = 10_000;

/// Checks JONSWAP parameters before [`Irregular::jonswap`] sizes anything from them:
/// `hs_full_m` in (0, 30] m, `tp_s` in [1, 60] s, `gamma` in [1, 20] (DNV-RP-C205 §3.5.5 gives
/// 1–7), `n` in 1..=[`MAX_COMPONENTS`]. The error names the field and the limit.
pub fn check_jonswap(hs_full_m: f64, tp_s: f64, gamma: f64, n: usize) -> Result<(), BoundError> {
    if !(hs_full_m > 0.0 && hs_full_m <= 30.0) {
        return Err(BoundError::new("wave.hs_full_m", hs_full_m, "(0, 30] m"));
    }
    if !(1.0..=60.0).contains(&tp_s) {
        return Err(BoundError::new("wave.tp_s", tp_s, "[1, 60] s"));
    }
    if !(1.0..=20.0).contains(&gamma) {
        return Err(BoundError::new("wave.gamma", gamma, "[1, 20]"));
    }
    if !(1..=MAX_COMPONENTS).contains(&n) {
        return Err(BoundError::new("wave.components", n, format!("1..={MAX_COMPONENTS}")));
    }
    Ok(())
}

/// A heave signal.
#[derive(Debug, Clone)]
pub enum Wave {
    /// No motion.
    Still,
    /// Wave 1: z = 0.1·sin(2π·0.1·t) (eq. 2.3).
    Wave1,
    /// Wave 2: z = 0.26·sin(2π·0.08·t) (eq. 2.4).
    Wave2,
    /// Wave 3: z = sin(2πt/600)·(0.15·sin(2π·0.08t) + 0.1·sin(2π·0.11t)) (eq. 2.5).
    Wave3,
    /// A sine of given amplitude (m) and frequency (Hz).
    Sine {
        /// Amplitude, m.
        amplitude_m: f64,
        /// Frequency, Hz.
        freq_hz: f64,
    },
    /// Irregular sea: a sum of sines with JONSWAP amplitudes and seeded random phases.
    Irregular(Irregular),
    /// Heave from a log: linear interpolation between samples.
    Log {
        /// Sample times, s (increasing).
        t: Vec<f64>,
        /// Heave, m.
        z: Vec<f64>,
    },
}

/// A JONSWAP sea scaled to the model.
#[derive(Debug, Clone)]
pub struct Irregular {
    amp: Vec<f64>,
    omega: Vec<f64>,
    phase: Vec<f64>,
}

impl Irregular {
    /// A JONSWAP sea of significant heave `hs_full_m` (full scale, scaled by 1/7 here), peak
    /// period `tp_s` (kept), peak enhancement `gamma` (3.3 is the North Sea's), `n` components,
    /// phases and frequency jitter from `seed`.
    ///
    /// S(ω) = α·g²·ω⁻⁵·exp(−5/4·(ωp/ω)⁴)·γ^r, r = exp(−(ω−ωp)²/(2σ²ωp²)), σ = 0.07 below ωp and
    /// 0.09 above; α is set so that 4·√m0 = Hs. Components from 0.5ωp to 3ωp.
    pub fn jonswap(hs_full_m: f64, tp_s: f64, gamma: f64, n: usize, seed: u64) -> Irregular {
        let n = n.max(8);
        let mut rng = Rng::new(seed);
        let wp = TAU / tp_s;
        let (w0, w1) = (0.5 * wp, 3.0 * wp);
        let dw = (w1 - w0) / n as f64;
        let shape = |w: f64| {
            let sigma = if w <= wp { 0.07 } else { 0.09 };
            let r = (-(w - wp).powi(2) / (2.0 * sigma * sigma * wp * wp)).exp();
            w.powi(-5) * (-1.25 * (wp / w).powi(4)).exp() * gamma.powf(r)
        };
        let mut omega = Vec::with_capacity(n);
        let mut phase = Vec::with_capacity(n);
        let mut s = Vec::with_capacity(n);
        for i in 0..n {
            let w = w0 + (i as f64 + rng.uniform()) * dw;
            omega.push(w);
            phase.push(TAU * rng.uniform());
            s.push(shape(w));
        }
        let m0: f64 = s.iter().map(|v| v * dw).sum();
        let target_m0 = (hs_full_m / 4.0).powi(2);
        let amp = s
            .iter()
            .map(|v| (2.0 * v * dw * target_m0 / m0).sqrt() * SCALE)
            .collect();
        Irregular { amp, omega, phase }
    }

    fn eval(&self, t: f64) -> (f64, f64) {
        let mut z = 0.0;
        let mut v = 0.0;
        for ((a, w), p) in self.amp.iter().zip(&self.omega).zip(&self.phase) {
            let (s, c) = (w * t + p).sin_cos();
            z += a * s;
            v += a * w * c;
        }
        (z, v)
    }
}

impl Wave {
    /// Heave and heave velocity at t without the ramp.
    fn raw(&self, t: f64) -> (f64, f64) {
        match self {
            Wave::Still => (0.0, 0.0),
            Wave::Wave1 => sine(0.1, 0.1, t),
            Wave::Wave2 => sine(0.26, 0.08, t),
            Wave::Wave3 => {
                let (e, de) = sine(1.0, 1.0 / 600.0, t);
                let (a, da) = sine(0.15, 0.08, t);
                let (b, db) = sine(0.1, 0.11, t);
                (e * (a + b), de * (a + b) + e * (da + db))
            }
            Wave::Sine { amplitude_m, freq_hz } => sine(*amplitude_m, *freq_hz, t),
            Wave::Irregular(sea) => sea.eval(t),
            Wave::Log { t: ts, z } => interp_with_slope(ts, z, t),
        }
    }

    /// Heave (m) and heave velocity (m/s) at t, through a start-up ramp of `ramp_s` seconds
    /// (none for logs: they carry their own).
    pub fn at(&self, t: f64, ramp_s: f64) -> (f64, f64) {
        let (z, v) = self.raw(t);
        if matches!(self, Wave::Log { .. }) {
            return (z, v);
        }
        ramped(z, v, t, ramp_s)
    }
}

/// (z, v) through the start-up ramp: smootherstep r(t/ramp) and its derivative.
fn ramped(z: f64, v: f64, t: f64, ramp_s: f64) -> (f64, f64) {
    if ramp_s <= 0.0 || t >= ramp_s {
        return (z, v);
    }
    let x = (t / ramp_s).max(0.0);
    let r = x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
    let dr = 30.0 * x * x * (1.0 - x) * (1.0 - x) / ramp_s;
    (r * z, r * v + dr * z)
}

/// Steps between exact re-evaluations of a [`WaveSampler`]'s phasors: the rotation's rounding
/// grows by ≈ 1e-16 per step, so the heave is exact to ≈ 1e-13 of its amplitude.
const RESYNC_STEPS: u64 = 1024;

/// One sine a·sin(ω·t + φ) of a wave, carried as its phasor (sin, cos of ω·t + φ) and
/// advanced by one fixed step with the rotation (sin, cos of ω·h): four multiplications
/// instead of a `sin_cos`.
#[derive(Debug, Clone, Copy)]
struct Phasor {
    a: f64,
    w: f64,
    phi: f64,
    s: f64,
    c: f64,
    rs: f64,
    rc: f64,
}

impl Phasor {
    fn new(a: f64, w: f64, phi: f64, h: f64) -> Phasor {
        let (rs, rc) = (w * h).sin_cos();
        Phasor {
            a,
            w,
            phi,
            s: 0.0,
            c: 1.0,
            rs,
            rc,
        }
    }

    fn sync(&mut self, t: f64) {
        (self.s, self.c) = (self.w * t + self.phi).sin_cos();
    }

    fn advance(&mut self) {
        (self.s, self.c) = (self.s * self.rc + self.c * self.rs, self.c * self.rc - self.s * self.rs);
    }

    /// a·sin and its derivative a·ω·cos.
    fn value(&self) -> (f64, f64) {
        (self.a * self.s, self.a * self.w * self.c)
    }
}

/// How a wave is made of sines.
#[derive(Debug, Clone)]
enum Form {
    /// Not of sines (a log): evaluated by [`Wave::at`].
    Exact,
    /// A sum of sines (waves 1 and 2, a sine, an irregular sea; none: still water).
    Sum(Vec<Phasor>),
    /// An envelope times a sum of sines (wave 3, eq. 2.5).
    Product(Phasor, Vec<Phasor>),
}

fn sum_of(ps: &[Phasor]) -> (f64, f64) {
    ps.iter().fold((0.0, 0.0), |(z, v), p| {
        let (a, b) = p.value();
        (z + a, v + b)
    })
}

/// A wave sampled at a fixed step, t_k = k·h: exactly [`Wave::at`]`(k·h, ramp_s)` (to ≈ 1e-13
/// of the amplitude) at a fraction of its cost — each sine's phasor is rotated by ω·h from
/// one step to the next instead of evaluated, and re-evaluated exactly every
/// [`RESYNC_STEPS`] steps and whenever a step is not the one after the last.
#[derive(Debug, Clone)]
pub struct WaveSampler {
    wave: Wave,
    ramp_s: f64,
    h: f64,
    next_k: Option<u64>,
    form: Form,
}

impl WaveSampler {
    /// Samples `wave` (through a `ramp_s` start-up) every `h` seconds.
    pub fn new(wave: Wave, ramp_s: f64, h: f64) -> WaveSampler {
        let sine = |a: f64, f: f64| Phasor::new(a, TAU * f, 0.0, h);
        let form = match &wave {
            Wave::Still => Form::Sum(Vec::new()),
            Wave::Wave1 => Form::Sum(vec![sine(0.1, 0.1)]),
            Wave::Wave2 => Form::Sum(vec![sine(0.26, 0.08)]),
            Wave::Wave3 => Form::Product(sine(1.0, 1.0 / 600.0), vec![sine(0.15, 0.08), sine(0.1, 0.11)]),
            Wave::Sine { amplitude_m, freq_hz } => Form::Sum(vec![sine(*amplitude_m, *freq_hz)]),
            Wave::Irregular(sea) => Form::Sum(
                sea.amp
                    .iter()
                    .zip(&sea.omega)
                    .zip(&sea.phase)
                    .map(|((&a, &w), &p)| Phasor::new(a, w, p, h))
                    .collect(),
            ),
            Wave::Log { .. } => Form::Exact,
        };
        WaveSampler {
            wave,
            ramp_s,
            h,
            next_k: None,
            form,
        }
    }

    /// The wave sampled.
    pub fn wave(&self) -> &Wave {
        &self.wave
    }

    /// Heave (m) and heave velocity (m/s) at t = k·h, as [`Wave::at`].
    pub fn at_step(&mut self, k: u64) -> (f64, f64) {
        let t = k as f64 * self.h;
        let sync = self.next_k != Some(k) || k.is_multiple_of(RESYNC_STEPS);
        self.next_k = Some(k + 1);
        let (z, v) = match &mut self.form {
            Form::Exact => return self.wave.at(t, self.ramp_s),
            Form::Sum(ps) => {
                for p in ps.iter_mut() {
                    if sync { p.sync(t) } else { p.advance() }
                }
                sum_of(ps)
            }
            Form::Product(e, ps) => {
                for p in std::iter::once(&mut *e).chain(ps.iter_mut()) {
                    if sync { p.sync(t) } else { p.advance() }
                }
                let (ez, ev) = e.value();
                let (x, dx) = sum_of(ps);
                (ez * x, ev * x + ez * dx)
            }
        };
        ramped(z, v, t, self.ramp_s)
    }
}

fn sine(a: f64, f: f64, t: f64) -> (f64, f64) {
    let w = TAU * f;
    let (s, c) = (w * t).sin_cos();
    (a * s, a * w * c)
}

/// Linear interpolation of (ts, ys) at t, with the slope of the segment; held at the ends.
pub fn interp_with_slope(ts: &[f64], ys: &[f64], t: f64) -> (f64, f64) {
    match ts.len() {
        0 => (0.0, 0.0),
        1 => (ys[0], 0.0),
        n => {
            if t <= ts[0] {
                return (ys[0], 0.0);
            }
            if t >= ts[n - 1] {
                return (ys[n - 1], 0.0);
            }
            let i = ts.partition_point(|&x| x <= t).clamp(1, n - 1);
            let (t0, t1, y0, y1) = (ts[i - 1], ts[i], ys[i - 1], ys[i]);
            let slope = if t1 > t0 { (y1 - y0) / (t1 - t0) } else { 0.0 };
            (y0 + slope * (t - t0), slope)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_waves_match_section_2_2() {
        // Past the ramp, exactly the equations of §2.2.
        let t = 37.3;
        assert!((Wave::Wave1.at(t, 10.0).0 - 0.1 * (TAU * 0.1 * t).sin()).abs() < 1e-15);
        assert!((Wave::Wave2.at(t, 10.0).0 - 0.26 * (TAU * 0.08 * t).sin()).abs() < 1e-15);
        let w3 = (TAU * t / 600.0).sin() * (0.15 * (TAU * 0.08 * t).sin() + 0.1 * (TAU * 0.11 * t).sin());
        assert!((Wave::Wave3.at(t, 10.0).0 - w3).abs() < 1e-15);
        // Velocity is the derivative.
        for w in [Wave::Wave1, Wave::Wave2, Wave::Wave3] {
            for t in [3.0, 12.0, 150.0] {
                let d = 1e-6;
                let num = (w.at(t + d, 10.0).0 - w.at(t - d, 10.0).0) / (2.0 * d);
                assert!((num - w.at(t, 10.0).1).abs() < 1e-7, "{w:?} at {t}");
            }
        }
    }

    #[test]
    fn the_sampler_is_the_wave_at_its_steps() {
        let waves = [
            Wave::Still,
            Wave::Wave1,
            Wave::Wave2,
            Wave::Wave3,
            Wave::Sine {
                amplitude_m: 0.05,
                freq_hz: 0.7,
            },
            Wave::Irregular(Irregular::jonswap(1.6, 11.0, 3.3, 200, 4)),
            Wave::Log {
                t: vec![0.0, 1.0, 2.0],
                z: vec![0.0, 0.1, -0.1],
            },
        ];
        for w in waves {
            let h = 2e-3;
            let mut s = WaveSampler::new(w.clone(), 10.0, h);
            let mut worst: f64 = 0.0;
            // 600 s at 2 ms, with a jump back (a restart) in the middle.
            for k in (1..=150_000u64).chain(1000..=1010).chain(150_001..=300_000) {
                let (z, v) = s.at_step(k);
                let (ze, ve) = w.at(k as f64 * h, 10.0);
                worst = worst.max((z - ze).abs()).max((v - ve).abs());
            }
            assert!(worst < 1e-12, "{w:?}: {worst:e}");
        }
    }

    #[test]
    fn jonswap_has_the_significant_height_it_was_asked_for() {
        let sea = Wave::Irregular(Irregular::jonswap(1.4, 10.0, 3.3, 300, 7));
        let n = 200_000;
        let dt = 0.05;
        let var: f64 = (0..n)
            .map(|i| sea.at(100.0 + i as f64 * dt, 0.0).0.powi(2))
            .sum::<f64>()
            / n as f64;
        let hs_model = 4.0 * var.sqrt();
        assert!((hs_model - 1.4 / 7.0).abs() < 0.02, "Hs at model scale {hs_model}");
    }
}
