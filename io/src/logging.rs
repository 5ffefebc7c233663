//! Logging to stderr with `RUST_LOG` filters, as text for people or one JSON object per
//! line for machines (`--log-format json`), without the zenoh warnings this project's
//! configuration makes expected; and [`say`], for the lines a binary tells its user, which
//! follow the same format.

use std::fmt::Debug;
use std::str::FromStr;
use std::sync::OnceLock;

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFormat {
    /// Human-readable lines (in colour on a terminal).
    #[default]
    Text,
    /// One JSON object per line: `timestamp`, `level`, `target`, `fields` (with
    /// `message`).
    Json,
}

impl FromStr for LogFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "text" => Ok(Self::Text),
            "json" => Ok(Self::Json),
            other => Err(format!("unknown log format {other:?}: text or json")),
        }
    }
}

static FORMAT: OnceLock<LogFormat> = OnceLock::new();

/// The format chosen at [`init`] (text before it).
pub fn format() -> LogFormat {
    FORMAT.get().copied().unwrap_or_default()
}

/// Zenoh's warnings that every session of this project gives by design, as (target, start
/// of the message). They read like faults and are not; [`Expected`] drops them, and only
/// them: any other warning of the same targets, and every error, still shows.
pub const EXPECTED_ZENOH_WARNINGS: [(&str, &str); 2] = [
    // Gossip scouting is off in every session (`zconfig`: the fleet's endpoints are all
    // explicit, and gossip would make peers dial whoever they hear of); a peer says so at
    // start.
    ("zenoh::net::routing::hat::peer", "Gossip is disabled"),
    // A peer or router with `connect` endpoints opens with `scouting/delay` 0 (`zconfig`:
    // nothing to wait for at start), so its session does not wait for them to answer and
    // says so. An agent waits for its own mesh (and says what it waits for), the
    // coordinator for its ships.
    (
        "zenoh::net::runtime::orchestrator",
        "Scouting delay elapsed before start conditions are met",
    ),
];

/// A layer that drops the [`EXPECTED_ZENOH_WARNINGS`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Expected;

impl<S: Subscriber> Layer<S> for Expected {
    fn event_enabled(&self, event: &Event<'_>, _: Context<'_, S>) -> bool {
        let meta = event.metadata();
        let target = meta.target();
        let known = |(t, _): &&(&str, &str)| *t == target;
        if *meta.level() != Level::WARN || !EXPECTED_ZENOH_WARNINGS.iter().any(|w| known(&w)) {
            return true;
        }
        let mut message = Message(String::new());
        event.record(&mut message);
        !(EXPECTED_ZENOH_WARNINGS.iter())
            .filter(known)
            .any(|(_, start)| message.0.starts_with(start))
    }
}

/// The `message` field of an event.
struct Message(String);

impl Visit for Message {
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        }
    }

    fn record_debug(&mut self, field: &Field, value: &dyn Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

/// Log to stderr, filtered by `RUST_LOG` (else `default_filter`), without the
/// [`EXPECTED_ZENOH_WARNINGS`].
pub fn init(default_filter: &str, format: LogFormat) {
    let _ = FORMAT.set(format);
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    // What the binary tells its user is always shown.
    let filter = match "shoal::say=info".parse() {
        Ok(directive) => filter.add_directive(directive),
        Err(_) => filter,
    };
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .finish()
            .with(Expected)
            .init(),
        LogFormat::Json => builder
            .json()
            .with_current_span(false)
            .finish()
            .with(Expected)
            .init(),
    }
}

/// Tell the user one line: as it is on stderr, or as an `info` record of target
/// `shoal::say` in JSON (shown whatever `RUST_LOG` says; in text, `RUST_LOG` does not
/// filter these lines either).
pub fn say(line: &str) {
    match format() {
        LogFormat::Text => eprintln!("{line}"),
        LogFormat::Json => tracing::info!(target: "shoal::say", "{line}"),
    }
}

/// [`say`] with `format!` arguments.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::logging::say(&format!($($arg)*))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::sync::{Arc, Mutex};

    /// Keeps the message of every event that reaches it.
    #[derive(Clone, Default)]
    struct Kept(Arc<Mutex<Vec<String>>>);

    impl<S: Subscriber> Layer<S> for Kept {
        fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
            let mut m = Message(String::new());
            event.record(&mut m);
            self.0.lock().unwrap().push(m.0);
        }
    }

    #[test]
    fn only_the_expected_zenoh_warnings_are_dropped() {
        let kept = Kept::default();
        let subscriber = tracing_subscriber::registry()
            .with(kept.clone())
            .with(Expected);
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!(target: "zenoh::net::routing::hat::peer", "Gossip is disabled: cannot de-duplicate data traversing region gateways");
            tracing::warn!(target: "zenoh::net::runtime::orchestrator", "Scouting delay elapsed before start conditions are met.");
            tracing::warn!(target: "zenoh::net::runtime::orchestrator", "Unable to open listener tcp/127.0.0.1:7447: address in use");
            tracing::error!(target: "zenoh::net::routing::hat::peer", "Gossip is disabled, and an error");
            tracing::warn!(target: "agent::run", "Gossip is disabled (not zenoh's)");
        });
        assert_eq!(
            *kept.0.lock().unwrap(),
            vec![
                "Unable to open listener tcp/127.0.0.1:7447: address in use",
                "Gossip is disabled, and an error",
                "Gossip is disabled (not zenoh's)",
            ]
        );
    }

    #[test]
    fn log_formats_parse_and_unknown_ones_are_named() {
        assert_eq!("json".parse::<LogFormat>(), Ok(LogFormat::Json));
        assert_eq!("text".parse::<LogFormat>(), Ok(LogFormat::Text));
        assert!("xml".parse::<LogFormat>().unwrap_err().contains("\"xml\""));
    }
}
