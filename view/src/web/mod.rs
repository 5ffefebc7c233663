//! The web view: one page (no build step, no CDN: its HTML, script and style are in the
//! binary) showing the fleet live during `run --serve`, or replaying a finished run's
//! `telemetry.mcap` with `view`. Endpoints: `/api/scenario` (the [`Overview`] and the
//! mode), `/api/map.png`, `/api/trails`, `/api/stream` (server-sent events, one fleet
//! frame per event at [`MAX_HZ`] at most whatever the fleet's step rate) and, in a replay,
//! `POST /api/control` (play, pause, speed, seek).

pub mod live;
pub mod replay;
pub mod trails;

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Duration;

use anyhow::{Context, Result};
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use tokio::sync::{mpsc, watch};

use crate::board::Frame;
use crate::overview::Overview;
use trails::Trails;

/// The most frames per second a page is sent.
pub const MAX_HZ: f64 = 20.0;

/// Where `--serve` listens when given without an address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";

/// A `--serve` address: `IP:PORT`, or `NAME:PORT` resolved now (a container's own name
/// in a compose file).
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    use std::net::ToSocketAddrs;
    if let Ok(a) = s.parse::<SocketAddr>() {
        return Ok(a);
    }
    let mut addrs = s
        .to_socket_addrs()
        .map_err(|e| format!("{s:?} is not an address like 127.0.0.1:8080 ({e})"))?;
    addrs
        .next()
        .ok_or_else(|| format!("{s:?} resolves to no address"))
}

const INDEX: &str = include_str!("../../assets/web/index.html");
const SCRIPT: &str = include_str!("../../assets/web/app.js");
const STYLE: &str = include_str!("../../assets/web/style.css");

/// What a frame on the wire adds to the board's [`Frame`].
#[derive(Debug, Serialize)]
pub struct WireFrame<'a> {
    #[serde(flatten)]
    pub frame: &'a Frame,
    /// Live: telemetry states the coordinator recorded per wall-clock second.
    pub heard_per_s: Option<f64>,
    /// The trails' epoch: a page refetches `/api/trails` when it changes.
    pub epoch: u64,
    pub replay: Option<ReplayInfo>,
    /// In the last frame of a live run: what this address serves next (`"replay"` with
    /// `--keep-serving`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub then: Option<&'static str>,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct ReplayInfo {
    pub playing: bool,
    pub speed: f64,
    /// Simulated time of the playhead and of the recording's end.
    pub at: f64,
    pub duration: f64,
}

/// A replay command from the page.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Control {
    pub play: Option<bool>,
    pub speed: Option<f64>,
    pub seek: Option<f64>,
}

/// What every handler reads.
pub struct Feed {
    scenario: String,
    map_png: Vec<u8>,
    frames: watch::Receiver<Arc<str>>,
    trails: Arc<Mutex<Trails>>,
    control: Option<mpsc::UnboundedSender<Control>>,
}

/// The `/api/scenario` document: the overview and whether this is live or a replay.
#[derive(Serialize)]
struct ScenarioDoc<'a> {
    #[serde(flatten)]
    overview: &'a Overview,
    mode: &'a str,
}

impl Feed {
    /// The page for `overview`; `frames` carries serialised [`WireFrame`]s ("" before
    /// the first); with `control`, a replay.
    pub fn new(
        overview: &Overview,
        map_png: Vec<u8>,
        frames: watch::Receiver<Arc<str>>,
        trails: Arc<Mutex<Trails>>,
        control: Option<mpsc::UnboundedSender<Control>>,
    ) -> Result<Self> {
        let mode = if control.is_some() { "replay" } else { "live" };
        let scenario = serde_json::to_string(&ScenarioDoc { overview, mode })?;
        Ok(Self {
            scenario,
            map_png,
            frames,
            trails,
            control,
        })
    }
}

/// The feed the server serves now: every request reads it afresh, so that a new one
/// (a finished run's replay after its live view) holds for every connection at once.
#[derive(Clone)]
struct Slot(Arc<RwLock<Arc<Feed>>>);

impl Slot {
    fn get(&self) -> Arc<Feed> {
        // A poisoned lock only means a writer panicked mid-swap; the Arc is whole.
        self.0.read().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// A running web server.
pub struct Server {
    pub addr: SocketAddr,
    slot: Slot,
    task: tokio::task::JoinHandle<()>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Server {
    /// Bind `addr` and serve `feed`.
    pub async fn start(addr: SocketAddr, feed: Feed) -> Result<Self> {
        let slot = Slot(Arc::new(RwLock::new(Arc::new(feed))));
        let app = Router::new()
            .route("/", get(index))
            .route(
                "/app.js",
                get(|| async { page(SCRIPT, "text/javascript; charset=utf-8") }),
            )
            .route(
                "/style.css",
                get(|| async { page(STYLE, "text/css; charset=utf-8") }),
            )
            .route("/api/scenario", get(scenario_doc))
            .route("/api/map.png", get(map))
            .route("/api/trails", get(trails_doc))
            .route("/api/stream", get(stream))
            .route("/api/control", post(control_cmd))
            .with_state(slot.clone());
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("--serve {addr}: cannot listen there"))?;
        let addr = listener.local_addr()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            let served = axum::serve(listener, app).with_graceful_shutdown(async {
                let _ = stopped.await;
            });
            if let Err(e) = served.await {
                tracing::warn!("web view: {e}");
            }
        });
        Ok(Self {
            addr,
            slot,
            task,
            stop: Some(stop),
        })
    }

    /// Serve `feed` from now on, at the same address and on the connections already open
    /// (the old feed's streams end when its frames' sender goes).
    pub fn swap(&self, feed: Feed) {
        *self.slot.0.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(feed);
    }

    /// Stop accepting; give open pages up to `grace` to take the last frame (their streams
    /// end once the frames' sender is gone).
    pub async fn stop(mut self, grace: Duration) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if tokio::time::timeout(grace, &mut self.task).await.is_err() {
            self.task.abort();
        }
    }
}

/// The page with what it shows first written into it (the scenario, the latest frame and
/// the trails), so that it is complete when its load event fires. A page that had to fetch
/// them first and only then open the stream showed "connecting" and no ships to anything
/// that looks at it once it has loaded (a screenshot, a DOM dump): the frames came a few
/// round trips after the load event.
async fn index(State(slot): State<Slot>) -> Response {
    let feed = slot.get();
    let frame = feed.frames.borrow().clone();
    let trails = {
        let t = feed.trails.lock().unwrap_or_else(|e| e.into_inner());
        serde_json::to_string(&*t).unwrap_or_else(|_| "null".into())
    };
    let html = INDEX.replace("<!--BOOT-->", &boot_script(&feed.scenario, &frame, &trails));
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        html,
    )
        .into_response()
}

/// `<script id="boot" type="application/json">` holding the scenario document, the frame
/// (`null` before the first) and the trails, all already JSON. Every `<` is written
/// `\u003c` (the same string to a JSON parser), so no name in it can end the element.
fn boot_script(scenario: &str, frame: &str, trails: &str) -> String {
    let frame = if frame.is_empty() { "null" } else { frame };
    let json = format!("{{\"scenario\":{scenario},\"frame\":{frame},\"trails\":{trails}}}");
    format!(
        "<script id=\"boot\" type=\"application/json\">{}</script>",
        json.replace('<', "\\u003c")
    )
}

fn page(body: &'static str, kind: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

async fn scenario_doc(State(slot): State<Slot>) -> Response {
    let feed = slot.get();
    (
        [(header::CONTENT_TYPE, "application/json")],
        feed.scenario.clone(),
    )
        .into_response()
}

async fn map(State(slot): State<Slot>) -> Response {
    let feed = slot.get();
    ([(header::CONTENT_TYPE, "image/png")], feed.map_png.clone()).into_response()
}

async fn trails_doc(State(slot): State<Slot>) -> Response {
    let feed = slot.get();
    // A poisoned lock only means a writer panicked mid-push; the trails are still points.
    let json = {
        let t = feed.trails.lock().unwrap_or_else(|e| e.into_inner());
        serde_json::to_string(&*t).unwrap_or_default()
    };
    ([(header::CONTENT_TYPE, "application/json")], json).into_response()
}

/// Every new frame, as it is published (a slow page skips frames rather than queueing
/// them); the stream ends after the last frame once the publisher is gone.
async fn stream(
    State(slot): State<Slot>,
) -> Sse<impl futures_util::Stream<Item = Result<Event, Infallible>>> {
    let feed = slot.get();
    let mut rx = feed.frames.clone();
    rx.mark_changed();
    let frames = futures_util::stream::unfold(rx, |mut rx| async move {
        rx.changed().await.ok()?;
        let data = rx.borrow_and_update().clone();
        Some((data, rx))
    });
    let events = futures_util::StreamExt::filter_map(frames, |data| async move {
        (!data.is_empty()).then(|| Ok(Event::default().event("frame").data(&*data)))
    });
    Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(5)))
}

async fn control_cmd(State(slot): State<Slot>, body: axum::body::Bytes) -> Response {
    let feed = slot.get();
    let Some(tx) = &feed.control else {
        return (
            StatusCode::NOT_FOUND,
            "a live run cannot be controlled: only a replay (coordinator view) can\n",
        )
            .into_response();
    };
    let c: Control = match serde_json::from_slice(&body) {
        Ok(c) => c,
        Err(e) => {
            let msg = format!("bad control {:?}: {e}; expected e.g. {{\"play\": true}}, {{\"speed\": 5}} or {{\"seek\": 120.5}}\n", String::from_utf8_lossy(&body));
            return (StatusCode::BAD_REQUEST, msg).into_response();
        }
    };
    if let Some(speed) = c
        .speed
        .filter(|v| !(v.is_finite() && (0.01..=1000.0).contains(v)))
    {
        return (
            StatusCode::BAD_REQUEST,
            format!("bad speed {speed}: between 0.01 and 1000\n"),
        )
            .into_response();
    }
    if let Some(seek) = c.seek.filter(|v| !(v.is_finite() && *v >= 0.0)) {
        return (
            StatusCode::BAD_REQUEST,
            format!("bad seek {seek}: a simulated time in seconds, at least 0\n"),
        )
            .into_response();
    }
    let _ = tx.send(c);
    (StatusCode::OK, Json(serde_json::json!({ "ok": true }))).into_response()
}

/// The frame as the page reads it.
pub fn encode(
    frame: &Frame,
    heard_per_s: Option<f64>,
    epoch: u64,
    replay: Option<ReplayInfo>,
) -> Arc<str> {
    let wire = WireFrame {
        frame,
        heard_per_s,
        epoch,
        replay,
        then: None,
    };
    serde_json::to_string(&wire).unwrap_or_default().into()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overview::MapInfo;
    use std::collections::BTreeMap;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    fn overview(name: &str) -> Overview {
        Overview {
            name: name.into(),
            dt: 0.1,
            map: MapInfo {
                width_m: 10.0,
                height_m: 10.0,
                cols: 10,
                rows: 10,
                resolution: 1.0,
                png: "/api/map.png".into(),
                geo: None,
            },
            leader: 1,
            ships: Vec::new(),
            normal: "S1".into(),
            safe: "S2".into(),
            shapes: BTreeMap::new(),
            adjacency: Vec::new(),
            path: Vec::new(),
            goal: [9.0, 9.0],
        }
    }

    async fn serve(name: &str, first: &str) -> (Server, watch::Sender<Arc<str>>) {
        let (tx, rx) = watch::channel::<Arc<str>>(Arc::from(first));
        let trails = Arc::new(Mutex::new(Trails::new(10.0, 10.0)));
        let addr = SocketAddr::from(([127, 0, 0, 1], 0));
        let feed = Feed::new(&overview(name), Vec::new(), rx, trails, None).unwrap();
        let server = Server::start(addr, feed).await.expect("serves");
        (server, tx)
    }

    /// What `GET path` answers within `wait` (the headers and as much body as came).
    async fn get(addr: SocketAddr, path: &str, wait: Duration) -> String {
        let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
        let req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
        s.write_all(req.as_bytes()).await.unwrap();
        let mut got = Vec::new();
        let _ = tokio::time::timeout(wait, s.read_to_end(&mut got)).await;
        String::from_utf8_lossy(&got).into_owned()
    }

    #[tokio::test]
    async fn the_page_is_served_with_the_latest_frame_and_the_trails_in_it() {
        let (server, tx) = serve("bay", "").await;
        let before = get(server.addr, "/", Duration::from_secs(5)).await;
        assert!(before.contains(r#""frame":null"#), "{before}");
        tx.send_replace(Arc::from(r#"{"step":7}"#));
        let page = get(server.addr, "/", Duration::from_secs(5)).await;
        assert!(page.contains(r#"<script id="boot" type="application/json">"#));
        assert!(page.contains(r#""frame":{"step":7}"#), "{page}");
        assert!(page.contains(r#""trails":{"epoch":0"#), "{page}");
        assert!(page.contains(r#""name":"bay""#), "{page}");
        assert!(page.contains(r#"<img id="land" src="/api/map.png""#));
        server.stop(Duration::from_secs(1)).await;
    }

    #[test]
    fn a_name_in_the_boot_script_cannot_end_it() {
        let scenario = serde_json::to_string(&ScenarioDoc {
            overview: &overview("</script><script>alert(1)</script>"),
            mode: "live",
        })
        .unwrap();
        let html = boot_script(&scenario, "", "null");
        let inner = html
            .strip_prefix(r#"<script id="boot" type="application/json">"#)
            .and_then(|s| s.strip_suffix("</script>"))
            .expect("one element");
        assert!(!inner.contains('<'), "{inner}");
        let v: serde_json::Value = serde_json::from_str(inner).expect("JSON");
        assert_eq!(v["scenario"]["name"], "</script><script>alert(1)</script>");
        assert!(v["frame"].is_null());
    }

    #[tokio::test]
    async fn a_swapped_feed_is_served_at_the_same_address() {
        let (server, tx) = serve("bay", r#"{"step":3}"#).await;
        let live = get(server.addr, "/api/scenario", Duration::from_secs(5)).await;
        assert!(live.contains(r#""mode":"live""#), "{live}");
        // The live run ends: its frames' sender goes; a replay takes the address over.
        drop(tx);
        let (ctl, _ctl_rx) = mpsc::unbounded_channel();
        let (_replay_tx, rx) = watch::channel::<Arc<str>>(Arc::from(r#"{"step":0}"#));
        let trails = Arc::new(Mutex::new(Trails::new(10.0, 10.0)));
        server.swap(Feed::new(&overview("bay"), Vec::new(), rx, trails, Some(ctl)).unwrap());
        let replay = get(server.addr, "/api/scenario", Duration::from_secs(5)).await;
        assert!(replay.contains(r#""mode":"replay""#), "{replay}");
        let page = get(server.addr, "/", Duration::from_secs(5)).await;
        assert!(page.contains(r#""frame":{"step":0}"#), "{page}");
        let stream = get(server.addr, "/api/stream", Duration::from_millis(800)).await;
        assert!(stream.contains(r#"data: {"step":0}"#), "{stream}");
        server.stop(Duration::from_secs(1)).await;
    }

    #[tokio::test]
    async fn a_stream_opened_after_the_last_frame_gets_it_at_once() {
        // A paused or finished replay publishes nothing new: a page opened then still
        // gets the frame the others have.
        let (server, _tx) = serve("bay", r#"{"step":9}"#).await;
        let got = get(server.addr, "/api/stream", Duration::from_millis(1500)).await;
        assert!(got.contains("event: frame"), "{got}");
        assert!(got.contains(r#"data: {"step":9}"#), "{got}");
        server.stop(Duration::from_secs(1)).await;
    }
}
