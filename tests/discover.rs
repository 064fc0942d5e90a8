//! Physics nobody coded (issue 10, items 2–5): on logs made with crowntwin's own plant whose
//! hidden physics is outside the vocabulary, `diagnose` says "unexplained: significant",
//! proposes a custom term and the final model with it cuts the all-channel held-out error; on
//! logs whose missing physics is in the vocabulary, or where nothing is missing, no alarm.
//!
//! The hidden terms are written differently from the proposal library's templates (tanh
//! instead of smooth_sign, other shapes and laws): the search must find a term that explains
//! the data, not recognise its own expression.

mod common;
use common::*;
use crowntwin::identify::diagnose::{DiagnoseOptions, Diagnosis};
use crowntwin::identify::discover;
use crowntwin::identify::fit::{self, FitOptions};
use crowntwin::identify::replay::Experiment;
use crowntwin::identify::structure;
use crowntwin::sim::effects::EffectId;
use crowntwin::sim::model::Model;

const W2: &str = "kind = 'wave2'";
const W3: &str = "kind = 'wave3'";
const SEA: &str = "kind = 'jonswap'\nhs_full_m = 1.6\ntp_s = 11.0\nseed = 4";

fn with_custom(base: &Model, custom: &str) -> Model {
    Model::parse(&format!("{}\n{custom}", base.to_toml()), "truth").unwrap_or_else(|e| panic!("{e}"))
}

fn exps(truth: &Model, waves: &[(&str, f64, f64)]) -> Vec<Experiment> {
    waves
        .iter()
        .enumerate()
        .map(|(i, (w, bar, secs))| Experiment::from_log(&make_log(truth, w, *bar, *secs, 21 + i as u64)).unwrap())
        .collect()
}

/// All-channel held-out error over fixed sensor scales (the measure): the normalised
/// held-out cost of `model` replayed on `exps`.
fn all_channel(model: &Model, exps: &[Experiment]) -> f64 {
    let o = FitOptions::for_model(model);
    fit::heldout_rms(exps, &fit::predict_all(model, exps, &o), &o).1.sqrt()
}

/// The identity replay's structure: the truth replayed on its own logs.
fn identity_structure(truth: &Model, exps: &[Experiment]) -> structure::Structure {
    let o = FitOptions::for_model(truth);
    let preds = fit::predict_all(truth, exps, &o);
    let names: Vec<&str> = (0..5).map(crowntwin::identify::replay::out_name).collect();
    structure::test(&discover::segments(exps, &preds, &o), &names)
}

fn run(exps: &[Experiment], start: &Model) -> Diagnosis {
    let d = crowntwin::identify::diagnose::diagnose_model(
        exps,
        start.clone(),
        &|m| eprintln!("  {m}"),
        &DiagnoseOptions::default(),
    )
    .unwrap();
    let u = d.verdict.unexplained.as_ref().unwrap();
    eprintln!(
        "missing {:?}; unexplained significant {} (structured {}): {}\n  proposal {:?}\n  tried {:?}\n  {:.0} s",
        d.verdict.missing,
        u.significant,
        u.structured,
        u.signature,
        u.terms
            .iter()
            .map(|p| (&p.name, &p.params, p.gain, p.t_stat))
            .collect::<Vec<_>>(),
        u.tried
            .iter()
            .map(|t| (t.step, &t.name, (t.screened_gain * 1e3).round() / 1e3, t.gain, t.t_stat))
            .collect::<Vec<_>>(),
        d.wall_seconds
    );
    d
}

/// What the identity replay leaves, per scene: the calibration behind "no alarm when nothing
/// is missing" (`-- --ignored --nocapture calibrate`).
#[test]
#[ignore]
fn calibrate_identity_structure() {
    let t = thesis();
    for waves in [
        vec![(W2, 6.0, 120.0), (SEA, 7.0, 150.0)],
        vec![(W2, 6.0, 90.0), (W3, 7.0, 120.0)],
    ] {
        let e = exps(&t, &waves);
        let st = identity_structure(&t, &e);
        eprintln!("significant {}: {}", st.significant, st.signature);
        for c in &st.channels {
            eprintln!(
                "  {} rms {:.2}: {:?}",
                c.channel,
                c.rms,
                c.groups
                    .iter()
                    .map(|g| (g.group, (g.t * 10.0).round() / 10.0, (g.gain * 100.0).round() / 100.0))
                    .collect::<Vec<_>>()
            );
        }
    }
}

/// A case of the proof set: a hidden term outside the vocabulary (and optionally a vocabulary
/// effect also missing from the start).
struct Case {
    name: &'static str,
    term: &'static str,
    also_missing: Option<EffectId>,
    waves: Vec<(&'static str, f64, f64)>,
}

fn proof_case(c: &Case) -> (bool, Vec<EffectId>, f64, f64) {
    let truth = with_custom(&thesis(), c.term);
    let e = exps(&truth, &c.waves);
    let mut start = thesis();
    if let Some(v) = c.also_missing {
        start.remove_effect(v);
    }
    eprintln!("case {}", c.name);
    let d = run(&e, &start);
    let u = d.verdict.unexplained.as_ref().unwrap();
    let before = all_channel(&d.models.1, &e);
    let after = u
        .model_toml
        .as_ref()
        .map(|t| all_channel(&Model::parse(t, "proposal").unwrap(), &e))
        .unwrap_or(before);
    eprintln!("  {}: all-channel held-out {before:.3} -> {after:.3}", c.name);
    (u.significant, d.verdict.missing.clone(), before, after)
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "hook load cell reads 4 % low",
            term: "[[custom]]\nname = 'wt002_cal'\nkind = 'sensor'\nchannel = 'wt002_hook_N'\nexpression = '0.96 * x'\n",
            also_missing: None,
            waves: vec![(W3, 6.0, 120.0), (SEA, 7.0, 150.0)],
        },
        Case {
            name: "PT002 offset drifting",
            term: "[[custom]]\nname = 'pt002_drift'\nkind = 'sensor'\nchannel = 'pt002_fluid_bar'\nexpression = 'x + 0.2[mbar/s] * t'\n",
            also_missing: None,
            waves: vec![(W2, 6.0, 120.0), (SEA, 7.0, 150.0)],
        },
        Case {
            name: "PT001 lags 250 ms",
            term: "[[custom]]\nname = 'pt001_slow'\nkind = 'sensor'\nchannel = 'pt001_air_bar'\nexpression = 'x'\nlag = 'tau'\n[custom.params]\ntau = '0.25 s'\n",
            also_missing: None,
            waves: vec![(W2, 6.0, 120.0), (W3, 7.0, 120.0)],
        },
        Case {
            name: "end-stop cushions",
            term: "[[custom]]\nname = 'cushions'\nkind = 'force'\nexpression = '150[N] * (exp(-(s - 0.24[m]) / 30[mm]) - exp((s - 0.76[m]) / 30[mm]))'\n",
            also_missing: None,
            waves: vec![(W2, 6.0, 120.0), (SEA, 7.0, 150.0)],
        },
        Case {
            name: "backlash in the rack drive",
            term: "[[custom]]\nname = 'backlash'\nkind = 'force'\nexpression = '-60[N] * tanh(rack / 25[N])'\n",
            also_missing: None,
            waves: vec![(W3, 6.0, 120.0), (SEA, 7.0, 150.0)],
        },
        Case {
            name: "cylinder leak",
            term: "[[custom]]\nname = 'leak'\nkind = 'flow'\nexpression = '-1e-12[m^3/(s*Pa)] * p2'\n",
            also_missing: None,
            waves: vec![(W2, 6.0, 120.0), (W3, 7.0, 120.0)],
        },
        Case {
            name: "scored rod, orifice also missing",
            term: "[[custom]]\nname = 'scored'\nkind = 'force'\nexpression = '-70[N] * tanh(v / 1.5[mm/s]) / (1 + ((s - 0.45[m]) / 25[mm])^4)'\n",
            also_missing: Some(EffectId::Orifice),
            // A drag on 5 cm of the stroke shows in few of the held-out 5 s blocks, so the
            // block test's power grows with the number of blocks only: on 270 or 300 s of logs
            // t was 2.9–3.0 (just short of 3); two logs of 300 s.
            waves: vec![(SEA, 6.0, 300.0), (W2, 7.0, 300.0)],
        },
    ]
}

/// The proof set, every case (`-- --ignored --nocapture proof_set`).
#[test]
#[ignore]
fn proof_set() {
    let mut failures = Vec::new();
    let only = std::env::var("CASES").unwrap_or_default();
    for c in cases()
        .into_iter()
        .filter(|c| only.is_empty() || only.split(',').any(|o| c.name.contains(o)))
    {
        let (sig, missing, before, after) = proof_case(&c);
        let ok = sig && after <= 0.7 * before && c.also_missing.is_none_or(|v| missing.contains(&v));
        if !ok {
            failures.push((c.name, sig, missing, before, after));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

fn check(name: &str) {
    let c = cases().into_iter().find(|c| c.name == name).unwrap();
    let (sig, missing, before, after) = proof_case(&c);
    assert!(sig, "{name}: no significant unexplained structure");
    assert!(
        after <= 0.7 * before,
        "{name}: all-channel held-out {before} -> {after}"
    );
    if let Some(v) = c.also_missing {
        assert!(missing.contains(&v), "{name}: {missing:?}");
    }
}

/// A sensor term nobody coded (WT002 reads 4 % low) on a regular and an irregular sea:
/// unexplained, a gain proposed, and the final model cuts the all-channel error by ≥ 30 %.
#[test]
fn a_load_cell_gain_nobody_coded_is_proposed() {
    check("hook load cell reads 4 % low");
}

/// A force nobody coded (end-stop cushions, exponential) on a regular and an irregular sea.
#[test]
fn end_stop_cushions_nobody_coded_are_proposed() {
    check("end-stop cushions");
}

/// `diagnose` starts from a model file that already has the term (at the data sheet's value,
/// gain 0): it fits the term with the model, and nothing is left unexplained.
#[test]
fn a_start_model_with_the_custom_term_explains_the_data() {
    let truth = with_custom(
        &thesis(),
        "[[custom]]\nname = 'wt002_cal'\nkind = 'sensor'\nchannel = 'wt002_hook_N'\nexpression = '0.96 * x'\n",
    );
    let e = exps(&truth, &[(W3, 6.0, 120.0), (SEA, 7.0, 120.0)]);
    let start = with_custom(
        &thesis(),
        "[[custom]]\nname = 'hook_gain'\nkind = 'sensor'\nchannel = 'wt002_hook_N'\nexpression = 'x * (1 + k)'\n[custom.params]\nk = { value = 0, unit = '1', min = -0.2, max = 0.2 }\n",
    );
    let d = run(&e, &start);
    let k = d.models.1.custom[0].params[0].value;
    assert!((k + 0.04).abs() < 0.004, "fitted gain {k}");
    assert!(!d.verdict.unexplained.as_ref().unwrap().significant);
    assert!(
        d.final_fit
            .estimates
            .iter()
            .any(|x| x.name == "hook_gain.k" && x.std_err > 0.0)
    );
    // The JSON carries the verdict's unexplained object.
    let j = serde_json::to_value(&d).unwrap();
    assert_eq!(j["verdict"]["unexplained"]["significant"], serde_json::json!(false));
}
