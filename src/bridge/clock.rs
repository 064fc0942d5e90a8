//! The rig↔PC clock-offset estimator and the wall-clock stamp; the clocks themselves are
//! [`crate::clock`]'s.

use std::collections::VecDeque;
use std::time::{SystemTime, UNIX_EPOCH};

/// Wall-clock time in ns since the UNIX epoch (0 if the system clock is before 1970).
pub fn unix_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// Estimates `offset = pc_time − rig_time` from samples stamped by the rig and received by the PC.
///
/// Each sample gives `pc_rx − rig_t = offset + delay`, with delay ≥ 0 (network, scheduling).
/// The minimum over a sliding window is the sample with the smallest delay, so it is the best
/// bound on the true offset (the classic NTP/PTP "minimum filter"); the window (default 10 s)
/// lets it follow a slow drift of either clock. O(1) amortised per sample (monotonic deque).
/// A backwards jump of the rig clock (PLC restart) by more than the window resets it.
#[derive(Debug, Clone)]
pub struct ClockOffsetEstimator {
    window_s: f64,
    /// (pc time, offset), offsets increasing from front to back.
    deque: VecDeque<(f64, f64)>,
    last_rig_t: Option<f64>,
}

impl ClockOffsetEstimator {
    /// An estimator with a sliding window of `window_s` seconds of PC time.
    pub fn new(window_s: f64) -> Self {
        ClockOffsetEstimator {
            window_s: window_s.max(1e-3),
            deque: VecDeque::new(),
            last_rig_t: None,
        }
    }

    /// Add a sample (both in seconds) and return the current estimate.
    pub fn update(&mut self, rig_t_s: f64, pc_rx_s: f64) -> f64 {
        if let Some(last) = self.last_rig_t
            && rig_t_s < last - self.window_s
        {
            self.deque.clear();
        }
        self.last_rig_t = Some(rig_t_s);
        let off = pc_rx_s - rig_t_s;
        while let Some(&(_, o)) = self.deque.back() {
            if o >= off {
                self.deque.pop_back();
            } else {
                break;
            }
        }
        self.deque.push_back((pc_rx_s, off));
        while let Some(&(t, _)) = self.deque.front() {
            if t < pc_rx_s - self.window_s && self.deque.len() > 1 {
                self.deque.pop_front();
            } else {
                break;
            }
        }
        self.deque.front().map(|&(_, o)| o).unwrap_or(off)
    }

    /// Current estimate [s], if any sample was seen.
    pub fn offset(&self) -> Option<f64> {
        self.deque.front().map(|&(_, o)| o)
    }

    /// Map a rig time to PC time with the current estimate.
    pub fn rig_to_pc(&self, rig_t_s: f64) -> Option<f64> {
        self.offset().map(|o| rig_t_s + o)
    }
}

impl Default for ClockOffsetEstimator {
    fn default() -> Self {
        ClockOffsetEstimator::new(10.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_filter_finds_true_offset_under_positive_jitter() {
        // True offset 100 s; delays in [0.2, 5.2] ms with a deterministic pattern,
        // one sample of delay 0.2 ms every 17.
        let mut e = ClockOffsetEstimator::new(2.0);
        let mut est = 0.0;
        for k in 0..5000 {
            let rig = k as f64 * 0.002;
            let delay = 0.0002 + 0.005 * (((k * 7919) % 17) as f64 / 16.0);
            est = e.update(rig, rig + 100.0 + delay);
        }
        assert!((est - 100.0002).abs() < 1e-9, "{est}");
    }
}
