//! The rig runtime: the one place a plant, a drive, sensors and a PLC program are composed and
//! stepped, and what runs them (not feature-gated; no GUI).
//!
//! - [`rig`]: [`Rig`], the rig of a scene stepped by its caller.
//! - [`record`]: the run's rig log as PLC Log writes it, and the topics beside it.
//! - [`run`]: a scene from start to end: [`run_scene`] → [`RunOutput`] with its [`Summary`].
//! - [`source`]: what the simulation thread runs, behind [`Source`]: the live twin, a log
//!   player, and the live rig mirrored through the bridge ([`mirror`]).
//! - [`thread`]: the simulation thread: commands in, snapshots out, an injected [`Clock`].
//! - [`trends`]: trends, statistics and alarms the HMI shows.
//!
//! Callers: `crowntwin run` and the tables ([`crate::headless`]), the app's live twin
//! (`crate::app` on [`thread::SimHandle`]), the rig simulator's plant source
//! ([`plant_source`]) and batch runners, all through [`Rig`].

#![warn(missing_docs)]

pub mod mirror;
pub mod plant_source;
pub mod record;
pub mod rig;
pub mod run;
pub mod source;
pub mod thread;
pub mod trends;

pub use crate::clock::Clock;
pub use record::{LoggedRow, PlcLog, Recorder, Recording, RowSampler};
pub use rig::{Fault, PlcCycle, Rig, RunError, build_plc, build_plc_with, design, drive_params, rig_setup};
pub use run::{
    MAX_KEPT_DURATION_S, RunEnd, RunOutput, SinkError, Summary, run_rig, run_rig_into, run_scene, run_scene_on,
    run_timed,
};
pub use source::{Source, SourceKind};
