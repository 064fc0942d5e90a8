//! Friction feed-forward, the PLC's FB3002 (thesis §4.2, §6.4, Fig. 4.4) and its adaptive
//! successor (§7.3's first recommendation).
//!
//! Sign convention: v is the stroke rate (extending +, docs/rig.md §3), the estimate F has the sign
//! of the seal friction (it opposes the stroke, entering the crown block balance as −F), so the
//! feed-forward rack force that cancels it is +F. Fed by the MRU, v = −(heave velocity): the
//! crown block is assumed still ("Gain −1" in front of the estimator in Fig. 4.4).
//!
//! Estimators:
//! - velocity gain: F = kv·v (the traditional heave feed-forward, Fig. 4.2b);
//! - Stribeck, static (eq. 3.19): F = sgn(v)·(Fc + (Fs − Fc)·e^(−(|v|/vL)^a) + kp·|p2|) + kv·v,
//!   with a smooth sign v/√(v² + v_ε²) so the map stays continuous at reversal;
//! - LuGre, dynamic (eq. 3.37–3.39): ż = v − |v|·z·σ0/g(v), g(v) = Fc + (Fs − Fc)·e^(−|v/vs|)
//!   (g in newtons: eq. 3.39 multiplied by σ0), F = σ0·z + σ1·ż + σ2·v. The thesis tuned
//!   σ2 = 1500 N·s/m, larger than the seal's own viscous term because the estimator also
//!   carries the orifice's (§4.2). kp·p2 of eq. 3.37 is read as a pressure-dependent level
//!   (added to Fc and Fs), as the plant's `pressure_friction` does: a constant kp·p2 force
//!   would not be friction. The bristle equation is linear in z for a v held over the cycle,
//!   and is integrated exactly: z' = z∞ + (z − z∞)·e^(−a·dt), a = |v|σ0/g, z∞ = sgn(v)·g/σ0;
//! - adaptive LuGre: the LuGre shape (presliding length δ = Fc/σ0, breakaway ratio Fs/Fc,
//!   Stribeck velocity) is kept, the level Fc and the viscous coefficient σ2 are re-estimated
//!   online (σ2 optionally) by recursive least squares with forgetting from the crown block's force balance
//!   (eq. 3.56 rearranged): F_meas = lift − m·g − WT002 + WT001, lift = PT002·(A1 + A2·k(s))
//!   (eq. 3.36, 3.42). With w = σ0·z/Fc (the normalised bristle), F = Fc·w + σ1·δ·ẇ + σ2·v is
//!   linear in (Fc, σ2, bias): the regression is φ = [w, v, 1]. Measurement and regressors go
//!   through the same low-pass (the block's inertia and the string's ringing are not in the
//!   regression), and the month-to-month change of the seals (§7.2: −200 N static friction
//!   April → May) is tracked without retuning.

use serde::{Deserialize, Serialize};

/// Which friction feed-forward runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedForwardKind {
    /// None.
    None,
    /// Velocity gain.
    Velocity,
    /// Static Stribeck map (eq. 3.19).
    Stribeck,
    /// LuGre estimator (eq. 3.37–3.39), FB3002.
    Lugre,
    /// LuGre with its level and viscous coefficient re-estimated online (RLS).
    Adaptive,
}

impl FeedForwardKind {
    /// Short id.
    pub fn as_str(self) -> &'static str {
        match self {
            FeedForwardKind::None => "none",
            FeedForwardKind::Velocity => "velocity",
            FeedForwardKind::Stribeck => "stribeck",
            FeedForwardKind::Lugre => "lugre",
            FeedForwardKind::Adaptive => "adaptive",
        }
    }
}

/// Velocity-gain feed-forward parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VelocityGainParams {
    /// Gain, N·s/m.
    pub kv: f64,
}

impl Default for VelocityGainParams {
    fn default() -> Self {
        // The viscous part the LuGre estimator carries (σ2, §4.2).
        VelocityGainParams { kv: 1500.0 }
    }
}

/// Stribeck feed-forward parameters (eq. 3.19), defaults from Table 3.2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StribeckParams {
    /// Coulomb level Fc, N.
    pub fc: f64,
    /// Static level Fs, N.
    pub fs: f64,
    /// Stribeck velocity vL, m/s.
    pub vl: f64,
    /// Exponent a.
    pub exponent: f64,
    /// Viscous coefficient kv, N·s/m.
    pub kv: f64,
    /// Pressure coefficient kp, N/Pa (Table 3.2: 10 N/bar).
    pub kp: f64,
    /// Smoothing speed of the sign at reversal, m/s.
    pub v_eps: f64,
}

impl Default for StribeckParams {
    fn default() -> Self {
        StribeckParams {
            fc: 350.0,
            fs: 500.0,
            vl: 0.002,
            exponent: 1.0,
            kv: 500.0,
            kp: 1e-4,
            v_eps: 5e-4,
        }
    }
}

/// LuGre estimator parameters (eq. 3.37–3.39).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LugreParams {
    /// Bristle stiffness σ0, N/m.
    pub sigma0: f64,
    /// Bristle damping σ1, N·s/m.
    pub sigma1: f64,
    /// Viscous coefficient σ2, N·s/m (thesis tuned 1500).
    pub sigma2: f64,
    /// Coulomb level Fc, N.
    pub fc: f64,
    /// Static level Fs, N.
    pub fs: f64,
    /// Stribeck velocity vs, m/s.
    pub vs: f64,
    /// Level added per pascal of cylinder pressure, N/Pa.
    pub kp: f64,
}

impl Default for LugreParams {
    /// The thesis model's seal friction (scenes/models/thesis.toml) with the thesis's σ2 = 1500.
    fn default() -> Self {
        LugreParams {
            sigma0: 1.5e6,
            sigma1: 2.0e3,
            sigma2: 1500.0,
            fc: 265.0,
            fs: 295.0,
            vs: 0.002,
            kp: 0.0,
        }
    }
}

impl LugreParams {
    /// σ0·g(v) of eq. 3.39 in newtons at cylinder pressure p2 (gauge, Pa).
    #[inline]
    pub fn level(&self, v: f64, p2_pa: f64) -> f64 {
        let extra = self.kp * p2_pa.max(0.0);
        let fc = (self.fc + extra).max(1e-3);
        let fs = (self.fs + extra).max(fc);
        fc + (fs - fc) * (-(v / self.vs).abs()).exp()
    }
}

/// The LuGre estimator's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LugreEstimator {
    /// Parameters.
    pub p: LugreParams,
    z: f64,
}

impl LugreEstimator {
    /// At rest.
    pub fn new(p: LugreParams) -> LugreEstimator {
        LugreEstimator { p, z: 0.0 }
    }

    /// Bristle deflection z, m.
    pub fn bristle(&self) -> f64 {
        self.z
    }

    /// Advances over `dt` with v held; returns the friction estimate F, N.
    pub fn update(&mut self, v: f64, p2_pa: f64, dt: f64) -> f64 {
        let p = &self.p;
        let lvl = p.level(v, p2_pa);
        let a = v.abs() * p.sigma0 / lvl;
        let z_new = if a * dt < 1e-9 {
            self.z + v * dt
        } else {
            let z_inf = v.signum() * lvl / p.sigma0;
            z_inf + (self.z - z_inf) * (-a * dt).exp()
        };
        let zd = (z_new - self.z) / dt.max(1e-12);
        self.z = z_new;
        p.sigma0 * z_new + p.sigma1 * zd + p.sigma2 * v
    }
}

/// Static Stribeck map (eq. 3.19), N.
pub fn stribeck_force(p: &StribeckParams, v: f64, p2_pa: f64) -> f64 {
    let sgn = v / (v * v + p.v_eps * p.v_eps).sqrt();
    let x = v.abs() / p.vl;
    let e = if p.exponent == 1.0 { x } else { x.powf(p.exponent) };
    sgn * (p.fc + (p.fs - p.fc) * (-e).exp() + p.kp * p2_pa.abs()) + p.kv * v
}

/// Settings of the adaptive feed-forward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveParams {
    /// Forgetting factor per regression update (one per filter task, 20 ms): 0.9995 forgets
    /// with a time constant of 20 ms/(1 − λ) = 40 s.
    pub forgetting: f64,
    /// Corner of the low-pass applied to measurement and regressors, Hz.
    pub lowpass_hz: f64,
    /// Initial covariance of the level (N²) and of σ2 ((N·s/m)²); bias gets the level's.
    pub p0_level: f64,
    /// Initial covariance of σ2.
    pub p0_sigma2: f64,
    /// Bounds on the estimated level Fc, N.
    pub fc_min: f64,
    /// Upper bound of Fc, N.
    pub fc_max: f64,
    /// Bounds on σ2, N·s/m.
    pub sigma2_min: f64,
    /// Upper bound of σ2.
    pub sigma2_max: f64,
    /// Seconds of data before the estimate is used (the initial LuGre parameters until then).
    pub warmup_s: f64,
    /// Whether σ2 is re-estimated too (off: only the level Fc and the bias; the viscous share
    /// and the level are correlated over a wave, and the month-to-month change the thesis saw
    /// was in the static level).
    pub adapt_sigma2: bool,
    /// Reversals of the stroke seen before the estimate is used: until the bristle has changed
    /// sign the level and the bias are collinear regressors and their split is arbitrary.
    pub min_reversals: u32,
    /// Bound on the bias term, N (weight and lift errors of the design model).
    #[serde(rename = "bias_max_N")]
    pub bias_max_n: f64,
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        AdaptiveParams {
            forgetting: 0.9995,
            lowpass_hz: 2.0,
            p0_level: 1e4,
            p0_sigma2: 1e6,
            fc_min: 20.0,
            fc_max: 1500.0,
            sigma2_min: 0.0,
            sigma2_max: 2e4,
            warmup_s: 5.0,
            adapt_sigma2: false,
            min_reversals: 2,
            bias_max_n: 400.0,
        }
    }
}

/// Second-order critically damped low-pass (two cascaded first-order, exact discretisation).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lp2 {
    a: f64,
    y1: f64,
    y2: f64,
    primed: bool,
}

impl Lp2 {
    fn new(f_hz: f64, dt: f64) -> Lp2 {
        Lp2 {
            a: 1.0 - (-std::f64::consts::TAU * f_hz * dt).exp(),
            y1: 0.0,
            y2: 0.0,
            primed: false,
        }
    }
    fn step(&mut self, x: f64) -> f64 {
        if !self.primed {
            self.y1 = x;
            self.y2 = x;
            self.primed = true;
        }
        self.y1 += self.a * (x - self.y1);
        self.y2 += self.a * (self.y1 - self.y2);
        self.y2
    }
}

/// What the crown block's force balance needs to measure the friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BalanceModel {
    /// Moving mass m (its weight m·g), kg.
    pub mass_kg: f64,
    /// Main cylinders' area A1, m².
    pub area_main_m2: f64,
    /// Equalizing cylinders' area A2, m² (0 without the equalizer).
    pub area_eq_m2: f64,
}

impl BalanceModel {
    /// Lift p2·(A1 + A2·k(s)) (eq. 3.36, 3.42), N.
    pub fn lift(&self, p2_pa: f64, stroke_m: f64) -> f64 {
        p2_pa * (self.area_main_m2 + self.area_eq_m2 * crate::sim::effects::equalizer::gearing(stroke_m))
    }

    /// Friction from the measured forces (eq. 3.56 quasi-static): lift − m·g − T + F_rack, N.
    pub fn friction(&self, p2_pa: f64, stroke_m: f64, hook_n: f64, rack_n: f64) -> f64 {
        self.lift(p2_pa, stroke_m) - self.mass_kg * crate::sim::model::GRAVITY - hook_n + rack_n
    }
}

/// The adaptive LuGre feed-forward: LuGre shape, RLS on level, σ2 and a bias.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveLugre {
    base: LugreParams,
    cfg: AdaptiveParams,
    balance: BalanceModel,
    /// Normalised bristle w = σ0·z/Fc (−1..1 in steady sliding, beyond at breakaway).
    w: f64,
    wd: f64,
    theta: [f64; 3],
    cov: [[f64; 3]; 3],
    lp_y: Lp2,
    lp_w: Lp2,
    lp_v: Lp2,
    lp_s: Lp2,
    lp_vm: Lp2,
    s_hist: [f64; 3],
    vm_last: Option<f64>,
    task_dt: f64,
    t_s: f64,
    updates: u64,
    reversals: u32,
    last_sign: f64,
}

impl AdaptiveLugre {
    /// Starts from the LuGre parameters `base` (the level's shape is kept from them).
    pub fn new(base: LugreParams, cfg: AdaptiveParams, balance: BalanceModel, task_dt: f64) -> AdaptiveLugre {
        let c = [
            [cfg.p0_level, 0.0, 0.0],
            [0.0, cfg.p0_sigma2, 0.0],
            [0.0, 0.0, cfg.p0_level],
        ];
        AdaptiveLugre {
            base,
            cfg,
            balance,
            w: 0.0,
            wd: 0.0,
            theta: [base.fc, base.sigma2, 0.0],
            cov: c,
            lp_y: Lp2::new(cfg.lowpass_hz, task_dt),
            lp_w: Lp2::new(cfg.lowpass_hz, task_dt),
            lp_v: Lp2::new(cfg.lowpass_hz, task_dt),
            lp_s: Lp2::new(cfg.lowpass_hz, task_dt),
            lp_vm: Lp2::new(cfg.lowpass_hz, task_dt),
            s_hist: [f64::NAN; 3],
            vm_last: None,
            task_dt,
            t_s: 0.0,
            updates: 0,
            reversals: 0,
            last_sign: 0.0,
        }
    }

    /// Present estimates (Fc N, σ2 N·s/m, bias N).
    pub fn estimates(&self) -> [f64; 3] {
        self.theta
    }

    /// The level Fc in use, N.
    pub fn level(&self) -> f64 {
        if self.learned() { self.theta[0] } else { self.base.fc }
    }

    /// Whether the estimate is in use (after the warm-up time and reversals).
    pub fn learned(&self) -> bool {
        self.t_s >= self.cfg.warmup_s && self.reversals >= self.cfg.min_reversals
    }

    /// Presliding length δ = Fc/σ0 of the base parameters, m.
    fn delta(&self) -> f64 {
        self.base.fc / self.base.sigma0
    }

    /// Advances the normalised bristle over `dt` at v held: δ·ẇ = v − |v|·w/ℓ(v),
    /// ℓ(v) = 1 + (Fs/Fc − 1)·e^(−|v/vs|) (eq. 3.38 divided by Fc/σ0).
    pub fn update(&mut self, v: f64, dt: f64) -> f64 {
        let d = self.delta();
        let rho = (self.base.fs / self.base.fc - 1.0).max(0.0);
        let ell = 1.0 + rho * (-(v / self.base.vs).abs()).exp();
        let a = v.abs() / (d * ell);
        let w_new = if a * dt < 1e-9 {
            self.w + v * dt / d
        } else {
            let w_inf = v.signum() * ell;
            w_inf + (self.w - w_inf) * (-a * dt).exp()
        };
        self.wd = (w_new - self.w) / dt.max(1e-12);
        self.w = w_new;
        self.t_s += dt;
        let sign = if self.w > 0.5 {
            1.0
        } else if self.w < -0.5 {
            -1.0
        } else {
            self.last_sign
        };
        if sign != self.last_sign && self.last_sign != 0.0 {
            self.reversals += 1;
        }
        self.last_sign = sign;
        let (fc, s2) = if self.learned() {
            (self.theta[0], self.theta[1])
        } else {
            (self.base.fc, self.base.sigma2)
        };
        fc * self.w + self.base.sigma1 * d * self.wd + s2 * v
    }

    /// One regression update (at the filter task's rate) from the measured forces, the stroke,
    /// the MRU's heave velocity and the velocity estimate of the moment. The block's inertia
    /// m·z̈_c, z_c = s + z_p (docs/rig.md §3), is taken out of the balance with accelerations from the
    /// low-passed stroke and MRU velocity (the same low-pass as the regression's, so the
    /// filtered balance is consistent).
    #[allow(clippy::needless_range_loop)] // the RLS update is written as its matrix algebra
    pub fn learn(&mut self, v: f64, p2_pa: f64, stroke_m: f64, hook_n: f64, rack_n: f64, mru_vel_mps: f64) {
        let y_raw = self.balance.friction(p2_pa, stroke_m, hook_n, rack_n);
        let sf = self.lp_s.step(stroke_m);
        let vmf = self.lp_vm.step(mru_vel_mps);
        self.s_hist = [self.s_hist[1], self.s_hist[2], sf];
        let dt = self.task_dt.max(1e-9);
        let s_acc = (self.s_hist[2] - 2.0 * self.s_hist[1] + self.s_hist[0]) / (dt * dt);
        let p_acc = self.vm_last.map_or(0.0, |l| (vmf - l) / dt);
        self.vm_last = Some(vmf);
        let inertia = if s_acc.is_finite() {
            self.balance.mass_kg * (s_acc + p_acc)
        } else {
            0.0
        };
        let vf = self.lp_v.step(v);
        let (y, phi) = if self.cfg.adapt_sigma2 {
            (self.lp_y.step(y_raw) - inertia, [self.lp_w.step(self.w), vf, 1.0])
        } else {
            (
                self.lp_y.step(y_raw) - inertia - self.base.sigma2 * vf,
                [self.lp_w.step(self.w), 0.0, 1.0],
            )
        };
        // Before the first reversal the bristle's sign never changed: level and bias are the same
        // regressor, the data fix only their difference, and RLS would wander along that line
        // (into the bounds, where it would stick). Learn from the first reversal on.
        if self.reversals == 0 {
            return;
        }
        // RLS with forgetting λ: k = Pφ/(λ + φᵀPφ), θ += k(y − φᵀθ), P = (P − kφᵀP)/λ.
        let lam = self.cfg.forgetting;
        let mut pphi = [0.0; 3];
        for (i, row) in self.cov.iter().enumerate() {
            pphi[i] = row.iter().zip(&phi).map(|(a, b)| a * b).sum();
        }
        let denom = lam + phi.iter().zip(&pphi).map(|(a, b)| a * b).sum::<f64>();
        if !(denom.is_finite() && denom > 0.0) {
            return;
        }
        let k: [f64; 3] = [pphi[0] / denom, pphi[1] / denom, pphi[2] / denom];
        let err = y - phi.iter().zip(&self.theta).map(|(a, b)| a * b).sum::<f64>();
        for i in 0..3 {
            self.theta[i] += k[i] * err;
        }
        let mut next = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                next[i][j] = (self.cov[i][j] - k[i] * pphi[j]) / lam;
            }
        }
        // Keep the covariance symmetric and bounded (no wind-up of P without excitation): first
        // symmetrise, then scale P → D·P·D with D = diag(√min(1, cap_i/P_ii)), which keeps it
        // positive definite.
        for i in 0..3 {
            for j in 0..3 {
                self.cov[i][j] = 0.5 * (next[i][j] + next[j][i]);
            }
        }
        let mut dscale = [1.0; 3];
        for (i, d) in dscale.iter_mut().enumerate() {
            let cap = if i == 1 {
                if self.cfg.adapt_sigma2 { self.cfg.p0_sigma2 } else { 0.0 }
            } else {
                self.cfg.p0_level
            };
            if self.cov[i][i] > cap {
                *d = if cap > 0.0 { (cap / self.cov[i][i]).sqrt() } else { 0.0 };
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                self.cov[i][j] *= dscale[i] * dscale[j];
            }
        }
        self.theta[0] = self.theta[0].clamp(self.cfg.fc_min, self.cfg.fc_max);
        self.theta[1] = self.theta[1].clamp(self.cfg.sigma2_min, self.cfg.sigma2_max);
        self.theta[2] = self.theta[2].clamp(-self.cfg.bias_max_n, self.cfg.bias_max_n);
        self.updates += 1;
    }
}

/// A feed-forward of any kind, with its state.
#[derive(Debug, Clone, PartialEq)]
pub enum FeedForward {
    /// None.
    None,
    /// Velocity gain.
    Velocity(VelocityGainParams),
    /// Stribeck map.
    Stribeck(StribeckParams),
    /// LuGre estimator.
    Lugre(LugreEstimator),
    /// Adaptive LuGre.
    Adaptive(Box<AdaptiveLugre>),
}

impl FeedForward {
    /// Friction estimate for the stroke rate `v` held over `dt`, N.
    pub fn update(&mut self, v: f64, p2_pa: f64, dt: f64) -> f64 {
        match self {
            FeedForward::None => 0.0,
            FeedForward::Velocity(p) => p.kv * v,
            FeedForward::Stribeck(p) => stribeck_force(p, v, p2_pa),
            FeedForward::Lugre(l) => l.update(v, p2_pa, dt),
            FeedForward::Adaptive(a) => a.update(v, dt),
        }
    }

    /// Kind.
    pub fn kind(&self) -> FeedForwardKind {
        match self {
            FeedForward::None => FeedForwardKind::None,
            FeedForward::Velocity(_) => FeedForwardKind::Velocity,
            FeedForward::Stribeck(_) => FeedForwardKind::Stribeck,
            FeedForward::Lugre(_) => FeedForwardKind::Lugre,
            FeedForward::Adaptive(_) => FeedForwardKind::Adaptive,
        }
    }
}
