//! `crowntwin run SCENE --out DIR`: the files, their content, the summary.

mod common;
use common::root;
use crowntwin::data::channels::ix;
use crowntwin::data::{csvlog::Log, load_log};
use std::process::Command;

#[test]
fn run_writes_csv_mcap_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("scenes/thesis/follow_wave1_6bar_steel.toml"))
        .unwrap()
        .replace("duration_s = 120.0", "duration_s = 40.0");
    let scene_tmp = dir.path().join("short.toml");
    std::fs::write(
        &scene_tmp,
        text.replace(
            "../models/thesis.toml",
            root().join("scenes/models/thesis.toml").to_str().unwrap(),
        ),
    )
    .unwrap();
    let out_dir = dir.path().join("out");
    let exe = env!("CARGO_BIN_EXE_crowntwin");
    let out = Command::new(exe)
        .args([
            "run",
            scene_tmp.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
            "--plots",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // No progress bar when piped.
    assert!(!String::from_utf8_lossy(&out.stderr).contains('%'));
    let csv = Log::read_csv(&out_dir.join("run.csv")).unwrap();
    let mcap = load_log(&out_dir.join("run.mcap")).unwrap();
    assert_eq!(csv.len(), mcap.len());
    assert!((csv.len() as f64 - 40.0 / 0.015).abs() < 200.0, "{} samples", csv.len());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    for k in [
        "hookload_mean_N",
        "hookload_rms_N",
        "hookload_min_N",
        "hookload_max_N",
        "sim_seconds",
        "wall_seconds",
        "realtime_factor",
    ] {
        assert!(s[k].as_f64().is_some_and(f64::is_finite), "{k}: {}", s[k]);
    }
    // The summary's RMS is the RMS about the mean of the logged hookload after the ramp.
    let h: Vec<f64> = csv
        .t
        .iter()
        .zip(csv.col(ix::HOOK).unwrap())
        .filter(|(t, _)| **t >= 10.0)
        .map(|(_, h)| *h)
        .collect();
    let m = h.iter().sum::<f64>() / h.len() as f64;
    let rms = (h.iter().map(|x| (x - m).powi(2)).sum::<f64>() / h.len() as f64).sqrt();
    assert!((rms - s["hookload_rms_N"].as_f64().unwrap()).abs() < 1e-9);
    for f in [
        "hookload_vs_heave.png",
        "hookload_vs_velocity.png",
        "hookload_spectrum.png",
    ] {
        let bytes = std::fs::read(out_dir.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
}
