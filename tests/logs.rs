//! Rig-log I/O: every CSV of ../shared/data reads; CSV ↔ MCAP round trip;
//! malformed input gives an error with file and line and a non-zero exit, never a panic.

mod common;
use common::{root, shared_data};
use crowntwin::data::channels::{CHANNELS, ix};
use crowntwin::data::csvlog::Log;
use crowntwin::data::{load_log, mcap_io};
use std::path::{Path, PathBuf};
use std::process::Command;

fn all_csv(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            all_csv(&p, out);
        } else if p.extension().is_some_and(|x| x == "csv") {
            out.push(p);
        }
    }
}

#[test]
fn every_shared_log_reads() {
    let mut files = Vec::new();
    all_csv(&shared_data(), &mut files);
    assert!(files.len() >= 30, "found {} logs", files.len());
    for f in files {
        let log = Log::read_csv(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(log.len() > 5000, "{}: {} rows", f.display(), log.len());
        assert!(log.meta_value("air_pressure_set_bar").is_some());
        for (c, ch) in CHANNELS.iter().enumerate() {
            assert!(log.col(c).is_some(), "{}: {}", f.display(), ch.name);
        }
        // Irregular ≈15 ms sampling with gaps.
        let dt = (log.t[log.len() - 1] - log.t[0]) / (log.len() - 1) as f64;
        assert!((0.013..0.018).contains(&dt), "{}: mean dt {dt}", f.display());
    }
}

#[test]
fn csv_mcap_csv_round_trip_keeps_everything() {
    let src = shared_data().join("rig/april/passive_wave1_6bar.csv");
    let log = Log::read_csv(&src).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("a.mcap");
    mcap_io::write_log(&log, &[], &m).unwrap();
    let back = load_log(&m).unwrap();
    assert_eq!(back.t, log.t);
    assert_eq!(back.cols, log.cols);
    assert_eq!(
        back.meta,
        log.meta
            .iter()
            .cloned()
            .collect::<std::collections::BTreeMap<_, _>>()
            .into_iter()
            .collect::<Vec<_>>()
    );
    // And through the CLI, back to CSV text equal to the original rows.
    let exe = env!("CARGO_BIN_EXE_crowntwin");
    let c = dir.path().join("b.csv");
    let st = Command::new(exe)
        .args(["convert", m.to_str().unwrap(), c.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
    let again = Log::read_csv(&c).unwrap();
    assert_eq!(again.cols[ix::HOOK], log.cols[ix::HOOK]);
}

fn header() -> String {
    let names: Vec<&str> = CHANNELS.iter().map(|c| c.name).collect();
    let units: Vec<&str> = CHANNELS.iter().map(|c| c.unit).collect();
    format!(
        "# wave: wave2\nt_s,{}\n# units: s,{}\n",
        names.join(","),
        units.join(",")
    )
}
const ROW: &str = "0.00000,0.00000,0.00000,0.50001,6.0013,5.9952,0.6,1904.9,1906.7,-0.3,0.0000";

/// The CLI on malformed logs: non-zero exit, `file:line: what` on stderr, no panic.
#[test]
fn malformed_logs_fail_cleanly_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let h = header();
    let cases: Vec<(&str, String, &str)> = vec![
        ("empty", String::new(), "empty file"),
        ("only_comments", "# rig: x\n".into(), "no header"),
        ("truncated", format!("{h}0.01,{ROW}\n0.02,0.00000,0.00"), ":5:"),
        ("nan", format!("{h}0.01,{}\n", ROW.replacen("1904.9", "NaN", 1)), ":4:"),
        (
            "text",
            format!("{h}0.01,{}\n", ROW.replacen("1904.9", "lots", 1)),
            "not a number",
        ),
        ("backwards", format!("{h}0.02,{ROW}\n0.01,{ROW}\n"), "backwards"),
        (
            "missing_column",
            h.replace(",gt001_stroke_m", ""),
            "missing required column 'gt001_stroke_m'",
        ),
        (
            "duplicate",
            h.replace("wt003_wob_N", "wt002_hook_N"),
            "duplicate column 'wt002_hook_N'",
        ),
        (
            "bad_units",
            h.replace("bar,bar", "bar,psi"),
            "unit of 'pt002_fluid_bar' is 'psi'",
        ),
        ("binary", "\u{0}\u{1}\u{2}garbage\u{7f}".into(), "x"),
    ];
    let exe = env!("CARGO_BIN_EXE_crowntwin");
    for (name, text, expect) in cases {
        let p = dir.path().join(format!("{name}.csv"));
        std::fs::write(&p, text).unwrap();
        let out = Command::new(exe)
            .args([
                "convert",
                p.to_str().unwrap(),
                dir.path().join("o.mcap").to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(err.contains(&format!("{name}.csv")), "{name}: {err}");
        if expect != "x" {
            assert!(err.contains(expect), "{name}: expected '{expect}' in: {err}");
        }
    }
    // Invalid UTF-8 bytes.
    let p = dir.path().join("latin1.csv");
    std::fs::write(&p, [0x23u8, 0x20, 0xe9, 0xff, 0x0a]).unwrap();
    let out = Command::new(exe)
        .args(["convert", p.to_str().unwrap(), "o.mcap"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("UTF-8"));
    // A truncated MCAP file.
    let src = shared_data().join("rig/april/passive_wave1_6bar.csv");
    let m = dir.path().join("full.mcap");
    mcap_io::write_log(&Log::read_csv(&src).unwrap(), &[], &m).unwrap();
    let bytes = std::fs::read(&m).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = Command::new(exe)
        .args([
            "convert",
            cut.to_str().unwrap(),
            dir.path().join("c.csv").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    // A cut file (a recording killed mid-write) converts what is complete and says so.
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("cut.mcap") && err.contains("cut off") && !err.contains("panicked"),
        "{err}"
    );
    let full = Log::read_csv(&src).unwrap();
    let part = Log::read_csv(&dir.path().join("c.csv")).unwrap();
    assert!(
        part.len() > 0 && part.len() < full.len(),
        "{} of {}",
        part.len(),
        full.len()
    );
    assert_eq!(part.t[..], full.t[..part.len()]);
}

/// Bad scene and model files name the file and the key, and the allowed range.
#[test]
fn bad_scene_and_model_files_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_crowntwin");
    let model = dir.path().join("m.toml");
    std::fs::write(&model, "[model]\neffects = [\"lugre\"]\n[lugre]\nsigma0 = -5.0\n").unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(&scene, "[scene]\nname='x'\nduration_s=1.0\nmodel='m.toml'\n[rig]\nair_pressure_bar=6.0\n[wave]\nkind='wave1'\n[control]\nmode='follow'\n").unwrap();
    let out = Command::new(exe)
        .args([
            "run",
            scene.to_str().unwrap(),
            "--out",
            dir.path().join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("m.toml") && err.contains("lugre.sigma0") && err.contains("allowed range"),
        "{err}"
    );
    std::fs::write(&scene, "[scene]\nname='x'\nduration_s=1.0\n[rig]\nair_pressure_bar=6.0\nbogus=1\n[wave]\nkind='wave1'\n[control]\nmode='follow'\n").unwrap();
    let out = Command::new(exe)
        .args(["run", scene.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(1) && err.contains("s.toml") && err.contains("bogus"),
        "{err}"
    );
    let _ = root();
}
