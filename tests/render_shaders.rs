//! Every WGSL shader in `shaders/` must parse and validate with naga (the naga release wgpu 30
//! uses), so a broken shader fails the tests instead of a user's GPU driver.

use std::path::Path;

#[test]
fn every_wgsl_shader_parses_and_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "wgsl"))
        .collect();
    entries.sort();
    assert!(
        entries.len() >= 2,
        "expected the scene and overlay shaders in {}",
        dir.display()
    );
    let mut failures = Vec::new();
    for path in &entries {
        let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let module = match naga::front::wgsl::parse_str(&src) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{}: parse error:\n{}", path.display(), e.emit_to_string(&src)));
                continue;
            }
        };
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        );
        if let Err(e) = validator.validate(&module) {
            failures.push(format!(
                "{}: validation error:\n{}",
                path.display(),
                e.emit_to_string(&src)
            ));
            continue;
        }
        // The renderer binds `vs_main` and `fs_main` of every shader (and `vs_background`).
        for (stage, name) in [
            (naga::ShaderStage::Vertex, "vs_main"),
            (naga::ShaderStage::Fragment, "fs_main"),
        ] {
            if !module
                .entry_points
                .iter()
                .any(|ep| ep.stage == stage && ep.name == name)
            {
                failures.push(format!("{}: no {stage:?} entry point `{name}`", path.display()));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
