//! Running a scene headless: thin entries over [`crate::runtime`], which composes and steps the
//! rig. A controller that cannot be built is an error of the run ([`RunError::Controller`]).

use crate::control::Plc;
use crate::runtime::{self, Rig, RunError, RunOutput};
use crate::scene::Scene;
use crate::sim::multibody::PlantKind;

/// Builds the scene's PLC program (its `[controller]` section with its design model).
pub fn build_plc(scene: &Scene) -> Result<Plc, RunError> {
    runtime::build_plc(scene)
}

/// Runs a scene on the reduced plant with its own controller; `progress` is called with the
/// fraction done now and then ([`runtime::run_scene`]).
pub fn try_run(scene: &Scene, progress: impl FnMut(f64)) -> Result<RunOutput, RunError> {
    runtime::run_scene(scene, progress)
}

/// Runs a scene with a given PLC program on the plant `kind`; says why when the multibody twin
/// cannot be built for the scene.
pub fn run_plant(scene: &Scene, plc: Plc, kind: PlantKind, progress: impl FnMut(f64)) -> Result<RunOutput, RunError> {
    runtime::run_rig(scene, Rig::with_plc(scene, plc, kind)?, progress, None)
}

/// Runs a scene on the reduced plant and measures the wall time of every PLC cycle, in seconds,
/// with whether the MPC solved in that cycle ([`runtime::run_timed`]).
pub fn run_timed(scene: &Scene) -> Result<(RunOutput, Vec<(f64, bool)>), RunError> {
    runtime::run_timed(scene)
}

/// The plants on the command line (`--plant reduced|multibody`).
impl clap::ValueEnum for PlantKind {
    fn value_variants<'a>() -> &'a [Self] {
        &[PlantKind::Reduced, PlantKind::Multibody]
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.as_str()))
    }
}
