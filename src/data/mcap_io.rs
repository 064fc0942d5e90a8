//! MCAP recording of rig logs and simulation runs, readable by the official `mcap` tools,
//! Foxglove and Rerun: JSON messages with a JSON Schema (`jsonschema` encoding), one message
//! per log sample on topic `/rig/log` (the rig-log channels, in their log units), and
//! optional extra topics (e.g. `/sim/truth`: the plant's internal states). Units go into the
//! channel metadata (`unit.<field>`); the log's metadata comments go into an MCAP Metadata
//! record named `rig_log`, so a CSV → MCAP → CSV round trip keeps them.

use crate::data::channels::{CHANNELS, N, TIME};
use crate::data::csvlog::Log;
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

/// Topic of the rig-log channels.
pub const LOG_TOPIC: &str = "/rig/log";
const META_NAME: &str = "rig_log";

/// MCAP problems.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// File-system error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Cause.
        source: std::io::Error,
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
        let fields: Vec<(&str, &str)> = topic.fields.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        let title = format!("crowntwin{}", topic.topic.replace('/', "."));
        let schema = self
            .w
            .add_schema(&title, "jsonschema", schema_for(&title, &fields).as_bytes())
            .map_err(|e| self.mcap_err(e))?;
        let md: BTreeMap<String, String> = topic
            .fields
            .iter()
            .map(|(n, u)| (format!("unit.{n}"), u.clone()))
            .collect();
        let ch = self
            .w
            .add_channel(schema, &topic.topic, "json", &md)
            .map_err(|e| self.mcap_err(e))?;
        for (seq, (t, vals)) in topic.rows.iter().enumerate() {
            let mut obj = serde_json::Map::new();
            obj.insert("t_s".into(), serde_json::json!(t));
            for ((name, _), x) in topic.fields.iter().zip(vals) {
                if x.is_finite() {
                    obj.insert(name.clone(), serde_json::json!(x));
                }
            }
            let ns = (t.max(0.0) * 1e9).round() as u64;
            let hdr = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq as u32,
                log_time: ns,
                publish_time: ns,
            };
            self.w
                .write_to_known_channel(&hdr, serde_json::Value::Object(obj).to_string().as_bytes())
                .map_err(|e| self.mcap_err(e))?;
        }
        Ok(())
    }

    /// Finishes the chunk in progress so the file is readable up to here.
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.w.flush().map_err(|e| self.mcap_err(e))
    }

    /// Writes the summary and footer.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.w.finish().map(|_| ()).map_err(|e| self.mcap_err(e))
    }
}

/// Writes a log (and extra topics) to an MCAP file.
pub fn write_log(log: &Log, extras: &[ExtraTopic], path: &Path) -> Result<(), McapError> {
    let file = path.display().to_string();
    let f = std::fs::File::create(path).map_err(|source| McapError::Io {
        file: file.clone(),
        source,
    })?;
    let mut rec = Recorder::new(BufWriter::new(f), &file, &log.meta)?;
    let mut v = [f64::NAN; N];
    for (r, &t) in log.t.iter().enumerate() {
        for (i, slot) in v.iter_mut().enumerate() {
            *slot = log.cols[i].as_ref().map_or(f64::NAN, |c| c[r]);
        }
        rec.write_sample(t, &v)?;
    }
    for x in extras {
        rec.write_topic(x)?;
    }
    rec.finish()
}

/// Reads the `/rig/log` topic of an MCAP file back into a log.
pub fn read_log(path: &Path) -> Result<Log, McapError> {
    let file = path.display().to_string();
    let buf = std::fs::read(path).map_err(|source| McapError::Io {
        file: file.clone(),
        source,
    })?;
    let me = |e: mcap::McapError| McapError::Mcap {
        file: file.clone(),
        message: e.to_string(),
    };
    let content = |message: String| McapError::Content {
        file: file.clone(),
        message,
    };
    let mut log = Log::new(&file);
    log.cols = std::array::from_fn(|_| None);
    let mut present = [false; N];
    let mut rows: Vec<(f64, [f64; N])> = Vec::new();
    for rec in mcap::read::LinearReader::new(&buf).map_err(me)? {
        if let mcap::records::Record::Metadata(m) = rec.map_err(me)?
            && m.name == META_NAME
        {
            log.meta = m.metadata.into_iter().collect();
        }
    }
    for msg in mcap::MessageStream::new(&buf).map_err(me)? {
        let msg = msg.map_err(me)?;
        if msg.channel.topic != LOG_TOPIC {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&msg.data)
            .map_err(|e| content(format!("message {} is not JSON: {e}", msg.sequence)))?;
        let t = v
            .get("t_s")
            .and_then(|x| x.as_f64())
            .ok_or_else(|| content(format!("message {} has no t_s", msg.sequence)))?;
        let mut row = [f64::NAN; N];
        for (i, c) in CHANNELS.iter().enumerate() {
            if let Some(x) = v.get(c.name).and_then(|x| x.as_f64()) {
                row[i] = x;
                present[i] = true;
            }
        }
        rows.push((t, row));
    }
    if rows.is_empty() {
        return Err(content(format!("no messages on {LOG_TOPIC}")));
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (i, &p) in present.iter().enumerate() {
        if p {
            log.cols[i] = Some(rows.iter().map(|r| r.1[i]).collect());
        }
    }
    log.t = rows.iter().map(|r| r.0).collect();
    Ok(log)
}
