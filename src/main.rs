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
        None => cmd_run(None, Path::new("out/run"), false),
        Some(Cmd::Run { scene, out, plots }) => cmd_run(scene.as_deref(), &out, plots),
        Some(Cmd::Convert { input, output }) => cmd_convert(&input, &output),
        Some(Cmd::Bench { what, seconds, repeat }) => cmd_bench(&what, seconds, repeat),
    }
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
