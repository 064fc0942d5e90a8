//! Any text as a sweep spec (its base scene resolved against scenes/sweeps/): an error or a spec
//! whose cell count, checked before any cell is built, is within the bound.
#![no_main]

use crowntwin::sweep::spec::{MAX_CELLS, Spec};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/sweeps");
    if let Ok(s) = Spec::parse(&text, "fuzz.toml", &dir) {
        let n = s.cell_count().expect("a parsed spec has a bounded cell count");
        assert!(n <= MAX_CELLS);
    }
});
