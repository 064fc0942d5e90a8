//! Any text as a custom-effect expression over plant variables and parameters, and as a unit:
//! an error or a program whose dimension is within bounds, never a panic, a wrapped exponent
//! or a stack overflow (deep parentheses, long operator chains).
#![no_main]

use crowntwin::sim::expr::{self, Dimension, Symbol};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let vars = [
        Symbol {
            name: "s".into(),
            dim: Dimension::LENGTH,
        },
        Symbol {
            name: "v".into(),
            dim: Dimension::VELOCITY,
        },
    ];
    let params = [Symbol {
        name: "k".into(),
        dim: Dimension::FORCE,
    }];
    if let Ok(p) = expr::compile(&text, &vars, &params) {
        let _ = p.eval(&[0.5, 0.1], &[1.0]);
        assert!(p.dimension().powf(1.0).is_some());
    }
    let _ = expr::parse_unit(&text);
});
