//! Replay on a live stream: the model driven by the rig's measured inputs (`heave_cmd_m`,
//! `wt001_rack_N`) as the samples arrive, exactly as [`super::replay::simulate`] drives it
//! from a whole log.
//!
//! The batch replay smooths the heave command with local quadratic fits over ±50 ms around
//! each sample and interpolates it with cubic Hermite between samples; both need the samples
//! up to 50 ms *after* the one in hand. So the stream model runs behind the newest sample by
//! that window (plus one sampling interval): a sample is smoothed once a later one more than
//! 50 ms newer has arrived, and the plant steps up to the newest smoothed sample. Everything
//! else — the starting equilibrium from the first 0.3 s, the 2 ms step from the first sample's
//! time, the linear rack force, the outputs interpolated to each sample's time — is the batch
//! code's, so a stream fed a whole log gives the batch prediction (`tests/identify_stream.rs`).
//!
//! The stream restarts (a new equilibrium) when rig time goes backwards (the rig restarted)
//! or jumps forward by more than [`MAX_GAP_S`] (a lost link: the inputs in between are
//! unknown).

use super::replay::{
    EQUILIBRIUM_MIN_SAMPLES, EQUILIBRIUM_S, HEAVE_SMOOTH_HALF_S, OUT_CHANNELS, hermite_at, interpolate, quadratic_at,
};
use crate::data::channels::{N, ix};
use crate::sim::model::Model;
use crate::sim::plant::{Inputs, Outputs, Plant, RigSetup};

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
    pub measured: [f64; 5],
    /// The model's outputs at the same time; NaN after the model diverged.
    pub model: [f64; 5],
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
    plant: Plant,
    t0: f64,
    k: u64,
    /// Global index of the segment start (t[seg] ≤ the next step's time < t[seg + 1]).
    seg: usize,
    /// Global index of the next sample to emit.
    i: usize,
    prev: Outputs,
    t_prev: f64,
}

/// The model driven by a stream of rig samples.
pub struct StreamReplay {
    model: Model,
    h: f64,
    /// Global index of element 0 of the buffers.
    base: usize,
    t: Vec<f64>,
    heave: Vec<f64>,
    rack: Vec<f64>,
    p_air: Vec<f64>,
    stroke: Vec<f64>,
    measured: Vec<[f64; 5]>,
    /// Smoothed heave and its rate for buffer indices `0..heave_s.len()`.
    heave_s: Vec<f64>,
    heave_v: Vec<f64>,
    /// Smoothing window (global indices) of the next sample to smooth.
    lo: usize,
    hi: usize,
    run: Option<Running>,
    diverged: bool,
    restarts: u64,
}

impl StreamReplay {
    /// A stream replay of `model` stepping at `h` (the batch replay's
    /// [`super::replay::REPLAY_STEP_S`]).
    pub fn new(model: Model, h: f64) -> StreamReplay {
        StreamReplay {
            model,
            h,
            base: 0,
            t: Vec::new(),
            heave: Vec::new(),
            rack: Vec::new(),
            p_air: Vec::new(),
            stroke: Vec::new(),
            measured: Vec::new(),
            heave_s: Vec::new(),
            heave_v: Vec::new(),
            lo: 0,
            hi: 0,
            run: None,
            diverged: false,
            restarts: 0,
        }
    }

    /// Forget every sample: the next ones start a new equilibrium.
    pub fn restart(&mut self) {
        let restarts = self.restarts + 1;
        *self = StreamReplay::new(self.model.clone(), self.h);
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

    /// Whether the model blew up (non-finite state); it stays stopped until a restart.
    pub fn diverged(&self) -> bool {
        self.diverged
    }

    /// Rig time the model has reached, s.
    pub fn model_time(&self) -> Option<f64> {
        self.run.as_ref().map(|r| r.t_prev)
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
        self.heave.push(v[ix::HEAVE]);
        self.rack.push(v[ix::RACK]);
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

    /// Smooths every sample whose ±window is complete (a later sample lies beyond it).
    fn smooth(&mut self) {
        let (Some(&newest), half) = (self.t.last(), HEAVE_SMOOTH_HALF_S) else {
            return;
        };
        loop {
            let i = self.base + self.heave_s.len();
            if i >= self.len() {
                return;
            }
            let ti = self.t_at(i);
            if newest <= ti + half {
                return;
            }
            while self.t_at(self.lo) < ti - half {
                self.lo += 1;
            }
            while self.hi + 1 < self.len() && self.t_at(self.hi + 1) <= ti + half {
                self.hi += 1;
            }
            let b = self.base;
            let (y, d) = quadratic_at(&self.t, &self.heave, i - b, self.lo - b, self.hi - b);
            self.heave_s.push(y);
            self.heave_v.push(d);
        }
    }

    /// Starts the model once the first 0.3 s (at least 5 samples) are smoothed: the starting
    /// equilibrium of [`super::replay::Experiment::from_log`].
    fn start(&mut self, out: &mut Vec<StreamPoint>) {
        if self.base != 0 || self.t.is_empty() {
            return;
        }
        let t0 = self.t[0];
        let Some(&newest) = self.t.last() else { return };
        if newest < t0 + EQUILIBRIUM_S {
            return;
        }
        let n0 = self
            .t
            .iter()
            .take_while(|&&t| t < t0 + EQUILIBRIUM_S)
            .count()
            .max(EQUILIBRIUM_MIN_SAMPLES);
        if self.heave_s.len() < n0 {
            return;
        }
        let mean = |x: &[f64]| x[..n0].iter().sum::<f64>() / n0 as f64;
        let setup = RigSetup {
            air_pressure_pa: mean(&self.p_air) * 1e5,
            stroke_m: mean(&self.stroke),
            heave_m: mean(&self.heave_s),
            rack_force_n: mean(&self.rack),
            drive_inertia_kg: 0.0,
        };
        let plant = Plant::new(&self.model, &setup, self.h);
        let prev = *plant.outputs();
        let mut run = Running {
            plant,
            t0,
            k: 0,
            seg: 0,
            i: 0,
            prev,
            t_prev: t0,
        };
        // The samples at the first time are the equilibrium itself.
        while run.i < self.len() && self.t_at(run.i) <= t0 {
            out.push(self.point(run.i, Some((&prev, &prev, 0.0))));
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
            let t = run.t0 + (run.k + 1) as f64 * self.h;
            while run.seg + 1 < self.len() && self.t_at(run.seg + 1) <= t {
                run.seg += 1;
            }
            // The segment's end must have arrived and be smoothed.
            if run.seg + 1 >= smoothed {
                break;
            }
            run.k += 1;
            let (a, b) = (run.seg - self.base, run.seg + 1 - self.base);
            let (ta, tb) = (self.t[a], self.t[b]);
            let (z, zd) = hermite_at(
                &[ta, tb],
                &[self.heave_s[a], self.heave_s[b]],
                &[self.heave_v[a], self.heave_v[b]],
                0,
                t,
            );
            // Rack force linear between samples, as the batch replay does.
            let rack = self.rack[a] + (self.rack[b] - self.rack[a]) * ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
            run.plant.step(&Inputs {
                heave_m: z,
                heave_vel_mps: zd,
                rack_force_n: rack,
            });
            let cur = *run.plant.outputs();
            if !(cur.hook_n.is_finite() && cur.p_fluid_pa.is_finite() && cur.stroke_m.is_finite()) {
                self.diverged = true;
                self.run = Some(run);
                self.pump(out);
                return;
            }
            while run.i < self.len() && self.t_at(run.i) <= t {
                let w = ((self.t_at(run.i) - run.t_prev) / self.h).clamp(0.0, 1.0);
                out.push(self.point(run.i, Some((&run.prev, &cur, w))));
                run.i += 1;
            }
            run.prev = cur;
            run.t_prev = t;
        }
        self.run = Some(run);
    }

    /// Sample `g` with the model's outputs a fraction `w` from `a` to `b` (None: no model).
    fn point(&self, g: usize, model: Option<(&Outputs, &Outputs, f64)>) -> StreamPoint {
        let (model, stroke_rate_mps, friction_n) = match model {
            Some((a, b, w)) => interpolate(a, b, w),
            None => ([f64::NAN; 5], f64::NAN, f64::NAN),
        };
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
            &mut self.heave,
            &mut self.rack,
            &mut self.p_air,
            &mut self.stroke,
        ] {
            v.drain(..n);
        }
        self.measured.drain(..n);
        let s = n.min(self.heave_s.len());
        self.heave_s.drain(..s);
        self.heave_v.drain(..s);
        self.base += n;
    }
}
