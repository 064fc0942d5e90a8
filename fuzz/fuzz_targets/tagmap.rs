//! Any text into the tag-map and node-id parsers: no panic; accepted maps are consistent.
#![no_main]

use crowntwin::bridge::tagmap::{NodeRef, TagMap};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(m) = TagMap::parse(&text, "fuzz") {
        for c in &m.channels {
            assert!(c.scale.is_finite() && c.scale != 0.0 && c.factor.is_finite());
        }
    }
    if let Ok(n) = NodeRef::parse(&text) {
        assert_eq!(NodeRef::parse(&n.to_string()), Ok(n));
    }
});
