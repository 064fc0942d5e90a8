//! Recording that survives: frames to MCAP in small chunks, and recovery of cut-off files.
//!
//! # File layout
//! - Topic [`FRAME_TOPIC`] (`/rig/frame`): one JSON message per frame,
//!   `{"t_s":…, "heave_cmd_m":…, …, "drive_torque_sp_Nm":…, "mode":"follow", "alarms":0}`,
//!   schema `crowntwin.bridge.Frame` (encoding `jsonschema`, message encoding `json`: what
//!   Foxglove reads). The channel metadata carries the units: `units.<channel> = <unit>` per
//!   channel and `units` as one JSON object. Non-finite values are written as `null` and read
//!   back as NaN. Log time = PC wall clock [ns since UNIX epoch] when the frame was recorded;
//!   publish time = rig time `t_s` in ns (clamped at 0).
//! - Topic [`STATS_TOPIC`] (`/bridge/stats`): the source's [`BridgeStats`] as JSON, about once a
//!   second.
//!
//! # Crash tolerance
//! Chunks are buffered in memory (mcap's `disable_seeking` mode, so nothing is patched in
//! place) and a chunk is finished, flushed and synced to disk (`fdatasync`) every
//! `chunk_messages` messages or `chunk_interval_ms`, whichever comes first — on a quiet peer
//! too: [`McapRecorder::tick`] closes a chunk whose interval has passed without a new frame
//! (the bridge calls it while it waits). A `kill -9` or a power cut therefore loses at most the
//! open chunk, one interval; everything before it is complete records. The summary and footer
//! are missing then, and [`read_recording`] (or [`crate::data::load_log`]) reads such a file
//! linearly up to the last complete chunk and reports the cut.
//!
//! # Never overwrite
//! [`McapRecorder::create`] never replaces a file: an existing name gets the next free
//! `NAME.1.mcap`, `NAME.2.mcap`, … ([`crate::data::output::next_free`]), and so does each
//! roll-over file; [`RecordSummary::files`] says which names were written.
//! [`McapRecorder::create_replacing`] is `--force`.
//!
//! # Memory
//! The open chunk is bounded (≤ `chunk_messages` messages). The only state that grows is
//! mcap's in-memory chunk index (one small record per chunk, ≈ 100 B; at the default one chunk
//! per second that is ≈ 0.36 MB per 10 h). `max_chunks_per_file` bounds even that by rolling
//! over to `NAME.1.mcap`, `NAME.2.mcap`, … .

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::{Map, Value};

use super::{BridgeError, BridgeStats, CHANNELS, Frame, FrameSource, Mode, N_CHANNELS};
use crate::data::output;

/// Topic of the frames (the one definition is [`crate::data::mcap_io::FRAME_TOPIC`]).
pub use crate::data::mcap_io::FRAME_TOPIC;
/// Topic of the bridge counters.
pub const STATS_TOPIC: &str = "/bridge/stats";
/// Schema name of a frame message.
pub const FRAME_SCHEMA: &str = "crowntwin.bridge.Frame";

/// Recorder settings (`[record]` in `bridge.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderConfig {
    /// Finish a chunk after this many messages.
    pub chunk_messages: usize,
    /// Finish a chunk at least this often [ms].
    pub chunk_interval_ms: u64,
    /// Chunk compression: `"zstd"`, `"lz4"` or `"none"`.
    pub compression: String,
    /// Roll over to a new file after this many chunks (0 = never).
    pub max_chunks_per_file: u64,
    /// Write a stats message this often [ms] (0 = never).
    pub stats_interval_ms: u64,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            chunk_messages: 500,
            chunk_interval_ms: 1000,
            compression: "zstd".into(),
            max_chunks_per_file: 0,
            stats_interval_ms: 1000,
        }
    }
}

/// Largest `chunk_messages`: a chunk is held in memory until it is written.
pub const MAX_CHUNK_MESSAGES: usize = 100_000;
/// Largest `chunk_interval_ms` (1 min: what a kill may take away).
pub const MAX_CHUNK_INTERVAL_MS: u64 = 60_000;

impl RecorderConfig {
    /// Checks the bounds: `chunk_messages` in 1..=[`MAX_CHUNK_MESSAGES`], `chunk_interval_ms`
    /// in 1..=[`MAX_CHUNK_INTERVAL_MS`], a known compression.
    pub fn validate(&self) -> Result<(), BridgeError> {
        let bad = |message: String| BridgeError::Config {
            path: "[record]".into(),
            message,
        };
        if !(1..=MAX_CHUNK_MESSAGES).contains(&self.chunk_messages) {
            return Err(bad(format!(
                "chunk_messages = {} must be in 1..={MAX_CHUNK_MESSAGES}",
                self.chunk_messages
            )));
        }
        if !(1..=MAX_CHUNK_INTERVAL_MS).contains(&self.chunk_interval_ms) {
            return Err(bad(format!(
                "chunk_interval_ms = {} must be in 1..={MAX_CHUNK_INTERVAL_MS}",
                self.chunk_interval_ms
            )));
        }
        if !matches!(self.compression.as_str(), "zstd" | "lz4" | "none" | "") {
            return Err(bad(format!(
                "compression {:?}: use zstd, lz4 or none",
                self.compression
            )));
        }
        Ok(())
    }
}

fn mcap_err(context: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Mcap {
        context: context.into(),
        message: e.to_string(),
    }
}

/// The JSON schema of a frame message.
pub fn frame_json_schema() -> Value {
    let mut props = Map::new();
    props.insert(
        "t_s".into(),
        serde_json::json!({"type": "number", "description": "rig clock [s]"}),
    );
    for (name, unit) in CHANNELS {
        props.insert(
            name.into(),
            serde_json::json!({"type": ["number", "null"], "description": format!("[{unit}]")}),
        );
    }
    props.insert(
        "mode".into(),
        serde_json::json!({"type": "string", "enum": ["follow", "fb", "ff", "ffb"]}),
    );
    props.insert(
        "alarms".into(),
        serde_json::json!({"type": "integer", "minimum": 0, "description": "PLC alarm bits"}),
    );
    let mut required: Vec<&str> = vec!["t_s"];
    required.extend(CHANNELS.iter().map(|(n, _)| *n));
    required.push("mode");
    required.push("alarms");
    serde_json::json!({
        "title": FRAME_SCHEMA,
        "type": "object",
        "properties": props,
        "required": required,
    })
}

/// Encode a frame as the JSON message body.
pub fn encode_frame_json(f: &Frame) -> Vec<u8> {
    let mut m = Map::new();
    m.insert("t_s".into(), Value::from(f.t_s));
    for (i, (name, _)) in CHANNELS.iter().enumerate() {
        // serde_json turns NaN/inf into null.
        m.insert((*name).into(), Value::from(f.values[i]));
    }
    m.insert("mode".into(), Value::from(f.mode.as_str()));
    m.insert("alarms".into(), Value::from(f.alarms));
    serde_json::to_vec(&Value::Object(m)).unwrap_or_default()
}

/// Decode a JSON message body into a frame.
pub fn decode_frame_json(data: &[u8]) -> Result<Frame, BridgeError> {
    decode_frame_json_inner(data).map_err(|m| mcap_err("frame json", m))
}

/// A frame message that is not a frame.
#[derive(Debug, thiserror::Error)]
enum FrameError {
    #[error("{0}")]
    Json(serde_json::Error),
    #[error("frame is not a JSON object")]
    NotObject,
    #[error("{0} is not a number")]
    NotNumber(String),
    #[error("{0} missing")]
    Missing(String),
    #[error("mode missing or unknown")]
    Mode,
    #[error("alarms missing or out of range")]
    Alarms,
}

fn decode_frame_json_inner(data: &[u8]) -> Result<Frame, FrameError> {
    let v: Value = serde_json::from_slice(data).map_err(FrameError::Json)?;
    let o = v.as_object().ok_or(FrameError::NotObject)?;
    let num = |k: &str| -> Result<f64, FrameError> {
        match o.get(k) {
            Some(Value::Null) => Ok(f64::NAN),
            Some(x) => x.as_f64().ok_or_else(|| FrameError::NotNumber(k.to_string())),
            None => Err(FrameError::Missing(k.to_string())),
        }
    };
    let t_s = num("t_s")?;
    let mut values = [0.0; N_CHANNELS];
    for (i, (name, _)) in CHANNELS.iter().enumerate() {
        values[i] = num(name)?;
    }
    let mode = o
        .get("mode")
        .and_then(Value::as_str)
        .and_then(Mode::parse)
        .ok_or(FrameError::Mode)?;
    let alarms = o
        .get("alarms")
        .and_then(Value::as_u64)
        .and_then(|a| u32::try_from(a).ok())
        .ok_or(FrameError::Alarms)?;
    Ok(Frame {
        t_s,
        values,
        mode,
        alarms,
    })
}

/// The recording's file: `flush` (which mcap calls when it finishes a chunk) also syncs the
/// data to disk, so a finished chunk survives a power cut, not only a kill.
#[derive(Debug)]
pub struct SyncFile(File);

impl std::io::Write for SyncFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.sync_data()
    }
}

impl std::io::Seek for SyncFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos)
    }
}

/// Writes frames (and stats) to MCAP, chunk by chunk.
pub struct McapRecorder {
    /// The output rule: the files opened are never its inputs.
    policy: output::Policy,
    cfg: RecorderConfig,
    base: PathBuf,
    file_index: u64,
    writer: Option<mcap::Writer<BufWriter<SyncFile>>>,
    replace: bool,
    frame_ch: u16,
    stats_ch: u16,
    seq: u32,
    in_chunk: usize,
    chunks_in_file: u64,
    last_flush: Instant,
    last_stats: Option<Instant>,
    frames: u64,
    files: Vec<PathBuf>,
}

/// What a finished recording wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// Frames written.
    pub frames: u64,
}

/// The recording in words: frames and files.
impl std::fmt::Display for RecordSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let files: Vec<String> = self.files.iter().map(|p| p.display().to_string()).collect();
        write!(
            f,
            "{} frame{} in {}",
            self.frames,
            if self.frames == 1 { "" } else { "s" },
            files.join(", ")
        )
    }
}

impl McapRecorder {
    /// Create `path` — or, when it exists, the next free `NAME.k.mcap` — and write the header,
    /// schema and channels. Roll-over files take free names the same way.
    pub fn create(path: impl AsRef<Path>, cfg: RecorderConfig) -> Result<Self, BridgeError> {
        Self::open(path.as_ref(), cfg, false)
    }

    /// Like [`McapRecorder::create`], but replaces an existing `path` (`--force`).
    pub fn create_replacing(path: impl AsRef<Path>, cfg: RecorderConfig) -> Result<Self, BridgeError> {
        Self::open(path.as_ref(), cfg, true)
    }

    /// A recorder under the output rule `policy` ([`output::Policy`]): `--force` replaces an
    /// existing file, else the next free name is taken; no file it opens (the first or a
    /// roll-over) is ever one of the policy's inputs, such as the bridge's own replay source.
    pub fn create_under(
        path: impl AsRef<Path>,
        cfg: RecorderConfig,
        policy: &output::Policy,
    ) -> Result<Self, BridgeError> {
        let path = path.as_ref();
        policy.file_numbered(path)?;
        Self::open_with(path, cfg, policy.force(), policy.clone())
    }

    fn open(path: &Path, cfg: RecorderConfig, replace: bool) -> Result<Self, BridgeError> {
        Self::open_with(path, cfg, replace, output::Policy::default())
    }

    fn open_with(path: &Path, cfg: RecorderConfig, replace: bool, policy: output::Policy) -> Result<Self, BridgeError> {
        cfg.validate()?;
        let mut r = McapRecorder {
            policy,
            replace,
            cfg,
            base: path.to_path_buf(),
            file_index: 0,
            writer: None,
            frame_ch: 0,
            stats_ch: 0,
            seq: 0,
            in_chunk: 0,
            chunks_in_file: 0,
            last_flush: Instant::now(),
            last_stats: None,
            frames: 0,
            files: Vec::new(),
        };
        r.open_file()?;
        Ok(r)
    }

    fn file_path(&self) -> PathBuf {
        if self.file_index == 0 {
            return self.base.clone();
        }
        let stem = self
            .base
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "recording".into());
        self.base.with_file_name(format!("{stem}.{}.mcap", self.file_index))
    }

    fn open_file(&mut self) -> Result<(), BridgeError> {
        let wanted = self.file_path();
        let (path, file) = if self.replace {
            self.policy.not_an_input(&wanted)?;
            let f = File::create(&wanted).map_err(|e| BridgeError::io(format!("create {}", wanted.display()), e))?;
            (wanted, f)
        } else {
            // next_free then create_new: a file that appears in between is not overwritten
            // either (the create fails and the next name is tried).
            let mut attempt = 0;
            loop {
                let p = output::next_free(&wanted);
                match output::create_new(&p) {
                    Ok(f) => break (p, f),
                    Err(output::OutputError::Exists { .. }) if attempt < 100 => attempt += 1,
                    Err(e) => return Err(BridgeError::Output(e)),
                }
            }
        };
        output::sync_dir(&path);
        let file = SyncFile(file);
        let compression = match self.cfg.compression.as_str() {
            "zstd" => Some(mcap::Compression::Zstd),
            "lz4" => Some(mcap::Compression::Lz4),
            "none" | "" => None,
            other => {
                return Err(BridgeError::Config {
                    path: "[record]".into(),
                    message: format!("compression {other:?}: use zstd, lz4 or none"),
                });
            }
        };
        let opts = mcap::WriteOptions::new()
            .profile("")
            .library(format!("crowntwin-bridge {}", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            // Bounded by chunk_messages; the size limit is only a backstop.
            .chunk_size(Some(4 * 1024 * 1024))
            .disable_seeking(true);
        let mut w = mcap::Writer::with_options(BufWriter::new(file), opts).map_err(|e| mcap_err("open", e))?;
        let schema = serde_json::to_vec(&frame_json_schema()).unwrap_or_default();
        let sid = w
            .add_schema(FRAME_SCHEMA, "jsonschema", &schema)
            .map_err(|e| mcap_err("schema", e))?;
        let mut meta = BTreeMap::new();
        let mut units = Map::new();
        units.insert("t_s".into(), Value::from("s"));
        for (n, u) in CHANNELS {
            meta.insert(format!("units.{n}"), u.to_string());
            units.insert(n.into(), Value::from(u));
        }
        meta.insert("units.t_s".into(), "s".into());
        meta.insert(
            "units".into(),
            serde_json::to_string(&Value::Object(units)).unwrap_or_default(),
        );
        meta.insert("channels".into(), CHANNELS.map(|c| c.0).join(","));
        self.frame_ch = w
            .add_channel(sid, FRAME_TOPIC, "json", &meta)
            .map_err(|e| mcap_err("channel", e))?;
        let stats_schema = serde_json::json!({"title": "crowntwin.bridge.Stats", "type": "object"});
        let ssid = w
            .add_schema(
                "crowntwin.bridge.Stats",
                "jsonschema",
                &serde_json::to_vec(&stats_schema).unwrap_or_default(),
            )
            .map_err(|e| mcap_err("schema", e))?;
        self.stats_ch = w
            .add_channel(ssid, STATS_TOPIC, "json", &BTreeMap::new())
            .map_err(|e| mcap_err("channel", e))?;
        // Put header, schemas and channels on disk at once.
        w.flush().map_err(|e| mcap_err("flush", e))?;
        self.writer = Some(w);
        self.chunks_in_file = 0;
        self.in_chunk = 0;
        self.last_flush = Instant::now();
        self.files.push(path);
        Ok(())
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<SyncFile>>, BridgeError> {
        self.writer
            .as_mut()
            .ok_or_else(|| mcap_err("write", "recorder already finished"))
    }

    /// Record a frame with its PC log time [ns since the UNIX epoch].
    pub fn write_frame(&mut self, f: &Frame, log_time_ns: u64) -> Result<(), BridgeError> {
        let data = encode_frame_json(f);
        let publish = if f.t_s.is_finite() && f.t_s > 0.0 {
            (f.t_s * 1e9) as u64
        } else {
            0
        };
        let ch = self.frame_ch;
        self.write(ch, log_time_ns, publish, &data)?;
        self.frames += 1;
        Ok(())
    }

    /// Record the counters if the stats interval has passed.
    pub fn maybe_write_stats(&mut self, s: &BridgeStats, log_time_ns: u64) -> Result<(), BridgeError> {
        if self.cfg.stats_interval_ms == 0 {
            return Ok(());
        }
        let due = self
            .last_stats
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(self.cfg.stats_interval_ms));
        if due {
            self.last_stats = Some(Instant::now());
            let data = serde_json::to_vec(s).unwrap_or_default();
            let ch = self.stats_ch;
            self.write(ch, log_time_ns, log_time_ns, &data)?;
        }
        Ok(())
    }

    fn write(&mut self, channel_id: u16, log_time: u64, publish_time: u64, data: &[u8]) -> Result<(), BridgeError> {
        let sequence = self.seq;
        self.seq = self.seq.wrapping_add(1);
        self.writer()?
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                },
                data,
            )
            .map_err(|e| mcap_err("write", e))?;
        self.in_chunk += 1;
        if self.in_chunk >= self.cfg.chunk_messages.max(1)
            || self.last_flush.elapsed() >= Duration::from_millis(self.cfg.chunk_interval_ms)
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Close the open chunk if its interval has passed (call it while waiting for a quiet
    /// peer: the frames already received reach the disk within one `chunk_interval_ms`).
    pub fn tick(&mut self) -> Result<(), BridgeError> {
        if self.in_chunk > 0 && self.last_flush.elapsed() >= Duration::from_millis(self.cfg.chunk_interval_ms) {
            self.flush()?;
        }
        Ok(())
    }

    /// The files written so far (the first is the recording's name).
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Finish the open chunk and push it to the disk (what a crash can no longer take away).
    pub fn flush(&mut self) -> Result<(), BridgeError> {
        if self.in_chunk == 0 {
            return Ok(());
        }
        self.writer()?.flush().map_err(|e| mcap_err("flush", e))?;
        self.in_chunk = 0;
        self.chunks_in_file += 1;
        self.last_flush = Instant::now();
        if self.cfg.max_chunks_per_file > 0 && self.chunks_in_file >= self.cfg.max_chunks_per_file {
            self.close_file()?;
            self.file_index += 1;
            self.open_file()?;
        }
        Ok(())
    }

    fn close_file(&mut self) -> Result<(), BridgeError> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| mcap_err("finish", e))?;
            let mut bw = w.into_inner();
            std::io::Write::flush(&mut bw).map_err(|e| BridgeError::io("flush mcap", e))?;
        }
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Write the summary and footer and close the file.
    pub fn finish(mut self) -> Result<RecordSummary, BridgeError> {
        self.flush()?;
        self.close_file()?;
        Ok(RecordSummary {
            files: std::mem::take(&mut self.files),
            frames: self.frames,
        })
    }
}

/// What [`read_recording`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// Frames in file order.
    pub frames: Vec<Frame>,
    /// Stats messages.
    pub stats: Vec<BridgeStats>,
    /// Units from the frame channel's metadata (channel → unit).
    pub units: BTreeMap<String, String>,
    /// `true` when the file ended properly (footer and end magic); `false` when it was cut.
    pub complete: bool,
    /// What stopped the reader early (a cut file), if anything.
    pub error: Option<String>,
}

/// Read every frame of a recording, complete or cut off (no summary needed).
///
/// A file cut anywhere — inside the magic, the header, a chunk or the summary — yields the
/// frames of every chunk that was complete, `complete = false` and the reader's message; it is
/// an `Err` only when the file cannot be opened.
pub fn read_recording(path: impl AsRef<Path>) -> Result<Recovered, BridgeError> {
    let path = path.as_ref();
    let mut src = McapSource::open(path)?;
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame_lenient() {
        frames.push(f);
    }
    Ok(Recovered {
        frames,
        stats: std::mem::take(&mut src.stats_msgs),
        units: src.units.clone(),
        complete: src.error.is_none(),
        error: src.error.clone(),
    })
}

/// Replays a recording (topic [`FRAME_TOPIC`]) as a [`FrameSource`], streaming (memory does
/// not grow with the file) and tolerant of a cut-off end. Wrap it in
/// [`super::replay::Paced`] for real-time playback.
pub struct McapSource {
    path: PathBuf,
    reader: crate::data::mcap_io::Records<BufReader<crate::data::input::Bounded<File>>>,
    units: BTreeMap<String, String>,
    stats_msgs: Vec<BridgeStats>,
    keep_stats: bool,
    error: Option<String>,
    received: u64,
    delivered: u64,
    malformed: u64,
}

impl McapSource {
    /// Open a recording for replay.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BridgeError> {
        let path = path.as_ref().to_path_buf();
        let file = crate::data::input::open(&path, crate::data::input::Kind::Log)?;
        Ok(McapSource {
            reader: crate::data::mcap_io::Records::new(BufReader::new(file)),
            path,
            units: BTreeMap::new(),
            stats_msgs: Vec::new(),
            keep_stats: true,
            error: None,
            received: 0,
            delivered: 0,
            malformed: 0,
        })
    }

    /// Whether the file was cut (known once the reader reached the cut).
    pub fn truncated(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn next_frame_lenient(&mut self) -> Option<Frame> {
        use crate::data::mcap_io::{RecordsError, StreamRecord};
        loop {
            let (header, data) = match self.reader.next_record()? {
                Err(RecordsError::Io(e)) => {
                    self.error = Some(e.to_string());
                    return None;
                }
                Err(RecordsError::Mcap(e)) => {
                    self.error = Some(e);
                    return None;
                }
                Ok(StreamRecord::Metadata(_)) => continue,
                Ok(StreamRecord::Message { header, data }) => (header, data),
            };
            self.received += 1;
            let Some(channel) = self.reader.channel(header.channel_id) else {
                // A message before (or without) its channel: not ours to interpret.
                self.malformed += 1;
                continue;
            };
            if channel.topic == FRAME_TOPIC {
                if self.units.is_empty() {
                    for (k, v) in &channel.metadata {
                        if let Some(ch) = k.strip_prefix("units.") {
                            self.units.insert(ch.to_string(), v.clone());
                        }
                    }
                }
                match decode_frame_json(&data) {
                    Ok(f) => {
                        self.delivered += 1;
                        return Some(f);
                    }
                    Err(_) => self.malformed += 1,
                }
            } else if channel.topic == crate::data::mcap_io::LOG_TOPIC {
                // A run's log: the same channels; mode and alarms are not logged.
                match crate::data::mcap_io::decode_sample_json(&data) {
                    Ok((t_s, values, _)) if t_s.is_finite() => {
                        self.delivered += 1;
                        return Some(Frame {
                            t_s,
                            values,
                            mode: Mode::Follow,
                            alarms: 0,
                        });
                    }
                    _ => self.malformed += 1,
                }
            } else if channel.topic == STATS_TOPIC && self.keep_stats {
                if let Ok(s) = serde_json::from_slice::<BridgeStats>(&data) {
                    self.stats_msgs.push(s);
                }
                // Bounded: replay keeps only the last few.
                if self.stats_msgs.len() > 4096 {
                    self.stats_msgs.drain(..2048);
                }
            }
        }
    }
}

impl FrameSource for McapSource {
    /// The next frame; a file that is cut off ends the stream after its last complete chunk,
    /// but a file unreadable before its first frame is an error.
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        match self.next_frame_lenient() {
            Some(f) => Ok(Some(f)),
            None => match &self.error {
                Some(e) if self.delivered == 0 => Err(mcap_err(&format!("read {}", self.path.display()), e)),
                _ => Ok(None),
            },
        }
    }
    fn stats(&self) -> BridgeStats {
        BridgeStats {
            received: self.received,
            delivered: self.delivered,
            malformed: self.malformed,
            ..BridgeStats::default()
        }
    }
    fn describe(&self) -> String {
        format!("mcap {}", self.path.display())
    }
}
