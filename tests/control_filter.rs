//! The hookload filter of §6.4: a Chebyshev type I low-pass, 2 poles, 1 %
//! ripple, 5 Hz at 50 Hz, designed in code. Checked against the analytic Chebyshev response
//! |H| = 1/√(1 + ε²·T_n²(Ω/Ω_r)) at the prewarped frequency, and against Fig. 6.18.

use crowntwin::control::chebyshev::{Chebyshev, ChebyshevSpec, CutoffDefinition, chebyshev_t};
use std::f64::consts::PI;

fn thesis_filter() -> Chebyshev {
    Chebyshev::design(ChebyshevSpec::default(), 50.0).unwrap()
}

fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

/// ε from "1 % ripple": the passband dips to 99 % of its peak, ε = √(1/0.99² − 1).
#[test]
fn ripple_factor_from_percent() {
    let f = thesis_filter();
    assert!((f.epsilon() - (1.0f64 / 0.99f64.powi(2) - 1.0).sqrt()).abs() < 1e-15);
    assert!((f.epsilon() - 0.14249).abs() < 1e-4);
    assert_eq!(f.sections().len(), 1, "2 poles: one second-order section");
}

/// The digital response equals the analytic Chebyshev response at the prewarped frequency
/// (the bilinear transform is exact under the frequency warp), magnitude and phase, for the
/// thesis's filter and for other orders and both cutoff definitions.
#[test]
fn response_matches_the_analytic_chebyshev() {
    for (poles, ripple, fc, def) in [
        (2, 1.0, 5.0, CutoffDefinition::HalfPower),
        (2, 1.0, 5.0, CutoffDefinition::RippleEdge),
        (3, 5.0, 8.0, CutoffDefinition::HalfPower),
        (4, 0.5, 3.0, CutoffDefinition::RippleEdge),
    ] {
        let f = Chebyshev::design(
            ChebyshevSpec {
                poles,
                ripple_percent: ripple,
                cutoff_hz: fc,
                cutoff: def,
            },
            50.0,
        )
        .unwrap();
        let eps = f.epsilon();
        let g = if poles % 2 == 0 { (1.0 + eps * eps).sqrt() } else { 1.0 };
        for i in 0..=240 {
            let hz = 24.9 * i as f64 / 240.0;
            let (m, ph) = f.response(hz);
            // Independent analytic magnitude, written out here: Ω = 2·fs·tan(π f/fs).
            let omega = 100.0 * (PI * hz / 50.0).tan();
            let t = chebyshev_t(poles, omega / f.ripple_edge_rad_s());
            let analytic = g / (1.0 + eps * eps * t * t).sqrt();
            assert!(
                (m - analytic).abs() <= 1e-9 * analytic.max(1e-6),
                "{poles} poles at {hz} Hz: {m} vs {analytic}"
            );
            let (_, pha) = f.analytic_response(hz);
            let d = (ph - pha + PI).rem_euclid(2.0 * PI) - PI;
            assert!(d.abs() < 1e-9, "{poles} poles at {hz} Hz: phase {ph} vs {pha}");
        }
    }
}

/// The thesis's definition points: unity at DC (the filter must not bias the load the PI sees),
/// the passband peaking at 1/(1 − 1 %) (+0.087 dB) inside it, −3 dB from that peak at the 5 Hz
/// cutoff.
#[test]
fn dc_cutoff_and_ripple() {
    let f = thesis_filter();
    assert!((f.response(0.0).0 - 1.0).abs() < 1e-12);
    let peak = (0..500)
        .map(|i| f.response(5.0 * i as f64 / 500.0).0)
        .fold(0.0, f64::max);
    assert!((peak - 1.0 / 0.99).abs() < 1e-4, "peak {peak}");
    // Half power at 5 Hz relative to the passband's peak (DC sits one ripple below it).
    let at_fc = db(f.response(5.0).0 / peak);
    assert!((at_fc + 3.0103).abs() < 1e-3, "{at_fc}");
    // A step settles on the input: no bias on a constant hookload.
    let mut g = thesis_filter();
    let mut y = 0.0;
    g.step(1800.0);
    for _ in 0..500 {
        y = g.step(1900.0);
    }
    assert!((y - 1900.0).abs() < 1e-9);
}

/// Fig. 6.18: magnitude from 0 dB down past −60 dB towards the −70 dB floor of the plot over
/// 0–25 Hz, monotone beyond the passband; phase from 0 falling monotonically towards −π at
/// Nyquist (the figure's axis ends at −3.27 rad).
#[test]
fn shape_of_figure_6_18() {
    let f = thesis_filter();
    assert!(db(f.response(0.0).0).abs() < 1e-9);
    assert!(db(f.response(10.0).0) < -12.0 && db(f.response(10.0).0) > -20.0);
    assert!(db(f.response(20.0).0) < -35.0);
    assert!(db(f.response(24.0).0) < -60.0);
    assert!(db(f.response(24.9).0) < -70.0);
    let mut last_m = f64::INFINITY;
    let mut last_p = 1.0;
    for i in 0..=249 {
        let hz = 0.1 * i as f64;
        let (m, p) = f.response(hz);
        if hz >= 3.6 {
            assert!(m <= last_m + 1e-12, "magnitude not monotone at {hz} Hz");
        }
        last_m = m;
        assert!(p <= last_p + 1e-12, "phase not monotone at {hz} Hz");
        assert!(p > -PI, "phase {p} at {hz} Hz");
        last_p = p;
    }
    assert!(f.response(24.9).1 < -3.0 && f.response(24.9).1 > -PI);
    assert!(f.response(0.0).1.abs() < 1e-12);
}

/// Designs that cannot exist are errors, not panics.
#[test]
fn bad_specs_are_errors() {
    let bad = [
        ChebyshevSpec {
            poles: 0,
            ..Default::default()
        },
        ChebyshevSpec {
            ripple_percent: 0.0,
            ..Default::default()
        },
        ChebyshevSpec {
            ripple_percent: 40.0,
            ..Default::default()
        },
        ChebyshevSpec {
            cutoff_hz: 25.0,
            ..Default::default()
        },
        ChebyshevSpec {
            cutoff_hz: f64::NAN,
            ..Default::default()
        },
    ];
    for s in bad {
        assert!(Chebyshev::design(s, 50.0).is_err(), "{s:?}");
    }
}
