//! How far the run is, for the person watching: a progress bar when stderr is a terminal
//! (step, simulated time, ships alive, messages lost, ETA), a plain line every ten
//! seconds otherwise (or a JSON record with `--log-format json`). Lines for the user go
//! through [`Progress::say`], so that they print above the bar.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use shared::control::graph::ShipId;
use shared::protocol::telemetry::LinkSample;
use shoal_io::logging::{self, LogFormat};

/// Wall time between two plain progress lines.
const PLAIN_EVERY: Duration = Duration::from_secs(10);

pub struct Progress {
    bar: Option<ProgressBar>,
    /// Steps the run is expected to take (the leader's path and a margin), then
    /// `max_steps` once past it.
    expected: u64,
    max_steps: u64,
    ships: usize,
    lost: BTreeMap<(ShipId, ShipId), u64>,
    started: Option<(Instant, u64)>,
    last_line: Option<Instant>,
}

impl Progress {
    pub fn new(expected: u64, max_steps: u64, ships: usize) -> Self {
        let tty = std::io::stderr().is_terminal() && logging::format() == LogFormat::Text;
        let bar = tty.then(|| {
            let bar = ProgressBar::with_draw_target(
                Some(expected.min(max_steps)),
                ProgressDrawTarget::stderr_with_hz(10),
            );
            let style = ProgressStyle::with_template(
                "  step {pos:>7}/{len:7} [{bar:28.cyan/blue}] {msg}  ETA {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
            bar.set_style(style);
            bar
        });
        Self {
            bar,
            expected: expected.min(max_steps),
            max_steps,
            ships,
            lost: BTreeMap::new(),
            started: None,
            last_line: None,
        }
    }

    /// Tell the user a line, above the bar if there is one.
    pub fn say(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None => logging::say(line),
        }
    }

    /// A receiver's link counters: what it lost so far.
    pub fn links(&mut self, to: ShipId, sample: &LinkSample) {
        for l in &sample.links {
            self.lost.insert((l.from, to), l.dropped + l.missing);
        }
    }

    /// The run is at `step` (simulated time `t`), with `alive` ships.
    pub fn update(&mut self, step: u64, t: f64, alive: usize) {
        let now = Instant::now();
        let (t0, s0) = *self.started.get_or_insert((now, step));
        if step > self.expected {
            self.expected = self.max_steps;
            if let Some(bar) = &self.bar {
                bar.set_length(self.max_steps);
            }
        }
        let lost: u64 = self.lost.values().sum();
        let what = format!(
            "t {t:>6.1} s  ships alive {alive}/{}  lost {lost}",
            self.ships
        );
        if let Some(bar) = &self.bar {
            bar.set_position(step);
            bar.set_message(what);
            return;
        }
        if self
            .last_line
            .is_some_and(|at| now.duration_since(at) < PLAIN_EVERY)
        {
            return;
        }
        if self.last_line.is_none() {
            // The first line after the first interval, not at the start.
            self.last_line = Some(now);
            return;
        }
        self.last_line = Some(now);
        let rate = (step - s0) as f64 / now.duration_since(t0).as_secs_f64().max(1e-9);
        let eta = if rate > 0.0 {
            format!(
                ", about {:.0} s left",
                self.expected.saturating_sub(step) as f64 / rate
            )
        } else {
            String::new()
        };
        logging::say(&format!(
            "coordinator: step {step}/{} ({what}){eta}",
            self.expected
        ));
    }

    /// The run is over: take the bar away.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
