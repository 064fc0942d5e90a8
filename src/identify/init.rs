//! Starting values for a fit, read off the measurements with the quasi-static balance of the
//! crown block (docs/rig.md §3 with z̈_c ≈ 0): hookload ≈ p2·(A1 + A2·k(s)) + F_rack − m·g − F_fric.
//! Good starting values keep Levenberg–Marquardt out of the wrong minima (the thesis's
//! experience, §3.3) and make fits short.

use crate::identify::replay::Experiment;
use crate::sim::effects::{CandidateStart, DataQuantity, EffectId, equalizer};
use crate::sim::model::{GRAVITY, Model, P_ATM_PA, ParamRef, Section, core_ix};

fn set(model: &mut Model, section: Section, key: &str, v: f64) {
    let specs = match section {
        Section::Core => crate::sim::model::CORE_PARAMS,
        Section::Effect(e) => e.spec().params,
        Section::Custom(_) => return,
    };
    if let Some(index) = specs.iter().position(|p| p.key == key) {
        let r = ParamRef { section, index };
        if let (Some(s), true) = (r.spec(), v.is_finite()) {
            let _ = model.set(r, v.clamp(s.min, s.max));
        }
    }
}

/// Stroke rate by central differences on the irregular grid, m/s.
pub fn stroke_rate(exp: &Experiment) -> Vec<f64> {
    let t = &exp.t;
    let n = t.len();
    let mut v = vec![0.0; n];
    // The heave command is smoother than the quantised encoder: v ≈ −ż_p (the crown block
    // barely moves on a stiff string).
    for i in 1..n.saturating_sub(1) {
        v[i] = -(exp.heave[i + 1] - exp.heave[i - 1]) / (t[i + 1] - t[i - 1]);
    }
    v
}

/// Sets starting values of `model` from the experiments: mass, gas volume, friction level,
/// viscous coefficient and orifice constant where the model has them.
pub fn initial_guess(model: &mut Model, exps: &[Experiment]) {
    let a1 = model.core[core_ix::AREA_MAIN];
    let a2 = model.effects.get(&EffectId::Equalizer).map_or(0.0, |v| v[0]);
    let lift_area = |s: f64| a1 + a2 * equalizer::gearing(s);
    let n_poly = model.core[core_ix::POLY_N];

    // Mass from the mean balance (friction averages out over cycles).
    let mut masses = Vec::new();
    for e in exps {
        let (Some(hook), Some(p2), Some(s)) = (&e.measured[0], &e.measured[2], &e.measured[3]) else {
            continue;
        };
        let n = hook.len() as f64;
        let lift: f64 = p2.iter().zip(s).map(|(p, s)| p * 1e5 * lift_area(*s)).sum::<f64>() / n;
        let rack = e.rack.iter().sum::<f64>() / n;
        let h = hook.iter().sum::<f64>() / n;
        masses.push((lift + rack - h) / GRAVITY);
    }
    if !masses.is_empty() {
        set(
            model,
            Section::Core,
            "mass",
            masses.iter().sum::<f64>() / masses.len() as f64,
        );
    }
    let mass = model.core[core_ix::MASS];

    // Gas volume: p_abs·(V0 + ΔV)^n = p0_abs·V0^n with ΔV the cylinder volume change.
    let vcyl = |s: f64| a1 * s + if a2 > 0.0 { a2 * equalizer::stroke(s) } else { 0.0 };
    let sse = |v0: f64| -> f64 {
        let mut acc = 0.0;
        for e in exps {
            let (Some(pa), Some(s)) = (&e.measured[1], &e.measured[3]) else {
                continue;
            };
            let p0 = e.setup.air_pressure_pa + P_ATM_PA;
            let c0 = vcyl(e.setup.stroke_m);
            for i in (0..pa.len()).step_by(4) {
                let pred = p0 * (v0 / (v0 + vcyl(s[i]) - c0)).powf(n_poly);
                acc += (pred - (pa[i] * 1e5 + P_ATM_PA)).powi(2);
            }
        }
        acc
    };
    let (mut lo, mut hi) = (0.01f64, 0.3f64);
    for _ in 0..60 {
        let m1 = lo + (hi - lo) * 0.382;
        let m2 = lo + (hi - lo) * 0.618;
        if sse(m1) < sse(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    set(model, Section::Core, "gas_volume", 0.5 * (lo + hi));

    // Friction from the balance: F ≈ p2·A(s) + F_rack − m·g − hookload; level and viscous slope
    // by least squares on sign(v) and v where the stroke slides.
    let (mut s11, mut s12, mut s22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut sdp, mut sq) = (0.0, 0.0);
    for e in exps {
        let (Some(hook), Some(pa), Some(p2), Some(s)) =
            (&e.measured[0], &e.measured[1], &e.measured[2], &e.measured[3])
        else {
            continue;
        };
        let v = stroke_rate(e);
        for i in 0..hook.len() {
            if e.t[i] - e.t[0] < 10.0 || v[i].abs() < 0.02 {
                continue;
            }
            let f = p2[i] * 1e5 * lift_area(s[i]) + e.rack[i] - mass * GRAVITY - hook[i];
            let sg = v[i].signum();
            s11 += 1.0;
            s12 += sg * v[i];
            s22 += v[i] * v[i];
            b1 += sg * f;
            b2 += v[i] * f;
            // Orifice: p2 − p1 = −(Q/ko)²·sign(Q), Q = A·v.
            let q = lift_area(s[i]) * v[i];
            sdp += (p2[i] - pa[i]) * 1e5 * (-q * q.abs());
            sq += (q * q).powi(2);
        }
    }
    let det = s11 * s22 - s12 * s12;
    let (mut level, mut slope, mut ko) = (None, None, None);
    if s11 > 100.0 && det.abs() > 1e-12 {
        level = Some(((b1 * s22 - b2 * s12) / det).max(10.0));
        slope = Some((s11 * b2 - s12 * b1) / det);
    }
    if sq > 0.0 && sdp > 0.0 {
        // Δp = c·Q|Q| with c = 1/ko².
        ko = Some((1.0 / (sdp / sq)).sqrt());
    }
    // Each effect of the model names which of these seeds which of its parameters.
    let effects: Vec<EffectId> = model.effects.keys().copied().collect();
    for e in effects {
        for d in e.spec().ident.from_data {
            let q = match d.quantity {
                DataQuantity::SealLevel => level,
                DataQuantity::ViscousSlope => slope,
                DataQuantity::OrificeConstant => ko,
            };
            if let Some(q) = q {
                set(model, Section::Effect(e), d.key, d.factor * q);
            }
        }
    }
}

/// Sets a candidate effect `e`, just added to `m` (a copy of `base`, less the effects `e`
/// replaces), where its spec's `ident.candidate_start` says: at values where the model behaves
/// as `base` did, from `base`'s parameters, or from the measurements.
pub fn candidate_start(m: &mut Model, base: &Model, e: EffectId, exps: &[Experiment]) {
    let spec = e.spec();
    let set_all = |m: &mut Model, values: &[(&str, f64)]| {
        for &(key, v) in values {
            set(m, Section::Effect(e), key, v);
        }
    };
    match spec.ident.candidate_start {
        CandidateStart::Neutral(values) => set_all(m, values),
        CandidateStart::FromData => seal_from_data(m, exps, e),
        CandidateStart::FromBase(start) => {
            let base_value = |o: EffectId, key: &str| {
                let index = o.spec().param_index(key)?;
                base.get(ParamRef {
                    section: Section::Effect(o),
                    index,
                })
            };
            match start(&base_value) {
                Some(values) => set_all(m, &values),
                None => seal_from_data(m, exps, e),
            }
        }
        CandidateStart::Defaults => {}
    }
}

/// An effect started from the measurements: its values from [`initial_guess`] on a copy of
/// the model (the rest of the model as it was).
fn seal_from_data(m: &mut Model, exps: &[Experiment], e: EffectId) {
    let mut fresh = m.clone();
    initial_guess(&mut fresh, exps);
    if let Some(v) = fresh.effects.get(&e) {
        m.effects.insert(e, v.clone());
    }
}
