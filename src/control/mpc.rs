//! Nonlinear model predictive control of the hookload with a real-time iteration (RTI) scheme
//! (thesis §4.3: "a nonlinear MPC ... such as the one employed by ACADO, a reduced amplitude of
//! the load variations is to be expected").
//!
//! # Reduced model (the controller's own, from its design model; docs/rig.md §3, eq. 3.37–3.39,
//! 3.47, 3.56)
//! States x = [T, v_c, z_b, d]: hook tension T (N), crown block velocity v_c (m/s, up +), LuGre
//! bristle z_b (m), a lumped slowly varying force d (N, offset-free tracking: weight, lift and
//! drive errors). Exogenous over the horizon: the platform velocity v_p (m/s) and acceleration
//! a_p, and the lift less the weight L0 = PT002·(A1 + A2·k(s)) − m·g, held. Input u: the drive's
//! rack force (N). With the stroke rate v = v_c − v_p:
//!
//!   ż_b = v − |v|_ε·z_b·σ0/g(v),  g(v) = Fc + (Fs − Fc)·e^(−|v/vs|)            (eq. 3.38–3.39)
//!   F_f = σ0·z_b + σ1·ż_b + σ2·v                                               (eq. 3.37)
//!   m_e·v̇_c = L0 + d − T + u − F_f + m_d·a_p                                  (eq. 3.56)
//!   Ṫ = ks·v_c + kd·v̇_c                                                        (eq. 3.47)
//!
//! (m_e = m + m_d, the drive's reflected inertia m_d reacts to the stroke acceleration, so the
//! platform's acceleration pushes the block with m_d·a_p.) |v|_ε = √(v² + ε²) keeps the model
//! differentiable at reversal. One model step of `dt_s` is `substeps` semi-implicit Euler steps
//! (bristle exact for v held, velocity then tension), symplectic for the string's oscillator.
//!
//! # RTI (Diehl's real-time iteration, one Gauss–Newton step per cycle)
//! Each cycle: (1) shift the last input trajectory (warm start); (2) simulate the nominal
//! trajectory from the estimated state (single shooting: no defects) and the sensitivities
//! A_k = ∂f/∂x, B_k = ∂f/∂u exactly (forward-mode dual numbers); (3) condense: δT = G·δu with
//! G[k][j] = e_Tᵀ·A_k⋯A_{j+1}·B_j; (4) solve the QP of the Gauss–Newton model of
//!
//!   Σ_k q·(T_k − T_sp)² + r·(u_k − u_ss,k)² + r_Δ·(u_k − u_{k−1})²
//!
//! (u_ss the input that would hold T_sp with the predicted friction) subject to
//! |u_k| ≤ u_max and |u_k − u_{k−1}| ≤ Δu_max, with a small ADMM solver (Cholesky of
//! H + σI + ρCᵀC once per cycle, fixed iteration count, warm-started duals); (5) apply u_0.
//!
//! # State estimate (measured signals only)
//! A fixed-gain observer runs the same model at the PLC rate driven by the measured rack force
//! WT001 (so the drive's friction and lag are measured, not modelled; the block's own mass m then
//! carries the balance), the stroke rate from the fused MRU + encoder estimate, and corrects T,
//! v_c and d with the WT002 innovation. Its gains come from a steady-state Kalman filter of the
//! linear (T, v_c, d) part, iterated at construction.

// The condensing, the Cholesky factorisation and the ADMM iterations are written with indices
// as the matrix algebra they implement (G[k][j], L[i][k]); iterator chains would hide it.
#![allow(clippy::needless_range_loop)]

use super::ControlError;
use super::friction::LugreParams;
use serde::{Deserialize, Serialize};

/// Largest horizon the solver's fixed-size arrays hold.
pub const MAX_HORIZON: usize = 40;

/// Settings of the MPC (`[controller.mpc]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcParams {
    /// Horizon, steps.
    pub horizon: usize,
    /// Model step, s.
    pub dt_s: f64,
    /// Integration substeps per model step.
    pub substeps: usize,
    /// Weight on the hookload error, 1/N².
    pub q: f64,
    /// Weight on the input's distance from the steady-state input, 1/N².
    pub r: f64,
    /// Weight on input moves, 1/N².
    pub r_delta: f64,
    /// Input bound, N.
    #[serde(rename = "u_max_N")]
    pub u_max_n: f64,
    /// Input rate bound, N/s.
    #[serde(rename = "du_max_N_per_s")]
    pub du_max_n_per_s: f64,
    /// ADMM iterations per cycle.
    pub qp_iterations: usize,
    /// ADMM penalty ρ.
    pub rho: f64,
    /// Smoothing speed of |v| at reversal, m/s.
    pub v_eps: f64,
    /// Observer: process noise of the force on the block, N (per √s).
    pub obs_force_noise: f64,
    /// Observer: random walk of d, N per √s.
    pub obs_disturbance_noise: f64,
    /// Observer: measurement noise of WT002, N.
    pub obs_meas_noise: f64,
    /// String stiffness the model assumes, N/m (0: the design model's).
    pub ks: f64,
}

impl Default for MpcParams {
    fn default() -> Self {
        MpcParams {
            horizon: 20,
            dt_s: 0.004,
            substeps: 2,
            q: 1.0,
            r: 1e-3,
            r_delta: 0.05,
            u_max_n: 1500.0,
            du_max_n_per_s: 50_000.0,
            qp_iterations: 40,
            rho: 1.0,
            v_eps: 2e-4,
            obs_force_noise: 5.0,
            obs_disturbance_noise: 200.0,
            obs_meas_noise: 5.0,
            ks: 0.0,
        }
    }
}

impl MpcParams {
    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), ControlError> {
        let bad = |m: String| {
            Err(ControlError::Config {
                field: "mpc".into(),
                message: m,
            })
        };
        if !(2..=MAX_HORIZON).contains(&self.horizon) {
            return bad(format!("horizon = {} must be 2..{MAX_HORIZON}", self.horizon));
        }
        if !((1e-4..=0.05).contains(&self.dt_s) && (1..=20).contains(&self.substeps)) {
            return bad("dt_s must be in [0.1 ms, 50 ms] and substeps 1..20".into());
        }
        if !(self.q > 0.0 && self.r >= 0.0 && self.r_delta >= 0.0 && self.u_max_n > 0.0 && self.du_max_n_per_s > 0.0) {
            return bad("need q > 0, r ≥ 0, r_delta ≥ 0, positive bounds".into());
        }
        if !(1..=1000).contains(&self.qp_iterations) || self.rho.is_nan() || self.rho <= 0.0 {
            return bad("qp_iterations 1..1000 and rho > 0".into());
        }
        Ok(())
    }
}

/// Physical numbers of the reduced model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReducedModel {
    /// Moving mass m (without the drive), kg.
    pub mass_kg: f64,
    /// Drive's reflected inertia m_d, kg.
    pub drive_inertia_kg: f64,
    /// String stiffness ks, N/m.
    pub ks: f64,
    /// String damping kd, N·s/m.
    pub kd: f64,
    /// Seal friction (σ2 includes the orifice's viscous share).
    pub friction: LugreParams,
}

/// Forward-mode dual number with 5 derivative slots (4 states + 1 input).
#[derive(Debug, Clone, Copy, PartialEq)]
struct D {
    v: f64,
    d: [f64; 5],
}

impl D {
    fn c(v: f64) -> D {
        D { v, d: [0.0; 5] }
    }
    fn var(v: f64, i: usize) -> D {
        let mut d = [0.0; 5];
        d[i] = 1.0;
        D { v, d }
    }
    fn map(self, f: f64, df: f64) -> D {
        let mut d = self.d;
        for x in &mut d {
            *x *= df;
        }
        D { v: f, d }
    }
    fn exp(self) -> D {
        let e = self.v.exp();
        self.map(e, e)
    }
    fn sqrt(self) -> D {
        let s = self.v.sqrt();
        self.map(s, 0.5 / s)
    }
    fn recip(self) -> D {
        let r = 1.0 / self.v;
        self.map(r, -r * r)
    }
}

impl std::ops::Add for D {
    type Output = D;
    fn add(self, o: D) -> D {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(o.d) {
            *a += b;
        }
        D { v: self.v + o.v, d }
    }
}
impl std::ops::Sub for D {
    type Output = D;
    fn sub(self, o: D) -> D {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(o.d) {
            *a -= b;
        }
        D { v: self.v - o.v, d }
    }
}
impl std::ops::Mul for D {
    type Output = D;
    fn mul(self, o: D) -> D {
        let mut d = [0.0; 5];
        for (i, x) in d.iter_mut().enumerate() {
            *x = self.d[i] * o.v + self.v * o.d[i];
        }
        D { v: self.v * o.v, d }
    }
}
impl std::ops::Mul<f64> for D {
    type Output = D;
    fn mul(self, o: f64) -> D {
        let mut d = self.d;
        for x in &mut d {
            *x *= o;
        }
        D { v: self.v * o, d }
    }
}
impl std::ops::Neg for D {
    type Output = D;
    fn neg(self) -> D {
        self * -1.0
    }
}

/// Exogenous inputs of one model step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Exo {
    /// Platform velocity at the start of the step, m/s.
    pub vp: f64,
    /// Platform acceleration, m/s².
    pub ap: f64,
    /// Lift less weight, N.
    pub l0: f64,
}

impl ReducedModel {
    /// One step of `h` split in `n` substeps from x with input u; with derivatives.
    /// `mass` is the mass that carries the balance (m_e when u is the drive's force, m when u
    /// is WT001), `drive_push` whether the m_d·a_p term acts.
    #[allow(clippy::too_many_arguments)]
    fn step_dual(
        &self,
        x: [D; 4],
        u: D,
        exo: Exo,
        h: f64,
        n: usize,
        v_eps: f64,
        mass: f64,
        drive_push: bool,
    ) -> [D; 4] {
        let f = &self.friction;
        let hs = h / n as f64;
        let [mut t, mut vc, mut zb, d] = x;
        let mut vp = exo.vp;
        let inv_m = 1.0 / mass;
        for _ in 0..n {
            let v = vc - D::c(vp);
            let av = (v * v + D::c(v_eps * v_eps)).sqrt();
            // g(v) with |v/vs| smoothed the same way.
            let g = D::c(f.fc) + (-(av * (1.0 / f.vs))).exp() * (f.fs - f.fc);
            let a = av * g.recip() * f.sigma0;
            // Bristle exact for v held: z' = z·e^(−a h) + (v/a)(1 − e^(−a h)).
            let e = (-(a * hs)).exp();
            let zb_new = zb * e + v * a.recip() * (D::c(1.0) - e);
            let zd = (zb_new - zb) * (1.0 / hs);
            let ff = zb_new * f.sigma0 + zd * f.sigma1 + v * f.sigma2;
            let push = if drive_push {
                self.drive_inertia_kg * exo.ap
            } else {
                0.0
            };
            let acc = (D::c(exo.l0) + d - t + u - ff + D::c(push)) * inv_m;
            let vc_new = vc + acc * hs;
            t = t + vc_new * (self.ks * hs) + (vc_new - vc) * self.kd;
            vc = vc_new;
            zb = zb_new;
            vp += exo.ap * hs;
        }
        [t, vc, zb, d]
    }

    /// Steady-state input that holds T = T_sp at stroke rate v with bristle z (friction
    /// estimate from the present bristle), N: u = T_sp − L0 − d + F_f.
    fn u_ss(&self, t_sp: f64, l0: f64, d: f64, v: f64, zb: f64) -> f64 {
        t_sp - l0 - d + self.friction.sigma0 * zb + self.friction.sigma2 * v
    }
}

/// Dense symmetric positive definite solve by Cholesky (n ≤ MAX_HORIZON), in place.
fn cholesky(a: &mut [[f64; MAX_HORIZON]; MAX_HORIZON], n: usize) -> bool {
    for j in 0..n {
        let mut s = a[j][j];
        for k in 0..j {
            s -= a[j][k] * a[j][k];
        }
        if s.is_nan() || s <= 0.0 {
            return false;
        }
        let l = s.sqrt();
        a[j][j] = l;
        for i in j + 1..n {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / l;
        }
    }
    true
}

fn chol_solve(l: &[[f64; MAX_HORIZON]; MAX_HORIZON], n: usize, b: &mut [f64; MAX_HORIZON]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * b[k];
        }
        b[i] = s / l[i][i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k][i] * b[k];
        }
        b[i] = s / l[i][i];
    }
}

/// What one MPC cycle did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MpcStep {
    /// Input applied, N.
    pub u_n: f64,
    /// Predicted hookload at the end of the horizon, N.
    pub t_end_n: f64,
    /// Primal residual of the QP after its iterations, N.
    pub qp_residual_n: f64,
    /// Whether the Hessian factorisation failed (the previous plan was kept).
    pub fallback: bool,
}

/// The controller.
#[derive(Debug, Clone)]
pub struct Mpc {
    p: MpcParams,
    m: ReducedModel,
    plc_dt: f64,
    // observer
    x: [f64; 4],
    gains: [f64; 3],
    primed: bool,
    // plan
    u: [f64; MAX_HORIZON],
    u_prev: f64,
    z: [f64; 2 * MAX_HORIZON],
    y: [f64; 2 * MAX_HORIZON],
    since_solve: f64,
    last: MpcStep,
    solves: u64,
}

impl Mpc {
    /// A controller for the reduced model, called every `plc_dt` seconds.
    pub fn new(p: MpcParams, m: ReducedModel, plc_dt: f64) -> Mpc {
        let gains = observer_gains(&m, &p, plc_dt);
        Mpc {
            p,
            m,
            plc_dt,
            x: [0.0; 4],
            gains,
            primed: false,
            u: [0.0; MAX_HORIZON],
            u_prev: 0.0,
            z: [0.0; 2 * MAX_HORIZON],
            y: [0.0; 2 * MAX_HORIZON],
            since_solve: f64::INFINITY,
            last: MpcStep::default(),
            solves: 0,
        }
    }

    /// RTI solves so far (one per model step).
    pub fn solves(&self) -> u64 {
        self.solves
    }

    /// The estimated state [T, v_c, z_b, d].
    pub fn state(&self) -> [f64; 4] {
        self.x
    }

    /// Observer gains (T, v_c, d per N of WT002 innovation).
    pub fn observer_gains(&self) -> [f64; 3] {
        self.gains
    }

    /// The model.
    pub fn model(&self) -> &ReducedModel {
        &self.m
    }

    /// Replaces the friction parameters (from an adaptive estimator).
    pub fn set_friction(&mut self, f: LugreParams) {
        self.m.friction = f;
    }

    /// Observer update at the PLC rate: measured hookload and rack force, the stroke-rate
    /// estimate, the platform velocity/acceleration estimates and the lift less weight.
    pub fn observe(&mut self, hook_n: f64, rack_n: f64, stroke_rate: f64, exo: Exo) {
        if !self.primed {
            self.x = [hook_n, 0.0, 0.0, hook_n - exo.l0 - rack_n];
            self.primed = true;
            return;
        }
        // The model's v = v_c − v_p must be the estimated stroke rate.
        let vp = self.x[1] - stroke_rate;
        let xd = [D::c(self.x[0]), D::c(self.x[1]), D::c(self.x[2]), D::c(self.x[3])];
        let nx = self.m.step_dual(
            xd,
            D::c(rack_n),
            Exo { vp, ..exo },
            self.plc_dt,
            1,
            self.p.v_eps,
            self.m.mass_kg,
            false,
        );
        let mut x = [nx[0].v, nx[1].v, nx[2].v, nx[3].v];
        let innov = hook_n - x[0];
        x[0] += self.gains[0] * innov;
        x[1] += self.gains[1] * innov;
        x[3] += self.gains[2] * innov;
        self.x = x;
    }

    /// One control cycle towards the setpoint `t_sp` with the present exogenous estimate and
    /// stroke-rate estimate; returns the rack force to command.
    pub fn control(&mut self, t_sp: f64, stroke_rate: f64, exo_now: Exo) -> MpcStep {
        let n = self.p.horizon;
        // Re-plan every model step; between, play the plan's first move (ZOH of the plan).
        self.since_solve += self.plc_dt;
        if self.since_solve + 1e-12 < self.p.dt_s && self.since_solve.is_finite() {
            self.last.u_n = self.u[0];
            return self.last;
        }
        self.since_solve = 0.0;
        self.solves += 1;
        // (1) warm start: shift.
        if self.last != MpcStep::default() {
            for k in 0..n - 1 {
                self.u[k] = self.u[k + 1];
            }
            // Duals carry over, shifted; the slacks start from δu = 0 (the nominal already
            // holds the last solution).
            for k in 0..2 * n - 1 {
                if k != n - 1 {
                    self.y[k] = self.y[k + 1];
                }
            }
        } else {
            let u0 = self.m.u_ss(t_sp, exo_now.l0, self.x[3], stroke_rate, self.x[2]);
            self.u = [u0.clamp(-self.p.u_max_n, self.p.u_max_n); MAX_HORIZON];
        }
        // (2) nominal trajectory and sensitivities.
        let vp0 = self.x[1] - stroke_rate;
        let mut xs = [[0.0; 4]; MAX_HORIZON + 1];
        let mut a = [[[0.0; 4]; 4]; MAX_HORIZON];
        let mut b = [[0.0; 4]; MAX_HORIZON];
        let mut uss = [0.0; MAX_HORIZON];
        xs[0] = self.x;
        let m_e = self.m.mass_kg + self.m.drive_inertia_kg;
        for k in 0..n {
            let exo = Exo {
                vp: vp0 + exo_now.ap * self.p.dt_s * k as f64,
                ap: exo_now.ap,
                l0: exo_now.l0,
            };
            let xd = [
                D::var(xs[k][0], 0),
                D::var(xs[k][1], 1),
                D::var(xs[k][2], 2),
                D::var(xs[k][3], 3),
            ];
            let nx = self.m.step_dual(
                xd,
                D::var(self.u[k], 4),
                exo,
                self.p.dt_s,
                self.p.substeps,
                self.p.v_eps,
                m_e,
                true,
            );
            for i in 0..4 {
                xs[k + 1][i] = nx[i].v;
                for j in 0..4 {
                    a[k][i][j] = nx[i].d[j];
                }
                b[k][i] = nx[i].d[4];
            }
            let v = xs[k][1] - exo.vp;
            uss[k] = self.m.u_ss(t_sp, exo.l0, xs[k][3], v, xs[k][2]);
        }
        // (3) condensing: G[k][j] = ∂T_{k+1}/∂u_j.
        let mut g = [[0.0; MAX_HORIZON]; MAX_HORIZON];
        for j in 0..n {
            let mut s = b[j];
            g[j][j] = s[0];
            for k in j + 1..n {
                let mut ns = [0.0; 4];
                for (i, nsi) in ns.iter_mut().enumerate() {
                    *nsi = (0..4).map(|l| a[k][i][l] * s[l]).sum();
                }
                s = ns;
                g[k][j] = s[0];
            }
        }
        // (4) QP in δu: ½δuᵀHδu + hᵀδu; H = q GᵀG + r I + r_Δ DᵀD.
        let (q, r, rd) = (self.p.q, self.p.r, self.p.r_delta);
        let mut hm = [[0.0; MAX_HORIZON]; MAX_HORIZON];
        let mut hv = [0.0; MAX_HORIZON];
        for i in 0..n {
            for j in 0..=i {
                let mut s = 0.0;
                for k in i.max(j)..n {
                    s += g[k][i] * g[k][j];
                }
                hm[i][j] = q * s;
                hm[j][i] = q * s;
            }
        }
        for i in 0..n {
            let mut s = 0.0;
            for k in i..n {
                s += g[k][i] * (xs[k + 1][0] - t_sp);
            }
            hv[i] = q * s + r * (self.u[i] - uss[i]);
            hm[i][i] += r;
        }
        // Moves: Δu_0 = u_0 − u_prev, Δu_k = u_k − u_{k−1}.
        for k in 0..n {
            let du = self.u[k] - if k == 0 { self.u_prev } else { self.u[k - 1] };
            hm[k][k] += rd;
            hv[k] += rd * du;
            if k > 0 {
                hm[k - 1][k - 1] += rd;
                hm[k][k - 1] -= rd;
                hm[k - 1][k] -= rd;
                hv[k - 1] -= rd * du;
            }
        }
        // Constraints on δu: rows 0..n: lo ≤ δu_k ≤ hi (input bound);
        // rows n..2n: rate bound on Δ(u + δu).
        let umax = self.p.u_max_n;
        let dumax = self.p.du_max_n_per_s * self.p.dt_s;
        let mut lo = [0.0; 2 * MAX_HORIZON];
        let mut hi = [0.0; 2 * MAX_HORIZON];
        for k in 0..n {
            lo[k] = -umax - self.u[k];
            hi[k] = umax - self.u[k];
            let du = self.u[k] - if k == 0 { self.u_prev } else { self.u[k - 1] };
            lo[n + k] = -dumax - du;
            hi[n + k] = dumax - du;
        }
        self.z = [0.0; 2 * MAX_HORIZON];
        let (du, res, ok) = admm(
            &hm,
            &hv,
            &lo,
            &hi,
            n,
            self.p.rho,
            self.p.qp_iterations,
            &mut self.z,
            &mut self.y,
        );
        if ok {
            for k in 0..n {
                self.u[k] = (self.u[k] + du[k]).clamp(-umax, umax);
            }
        }
        // (5) apply the first move.
        let u0 = self.u[0].clamp(self.u_prev - dumax, self.u_prev + dumax);
        self.u_prev = u0;
        self.last = MpcStep {
            u_n: u0,
            t_end_n: xs[n][0],
            qp_residual_n: res,
            fallback: !ok,
        };
        self.last
    }
}

/// ADMM for min ½xᵀHx + hᵀx s.t. lo ≤ Cx ≤ hi with C = [I; D] (D the first-difference
/// matrix, the first row the move from the fixed previous input, so D x = x_k − x_{k−1}).
/// Returns (x, primal residual, whether the factorisation worked). z, y are warm-started.
#[allow(clippy::too_many_arguments)]
fn admm(
    h: &[[f64; MAX_HORIZON]; MAX_HORIZON],
    hv: &[f64; MAX_HORIZON],
    lo: &[f64; 2 * MAX_HORIZON],
    hi: &[f64; 2 * MAX_HORIZON],
    n: usize,
    rho: f64,
    iters: usize,
    z: &mut [f64; 2 * MAX_HORIZON],
    y: &mut [f64; 2 * MAX_HORIZON],
) -> ([f64; MAX_HORIZON], f64, bool) {
    let sigma = 1e-6;
    // Scale ρ to the Hessian's size so the penalty is comparable with the cost.
    let scale = (0..n).map(|i| h[i][i]).fold(0.0, f64::max).max(1e-12);
    let rho = rho * scale;
    let mut k = *h;
    for i in 0..n {
        k[i][i] += sigma + rho; // identity rows
        // DᵀD: tridiagonal (2 on the diagonal except the last, −1 off).
        k[i][i] += rho * if i + 1 < n { 2.0 } else { 1.0 };
        if i + 1 < n {
            k[i][i + 1] -= rho;
            k[i + 1][i] -= rho;
        }
    }
    let mut x = [0.0; MAX_HORIZON];
    if !cholesky(&mut k, n) {
        return (x, f64::INFINITY, false);
    }
    let cx = |x: &[f64; MAX_HORIZON]| -> [f64; 2 * MAX_HORIZON] {
        let mut c = [0.0; 2 * MAX_HORIZON];
        for i in 0..n {
            c[i] = x[i];
            c[n + i] = x[i] - if i > 0 { x[i - 1] } else { 0.0 };
        }
        c
    };
    for i in 0..2 * n {
        z[i] = z[i].clamp(lo[i], hi[i]);
    }
    let mut res = 0.0;
    for _ in 0..iters {
        // rhs = σx − h + Cᵀ(ρz − y)
        let mut rhs = [0.0; MAX_HORIZON];
        for i in 0..n {
            let w = rho * z[i] - y[i];
            rhs[i] = sigma * x[i] - hv[i] + w;
        }
        for i in 0..n {
            let w = rho * z[n + i] - y[n + i];
            rhs[i] += w;
            if i > 0 {
                rhs[i - 1] -= w;
            }
        }
        chol_solve(&k, n, &mut rhs);
        x = rhs;
        let c = cx(&x);
        res = 0.0;
        for i in 0..2 * n {
            let zn = (c[i] + y[i] / rho).clamp(lo[i], hi[i]);
            y[i] += rho * (c[i] - zn);
            z[i] = zn;
            res = f64::max(res, (c[i] - zn).abs());
        }
    }
    (x, res, true)
}

/// Steady-state Kalman gains of the linear (T, v_c, d) part of the observer model at step dt.
fn observer_gains(m: &ReducedModel, p: &MpcParams, dt: f64) -> [f64; 3] {
    // x' = A x + (input terms): v_c' = v_c + dt/m·(d − T − σ2 v_c), T' = T + ks dt v_c' + kd Δv_c.
    let mass = m.mass_kg;
    let c = m.friction.sigma2;
    let a_vv = 1.0 - dt * c / mass;
    let a_vt = -dt / mass;
    let a_vd = dt / mass;
    let kk = m.ks * dt + m.kd;
    // rows: T, v, d
    let a = [
        [1.0 + kk * a_vt - m.kd * 0.0, kk * a_vv - m.kd, kk * a_vd],
        [a_vt, a_vv, a_vd],
        [0.0, 0.0, 1.0],
    ];
    let qf = (p.obs_force_noise * dt / mass).powi(2) / dt; // velocity noise per step
    let qd = p.obs_disturbance_noise.powi(2) * dt;
    let q = [[kk * kk * qf, kk * qf, 0.0], [kk * qf, qf, 0.0], [0.0, 0.0, qd]];
    let rr = p.obs_meas_noise.powi(2);
    let mut pm = [[1e4, 0.0, 0.0], [0.0, 1e-2, 0.0], [0.0, 0.0, 1e4]];
    let mut k = [0.0; 3];
    for _ in 0..20_000 {
        // predict P = A P Aᵀ + Q
        let mut ap = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                ap[i][j] = (0..3).map(|l| a[i][l] * pm[l][j]).sum();
            }
        }
        let mut pp = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                pp[i][j] = (0..3).map(|l| ap[i][l] * a[j][l]).sum::<f64>() + q[i][j];
            }
        }
        // update with H = [1 0 0]
        let s = pp[0][0] + rr;
        let kn = [pp[0][0] / s, pp[1][0] / s, pp[2][0] / s];
        for i in 0..3 {
            for j in 0..3 {
                pm[i][j] = pp[i][j] - kn[i] * pp[0][j];
            }
        }
        let delta: f64 = (0..3).map(|i| (kn[i] - k[i]).abs()).sum();
        k = kn;
        if delta < 1e-14 {
            break;
        }
    }
    k
}
