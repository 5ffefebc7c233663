//! The short human summary printed at the end of `simulate` and `run`.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use shared::run::metrics::Summary;

/// What a networked run adds to the table.
pub struct RunFigures {
    /// How it ended (`settled`, `safe_stop`, ...).
    pub end: String,
    pub sent: u64,
    pub lost: u64,
    pub late_rows: u64,
}

/// The table, one line per figure, ending with a newline.
pub fn summary(
    name: &str,
    s: &Summary,
    run: Option<&RunFigures>,
    out: &Path,
    written: &[PathBuf],
) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{name}: {} after {} steps, {:.1} s simulated in {:.1} s",
        end(s, run),
        s.steps,
        s.sim_time_s,
        s.wall_time_s
    );
    let mut row = |k: &str, v: String| {
        let _ = writeln!(t, "  {k:<18}{v}");
    };
    row(
        "arrived",
        match s.arrival_time_s {
            Some(at) => format!("yes, at {at:.1} s"),
            None => "no".into(),
        },
    );
    row(
        "min clearance",
        format!("{:.2} m to land", s.min_clearance_m),
    );
    row(
        "min separation",
        format!("{:.2} m between ships", s.min_separation_m),
    );
    row(
        "collisions",
        format!(
            "{} ship-steps on land, {} between ships",
            s.obstacle_collisions, s.ship_collisions
        ),
    );
    row(
        "formation error",
        format!(
            "{:.3} m from the normal shape at the end",
            s.final_formation_error_m
        ),
    );
    row("messages lost", lost(s, run));
    row("degraded", degraded(s));
    if let Some(r) = run.filter(|r| r.late_rows > 0) {
        row(
            "late rows",
            format!("{} (merged from the ships' records)", r.late_rows),
        );
    }
    row("files", files(out, written));
    t
}

/// How the run ended, in words: the networked run's own end, or what the summary says.
fn end(s: &Summary, run: Option<&RunFigures>) -> String {
    run.map_or_else(
        || {
            if s.settled {
                "settled".to_string()
            } else if s.all_stopped {
                "safe stop".into()
            } else {
                "max steps".into()
            }
        },
        |r| r.end.replace('_', " "),
    )
}

/// Messages dropped or missing on the links, and what the coordinator heard of a
/// networked run.
fn lost(s: &Summary, run: Option<&RunFigures>) -> String {
    let (dropped, missing) = s
        .links
        .iter()
        .fold((0, 0), |(d, m), l| (d + l.dropped_injected, m + l.missing));
    match run {
        Some(r) => format!(
            "{} injected, {} missing on the links; the coordinator heard {} of {} states live",
            dropped,
            missing,
            r.sent - r.lost.min(r.sent),
            r.sent
        ),
        None => format!("{dropped} injected, {missing} missing on the links"),
    }
}

/// The ships that spent time degraded, and how long, or `none`.
fn degraded(s: &Summary) -> String {
    let degraded: Vec<String> = (s.ships.iter())
        .filter(|sh| sh.degraded_s > 0.0)
        .map(|sh| format!("ship {} {:.1} s", sh.ship, sh.degraded_s))
        .collect();
    if degraded.is_empty() {
        "none".into()
    } else {
        degraded.join(", ")
    }
}

/// The output directory and the files in it: the records, then what was `written`.
fn files(out: &Path, written: &[PathBuf]) -> String {
    let mut files: Vec<String> = ["telemetry.csv", "events.jsonl", "summary.json"]
        .map(String::from)
        .to_vec();
    files.extend(
        written
            .iter()
            .filter_map(|p| p.file_name())
            .map(|f| f.to_string_lossy().to_string()),
    );
    format!("{}/ ({})", out.display(), files.join(", "))
}
