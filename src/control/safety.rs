//! Safety in the loop: force and rate limits on the rack force command, a stroke-end guard and
//! an instability detector that drops the PLC to `follow` with an alarm. The thesis tuned the
//! feedback "with the left hand on the emergency stop of the drive" (§7.1); this is that hand.
//!
//! - Force limit: |F| ≤ `force_limit_N` (default the drive's 1.6 kN maximum, eq. 5.3; the
//!   drive's own I²t monitor holds it to the rated 564 N continuously).
//! - Rate limit: |dF/dt| ≤ `rate_limit_N_per_s` (the friction feed-forward needs ≈ 10 kN/s at a
//!   reversal: 2·300 N over ≈ 50 ms of presliding).
//! - Stroke-end guard: within `guard_band_m` of an end of the allowed stroke
//!   [`stroke_min_m`, `stroke_max_m`], a force that drives the stroke further towards that end
//!   is scaled down linearly to zero at the end (a rack force up extends the stroke: +F moves
//!   s up). Outside the allowed stroke the PLC trips to follow.
//! - Instability detector: the hookload error e = setpoint − WT002 at the PLC rate through a
//!   band-pass 2–15 Hz (two second-order Butterworth sections, bilinear with prewarping), its
//!   mean square over a window (exponential, τ = `window_s`) → band RMS. Loop instability on
//!   this rig shows as a growing oscillation in that band (the string's mode: 9 Hz steel, 3 Hz
//!   rubber, §7.2, Fig. 7.6), the passive stick-slip as short bursts that ring down in well
//!   under a second. A trip needs the band RMS above `band_rms_N` for `hold_s` without a
//!   break, or the output saturated for more than `saturation_duty` of the last
//!   `saturation_window_s`.
//! - Non-finite measurements: a NaN or infinite stroke, force, pressure, velocity or time (a
//!   broken sensor, a diverged plant, a log without the channel) trips the PLC before any
//!   controller sees it ([`non_finite`]); the limiter's force range at a non-finite stroke is
//!   zero and a non-finite command is replaced by zero force — the drive's safe state.

use crate::control::Measurements;
use crate::sim::params::BoundError;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Safety settings (`[controller.safety]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyParams {
    /// Largest rack force command, N.
    #[serde(rename = "force_limit_N")]
    pub force_limit_n: f64,
    /// Largest rate of the command, N/s.
    #[serde(rename = "rate_limit_N_per_s")]
    pub rate_limit_n_per_s: f64,
    /// Lower end of the allowed stroke, m.
    pub stroke_min_m: f64,
    /// Upper end of the allowed stroke, m.
    pub stroke_max_m: f64,
    /// Width of the guard band inside each end, m.
    pub guard_band_m: f64,
    /// Whether the instability detector runs.
    pub detector: bool,
    /// Lower corner of the detector's band, Hz.
    pub band_low_hz: f64,
    /// Upper corner, Hz.
    pub band_high_hz: f64,
    /// Averaging time of the band energy, s.
    pub window_s: f64,
    /// Band RMS that counts as oscillating, N.
    #[serde(rename = "band_rms_N")]
    pub band_rms_n: f64,
    /// How long the band RMS must stay above it, s.
    pub hold_s: f64,
    /// Window of the saturation duty, s.
    pub saturation_window_s: f64,
    /// Saturated fraction of that window that trips.
    pub saturation_duty: f64,
}

impl Default for SafetyParams {
    fn default() -> Self {
        SafetyParams {
            force_limit_n: 1600.0,
            rate_limit_n_per_s: 50_000.0,
            stroke_min_m: 0.05,
            stroke_max_m: 1.22,
            guard_band_m: 0.08,
            detector: true,
            band_low_hz: 2.0,
            band_high_hz: 15.0,
            window_s: 0.5,
            band_rms_n: 150.0,
            hold_s: 1.5,
            saturation_window_s: 2.0,
            saturation_duty: 0.5,
        }
    }
}

/// Checks that every safety setting is a finite number in its range; the error names the
/// field (its key within `[controller.safety]`).
pub fn check_params(p: &SafetyParams) -> Result<(), BoundError> {
    let fields = [
        ("force_limit_N", p.force_limit_n, 0.0, 1e5),
        ("rate_limit_N_per_s", p.rate_limit_n_per_s, 0.0, 1e9),
        ("stroke_min_m", p.stroke_min_m, -1.0, 2.0),
        ("stroke_max_m", p.stroke_max_m, -1.0, 2.0),
        ("guard_band_m", p.guard_band_m, 0.0, 1.0),
        ("band_low_hz", p.band_low_hz, 0.0, 1e3),
        ("band_high_hz", p.band_high_hz, 0.0, 1e3),
        ("window_s", p.window_s, 0.0, 3600.0),
        ("band_rms_N", p.band_rms_n, 0.0, 1e6),
        ("hold_s", p.hold_s, 0.0, 3600.0),
        ("saturation_window_s", p.saturation_window_s, 0.0, 3600.0),
        ("saturation_duty", p.saturation_duty, 0.0, 1.0),
    ];
    for (name, v, lo, hi) in fields {
        if !(lo..=hi).contains(&v) {
            return Err(BoundError::new(name, v, format!("[{lo}, {hi}]")));
        }
    }
    Ok(())
}

/// Why the PLC dropped to follow.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "alarm", rename_all = "snake_case")]
pub enum Alarm {
    /// Sustained oscillation of the hookload error in the detector's band.
    Instability {
        /// Time, s.
        t_s: f64,
        /// Band RMS at the trip, N.
        #[serde(rename = "band_rms_N")]
        band_rms_n: f64,
    },
    /// The command sat on a limit for too long.
    Saturation {
        /// Time, s.
        t_s: f64,
        /// Saturated fraction of the window.
        duty: f64,
    },
    /// The stroke left the allowed range.
    StrokeEnd {
        /// Time, s.
        t_s: f64,
        /// Stroke, m.
        stroke_m: f64,
    },
    /// A measurement was NaN or infinite.
    NonFinite {
        /// Time, s (itself possibly the non-finite value).
        t_s: f64,
        /// Which measurement.
        channel: &'static str,
    },
}

/// The first non-finite measurement the PLC reads, as an alarm.
pub fn non_finite(m: &Measurements) -> Option<Alarm> {
    let named = [
        ("t_s", m.t_s),
        ("wt002_hook_N", m.hook_n),
        ("wt001_rack_N", m.rack_n),
        ("gt001_stroke_m", m.stroke_m),
        ("mru_heave_m", m.mru_heave_m),
        ("mru_vel_mps", m.mru_vel_mps),
        ("pt001_air_bar", m.p_air_pa),
        ("pt002_fluid_bar", m.p_fluid_pa),
        ("drive_speed_rpm", m.motor_rpm),
    ];
    named
        .iter()
        .find(|(_, x)| !x.is_finite())
        .map(|&(channel, _)| Alarm::NonFinite { t_s: m.t_s, channel })
}

impl Alarm {
    /// Time of the alarm, s.
    pub fn t_s(&self) -> f64 {
        match *self {
            Alarm::Instability { t_s, .. }
            | Alarm::Saturation { t_s, .. }
            | Alarm::StrokeEnd { t_s, .. }
            | Alarm::NonFinite { t_s, .. } => t_s,
        }
    }
}

impl std::fmt::Display for Alarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Alarm::Instability { t_s, band_rms_n } => {
                write!(
                    f,
                    "instability at {t_s:.2} s: hookload error {band_rms_n:.0} N RMS in the detector band; dropped to follow"
                )
            }
            Alarm::Saturation { t_s, duty } => {
                write!(
                    f,
                    "saturation at {t_s:.2} s: command on its limit {:.0} % of the window; dropped to follow",
                    duty * 100.0
                )
            }
            Alarm::StrokeEnd { t_s, stroke_m } => {
                write!(f, "stroke end at {t_s:.2} s: stroke {stroke_m:.3} m; dropped to follow")
            }
            Alarm::NonFinite { t_s, channel } => {
                write!(
                    f,
                    "non-finite {channel} at {t_s:.2} s (sensor or model fault); drive to zero force"
                )
            }
        }
    }
}

/// A biquad (transposed direct form II).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Biquad {
    /// Second-order Butterworth low-pass (`high = false`) or high-pass at `f_hz`, bilinear with
    /// prewarping at sampling `fs`.
    fn butterworth(f_hz: f64, fs: f64, high: bool) -> Biquad {
        let k = (PI * f_hz / fs).tan();
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let (b0, b1, b2) = if high {
            (norm, -2.0 * norm, norm)
        } else {
            (k * k * norm, 2.0 * k * k * norm, k * k * norm)
        };
        let a1 = 2.0 * (k * k - 1.0) * norm;
        let a2 = (1.0 - k / q + k * k) * norm;
        Biquad {
            b: [b0, b1, b2],
            a: [a1, a2],
            s: [0.0; 2],
        }
    }

    #[inline]
    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s[0];
        self.s[0] = self.b[1] * x - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// The instability detector.
#[derive(Debug, Clone, PartialEq)]
pub struct Detector {
    p: SafetyParams,
    dt: f64,
    hp: Biquad,
    lp: Biquad,
    ms: f64,
    above_s: f64,
    sat: f64,
    settle_s: f64,
}

impl Detector {
    /// A detector for a loop running every `dt` seconds.
    pub fn new(p: SafetyParams, dt: f64) -> Detector {
        let fs = 1.0 / dt;
        let hi = p.band_high_hz.min(0.45 * fs);
        Detector {
            p,
            dt,
            hp: Biquad::butterworth(p.band_low_hz, fs, true),
            lp: Biquad::butterworth(hi, fs, false),
            ms: 0.0,
            above_s: 0.0,
            sat: 0.0,
            settle_s: 0.0,
        }
    }

    /// Band RMS of the error, N.
    pub fn band_rms(&self) -> f64 {
        self.ms.sqrt()
    }

    /// Saturated fraction (exponential average over the saturation window).
    pub fn saturation(&self) -> f64 {
        self.sat
    }

    /// One cycle with the hookload error and whether the output was on a limit. Returns an
    /// alarm when it trips.
    pub fn update(&mut self, t_s: f64, error_n: f64, saturated: bool) -> Option<Alarm> {
        let y = self.lp.step(self.hp.step(error_n));
        let a = 1.0 - (-self.dt / self.p.window_s.max(self.dt)).exp();
        self.ms += a * (y * y - self.ms);
        let b = 1.0 - (-self.dt / self.p.saturation_window_s.max(self.dt)).exp();
        self.sat += b * (if saturated { 1.0 } else { 0.0 } - self.sat);
        // The band-pass's own start-up transient (the first error sample is a step) is not an
        // oscillation: the detector arms after one averaging window.
        self.settle_s += self.dt;
        if !self.p.detector || self.settle_s < 2.0 * self.p.window_s {
            return None;
        }
        if self.ms.sqrt() > self.p.band_rms_n {
            self.above_s += self.dt;
        } else {
            self.above_s = 0.0;
        }
        if self.above_s >= self.p.hold_s {
            return Some(Alarm::Instability {
                t_s,
                band_rms_n: self.ms.sqrt(),
            });
        }
        if self.sat > self.p.saturation_duty {
            return Some(Alarm::Saturation { t_s, duty: self.sat });
        }
        None
    }
}

/// Limits on the command: force, rate and the stroke-end guard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limiter {
    p: SafetyParams,
    last: f64,
}

impl Limiter {
    /// Starting from a zero command.
    pub fn new(p: SafetyParams) -> Limiter {
        Limiter { p, last: 0.0 }
    }

    /// The force range [lo, hi] allowed at stroke `s` before the rate limit, N.
    pub fn range(&self, stroke_m: f64) -> (f64, f64) {
        if !stroke_m.is_finite() {
            // Where the stroke is unknown, no force is safe but zero.
            return (0.0, 0.0);
        }
        let f = self.p.force_limit_n;
        let band = self.p.guard_band_m.max(1e-6);
        // Scale towards the nearer end: 1 outside the band, 0 at the end.
        let up = ((self.p.stroke_max_m - stroke_m) / band).clamp(0.0, 1.0);
        let down = ((stroke_m - self.p.stroke_min_m) / band).clamp(0.0, 1.0);
        (-f * down, f * up)
    }

    /// Applies the limits to a command for one cycle of `dt`; returns (limited, saturated).
    pub fn apply(&mut self, cmd: f64, stroke_m: f64, dt: f64) -> (f64, bool) {
        if !(cmd.is_finite() && dt.is_finite() && dt >= 0.0) {
            // The safe state: zero force at once (a rate limit towards an unknown is none).
            self.last = 0.0;
            return (0.0, true);
        }
        let (lo, hi) = self.range(stroke_m);
        let r = self.p.rate_limit_n_per_s * dt;
        let c = cmd.clamp(lo, hi).clamp(self.last - r, self.last + r);
        self.last = c;
        (c, c != cmd)
    }

    /// Resets the rate limiter's memory to a command.
    pub fn reset(&mut self, to: f64) {
        self.last = to;
    }

    /// Whether the stroke is outside the allowed range.
    pub fn stroke_out(&self, stroke_m: f64) -> bool {
        !(self.p.stroke_min_m..=self.p.stroke_max_m).contains(&stroke_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_inputs_give_zero_force_not_a_panic() {
        let mut l = Limiter::new(SafetyParams::default());
        assert_eq!(l.range(f64::NAN), (0.0, 0.0));
        assert_eq!(l.apply(100.0, f64::NAN, 0.002), (0.0, true));
        assert_eq!(l.apply(f64::NAN, 0.6, 0.002), (0.0, true));
        assert_eq!(l.apply(f64::INFINITY, 0.6, 0.002), (0.0, true));
        assert_eq!(l.apply(50.0, 0.6, f64::NAN), (0.0, true));
        // Mid-stroke the full range is back and the rate limit starts from zero:
        // 50 kN/s × 2 ms = 100 N.
        assert_eq!(l.apply(500.0, 0.6, 0.002), (100.0, true));
    }

    #[test]
    fn a_nan_measurement_names_its_channel() {
        let m = Measurements {
            t_s: 3.5,
            hook_n: 1900.0,
            rack_n: 0.0,
            stroke_m: f64::NAN,
            mru_heave_m: 0.0,
            mru_vel_mps: 0.0,
            p_air_pa: 6e5,
            p_fluid_pa: 6e5,
            motor_rpm: 0.0,
        };
        let a = non_finite(&m).expect("alarm");
        assert_eq!(
            a,
            Alarm::NonFinite {
                t_s: 3.5,
                channel: "gt001_stroke_m"
            }
        );
        assert!(a.to_string().contains("gt001_stroke_m"), "{a}");
        let ok = Measurements { stroke_m: 0.6, ..m };
        assert_eq!(non_finite(&ok), None);
    }
}
