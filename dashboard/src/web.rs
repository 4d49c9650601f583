//! The live web page: a small HTTP server for the page and its embedded assets, and a WebSocket
//! (`/live`, `/live?instance=N` for one of several vehicles) on which each viewer gets the layout,
//! the alarm log and the last minute of ticks, then every tick as it closes; and `/vehicles.json`,
//! every instance's state at its last tick, for the page's overview of a swarm.
//!
//! The feed serialises a tick once and hands it to a bounded broadcast queue; it never waits for
//! a viewer. A viewer that falls more than the queue behind skips the ticks it missed (the page
//! sees the gap in `seq`); one whose socket takes more than [`STALL`] to accept a tick is dropped.
//! Only GET of the page's own paths is served, from loopback unless told otherwise.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::broadcast;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::handshake::derive_accept_key;
use tokio_tungstenite::tungstenite::protocol::{Role, WebSocketConfig};
use tokio_tungstenite::tungstenite::{Message, Utf8Bytes};
use wire::Alarm;

use crate::feed::{AlarmRecord, Tick};
use crate::layout::{ChannelView, Layout, PANELS};

/// Ticks a viewer may fall behind before it skips (about 4 s at 30 a second).
const QUEUE: usize = 128;
/// How long a viewer's socket may take to accept one tick before the viewer is dropped.
pub const STALL: Duration = Duration::from_secs(2);
/// The largest request head read, bytes.
const MAX_HEAD: usize = 8192;
/// How long a client may take to send its request head.
pub(crate) const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// Alarms the log keeps.
const MAX_ALARMS: usize = 1000;

/// The page and its assets, embedded in the binary.
const ASSETS: [(&str, &str, &str); 6] = [
    (
        "/",
        "text/html; charset=utf-8",
        include_str!("../assets/index.html"),
    ),
    (
        "/dashboard.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/dashboard.js"),
    ),
    (
        "/dashboard.css",
        "text/css; charset=utf-8",
        include_str!("../assets/dashboard.css"),
    ),
    (
        "/vendor/uplot/uPlot.iife.min.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/vendor/uplot/uPlot.iife.min.js"),
    ),
    (
        "/vendor/uplot/uPlot.min.css",
        "text/css; charset=utf-8",
        include_str!("../assets/vendor/uplot/uPlot.min.css"),
    ),
    (
        "/vendor/uplot/LICENSE",
        "text/plain; charset=utf-8",
        include_str!("../assets/vendor/uplot/LICENSE"),
    ),
];

/// What the viewers share: the broadcast queue, the history and the alarm log.
pub struct Hub {
    sender: broadcast::Sender<Utf8Bytes>,
    state: Mutex<HubState>,
    /// Viewers connected now.
    pub viewers: AtomicUsize,
    /// Viewers dropped for a stalled socket.
    pub dropped: AtomicUsize,
    max_viewers: usize,
}

struct HubState {
    hello: Hello,
    history: VecDeque<(f64, Utf8Bytes)>,
    history_s: f64,
    seq: u64,
    vehicle: VehicleView,
}

/// One instance in the overview: its state at its last tick.
#[derive(Debug, Clone, Serialize)]
struct VehicleView {
    instance: u32,
    liveness: crate::feed::Liveness,
    frames: u64,
    lost: u64,
    standing: Vec<&'static str>,
    silent_s: f64,
}

#[derive(Serialize)]
struct Hello {
    #[serde(rename = "type")]
    kind: &'static str,
    /// The last tick its alarm log includes: the history's ticks up to it carry no new events.
    seq: u64,
    instance: u32,
    history_s: f64,
    tick_ms: f64,
    panels: [&'static str; 5],
    channels: Vec<ChannelView>,
    alarms: VecDeque<AlarmRecord>,
}

#[derive(Serialize)]
struct TickMessage<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    seq: u64,
    restart: bool,
    t0: Option<f64>,
    t1: Option<f64>,
    samples: u32,
    lo: Vec<f64>,
    hi: Vec<f64>,
    last: Vec<f64>,
    alarms: Vec<&'static str>,
    standing: Vec<&'static str>,
    frame: Option<u32>,
    status: Option<String>,
    counts: crate::feed::Counts,
    compute_us: [f64; 2],
    round_trip_us: [f64; 2],
    liveness: crate::feed::Liveness,
    silent_s: f64,
    events: Vec<EventView<'a>>,
}

#[derive(Serialize)]
struct EventView<'a> {
    class: &'a str,
    raised: bool,
    t: f64,
    frame: u32,
    why: String,
}

impl Hub {
    /// A hub of `layout`, keeping `history_s` of physics time for new viewers.
    pub fn new(layout: &Layout, history_s: f64, tick: Duration, max_viewers: usize) -> Arc<Hub> {
        let (sender, _) = broadcast::channel(QUEUE);
        Arc::new(Hub {
            sender,
            state: Mutex::new(HubState {
                hello: Hello {
                    kind: "hello",
                    seq: 0,
                    instance: layout.instance,
                    history_s,
                    tick_ms: tick.as_secs_f64() * 1e3,
                    panels: PANELS,
                    channels: layout.channels.clone(),
                    alarms: VecDeque::new(),
                },
                history: VecDeque::new(),
                history_s,
                seq: 0,
                vehicle: VehicleView {
                    instance: layout.instance,
                    liveness: crate::feed::Liveness::Waiting,
                    frames: 0,
                    lost: 0,
                    standing: Vec::new(),
                    silent_s: 0.0,
                },
            }),
            viewers: AtomicUsize::new(0),
            dropped: AtomicUsize::new(0),
            max_viewers,
        })
    }

    /// Serialises `tick` once, keeps it in the history and queues it for every viewer.
    pub fn tick(&self, tick: &Tick) {
        let mut state = self.state.lock().expect("no panic holds the hub");
        for e in &tick.events {
            let class = class_of(e.alarm);
            let t = e.time_us as f64 * 1e-6;
            let log = &mut state.hello.alarms;
            if e.raised == 1 {
                if log.len() == MAX_ALARMS {
                    log.pop_front();
                }
                log.push_back(AlarmRecord {
                    class,
                    raised_s: t,
                    cleared_s: None,
                    frame: e.frame_count,
                    why: e.evidence(),
                });
            } else if let Some(open) = log
                .iter_mut()
                .rev()
                .find(|a| a.class == class && a.cleared_s.is_none())
            {
                open.cleared_s = Some(t);
            }
        }
        state.seq += 1;
        state.hello.seq = state.seq;
        let channels = &state.hello.channels;
        let pick = |f: fn(&crate::buckets::Span) -> f64| -> Vec<f64> {
            channels
                .iter()
                .map(|c| {
                    tick.bucket
                        .as_ref()
                        .map_or(f64::NAN, |b| f(&b.spans[c.index]))
                })
                .collect()
        };
        let message = TickMessage {
            kind: "tick",
            seq: state.seq,
            restart: tick.restart,
            t0: tick.bucket.map(|b| b.first_us as f64 * 1e-6),
            t1: tick.bucket.map(|b| b.last_us as f64 * 1e-6),
            samples: tick.bucket.map_or(0, |b| b.samples),
            lo: pick(|s| s.min),
            hi: pick(|s| s.max),
            last: pick(|s| s.last),
            alarms: names(tick.alarms),
            standing: tick.latest.map_or(Vec::new(), |r| names(r.alarms)),
            frame: tick.latest.map(|r| r.frame_count),
            status: tick.latest.map(|r| r.status_text()),
            counts: tick.counts,
            compute_us: tick.compute_us,
            round_trip_us: tick.round_trip_us,
            liveness: tick.liveness,
            silent_s: tick.silent_s,
            events: tick
                .events
                .iter()
                .map(|e| EventView {
                    class: class_of(e.alarm),
                    raised: e.raised == 1,
                    t: e.time_us as f64 * 1e-6,
                    frame: e.frame_count,
                    why: e.evidence(),
                })
                .collect(),
        };
        state.vehicle = VehicleView {
            instance: state.hello.instance,
            liveness: tick.liveness,
            frames: tick.counts.frames,
            lost: tick.counts.lost,
            standing: message.standing.clone(),
            silent_s: tick.silent_s,
        };
        let text: Utf8Bytes = serde_json::to_string(&message)
            .expect("a tick serialises")
            .into();
        if tick.restart {
            state.history.clear();
        }
        if let Some(t1) = message.t1 {
            let keep = state.history_s;
            state.history.push_back((t1, text.clone()));
            while state.history.front().is_some_and(|(t, _)| *t < t1 - keep) {
                state.history.pop_front();
            }
        }
        drop(state);
        // no viewer is no error
        let _ = self.sender.send(text);
    }

    /// The hello and the history, for a viewer that just connected.
    fn greeting(&self) -> (Utf8Bytes, Vec<Utf8Bytes>) {
        let state = self.state.lock().expect("no panic holds the hub");
        let hello = serde_json::to_string(&state.hello).expect("a hello serialises");
        let history = state.history.iter().map(|(_, m)| m.clone()).collect();
        (hello.into(), history)
    }
}

/// Every instance's state at its last tick, as `/vehicles.json` serves it.
fn overview(hubs: &[Arc<Hub>]) -> String {
    let vehicles: Vec<VehicleView> = hubs
        .iter()
        .map(|h| {
            h.state
                .lock()
                .expect("no panic holds the hub")
                .vehicle
                .clone()
        })
        .collect();
    serde_json::to_string(&vehicles).expect("the overview serialises")
}

/// The hub of the instance `query` names (`instance=N`; none: the first), if it is shown.
fn hub_of<'a>(hubs: &'a [Arc<Hub>], query: Option<&str>) -> Option<&'a Arc<Hub>> {
    let asked = query
        .into_iter()
        .flat_map(|q| q.split('&'))
        .find_map(|pair| pair.strip_prefix("instance="));
    match asked {
        None => hubs.first(),
        Some(n) => hubs.iter().find(|h| {
            n.parse()
                == Ok(h
                    .state
                    .lock()
                    .expect("no panic holds the hub")
                    .hello
                    .instance)
        }),
    }
}

/// The class names of `alarms`' bits.
fn names(alarms: u64) -> Vec<&'static str> {
    Alarm::in_bits(alarms).map(Alarm::name).collect()
}

/// The class an event's bit names.
fn class_of(alarm: u64) -> &'static str {
    Alarm::in_bits(alarm).next().map_or("unknown", Alarm::name)
}

/// Binds the page's server of `hubs` (one per instance shown) to `addr`; returns the bound
/// address and the task that serves.
pub async fn bind(
    addr: SocketAddr,
    hubs: Vec<Arc<Hub>>,
) -> std::io::Result<(SocketAddr, impl Future<Output = ()>)> {
    let hubs: Arc<[Arc<Hub>]> = hubs.into();
    let listener = TcpListener::bind(addr).await?;
    let bound = listener.local_addr()?;
    let serve = async move {
        loop {
            match listener.accept().await {
                Ok((stream, _)) => {
                    let _ = stream.set_nodelay(true);
                    tokio::spawn(connection(stream, Arc::clone(&hubs)));
                }
                Err(e) => {
                    tracing::warn!("the dashboard cannot accept a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        }
    };
    Ok((bound, serve))
}

/// One request: a page asset, the overview, or the live socket.
async fn connection(mut stream: TcpStream, hubs: Arc<[Arc<Hub>]>) {
    let Ok(Ok(head)) = tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut stream)).await else {
        return;
    };
    let mut headers = [httparse::EMPTY_HEADER; 32];
    let mut request = httparse::Request::new(&mut headers);
    let Ok(httparse::Status::Complete(_)) = request.parse(&head) else {
        let _ = respond(
            &mut stream,
            "400 Bad Request",
            "text/plain",
            b"bad request\n",
        )
        .await;
        return;
    };
    let header = |name: &str| {
        request
            .headers
            .iter()
            .find(|h| h.name.eq_ignore_ascii_case(name))
            .and_then(|h| std::str::from_utf8(h.value).ok())
    };
    let target = request.path.unwrap_or("/");
    let (path, query) = match target.split_once('?') {
        Some((path, query)) => (path, Some(query)),
        None => (target, None),
    };
    if request.method != Some("GET") {
        let _ = respond(
            &mut stream,
            "405 Method Not Allowed",
            "text/plain",
            b"only GET\n",
        )
        .await;
        return;
    }
    if path == "/vehicles.json" {
        let body = overview(&hubs);
        let _ = respond(&mut stream, "200 OK", "application/json", body.as_bytes()).await;
        return;
    }
    if path == "/live" {
        let Some(hub) = hub_of(&hubs, query).cloned() else {
            let _ = respond(
                &mut stream,
                "404 Not Found",
                "text/plain",
                b"no such instance here\n",
            )
            .await;
            return;
        };
        let upgrade = header("upgrade").is_some_and(|u| u.eq_ignore_ascii_case("websocket"));
        let key = header("sec-websocket-key");
        // a page of another site must not read the residuals through the user's browser
        let same_origin = match (header("origin"), header("host")) {
            (Some(origin), Some(host)) => origin.split("://").nth(1) == Some(host),
            (None, _) => true,
            _ => false,
        };
        match (upgrade, key, same_origin) {
            (true, Some(key), true) => {
                let accept = derive_accept_key(key.as_bytes());
                live(stream, hub, accept).await;
            }
            (_, _, false) => {
                let _ = respond(
                    &mut stream,
                    "403 Forbidden",
                    "text/plain",
                    b"cross-origin\n",
                )
                .await;
            }
            _ => {
                let _ = respond(
                    &mut stream,
                    "400 Bad Request",
                    "text/plain",
                    b"a WebSocket\n",
                )
                .await;
            }
        }
        return;
    }
    let asset = if path == "/index.html" { "/" } else { path };
    match ASSETS.iter().find(|(p, _, _)| *p == asset) {
        Some((_, kind, body)) => {
            let _ = respond(&mut stream, "200 OK", kind, body.as_bytes()).await;
        }
        None => {
            let _ = respond(&mut stream, "404 Not Found", "text/plain", b"not found\n").await;
        }
    }
}

/// Reads up to the end of the request head.
pub(crate) async fn read_head(stream: &mut TcpStream) -> std::io::Result<Vec<u8>> {
    let mut head = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        if head.len() > MAX_HEAD {
            return Err(std::io::Error::other("request head too large"));
        }
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        head.extend_from_slice(&chunk[..n]);
    }
    Ok(head)
}

async fn respond(
    stream: &mut TcpStream,
    status: &str,
    kind: &str,
    body: &[u8],
) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-cache\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).await?;
    stream.write_all(body).await?;
    stream.shutdown().await
}

/// A viewer's socket: the greeting, then every tick until it closes, stalls or the hub ends.
async fn live(mut stream: TcpStream, hub: Arc<Hub>, accept: String) {
    if hub.viewers.load(Ordering::Relaxed) >= hub.max_viewers {
        let _ = respond(
            &mut stream,
            "503 Service Unavailable",
            "text/plain",
            b"too many viewers\n",
        )
        .await;
        return;
    }
    let head = format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: {accept}\r\n\r\n"
    );
    if stream.write_all(head.as_bytes()).await.is_err() {
        return;
    }
    // subscribe before the greeting is taken, so that no tick falls between them
    let mut ticks = hub.sender.subscribe();
    let (hello, history) = hub.greeting();
    let config = WebSocketConfig::default()
        .max_message_size(Some(64 << 10))
        .write_buffer_size(0);
    let socket = WebSocketStream::from_raw_socket(stream, Role::Server, Some(config)).await;
    let (mut to_viewer, mut from_viewer) = socket.split();
    hub.viewers.fetch_add(1, Ordering::Relaxed);
    let send = async |to_viewer: &mut futures_util::stream::SplitSink<_, Message>, text| {
        matches!(
            tokio::time::timeout(STALL, to_viewer.send(Message::Text(text))).await,
            Ok(Ok(()))
        )
    };
    let mut open = send(&mut to_viewer, hello).await;
    for text in history {
        if !open {
            break;
        }
        open = send(&mut to_viewer, text).await;
    }
    while open {
        tokio::select! {
            tick = ticks.recv() => match tick {
                Ok(text) => {
                    open = send(&mut to_viewer, text).await;
                    if !open {
                        hub.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => open = false,
            },
            incoming = from_viewer.next() => {
                open = matches!(incoming, Some(Ok(m)) if !m.is_close());
            }
        }
    }
    hub.viewers.fetch_sub(1, Ordering::Relaxed);
}
