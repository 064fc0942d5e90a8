//! What the HMI keeps of a source: trend history, hookload statistics, alarms, and the 3D
//! view of measured channels. Pure data, no GUI.

use crate::data::channels::ix;
use crate::identify::replay::N_OUT;
use crate::sim::view::{OPERATING_STROKE_M, RigView};
use std::collections::VecDeque;
use std::sync::Arc;

/// Trend points are kept every this many PLC cycles (10 ms, 100 Hz).
pub const TREND_EVERY_CYCLES: u64 = 5;
/// Points per sealed trend chunk (shared between snapshots by `Arc`).
const CHUNK: usize = 512;
/// Alarm log length.
const ALARM_LOG: usize = 100;
/// Stroke-end warning band, m from either end of the 1.27 m stroke (raise / clear).
const STROKE_WARN_M: (f64, f64) = (0.05, 0.08);
/// Full stroke, m (docs/rig.md §1).
const STROKE_FULL_M: f64 = crate::sim::rig::STROKE_M;

/// Alarm kinds on the HMI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlarmKind {
    /// Main stroke within 50 mm of an end, or on an end stop.
    StrokeEnd,
    /// The drive's torque limit (or the controller's own limit) clips the command.
    DriveSaturation,
    /// The controller reports an instability (latched until acknowledged).
    Instability,
    /// A controller could not be built, or another controller message.
    Controller,
}

impl AlarmKind {
    /// All kinds, in HMI order.
    pub const ALL: [AlarmKind; 4] = [
        AlarmKind::StrokeEnd,
        AlarmKind::DriveSaturation,
        AlarmKind::Instability,
        AlarmKind::Controller,
    ];

    /// HMI name.
    pub fn label(self) -> &'static str {
        match self {
            AlarmKind::StrokeEnd => "stroke end",
            AlarmKind::DriveSaturation => "drive saturation",
            AlarmKind::Instability => "instability",
            AlarmKind::Controller => "controller",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// One line of the alarm log.
#[derive(Debug, Clone, PartialEq)]
pub struct AlarmEvent {
    /// Simulated time, s.
    pub t_s: f64,
    /// Kind.
    pub kind: AlarmKind,
    /// Raised (true) or cleared (false).
    pub raised: bool,
    /// What happened.
    pub text: String,
}

/// Alarm state: which are active, and the log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Alarms {
    /// Active flags in [`AlarmKind::ALL`] order.
    pub active: [bool; 4],
    /// The most recent events, oldest first.
    pub log: VecDeque<AlarmEvent>,
}

impl Alarms {
    /// Whether an alarm is active.
    pub fn is_active(&self, k: AlarmKind) -> bool {
        self.active[k.index()]
    }

    /// Raises (`on`) or clears an alarm, logging the change with `text`.
    pub fn set(&mut self, k: AlarmKind, on: bool, t_s: f64, text: impl FnOnce() -> String) {
        if self.active[k.index()] == on {
            return;
        }
        self.active[k.index()] = on;
        if self.log.len() >= ALARM_LOG {
            self.log.pop_front();
        }
        self.log.push_back(AlarmEvent {
            t_s,
            kind: k,
            raised: on,
            text: text(),
        });
    }
}

/// One trend sample (every [`TREND_EVERY_CYCLES`] PLC cycles), measured channels in SI/log units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrendPoint {
    /// Time, s.
    pub t_s: f64,
    /// Platform heave command, m.
    pub heave_m: f64,
    /// GT001 stroke, m.
    pub stroke_m: f64,
    /// Stroke rate from the drive's speed, m/s.
    pub stroke_rate_mps: f64,
    /// WT002 hookload, N.
    pub hook_n: f64,
    /// WT001 rack force, N.
    pub rack_n: f64,
    /// PT001 air pressure, bar.
    pub p_air_bar: f64,
    /// PT002 fluid pressure, bar.
    pub p_fluid_bar: f64,
    /// Seal friction in the twin (its plant's state; the rig cannot measure it), N.
    pub friction_n: f64,
    /// Hookload setpoint, N (NaN without one).
    pub setpoint_n: f64,
    /// Torque setpoint from the controller, Nm.
    pub torque_sp_nm: f64,
    /// The model beside a mirrored rig, outputs in the order of
    /// [`crate::identify::replay::OUT_CHANNELS`] (NaN for the live twin, which is the model).
    pub model: [f64; N_OUT],
}

/// Trend history: sealed chunks shared by `Arc` between snapshots, and the open tail.
#[derive(Debug, Clone, Default)]
pub struct Trends {
    /// Full chunks, oldest first.
    pub chunks: Vec<Arc<[TrendPoint]>>,
    /// Points after the last chunk.
    pub tail: Vec<TrendPoint>,
}

impl Trends {
    /// Every point, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &TrendPoint> + '_ {
        self.chunks.iter().flat_map(|c| c.iter()).chain(self.tail.iter())
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.chunks.iter().map(|c| c.len()).sum::<usize>() + self.tail.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The points with `t_s >= t0`, oldest first.
    pub fn since(&self, t0: f64) -> Vec<TrendPoint> {
        let first = self.chunks.iter().position(|c| c.last().is_some_and(|p| p.t_s >= t0));
        let mut out = Vec::new();
        if let Some(i) = first {
            for c in &self.chunks[i..] {
                out.extend(c.iter().filter(|p| p.t_s >= t0));
            }
        }
        out.extend(self.tail.iter().filter(|p| p.t_s >= t0));
        out
    }

    /// Appends a point, keeping `history_s` of simulated time in whole chunks.
    pub fn push(&mut self, p: TrendPoint, history_s: f64) {
        self.tail.push(p);
        if self.tail.len() >= CHUNK {
            let chunk: Arc<[TrendPoint]> = std::mem::take(&mut self.tail).into();
            self.chunks.push(chunk);
            let t_keep = p.t_s - history_s;
            while self.chunks.len() > 1 && self.chunks[0].last().is_some_and(|q| q.t_s < t_keep) {
                self.chunks.remove(0);
            }
        }
    }
}

/// Hookload statistics since the start-up ramp ended.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunStats {
    /// Samples (PLC cycles) counted.
    pub n: u64,
    /// Mean hookload, N.
    pub hook_mean_n: f64,
    /// RMS of the hookload about its mean (Table 7.2's passive figure), N.
    pub hook_rms_n: f64,
    /// RMS of the hookload about the setpoint (the active figure), N; NaN without a setpoint.
    pub hook_err_rms_n: f64,
    m2: f64,
    err_sq: f64,
    err_n: u64,
}

impl RunStats {
    /// Counts one hookload sample (and its error about `setpoint`, if there is one).
    pub fn add(&mut self, hook: f64, setpoint: Option<f64>) {
        // Welford's running mean and variance.
        self.n += 1;
        let d = hook - self.hook_mean_n;
        self.hook_mean_n += d / self.n as f64;
        self.m2 += d * (hook - self.hook_mean_n);
        self.hook_rms_n = (self.m2 / self.n as f64).sqrt();
        if let Some(sp) = setpoint {
            self.err_n += 1;
            self.err_sq += (hook - sp).powi(2);
        }
        self.hook_err_rms_n = if self.err_n > 0 {
            (self.err_sq / self.err_n as f64).sqrt()
        } else {
            f64::NAN
        };
    }
}

/// Raises or clears the stroke-end alarm for stroke `s` (with hysteresis: raised within 50 mm
/// of an end, cleared beyond 80 mm) or an end stop.
pub fn stroke_end_alarm(alarms: &mut Alarms, t: f64, s: f64, end_stop: bool) {
    let near = s.min(STROKE_FULL_M - s);
    let stroke_on = if alarms.is_active(AlarmKind::StrokeEnd) {
        end_stop || near < STROKE_WARN_M.1
    } else {
        end_stop || near < STROKE_WARN_M.0
    };
    alarms.set(AlarmKind::StrokeEnd, stroke_on, t, || {
        if end_stop {
            format!("on an end stop at stroke {s:.3} m")
        } else if stroke_on {
            format!("stroke {s:.3} m within {:.0} mm of an end", 1e3 * STROKE_WARN_M.0)
        } else {
            format!("stroke {s:.3} m back inside the band")
        }
    });
}

/// The 3D view of measured channels (`value(channel)`, rig-log units) at time `t_s`; the seal
/// friction and stroke rate from a model beside the measurement, if there is one.
pub fn measured_view(value: impl Fn(usize) -> f64, t_s: f64, model: Option<(f64, f64)>) -> RigView {
    let finite_or = |x: f64, d: f64| if x.is_finite() { x } else { d };
    let heave = finite_or(value(ix::HEAVE), 0.0);
    let stroke = finite_or(value(ix::STROKE), OPERATING_STROKE_M);
    let (friction, rate) = model.map_or((0.0, 1.0), |(f, r)| (finite_or(f, 0.0), finite_or(r, 1.0)));
    RigView {
        roll_rad: 0.0,
        pitch_rad: 0.0,
        // The log has no lift channel; the arrow is left out.
        lift_n: 0.0,
        friction_n: friction,
        rack_n: finite_or(value(ix::RACK), 0.0),
        hook_n: finite_or(value(ix::HOOK), 0.0),
        p_air_pa: finite_or(value(ix::P_AIR), 0.0) * 1e5,
        p_fluid_pa: finite_or(value(ix::P_FLUID), 0.0) * 1e5,
        // "Stuck" when the model's stroke rate is below 0.5 mm/s.
        stuck: rate.abs() < 5e-4,
        time_s: t_s,
        ..RigView::default().posed(heave, stroke)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_matches_the_two_pass_rms() {
        let xs = [1.0, 4.0, 2.0, 8.0, 5.0];
        let mut s = RunStats::default();
        for x in xs {
            s.add(x, Some(4.0));
        }
        let mean = xs.iter().sum::<f64>() / 5.0;
        let rms = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 5.0).sqrt();
        let err = (xs.iter().map(|x| (x - 4.0).powi(2)).sum::<f64>() / 5.0).sqrt();
        assert!((s.hook_mean_n - mean).abs() < 1e-12 && (s.hook_rms_n - rms).abs() < 1e-12);
        assert!((s.hook_err_rms_n - err).abs() < 1e-12);
    }

    #[test]
    fn trends_keep_the_history_and_share_chunks() {
        let mut tr = Trends::default();
        for i in 0..5000 {
            tr.push(
                TrendPoint {
                    t_s: i as f64 * 0.01,
                    ..Default::default()
                },
                10.0,
            );
        }
        let first = tr.iter().next().map(|p| p.t_s).unwrap_or(f64::NAN);
        // 10 s of history kept, in whole chunks of 5.12 s.
        assert!(
            first <= 50.0 - 10.0 && first > 50.0 - 10.0 - 2.0 * CHUNK as f64 * 0.01,
            "{first}"
        );
        let copy = tr.clone();
        assert!(Arc::ptr_eq(&copy.chunks[0], &tr.chunks[0]));
        let w = tr.since(45.0);
        assert!(w.first().is_some_and(|p| (p.t_s - 45.0).abs() < 1e-9) && w.len() == 500);
    }
}
