//! Rig-log CSV (PLC Log export, docs/rig.md §7): reading with errors that name
//! file and line, and writing in the same format.
//!
//! Format: `# key: value` metadata comments, one header line of column names, one
//! `# units: ...` comment line, then comma-separated rows. Sampling is irregular (≈15 ms) with
//! occasional gaps; time must increase strictly.
//!
//! Empty cells: a channel cell may be empty — the value was not measured (a channel missing
//! from one MCAP message, a `null` in a bridge recording). It reads as NaN and NaN is written as
//! an empty cell, so a log survives MCAP → CSV → read unchanged. Time cells may not be empty.
//! Every number must be finite, within ±[`MAX_ABS_VALUE`](super::MAX_ABS_VALUE) (time within
//! [`MAX_TIME_S`](super::MAX_TIME_S)); anything else names its line and column.

use crate::data::channels::{CHANNELS, N, Sample, TIME, index_of};
use crate::data::output::{AtomicFile, OutputError};
use crate::data::{MAX_ABS_VALUE, MAX_TIME_S};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// Columns a rig log must have: time, the model's inputs and the main outputs.
pub const REQUIRED: [&str; 7] = [
    "t_s",
    "heave_cmd_m",
    "gt001_stroke_m",
    "pt001_air_bar",
    "pt002_fluid_bar",
    "wt001_rack_N",
    "wt002_hook_N",
];

/// A problem in a log file, with where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct LogError {
    /// The file.
    pub file: String,
    /// Line number, 1-based (0 when the problem is the whole file).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// A rig log in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// Where it came from.
    pub source: String,
    /// Metadata comments (`# key: value`) in file order.
    pub meta: Vec<(String, String)>,
    /// Sample times, s, strictly increasing.
    pub t: Vec<f64>,
    /// Channel columns (units of the log); None where the file has no such column.
    pub cols: [Option<Vec<f64>>; N],
    /// Columns (CSV) or message fields (MCAP) of the file that are no rig-log channel: not
    /// kept in the log, named so that a conversion refuses to drop them silently.
    pub unknown: Vec<String>,
}

impl Log {
    /// An empty log with every channel present.
    pub fn new(source: &str) -> Log {
        Log {
            source: source.to_string(),
            meta: Vec::new(),
            t: Vec::new(),
            cols: std::array::from_fn(|_| Some(Vec::new())),
            unknown: Vec::new(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// A channel's column by index.
    pub fn col(&self, i: usize) -> Option<&[f64]> {
        self.cols[i].as_deref()
    }

    /// A channel's column by index, or an error naming the log and the channel.
    pub fn require(&self, i: usize) -> Result<&[f64], LogError> {
        self.col(i).ok_or_else(|| LogError {
            file: self.source.clone(),
            line: 0,
            message: format!("missing column '{}'", CHANNELS[i].name),
        })
    }

    /// A metadata value.
    pub fn meta_value(&self, key: &str) -> Option<&str> {
        self.meta.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// Appends a sample (every channel present).
    pub fn push(&mut self, s: &Sample) {
        self.t.push(s.t_s);
        for (c, v) in self.cols.iter_mut().zip(s.v) {
            if let Some(c) = c {
                c.push(v);
            }
        }
    }

    /// Number of gaps: intervals longer than 1.8× the median interval.
    pub fn gaps(&self) -> usize {
        let mut d: Vec<f64> = self.t.windows(2).map(|w| w[1] - w[0]).collect();
        if d.is_empty() {
            return 0;
        }
        d.sort_by(f64::total_cmp);
        let med = d[d.len() / 2];
        d.iter().filter(|&&x| x > 1.8 * med).count()
    }

    /// Reads a rig-log CSV file.
    pub fn read_csv(path: &Path) -> Result<Log, LogError> {
        let file = path.display().to_string();
        let bytes = crate::data::input::read(path, crate::data::input::Kind::Log).map_err(|e| LogError {
            file: file.clone(),
            line: 0,
            message: e.detail(),
        })?;
        let text = String::from_utf8(bytes).map_err(|e| LogError {
            file: file.clone(),
            line: 0,
            message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        })?;
        Log::parse_csv(&text, &file)
    }

    /// Parses rig-log CSV text; `file` names it in errors.
    pub fn parse_csv(text: &str, file: &str) -> Result<Log, LogError> {
        // A byte-order mark (spreadsheet exports write one) is not part of the first line.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let err = |line: usize, message: String| LogError {
            file: file.to_string(),
            line,
            message,
        };
        let mut log = Log {
            source: file.to_string(),
            meta: Vec::new(),
            t: Vec::new(),
            cols: std::array::from_fn(|_| None),
            unknown: Vec::new(),
        };
        // Column position → channel index (None for time, Some(i) for channels, usize::MAX for extra columns).
        let mut layout: Option<Vec<Option<usize>>> = None;
        let mut header_line = 0;
        let mut units_seen = false;
        let mut last_t = f64::NEG_INFINITY;
        let mut any_line = false;
        for (no, raw) in text.lines().enumerate() {
            let line_no = no + 1;
            let line = raw.trim_end_matches('\r');
            if line.trim().is_empty() {
                continue;
            }
            any_line = true;
            if let Some(comment) = line.strip_prefix('#') {
                let comment = comment.trim();
                if let Some(units) = comment.strip_prefix("units:") {
                    let Some(lay) = &layout else {
                        return Err(err(line_no, "units line before the header".into()));
                    };
                    let units: Vec<&str> = units.split(',').map(str::trim).collect();
                    if units.len() != lay.len() {
                        return Err(err(
                            line_no,
                            format!(
                                "units line has {} entries, header has {} columns",
                                units.len(),
                                lay.len()
                            ),
                        ));
                    }
                    for (u, slot) in units.iter().zip(lay) {
                        let (name, expected) = match slot {
                            None => (TIME.name, TIME.unit),
                            Some(i) if *i < N => (CHANNELS[*i].name, CHANNELS[*i].unit),
                            _ => continue,
                        };
                        if *u != expected {
                            return Err(err(
                                line_no,
                                format!("unit of '{name}' is '{u}', expected '{expected}'"),
                            ));
                        }
                    }
                    units_seen = true;
                } else if layout.is_none()
                    && let Some((k, v)) = comment.split_once(':')
                {
                    log.meta.push((unescape_meta(k.trim()), unescape_meta(v.trim())));
                }
                continue;
            }
            match &layout {
                None => {
                    // Header.
                    let names: Vec<&str> = line.split(',').map(str::trim).collect();
                    let mut lay = Vec::with_capacity(names.len());
                    let mut seen = BTreeMap::new();
                    for (col, name) in names.iter().enumerate() {
                        if name.is_empty() {
                            return Err(err(line_no, format!("empty column name at column {}", col + 1)));
                        }
                        if let Some(prev) = seen.insert(*name, col) {
                            return Err(err(
                                line_no,
                                format!("duplicate column '{name}' (columns {} and {})", prev + 1, col + 1),
                            ));
                        }
                        if *name == TIME.name {
                            lay.push(None);
                        } else {
                            let i = index_of(name);
                            if i.is_none() {
                                log.unknown.push(name.to_string());
                            }
                            lay.push(Some(i.unwrap_or(usize::MAX)));
                        }
                    }
                    for req in REQUIRED {
                        if !names.contains(&req) {
                            return Err(err(line_no, format!("missing required column '{req}'")));
                        }
                    }
                    for slot in lay.iter().flatten() {
                        if *slot < N {
                            log.cols[*slot] = Some(Vec::new());
                        }
                    }
                    header_line = line_no;
                    layout = Some(lay);
                }
                Some(lay) => {
                    let fields: Vec<&str> = line.split(',').collect();
                    if fields.len() != lay.len() {
                        return Err(err(
                            line_no,
                            format!(
                                "row has {} fields, header has {} (truncated or malformed row)",
                                fields.len(),
                                lay.len()
                            ),
                        ));
                    }
                    for (f, slot) in fields.iter().zip(lay) {
                        let name = match slot {
                            None => TIME.name,
                            Some(i) if *i < N => CHANNELS[*i].name,
                            _ => continue,
                        };
                        let cell = f.trim();
                        if cell.is_empty()
                            && let Some(i) = *slot
                        {
                            // Not measured (documented above).
                            if let Some(c) = log.cols[i].as_mut() {
                                c.push(f64::NAN);
                            }
                            continue;
                        }
                        let x: f64 = cell
                            .parse()
                            .map_err(|_| err(line_no, format!("'{cell}' in column '{name}' is not a number")))?;
                        if !x.is_finite() {
                            return Err(err(line_no, format!("{x} in column '{name}' is not a finite number")));
                        }
                        let limit = if slot.is_none() { MAX_TIME_S } else { MAX_ABS_VALUE };
                        if x.abs() > limit {
                            return Err(err(
                                line_no,
                                format!("{x} in column '{name}' is beyond ±{limit:e}: not a rig measurement"),
                            ));
                        }
                        match slot {
                            None => {
                                if x <= last_t {
                                    return Err(err(
                                        line_no,
                                        format!("time goes backwards or repeats: {x} s after {last_t} s"),
                                    ));
                                }
                                last_t = x;
                                log.t.push(x);
                            }
                            Some(i) => {
                                if let Some(c) = log.cols[*i].as_mut() {
                                    c.push(x);
                                }
                            }
                        }
                    }
                }
            }
        }
        if !any_line {
            return Err(err(0, "empty file".into()));
        }
        if layout.is_none() {
            return Err(err(
                0,
                "no header line (expected a line of column names starting with t_s)".into(),
            ));
        }
        if !units_seen && header_line > 0 && log.t.is_empty() {
            return Err(err(header_line, "header but no data rows".into()));
        }
        if log.t.is_empty() {
            return Err(err(header_line, "no data rows".into()));
        }
        Ok(log)
    }

    /// Writes the log as rig-log CSV text.
    pub fn to_csv(&self) -> String {
        let mut out = Vec::with_capacity(64 * (self.t.len() + 16));
        // Writing to a Vec cannot fail.
        let _ = self.write_csv_to(&mut out);
        String::from_utf8(out).unwrap_or_default()
    }

    /// Decimals the time column needs to read back with increasing times: the logger's 0.1 ms
    /// ([`TIME`]), more for samples closer than that (which [`Log::parse_csv`] accepts), `None`
    /// (the shortest exact text) when no fixed count up to 12 tells them apart.
    pub fn time_decimals(&self) -> Option<usize> {
        let increasing = |d: usize| {
            let mut last = f64::NEG_INFINITY;
            self.t.iter().all(|t| {
                let r = format!("{t:.d$}").parse::<f64>().unwrap_or(f64::NAN);
                let up = r > last;
                last = r;
                up
            })
        };
        let spacing = self.t.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
        if spacing >= 2.0 * 10f64.powi(-(TIME.decimals as i32)) {
            // Rounding moves a time by at most half a unit: no two can meet.
            return Some(TIME.decimals);
        }
        (TIME.decimals..=12).find(|&d| increasing(d))
    }

    /// Streams the log as rig-log CSV to `w` (NaN as an empty cell).
    pub fn write_csv_to(&self, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        let present: Vec<usize> = (0..N).filter(|&i| self.cols[i].is_some()).collect();
        let mut out = CsvWriter::new(w, &self.meta, &present)?.with_time_decimals(self.time_decimals());
        let mut v = [f64::NAN; N];
        for (r, &t) in self.t.iter().enumerate() {
            for &i in &present {
                v[i] = self.cols[i]
                    .as_ref()
                    .and_then(|c| c.get(r).copied())
                    .unwrap_or(f64::NAN);
            }
            out.write_row(t, &v)?;
        }
        Ok(())
    }

    /// Writes the log to a CSV file atomically (a temporary file renamed over `path`).
    pub fn write_csv(&self, path: &Path) -> Result<(), OutputError> {
        let mut f = AtomicFile::create(path)?;
        {
            let mut w = std::io::BufWriter::new(f.file());
            self.write_csv_to(&mut w).map_err(|e| OutputError::io(path, e))?;
            w.flush().map_err(|e| OutputError::io(path, e))?;
        }
        f.commit()
    }
}

/// Escapes a metadata key or value for a `# key: value` line that [`Log::read_csv`] reads back
/// to the same text: `\` and line breaks, a key's `:` (the separator) and a key `units` (the
/// units line's marker) and leading or trailing white space (trimmed on reading) as `\xHH`.
pub fn escape_meta(s: &str, key: bool) -> String {
    let mut out = String::with_capacity(s.len());
    let n = s.chars().count();
    for (i, c) in s.chars().enumerate() {
        let edge = i == 0 || i + 1 == n;
        match c {
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            ':' if key => out.push_str("\\x3a"),
            'u' if key && i == 0 && s == "units" => out.push_str("\\x75"),
            c if edge && c.is_whitespace() && (c as u32) < 0x80 => {
                let _ = write!(out, "\\x{:02x}", c as u32);
            }
            c if edge && c.is_whitespace() => {
                let _ = write!(out, "\\u{{{:x}}}", c as u32);
            }
            c if c.is_control() => {
                let _ = write!(out, "\\u{{{:x}}}", c as u32);
            }
            c => out.push(c),
        }
    }
    out
}

/// Reverses [`escape_meta`]; text without escapes (every PLC log) reads as written.
pub fn unescape_meta(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars().peekable();
    while let Some(c) = it.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match it.peek().copied() {
            Some('\\') => {
                it.next();
                out.push('\\');
            }
            Some('n') => {
                it.next();
                out.push('\n');
            }
            Some('r') => {
                it.next();
                out.push('\r');
            }
            Some('t') => {
                it.next();
                out.push('\t');
            }
            Some('x') => {
                let mut look = it.clone();
                look.next();
                let h: String = look.by_ref().take(2).collect();
                match u8::from_str_radix(&h, 16) {
                    Ok(b) if h.len() == 2 && b < 0x80 => {
                        it = look;
                        out.push(b as char);
                    }
                    _ => out.push('\\'),
                }
            }
            Some('u') => {
                let mut look = it.clone();
                look.next();
                if look.next() == Some('{') {
                    let h: String = look.by_ref().take_while(|&c| c != '}').collect();
                    if let Some(ch) = u32::from_str_radix(&h, 16).ok().and_then(char::from_u32) {
                        it = look;
                        out.push(ch);
                        continue;
                    }
                }
                out.push('\\');
            }
            _ => out.push('\\'),
        }
    }
    out
}

/// Rig-log CSV written row by row (the format [`Log::read_csv`] reads: metadata comments, the
/// header, the units line, then one line per sample; NaN as an empty cell), keeping nothing:
/// a long run streams its log through one.
pub struct CsvWriter<W: std::io::Write> {
    w: W,
    present: Vec<usize>,
    line: String,
    /// Decimals of the time column; `None`: the shortest text that reads back exactly.
    time_decimals: Option<usize>,
}

impl<W: std::io::Write> CsvWriter<W> {
    /// Writes the metadata comments and the header of the channels `present` (log indices).
    pub fn new(mut w: W, meta: &[(String, String)], present: &[usize]) -> std::io::Result<Self> {
        let mut s = String::with_capacity(256);
        for (k, v) in meta {
            let _ = writeln!(s, "# {}: {}", escape_meta(k, true), escape_meta(v, false));
        }
        s.push_str(TIME.name);
        for &i in present {
            s.push(',');
            s.push_str(CHANNELS[i].name);
        }
        s.push('\n');
        s.push_str("# units: ");
        s.push_str(TIME.unit);
        for &i in present {
            s.push(',');
            s.push_str(CHANNELS[i].unit);
        }
        s.push('\n');
        w.write_all(s.as_bytes())?;
        Ok(CsvWriter {
            w,
            present: present.to_vec(),
            line: s,
            time_decimals: Some(TIME.decimals),
        })
    }

    /// The time column at `decimals` (`None`: in full) instead of the logger's 0.1 ms.
    pub fn with_time_decimals(mut self, decimals: Option<usize>) -> Self {
        self.time_decimals = decimals;
        self
    }

    /// Writes one sample (each channel at its log resolution; a non-finite value as an empty
    /// cell).
    pub fn write_row(&mut self, t_s: f64, v: &[f64; N]) -> std::io::Result<()> {
        let s = &mut self.line;
        s.clear();
        match self.time_decimals {
            Some(d) => {
                let _ = write!(s, "{t_s:.d$}");
            }
            None => {
                let _ = write!(s, "{t_s}");
            }
        }
        for &i in &self.present {
            let x = v[i];
            if x.is_finite() {
                let _ = write!(s, ",{:.*}", CHANNELS[i].decimals, x);
            } else {
                s.push(',');
            }
        }
        s.push('\n');
        self.w.write_all(s.as_bytes())
    }

    /// Flushes and hands the writer back.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.w.flush()?;
        Ok(self.w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
        /// Whatever metadata a log carries (from an MCAP file: any text, line breaks, `:`, a key
        /// `units`, edge spaces), the CSV written reads back to the same metadata and samples.
        #[test]
        fn any_metadata_reads_back_as_written(
            meta in proptest::collection::vec(("\\PC{0,12}|units|\\s*:\\s*", "(\\PC|\n|\r|\t|\\\\){0,16}"), 0..6),
        ) {
            let mut log = Log::new("p");
            log.meta = meta.clone();
            log.push(&Sample { t_s: 0.01, v: [0.0; N] });
            let text = log.to_csv();
            let back = Log::parse_csv(&text, "p").map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            proptest::prop_assert_eq!(back.meta, meta);
            proptest::prop_assert_eq!(back.t, log.t);
        }
    }

    fn head() -> String {
        let names: Vec<&str> = CHANNELS.iter().map(|c| c.name).collect();
        let units: Vec<&str> = CHANNELS.iter().map(|c| c.unit).collect();
        format!(
            "# wave: wave2\nt_s,{}\n# units: s,{}\n",
            names.join(","),
            units.join(",")
        )
    }

    const ROW: &str = "0.00000,0.00000,0.00000,0.50001,6.0013,5.9952,0.6,1904.9,1906.7,-0.3,0.0000";

    #[test]
    fn round_trip() {
        let text = format!("{}0.0168,{ROW}\n0.0347,{ROW}\n", head());
        let log = Log::parse_csv(&text, "a.csv").unwrap();
        assert_eq!(log.len(), 2);
        assert_eq!(log.meta_value("wave"), Some("wave2"));
        let back = Log::parse_csv(&log.to_csv(), "b.csv").unwrap();
        assert_eq!(back.t, log.t);
        assert_eq!(back.cols, log.cols);
    }

    #[test]
    fn samples_closer_than_the_loggers_resolution_read_back_in_order() {
        // Found by the fuzzer: times 20 µs apart were written at 0.1 ms and read back repeated.
        for times in [
            vec![0.0, 2e-5, 3e-5, 0.0151, 0.0301],
            vec![1.0, 1.0 + 1e-13, 2.0],
            vec![0.0168, 0.0347],
        ] {
            let rows: String = times.iter().map(|t| format!("{t},{ROW}\n")).collect();
            let log = Log::parse_csv(&format!("{}{rows}", head()), "a.csv").unwrap();
            let back = Log::parse_csv(&log.to_csv(), "b.csv").unwrap();
            assert_eq!(back.len(), times.len());
            assert!(
                back.t.iter().zip(&times).all(|(b, t)| (b - t).abs() <= 0.5e-4),
                "{:?}",
                back.t
            );
        }
    }

    #[test]
    fn empty_cells_are_unmeasured_values_both_ways() {
        let gap = ROW.replacen("6.0013", "", 1);
        let text = format!("{}0.0168,{ROW}\n0.0347,{gap}\n", head());
        let log = Log::parse_csv(&text, "a.csv").unwrap();
        let air = log.col(crate::data::channels::ix::P_AIR).unwrap();
        assert_eq!(air[0], 6.0013);
        assert!(air[1].is_nan());
        let csv = log.to_csv();
        assert!(csv.contains("0.50001,,5.9952"), "{csv}");
        let back = Log::parse_csv(&csv, "b.csv").unwrap();
        assert!(back.col(crate::data::channels::ix::P_AIR).unwrap()[1].is_nan());
        assert_eq!(back.t, log.t);
    }

    #[test]
    fn malformed_inputs_name_file_and_line() {
        let cases = [
            (String::new(), 0, "empty"),
            (format!("{}0.01,{ROW}\n0.02,0.0,0.0", head()), 5, "truncated"),
            (
                format!("{}0.01,{}\n", head(), ROW.replacen("6.0013", "NaN", 1)),
                4,
                "finite",
            ),
            (
                format!("{}0.01,{}\n", head(), ROW.replacen("6.0013", "abc", 1)),
                4,
                "not a number",
            ),
            (format!("{}0.02,{ROW}\n0.01,{ROW}\n", head()), 5, "backwards"),
            (
                head().replace(",wt002_hook_N", ",wt002_hook"),
                2,
                "missing required column 'wt002_hook_N'",
            ),
            (head().replace(",wt003_wob_N", ",wt002_hook_N"), 2, "duplicate column"),
            (head().replace("s,m,m", "s,mm,m"), 3, "unit of 'heave_cmd_m' is 'mm'"),
            (
                format!("{}0.01,{}\n", head(), ROW.replacen("1904.9", "1e308", 1)),
                4,
                "column 'wt002_hook_N' is beyond",
            ),
            (format!("{}1e9,{ROW}\n", head()), 4, "column 't_s' is beyond"),
            (format!("{},{ROW}\n", head()), 4, "'' in column 't_s' is not a number"),
        ];
        for (text, line, what) in cases {
            let e = Log::parse_csv(&text, "x.csv").unwrap_err();
            assert_eq!(e.line, line, "{what}: {e}");
            assert!(e.to_string().starts_with("x.csv:"), "{e}");
            assert!(e.message.contains(what), "{what}: {e}");
        }
    }
}
