//! Feedback gains scheduled on the drill string's stiffness (§7.2: "the controller parameters
//! may be automatically adjusted according to the length of the drill string"; §7.3).
//!
//! # Design rule (numbers from physics, not a lookup of the thesis's two settings)
//! The loop from rack force u to hookload T while the seals slide (docs/rig.md §3, eq. 3.47, 3.56,
//! linearised: the gas spring is nearly flat thanks to the equalizer):
//!
//!   G(s) = (ks + kd·s) / (m_e·s² + (kd + c)·s + ks)
//!
//! with m_e the moving mass plus the drive's reflected inertia and c the viscous seal and
//! orifice damping. In series: the PI of eq. 4.1 at the OB34 rate, the Chebyshev filter at the
//! filter task's rate with its zero-order hold (e^(−jωT/2)·sinc(ωT/2)), one PLC cycle of
//! transport delay and the drive's torque lag. For a stiffness ks the scheduler picks, over a
//! grid of integral times, the largest P whose sensitivity peak max|1/(1 + L(jω))| stays below
//! `ms_max` on the branch of gains reached from zero (a modulus margin: gain margin ≥
//! Ms/(Ms − 1), phase margin ≥ 2·asin(1/(2Ms))),
//! for every stiffness within a factor `robust_band` of the estimate (identification error),
//! and of those the pair with the largest low-frequency gain P/Ti (the friction steps at
//! reversals are low-frequency disturbances). Growing P from zero keeps the closed loop on the
//! stable side: it loses stability only when L(jω) crosses −1, which the margin forbids. A
//! table over a logarithmic grid of stiffnesses is computed once; the online gains interpolate
//! it in log ks.
//!
//! # Identification
//! With `stiffness_from_scene` the drill-string preset's stiffness is used. Otherwise ks is
//! identified from stick phases (§3.3: while the seals stick the stroke stands still and the
//! crown block moves with the platform): T = T_pre + ks·z_c with z_c = s − s0 + z_p − z_p0, so
//! over a short window, ks = ΔT/(Δs + Δz_p), informative while the stroke hardly moves. Δz_p is the
//! integral of the MRU velocity corrected by the fused observer's bias from half a second
//! before the window (the MRU's error is stationary at the reversals where the seals stick;
//! the observer itself would follow the standing stroke during a long stick). Each accepted
//! window (platform motion ≥ `ident_min_motion_m`, hookload change ≥ `ident_min_force_N`, mean
//! stroke rate ≤ `ident_max_stroke_rate_mps`: the seals stick or preslide — on the steel string
//! the bristles give about as much as the string does, so the stroke creeps — chosen on the
//! encoder alone, so that the MRU's error does not pick the windows it biases) gives one
//! estimate; the schedule uses
//! the median of the last `ident_memory` in log space, starting from the conservative end
//! (`ks_initial`). With a good feed-forward the seals hardly stick any more, so `probe_s`
//! seconds of follow at the start let the identifier see the passive stick-slip first.

use super::chebyshev::Chebyshev;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Settings of the scheduled feedback (`[controller.schedule]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScheduleParams {
    /// Largest allowed sensitivity peak Ms.
    pub ms_max: f64,
    /// The gains keep the margin for stiffnesses within this factor of the estimate.
    pub robust_band: f64,
    /// Upper bound on P.
    pub p_max: f64,
    /// Smallest integral time considered, s.
    pub ti_min_s: f64,
    /// Largest integral time considered, s.
    pub ti_max_s: f64,
    /// Viscous damping on the stroke assumed by the design, N·s/m.
    pub damping_n_s_per_m: f64,
    /// String damping assumed by the design, N·s/m.
    pub string_damping_n_s_per_m: f64,
    /// Stiffness assumed before the first identification, N/m (the soft end is the safe one).
    pub ks_initial: f64,
    /// Identification window, s.
    pub ident_window_s: f64,
    /// Smallest platform motion in a window for an estimate, m.
    pub ident_min_motion_m: f64,
    /// Largest mean stroke rate in a window, m/s: the seals stick or preslide (selected on the
    /// encoder alone, so the MRU's error in Δz_p does not choose the windows it biases).
    pub ident_max_stroke_rate_mps: f64,
    /// Smallest hookload change in a window, N (10× the load cell's noise).
    #[serde(rename = "ident_min_force_N")]
    pub ident_min_force_n: f64,
    /// Estimates kept for the median.
    pub ident_memory: usize,
    /// Age of the observer bias used for a window, s.
    pub ident_bias_delay_s: f64,
    /// Whether the identifier keeps learning once the loop is closed (its windows are then
    /// chosen by the controller's own action near reversals and come out biased soft; off, the
    /// probe's estimate is kept).
    pub ident_in_closed_loop: bool,
    /// Seconds at the start in follow mode while the identifier watches the passive
    /// stick-slip (0: engage at once, on `ks_initial` until sticks are seen).
    pub probe_s: f64,
}

impl Default for ScheduleParams {
    fn default() -> Self {
        ScheduleParams {
            ms_max: 1.8,
            robust_band: 2.0,
            p_max: 3.0,
            ti_min_s: 0.02,
            ti_max_s: 2.0,
            damping_n_s_per_m: 800.0,
            string_damping_n_s_per_m: 800.0,
            ks_initial: 8.0e4,
            ident_window_s: 0.04,
            ident_min_motion_m: 2e-4,
            ident_max_stroke_rate_mps: 4e-3,
            ident_min_force_n: 60.0,
            ident_memory: 15,
            probe_s: 8.0,
            ident_in_closed_loop: false,
            ident_bias_delay_s: 0.5,
        }
    }
}

/// What the loop looks like around the PI, for the design.
#[derive(Debug, Clone)]
pub struct LoopModel {
    /// Moving mass with the drive's reflected inertia, kg.
    pub mass_eff_kg: f64,
    /// Viscous damping on the stroke, N·s/m.
    pub damping: f64,
    /// String damping, N·s/m.
    pub string_damping: f64,
    /// PI rate (OB34), s.
    pub ts_s: f64,
    /// Filter task period, s (ZOH of the filtered value); 0 with no filter.
    pub filter_period_s: f64,
    /// The feedback filter, if any.
    pub filter: Option<Chebyshev>,
    /// Transport delay: one PLC cycle plus the torque lag, s.
    pub delay_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Cx(f64, f64);

impl Cx {
    fn mul(self, o: Cx) -> Cx {
        Cx(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: Cx) -> Cx {
        let d = o.0 * o.0 + o.1 * o.1;
        Cx((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    fn expj(ph: f64) -> Cx {
        Cx(ph.cos(), ph.sin())
    }
}

impl LoopModel {
    /// The frequencies of the margin check, rad/s (log grid 0.05 … 0.9·Nyquist of OB34).
    fn grid(&self) -> Vec<f64> {
        let hi = 0.9 * PI / self.ts_s;
        let n = 500;
        (0..n)
            .map(|i| 0.05 * (hi / 0.05).powf(i as f64 / (n - 1) as f64))
            .collect()
    }

    /// Everything in the loop but the PI's gains: plant, filter, hold, delay, at ω.
    fn fixed_part(&self, ks: f64, w: f64) -> Cx {
        let m = self.mass_eff_kg;
        let g = Cx(ks, self.string_damping * w).div(Cx(ks - m * w * w, (self.string_damping + self.damping) * w));
        let mut l = g.mul(Cx::expj(-w * self.delay_s));
        if let Some(f) = &self.filter {
            let (mag, ph) = f.response(w / (2.0 * PI));
            let t = self.filter_period_s;
            let x = 0.5 * w * t;
            let sinc = if x.abs() < 1e-9 { 1.0 } else { x.sin() / x };
            l = l.mul(Cx(mag * sinc * (ph - x).cos(), mag * sinc * (ph - x).sin()));
        }
        l
    }

    /// Sensitivity peak max|1/(1 + L)| for gains (P, Ti) and stiffness ks.
    pub fn sensitivity_peak(&self, ks: f64, p: f64, ti_s: f64) -> f64 {
        let grid = self.grid();
        let parts: Vec<Cx> = grid.iter().map(|&w| self.fixed_part(ks, w)).collect();
        self.peak_with(&grid, &parts, p, ti_s)
    }

    fn peak_with(&self, grid: &[f64], parts: &[Cx], p: f64, ti_s: f64) -> f64 {
        let mut peak: f64 = 0.0;
        for (&w, &fixed) in grid.iter().zip(parts) {
            // C(e^{jωTs}) = P·(1 + (Ts/Ti)·z/(z − 1)), eq. 4.1.
            let z = Cx::expj(w * self.ts_s);
            let integ = z.div(Cx(z.0 - 1.0, z.1));
            let c = Cx(p * (1.0 + self.ts_s / ti_s * integ.0), p * self.ts_s / ti_s * integ.1);
            let l = c.mul(fixed);
            let s = 1.0 / Cx(1.0 + l.0, l.1).abs();
            peak = peak.max(s);
        }
        peak
    }

    /// The design rule: (P, Ti) for stiffness ks (see the module docs).
    pub fn design(&self, ks: f64, sp: &ScheduleParams) -> (f64, f64) {
        let grid = self.grid();
        // Robust to the identification: the gains must keep the margin for every stiffness in
        // [ks/b, ks·b] (checked at both ends and the middle).
        let b = sp.robust_band.max(1.0);
        let parts: Vec<Vec<Cx>> = [ks / b, ks, ks * b]
            .iter()
            .map(|&k| grid.iter().map(|&w| self.fixed_part(k, w)).collect())
            .collect();
        let mut best = (0.0, sp.ti_max_s);
        let mut best_score = -1.0;
        let n_ti = 16;
        for i in 0..n_ti {
            let ti = sp.ti_min_s * (sp.ti_max_s / sp.ti_min_s).powf(i as f64 / (n_ti - 1) as f64);
            // Continuation in P from a small gain: the closed loop can only lose stability by
            // L crossing −1, where Ms grows without bound, so the first P that violates the
            // margin bounds the stable branch (a bisection over [0, p_max] could land on an
            // unstable gain that encircles −1 at a distance). Geometric steps of 5 %, then
            // bisection between the last good and the first bad gain.
            let ok = |p: f64| parts.iter().all(|pp| self.peak_with(&grid, pp, p, ti) <= sp.ms_max);
            let mut lo = 1e-3;
            if !ok(lo) {
                continue;
            }
            let mut hi = f64::NAN;
            while lo < sp.p_max {
                let next = (lo * 1.05).min(sp.p_max);
                if ok(next) {
                    lo = next;
                    if next >= sp.p_max {
                        break;
                    }
                } else {
                    hi = next;
                    break;
                }
            }
            if hi.is_finite() {
                for _ in 0..20 {
                    let mid = 0.5 * (lo + hi);
                    if ok(mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
            }
            let score = lo / ti;
            if score > best_score {
                best_score = score;
                best = (lo, ti);
            }
        }
        best
    }
}

/// The table of designed gains over log ks.
#[derive(Debug, Clone, PartialEq)]
pub struct GainTable {
    log_ks: Vec<f64>,
    p: Vec<f64>,
    ti: Vec<f64>,
}

impl GainTable {
    /// Designs the gains at `n` stiffnesses between `ks_lo` and `ks_hi` (logarithmic).
    pub fn build(model: &LoopModel, sp: &ScheduleParams, ks_lo: f64, ks_hi: f64, n: usize) -> GainTable {
        let n = n.max(2);
        let mut t = GainTable {
            log_ks: Vec::new(),
            p: Vec::new(),
            ti: Vec::new(),
        };
        for i in 0..n {
            let lk = ks_lo.ln() + (ks_hi.ln() - ks_lo.ln()) * i as f64 / (n - 1) as f64;
            let (p, ti) = model.design(lk.exp(), sp);
            t.log_ks.push(lk);
            t.p.push(p);
            t.ti.push(ti);
        }
        t
    }

    /// Gains at stiffness ks (linear in log ks, P and 1/Ti interpolated; clamped at the ends).
    pub fn gains(&self, ks: f64) -> (f64, f64) {
        let lk = ks.max(1.0).ln();
        let n = self.log_ks.len();
        if lk <= self.log_ks[0] {
            return (self.p[0], self.ti[0]);
        }
        if lk >= self.log_ks[n - 1] {
            return (self.p[n - 1], self.ti[n - 1]);
        }
        let mut i = 0;
        while i + 2 < n && self.log_ks[i + 1] < lk {
            i += 1;
        }
        let f = (lk - self.log_ks[i]) / (self.log_ks[i + 1] - self.log_ks[i]);
        let p = self.p[i] + f * (self.p[i + 1] - self.p[i]);
        let inv_ti = 1.0 / self.ti[i] + f * (1.0 / self.ti[i + 1] - 1.0 / self.ti[i]);
        (p, 1.0 / inv_ti)
    }
}

/// Online stiffness identification from stick phases.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessIdentifier {
    p: ScheduleParams,
    windows: [usize; 4],
    dt: f64,
    hist: std::collections::VecDeque<(f64, f64, f64, f64)>,
    bias: std::collections::VecDeque<f64>,
    zp: f64,
    estimates: std::collections::VecDeque<f64>,
    current: f64,
    accepted: usize,
}

impl StiffnessIdentifier {
    /// An identifier fed every `dt` seconds. Windows of 1, 2, 4 and 8 times `ident_window_s`
    /// are tried (the slow platform of a stick near a reversal needs the longer ones).
    pub fn new(p: ScheduleParams, dt: f64) -> StiffnessIdentifier {
        let w = ((p.ident_window_s / dt).round() as usize).max(2);
        StiffnessIdentifier {
            p,
            windows: [w, 2 * w, 4 * w, 8 * w],
            dt,
            hist: std::collections::VecDeque::with_capacity(8 * w + 1),
            bias: std::collections::VecDeque::new(),
            zp: 0.0,
            estimates: std::collections::VecDeque::new(),
            current: p.ks_initial,
            accepted: 0,
        }
    }

    /// Present estimate, N/m.
    pub fn stiffness(&self) -> f64 {
        self.current
    }

    /// Windows accepted so far.
    pub fn accepted(&self) -> usize {
        self.accepted
    }

    /// One cycle: hookload (N), stroke (m), the MRU's heave velocity (m/s, up +) and the fused
    /// observer's bias b̂ (m/s: v_mru − b̂ is the observer's platform velocity). The bias used
    /// for a window is the one `ident_bias_delay_s` before it: during a long stick (rubber) the
    /// observer pulls b̂ towards the standing stroke and would hide the platform's motion, while
    /// the MRU's own error, largest at a reversal where the sticks happen, is stationary there.
    pub fn update(&mut self, hook_n: f64, stroke_m: f64, mru_vel_mps: f64, bias_mps: f64, dt: f64) {
        self.zp += mru_vel_mps * dt;
        self.bias.push_back(bias_mps);
        let delay = ((self.p.ident_bias_delay_s / dt).round() as usize).max(1);
        while self.bias.len() > delay + 1 {
            self.bias.pop_front();
        }
        let b = self.bias[0];
        self.hist.push_back((hook_n, stroke_m, self.zp, b));
        let longest = self.windows[3];
        while self.hist.len() > longest + 1 {
            self.hist.pop_front();
        }
        let last = self.hist.len() - 1;
        let (t1, s1, z1, _) = self.hist[last];
        // The longest window that qualifies: the platform moved enough, the stroke stood still.
        let mut found = None;
        for &w in &self.windows {
            if w > last {
                break;
            }
            let (t0, s0, z0, b0) = self.hist[last - w];
            let (dz, ds) = (z1 - z0 - b0 * w as f64 * self.dt, s1 - s0);
            if dz.abs() >= self.p.ident_min_motion_m
                && ds.abs() <= self.p.ident_max_stroke_rate_mps * w as f64 * self.dt
                && (t1 - t0).abs() >= self.p.ident_min_force_n
            {
                found = Some((t1 - t0) / (ds + dz));
            }
        }
        let Some(k) = found else { return };
        if !(k.is_finite() && k > 1e3 && k < 1e8) {
            return;
        }
        // Non-overlapping windows: start the next one fresh.
        self.hist.clear();
        self.accepted += 1;
        self.estimates.push_back(k.ln());
        while self.estimates.len() > self.p.ident_memory.max(1) {
            self.estimates.pop_front();
        }
        let mut v: Vec<f64> = self.estimates.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        self.current = v[v.len() / 2].exp();
    }
}
