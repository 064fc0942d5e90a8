//! Helpers shared by the bridge integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crowntwin::bridge::replay::CsvSource;
use crowntwin::bridge::{BridgeError, Frame, FrameSource};

/// `../shared/data/` beside the project checkout (format: docs/rig.md §7).
pub fn data_dir() -> PathBuf {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for base in [here.join("../shared/data"), here.join("../../shared/data")] {
        if base.is_dir() {
            return base;
        }
    }
    here.join("../shared/data")
}

/// A real rig log.
pub fn rig_log() -> PathBuf {
    data_dir().join("rig/april/passive_wave2_6bar.csv")
}

/// The first `n` frames of the rig log.
pub fn rig_frames(n: usize) -> Vec<Frame> {
    let mut src = CsvSource::open(rig_log()).expect("rig log opens");
    let mut v = Vec::new();
    while v.len() < n {
        match src.next().expect("row") {
            Some(f) => v.push(f),
            None => break,
        }
    }
    v
}

/// A source that holds its frames back until the gate opens (so a client can subscribe first).
pub struct Gated {
    pub frames: std::collections::VecDeque<Frame>,
    pub gate: Arc<AtomicBool>,
}

impl Gated {
    pub fn new(frames: Vec<Frame>) -> (Self, Arc<AtomicBool>) {
        let gate = Arc::new(AtomicBool::new(false));
        (
            Gated {
                frames: frames.into(),
                gate: gate.clone(),
            },
            gate,
        )
    }
}

impl FrameSource for Gated {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        let t0 = std::time::Instant::now();
        while !self.gate.load(Ordering::SeqCst) {
            if t0.elapsed() > Duration::from_secs(30) {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(self.frames.pop_front())
    }
    fn describe(&self) -> String {
        "gated".into()
    }
}

/// A fresh temporary directory.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

/// Bitwise frame equality (NaN == NaN).
pub fn same(a: &Frame, b: &Frame) -> bool {
    a.t_s.to_bits() == b.t_s.to_bits()
        && a.mode == b.mode
        && a.alarms == b.alarms
        && a.values.iter().zip(&b.values).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Numeric frame equality (NaN == NaN, -0 == +0): what OPC UA preserves, since a server reports
/// a value only when it changes and -0.0 equals 0.0.
pub fn same_num(a: &Frame, b: &Frame) -> bool {
    let eq = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
    eq(a.t_s, b.t_s)
        && a.mode == b.mode
        && a.alarms == b.alarms
        && a.values.iter().zip(&b.values).all(|(x, y)| eq(*x, *y))
}
