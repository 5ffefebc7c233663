//! The workspace's module layout: no import circle between sibling modules of any crate,
//! and `shared`'s layers used only from the ground up (the order `shared::LAYERS` states).
//!
//! Read from the source: every `use crate::…` and inline `crate::…` path, and every
//! `super::x` that names a sibling module. A child using its parent's items through
//! `super::`, a parent using its children, comments and `#[cfg(test)] mod tests` do not
//! count.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use shoal_tests::workspace_root;

/// A module path inside one crate (`["geometry", "map"]`; the root is empty).
type Module = Vec<String>;

/// One reference from a module to another, with where it was written.
#[derive(Debug, Clone)]
struct Edge {
    from: Module,
    to: Module,
    at: String,
}

/// Every library or binary source file of a crate with its module path.
fn modules(src: &Path) -> BTreeMap<Module, PathBuf> {
    let mut out = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("source directory") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().is_none_or(|x| x != "rs") {
                continue;
            }
            let rel = p.strip_prefix(src).expect("under src");
            let mut parts: Vec<String> = rel
                .iter()
                .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
                .collect();
            let last = parts.last().cloned().unwrap_or_default();
            if last == "tests" {
                continue; // a `mod tests` in a file of its own
            }
            if ["mod", "lib", "main"].contains(&last.as_str()) {
                parts.pop();
            }
            out.insert(parts, p);
        }
    }
    out
}

/// The code of a file without comments and without a trailing `#[cfg(test)] mod tests`.
fn code(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]")
            && lines
                .get(i + 1)
                .is_some_and(|n| n.trim_start().starts_with("mod tests"))
        {
            break;
        }
        let without_comment = match t.find("//") {
            Some(c) => &t[..c],
            None => t,
        };
        out.push((i + 1, without_comment.to_string()));
    }
    out
}

/// `a::{b, c::{d, e}}` expanded into `a::b`, `a::c::d`, `a::c::e`.
fn expand(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(open) = tree.find('{') else {
        return vec![tree];
    };
    let (prefix, rest) = tree.split_at(open);
    let inner = &rest[1..rest.rfind('}').unwrap_or(rest.len())];
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.is_empty())
        .flat_map(|p| expand(p).into_iter().map(|s| format!("{prefix}{s}")))
        .collect()
}

/// Every path a file's code names that starts with `crate::` or `super::`, with its line.
fn paths(text: &str) -> Vec<(usize, String)> {
    let lines = code(text);
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let (n, line) = &lines[i];
        let t = line.trim_start();
        let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
        let t = t.strip_prefix("pub ").unwrap_or(t);
        if let Some(rest) = t.strip_prefix("use ") {
            // A use statement, possibly over several lines, up to its `;`.
            let mut stmt = rest.to_string();
            while !stmt.contains(';') && i + 1 < lines.len() {
                i += 1;
                stmt.push_str(&lines[i].1);
            }
            let stmt = stmt.split(';').next().unwrap_or_default();
            out.extend(expand(stmt).into_iter().map(|p| (*n, p)));
        } else {
            for start in ["crate::", "super::"] {
                let mut from = 0;
                while let Some(k) = line[from..].find(start) {
                    let at = from + k;
                    let before = line[..at].chars().last();
                    let tail: String = line[at..]
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                        .collect();
                    if !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                        out.push((*n, tail.clone()));
                    }
                    from = at + tail.len().max(1);
                }
            }
        }
        i += 1;
    }
    out
}

/// The module a path refers to: the longest known module it starts with.
fn target(from: &Module, path: &str, known: &BTreeSet<Module>) -> Option<Module> {
    let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let (mut base, rest): (Module, &[&str]) = match segs.first() {
        Some(&"crate") => (Vec::new(), &segs[1..]),
        Some(&"super") => {
            let mut base = from.clone();
            let mut k = 0;
            while segs.get(k) == Some(&"super") {
                base.pop()?;
                k += 1;
            }
            (base, &segs[k..])
        }
        _ => return None,
    };
    let mut best = base.clone();
    for s in rest {
        base.push(s.to_string());
        if known.contains(&base) {
            best = base.clone();
        } else {
            break;
        }
    }
    Some(best)
}

/// Every reference between two modules of the crate at `src`.
fn edges(src: &Path) -> Vec<Edge> {
    let files = modules(src);
    let known: BTreeSet<Module> = files.keys().cloned().collect();
    let mut out = Vec::new();
    for (m, file) in &files {
        let text = std::fs::read_to_string(file).expect("readable source");
        for (line, p) in paths(&text) {
            if let Some(to) = target(m, &p, &known) {
                if &to != m {
                    out.push(Edge {
                        from: m.clone(),
                        to,
                        at: format!("{}:{line} ({p})", file.display()),
                    });
                }
            }
        }
    }
    out
}

/// The two children of the lowest common ancestor that an edge runs between, or `None`
/// when one end contains the other (a parent and its descendant).
fn siblings(e: &Edge) -> Option<(Module, Module)> {
    let common = e.from.iter().zip(&e.to).take_while(|(a, b)| a == b).count();
    if common == e.from.len() || common == e.to.len() {
        return None;
    }
    Some((e.from[..=common].to_vec(), e.to[..=common].to_vec()))
}

/// A circle among sibling modules, as the edges that make it, if there is one.
fn circle(edges: &[Edge]) -> Option<Vec<String>> {
    let mut graph: BTreeMap<Module, BTreeMap<Module, String>> = BTreeMap::new();
    for e in edges {
        if let Some((a, b)) = siblings(e) {
            graph.entry(a).or_default().entry(b).or_insert(e.at.clone());
        }
    }
    // Depth-first search with colours; a grey node met again closes a circle.
    fn visit(
        n: &Module,
        graph: &BTreeMap<Module, BTreeMap<Module, String>>,
        colour: &mut BTreeMap<Module, u8>,
        stack: &mut Vec<(Module, String)>,
    ) -> Option<Vec<String>> {
        colour.insert(n.clone(), 1);
        for (m, at) in graph.get(n).into_iter().flatten() {
            match colour.get(m).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|(s, _)| s == m).unwrap_or(0);
                    let mut c: Vec<String> = stack[start..]
                        .iter()
                        .skip(1)
                        .map(|(_, at)| at.clone())
                        .collect();
                    c.push(at.clone());
                    return Some(c);
                }
                0 => {
                    stack.push((m.clone(), at.clone()));
                    if let Some(c) = visit(m, graph, colour, stack) {
                        return Some(c);
                    }
                    stack.pop();
                }
                _ => {}
            }
        }
        colour.insert(n.clone(), 2);
        None
    }
    let mut colour = BTreeMap::new();
    for n in graph.keys() {
        if colour.get(n).copied().unwrap_or(0) == 0 {
            let mut stack = vec![(n.clone(), String::new())];
            if let Some(c) = visit(n, &graph, &mut colour, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}

/// The source folders of the workspace's library and binary crates.
fn crate_sources() -> Vec<PathBuf> {
    let root = workspace_root();
    let mut v: Vec<PathBuf> = std::fs::read_dir(&root)
        .expect("workspace root")
        .filter_map(|e| e.ok().map(|e| e.path().join("src")))
        .filter(|p| p.join("lib.rs").exists() || p.join("main.rs").exists())
        .collect();
    v.sort();
    v
}

#[test]
fn no_crate_has_an_import_circle_between_sibling_modules() {
    let crates = crate_sources();
    assert!(crates.len() >= 5, "found only {crates:?}");
    let found: Vec<String> = crates
        .iter()
        .filter_map(|src| {
            circle(&edges(src)).map(|c| format!("{}:\n  {}", src.display(), c.join("\n  ")))
        })
        .collect();
    assert!(
        found.is_empty(),
        "import circles between sibling modules in\n{}",
        found.join("\n")
    );
}

#[test]
fn shared_uses_its_layers_only_from_the_ground_up() {
    let src = workspace_root().join("shared/src");
    let layer = |m: &Module| {
        m.first()
            .and_then(|top| shared::LAYERS.iter().position(|l| l == top))
    };
    let files = modules(&src);
    for m in files.keys().filter(|m| m.len() == 1) {
        assert!(
            layer(m).is_some(),
            "shared/src/{} is not one of the layers {:?}",
            m[0],
            shared::LAYERS
        );
    }
    let up: Vec<String> = edges(&src)
        .iter()
        .filter_map(|e| match (layer(&e.from), layer(&e.to)) {
            (Some(a), Some(b)) if b > a => {
                Some(format!("{} uses {}: {}", e.from[0], e.to[0], e.at))
            }
            _ => None,
        })
        .collect();
    assert!(
        up.is_empty(),
        "edges back up the layers:\n  {}",
        up.join("\n  ")
    );
}

#[test]
fn the_checker_finds_a_circle_and_expands_grouped_uses() {
    assert_eq!(
        expand("crate::a::{b, c::{d, e}}"),
        ["crate::a::b", "crate::a::c::d", "crate::a::c::e"]
    );
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("x")).unwrap();
    std::fs::write(dir.path().join("lib.rs"), "mod x;\n").unwrap();
    std::fs::write(dir.path().join("x/mod.rs"), "mod a; mod b;\n").unwrap();
    std::fs::write(dir.path().join("x/a.rs"), "use super::b::Thing;\n").unwrap();
    std::fs::write(
        dir.path().join("x/b.rs"),
        "// crate::x::a in a comment does not count\nfn f() { crate::x::a::g() }\n",
    )
    .unwrap();
    let e = edges(dir.path());
    assert!(circle(&e).is_some(), "{e:?}");
    std::fs::write(dir.path().join("x/b.rs"), "// crate::x::a::g()\n").unwrap();
    assert!(circle(&edges(dir.path())).is_none());
}
