//! The command line's arguments (the binary's; the library knows nothing of them): one
//! subcommand per use case, each argument documented as `--help` shows it.

use clap::{Parser, Subcommand};
use crowntwin::control::velocity::VelocitySource;
use crowntwin::headless::{BenchTarget, PlantKind};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "crowntwin",
    version,
    about = "Digital twin of the 1:7 scale crown-mounted heave compensator"
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Option<Cmd>,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Open the operator HMI (3D rig, trends, model vs measurement) on a scene.
    #[cfg(feature = "gui")]
    Gui {
        /// Scene file (scenes/*.toml); the embedded default scene if omitted.
        scene: Option<PathBuf>,
        /// Simulation speed, × real time (0.1–20).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Window size, WxH logical pixels.
        #[arg(long, default_value = "1280x720", value_parser = parse_size)]
        size: (u32, u32),
        /// Close the window after this many seconds (smoke tests).
        #[arg(long)]
        exit_after: Option<f64>,
        /// Save a PNG screenshot of the window just before closing (needs --exit-after).
        #[arg(long)]
        screenshot: Option<PathBuf>,
        /// Write frame-time and real-time-factor figures as JSON when closing (needs --exit-after).
        #[arg(long)]
        perf: Option<PathBuf>,
        /// Open this rig log (CSV or MCAP) in "Model vs measurement".
        #[arg(long)]
        log: Option<PathBuf>,
        /// Mirror the live rig through this bridge config (scenes/bridge/*.toml) from the start.
        #[arg(long)]
        bridge: Option<PathBuf>,
        /// Allow writing setpoints and modes to the rig (each confirmed in a dialog, refused
        /// under an alarm; read-only without it).
        #[arg(long)]
        arm: bool,
        /// Replace existing --screenshot and --perf files.
        #[arg(long)]
        force: bool,
    },
    /// Run a scenario headless and write run.csv, run.mcap and summary.json; with --table, run
    /// every cell of the thesis's Tables 7.1 and 7.2 and print them beside the thesis's numbers.
    Run {
        /// Scene file (scenes/*.toml); the embedded default scene if omitted.
        scene: Option<PathBuf>,
        /// Output folder: new or empty, or an existing one with --force.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Write into an existing non-empty output folder, replacing files of the same names.
        #[arg(long)]
        force: bool,
        /// Also write the PNG figures (hookload loops and spectrum).
        #[arg(long)]
        plots: bool,
        /// Also render the 3D view off-screen into this folder, one PNG per frame (frame_00000.png, ...).
        #[arg(long)]
        frames: Option<PathBuf>,
        /// Frames per second of simulated time for --frames.
        #[arg(long, default_value_t = 25.0)]
        fps: f64,
        /// Frame size for --frames, WxH pixels.
        #[arg(long, default_value = "1280x720", value_parser = parse_size)]
        size: (u32, u32),
        /// Run the thesis's Tables 7.1 and 7.2 (scenes/thesis/*) instead of one scene.
        #[arg(long)]
        table: bool,
        /// Plant model for --table (default: models/april_fitted.toml beside the --scenes
        /// folder if it exists, else models/thesis.toml there).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Folder of the table's scenes.
        #[arg(long, default_value = "scenes/thesis")]
        scenes: PathBuf,
        /// Folder of the May rig logs to print beside (skipped when absent).
        #[arg(long, default_value = "../shared/data/rig/may")]
        rig: PathBuf,
        /// With --table: re-tune the LuGre estimator of the ff/ffb scenes on this plant's passive
        /// run (wave 2, 6 bar, steel) as §7.2 did on the rig (`crowntwin tune-ff`), instead of
        /// the scene files' estimator.
        #[arg(long)]
        retune: bool,
        /// Plant to step: `reduced` (the reduced model) or `multibody` (the rapier twin coupled
        /// to the reduced model's hydraulics). One scene only, not with --table.
        #[arg(long, value_enum, default_value_t = PlantKind::Reduced)]
        plant: PlantKind,
    },
    /// Render the 3D view of a scene at one time off-screen into a PNG (no window, no GPU needed).
    Render {
        /// Scene file (scenes/*.toml); the embedded default scene if omitted.
        scene: Option<PathBuf>,
        /// Simulated time to show, s.
        #[arg(long, default_value_t = 0.0)]
        time: f64,
        /// PNG file to write (an existing file only with --force).
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing output file.
        #[arg(long)]
        force: bool,
        /// Image size, WxH pixels.
        #[arg(long, default_value = "1280x720", value_parser = parse_size)]
        size: (u32, u32),
    },
    /// Tune the LuGre friction estimator on a passive (follow) log as the thesis did (§7.2): fit
    /// it, on the velocity the PLC will use, to the shape of the hookload; prints the
    /// `[controller.lugre]` block.
    TuneFf {
        /// Passive rig log (CSV or MCAP), or a run.csv of a follow scene.
        log: PathBuf,
        /// Velocity source the estimator will run on.
        #[arg(long, value_enum, default_value_t = VelocitySource::Mru)]
        source: VelocitySource,
        /// Seconds at the start left out (the wave's ramp).
        #[arg(long, default_value_t = 10.0)]
        ramp: f64,
    },
    /// Convert a rig log between CSV and MCAP (by the extensions).
    Convert {
        /// Input (.csv or .mcap).
        input: PathBuf,
        /// Output (.mcap or .csv); never the input, and an existing file only with --force.
        output: PathBuf,
        /// Replace an existing output file.
        #[arg(long)]
        force: bool,
    },
    /// Fit parameters of a model to logs (bounded Levenberg–Marquardt, held-out validation).
    Fit {
        /// Rig logs (CSV or MCAP), fitted jointly.
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// Model file.
        #[arg(long)]
        model: PathBuf,
        /// Parameters to fit (`core.mass,lugre.fc`); the model's identifiable ones if omitted.
        #[arg(long, value_delimiter = ',')]
        params: Vec<String>,
        /// Where to write the fitted model (never an input; an existing file only with --force).
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing output file.
        #[arg(long)]
        force: bool,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Find the physical effect a model is missing: fit, try each effect it lacks, rank by
    /// held-out error, add the best while the improvement is real.
    Diagnose {
        /// Rig logs (CSV or MCAP), fitted jointly.
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// Starting effects (docs/rig.md §6 ids), comma-separated.
        #[arg(long, default_value = "", conflicts_with = "model")]
        effects: String,
        /// Start from this model file instead (its values and custom effects), refitted.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Skip the search for physics outside the vocabulary (`verdict.unexplained`).
        #[arg(long)]
        no_discover: bool,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write report.html with PNG figures into this folder (new or empty, or --force).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the report into an existing non-empty folder.
        #[arg(long)]
        force: bool,
    },
    /// Replay logs through a model (no fitting) and measure where it fails: per output channel
    /// RMS, NRMSE fit %, bias and max error on the held-out part, by regime, whiteness, spectra.
    Compare {
        /// Rig logs (CSV or MCAP).
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// Model file.
        #[arg(long)]
        model: PathBuf,
        /// Print one JSON object with every metric on stdout.
        #[arg(long)]
        json: bool,
        /// Write report.html with PNG figures into this folder (new or empty, or --force).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the report into an existing non-empty folder.
        #[arg(long)]
        force: bool,
    },
    /// Write an FMI 2.0 co-simulation FMU of the reduced plant with a model's effects and custom
    /// terms (docs/fmu-and-python.md); with --reference, also the plant's own inputs and outputs
    /// at every internal step on a rig log or a scene (<out>_in.csv, <out>_ref.csv,
    /// <out>_par.json: what an importer's results must reproduce).
    Fmu {
        /// Model file.
        #[arg(long, required_unless_present = "scene", conflicts_with = "scene")]
        model: Option<PathBuf>,
        /// Take the model of this scene instead (its drill-string preset applied).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Where to write the .fmu.
        #[arg(long)]
        out: PathBuf,
        /// A rig log (CSV, MCAP) or a scene whose plant inputs and outputs to write beside the FMU.
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Seconds of the reference from its start.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Write over an existing FMU (and reference files); never over an input.
        #[arg(long)]
        force: bool,
    },
    /// Mirror live rig data (OPC UA, UDP) or a replayed log, and record it to MCAP.
    Bridge {
        /// Bridge configuration (scenes/bridge/*.toml).
        #[arg(long)]
        config: PathBuf,
        /// Record to this MCAP file (chunked: a killed process leaves it readable). An existing
        /// file is kept and the recording takes the next free NAME.1.mcap, ... unless --force.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Replace an existing recording file.
        #[arg(long)]
        force: bool,
        /// Allow writing setpoints and modes to the rig (read-only without it).
        #[arg(long)]
        arm: bool,
    },
    /// Serve a replayed log or the twin's own plant running a scene as an OPC UA server and a
    /// UDP sender on loopback (the rig simulator).
    RigSim {
        /// Rig-simulator configuration (scenes/bridge/rig-sim.toml).
        #[arg(long)]
        config: PathBuf,
    },
    /// Run a sweep (a base scene and axes: sea states, controllers, pressures, strings, models,
    /// ...) or a fleet diagnosis (a manifest of rigs and their logs): every cell once, in
    /// parallel, resumable; writes table.csv, table.json and report.html (docs/sweeps.md).
    Sweep {
        /// Sweep spec or fleet manifest (scenes/sweeps/*.toml).
        spec: PathBuf,
        /// Output folder (cells/, rows/, table.csv, table.json, report.html): new, empty, this
        /// sweep's own (resumed), or any with --force.
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Write into an existing non-empty folder that is not this sweep's.
        #[arg(long)]
        force: bool,
        /// Where the cells run: `local` (the cores of this machine) or `ray` (a Ray cluster).
        #[arg(long, default_value = "local")]
        engine: crowntwin::sweep::Engine,
        /// Ray cluster address (engine ray); a running local cluster or a new one if omitted.
        #[arg(long)]
        address: Option<String>,
        /// Threads of the local engine (all cores if omitted).
        #[arg(long)]
        jobs: Option<usize>,
        /// Cells per Ray task (about four tasks per CPU if omitted).
        #[arg(long)]
        batch: Option<usize>,
        /// Python with `ray` installed, for engine ray (default $CROWNTWIN_PYTHON or python3).
        #[arg(long)]
        python: Option<String>,
        /// Engine ray: the binary and the output folder are on a path every worker mounts
        /// (nothing is shipped in the runtime environment).
        #[arg(long)]
        shared: bool,
    },
    /// Run cells of a sweep's plan and print one JSON row per cell (what a Ray task runs).
    #[command(hide = true)]
    SweepCell {
        /// The sweep's cells folder (plan.json and the cell files).
        cells: PathBuf,
        /// Cell ids.
        ids: Vec<String>,
    },
    /// Benchmarks.
    Bench {
        /// What to measure: `plant` (reduced model, wave 3, 300 s, 6 bar, thesis model),
        /// `multibody` (the multibody twin's real-time factor against the reduced model's), `diagnose`
        /// (two April logs, thesis model as start), `fit` (one 120 s April log, thesis model;
        /// plant, diagnose and fit report the baseline method beside the default), `custom` (a
        /// custom force term against the same law built in), `mpc` (the MPC's PLC cycle time in the loop,
        /// scenes/beyond/mpc_wave3_6bar_steel.toml) or `bridge` (UDP datagrams over loopback:
        /// loss and one-way latency at --rate for --seconds).
        #[arg(value_enum, default_value_t = BenchTarget::Plant)]
        what: BenchTarget,
        /// Simulated seconds (plant, mpc; default 300), or the duration of the bridge run
        /// (default 10).
        #[arg(long)]
        seconds: Option<f64>,
        /// Datagrams per second for `bridge` (the PLC sends one per 2 ms scan).
        #[arg(long, default_value_t = 500.0)]
        rate: f64,
        /// Repetitions (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Scene for `mpc` (any controller's PLC cycle can be timed this way).
        #[arg(long, default_value = "scenes/beyond/mpc_wave3_6bar_steel.toml")]
        scene: PathBuf,
        /// Rig data folder for `diagnose` and `fit`: their April logs are DATA/rig/april/*.csv.
        #[arg(long, default_value = "../shared/data")]
        data: PathBuf,
    },
}

/// `--size WxH`: each side 200–8192 pixels.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("--size {s}: expected WxH, e.g. 1280x720"))?;
    let w: u32 = w.trim().parse().map_err(|e| format!("--size {s}: bad width ({e})"))?;
    let h: u32 = h.trim().parse().map_err(|e| format!("--size {s}: bad height ({e})"))?;
    if !(200..=8192).contains(&w) || !(200..=8192).contains(&h) {
        return Err(format!("--size {s}: each side must be 200–8192 pixels"));
    }
    Ok((w, h))
}
