//! MCAP recording of rig logs and simulation runs, readable by the official `mcap` tools,
//! Foxglove and Rerun: JSON messages with a JSON Schema (`jsonschema` encoding), one message
//! per log sample on topic `/rig/log` (the rig-log channels, in their log units), and
//! optional extra topics (e.g. `/sim/truth`: the plant's internal states). Units go into the
//! channel metadata (`unit.<field>`); the log's metadata comments go into an MCAP Metadata
//! record named `rig_log`, so a CSV → MCAP → CSV round trip keeps them.
//!
//! [`read_log`] also reads bridge recordings (topic [`FRAME_TOPIC`], `/rig/frame`: the same
//! channel names and units, `null` for a value not measured), streaming and bounded (no record
//! longer than [`MAX_RECORD_BYTES`]), and a file cut off by a kill up to its last complete
//! chunk.

use crate::data::channels::{CHANNELS, N, TIME};
use crate::data::csvlog::Log;
use crate::data::input::{self, InputError};
use crate::data::output::{AtomicFile, OutputError};
use crate::data::{MAX_ABS_VALUE, MAX_TIME_S};
use std::collections::BTreeMap;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::Path;

/// Topic of the rig-log channels.
pub const LOG_TOPIC: &str = "/rig/log";
/// Topic of a bridge recording's frames (same channel names and units as [`LOG_TOPIC`], plus
/// `mode` and `alarms`).
pub const FRAME_TOPIC: &str = "/rig/frame";
/// Largest MCAP record (or decompressed chunk) a reader accepts [bytes]: crowntwin writes
/// chunks of at most 4 MiB; a header claiming more is a corrupt file, not an allocation.
pub const MAX_RECORD_BYTES: usize = 64 * 1024 * 1024;
const META_NAME: &str = "rig_log";

/// MCAP problems.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// File-system error.
    #[error("{file}: {cause}")]
    Io {
        /// The file.
        file: String,
        /// Cause.
        cause: std::io::Error,
    },
    /// The MCAP library refused.
    #[error("{file}: MCAP: {message}")]
    Mcap {
        /// The file.
        file: String,
        /// Message.
        message: String,
    },
    /// Content is not what crowntwin expects.
    #[error("{file}: {message}")]
    Content {
        /// The file.
        file: String,
        /// Message.
        message: String,
    },
    /// The input is not a regular file or is too large.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// An extra topic: field names with units, and rows of values at the log's times.
#[derive(Debug, Clone, Default)]
pub struct ExtraTopic {
    /// Topic name, e.g. `/sim/truth`.
    pub topic: String,
    /// Field names and units.
    pub fields: Vec<(String, String)>,
    /// Rows: time, values (one per field).
    pub rows: Vec<(f64, Vec<f64>)>,
}

fn schema_for(title: &str, fields: &[(&str, &str)]) -> String {
    let mut props = serde_json::Map::new();
    props.insert(
        "t_s".into(),
        serde_json::json!({"type": "number", "description": "time, s"}),
    );
    for (name, unit) in fields {
        props.insert(
            (*name).into(),
            serde_json::json!({"type": "number", "description": format!("unit: {unit}")}),
        );
    }
    serde_json::json!({"title": title, "type": "object", "properties": props}).to_string()
}

/// An extra topic declared in a [`Recorder`] ([`Recorder::add_topic`]).
#[derive(Debug, Clone)]
pub struct TopicChannel {
    id: u16,
    fields: Vec<String>,
    seq: u32,
}

/// MCAP writer for crowntwin topics.
pub struct Recorder<W: Write + Seek> {
    w: mcap::Writer<W>,
    file: String,
    log_channel: u16,
    seq: u32,
}

impl<W: Write + Seek> Recorder<W> {
    fn mcap_err(&self, e: mcap::McapError) -> McapError {
        McapError::Mcap {
            file: self.file.clone(),
            message: e.to_string(),
        }
    }

    /// Starts a recording; `meta` goes into the `rig_log` metadata record.
    pub fn new(writer: W, file: &str, meta: &[(String, String)]) -> Result<Self, McapError> {
        let me = |e: mcap::McapError| McapError::Mcap {
            file: file.to_string(),
            message: e.to_string(),
        };
        let mut w = mcap::WriteOptions::new()
            .profile("")
            .chunk_size(Some(256 * 1024))
            .create(writer)
            .map_err(me)?;
        let fields: Vec<(&str, &str)> = CHANNELS.iter().map(|c| (c.name, c.unit)).collect();
        let schema = w
            .add_schema(
                "crowntwin.RigLog",
                "jsonschema",
                schema_for("crowntwin.RigLog", &fields).as_bytes(),
            )
            .map_err(me)?;
        let mut md = BTreeMap::new();
        md.insert(format!("unit.{}", TIME.name), TIME.unit.to_string());
        for c in CHANNELS {
            md.insert(format!("unit.{}", c.name), c.unit.to_string());
        }
        let log_channel = w.add_channel(schema, LOG_TOPIC, "json", &md).map_err(me)?;
        let metadata: BTreeMap<String, String> = meta.iter().cloned().collect();
        w.write_metadata(&mcap::records::Metadata {
            name: META_NAME.into(),
            metadata,
        })
        .map_err(me)?;
        Ok(Recorder {
            w,
            file: file.to_string(),
            log_channel,
            seq: 0,
        })
    }

    /// Writes one log sample (values in log units; NaN for a missing channel is skipped).
    pub fn write_sample(&mut self, t_s: f64, v: &[f64; N]) -> Result<(), McapError> {
        let mut obj = serde_json::Map::new();
        obj.insert("t_s".into(), serde_json::json!(t_s));
        for (c, x) in CHANNELS.iter().zip(v) {
            if x.is_finite() {
                obj.insert(c.name.into(), serde_json::json!(x));
            }
        }
        let data = serde_json::Value::Object(obj).to_string();
        let ns = (t_s.max(0.0) * 1e9).round() as u64;
        self.seq = self.seq.wrapping_add(1);
        let hdr = mcap::records::MessageHeader {
            channel_id: self.log_channel,
            sequence: self.seq,
            log_time: ns,
            publish_time: ns,
        };
        self.w
            .write_to_known_channel(&hdr, data.as_bytes())
            .map_err(|e| self.mcap_err(e))
    }

    /// Writes an extra topic.
    pub fn write_topic(&mut self, topic: &ExtraTopic) -> Result<(), McapError> {
        let mut ch = self.add_topic(&topic.topic, &topic.fields)?;
        for (t, vals) in &topic.rows {
            self.write_topic_row(&mut ch, *t, vals)?;
        }
        Ok(())
    }

    /// Declares an extra topic (fields with units) whose rows come later, interleaved with
    /// the log's samples ([`Recorder::write_topic_row`]): a run streams its topics this way.
    pub fn add_topic(&mut self, topic: &str, fields: &[(String, String)]) -> Result<TopicChannel, McapError> {
        let names: Vec<(&str, &str)> = fields.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        let title = format!("crowntwin{}", topic.replace('/', "."));
        let schema = self
            .w
            .add_schema(&title, "jsonschema", schema_for(&title, &names).as_bytes())
            .map_err(|e| self.mcap_err(e))?;
        let md: BTreeMap<String, String> = fields.iter().map(|(n, u)| (format!("unit.{n}"), u.clone())).collect();
        let id = self
            .w
            .add_channel(schema, topic, "json", &md)
            .map_err(|e| self.mcap_err(e))?;
        Ok(TopicChannel {
            id,
            fields: fields.iter().map(|(n, _)| n.clone()).collect(),
            seq: 0,
        })
    }

    /// Writes one row of a declared topic (a non-finite value is left out of the message).
    pub fn write_topic_row(&mut self, ch: &mut TopicChannel, t_s: f64, vals: &[f64]) -> Result<(), McapError> {
        let mut obj = serde_json::Map::new();
        obj.insert("t_s".into(), serde_json::json!(t_s));
        for (name, x) in ch.fields.iter().zip(vals) {
            if x.is_finite() {
                obj.insert(name.clone(), serde_json::json!(x));
            }
        }
        let ns = (t_s.max(0.0) * 1e9).round() as u64;
        let hdr = mcap::records::MessageHeader {
            channel_id: ch.id,
            sequence: ch.seq,
            log_time: ns,
            publish_time: ns,
        };
        ch.seq = ch.seq.wrapping_add(1);
        self.w
            .write_to_known_channel(&hdr, serde_json::Value::Object(obj).to_string().as_bytes())
            .map_err(|e| self.mcap_err(e))
    }

    /// Finishes the chunk in progress so the file is readable up to here.
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.w.flush().map_err(|e| self.mcap_err(e))
    }

    /// Writes the summary and footer.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.w.finish().map_err(|e| self.mcap_err(e))?;
        let file = self.file.clone();
        self.w
            .into_inner()
            .flush()
            .map_err(|cause| McapError::Io { file, cause })
    }
}

/// Writes a log (and extra topics) to an MCAP file, atomically (a temporary file renamed
/// over `path` once complete).
pub fn write_log(log: &Log, extras: &[ExtraTopic], path: &Path) -> Result<(), McapError> {
    let file = path.display().to_string();
    let mut out = AtomicFile::create(path)?;
    {
        let mut rec = Recorder::new(BufWriter::new(out.file()), &file, &log.meta)?;
        let mut v = [f64::NAN; N];
        for (r, &t) in log.t.iter().enumerate() {
            for (i, slot) in v.iter_mut().enumerate() {
                *slot = log.cols[i].as_ref().and_then(|c| c.get(r).copied()).unwrap_or(f64::NAN);
            }
            rec.write_sample(t, &v)?;
        }
        for x in extras {
            rec.write_topic(x)?;
        }
        rec.finish()?;
    }
    Ok(out.commit()?)
}

/// The fields of a message that a rig log does not hold (not `t_s`, a channel, `mode` or
/// `alarms`).
fn unknown_fields(data: &[u8]) -> Vec<String> {
    let Ok(serde_json::Value::Object(o)) = serde_json::from_slice::<serde_json::Value>(data) else {
        return Vec::new();
    };
    o.keys()
        .filter(|k| !matches!(k.as_str(), "t_s" | "mode" | "alarms") && !CHANNELS.iter().any(|c| c.name == k.as_str()))
        .cloned()
        .collect()
}

/// One message of [`LOG_TOPIC`] or [`FRAME_TOPIC`]: time, the channels (NaN where absent or
/// `null`) and the mode a frame carries. `Err` names what is wrong.
pub fn decode_sample_json(data: &[u8]) -> Result<(f64, [f64; N], Option<String>), String> {
    let v: serde_json::Value = serde_json::from_slice(data).map_err(|e| format!("not JSON: {e}"))?;
    let o = v.as_object().ok_or("not a JSON object")?;
    let t = o.get("t_s").and_then(|x| x.as_f64()).ok_or("no t_s")?;
    let mut row = [f64::NAN; N];
    for (i, c) in CHANNELS.iter().enumerate() {
        match o.get(c.name) {
            None | Some(serde_json::Value::Null) => {}
            Some(x) => row[i] = x.as_f64().ok_or_else(|| format!("{} is not a number", c.name))?,
        }
    }
    let mode = o.get("mode").and_then(|m| m.as_str()).map(str::to_string);
    Ok((t, row, mode))
}

/// Reads the rig log of an MCAP file: topic [`LOG_TOPIC`] (a run's file) or, when it has none,
/// [`FRAME_TOPIC`] (a bridge recording). Streams the file; a file cut off (no footer) gives the
/// messages of its complete chunks and a `recovered` metadata entry with the reader's message.
/// Time must increase strictly from message to message of a topic, as in a CSV log; a repeated
/// or backward stamp is an error naming the message. Fields of a message that are no channel
/// (nor `t_s`, `mode`, `alarms`) are named in [`Log::unknown`].
pub fn read_log(path: &Path) -> Result<Log, McapError> {
    let file = path.display().to_string();
    let f = input::open(path, input::Kind::Log)?;
    read_log_from(std::io::BufReader::new(f), &file).map_err(|e| match e {
        McapError::Io { cause, .. } if cause.kind() == std::io::ErrorKind::FileTooLarge => {
            McapError::Input(input::read_error(path, input::Kind::Log, cause))
        }
        e => e,
    })
}

/// [`read_log`] from any reader; `file` names it in errors.
pub fn read_log_from(input: impl Read, file: &str) -> Result<Log, McapError> {
    let file = file.to_string();
    let content = |message: String| McapError::Content {
        file: file.clone(),
        message,
    };
    let mut records = Records::new(input);
    let mut meta: Vec<(String, String)> = Vec::new();
    let mut log_rows: Vec<(f64, [f64; N])> = Vec::new();
    let mut frame_rows: Vec<(f64, [f64; N])> = Vec::new();
    let mut mode: Option<String> = None;
    let mut cut: Option<String> = None;
    let mut n_msg = 0u64;
    let mut unknown: Vec<String> = Vec::new();
    let mut last_t = [f64::NEG_INFINITY; 2];
    while let Some(event) = records.next_record() {
        match event {
            Err(RecordsError::Io(source)) => {
                return Err(McapError::Io {
                    file: file.clone(),
                    cause: source,
                });
            }
            Err(RecordsError::Mcap(e)) => {
                cut = Some(e);
                break;
            }
            Ok(StreamRecord::Metadata(m)) if m.name == META_NAME => {
                meta = m.metadata.into_iter().collect();
            }
            Ok(StreamRecord::Metadata(_)) => {}
            Ok(StreamRecord::Message { header, data }) => {
                n_msg += 1;
                let (rows, topic) = match records.channel(header.channel_id).map(|c| c.topic.as_str()) {
                    Some(LOG_TOPIC) => (&mut log_rows, 0),
                    Some(FRAME_TOPIC) => (&mut frame_rows, 1),
                    _ => continue,
                };
                let (t, row, m) = decode_sample_json(&data)
                    .map_err(|e| content(format!("message {n_msg} (sequence {}): {e}", header.sequence)))?;
                if unknown.len() < 64 {
                    for k in unknown_fields(&data) {
                        if !unknown.contains(&k) {
                            unknown.push(k);
                        }
                    }
                }
                // As the CSV reader: time must increase strictly (a repeated or backward stamp is
                // an error naming the message, never silently reordered or dropped).
                if t <= last_t[topic] {
                    return Err(content(format!(
                        "message {n_msg} (sequence {}): time goes backwards or repeats: {t} s after {} s",
                        header.sequence, last_t[topic]
                    )));
                }
                last_t[topic] = t;
                if !(t.is_finite() && t.abs() <= MAX_TIME_S) {
                    return Err(content(format!(
                        "message {n_msg}: t_s = {t} is beyond ±{MAX_TIME_S:e} s"
                    )));
                }
                if let Some((i, x)) = row.iter().enumerate().find(|(_, x)| x.abs() > MAX_ABS_VALUE) {
                    return Err(content(format!(
                        "message {n_msg} at t = {t} s: {} = {x} is beyond ±{MAX_ABS_VALUE:e}: not a rig measurement",
                        CHANNELS[i].name
                    )));
                }
                if mode.is_none() {
                    mode = m;
                }
                rows.push((t, row));
            }
        }
    }
    let from_frames = log_rows.is_empty();
    let rows = if from_frames { frame_rows } else { log_rows };
    if rows.is_empty() {
        return Err(content(match cut {
            Some(e) => format!("no messages on {LOG_TOPIC} or {FRAME_TOPIC} before the file ends ({e})"),
            None => format!("no messages on {LOG_TOPIC} or {FRAME_TOPIC}"),
        }));
    }
    let mut log = Log::new(&file);
    log.meta = meta;
    log.unknown = unknown;
    if from_frames {
        log.meta.push(("source".into(), "bridge recording".into()));
        if let Some(m) = mode
            && log.meta_value("control_mode").is_none()
        {
            log.meta.push(("control_mode".into(), m));
        }
    }
    if let Some(e) = cut {
        log.meta.push((
            "recovered".into(),
            format!("file cut off after {} samples ({e})", rows.len()),
        ));
    }
    for i in 0..N {
        log.cols[i] = if rows.iter().any(|r| !r.1[i].is_nan()) {
            Some(rows.iter().map(|r| r.1[i]).collect())
        } else {
            None
        };
    }
    log.t = rows.iter().map(|r| r.0).collect();
    Ok(log)
}

/// A record of an MCAP file that crowntwin reads: a message (its header and payload) or a
/// metadata record. Channels are kept by [`Records`] itself.
pub enum StreamRecord {
    /// A message; its channel is [`Records::channel`] of `header.channel_id`, if declared.
    Message {
        /// Channel, sequence and times.
        header: mcap::records::MessageHeader,
        /// The payload.
        data: Vec<u8>,
    },
    /// A metadata record.
    Metadata(mcap::records::Metadata),
}

/// Why [`Records`] stopped.
#[derive(Debug)]
pub enum RecordsError {
    /// The input could not be read.
    Io(std::io::Error),
    /// The bytes are not (or no longer) MCAP: a cut or corrupt file. The reader's message.
    Mcap(String),
}

/// The records of an MCAP stream that a rig log or a recording needs — channels, messages and
/// metadata — streamed and bounded by [`MAX_RECORD_BYTES`] (chunks are decompressed and
/// checked by the `mcap` crate's linear reader).
///
/// Every other record (schemas, attachments, indexes, statistics, the summary) is skipped
/// unparsed: crowntwin needs none of them, and the `mcap` crate's parser panics on some corrupt
/// ones (0.26: an attachment record shorter than its header plus CRC slices out of bounds),
/// which a reader of files from the field must not.
pub struct Records<R> {
    input: R,
    reader: mcap::sans_io::LinearReader,
    channels: BTreeMap<u16, mcap::records::Channel>,
}

impl<R: Read> Records<R> {
    /// Read `input` from its start (the magic).
    pub fn new(input: R) -> Self {
        Records {
            input,
            reader: mcap::sans_io::LinearReader::new_with_options(
                mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(MAX_RECORD_BYTES),
            ),
            channels: BTreeMap::new(),
        }
    }

    /// The channel of `id`, once its record has been read.
    pub fn channel(&self, id: u16) -> Option<&mcap::records::Channel> {
        self.channels.get(&id)
    }

    /// The next message or metadata record; `None` at the file's proper end. After an error the
    /// stream is over (the caller keeps what it has read).
    pub fn next_record(&mut self) -> Option<Result<StreamRecord, RecordsError>> {
        use mcap::records::{Record, op};
        loop {
            let event = match self.reader.next_event()? {
                Ok(e) => e,
                Err(e) => return Some(Err(RecordsError::Mcap(e.to_string()))),
            };
            match event {
                mcap::sans_io::LinearReadEvent::ReadRequest(need) => {
                    let n = loop {
                        match self.input.read(self.reader.insert(need)) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => return Some(Err(RecordsError::Io(e))),
                        }
                    };
                    self.reader.notify_read(n);
                }
                mcap::sans_io::LinearReadEvent::Record { opcode, data } => {
                    if !matches!(opcode, op::CHANNEL | op::MESSAGE | op::METADATA) {
                        continue;
                    }
                    match mcap::parse_record(opcode, data) {
                        Ok(Record::Channel(c)) => {
                            self.channels.insert(c.id, c);
                        }
                        Ok(Record::Message { header, data }) => {
                            return Some(Ok(StreamRecord::Message {
                                header,
                                data: data.into_owned(),
                            }));
                        }
                        Ok(Record::Metadata(m)) => return Some(Ok(StreamRecord::Metadata(m))),
                        Ok(_) => {}
                        Err(e) => return Some(Err(RecordsError::Mcap(e.to_string()))),
                    }
                }
            }
        }
    }
}
