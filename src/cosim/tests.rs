//! The co-simulation core against the replay and the run it must reproduce, and its refusals.

use super::trace::{self, Trace};
use super::*;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn thesis() -> Model {
    Model::load(&root().join("scenes/models/thesis.toml")).unwrap()
}

/// Drives `cs` through a trace the way the trace's notes say (parameters, row 0 at
/// initialisation, row k before the step ending at t_k); the largest relative difference.
fn replay_trace(cs: &mut CoSim, tr: &Trace) -> f64 {
    let vars = CoSim::variables(cs.model());
    for (name, v) in &tr.params {
        let var = vars.iter().find(|x| &x.name == name).unwrap();
        match var.ty {
            VarType::Real => cs.set_real(var.vr, *v).unwrap(),
            VarType::Integer => cs.set_integer(var.vr, *v as i32).unwrap(),
            VarType::Boolean => cs.set_boolean(var.vr, *v != 0.0).unwrap(),
        }
    }
    let set = |cs: &mut CoSim, r: &[f64; 5]| {
        for (k, x) in r.iter().enumerate() {
            cs.set_real(k as u32, *x).unwrap();
        }
    };
    set(cs, &tr.inputs[0]);
    cs.initialize(tr.t[0]).unwrap();
    let mut worst = 0.0f64;
    for k in 0..tr.t.len() {
        if k > 0 {
            set(cs, &tr.inputs[k]);
            cs.do_step(tr.t[k - 1], tr.t[k] - tr.t[k - 1]).unwrap();
        }
        let (ch, truth) = cs.outputs();
        for (a, b) in ch.iter().chain(truth.iter()).zip(&tr.outputs[k]) {
            let d = (a - b).abs() / a.abs().max(b.abs()).max(1e-6);
            worst = worst.max(d);
        }
    }
    worst
}

#[test]
fn reproduces_the_replay_of_a_rig_log_to_rounding() {
    let log = crate::data::load_log(&root().join("../shared/data/rig/april/passive_wave2_6bar.csv")).unwrap();
    let m = thesis();
    let tr = trace::of_log(&m, &log, 8.0).unwrap();
    assert!(
        tr.diverged.is_none() && tr.t.len() > 3000,
        "{:?} {}",
        tr.diverged,
        tr.t.len()
    );
    let worst = replay_trace(&mut CoSim::new(&m), &tr);
    assert!(worst <= 1e-12, "largest relative difference {worst:e}");
}

#[test]
fn reproduces_the_plant_of_a_scene_run_to_rounding() {
    let scene = crate::scene::Scene::load(&root().join("scenes/thesis/follow_wave2_6bar_rubber.toml")).unwrap();
    let tr = trace::of_scene(&scene, &scene.model, 6.0).unwrap();
    assert!(tr.diverged.is_none());
    let worst = replay_trace(&mut CoSim::new(&scene.model), &tr);
    assert!(worst <= 1e-12, "largest relative difference {worst:e}");
}

#[test]
fn a_communication_step_off_the_internal_grid_interpolates_between_steps() {
    // 2 ms internal, 5 ms communication: at 10 ms both grids meet and the outputs must be those
    // of five internal steps with the same (held) inputs.
    let m = thesis();
    let run = |comm: f64, n: usize| {
        let mut cs = CoSim::new(&m);
        cs.set_boolean(vr::HOLD_INPUTS, true).unwrap();
        cs.set_real(vr::RACK, 50.0).unwrap();
        cs.initialize(0.0).unwrap();
        cs.set_real(vr::HEAVE, 0.01).unwrap();
        let mut t = 0.0;
        for _ in 0..n {
            cs.do_step(t, comm).unwrap();
            t += comm;
        }
        cs.outputs().0
    };
    let a = run(0.005, 2);
    let b = run(0.002, 5);
    assert_eq!(a, b);
    let c = run(0.005, 1);
    // Between the grid points the stroke lies between its values at 4 and 6 ms.
    let (s4, s6) = (run(0.002, 2)[0], run(0.002, 3)[0]);
    assert!((c[0] - s4) * (c[0] - s6) <= 0.0, "{} not within [{s4}, {s6}]", c[0]);
}

#[test]
fn refusals_name_the_variable_and_keep_the_value() {
    let m = thesis();
    let mut cs = CoSim::new(&m);
    let mass = CoSim::variables(&m)
        .into_iter()
        .find(|v| v.name == "core.mass")
        .unwrap();
    let before = cs.get_real(mass.vr).unwrap();
    let e = cs.set_real(mass.vr, -5.0).unwrap_err().to_string();
    assert!(e.starts_with("core.mass:") && e.contains("outside"), "{e}");
    assert_eq!(cs.get_real(mass.vr).unwrap(), before);
    let e = cs.set_real(vr::HEAVE, f64::NAN).unwrap_err().to_string();
    assert!(e.contains("heave_m") && e.contains("not a finite"), "{e}");
    assert!(
        cs.set_real(vr::CHANNEL0, 1.0)
            .unwrap_err()
            .to_string()
            .contains("an output")
    );
    assert!(cs.set_integer(vr::INPUT_MODE, 7).is_err());
    assert!(matches!(cs.get_real(99_999), Err(CoSimError::UnknownVariable { .. })));
    assert!(cs.do_step(0.0, 0.002).is_err(), "a step before initialisation");
    cs.initialize(0.0).unwrap();
    let e = cs.set_real(mass.vr, 200.0).unwrap_err().to_string();
    assert!(e.contains("before initialisation"), "{e}");
    assert!(
        cs.do_step(1.0, 0.002)
            .unwrap_err()
            .to_string()
            .contains("instance is at t = 0")
    );
    assert!(cs.do_step(0.0, -1.0).is_err());
    cs.do_step(0.0, 0.002).unwrap();
}

#[test]
fn a_diverging_plant_fails_until_a_reset_and_runs_after_it() {
    let m = thesis();
    let mut cs = CoSim::new(&m);
    cs.initialize(0.0).unwrap();
    // 1e12 N on the rack: the state leaves the finite numbers.
    cs.set_real(vr::RACK, 1e300).unwrap();
    let mut t = 0.0;
    let mut failed = None;
    for _ in 0..1000 {
        if let Err(e) = cs.do_step(t, 0.01) {
            failed = Some(e);
            break;
        }
        t += 0.01;
    }
    let e = failed.expect("the plant must diverge");
    assert!(e.to_string().contains("diverged"), "{e}");
    assert!(cs.do_step(t, 0.01).is_err(), "stays failed");
    cs.reset();
    assert!(!cs.is_running());
    cs.initialize(0.0).unwrap();
    cs.do_step(0.0, 0.01).unwrap();
    assert!(cs.outputs().0.iter().all(|x| x.is_finite()));
}

#[test]
fn torque_setpoint_mode_runs_the_drive() {
    let m = thesis();
    let mut cs = CoSim::new(&m);
    cs.set_integer(vr::INPUT_MODE, 1).unwrap();
    cs.initialize(0.0).unwrap();
    // 0.2 Nm at the motor lifts the block: the stroke extends, the rack force is the drive's.
    cs.set_real(vr::TORQUE_SP, 0.2).unwrap();
    let s0 = cs.outputs().0[0];
    let mut t = 0.0;
    for _ in 0..200 {
        cs.do_step(t, 0.005).unwrap();
        t += 0.005;
    }
    let (ch, truth) = cs.outputs();
    assert!(ch[0] > s0, "stroke {} from {s0}", ch[0]);
    assert!(truth[11] > 100.0, "drive force {}", truth[11]);
}

#[test]
fn the_description_lists_every_variable_once_with_its_unit() {
    let m = Model::load(&root().join("scenes/models/thesis.toml")).unwrap();
    let text = std::fs::read_to_string(root().join("scenes/models/thesis.toml")).unwrap();
    let xml = describe::model_description(&m, &text);
    let vars = CoSim::variables(&m);
    for v in &vars {
        assert_eq!(xml.matches(&format!("name=\"{}\"", v.name)).count(), 1, "{}", v.name);
    }
    let mut refs: Vec<(String, u32)> = vars.iter().map(|v| (format!("{:?}", v.ty), v.vr)).collect();
    refs.sort();
    refs.dedup();
    assert_eq!(refs.len(), vars.len(), "value references unique per type");
    assert!(xml.contains("name=\"pt001_air_bar\"") && xml.contains("unit=\"bar\""));
    assert_eq!(describe::guid(&text), describe::guid(&text));
    assert_ne!(describe::guid(&text), describe::guid(&(text.clone() + " ")));
}

/// Steps `cs` (initialised at 0) through `n` communication steps of 10 ms on a 0.1 m heave,
/// from step `k0`, calling `between(cs, k)` before each; the stroke and hookload after each.
fn drive(cs: &mut CoSim, k0: usize, n: usize, mut between: impl FnMut(&mut CoSim, usize)) -> Vec<[f64; 2]> {
    let h = 0.01;
    (k0..k0 + n)
        .map(|k| {
            between(cs, k);
            let t = k as f64 * h;
            cs.set_real(vr::HEAVE, 0.1 * (0.6 * t).sin()).unwrap();
            cs.set_real(vr::HEAVE_VEL, 0.06 * (0.6 * t).cos()).unwrap();
            cs.do_step(t, h).unwrap();
            let (ch, _) = cs.outputs();
            [ch[0], ch[4]]
        })
        .collect()
}

fn var(m: &Model, name: &str) -> Variable {
    CoSim::variables(m).into_iter().find(|v| v.name == name).unwrap()
}

#[test]
fn effect_and_custom_parameters_are_tunable_the_core_fixed() {
    let m = thesis();
    let vars = CoSim::variables(&m);
    let tunable: Vec<&str> = vars
        .iter()
        .filter(|v| v.causality == Causality::TunableParameter)
        .map(|v| v.name.as_str())
        .collect();
    assert!(
        tunable.contains(&"lugre.fc") && tunable.contains(&"orifice.ko"),
        "{tunable:?}"
    );
    assert!(
        tunable
            .iter()
            .all(|n| !n.starts_with("core.") && !n.starts_with("equalizer."))
    );
    for n in ["core.mass", "equalizer.area", "setup.air_pressure", "internal_step"] {
        assert_eq!(var(&m, n).causality, Causality::Parameter, "{n}");
    }
    let xml = describe::model_description(&m, &m.to_toml());
    assert!(xml.contains("name=\"lugre.fc\"") && xml.contains("variability=\"tunable\""));
}

#[test]
fn a_tunable_parameter_set_to_its_own_value_changes_nothing() {
    // Plant::retune keeps the whole state: the same value again is the same run, to the bit.
    let m = thesis();
    let fc = var(&m, "lugre.fc");
    let mut a = CoSim::new(&m);
    let mut b = CoSim::new(&m);
    a.initialize(0.0).unwrap();
    b.initialize(0.0).unwrap();
    let v = a.get_real(fc.vr).unwrap();
    let ya = drive(&mut a, 0, 300, |cs, k| {
        if k % 50 == 25 {
            cs.set_real(fc.vr, v).unwrap();
        }
    });
    let yb = drive(&mut b, 0, 300, |_, _| {});
    assert_eq!(ya, yb);
}

#[test]
fn a_tunable_parameter_changed_between_steps_acts_from_there_on() {
    let m = thesis();
    let fc = var(&m, "lugre.fc");
    let mut base = CoSim::new(&m);
    let mut changed = CoSim::new(&m);
    base.initialize(0.0).unwrap();
    changed.initialize(0.0).unwrap();
    let v = base.get_real(fc.vr).unwrap();
    let yb = drive(&mut base, 0, 400, |_, _| {});
    let yc = drive(&mut changed, 0, 400, |cs, k| {
        if k == 200 {
            cs.set_real(fc.vr, 3.0 * v).unwrap();
        }
    });
    assert_eq!(yb[..200], yc[..200], "no effect before the change");
    assert_eq!(changed.get_real(fc.vr).unwrap(), 3.0 * v);
    assert_eq!(
        changed.model().get(changed.model().param_ref("lugre.fc").unwrap()),
        Some(3.0 * v)
    );
    // The stroke is continuous across the change and leaves the old run after it.
    let jump = (yc[200][0] - yb[200][0]).abs();
    let apart = yb[200..]
        .iter()
        .zip(&yc[200..])
        .map(|(a, b)| (a[0] - b[0]).abs())
        .fold(0.0, f64::max);
    assert!(apart > 1e-5 && jump < apart, "{jump} {apart}");
    // A value out of bounds between steps: refused, the old one kept, the run goes on.
    let e = changed.set_real(fc.vr, -1.0).unwrap_err().to_string();
    assert!(e.starts_with("lugre.fc:") && e.contains("outside"), "{e}");
    assert_eq!(changed.get_real(fc.vr).unwrap(), 3.0 * v);
    drive(&mut changed, 400, 10, |_, _| {});
    // A reset takes the model file's value back.
    changed.reset();
    assert_eq!(changed.get_real(fc.vr).unwrap(), v);
}

#[test]
fn retune_refuses_a_model_with_other_effects() {
    let m = thesis();
    let mut p = Plant::new(&m, &RigSetup::default(), REPLAY_STEP_S);
    let mut other = m.clone();
    other.remove_effect(crate::sim::effects::EffectId::Lugre);
    let e = p.retune(&other).unwrap_err();
    assert_eq!(
        e,
        crate::sim::plant::RetuneError::EffectMissing {
            effect: crate::sim::effects::EffectId::Lugre
        }
    );
    assert!(e.to_string().contains("lugre"), "{e}");
    assert!(p.retune(&m).is_ok());
}
