//! Physics nobody coded: on logs made with crowntwin's own plant whose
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

/// All-channel held-out error over fixed sensor scales: the normalised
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

// ---- The proof set and the calibration set (tests/cases/) ----
//
// `cargo test --release --test discover -- --nocapture proof_cases` runs the cases marked `ci`
// (the normal test run) and prints their table; `PROOF=all` runs every case, `PROOF=others` the
// rest, `PROOF=f1,s3` those whose names start so. `calibration_logs` does the same for the
// calibration set (`CALIBRATION=...`). docs/discovery-proof.md has the figures.

mod proof_cases;
use proof_cases::{CalibrationSet, calibration_sets, describe_logs, discovery_cases, owned};

/// The diagnosis of a set of logs from a list of effects, as `crowntwin diagnose --effects`.
fn diagnose_effects(exps: &[Experiment], start: &[EffectId], label: &str) -> Diagnosis {
    let timeline = Timeline::new();
    let d = crowntwin::identify::diagnose::diagnose_with(exps, start, &|m| timeline.mark(m), &diagnose_options())
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let p = timeline.phases();
    let secs: f64 = exps.iter().map(|e| e.t.last().unwrap_or(&0.0) - e.t[0]).sum();
    // The time of a diagnosis is printed, never asserted (it depends on the machine's load).
    eprintln!(
        "  {label}: {:.1} s for {} log(s), {secs:.0} s of logs (start {:.1} / rounds {:.1} / discovery {:.1} s)",
        d.wall_seconds,
        exps.len(),
        p.start_s,
        p.rounds_s,
        p.discover_s
    );
    d
}

/// Which of `names` (case or set names) a selection variable picks: those marked `ci` by
/// default, every one with `all`, the others with `others`, else those starting with one of its
/// comma-separated words.
fn selected(var: &str, name: &str, ci: bool) -> bool {
    match std::env::var(var) {
        Err(_) => ci,
        Ok(s) if s == "all" => true,
        Ok(s) if s == "others" => !ci,
        Ok(s) => s.split(',').any(|w| !w.is_empty() && name.starts_with(w)),
    }
}

/// What one discovery case gave, with its control's.
struct ProofOutcome {
    significant: bool,
    missing: Vec<EffectId>,
    control_significant: bool,
    control_missing: Vec<EffectId>,
    /// All-channel held-out error of the vocabulary's final model.
    before: f64,
    /// The same of the proposed model (`model_toml`; `before` without one).
    after: f64,
    /// The control's floor: its final model on the control's logs.
    floor: f64,
    proposal: String,
    /// The largest structured component of the case's and of the control's residual.
    structure: (String, String),
    wall: (f64, f64),
}

impl ProofOutcome {
    fn cut(&self) -> f64 {
        1.0 - self.after / self.before
    }
    fn of_excess(&self) -> f64 {
        (self.before - self.after) / (self.before - self.floor)
    }
    /// The bar: a cut of 30 % of the error, or of 60 % of its excess over the control's floor.
    fn cuts_enough(&self) -> bool {
        self.after <= 0.7 * self.before || (self.before > self.floor && self.of_excess() >= 0.6)
    }
}

fn proof_run(c: &proof_cases::Case) -> ProofOutcome {
    eprintln!("case {}: {} ({})", c.name, c.hidden, describe_logs(&c.logs));
    let exps = owned(&c.experiments(true));
    let d = diagnose_effects(&exps, &c.start(), &c.name);
    let u = d.verdict.unexplained.as_ref().expect("discovery runs by default");
    let before = all_channel(&d.models.1, &exps);
    let after = u
        .model_toml
        .as_ref()
        .map(|t| {
            let m = Model::parse(t, "proposal").unwrap_or_else(|e| panic!("{}: model_toml does not load: {e}", c.name));
            all_channel(&m, &exps)
        })
        .unwrap_or(before);
    let proposal = u
        .terms
        .iter()
        .map(|p| format!("{} `{}`", p.name, p.expression))
        .collect::<Vec<_>>()
        .join("; ");
    eprintln!(
        "  significant {} (structured {}), missing {:?}: {}; proposal {proposal}",
        u.significant, u.structured, d.verdict.missing, u.signature
    );
    let cexps = owned(&c.experiments(false));
    let dc = diagnose_effects(&cexps, &c.start(), &format!("{} control", c.name));
    let cu = dc.verdict.unexplained.as_ref().expect("discovery runs by default");
    let floor = all_channel(&dc.models.1, &cexps);
    let o = ProofOutcome {
        significant: u.significant,
        missing: d.verdict.missing.clone(),
        control_significant: cu.significant,
        control_missing: dc.verdict.missing.clone(),
        before,
        after,
        floor,
        proposal,
        structure: (largest_structure(u), largest_structure(cu)),
        wall: (d.wall_seconds, dc.wall_seconds),
    };
    eprintln!(
        "  all-channel held-out {before:.2} -> {after:.2} (control floor {floor:.2}): cut {:.0} %, {:.0} % of the excess; control: significant {}, missing {:?}",
        100.0 * o.cut(),
        100.0 * o.of_excess(),
        o.control_significant,
        o.control_missing
    );
    o
}

/// The largest structured component the structure test saw (t above its threshold): channel,
/// explained mean square in noise-floor² units, t. "—" when none.
fn largest_structure(u: &discover::Unexplained) -> String {
    u.structure
        .channels
        .iter()
        .flat_map(|c| c.groups.iter().map(move |g| (c.channel.as_str(), g)))
        .filter(|(_, g)| g.t > structure::T_CRIT)
        .max_by(|a, b| a.1.gain.total_cmp(&b.1.gain))
        .map_or("—".into(), |(c, g)| format!("{c} {:.2} (t {:.1})", g.gain, g.t))
}

fn names(v: &[EffectId]) -> String {
    if v.is_empty() {
        "—".into()
    } else {
        v.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ")
    }
}

/// How close to the control's floor the vocabulary's model of an absorbed case must come.
const ABSORBED_WITHIN: f64 = 1.1;

/// Each selected case: `significant`, the vocabulary effect the start lacks named (and no other),
/// and the final model cutting the all-channel held-out error by 30 %, or by 60 % of its excess
/// over the control's floor; the control (same logs without the hidden term) raises no alarm.
/// A case marked `absorbed` (a hidden term the vocabulary makes on its logs) must raise no alarm
/// and the vocabulary's model must come within 10 % of the floor.
#[test]
fn proof_cases() {
    let mut rows = Vec::new();
    let mut failures = Vec::new();
    for c in discovery_cases().iter().filter(|c| selected("PROOF", &c.name, c.ci)) {
        let o = proof_run(c);
        let want: Vec<EffectId> = c.also_missing.into_iter().collect();
        let mut why = Vec::new();
        if c.absorbed {
            // The vocabulary makes the hidden term: its model reaches the floor, and nothing
            // outside it may be proposed.
            if o.significant {
                why.push(format!("absorbed, yet significant: {}", o.proposal));
            }
            if o.before > ABSORBED_WITHIN * o.floor {
                why.push(format!(
                    "marked absorbed, yet the vocabulary leaves {:.2} over a floor of {:.2}",
                    o.before, o.floor
                ));
            }
        } else if !o.significant {
            why.push("not significant".to_string());
        }
        if o.missing != want {
            why.push(format!("missing {:?}, truth {:?}", o.missing, want));
        }
        if !c.absorbed && !o.cuts_enough() {
            why.push(format!(
                "held-out {:.2} -> {:.2} (floor {:.2})",
                o.before, o.after, o.floor
            ));
        }
        if o.control_significant || o.control_missing != want {
            why.push(format!(
                "control: significant {}, missing {:?}",
                o.control_significant, o.control_missing
            ));
        }
        rows.push(format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.2} → {:.2} ({:.2}) | {:.0} % / {:.0} % | {} / {} | {} | {:.1} / {:.1} |",
            c.name,
            c.kind,
            describe_logs(&c.logs),
            names(&want),
            o.significant,
            names(&o.missing),
            if o.proposal.is_empty() { "—" } else { &o.proposal },
            o.before,
            o.after,
            o.floor,
            100.0 * o.cut(),
            100.0 * o.of_excess(),
            o.structure.0,
            o.structure.1,
            o.control_significant,
            o.wall.0,
            o.wall.1
        ));
        if !why.is_empty() {
            failures.push(format!("{}: {}", c.name, why.join("; ")));
        }
    }
    eprintln!(
        "\n| case | kind | logs | start lacks | significant | missing | proposal | all-channel held-out before → after (control floor) | cut / of excess | largest structure case / control | control alarms | wall s case / control |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n{}",
        rows.join("\n")
    );
    assert!(failures.is_empty(), "{failures:#?}");
}

fn calibration_run(s: &CalibrationSet) -> (bool, bool, Vec<EffectId>, f64, String, String) {
    let exps = owned(&s.experiments());
    let start = proof_cases::complete_model(s.string).effect_ids();
    let d = diagnose_effects(&exps, &start, &s.name);
    let u = d.verdict.unexplained.as_ref().expect("discovery runs by default");
    eprintln!(
        "  significant {} (structured {}), missing {:?}: {}; proposal {:?}",
        u.significant,
        u.structured,
        d.verdict.missing,
        u.signature,
        u.terms
            .iter()
            .map(|p| (&p.name, &p.expression, p.gain, p.t_stat))
            .collect::<Vec<_>>()
    );
    (
        u.significant,
        u.structured,
        d.verdict.missing.clone(),
        d.wall_seconds,
        u.signature.clone(),
        largest_structure(u),
    )
}

/// Complete-model logs (`tests/cases/calibration.toml`): no alarm, nothing missing. The rate
/// of `verdict.unexplained.significant` over the selected sets is printed.
#[test]
fn calibration_logs() {
    let mut rows = Vec::new();
    let mut alarms = Vec::new();
    let sets: Vec<CalibrationSet> = calibration_sets()
        .into_iter()
        .filter(|s| selected("CALIBRATION", &s.name, s.ci))
        .collect();
    for s in &sets {
        eprintln!("calibration set {}: {}", s.name, describe_logs(&s.logs));
        let (sig, structured, missing, wall, signature, largest) = calibration_run(s);
        rows.push(format!(
            "| {} | {} | {structured} | {largest} | {sig} | {} | {wall:.1} |",
            s.name,
            describe_logs(&s.logs),
            names(&missing)
        ));
        if sig || !missing.is_empty() {
            alarms.push(format!(
                "{}: significant {sig}, missing {missing:?}: {signature}",
                s.name
            ));
        }
    }
    eprintln!(
        "\n| set | logs | structured | largest structure | significant | missing | wall s |\n|---|---|---|---|---|---|---|\n{}\nfalse alarms: {} of {}",
        rows.join("\n"),
        alarms.len(),
        sets.len()
    );
    assert!(alarms.is_empty(), "{alarms:#?}");
}

/// Every case file loads, its hidden term compiles into the truth, and the term is visible: on
/// the case's logs the control model (without it) leaves at least 1.15 times the truth's
/// all-channel held-out error. Replays only, no fit.
#[test]
fn every_case_hides_a_visible_term() {
    let cases = discovery_cases();
    assert!(cases.len() >= 12, "{} cases", cases.len());
    for kind in ["force", "flow", "sensor"] {
        assert!(cases.iter().any(|c| c.kind == kind), "no {kind} case");
    }
    let mut weak = Vec::new();
    for c in &cases {
        let exps = owned(&c.experiments(true));
        let (truth, control) = (all_channel(&c.truth(), &exps), all_channel(&c.control(), &exps));
        eprintln!("{}: truth {truth:.2}, control {control:.2}", c.name);
        if control < 1.15 * truth {
            weak.push((c.name.clone(), truth, control));
        }
    }
    assert!(weak.is_empty(), "{weak:?}");
}

// ---- A readable term from a learned shape (identify::sparse) ----

mod readable {
    use crowntwin::identify::sparse::{self, Axis, Points};
    use crowntwin::sim::effects::custom::{CustomKind, var};

    fn points_1d(state: &str, unit: &str, factor: f64, lo: f64, hi: f64, mut f: impl FnMut(f64) -> f64) -> Points {
        let n = 121;
        let z: Vec<f64> = (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect();
        Points {
            axes: vec![Axis {
                state: state.into(),
                unit: unit.into(),
                factor,
                lo,
                hi,
            }],
            spacing: vec![(hi - lo) / (n - 1) as f64],
            y: z.iter().map(|x| f(*x)).collect(),
            w: vec![1.0; n],
            z: z.iter().map(|x| vec![*x]).collect(),
            i0: (0..n).collect(),
            n0: n,
        }
    }

    /// The term compiled as a force and evaluated by the custom-effect engine at `x[k] = z`.
    fn force_at(t: &sparse::Term, k: usize, z: f64) -> f64 {
        let e = sparse::effect("readable", CustomKind::Force, "test", t).expect("the term compiles");
        let mut x = [0.0; var::N];
        x[k] = z;
        e.eval(&x)
    }

    #[test]
    fn a_damping_on_extension_only_is_a_hinge_at_zero() {
        let f = |v: f64| -1200.0 * v.max(0.0);
        let p = points_1d("v", "m/s", 1.0, -0.3, 0.3, f);
        let t = sparse::regress(&p).expect("a term");
        assert!(t.atoms.len() <= 2, "{:?}", t.atoms);
        assert!(t.atoms.iter().any(|a| a.starts_with("max(v / ")), "{:?}", t.atoms);
        assert!(t.explained > 0.999, "{} {:?}", t.explained, t.atoms);
        for v in [-0.25, -0.02, 0.05, 0.28] {
            let got = force_at(&t, var::V, v);
            assert!(
                (got - f(v)).abs() < 5.0,
                "at {v} m/s: {got} N, truth {} N ({:?})",
                f(v),
                t.atoms
            );
        }
    }

    #[test]
    fn a_friction_periodic_along_the_rod_is_a_sinusoid() {
        let f = |s: f64| 40.0 * (2.0 * std::f64::consts::PI * s / 0.12).sin();
        let p = points_1d("s", "m", 1.0, 0.2, 0.8, f);
        let t = sparse::regress(&p).expect("a term");
        assert!(t.atoms.len() <= 3, "{:?}", t.atoms);
        assert!(
            t.atoms.iter().any(|a| a.starts_with("sin(2 * pi * s / ")),
            "{:?}",
            t.atoms
        );
        assert!(t.explained > 0.95, "{} {:?}", t.explained, t.atoms);
    }

    #[test]
    fn a_valve_that_opens_above_a_pressure_is_a_hinge() {
        // A flow of 2e-10 m³/(s·Pa) above 6.1 bar, as N for the force engine's check.
        let f = |p: f64| 2e-10 * (p - 6.1e5).max(0.0) * 1e6;
        let p = points_1d("p2", "bar", 1e5, 5.5e5, 6.5e5, f);
        let t = sparse::regress(&p).expect("a term");
        assert!(t.atoms.len() <= 3, "{:?}", t.atoms);
        assert!(t.explained > 0.99, "{} {:?}", t.explained, t.atoms);
        for p2 in [5.7e5, 6.3e5, 6.45e5] {
            let got = force_at(&t, var::P2, p2);
            assert!(
                (got - f(p2)).abs() < 0.05 * 8.0,
                "at {p2} Pa: {got}, truth {} ({:?})",
                f(p2),
                t.atoms
            );
        }
    }

    /// The points of a learned table's grid (as `learned` places them: few, unevenly spaced).
    fn points_on(state: &str, unit: &str, factor: f64, grid: &[f64], f: impl Fn(f64) -> f64) -> Points {
        let n = grid.len();
        let (lo, hi) = (grid[0], grid[n - 1]);
        Points {
            axes: vec![Axis {
                state: state.into(),
                unit: unit.into(),
                factor,
                lo,
                hi,
            }],
            spacing: vec![(hi - lo) / (n - 1) as f64],
            y: grid.iter().map(|x| f(*x)).collect(),
            w: vec![1.0; n],
            z: grid.iter().map(|x| vec![*x]).collect(),
            i0: (0..n).collect(),
            n0: n,
        }
    }

    /// The stroke-rate grid of the learned f(v) over ±0.25 m/s.
    fn v_grid() -> Vec<f64> {
        [-1.0, -0.55, -0.25, -0.08, 0.0, 0.08, 0.25, 0.55, 1.0]
            .iter()
            .map(|x| x * 0.25)
            .collect()
    }

    #[test]
    fn a_one_way_damping_on_the_learned_grid_is_one_hinge() {
        let f = |v: f64| -1200.0 * v.max(0.0);
        let t = sparse::regress(&points_on("v", "m/s", 1.0, &v_grid(), f)).expect("a term");
        assert!(t.atoms.len() <= 2, "{:?}", t.atoms);
        assert!(
            t.atoms
                .iter()
                .any(|a| a.starts_with("max(v / ") || a.starts_with("abs(v / ")),
            "{:?}",
            t.atoms
        );
        for v in [-0.2, 0.1, 0.22] {
            let got = force_at(&t, var::V, v);
            assert!(
                (got - f(v)).abs() < 10.0,
                "at {v} m/s: {got} N, truth {} N ({:?})",
                f(v),
                t.atoms
            );
        }
    }

    #[test]
    fn the_even_part_of_a_one_way_damping_is_abs_v() {
        // What the table holds of −1200·max(v, 0) once the viscous friction took its odd half.
        let f = |v: f64| -600.0 * v.abs() + 40.0;
        let t = sparse::regress(&points_on("v", "m/s", 1.0, &v_grid(), f)).expect("a term");
        assert!(t.atoms.len() <= 2, "{:?}", t.atoms);
        assert!(t.atoms.iter().any(|a| a.starts_with("abs(v / ")), "{:?}", t.atoms);
        assert!(t.explained > 0.999, "{} {:?}", t.explained, t.atoms);
    }

    #[test]
    fn a_dry_friction_is_a_sign() {
        let f = |v: f64| -45.0 * (v / 0.002).tanh();
        let t = sparse::regress(&points_1d("v", "m/s", 1.0, -0.25, 0.25, f)).expect("a term");
        assert!(t.atoms.len() <= 2, "{:?}", t.atoms);
        assert!(t.atoms.iter().any(|a| a.starts_with("tanh(v / ")), "{:?}", t.atoms);
        assert!(t.explained > 0.99, "{} {:?}", t.explained, t.atoms);
    }

    #[test]
    fn a_transmitter_that_clips_is_one_hinge_on_its_map() {
        // y − x of a reading min(x, 6.25 bar) over the truth's range, on a sensor map's 9 points.
        let grid: Vec<f64> = (0..9).map(|i| 5.6e5 + 1.0e5 * i as f64 / 8.0).collect();
        let f = |x: f64| (6.25e5 - x).min(0.0);
        let t = sparse::regress(&points_on("x", "bar", 1e5, &grid, f)).expect("a term");
        assert!(t.atoms.len() <= 2, "{:?}", t.atoms);
        assert!(
            t.atoms
                .iter()
                .any(|a| a.starts_with("max((x - ") || a.starts_with("min((x - ")),
            "{:?}",
            t.atoms
        );
        assert!(t.explained > 0.99, "{} {:?}", t.explained, t.atoms);
    }

    #[test]
    fn noise_alone_gives_no_term_that_carries_it() {
        let mut s = 12345u64;
        let p = points_1d("v", "m/s", 1.0, -0.3, 0.3, |_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10.0
        });
        if let Some(t) = sparse::regress(&p) {
            assert!(t.explained < 0.5, "{} {:?}", t.explained, t.atoms);
        }
    }
}
