//! The `crowntwin` command line: a thin layer over the library.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use crowntwin::control::velocity::VelocitySource;
use crowntwin::data::{self, mcap_io};
use crowntwin::headless;
use crowntwin::headless::{BenchTarget, PlantKind};
use crowntwin::scene::Scene;
use crowntwin::sim::model::Model;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "crowntwin",
    version,
    about = "Digital twin of the 1:7 scale crown-mounted heave compensator"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Open the operator HMI (3D rig, trends, model vs measurement) on a scene.
    #[cfg(feature = "gui")]
    Gui {
        /// Scene file (scenes/*.toml); the embedded default scene if omitted.
        scene: Option<PathBuf>,
        /// Simulation speed, × real time (0.1–20).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Window size, WxH logical pixels.
        #[arg(long, default_value = "1280x720")]
        size: String,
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
    },
    /// Run a scenario headless and write run.csv, run.mcap and summary.json; with --table, run
    /// every cell of the thesis's Tables 7.1 and 7.2 and print them beside the thesis's numbers.
    Run {
        /// Scene file (scenes/*.toml); the embedded default scene if omitted.
        scene: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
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
        #[arg(long, default_value = "1280x720")]
        size: String,
        /// Run the thesis's Tables 7.1 and 7.2 (scenes/thesis/*) instead of one scene.
        #[arg(long)]
        table: bool,
        /// Plant model for --table (default scenes/models/april_fitted.toml if it exists, else
        /// scenes/models/thesis.toml).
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
        /// PNG file to write.
        #[arg(long)]
        out: PathBuf,
        /// Image size, WxH pixels.
        #[arg(long, default_value = "1280x720")]
        size: String,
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
        /// Where to write the fitted model.
        #[arg(long)]
        out: PathBuf,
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
        /// Write report.html with PNG figures into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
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
        /// Write report.html with PNG figures into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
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
        /// Output folder (cells/, rows/, table.csv, table.json, report.html).
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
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
        /// plant, diagnose and fit report the previous method beside the new one), `mpc` (the MPC's PLC cycle time in the loop,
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
    },
}

/// Prints a line to stdout, ignoring a closed pipe (`crowntwin ... | head` must not panic).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("error: {}", error_text(&e));
        std::process::exit(1);
    }
}

/// The error and its causes, each cause once: most of the library's errors already name their
/// cause in their own message ("{file}: cannot read: {source}"), so a cause whose text is
/// already there is not repeated.
fn error_text(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !out.contains(&c) {
            out.push_str(": ");
            out.push_str(&c);
        }
    }
    out
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        #[cfg(feature = "gui")]
        None if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) => {
            eprintln!("no display (DISPLAY is not set): running the default scene headless, as `crowntwin run`");
            cmd_run(None, Path::new("out/run"), false, None, PlantKind::Reduced)
        }
        #[cfg(feature = "gui")]
        None => cmd_gui(None, crowntwin::app::GuiOptions::default()),
        #[cfg(not(feature = "gui"))]
        None => cmd_run(None, Path::new("out/run"), false, None, PlantKind::Reduced),
        #[cfg(feature = "gui")]
        Some(Cmd::Gui {
            scene,
            speed,
            size,
            exit_after,
            screenshot,
            perf,
            log,
            bridge,
            arm,
        }) => {
            let (w, h) = parse_size(&size)?;
            let opts = crowntwin::app::GuiOptions {
                size: (w as f32, h as f32),
                speed,
                exit_after,
                screenshot,
                perf,
                open_log: log,
                bridge,
                armed: arm,
            };
            cmd_gui(scene.as_deref(), opts)
        }
        Some(Cmd::Run {
            table: true,
            model,
            scenes,
            rig,
            out,
            retune,
            plant,
            ..
        }) => {
            if plant != PlantKind::Reduced {
                bail!(
                    "--table runs the reduced plant; --plant {} takes one scene",
                    plant.as_str()
                );
            }
            cmd_table(model.as_deref(), &scenes, &rig, &out, retune)
        }
        Some(Cmd::Run {
            scene,
            out,
            plots,
            frames,
            fps,
            size,
            plant,
            ..
        }) => {
            let frames = match frames {
                Some(_) if !(fps.is_finite() && fps > 0.0) => {
                    bail!("--fps {fps}: must be a positive number of frames per second")
                }
                Some(dir) => Some((dir, fps, parse_size(&size)?)),
                None => None,
            };
            cmd_run(scene.as_deref(), &out, plots, frames, plant)
        }
        Some(Cmd::Render { scene, time, out, size }) => cmd_render(scene.as_deref(), time, &out, parse_size(&size)?),
        Some(Cmd::Convert { input, output, force }) => cmd_convert(&input, &output, force),
        Some(Cmd::Bridge {
            config,
            record,
            arm,
            force,
        }) => cmd_bridge(&config, record.as_deref(), arm, force),
        Some(Cmd::RigSim { config }) => cmd_rig_sim(&config),
        Some(Cmd::TuneFf { log, source, ramp }) => cmd_tune_ff(&log, source, ramp),
        Some(Cmd::Bench {
            what,
            seconds,
            rate,
            repeat,
            scene,
        }) => {
            // Sizes from arguments are bounded before anything is allocated or looped on (the
            // bridge bench bounds its own duration and rate).
            if let Some(s) = seconds
                && !matches!(what, BenchTarget::Bridge)
                && !(s > 0.0 && s <= crowntwin::runtime::MAX_KEPT_DURATION_S)
            {
                bail!(
                    "--seconds {s}: must be in (0, {:e}] simulated seconds",
                    crowntwin::runtime::MAX_KEPT_DURATION_S
                );
            }
            if !(1..=1000).contains(&repeat) {
                bail!("--repeat {repeat}: must be 1..=1000");
            }
            let opts = headless::BenchOptions {
                seconds,
                rate_hz: rate,
                repeat,
                scene,
                april: Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/rig/april"),
            };
            say!("{}", headless::run_bench(what, &opts)?);
            Ok(())
        }
        Some(Cmd::Fit {
            logs,
            model,
            params,
            out,
            json,
        }) => cmd_fit(&logs, &model, &params, &out, json),
        Some(Cmd::Diagnose {
            logs,
            effects,
            model,
            no_discover,
            json,
            out,
        }) => cmd_diagnose(&logs, &effects, model.as_deref(), !no_discover, json, out.as_deref()),
        Some(Cmd::Compare { logs, model, json, out }) => cmd_compare(&logs, &model, json, out.as_deref()),
        Some(Cmd::Fmu {
            model,
            scene,
            out,
            reference,
            seconds,
        }) => cmd_fmu(model.as_deref(), scene.as_deref(), &out, reference.as_deref(), seconds),

        Some(Cmd::Sweep {
            spec,
            out,
            engine,
            address,
            jobs,
            batch,
            python,
            shared,
        }) => {
            let ray = crowntwin::sweep::RayOptions {
                address,
                python,
                batch,
                shared,
            };
            let progress = std::io::stderr().is_terminal();
            let opts = crowntwin::sweep::Options {
                out,
                engine,
                jobs,
                progress,
                ray,
            };
            let o = crowntwin::sweep::run(&spec, &opts)?;
            say!(
                "{} cells: {} run now in {:.1} s, {} already done, {} with errors; wrote {}",
                o.cells,
                o.ran,
                o.run_wall_s,
                o.reused,
                o.errors,
                o.report
            );
            Ok(())
        }
        Some(Cmd::SweepCell { cells, ids }) => {
            crowntwin::sweep::run_cells(&cells, &ids, None, &mut std::io::stdout().lock())?;
            Ok(())
        }
    }
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {s}: expected WxH, e.g. 1280x720"))?;
    let w: u32 = w.trim().parse().with_context(|| format!("--size {s}: bad width"))?;
    let h: u32 = h.trim().parse().with_context(|| format!("--size {s}: bad height"))?;
    if !(200..=8192).contains(&w) || !(200..=8192).contains(&h) {
        bail!("--size {s}: each side must be 200–8192 pixels");
    }
    Ok((w, h))
}

#[cfg(feature = "gui")]
fn cmd_gui(scene_path: Option<&Path>, opts: crowntwin::app::GuiOptions) -> Result<()> {
    if opts.speed.is_nan() || opts.speed <= 0.0 {
        bail!("--speed must be a positive number (0.1–20)");
    }
    if (opts.screenshot.is_some() || opts.perf.is_some()) && opts.exit_after.is_none() {
        bail!("--screenshot and --perf are written when the window closes: give --exit-after SECONDS");
    }
    if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) {
        bail!("no display: DISPLAY is not set (on a machine without a screen: xvfb-run -a crowntwin gui ...)");
    }
    let scene = match scene_path {
        Some(p) => Scene::load(p)?,
        None => Scene::default_scene()?,
    };
    crowntwin::app::run_native(scene, opts)
}

fn progress_bar(len: u64) -> Option<indicatif::ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let pb = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {percent}% eta {eta}") {
        pb.set_style(style.progress_chars("=> "));
    }
    Some(pb)
}

/// Renders the scene's 3D view at simulated time `t` (the scene runs up to `t` first).
fn cmd_render(scene_path: Option<&Path>, t: f64, out: &Path, (w, h): (u32, u32)) -> Result<()> {
    let mut scene = match scene_path {
        Some(p) => Scene::load(p)?,
        None => Scene::default_scene()?,
    };
    if !(t.is_finite() && t >= 0.0) {
        bail!("--time {t}: must be a time in seconds, ≥ 0");
    }
    if t > scene.file.scene.duration_s {
        bail!("--time {t}: the scene lasts {} s", scene.file.scene.duration_s);
    }
    // Simulate only as far as needed (plus a log interval, so a sample at t exists).
    scene.file.scene.duration_s = (t + 0.05).min(scene.file.scene.duration_s);
    let result = headless::try_run(&scene, |_| {})?;
    let view = crowntwin::render::playback::view_at(&result.log, Some(&result.truth), t);
    let mut renderer = crowntwin::render::OffscreenRenderer::new()?;
    let png = renderer.render_png(&view, &crowntwin::render::OrbitCamera::default(), w, h)?;
    std::fs::write(out, png).with_context(|| format!("cannot write {}", out.display()))?;
    say!(
        "{}: t = {t} s, stroke {:.3} m, hookload {:.0} N; wrote {} ({w}x{h}, {})",
        scene.file.scene.name,
        view.stroke_m,
        view.hook_n,
        out.display(),
        renderer.adapter_info().name
    );
    Ok(())
}

fn cmd_run(
    scene_path: Option<&Path>,
    out: &Path,
    plots: bool,
    frames: Option<(PathBuf, f64, (u32, u32))>,
    kind: PlantKind,
) -> Result<()> {
    let scene = match scene_path {
        Some(p) => Scene::load(p)?,
        None => Scene::default_scene()?,
    };
    if let Some((_, fps, _)) = &frames {
        // Every frame is rendered and written: bound the count before the run.
        let n = scene.file.scene.duration_s * fps;
        if !(*fps > 0.0 && *fps <= 1000.0 && n <= 1e6) {
            bail!("--fps {fps} must be in (0, 1000] and give at most 1e6 frames over the scene's duration ({n:e})");
        }
    }
    let pb = progress_bar(1000);
    if let Some(pb) = &pb {
        pb.set_message(scene.file.scene.name.clone());
    }
    // The rows stream into the outputs as they come; plots and frames need them all, so only
    // then are they kept too (a run that keeps them is bounded: runtime::MAX_KEPT_DURATION_S).
    let keep = plots || scene.file.output.plots || frames.is_some();
    let rig = crowntwin::runtime::Rig::new(&scene, kind)?;
    let mut kept = keep.then(|| crowntwin::runtime::Recording::new(&scene, &rig));
    if keep && scene.file.scene.duration_s > crowntwin::runtime::MAX_KEPT_DURATION_S {
        bail!(
            "scene.duration_s = {} s: --plots/--frames keep every row in memory and allow at most {:e} s; run without them to stream the outputs",
            scene.file.scene.duration_s,
            crowntwin::runtime::MAX_KEPT_DURATION_S
        );
    }
    let meta = crowntwin::runtime::record::metadata(&scene, &rig);
    let mut writer = headless::RunWriter::create(&scene, &meta, out)?;
    let end = crowntwin::runtime::run_rig_into(
        &scene,
        rig,
        |row| {
            if let Some(k) = kept.as_mut() {
                k.push(row);
            }
            writer.row(row).map_err(Into::into)
        },
        |f| {
            if let Some(pb) = &pb {
                pb.set_position((f * 1000.0) as u64);
            }
        },
        None,
    )?;
    if let Some(pb) = &pb {
        pb.finish_and_clear();
    }
    let mut written = writer.finish(&scene, &end.summary)?;
    if let Some(rec) = &kept {
        if plots || scene.file.output.plots {
            let files = crowntwin::plots::run_figures(&rec.log, out, &scene.file.scene.name, scene.ramp_s)
                .map_err(anyhow::Error::msg)?;
            written.extend(files);
        }
        if let Some((dir, fps, size)) = frames {
            let mut renderer = crowntwin::render::OffscreenRenderer::new()?;
            let files = crowntwin::render::playback::write_frames(
                &mut renderer,
                &rec.log,
                Some(&rec.truth),
                &crowntwin::render::OrbitCamera::default(),
                size,
                fps,
                &dir,
            )?;
            written.push(format!("{} frames in {}", files.len(), dir.display()));
        }
    }
    let s = &end.summary;
    if !s.hookload_mean_n.is_finite() {
        // The figures are taken after the platform's start-up ramp; a scene that ends before
        // it has none.
        say!(
            "{} ({} plant): no hookload figures: the scene's {} s end within the platform's {} s start-up ramp; {:.0} s simulated in {:.2} s ({:.0}x real time)",
            s.scene,
            s.plant,
            scene.file.scene.duration_s,
            scene.ramp_s,
            s.sim_seconds,
            s.wall_seconds,
            s.realtime_factor
        );
    } else {
        say!(
            "{} ({} plant): hookload mean {:.0} N, RMS {:.1} N, min {:.0} N, max {:.0} N; {:.0} s simulated in {:.2} s ({:.0}x real time)",
            s.scene,
            s.plant,
            s.hookload_mean_n,
            s.hookload_rms_n,
            s.hookload_min_n,
            s.hookload_max_n,
            s.sim_seconds,
            s.wall_seconds,
            s.realtime_factor
        );
    }
    if let (Some(sp), Some(rms)) = (s.setpoint_n, s.hookload_rms_setpoint_n) {
        say!(
            "controller {}: RMS about the setpoint {sp:.0} N: {rms:.1} N; rack force {:.0} N RMS",
            s.controller,
            s.rack_force_rms_n
        );
    } else {
        say!("controller {}", s.controller);
    }
    for a in &s.alarms {
        say!("ALARM: {a}");
    }
    for w in written {
        say!("wrote {w}");
    }
    Ok(())
}

fn cmd_convert(input: &Path, output: &Path, force: bool) -> Result<()> {
    data::output::check_output(Some(input), output, force)?;
    let log = data::load_log(input)?;
    if let Some(note) = log.meta_value("recovered") {
        eprintln!("{}: {note}", input.display());
    }
    match output.extension().and_then(|e| e.to_str()) {
        Some("mcap") => mcap_io::write_log(&log, &[], output)?,
        Some("csv") => log.write_csv(output).with_context(|| format!("{}", output.display()))?,
        _ => bail!("{}: output must end in .mcap or .csv", output.display()),
    }
    say!(
        "{} samples, {} gaps: {} -> {}",
        log.len(),
        log.gaps(),
        input.display(),
        output.display()
    );
    Ok(())
}

fn cmd_fit(logs: &[PathBuf], model_path: &Path, params: &[String], out: &Path, json: bool) -> Result<()> {
    use crowntwin::identify::{fit, init, load_experiments};
    // The fitted model never replaces the model it started from.
    data::output::check_output(Some(model_path), out, true)?;
    let exps = load_experiments(logs)?;
    let mut model = Model::load(model_path)?;
    let mut opts = fit::FitOptions::for_model(&model);
    if !params.is_empty() {
        opts.params = params
            .iter()
            .map(|p| model.param_ref(p))
            .collect::<Result<_, _>>()
            .map_err(anyhow::Error::msg)?;
    } else {
        init::initial_guess(&mut model, &exps);
    }
    let pb = progress_bar(opts.max_iter as u64);
    let t0 = std::time::Instant::now();
    let res = fit::fit(&model, &exps, &opts, |it, c| {
        if let Some(pb) = &pb {
            pb.set_position(it as u64);
            pb.set_message(format!("cost {c:.4}"));
        }
    });
    if let Some(pb) = &pb {
        pb.finish_and_clear();
    }
    let preds = fit::predict_all(&res.model, &exps, &opts);
    // The fitted model must carry every log to its end: one that diverges is not written.
    diverged(out, &exps, &preds).with_context(|| format!("the fit did not converge; {} not written", out.display()))?;
    let (rms, norm) = fit::heldout_rms(&exps, &preds, &opts);
    if rms.iter().any(|r| !r.is_finite()) {
        bail!(
            "the fitted model diverges on these logs (held-out RMS {rms:?}); {} not written",
            out.display()
        );
    }
    res.model.save(out).with_context(|| format!("{}", out.display()))?;
    if json {
        let heldout: serde_json::Map<String, serde_json::Value> = (0..5)
            .map(|k| {
                (
                    crowntwin::identify::replay::out_name(k).to_string(),
                    serde_json::json!(rms[k]),
                )
            })
            .collect();
        let v = serde_json::json!({"fit": res, "heldout_rms": heldout, "heldout_normalised_mse": norm, "wall_seconds": t0.elapsed().as_secs_f64()});
        say!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        say!(
            "{}",
            crowntwin::identify::explain::EstimatesText(&res).to_string().trim_end()
        );
        for (k, r) in rms.iter().enumerate() {
            say!("held-out RMS {:<18} {:.4}", crowntwin::identify::replay::out_name(k), r);
        }
        say!(
            "{} iterations, {:.1} s; wrote {}",
            res.iterations,
            t0.elapsed().as_secs_f64(),
            out.display()
        );
    }
    Ok(())
}

fn cmd_diagnose(
    logs: &[PathBuf],
    effects: &str,
    model: Option<&Path>,
    discover: bool,
    json: bool,
    out: Option<&Path>,
) -> Result<()> {
    use crowntwin::identify::{diagnose, load_experiments};
    let start = crowntwin::sim::effects::parse_list(effects).map_err(anyhow::Error::msg)?;
    let start_model = model.map(crowntwin::sim::model::Model::load).transpose()?;
    let exps = load_experiments(logs)?;
    let pb = progress_bar(0);
    let report = |m: &str| {
        if let Some(pb) = &pb {
            pb.set_message(m.to_string());
            pb.tick();
        }
    };
    let dopts = diagnose::DiagnoseOptions {
        discover,
        ..Default::default()
    };
    let d = match start_model {
        Some(m) => diagnose::diagnose_model(&exps, m, &report, &dopts)?,
        None => diagnose::diagnose_with(&exps, &start, &report, &dopts)?,
    };
    if let Some(pb) = &pb {
        pb.finish_and_clear();
    }
    if let Some(dir) = out {
        let files = crowntwin::identify::report::diagnosis_report(&d, &exps, dir)?;
        if !json {
            say!("wrote {}", files);
        }
    }
    if json {
        say!("{}", serde_json::to_string_pretty(&d)?);
        return Ok(());
    }
    say!("{d}");
    Ok(())
}

/// `Err` naming the log, the time and the cause when the model `model` diverged on one of
/// the logs (its prediction stops short).
fn diverged(
    model: &Path,
    exps: &[crowntwin::identify::replay::Experiment],
    preds: &[crowntwin::identify::replay::Prediction],
) -> Result<()> {
    for (exp, pred) in exps.iter().zip(preds) {
        if pred.diverged {
            let at = exp.t.get(pred.len).or(exp.t.last()).copied().unwrap_or(f64::NAN);
            bail!(
                "model {} diverges on {} at t = {at:.3} s (log time, after {} of {} samples){}",
                model.display(),
                exp.name,
                pred.len,
                exp.t.len(),
                pred.cause.as_ref().map(|c| format!(": {c}")).unwrap_or_default()
            );
        }
    }
    Ok(())
}

fn cmd_compare(logs: &[PathBuf], model_path: &Path, json: bool, out: Option<&Path>) -> Result<()> {
    use crowntwin::identify::metrics::{self, MetricsOptions, SegmentMetrics};
    use crowntwin::identify::replay::out_name;
    use crowntwin::identify::{fit, load_experiments, report};
    let model = Model::load(model_path).with_context(|| "cannot use the model".to_string())?;
    let exps = load_experiments(logs)?;
    let opts = fit::FitOptions::for_model(&model);
    let preds = fit::predict_all(&model, &exps, &opts);
    // A model that diverges on a log is an error (never a table of what came before or NaN).
    diverged(model_path, &exps, &preds)?;
    let m = metrics::analyse(&exps, &preds, &opts, &MetricsOptions::default());
    if let Some(h) = m.pooled_segment("heldout")
        && h.channels.values().any(|e| !e.rms.is_finite())
    {
        bail!(
            "model {} diverges on these logs: no finite held-out error to report",
            model_path.display()
        );
    }
    let effects: Vec<&str> = model.effect_ids().iter().map(|e| e.as_str()).collect();
    if json {
        let v = serde_json::json!({
            "model": { "name": model.name, "file": model_path.display().to_string(), "effects": effects },
            "logs": exps.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
            "metrics": m,
        });
        if let Some(dir) = out {
            report::write_compare_report(&model, &exps, preds, m, dir)?;
        }
        say!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    say!(
        "model {} [{}], {} log(s), replayed without fitting",
        model.name,
        effects.join(", "),
        exps.len()
    );
    let table = |s: &SegmentMetrics| {
        say!("{} ({} samples, {:.1} s):", s.segment, s.samples, s.duration_s);
        say!(
            "  {:<18} {:>12} {:>8} {:>12} {:>12}",
            "channel",
            "RMS",
            "fit %",
            "bias",
            "max |e|"
        );
        for ch in (0..5).map(out_name) {
            if let Some(e) = s.channels.get(ch) {
                say!(
                    "  {:<18} {:>12.5} {:>8.1} {:>12.5} {:>12.5}",
                    ch,
                    e.rms,
                    e.fit_pct,
                    e.bias,
                    e.max_abs
                );
            }
        }
    };
    for seg in ["heldout", "training"] {
        if let Some(s) = m.pooled_segment(seg) {
            table(s);
        }
    }
    if let Some(h) = m.pooled_segment("heldout") {
        say!("held-out by regime, RMS (fit %):");
        let chans: Vec<&str> = (0..5).map(out_name).filter(|c| h.channels.contains_key(*c)).collect();
        let mut head = format!("  {:<30} {:>7}", "regime", "samples");
        for ch in &chans {
            head.push_str(&format!(" {ch:>22}"));
        }
        say!("{head}");
        for r in &h.regimes {
            let mut line = format!("  {:<30} {:>7}", r.name, r.samples);
            for ch in &chans {
                let cell = r
                    .channels
                    .get(*ch)
                    .map_or("-".to_string(), |e| format!("{:.4} ({:.0})", e.rms, e.fit_pct));
                line.push_str(&format!(" {cell:>22}"));
            }
            say!("{line}");
        }
    }
    for e in &m.experiments {
        let Some(r) = &e.residuals else { continue };
        say!("whiteness (held-out) of {}:", e.name);
        for c in &r.channels {
            let peak = c
                .spectrum
                .peaks
                .first()
                .map_or("-".to_string(), |p| format!("{:.2} Hz", p.freq_hz));
            say!(
                "  {:<18} ACF outside 99 % band {:>5.1} %, top residual peak {}",
                c.channel,
                100.0 * c.autocorrelation.outside_fraction,
                peak
            );
        }
    }
    if let Some(dir) = out {
        let file = report::write_compare_report(&model, &exps, preds, m, dir)?;
        say!("wrote {file}");
    }
    Ok(())
}

/// A stop flag raised by Ctrl-C (SIGINT), SIGTERM (systemd, `docker stop`) or SIGHUP (ctrlc's
/// `termination` feature): the run ends cleanly, recordings are finished and the summary is
/// printed. A second signal exits at once.
fn stop_on_ctrl_c() -> Result<crowntwin::bridge::StopFlag> {
    let stop = crowntwin::bridge::StopFlag::new();
    let flag = stop.clone();
    ctrlc::set_handler(move || {
        if flag.is_stopped() {
            std::process::exit(130);
        }
        eprintln!("stopping (Ctrl-C again to exit at once)");
        flag.stop();
    })
    .context("cannot install the Ctrl-C handler")?;
    Ok(stop)
}

fn cmd_bridge(config: &Path, record: Option<&Path>, arm: bool, force: bool) -> Result<()> {
    use crowntwin::bridge::record::McapRecorder;
    use crowntwin::bridge::{config::BridgeConfig, run::open_source, run::run_bridge_recording};
    let mut cfg = BridgeConfig::load(config)?;
    cfg.armed |= arm;
    let stop = stop_on_ctrl_c()?;
    let source = open_source(&cfg, stop.clone())?;
    let rec = match record {
        Some(p) if force => Some(McapRecorder::create_replacing(p, cfg.record.clone())?),
        Some(p) => Some(McapRecorder::create(p, cfg.record.clone())?),
        None => None,
    };
    if let Some(f) = rec.as_ref().and_then(|r| r.files().first()) {
        say!("recording to {}", f.display());
    }
    let mut last = std::time::Instant::now();
    let summary = run_bridge_recording(cfg, source, rec, stop, &mut |frame, stats| {
        if last.elapsed().as_secs_f64() >= 1.0 {
            last = std::time::Instant::now();
            say!("t {:.2} s  hookload {:.0} N  {:?}", frame.t_s, frame.values[7], stats);
        }
    })?;
    say!("{} frames; {:?}", summary.frames, summary.stats);
    if let Some(r) = summary.recording {
        say!("recording: {r:?}");
    }
    Ok(())
}

fn cmd_rig_sim(config: &Path) -> Result<()> {
    use crowntwin::bridge::{config::RigSimConfig, run::rig_sim_source, run::run_rig_sim};
    let cfg = RigSimConfig::load(config)?;
    let stop = stop_on_ctrl_c()?;
    let source = rig_sim_source(&cfg)?;
    say!("serving {}", source.describe());
    let summary = run_rig_sim(cfg, source, stop)?;
    say!("{summary:?}");
    Ok(())
}

fn cmd_table(model: Option<&Path>, scenes: &Path, rig: &Path, out: &Path, retune: bool) -> Result<()> {
    let model = match model {
        Some(p) => p.to_path_buf(),
        None => {
            let fitted = PathBuf::from("scenes/models/april_fitted.toml");
            if fitted.exists() {
                fitted
            } else {
                PathBuf::from("scenes/models/thesis.toml")
            }
        }
    };
    let report = headless::run_table(&headless::TableOptions {
        model,
        scenes: scenes.to_path_buf(),
        rig: rig.to_path_buf(),
        retune,
    })?;
    say!("{}", report.text().trim_end());
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    let p = out.join("table.json");
    std::fs::write(&p, serde_json::to_string_pretty(&report.json())? + "\n")
        .with_context(|| format!("{}", p.display()))?;
    say!("wrote {}", p.display());
    Ok(())
}

fn cmd_tune_ff(log_path: &Path, src: VelocitySource, ramp: f64) -> Result<()> {
    use crowntwin::control::friction::LugreParams;
    use crowntwin::control::tune::tune_estimator;
    let log = data::load_replayable(log_path)?;
    let r = tune_estimator(&log, src, Default::default(), &LugreParams::default(), ramp)?;
    let p = r.params;
    say!(
        "# LuGre estimator tuned on {} ({} velocity): hookload − (c − F̂) RMS {:.1} N → {:.1} N, c = {:.0} N, {} iterations",
        log_path.display(),
        src.as_str(),
        r.rms_start_n,
        r.rms_tuned_n,
        r.offset_n,
        r.iterations
    );
    say!("[controller.lugre]");
    say!("sigma0 = {:.4e}", p.sigma0);
    say!("sigma1 = {:.4e}", p.sigma1);
    say!("sigma2 = {:.1}", p.sigma2);
    say!("fc = {:.1}", p.fc);
    say!("fs = {:.1}", p.fs);
    say!("vs = {}", p.vs);
    Ok(())
}

fn cmd_fmu(
    model: Option<&Path>,
    scene: Option<&Path>,
    out: &Path,
    reference: Option<&Path>,
    seconds: f64,
) -> Result<()> {
    use crowntwin::cosim::{package, trace};
    let text = match (model, scene) {
        (Some(m), _) => std::fs::read_to_string(m).with_context(|| format!("{}: cannot read", m.display()))?,
        (None, Some(s)) => Scene::load(s)?.model.to_toml(),
        (None, None) => bail!("give --model or --scene"),
    };
    let lib = package::locate_library()?;
    let m = package::write_fmu(&text, &lib, out)?;
    say!(
        "{}: FMU of model {} ({} variables)",
        out.display(),
        m.name,
        crowntwin::cosim::CoSim::variables(&m).len()
    );
    if let Some(src) = reference {
        let tr = if src.extension().is_some_and(|e| e == "toml") {
            trace::of_scene(&Scene::load(src)?, &m, seconds)?
        } else {
            trace::of_log(&m, &data::load_log(src)?, seconds)?
        };
        let dir = out
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let stem = out
            .file_stem()
            .map_or("rig".into(), |s| s.to_string_lossy().into_owned());
        tr.write(dir, &stem)
            .with_context(|| format!("{}: cannot write the reference", dir.display()))?;
        say!(
            "{}/{stem}_in.csv, _ref.csv, _par.json: {} rows of {}",
            dir.display(),
            tr.t.len(),
            src.display()
        );
        if let Some(d) = &tr.diverged {
            bail!("the reference stops early: {d}");
        }
    }
    Ok(())
}
