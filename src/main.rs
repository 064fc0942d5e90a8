//! The `crowntwin` command line: parses the arguments ([`args`]), calls one library use case
//! per subcommand and prints its result's text view (`Display`) or JSON view (`Serialize`).

mod args;

use anyhow::{Context, Result};
use args::{Cli, Cmd};
use clap::Parser;
use crowntwin::control::velocity::VelocitySource;
use crowntwin::data;
use crowntwin::headless::{self, FramesRequest, RunRequest};
use crowntwin::identify::usecase::{self, FitParams};
use crowntwin::scene::Scene;
use std::io::IsTerminal;
use std::path::Path;

/// Prints a line to stdout, ignoring a closed pipe (`crowntwin ... | head` must not panic).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// Prints a result's text view (its `Display`, which ends its own lines) or its JSON view.
fn show(text: &impl std::fmt::Display, json: Option<&impl serde::Serialize>) -> Result<()> {
    use std::io::Write as _;
    let s = match json {
        Some(v) => serde_json::to_string_pretty(v)? + "\n",
        None => text.to_string(),
    };
    let _ = std::io::stdout().write_all(s.as_bytes());
    Ok(())
}

fn main() {
    #[cfg(all(unix, feature = "gui"))]
    private_runtime_dir();
    if let Err(e) = real_main() {
        // The error and its causes, each once: the library's errors either print their cause
        // or return it as their source, never both, so the chain is printed as it is.
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// Without a usable `XDG_RUNTIME_DIR` (remote shells, containers, CI), Mesa's Vulkan drivers and
/// the Wayland client library print "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment" several times when the window opens: harmless (the app draws on X11 then), but
/// it reads as a failure. A private folder of the user's (mode 0700, under the temporary folder)
/// is set instead, before any thread starts; when even that cannot be made, one line says why
/// the lines that follow are harmless.
#[cfg(all(unix, feature = "gui"))]
fn private_runtime_dir() {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let usable = |p: &Path| {
        p.is_absolute() && std::fs::metadata(p).is_ok_and(|m| m.is_dir() && m.permissions().mode() & 0o077 == 0)
    };
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|v| usable(Path::new(&v))) {
        return;
    }
    let uid = std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(0);
    let dir = std::env::temp_dir().join(format!("crowntwin-runtime-{uid}"));
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    let ours = std::fs::metadata(&dir).is_ok_and(|m| m.uid() == uid);
    if ours && usable(&dir) {
        // SAFETY: the first statement of `main`: no other thread exists yet to read the
        // environment while it changes.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
    } else {
        eprintln!(
            "note: XDG_RUNTIME_DIR is not set and {} cannot be used instead; the graphics libraries' \"XDG_RUNTIME_DIR is invalid\" lines below are harmless",
            dir.display()
        );
    }
}

fn load_scene(path: Option<&Path>) -> Result<Scene> {
    Ok(match path {
        Some(p) => Scene::load(p)?,
        None => Scene::default_scene()?,
    })
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        #[cfg(feature = "gui")]
        None if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) => {
            eprintln!("no display (DISPLAY is not set): running the default scene headless, as `crowntwin run`");
            cmd_run(None, RunRequest::new(headless::default_run_folder()))
        }
        #[cfg(feature = "gui")]
        None => cmd_gui(None, crowntwin::app::GuiOptions::default()),
        #[cfg(not(feature = "gui"))]
        None => cmd_run(None, RunRequest::new(headless::default_run_folder())),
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
            force,
        }) => {
            let opts = crowntwin::app::GuiOptions {
                size: (size.0 as f32, size.1 as f32),
                speed,
                exit_after,
                screenshot,
                perf,
                open_log: log,
                bridge,
                armed: arm,
            };
            opts.validate(scene.as_deref(), force)?;
            cmd_gui(scene.as_deref(), opts)
        }
        Some(Cmd::Run {
            table: true,
            model,
            scenes,
            rig,
            out,
            force,
            retune,
            plant,
            ..
        }) => {
            let w = headless::run_table_to(&headless::TableRequest {
                model,
                scenes,
                rig,
                retune,
                out,
                force,
                plant,
            })?;
            show(&w, None::<&()>)
        }
        Some(Cmd::Run {
            scene,
            out,
            force,
            plots,
            frames,
            fps,
            size,
            plant,
            ..
        }) => {
            let frames = frames.map(|dir| FramesRequest { dir, fps, size });
            cmd_run(
                scene.as_deref(),
                RunRequest {
                    out,
                    plots,
                    frames,
                    plant,
                    force,
                },
            )
        }
        Some(Cmd::Render {
            scene,
            time,
            out,
            force,
            size,
        }) => {
            let scene = load_scene(scene.as_deref())?;
            say!("{}", headless::render_still(&scene, time, &out, force, size)?);
            Ok(())
        }
        Some(Cmd::Convert { input, output, force }) => cmd_convert(&input, &output, force),
        Some(Cmd::Bridge {
            config,
            record,
            arm,
            force,
        }) => cmd_bridge(&crowntwin::bridge::run::MirrorRequest {
            config,
            record,
            arm,
            force,
        }),
        Some(Cmd::RigSim { config }) => cmd_rig_sim(&config),
        Some(Cmd::TuneFf { log, source, ramp }) => cmd_tune_ff(&log, source, ramp),
        Some(Cmd::Bench {
            what,
            seconds,
            rate,
            repeat,
            scene,
            data,
        }) => {
            let opts = headless::BenchOptions {
                seconds,
                rate_hz: rate,
                repeat,
                scene,
                april: data.join("rig/april"),
            };
            say!("{}", headless::run_bench(what, &opts)?);
            Ok(())
        }
        Some(Cmd::Fit {
            logs,
            model,
            params,
            out,
            force,
            json,
        }) => {
            let pb = Progress::new(crowntwin::identify::fit::MAX_ITER as u64);
            let fitted = usecase::fit_files(&logs, &model, &FitParams::Named(params), &out, force, |it, c| {
                pb.at(it as u64);
                pb.say(&format!("cost {c:.4}"));
            });
            drop(pb);
            let fitted = fitted?;
            print_notes(&fitted.notes);
            show(&fitted, json.then_some(&fitted))
        }
        Some(Cmd::Diagnose {
            logs,
            effects,
            model,
            no_discover,
            json,
            out,
            force,
        }) => {
            let pb = Progress::new(0);
            let report = |m: &str| pb.say(m);
            let opts = crowntwin::identify::diagnose::DiagnoseOptions {
                discover: !no_discover,
                ..Default::default()
            };
            let d = usecase::diagnose_files(&logs, &effects, model.as_deref(), &opts, &report, out.as_deref(), force);
            drop(pb);
            let d = d?;
            print_notes(&d.notes);
            show(&d, json.then_some(&d))
        }
        Some(Cmd::Compare {
            logs,
            model,
            json,
            out,
            force,
        }) => {
            let c = usecase::compare_files(&logs, &model, out.as_deref(), force)?;
            print_notes(&c.notes);
            show(&c, json.then_some(&c))
        }
        Some(Cmd::Fmu {
            model,
            scene,
            out,
            reference,
            seconds,
            force,
        }) => {
            let e = crowntwin::cosim::export::export_fmu(&crowntwin::cosim::export::ExportRequest {
                model,
                scene,
                out,
                reference,
                seconds,
                force,
            })?;
            show(&e, None::<&()>)?;
            Ok(e.complete()?)
        }
        Some(Cmd::Sweep {
            spec,
            out,
            force,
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
                force,
                engine,
                jobs,
                progress,
                ray,
            };
            say!("{}", crowntwin::sweep::run(&spec, &opts)?);
            Ok(())
        }
        Some(Cmd::SweepCell { cells, ids }) => {
            crowntwin::sweep::run_cells(&cells, &ids, None, &mut std::io::stdout().lock())?;
            Ok(())
        }
    }
}

/// The notes on the logs a use case read together (they disagree on the rig), on stderr.
fn print_notes(notes: &[String]) {
    for n in notes {
        eprintln!("warning: {n}");
    }
}

#[cfg(feature = "gui")]
fn cmd_gui(scene_path: Option<&Path>, opts: crowntwin::app::GuiOptions) -> Result<()> {
    if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) {
        anyhow::bail!("no display: DISPLAY is not set (on a machine without a screen: xvfb-run -a crowntwin gui ...)");
    }
    crowntwin::app::run_native(load_scene(scene_path)?, opts)
}

/// A progress bar on stderr when it is a terminal (nothing otherwise), cleared when dropped.
struct Progress(Option<indicatif::ProgressBar>);

impl Progress {
    fn new(len: u64) -> Progress {
        Progress(std::io::stderr().is_terminal().then(|| {
            let pb = indicatif::ProgressBar::new(len);
            if let Ok(style) =
                indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {percent}% eta {eta}")
            {
                pb.set_style(style.progress_chars("=> "));
            }
            pb
        }))
    }
    fn at(&self, pos: u64) {
        if let Some(pb) = &self.0 {
            pb.set_position(pos);
        }
    }
    fn say(&self, message: &str) {
        if let Some(pb) = &self.0 {
            pb.set_message(message.to_string());
            pb.tick();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(pb) = &self.0 {
            pb.finish_and_clear();
        }
    }
}

fn cmd_run(scene_path: Option<&Path>, req: RunRequest) -> Result<()> {
    let scene = load_scene(scene_path)?;
    let pb = Progress::new(1000);
    pb.say(&scene.file.scene.name);
    let report = headless::run_to_dir(&scene, &req, |f| pb.at((f * 1000.0) as u64));
    drop(pb);
    show(&report?, None::<&()>)
}

fn cmd_convert(input: &Path, output: &Path, force: bool) -> Result<()> {
    let c = data::convert::convert_log(input, output, force)?;
    if let Some(note) = &c.recovered {
        eprintln!("{}: {note}", input.display());
    }
    say!("{c}");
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

fn cmd_bridge(req: &crowntwin::bridge::run::MirrorRequest) -> Result<()> {
    let stop = stop_on_ctrl_c()?;
    let summary = crowntwin::bridge::run::mirror(req, stop, &mut |status| say!("{status}"))?;
    say!("{summary}");
    Ok(())
}

fn cmd_rig_sim(config: &Path) -> Result<()> {
    use crowntwin::bridge::{config::RigSimConfig, run::run_rig_sim};
    use crowntwin::runtime::plant_source::rig_sim_source;
    let cfg = RigSimConfig::load(config)?;
    let stop = stop_on_ctrl_c()?;
    let source = rig_sim_source(&cfg)?;
    say!("serving {}", source.describe());
    let summary = run_rig_sim(cfg, source, stop)?;
    say!("{summary}");
    Ok(())
}

fn cmd_tune_ff(log_path: &Path, source: VelocitySource, ramp: f64) -> Result<()> {
    use crowntwin::control::{friction::LugreParams, tune};
    let log = data::load_replayable(log_path)?;
    let result = tune::tune_estimator(&log, source, Default::default(), &LugreParams::default(), ramp)?;
    let log = log_path.display().to_string();
    show(&tune::Tuned { log, source, result }, None::<&()>)
}
