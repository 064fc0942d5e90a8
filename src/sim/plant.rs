//! The reduced plant: the compensator of docs/rig.md §3 with the effects of §6, stepped at a fixed
//! step by the caller (`Plant::step`).
//!
//! # Sign convention (docs/rig.md §3)
//! Platform heave z_p (up +, input), crown block z_c in the lab frame (up +, from its start),
//! main stroke s = s0 + z_c − (z_p − z_p0), stroke rate v = ż_c − ż_p (extending +). Gauge
//! pressures for forces, absolute for the gas law. Friction F opposes v; rack force F_rack up
//! + on the crown block; hook tension T +.
//!
//!   m_e·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack                  (eq. 3.56)
//!
//! m_e = m + the drive's reflected inertia. With a rigid string (`string_compliance` absent)
//! z_c ≡ 0 and T is the algebraic balance of the block.
//!
//! # Integration: why this scheme
//! The state splits into a slow mechanical/gas part and fast fluid nodes. The cylinder node
//! (V2/β ≈ 2e-12 m³/Pa) behind the orifice relaxes in ≈ 1e-5 s: explicit schemes would need a
//! step below that. Each step therefore:
//! 1. advances the crown block by linearly-implicit Euler — forces at the start of the step,
//!    linear damping (string kd, viscous kv, bristle σ1) implicit, so damping cannot
//!    destabilise the step; static friction maps are set-valued (stick/slip solved exactly
//!    for the step, no chattering); LuGre's bristle state is integrated exactly for the
//!    step's constant stroke rate (its equation is linear in z);
//! 2. solves the fluid nodes by implicit (backward) Euler — L-stable, so the fast node
//!    settles on its quasi-static value at any step — with a bracketed Newton solve;
//! 3. moves the gas by the flow just found: volume exactly, pressure from its equation of
//!    state (polytropic, or ideal gas with the heat-transfer temperature).
//!
//! This scheme ([`Scheme::Euler`]) is first order; `tests/integration.rs` shows the error
//! halving with the step and the energy balance; at 1 ms its hookload error against a fine
//! reference is 0.28 N. The default, [`Scheme::Trapezoid`], replaces step 1 by a second-order
//! IMEX step (see `Plant::mechanics_trapezoid`): 0.012 N at a run's default 1 ms, 0.038 N at the
//! replay's 2 ms (one step per PLC cycle), where the slowest well-resolved mode is the string's
//! 9–10 Hz ringing (ω·h ≈ 0.12).
//! Deterministic: no randomness, no clocks, fixed operation order.
//!
//! # Cost
//! Everything a step needs from the last one is kept in the state, computed once: the gas
//! pressure, the hub gearing, the LuGre level at the last stroke rate. Effects a model lacks are
//! `None` and cost one branch each. A further term (a custom effect) belongs in the same
//! places — a force into the momentum balance, a flow into the cylinder node, a friction level
//! into `level_extra` — as one `Option` tested once per step, so a model without it pays a
//! branch. `Events::diverged` is one sum of the states per step.

use crate::sim::effects::accumulator_friction::AccumulatorFriction;
use crate::sim::effects::custom::{CustomEffect, CustomKind, var};
use crate::sim::effects::lugre::Lugre;
use crate::sim::effects::orifice::Orifice;
use crate::sim::effects::stribeck::Stribeck;
use crate::sim::effects::{EffectId, equalizer, smooth_sign};
use crate::sim::model::{GRAVITY, Model, P_ATM_PA, core_ix};

pub use crate::sim::effects::RetuneError;

/// Default integration step of a scene run, s: half the PLC's OB34 cycle of 2 ms. With the
/// default [`Scheme::Trapezoid`] the hookload error against a 31.25 µs reference is 0.012 N
/// here and 0.038 N at 2 ms (`tests/integration.rs`), where the replay and the fit step. The
/// runs stay at 1 ms: at 2 ms a run's identity replay shows a 0.33 mm stroke bias (39 µm at
/// 1 ms; `tests/identify_replay.rs` bounds it by half an encoder step, 41 µm), not explained yet.
pub const DEFAULT_STEP_S: f64 = 1e-3;
/// Smoothing speed of static friction maps when the stroke rate is prescribed, m/s.
const SIGN_EPS: f64 = 1e-4;
/// Conductance standing for hard piping where a model has no orifice, m³/(s·Pa).
const HARD_PIPE: f64 = 1e-4;
/// Ambient temperature, K.
const T_AMBIENT: f64 = 293.15;
/// Stroke end stops, m, and their contact stiffness (N/m) and damping (N·s/m).
const STROKE_MIN: f64 = 0.0;
const STROKE_MAX: f64 = super::rig::STROKE_M;
const END_STIFFNESS: f64 = 2e7;
const END_DAMPING: f64 = 2e4;

/// How the crown block's mechanics are stepped (the fluid nodes and the gas are the same in
/// both: backward Euler on the nodes, exact volume and equation of state for the gas).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scheme {
    /// First order: forces at the start of the step, linear damping implicit, set-valued
    /// stick–slip, LuGre bristles exact for the step's end stroke rate (the module docs). The
    /// previous default, kept for the benchmarks' ratio and the convergence tests.
    Euler,
    /// Second order (IMEX): trapezoidal rule on the string's spring and damper, the viscous
    /// slope and the linearised bristle force; the lift extrapolated to the step's midpoint
    /// from the last two steps (Adams–Bashforth 2, explicit: its stiffness, the gas spring and
    /// the orifice's damping, is ≈ 1e-2 of the block's m/h); LuGre bristles integrated
    /// exactly at the step's mean stroke rate; Coulomb/Stribeck stick–slip solved exactly
    /// with the trapezoidal coefficients. The orifice's Newton solve stops one evaluation
    /// earlier (see `solve_monotone`). A rigid string is kinematic and stepped as by `Euler`.
    /// See `Plant::mechanics_trapezoid`. The default.
    #[default]
    Trapezoid,
}

/// How the rig is set up at the start of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigSetup {
    /// Air pressure at the start (gauge), Pa: the pressure setting of the run.
    pub air_pressure_pa: f64,
    /// Stroke at the start, m.
    pub stroke_m: f64,
    /// Platform heave at the start, m.
    pub heave_m: f64,
    /// Rack force at the start, N.
    pub rack_force_n: f64,
    /// Inertia of the drive reflected onto the stroke, kg. Zero when the rack force input is
    /// the one measured at WT001 (the drive's inertia is then on the far side of the load
    /// cell); the drive's reflected inertia when the input is the drive's force (see
    /// [`crate::sim::drive`]), and WT001 then reads that force less the drive's inertial
    /// reaction to the stroke acceleration.
    pub drive_inertia_kg: f64,
}

impl Default for RigSetup {
    fn default() -> Self {
        RigSetup {
            air_pressure_pa: 6e5,
            stroke_m: 0.5,
            heave_m: 0.0,
            rack_force_n: 0.0,
            drive_inertia_kg: 0.0,
        }
    }
}

/// What a plant that starts mid-run is told of the motion it is caught in
/// ([`Plant::new_in_motion`]): a log or a stream that begins while the platform heaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Platform heave velocity ż_p at the start, m/s (up +): the replay's own input there.
    pub heave_vel_mps: f64,
    /// Platform heave acceleration z̈_p at the start, m/s² (up +).
    pub heave_acc_mps2: f64,
    /// Hook tension's rate Ṫ at the start, N/s (NaN: not known). On a compliant string
    /// Ṫ = ks·ż_c + kd·z̈_c (eq. 3.47), so the crown block moves at ż_c ≈ Ṫ/ks: the load
    /// cells tell it far better than the encoder's 82 µm steps (a slope of 4.5 N noise over
    /// 0.2 s is 1.6e-5 m/s on the steel rod). Unknown, the block is taken still (ż_c = 0, the
    /// rest start's value; on the rod ż_c ≈ 1e-4 m/s at most).
    pub hook_rate_n_per_s: f64,
    /// Hook tension T at the start, N (NaN: not known): with it the string's pretension is
    /// what the load cell reads and the seals carry what balances the block (below).
    pub hook_n: f64,
    /// The platform heave at which the model's gas volume V0 holds, m: its neutral, where a
    /// run starts at rest (the waves of docs/rig.md §2 and the JONSWAP seas are about 0).
    pub heave_neutral_m: f64,
}

/// Inputs at the end of a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Inputs {
    /// Platform heave z_p, m (up +).
    pub heave_m: f64,
    /// Platform heave velocity ż_p, m/s.
    pub heave_vel_mps: f64,
    /// Rack force on the crown block, N (up +), held over the step: at WT001, or the drive's
    /// force before its inertia when [`RigSetup::drive_inertia_kg`] is set.
    pub rack_force_n: f64,
}

/// Everything the plant can tell about its present state (SI, gauge pressures).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Outputs {
    /// Simulated time, s.
    pub t_s: f64,
    /// Hook tension (WT002), N.
    pub hook_n: f64,
    /// Force at the floor (WT003), N; equals the tension of the massless string.
    pub wob_n: f64,
    /// Air pressure (PT001), Pa gauge.
    pub p_air_pa: f64,
    /// Fluid pressure at the cylinders (PT002), Pa gauge.
    pub p_fluid_pa: f64,
    /// Accumulator fluid-side pressure, Pa gauge.
    pub p_acc_pa: f64,
    /// Main stroke, m.
    pub stroke_m: f64,
    /// Stroke rate, m/s (extending +).
    pub stroke_rate_mps: f64,
    /// Crown block displacement from its start, m.
    pub crown_m: f64,
    /// Crown block velocity, m/s.
    pub crown_vel_mps: f64,
    /// Platform heave, m.
    pub heave_m: f64,
    /// Seal friction force (opposing the stroke rate), N.
    pub friction_n: f64,
    /// Lift of main and equalizing cylinders, N.
    pub lift_n: f64,
    /// Equalizer share of the lift, N.
    pub eq_force_n: f64,
    /// Rack force applied, N.
    pub rack_force_n: f64,
    /// Gas volume, m³.
    pub gas_volume_m3: f64,
    /// Gas temperature, K.
    pub gas_temp_k: f64,
    /// LuGre bristle deflection, m (0 without LuGre).
    pub bristle_m: f64,
    /// Whether the seals are stuck (no sliding).
    pub stuck: bool,
    /// Whether an end stop is in contact.
    pub end_stop: bool,
}

/// Discontinuities met during the last step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Events {
    /// The seals broke away (stuck → sliding).
    pub slip: bool,
    /// The seals stuck (sliding → stuck).
    pub stick: bool,
    /// An end stop came into contact.
    pub end_stop: bool,
    /// The state is no longer finite (the step diverged; it stays so). [`Plant::try_step`]
    /// and [`Plant::check`] turn it into a [`Diverged`] error.
    pub diverged: bool,
}

/// The plant's state stopped being finite: a model or an input the scheme cannot carry.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the plant diverged at t = {t_s:.4} s (stroke {stroke_m} m, cylinder pressure {p_fluid_pa} Pa, crown block velocity {crown_vel_mps} m/s){}",
    term.as_ref().map(|t| format!(": {t}")).unwrap_or_default()
)]
pub struct Diverged {
    /// The custom effect whose value went non-finite first, with where, when one did.
    pub term: Option<String>,
    /// Simulated time of the first non-finite state, s.
    pub t_s: f64,
    /// Main stroke there, m.
    pub stroke_m: f64,
    /// Cylinder pressure there, Pa gauge.
    pub p_fluid_pa: f64,
    /// Crown block velocity there, m/s.
    pub crown_vel_mps: f64,
}

impl Outputs {
    /// The documented state variables of custom effects ([`var`]) from these outputs (the
    /// platform's heave velocity comes from the caller: outputs do not hold it).
    pub fn custom_vars(&self, heave_vel_mps: f64) -> [f64; var::N] {
        let o = self;
        let mut x = [0.0; var::N];
        x[var::T] = o.t_s;
        x[var::S] = o.stroke_m;
        x[var::V] = o.stroke_rate_mps;
        x[var::ZC] = o.crown_m;
        x[var::VC] = o.crown_vel_mps;
        x[var::ZP] = o.heave_m;
        x[var::VP] = heave_vel_mps;
        x[var::P1] = o.p_acc_pa;
        x[var::P2] = o.p_fluid_pa;
        x[var::PT001] = o.p_air_pa;
        x[var::PT002] = o.p_fluid_pa;
        x[var::VG] = o.gas_volume_m3;
        x[var::TG] = o.gas_temp_k;
        x[var::HOOK] = o.hook_n;
        x[var::RACK] = o.rack_force_n;
        x
    }
}

/// Forces of the cylinders and seals on the stroke coordinate (SI; up + on the crown block
/// except the friction, which opposes the stroke rate).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StrokeForces {
    /// Main cylinders, p2·A1 (eq. 3.36).
    pub main_n: f64,
    /// Equalizer lift, p2·A2·k(s) (eq. 3.42).
    pub eq_n: f64,
    /// Seal friction, opposing the stroke rate (eq. 3.37).
    pub friction_n: f64,
    /// Custom force terms of the model, up + (docs/rig.md §6, custom effects).
    pub custom_n: f64,
}

/// The mechanics of a step taken by a coupled model (see [`Plant::step_coupled`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Mechanics {
    /// Main stroke at the end of the step, m.
    pub stroke_m: f64,
    /// Stroke rate, m/s (extending +).
    pub stroke_rate_mps: f64,
    /// Hook (travelling block) displacement from its start, m (up +): the string's stretch.
    pub crown_m: f64,
    /// Its velocity, m/s.
    pub crown_vel_mps: f64,
    /// Whether a stroke end stop is in contact.
    pub end_stop: bool,
}

/// The compiled plant.
#[derive(Debug, Clone)]
pub struct Plant {
    h: f64,
    scheme: Scheme,
    // core
    mass: f64,
    drive_inertia: f64,
    mass_eff: f64,
    a1: f64,
    beta: f64,
    v20: f64,
    v10: f64,
    n: f64,
    // effects
    coulomb_fc: Option<f64>,
    stribeck: Option<Stribeck>,
    lugre: Option<Lugre>,
    kv: f64,
    kp: Option<f64>,
    drift_rate: Option<f64>,
    acc: Option<AccumulatorFriction>,
    orifice: Option<Orifice>,
    heat_tau: Option<f64>,
    /// exp(−h/τ) of `heat_tau`: the gas temperature's relaxation over one step.
    heat_decay: f64,
    a2: f64,
    string: Option<(f64, f64)>,
    // set-up constants
    s0: f64,
    zp0: f64,
    t_pre: f64,
    pg_ref_abs: f64,
    vg_ref: f64,
    /// Custom force and flow terms (docs/rig.md §6: physics outside the vocabulary), None for
    /// models without them: the path then costs one branch per step.
    custom: Option<Box<CustomTerms>>,
    // state
    st: State,
    out: Outputs,
    events: Events,
}

/// The model's custom force and flow terms, evaluated explicitly from the state at the start of
/// each step (a term is an arbitrary expression: no Jacobian to make it implicit; the forces a
/// user writes — drags, cushions, dead bands — are soft next to the block's m/h, and stiff
/// terms belong in the vocabulary's implicit laws).
#[derive(Debug, Clone)]
struct CustomTerms {
    forces: Vec<CustomEffect>,
    flows: Vec<CustomEffect>,
    /// The first term that gave a non-finite value, with the state where it did.
    fault: Option<String>,
}

impl CustomTerms {
    fn of(model: &Model) -> Option<Box<CustomTerms>> {
        let pick =
            |k: CustomKind| -> Vec<CustomEffect> { model.custom.iter().filter(|c| c.kind == k).cloned().collect() };
        let (forces, flows) = (pick(CustomKind::Force), pick(CustomKind::Flow));
        (!forces.is_empty() || !flows.is_empty()).then(|| {
            Box::new(CustomTerms {
                forces,
                flows,
                fault: None,
            })
        })
    }

    /// (force on the crown block N up +, flow into the cylinder node m³/s into +) at `x`.
    fn eval(&mut self, x: &[f64; var::N]) -> (f64, f64) {
        let sum = |terms: &[CustomEffect], fault: &mut Option<String>| {
            let mut total = 0.0;
            for e in terms {
                let y = e.eval(x);
                if !y.is_finite() && fault.is_none() {
                    *fault = Some(format!(
                        "custom effect '{}' ({}) gave {y} at t = {:.4} s, s = {:.4} m, v = {:.4} m/s, p2 = {:.0} Pa",
                        e.name,
                        e.expression,
                        x[var::T],
                        x[var::S],
                        x[var::V],
                        x[var::P2]
                    ));
                }
                total += y;
            }
            total
        };
        let f = sum(&self.forces, &mut self.fault);
        let q = sum(&self.flows, &mut self.fault);
        (f, q)
    }
}

/// Fluid-side state at the end of a step ([`Plant::advance_fluid`]).
#[derive(Debug, Clone, Copy)]
struct Fluid {
    p2: f64,
    p1: f64,
    vg: f64,
    temp: f64,
    pg: f64,
    vcyl: f64,
    gear: f64,
}

#[derive(Debug, Clone, Copy)]
struct State {
    t: f64,
    zc: f64,
    vc: f64,
    p2: f64,
    p1: f64,
    vg: f64,
    temp: f64,
    z: f64,
    stuck: bool,
    s: f64,
    v: f64,
    vp: f64,
    friction: f64,
    vcyl: f64,
    /// Gas pressure (gauge) of `vg` and `temp`, Pa: the equation of state evaluated once at
    /// the end of the step that produced them, read by the next step.
    pg: f64,
    /// Equalizer gearing k(s) at `s` (0 without the equalizer).
    gear: f64,
    /// LuGre level σ0·g(v) at `v` for the friction extra `lvl_extra` (NaN: not known).
    lvl: f64,
    lvl_extra: f64,
    /// The previous step's crown velocity and the two parts of its lift (gas pressure and
    /// the drop across the orifice/piston, each times the lift area), for the trapezoidal
    /// scheme's extrapolation ([`Scheme::Trapezoid`]).
    vc_prev: f64,
    lift_gas_prev: f64,
    lift_drop_prev: f64,
    /// Custom force of the step that ended here (up +, N; 0 without custom terms).
    f_custom: f64,
}

impl State {
    /// Whether every state is finite: one sum (a NaN or an infinity anywhere makes it
    /// non-finite; finite states summing past f64::MAX are a divergence too), so the check
    /// costs a few additions per step.
    #[inline]
    fn finite(&self) -> bool {
        (self.zc + self.vc + self.p2 + self.p1 + self.vg + self.temp + self.z + self.s).is_finite()
    }
}

impl Plant {
    /// Compiles a model for a rig set-up, at rest in equilibrium, with step `h` seconds.
    pub fn new(model: &Model, setup: &RigSetup, h: f64) -> Plant {
        let c = &model.core;
        let eff = |e: EffectId| model.effects.get(&e).map(|v| v.as_slice());
        let mass = c[core_ix::MASS];
        let mut p = Plant {
            h,
            scheme: Scheme::default(),
            mass,
            drive_inertia: setup.drive_inertia_kg,
            mass_eff: mass + setup.drive_inertia_kg,
            a1: c[core_ix::AREA_MAIN],
            beta: c[core_ix::BULK],
            v20: c[core_ix::CYL_VOLUME],
            v10: c[core_ix::ACC_FLUID_VOLUME],
            n: c[core_ix::POLY_N],
            coulomb_fc: eff(EffectId::CoulombFriction).map(|v| v[0]),
            stribeck: eff(EffectId::Stribeck).map(Stribeck::new),
            lugre: eff(EffectId::Lugre).map(Lugre::new),
            kv: eff(EffectId::ViscousFriction).map_or(0.0, |v| v[0]),
            kp: eff(EffectId::PressureFriction).map(|v| v[0]),
            drift_rate: eff(EffectId::FrictionDrift).map(|v| v[0]),
            acc: eff(EffectId::AccumulatorFriction).map(|v| AccumulatorFriction { dp_pa: v[0] }),
            orifice: eff(EffectId::Orifice).map(|v| Orifice { ko: v[0] }),
            heat_tau: eff(EffectId::GasHeatTransfer).map(|v| v[0]),
            heat_decay: eff(EffectId::GasHeatTransfer).map_or(1.0, |v| (-h / v[0]).exp()),
            a2: eff(EffectId::Equalizer).map_or(0.0, |v| v[0]),
            string: eff(EffectId::StringCompliance).map(|v| (v[0], v[1])),
            s0: setup.stroke_m,
            zp0: setup.heave_m,
            t_pre: 0.0,
            pg_ref_abs: setup.air_pressure_pa + P_ATM_PA,
            vg_ref: c[core_ix::GAS_VOLUME],
            st: State {
                t: 0.0,
                zc: 0.0,
                vc: 0.0,
                p2: setup.air_pressure_pa,
                p1: setup.air_pressure_pa,
                vg: c[core_ix::GAS_VOLUME],
                temp: T_AMBIENT,
                z: 0.0,
                stuck: true,
                s: setup.stroke_m,
                v: 0.0,
                vp: 0.0,
                friction: 0.0,
                vcyl: 0.0,
                pg: 0.0,
                gear: 0.0,
                lvl: f64::NAN,
                lvl_extra: f64::NAN,
                vc_prev: 0.0,
                lift_gas_prev: f64::NAN,
                lift_drop_prev: f64::NAN,
                f_custom: 0.0,
            },
            custom: CustomTerms::of(model),
            out: Outputs::default(),
            events: Events::default(),
        };
        // Equilibrium at rest: no flow, no friction, T = lift − m·g + F_rack.
        (p.st.vcyl, p.st.gear) = p.cyl_volume_gear(setup.stroke_m);
        p.st.pg = p.gas_pressure(p.st.vg, p.st.temp);
        p.t_pre = p.lift(setup.air_pressure_pa, setup.stroke_m) - mass * GRAVITY + setup.rack_force_n;
        p.out = p.outputs_now(setup.heave_m, setup.air_pressure_pa, setup.rack_force_n);
        // A custom force at rest is part of the equilibrium the run starts from (it is carried
        // by the string's pretension, as the weight is).
        if p.custom.is_some() {
            let (f, _) = p.custom_terms(setup.rack_force_n);
            p.t_pre += f;
            p.st.f_custom = f;
            p.out = p.outputs_now(setup.heave_m, setup.air_pressure_pa, setup.rack_force_n);
        }
        p
    }

    /// Compiles a model for a rig caught in motion at the start: at the set-up's stroke,
    /// heave, air pressure and rack force (their values at the first instant, not a mean),
    /// moving as `m` says. Each state is the model's own steady value for that motion, so the
    /// first steps carry no transient of their own (signs of docs/rig.md §3):
    ///
    /// - **Kinematics.** ż_p from `m`; ż_c from the hookload's rate on a compliant string (0
    ///   on a rigid one, where the stroke follows the platform); v = ż_c − ż_p.
    /// - **Gas** (eq. 3.26). V0 is the gas volume with the platform at its neutral heave
    ///   (where every run starts at rest): the stroke there is s_n = s + (z_p − z_n) (the block
    ///   at its start, z_c = 0), so the gas now holds V_g = V0 + (V_cyl(s) − V_cyl(s_n)) (the fluid the cylinders
    ///   gave up since is in the accumulator) with
    ///   V_cyl = A1·s + A2·x_eq(s) (eq. 3.46), and its mass — the polytropic constant
    ///   p_g·V_g^n, or p_g·V_g/T at ambient temperature with `gas_heat_transfer` — is the one
    ///   that gives the measured air pressure in that volume. A mass taken at the rest volume
    ///   instead would be a conserved error: the gas spring's stiffness n·p·A²/V_g off for the
    ///   whole replay.
    /// - **Fluid** (eq. 3.34, 3.35, 3.45). The nodes are quasi-static (they relax in ≈ 1e-5 s):
    ///   the flow through the orifice is what the cylinders take, Qa = −(A1 + A2·k(s))·v
    ///   (Qa > 0 from the cylinders to the accumulator), p2 − p1 the orifice's drop for it
    ///   and, with `accumulator_friction`, p1 − p_g the piston's for the same flow.
    /// - **Seals** (eq. 3.37–3.39). LuGre's bristles are what the stroke rate before the start
    ///   left them: the bristle equation run over [`MOTION_BRISTLE_PREROLL_S`] along the stroke
    ///   rate extrapolated back linearly (v − (z̈_c − z̈_p)·τ, z̈_c ≈ 0), from its steady state
    ///   (through a reversal just before the start this is the presliding the reversal left,
    ///   not the steady state of either direction); static maps slide at their kinetic level.
    /// - **String** (eq. 3.47, 3.56). The pretension balances the block at the start with the
    ///   friction the seals carry: T_pre = p2·(A1 + A2·k) − F_fric − m·g + F_rack − kd·ż_c
    ///   (+ custom forces), z̈_c ≈ 0, with F_rack the set-up's rack force as WT001 measures it
    ///   (with the drive's inertia on the stroke, the drive's force less its inertial
    ///   reaction m_d·(z̈_c − z̈_p): WT001 is between them) — the rest start's balance
    ///   ([`Plant::new`]) with the motion's forces in it. A pretension without the friction
    ///   would leave the block Fc/ks off its place for the whole replay (0.3 mm on the steel
    ///   rod, 4 mm on the rubber hose).
    pub fn new_in_motion(model: &Model, setup: &RigSetup, m: &Motion, h: f64) -> Plant {
        let mut p = Plant::new(model, setup, h);
        let vp = m.heave_vel_mps;
        let vc = match p.string {
            Some((ks, _)) if m.hook_rate_n_per_s.is_finite() && ks > 0.0 => m.hook_rate_n_per_s / ks,
            _ => 0.0,
        };
        let v = vc - vp;
        let s = setup.stroke_m;
        // Gas: the volume at this stroke, the mass that gives the measured pressure there.
        let v0 = p.vg_ref;
        let s_n = (s + (setup.heave_m - m.heave_neutral_m)).clamp(STROKE_MIN, STROKE_MAX);
        let (vcyl_n, _) = p.cyl_volume_gear(s_n);
        let vg = (v0 + (p.st.vcyl - vcyl_n)).max(0.1 * v0);
        let pg_abs = setup.air_pressure_pa + P_ATM_PA;
        p.pg_ref_abs = if p.heat_tau.is_some() {
            pg_abs * (vg / v0)
        } else {
            pg_abs * (vg / v0).powf(p.n)
        };
        let pg = p.gas_pressure(vg, T_AMBIENT);
        // Fluid: the quasi-static drops for the flow the cylinders take.
        let area = p.a1 + p.a2 * p.st.gear;
        let qa = -area * v;
        let d_orifice = match p.orifice {
            Some(o) => invert_increasing(|d| o.flow(d).0, qa),
            None => qa / HARD_PIPE,
        };
        let d_piston = p.acc.map_or(0.0, |a| invert_increasing(|d| a.flow(d).0, qa));
        let p1 = pg + d_piston;
        let p2 = p1 + d_orifice;
        // Seals: the bristles the stroke rate before the start left.
        let extra = p.level_extra(p2, 0.0);
        let (z, mut friction, lvl) = match p.lugre {
            Some(lu) => {
                let a_s = -m.heave_acc_mps2;
                let n = (MOTION_BRISTLE_PREROLL_S / h).ceil().max(1.0) as usize;
                let v_at = |k: usize| v - a_s * (n - k) as f64 * h;
                let v_first = v_at(0);
                let mut z = v_first.signum() * lu.level(v_first, extra) / lu.sigma0;
                let mut zd = 0.0;
                let mut lvl = f64::NAN;
                for k in 1..=n {
                    let vk = v_at(k);
                    lvl = lu.level(vk, extra);
                    (z, zd) = lu.advance_at_level(z, vk, lvl, h);
                }
                (z, lu.sigma0 * z + lu.sigma1 * zd + p.kv * v, lvl)
            }
            None => {
                let f = p
                    .static_level(v.abs(), extra)
                    .map_or(0.0, |(kinetic, _)| kinetic * smooth_sign(v, SIGN_EPS));
                (0.0, f + p.kv * v, f64::NAN)
            }
        };
        let (vcyl, gear) = (p.st.vcyl, p.st.gear);
        p.st = State {
            vc,
            vc_prev: vc,
            v,
            vp,
            p2,
            p1,
            vg,
            temp: T_AMBIENT,
            pg,
            z,
            friction,
            stuck: v.abs() < SIGN_EPS,
            lvl,
            lvl_extra: if lvl.is_finite() { extra } else { f64::NAN },
            vcyl,
            gear,
            f_custom: 0.0,
            ..p.st
        };
        let rack = setup.rack_force_n;
        let (f_custom, _) = p.custom_terms(rack);
        p.st.f_custom = f_custom;
        let kd = p.string.map_or(0.0, |(_, kd)| kd);
        let lift = p.lift_geared(p2, gear);
        if m.hook_n.is_finite() {
            // The hookload known: the seals carry what balances the block at it,
            // F = p2·(A1 + A2·k) − m·g + F_rack − T (+ custom forces), within what the law
            // admits. Near a reversal the seals' state is their history's (presliding through
            // the reversal, stuck and loaded anywhere between ±Fs), which the stroke rate
            // alone cannot tell and the balance can; sliding, the balance and the law's steady
            // level agree up to the model's own error.
            let f_bal = lift - p.mass * GRAVITY + rack - m.hook_n + f_custom;
            let mut z = p.st.z;
            friction = p.seals_carrying(f_bal, v, extra, &mut z, friction);
            p.st.z = z;
        }
        p.st.friction = friction;
        p.t_pre = if m.hook_n.is_finite() && p.string.is_some() {
            // T = T_pre + ks·z_c + kd·ż_c (eq. 3.47) with z_c = 0 at the start.
            m.hook_n - kd * vc
        } else {
            lift - friction - p.mass * GRAVITY + rack - kd * vc + f_custom
        };
        p.out = p.outputs_now(setup.heave_m, pg, rack);
        p
    }

    /// The seal friction closest to `f_target` (N, opposing v as the block's balance takes it)
    /// that the seal law admits at stroke rate `v`, setting the LuGre bristles `z` to carry it;
    /// `steady`: the law's own value, kept where the law has no state to set.
    ///
    /// LuGre (eq. 3.37, 3.38): F = σ0·z + σ1·ż + kv·v with ż = v − |v|·σ0·z/L(v), so
    /// F − kv·v − σ1·v = σ0·z·(1 − σ1·|v|/L(v)), solved for z and held within the bristles'
    /// range |σ0·z| ≤ L(0) (the breakaway level: no history deflects them further). Where
    /// σ1·|v| approaches L(v) the bristles' rate, not their deflection, would carry the force:
    /// the steady state stays. Static maps: sliding, the kinetic level; stuck (|v| below the
    /// maps' smoothing), whatever balances up to the breakaway level.
    fn seals_carrying(&self, f_target: f64, v: f64, extra: f64, z: &mut f64, steady: f64) -> f64 {
        if !f_target.is_finite() {
            return steady;
        }
        if let Some(lu) = self.lugre {
            let lvl = lu.level(v, extra);
            let slope = 1.0 - lu.sigma1 * v.abs() / lvl;
            if slope < 0.5 {
                return steady;
            }
            let z_max = lu.level(0.0, extra) / lu.sigma0;
            let zn = ((f_target - self.kv * v - lu.sigma1 * v) / (lu.sigma0 * slope)).clamp(-z_max, z_max);
            *z = zn;
            let zd = v - v.abs() * lu.sigma0 * zn / lvl;
            return lu.sigma0 * zn + lu.sigma1 * zd + self.kv * v;
        }
        match self.static_level(v.abs(), extra) {
            Some((_, breakaway)) if v.abs() < SIGN_EPS => f_target.clamp(-breakaway, breakaway),
            _ => steady,
        }
    }

    /// Takes the effect and custom-term parameter values of `model` — the model this plant was
    /// compiled from, with the same effects and custom terms, some of their values changed —
    /// from the next step on, keeping the state (stroke, pressures, gas, bristles, time): a
    /// parameter changed between two steps, as an FMU's tunable parameter or a controller's
    /// retuning changes it. The core (masses, areas, volumes, the gas law's exponent) and the
    /// set-up stay those the plant started from: they define its equilibrium at rest and the
    /// pretension the string carries (docs/rig.md §3), which a step change cannot redefine.
    /// `Err` names what differs when `model` has other effects or custom terms.
    pub fn retune(&mut self, model: &Model) -> Result<(), RetuneError> {
        // The effects a plant holds as optional laws: the model must hold the same ones.
        let held = [
            (EffectId::CoulombFriction, self.coulomb_fc.is_some()),
            (EffectId::Stribeck, self.stribeck.is_some()),
            (EffectId::Lugre, self.lugre.is_some()),
            (EffectId::PressureFriction, self.kp.is_some()),
            (EffectId::AccumulatorFriction, self.acc.is_some()),
            (EffectId::Orifice, self.orifice.is_some()),
            (EffectId::GasHeatTransfer, self.heat_tau.is_some()),
            (EffectId::StringCompliance, self.string.is_some()),
            (EffectId::FrictionDrift, self.drift_rate.is_some()),
        ];
        if let Some((e, h)) = held.iter().find(|(e, h)| model.effects.contains_key(e) != *h) {
            return Err(if *h {
                RetuneError::EffectMissing { effect: *e }
            } else {
                RetuneError::EffectAdded { effect: *e }
            });
        }
        let (forces, flows) = match &self.custom {
            Some(c) => (c.forces.len(), c.flows.len()),
            None => (0, 0),
        };
        let n_forces = model.custom.iter().filter(|c| c.kind == CustomKind::Force).count();
        let n_flows = model.custom.iter().filter(|c| c.kind == CustomKind::Flow).count();
        if (n_forces, n_flows) != (forces, flows) {
            return Err(RetuneError::CustomTerms {
                plant: (forces, flows),
                model: (n_forces, n_flows),
            });
        }
        let eff = |e: EffectId| model.effects.get(&e).map(|v| v.as_slice());
        self.coulomb_fc = eff(EffectId::CoulombFriction).map(|v| v[0]);
        self.stribeck = eff(EffectId::Stribeck).map(Stribeck::new);
        self.lugre = eff(EffectId::Lugre).map(Lugre::new);
        self.kv = eff(EffectId::ViscousFriction).map_or(0.0, |v| v[0]);
        self.kp = eff(EffectId::PressureFriction).map(|v| v[0]);
        self.drift_rate = eff(EffectId::FrictionDrift).map(|v| v[0]);
        self.acc = eff(EffectId::AccumulatorFriction).map(|v| AccumulatorFriction { dp_pa: v[0] });
        self.orifice = eff(EffectId::Orifice).map(|v| Orifice { ko: v[0] });
        self.heat_tau = eff(EffectId::GasHeatTransfer).map(|v| v[0]);
        self.heat_decay = eff(EffectId::GasHeatTransfer).map_or(1.0, |v| (-self.h / v[0]).exp());
        self.string = eff(EffectId::StringCompliance).map(|v| (v[0], v[1]));
        if let Some(c) = self.custom.as_mut() {
            let pick =
                |k: CustomKind| -> Vec<CustomEffect> { model.custom.iter().filter(|c| c.kind == k).cloned().collect() };
            c.forces = pick(CustomKind::Force);
            c.flows = pick(CustomKind::Flow);
        }
        // The LuGre level cached for the last step's velocity belongs to the old parameters.
        self.st.lvl = f64::NAN;
        self.st.lvl_extra = f64::NAN;
        Ok(())
    }

    /// Compiles a model as [`Plant::new`], stepped by `scheme`.
    pub fn with_scheme(model: &Model, setup: &RigSetup, h: f64, scheme: Scheme) -> Plant {
        let mut p = Plant::new(model, setup, h);
        p.scheme = scheme;
        p
    }

    /// Integration step, s.
    pub fn step_size(&self) -> f64 {
        self.h
    }

    /// The integration scheme of the mechanics.
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }

    /// Present outputs.
    pub fn outputs(&self) -> &Outputs {
        &self.out
    }

    /// Events of the last step.
    pub fn events(&self) -> Events {
        self.events
    }

    /// [`Plant::step`], with divergence as an error: Err once the state is no longer finite
    /// (and at every later step).
    pub fn try_step(&mut self, inp: &Inputs) -> Result<(), Diverged> {
        self.step(inp);
        self.check()
    }

    /// Err when the last step left a non-finite state.
    pub fn check(&self) -> Result<(), Diverged> {
        if self.events.diverged {
            Err(Diverged {
                term: self.custom.as_ref().and_then(|c| c.fault.clone()),
                t_s: self.st.t,
                stroke_m: self.st.s,
                p_fluid_pa: self.st.p2,
                crown_vel_mps: self.st.vc,
            })
        } else {
            Ok(())
        }
    }

    /// Weight of the moving mass, N.
    pub fn weight_n(&self) -> f64 {
        self.mass * GRAVITY
    }

    /// Lift of main and equalizing cylinders at cylinder pressure `p2` (gauge) and stroke s:
    /// p2·(A1 + A2·k(s)) (eq. 3.36, 3.42).
    #[inline]
    pub fn lift(&self, p2: f64, s: f64) -> f64 {
        p2 * (self.a1 + self.a2 * equalizer::gearing(s))
    }

    /// [`Plant::lift`] with the gearing k(s) known.
    #[inline]
    fn lift_geared(&self, p2: f64, gear: f64) -> f64 {
        p2 * (self.a1 + self.a2 * gear)
    }

    /// Fluid volume the cylinders hold beyond V20 at stroke s: A1·s + A2·x_eq(s) (eq. 3.46),
    /// and the gearing k(s) (eq. 3.16; 0 without the equalizer), both from one evaluation of
    /// the hub polynomial.
    #[inline]
    fn cyl_volume_gear(&self, s: f64) -> (f64, f64) {
        if self.a2 > 0.0 {
            let (x_eq, k) = equalizer::stroke_and_gearing(s);
            (self.a1 * s + self.a2 * x_eq, k)
        } else {
            (self.a1 * s + 0.0, 0.0)
        }
    }

    /// Gas pressure (gauge) from volume and temperature: p·V^n = const (eq. 3.26), or the
    /// ideal gas p·V/T = const with `gas_heat_transfer`.
    #[inline]
    fn gas_pressure(&self, vg: f64, temp: f64) -> f64 {
        let abs = if self.heat_tau.is_some() {
            self.pg_ref_abs * (self.vg_ref / vg) * (temp / T_AMBIENT)
        } else {
            self.pg_ref_abs * (self.vg_ref / vg).powf(self.n)
        };
        abs - P_ATM_PA
    }

    /// Seal friction level added by `pressure_friction` and `friction_drift`, N.
    #[inline]
    fn level_extra(&self, p2: f64, t: f64) -> f64 {
        self.kp.map_or(0.0, |kp| kp * p2.max(0.0)) + self.drift_rate.map_or(0.0, |r| r * t)
    }

    /// Kinetic friction level of the static maps at speed |v| (Coulomb + Stribeck + extras),
    /// or None when the model has no static seal law at all.
    #[inline]
    fn static_level(&self, speed: f64, extra: f64) -> Option<(f64, f64)> {
        if self.lugre.is_some() {
            return None;
        }
        let has_static =
            self.coulomb_fc.is_some() || self.stribeck.is_some() || self.kp.is_some() || self.drift_rate.is_some();
        if !has_static {
            return None;
        }
        let fc = (self.coulomb_fc.unwrap_or(0.0) + extra).max(0.0);
        let (kinetic_excess, breakaway_excess) = self.stribeck.map_or((0.0, 0.0), |s| (s.excess_at(speed), s.excess_n));
        Some((fc + kinetic_excess, fc + breakaway_excess))
    }

    /// The custom terms at the state now: (force on the crown block N up +, flow into the
    /// cylinder node m³/s into +); (0, 0) without custom terms. `rack_n` is the rack force of the
    /// coming step (what WT001 measures, up +).
    #[inline]
    fn custom_terms(&mut self, rack_n: f64) -> (f64, f64) {
        if self.custom.is_none() {
            return (0.0, 0.0);
        }
        let x = self.custom_vars(rack_n);
        self.custom.as_mut().map_or((0.0, 0.0), |c| c.eval(&x))
    }

    /// The documented state variables of custom effects ([`var`]) at the state now.
    fn custom_vars(&self, rack_n: f64) -> [f64; var::N] {
        let (st, out) = (&self.st, &self.out);
        let mut x = [0.0; var::N];
        x[var::T] = st.t;
        x[var::S] = st.s;
        x[var::V] = st.v;
        x[var::ZC] = st.zc;
        x[var::VC] = st.vc;
        x[var::ZP] = out.heave_m;
        x[var::VP] = st.vp;
        x[var::P1] = st.p1;
        x[var::P2] = st.p2;
        x[var::PT001] = st.pg;
        x[var::PT002] = st.p2;
        x[var::VG] = st.vg;
        x[var::TG] = st.temp;
        x[var::HOOK] = out.hook_n;
        x[var::RACK] = rack_n;
        x
    }

    /// Advances the plant by one step to the inputs `inp` (taken at the end of the step).
    pub fn step(&mut self, inp: &Inputs) {
        let h = self.h;
        // Custom terms (docs/rig.md §6), explicit from the state at the start of the step.
        let (f_custom, q_custom) = self.custom_terms(inp.rack_force_n);
        let st = self.st;
        let extra = self.level_extra(st.p2, st.t);
        let mut events = Events::default();

        // ---- 1. mechanics: crown block and seal friction ----
        let (zc, vc, s, v, friction, stuck, end_stop) = match self.string {
            None => {
                // Rigid string: the crown block stays put, the stroke follows the platform.
                let v = -inp.heave_vel_mps;
                let s = self.s0 - (inp.heave_m - self.zp0);
                let (z, fr, lvl) = self.friction_prescribed(st.z, v, extra, h);
                self.st.z = z;
                self.st.lvl = lvl;
                self.st.lvl_extra = extra;
                let stuck = v.abs() < SIGN_EPS;
                (0.0, 0.0, s, v, fr, stuck, !(STROKE_MIN..=STROKE_MAX).contains(&s))
            }
            Some((ks, kd)) if self.scheme == Scheme::Trapezoid => {
                self.mechanics_trapezoid(inp, ks, kd, extra, f_custom)
            }
            Some((ks, kd)) => {
                let lift = self.lift_geared(st.p2, st.gear);
                let tension = self.t_pre + ks * st.zc + kd * st.vc;
                let (f_end, c_end, end_stop) = end_stop_force(st.s, st.v);
                // Forces at the start of the step; friction handled below.
                let vp_new = inp.heave_vel_mps;
                // The drive's inertia reacts to the stroke acceleration z̈_c − z̈_p: its z̈_p part
                // is a force on the block, its z̈_c part sits in m_e.
                let f_drive_platform = self.drive_inertia * (vp_new - st.vp) / h;
                // m·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack (+ custom forces), docs/rig.md §3.
                let f_nf = lift - self.mass * GRAVITY - tension + inp.rack_force_n + f_drive_platform + f_end
                    - self.kv * st.v
                    + f_custom;
                // Linear damping treated implicitly: d(force)/d(vc) = −c.
                let mut c = kd + self.kv.max(0.0) + c_end;
                let m_h = self.mass_eff / h;
                let (vc_new, friction, stuck) = if let Some(lu) = self.lugre {
                    // Bristle force from the start of the step; σ1 damping implicit.
                    // The level at the previous step's stroke rate is the one that step
                    // advanced the bristles with, unless the friction extra moved.
                    let lvl = if extra == st.lvl_extra {
                        st.lvl
                    } else {
                        lu.level(st.v, extra)
                    };
                    let zdot = st.v - st.v.abs() * st.z * lu.sigma0 / lvl;
                    let f_br = lu.sigma0 * st.z + lu.sigma1 * zdot;
                    c += lu.sigma1;
                    let vc_new = st.vc + (f_nf - f_br) / (m_h + c);
                    let v_new = vc_new - vp_new;
                    let lvl_new = lu.level(v_new, extra);
                    let (z, zd) = lu.advance_at_level(st.z, v_new, lvl_new, h);
                    self.st.z = z;
                    self.st.lvl = lvl_new;
                    self.st.lvl_extra = extra;
                    let stuck = v_new.abs() < SIGN_EPS;
                    (vc_new, lu.sigma0 * z + lu.sigma1 * zd, stuck)
                } else if let Some((kinetic, breakaway)) = self.static_level(st.v.abs(), extra) {
                    // Set-valued Coulomb/Stribeck: the friction that would make v' = 0,
                    // F_req = f_nf − (m/h + c)·(ż_p' − ż_c); stuck if within the breakaway level.
                    let f_req = f_nf - (m_h + c) * (vp_new - st.vc);
                    let limit = if st.stuck { breakaway } else { kinetic };
                    if f_req.abs() <= limit {
                        (vp_new, f_req, true)
                    } else {
                        // Sliding: the kinetic level at the last speed (= breakaway at v = 0).
                        let f = f_req.signum() * kinetic;
                        (st.vc + (f_nf - f) / (m_h + c), f, false)
                    }
                } else {
                    let vc_new = st.vc + f_nf / (m_h + c);
                    (vc_new, 0.0, false)
                };
                let zc_new = st.zc + h * vc_new;
                let s_new = self.s0 + zc_new - (inp.heave_m - self.zp0);
                let v_new = vc_new - vp_new;
                (
                    zc_new,
                    vc_new,
                    s_new,
                    v_new,
                    friction + self.kv * v_new,
                    stuck,
                    end_stop,
                )
            }
        };
        if stuck && !st.stuck {
            events.stick = true;
        }
        if !stuck && st.stuck {
            events.slip = true;
        }
        if end_stop && !self.out.end_stop {
            events.end_stop = true;
        }

        // ---- 2.–3. fluid nodes and gas for the new stroke ----
        let Fluid {
            p2,
            p1,
            vg,
            temp,
            pg,
            vcyl,
            gear,
        } = self.advance_fluid(s, q_custom);

        self.st = State {
            t: st.t + h,
            zc,
            vc,
            p2,
            p1,
            vg,
            temp,
            z: self.st.z,
            stuck,
            s,
            v,
            vp: inp.heave_vel_mps,
            friction,
            vcyl,
            pg,
            gear,
            lvl: self.st.lvl,
            lvl_extra: self.st.lvl_extra,
            vc_prev: st.vc,
            lift_gas_prev: self.st.lift_gas_prev,
            lift_drop_prev: self.st.lift_drop_prev,
            f_custom,
        };
        events.diverged = !self.st.finite() || self.custom.as_ref().is_some_and(|c| c.fault.is_some());
        self.events = events;
        // WT001 sits between rack and crown block: it reads the drive's force less the
        // inertial reaction of the drive to the stroke acceleration.
        let rack_sensor = inp.rack_force_n - self.drive_inertia * (v - st.v) / h;
        self.out = self.outputs_now(inp.heave_m, pg, rack_sensor);
        self.out.end_stop = end_stop;
    }

    /// The crown block over one step by [`Scheme::Trapezoid`] (eq. 3.56 with eq. 3.37–3.39,
    /// 3.47; signs as the module docs). With u = ż_c' the unknown and the step averages
    /// z̄_c = z_c + h·(ż_c + u)/4, v̄ = (v + v')/2, the momentum balance over the step is
    ///
    ///   m_e·(u − ż_c)/h = L̄ − m·g − (T_pre + ks·z̄_c + kd·(ż_c + u)/2) + F_rack
    ///                     + m_d·(ż_p' − ż_p)/h + f_end − F̄_fric(v̄),
    ///
    /// linear in u: L̄ is extrapolated (the gas part of p2 is the pressure at t_n, 1.5/−0.5 to
    /// the midpoint; the drop across the orifice comes from the last step's mean flow, i.e.
    /// t_{n−½}, so 2/−1), F̄_fric is σ0·(z + z')/2 + σ1·(z' − z)/h + kv·v̄ with z' the bristle
    /// state linearised about a second-order guess of v̄ (extrapolated crown velocity, known
    /// platform velocities), then z' is recomputed exactly at the v̄ found. Static maps: the
    /// friction that makes v' = 0 is solved for, stuck if within the breakaway level (exact,
    /// as the first-order scheme). Returns (z_c', ż_c', s', v', friction at the end, stuck,
    /// end stop).
    fn mechanics_trapezoid(
        &mut self,
        inp: &Inputs,
        ks: f64,
        kd: f64,
        extra: f64,
        f_custom: f64,
    ) -> (f64, f64, f64, f64, f64, bool, bool) {
        let h = self.h;
        let st = self.st;
        let area = self.a1 + self.a2 * st.gear;
        let (lg, ld) = (st.pg * area, (st.p2 - st.pg) * area);
        let (lg_prev, ld_prev) = if st.lift_gas_prev.is_finite() {
            (st.lift_gas_prev, st.lift_drop_prev)
        } else {
            (lg, ld)
        };
        self.st.lift_gas_prev = lg;
        self.st.lift_drop_prev = ld;
        let lift_mid = (1.5 * lg - 0.5 * lg_prev) + (2.0 * ld - ld_prev);
        let (vp0, vp1) = (st.vp, inp.heave_vel_mps);
        let (f_end, c_end, end_stop) = end_stop_force(st.s, st.v);
        let k0 = lift_mid - self.mass * GRAVITY - self.t_pre - ks * st.zc
            + inp.rack_force_n
            + self.drive_inertia * (vp1 - vp0) / h
            + f_end
            + f_custom;
        // m_e·u/h + (ks·h/4 + kd/2)·u + c_end·u = rhs − (friction terms), with
        // rhs = m_e·ż_c/h + k0 − (ks·h/4 + kd/2)·ż_c.
        let spring = ks * h / 4.0 + kd / 2.0;
        let m_h = self.mass_eff / h + spring + c_end;
        let rhs = self.mass_eff / h * st.vc + k0 - spring * st.vc + c_end * st.vc;
        // v̄ = (ż_c + u)/2 − (ż_p + ż_p')/2 = u/2 + w.
        let w = 0.5 * st.vc - 0.5 * (vp0 + vp1);
        let (vc_new, friction, stuck) = if let Some(lu) = self.lugre {
            // Bristle state linearised about v_g: z'(v̄) ≈ z_g + D·(v̄ − v_g).
            let v_g = 0.5 * (st.vc + 0.5 * (st.vc - st.vc_prev)) + w;
            // The bristle law of `Lugre::advance` at v_g, its decay e^(−a·h) kept for D.
            let lvl_g = lu.level(v_g, extra);
            let a = v_g.abs() * lu.sigma0 / lvl_g;
            let (z_g, d) = if a * h < 1e-9 {
                (st.z + v_g * h, h)
            } else {
                // ∂z'/∂v of z' = z∞ + (z − z∞)·e^(−a·h) through a (z∞'s own slope is small).
                let z_inf = v_g.signum() * lvl_g / lu.sigma0;
                let decay = (-a * h).exp();
                (
                    z_inf + (st.z - z_inf) * decay,
                    -(st.z - z_inf) * h * v_g.signum() * (lu.sigma0 / lvl_g) * decay,
                )
            };
            // F̄ = A + B·v̄.
            let b_br = lu.sigma0 * d / 2.0 + lu.sigma1 * d / h;
            let a_fr = lu.sigma0 * (st.z + z_g) / 2.0 + lu.sigma1 * (z_g - st.z) / h - b_br * v_g;
            let b = b_br + self.kv;
            // m_h·u = rhs − A − B·(u/2 + w).
            let u = (rhs - a_fr - b * w) / (m_h + 0.5 * b);
            let v_mid = 0.5 * u + w;
            let lvl = lu.level(v_mid, extra);
            let (z, zd) = lu.advance_at_level(st.z, v_mid, lvl, h);
            self.st.z = z;
            let v_new = u - vp1;
            (
                u,
                lu.sigma0 * z + lu.sigma1 * zd + self.kv * v_new,
                v_new.abs() < SIGN_EPS,
            )
        } else if let Some((kinetic, breakaway)) = self.static_level(st.v.abs(), extra) {
            // Friction F constant over the step: m_h·u = rhs − F − kv·(u/2 + w). Stuck: u = ż_p'.
            let m_v = m_h + 0.5 * self.kv;
            let r = rhs - self.kv * w;
            let f_req = r - m_v * vp1;
            let limit = if st.stuck { breakaway } else { kinetic };
            if f_req.abs() <= limit {
                (vp1, f_req, true)
            } else {
                let f = f_req.signum() * kinetic;
                let u = (r - f) / m_v;
                (u, f + self.kv * (u - vp1), false)
            }
        } else {
            let u = (rhs - self.kv * w) / (m_h + 0.5 * self.kv);
            (u, self.kv * (u - vp1), false)
        };
        let zc_new = st.zc + 0.5 * h * (st.vc + vc_new);
        let s_new = self.s0 + zc_new - (inp.heave_m - self.zp0);
        (zc_new, vc_new, s_new, vc_new - vp1, friction, stuck, end_stop)
    }

    /// Forces the cylinders and seals put on the stroke coordinate for the next step, from the
    /// state now (the forces the reduced model takes at the start of a step, eq. 3.56).
    pub fn stroke_forces(&self) -> StrokeForces {
        let st = &self.st;
        StrokeForces {
            main_n: st.p2 * self.a1,
            eq_n: st.p2 * self.a2 * st.gear,
            friction_n: st.friction,
            custom_n: self.custom.as_ref().map_or(0.0, |c| {
                let x = self.custom_vars(self.out.rack_force_n);
                c.forces.iter().map(|e| e.eval(&x)).sum()
            }),
        }
    }

    /// Hook tension T = T_pre + ks·z_c + kd·ż_c (eq. 3.47) at crown displacement `crown_m` from
    /// its start (up +) and velocity `crown_vel_mps`, or None for a rigid string.
    pub fn string_tension(&self, crown_m: f64, crown_vel_mps: f64) -> Option<f64> {
        self.string
            .map(|(ks, kd)| self.t_pre + ks * crown_m + kd * crown_vel_mps)
    }

    /// Inertia of the drive reflected onto the stroke, kg (as set up).
    pub fn drive_inertia_kg(&self) -> f64 {
        self.drive_inertia
    }

    /// Moving mass m (crown block with everything rigidly on it), kg.
    pub fn mass_kg(&self) -> f64 {
        self.mass
    }

    /// Whether the seal law is a static map only (Coulomb/Stribeck without LuGre): a law that
    /// is set-valued at v = 0 and cannot be applied as an explicit force.
    pub fn has_static_friction_map(&self) -> bool {
        self.lugre.is_none() && self.static_level(0.0, 0.0).is_some()
    }

    /// Advances the hydraulics, the seals and the outputs by one step whose mechanics another
    /// model took (the multibody twin, [`crate::sim::multibody`]): `m` is its stroke, stroke
    /// rate and crown motion at the end of the step, `inp` the step's inputs.
    ///
    /// The seals: LuGre's bristle state integrated exactly for the step's stroke rate
    /// (eq. 3.38), F = σ0·z + σ1·ż + kv·v (eq. 3.37), F opposing v; it is the force
    /// [`Plant::stroke_forces`] hands out for the next step. The fluid and the gas: as
    /// [`Plant::step`] (eq. 3.26, 3.34, 3.45).
    pub fn step_coupled(&mut self, m: &Mechanics, inp: &Inputs) {
        let h = self.h;
        // The custom forces went into the other model through `stroke_forces`; the flows and
        // the fault check are here (the same values: the state has not moved since).
        let (f_custom, q_custom) = self.custom_terms(inp.rack_force_n);
        let st = self.st;
        let extra = self.level_extra(st.p2, st.t);
        let (z, friction, lvl) = self.friction_prescribed(st.z, m.stroke_rate_mps, extra, h);
        let stuck = m.stroke_rate_mps.abs() < SIGN_EPS;
        let mut events = Events {
            slip: !stuck && st.stuck,
            stick: stuck && !st.stuck,
            end_stop: m.end_stop && !self.out.end_stop,
            diverged: false,
        };
        let Fluid {
            p2,
            p1,
            vg,
            temp,
            pg,
            vcyl,
            gear,
        } = self.advance_fluid(m.stroke_m, q_custom);
        self.st = State {
            t: st.t + h,
            zc: m.crown_m,
            vc: m.crown_vel_mps,
            p2,
            p1,
            vg,
            temp,
            z,
            stuck,
            s: m.stroke_m,
            v: m.stroke_rate_mps,
            vp: inp.heave_vel_mps,
            friction,
            vcyl,
            pg,
            gear,
            lvl,
            lvl_extra: extra,
            vc_prev: st.vc,
            lift_gas_prev: st.lift_gas_prev,
            lift_drop_prev: st.lift_drop_prev,
            f_custom,
        };
        events.diverged = !self.st.finite() || self.custom.as_ref().is_some_and(|c| c.fault.is_some());
        self.events = events;
        // WT001 between rack and crown block, as in `step`.
        let rack_sensor = inp.rack_force_n - self.drive_inertia * (m.stroke_rate_mps - st.v) / h;
        self.out = self.outputs_now(inp.heave_m, pg, rack_sensor);
        self.out.end_stop = m.end_stop;
    }

    /// Fluid nodes and gas over one step to the stroke `s` at the step's end (the plant's
    /// steps 2 and 3): implicit Euler on the nodes (eq. 3.34, 3.45), the gas moved by the flow
    /// found and its pressure from the equation of state (eq. 3.26). Reads the state at the
    /// start of the step; changes nothing.
    #[inline]
    fn advance_fluid(&self, s: f64, q_custom: f64) -> Fluid {
        let h = self.h;
        let st = self.st;
        // ---- 2. fluid nodes: implicit Euler ----
        let (vcyl, gear) = self.cyl_volume_gear(s);
        // Fluid the cylinders take, m³/s, less what custom terms bring into the node (docs/rig.md
        // §3: C2·ṗ2 = −Qa − A1·v − A2·ẋ_eq + Q_custom, into the node +).
        let q_cyl = (vcyl - st.vcyl) / h - q_custom;
        let c2 = (self.v20 + vcyl) / self.beta;
        let c1f = self.v10 / self.beta;
        let pg_old = st.pg;
        let c_gas = st.vg / (self.n * (pg_old + P_ATM_PA).max(0.1 * P_ATM_PA));
        let (p2, p1, q_gas) = self.solve_nodes(st.p2, st.p1, pg_old, q_cyl, c2, c1f, c_gas);

        // ---- 3. gas: volume from the flow, pressure from the equation of state ----
        let vg = (st.vg - h * q_gas).max(1e-6);
        let temp = if self.heat_tau.is_some() {
            // Adiabatic compression over the step, then exact relaxation to ambient.
            let t_ad = st.temp * (st.vg / vg).powf(self.n - 1.0);
            T_AMBIENT + (t_ad - T_AMBIENT) * self.heat_decay
        } else {
            st.temp
        };
        let pg = self.gas_pressure(vg, temp);
        let (p2, p1) = if self.acc.is_none() {
            // The free piston makes node 1 the gas: anchor to the exact equation of state.
            (pg + (p2 - p1), pg)
        } else {
            (p2, p1)
        };

        Fluid {
            p2,
            p1,
            vg,
            temp,
            pg,
            vcyl,
            gear,
        }
    }

    /// Friction with the stroke rate prescribed (rigid string): returns (z', F, LuGre level
    /// at v — NaN without LuGre).
    #[inline]
    fn friction_prescribed(&self, z: f64, v: f64, extra: f64, h: f64) -> (f64, f64, f64) {
        if let Some(lu) = self.lugre {
            let lvl = lu.level(v, extra);
            let (z_new, zd) = lu.advance_at_level(z, v, lvl, h);
            return (z_new, lu.sigma0 * z_new + lu.sigma1 * zd + self.kv * v, lvl);
        }
        let fr = self
            .static_level(v.abs(), extra)
            .map_or(0.0, |(kinetic, _)| kinetic * smooth_sign(v, SIGN_EPS));
        (z, fr + self.kv * v, f64::NAN)
    }

    /// Backward-Euler solve of the fluid chain cylinders —(orifice)— accumulator fluid
    /// —(piston)— gas for the step. Returns (p2', p1', flow into the gas side).
    ///
    /// Nodes: C2·ṗ2 = −Qa − Q_cyl (eq. 3.45), C1·ṗ1 = Qa − Q_p (eq. 3.34), gas volume
    /// V̇_g = −Q_p, gas linearised over the step with its compliance V_g/(n·p). With a free
    /// piston (no accumulator friction) node 1 and the gas are one node (C1 + C_gas).
    #[allow(clippy::too_many_arguments)]
    fn solve_nodes(&self, p2: f64, p1: f64, pg: f64, q_cyl: f64, c2: f64, c1f: f64, c_gas: f64) -> (f64, f64, f64) {
        let h = self.h;
        let link_a = |d: f64| -> (f64, f64) {
            match self.orifice {
                Some(o) => o.flow(d),
                None => (HARD_PIPE * d, HARD_PIPE),
            }
        };
        match self.acc {
            None => {
                // One link: Δ' = p2' − p1' with p2' = p2 − h(Qa+Q)/C2, p1' = p1 + h·Qa/C1:
                // f(Δ') = Δ' − (p2 − p1) + h·Q/C2 + h·(1/C2 + 1/C1)·Qa(Δ') = 0, monotone.
                let c1 = c1f + c_gas;
                let k = h * (1.0 / c2 + 1.0 / c1);
                let b = (p2 - p1) - h * q_cyl / c2;
                // Start from the quasi-static drop for the flow b/k (the node's compliance is
                // tiny next to the step): Newton then needs one to three iterations.
                let guess = match self.orifice {
                    Some(o) => {
                        let q = b / k;
                        let d0 = q * q.abs() / (o.ko * o.ko);
                        if self.scheme == Scheme::Trapezoid {
                            // One fixed-point pass: the flow is (b − Δ)/k, not b/k; Δ/b is
                            // ≈ 1 %, so this cuts the guess's error a hundredfold and Newton's
                            // quadratic stop comes an iteration sooner.
                            let q = (b - d0) / k;
                            q * q.abs() / (o.ko * o.ko)
                        } else {
                            d0
                        }
                    }
                    None => b / (1.0 + k * HARD_PIPE),
                };
                let (_, qa) = solve_monotone(
                    |d| {
                        let (q, dq) = link_a(d);
                        (d - b + k * q, 1.0 + k * dq, q, dq)
                    },
                    b,
                    guess,
                    self.scheme == Scheme::Trapezoid,
                );
                let p2n = p2 - h * (qa + q_cyl) / c2;
                let p1n = p1 + h * qa / c1;
                // The gas takes what the node-1 fluid does not store.
                let q_gas = qa - c1f * (p1n - p1) / h;
                (p2n, p1n, q_gas)
            }
            Some(acc) => {
                // Two links (Qa, Q_p); unknowns Δa = p2' − p1', Δp = p1' − pg'.
                let ka2 = h / c2;
                let k1 = h / c1f;
                let kg = h / c_gas;
                let ba = (p2 - p1) - ka2 * q_cyl;
                let bp = p1 - pg;
                let (mut da, mut dp) = (p2 - p1, p1 - pg);
                let resid = |da: f64, dp: f64| {
                    let (qa, dqa) = link_a(da);
                    let (qp, dqp) = acc.flow(dp);
                    let ra = da - ba + (ka2 + k1) * qa - k1 * qp;
                    let rp = dp - bp - k1 * qa + (k1 + kg) * qp;
                    (ra, rp, dqa, dqp, qa, qp)
                };
                // The evaluation at (da, dp): the accepted trial's, carried to the next iteration.
                let mut at = resid(da, dp);
                for _ in 0..30 {
                    let (ra, rp, dqa, dqp, _, _) = at;
                    let j11 = 1.0 + (ka2 + k1) * dqa;
                    let j12 = -k1 * dqp;
                    let j21 = -k1 * dqa;
                    let j22 = 1.0 + (k1 + kg) * dqp;
                    let det = j11 * j22 - j12 * j21;
                    let sa = (ra * j22 - rp * j12) / det;
                    let sp = (j11 * rp - j21 * ra) / det;
                    // Damped Newton: halve the step until the residual falls.
                    let norm0 = ra.abs() + rp.abs();
                    let mut lam = 1.0;
                    loop {
                        let (na, np_) = (da - lam * sa, dp - lam * sp);
                        let trial = resid(na, np_);
                        if trial.0.abs() + trial.1.abs() < norm0 || lam < 1e-3 {
                            da = na;
                            dp = np_;
                            at = trial;
                            break;
                        }
                        lam *= 0.5;
                    }
                    if sa.abs() + sp.abs() < 1e-9 * (1.0 + da.abs() + dp.abs()) {
                        break;
                    }
                }
                let (_, _, _, _, qa, qp) = at;
                let p2n = p2 - h * (qa + q_cyl) / c2;
                let p1n = p1 + h * (qa - qp) / c1f;
                (p2n, p1n, qp)
            }
        }
    }

    fn outputs_now(&self, heave: f64, pg: f64, rack: f64) -> Outputs {
        let st = &self.st;
        let lift = self.lift_geared(st.p2, st.gear);
        let hook = match self.string {
            Some((ks, kd)) => self.t_pre + ks * st.zc + kd * st.vc,
            // Rigid string: quasi-static balance of the block (z̈_c = 0).
            None => lift - st.friction - self.mass * GRAVITY + rack + st.f_custom,
        };
        Outputs {
            t_s: st.t,
            hook_n: hook,
            wob_n: hook,
            p_air_pa: pg,
            p_fluid_pa: st.p2,
            p_acc_pa: st.p1,
            stroke_m: st.s,
            stroke_rate_mps: st.v,
            crown_m: st.zc,
            crown_vel_mps: st.vc,
            heave_m: heave,
            friction_n: st.friction,
            lift_n: lift,
            eq_force_n: st.p2 * self.a2 * st.gear,
            rack_force_n: rack,
            gas_volume_m3: st.vg,
            gas_temp_k: st.temp,
            bristle_m: st.z,
            stuck: st.stuck,
            end_stop: false,
        }
    }
}

/// How long before a mid-run start [`Plant::new_in_motion`] runs the bristle equation, s:
/// LuGre forgets its past after a slide of a few Fc/σ0 (≈ 0.2 mm with Table 3.2's levels), which
/// at the rig's 0.01–0.1 m/s takes 2–20 ms; 0.5 s covers a reversal just before the start at the
/// waves' 0.2–0.5 m/s² (a slide of 25–60 mm) while the stroke rate is still linear in time there
/// (a twentieth of the shortest wave period, 9 s).
pub const MOTION_BRISTLE_PREROLL_S: f64 = 0.5;

/// The x with f(x) = y for an increasing f through f(0) = 0 (a flow law: orifice, piston),
/// by bracketing and bisection to 1e-12 relative.
fn invert_increasing(f: impl Fn(f64) -> f64, y: f64) -> f64 {
    if y == 0.0 || !y.is_finite() {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, y.signum());
    let mut n = 0;
    while (f(hi) - y) * y.signum() < 0.0 && n < 200 {
        lo = hi;
        hi *= 2.0;
        n += 1;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (f(mid) - y) * y.signum() < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if (hi - lo).abs() <= 1e-12 * hi.abs().max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// One-sided end stops at the stroke limits: (force, damping coefficient, in contact).
#[inline]
fn end_stop_force(s: f64, v: f64) -> (f64, f64, bool) {
    if s < STROKE_MIN {
        (
            END_STIFFNESS * (STROKE_MIN - s) - END_DAMPING * v.min(0.0),
            END_DAMPING,
            true,
        )
    } else if s > STROKE_MAX {
        (
            -END_STIFFNESS * (s - STROKE_MAX) - END_DAMPING * v.max(0.0),
            END_DAMPING,
            true,
        )
    } else {
        (0.0, 0.0, false)
    }
}

/// Root of an increasing function f(x) = x − b + k·q(x) (q increasing, q(0) = 0), whose root
/// lies between 0 and b: Newton from `guess`, falling back to bisection inside that bracket.
/// `f` returns (f, f', q, q'); the result is the root and q there.
///
/// Stops when a step is below 1e-10 relative, or — with `quadratic` — when a Newton step is
/// below 1e-6 relative: Newton's error after a step of size e is ≈ |f''/(2f')|·e², and for the
/// orifice law (q ∝ x/(x² + Δp_lin²)^¼, f''/f' of order 1/|x| or 1/Δp_lin) that is ≈ 1e-12
/// relative, below the 1e-10 the full test asks for, one evaluation of the law earlier.
#[inline]
fn solve_monotone(f: impl Fn(f64) -> (f64, f64, f64, f64), b: f64, guess: f64, quadratic: bool) -> (f64, f64) {
    let (mut lo, mut hi) = if b >= 0.0 { (0.0, b) } else { (b, 0.0) };
    let mut x = if guess > lo && guess < hi {
        guess
    } else {
        0.5 * (lo + hi)
    };
    for _ in 0..60 {
        let (fx, dfx, q, dq) = f(x);
        if fx > 0.0 {
            hi = x;
        } else {
            lo = x;
        }
        let mut xn = x - fx / dfx;
        let newton = xn > lo && xn < hi;
        if !newton {
            xn = 0.5 * (lo + hi);
        }
        let dx = (xn - x).abs();
        if dx <= 1e-10 * (1.0 + x.abs()) || hi - lo < 1e-9 || (quadratic && newton && dx <= 1e-6 * (1.0 + x.abs())) {
            if newton {
                // The flow at the root from the last evaluation: its error, ½·q''·dx², is of
                // the root's own (above), so the law is not evaluated once more.
                return (xn, q + dq * (xn - x));
            }
            return (xn, f(xn).2);
        }
        x = xn;
    }
    (x, f(x).2)
}

/// State access for observers: what a replay that follows a rig log may read and
/// correct of the plant's state between steps, from the log's measured stroke
/// (`identify::replay`'s stroke observer). Nothing here runs in a plain simulation.
impl Plant {
    /// The string's stiffness ks, N/m (eq. 3.47); None for a rigid string (the stroke is then
    /// the platform's motion and nothing of it is left to correct).
    pub fn string_stiffness(&self) -> Option<f64> {
        self.string.map(|(ks, _)| ks)
    }

    /// Moves the stroke by `ds_m` along the seals' stuck equilibrium, at the same platform
    /// heave, velocities and rack force; false (and nothing changed) for a rigid string.
    ///
    /// While the seals hold, where the stroke sits is not set by any force: friction holds the
    /// block wherever it stopped (docs/rig.md §3: m_e·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack,
    /// with F_fric whatever balances it up to the breakaway level). That is the state a replay
    /// cannot reconstruct from a 15 ms log (it comes from forces between the samples), and
    /// what this moves, keeping every other balance:
    /// - the crown block by ds (s = s0 + z_c − (z_p − z_p0), so the stroke by ds), its
    ///   velocity unchanged: the string's tension T = T_pre + ks·z_c + kd·ż_c (eq. 3.47) by ks·ds;
    /// - the fluid the cylinders take, ΔV = A1·ds + A2·Δx_eq (eq. 3.46), from the
    ///   accumulator: the gas volume by +ΔV, its pressure from its equation of state
    ///   (eq. 3.26) and the fluid nodes by the same pressure change (no flow through the
    ///   orifice starts); the lift p2·(A1 + A2·k(s)) follows;
    /// - the seals by what keeps the block balanced, ΔF_fric = ΔL − ks·ds: with LuGre the
    ///   bristles by ΔF_fric/σ0 (their rate, the σ1 part, unchanged), with a static map its
    ///   set-valued force (solved again by the next step anyway).
    pub fn shift_stuck_stroke(&mut self, ds_m: f64) -> bool {
        let Some((ks, _)) = self.string else {
            return false;
        };
        if ds_m == 0.0 || !ds_m.is_finite() {
            return ds_m == 0.0;
        }
        let st = self.st;
        let lift_old = self.lift_geared(st.p2, st.gear);
        let s = st.s + ds_m;
        let (vcyl, gear) = self.cyl_volume_gear(s);
        let vg = (st.vg + (vcyl - st.vcyl)).max(1e-6);
        let pg = self.gas_pressure(vg, st.temp);
        let dp = pg - st.pg;
        let p2 = st.p2 + dp;
        let d_fric = self.lift_geared(p2, gear) - lift_old - ks * ds_m;
        let area = self.a1 + self.a2 * gear;
        self.st = State {
            zc: st.zc + ds_m,
            s,
            vcyl,
            gear,
            vg,
            pg,
            p2,
            p1: st.p1 + dp,
            z: st.z + self.lugre.map_or(0.0, |l| d_fric / l.sigma0),
            friction: st.friction + d_fric,
            // The lift's history for the trapezoidal extrapolation moves with the state.
            lift_gas_prev: st.lift_gas_prev + dp * area,
            ..st
        };
        let end_stop = self.out.end_stop;
        self.out = self.outputs_now(self.out.heave_m, pg, self.out.rack_force_n);
        self.out.end_stop = end_stop;
        true
    }
}
