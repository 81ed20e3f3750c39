//! The science crate's floors: every import from one folder of `src/` to
//! another points down the list below, so no circle spans folders and the
//! ground floor (`output/`, tables and figures) knows no science.
//!
//! Read from the source itself: each `crate::…` and `super::…` path in
//! a file's non-test code (everything before its `#[cfg(test)]` module)
//! names the folder it reaches. `cargo test -p stages --test floors --
//! --nocapture` prints the folder graph.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

/// The folders (and top-level files) from the ground up. An import may
/// reach only a folder lower in this list, or its own.
const FLOORS: &[&str] = &[
    "error",
    "tolerance",
    "random",
    "output",
    "formats",
    "beam",
    "dynamics",
    "hammer",
    "lab",
    "fitting",
    "control",
    "report",
];

/// Names the crate root re-exports or defines, and the folder they are in.
fn at_root(name: &str) -> Option<&'static str> {
    match name {
        "Error" | "Result" => Some("error"),
        // `#[macro_export]` macros live at the root; `assert_close!` is
        // the tolerance module's.
        "assert_close" => Some("tolerance"),
        _ => None,
    }
}

/// A source file: its module path (`["control", "hinf", "target"]`) and
/// its code before the tests.
struct Source {
    module: Vec<String>,
    file: String,
    code: String,
}

fn sources(dir: &Path, root: &Path, out: &mut Vec<Source>) {
    let mut entries: Vec<_> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            sources(&path, root, out);
            continue;
        }
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let relative = path.strip_prefix(root).unwrap();
        let mut module: Vec<String> = relative
            .with_extension("")
            .iter()
            .map(|c| c.to_string_lossy().into_owned())
            .collect();
        if module.last().is_some_and(|m| m == "mod" || m == "lib") {
            module.pop();
        }
        let text = fs::read_to_string(&path).unwrap();
        let code = match text.find("#[cfg(test)]\nmod ") {
            Some(i) => text[..i].to_owned(),
            None => text,
        };
        out.push(Source {
            module,
            file: relative.to_string_lossy().into_owned(),
            code,
        });
    }
}

/// The identifiers of `path` after its leading `crate::` or `super::`s:
/// the module it reaches, from the root.
fn reached(source: &Source, code: &str, at: usize) -> Option<Vec<String>> {
    let rest = &code[at..];
    let (mut base, tail) = if let Some(t) = rest.strip_prefix("crate::") {
        (Vec::new(), t)
    } else {
        let mut base = source.module.clone();
        let mut tail = rest;
        // A file's `super` is its parent module; `mod.rs` is its folder.
        while let Some(t) = tail.strip_prefix("super::") {
            base.pop()?;
            tail = t;
        }
        (base, tail)
    };
    let ident: String = tail
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    if ident.is_empty() {
        return None; // `super::{…}` and `super::*` stay in the module's folder
    }
    base.push(ident);
    Some(base)
}

/// The folder-level graph: `from → {(to, file)}`.
fn graph() -> BTreeMap<String, BTreeSet<(String, String)>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut all = Vec::new();
    sources(&root, &root, &mut all);
    let mut edges: BTreeMap<String, BTreeSet<(String, String)>> = BTreeMap::new();
    for s in all
        .iter()
        .filter(|s| s.module.first().is_some_and(|m| m != "testing"))
    {
        let from = s.module[0].clone();
        for keyword in ["crate::", "super::"] {
            for (at, _) in s.code.match_indices(keyword) {
                // Only at a path's start: not the `super::` of `super::super::`.
                let before = s.code[..at].chars().next_back();
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                    continue;
                }
                let Some(target) = reached(s, &s.code, at) else {
                    continue;
                };
                let to = at_root(&target[0]).map_or(target[0].clone(), str::to_owned);
                // `testing` is compiled only under `cfg(test)`, so whatever
                // reaches it is test code (a `tests.rs` of its own).
                if to != from && to != "testing" {
                    edges
                        .entry(from.clone())
                        .or_default()
                        .insert((to, s.file.clone()));
                }
            }
        }
    }
    edges
}

#[test]
fn every_import_across_folders_points_down() {
    let floor = |f: &str| FLOORS.iter().position(|x| *x == f);
    let edges = graph();
    let mut upward = Vec::new();
    for (from, to) in &edges {
        let targets: BTreeSet<&str> = to.iter().map(|(t, _)| t.as_str()).collect();
        println!(
            "{from} -> {}",
            targets.into_iter().collect::<Vec<_>>().join(", ")
        );
        let Some(here) = floor(from) else {
            upward.push(format!("{from}: not a floor of FLOORS"));
            continue;
        };
        for (target, file) in to {
            match floor(target) {
                Some(there) if there < here => {}
                Some(_) => upward.push(format!("{file} -> {target}")),
                None => upward.push(format!("{file} -> {target}: not a floor of FLOORS")),
            }
        }
    }
    assert!(
        upward.is_empty(),
        "imports that do not point down the floors:\n{}",
        upward.join("\n")
    );
}

/// The parser itself: an upward path in a sample is seen, and a path
/// inside the file's own folder is not an edge.
#[test]
fn the_floor_reader_sees_crate_and_super_paths() {
    let s = Source {
        module: vec!["output".into(), "names".into()],
        file: "output/names.rs".into(),
        code:
            "use crate::control::hinf::x;\nuse super::table::Table;\nfn f() { super::super::Error }"
                .into(),
    };
    let at = |k: &str| s.code.find(k).unwrap();
    assert_eq!(reached(&s, &s.code, at("crate::")).unwrap()[0], "control");
    assert_eq!(
        reached(&s, &s.code, at("super::table")).unwrap()[0],
        "output"
    );
    assert_eq!(
        reached(&s, &s.code, at("super::super")).unwrap()[0],
        "Error"
    );
}
