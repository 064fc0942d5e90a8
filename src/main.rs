//! The `crowntwin` command line: a thin layer over the library.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use crowntwin::data::{self, mcap_io};
use crowntwin::headless;
use crowntwin::scene::Scene;
use crowntwin::sim::model::Model;
use crowntwin::sim::waves::Wave;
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
    },
    /// Run a scenario headless and write run.csv, run.mcap and summary.json.
    Run {
        /// Scene file (scenes/*.toml); the embedded default scene if omitted.
        scene: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Also write the PNG figures (hookload loops and spectrum).
        #[arg(long)]
        plots: bool,
    },
    /// Convert a rig log between CSV and MCAP (by the extensions).
    Convert {
        /// Input (.csv or .mcap).
        input: PathBuf,
        /// Output (.mcap or .csv).
        output: PathBuf,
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
        /// Starting effects (RIG.md §6 ids), comma-separated.
        #[arg(long, default_value = "")]
        effects: String,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write report.html with PNG figures into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Benchmarks.
    Bench {
        /// What to measure: `plant` (reduced model, wave 3, 300 s, 6 bar, thesis model).
        #[arg(default_value = "plant")]
        what: String,
        /// Simulated seconds.
        #[arg(long, default_value_t = 300.0)]
        seconds: f64,
        /// Repetitions (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeat: usize,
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
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        #[cfg(feature = "gui")]
        None if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) => {
            eprintln!("no display (DISPLAY is not set): running the default scene headless, as `crowntwin run`");
            cmd_run(None, Path::new("out/run"), false)
        }
        #[cfg(feature = "gui")]
        None => cmd_gui(None, crowntwin::app::GuiOptions::default()),
        #[cfg(not(feature = "gui"))]
        None => cmd_run(None, Path::new("out/run"), false),
        #[cfg(feature = "gui")]
        Some(Cmd::Gui {
            scene,
            speed,
            size,
            exit_after,
            screenshot,
            perf,
            log,
        }) => {
            let size = parse_size(&size)?;
            let opts = crowntwin::app::GuiOptions {
                size,
                speed,
                exit_after,
                screenshot,
                perf,
                open_log: log,
            };
            cmd_gui(scene.as_deref(), opts)
        }
        Some(Cmd::Run { scene, out, plots }) => cmd_run(scene.as_deref(), &out, plots),
        Some(Cmd::Convert { input, output }) => cmd_convert(&input, &output),
        Some(Cmd::Bench { what, seconds, repeat }) => cmd_bench(&what, seconds, repeat),
        Some(Cmd::Fit { logs, model, params, out, json }) => cmd_fit(&logs, &model, &params, &out, json),
        Some(Cmd::Diagnose { logs, effects, json, out }) => cmd_diagnose(&logs, &effects, json, out.as_deref()),
    }
}

#[cfg(feature = "gui")]
fn parse_size(s: &str) -> Result<(f32, f32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {s}: expected WxH, e.g. 1280x720"))?;
    let w: f32 = w.trim().parse().with_context(|| format!("--size {s}: bad width"))?;
    let h: f32 = h.trim().parse().with_context(|| format!("--size {s}: bad height"))?;
    if !(200.0..=8192.0).contains(&w) || !(200.0..=8192.0).contains(&h) {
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

fn cmd_run(scene_path: Option<&Path>, out: &Path, plots: bool) -> Result<()> {
    let scene = match scene_path {
        Some(p) => Scene::load(p)?,
        None => Scene::default_scene()?,
    };
    let pb = progress_bar(1000);
    if let Some(pb) = &pb {
        pb.set_message(scene.file.scene.name.clone());
    }
    let result = headless::run(&scene, |f| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64);
        }
    });
    if let Some(pb) = &pb {
        pb.finish_and_clear();
    }
    let mut written = headless::write_outputs(&scene, &result, out).map_err(anyhow::Error::msg)?;
    if plots || scene.file.output.plots {
        let files = crowntwin::plots::run_figures(&result.log, out, &scene.file.scene.name, scene.ramp_s)
            .map_err(anyhow::Error::msg)?;
        written.extend(files);
    }
    let s = &result.summary;
    say!(
        "{}: hookload mean {:.0} N, RMS {:.1} N, min {:.0} N, max {:.0} N; {:.0} s simulated in {:.2} s ({:.0}x real time)",
        s.scene,
        s.hookload_mean_n,
        s.hookload_rms_n,
        s.hookload_min_n,
        s.hookload_max_n,
        s.sim_seconds,
        s.wall_seconds,
        s.realtime_factor
    );
    for w in written {
        say!("wrote {w}");
    }
    Ok(())
}

fn cmd_convert(input: &Path, output: &Path) -> Result<()> {
    let log = data::load_log(input).map_err(anyhow::Error::msg)?;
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
    let exps = load_experiments(logs).map_err(anyhow::Error::msg)?;
    let mut model = Model::load(model_path)?;
    let mut opts = fit::FitOptions::for_model(&model);
    if !params.is_empty() {
        opts.params = params
            .iter()
            .map(|p| crowntwin::sim::model::ParamRef::parse(p))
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
    let (rms, norm) = fit::heldout_rms(&exps, &preds, &opts);
    res.model.save(out).with_context(|| format!("{}", out.display()))?;
    if json {
        let heldout: serde_json::Map<String, serde_json::Value> =
            (0..5).map(|k| (crowntwin::identify::replay::out_name(k).to_string(), serde_json::json!(rms[k]))).collect();
        let v = serde_json::json!({"fit": res, "heldout_rms": heldout, "heldout_normalised_mse": norm, "wall_seconds": t0.elapsed().as_secs_f64()});
        say!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for e in &res.estimates {
            say!("{:<32} {:>12.5e} ± {:<10.2e} {}", e.name, e.value, e.std_err, e.unit);
        }
        for w in &res.warnings {
            say!("warning: {w}");
        }
        for k in 0..5 {
            say!("held-out RMS {:<18} {:.4}", crowntwin::identify::replay::out_name(k), rms[k]);
        }
        say!("{} iterations, {:.1} s; wrote {}", res.iterations, t0.elapsed().as_secs_f64(), out.display());
    }
    Ok(())
}

fn cmd_diagnose(logs: &[PathBuf], effects: &str, json: bool, out: Option<&Path>) -> Result<()> {
    use crowntwin::identify::{diagnose, load_experiments};
    let start = crowntwin::sim::effects::parse_list(effects).map_err(anyhow::Error::msg)?;
    let exps = load_experiments(logs).map_err(anyhow::Error::msg)?;
    let pb = progress_bar(0);
    let report = |m: &str| {
        if let Some(pb) = &pb {
            pb.set_message(m.to_string());
            pb.tick();
        }
    };
    let d = diagnose::diagnose(&exps, &start, &report).map_err(anyhow::Error::msg)?;
    if let Some(pb) = &pb {
        pb.finish_and_clear();
    }
    if let Some(dir) = out {
        let files = crowntwin::identify::report::diagnosis_report(&d, &exps, dir).map_err(anyhow::Error::msg)?;
        if !json {
            say!("wrote {}", files);
        }
    }
    if json {
        say!("{}", serde_json::to_string_pretty(&d)?);
        return Ok(());
    }
    let names = |v: &[crowntwin::sim::effects::EffectId]| v.iter().map(|e| e.as_str()).collect::<Vec<_>>().join(", ");
    say!("start: {}", names(&d.start_effects));
    say!("baseline held-out RMS: {}", fmt_rms(&d.baseline.heldout_rms));
    for (i, r) in d.rounds.iter().enumerate() {
        say!("round {}: model [{}], held-out cost {:.3}", i + 1, names(&r.effects), r.heldout_cost);
        for c in &r.candidates {
            say!(
                "  {:<22} cost {:>8.3}  gain {:>6.1} %  per channel {:>6.1} %  t {:>6.1}  {}  {}",
                c.effect.as_str(),
                c.heldout_cost,
                100.0 * c.gain,
                100.0 * c.channel_gain,
                c.t_stat,
                if c.significant { "real" } else { "-" },
                fmt_rms(&c.heldout_rms)
            );
        }
    }
    for ev in &d.evidence {
        say!("evidence for {} ({}):", ev.effect, ev.signature);
        for m in ev.metrics.iter().take(3) {
            say!("  {:<60} {:>10.4} -> {:>10.4} ({:.0} % removed)", m.name, m.before, m.after, 100.0 * m.removed);
        }
    }
    say!("missing: [{}]", names(&d.verdict.missing));
    say!("final model: [{}], held-out RMS: {}", names(&d.verdict.final_effects), fmt_rms(&d.verdict.final_heldout_rms));
    say!("wall time {:.1} s", d.wall_seconds);
    Ok(())
}

fn fmt_rms(m: &std::collections::BTreeMap<String, f64>) -> String {
    m.iter().map(|(k, v)| format!("{k} {v:.4}")).collect::<Vec<_>>().join(", ")
}

fn cmd_bench(what: &str, seconds: f64, repeat: usize) -> Result<()> {
    match what {
        "plant" => {
            let model = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis")?;
            let h = crowntwin::sim::plant::DEFAULT_STEP_S;
            let mut rtf: Vec<f64> = (0..repeat.max(1))
                .map(|_| headless::bench_plant(&model, &Wave::Wave3, 6.0, seconds, h).0)
                .collect();
            rtf.sort_by(f64::total_cmp);
            let med = rtf[rtf.len() / 2];
            say!(
                "plant (thesis model: {}), wave 3, {seconds} s at 6 bar, step {} ms: {:.0}x real time (median of {}; min {:.0}x, max {:.0}x), one core",
                model
                    .effect_ids()
                    .iter()
                    .map(|e| e.as_str())
                    .collect::<Vec<_>>()
                    .join(","),
                h * 1e3,
                med,
                rtf.len(),
                rtf[0],
                rtf[rtf.len() - 1]
            );
            Ok(())
        }
        other => bail!("unknown benchmark '{other}' (known: plant)"),
    }
}
