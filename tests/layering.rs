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
//! Inside one top-level module, no two files import each other either (through `crate::` or
//! `super::` paths; a child using its parent's items is not a circle).
//!
//! That the simulation builds without the 3D view and the HMI (features `render`, `gui`) is
//! checked by building without them (`cargo check --no-default-features --lib --bins`, in CI).
//!
//! The same binary reads the repository's references to its own documents: every relative link
//! in README.md and docs/*.md reaches a file and heading that exist, and every `docs/NAME.md`
//! and `docs/rig.md §N` a file cites names a document and a section that exist.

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

/// The paths a line of code names through `crate::` or `super::` (groups expanded:
/// `crate::sim::{plant, model::Model}` is `sim::plant` and `sim::model::Model`), each as its
/// segments, `super` resolved against `own` (the file's module path); comments left out.
fn named_paths(line: &str, own: &[String]) -> Vec<Vec<String>> {
    let code = line.trim_start();
    if code.starts_with("//") {
        return vec![];
    }
    let code: Vec<char> = code.split(" //").next().unwrap_or(code).chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < code.len() {
        let at = |k: &str| code[i..].iter().take(k.len()).copied().eq(k.chars());
        let before_ok = i == 0 || !(code[i - 1].is_alphanumeric() || code[i - 1] == '_' || code[i - 1] == ':');
        if before_ok && at("crate::") {
            i += "crate::".len();
            i = read_path(&code, i, Vec::new(), &mut out);
        } else if before_ok && at("super::") {
            let mut base: Vec<String> = own.to_vec();
            while code[i..].iter().take(7).copied().eq("super::".chars()) {
                base.pop();
                i += 7;
            }
            i = read_path(&code, i, base, &mut out);
        } else {
            i += 1;
        }
    }
    out
}

/// Reads `a::b::{c, d::e}` from `code[i..]` onto `prefix`, pushing each full path; returns the
/// index after it.
fn read_path(code: &[char], mut i: usize, mut prefix: Vec<String>, out: &mut Vec<Vec<String>>) -> usize {
    loop {
        let start = i;
        while i < code.len() && (code[i].is_alphanumeric() || code[i] == '_') {
            i += 1;
        }
        if i > start {
            prefix.push(code[start..i].iter().collect());
        }
        if i + 2 < code.len() + 1 && code[i..].starts_with(&[':', ':']) {
            i += 2;
            if code.get(i) == Some(&'{') {
                i += 1;
                loop {
                    while code.get(i).is_some_and(|c| c.is_whitespace() || *c == ',') {
                        i += 1;
                    }
                    match code.get(i) {
                        None => return i,
                        Some('}') => return i + 1,
                        _ => {}
                    }
                    let before = i;
                    i = read_path(code, i, prefix.clone(), out);
                    if i == before {
                        i += 1;
                    }
                }
            }
            continue;
        }
        if !prefix.is_empty() {
            out.push(prefix);
        }
        return i;
    }
}

/// The module path of a file under `src/`: `sim/effects/custom.rs` is `sim::effects::custom`,
/// `sim/effects/mod.rs` is `sim::effects`.
fn module_path(rel: &Path) -> Vec<String> {
    let mut v: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if let Some(last) = v.pop() {
        let stem = last.trim_end_matches(".rs").to_string();
        if stem != "mod" {
            v.push(stem);
        }
    }
    v
}

/// Circles of imports between the files of one top-level module (the layers above see only
/// top-level modules): `files` is each file's module path and text. A file naming its own
/// ancestor or descendant (a child using its parent's items, a parent re-exporting a child's)
/// is not an arrow here, nor is a name in a file's unit tests. Each circle is returned as the
/// modules on it.
fn import_circles(files: &[(Vec<String>, String)]) -> Vec<Vec<String>> {
    use std::collections::BTreeMap;
    let modules: BTreeSet<Vec<String>> = files.iter().map(|(m, _)| m.clone()).collect();
    let mut arrows: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (own, text) in files {
        // A file's unit tests (from `#[cfg(test)]` on) may use any sibling.
        for line in text.lines().take_while(|l| l.trim() != "#[cfg(test)]") {
            for path in named_paths(line, own) {
                let Some(target) = (1..=path.len())
                    .rev()
                    .map(|k| path[..k].to_vec())
                    .find(|p| modules.contains(p))
                else {
                    continue;
                };
                let related = target.starts_with(own) || own.starts_with(&target);
                if !related && target.first() == own.first() {
                    arrows.entry(own.clone()).or_default().insert(target);
                }
            }
        }
    }
    // Depth-first search; a grey node met again closes a circle.
    fn visit(
        n: &Vec<String>,
        arrows: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
        circles: &mut Vec<Vec<String>>,
    ) {
        state.insert(n.clone(), 1);
        stack.push(n.clone());
        for m in arrows.get(n).into_iter().flatten() {
            match state.get(m).copied().unwrap_or(0) {
                0 => visit(m, arrows, state, stack, circles),
                1 => {
                    let from = stack.iter().position(|x| x == m).unwrap_or(0);
                    circles.push(stack[from..].iter().map(|p| p.join("::")).collect());
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.clone(), 2);
    }
    let mut state = BTreeMap::new();
    let mut circles = Vec::new();
    for n in arrows.keys() {
        if !state.contains_key(n) {
            visit(n, &arrows, &mut state, &mut Vec::new(), &mut circles);
        }
    }
    circles
}

#[test]
fn no_two_files_of_a_module_import_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    rust_files(&src, &mut paths);
    paths.sort();
    let files: Vec<(Vec<String>, String)> = paths
        .iter()
        .map(|f| {
            let rel = f.strip_prefix(&src).unwrap_or(f);
            let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            (module_path(rel), text)
        })
        .collect();
    let circles = import_circles(&files);
    assert!(
        circles.is_empty(),
        "files that import each other (move what both need below both):\n{}",
        circles.iter().map(|c| c.join(" → ")).collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn the_circle_reader_finds_a_circle_and_ignores_parents() {
    let m = |s: &str| s.split("::").map(String::from).collect::<Vec<_>>();
    assert_eq!(
        named_paths(
            "use crate::sim::{plant::Plant, effects::{custom, lugre::Lugre}};",
            &m("x")
        ),
        [
            m("sim::plant::Plant"),
            m("sim::effects::custom"),
            m("sim::effects::lugre::Lugre")
        ]
    );
    assert_eq!(
        named_paths("use super::super::model::Model;", &m("sim::effects::custom")),
        [m("sim::model::Model")]
    );
    assert!(named_paths("// use crate::sim::plant;", &m("x")).is_empty());
    let tree = |custom: &str| {
        vec![
            (m("sim"), "pub mod plant; pub mod effects;".to_string()),
            (
                m("sim::plant"),
                "use crate::sim::effects::custom::Term;\nuse crate::sim::effects::X;".to_string(),
            ),
            (
                m("sim::effects"),
                "pub mod custom;\npub use crate::sim::effects::custom::Term;".to_string(),
            ),
            (m("sim::effects::custom"), custom.to_string()),
        ]
    };
    // A child naming its parent and a parent re-exporting its child are no circle, nor is a
    // sibling named in unit tests.
    assert!(import_circles(&tree("use crate::sim::effects::X;")).is_empty());
    assert!(import_circles(&tree("#[cfg(test)]\nmod tests { use crate::sim::plant::P; }")).is_empty());
    // Two siblings naming each other are.
    let c = import_circles(&tree("use crate::sim::plant::RetuneError;"));
    assert_eq!(c, [vec!["sim::effects::custom".to_string(), "sim::plant".to_string()]]);
    let c = import_circles(&tree("use super::super::plant::RetuneError;"));
    assert_eq!(c.len(), 1);
}

// The repository's references to its own documents.

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The markdown documents whose links a reader follows: README.md and docs/*.md.
fn documents() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md")];
    let docs = root().join("docs");
    for e in std::fs::read_dir(&docs).unwrap_or_else(|e| panic!("{}: {e}", docs.display())) {
        let p = e.unwrap_or_else(|e| panic!("{e}")).path();
        if p.extension().is_some_and(|x| x == "md") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// A heading's anchor as GitHub renders it: lower case, every character that is not a letter,
/// digit, `_`, `-` or space dropped, spaces made hyphens (so `## §7 The rig log` is
/// `#7-the-rig-log`). Markdown code spans and emphasis marks are dropped with the punctuation.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '_' || *c == '-' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a markdown text's headings (outside code blocks); a repeated heading gets
/// `-1`, `-2`, ... as on GitHub.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if (1..=6).contains(&hashes) && line[hashes..].starts_with(' ') {
            let base = anchor(&line[hashes..]);
            let mut a = base.clone();
            let mut n = 0;
            while out.contains(&a) {
                n += 1;
                a = format!("{base}-{n}");
            }
            out.insert(a);
        }
    }
    out
}

/// The targets of a markdown text's inline links `[text](target)` outside code blocks and
/// code spans, with their line numbers.
fn link_targets(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut fenced = false;
    for (n, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Code spans out: what is inside backticks is not a link.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut rest = prose.as_str();
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            let Some(end) = rest.find(')') else { break };
            let target = rest[..end].split_whitespace().next().unwrap_or("");
            out.push((n + 1, target.to_string()));
            rest = &rest[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_in_the_documents_reaches_a_file_and_heading() {
    let mut dead = Vec::new();
    let mut checked = 0;
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap_or_else(|e| panic!("{}: {e}", doc.display()));
        let rel = doc.strip_prefix(root()).unwrap_or(&doc).display().to_string();
        for (line, target) in link_targets(&text) {
            if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                continue;
            }
            checked += 1;
            let (file, fragment) = match target.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (target.as_str(), None),
            };
            let path = if file.is_empty() {
                doc.clone()
            } else {
                doc.parent().unwrap_or(Path::new(".")).join(file)
            };
            if !path.exists() {
                dead.push(format!("{rel}:{line}: `{target}`: no file {}", path.display()));
                continue;
            }
            if let Some(a) = fragment {
                let heads = std::fs::read_to_string(&path).map(|t| anchors(&t)).unwrap_or_default();
                if !heads.contains(a) {
                    dead.push(format!("{rel}:{line}: `{target}`: no heading with anchor #{a}"));
                }
            }
        }
    }
    assert!(checked > 0, "no relative link found: the link reader is broken");
    assert!(dead.is_empty(), "dead relative links:\n{}", dead.join("\n"));
}

fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if p.is_dir() {
            if !matches!(name.as_str(), "target" | "out" | "corpus" | "snapshots" | "__pycache__") {
                text_files(&p, out);
            }
        } else if ["rs", "md", "toml", "py", "sh", "ipynb", "h", "c"]
            .iter()
            .any(|x| p.extension().is_some_and(|e| e == *x))
            || name == "run"
        {
            out.push(p);
        }
    }
}

#[test]
fn every_cited_document_and_section_exists() {
    let rig = std::fs::read_to_string(root().join("docs/rig.md")).expect("docs/rig.md");
    let sections: BTreeSet<String> = rig
        .lines()
        .filter(|l| l.starts_with("## §"))
        .filter_map(|l| l["## §".len()..].split_whitespace().next().map(str::to_string))
        .collect();
    assert!(
        sections.contains("3"),
        "docs/rig.md's numbered sections not found: {sections:?}"
    );
    let mut files = vec![root().join("README.md"), root().join("Cargo.toml")];
    for d in [
        "docs", "src", "tests", "benches", "scenes", "python", "fmu", "fuzz", "examples", ".ci",
    ] {
        text_files(&root().join(d), &mut files);
    }
    let mut wrong = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(root()).unwrap_or(f).display().to_string();
        if rel == "tests/layering.rs" {
            continue; // this file's own examples
        }
        let Ok(text) = std::fs::read_to_string(f) else { continue };
        for (n, line) in text.lines().enumerate() {
            let mut rest = line;
            while let Some(i) = rest.find("docs/") {
                rest = &rest[i + "docs/".len()..];
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == '.')
                    .collect();
                let Some(stem) = name.find(".md").map(|i| &name[..i]) else {
                    continue; // a folder or a file of another kind
                };
                let doc = format!("{stem}.md");
                if !root().join("docs").join(&doc).is_file() {
                    wrong.insert(format!("{rel}:{}: docs/{doc} does not exist", n + 1));
                    continue;
                }
                let after = &rest[doc.len()..];
                if doc == "rig.md" {
                    if let Some(s) = after.strip_prefix(" §") {
                        let sec: String = s.chars().take_while(|c| c.is_ascii_digit()).collect();
                        if !sec.is_empty() && !sections.contains(&sec) {
                            wrong.insert(format!("{rel}:{}: docs/rig.md has no §{sec}", n + 1));
                        }
                    }
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "citations of documents that do not exist:\n{}",
        wrong.into_iter().collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn the_link_reader_sees_links_and_headings_as_github_does() {
    assert_eq!(anchor(" §7 The rig log"), "7-the-rig-log");
    assert_eq!(
        anchor(" The README's diagnosis demo in the app"),
        "the-readmes-diagnosis-demo-in-the-app"
    );
    assert_eq!(anchor(" `compare`: per channel"), "compare-per-channel");
    let a = anchors("# A\n```\n# not a heading\n```\n## A\n#no\n");
    assert_eq!(a.into_iter().collect::<Vec<_>>(), ["a", "a-1"]);
    assert_eq!(
        link_targets("see [x](docs/a.md#b) and `[y](not)` and [z](c.md \"t\")"),
        [(1, "docs/a.md#b".to_string()), (1, "c.md".to_string())]
    );
}
