//! Model versus measurement: replay a log through a model, measure where it fails, estimate
//! parameters, and find the physical effect a model is missing. No GUI.

pub mod bench;
pub mod cancel;
pub mod diagnose;
pub mod discover;
pub mod explain;
pub mod fit;
pub mod init;
pub mod metrics;
pub mod propose;
pub mod replay;
pub mod report;
pub mod significance;
pub mod stream;
pub mod structure;

use crate::data::load_replayable;
use replay::Experiment;
use std::path::Path;

/// Loads logs and prepares them for replay.
pub fn load_experiments(paths: &[impl AsRef<Path>]) -> Result<Vec<Experiment>, crate::data::LoadError> {
    paths
        .iter()
        .map(|p| {
            let log = load_replayable(p.as_ref())?;
            Ok(Experiment::from_log(&log)?)
        })
        .collect()
}
