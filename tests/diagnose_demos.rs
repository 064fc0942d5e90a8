//! Proof on the published demos: the named effect ranks first and the
//! held-out hookload RMS falls by at least 40 % once it is added. Nothing here reads the
//! answer from a file or folder name or the logs' metadata: the logs are only data.

mod common;
use common::{Timeline, diagnose_options, shared_data};
use crowntwin::identify::bench::describe_work;
use crowntwin::identify::diagnose::diagnose_with;
use crowntwin::identify::load_experiments;
use crowntwin::sim::effects::{EffectId, parse_list};

fn check(folder: &str, start: &str, expected: EffectId) {
    let dir = shared_data().join("diagnosis").join(folder);
    let mut logs: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    logs.sort();
    let exps = load_experiments(&logs).unwrap();
    let opts = diagnose_options();
    let timeline = Timeline::new();
    let d = diagnose_with(&exps, &parse_list(start).unwrap(), &|m| timeline.mark(m), &opts).unwrap();
    let phases = timeline.phases();
    let work = opts.work.snapshot();
    assert_eq!(
        d.candidates[0].effect,
        expected,
        "ranking: {:?}",
        d.candidates.iter().map(|c| c.effect).collect::<Vec<_>>()
    );
    assert_eq!(
        d.verdict.missing.first(),
        Some(&expected),
        "verdict {:?}",
        d.verdict.missing
    );
    // The missing physics is in the vocabulary: no alarm of physics nobody coded.
    let u = d.verdict.unexplained.as_ref().expect("discovery runs by default");
    assert!(!u.significant, "false alarm: {} {:?}", u.signature, u.proposal);
    let before = d.baseline.heldout_rms["wt002_hook_N"];
    // Once it is added: the refitted model of the next round (or the final one).
    let after = d.rounds.get(1).map_or(
        d.verdict.final_heldout_rms["wt002_hook_N"],
        |r| r.heldout_rms["wt002_hook_N"],
    );
    assert!(
        after <= 0.6 * before,
        "held-out hookload RMS {before:.1} N -> {after:.1} N"
    );
    eprintln!(
        "{folder}: {expected} first; hookload held-out {before:.1} -> {after:.1} N; verdict {:?}; unexplained structured {} significant {}; {:.1} s (start {:.1}, rounds {:.1}, discovery {:.1}); {}",
        d.verdict.missing,
        u.structured,
        u.significant,
        d.wall_seconds,
        phases.start_s,
        phases.rounds_s,
        phases.discover_s,
        describe_work(&work)
    );
}

#[test]
fn demo_hysteresis_finds_lugre() {
    check(
        "demo_hysteresis",
        "coulomb_friction,viscous_friction,orifice,equalizer,string_compliance",
        EffectId::Lugre,
    );
}

#[test]
fn demo_pressure_friction_finds_pressure_friction() {
    check(
        "demo_pressure_friction",
        "lugre,viscous_friction,orifice,equalizer,string_compliance",
        EffectId::PressureFriction,
    );
}
