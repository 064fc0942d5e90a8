//! Gain scheduling on drill-string stiffness: the design rule's physics.

use crowntwin::control::chebyshev::{Chebyshev, ChebyshevSpec};
use crowntwin::control::schedule::{GainTable, LoopModel, ScheduleParams};

fn loop_model() -> LoopModel {
    LoopModel {
        mass_eff_kg: 220.0 + 108.0,
        damping: 800.0,
        string_damping: 800.0,
        ts_s: 0.002,
        filter_period_s: 0.02,
        filter: Some(Chebyshev::design(ChebyshevSpec::default(), 50.0).unwrap()),
        delay_s: 0.0024,
    }
}

/// §7.2: "the gain must be reduced as the drill string spring stiffness is reduced". The
/// thesis's steel setting (P = 0.4, Ti = 100 ms) has a larger stability margin on the steel
/// string than on the rubber one, and its rubber setting (P = 0.05) restores the margin there.
#[test]
fn thesis_settings_margins() {
    let lm = loop_model();
    let steel = lm.sensitivity_peak(1.3e6, 0.4, 0.1);
    let rubber = lm.sensitivity_peak(8e4, 0.4, 0.1);
    let rubber_low = lm.sensitivity_peak(8e4, 0.05, 0.1);
    eprintln!("Ms: steel P 0.4 {steel:.2}, rubber P 0.4 {rubber:.2}, rubber P 0.05 {rubber_low:.2}");
    assert!(rubber > steel, "{rubber} vs {steel}");
    assert!(rubber_low < 1.5 && rubber_low < rubber);
}

/// The designed gains fall with the stiffness, every pair keeps the margin over the robustness
/// band, and the rubber string's gain is a small fraction of the steel string's (the thesis's
/// ratio was 1:8).
#[test]
fn softer_string_gets_lower_gain() {
    let lm = loop_model();
    let sp = ScheduleParams::default();
    let table = GainTable::build(&lm, &sp, 1e4, 1e7, 31);
    let mut last = 0.0;
    for ks in [3e4, 8e4, 2e5, 5e5, 1.3e6, 3e6] {
        let (p, ti) = table.gains(ks);
        let ms = [ks / sp.robust_band, ks, ks * sp.robust_band].map(|k| lm.sensitivity_peak(k, p, ti));
        eprintln!("ks {ks:.1e}: P {p:.3}, Ti {ti:.3} s, Ms over the band {ms:.2?}");
        for m in ms {
            assert!(m <= sp.ms_max * 1.05, "ks {ks}: Ms {m}");
        }
        assert!(p >= last * 0.98, "P not increasing with ks at {ks}");
        last = p;
    }
    let (ps, _) = table.gains(1.3e6);
    let (pr, _) = table.gains(8e4);
    assert!(pr < 0.4 * ps, "rubber {pr} vs steel {ps}");
}
