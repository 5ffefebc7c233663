//! Golden outputs: the SHA-256 of `telemetry.csv` and `events.jsonl` of `simulate` on
//! every shipped config (and on a fixture with every kind of injected fault, which is the
//! one with events). A change that alters any of them fails here; update
//! `tests/golden/simulate.sha256` on purpose and say why in the commit.

use sha2::{Digest, Sha256};
use shoal_tests::{fixture, shipped_scenarios, simulate, workspace_root};

fn hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// `name file hash` lines of the checked-in table.
fn expected() -> Vec<(String, String, String)> {
    let path = workspace_root().join("tests/golden/simulate.sha256");
    std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 3, "bad line in simulate.sha256: {l:?}");
            (f[0].to_string(), f[1].to_string(), f[2].to_string())
        })
        .collect()
}

#[test]
fn simulate_outputs_of_every_shipped_config_match_their_pinned_hashes() {
    let mut scenarios = shipped_scenarios();
    scenarios.push(fixture("case1-faults.toml"));
    let table = expected();
    let mut actual = Vec::new();
    for path in &scenarios {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let out = simulate(path);
        for file in ["telemetry.csv", "events.jsonl"] {
            let bytes = std::fs::read(out.path().join(file)).unwrap();
            actual.push((name.clone(), file.to_string(), hex(&bytes)));
        }
    }
    let print = |rows: &[(String, String, String)]| {
        rows.iter()
            .map(|(a, b, c)| format!("{a} {b} {c}"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(
        print(&actual),
        print(&table),
        "simulate outputs changed; if on purpose, replace tests/golden/simulate.sha256 with the left side and say why in the commit"
    );
}
