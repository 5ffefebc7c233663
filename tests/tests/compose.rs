//! The generated docker-compose file: the checked-in one is what `coordinator compose`
//! prints for thesis-4-case1, and a secure one mounts each identity into its own service
//! only. `docker-compose config -q` validates both where Debian's docker-compose is
//! installed (CI installs it; there is no Docker engine here).

use std::process::Command;

use shoal_tests::*;

fn compose(args: &[&str]) -> String {
    let o = Command::new(bin("coordinator"))
        .arg("compose")
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("coordinator runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).expect("utf-8")
}

/// `docker-compose config -q` on `text`, if docker-compose is here.
fn validate(text: &str) {
    if !available(Tool::Compose) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("docker-compose.yml");
    std::fs::write(&file, text).unwrap();
    let o = Command::new("docker-compose")
        .arg("-f")
        .arg(&file)
        .args(["config", "-q"])
        .current_dir(workspace_root())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "docker-compose config: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn the_checked_in_compose_file_is_what_compose_prints_for_case1() {
    let printed = compose(&["configs/thesis-4-case1.toml"]);
    let checked_in =
        std::fs::read_to_string(workspace_root().join("docker-compose.yml")).expect("exists");
    assert!(
        printed == checked_in,
        "docker-compose.yml has drifted: run `coordinator compose configs/thesis-4-case1.toml \
         > docker-compose.yml`"
    );
    validate(&printed);
    // One coordinator and one service per ship, each with its id and explicit endpoints.
    assert!(printed.contains("  coordinator:\n"));
    for id in 1..=5 {
        assert!(printed.contains(&format!("  ship-{id}:\n")), "no ship-{id}");
        assert!(printed.contains(&format!("\"--ship\", \"{id}\"")));
    }
    assert!(printed.contains("\"--listen\", \"tcp/ship-3:7448\""));
    assert!(
        printed.contains("\"127.0.0.1:8080:8080\""),
        "the live view on loopback"
    );
    assert!(!printed.contains("secrets"));
}

#[test]
fn a_secure_compose_file_mounts_each_identity_into_its_own_service_only() {
    let text = compose(&["configs/thesis-4-case1.toml", "--secure"]);
    validate(&text);
    // Each mount line, with the service it is in.
    let mut service = "";
    let mut mounts = Vec::new();
    for line in text.lines() {
        if line.starts_with("  ") && !line.starts_with("   ") && line.ends_with(':') {
            service = line.trim().trim_end_matches(':');
        } else if line.contains("./secrets/") {
            mounts.push((service, line));
        }
    }
    for id in 1..=5 {
        let own = format!("./secrets/ship-{id}.json5");
        let holders: Vec<&str> = (mounts.iter())
            .filter(|(_, l)| l.contains(&own))
            .map(|(s, _)| *s)
            .collect();
        assert_eq!(holders, [format!("ship-{id}")], "who mounts {own}");
    }
    let coordinator: Vec<&str> = (mounts.iter())
        .filter(|(s, _)| *s == "coordinator")
        .map(|(_, l)| *l)
        .collect();
    assert_eq!(
        coordinator.len(),
        2,
        "the coordinator mounts its own only: {coordinator:?}"
    );
    assert!(coordinator[0].contains("coordinator.json5"));
    assert!(coordinator[1].contains("manifest.json"));
    assert!(text.contains("\"--secrets\", \"/secrets\""));
    assert!(text.contains("--zenoh-config\", \"/secrets/ship-2.json5\""));
    assert!(text.contains("tls/coordinator:7447") && !text.contains("tcp/"));
    // The header says how to make the identities.
    assert!(text.contains("coordinator secrets configs/thesis-4-case1.toml --out ./secrets"));
}

#[test]
fn compose_of_a_missing_scenario_names_it() {
    let o = Command::new(bin("coordinator"))
        .args(["compose", "configs/nope.toml"])
        .current_dir(workspace_root())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.toml"));
}
