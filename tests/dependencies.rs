//! Dependency hygiene (what `cargo machete` checks, without the network): every crate the
//! workspace's packages name in `[dependencies]` is used by that package's `src/`, and every
//! `[dev-dependencies]` one by its tests, benches or test modules. A dependency no code uses fails
//! here with its package and name.

use std::path::{Path, PathBuf};

/// The crate names listed under `section` of a Cargo.toml (`name = ...` or `name.workspace = true`).
fn listed(manifest: &str, section: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            inside = line == section;
            continue;
        }
        if inside && !line.is_empty() && !line.starts_with('#') {
            let name = line.split(['=', '.']).next().unwrap().trim();
            out.push(name.to_string());
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn text_of(dirs: &[PathBuf]) -> String {
    let mut files = Vec::new();
    for d in dirs {
        rust_files(d, &mut files);
    }
    files.iter().map(|f| std::fs::read_to_string(f).unwrap()).collect::<Vec<_>>().join("\n")
}

/// Whether Rust source `text` refers to crate `name` (as a path, a `use`, or a derive/attribute).
fn uses(text: &str, name: &str) -> bool {
    let ident = name.replace('-', "_");
    text.contains(&format!("{ident}::"))
        || text.contains(&format!("use {ident}"))
        || text.contains(&format!("extern crate {ident}"))
}

#[test]
fn every_listed_dependency_is_used() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut unused = Vec::new();
    for pkg in [".", "sim", "robots", "rl", "python"] {
        let dir = root.join(pkg);
        let manifest = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        let src = text_of(&[dir.join("src")]);
        let dev = text_of(&[dir.join("src"), dir.join("tests"), dir.join("benches")]);
        for (section, text) in [("[dependencies]", &src), ("[dev-dependencies]", &dev)] {
            for name in listed(&manifest, section) {
                if !uses(text, &name) {
                    unused.push(format!("{pkg}/Cargo.toml {section} {name}"));
                }
            }
        }
    }
    assert!(unused.is_empty(), "dependencies no code uses:\n{}", unused.join("\n"));
}

/// The check itself finds a dependency that nothing uses.
#[test]
fn the_check_finds_an_unused_name() {
    let manifest = "[package]\nname = \"x\"\n[dependencies]\nserde.workspace = true\nleft-pad = \"1\"\n[dev-dependencies]\nrand = \"0.9\"\n";
    assert_eq!(listed(manifest, "[dependencies]"), ["serde", "left-pad"]);
    assert_eq!(listed(manifest, "[dev-dependencies]"), ["rand"]);
    let src = "use serde::Deserialize;\n";
    assert!(uses(src, "serde") && !uses(src, "left-pad"));
    assert!(uses("let x = left_pad::pad(s);", "left-pad"));
}
