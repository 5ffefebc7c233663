//! The key tables of `docs/scenarios.md` held to the parser, so that they cannot drift:
//! every key in a table is one `Scenario::parse` accepts in that section, every key it
//! accepts is in the table (the parser's own list, from its `unknown field` error), and
//! every default written there is the one a missing key takes (a file with the default
//! written out parses to the same scenario as the file without it). Every TOML example of
//! the documents parses too.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use shared::run::scenario::Scenario;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(rel: &str) -> String {
    let p = root().join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// What a table says of a key's default.
#[derive(Debug, Clone, PartialEq)]
enum Default {
    /// A TOML value: what a missing key takes.
    Value(String),
    /// Required (maybe only with some choice of another key).
    Required,
    /// Absent by default ("—").
    Absent,
}

#[derive(Debug, Clone)]
struct Row {
    /// The section as a dotted path, "" for the top level (`comms.burst`).
    section: String,
    /// Whether the section is an array of tables (`[[follower]]`).
    array: bool,
    key: String,
    default: Default,
}

/// The rows of every table under "## Every key" in docs/scenarios.md, and the sections
/// in the order of their headings.
fn table() -> (Vec<Row>, Vec<(String, bool)>) {
    let text = read("docs/scenarios.md");
    let mut rows = Vec::new();
    let mut sections = Vec::new();
    let mut inside = false;
    let mut current: Option<(String, bool)> = None;
    for line in text.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            inside = h.trim() == "Every key";
            continue;
        }
        if !inside {
            continue;
        }
        if let Some(h) = line.strip_prefix("### ") {
            let h = h.trim().trim_matches('`');
            let section = if h == "Top level" {
                (String::new(), false)
            } else if let Some(a) = h.strip_prefix("[[").and_then(|h| h.strip_suffix("]]")) {
                (a.to_string(), true)
            } else if let Some(t) = h.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
                (t.to_string(), false)
            } else {
                panic!("docs/scenarios.md: heading {h:?} names no section");
            };
            sections.push(section.clone());
            current = Some(section);
            continue;
        }
        let Some(rest) = line.strip_prefix("| `") else {
            continue;
        };
        let (section, array) = current.clone().expect("a table under a section heading");
        let cells: Vec<&str> = rest.split(" | ").collect();
        let key = cells[0].trim_end_matches('`').to_string();
        let d = cells.get(1).map(|c| c.trim()).unwrap_or_default();
        let default = if let Some(v) = d.strip_prefix('`').and_then(|d| d.strip_suffix('`')) {
            Default::Value(v.to_string())
        } else if d.starts_with("required") {
            Default::Required
        } else if d == "—" {
            Default::Absent
        } else {
            panic!("docs/scenarios.md: the default of {section}.{key} is {d:?}: a `value`, \"required\" or \"—\"");
        };
        rows.push(Row {
            section,
            array,
            key,
            default,
        });
    }
    assert!(rows.len() > 60, "only {} keys in the tables", rows.len());
    (rows, sections)
}

/// A scenario file as its sections, so that lines can be added where they belong.
#[derive(Clone)]
struct File(Vec<(String, Vec<String>)>);

impl File {
    /// A small valid scenario: three ships past nothing, every required key given.
    fn base() -> Self {
        let s = |h: &str, l: &[&str]| (h.to_string(), l.iter().map(|x| x.to_string()).collect());
        File(vec![
            s("", &["name = \"keys\"", "dt = 0.1", "max_steps = 100"]),
            s("[map]", &["size = [300.0, 150.0]"]),
            s(
                "[leader]",
                &[
                    "start = [30.0, 80.0]",
                    "goal = [280.0, 80.0]",
                    "speed = 4.0",
                ],
            ),
            s(
                "[formation]",
                &[
                    "adjacency = [[0, 0, 1], [1, 0, 1], [0, 0, 0]]",
                    "normal = \"S1\"",
                    "safe = \"S2\"",
                ],
            ),
            s(
                "[[follower]]",
                &[
                    "start = [10.0, 100.0]",
                    "S1 = [-20.0, 20.0]",
                    "S2 = [-20.0, 0.0]",
                ],
            ),
            s(
                "[[follower]]",
                &[
                    "start = [10.0, 60.0]",
                    "S1 = [-20.0, -20.0]",
                    "S2 = [-40.0, 0.0]",
                ],
            ),
        ])
    }

    /// Add `lines` to `section` (dotted, "" for the top level): to its table if the file
    /// has it, else to a new one at the end (always a new one for an array of tables).
    fn add(&mut self, section: &str, array: bool, lines: &[String]) -> &mut Self {
        let header = match (section, array) {
            ("", _) => String::new(),
            (s, true) => format!("[[{s}]]"),
            (s, false) => format!("[{s}]"),
        };
        let at = self.0.iter().position(|(h, _)| *h == header);
        match at {
            Some(i) if !array => self.0[i].1.extend(lines.iter().cloned()),
            _ => self.0.push((header, lines.to_vec())),
        }
        self
    }

    fn text(&self) -> String {
        let mut out = String::new();
        for (h, lines) in &self.0 {
            if !h.is_empty() {
                out.push_str(h);
                out.push('\n');
            }
            for l in lines {
                out.push_str(l);
                out.push('\n');
            }
        }
        out
    }
}

fn lines(l: &[&str]) -> Vec<String> {
    l.iter().map(|x| x.to_string()).collect()
}

/// The keys the parser takes where `zz_probe` was put, from its error.
fn accepted(file: &File) -> BTreeSet<String> {
    let text = file.text();
    let err = match Scenario::parse(&text) {
        Ok(_) => panic!("zz_probe was accepted in:\n{text}"),
        Err(e) => e.to_string(),
    };
    let (_, list) = err
        .split_once("`zz_probe`, expected")
        .unwrap_or_else(|| panic!("not an unknown-key error: {err}\nin:\n{text}"));
    list.split('`')
        .skip(1)
        .step_by(2)
        .map(String::from)
        .collect()
}

/// The keys the parser takes in `section`.
fn parser_keys(section: &str, array: bool) -> BTreeSet<String> {
    let probe = lines(&["zz_probe = 0"]);
    match section {
        // Each obstacle type has its own keys, after the tag.
        "map.obstacles" => {
            let mut keys = BTreeSet::from(["type".to_string()]);
            let types = accepted(File::base().add(section, true, &lines(&["type = \"zz_probe\""])));
            for t in types {
                let mut f = File::base();
                f.add(
                    section,
                    true,
                    &[format!("type = \"{t}\""), probe[0].clone()],
                );
                keys.extend(accepted(&f));
            }
            keys
        }
        _ => accepted(File::base().add(section, array, &probe)),
    }
}

/// What a key's default needs around it to be given at all (a guidance gain needs a
/// kinetic model, the wind's drag needs a wind).
fn context(section: &str, key: &str) -> Vec<(&'static str, bool, Vec<String>)> {
    let hull = lines(&[
        "model = \"fossen3dof\"",
        "inertia = [[100.0, 0.0, 0.0], [0.0, 150.0, 0.0], [0.0, 0.0, 20.0]]",
        "damping = [[20.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 20.0]]",
        "propeller_arm = 0.4",
        "k_forward = 0.01",
        "k_astern = 0.006",
        "n_max = 100.0",
        "n_min = -100.0",
        "propeller_time_constant = 0.1",
    ]);
    match (section, key) {
        ("comms.burst", _) => vec![(
            "comms.burst",
            false,
            lines(&["p_enter = 0.01", "p_leave = 0.2"]),
        )],
        ("dynamics", "yaw_quadratic") => vec![("dynamics", false, hull)],
        ("dynamics", "model") => vec![],
        ("dynamics", _) => vec![("dynamics", false, lines(&["model = \"otter\""]))],
        ("environment", "wind_drag") => vec![
            ("dynamics", false, lines(&["model = \"otter\""])),
            (
                "environment",
                false,
                lines(&[
                    "wind = [0.0, 6.0]",
                    "wind_frontal_area = 0.4",
                    "wind_lateral_area = 0.8",
                ]),
            ),
        ],
        _ => vec![],
    }
}

#[test]
fn every_key_in_the_tables_is_one_the_parser_takes_and_every_key_it_takes_is_there() {
    let (rows, sections) = table();
    let mut problems = Vec::new();
    for (section, array) in &sections {
        if section == "follower" {
            continue; // `start` and the shape names: a map of any names
        }
        let documented: BTreeSet<String> = rows
            .iter()
            .filter(|r| r.section == *section)
            .map(|r| r.key.clone())
            .chain(
                // The top level also holds every section.
                sections
                    .iter()
                    .filter(|_| section.is_empty())
                    .map(|(s, _)| s.split('.').next().unwrap_or_default().to_string())
                    .filter(|s| !s.is_empty()),
            )
            .collect();
        let parser = parser_keys(section, *array);
        for k in parser.difference(&documented) {
            problems.push(format!(
                "[{section}] {k}: taken by the parser, not in the table"
            ));
        }
        for k in documented.difference(&parser) {
            problems.push(format!(
                "[{section}] {k}: in the table, not taken by the parser"
            ));
        }
    }
    assert!(
        problems.is_empty(),
        "docs/scenarios.md:\n{}",
        problems.join("\n")
    );
}

#[test]
fn every_default_in_the_tables_is_the_one_a_missing_key_takes() {
    let (rows, _) = table();
    let mut checked = 0;
    for r in rows {
        let Default::Value(v) = &r.default else {
            continue;
        };
        let mut with = File::base();
        for (s, a, l) in context(&r.section, &r.key) {
            with.add(s, a, &l);
        }
        let mut without = with.clone();
        with.add(&r.section, r.array, &[format!("{} = {v}", r.key)]);
        // A comment in its place, so that every line number stays the same.
        without.add(&r.section, r.array, &[format!("# {}", r.key)]);
        let parse = |f: &File| {
            Scenario::parse(&f.text())
                .unwrap_or_else(|e| panic!("{}.{} = {v}: {e}\n{}", r.section, r.key, f.text()))
        };
        assert_eq!(
            parse(&with),
            parse(&without),
            "docs/scenarios.md: {}.{} = {v} is not its default",
            r.section,
            r.key
        );
        checked += 1;
    }
    assert!(checked > 30, "only {checked} defaults checked");
}

/// A file the tables leave a key out of would be caught above; this one proves the check
/// can fail: a wrong default is told apart from the real one.
#[test]
fn a_wrong_default_gives_another_scenario() {
    let mut with = File::base();
    let mut without = with.clone();
    with.add("comms", false, &lines(&["max_age = 0.25"]));
    without.add("comms", false, &lines(&["# max_age"]));
    let a = Scenario::parse(&with.text()).unwrap();
    let b = Scenario::parse(&without.text()).unwrap();
    assert_ne!(a, b);
}

/// `base` without the tables (`[name]` and what follows up to the next header) that
/// `fragment` writes again, followed by `fragment`.
fn with_fragment(base: &str, fragment: &str) -> String {
    let headers: BTreeSet<&str> = (fragment.lines())
        .map(str::trim)
        .filter(|l| l.starts_with('[') && !l.starts_with("[["))
        .collect();
    let mut kept = String::new();
    let mut skipping = false;
    for line in base.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            skipping = headers.contains(l);
        }
        if !skipping {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    format!("{kept}\n{fragment}")
}

/// The ```toml blocks of the documents: a whole scenario (one with `name`) parses as it
/// is; a section parses in `configs/thesis-4-case1.toml`, in place of the one there.
#[test]
fn every_toml_example_in_the_documents_parses() {
    let base = read("configs/thesis-4-case1.toml");
    let mut docs: Vec<String> = vec!["README.md".into(), "ARCHITECTURE.md".into()];
    let mut guide: Vec<String> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| format!("docs/{}", e.file_name().to_string_lossy()))
        .filter(|n| n.ends_with(".md"))
        .collect();
    guide.sort();
    docs.extend(guide);
    let mut blocks = 0;
    for doc in docs {
        let text = read(&doc);
        let mut block: Option<(usize, String)> = None;
        for (i, line) in text.lines().enumerate() {
            match (&mut block, line.trim_start().strip_prefix("```")) {
                (None, Some("toml")) => block = Some((i + 1, String::new())),
                (Some(_), Some(_)) => {
                    let (at, toml) = block.take().unwrap();
                    let whole = toml.lines().any(|l| l.starts_with("name ="));
                    let text = if whole {
                        toml
                    } else {
                        with_fragment(&base, &toml)
                    };
                    if let Err(e) = Scenario::parse(&text) {
                        panic!("{doc}:{at}: the example does not parse: {e}");
                    }
                    blocks += 1;
                }
                (Some((_, t)), None) => {
                    t.push_str(line);
                    t.push('\n');
                }
                _ => {}
            }
        }
    }
    assert!(blocks >= 3, "only {blocks} TOML examples found");
}
