//! The hookload feedback filter (thesis §6.4, Fig. 6.18): a Chebyshev type I low-pass, designed
//! here from its numbers (poles, percent ripple, cutoff, sampling rate) the way the NOV block's
//! spreadsheet took them, instead of typing in coefficients.
//!
//! # Design
//! 1. Ripple: "percent ripple" r is the passband's dip in amplitude, 1 − r at the bottom of a
//!    ripple (so 1 % is 0.087 dB): ε = √(1/(1 − r)² − 1).
//! 2. Prewarping: the digital cutoff f_c at sampling f_s maps to Ω_c = 2·f_s·tan(π·f_c/f_s), so
//!    that the bilinear transform puts it back exactly at f_c.
//! 3. Cutoff definition ([`CutoffDefinition`]): either the edge of the ripple band
//!    (|H| = 1/√(1+ε²) at f_c, the textbook definition) or the half-power point (|H| = 1/√2 at
//!    f_c, the definition of the recursive-filter design tables that take "cutoff as a fraction
//!    of the sampling rate, number of poles, percent ripple"). For the half-power point the
//!    ripple edge is Ω_r = Ω_c / cosh(acosh(1/ε)/n), since |T_n(x)| = 1/ε at the −3 dB point.
//! 4. Analog prototype poles (left half plane), k = 1..n:
//!    s_k = Ω_r·(−sinh(v)·sin θ_k + j·cosh(v)·cos θ_k),  θ_k = (2k − 1)π/(2n),  v = asinh(1/ε)/n,
//!    so |H_a(jΩ)|² = 1/(1 + ε²·T_n²(Ω/Ω_r)) with T_n the Chebyshev polynomial.
//! 5. Bilinear transform s = 2f_s·(z − 1)/(z + 1): poles z_k = (1 + s_k/2f_s)/(1 − s_k/2f_s), the
//!    n zeros at infinity go to z = −1. Conjugate pairs make second-order sections (a real pole,
//!    for odd n, a first-order one).
//! 6. Gain: unity at DC. For even n the analog prototype sits at 1/√(1+ε²) at DC (the bottom of
//!    a ripple); a hookload filter in a loop with an integrator must not bias the load it
//!    reports (1 % of 1.9 kN is 19 N of setpoint error), so the whole response is scaled by
//!    √(1+ε²) and the passband rises to 1/(1 − r) between DC and the edge.
//!
//! Because the bilinear map is exact, the digital response equals the scaled analog one at the
//! prewarped frequency: H_d(e^{jωT}) = g·H_a(j·2f_s·tan(ωT/2)) (tested against
//! [`Chebyshev::analytic_response`]).

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Errors in a filter specification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// The number of poles is out of range.
    #[error("chebyshev: poles = {0} must be between 1 and 20")]
    Poles(usize),
    /// The ripple is out of range.
    #[error("chebyshev: ripple_percent = {0} must be in (0, 29]")]
    Ripple(f64),
    /// The cutoff is not below Nyquist.
    #[error("chebyshev: cutoff_hz = {cutoff_hz} must be in (0, {nyquist_hz}) for sampling at {sample_hz} Hz")]
    Cutoff {
        /// Cutoff, Hz.
        cutoff_hz: f64,
        /// Nyquist frequency, Hz.
        nyquist_hz: f64,
        /// Sampling rate, Hz.
        sample_hz: f64,
    },
}

/// Which point of the response the cutoff frequency names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CutoffDefinition {
    /// |H(f_c)| = 1/√2 (−3 dB), as the recursive-filter design tables do.
    #[default]
    HalfPower,
    /// |H(f_c)| = 1/√(1+ε²): the edge of the ripple band.
    RippleEdge,
}

/// Specification of a Chebyshev type I low-pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChebyshevSpec {
    /// Number of poles (order n).
    pub poles: usize,
    /// Passband ripple, percent of amplitude.
    pub ripple_percent: f64,
    /// Cutoff frequency, Hz.
    pub cutoff_hz: f64,
    /// What the cutoff names.
    pub cutoff: CutoffDefinition,
}

impl Default for ChebyshevSpec {
    /// The thesis's filter (§6.4): 2 poles, 1 % ripple, 5 Hz.
    fn default() -> Self {
        ChebyshevSpec {
            poles: 2,
            ripple_percent: 1.0,
            cutoff_hz: 5.0,
            cutoff: CutoffDefinition::HalfPower,
        }
    }
}

/// Complex number, just enough for the design.
#[derive(Debug, Clone, Copy, PartialEq)]
struct C {
    re: f64,
    im: f64,
}

impl C {
    fn new(re: f64, im: f64) -> C {
        C { re, im }
    }
    fn mul(self, o: C) -> C {
        C::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
    fn div(self, o: C) -> C {
        let d = o.re * o.re + o.im * o.im;
        C::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
    fn arg(self) -> f64 {
        self.im.atan2(self.re)
    }
}

/// One second-order (or first-order, `a2 = b2 = 0`) section:
/// H(z) = (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²), transposed direct form II.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// Numerator b0.
    pub b0: f64,
    /// Numerator b1.
    pub b1: f64,
    /// Numerator b2.
    pub b2: f64,
    /// Denominator a1.
    pub a1: f64,
    /// Denominator a2.
    pub a2: f64,
    s1: f64,
    s2: f64,
}

impl Section {
    fn response(&self, w: f64) -> C {
        // z⁻¹ = e^{−jω}
        let z1 = C::new(w.cos(), -w.sin());
        let z2 = z1.mul(z1);
        let num = C::new(
            self.b0 + self.b1 * z1.re + self.b2 * z2.re,
            self.b1 * z1.im + self.b2 * z2.im,
        );
        let den = C::new(
            1.0 + self.a1 * z1.re + self.a2 * z2.re,
            self.a1 * z1.im + self.a2 * z2.im,
        );
        num.div(den)
    }

    #[inline]
    fn step(&mut self, x: f64) -> f64 {
        let y = self.b0 * x + self.s1;
        self.s1 = self.b1 * x - self.a1 * y + self.s2;
        self.s2 = self.b2 * x - self.a2 * y;
        y
    }

    fn set_steady(&mut self, x: f64) {
        // Steady state for constant input x with unity DC gain: y = x.
        let y = x;
        self.s2 = self.b2 * x - self.a2 * y;
        self.s1 = self.b1 * x - self.a1 * y + self.s2;
    }
}

/// A designed Chebyshev type I low-pass running at a fixed sampling rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Chebyshev {
    spec: ChebyshevSpec,
    sample_hz: f64,
    eps: f64,
    omega_r: f64,
    poles_s: Vec<(f64, f64)>,
    sections: Vec<Section>,
    primed: bool,
}

impl Chebyshev {
    /// Designs the filter for sampling at `sample_hz`.
    pub fn design(spec: ChebyshevSpec, sample_hz: f64) -> Result<Chebyshev, FilterError> {
        let n = spec.poles;
        if !(1..=20).contains(&n) {
            return Err(FilterError::Poles(n));
        }
        let r = spec.ripple_percent / 100.0;
        if !(r > 0.0 && r <= 0.29) {
            return Err(FilterError::Ripple(spec.ripple_percent));
        }
        let nyq = 0.5 * sample_hz;
        if !(spec.cutoff_hz > 0.0 && spec.cutoff_hz < nyq) {
            return Err(FilterError::Cutoff {
                cutoff_hz: spec.cutoff_hz,
                nyquist_hz: nyq,
                sample_hz,
            });
        }
        let nf = n as f64;
        // 1. ε from the ripple's dip in amplitude.
        let eps = ((1.0 / (1.0 - r)).powi(2) - 1.0).sqrt();
        // 2. prewarped cutoff, rad/s.
        let two_fs = 2.0 * sample_hz;
        let omega_c = two_fs * (PI * spec.cutoff_hz / sample_hz).tan();
        // 3. ripple-band edge.
        let omega_r = match spec.cutoff {
            CutoffDefinition::RippleEdge => omega_c,
            CutoffDefinition::HalfPower => omega_c / ((1.0 / eps).acosh() / nf).cosh(),
        };
        // 4. analog poles.
        let v = (1.0 / eps).asinh() / nf;
        let poles_s: Vec<(f64, f64)> = (1..=n)
            .map(|k| {
                let th = (2 * k - 1) as f64 * PI / (2.0 * nf);
                (omega_r * (-v.sinh() * th.sin()), omega_r * (v.cosh() * th.cos()))
            })
            .collect();
        // 5. bilinear transform, sections from conjugate pairs (upper-half-plane member) and the
        //    real pole of odd orders; each section scaled to unity DC gain (6.).
        let mut sections = Vec::new();
        for &(re, im) in &poles_s {
            let s = C::new(re, im);
            let z = C::new(1.0 + s.re / two_fs, s.im / two_fs).div(C::new(1.0 - s.re / two_fs, -s.im / two_fs));
            if im > 1e-12 * omega_r {
                // (1 − z_k z⁻¹)(1 − z̄_k z⁻¹) = 1 − 2Re z_k z⁻¹ + |z_k|² z⁻², zeros (1 + z⁻¹)².
                let a1 = -2.0 * z.re;
                let a2 = z.re * z.re + z.im * z.im;
                let g = (1.0 + a1 + a2) / 4.0;
                sections.push(Section {
                    b0: g,
                    b1: 2.0 * g,
                    b2: g,
                    a1,
                    a2,
                    s1: 0.0,
                    s2: 0.0,
                });
            } else if im.abs() <= 1e-12 * omega_r {
                let a1 = -z.re;
                let g = (1.0 + a1) / 2.0;
                sections.push(Section {
                    b0: g,
                    b1: g,
                    b2: 0.0,
                    a1,
                    a2: 0.0,
                    s1: 0.0,
                    s2: 0.0,
                });
            }
        }
        Ok(Chebyshev {
            spec,
            sample_hz,
            eps,
            omega_r,
            poles_s,
            sections,
            primed: false,
        })
    }

    /// The specification.
    pub fn spec(&self) -> ChebyshevSpec {
        self.spec
    }

    /// Sampling rate, Hz.
    pub fn sample_hz(&self) -> f64 {
        self.sample_hz
    }

    /// Ripple factor ε.
    pub fn epsilon(&self) -> f64 {
        self.eps
    }

    /// Edge of the ripple band of the (prewarped) analog prototype, rad/s.
    pub fn ripple_edge_rad_s(&self) -> f64 {
        self.omega_r
    }

    /// The analog prototype's poles (re, im), rad/s.
    pub fn analog_poles(&self) -> &[(f64, f64)] {
        &self.poles_s
    }

    /// The second-order sections.
    pub fn sections(&self) -> &[Section] {
        &self.sections
    }

    /// Frequency response of the digital filter at `f_hz`: (magnitude, phase in rad).
    pub fn response(&self, f_hz: f64) -> (f64, f64) {
        let w = 2.0 * PI * f_hz / self.sample_hz;
        let mut h = C::new(1.0, 0.0);
        for s in &self.sections {
            h = h.mul(s.response(w));
        }
        (h.abs(), h.arg())
    }

    /// The analytic response at `f_hz`: the analog prototype at the prewarped frequency
    /// Ω = 2f_s·tan(πf/f_s). Magnitude g/√(1 + ε²T_n²(Ω/Ω_r)), g the DC normalisation (√(1+ε²)
    /// for even n, 1 for odd n); phase of the unity-DC all-pole form Π (−s_k)/(jΩ − s_k).
    pub fn analytic_response(&self, f_hz: f64) -> (f64, f64) {
        let n = self.spec.poles;
        let omega = 2.0 * self.sample_hz * (PI * f_hz / self.sample_hz).tan();
        let x = omega / self.omega_r;
        let t = chebyshev_t(n, x);
        let g = if n.is_multiple_of(2) {
            (1.0 + self.eps * self.eps).sqrt()
        } else {
            1.0
        };
        let mag = g / (1.0 + self.eps * self.eps * t * t).sqrt();
        let mut h = C::new(1.0, 0.0);
        for &(re, im) in &self.poles_s {
            let p = C::new(re, im);
            h = h.mul(C::new(-p.re, -p.im).div(C::new(-p.re, omega - p.im)));
        }
        (mag, h.arg())
    }

    /// Filters one sample. The first sample primes the state to steady state at that value
    /// (no start-up transient from zero: the PLC block starts on the present load).
    pub fn step(&mut self, x: f64) -> f64 {
        if !self.primed {
            for s in &mut self.sections {
                s.set_steady(x);
            }
            self.primed = true;
        }
        let mut y = x;
        for s in &mut self.sections {
            y = s.step(y);
        }
        y
    }

    /// Clears the state (the next sample primes it again).
    pub fn reset(&mut self) {
        for s in &mut self.sections {
            s.s1 = 0.0;
            s.s2 = 0.0;
        }
        self.primed = false;
    }
}

/// Chebyshev polynomial of the first kind T_n(x), for any real x.
pub fn chebyshev_t(n: usize, x: f64) -> f64 {
    let (mut t0, mut t1) = (1.0, x);
    if n == 0 {
        return 1.0;
    }
    for _ in 1..n {
        let t2 = 2.0 * x * t1 - t0;
        t0 = t1;
        t1 = t2;
    }
    t1
}
