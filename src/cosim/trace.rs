//! Reference traces for an importer's results: the inputs the plant took at every internal step
//! and the outputs it gave, from crowntwin's own stepping of the plant — the replay of a rig log
//! (`compare`'s [`Stepper`](crate::identify::replay), WT001 as the rack force) or the rig of a
//! scene (`crowntwin run`'s [`Rig`], the drive's force on the rack) — with the FMU parameters
//! that reproduce it. Written as FMI Cross-Check files: `<name>_in.csv` (inputs),
//! `<name>_ref.csv` (outputs), with `<name>_par.json` (parameter start values).
//!
//! Row 0 is the set-up (the inputs at initialisation, the outputs at rest); row k ≥ 1 holds the
//! inputs of the internal step ending at t_k (held over it: run the FMU with `hold_inputs` and
//! give row k's inputs before the step from t_{k−1}) and the outputs at t_k.

use super::{OUTPUT_CHANNELS, SensorTerms, apply_sensor_terms, channel_values, truth_values};
use crate::data::channels::CHANNELS;
use crate::data::csvlog::Log;
use crate::identify::replay::{Experiment, REPLAY_STEP_S, Stepper};
use crate::runtime::record::TRUTH_FIELDS;
use crate::runtime::rig::Rig;
use crate::scene::Scene;
use crate::sim::effects::custom::SensorFault;
use crate::sim::model::Model;
use crate::sim::plant::Outputs;
use crate::sim::waves::WaveSampler;
use std::path::Path;

/// Names of the input columns (the FMU's inputs).
pub const INPUT_NAMES: [&str; 5] = [
    "heave_m",
    "heave_vel_mps",
    "heave_acc_mps2",
    "rack_force_N",
    "torque_sp_Nm",
];

/// A reference trace.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Times, s.
    pub t: Vec<f64>,
    /// Inputs per row, [`INPUT_NAMES`] order.
    pub inputs: Vec<[f64; 5]>,
    /// Outputs per row: the seven channels ([`OUTPUT_CHANNELS`]), then the truth fields.
    pub outputs: Vec<Vec<f64>>,
    /// FMU parameters (name, value) that reproduce it.
    pub params: Vec<(String, f64)>,
    /// Where the plant diverged, if it did (the trace stops there).
    pub diverged: Option<String>,
    /// A scene's start-up ramp, s (its RMS figures are taken after it); 0 for a log.
    pub ramp_s: f64,
}

/// Names of the output columns.
pub fn output_names() -> Vec<String> {
    OUTPUT_CHANNELS
        .iter()
        .map(|&c| CHANNELS[c].name.to_string())
        .chain(TRUTH_FIELDS.iter().map(|(n, _)| format!("truth.{n}")))
        .collect()
}

fn output_row(
    terms: &mut SensorTerms,
    o: &Outputs,
    t: f64,
    heave_vel: f64,
    drive_n: f64,
) -> Result<Vec<f64>, SensorFault> {
    let mut ch = channel_values(o);
    apply_sensor_terms(terms, o, t, heave_vel, &mut ch)?;
    Ok(ch.iter().copied().chain(truth_values(o, drive_n)).collect())
}

/// The replay of `log` by `model` (WT001 as the rack force, the replay's 2 ms step) for at
/// most `seconds` from the log's start.
pub fn of_log(model: &Model, log: &Log, seconds: f64) -> Result<Trace, crate::data::csvlog::LogError> {
    let exp = Experiment::from_log(log)?;
    let h = REPLAY_STEP_S;
    let t0 = exp.t_plc[0];
    let mut st = Stepper::new(model, &exp.setup, h, t0, None, false, None);
    let mut terms = SensorTerms::of(&model.custom);
    let mut tr = Trace {
        params: vec![
            ("internal_step".into(), h),
            ("setup.air_pressure".into(), exp.setup.air_pressure_pa),
            ("setup.stroke".into(), exp.setup.stroke_m),
            ("drive_inertia".into(), exp.setup.drive_inertia_kg),
            ("input_mode".into(), 0.0),
            ("hold_inputs".into(), 1.0),
        ],
        ..Trace::default()
    };
    let s = &exp.setup;
    tr.t.push(t0);
    tr.inputs.push([s.heave_m, 0.0, 0.0, s.rack_force_n, 0.0]);
    match output_row(&mut terms, &st.cur, t0, 0.0, st.cur.rack_force_n) {
        Ok(r) => tr.outputs.push(r),
        Err(e) => {
            tr.diverged = Some(e.to_string());
            return Ok(tr);
        }
    }
    let n = exp.t.len();
    let t_stop = (t0 + seconds).min(exp.t_plc[n - 1]);
    let mut seg = 0usize;
    while st.next_t() <= t_stop + 1e-9 {
        let t = st.next_t();
        while seg + 1 < n && exp.t_plc[seg + 1] <= t {
            seg += 1;
        }
        let (a, b) = (exp.knot(seg), exp.knot((seg + 1).min(n - 1)));
        let ok = st.step(&a, &b);
        let i = st.last_inputs;
        tr.t.push(t);
        tr.inputs.push([i.heave_m, i.heave_vel_mps, 0.0, i.rack_force_n, 0.0]);
        let row = output_row(&mut terms, &st.cur, t, i.heave_vel_mps, i.rack_force_n);
        match row {
            Ok(r) if ok => tr.outputs.push(r),
            Ok(r) => {
                tr.outputs.push(r);
                tr.diverged = Some(format!("the plant diverged at t = {t} s"));
                break;
            }
            Err(e) => {
                tr.outputs.push(vec![f64::NAN; 7 + TRUTH_FIELDS.len()]);
                tr.diverged = Some(e.to_string());
                break;
            }
        }
    }
    Ok(tr)
}

/// `crowntwin run`'s plant on `scene` (its model replaced by `model`) for at most `seconds`:
/// the wave's heave and the drive's force (with the drive's reflected inertia on the stroke) at
/// every plant step, and the total torque setpoint the drive held (the PLC's, compensation
/// included: the input of the FMU's torque-setpoint mode, whose drive lacks the rig's friction
/// drift, so that mode is not reproduced to rounding).
pub fn of_scene(scene: &Scene, model: &Model, seconds: f64) -> Result<Trace, crate::runtime::rig::RunError> {
    let mut scene = scene.clone();
    scene.model = model.clone();
    let mut rig = Rig::new(&scene, crate::headless::PlantKind::Reduced)?;
    let h = rig.step_s();
    let mut wave = WaveSampler::new(scene.wave.clone(), scene.ramp_s, h);
    let mut terms = SensorTerms::of(&model.custom);
    let f = &scene.file;
    let mut tr = Trace {
        params: vec![
            ("internal_step".into(), h),
            ("setup.air_pressure".into(), f.rig.air_pressure_bar * 1e5),
            ("setup.stroke".into(), f.rig.stroke_m),
            ("drive_inertia".into(), rig.drive_params().reflected_inertia_kg()),
            ("input_mode".into(), 0.0),
            ("hold_inputs".into(), 1.0),
        ],
        ramp_s: scene.ramp_s,
        ..Trace::default()
    };
    let z0 = scene.wave.at(0.0, scene.ramp_s).0;
    tr.t.push(0.0);
    tr.inputs.push([z0, 0.0, 0.0, 0.0, 0.0]);
    let o0 = *rig.outputs();
    match output_row(&mut terms, &o0, 0.0, 0.0, 0.0) {
        Ok(r) => tr.outputs.push(r),
        Err(e) => {
            tr.diverged = Some(e.to_string());
            return Ok(tr);
        }
    }
    let steps = ((seconds.min(f.scene.duration_s)) / h).round() as u64;
    let mut torque_sp = 0.0;
    for k in 1..=steps {
        let cycle = rig.step();
        let (z, zd) = wave.at_step(k);
        let t = rig.time();
        let force = rig.drive_output().force_n;
        tr.t.push(t);
        tr.inputs.push([z, zd, 0.0, force, torque_sp]);
        if let Some(c) = cycle {
            torque_sp = c.sample.v[crate::data::channels::ix::TORQUE_SP];
        }
        match output_row(&mut terms, rig.outputs(), t, zd, force) {
            Ok(r) => tr.outputs.push(r),
            Err(e) => {
                tr.outputs.push(vec![f64::NAN; 7 + TRUTH_FIELDS.len()]);
                tr.diverged = Some(e.to_string());
                break;
            }
        }
        if let Some(fault) = rig.fault() {
            tr.diverged = Some(fault.to_string());
            break;
        }
    }
    Ok(tr)
}

/// Names of the three files of a trace written with the stem `stem` ([`Trace::files`]).
pub fn file_names(stem: &str) -> [String; 3] {
    [
        format!("{stem}_in.csv"),
        format!("{stem}_ref.csv"),
        format!("{stem}_par.json"),
    ]
}

impl Trace {
    /// The three files of the trace ([`file_names`]: `<stem>_in.csv`, `<stem>_ref.csv`,
    /// `<stem>_par.json`): names and contents.
    pub fn files(&self, stem: &str) -> Vec<(String, Vec<u8>)> {
        let mut inp = format!("time,{}\n", INPUT_NAMES.join(","));
        for (t, r) in self.t.iter().zip(&self.inputs) {
            let cols: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
            inp.push_str(&format!("{t:e},{}\n", cols.join(",")));
        }
        let mut out = format!("time,{}\n", output_names().join(","));
        for (t, r) in self.t.iter().zip(&self.outputs) {
            let cols: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
            out.push_str(&format!("{t:e},{}\n", cols.join(",")));
        }
        let params: serde_json::Map<String, serde_json::Value> = self
            .params
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::json!(v)))
            .collect();
        let mut j = serde_json::Map::new();
        j.insert("parameters".into(), params.into());
        j.insert("diverged".into(), serde_json::json!(self.diverged));
        j.insert("ramp_s".into(), serde_json::json!(self.ramp_s));
        let par = serde_json::to_string_pretty(&serde_json::Value::Object(j)).unwrap_or_default();
        let [a, b, c] = file_names(stem);
        vec![(a, inp.into_bytes()), (b, out.into_bytes()), (c, par.into_bytes())]
    }

    /// Writes [`Trace::files`] into `dir` under the output rule (`policy`: never onto an
    /// input, never over an existing file without `--force`, each file atomically).
    pub fn write(
        &self,
        dir: &Path,
        stem: &str,
        policy: &crate::data::output::Policy,
    ) -> Result<(), crate::data::output::OutputError> {
        for (name, bytes) in self.files(stem) {
            policy.write(&dir.join(name), &bytes)?;
        }
        Ok(())
    }
}
