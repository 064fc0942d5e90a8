//! The integration schemes at the stiff corners: convergence at each
//! scheme's order (table: docs/validation.md), energy balances, equilibrium,
//! bitwise repeatability.

mod common;
use common::*;
use crowntwin::sim::bench;
use crowntwin::sim::effects::{EffectId, equalizer};
use crowntwin::sim::model::{GRAVITY, Model, P_ATM_PA, core_ix};
use crowntwin::sim::plant::{Inputs, Plant, RigSetup, Scheme};
use crowntwin::sim::waves::Wave;

/// A run's default step (the energy and stiffness checks run the default scheme at it).
const H: f64 = crowntwin::sim::plant::DEFAULT_STEP_S;

/// Hookload RMS error against a step-halved-to-31.25 µs reference (the first-order scheme at
/// 31.25 µs, whose own error there is ≈ 0.01 N) for the full thesis model with its stiff
/// orifice node, the LuGre bristles through reversals and the compliant string, wave 2, 25 s,
/// at h = 4, 2, 1, 0.5 ms.
fn errors(scheme: Scheme) -> (Vec<f64>, [f64; 4]) {
    let model = thesis();
    let setup = RigSetup::default();
    let wave = Wave::Wave2;
    let run = |h: f64, scheme: Scheme| bench::hook_trace(&model, &setup, &wave, 25.0, h, scheme, 0.004);
    let reference = run(3.125e-5, Scheme::Euler);
    let steps = [4e-3, 2e-3, 1e-3, 5e-4];
    let errs = steps
        .iter()
        .map(|&h| bench::rms_diff(&run(h, scheme), &reference))
        .collect();
    (errs, steps)
}

/// The previous scheme ([`Scheme::Euler`], kept for the benchmarks): first order, halving the
/// step halves the error — 1.14, 0.57, 0.28, 0.14 N at 4, 2, 1, 0.5 ms.
#[test]
fn convergence_euler_is_first_order() {
    let (errs, steps) = errors(Scheme::Euler);
    eprintln!("Euler: hookload RMS error against h = 31.25 µs, for h = {steps:?}: {errs:?} N");
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            (0.75..1.4).contains(&order),
            "observed order {order:.2}; errors {errs:?}"
        );
    }
    // At its 1 ms step the hookload error is below the load cells' noise (4.5 N RMS).
    assert!(errs[2] < 4.5, "error at 1 ms: {} N", errs[2]);
}

/// The default scheme ([`Scheme::Trapezoid`]; at 2 ms, one step per PLC cycle, the replay's step):
/// second order, halving the step quarters the error — 0.155, 0.038, 0.012 N at 4, 2, 1 ms
/// (0.5 ms reaches the reference's own ≈ 0.01 N) — and at 2 ms it is no worse than the
/// first-order scheme at a scene's 1 ms (Euler, 0.28 N).
#[test]
fn convergence_default_is_second_order() {
    assert_eq!(Scheme::default(), Scheme::Trapezoid);
    let (errs, steps) = errors(Scheme::default());
    let (euler, _) = errors(Scheme::Euler);
    eprintln!(
        "default (trapezoid): hookload RMS error against h = 31.25 µs, for h = {steps:?}: {errs:?} N; Euler at 1 ms {} N",
        euler[2]
    );
    for w in errs.windows(2).take(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            (1.6..2.6).contains(&order),
            "observed order {order:.2}; errors {errs:?}"
        );
    }
    assert!(
        errs[1] <= euler[2] && errs[1] <= 0.41,
        "2 ms default {} N vs 1 ms Euler {} N",
        errs[1],
        euler[2]
    );
    // The step whose accuracy is stated here is the one the replay, fit and diagnosis run and
    // `crowntwin bench plant` times as the reduced model's.
    assert_eq!(bench::REDUCED_STEP_S, 2e-3);
    assert_eq!(crowntwin::identify::replay::REPLAY_STEP_S, bench::REDUCED_STEP_S);
}

/// The equalizer's two sides carry the same power (eq. 3.43): the work of the equalizer's
/// lift on the stroke equals the work of the fluid on the equalizing cylinders.
#[test]
fn equalizer_power_balance() {
    let model = thesis();
    let a2 = model.effects[&EffectId::Equalizer][0];
    let out = simulate(&model, &RigSetup::default(), &Wave::Wave2, 40.0, H, H);
    let (mut w_lift, mut w_fluid, mut w_abs) = (0.0, 0.0, 0.0);
    for w in out.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let ds = b.stroke_m - a.stroke_m;
        let f_eq = 0.5 * (a.eq_force_n + b.eq_force_n);
        let p2 = 0.5 * (a.p_fluid_pa + b.p_fluid_pa);
        w_lift += f_eq * ds;
        w_fluid += p2 * a2 * (equalizer::stroke(b.stroke_m) - equalizer::stroke(a.stroke_m));
        w_abs += (f_eq * ds).abs();
    }
    assert!(
        (w_lift - w_fluid).abs() < 1e-3 * w_abs,
        "lift work {w_lift} J vs fluid work {w_fluid} J (|work| {w_abs} J)"
    );
}

/// The gas spring stores what the stroke puts in: with no orifice and no friction, the work
/// p2·dV of the cylinders equals the gas's adiabatic internal energy change
/// ΔU = (p·V − p0·V0)/(n − 1) (absolute pressure), plus the little the fluid stores.
#[test]
fn gas_spring_stores_the_stroke_work() {
    let model = Model::new("core", &[EffectId::Equalizer]).unwrap();
    let n = model.core[core_ix::POLY_N];
    let setup = RigSetup::default();
    let wave = Wave::Sine {
        amplitude_m: 0.25,
        freq_hz: 0.05,
    };
    let out = simulate(&model, &setup, &wave, 15.0, H, H);
    let a1 = model.core[core_ix::AREA_MAIN];
    let a2 = model.effects[&EffectId::Equalizer][0];
    let vcyl = |s: f64| a1 * s + a2 * equalizer::stroke(s);
    let u = |o: &crowntwin::sim::plant::Outputs| (o.p_air_pa + P_ATM_PA) * o.gas_volume_m3 / (n - 1.0);
    let u0 = (setup.air_pressure_pa + P_ATM_PA) * model.core[core_ix::GAS_VOLUME] / (n - 1.0);
    let mut w_stroke = 0.0;
    let mut prev_s = setup.stroke_m;
    let mut prev_p = setup.air_pressure_pa;
    let mut worst: f64 = 0.0;
    for o in &out {
        // Work done on the fluid by the cylinders (absolute pressure: the atmosphere's share
        // is the work on the gas's surroundings, p_atm·ΔV, which U excludes).
        let p = 0.5 * (o.p_fluid_pa + prev_p) + P_ATM_PA;
        w_stroke -= p * (vcyl(o.stroke_m) - vcyl(prev_s));
        prev_s = o.stroke_m;
        prev_p = o.p_fluid_pa;
        worst = worst.max((w_stroke - (u(o) - u0)).abs());
    }
    let swing = out.iter().map(|o| (u(o) - u0).abs()).fold(0.0, f64::max);
    assert!(swing > 1000.0, "the stroke compressed the gas: ΔU up to {swing} J");
    assert!(
        worst < 2e-3 * swing,
        "stroke work and ΔU differ by up to {worst} J of {swing} J"
    );
}

/// At rest the hookload equals lift − weight at the set pressure, for rigid and compliant
/// strings and several pressures.
#[test]
fn equilibrium_at_rest() {
    for effects in [vec![EffectId::Equalizer], thesis().effect_ids()] {
        let mut model = thesis();
        model.effects.retain(|e, _| effects.contains(e));
        for bar in [4.0, 6.0, 8.0] {
            let setup = RigSetup {
                air_pressure_pa: bar * 1e5,
                ..Default::default()
            };
            let out = simulate(&model, &setup, &Wave::Still, 5.0, H, 0.5);
            let last = out.last().unwrap();
            let lift = bar * 1e5 * (model.core[core_ix::AREA_MAIN] + 0.002287 * equalizer::gearing(0.5));
            let expected = lift - model.core[core_ix::MASS] * GRAVITY;
            assert!(
                (last.hook_n - expected).abs() < 0.5,
                "{bar} bar {effects:?}: {} N vs {expected} N",
                last.hook_n
            );
            assert!((last.p_air_pa - bar * 1e5).abs() < 1.0);
        }
    }
}

/// Two runs of the same scene are bitwise identical (fixed steps, seeded noise).
#[test]
fn bitwise_repeatable() {
    let text = std::fs::read_to_string(root().join("scenes/default.toml"))
        .unwrap()
        .replace("duration_s = 300.0", "duration_s = 30.0");
    let scene = crowntwin::scene::Scene::parse(&text, "default", Some(&root().join("scenes"))).unwrap();
    let a = crowntwin::headless::try_run(&scene, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let b = crowntwin::headless::try_run(&scene, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.log.t.len(), b.log.t.len());
    for (x, y) in a.log.cols.iter().zip(&b.log.cols) {
        let (x, y) = (x.as_ref().unwrap(), y.as_ref().unwrap());
        assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()));
    }
    assert_eq!(a.log.to_csv(), b.log.to_csv());
}

/// The plant stays stable and finite at the stiff corners: small orifice, stiff bristles,
/// accumulator friction, heat transfer, every effect together.
#[test]
fn every_effect_together_stays_finite() {
    let mut model = thesis();
    for e in [
        EffectId::PressureFriction,
        EffectId::AccumulatorFriction,
        EffectId::GasHeatTransfer,
        EffectId::FrictionDrift,
    ] {
        model.add_effect(e).unwrap();
    }
    let mut p = Plant::new(&model, &RigSetup::default(), H);
    for k in 1..=(60.0 / H).round() as usize {
        let (z, v) = Wave::Wave3.at(k as f64 * H, 10.0);
        p.step(&Inputs {
            heave_m: z,
            heave_vel_mps: v,
            rack_force_n: 0.0,
        });
        let o = p.outputs();
        assert!(
            o.hook_n.is_finite() && o.p_fluid_pa.is_finite() && o.p_air_pa.is_finite(),
            "step {k}: {o:?}"
        );
        assert!(o.hook_n > 500.0 && o.hook_n < 3500.0, "step {k}: hookload {}", o.hook_n);
    }
}

/// A non-finite state is reported by the plant itself: a step on a non-finite input
/// is an error with the time of the divergence, and stays one; finite steps are not.
#[test]
fn divergence_is_reported() {
    let model = thesis();
    let mut p = Plant::new(&model, &RigSetup::default(), 1e-3);
    let ok = Inputs {
        heave_m: 0.0,
        heave_vel_mps: 0.0,
        rack_force_n: 0.0,
    };
    for _ in 0..10 {
        assert!(p.try_step(&ok).is_ok());
    }
    let bad = Inputs {
        heave_vel_mps: f64::NAN,
        ..ok
    };
    let err = p.try_step(&bad).expect_err("a NaN heave velocity diverges");
    assert!((err.t_s - 0.011).abs() < 1e-9, "{err}");
    assert!(p.events().diverged);
    assert!(p.try_step(&ok).is_err(), "a diverged state stays diverged");
}
