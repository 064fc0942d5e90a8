//! What a run records: the rig log as the PLC's Log writes it (about every 15 ms, irregular,
//! holding the PLC's latest values, each channel at its own resolution; docs/rig.md §1 and §7, thesis §7.1),
//! the plant's truth and the controller's internals beside it at the same timestamps.
//!
//! `crowntwin run` and the app's live twin record through the same [`Recorder`], so their logs
//! can be compared bit for bit.

use super::rig::{PlcCycle, Rig};
use crate::control::{self, PlcOutput};
use crate::data::channels::{CHANNELS, Sample};
use crate::data::csvlog::Log;
use crate::data::mcap_io::ExtraTopic;
use crate::scene::Scene;
use crate::sim::drive::DriveOutput;
use crate::sim::plant::Outputs;
use crate::sim::sensors::Logger;

/// Fields of the plant's truth (`/sim/truth`), with units.
pub const TRUTH_FIELDS: [(&str, &str); 12] = [
    ("hook_true_N", "N"),
    ("friction_N", "N"),
    ("lift_N", "N"),
    ("eq_force_N", "N"),
    ("stroke_rate_mps", "m/s"),
    ("crown_m", "m"),
    ("p_acc_bar", "bar"),
    ("gas_volume_m3", "m^3"),
    ("gas_temp_K", "K"),
    ("bristle_m", "m"),
    ("stuck", "1"),
    ("rack_drive_N", "N"),
];

/// Fields of the controller's internals (`/plc/control`), with units.
pub const CONTROL_FIELDS: [(&str, &str); 11] = [
    ("force_cmd_N", "N"),
    ("ff_N", "N"),
    ("fb_N", "N"),
    ("hook_filtered_N", "N"),
    ("setpoint_N", "N"),
    ("v_est_mps", "m/s"),
    ("gain_P", "1"),
    ("stiffness_N_per_m", "N/m"),
    ("active", "1"),
    ("ff_level_N", "N"),
    ("alarm", "1"),
];

fn control_row(c: &PlcOutput) -> [f64; CONTROL_FIELDS.len()] {
    [
        c.force_cmd_n,
        c.ff_n,
        c.fb_n,
        c.hook_filtered_n,
        c.setpoint_n,
        c.v_est_mps,
        c.gain_p,
        c.stiffness_n_per_m,
        if c.active { 1.0 } else { 0.0 },
        c.ff_level_n,
        if c.alarm.is_some() { 1.0 } else { 0.0 },
    ]
}

fn truth_row(o: &Outputs, d: &DriveOutput) -> [f64; TRUTH_FIELDS.len()] {
    truth_values(o, d.force_n)
}

/// The `/sim/truth` fields ([`TRUTH_FIELDS`], in their order and units) of plant outputs `o`
/// with the drive's force `drive_n`.
pub fn truth_values(o: &Outputs, drive_n: f64) -> [f64; TRUTH_FIELDS.len()] {
    [
        o.hook_n,
        o.friction_n,
        o.lift_n,
        o.eq_force_n,
        o.stroke_rate_mps,
        o.crown_m,
        o.p_acc_pa * 1e-5,
        o.gas_volume_m3,
        o.gas_temp_k,
        o.bristle_m,
        if o.stuck { 1.0 } else { 0.0 },
        drive_n,
    ]
}

/// An empty topic of these fields.
pub fn topic(name: &str, fields: &[(&str, &str)]) -> ExtraTopic {
    ExtraTopic {
        topic: name.into(),
        fields: fields.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect(),
        rows: Vec::new(),
    }
}

/// PLC Log's sampling of the PLC cycles: the timestamps of [`Logger`], the values the PLC held
/// at that time, each channel rounded to its resolution (`data::channels::CHANNELS`).
#[derive(Debug, Clone)]
pub struct PlcLog {
    logger: Logger,
    prev: Option<Sample>,
}

impl PlcLog {
    /// The logger of a rig whose sensors are seeded with `seed`.
    pub fn new(seed: u64) -> PlcLog {
        PlcLog {
            logger: Logger::new(seed),
            prev: None,
        }
    }

    /// Takes the measured sample of one PLC cycle at `t_s`; returns the logged sample when one
    /// is due, and whether it holds the previous cycle's values (its stamp is before `t_s`).
    pub fn push(&mut self, t_s: f64, sample: &Sample) -> Option<(Sample, bool)> {
        let prev = self.prev.replace(*sample);
        let stamp = self.logger.due(t_s)?;
        // PLC Log holds the PLC's latest values at its own timestamp.
        let (s, held) = match prev {
            Some(p) if stamp < t_s - 1e-9 => (p, true),
            _ => (*sample, false),
        };
        // PLC Log writes each channel at its own resolution.
        let mut v = s.v;
        for (x, c) in v.iter_mut().zip(CHANNELS.iter()) {
            let scale = 10f64.powi(c.decimals as i32);
            *x = (*x * scale).round() / scale;
        }
        Some((Sample { t_s: stamp, v }, held))
    }
}

/// One row PLC Log wrote: the logged sample, and at its stamp the plant's truth and the
/// controller's internals (the values of the same PLC cycle the sample holds).
#[derive(Debug, Clone, Copy)]
pub struct LoggedRow {
    /// The logged sample (its stamp and the channels at their resolution).
    pub sample: Sample,
    /// The plant's truth ([`TRUTH_FIELDS`]).
    pub truth: [f64; TRUTH_FIELDS.len()],
    /// The controller's internals ([`CONTROL_FIELDS`]).
    pub control: [f64; CONTROL_FIELDS.len()],
}

/// The rows of a run as PLC Log writes them, one PLC cycle at a time, kept nowhere: what
/// [`Recorder`] keeps and streamed outputs write as they come.
#[derive(Debug, Clone)]
pub struct RowSampler {
    plc_log: PlcLog,
    prev: Option<LoggedRow>,
}

impl RowSampler {
    /// The sampler of a rig whose sensors are seeded with `seed`.
    pub fn new(seed: u64) -> RowSampler {
        RowSampler {
            plc_log: PlcLog::new(seed),
            prev: None,
        }
    }

    /// Takes one PLC cycle; returns the row PLC Log writes then, if it writes one.
    pub fn push(&mut self, c: &PlcCycle) -> Option<LoggedRow> {
        let now = LoggedRow {
            sample: c.sample,
            truth: truth_row(&c.outputs, &c.drive),
            control: control_row(&c.control),
        };
        let prev = self.prev.replace(now);
        let (s, held) = self.plc_log.push(c.t_s, &c.sample)?;
        // A sample holding the previous cycle's values comes with that cycle's internals.
        let base = match prev {
            Some(p) if held => p,
            _ => now,
        };
        Some(LoggedRow { sample: s, ..base })
    }
}

/// A run's records: the rig log and the topics beside it.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The rig log the run's PLC Log recorded.
    pub log: Log,
    /// Plant internals at the log's times (`/sim/truth`).
    pub truth: ExtraTopic,
    /// Controller internals at the log's times (`/plc/control`).
    pub control: ExtraTopic,
}

impl Recording {
    /// An empty recording of `scene` run on `rig`, its metadata filled in.
    pub fn new(scene: &Scene, rig: &Rig) -> Recording {
        let mut log = Log::new(&scene.source);
        log.meta = metadata(scene, rig);
        Recording {
            log,
            truth: topic("/sim/truth", &TRUTH_FIELDS),
            control: topic("/plc/control", &CONTROL_FIELDS),
        }
    }

    /// Keeps one row.
    pub fn push(&mut self, r: &LoggedRow) {
        self.log.push(&r.sample);
        self.truth.rows.push((r.sample.t_s, r.truth.to_vec()));
        self.control.rows.push((r.sample.t_s, r.control.to_vec()));
    }

    /// Row `i` as it was logged (None past the end).
    pub fn row(&self, i: usize) -> Option<LoggedRow> {
        row_at(&self.log, &self.truth, &self.control, i)
    }
}

/// Row `i` of a run's log and its topics (None past the end of the log; NaN where a topic
/// has no such row).
pub fn row_at(log: &Log, truth: &ExtraTopic, control: &ExtraTopic, i: usize) -> Option<LoggedRow> {
    let t_s = *log.t.get(i)?;
    let mut v = [f64::NAN; crate::data::channels::N];
    for (k, slot) in v.iter_mut().enumerate() {
        if let Some(x) = log.col(k).and_then(|c| c.get(i)) {
            *slot = *x;
        }
    }
    let copy = |t: &ExtraTopic, out: &mut [f64]| {
        if let Some((_, vals)) = t.rows.get(i) {
            for (o, x) in out.iter_mut().zip(vals) {
                *o = *x;
            }
        }
    };
    let mut tr = [f64::NAN; TRUTH_FIELDS.len()];
    let mut co = [f64::NAN; CONTROL_FIELDS.len()];
    copy(truth, &mut tr);
    copy(control, &mut co);
    Some(LoggedRow {
        sample: Sample { t_s, v },
        truth: tr,
        control: co,
    })
}

/// Records the PLC cycles of a [`Rig`] as a run's [`Recording`] (every row kept).
#[derive(Debug, Clone)]
pub struct Recorder {
    sampler: RowSampler,
    rec: Recording,
}

impl Recorder {
    /// An empty recording of `scene` run on `rig`, its metadata filled in (scene, wave,
    /// pressure, string, controller and its settings, plant, model effects).
    pub fn new(scene: &Scene, rig: &Rig) -> Recorder {
        Recorder {
            sampler: RowSampler::new(scene.file.sensors.seed),
            rec: Recording::new(scene, rig),
        }
    }

    /// Takes one PLC cycle.
    pub fn push(&mut self, c: &PlcCycle) {
        if let Some(r) = self.sampler.push(c) {
            self.rec.push(&r);
        }
    }

    /// What was recorded so far.
    pub fn recording(&self) -> &Recording {
        &self.rec
    }

    /// The recording.
    pub fn finish(self) -> Recording {
        self.rec
    }
}

/// The rig log's metadata of a run of `scene` on `rig`.
pub fn metadata(scene: &Scene, rig: &Rig) -> Vec<(String, String)> {
    let f = &scene.file;
    let c = &f.controller;
    let mut meta: Vec<(String, String)> = vec![
        (
            "rig".into(),
            "crowntwin simulation of the scaled CMC 1:7 on Stewart platform".into(),
        ),
        ("scene".into(), f.scene.name.clone()),
        ("wave".into(), format!("{:?}", f.wave).to_lowercase()),
        ("air_pressure_set_bar".into(), format!("{}", f.rig.air_pressure_bar)),
        (
            "drill_string".into(),
            format!("{:?}", f.rig.drill_string).to_lowercase(),
        ),
        ("control_mode".into(), c.mode.as_str().into()),
        ("controller".into(), rig.plc().id().into()),
        ("plant".into(), rig.plant_kind().as_str().into()),
    ];
    if c.has_feedback() {
        if let Some(sp) = c.setpoint_n {
            meta.push(("setpoint_N".into(), format!("{sp}")));
        }
        meta.push(("pi_gain".into(), format!("{}", c.p)));
        meta.push(("pi_ti_s".into(), format!("{}", c.ti_s)));
        meta.push((
            "fb_filter".into(),
            match c.filter {
                control::config::FilterKind::Chebyshev => format!(
                    "chebyshev {} pole {} Hz at {} ms",
                    c.chebyshev.poles,
                    c.chebyshev.cutoff_hz,
                    (c.cycle_s * c.filter_every as f64 * 1e3).round()
                ),
                control::config::FilterKind::None => "none".into(),
            },
        ));
    }
    let ffk = c.feed_forward_kind();
    if ffk != control::friction::FeedForwardKind::None {
        meta.push((
            "feed_forward".into(),
            format!("{} friction estimator on {}", ffk.as_str(), c.velocity_source.as_str()),
        ));
    }
    meta.push((
        "model_effects".into(),
        scene
            .model
            .effect_ids()
            .iter()
            .map(|e| e.as_str())
            .collect::<Vec<_>>()
            .join(", "),
    ));
    meta.push(("sampling".into(), "PLC log, about 15 ms, irregular".into()));
    meta
}
