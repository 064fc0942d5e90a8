//! Diagnosis on logs made with crowntwin's own plant: every effect of the
//! vocabulary hidden in turn, irregular seas, and logs where nothing is missing.
//!
//! The truth is the thesis model plus the hidden effect at a level the rig could have; the
//! logs go through the full sensor chain (MRU, 14-bit inputs, noise, PLC Log sampling) and
//! the drive in follow mode, as the rig's logs do.

mod common;
use common::{Timeline, diagnose_options, make_log, root};
use crowntwin::identify::bench::describe_work;
use crowntwin::identify::diagnose::diagnose_with;
use crowntwin::identify::replay::Experiment;
use crowntwin::sim::effects::EffectId;
use crowntwin::sim::model::{Model, ParamRef};

fn set(m: &mut Model, name: &str, v: f64) {
    m.set(ParamRef::parse(name).unwrap(), v).unwrap();
}

fn thesis() -> Model {
    Model::load(&root().join("scenes/models/thesis.toml")).unwrap()
}

/// The truth for a hidden effect, and the start (truth minus the effect).
pub fn case(hidden: EffectId) -> (Model, Vec<EffectId>) {
    let mut truth = thesis();
    match hidden {
        EffectId::CoulombFriction | EffectId::Stribeck => {
            truth.remove_effect(EffectId::Lugre);
            truth.add_effect(EffectId::CoulombFriction).unwrap();
            set(&mut truth, "coulomb_friction.fc", 260.0);
            if hidden == EffectId::Stribeck {
                truth.add_effect(EffectId::Stribeck).unwrap();
                set(&mut truth, "stribeck.excess", 150.0);
                set(&mut truth, "stribeck.vl", 0.004);
            }
        }
        EffectId::PressureFriction => {
            truth.add_effect(hidden).unwrap();
            set(&mut truth, "pressure_friction.kp", 3e-4);
            set(&mut truth, "lugre.fc", 80.0);
            set(&mut truth, "lugre.fs", 110.0);
        }
        EffectId::AccumulatorFriction => {
            truth.add_effect(hidden).unwrap();
            set(&mut truth, "accumulator_friction.dp", 4000.0);
        }
        EffectId::GasHeatTransfer => {
            truth.add_effect(hidden).unwrap();
            set(&mut truth, "gas_heat_transfer.tau", 15.0);
        }
        EffectId::StringCompliance => {
            // The rubber hose (§7.2): on the steel rod a missing compliance is a few newtons of
            // ringing, below what the 15 ms log resolves of the drive's inertial reaction.
            set(&mut truth, "string_compliance.stiffness", 8e4);
            set(&mut truth, "string_compliance.damping", 900.0);
        }
        EffectId::FrictionDrift => {
            truth.add_effect(hidden).unwrap();
            set(&mut truth, "friction_drift.rate", -0.4);
        }
        _ => {}
    }
    let start: Vec<EffectId> = truth.effect_ids().into_iter().filter(|&e| e != hidden).collect();
    (truth, start)
}

/// What one case gave: the verdict and the row of the sweep's table.
struct Outcome {
    missing: Vec<EffectId>,
    before: f64,
    after: f64,
    row: String,
}

fn run_case(hidden: Option<EffectId>, waves: &[(&str, f64, f64)]) -> Outcome {
    let (truth, start) = match hidden {
        Some(h) => case(h),
        None => (thesis(), thesis().effect_ids()),
    };
    let exps: Vec<Experiment> = waves
        .iter()
        .enumerate()
        .map(|(i, (w, bar, secs))| Experiment::from_log(&make_log(&truth, w, *bar, *secs, 11 + i as u64)).unwrap())
        .collect();
    let opts = diagnose_options();
    let timeline = Timeline::new();
    let d = diagnose_with(&exps, &start, &|m| timeline.mark(m), &opts).unwrap();
    let phases = timeline.phases();
    let work = opts.work.snapshot();
    // Hidden physics of the vocabulary, or none: no alarm of physics nobody coded.
    let u = d.verdict.unexplained.as_ref().expect("discovery runs by default");
    assert!(!u.significant, "false alarm: {} {:?}", u.signature, u.proposal);
    let (before, after) = (
        d.baseline.heldout_rms["wt002_hook_N"],
        d.verdict.final_heldout_rms["wt002_hook_N"],
    );
    eprintln!(
        "hidden {:?}: missing {:?}; hookload held-out {before:.1} -> {after:.1} N; candidates {:?}; {:.1} s; {}",
        hidden,
        d.verdict.missing,
        d.candidates
            .iter()
            .map(|c| (
                c.effect.as_str(),
                (c.gain * 1000.0).round() / 10.0,
                (c.t_stat * 10.0).round() / 10.0
            ))
            .collect::<Vec<_>>(),
        d.wall_seconds,
        describe_work(&work)
    );
    let row = format!(
        "| {} | {:.1} | {:.1} / {:.1} / {:.1} | {} | {} / {} | {before:.2} → {after:.2} N |",
        hidden.map_or("(nothing)", |h| h.as_str()),
        d.wall_seconds,
        phases.start_s,
        phases.rounds_s,
        phases.discover_s,
        d.verdict
            .missing
            .iter()
            .map(|e| e.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        u.structured,
        u.significant,
    );
    Outcome {
        missing: d.verdict.missing,
        before,
        after,
        row,
    }
}

const W2: &str = "kind = 'wave2'";
const W3: &str = "kind = 'wave3'";
const SEA: &str = "kind = 'jonswap'\nhs_full_m = 1.6\ntp_s = 11.0\nseed = 4";

/// Every effect hidden in turn and nothing hidden, each found as itself (in CI since the fit's box
/// trust region made the three seal laws come out as themselves; `cargo test --release --test
/// diagnose_synthetic -- --nocapture sweep` prints a table of each case's wall time, its phases
/// and its verdict; `SWEEP=orifice,nothing` runs a subset, `SWEEP_S=300` makes every log that
/// long — the diagnosis time is measured on logs of 120–300 s).
#[test]
fn sweep_every_effect() {
    let secs: Option<f64> = std::env::var("SWEEP_S").ok().and_then(|s| s.parse().ok());
    let long = |waves: Vec<(&'static str, f64, f64)>| -> Vec<(&'static str, f64, f64)> {
        waves
            .into_iter()
            .map(|(w, bar, s)| (w, bar, secs.unwrap_or(s)))
            .collect()
    };
    let mut failures = Vec::new();
    let mut rows = Vec::new();
    let only: Vec<String> = std::env::var("SWEEP")
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_default();
    for hidden in EffectId::ALL
        .into_iter()
        .filter(|e| only.is_empty() || only.iter().any(|o| o == e.as_str()))
    {
        let waves: Vec<(&str, f64, f64)> = if hidden == EffectId::PressureFriction {
            vec![(W2, 4.0, 120.0), (W2, 8.0, 120.0)]
        } else {
            vec![(W2, 6.0, 120.0), (SEA, 7.0, 150.0)]
        };
        let o = run_case(Some(hidden), &long(waves));
        rows.push(o.row);
        if o.missing.first() != Some(&hidden) {
            failures.push((hidden, o.missing));
        }
    }
    if only.is_empty() || only.iter().any(|o| o == "nothing") {
        let o = run_case(None, &long(vec![(W2, 6.0, 120.0), (SEA, 7.0, 150.0)]));
        rows.push(o.row);
        if !o.missing.is_empty() {
            failures.push((EffectId::Lugre, o.missing));
        }
    }
    eprintln!(
        "\n| hidden | wall s | start / rounds / discovery s | missing | structured / significant | held-out hookload |\n|---|---|---|---|---|---|\n{}",
        rows.join("\n")
    );
    assert!(failures.is_empty(), "{failures:?}");
}

/// Nothing missing: the verdict must be empty.
#[test]
fn nothing_missing_gives_an_empty_verdict() {
    let missing = run_case(None, &[(W2, 6.0, 90.0), (W3, 7.0, 120.0)]).missing;
    assert!(missing.is_empty(), "{missing:?}");
}

/// A hidden orifice on an irregular sea: found, and the error falls.
#[test]
fn hidden_orifice_on_an_irregular_sea() {
    let Outcome {
        missing, before, after, ..
    } = run_case(Some(EffectId::Orifice), &[(SEA, 6.0, 120.0), (W2, 7.0, 90.0)]);
    assert_eq!(missing.first(), Some(&EffectId::Orifice), "{missing:?}");
    assert!(after < before, "{before} -> {after}");
}

/// A hidden accumulator friction shows mainly in the pressures: found.
#[test]
fn hidden_accumulator_friction_is_found_from_the_pressures() {
    let missing = run_case(
        Some(EffectId::AccumulatorFriction),
        &[(W2, 6.0, 90.0), (W3, 7.0, 120.0)],
    )
    .missing;
    assert_eq!(missing.first(), Some(&EffectId::AccumulatorFriction), "{missing:?}");
}

/// A hidden string compliance on the rubber hose (the start has a rigid string): found.
#[test]
fn hidden_string_compliance_is_found() {
    let missing = run_case(Some(EffectId::StringCompliance), &[(W2, 6.0, 90.0), (SEA, 6.0, 120.0)]).missing;
    assert_eq!(missing.first(), Some(&EffectId::StringCompliance), "{missing:?}");
}

/// Each effect's candidate start (its spec's `ident.candidate_start`), where it claims to leave
/// the base model's behaviour — neutral values, or values taken from the static seal laws it
/// replaces — does where the stroke slides: tried as the diagnosis tries it on the thesis model
/// with the static seal laws in place of lugre (less the effect itself), it moves no output of a
/// 40 s synthetic log by more than `TOL` sensor scales (RMS over the samples 1 s or more into a
/// slide at |v| ≥ 0.02 m/s), while viscous friction at its default slope in place of the
/// thesis's moves the hookload by more than four times that (the measure sees a term of the size
/// a diagnosis looks for).
///
/// Around a reversal two starts are not neutral, and this test does not hold them there: lugre's
/// bristles (σ1) damp the stick/slip ringing of the Coulomb law on the compliant string (≈ 10
/// sensor scales of hookload over the whole log, ≈ 0.1 in the slides), and the near-rigid string
/// (10⁷ N/m, 2 kN·s/m: ζ ≈ 0.02 at ≈ 34 Hz) rings after a slip where the rigid one cannot (≈ 17
/// over the whole log, ≈ 1.2 in the slides, the largest in the slides). `--nocapture` prints each
/// start's deviation over the slides and the whole log.
#[test]
fn candidate_starts_leave_the_base_prediction_where_the_stroke_slides() {
    use crowntwin::identify::diagnose::candidates_for;
    use crowntwin::identify::init::candidate_start;
    use crowntwin::identify::replay::{REPLAY_STEP_S, SENSOR_SCALE, simulate};
    use crowntwin::sim::effects::CandidateStart;
    const TOL: f64 = 2.0;
    const SLIDE_MPS: f64 = 0.02;
    const INTO_SLIDE_S: f64 = 1.0;

    let mut base = thesis();
    base.remove_effect(EffectId::Lugre);
    base.add_effect(EffectId::CoulombFriction).unwrap();
    set(&mut base, "coulomb_friction.fc", 260.0);
    base.add_effect(EffectId::Stribeck).unwrap();
    set(&mut base, "stribeck.excess", 150.0);
    set(&mut base, "stribeck.vl", 0.004);
    let exp = Experiment::from_log(&make_log(&base, W2, 6.0, 40.0, 5)).unwrap();
    let from = exp.index_at(exp.t[0] + 2.0);
    // RMS difference of two models' predictions per output in sensor scales, over the whole log
    // (after its first 2 s) and over the sliding samples of the first model.
    let deviation = |a: &Model, b: &Model| -> ([f64; 5], [f64; 5]) {
        let (pa, pb) = (
            simulate(a, &exp, usize::MAX, REPLAY_STEP_S),
            simulate(b, &exp, usize::MAX, REPLAY_STEP_S),
        );
        assert!(!pa.diverged && !pb.diverged);
        let n = pa.len.min(pb.len);
        let mut slow_at = exp.t[0];
        let mut sliding = Vec::new();
        for i in 0..n {
            if pa.stroke_rate[i].abs() < SLIDE_MPS {
                slow_at = exp.t[i];
            }
            if i >= from && exp.t[i] - slow_at >= INTO_SLIDE_S {
                sliding.push(i);
            }
        }
        assert!(sliding.len() * 3 > n, "{} sliding samples of {n}", sliding.len());
        let rms = |ix: &mut dyn Iterator<Item = usize>, k: usize| {
            let (ss, c) = ix.fold((0.0, 0usize), |(ss, c), i| {
                (ss + ((pa.out[k][i] - pb.out[k][i]) / SENSOR_SCALE[k]).powi(2), c + 1)
            });
            (ss / c as f64).sqrt()
        };
        (
            std::array::from_fn(|k| rms(&mut (from..n), k)),
            std::array::from_fn(|k| rms(&mut sliding.iter().copied(), k)),
        )
    };

    let mut tried = Vec::new();
    for e in EffectId::ALL {
        if !matches!(
            e.spec().ident.candidate_start,
            CandidateStart::Neutral(_) | CandidateStart::FromBase(_)
        ) {
            continue;
        }
        let mut b = base.clone();
        b.remove_effect(e);
        let (_, replaces) = candidates_for(&b)
            .into_iter()
            .find(|c| c.0 == e)
            .unwrap_or_else(|| panic!("{e} is not offered to a model without it"));
        let mut m = b.clone();
        for r in &replaces {
            m.remove_effect(*r);
        }
        m.add_effect(e).unwrap();
        candidate_start(&mut m, &b, e, std::slice::from_ref(&exp));
        let (whole, sliding) = deviation(&b, &m);
        eprintln!("{e} (replacing {replaces:?}): sliding {sliding:.3?}, whole log {whole:.3?} sensor scales");
        assert!(
            sliding.iter().all(|&x| x < TOL),
            "{e}'s candidate start moves the sliding prediction by {sliding:.3?} sensor scales"
        );
        tried.push(e);
    }
    assert!(tried.contains(&EffectId::Lugre) && tried.len() >= 8, "{tried:?}");

    let mut viscous = base.clone();
    viscous.remove_effect(EffectId::ViscousFriction);
    let mut with_default = viscous.clone();
    with_default.add_effect(EffectId::ViscousFriction).unwrap();
    let (_, sliding) = deviation(&viscous, &with_default);
    eprintln!("viscous_friction at its default slope: sliding {sliding:.3?}");
    assert!(
        sliding[0] > 4.0 * TOL,
        "viscous friction at its default slope: {sliding:.3?}"
    );
}
