//! No import cycles between the modules of each crate (src/,
//! core/src/, sitl/src/), and the core knows neither MAVLink nor tokio.
//! A module's dependencies are the `crate::<module>` paths its files name
//! (a folder module's files, at any depth, count as the module).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The Rust files under `dir`, at any depth.
fn rust_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// Module -> the modules of the same crate it names.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut files = Vec::new();
    for e in std::fs::read_dir(src).unwrap().filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            let module = p.file_name().unwrap().to_string_lossy().into_owned();
            for f in rust_files(&p) {
                files.push((module.clone(), f));
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            files.push((p.file_stem().unwrap().to_string_lossy().into_owned(), p));
        }
    }
    let modules: BTreeSet<String> = files.iter().map(|(m, _)| m.clone()).collect();
    for (m, p) in &files {
        if m == "lib" || m == "main" {
            continue;
        }
        // Code only: a doc link is not an import.
        let text: String = std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .collect::<Vec<_>>()
            .join("\n");
        let deps = g.entry(m.clone()).or_default();
        // `crate::name` and `use crate::{a, b::c}` alike.
        let mut rest = text.as_str();
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + 7..];
            let names: Vec<&str> = if let Some(group) = rest.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                group[..end].split(',').map(|s| s.trim()).collect()
            } else {
                vec![rest]
            };
            for n in names {
                let name: String = n
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if modules.contains(&name) && &name != m {
                    deps.insert(name);
                }
            }
        }
    }
    g
}

/// Every cycle's modules (strongly connected components of two or more).
fn cycles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    let reach = |from: &str| -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![from.to_string()];
        while let Some(m) = todo.pop() {
            for d in g.get(&m).into_iter().flatten() {
                if seen.insert(d.clone()) {
                    todo.push(d.clone());
                }
            }
        }
        seen
    };
    let mut out: Vec<Vec<String>> = Vec::new();
    for m in g.keys() {
        let r = reach(m);
        if !r.contains(m) {
            continue;
        }
        let mut scc: Vec<String> = r.into_iter().filter(|d| reach(d).contains(m)).collect();
        scc.sort();
        if !out.contains(&scc) {
            out.push(scc);
        }
    }
    out
}

fn no_cycles(dir: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let g = graph(&root.join(dir));
    assert!(g.len() > 5, "{dir}: {g:?}");
    let c = cycles(&g);
    assert!(c.is_empty(), "{dir}: import cycles {c:?}");
}

#[test]
fn the_daemon_has_no_import_cycles() {
    no_cycles("src");
}

#[test]
fn the_core_has_no_import_cycles() {
    no_cycles("core/src");
}

#[test]
fn the_simulator_has_no_import_cycles() {
    no_cycles("sitl/src");
}

#[test]
fn the_checker_finds_a_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.entry("a".into()).or_default().insert("b".into());
    g.entry("b".into()).or_default().insert("c".into());
    g.entry("c".into()).or_default().insert("a".into());
    g.entry("d".into()).or_default().insert("a".into());
    assert_eq!(cycles(&g), vec![vec!["a".to_string(), "b".into(), "c".into()]]);
}

#[test]
fn the_core_names_neither_mavlink_nor_tokio() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest = std::fs::read_to_string(root.join("core/Cargo.toml")).unwrap();
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .unwrap()
        .split("\n[")
        .next()
        .unwrap();
    for crate_name in ["mavlink", "tokio"] {
        assert!(
            !deps.contains(crate_name),
            "core/Cargo.toml depends on {crate_name}"
        );
    }
}
