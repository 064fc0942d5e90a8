//! `crowntwin compare` and the HTML reports: the CLI on a rig log,
//! its JSON, its report, its errors; the diagnosis report from a hand-made diagnosis.

use crowntwin::identify::diagnose::{Baseline, Candidate, Diagnosis, Evidence, Round, SignatureMetric, Verdict};
use crowntwin::identify::fit::{Estimate, FitResult};
use crowntwin::identify::load_experiments;
use crowntwin::identify::replay::Experiment;
use crowntwin::identify::report::{compare_report, diagnosis_models, diagnosis_report};
use crowntwin::identify::usecase::replay_for_report;
use crowntwin::sim::effects::EffectId;
use crowntwin::sim::model::Model;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data");
const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/models/thesis.toml");

fn log() -> PathBuf {
    Path::new(DATA).join("rig/april/passive_wave1_6bar.csv")
}

fn compare(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crowntwin"))
        .arg("compare")
        .args(args)
        .output()
        .unwrap()
}

/// Every `<img src="...">` of a report exists beside it and is a PNG.
fn check_images(html_path: &Path) -> usize {
    let html = std::fs::read_to_string(html_path).unwrap();
    let dir = html_path.parent().unwrap();
    let mut n = 0;
    for part in html.split("<img src=\"").skip(1) {
        let src = &part[..part.find('"').unwrap()];
        assert!(
            !src.contains('/') && src.ends_with(".png"),
            "relative PNG beside the report: {src}"
        );
        let bytes = std::fs::read(dir.join(src)).unwrap_or_else(|e| panic!("{src}: {e}"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{src} is a PNG");
        assert!(bytes.len() > 5_000, "{src} has a figure in it");
        n += 1;
    }
    assert!(
        html.starts_with("<!doctype html>") && html.contains("<style>"),
        "self-contained, inline CSS"
    );
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no network references"
    );
    n
}

#[test]
fn compare_prints_json_and_writes_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("report");
    let out = compare(&[
        log().to_str().unwrap(),
        "--model",
        MODEL,
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    assert_eq!(v["model"]["name"], "thesis");
    assert_eq!(v["model"]["effects"].as_array().unwrap().len(), 5);
    let pooled = v["metrics"]["pooled"].as_array().unwrap();
    let held = pooled.iter().find(|s| s["segment"] == "heldout").unwrap();
    let hook = &held["channels"]["wt002_hook_N"];
    let fit = hook["fit_pct"].as_f64().unwrap();
    assert!(fit > 50.0 && fit <= 100.0, "hookload fit {fit} %");
    assert!(hook["rms"].as_f64().unwrap() > 0.0);
    for ch in [
        "wt002_hook_N",
        "pt001_air_bar",
        "pt002_fluid_bar",
        "gt001_stroke_m",
        "wt003_wob_N",
    ] {
        let s = &held["channels"][ch];
        for k in ["rms", "fit_pct", "bias", "max_abs", "n"] {
            assert!(s[k].is_number(), "{ch}.{k}");
        }
    }
    let regimes = held["regimes"].as_array().unwrap();
    for kind in ["speed", "direction", "stroke", "time"] {
        assert!(regimes.iter().any(|r| r["kind"] == kind), "{kind} regimes");
    }
    let e = &v["metrics"]["experiments"][0];
    assert_eq!(e["diverged"], false);
    let ch = &e["residuals"]["channels"][0];
    assert!(ch["autocorrelation"]["band"].as_f64().unwrap() > 0.0);
    assert_eq!(ch["cross"].as_array().unwrap().len(), 4);
    assert!(!ch["spectrum"]["peaks"].as_array().unwrap().is_empty());
    // The report.
    let html = out_dir.join("report.html");
    assert!(html.exists());
    let n = check_images(&html);
    assert!(n >= 10, "{n} figures");
    let text = std::fs::read_to_string(&html).unwrap();
    assert!(text.contains("wt002_hook_N") && text.contains("fit %") && text.contains("near zero"));
    let mj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("metrics.json")).unwrap()).unwrap();
    assert!(mj["metrics"]["pooled"].is_array());
}

#[test]
fn compare_prints_a_table() {
    let out = compare(&[log().to_str().unwrap(), "--model", MODEL]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = String::from_utf8_lossy(&out.stdout);
    for want in [
        "heldout",
        "training",
        "wt002_hook_N",
        "fit %",
        "near zero",
        "stroke 0.",
        "second half",
        "ACF",
    ] {
        assert!(s.contains(want), "missing {want:?} in\n{s}");
    }
}

#[test]
fn compare_reports_bad_inputs_without_panicking() {
    let dir = tempfile::tempdir().unwrap();
    let bad_model = dir.path().join("bad.toml");
    std::fs::write(&bad_model, "[model]\nname = 'x'\neffects = ['no_such_effect']\n").unwrap();
    let bad_log = dir.path().join("bad.csv");
    std::fs::write(&bad_log, "t_s,heave_cmd_m\n0.0,abc\n").unwrap();
    let missing = dir.path().join("missing.toml");
    let good_log = log();
    let good = good_log.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec![good, "--model", missing.to_str().unwrap()], "missing.toml"),
        (vec![good, "--model", bad_model.to_str().unwrap()], "bad.toml"),
        (vec![bad_log.to_str().unwrap(), "--model", MODEL], "bad.csv"),
        (vec!["/nonexistent/log.csv", "--model", MODEL], "log.csv"),
    ];
    for (args, names) in cases {
        let out = compare(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(err.contains("error") && err.contains(names), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// The first `secs` seconds of the log (keeps the report tests fast).
fn short_experiment(secs: f64) -> Experiment {
    let mut e = load_experiments(&[log()]).unwrap().remove(0);
    let n = e.index_at(e.t[0] + secs);
    e.t.truncate(n);
    e.heave.truncate(n);
    e.rack.truncate(n);
    for m in e.measured.iter_mut().flatten() {
        m.truncate(n);
    }
    e
}

fn rms(h: f64) -> BTreeMap<String, f64> {
    [
        ("wt002_hook_N", h),
        ("pt001_air_bar", 0.003),
        ("pt002_fluid_bar", 0.014),
        ("gt001_stroke_m", 6e-5),
        ("wt003_wob_N", h),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

fn candidate(effect: EffectId, h: f64, significant: bool) -> Candidate {
    Candidate {
        effect,
        replaces: if effect == EffectId::Lugre {
            vec![EffectId::CoulombFriction]
        } else {
            vec![]
        },
        heldout_rms: rms(h),
        heldout_cost: h,
        gain: 0.5,
        channel_gain: 0.4,
        t_stat: if significant { 6.0 } else { 0.5 },
        significant,
        params: [("lugre.sigma0".to_string(), 1.5e6)].into_iter().collect(),
    }
}

#[test]
fn diagnosis_report_shows_ranking_evidence_and_parameters() {
    let exps = vec![short_experiment(50.0)];
    let after = Model::load(Path::new(MODEL)).unwrap();
    let mut before = after.clone();
    before.remove_effect(EffectId::Lugre);
    before.add_effect(EffectId::CoulombFriction).unwrap();
    let start = before.effect_ids();
    let round1 = Round {
        effects: start.clone(),
        heldout_rms: rms(60.0),
        heldout_cost: 60.0,
        candidates: vec![
            candidate(EffectId::Lugre, 26.0, true),
            candidate(EffectId::GasHeatTransfer, 58.0, false),
        ],
    };
    let round2 = Round {
        effects: after.effect_ids(),
        heldout_rms: rms(26.0),
        heldout_cost: 26.0,
        candidates: vec![candidate(EffectId::FrictionDrift, 25.9, false)],
    };
    let d = Diagnosis {
        start_effects: start,
        baseline: Baseline {
            heldout_rms: rms(60.0),
            heldout_cost: 60.0,
        },
        candidates: round1.candidates.clone(),
        rounds: vec![round1, round2],
        evidence: vec![Evidence {
            effect: EffectId::Lugre,
            signature: EffectId::Lugre.spec().signature.to_string(),
            metrics: vec![SignatureMetric {
                name: "hookload residual near reversal (|v| < 2 cm/s), RMS N".into(),
                before: 80.0,
                after: 30.0,
                removed: 0.6,
            }],
        }],
        verdict: Verdict {
            missing: vec![EffectId::Lugre],
            final_effects: after.effect_ids(),
            final_heldout_rms: rms(26.0),
            final_heldout_cost: 26.0,
            unexplained: None,
            power: crowntwin::identify::evidence::Power::of(&[1.0, 1.1, 0.9, 1.0, 1.05], &rms(26.0)),
        },
        final_fit: FitResult {
            model: after.clone(),
            estimates: vec![
                Estimate {
                    name: "core.mass".into(),
                    value: 220.0,
                    std_err: 0.5,
                    unit: "kg".into(),
                    at_bound: false,
                },
                Estimate {
                    name: "lugre.fc".into(),
                    value: 265.0,
                    std_err: 3.0,
                    unit: "N".into(),
                    at_bound: false,
                },
                Estimate {
                    name: "lugre.fs".into(),
                    value: 295.0,
                    std_err: 200.0,
                    unit: "N".into(),
                    at_bound: true,
                },
            ],
            correlation: vec![vec![1.0, 0.1, 0.2], vec![0.1, 1.0, 0.97], vec![0.2, 0.97, 1.0]],
            train_cost: 1.5,
            iterations: 7,
            warnings: vec!["lugre.fc and lugre.fs are 0.97 correlated: the data cannot tell them apart".into()],
        },
        wall_seconds: 12.5,
        models: (before, after),
    };
    let dir = tempfile::tempdir().unwrap();
    let replays = diagnosis_models(&d)
        .into_iter()
        .map(|m| replay_for_report(m, &exps))
        .collect();
    let path = diagnosis_report(&d, &exps, replays, dir.path()).unwrap();
    let html_path = PathBuf::from(&path);
    assert!(check_images(&html_path) >= 10);
    let html = std::fs::read_to_string(&html_path).unwrap();
    for want in [
        "Candidate ranking",
        "Round 1",
        "Round 2",
        "gas_heat_transfer",
        "friction_drift",
        "replaces coulomb_friction",
        "class=\"added\"",
        "Evidence for each effect added",
        "near reversal",
        "60 %",
        "core.mass",
        "std. error",
        "class=\"hi\"",
        "cannot tell them apart",
        "before (start, fitted)",
        "after (+ lugre)",
    ] {
        assert!(html.contains(want), "report lacks {want:?}");
    }
    // Exactly the two 0.97 off-diagonal cells are highlighted.
    assert_eq!(html.matches("class=\"hi\"").count(), 2);
}

#[test]
fn compare_report_for_one_model() {
    let exps = vec![short_experiment(40.0)];
    let model = Model::load(Path::new(MODEL)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let replay = replay_for_report(&model, &exps);
    let path = compare_report(&model, &exps, replay, &dir.path().join("nested/out")).unwrap();
    assert!(path.ends_with("report.html"));
    assert!(check_images(Path::new(&path)) >= 10);
}
