//! Headless scenario runs: scene → [`crate::runtime`] rig → rig log, MCAP, summary, tables and
//! benchmarks, without a window.
//!
//! - [`run`]: running a scene (the runtime's [`crate::runtime::run_scene`] and its variants).
//! - [`outputs`]: what a run writes into its output folder.
//! - [`table`]: the thesis's Tables 7.1 and 7.2.
//! - [`to_dir`]: a scene run into an output folder (outputs, figures, frames), and a still of
//!   the 3D view.
//! - [`bench`]: the `crowntwin bench` targets (the plant loops are `sim::bench`'s), percentiles of timings.

pub mod bench;
pub mod outputs;
pub mod run;
pub mod table;
pub mod to_dir;

pub use crate::runtime::{PlcCycle, RunError, RunOutput, Summary};
pub use crate::sim::multibody::PlantKind;
pub use bench::{BenchError, BenchOptions, BenchTarget, MAX_REPEAT, percentiles, run_bench};
pub use outputs::{OutputError, RunWriter, topics_csv, write_outputs};
pub use run::{build_plc, run_plant, run_timed, try_run};
pub use table::{
    TableCell, TableError, TableOptions, TableReport, TableRequest, TableRow, TableWritten, log_table_figure,
    run_table, run_table_to, table_figure, thesis_table,
};
pub use to_dir::{
    FramesRequest, RunReport, RunRequest, RunToDirError, Still, StillError, default_run_folder, render_still,
    run_to_dir,
};
