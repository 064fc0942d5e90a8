//! Fleet diagnosis through the sweep engine: a manifest of rigs, each group of logs diagnosed
//! jointly, one row of verdicts and held-out errors per rig.

use crowntwin::sweep;
use serde_json::Value;
use std::path::Path;

const DATA: &str = "../shared/data/diagnosis";

#[test]
fn a_fleet_manifest_diagnoses_each_rig_and_tables_its_verdict() {
    let data = std::fs::canonicalize(DATA).expect("the rig logs beside the checkout (../shared/data)");
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("fleet.toml");
    // The published answer of this set (../shared/data/README.md): its runs lack
    // pressure_friction against the stated starting model.
    std::fs::write(
        &manifest,
        format!(
            "[fleet]\nname = \"one_rig\"\n[[rig]]\nname = \"demo_pressure_friction\"\n\
             effects = [\"lugre\", \"viscous_friction\", \"orifice\", \"equalizer\", \"string_compliance\"]\n\
             logs = [\"{}/demo_pressure_friction/run_wave2_*bar.csv\"]\n",
            data.display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let opts = sweep::Options {
        out: out.clone(),
        force: false,
        engine: sweep::Engine::Local,
        jobs: None,
        progress: false,
        ray: Default::default(),
    };
    let o = sweep::run(&manifest, &opts).unwrap();
    assert_eq!((o.cells, o.ran, o.errors), (1, 1, 0));
    let t: Value = serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let r = &t["rows"][0];
    assert_eq!(r["rig"], "demo_pressure_friction");
    assert_eq!(r["logs"], 2, "both runs (4 and 8 bar) matched the pattern");
    assert_eq!(r["verdict"], "missing: pressure_friction");
    let (b, f) = (
        r["heldout_rms_baseline_wt002_hook_N"].as_f64().unwrap(),
        r["heldout_rms_final_wt002_hook_N"].as_f64().unwrap(),
    );
    assert!(f < 0.5 * b, "held-out hookload RMS {b} -> {f} N");
    // A second run finds the row and diagnoses nothing again.
    let again = sweep::run(&manifest, &opts).unwrap();
    assert_eq!((again.ran, again.reused), (0, 1));
    assert!(Path::new(&again.report).exists());
}
