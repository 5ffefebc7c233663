//! The shipped scenarios reach their thesis outcomes, run by the real coordinator.

use shoal_tests::{coordinator, shipped_scenarios, summary};

/// Each adaptive scenario, and each with the safety filter on, reaches the goal with no
/// obstacle or ship collision and ends back in its normal shape within 1 m; the
/// fixed-deviation scenario without the filter (section 3.2.2) shows its collision with
/// land.
#[test]
fn every_shipped_scenario_runs_to_its_thesis_outcome() {
    let scenarios = shipped_scenarios();
    assert!(
        scenarios.len() >= 6,
        "expected the thesis scenarios, found {scenarios:?}"
    );
    for path in scenarios {
        let text = std::fs::read_to_string(&path).unwrap();
        let s = shared::run::scenario::Scenario::parse(&text).unwrap();
        let out = tempfile::tempdir().unwrap();
        let o = coordinator(&[
            "simulate",
            path.to_str().unwrap(),
            "--out",
            out.path().to_str().unwrap(),
        ]);
        assert!(
            o.status.success(),
            "{}: {}",
            path.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let sum = summary(out.path());
        let name = path.display();
        if s.formation.adapt.adaptive || s.safety.enabled {
            assert_eq!(sum["reached_goal"], true, "{name}");
            assert_eq!(sum["settled"], true, "{name}");
            assert_eq!(sum["obstacle_collisions"], 0, "{name}");
            assert_eq!(sum["ship_collisions"], 0, "{name}");
            let err = sum["final_formation_error_m"].as_f64().unwrap();
            assert!(err <= 1.0, "{name}: final formation error {err} m");
        } else {
            assert!(
                sum["obstacle_collisions"].as_u64().unwrap() > 0,
                "{name}: the fixed case must collide"
            );
        }
    }
}

/// A current file that is missing, or wrong on a line, stops `simulate` with a message
/// naming the key, the file and the line.
#[test]
fn a_bad_current_file_is_named_with_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(shoal_tests::fixture("short-otter-grid.toml")).unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::write(&scenario, &text).unwrap();
    let run = || {
        let out = dir.path().join("out");
        coordinator(&[
            "simulate",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-plots",
        ])
    };
    let o = run();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("environment.current_file") && err.contains("currents-short.csv"),
        "{err}"
    );
    std::fs::write(
        dir.path().join("currents-short.csv"),
        "x,y,vx,vy\n0,0,0,0\n100,0,0,fast\n",
    )
    .unwrap();
    let o = run();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("line 3") && err.contains("field 4"), "{err}");
}
