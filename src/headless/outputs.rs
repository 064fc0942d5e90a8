//! A run's outputs on disk: run.csv, internals.csv, run.mcap, model.toml, summary.json.
//!
//! [`RunWriter`] writes them as the run's rows come (`crowntwin run` keeps no row in memory):
//! each file under a temporary name beside its target (`.run.csv.PID.tmp`), renamed over the
//! target when the run ends well, removed when it fails. A run killed meanwhile leaves its
//! temporaries: the CSVs hold every row up to the last buffer written (whole lines but perhaps
//! the last), the MCAP every complete chunk (256 KiB), and both read as cut logs
//! (`crowntwin convert .run.mcap.PID.tmp out.csv`).

use crate::data::channels::N;
use crate::data::csvlog::CsvWriter;
use crate::data::mcap_io::{self, ExtraTopic, McapError, TopicChannel};
use crate::data::output::{AtomicFile, write_bytes};
use crate::runtime::record::{CONTROL_FIELDS, TRUTH_FIELDS, row_at};
use crate::runtime::{LoggedRow, RunOutput, Summary};
use crate::scene::Scene;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Problems writing a run's outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file or folder cannot be written.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause (printed, not returned as the source).
        cause: std::io::Error,
    },
    /// The MCAP file cannot be written.
    #[error("{}: {cause}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause (printed, not returned as the source).
        cause: McapError,
    },
    /// A file cannot be written (atomically: a temporary file renamed, so a failed run leaves
    /// the previous outputs whole).
    #[error(transparent)]
    Write(#[from] crate::data::output::OutputError),
    /// The model file cannot be written.
    #[error(transparent)]
    Model(#[from] crate::sim::model::ModelError),
    /// The summary cannot be serialised.
    #[error("summary.json: {0}")]
    Json(serde_json::Error),
}

impl From<serde_json::Error> for OutputError {
    fn from(e: serde_json::Error) -> Self {
        OutputError::Json(e)
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        cause: source,
    }
}

/// A temporary file and the buffered writer into it.
fn open(path: &Path) -> Result<(AtomicFile, BufWriter<File>), OutputError> {
    let mut f = AtomicFile::create(path)?;
    let w = f.file().try_clone().map_err(io(path))?;
    Ok((f, BufWriter::with_capacity(64 * 1024, w)))
}

struct Mcap {
    path: PathBuf,
    file: AtomicFile,
    rec: mcap_io::Recorder<BufWriter<File>>,
    truth: TopicChannel,
    control: TopicChannel,
}

/// A run's outputs written row by row ([`RunWriter::row`]) and committed at the end
/// ([`RunWriter::finish`]): memory stays bounded however long the run.
pub struct RunWriter {
    dir: PathBuf,
    csv: Option<(PathBuf, AtomicFile, CsvWriter<BufWriter<File>>)>,
    internals: Option<(PathBuf, AtomicFile, BufWriter<File>)>,
    mcap: Option<Mcap>,
    line: String,
}

fn internals_header(w: &mut dyn Write) -> std::io::Result<()> {
    let fields = || CONTROL_FIELDS.iter().chain(TRUTH_FIELDS.iter());
    let units: Vec<&str> = fields().map(|f| f.1).collect();
    let names: Vec<&str> = fields().map(|f| f.0).collect();
    writeln!(w, "# units: s,{}", units.join(","))?;
    writeln!(w, "t_s,{}", names.join(","))
}

impl RunWriter {
    /// Opens the outputs the scene's `[output]` asks for in `dir` (run.csv and internals.csv,
    /// run.mcap), the log's metadata `meta` at their head.
    pub fn create(scene: &Scene, meta: &[(String, String)], dir: &Path) -> Result<RunWriter, OutputError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let out = &scene.file.output;
        let csv = if out.csv {
            let p = dir.join("run.csv");
            let (f, w) = open(&p)?;
            let all: Vec<usize> = (0..N).collect();
            let w = CsvWriter::new(w, meta, &all).map_err(io(&p))?;
            let ip = dir.join("internals.csv");
            let (fi, mut wi) = open(&ip)?;
            internals_header(&mut wi).map_err(io(&ip))?;
            Some(((p, f, w), (ip, fi, wi)))
        } else {
            None
        };
        let (csv, internals) = match csv {
            Some((c, i)) => (Some(c), Some(i)),
            None => (None, None),
        };
        let mcap = if out.mcap {
            let path = dir.join("run.mcap");
            let (file, w) = open(&path)?;
            let mcap = |source| OutputError::Mcap {
                path: path.clone(),
                cause: source,
            };
            let name = path.display().to_string();
            let mut rec = mcap_io::Recorder::new(w, &name, meta).map_err(mcap)?;
            let fields = |f: &[(&str, &str)]| -> Vec<(String, String)> {
                f.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
            };
            let truth = rec.add_topic("/sim/truth", &fields(&TRUTH_FIELDS)).map_err(mcap)?;
            let control = rec.add_topic("/plc/control", &fields(&CONTROL_FIELDS)).map_err(mcap)?;
            Some(Mcap {
                path,
                file,
                rec,
                truth,
                control,
            })
        } else {
            None
        };
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            csv,
            internals,
            mcap,
            line: String::with_capacity(512),
        })
    }

    /// Writes one row to every open output.
    pub fn row(&mut self, r: &LoggedRow) -> Result<(), OutputError> {
        let t = r.sample.t_s;
        if let Some((p, _, w)) = &mut self.csv {
            w.write_row(t, &r.sample.v).map_err(io(p))?;
        }
        if let Some((p, _, w)) = &mut self.internals {
            let s = &mut self.line;
            s.clear();
            internals_line(s, t, &[&r.control, &r.truth]);
            w.write_all(s.as_bytes()).map_err(io(p))?;
        }
        if let Some(m) = &mut self.mcap {
            let e = |source| OutputError::Mcap {
                path: m.path.clone(),
                cause: source,
            };
            m.rec.write_sample(t, &r.sample.v).map_err(e)?;
            m.rec.write_topic_row(&mut m.truth, t, &r.truth).map_err(e)?;
            m.rec.write_topic_row(&mut m.control, t, &r.control).map_err(e)?;
        }
        Ok(())
    }

    /// Completes the files (synced, renamed over their targets) and writes model.toml (the
    /// plant model that ran, after the scene's presets) and summary.json; returns the files
    /// written.
    pub fn finish(self, scene: &Scene, summary: &Summary) -> Result<Vec<String>, OutputError> {
        let mut written = Vec::new();
        if let Some((p, f, w)) = self.csv {
            let mut w = w.finish().map_err(io(&p))?;
            w.flush().map_err(io(&p))?;
            drop(w);
            f.commit()?;
            written.push(p.display().to_string());
        }
        if let Some((p, f, mut w)) = self.internals {
            w.flush().map_err(io(&p))?;
            drop(w);
            f.commit()?;
            written.push(p.display().to_string());
        }
        if let Some(m) = self.mcap {
            m.rec.finish().map_err(|source| OutputError::Mcap {
                path: m.path.clone(),
                cause: source,
            })?;
            m.file.commit()?;
            written.push(m.path.display().to_string());
        }
        let p = self.dir.join("model.toml");
        scene.model.save(&p)?;
        written.push(p.display().to_string());
        let p = self.dir.join("summary.json");
        let json = serde_json::to_string_pretty(summary)?;
        write_bytes(&p, (json + "\n").as_bytes(), true)?;
        written.push(p.display().to_string());
        Ok(written)
    }
}

fn internals_line(s: &mut String, t: f64, groups: &[&[f64]]) {
    let _ = write!(s, "{t:.4}");
    for g in groups {
        for v in *g {
            let _ = write!(s, ",{v}");
        }
    }
    s.push('\n');
}

/// Writes a run's outputs into `dir` from its kept rows ([`RunWriter`]): run.csv and
/// internals.csv, run.mcap (as the scene's `[output]` asks), model.toml, summary.json;
/// returns the files written.
pub fn write_outputs(scene: &Scene, out: &RunOutput, dir: &Path) -> Result<Vec<String>, OutputError> {
    let mut w = RunWriter::create(scene, &out.log.meta, dir)?;
    for i in 0..out.log.len() {
        if let Some(r) = row_at(&out.log, &out.truth, &out.control, i) {
            w.row(&r)?;
        }
    }
    w.finish(scene, &out.summary)
}

/// Topics recorded at the same timestamps as one CSV (`t_s` and every field, `# units` line).
pub fn topics_csv(topics: &[&ExtraTopic]) -> String {
    let mut out = String::new();
    let names: Vec<&str> = topics
        .iter()
        .flat_map(|t| t.fields.iter().map(|f| f.0.as_str()))
        .collect();
    let units: Vec<&str> = topics
        .iter()
        .flat_map(|t| t.fields.iter().map(|f| f.1.as_str()))
        .collect();
    out.push_str(&format!("# units: s,{}\n", units.join(",")));
    out.push_str(&format!("t_s,{}\n", names.join(",")));
    let n = topics.iter().map(|t| t.rows.len()).min().unwrap_or(0);
    for i in 0..n {
        let groups: Vec<&[f64]> = topics.iter().map(|t| t.rows[i].1.as_slice()).collect();
        internals_line(&mut out, topics[0].rows[i].0, &groups);
    }
    out
}
