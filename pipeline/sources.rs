//! The code each stage runs, and a hash of it that joins the stage's
//! cache key ([`crate::engine`]): so a change to that code makes the
//! stage's cached results stale, whether or not anyone raised its version
//! (a report whose page, style and script changed once went on serving
//! the old page from older caches because its version had not moved).
//!
//! A stage's code is its file under `pipeline/run/`, the engine's
//! packaging of what a stage publishes (`pipeline/artifact.rs`) and every
//! file of the `stages` crate it reaches: the modules the run file names
//! (through the prelude, `pipeline/run/prelude.rs`, or a `stages::` path),
//! then, file by file, every module a `crate::` or `super::` path names
//! outside the tests, each module's own submodules (a re-export in a
//! `mod.rs` reaches them without a path) and the files `include_str!`
//! embeds. The reach errs on the side of more: a file a stage does not
//! use, included, costs a needless rerun; a file it uses, missed, would
//! serve a stale result.
//!
//! Compiled twice: by `build.rs`, which hashes the tree and writes the
//! table the engine reads, and into the library, for its tests. The same
//! reader of imports checks the `stages` crate's floors (the test
//! `floors_every_import_across_folders_points_down`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Source files by path from the workspace root (`/`-separated).
pub struct Tree {
    files: BTreeMap<String, String>,
    /// Each file's [`fnv1a`] digest, taken once.
    digests: BTreeMap<String, u64>,
}

/// Where the stages' run files are.
const RUN: &str = "pipeline/run";
/// What every stage's code includes besides its run file.
///
/// The stage table (`pipeline/run/mod.rs`) is not: a row added for a new
/// stage changes no other stage's code.
const SHARED: &[&str] = &["pipeline/run/prelude.rs", "pipeline/artifact.rs"];
/// The `stages` crate's source.
const CRATE: &str = "stages/src";

impl Tree {
    /// Every file under `stages/src` and `pipeline/run`, and the shared
    /// files, below the workspace `root`.
    pub fn read(root: &Path) -> std::io::Result<Tree> {
        let mut files = BTreeMap::new();
        for dir in [CRATE, RUN] {
            read_dir(root, &root.join(dir), &mut files)?;
        }
        for file in SHARED {
            files.insert(
                (*file).to_owned(),
                std::fs::read_to_string(root.join(file))?,
            );
        }
        Ok(Tree::from_files(files))
    }

    pub fn from_files(files: impl IntoIterator<Item = (String, String)>) -> Tree {
        let files: BTreeMap<String, String> = files.into_iter().collect();
        let digests = (files.iter())
            .map(|(f, text)| (f.clone(), fnv1a(FNV_OFFSET, text.as_bytes())))
            .collect();
        Tree { files, digests }
    }

    /// The stages with a run file, by name.
    pub fn stages(&self) -> Vec<String> {
        let prefix = format!("{RUN}/");
        (self.files.keys())
            .filter_map(|f| f.strip_prefix(&prefix)?.strip_suffix(".rs"))
            .filter(|s| *s != "mod" && *s != "prelude")
            .map(str::to_owned)
            .collect()
    }

    /// The files `stage`'s code reaches (module notes).
    pub fn reach(&self, stage: &str) -> BTreeSet<String> {
        self.reach_with(stage, &mut BTreeMap::new())
    }

    /// Each stage's code hash, each file's imports read once for all.
    pub fn hashes(&self) -> BTreeMap<String, u64> {
        let mut imports = BTreeMap::new();
        (self.stages().into_iter())
            .map(|s| {
                let hash = self.hash(&self.reach_with(&s, &mut imports));
                (s, hash)
            })
            .collect()
    }

    /// [`Tree::reach`], with the files' imports as far as read.
    fn reach_with(
        &self,
        stage: &str,
        imports: &mut BTreeMap<String, Vec<String>>,
    ) -> BTreeSet<String> {
        let run = format!("{RUN}/{stage}.rs");
        let mut reached: BTreeSet<String> = SHARED.iter().map(|s| (*s).to_owned()).collect();
        let mut todo = Vec::new();
        if let Some(text) = self.files.get(&run) {
            reached.insert(run.clone());
            todo.extend(self.named_files(text));
            // A helper of another stage's file (`use super::hammer::…`);
            // the prelude's names count only where they are used, and an
            // upstream stage's type (`super::Model`) names no file.
            let helpers = paths(before_tests(text), "super::");
            for module in helpers.iter().filter(|m| m[0] != "prelude") {
                let file = format!("{RUN}/{}.rs", module[0]);
                if let Some(helper) = self.files.get(&file) {
                    reached.insert(file.clone());
                    todo.extend(self.named_files(helper));
                }
            }
        }
        while let Some(file) = todo.pop() {
            if self.files.contains_key(&file) && reached.insert(file.clone()) {
                let next = imports
                    .entry(file.clone())
                    .or_insert_with(|| self.imports(&file));
                todo.extend(next.iter().cloned());
            }
        }
        reached
    }

    /// FNV-1a (64 bits) over each file's path and digest, in order: a
    /// fingerprint of a change, not a defence against forgery.
    pub fn hash(&self, files: &BTreeSet<String>) -> u64 {
        files.iter().fold(FNV_OFFSET, |h, f| {
            let digest = self.digests.get(f).copied().unwrap_or(0);
            let h = fnv1a(h, f.as_bytes());
            fnv1a(h, &digest.to_le_bytes())
        })
    }

    /// The folder graph under `root` (`stages/src`, or a folder of it such
    /// as `stages/src/control`): each folder (or file) directly below it
    /// and the others its files' non-test code imports from, with the
    /// importing file. `testing` is compiled only for the tests, so
    /// whatever reaches it is test code (a `tests.rs` of its own); the
    /// root's own file (`lib.rs`, `mod.rs`) is no folder.
    #[cfg(test)]
    fn folder_graph(&self, root: &str) -> BTreeMap<String, BTreeSet<(String, String)>> {
        let folder = |file: &str| {
            let rel = file.strip_prefix(&format!("{root}/"))?;
            let unit = rel.split('/').next()?.trim_end_matches(".rs");
            (!matches!(unit, "testing" | "lib" | "mod")).then(|| unit.to_owned())
        };
        let mut edges: BTreeMap<String, BTreeSet<(String, String)>> = BTreeMap::new();
        for file in self.files.keys().filter(|f| f.ends_with(".rs")) {
            let Some(from) = folder(file).filter(|_| !self.test_only(file)) else {
                continue;
            };
            for to in self.imports(file).iter().filter_map(|f| folder(f)) {
                if to != from {
                    edges
                        .entry(from.clone())
                        .or_default()
                        .insert((to, file.clone()));
                }
            }
        }
        edges
    }

    /// Whether `file` is a module its parent compiles for the tests only
    /// (`#[cfg(test)] mod dense;`).
    #[cfg(test)]
    fn test_only(&self, file: &str) -> bool {
        let Some((dir, name)) = file.rsplit_once('/') else {
            return false;
        };
        let stem = name.trim_end_matches(".rs");
        let Some(text) = self
            .files
            .get(&format!("{dir}/mod.rs"))
            .filter(|_| stem != "mod")
        else {
            return false;
        };
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        lines.windows(2).any(|w| {
            w[0] == "#[cfg(test)]"
                && (w[1] == format!("mod {stem};") || w[1] == format!("pub(crate) mod {stem};"))
        })
    }

    /// The files of the `stages` modules a run file names: `stages::`
    /// paths, and the prelude's names used as words.
    fn named_files(&self, text: &str) -> Vec<String> {
        let prelude = prelude(self.files.get(SHARED[0]).map_or("", String::as_str));
        let code = before_tests(text);
        let mut found = paths(code, "stages::");
        for word in code.split(|c: char| !(c.is_alphanumeric() || c == '_')) {
            if let Some(module) = prelude.get(word) {
                found.push(module.clone());
            }
        }
        found.iter().filter_map(|m| self.file_of(m)).collect()
    }

    /// The file a module path (from the crate root, perhaps ending in an
    /// item) lives in: the longest prefix that is a file.
    fn file_of(&self, path: &[String]) -> Option<String> {
        for n in (1..=path.len()).rev() {
            let stem = format!("{CRATE}/{}", path[..n].join("/"));
            for file in [format!("{stem}.rs"), format!("{stem}/mod.rs")] {
                if self.files.contains_key(&file) {
                    return Some(file);
                }
            }
        }
        // Items of the crate root: its error type and its macros.
        let root = match path.first().map(String::as_str) {
            Some("Error" | "Result") => "error",
            Some("assert_close") => "tolerance",
            _ => return Some(format!("{CRATE}/lib.rs")),
        };
        Some(format!("{CRATE}/{root}.rs"))
    }

    /// The files a file of the crate reaches: its paths' modules, its own
    /// submodules and the files it embeds.
    fn imports(&self, file: &str) -> Vec<String> {
        let Some(text) = self.files.get(file) else {
            return Vec::new();
        };
        let module = module_of(file);
        let code = without_comments(before_tests(text));
        let code = code.as_str();
        let mut modules = paths(code, "crate::");
        for relative in paths(code, "super::") {
            modules.push(resolve_super(&module, &relative));
        }
        // A folder's `mod.rs` re-exports its own submodules without a path;
        // the root's are reached by their paths.
        if file.ends_with("/mod.rs") {
            for child in submodules(code) {
                let mut m = module.clone();
                m.push(child);
                modules.push(m);
            }
        }
        let mut files: Vec<String> = modules.iter().filter_map(|m| self.file_of(m)).collect();
        let dir = file.rsplit_once('/').map_or("", |(d, _)| d);
        files.extend(
            embedded_files(code)
                .iter()
                .map(|e| normalize(&format!("{dir}/{e}"))),
        );
        files
    }
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a over `bytes`, continuing from `h`.
fn fnv1a(h: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(h, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn read_dir(root: &Path, dir: &Path, files: &mut BTreeMap<String, String>) -> std::io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    entries.sort();
    for path in entries {
        if path.is_dir() {
            read_dir(root, &path, files)?;
            continue;
        }
        let Some(ext) = path.extension().and_then(|e| e.to_str()) else {
            continue;
        };
        if matches!(ext, "rs" | "css" | "js") {
            let relative = path.strip_prefix(root).unwrap_or(&path);
            let name = relative.to_string_lossy().replace('\\', "/");
            files.insert(name, std::fs::read_to_string(&path)?);
        }
    }
    Ok(())
}

/// A file's code before its test module.
fn before_tests(text: &str) -> &str {
    match text.find("#[cfg(test)]\nmod ") {
        Some(i) => &text[..i],
        None => text,
    }
}

/// `code` without its line comments: a doc's link to a module (`[`x`]`)
/// is no import. A `//` inside a string literal (a URL) cuts the rest of
/// its line too, which can only drop a path, never invent one.
fn without_comments(code: &str) -> String {
    let mut out = String::with_capacity(code.len());
    for line in code.lines() {
        out.push_str(line.split_once("//").map_or(line, |(kept, _)| kept));
        out.push('\n');
    }
    out
}

/// The module path of a file of the crate (`["control", "hinf", "target"]`).
fn module_of(file: &str) -> Vec<String> {
    let rel = file.strip_prefix(&format!("{CRATE}/")).unwrap_or(file);
    let mut m: Vec<String> = rel
        .trim_end_matches(".rs")
        .split('/')
        .map(str::to_owned)
        .collect();
    if m.last().is_some_and(|l| l == "mod" || l == "lib") {
        m.pop();
    }
    m
}

/// `super::x::y` from `module`: each `super` one level up.
fn resolve_super(module: &[String], relative: &[String]) -> Vec<String> {
    let mut base = module.to_vec();
    base.pop();
    let mut rest = relative;
    while rest.first().is_some_and(|s| s == "super") {
        base.pop();
        rest = &rest[1..];
    }
    base.extend(rest.iter().cloned());
    base
}

/// Each path that starts with `keyword` (at a word's start), as its
/// identifiers; a group `{a, b::c}` gives one path per member, and `*` or
/// `self` none beyond the prefix.
fn paths(code: &str, keyword: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for (at, _) in code.match_indices(keyword) {
        let before = code[..at].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let mut path = Vec::new();
        let mut rest = &code[at + keyword.len()..];
        loop {
            let ident: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if ident.is_empty() {
                break;
            }
            rest = &rest[ident.len()..];
            path.push(ident);
            match rest.strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for member in group[..end].split(',') {
                let first = member.trim().split("::").next().unwrap_or("").trim();
                let first = first.split_whitespace().next().unwrap_or("");
                if !first.is_empty() && first != "self" && first != "*" {
                    let mut p = path.clone();
                    p.push(first.to_owned());
                    out.push(p);
                }
            }
        }
        if !path.is_empty() {
            out.push(path);
        }
    }
    out
}

/// The prelude's names and the `stages` modules they stand for:
/// `use stages::a::b::{self as c, D}` names `c` and `D` (both in `a::b`),
/// `use stages::a::b` names `b`.
fn prelude(text: &str) -> BTreeMap<String, Vec<String>> {
    let mut names = BTreeMap::new();
    for line in text.lines() {
        let Some(rest) = line.trim().split("use stages::").nth(1) else {
            continue;
        };
        let rest = rest.trim_end_matches(';');
        let (module, members) = match rest.split_once("::{") {
            Some((m, g)) => (m, g.trim_end_matches('}').split(',').collect::<Vec<_>>()),
            None => match rest.rsplit_once("::") {
                Some((m, last)) => (m, vec![last]),
                None => (rest, vec!["self"]),
            },
        };
        let mut path: Vec<String> = module.split("::").map(str::to_owned).collect();
        for member in members {
            let words: Vec<&str> = member.split_whitespace().collect();
            let (item, alias) = match words.as_slice() {
                [item, "as", alias] => (*item, *alias),
                [item] => (*item, *item),
                _ => continue,
            };
            if item == "self" {
                let name = if alias == "self" {
                    path.last().cloned()
                } else {
                    Some(alias.to_owned())
                };
                if let Some(n) = name {
                    names.insert(n, path.clone());
                }
            } else {
                path.push(item.to_owned());
                names.insert(alias.to_owned(), path.clone());
                path.pop();
            }
        }
    }
    names
}

/// A module's `mod x;` declarations.
fn submodules(code: &str) -> Vec<String> {
    code.lines()
        .filter_map(|l| {
            let l = l.trim();
            let l = l
                .strip_prefix("pub(crate) ")
                .or_else(|| l.strip_prefix("pub "))
                .unwrap_or(l);
            let name = l.strip_prefix("mod ")?.strip_suffix(';')?;
            Some(name.trim().to_owned())
        })
        .collect()
}

/// The literal paths of `include_str!` and `include_bytes!`.
fn embedded_files(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    for macro_name in ["include_str!(\"", "include_bytes!(\""] {
        for (at, _) in code.match_indices(macro_name) {
            let rest = &code[at + macro_name.len()..];
            if let Some(end) = rest.find('"') {
                out.push(rest[..end].to_owned());
            }
        }
    }
    out
}

/// `a/b/../c` → `a/c`.
fn normalize(path: &str) -> String {
    let mut parts: Vec<&str> = Vec::new();
    for p in path.split('/') {
        match p {
            ".." => {
                parts.pop();
            }
            "." | "" => {}
            p => parts.push(p),
        }
    }
    parts.join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> Tree {
        Tree::read(Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    #[test]
    fn every_stage_of_the_table_has_its_code_hashed() {
        let tree = tree();
        let stages = tree.stages();
        for s in crate::run::STAGES {
            assert!(
                stages.iter().any(|n| n == s.name),
                "{} has no run file",
                s.name
            );
            let hashed = crate::engine::STAGE_SOURCES
                .iter()
                .any(|(n, _)| *n == s.name);
            assert!(hashed, "{} is not in the key's table", s.name);
        }
    }

    #[test]
    fn a_stage_reaches_its_science_the_files_it_embeds_and_not_the_rest() {
        let tree = tree();
        let gains = tree.reach("gains");
        assert!(
            gains.contains("stages/src/control/hinf/design.rs"),
            "{gains:?}"
        );
        assert!(gains.contains("stages/src/error.rs"), "{gains:?}");
        assert!(
            !gains.contains("stages/src/lab/virtual_lab.rs"),
            "{gains:?}"
        );
        let report = tree.reach("report");
        for embedded in ["page.css", "page.js", "page.rs", "glance.rs"] {
            let file = format!("stages/src/report/{embedded}");
            assert!(report.contains(&file), "{file} not in {report:?}");
        }
        let fem = tree.reach("fem");
        assert!(fem.contains("stages/src/beam/fem.rs"), "{fem:?}");
        assert!(!fem.contains("stages/src/control/target/mod.rs"), "{fem:?}");
        // A helper in another stage's run file is part of the stage's code;
        // the upstream stages it reads are not (their values are in its
        // key), nor the table of stages.
        let duhamel = tree.reach("duhamel");
        assert!(duhamel.contains("pipeline/run/hammer.rs"), "{duhamel:?}");
        for upstream in ["fem", "modal", "bonded", "damping", "mod"] {
            let file = format!("pipeline/run/{upstream}.rs");
            assert!(!duhamel.contains(&file), "{file} in {duhamel:?}");
        }
    }

    /// The regression the key's code hash exists for: the report's page
    /// style changed and its version did not.
    #[test]
    fn a_change_to_the_code_a_stage_runs_changes_its_hash_and_no_other_stage_s() {
        let tree = tree();
        let before: BTreeMap<String, u64> = (tree.stages().into_iter())
            .map(|s| (s.clone(), tree.hash(&tree.reach(&s))))
            .collect();
        let edited = |file: &str| {
            let mut files = tree.files.clone();
            files.get_mut(file).unwrap().push_str("\n/* edited */\n");
            Tree::from_files(files)
        };
        let css = edited("stages/src/report/page.css");
        let after = |t: &Tree, s: &str| t.hash(&t.reach(s));
        assert_ne!(after(&css, "report"), before["report"]);
        assert_eq!(after(&css, "gains"), before["gains"]);
        let design = edited("stages/src/control/hinf/design.rs");
        assert_ne!(after(&design, "gains"), before["gains"]);
        assert_eq!(after(&design, "fem"), before["fem"]);
        // A row added to the table changes no stage's code.
        let table = edited("pipeline/run/mod.rs");
        for stage in before.keys() {
            assert_eq!(after(&table, stage), before[stage], "{stage}");
        }
        // The table the engine keys with is this tree's.
        let built: BTreeMap<String, u64> = crate::engine::STAGE_SOURCES
            .iter()
            .map(|(s, h)| ((*s).to_owned(), *h))
            .collect();
        assert_eq!(built, before);
    }

    /// The folders (and top-level files) of `stages/src` from the ground
    /// up: an import may reach only a folder lower in this list, or its
    /// own, so no circle spans folders and `output/` knows no science.
    const FLOORS: &[&str] = &[
        "error",
        "tolerance",
        "random",
        "search",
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

    /// The folders of `control/`, from the ground up: the norms, the loop
    /// through the real chain, the paper's static design, the dynamic
    /// controller, the Monte Carlo, the target, and what only reads them.
    const CONTROL_FLOORS: &[&str] = &[
        "riccati",
        "norm",
        "chain",
        "hinf",
        "dynamic",
        "designs",
        "uncertainty",
        "target",
        "placement",
        "validate",
        "cases",
    ];

    /// Each import across the folders under `root` that does not point
    /// down `floors`.
    fn upward(tree: &Tree, root: &str, floors: &[&str]) -> Vec<String> {
        let floor = |f: &str| floors.iter().position(|x| *x == f);
        let mut upward = Vec::new();
        for (from, to) in tree.folder_graph(root) {
            let targets: BTreeSet<&str> = to.iter().map(|(t, _)| t.as_str()).collect();
            println!(
                "{from} -> {}",
                targets.into_iter().collect::<Vec<_>>().join(", ")
            );
            let Some(here) = floor(&from) else {
                upward.push(format!("{from}: not a floor of {root}"));
                continue;
            };
            for (target, file) in to {
                match floor(&target) {
                    Some(there) if there < here => {}
                    Some(_) => upward.push(format!("{file} -> {target}")),
                    None => upward.push(format!("{file} -> {target}: not a floor of {root}")),
                }
            }
        }
        upward
    }

    /// `cargo test -p pipeline --lib floors -- --nocapture` prints the
    /// folder graphs (`docs/architecture.md`).
    #[test]
    fn floors_every_import_across_folders_points_down() {
        let tree = tree();
        for (root, floors) in [(CRATE, FLOORS), ("stages/src/control", CONTROL_FLOORS)] {
            println!("{root}:");
            let upward = upward(&tree, root, floors);
            assert!(
                upward.is_empty(),
                "imports that do not point down the floors of {root}:\n{}",
                upward.join("\n")
            );
        }
    }

    /// The check itself: an arrow up out of `output/`, in a tree made for
    /// it, is seen, and an import inside a folder or down is not.
    #[test]
    fn floors_an_arrow_up_is_seen() {
        let file = |path: &str, text: &str| (format!("{CRATE}/{path}"), text.to_owned());
        let tree = Tree::from_files([
            file(
                "output/table.rs",
                "use crate::control::design::Gains;\nuse super::figure;",
            ),
            file("output/figure.rs", "use crate::Result;"),
            file("control/design.rs", "use crate::output::table::Table;"),
            file("error.rs", ""),
        ]);
        let up = upward(&tree, CRATE, FLOORS);
        assert_eq!(up, ["stages/src/output/table.rs -> control"]);
    }

    #[test]
    fn paths_read_groups_supers_and_prelude_names() {
        let p = paths(
            "use crate::a::{b, c::d};\nlet x = super::super::e::f;",
            "crate::",
        );
        assert_eq!(p, vec![vec!["a", "b"], vec!["a", "c"], vec!["a"]]);
        let s = paths("let x = super::super::e::f;", "super::");
        assert_eq!(
            resolve_super(&["x".into(), "y".into(), "z".into()], &s[0]),
            vec!["x", "e", "f"]
        );
        let names =
            prelude("    pub(crate) use stages::a::b::{self as c, D};\n    use stages::e::f;");
        assert_eq!(names["c"], vec!["a", "b"]);
        assert_eq!(names["D"], vec!["a", "b", "D"]);
        assert_eq!(names["f"], vec!["e", "f"]);
        assert_eq!(
            normalize("stages/src/report/../x/./y.rs"),
            "stages/src/x/y.rs"
        );
    }
}
