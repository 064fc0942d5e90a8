//! Channels, rig logs (CSV import/export) and MCAP recording. No GUI, no simulation.
//!
//! # One log format
//! A rig log is time plus the channels of [`channels::CHANNELS`] in their log units, whatever
//! file holds it: the PLC logger's CSV ([`csvlog`]), a run's MCAP (topic `/rig/log`) or a bridge
//! recording (topic `/rig/frame`, complete or cut off by a kill; [`mcap_io`]). [`load_log`]
//! opens all of them, and everything that reads logs (`convert`, `compare`, `fit`, `diagnose`,
//! the app, the bridge's replay) goes through it or through the same channel table.
//!
//! A value that was not measured (a channel missing from one message, `null` in a recording,
//! an empty CSV cell) is NaN in memory and an empty cell in CSV, so MCAP → CSV → load gives
//! back what was read. Replaying a log through a model needs every input at every sample:
//! [`check_replayable`] says where one is missing, where the log has a gap a replay cannot
//! bridge, and when it is too long.

pub mod channels;
pub mod convert;
pub mod csvlog;
pub mod input;
pub mod mcap_io;
pub mod output;

use channels::CHANNELS;
use std::path::Path;

/// Largest magnitude of a logged value, in its log unit. No channel of this rig comes near it
/// (1.6 kN rack force, 25 bar transmitters, 1.27 m stroke, 3000 rpm; docs/rig.md §1, §7); a value
/// beyond it is a corrupt file, and replaying it would only produce NaN tables.
pub const MAX_ABS_VALUE: f64 = 1e6;
/// Largest logged time [s] (115 days).
pub const MAX_TIME_S: f64 = 1e7;
/// Longest gap between two samples a replay bridges [s]. The rig logger's longest gap in the
/// shared logs is 0.034 s; a replay steps through a gap at the model's 2 ms step.
pub const MAX_REPLAY_GAP_S: f64 = 1.0;
/// Longest log a replay runs through [s] (24 h: 4.3·10⁷ model steps).
pub const MAX_REPLAY_SPAN_S: f64 = 86_400.0;
/// Shortest median interval between a log's samples [s]: the PLC's OB34 cycle (2 ms, docs/rig.md
/// "PLC"), the fastest anything on the rig is measured; the PLC Log itself records at about
/// 15 ms (§7.1). A log sampled faster (a µs time base, a unit slip) holds no rig data a replay
/// could use, and its statistics would count the same cycle many times.
pub const MIN_SAMPLE_INTERVAL_S: f64 = 2e-3;
/// Tolerance on [`MIN_SAMPLE_INTERVAL_S`] for a logger's jitter (a bridge recording's 2 ms
/// frames are stamped within it).
const SAMPLE_INTERVAL_TOLERANCE: f64 = 0.9;

/// Why a log could not be loaded or replayed.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The CSV file is malformed (file and line named).
    #[error(transparent)]
    Csv(#[from] csvlog::LogError),
    /// The MCAP file is unreadable or holds no rig log.
    #[error(transparent)]
    Mcap(#[from] mcap_io::McapError),
    /// An input channel has no value at a sample.
    #[error(
        "{file}: '{channel}' has no value at t = {t_s} s (empty cell or missing in the message); a replay needs it at every sample"
    )]
    MissingValue {
        /// The file.
        file: String,
        /// The channel.
        channel: &'static str,
        /// Time of the sample.
        t_s: f64,
    },
    /// Two samples are further apart than a replay bridges.
    #[error(
        "{file}: gap of {gap_s:.3} s after t = {t_s} s is longer than the {limit_s} s a replay bridges; cut the log there"
    )]
    Gap {
        /// The file.
        file: String,
        /// Time of the sample before the gap.
        t_s: f64,
        /// Length of the gap.
        gap_s: f64,
        /// The limit, [`MAX_REPLAY_GAP_S`].
        limit_s: f64,
    },
    /// Two logs given together hold the same samples.
    #[error(
        "{first} and {second} hold the same samples: the same log twice is no new evidence (it would count every sample twice); give it once"
    )]
    SameLog {
        /// The first file.
        first: String,
        /// The one that repeats it.
        second: String,
    },
    /// The log is sampled faster than the PLC can measure.
    #[error(
        "{file}: samples every {median_s:.3e} s (median), faster than the PLC's {limit_s} s cycle can log: not rig data a replay can use (a time base in ms or µs?)"
    )]
    TooFast {
        /// The file.
        file: String,
        /// Median interval between samples.
        median_s: f64,
        /// The limit, [`MIN_SAMPLE_INTERVAL_S`].
        limit_s: f64,
    },
    /// The log spans more time than a replay runs through.
    #[error("{file}: spans {span_s:.0} s, more than the {limit_s} s a replay runs through")]
    TooLong {
        /// The file.
        file: String,
        /// First to last sample.
        span_s: f64,
        /// The limit, [`MAX_REPLAY_SPAN_S`].
        limit_s: f64,
    },
}

/// Reads a rig log from CSV or MCAP (by extension), with an error that names the file (and the
/// line or message). An MCAP file may be a run's (`/rig/log`) or a bridge recording
/// (`/rig/frame`), complete or cut off; a cut recording gives its complete chunks and a
/// `recovered` metadata entry saying where it was cut.
pub fn load_log(path: &Path) -> Result<csvlog::Log, LoadError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("mcap") => Ok(mcap_io::read_log(path)?),
        _ => Ok(csvlog::Log::read_csv(path)?),
    }
}

/// Checks that a log can be replayed through a model: every channel of
/// [`csvlog::REQUIRED`] has a value at every sample, no gap is longer than
/// [`MAX_REPLAY_GAP_S`] and the log spans at most [`MAX_REPLAY_SPAN_S`].
pub fn check_replayable(log: &csvlog::Log) -> Result<(), LoadError> {
    let needed: Vec<usize> = csvlog::REQUIRED.iter().filter_map(|n| channels::index_of(n)).collect();
    check_channels(log, &needed)
}

/// [`check_replayable`] for the given channels only (a wave log needs only `heave_cmd_m`); the
/// sampling ([`MIN_SAMPLE_INTERVAL_S`]), gaps and span are checked for every log.
pub fn check_channels(log: &csvlog::Log, needed: &[usize]) -> Result<(), LoadError> {
    for &i in needed {
        if let Some(c) = log.col(i)
            && let Some(r) = c.iter().position(|x| !x.is_finite())
        {
            return Err(LoadError::MissingValue {
                file: log.source.clone(),
                channel: CHANNELS[i].name,
                t_s: log.t[r],
            });
        }
    }
    if let Some(w) = log.t.windows(2).find(|w| w[1] - w[0] > MAX_REPLAY_GAP_S) {
        return Err(LoadError::Gap {
            file: log.source.clone(),
            t_s: w[0],
            gap_s: w[1] - w[0],
            limit_s: MAX_REPLAY_GAP_S,
        });
    }
    let mut d: Vec<f64> = log.t.windows(2).map(|w| w[1] - w[0]).collect();
    if !d.is_empty() {
        let mid = d.len() / 2;
        let (_, median, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
        let median = *median;
        if median < SAMPLE_INTERVAL_TOLERANCE * MIN_SAMPLE_INTERVAL_S {
            return Err(LoadError::TooFast {
                file: log.source.clone(),
                median_s: median,
                limit_s: MIN_SAMPLE_INTERVAL_S,
            });
        }
    }
    if let (Some(a), Some(b)) = (log.t.first(), log.t.last())
        && b - a > MAX_REPLAY_SPAN_S
    {
        return Err(LoadError::TooLong {
            file: log.source.clone(),
            span_s: b - a,
            limit_s: MAX_REPLAY_SPAN_S,
        });
    }
    Ok(())
}

/// [`load_log`] followed by [`check_replayable`]: what `compare`, `fit`, `diagnose` and the
/// app's *Model vs measurement* open.
pub fn load_replayable(path: &Path) -> Result<csvlog::Log, LoadError> {
    let log = load_log(path)?;
    check_replayable(&log)?;
    Ok(log)
}

/// Whether `x` is a plausible logged value: finite and within ±[`MAX_ABS_VALUE`].
pub fn plausible(x: f64) -> bool {
    x.is_finite() && x.abs() <= MAX_ABS_VALUE
}
