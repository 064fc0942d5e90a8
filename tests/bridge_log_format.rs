//! One log format: a bridge recording is a rig log. A demo log replayed
//! through `crowntwin bridge --record` gives a recording that `load_log`, `convert` and
//! `diagnose` open like the log itself — same samples bit for bit, same verdict — and a run's
//! MCAP replays through the bridge like a recording.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use crowntwin::data::load_replayable;
use crowntwin::identify::diagnose::diagnose;
use crowntwin::identify::replay::Experiment;
use crowntwin::sim::effects::parse_list;

fn exe() -> PathBuf {
    std::env::var_os("CROWNTWIN_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_crowntwin")))
}

fn crowntwin(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(exe()).args(args).output().expect("run crowntwin");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Replays `log` through the bridge (as fast as possible) into `rec`.
fn record_replay(log: &Path, rec: &Path, dir: &Path) {
    let cfg = dir.join("replay.toml");
    std::fs::write(
        &cfg,
        format!(
            "source = \"replay\"\n[replay]\npath = \"{}\"\nspeed = inf\n",
            log.display()
        ),
    )
    .expect("cfg");
    crowntwin(&[
        "bridge".as_ref(),
        "--config".as_ref(),
        cfg.as_os_str(),
        "--record".as_ref(),
        rec.as_os_str(),
    ]);
}

#[test]
fn a_replayed_log_recorded_through_the_bridge_diagnoses_like_the_log() {
    let d = tempfile::tempdir().expect("tempdir");
    let log = common::shared_data().join("diagnosis/demo_hysteresis/run_wave2_6bar.csv");
    let rec = d.path().join("rec.mcap");
    record_replay(&log, &rec, d.path());

    let a = load_replayable(&log).expect("log");
    let b = load_replayable(&rec).expect("recording");
    assert_eq!(b.meta_value("source"), Some("bridge recording"));
    assert_eq!(a.t, b.t, "times");
    assert_eq!(a.cols, b.cols, "channels");
    let ea = Experiment::from_log(&a).expect("experiment");
    let eb = Experiment::from_log(&b).expect("experiment");
    assert_eq!(ea.measured, eb.measured);

    let start = parse_list("coulomb_friction,viscous_friction,orifice,equalizer,string_compliance").expect("effects");
    let da = diagnose(&[ea], &start, &|_| {}).expect("diagnose log");
    let db = diagnose(&[eb], &start, &|_| {}).expect("diagnose recording");
    assert_eq!(da.verdict.missing, db.verdict.missing, "verdicts differ");
    assert_eq!(da.verdict.final_heldout_rms, db.verdict.final_heldout_rms);
    eprintln!("verdict on the log and on its recording: {:?}", da.verdict.missing);

    // convert opens the recording and writes the log's CSV (values at the logger's decimals).
    let csv = d.path().join("rec.csv");
    crowntwin(&["convert".as_ref(), rec.as_os_str(), csv.as_os_str()]);
    let c = crowntwin::data::load_log(&csv).expect("converted");
    assert_eq!(c.t, a.t);
    assert_eq!(c.col(7), a.col(7));
}

#[test]
fn a_runs_mcap_replays_through_the_bridge_and_its_recording_loads() {
    let d = tempfile::tempdir().expect("tempdir");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/thesis/follow_wave1_6bar_steel.toml");
    let out = d.path().join("run");
    crowntwin(&["run".as_ref(), scene.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    let run_mcap = out.join("run.mcap");
    let run_log = crowntwin::data::load_log(&run_mcap).expect("run log");
    let rec = d.path().join("rec.mcap");
    record_replay(&run_mcap, &rec, d.path());
    let back = crowntwin::data::load_log(&rec).expect("recording of the run");
    assert_eq!(back.t, run_log.t);
    assert_eq!(back.col(7), run_log.col(7));
}
