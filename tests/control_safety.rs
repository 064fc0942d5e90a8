//! Safety in the loop: the instability detector drops a deliberately unstable
//! loop to follow with an alarm; the thesis's settings never trip it; the limits hold.

mod control_util;
use control_util::*;
use crowntwin::control::Mode;
use crowntwin::control::safety::{Alarm, Limiter, SafetyParams};

/// Feedback on the rubber string with 16× the thesis's gain (P = 0.8 instead of 0.05): the loop
/// oscillates at the string's mode (≈ 2.5 Hz), the detector sees the band energy grow and trips;
/// the PLC drops to follow (zero torque from then on), and the hookload falls back to the
/// passive variation instead of growing.
#[test]
fn too_high_gain_on_rubber_trips_to_follow() {
    let s = scene("scenes/thesis/fb_wave2_6bar_rubber.toml", Some(30.0), |s| {
        s.file.controller.p = 0.8
    });
    let out = run_scene(&s);
    assert_eq!(out.alarms.len(), 1, "{:?}", out.summary.alarms);
    let Alarm::Instability { t_s, band_rms_n } = out.alarms[0] else {
        panic!("expected an instability alarm, got {:?}", out.alarms[0]);
    };
    assert!(t_s < 20.0 && band_rms_n > 150.0, "{:?}", out.alarms[0]);
    // After the trip the controller commands nothing (the follow mode's zero setpoint).
    let fields: Vec<&str> = out.control.fields.iter().map(|f| f.0.as_str()).collect();
    let i_force = fields.iter().position(|f| *f == "force_cmd_N").unwrap();
    let i_active = fields.iter().position(|f| *f == "active").unwrap();
    for (t, row) in &out.control.rows {
        if *t > t_s + 0.1 {
            assert_eq!(row[i_force], 0.0, "force after the trip at {t}");
            assert_eq!(row[i_active], 0.0);
        }
    }
    // Bounded: the hookload stays within the passive swing (±600 N about the mean).
    let after = hook_rms(&out, t_s + 2.0, None);
    assert!(after < 600.0, "{after}");
}

/// The thesis's settings on both strings run without an alarm (the detector does not mistake the
/// passive stick-slip ringing for instability).
#[test]
fn thesis_settings_do_not_trip() {
    for name in [
        "fb_wave2_6bar_rubber",
        "ffb_wave2_6bar_rubber",
        "fb_wave2_6bar_steel",
        "ffb_wave2_6bar_steel",
    ] {
        let s = scene(&format!("scenes/thesis/{name}.toml"), Some(40.0), |_| {});
        assert_ne!(s.file.controller.mode, Mode::Follow);
        let out = run_scene(&s);
        assert!(out.alarms.is_empty(), "{name}: {:?}", out.summary.alarms);
    }
}

/// Force limit, rate limit and the stroke-end guard on the command.
#[test]
fn limits_and_stroke_guard() {
    let p = SafetyParams {
        force_limit_n: 1000.0,
        rate_limit_n_per_s: 10_000.0,
        ..Default::default()
    };
    let mut l = Limiter::new(p);
    // Rate: 10 kN/s × 2 ms = 20 N per cycle.
    let (c, sat) = l.apply(500.0, 0.5, 0.002);
    assert!((c - 20.0).abs() < 1e-12 && sat);
    for _ in 0..200 {
        l.apply(5000.0, 0.5, 0.002);
    }
    assert_eq!(l.apply(5000.0, 0.5, 0.002).0, 1000.0);
    // Near the upper end a force up (it extends the stroke) is scaled down to zero at the end,
    // a force down is free; mirrored at the lower end.
    let (lo, hi) = l.range(p.stroke_max_m - 0.5 * p.guard_band_m);
    assert!((hi - 500.0).abs() < 1e-9 && lo == -1000.0);
    let (lo, hi) = l.range(p.stroke_max_m);
    assert!(hi == 0.0 && lo == -1000.0);
    let (lo, hi) = l.range(p.stroke_min_m + 0.25 * p.guard_band_m);
    assert!((lo + 250.0).abs() < 1e-9 && hi == 1000.0);
    assert!(l.stroke_out(p.stroke_max_m + 0.01) && !l.stroke_out(0.5));
}
