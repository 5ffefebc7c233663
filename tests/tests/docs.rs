//! The documents hold to the repository: every relative link of README.md, docs/*.md,
//! ARCHITECTURE.md and CONTRIBUTING.md resolves (files and `#anchors`), every repository
//! path they name in `code` exists, none points outside the repository, README stays a
//! front page, and ARCHITECTURE.md's wire version, state size, key space and code map
//! are the code's. (The command lines they show are parsed by the binaries' own tests,
//! `coordinator/src/cli.rs` and `agent/src/cli.rs`; the scenario tables by
//! `shared/tests/scenario_keys.rs`.)

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use shared::protocol::keys::Keys;
use shared::protocol::wire::{self, StateMsg};
use shoal_tests::doc_commands::doc_files;
use shoal_tests::workspace_root;

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn rel(p: &Path) -> String {
    p.strip_prefix(workspace_root())
        .unwrap_or(p)
        .display()
        .to_string()
}

/// The lines of a Markdown text outside fenced code blocks, with their numbers.
fn prose(text: &str) -> Vec<(usize, &str)> {
    let mut fenced = false;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            out.push((i + 1, line));
        }
    }
    out
}

/// A line split into its text outside code spans and the code spans.
fn spans(line: &str) -> (String, Vec<String>) {
    let mut text = String::new();
    let mut code = Vec::new();
    for (i, part) in line.split('`').enumerate() {
        if i % 2 == 0 {
            text.push_str(part);
            text.push(' ');
        } else {
            code.push(part.to_string());
        }
    }
    (text, code)
}

/// GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown file's headings (duplicates get `-1`, `-2`, as on GitHub).
fn anchors(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (_, line) in prose(text) {
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if hashes == 0 || !line[hashes..].starts_with(' ') {
            continue;
        }
        let base = slug(&line[hashes..]);
        let mut a = base.clone();
        let mut n = 0;
        while out.contains(&a) {
            n += 1;
            a = format!("{base}-{n}");
        }
        out.insert(a);
    }
    out
}

/// The targets of the inline links and images of a line's text (code spans left out).
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let Some(end) = after.find(')') else { break };
        out.push(after[..end].trim().to_string());
        rest = &after[end..];
    }
    out
}

#[test]
fn every_relative_link_in_the_documents_resolves() {
    let mut bad = Vec::new();
    let mut seen = 0;
    for file in doc_files(&workspace_root()) {
        let text = read(&file);
        let dir = file.parent().expect("a directory");
        for (n, line) in prose(&text) {
            let (words, _) = spans(line);
            for target in links(&words) {
                if target.starts_with("http://")
                    || target.starts_with("https://")
                    || target.starts_with("mailto:")
                {
                    continue;
                }
                seen += 1;
                let (path, anchor) = target.split_once('#').unwrap_or((&target, ""));
                let dest: PathBuf = if path.is_empty() {
                    file.clone()
                } else {
                    dir.join(path)
                };
                let at = format!("{}:{n}: {target}", rel(&file));
                if !dest.exists() {
                    bad.push(format!("{at}: no such file"));
                    continue;
                }
                let inside = dest
                    .canonicalize()
                    .is_ok_and(|d| d.starts_with(workspace_root().canonicalize().unwrap()));
                if !inside {
                    bad.push(format!("{at}: outside the repository"));
                }
                if !anchor.is_empty() && !anchors(&read(&dest)).contains(anchor) {
                    bad.push(format!("{at}: no heading with that anchor"));
                }
            }
        }
    }
    assert!(seen > 40, "only {seen} relative links found");
    assert!(bad.is_empty(), "broken links:\n{}", bad.join("\n"));
}

/// The first directories of the repository that a path in `code` may start with.
const TOP: [&str; 11] = [
    "agent/",
    "coordinator/",
    "shared/",
    "io/",
    "view/",
    "tests/",
    "configs/",
    "docs/",
    "examples/",
    "vendor/",
    ".ci/",
];

#[test]
fn every_repository_path_the_documents_name_exists_and_none_is_outside() {
    let root = workspace_root();
    let mut bad = Vec::new();
    let mut seen = 0;
    for file in doc_files(&root) {
        let text = read(&file);
        for (n, line) in text.lines().enumerate() {
            if line.contains("../shared/reference") || line.contains("thesis.txt") {
                bad.push(format!(
                    "{}:{}: names a file outside the repository",
                    rel(&file),
                    n + 1
                ));
            }
        }
        for (n, line) in prose(&text) {
            let (_, code) = spans(line);
            for c in code {
                let c = c.trim();
                if !TOP.iter().any(|t| c.starts_with(t))
                    || c.contains(['<', '*', ' ', '…'])
                    || c.contains("...")
                {
                    continue;
                }
                seen += 1;
                if !root.join(c).exists() {
                    bad.push(format!("{}:{n}: `{c}` does not exist", rel(&file)));
                }
            }
        }
    }
    assert!(seen > 40, "only {seen} paths found");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_readme_is_a_front_page() {
    let text = read(&workspace_root().join("README.md"));
    let lines = text.lines().count();
    assert!(
        lines <= 210,
        "README.md has {lines} lines: move detail into docs/"
    );
    for want in [
        "cargo test --workspace",
        "docs/trajectories.png",
        "docs/live.png",
    ] {
        assert!(text.contains(want), "README.md lost {want:?}");
    }
}

fn architecture() -> String {
    read(&workspace_root().join("ARCHITECTURE.md"))
}

#[test]
fn the_wire_version_in_architecture_is_the_codes() {
    let text = architecture();
    let row = text
        .lines()
        .find(|l| l.starts_with("| version | u16 |"))
        .expect("ARCHITECTURE.md: the envelope table has a `| version | u16 | N |` row");
    let written: u16 = row
        .trim_start_matches("| version | u16 |")
        .trim()
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no version number in {row:?}"));
    assert_eq!(
        written,
        wire::VERSION,
        "ARCHITECTURE.md says wire version {written}; shared::protocol::wire::VERSION is {}",
        wire::VERSION
    );
}

#[test]
fn the_state_message_size_in_architecture_is_what_the_codec_writes() {
    let state = StateMsg {
        pos: [1.0, 2.0],
        vel: [0.0; 2],
        dev: [0.0; 2],
        dev_rate: [0.0; 2],
        psi: 0.0,
        r: 0.0,
        mode: 0,
        leader_hops: 1,
    };
    for run in ["a", "thesis-4-case1"] {
        let bytes = wire::encode(run, 3, 7, 0.35, state);
        assert_eq!(
            bytes.len(),
            112 + run.len(),
            "a state message of run {run:?}"
        );
    }
    let text = architecture();
    assert!(
        text.contains("82 bytes") && text.contains("112 + L bytes"),
        "ARCHITECTURE.md states the state body's 82 bytes and the message's 112 + L"
    );
}

#[test]
fn the_key_space_in_architecture_is_the_codes() {
    let k = Keys::new("P", "R").unwrap();
    let code: BTreeSet<String> = [
        k.state(7),
        k.alive(7),
        k.record(7),
        k.map(),
        k.control(),
        k.events(7),
        k.status(7),
        k.coordinator_alive(),
        k.sea((-3, 4)),
    ]
    .into_iter()
    .map(|key| {
        key.replace("P/R", "<prefix>/<run>")
            .replace("/7", "/<id>")
            .replace("/-3_4", "/<col>_<row>")
    })
    .collect();
    let written: BTreeSet<String> = architecture()
        .lines()
        .filter_map(|l| l.strip_prefix("| `<prefix>/<run>"))
        .map(|l| format!("<prefix>/<run>{}", l.split('`').next().unwrap_or_default()))
        .collect();
    assert_eq!(written, code, "ARCHITECTURE.md's key space");
}

/// Every module of the workspace is in the code map: a file `x.rs` as `x.rs` (or
/// `dir/x.rs`), a folder module as `dir/`.
#[test]
fn every_module_is_in_the_architecture_code_map() {
    let root = workspace_root();
    let text = architecture();
    let named =
        |name: &str| text.contains(&format!("`{name}")) || text.contains(&format!("/{name}"));
    let mut missing = Vec::new();
    let mut stack: Vec<PathBuf> = ["shared", "io", "view", "agent", "coordinator", "tests"]
        .iter()
        .flat_map(|c| ["src", "tests", "benches"].map(|d| root.join(c).join(d)))
        .filter(|d| d.is_dir())
        .collect();
    let mut files = 0;
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let name = e.file_name().to_string_lossy().to_string();
            if !name.ends_with(".rs") || ["lib.rs", "main.rs", "tests.rs"].contains(&name.as_str())
            {
                continue;
            }
            files += 1;
            let ok = if name == "mod.rs" {
                let folder = p.parent().unwrap().file_name().unwrap().to_string_lossy();
                named(&format!("{folder}/`"))
            } else {
                named(&format!("{name}`"))
            };
            if !ok {
                missing.push(rel(&p));
            }
        }
    }
    assert!(files > 100, "only {files} modules found");
    assert!(
        missing.is_empty(),
        "not in ARCHITECTURE.md's code map:\n{}",
        missing.join("\n")
    );
}
