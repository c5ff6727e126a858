//! The library crates' files import each other without a circle, and nothing below `cli/` imports
//! a command. The graph is read from the sources: every `crate::a::b` and `super::a` path outside
//! a file's test module is an edge to the file that defines the longest prefix of that path.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every `.rs` file below `dir`.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(sources(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// The module path of `file` below `src` (`conv/mod.rs` → `["conv"]`, `lib.rs` → `[]`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib" || p == "main") {
        parts.pop();
    }
    parts
}

/// The file defining the longest prefix of module path `parts`, if any.
fn file_of(src: &Path, parts: &[String]) -> Option<PathBuf> {
    (1..=parts.len()).rev().find_map(|k| {
        let base = parts[..k].iter().fold(src.to_path_buf(), |p, s| p.join(s));
        [base.with_extension("rs"), base.join("mod.rs")].into_iter().find(|c| c.exists())
    })
}

/// The code of a file without comments and without its `#[cfg(test)] mod tests` (at the end).
fn code(text: &str) -> String {
    let text = text.split("#[cfg(test)]\nmod tests").next().unwrap_or(text);
    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

/// Paths `crate::x::y` / `super::x` in `code`, as module paths from the crate root.
fn imports(code: &str, me: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for (prefix, from_super) in [("crate::", false), ("super::", true)] {
        let mut rest = code;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().last();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            // `super` of module `a::b` (`a/b.rs`) is `a`; of module `a` (`a/mod.rs`), the root.
            let base: Vec<String> = if from_super { me[..me.len().saturating_sub(1)].to_vec() } else { Vec::new() };
            let segments = |s: &str| -> Vec<String> {
                s.split("::").map(str::trim).filter(|s| !s.is_empty()).map(str::to_string).collect()
            };
            if let Some(group) = rest.strip_prefix('{') {
                // `use crate::{a::X, b}`: one path per item (one level of braces).
                let inner = group.split('}').next().unwrap_or("");
                for item in inner.split(',') {
                    let item = item.split('{').next().unwrap_or("");
                    out.push(base.iter().cloned().chain(segments(item)).collect());
                }
                continue;
            }
            let path = rest.split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':')).next().unwrap_or("");
            out.push(base.into_iter().chain(segments(path)).collect());
        }
    }
    out
}

/// File-level import graph of the crate rooted at `src`.
fn graph(src: &Path) -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let mut g = BTreeMap::new();
    for f in sources(src) {
        let me = module_of(src, &f);
        let text = std::fs::read_to_string(&f).unwrap();
        let deps = imports(&code(&text), &me)
            .iter()
            .filter_map(|p| file_of(src, p))
            .filter(|t| *t != f && !t.ends_with("lib.rs"))
            .collect();
        g.insert(f, deps);
    }
    g
}

/// A circle of files in `g`, if there is one.
fn circle(g: &BTreeMap<PathBuf, BTreeSet<PathBuf>>) -> Option<Vec<PathBuf>> {
    fn visit(
        v: &PathBuf,
        g: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        state: &mut BTreeMap<PathBuf, u8>,
        stack: &mut Vec<PathBuf>,
    ) -> Option<Vec<PathBuf>> {
        state.insert(v.clone(), 1);
        stack.push(v.clone());
        for w in g.get(v).into_iter().flatten() {
            match state.get(w).copied().unwrap_or(0) {
                1 => return Some(stack[stack.iter().position(|x| x == w).unwrap()..].to_vec()),
                0 => {
                    if let Some(c) = visit(w, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(v.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for v in g.keys() {
        if state.get(v).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(v, g, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn no_crate_imports_in_a_circle() {
    for krate in ["dmcf-core", "dmcf-data", "dmcf-train"] {
        let src = root().join(krate).join("src");
        let g = graph(&src);
        assert!(g.len() > 10, "{krate}: {} files", g.len());
        if let Some(c) = circle(&g) {
            let names: Vec<_> = c.iter().map(|p| p.strip_prefix(&src).unwrap().display().to_string()).collect();
            panic!("{krate}: the files {} import each other in a circle", names.join(" → "));
        }
    }
}

#[test]
fn nothing_outside_cli_imports_a_command() {
    let src = root().join("dmcf-train/src");
    for (f, deps) in graph(&src) {
        if f.starts_with(src.join("cli")) {
            continue;
        }
        for d in deps {
            assert!(!d.starts_with(src.join("cli")), "{} imports {}", f.display(), d.display());
        }
    }
}

#[test]
fn a_circle_is_found() {
    let (a, b, c) = (PathBuf::from("a.rs"), PathBuf::from("b.rs"), PathBuf::from("c.rs"));
    let mut g: BTreeMap<PathBuf, BTreeSet<PathBuf>> = BTreeMap::new();
    g.insert(a.clone(), [b.clone()].into());
    g.insert(b.clone(), [c.clone()].into());
    g.insert(c.clone(), BTreeSet::new());
    assert_eq!(circle(&g), None);
    g.insert(c.clone(), [a.clone()].into());
    assert_eq!(circle(&g).map(|c| c.len()), Some(3));
    // `super::x` in `conv/stencil.rs` names `conv/x`; in `conv/mod.rs` it names the root's `x`.
    let me = vec!["conv".to_string(), "stencil".to_string()];
    assert_eq!(imports("use super::layout::X;", &me), vec![vec!["conv", "layout", "X"]]);
    assert_eq!(imports("use crate::filter::Y;", &me), vec![vec!["filter", "Y"]]);
    assert_eq!(imports("use crate::{a::X, b};", &me), vec![vec!["a", "X"], vec!["b"]]);
    let top = vec!["conv".to_string()];
    assert_eq!(imports("x = super::graph::f();", &top), vec![vec!["graph", "f"]]);
}
