//! Sweeps: many deterministic cells (scenes, or diagnoses of a rig's logs), run on the cores
//! of this machine or as tasks on a Ray cluster, gathered into one table and a report.
//!
//! `crowntwin sweep SPEC --out DIR`:
//! 1. the spec ([`spec`]: a base scene and its axes, or a fleet manifest, [`fleet`]) expands
//!    into cells, each written as a file that runs on its own (`DIR/cells/<id>.toml`, with the
//!    model and log files it reads copied into `DIR/cells/files/`) and listed in
//!    `DIR/cells/plan.json` ([`plan`]);
//! 2. the cells without a row in `DIR/rows/` run ([`cell`]) on an engine: `local` (rayon over
//!    the cores, the default) or `ray` (each batch of cells a Ray task that runs this binary's
//!    hidden `sweep-cell` subcommand on its worker; `python/crowntwin_ray.py` is the driver);
//!    each row is written atomically as `DIR/rows/<id>.json`, so a killed sweep continues
//!    where it stopped and no cell ever has two rows;
//! 3. the rows become `DIR/table.csv`, `DIR/table.json` ([`table`]) and `DIR/report.html`
//!    ([`report`]).

pub mod cell;
pub mod fleet;
pub mod plan;
pub mod report;
pub mod spec;
pub mod table;

use cell::Row;
use plan::{Limit, Plan, PlanCell};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The Ray driver, shipped inside the binary and written beside the sweep when it runs.
pub const RAY_DRIVER: &str = include_str!("../../python/crowntwin_ray.py");

/// Problems with a sweep.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A spec, manifest, cell or plan file says something that cannot be run.
    #[error("{what}: {message}")]
    Spec {
        /// Which file or field.
        what: String,
        /// What is wrong.
        message: String,
    },
    /// A file cannot be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// A figure of the report cannot be drawn or written (the error names its file).
    #[error(transparent)]
    Plot(crate::plots::PlotError),
    /// The Ray driver cannot be started or failed.
    #[error("ray engine: {0}")]
    Ray(String),
    /// Cells still without a row after the engine returned.
    #[error(
        "{missing} of {total} cells have no row after the run; run the sweep again to continue{}",
        unreadable.first().map_or(String::new(), |(p, why)| format!(
            " ({} row file(s) could not be read, e.g. {}: {why})",
            unreadable.len(),
            p.display()
        ))
    )]
    Incomplete {
        /// Cells without a row.
        missing: usize,
        /// Cells in the plan.
        total: usize,
        /// Row files that exist but could not be read, with the reason.
        unreadable: Vec<(PathBuf, String)>,
    },
    /// A cell id that the plan does not have.
    #[error("cell {0} is not in the plan")]
    UnknownCell(String),
}

/// Where the cells run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    /// Threads on this machine (rayon).
    Local,
    /// Tasks on a Ray cluster.
    Ray,
}

/// An engine name that is neither `local` nor `ray`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown engine {name:?} (local, ray)")]
pub struct UnknownEngine {
    /// The name as given.
    pub name: String,
}

impl std::str::FromStr for Engine {
    type Err = UnknownEngine;
    fn from_str(s: &str) -> Result<Engine, UnknownEngine> {
        match s {
            "local" => Ok(Engine::Local),
            "ray" => Ok(Engine::Ray),
            other => Err(UnknownEngine {
                name: other.to_string(),
            }),
        }
    }
}

/// Settings of the Ray engine.
#[derive(Debug, Clone, Default)]
pub struct RayOptions {
    /// Cluster address (`ray.init(address=...)`); a running local cluster, or a new one, when
    /// absent.
    pub address: Option<String>,
    /// Python interpreter with `ray` installed (`python3` when absent).
    pub python: Option<String>,
    /// Cells per task (the driver picks about four tasks per CPU when absent).
    pub batch: Option<usize>,
    /// The binary and the cells folder are on a path every worker sees (a shared file system)
    /// instead of being shipped in the job's runtime environment.
    pub shared: bool,
}

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct Options {
    /// Output folder.
    pub out: PathBuf,
    /// Write into an existing non-empty folder that holds no sweep plan (`--force`); a folder
    /// with a plan is this sweep's (or an earlier spec's) and is resumed without it.
    pub force: bool,
    /// Engine.
    pub engine: Engine,
    /// Threads of the local engine (all cores when absent).
    pub jobs: Option<usize>,
    /// Draw a progress bar (local engine).
    pub progress: bool,
    /// Ray settings.
    pub ray: RayOptions,
}

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Cells in the plan.
    pub cells: usize,
    /// Cells run now.
    pub ran: usize,
    /// Cells whose rows were already there (a resumed sweep).
    pub reused: usize,
    /// Row files found at the start that could not be read (their cells ran again), with the reason.
    pub replaced: Vec<(PathBuf, String)>,
    /// Rows that carry an error instead of figures.
    pub errors: usize,
    /// Wall time of running the cells, s.
    pub run_wall_s: f64,
    /// The report page.
    pub report: String,
}

/// What a sweep did, in words: a line per row file that could not be read, then the counts
/// and the report page.
impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (p, why) in &self.replaced {
            writeln!(
                f,
                "row file {} could not be read ({why}); its cell ran again",
                p.display()
            )?;
        }
        write!(
            f,
            "{} cells: {} run now in {:.1} s, {} already done, {} with errors; wrote {}",
            self.cells, self.ran, self.run_wall_s, self.reused, self.errors, self.report
        )
    }
}

impl From<crate::data::input::InputError> for SweepError {
    fn from(e: crate::data::input::InputError) -> Self {
        let path = match &e {
            crate::data::input::InputError::NotAFile { path, .. }
            | crate::data::input::InputError::TooLarge { path, .. }
            | crate::data::input::InputError::Io { path, .. } => PathBuf::from(path),
        };
        SweepError::Io {
            path,
            message: e.detail(),
        }
    }
}

/// Writes the plan of a spec or fleet manifest into `out/cells`.
pub fn plan(spec_path: &Path, out: &Path) -> Result<Plan, SweepError> {
    let text = crate::data::input::read_text(spec_path)?;
    let cells_dir = out.join("cells");
    if fleet::is_manifest(&text) {
        return fleet::write_fleet_plan(spec_path, &text, &cells_dir);
    }
    let dir = spec_path.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let spec = spec::Spec::parse(&text, &spec_path.display().to_string(), &dir)?;
    let cells = spec.cells()?;
    let limit = spec.file.report.as_ref().map(|r| Limit {
        metric: r.metric.clone(),
        limit_n: r.limit_n,
    });
    if let Some(l) = &limit
        && !table::METRICS.contains(&l.metric.as_str())
    {
        return Err(SweepError::Spec {
            what: "report.metric".into(),
            message: format!("{:?} is not a column ({})", l.metric, table::METRICS.join(", ")),
        });
    }
    plan::write_scene_plan(&spec.file.sweep.name, &cells, limit, &cells_dir)
}

/// Runs the given cells of a plan on this machine, writing each row as it completes.
fn run_local(
    plan: &Plan,
    cells_dir: &Path,
    rows_dir: &Path,
    pending: &[&PlanCell],
    opts: &Options,
) -> Result<(), SweepError> {
    use rayon::prelude::*;
    let pb = (opts.progress && !pending.is_empty()).then(|| {
        let pb = indicatif::ProgressBar::new(pending.len() as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} cells, eta {eta}") {
            pb.set_style(style.progress_chars("=> "));
        }
        pb.set_message(plan.name.clone());
        pb
    });
    let work = || -> Result<(), SweepError> {
        pending.par_iter().try_for_each(|c| {
            let row = cell::run_cell(plan, cells_dir, c);
            table::write_row(rows_dir, &row)?;
            if let Some(pb) = &pb {
                pb.inc(1);
            }
            Ok(())
        })
    };
    let result = match opts.jobs {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .map_err(|e| SweepError::Spec {
                what: "--jobs".into(),
                message: e.to_string(),
            })?
            .install(work),
        None => work(),
    };
    if let Some(pb) = &pb {
        pb.finish_and_clear();
    }
    result
}

/// Runs the given cells as Ray tasks through the Python driver.
fn run_ray(cells_dir: &Path, rows_dir: &Path, pending: &[&PlanCell], opts: &Options) -> Result<(), SweepError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| SweepError::Io {
            path: p,
            message: e.to_string(),
        }
    };
    let ray_dir = opts.out.join("ray");
    std::fs::create_dir_all(&ray_dir).map_err(io(&ray_dir))?;
    let driver = ray_dir.join("crowntwin_ray.py");
    plan::write_atomic(&driver, RAY_DRIVER)?;
    let ids = ray_dir.join("pending.txt");
    let list: String = pending.iter().map(|c| format!("{}\n", c.id)).collect();
    plan::write_atomic(&ids, &list)?;
    let exe = std::env::current_exe().map_err(|e| SweepError::Ray(format!("cannot find this binary: {e}")))?;
    let python = opts
        .ray
        .python
        .clone()
        .or_else(|| std::env::var("CROWNTWIN_PYTHON").ok())
        .unwrap_or_else(|| "python3".into());
    let mut cmd = std::process::Command::new(&python);
    cmd.arg(&driver)
        .arg("--binary")
        .arg(&exe)
        .arg("--cells")
        .arg(cells_dir)
        .arg("--rows")
        .arg(rows_dir)
        .arg("--pending")
        .arg(&ids);
    if let Some(a) = &opts.ray.address {
        cmd.arg("--address").arg(a);
    }
    if let Some(b) = opts.ray.batch {
        cmd.arg("--batch").arg(b.to_string());
    }
    if opts.ray.shared {
        cmd.arg("--shared");
    }
    let status = cmd
        .status()
        .map_err(|e| SweepError::Ray(format!("cannot start {python} (a Python with `ray` installed): {e}")))?;
    if !status.success() {
        return Err(SweepError::Ray(format!(
            "the driver ({python} {}) failed: {status}",
            driver.display()
        )));
    }
    Ok(())
}

/// Runs a sweep (or a fleet diagnosis): plan, run the cells without rows, write the table and
/// the report.
pub fn run(spec_path: &Path, opts: &Options) -> Result<Outcome, SweepError> {
    // The output rule (data::output::Policy): never over the spec, into a new or empty folder,
    // a sweep's own folder (resumed), or any with --force.
    crate::data::output::Policy::new([spec_path], opts.force)
        .folder_where(&opts.out, |d| d.join("cells").join("plan.json").is_file())
        .map_err(|e| SweepError::Spec {
            what: "--out".into(),
            message: e.to_string(),
        })?;
    let plan = plan(spec_path, &opts.out)?;
    let cells_dir = opts.out.join("cells");
    let rows_dir = opts.out.join("rows");
    let (have, unreadable_before) = table::read_rows_noting(&rows_dir);
    let pending: Vec<&PlanCell> = plan.cells.iter().filter(|c| !have.contains_key(&c.id)).collect();
    let reused = plan.cells.len() - pending.len();
    let wall = Instant::now();
    if !pending.is_empty() {
        match opts.engine {
            Engine::Local => run_local(&plan, &cells_dir, &rows_dir, &pending, opts)?,
            Engine::Ray => run_ray(&cells_dir, &rows_dir, &pending, opts)?,
        }
    }
    let run_wall_s = wall.elapsed().as_secs_f64();
    let (rows, unreadable) = table::read_rows_noting(&rows_dir);
    let missing = plan.cells.iter().filter(|c| !rows.contains_key(&c.id)).count();
    if missing > 0 {
        return Err(SweepError::Incomplete {
            missing,
            total: plan.cells.len(),
            unreadable,
        });
    }
    let recs = table::records(&plan, &rows);
    table::write_tables(&plan, &recs, &opts.out)?;
    let report = report::write_report(&plan, &recs, &opts.out)?;
    let errors = plan
        .cells
        .iter()
        .filter(|c| rows.get(&c.id).is_some_and(|r| r.error.is_some()))
        .count();
    Ok(Outcome {
        cells: plan.cells.len(),
        ran: pending.len(),
        reused,
        replaced: unreadable_before,
        errors,
        run_wall_s,
        report,
    })
}

/// Runs cells of the plan in `cells_dir` one after the other (the body of a Ray task): each
/// row is written to `rows_dir` when given, else printed as one JSON line on `out`.
pub fn run_cells(
    cells_dir: &Path,
    ids: &[String],
    rows_dir: Option<&Path>,
    out: &mut dyn std::io::Write,
) -> Result<Vec<Row>, SweepError> {
    let plan = plan::read_plan(cells_dir)?;
    let mut rows = Vec::with_capacity(ids.len());
    for id in ids {
        let c = plan
            .cells
            .iter()
            .find(|c| &c.id == id)
            .ok_or_else(|| SweepError::UnknownCell(id.clone()))?;
        let row = cell::run_cell(&plan, cells_dir, c);
        match rows_dir {
            Some(d) => table::write_row(d, &row)?,
            None => {
                let line = serde_json::to_string(&row).map_err(|e| SweepError::Spec {
                    what: format!("row {id}"),
                    message: e.to_string(),
                })?;
                writeln!(out, "{line}").map_err(|e| SweepError::Io {
                    path: PathBuf::from("<stdout>"),
                    message: e.to_string(),
                })?;
                let _ = out.flush();
            }
        }
        rows.push(row);
    }
    Ok(rows)
}
