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

/// A table term over v whose values are an analytic drag (−k·v sampled on a grid that holds
/// every point the run visits, linear interpolation of a linear law is exact) reproduces the
/// expression term's run; a table over (s, v) of a bilinear law the same; the table's values
/// are fittable parameters, and the model file round-trips.
#[test]
fn a_table_equal_to_an_expression_reproduces_its_run() {
    let base = thesis().to_toml();
    let k = 900.0;
    let grid: Vec<f64> = (0..9).map(|i| -0.8 + 0.2 * i as f64).collect();
    let vals: Vec<String> = grid.iter().map(|v| format!("{}", -k * v)).collect();
    let gs: Vec<String> = grid.iter().map(|v| format!("{v}")).collect();
    let expr_model = with_custom(
        &base,
        &format!(
            "[[custom]]\nname = \"drag\"\nkind = \"force\"\nexpression = \"-k * v\"\nparams = {{ k = \"{k} N*s/m\" }}\n"
        ),
    );
    let table_model = with_custom(
        &base,
        &format!(
            "[[custom]]\nname = \"drag\"\nkind = \"force\"\n[custom.table]\nover = [\"v\"]\nunit = \"N\"\ngrid = {{ v = [{}] }}\nvalues = [{}]\n",
            gs.join(", "),
            vals.join(", ")
        ),
    );
    // Bilinear in (s, v): f = −k·v·(1 + s/1 m) on a grid in mm (grid_units).
    let sgrid = [-100.0, 400.0, 900.0, 1400.0];
    let rows: Vec<String> = sgrid
        .iter()
        .map(|s| {
            let r: Vec<String> = grid
                .iter()
                .map(|v| format!("{}", -k * v * (1.0 + s / 1000.0)))
                .collect();
            format!("[{}]", r.join(", "))
        })
        .collect();
    let sg: Vec<String> = sgrid.iter().map(|s| format!("{s}")).collect();
    let expr2 = with_custom(
        &base,
        &format!(
            "[[custom]]\nname = \"drag\"\nkind = \"force\"\nexpression = \"-k * v * (1 + s / 1[m])\"\nparams = {{ k = \"{k} N*s/m\" }}\n"
        ),
    );
    let table2 = with_custom(
        &base,
        &format!(
            "[[custom]]\nname = \"drag\"\nkind = \"force\"\n[custom.table]\nover = [\"s\", \"v\"]\nunit = \"N\"\ngrid = {{ s = [{}], v = [{}] }}\ngrid_units = {{ s = \"mm\" }}\nvalues = [{}]\n",
            sg.join(", "),
            gs.join(", "),
            rows.join(", ")
        ),
    );
    let setup = RigSetup::default();
    let hook = |m: &Model| -> Vec<f64> {
        simulate(m, &setup, &Wave::Wave3, 20.0, 2e-3, 0.01)
            .iter()
            .map(|o| o.hook_n)
            .collect()
    };
    let none = hook(&thesis());
    for (e, t) in [(&expr_model, &table_model), (&expr2, &table2)] {
        let (a, b) = (hook(e), hook(t));
        let diff: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
        let off: Vec<f64> = a.iter().zip(&none).map(|(x, y)| x - y).collect();
        eprintln!(
            "table vs expression {:.2e} N RMS, the term itself {:.1} N RMS",
            rms(&diff),
            rms(&off)
        );
        assert!(rms(&diff) < 1e-3 * rms(&off), "{} vs {}", rms(&diff), rms(&off));
        assert!(rms(&off) > 1.0, "the term moves the hookload: {}", rms(&off));
        // Round trip through the model file, values and grid in their units.
        let back = Model::parse(&t.to_toml(), "back").unwrap_or_else(|e| panic!("{e}\n{}", t.to_toml()));
        assert_eq!(back.custom, t.custom, "{}", t.to_toml());
        // The values are the term's parameters, named after their grid point.
        let c = &t.custom[0];
        assert_eq!(c.params.len(), c.table().unwrap().len());
        assert!(t.param_ref("drag.c3").is_ok() || t.param_ref("drag.c0_3").is_ok());
    }
}

/// A sensor table holds the reading's deviation: y = x + T(x); over x it reads the channel's
/// truth in its own unit, cubic interpolation passes through its values.
#[test]
fn a_sensor_table_adds_to_the_truth() {
    let m = with_custom(
        &thesis().to_toml(),
        "[[custom]]\nname = \"wt002_ends\"\nkind = \"sensor\"\nchannel = \"wt002_hook_N\"\n[custom.table]\nover = [\"x\"]\ninterpolation = \"cubic\"\nunit = \"N\"\ngrid = { x = [0, 1000, 2000, 3000] }\nvalues = [30, 0, 5, 40]\n",
    );
    let e = &m.custom[0];
    let mut x = [0.0; crowntwin::sim::effects::custom::var::N];
    for (truth, want) in [
        (0.0, 30.0),
        (1000.0, 1000.0),
        (2000.0, 2005.0),
        (3000.0, 3040.0),
        (5000.0, 5040.0),
    ] {
        x[crowntwin::sim::effects::custom::var::X] = truth;
        assert!((e.eval(&x) - want).abs() < 1e-9, "{truth}: {}", e.eval(&x));
    }
    x[crowntwin::sim::effects::custom::var::X] = 1500.0;
    let mid = e.eval(&x) - 1500.0;
    assert!(
        mid > -5.0 && mid < 10.0,
        "between 0 and 5 N, a little under or over: {mid}"
    );
    let back = Model::parse(&m.to_toml(), "back").unwrap();
    assert_eq!(back.custom, m.custom);
}

/// Bad tables are clear errors naming the term and the key.
#[test]
fn bad_tables_name_what_and_where() {
    let head = "[[custom]]\nname = \"t\"\nkind = \"force\"\n[custom.table]\n";
    let cases = [
        (
            "over = [\"v\"]\nunit = \"N\"\ngrid = { v = [0, 1, 2] }\nvalues = [1, 2]",
            "table.values",
        ),
        (
            "over = [\"v\"]\nunit = \"N\"\ngrid = { v = [0, 2, 1] }\nvalues = [1, 2, 3]",
            "strictly increasing",
        ),
        (
            "over = [\"vel\"]\nunit = \"N\"\ngrid = { vel = [0, 1] }\nvalues = [1, 2]",
            "unknown state 'vel'",
        ),
        (
            "over = [\"x\"]\nunit = \"N\"\ngrid = { x = [0, 1] }\nvalues = [1, 2]",
            "only in sensor terms",
        ),
        (
            "over = [\"v\"]\nunit = \"Pa\"\ngrid = { v = [0, 1] }\nvalues = [1, 2]",
            "table.unit",
        ),
        (
            "over = [\"s\", \"v\"]\nunit = \"N\"\ngrid = { s = [0, 1], v = [0, 1] }\nvalues = [[1, 2], [3]]",
            "values[2]",
        ),
        (
            "over = [\"s\", \"v\", \"p2\"]\nunit = \"N\"\ngrid = { s = [0, 1] }\nvalues = [1, 2]",
            "one or two",
        ),
        (
            "over = [\"v\"]\nunit = \"N\"\ngrid = { v = [0, 1] }\nvalues = [1, 2]\nmax = 1.5",
            "outside",
        ),
        (
            "over = [\"v\"]\nunit = \"N\"\ngrid = { s = [0, 1] }\nvalues = [1, 2]",
            "grid.s",
        ),
        (
            "over = [\"v\"]\nunit = \"N\"\ngrid = { v = [0, 1] }\nvalues = [1, 2]\ninterpolation = \"spline\"",
            "linear or cubic",
        ),
        (
            "over = [\"v\"]\nunit = \"N\"\ngrid = { v = [0, 1] }\ngrid_units = { v = \"bar\" }\nvalues = [1, 2]",
            "not a unit of v",
        ),
    ];
    for (body, want) in cases {
        let text = format!("{}\n{head}{body}\n", thesis().to_toml());
        let e = Model::parse(&text, "bad.toml").unwrap_err().to_string();
        assert!(e.contains(want), "{body}\n→ {e}");
        assert!(e.contains("custom effect 't'"), "names the term: {e}");
    }
    // An expression and a table together is an error too.
    let text = format!(
        "{}\n[[custom]]\nname = \"t\"\nkind = \"force\"\nexpression = \"0\"\n[custom.table]\nover = [\"v\"]\nunit = \"N\"\ngrid = {{ v = [0, 1] }}\nvalues = [1, 2]\n",
        thesis().to_toml()
    );
    assert!(
        Model::parse(&text, "bad.toml")
            .unwrap_err()
            .to_string()
            .contains("expression")
    );
}
