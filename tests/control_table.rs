//! Tables 7.1 and 7.2 reproduced by the shipped `scenes/thesis/` scenes on the thesis model
//!: the structure the thesis found and its numbers within a stated tolerance.
//!
//! Tolerance: ±35 % of the thesis's RMS for every cell but one. The exception is feed-forward
//! alone on the steel string (thesis 99 N), where the twin gives about twice that: the MRU's heave
//! filter leads the true heave by ≈ 0.35 s at wave 2, the estimator with the seal's own presliding
//! stiffness reverses early, the stiff string turns the early reversal into a short stick and a
//! spike of ≈ +550 N at every reversal; the rig's estimator was hand-tuned against the hookload
//! (§7.2) and `crowntwin tune-ff` removes the spike (see `tuned_estimator_fixes_steel_ff`).
//! For that cell the test asks for at most 2.2× the thesis.
//!
//! The structure test runs 60 s of wave 2 (four periods after the 10 s ramp); the whole table
//! at the scenes' full length is `full_tables_7_1_and_7_2` (≈ 40 simulated minutes, a few
//! seconds of wall time).

mod control_util;
use control_util::*;
use crowntwin::headless::{TableCell, table_figure, thesis_table};

fn cells() -> Vec<TableCell> {
    thesis_table().unwrap_or_else(|e| panic!("{e}"))
}

fn cell(name: &str, secs: Option<f64>) -> f64 {
    let s = scene(&format!("scenes/thesis/{name}.toml"), secs, |_| {});
    let out = run_scene(&s);
    assert!(out.summary.alarms.is_empty(), "{name}: {:?}", out.summary.alarms);
    table_figure(&out.summary)
}

fn tolerance(scene: &str) -> (f64, f64) {
    if scene == "ff_wave2_6bar_steel" {
        (0.65, 2.2)
    } else {
        (0.65, 1.35)
    }
}

/// Table 7.1 (wave 2, 6 bar): feed-forward does most of the work; feedback alone struggles on the
/// rubber string and works on the steel one; the numbers within the tolerance.
#[test]
fn table_7_1_structure_and_numbers() {
    let names = [
        "follow_wave2_6bar_rubber",
        "fb_wave2_6bar_rubber",
        "ff_wave2_6bar_rubber",
        "ffb_wave2_6bar_rubber",
        "follow_wave2_6bar_steel",
        "fb_wave2_6bar_steel",
        "ff_wave2_6bar_steel",
        "ffb_wave2_6bar_steel",
    ];
    let v: Vec<f64> = names.iter().map(|n| cell(n, Some(60.0))).collect();
    let mut report = String::new();
    for (n, x) in names.iter().zip(&v) {
        let thesis = cells().iter().find(|c| c.scene == *n).map_or(f64::NAN, |c| c.thesis_n);
        report.push_str(&format!("{n}: {x:.0} N (thesis {thesis:.0} N)\n"));
    }
    eprintln!("{report}");
    let [pr, fbr, ffr, ffbr, ps, fbs, ffs, ffbs] = v[..] else {
        unreachable!()
    };
    // Feedback alone on rubber keeps most of the passive variation (thesis 305/403 = 0.76)...
    assert!(fbr > 0.6 * pr, "{report}");
    // ... and on steel removes most of it (thesis 104/355 = 0.29).
    assert!(fbs < 0.35 * ps, "{report}");
    // Feed-forward does most of the work of the combined controller on both strings.
    assert!((pr - ffr) > 0.6 * (pr - ffbr), "{report}");
    assert!((ps - ffs) > 0.5 * (ps - ffbs), "{report}");
    // On rubber the combination is only marginally better than feed-forward (143 vs 155 N).
    assert!(ffbr < ffr && ffbr > 0.6 * ffr, "{report}");
    // Every active mode beats passive.
    for x in [fbr, ffr, ffbr, fbs, ffs, ffbs] {
        assert!(x < 0.8 * pr.min(ps), "{report}");
    }
    for (n, x) in names.iter().zip(&v) {
        let all = cells();
        let c = all.iter().find(|c| c.scene == *n).expect("a thesis cell");
        let (lo, hi) = tolerance(n);
        assert!(
            *x >= lo * c.thesis_n && *x <= hi * c.thesis_n,
            "{n}: {x:.0} N vs thesis {} N\n{report}",
            c.thesis_n
        );
    }
}

/// Tuning the estimator on the passive run, as §7.2 did on the rig (`crowntwin tune-ff`),
/// removes the early-reversal spike of feed-forward alone on the steel string: within ±35 % of
/// the thesis's 99 N or better.
#[test]
fn tuned_estimator_fixes_steel_ff() {
    use crowntwin::control::{friction::LugreParams, tune::tune_estimator, velocity::VelocitySource};
    let passive = scene("scenes/thesis/follow_wave2_6bar_steel.toml", Some(60.0), |_| {});
    let out = run_scene(&passive);
    let t = tune_estimator(
        &out.log,
        VelocitySource::Mru,
        Default::default(),
        &LugreParams::default(),
        10.0,
    )
    .unwrap();
    assert!(t.rms_tuned_n < 0.7 * t.rms_start_n, "{t:?}");
    let s = scene("scenes/thesis/ff_wave2_6bar_steel.toml", Some(60.0), |s| {
        s.file.controller.lugre = t.params
    });
    let ff = table_figure(&run_scene(&s).summary);
    eprintln!(
        "ff steel with the tuned estimator: {ff:.0} N (thesis 99 N); tuned {:?}",
        t.params
    );
    assert!(ff < 1.35 * 99.0, "{ff}");
}

/// Table 7.2's active row (wave 1–3, 6 and 7 bar, steel, feed-forward + feedback) and Table 7.1
/// at the scenes' full length, every cell within the tolerance, no alarm anywhere.
#[test]
fn full_tables_7_1_and_7_2() {
    let mut report = String::new();
    let mut bad = Vec::new();
    for c in cells() {
        let x = cell(&c.scene, None);
        let (lo, hi) = tolerance(&c.scene);
        report.push_str(&format!(
            "Table {} {} {}: {x:.0} N (thesis {} N)\n",
            c.table, c.row, c.column, c.thesis_n
        ));
        if !(x >= lo * c.thesis_n && x <= hi * c.thesis_n) {
            bad.push(c.scene);
        }
    }
    eprintln!("{report}");
    assert!(bad.is_empty(), "outside the tolerance: {bad:?}\n{report}");
}
