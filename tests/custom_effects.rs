//! Custom effects in the plant (docs/rig.md §6, physics outside the vocabulary): a force term on the
//! crown block and a flow term into the cylinder node, checked against physics — the built-in
//! law they restate, a static balance, a volume balance — and a bad term is a clear error.

mod common;
use common::*;
use crowntwin::sim::model::Model;
use crowntwin::sim::plant::{Inputs, Plant, RigSetup};
use crowntwin::sim::waves::Wave;

fn with_custom(base: &str, custom: &str) -> Model {
    Model::parse(&format!("{base}\n{custom}"), "test").unwrap_or_else(|e| panic!("{e}"))
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// The thesis model's viscous friction (kv·v, treated implicitly by the scheme) written as a
/// custom force `-kv * v` (explicit) gives the same hookload on wave 2 to well under the load
/// cells' noise: the custom path adds the force where the built-in one does, with its sign.
#[test]
fn a_custom_viscous_force_restates_the_built_in_one() {
    let builtin = thesis();
    let kv = builtin.effects[&crowntwin::sim::effects::EffectId::ViscousFriction][0];
    let mut custom = builtin.clone();
    custom.remove_effect(crowntwin::sim::effects::EffectId::ViscousFriction);
    let text = format!(
        "{}\n[[custom]]\nname = \"drag\"\nkind = \"force\"\nexpression = \"-kv * v\"\nparams = {{ kv = \"{kv} N*s/m\" }}\n",
        custom.to_toml()
    );
    let custom = Model::parse(&text, "test").unwrap();
    assert_eq!(custom.custom.len(), 1);
    let setup = RigSetup::default();
    let a: Vec<f64> = simulate(&builtin, &setup, &Wave::Wave2, 30.0, 1e-3, 0.01)
        .iter()
        .map(|o| o.hook_n)
        .collect();
    let b: Vec<f64> = simulate(&custom, &setup, &Wave::Wave2, 30.0, 1e-3, 0.01)
        .iter()
        .map(|o| o.hook_n)
        .collect();
    let diff: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let mean = a.iter().sum::<f64>() / a.len() as f64;
    let swing: Vec<f64> = a.iter().map(|x| x - mean).collect();
    eprintln!(
        "hookload RMS {:.1} N, built-in vs custom viscous force: {:.3} N RMS",
        rms(&swing),
        rms(&diff)
    );
    assert!(rms(&diff) < 1.0, "{} N", rms(&diff));
    // And without the term at all the hookload differs by far more: the test can fail.
    let mut none = builtin.clone();
    none.remove_effect(crowntwin::sim::effects::EffectId::ViscousFriction);
    let c: Vec<f64> = simulate(&none, &setup, &Wave::Wave2, 30.0, 1e-3, 0.01)
        .iter()
        .map(|o| o.hook_n)
        .collect();
    let off: Vec<f64> = a.iter().zip(&c).map(|(x, y)| x - y).collect();
    assert!(rms(&off) > 10.0 * rms(&diff), "{} vs {}", rms(&off), rms(&diff));
}

/// A force F switched on at rest on a frictionless block on the steel string: after the
/// transient, the string carries it. Static balance of the block (docs/rig.md §3, F up +):
/// ks·δ + k_gas·δ = F, and the hook tension rises by ks·δ = F·ks/(ks + k_gas), k_gas the gas
/// spring's stiffness p·n·A²/V_g (≈ 0.1 % of ks).
#[test]
fn a_force_step_is_carried_by_the_string() {
    let base = "[model]\nname = \"bare\"\neffects = [\"string_compliance\"]\n[string_compliance]\nstiffness = 1.3e6\ndamping = 2000.0\n";
    let f = 150.0;
    let m = with_custom(
        base,
        &format!(
            "[[custom]]\nname = \"push\"\nkind = \"force\"\nexpression = \"if(t > 0.5[s], f, 0)\"\nparams = {{ f = \"{f} N\" }}\n"
        ),
    );
    let setup = RigSetup::default();
    let mut p = Plant::new(&m, &setup, 1e-3);
    let t0 = p.outputs().hook_n;
    let rest = Inputs {
        heave_m: 0.0,
        heave_vel_mps: 0.0,
        rack_force_n: setup.rack_force_n,
    };
    for _ in 0..500 {
        p.try_step(&rest).unwrap();
    }
    assert!((p.outputs().hook_n - t0).abs() < 1e-6, "at rest before the step");
    for _ in 0..4000 {
        p.try_step(&rest).unwrap();
    }
    let o = p.outputs();
    let area = m.core[crowntwin::sim::model::core_ix::AREA_MAIN];
    let k_gas = (o.p_air_pa + crowntwin::sim::model::P_ATM_PA) * 1.4 * area * area / o.gas_volume_m3;
    let want = f * 1.3e6 / (1.3e6 + k_gas);
    let got = o.hook_n - t0;
    eprintln!("hook tension rise {got:.3} N, static balance {want:.3} N");
    assert!((got - want).abs() < 0.005 * f, "{got} vs {want}");
}

/// A constant leak q out of the cylinders for T seconds at rest: the fluid that leaves is made
/// up from the accumulator, so the gas expands by q·T (less the fluid's compression, which the
/// small pressure drop releases, and the stroke change, both < 1 %).
#[test]
fn a_leak_takes_its_volume_from_the_gas() {
    let base = thesis().to_toml();
    let q = 2e-6; // m³/s: 0.12 L/min
    let m = with_custom(
        &base,
        &format!(
            "[[custom]]\nname = \"leak\"\nkind = \"flow\"\nexpression = \"-q\"\nparams = {{ q = \"{q} m^3/s\" }}\n"
        ),
    );
    let setup = RigSetup::default();
    let mut p = Plant::new(&m, &setup, 1e-3);
    let vg0 = p.outputs().gas_volume_m3;
    let rest = Inputs {
        heave_m: 0.0,
        heave_vel_mps: 0.0,
        rack_force_n: setup.rack_force_n,
    };
    let secs = 20.0;
    for _ in 0..(secs / 1e-3) as usize {
        p.try_step(&rest).unwrap();
    }
    let dv = p.outputs().gas_volume_m3 - vg0;
    eprintln!("gas volume change {dv:.4e} m³, leaked {:.4e} m³", q * secs);
    assert!((dv - q * secs).abs() < 0.02 * q * secs, "{dv} vs {}", q * secs);
    // The pressure falls as the gas expands (the leak is out of the node: flow into it < 0).
    assert!(p.outputs().p_fluid_pa < setup.air_pressure_pa);
}

/// A term that goes non-finite in the run is an error naming the term, its expression and
/// where (not a silent NaN); the state before stays readable.
#[test]
fn a_term_that_goes_non_finite_names_itself() {
    let m = with_custom(
        &thesis().to_toml(),
        "[[custom]]\nname = \"bad_log\"\nkind = \"force\"\nexpression = \"k * ln((s - 0.5[m]) / 1[m])\"\nparams = { k = \"1 N\" }\n",
    );
    let setup = RigSetup {
        stroke_m: 0.6,
        ..RigSetup::default()
    };
    let mut p = Plant::new(&m, &setup, 1e-3);
    let wave = Wave::Wave2;
    let mut err = None;
    for k in 1..200_000 {
        let t = k as f64 * 1e-3;
        let (z, zd) = wave.at(t, 10.0);
        if let Err(e) = p.try_step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: 0.0,
        }) {
            err = Some(e);
            break;
        }
    }
    let e = err
        .expect("the stroke passes 0.5 m, where ln goes non-finite")
        .to_string();
    assert!(
        e.contains("custom effect 'bad_log'") && e.contains("ln((s - 0.5[m]) / 1[m])") && e.contains("s = "),
        "{e}"
    );
}

/// `fit` estimates a custom effect's parameters with standard errors: a log made by the thesis
/// model plus a drag on one stretch of the stroke (a scored rod), replayed through the same
/// model whose term starts at zero amplitude, recovers the amplitude within its standard
/// errors (and a few per cent), and the held-out error falls to the noise floor.
#[test]
fn fit_recovers_a_custom_drag() {
    use crowntwin::identify::{fit, replay::Experiment};
    use crowntwin::scene::Scene;
    let term = |a: f64| {
        format!(
            "[[custom]]\nname = \"scored_rod\"\nkind = \"force\"\nexpression = \"-a * smooth_sign(v, 1[mm/s]) * exp(-((s - s0) / w)^2)\"\n[custom.params]\na = {{ value = {a}, unit = \"N\", min = -500, max = 500 }}\ns0 = {{ value = 0.55, unit = \"m\", min = 0.3, max = 0.8 }}\nw = {{ value = 40, unit = \"mm\", min = 5, max = 300 }}\n"
        )
    };
    let truth = with_custom(&thesis().to_toml(), &term(120.0));
    let text = "[scene]\nname = 'synthetic'\nduration_s = 120\n[rig]\nair_pressure_bar = 6\ndrill_string = 'model'\n[wave]\nkind = 'wave2'\n[controller]\nmode = 'follow'\n[sensors]\nseed = 7\n";
    let mut scene = Scene::parse(text, "synthetic", Some(&root().join("scenes"))).unwrap();
    scene.model = truth.clone();
    let log = crowntwin::headless::try_run(&scene, |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .log;
    let exps = vec![Experiment::from_log(&log).unwrap()];
    let start = with_custom(&thesis().to_toml(), &term(0.0));
    let mut opts = fit::FitOptions::for_model(&start);
    // The amplitude only: the shape is the question of the proposal search, not of this test.
    opts.params = vec![start.param_ref("scored_rod.a").unwrap()];
    let before = fit::heldout_rms(&exps, &fit::predict_all(&start, &exps, &opts), &opts);
    let r = fit::fit(&start, &exps, &opts, |_, _| {});
    let after = fit::heldout_rms(&exps, &fit::predict_all(&r.model, &exps, &opts), &opts);
    let est = &r.estimates[0];
    eprintln!(
        "scored_rod.a = {:.1} ± {:.1} {} (truth 120 N); held-out hookload {:.1} → {:.1} N",
        est.value, est.std_err, est.unit, before.0[0], after.0[0]
    );
    assert_eq!(est.name, "scored_rod.a");
    assert_eq!(est.unit, "N");
    assert!(est.std_err.is_finite() && est.std_err > 0.0);
    assert!(
        (est.value - 120.0).abs() < (3.0 * est.std_err).max(0.1 * 120.0),
        "{est:?}"
    );
    assert!(after.0[0] < 0.7 * before.0[0], "{before:?} → {after:?}");
}

/// A sensor term: the hook load cell reads 3 % high. The simulated rig's WT002 reads through
/// it, the replay predicts through it, and `fit` recovers the gain from a model that starts
/// at the data sheet's (gain 0); the other channels do not see it.
#[test]
fn fit_recovers_a_load_cell_gain() {
    use crowntwin::identify::{fit, replay::Experiment};
    use crowntwin::scene::Scene;
    let term = |g: f64| {
        format!(
            "[[custom]]\nname = \"hook_cell\"\nkind = \"sensor\"\nchannel = \"wt002_hook_N\"\nexpression = \"x * (1 + gain)\"\nparams = {{ gain = {{ value = {g}, min = -0.2, max = 0.2 }} }}\n"
        )
    };
    let truth = with_custom(&thesis().to_toml(), &term(0.03));
    let text = "[scene]\nname = 'synthetic'\nduration_s = 90\n[rig]\nair_pressure_bar = 6\ndrill_string = 'model'\n[wave]\nkind = 'wave3'\n[controller]\nmode = 'follow'\n[sensors]\nseed = 11\n";
    let mut scene = Scene::parse(text, "synthetic", Some(&common::root().join("scenes"))).unwrap();
    scene.model = truth.clone();
    let log = crowntwin::headless::try_run(&scene, |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .log;
    scene.model = thesis();
    let plain = crowntwin::headless::try_run(&scene, |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .log;
    let hook = crowntwin::data::channels::ix::HOOK;
    let (a, b) = (log.cols[hook].as_ref().unwrap(), plain.cols[hook].as_ref().unwrap());
    let ratio = a.iter().sum::<f64>() / b.iter().sum::<f64>();
    assert!((ratio - 1.03).abs() < 0.003, "the rig's WT002 reads 3 % high: {ratio}");
    let exps = vec![Experiment::from_log(&log).unwrap()];
    let start = with_custom(&thesis().to_toml(), &term(0.0));
    let mut opts = fit::FitOptions::for_model(&start);
    opts.params = vec![start.param_ref("hook_cell.gain").unwrap()];
    let r = fit::fit(&start, &exps, &opts, |_, _| {});
    let est = &r.estimates[0];
    eprintln!("hook_cell.gain = {:.4} ± {:.4} (truth 0.03)", est.value, est.std_err);
    assert!((est.value - 0.03).abs() < (3.0 * est.std_err).max(0.003), "{est:?}");
}
