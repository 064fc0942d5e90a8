//! The library's layers, as the code's own imports draw them: every `crate::<module>` a file of
//! `src/` names must be of a lower layer than the file's own module, so no arrow points up and
//! no two modules import each other. The layers, from the bottom (src/lib.rs says what each
//! holds):
//!
//! 0. `data`, `dsp`, `clock` — channels and files, signal processing, clocks
//! 1. `sim`, `plots` — the plant and its effects; figures of logs
//! 2. `control`, `identify`, `render` — the PLC's programs; model vs measurement; the 3D view
//! 3. `scene` — scenario files
//! 4. `bridge` — transport to a live rig (OPC UA, UDP), recording, replay
//! 5. `runtime` — the one composition of the rig, the simulation thread, the plant as a rig
//! 6. `headless`, `app` — scripted runs to files; the HMI
//! 7. `cosim`, `sweep` — the FMU's plant; sweeps and fleets
//!
//! That the simulation builds without the 3D view and the HMI (features `render`, `gui`) is
//! checked by building without them (`cargo check --no-default-features --lib --bins`, in CI).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const LAYERS: &[&[&str]] = &[
    &["data", "dsp", "clock"],
    &["sim", "plots"],
    &["control", "identify", "render"],
    &["scene"],
    &["bridge"],
    &["runtime"],
    &["headless", "app"],
    &["cosim", "sweep"],
];

/// The binary's own files: they may use every layer.
const BINARY: &[&str] = &["main", "args"];

fn layer(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.unwrap_or_else(|e| panic!("{e}")).path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level modules a line of code names through `crate::` (also inside `crate::{a, b::c}`),
/// comments left out.
fn named_modules(line: &str) -> Vec<String> {
    let code = line.trim_start();
    if code.starts_with("//") {
        return vec![];
    }
    let code = code.split(" //").next().unwrap_or(code);
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let before = rest[..i].chars().last();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // `foo_crate::`, `crowntwin_crate::`: not this crate
        }
        if let Some(group) = rest.strip_prefix('{') {
            // `crate::{a::x, b}`: the first name of each top-level item of the group.
            let mut depth = 0;
            let mut item = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.push(first_name(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(c);
            }
            out.push(first_name(&item));
        } else {
            out.push(first_name(rest));
        }
    }
    out.retain(|m| !m.is_empty());
    out
}

fn first_name(s: &str) -> String {
    s.trim()
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

#[test]
fn no_module_imports_one_of_its_own_layer_or_above() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut wrong = BTreeSet::new();
    let mut unplaced = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap_or(f);
        let first = rel
            .components()
            .next()
            .map(|c| c.as_os_str().to_string_lossy().into_owned());
        let own = first.unwrap_or_default().trim_end_matches(".rs").to_string();
        if own == "lib" || BINARY.contains(&own.as_str()) {
            continue;
        }
        let Some(own_layer) = layer(&own) else {
            unplaced.insert(own);
            continue;
        };
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for (n, line) in text.lines().enumerate() {
            for m in named_modules(line) {
                if m == own || m == "self" || m == "super" {
                    continue;
                }
                match layer(&m) {
                    Some(l) if l < own_layer => {}
                    Some(l) => {
                        wrong.insert(format!(
                            "{}:{}: `{own}` (layer {own_layer}) uses `{m}` (layer {l})",
                            rel.display(),
                            n + 1
                        ));
                    }
                    None => {
                        unplaced.insert(m);
                    }
                }
            }
        }
    }
    assert!(
        unplaced.is_empty(),
        "modules without a layer (add them to LAYERS and to src/lib.rs's list): {unplaced:?}"
    );
    assert!(
        wrong.is_empty(),
        "imports that point up or sideways:\n{}",
        wrong.into_iter().collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn the_import_reader_sees_every_form() {
    assert_eq!(named_modules("use crate::sim::plant::Plant;"), ["sim"]);
    assert_eq!(
        named_modules("use crate::{data::channels::N, sim::{plant, model}};"),
        ["data", "sim"]
    );
    assert_eq!(
        named_modules("    let x = crate::runtime::Rig::new(); // crate::app"),
        ["runtime"]
    );
    assert!(named_modules("//! see [`crate::app`]").is_empty());
    assert!(named_modules("use other_crate::x;").is_empty());
}
