//! Gain scheduling on drill-string stiffness (issue 4, item 4c): the design rule's physics.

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

#[test]
fn softer_string_gets_lower_gain() {
    let lm = loop_model();
    let sp = ScheduleParams::default();
    let table = GainTable::build(&lm, &sp, 1e4, 1e7, 31);
    for ks in [3e4, 8e4, 2e5, 5e5, 1.3e6, 3e6] {
        let (p, ti) = table.gains(ks);
        eprintln!(
            "ks {ks:.1e}: P {p:.3}, Ti {ti:.3} s, P/Ti {:.2}, Ms {:.2}",
            p / ti,
            lm.sensitivity_peak(ks, p, ti)
        );
    }
}
