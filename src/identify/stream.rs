//! Replay on a live stream: the model driven by the rig's measured inputs as the samples
//! arrive, exactly as [`super::replay::simulate`] drives it from a whole log — the same
//! [`super::replay::Stepper`] (drive in the loop from the torque setpoint with the rack
//! observer on WT001, or WT001 itself; each sample at its PLC cycle).
//!
//! The batch replay smooths the heave command with local quadratic fits over ±50 ms around
//! each sample and interpolates it with cubic Hermite between samples; both need the samples
//! up to 50 ms *after* the one in hand. So the stream model runs behind the newest sample by
//! that window (plus one sampling interval): a sample is smoothed once a later one more than
//! 50 ms newer has arrived, and the plant steps up to the newest smoothed sample. Everything
//! else — the start from the first samples (the equilibrium of the first 0.3 s at rest, the
//! state the first samples show in motion: [`super::replay::Start`]), the step grid from the first
//! sample's PLC cycle, the inputs between samples, the outputs at each sample's PLC cycle —
//! is the batch code's, so a stream fed a whole log gives the batch prediction
//! (`tests/identify_stream.rs`).
//!
//! The stream restarts (a new start from the samples that follow, at rest or in motion) when
//! rig time goes backwards (the rig restarted) or jumps forward by more than [`MAX_GAP_S`] (a
//! lost link: the inputs in between are unknown), or when told to ([`StreamReplay::restart`]:
//! a reconnect joins a rig that kept running, and the model starts again from the motion the
//! new samples show).

use super::replay::{
    EQUILIBRIUM_S, FirstSamples, HEAVE_SMOOTH_HALF_S, Knot, N_OUT, OUT_CHANNELS, Setpoint, Start, Stepper,
    equilibrium_samples, estimate_start, plc_instant, quadratic_at, start_window,
};
use crate::data::channels::{N, ix};
use crate::sim::drive::{Drive, DriveParams};
use crate::sim::model::Model;
use crate::sim::sensors::SPEED_NOISE_RPM;

/// A forward jump of rig time longer than this restarts the stream, s.
pub const MAX_GAP_S: f64 = 2.0;

/// Buffered samples no longer needed are dropped in batches of this many.
const TRIM_BATCH: usize = 1024;

/// One measured sample with the model beside it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamPoint {
    /// Rig time, s.
    pub t_s: f64,
    /// Measured outputs in [`OUT_CHANNELS`] order, log units.
    pub measured: [f64; N_OUT],
    /// The model's outputs at the same time; NaN after the model diverged.
    pub model: [f64; N_OUT],
    /// The model's stroke rate, m/s (NaN after divergence).
    pub stroke_rate_mps: f64,
    /// The model's seal friction, N (NaN after divergence).
    pub friction_n: f64,
}

impl StreamPoint {
    /// Residual of output k: model − measured.
    pub fn residual(&self, k: usize) -> f64 {
        self.model[k] - self.measured[k]
    }
}

struct Running {
    st: Stepper,
    /// Global index of the segment start (tp[seg] ≤ the next step's time < tp[seg + 1]).
    seg: usize,
    /// Global index of the next sample to emit.
    i: usize,
    /// Whether the drive runs in the loop (the first samples held the setpoint and speed).
    drive: bool,
}

/// The model driven by a stream of rig samples.
pub struct StreamReplay {
    model: Model,
    h: f64,
    /// Run the drive in the loop when the samples hold the setpoint and speed.
    with_drive: bool,
    comp: Drive,
    /// Global index of element 0 of the buffers.
    base: usize,
    t: Vec<f64>,
    /// PLC instants of the samples.
    tp: Vec<f64>,
    heave: Vec<f64>,
    rack: Vec<f64>,
    /// The logged torque setpoints, split into the controller's part and the compensation.
    sp: Vec<Setpoint>,
    speed: Vec<f64>,
    p_air: Vec<f64>,
    stroke: Vec<f64>,
    measured: Vec<[f64; N_OUT]>,
    /// Smoothed heave and its rate for buffer indices `0..heave_s.len()`.
    heave_s: Vec<f64>,
    heave_v: Vec<f64>,
    /// Smoothing window (global indices) of the next sample to smooth.
    lo: usize,
    hi: usize,
    run: Option<Running>,
    /// How the model started (None before it did).
    start: Option<Start>,
    diverged: bool,
    restarts: u64,
}

impl StreamReplay {
    /// A stream replay of `model` stepping at `h` (the batch replay's
    /// [`super::replay::REPLAY_STEP_S`]).
    pub fn new(model: Model, h: f64) -> StreamReplay {
        StreamReplay::with_inputs(model, h, false)
    }

    /// A stream replay with the drive in the loop, as
    /// [`super::replay::Experiment::from_log_with_drive`] prepares a whole log.
    pub fn with_drive(model: Model, h: f64) -> StreamReplay {
        StreamReplay::with_inputs(model, h, true)
    }

    fn with_inputs(model: Model, h: f64, with_drive: bool) -> StreamReplay {
        StreamReplay {
            model,
            h,
            with_drive,
            comp: Drive::new(DriveParams::default(), 0.0),
            base: 0,
            t: Vec::new(),
            tp: Vec::new(),
            heave: Vec::new(),
            rack: Vec::new(),
            sp: Vec::new(),
            speed: Vec::new(),
            p_air: Vec::new(),
            stroke: Vec::new(),
            measured: Vec::new(),
            heave_s: Vec::new(),
            heave_v: Vec::new(),
            lo: 0,
            hi: 0,
            run: None,
            start: None,
            diverged: false,
            restarts: 0,
        }
    }

    /// Forget every sample: the next ones start a new equilibrium.
    pub fn restart(&mut self) {
        let restarts = self.restarts + 1;
        *self = StreamReplay::with_inputs(self.model.clone(), self.h, self.with_drive);
        self.restarts = restarts;
    }

    /// Times the stream restarted (rig time went back or jumped, or [`Self::restart`]).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Whether the model is running (its starting equilibrium is known).
    pub fn started(&self) -> bool {
        self.run.is_some()
    }

    /// How the model started from the stream's first samples: at rest, or in the motion they
    /// show (None before it started).
    pub fn start_kind(&self) -> Option<Start> {
        self.start
    }

    /// Whether the model blew up (non-finite state); it stays stopped until a restart.
    pub fn diverged(&self) -> bool {
        self.diverged
    }

    /// Rig time the model has reached, s.
    pub fn model_time(&self) -> Option<f64> {
        self.run.as_ref().map(|r| r.st.t_cur)
    }

    /// Adds a sample (rig-log channels, log units) and appends every sample now evaluated to
    /// `out`, oldest first.
    pub fn push(&mut self, t_s: f64, v: &[f64; N], out: &mut Vec<StreamPoint>) {
        if !t_s.is_finite() {
            return;
        }
        if let Some(&last) = self.t.last()
            && (t_s < last || t_s - last > MAX_GAP_S)
        {
            self.restart();
        }
        self.t.push(t_s);
        self.tp.push(plc_instant(t_s));
        self.heave.push(v[ix::HEAVE]);
        self.rack.push(v[ix::RACK]);
        // A setpoint or speed the source lacks holds the last controller setpoint.
        let sp = if v[ix::TORQUE_SP].is_finite() && v[ix::SPEED].is_finite() {
            let prev = self.sp.last().map(|s| s.controller_nm).filter(|c| c.is_finite());
            Setpoint::split(v[ix::TORQUE_SP], v[ix::SPEED], &self.comp, prev)
        } else {
            // Held, with the compensation then unknown (its expectation).
            let c = self.sp.last().map_or(f64::NAN, |s| s.controller_nm);
            Setpoint {
                controller_nm: c,
                compensation_nm: f64::NAN,
            }
        };
        self.sp.push(sp);
        self.speed.push(v[ix::SPEED]);
        self.p_air.push(v[ix::P_AIR]);
        self.stroke.push(v[ix::STROKE]);
        self.measured.push(std::array::from_fn(|k| v[OUT_CHANNELS[k]]));
        self.smooth();
        if self.run.is_none() {
            self.start(out);
        }
        if self.run.is_some() {
            self.pump(out);
        }
        self.trim();
    }

    fn len(&self) -> usize {
        self.base + self.t.len()
    }

    fn t_at(&self, g: usize) -> f64 {
        self.t[g - self.base]
    }

    fn tp_at(&self, g: usize) -> f64 {
        self.tp[g - self.base]
    }

    /// The inputs at sample `g` (smoothed), with the setpoint when the drive runs.
    fn knot(&self, g: usize, drive: bool) -> Knot {
        let b = g - self.base;
        Knot {
            t: self.tp[b],
            z: self.heave_s[b],
            zd: self.heave_v[b],
            rack: self.rack[b],
            sp: if drive { self.sp[b].controller_nm } else { f64::NAN },
            comp: if drive { self.sp[b].compensation_nm } else { f64::NAN },
        }
    }

    /// Smooths every sample whose ±window is complete (a later sample lies beyond it).
    fn smooth(&mut self) {
        let (Some(&newest), half) = (self.tp.last(), HEAVE_SMOOTH_HALF_S) else {
            return;
        };
        loop {
            let i = self.base + self.heave_s.len();
            if i >= self.len() {
                return;
            }
            let ti = self.tp_at(i);
            if newest <= ti + half {
                return;
            }
            while self.tp_at(self.lo) < ti - half {
                self.lo += 1;
            }
            while self.hi + 1 < self.len() && self.tp_at(self.hi + 1) <= ti + half {
                self.hi += 1;
            }
            let b = self.base;
            let (y, d) = quadratic_at(&self.tp, &self.heave, i - b, self.lo - b, self.hi - b);
            self.heave_s.push(y);
            self.heave_v.push(d);
        }
    }

    /// Starts the model once the first 0.3 s (at least 5 samples) are smoothed: the start of
    /// [`super::replay::Experiment::from_log`] (at rest or in motion, [`estimate_start`]).
    fn start(&mut self, out: &mut Vec<StreamPoint>) {
        if self.base != 0 || self.t.is_empty() {
            return;
        }
        let t0 = self.t[0];
        let Some(&newest) = self.t.last() else { return };
        if newest < t0 + EQUILIBRIUM_S {
            return;
        }
        let n0 = equilibrium_samples(&self.t);
        if self.heave_s.len() < n0 {
            return;
        }
        let drive = self.with_drive
            && self.sp[..n0].iter().all(|s| s.controller_nm.is_finite())
            && self.speed[..n0].iter().all(|x| x.is_finite());
        // The hookload as the batch replay reads it: WT002, or WT003 when the frames lack it.
        let column = |k: usize| -> Option<Vec<f64>> {
            let c: Vec<f64> = self.measured.iter().map(|m| m[k]).collect();
            c.iter().any(|x| x.is_finite()).then_some(c)
        };
        let hook = column(0).or_else(|| column(4));
        let (mut setup, start) = estimate_start(&FirstSamples {
            t: &self.t,
            t_plc: &self.tp,
            heave_raw: &self.heave,
            heave: &self.heave_s,
            heave_vel: &self.heave_v,
            stroke: &self.stroke,
            p_air: &self.p_air,
            rack: &self.rack,
            hook: hook.as_deref(),
        });
        if drive {
            setup.drive_inertia_kg = DriveParams::default().reflected_inertia_kg();
        }
        self.start = Some(start);
        let tp0 = self.tp[0];
        let window: Vec<(f64, f64, f64)> = (0..start_window(&self.tp))
            .map(|i| {
                let k = self.knot(i, drive);
                (k.t, k.sp + k.comp, k.rack)
            })
            .collect();
        let motion = start.motion().map(|m| (m, window.as_slice()));
        let st = Stepper::new(
            &self.model,
            &setup,
            self.h,
            tp0,
            drive.then_some(SPEED_NOISE_RPM),
            drive,
            motion,
        );
        let mut run = Running {
            st,
            seg: 0,
            i: 0,
            drive,
        };
        // The samples at the first instant are the equilibrium itself.
        while run.i < self.len() && self.tp_at(run.i) <= tp0 {
            out.push(self.point(run.i, Some(run.st.at(tp0))));
            run.i += 1;
        }
        self.run = Some(run);
    }

    /// Steps the plant as far as the smoothed samples reach, emitting each sample it passes.
    fn pump(&mut self, out: &mut Vec<StreamPoint>) {
        let Some(mut run) = self.run.take() else { return };
        let smoothed = self.base + self.heave_s.len();
        if self.diverged {
            // Measured only: the model stays stopped until a restart.
            while run.i < self.len() {
                out.push(self.point(run.i, None));
                run.i += 1;
            }
            self.run = Some(run);
            return;
        }
        loop {
            let t = run.st.next_t();
            while run.seg + 1 < self.len() && self.tp_at(run.seg + 1) <= t {
                run.seg += 1;
            }
            // The segment's end must have arrived and be smoothed.
            if run.seg + 1 >= smoothed {
                break;
            }
            let (a, b) = (self.knot(run.seg, run.drive), self.knot(run.seg + 1, run.drive));
            if !run.st.step(&a, &b) {
                self.diverged = true;
                self.run = Some(run);
                self.pump(out);
                return;
            }
            while run.i < self.len() && self.tp_at(run.i) <= t + 1e-9 {
                let tp = self.tp_at(run.i);
                out.push(self.point(run.i, Some(run.st.at(tp))));
                run.st
                    .observe(tp, self.rack[run.i - self.base], self.stroke[run.i - self.base]);
                run.i += 1;
            }
        }
        self.run = Some(run);
    }

    /// Sample `g` with the model's outputs, stroke rate and friction (None: no model).
    fn point(&self, g: usize, model: Option<([f64; N_OUT], f64, f64)>) -> StreamPoint {
        let (model, stroke_rate_mps, friction_n) = model.unwrap_or(([f64::NAN; N_OUT], f64::NAN, f64::NAN));
        StreamPoint {
            t_s: self.t_at(g),
            measured: self.measured[g - self.base],
            model,
            stroke_rate_mps,
            friction_n,
        }
    }

    /// Drops buffered samples nothing needs any more (keeping one before the smoothing
    /// window, which the short-window fallback reads).
    fn trim(&mut self) {
        let Some(run) = &self.run else { return };
        let keep = self.lo.min(run.seg).min(run.i).saturating_sub(1);
        let n = keep.saturating_sub(self.base);
        if n < TRIM_BATCH {
            return;
        }
        for v in [
            &mut self.t,
            &mut self.tp,
            &mut self.heave,
            &mut self.rack,
            &mut self.speed,
            &mut self.p_air,
            &mut self.stroke,
        ] {
            v.drain(..n);
        }
        self.sp.drain(..n);
        self.measured.drain(..n);
        let s = n.min(self.heave_s.len());
        self.heave_s.drain(..s);
        self.heave_v.drain(..s);
        self.base += n;
    }
}
