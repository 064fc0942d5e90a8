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
    /// Mirror live rig data (OPC UA, UDP) or a replayed log, and record it to MCAP.
    Bridge {
        /// Bridge configuration (scenes/bridge/*.toml).
        #[arg(long)]
        config: PathBuf,
        /// Record to this MCAP file (chunked: a killed process leaves it readable).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Allow writing setpoints and modes to the rig (read-only without it).
        #[arg(long)]
        arm: bool,
    },
    /// Serve a replayed log as an OPC UA server and a UDP sender on loopback (the rig simulator).
    RigSim {
        /// Rig-simulator configuration (scenes/bridge/rig-sim.toml).
        #[arg(long)]
        config: PathBuf,
    },
    /// Benchmarks.
    Bench {
        /// What to measure: `plant` (reduced model, wave 3, 300 s, 6 bar, thesis model) or
        /// `diagnose` (two April logs, thesis model as start).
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
        Some(Cmd::Bridge { config, record, arm }) => cmd_bridge(&config, record.as_deref(), arm),
        Some(Cmd::RigSim { config }) => cmd_rig_sim(&config),
        Some(Cmd::Bench { what, seconds, repeat }) => cmd_bench(&what, seconds, repeat),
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
            json,
            out,
        }) => cmd_diagnose(&logs, &effects, json, out.as_deref()),
        Some(Cmd::Compare { logs, model, json, out }) => cmd_compare(&logs, &model, json, out.as_deref()),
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
        for e in &res.estimates {
            say!("{:<32} {:>12.5e} ± {:<10.2e} {}", e.name, e.value, e.std_err, e.unit);
        }
        for w in &res.warnings {
            say!("warning: {w}");
        }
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
        say!(
            "round {}: model [{}], held-out cost {:.3}",
            i + 1,
            names(&r.effects),
            r.heldout_cost
        );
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
            say!(
                "  {:<60} {:>10.4} -> {:>10.4} ({:.0} % removed)",
                m.name,
                m.before,
                m.after,
                100.0 * m.removed
            );
        }
    }
    say!("missing: [{}]", names(&d.verdict.missing));
    say!(
        "final model: [{}], held-out RMS: {}",
        names(&d.verdict.final_effects),
        fmt_rms(&d.verdict.final_heldout_rms)
    );
    say!("wall time {:.1} s", d.wall_seconds);
    Ok(())
}

fn cmd_compare(logs: &[PathBuf], model_path: &Path, json: bool, out: Option<&Path>) -> Result<()> {
    use crowntwin::identify::metrics::{self, MetricsOptions, SegmentMetrics};
    use crowntwin::identify::replay::out_name;
    use crowntwin::identify::{fit, load_experiments, report};
    let model = Model::load(model_path).with_context(|| "cannot use the model".to_string())?;
    let exps = load_experiments(logs).map_err(anyhow::Error::msg)?;
    let opts = fit::FitOptions::for_model(&model);
    let preds = fit::predict_all(&model, &exps, &opts);
    let m = metrics::analyse(&exps, &preds, &opts, &MetricsOptions::default());
    for e in &m.experiments {
        if e.diverged {
            eprintln!(
                "warning: the model diverged on {} after {} of {} samples; metrics use the samples before",
                e.name, e.predicted, e.samples
            );
        }
    }
    let effects: Vec<&str> = model.effect_ids().iter().map(|e| e.as_str()).collect();
    if json {
        let v = serde_json::json!({
            "model": { "name": model.name, "file": model_path.display().to_string(), "effects": effects },
            "logs": exps.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
            "metrics": m,
        });
        if let Some(dir) = out {
            report::write_compare_report(&model, &exps, preds, m, dir).map_err(anyhow::Error::msg)?;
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
        let file = report::write_compare_report(&model, &exps, preds, m, dir).map_err(anyhow::Error::msg)?;
        say!("wrote {file}");
    }
    Ok(())
}

fn fmt_rms(m: &std::collections::BTreeMap<String, f64>) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v:.4}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn cmd_bridge(config: &Path, record: Option<&Path>, arm: bool) -> Result<()> {
    use crowntwin::bridge::{StopFlag, config::BridgeConfig, run::run_bridge};
    let mut cfg = BridgeConfig::load(config)?;
    cfg.armed |= arm;
    let mut last = std::time::Instant::now();
    let summary = run_bridge(cfg, record, StopFlag::new(), &mut |frame, stats| {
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
    use crowntwin::bridge::{StopFlag, config::RigSimConfig, replay::Paced, replay::open_log, run::run_rig_sim};
    let cfg = RigSimConfig::load(config)?;
    let stop = StopFlag::new();
    let source = Box::new(Paced::new(open_log(&cfg.replay.path)?, cfg.replay.speed, stop.clone())?);
    let summary = run_rig_sim(cfg, source, stop)?;
    say!("{summary:?}");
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
        "diagnose" => {
            // Two April logs (120 s and 300 s), the thesis model as the start.
            use crowntwin::identify::{diagnose, load_experiments};
            let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/rig/april");
            let logs = [data.join("passive_wave2_6bar.csv"), data.join("passive_wave3_6bar.csv")];
            let exps = load_experiments(&logs).map_err(anyhow::Error::msg)?;
            let start = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis")?.effect_ids();
            let mut walls: Vec<f64> = Vec::new();
            let mut verdict = Vec::new();
            for _ in 0..repeat.max(1) {
                let d = diagnose::diagnose(&exps, &start, &|_| {}).map_err(anyhow::Error::msg)?;
                walls.push(d.wall_seconds);
                verdict = d.verdict.missing.clone();
            }
            walls.sort_by(f64::total_cmp);
            say!(
                "diagnose, thesis model as start, april passive_wave2_6bar (120 s) + passive_wave3_6bar (300 s), {} threads: {:.1} s wall (median of {}); verdict {:?}",
                rayon::current_num_threads(),
                walls[walls.len() / 2],
                walls.len(),
                verdict
            );
            Ok(())
        }
        other => bail!("unknown benchmark '{other}' (known: plant, diagnose)"),
    }
}
