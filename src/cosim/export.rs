//! Exporting the plant as an FMU (`crowntwin fmu`): the model from a model file or a scene,
//! the `.fmu` archive ([`super::package`]) and, with a reference, the plant's own inputs and
//! outputs on a rig log or a scene ([`super::trace`]) beside it.
//!
//! One output rule ([`Policy`]): the FMU and the reference files never land on an input (the
//! model file, the scenes and the files they read, the reference log), never over an existing
//! file without `force`, each written atomically. Every output, the shared library and the
//! reference are checked, and the reference trace is computed, before anything is written.

use super::package::{self, PackageError, RESOURCE_MODEL};
use super::trace::{self, Trace};
use crate::data::output::{OutputError, Policy};
use crate::scene::{Scene, SceneError};
use crate::sim::model::{Model, ModelError};
use std::fmt;
use std::path::{Path, PathBuf};

/// What to export.
#[derive(Debug, Clone)]
pub struct ExportRequest {
    /// The model file; or `None` with [`ExportRequest::scene`].
    pub model: Option<PathBuf>,
    /// A scene whose model (its drill-string preset applied) is exported, when `model` is `None`.
    pub scene: Option<PathBuf>,
    /// The `.fmu` to write.
    pub out: PathBuf,
    /// A rig log (CSV, MCAP) or a scene (`.toml`) whose plant inputs and outputs are written
    /// beside the FMU (`<stem>_in.csv`, `<stem>_ref.csv`, `<stem>_par.json`).
    pub reference: Option<PathBuf>,
    /// Seconds of the reference from its start.
    pub seconds: f64,
    /// Replace existing outputs (never an input).
    pub force: bool,
}

/// Why an FMU was not exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Neither a model file nor a scene was given.
    #[error("give --model or --scene")]
    NoModel,
    /// The model file cannot be read.
    #[error(transparent)]
    Input(#[from] crate::data::input::InputError),
    /// The model text.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The scene (the model's or the reference's).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The reference log cannot be loaded.
    #[error(transparent)]
    Log(#[from] crate::data::LoadError),
    /// The reference log cannot be replayed.
    #[error(transparent)]
    Replay(#[from] crate::data::csvlog::LogError),
    /// The reference scene cannot be run.
    #[error(transparent)]
    Run(#[from] crate::runtime::rig::RunError),
    /// An output is refused by the output rule or cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The shared library is missing or the archive cannot be written.
    #[error(transparent)]
    Package(#[from] PackageError),
    /// The reference's plant diverged: the files hold the trace up to there.
    #[error("the reference stops early: {0}")]
    ReferenceStopsEarly(String),
}

/// The reference files written beside an FMU.
#[derive(Debug, Clone)]
pub struct ReferenceWritten {
    /// Their folder.
    pub dir: PathBuf,
    /// Their stem (the FMU's).
    pub stem: String,
    /// Rows of the trace.
    pub rows: usize,
    /// The log or scene it was taken from.
    pub source: PathBuf,
    /// Where its plant diverged, if it did.
    pub diverged: Option<String>,
}

/// What [`export_fmu`] wrote. Its text view is one line for the FMU and one for the reference.
#[derive(Debug, Clone)]
pub struct Exported {
    /// The FMU file.
    pub out: PathBuf,
    /// The model's name.
    pub model_name: String,
    /// Variables the FMU declares.
    pub variables: usize,
    /// The reference files, when asked for.
    pub reference: Option<ReferenceWritten>,
}

impl Exported {
    /// `Err` when the reference's plant diverged (its files hold the trace up to there).
    pub fn complete(&self) -> Result<(), ExportError> {
        match self.reference.as_ref().and_then(|r| r.diverged.clone()) {
            Some(d) => Err(ExportError::ReferenceStopsEarly(d)),
            None => Ok(()),
        }
    }
}

impl fmt::Display for Exported {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: FMU of model {} ({} variables)",
            self.out.display(),
            self.model_name,
            self.variables
        )?;
        if let Some(r) = &self.reference {
            writeln!(
                f,
                "{}/{}_in.csv, _ref.csv, _par.json: {} rows of {}",
                r.dir.display(),
                r.stem,
                r.rows,
                r.source.display()
            )?;
        }
        Ok(())
    }
}

/// Adds a scene's own input files to the policy's inputs.
fn load_scene(path: &Path, policy: &mut Policy) -> Result<Scene, SceneError> {
    let sc = Scene::load(path)?;
    for f in sc.input_files() {
        policy.add_input(&f);
    }
    Ok(sc)
}

/// Writes the FMU of the request's model and, with a reference, its trace files, under the
/// output rule. A reference whose plant diverges still writes its files (up to the divergence):
/// [`Exported::complete`] says so.
pub fn export_fmu(req: &ExportRequest) -> Result<Exported, ExportError> {
    let (model_path, scene, reference) = (req.model.as_deref(), req.scene.as_deref(), req.reference.as_deref());
    let mut policy = Policy::new(model_path.into_iter().chain(scene).chain(reference), req.force);
    let scene_model = match scene {
        Some(s) => Some(load_scene(s, &mut policy)?.model.to_toml()),
        None => None,
    };
    let text = match (model_path, scene_model) {
        (Some(m), _) => crate::data::input::read_text(m)?,
        (None, Some(t)) => t,
        (None, None) => return Err(ExportError::NoModel),
    };
    let ref_scene = match reference {
        Some(r) if r.extension().is_some_and(|e| e == "toml") => Some(load_scene(r, &mut policy)?),
        _ => None,
    };
    let out = req.out.as_path();
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let stem = out
        .file_stem()
        .map_or("rig".into(), |s| s.to_string_lossy().into_owned());
    policy.file(out)?;
    if reference.is_some() {
        for name in trace::file_names(&stem) {
            policy.file(&dir.join(name))?;
        }
    }
    let lib = package::locate_library()?;
    let model = Model::parse(&text, RESOURCE_MODEL)?;
    let trace: Option<Trace> = match (reference, &ref_scene) {
        (None, _) => None,
        (Some(_), Some(sc)) => Some(trace::of_scene(sc, &model, req.seconds)?),
        (Some(src), None) => Some(trace::of_log(&model, &crate::data::load_log(src)?, req.seconds)?),
    };
    let m = package::write_fmu(&text, &lib, out, &policy)?;
    let reference = match (trace, reference) {
        (Some(tr), Some(src)) => {
            tr.write(dir, &stem, &policy)?;
            Some(ReferenceWritten {
                dir: dir.to_path_buf(),
                stem,
                rows: tr.t.len(),
                source: src.to_path_buf(),
                diverged: tr.diverged,
            })
        }
        _ => None,
    };
    Ok(Exported {
        out: out.to_path_buf(),
        model_name: m.name.clone(),
        variables: super::CoSim::variables(&m).len(),
        reference,
    })
}
