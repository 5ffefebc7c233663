//! Session helpers every side needs alike: subscriptions whose callbacks only decode and
//! queue (so zenoh's receive threads never wait on the application), liveliness watches,
//! one-reply queries, and a close bounded in time.

use std::time::Duration;

use tokio::sync::mpsc::UnboundedSender;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

/// A zenoh call that failed, with what it was for.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {message}")]
pub struct ZenohError {
    pub what: String,
    pub message: String,
}

fn failed(what: impl Into<String>, e: impl std::fmt::Display) -> ZenohError {
    ZenohError {
        what: what.into(),
        message: e.to_string(),
    }
}

/// Open a session.
pub async fn open(config: zenoh::Config) -> Result<Session, ZenohError> {
    zenoh::open(config)
        .await
        .map_err(|e| failed("cannot open the zenoh session", e))
}

/// Subscribe to `key`: each sample is turned into a message by `decode` (`None` drops it)
/// and queued on `tx`.
pub async fn subscribe<T, F>(
    session: &Session,
    key: String,
    tx: UnboundedSender<T>,
    decode: F,
) -> Result<Subscriber<()>, ZenohError>
where
    T: Send + 'static,
    F: Fn(&Sample) -> Option<T> + Send + Sync + 'static,
{
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            if let Some(msg) = decode(&sample) {
                let _ = tx.send(msg);
            }
        })
        .await
        .map_err(|e| failed(format!("cannot subscribe to {key}"), e))
}

/// Watch the liveliness tokens matching `key` (those already declared included): `map`
/// gets each token's key and whether it appeared (`true`) or went away.
pub async fn watch_liveliness<T, F>(
    session: &Session,
    key: String,
    tx: UnboundedSender<T>,
    map: F,
) -> Result<Subscriber<()>, ZenohError>
where
    T: Send + 'static,
    F: Fn(&str, bool) -> Option<T> + Send + Sync + 'static,
{
    session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |sample| {
            let up = sample.kind() == SampleKind::Put;
            if let Some(msg) = map(sample.key_expr().as_str(), up) {
                let _ = tx.send(msg);
            }
        })
        .await
        .map_err(|e| failed(format!("cannot watch the liveliness of {key}"), e))
}

/// What a one-reply query got.
#[derive(Debug)]
pub enum Answer {
    /// The payload of the first reply.
    Reply(Vec<u8>),
    /// An error reply, as text.
    Refused(String),
    /// Nobody answered in time.
    Nobody,
}

/// Query `key` and take the first reply within `timeout`.
pub async fn ask(session: &Session, key: &str, timeout: Duration) -> Result<Answer, ZenohError> {
    let replies = session
        .get(key)
        .timeout(timeout)
        .await
        .map_err(|e| failed(format!("query on {key} failed"), e))?;
    Ok(match replies.recv_async().await {
        Ok(reply) => match reply.result() {
            Ok(sample) => Answer::Reply(sample.payload().to_bytes().into_owned()),
            Err(e) => Answer::Refused(e.payload().try_to_string().unwrap_or_default().into_owned()),
        },
        Err(_) => Answer::Nobody,
    })
}

/// Close a session, giving up after `within` (closing can hang on a dead peer).
pub async fn close(session: Session, within: Duration) {
    if tokio::time::timeout(within, session.close()).await.is_err() {
        tracing::warn!(
            "zenoh session did not close within {} ms; going on",
            within.as_millis()
        );
    }
}
