//! Replay of rig logs: the PLC-logger CSV format ([`CsvSource`]), recordings
//! ([`super::record::McapSource`]), and real-time pacing of any source ([`Paced`]).
//!
//! CSV format (docs/rig.md §7): `# key: value` metadata comments, one header line of column
//! names (`t_s` and the 11 channels, any order, extra columns ignored; optional `mode` and
//! `alarms` columns), a `# units: ...` comment, then comma-separated rows. The mode comes from
//! a `mode` column, else from the `control_mode` metadata, else `follow`. An empty channel cell is
//! a value not measured (NaN, as `data::csvlog` reads it); rows that fail to parse, or hold a
//! time or value no rig log could (`data::MAX_TIME_S`, `data::plausible`), are counted as
//! malformed and skipped; the file is streamed, never loaded whole.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use super::{BridgeError, BridgeStats, CHANNELS, Frame, FrameSource, Mode, N_CHANNELS, StopFlag};
use crate::clock::{Clock, SystemClock};

/// Streams a rig-log CSV file as frames.
pub struct CsvSource {
    path: PathBuf,
    lines: std::io::Lines<BufReader<crate::data::input::Bounded<File>>>,
    line_no: usize,
    metadata: BTreeMap<String, String>,
    /// column index of t_s, each channel, mode, alarms
    col_t: usize,
    col_ch: [usize; N_CHANNELS],
    col_mode: Option<usize>,
    col_alarms: Option<usize>,
    n_cols: usize,
    mode: Mode,
    pending: Option<String>,
    stats: BridgeStats,
}

impl CsvSource {
    /// Open a log and read its metadata, header and units line.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BridgeError> {
        let path = path.as_ref().to_path_buf();
        let p = path.display().to_string();
        let file = crate::data::input::open(&path, crate::data::input::Kind::Log)?;
        let mut lines = BufReader::new(file).lines();
        let mut line_no = 0;
        let mut metadata = BTreeMap::new();
        let err = |line: usize, message: String| BridgeError::Csv {
            path: p.clone(),
            line,
            message,
        };
        // Metadata comments, then the header.
        let header = loop {
            line_no += 1;
            let l = match lines.next() {
                Some(Ok(l)) => l,
                Some(Err(e)) => return Err(BridgeError::io(format!("read {p}"), e)),
                None => return Err(err(line_no, "no header line".into())),
            };
            // A byte-order mark (spreadsheet exports write one) is not part of the first line.
            let t = l.trim_start_matches('\u{feff}').trim();
            if t.is_empty() {
                continue;
            }
            if let Some(c) = t.strip_prefix('#') {
                if let Some((k, v)) = c.split_once(':') {
                    metadata.insert(k.trim().to_string(), v.trim().to_string());
                }
                continue;
            }
            break t.to_string();
        };
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |name: &str| cols.iter().position(|c| *c == name);
        let col_t = find("t_s").ok_or_else(|| err(line_no, "no t_s column".into()))?;
        let mut col_ch = [0usize; N_CHANNELS];
        for (i, (name, _)) in CHANNELS.iter().enumerate() {
            col_ch[i] = find(name).ok_or_else(|| err(line_no, format!("no {name} column")))?;
        }
        let col_mode = find("mode");
        let col_alarms = find("alarms");
        let mode = metadata
            .get("control_mode")
            .and_then(|m| Mode::parse(m))
            .unwrap_or_default();
        let mut s = CsvSource {
            path,
            lines,
            line_no,
            metadata,
            col_t,
            col_ch,
            col_mode,
            col_alarms,
            n_cols: cols.len(),
            mode,
            pending: None,
            stats: BridgeStats::default(),
        };
        // The units comment right after the header: check it against CHANNELS.
        loop {
            s.line_no += 1;
            let l = match s.lines.next() {
                Some(Ok(l)) => l,
                Some(Err(e)) => return Err(BridgeError::io(format!("read {p}"), e)),
                None => break,
            };
            let t = l.trim();
            if let Some(c) = t.strip_prefix('#') {
                if let Some(u) = c.trim().strip_prefix("units:") {
                    let units: Vec<&str> = u.split(',').map(str::trim).collect();
                    for (i, (name, unit)) in CHANNELS.iter().enumerate() {
                        if let Some(got) = units.get(s.col_ch[i])
                            && got != unit
                        {
                            return Err(err(s.line_no, format!("{name} is in {got}, expected {unit}")));
                        }
                    }
                    if let Some(got) = units.get(s.col_t)
                        && *got != "s"
                    {
                        return Err(err(s.line_no, format!("t_s is in {got}, expected s")));
                    }
                }
                continue;
            }
            if !t.is_empty() {
                s.pending = Some(t.to_string());
                break;
            }
        }
        Ok(s)
    }

    /// The `# key: value` metadata of the file.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    fn parse_row(&self, row: &str) -> Option<Frame> {
        let f: Vec<&str> = row.split(',').map(str::trim).collect();
        if f.len() < self.n_cols {
            return None;
        }
        let num = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok());
        let t_s = num(self.col_t).filter(|t| t.is_finite() && t.abs() <= crate::data::MAX_TIME_S)?;
        let mut values = [0.0; N_CHANNELS];
        for (i, v) in values.iter_mut().enumerate() {
            // An empty cell is a value not measured (data::csvlog's convention: what a
            // recording's `null` becomes); anything else must be a plausible number.
            let cell = f.get(self.col_ch[i])?;
            *v = if cell.is_empty() {
                f64::NAN
            } else {
                cell.parse::<f64>().ok().filter(|x| crate::data::plausible(*x))?
            };
        }
        let mode = match self.col_mode {
            Some(c) => f
                .get(c)
                .and_then(|m| Mode::parse(m).or_else(|| m.parse::<u8>().ok().and_then(Mode::from_u8)))?,
            None => self.mode,
        };
        let alarms = match self.col_alarms {
            Some(c) => f.get(c)?.parse::<u32>().ok()?,
            None => 0,
        };
        Some(Frame {
            t_s,
            values,
            mode,
            alarms,
        })
    }
}

impl FrameSource for CsvSource {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        loop {
            let row = match self.pending.take() {
                Some(r) => r,
                None => {
                    self.line_no += 1;
                    match self.lines.next() {
                        Some(Ok(l)) => l,
                        Some(Err(e)) => {
                            return Err(BridgeError::io(
                                format!("read {}:{}", self.path.display(), self.line_no),
                                e,
                            ));
                        }
                        None => return Ok(None),
                    }
                }
            };
            let t = row.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            self.stats.received += 1;
            match self.parse_row(t) {
                Some(f) => {
                    self.stats.delivered += 1;
                    return Ok(Some(f));
                }
                None => self.stats.malformed += 1,
            }
        }
    }
    fn stats(&self) -> BridgeStats {
        self.stats
    }
    fn describe(&self) -> String {
        format!("csv {}", self.path.display())
    }
}

/// Open a replay file by extension: `.csv` → [`CsvSource`], `.mcap` → McapSource.
pub fn open_log(path: impl AsRef<Path>) -> Result<Box<dyn FrameSource>, BridgeError> {
    let path = path.as_ref();
    match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => Ok(Box::new(CsvSource::open(path)?)),
        Some("mcap") => Ok(Box::new(super::record::McapSource::open(path)?)),
        _ => Err(BridgeError::Config {
            path: path.display().to_string(),
            message: "replay needs a .csv or .mcap file".into(),
        }),
    }
}

/// Longest wait [s] of wall time between two frames in [`Paced`]; a longer gap re-bases.
pub const MAX_GAP_S: f64 = 60.0;

/// Paces any source to real time × `speed`: frame k is released at
/// `clock(first) + (t_k − t_first) / speed`. `speed = inf` (or ≤ 0 is refused) means as fast as
/// possible. A rig-time jump backwards (a new log, a PLC restart) re-bases the schedule.
pub struct Paced<S> {
    inner: S,
    speed: f64,
    clock: Arc<dyn Clock>,
    base: Option<(f64, Duration)>,
    last_t: f64,
    stop: StopFlag,
}

impl<S: FrameSource> Paced<S> {
    /// Pace `inner` with the real clock.
    pub fn new(inner: S, speed: f64, stop: StopFlag) -> Result<Self, BridgeError> {
        Self::with_clock(inner, speed, Arc::new(SystemClock::new()), stop)
    }

    /// Pace `inner` with any clock (tests pass a [`crate::clock::ManualClock`]).
    pub fn with_clock(inner: S, speed: f64, clock: Arc<dyn Clock>, stop: StopFlag) -> Result<Self, BridgeError> {
        if speed.is_nan() || speed <= 0.0 {
            return Err(BridgeError::Config {
                path: "<replay>".into(),
                message: format!("speed {speed} must be > 0 (inf = as fast as possible)"),
            });
        }
        Ok(Paced {
            inner,
            speed,
            clock,
            base: None,
            last_t: f64::NEG_INFINITY,
            stop,
        })
    }

    /// The wrapped source.
    pub fn inner(&self) -> &S {
        &self.inner
    }
}

impl<S: FrameSource> FrameSource for Paced<S> {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        if self.stop.is_stopped() {
            return Ok(None);
        }
        let Some(f) = self.inner.next()? else {
            return Ok(None);
        };
        if self.speed.is_infinite() {
            return Ok(Some(f));
        }
        let now = self.clock.now();
        // Schedule: frame due at c0 + (t − t0) / speed. Re-base on the first frame, on a rig
        // time going backwards, and on a forward jump of more than MAX_GAP_S of wall time (a
        // log with a hole, or a wild time stamp), which is not waited out.
        let planned = self.base.filter(|_| f.t_s >= self.last_t).and_then(|(t0, c0)| {
            let d = Duration::try_from_secs_f64((f.t_s - t0) / self.speed).ok()?;
            let due = c0.checked_add(d)?;
            (due <= now + Duration::from_secs_f64(MAX_GAP_S)).then_some(due)
        });
        let due = match planned {
            Some(due) => due,
            None => {
                self.base = Some((f.t_s, now));
                now
            }
        };
        self.last_t = f.t_s;
        // Sleep in slices so a stop request is honoured within 50 ms.
        loop {
            let now = self.clock.now();
            if now >= due || self.stop.is_stopped() {
                break;
            }
            let step = (due - now).min(Duration::from_millis(50));
            self.clock.sleep_until(now + step);
        }
        Ok(Some(f))
    }
    fn stats(&self) -> BridgeStats {
        self.inner.stats()
    }
    fn describe(&self) -> String {
        format!("{} at {}x", self.inner.describe(), self.speed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::VecSource;
    use crate::clock::ManualClock;

    fn at(t: f64) -> Frame {
        Frame {
            t_s: t,
            ..Frame::default()
        }
    }

    #[test]
    fn wild_times_and_gaps_rebase_instead_of_waiting_or_panicking() {
        let clock = ManualClock::new();
        let frames = vec![at(0.0), at(1.0), at(1e30), at(1e30 + 1e15), at(5.0), at(7.0)];
        let mut p =
            Paced::with_clock(VecSource::new(frames), 1.0, Arc::new(clock.clone()), StopFlag::new()).expect("paced");
        let mut times = Vec::new();
        while p.next().expect("next").is_some() {
            times.push(clock.now().as_secs_f64());
        }
        // 1 s wait, the jumps to 1e30 and beyond re-base (no wait), back to 5.0 re-bases, 2 s wait.
        assert_eq!(times, vec![0.0, 1.0, 1.0, 1.0, 1.0, 3.0]);
    }

    #[test]
    fn bad_speeds_are_refused() {
        for s in [0.0, -1.0, f64::NAN] {
            assert!(Paced::new(VecSource::default(), s, StopFlag::new()).is_err());
        }
    }
}
