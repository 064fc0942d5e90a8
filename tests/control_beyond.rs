//! The controllers beyond the thesis on the richer plant
//! (`scenes/models/rich_plant.toml`: effects the controllers' design model lacks, friction
//! levels off their assumptions, §4.4), from the shipped `scenes/beyond/` files.
//!
//! Short tests: the scenes on 60 s of wave 2 (full amplitude after the 10 s ramp), RMS about the
//! setpoint from 25 s (after the engagement). The design goal on wave 3 at full length is
//! `wave3_goal_on_the_richer_plant` (ignored by default; run it with `--release -- --ignored`).

mod control_util;
use control_util::*;
use crowntwin::scene::WaveSection;

fn beyond(controller: &str, string: &str, wave2_secs: Option<f64>) -> crowntwin::headless::RunOutput {
    let s = scene(
        &format!("scenes/beyond/{controller}_wave3_6bar_{string}.toml"),
        wave2_secs,
        |s| {
            if wave2_secs.is_some() {
                s.file.wave = WaveSection::Wave2 { ramp_s: 10.0 };
                s.wave = crowntwin::sim::waves::Wave::Wave2;
            }
        },
    );
    run_scene(&s)
}

/// Nonlinear MPC: within the design goal's 20 N on both strings, many times better than the thesis's
/// PLC on the same plant.
#[test]
fn mpc_on_the_richer_plant() {
    for string in ["steel", "rubber"] {
        let mpc = beyond("mpc", string, Some(60.0));
        let thesis = beyond("ffb", string, Some(60.0));
        assert!(mpc.alarms.is_empty() && thesis.alarms.is_empty());
        let (a, b) = (
            hook_rms(&mpc, 25.0, Some(1860.0)),
            hook_rms(&thesis, 25.0, Some(1860.0)),
        );
        eprintln!("{string}: mpc {a:.1} N, thesis PLC {b:.1} N");
        assert!(a <= 20.0, "{string}: {a}");
        assert!(a < 0.3 * b, "{string}: {a} vs {b}");
    }
}

/// Adaptive friction feed-forward started 200 N above the plant's friction (an April tuning a
/// month later, §7.2): it re-learns the level and stays within 20 N on steel; the same
/// estimator without adaptation is several times worse, most of all on the soft string where
/// feedback cannot help.
#[test]
fn adaptive_feed_forward_needs_no_retuning() {
    for (string, goal) in [("steel", 20.0), ("rubber", 60.0)] {
        let ad = beyond("adaptive", string, Some(60.0));
        let s = scene(
            &format!("scenes/beyond/adaptive_wave3_6bar_{string}.toml"),
            Some(60.0),
            |s| {
                s.file.wave = WaveSection::Wave2 { ramp_s: 10.0 };
                s.wave = crowntwin::sim::waves::Wave::Wave2;
                s.file.controller.mode = crowntwin::control::Mode::Ffb;
                s.file.controller.feed_forward = Some(crowntwin::control::friction::FeedForwardKind::Lugre);
            },
        );
        let fixed = run_scene(&s);
        let (a, b) = (hook_rms(&ad, 25.0, Some(1860.0)), hook_rms(&fixed, 25.0, Some(1860.0)));
        eprintln!("{string}: adaptive {a:.1} N, fixed {b:.1} N");
        assert!(ad.alarms.is_empty());
        assert!(a <= goal, "{string}: {a}");
        assert!(a < 0.6 * b, "{string}: adaptive {a} vs fixed {b}");
    }
}

/// The scheduled feedback identifies the string (the scene does not tell it) and stays stable on
/// both: no alarm, and better than the thesis's PLC on the same plant.
#[test]
fn scheduled_feedback_stable_on_both_strings() {
    for string in ["steel", "rubber"] {
        let sc = beyond("scheduled", string, Some(60.0));
        let thesis = beyond("ffb", string, Some(60.0));
        assert!(sc.alarms.is_empty(), "{string}: {:?}", sc.summary.alarms);
        let (a, b) = (hook_rms(&sc, 25.0, Some(1860.0)), hook_rms(&thesis, 25.0, Some(1860.0)));
        eprintln!("{string}: scheduled {a:.1} N, thesis PLC {b:.1} N");
        assert!(a < 0.5 * b, "{string}: {a} vs {b}");
    }
}

/// The MPC in the loop is deterministic: two runs are bitwise identical.
#[test]
fn mpc_run_is_bitwise_repeatable() {
    let a = beyond("mpc", "steel", Some(15.0));
    let b = beyond("mpc", "steel", Some(15.0));
    assert_eq!(a.log.to_csv(), b.log.to_csv());
}

/// The design goal: hookload RMS about the setpoint ≤ 20 N on wave 3 at 6 bar, steel, MRU in
/// the loop, on the richer plant; no loss of stability on rubber.
#[test]
#[ignore = "300 s of wave 3 per controller; use --release"]
fn wave3_goal_on_the_richer_plant() {
    let mut report = String::new();
    for c in ["mpc", "adaptive", "scheduled", "ffb"] {
        for string in ["steel", "rubber"] {
            let out = beyond(c, string, None);
            let rms = out.summary.hookload_rms_setpoint_n.unwrap_or(f64::NAN);
            report.push_str(&format!("{c} {string}: {rms:.1} N, alarms {:?}\n", out.summary.alarms));
            assert!(out.alarms.is_empty(), "{report}");
            if c != "ffb" {
                assert!(rms < 40.0, "{report}");
            }
            if c == "mpc" || (c == "adaptive" && string == "steel") {
                assert!(rms <= 20.0, "{report}");
            }
        }
    }
    eprintln!("{report}");
}
