//! `crowntwin sweep` on the local engine: the CI spec's cells, their physics, a killed and
//! resumed sweep, and a cell file that `crowntwin run` reproduces.

use crowntwin::sweep::{self, plan, spec::Spec, table};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

const SPEC: &str = "scenes/sweeps/00_ci_small.toml";
const BIN: &str = env!("CARGO_BIN_EXE_crowntwin");

fn rows_of(table_json: &Path) -> Vec<serde_json::Map<String, Value>> {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(table_json).unwrap()).unwrap();
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let mut m = r.as_object().unwrap().clone();
            // The one column that is not a property of the cell.
            m.remove("wall_s");
            m
        })
        .collect()
}

fn sweep(out: &Path) -> std::process::Output {
    Command::new(BIN)
        .args(["sweep", SPEC, "--jobs", "2", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn the_ci_spec_expands_to_sixteen_distinct_cells() {
    let spec = Spec::load(Path::new(SPEC)).unwrap();
    let cells = spec.cells().unwrap();
    assert_eq!(cells.len(), 16, "2 controllers × 2 Hs × 2 Tp × 2 seeds");
    let names: Vec<&str> = cells[0].axes.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["controller", "sea", "hs_full_m", "tp_s", "gamma", "seed"]);
    let dir = tempfile::tempdir().unwrap();
    let p = plan::write_scene_plan("t", &cells, None, dir.path()).unwrap();
    let ids: std::collections::BTreeSet<&str> = p.cells.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids.len(), 16);
    // The same spec plans the same ids (a resumed sweep finds its rows).
    let again = plan::write_scene_plan("t", &spec.cells().unwrap(), None, dir.path()).unwrap();
    assert!(p.cells.iter().zip(&again.cells).all(|(a, b)| a.id == b.id));
}

#[test]
fn a_killed_sweep_resumes_to_the_same_table_with_every_cell_once() {
    let full = tempfile::tempdir().unwrap();
    let o = sweep(full.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let reference = rows_of(&full.path().join("table.json"));
    assert_eq!(reference.len(), 16);
    assert!(reference.iter().all(|r| r["error"].is_null()), "{reference:?}");

    // Kill a sweep once it has written some rows but not all.
    let cut = tempfile::tempdir().unwrap();
    let mut child = Command::new(BIN)
        .args(["sweep", SPEC, "--jobs", "1", "--out"])
        .arg(cut.path())
        .spawn()
        .unwrap();
    let rows_dir = cut.path().join("rows");
    let t0 = Instant::now();
    let count = || table::read_rows(&rows_dir).len();
    while count() < 3 && t0.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = count();
    assert!((3..16).contains(&before), "killed after {before} rows");
    assert!(!cut.path().join("table.json").exists());

    let o = sweep(cut.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains(&format!("{} run now", 16 - before)),
        "the resumed sweep re-ran cells: {said}"
    );
    assert_eq!(rows_of(&cut.path().join("table.json")), reference);
    // Exactly one row file per planned cell, and no temporary file left behind.
    let p = plan::read_plan(&cut.path().join("cells")).unwrap();
    let mut files: Vec<String> = std::fs::read_dir(&rows_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    files.sort();
    let mut want: Vec<String> = p.cells.iter().map(|c| format!("{}.json", c.id)).collect();
    want.sort();
    assert_eq!(files, want);

    // A row file damaged on disk is named and its cell runs again; the others are kept.
    let damaged = rows_dir.join(&want[0]);
    std::fs::write(&damaged, "{ not a row").unwrap();
    let (_, unreadable) = table::read_rows_noting(&rows_dir);
    assert_eq!(unreadable.len(), 1, "{unreadable:?}");
    assert_eq!(unreadable[0].0, damaged);
    assert!(unreadable[0].1.contains("not a sweep row"), "{unreadable:?}");
    let o = sweep(cut.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("1 run now"), "{said}");
    assert!(
        said.contains(&want[0]) || String::from_utf8_lossy(&o.stderr).contains(&want[0]),
        "{said}"
    );
    assert_eq!(rows_of(&cut.path().join("table.json")), reference);
}

#[test]
fn the_ci_sweep_shows_the_physics_of_compensation() {
    let out = tempfile::tempdir().unwrap();
    let opts = sweep::Options {
        out: out.path().to_path_buf(),
        force: false,
        engine: sweep::Engine::Local,
        jobs: None,
        progress: false,
        ray: Default::default(),
    };
    let o = sweep::run(Path::new(SPEC), &opts).unwrap();
    assert_eq!((o.cells, o.ran, o.errors), (16, 16, 0));
    let rows = rows_of(&out.path().join("table.json"));
    let f = |r: &serde_json::Map<String, Value>, k: &str| r[k].as_f64().unwrap();
    let find = |ctl: &str, hs: f64, tp: f64, seed: i64| {
        rows.iter()
            .find(|r| r["controller"] == ctl && f(r, "hs_full_m") == hs && f(r, "tp_s") == tp && r["seed"] == seed)
            .unwrap()
    };
    for tp in [8.0, 12.0] {
        for seed in [1, 2] {
            let (p1, p2) = (find("passive", 1.0, tp, seed), find("passive", 2.0, tp, seed));
            // A higher sea moves the compensator further: a longer stroke range (the stroke
            // follows the heave, docs/rig.md §2) and a larger hookload variation from the gas spring
            // and the seal friction.
            assert!(
                f(p2, "stroke_range_m") > 1.5 * f(p1, "stroke_range_m"),
                "{p1:?}\n{p2:?}"
            );
            assert!(f(p2, "hookload_rms_N") > f(p1, "hookload_rms_N"));
            for hs in [1.0, 2.0] {
                let (p, a) = (find("passive", hs, tp, seed), find("ffb", hs, tp, seed));
                // Tables 7.1/7.2: the combined controller holds the hookload closer to its
                // setpoint than the passive rig holds it to its mean.
                assert!(
                    f(a, "hookload_rms_setpoint_N") < f(p, "hookload_rms_N"),
                    "Hs {hs} Tp {tp} seed {seed}: ffb {} vs passive {}",
                    f(a, "hookload_rms_setpoint_N"),
                    f(p, "hookload_rms_N")
                );
                assert!(p["hookload_rms_setpoint_N"].is_null(), "follow has no setpoint");
                assert!(f(p, "end_stop_margin_m") > 0.0 && f(p, "end_stop_margin_m") < 1.27 / 2.0);
            }
        }
        // Two seeds are two different sea realisations.
        assert_ne!(
            f(find("passive", 2.0, tp, 1), "hookload_rms_N"),
            f(find("passive", 2.0, tp, 2), "hookload_rms_N")
        );
    }
    let html = std::fs::read_to_string(out.path().join("report.html")).unwrap();
    assert!(html.contains("operability_0.png") && html.contains("operability_1.png"));
    assert!(out.path().join("operability_1.png").exists());
    assert!(html.contains("Controllers side by side"));
    let csv = std::fs::read_to_string(out.path().join("table.csv")).unwrap();
    assert_eq!(csv.lines().count(), 17);
}

#[test]
fn a_cell_file_is_a_scene_that_run_reproduces() {
    let out = tempfile::tempdir().unwrap();
    let spec = Spec::load(Path::new(SPEC)).unwrap();
    let cells_dir = out.path().join("cells");
    let p = plan::write_scene_plan("repro", &spec.cells().unwrap(), None, &cells_dir).unwrap();
    let c = &p.cells[9];
    let row = sweep::run_cells(&cells_dir, std::slice::from_ref(&c.id), None, &mut Vec::new()).unwrap();
    let m = row[0].scene.clone().unwrap();
    let run_dir = out.path().join("run");
    let o = Command::new(BIN)
        .arg("run")
        .arg(cells_dir.join(&c.file))
        .arg("--out")
        .arg(&run_dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["hookload_rms_N"].as_f64(), Some(m.hookload_rms_n));
    assert_eq!(s["hookload_rms_setpoint_N"].as_f64(), m.hookload_rms_setpoint_n);
    assert_eq!(s["controller"].as_str(), Some(m.controller_id.as_str()));
}
