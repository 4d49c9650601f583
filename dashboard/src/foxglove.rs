//! Foxglove: the residuals, measurements, estimates, status and alarm events of each frame as
//! JSON messages on five channels, and the gaps (frames this dashboard never received, so that
//! a recording says where it has holes) on a sixth, with JSON schemas naming every field with its
//! unit (and every code with its name) so that the Plot panel finds them, and the same four frame
//! channels thinned under `thin/` for slow links. The channels go live to any number of Foxglove app
//! clients through the Foxglove WebSocket protocol (`foxglove.sdk.v1`, and `foxglove.websocket.v1`
//! through [`crate::subprotocol`]), with the server's time broadcast, and into an MCAP file
//! (LZ4-compressed chunks) that Foxglove and PlotJuggler open. Messages are stamped by the
//! physics clock or the wall clock ([`Clock`]). A message is encoded only when a client
//! subscribes or a file records.

use std::fs::File;
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::SystemTime;

use foxglove::websocket::Capability;
use foxglove::{
    Context, McapCompression, McapWriteOptions, McapWriterHandle, PartialMetadata, RawChannel,
    Schema, WebSocketServerHandle,
};
use observer::output::Output;
use observer::state::State;
use serde_json::{Map, Value, json};
use std::fmt::Write as _;
use wire::{Alarm, AlarmEvent, Gap, RejectReason, Residual, Status};

use crate::DashboardError;
use crate::json::fields;
use crate::layout::Layout;

/// Physics time between two broadcasts of the server's time, us.
const TIME_EVERY_US: u64 = 20_000;

/// Which clock stamps the messages (their log time, and the server's time).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// The frame's physics time, from SITL's start (a recording replays the same each time; a
    /// live timeline sits near 1970).
    #[default]
    Physics,
    /// The wall clock when the dashboard received the message (a live timeline at today's date).
    Wall,
}

impl std::str::FromStr for Clock {
    type Err = String;

    fn from_str(s: &str) -> Result<Clock, String> {
        match s {
            "physics" => Ok(Clock::Physics),
            "wall" => Ok(Clock::Wall),
            other => Err(format!("{other:?} is not a clock: physics or wall")),
        }
    }
}

/// How the channels are served and recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Serving {
    /// The clock that stamps the messages.
    pub clock: Clock,
    /// Messages a second on the thinned channels (each the latest frame when one is due).
    pub thin_hz: f64,
}

/// The four channels of a frame, at one rate.
struct FrameChannels {
    residual: Arc<RawChannel>,
    measurement: Arc<RawChannel>,
    estimate: Arc<RawChannel>,
    status: Arc<RawChannel>,
}

/// The channels of one instance, and where they go.
pub struct Foxglove {
    _context: Arc<Context>,
    server: Option<Arc<WebSocketServerHandle>>,
    door: Option<(SocketAddr, tokio::task::JoinHandle<()>)>,
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
}

/// One instance's channels of a [`Foxglove`]: what its feed logs each residual, event and gap
/// on (from the feed's own thread).
pub struct VehicleChannels {
    full: FrameChannels,
    thin: FrameChannels,
    alarms: Arc<RawChannel>,
    gaps: Arc<RawChannel>,
    /// The server whose time this instance's frames keep (the first instance's), if one runs.
    clock: Option<Arc<WebSocketServerHandle>>,
    serving: Serving,
    /// Physics time of the next thinned message and of the next time broadcast, us.
    next_thin_us: u64,
    next_time_us: u64,
    text: String,
}

/// A JSON schema of an object with `properties`.
fn schema(title: &str, properties: Map<String, Value>) -> Schema {
    let schema = json!({"title": title, "type": "object", "properties": properties});
    Schema::new(
        title,
        "jsonschema",
        serde_json::to_vec(&schema).expect("a schema"),
    )
}

/// A schema's property: a JSON type and what it holds.
fn property(kind: &str, description: String) -> Value {
    json!({"type": kind, "description": description})
}

/// An integer code's property: its values and, in the description, their names.
fn code(what: &str, names: impl Iterator<Item = (u32, &'static str)>) -> Value {
    let (values, named): (Vec<u32>, Vec<String>) =
        names.map(|(v, name)| (v, format!("{v} {name}"))).unzip();
    json!({"type": "integer", "enum": values, "description": format!("{what}: {}", named.join(", "))})
}

/// The properties every frame message starts with.
fn frame_head() -> Map<String, Value> {
    let mut p = Map::new();
    p.insert(
        "time_s".into(),
        property("number", "the frame's physics time, s".into()),
    );
    p.insert(
        "instance".into(),
        property("integer", "the SITL instance".into()),
    );
    p.insert(
        "frame".into(),
        property("integer", "SITL's frame count".into()),
    );
    p
}

/// `head` and one number per channel, each described by `describe(name, unit)`.
fn with_channels<'a>(
    mut head: Map<String, Value>,
    channels: impl Iterator<Item = (&'a str, &'a str)>,
    describe: impl Fn(&str, &str) -> String,
) -> Map<String, Value> {
    for (name, unit) in channels {
        head.insert(name.to_owned(), property("number", describe(name, unit)));
    }
    head
}

/// The status message's properties.
fn status_properties() -> Map<String, Value> {
    let mut p = frame_head();
    p.insert(
        "status".into(),
        code(
            "what the service did with the frame",
            Status::ALL.iter().map(|s| (*s as u32, s.name())),
        ),
    );
    p.insert(
        "reason".into(),
        code(
            "why a frame was refused or was unusual",
            RejectReason::ALL.iter().map(|r| (*r as u32, r.name())),
        ),
    );
    p.insert(
        "alarms".into(),
        property(
            "integer",
            format!("the standing alarms, one bit each: {}", alarm_bits()),
        ),
    );
    p.insert(
        "compute_us".into(),
        property("number", "the service's compute time, us".into()),
    );
    p.insert(
        "round_trip_us".into(),
        property(
            "number",
            "SITL's round trip of an earlier publish, as its shim reported it with this frame, us (0: none)".into(),
        ),
    );
    for class in Alarm::ALL {
        p.insert(
            class.name().into(),
            code(
                &format!("whether the {class} alarm stands"),
                [(0, "clear"), (1, "raised")].into_iter(),
            ),
        );
    }
    p
}

/// The alarm event's properties.
fn event_properties() -> Map<String, Value> {
    let mut p = Map::new();
    p.insert(
        "time_s".into(),
        property("number", "the event's physics time, s".into()),
    );
    p.insert(
        "instance".into(),
        property("integer", "the SITL instance".into()),
    );
    p.insert(
        "frame".into(),
        property("integer", "SITL's frame count at the event".into()),
    );
    p.insert(
        "raised".into(),
        code(
            "what the event does",
            [(0, "cleared"), (1, "raised")].into_iter(),
        ),
    );
    p.insert(
        "alarm".into(),
        property("integer", format!("the class's bit: {}", alarm_bits())),
    );
    p.insert(
        "class".into(),
        property("string", "the class's name".into()),
    );
    p.insert(
        "alarms".into(),
        property(
            "integer",
            "the alarms standing after it, one bit each".into(),
        ),
    );
    p.insert(
        "standing".into(),
        property(
            "string",
            "the alarms standing after it, by name (gps+baro; - for none)".into(),
        ),
    );
    p.insert(
        "candidates".into(),
        property(
            "integer",
            "for an unexplained alarm raised beside another, the bits of the classes it could not tell apart".into(),
        ),
    );
    p.insert(
        "why".into(),
        property(
            "string",
            "the test that opened the raise, its residual, statistic and threshold (onset of accel_z at 24.17 (threshold 4.00)), and the candidates".into(),
        ),
    );
    p
}

/// The gap message's properties.
fn gap_properties() -> Map<String, Value> {
    let mut p = Map::new();
    for (name, kind, what) in [
        ("instance", "integer", "the SITL instance"),
        (
            "after_frame",
            "integer",
            "the last frame seen before the gap",
        ),
        ("before_frame", "integer", "the first frame seen after it"),
        (
            "frames",
            "integer",
            "frames whose residuals this recording lacks",
        ),
        (
            "from_s",
            "number",
            "physics time of the frame before the gap, s",
        ),
        ("to_s", "number", "physics time of the frame after it, s"),
    ] {
        p.insert(name.into(), property(kind, what.into()));
    }
    p
}

/// Each alarm class with its bit: `1 gps, 2 baro, ...`.
fn alarm_bits() -> String {
    Alarm::ALL
        .iter()
        .map(|a| format!("{} {}", a.bit(), a.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

impl Foxglove {
    /// The channels of each of `layouts`' instances (`/sitl/N/...`), served to Foxglove clients
    /// on `server` and recorded to a new MCAP file `mcap`, each when given; and each instance's
    /// channels to log on, in `layouts`' order (the first keeps the server's time).
    pub fn start(
        layouts: &[Layout],
        server: Option<(SocketAddr, &tokio::runtime::Handle)>,
        mcap: Option<&Path>,
        serving: Serving,
    ) -> Result<(Foxglove, Vec<VehicleChannels>), DashboardError> {
        let context = Context::new();
        let channels = layouts
            .iter()
            .map(|layout| Self::channels(&context, layout, serving))
            .collect::<Result<Vec<_>, _>>()?;
        let shown = layouts
            .iter()
            .map(|l| l.instance.to_string())
            .collect::<Vec<_>>()
            .join(",");
        let (server, door) = match server {
            Some((addr, runtime)) => {
                let bind = |e: std::io::Error| DashboardError::Bind {
                    what: "Foxglove WebSocket server",
                    addr,
                    reason: e.to_string(),
                };
                let listener = runtime
                    .block_on(tokio::net::TcpListener::bind(addr))
                    .map_err(bind)?;
                let public = listener.local_addr().map_err(bind)?;
                // the crate's server on a loopback port of its own, behind the door
                let inner = context
                    .websocket_server()
                    .name(format!("sitl-observer instance(s) {shown}"))
                    .capabilities([Capability::Time])
                    .bind("127.0.0.1", 0)
                    .tokio_runtime(runtime)
                    .start_blocking()
                    .map_err(|e| DashboardError::Bind {
                        what: "Foxglove WebSocket server",
                        addr,
                        reason: e.to_string(),
                    })?;
                let to = SocketAddr::from(([127, 0, 0, 1], inner.port()));
                let door = runtime.spawn(crate::subprotocol::serve(listener, to));
                (Some(inner), Some((public, door)))
            }
            None => (None, None),
        };
        let mcap = match mcap {
            Some(path) => Some(
                context
                    .mcap_writer_with_options(
                        McapWriteOptions::new().compression(Some(McapCompression::Lz4)),
                    )
                    // a recording keeps every frame: the thinned twins are for live links
                    .channel_filter_fn(|channel| !channel.topic().contains("/thin/"))
                    .create_new_buffered_file(path)
                    .map_err(|e| DashboardError::Mcap {
                        path: path.to_owned(),
                        reason: e.to_string(),
                    })?,
            ),
            None => None,
        };
        let server = server.map(Arc::new);
        let mut channels = channels;
        if let Some(first) = channels.first_mut() {
            first.clock = server.clone();
        }
        let foxglove = Foxglove {
            _context: context,
            server,
            door,
            mcap,
        };
        Ok((foxglove, channels))
    }

    /// The channels of `layout`'s instance in `context`.
    fn channels(
        context: &Arc<Context>,
        layout: &Layout,
        serving: Serving,
    ) -> Result<VehicleChannels, DashboardError> {
        let base = format!("/sitl/{}", layout.instance);
        let channel = |topic: &str, schema: Schema| {
            context
                .channel_builder(format!("{base}/{topic}"))
                .message_encoding("json")
                .schema(schema)
                .build_raw()
                .map_err(|e| DashboardError::Foxglove(e.to_string()))
        };
        let measured = || layout.channels.iter().map(|c| (c.name, c.unit));
        let states = || State::ALL.iter().map(|s| (s.name(), s.unit()));
        let frame_channels = |prefix: &str| -> Result<FrameChannels, DashboardError> {
            Ok(FrameChannels {
                residual: channel(
                    &format!("{prefix}residual"),
                    schema(
                        "sitl_observer.Residual",
                        with_channels(frame_head(), measured(), |name, unit| {
                            format!(
                                "what the model expected {name} to read, minus what it read, {unit}"
                            )
                        }),
                    ),
                )?,
                measurement: channel(
                    &format!("{prefix}measurement"),
                    schema(
                        "sitl_observer.Measurement",
                        with_channels(frame_head(), measured(), |name, unit| {
                            format!("{name} as the autopilot read it, {unit}")
                        }),
                    ),
                )?,
                estimate: channel(
                    &format!("{prefix}estimate"),
                    schema(
                        "sitl_observer.Estimate",
                        with_channels(frame_head(), states(), |name, unit| {
                            format!("the observer's estimate of {name}, {unit}")
                        }),
                    ),
                )?,
                status: channel(
                    &format!("{prefix}status"),
                    schema("sitl_observer.Status", status_properties()),
                )?,
            })
        };
        let full = frame_channels("")?;
        let thin = frame_channels("thin/")?;
        let alarms = channel(
            "alarms",
            schema("sitl_observer.AlarmEvent", event_properties()),
        )?;
        let gaps = channel("gaps", schema("sitl_observer.Gap", gap_properties()))?;
        Ok(VehicleChannels {
            full,
            thin,
            alarms,
            gaps,
            clock: None,
            serving,
            next_thin_us: 0,
            next_time_us: 0,
            text: String::with_capacity(4096),
        })
    }

    /// The address the Foxglove server listens on, if it runs.
    pub fn address(&self) -> Option<SocketAddr> {
        self.door.as_ref().map(|(addr, _)| *addr)
    }

    /// Stops the server and closes the MCAP file, so that it is complete.
    pub fn finish(self) -> Result<(), DashboardError> {
        if let Some((_, door)) = self.door {
            door.abort();
        }
        // the channels, and the first one's clock with them, went with their feeds
        if let Some(server) = self.server.and_then(Arc::into_inner) {
            server.stop().wait_blocking();
        }
        if let Some(mcap) = self.mcap {
            mcap.close().map_err(|e| DashboardError::Mcap {
                path: "the MCAP recording".into(),
                reason: e.to_string(),
            })?;
        }
        Ok(())
    }
}

impl VehicleChannels {
    /// The log time of a message of physics time `time_us`, ns.
    fn stamp(&self, time_us: u64) -> u64 {
        match self.serving.clock {
            Clock::Physics => time_us * 1000,
            Clock::Wall => SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)),
        }
    }

    /// Logs one residual on the residual, measurement, estimate and status channels, on their
    /// thinned twins when one is due, and broadcasts the server's time when that is due.
    pub fn residual(&mut self, r: &Residual) {
        let stamp = self.stamp(r.time_us);
        let meta = PartialMetadata::with_log_time(stamp);
        let thin = r.time_us >= self.next_thin_us || r.time_us + 1_000_000 < self.next_thin_us;
        if thin {
            self.next_thin_us = r.time_us + (1e6 / self.serving.thin_hz) as u64;
        }
        let outputs = Output::ALL.map(Output::name);
        let states = State::ALL.map(State::name);
        let text = &mut self.text;
        let (full, slim) = (&self.full, &self.thin);
        let mut log = |pick: fn(&FrameChannels) -> &Arc<RawChannel>,
                       write: &dyn Fn(&mut String)| {
            let (a, b) = (pick(full), pick(slim));
            let (to_full, to_thin) = (a.has_sinks(), thin && b.has_sinks());
            if to_full || to_thin {
                head(text, r);
                write(text);
                text.push('}');
                if to_full {
                    a.log_with_meta(text.as_bytes(), meta);
                }
                if to_thin {
                    b.log_with_meta(text.as_bytes(), meta);
                }
            }
        };
        log(|c| &c.residual, &|t| {
            fields(t, outputs.iter().copied().zip(r.r.iter().copied()))
        });
        log(|c| &c.measurement, &|t| {
            fields(t, outputs.iter().copied().zip(r.y.iter().copied()))
        });
        log(|c| &c.estimate, &|t| {
            fields(t, states.iter().copied().zip(r.xhat))
        });
        log(|c| &c.status, &|t| {
            let _ = write!(
                t,
                ",\"status\":{},\"reason\":{},\"alarms\":{},\"compute_us\":{},\"round_trip_us\":{}",
                r.status,
                r.reason,
                r.alarms,
                r.compute_ns as f64 * 1e-3,
                r.round_trip_ns as f64 * 1e-3
            );
            for class in Alarm::ALL {
                let on = u8::from(r.alarms & class.bit() != 0);
                let _ = write!(t, ",\"{class}\":{on}");
            }
        });
        if let Some(server) = &self.clock
            && (r.time_us >= self.next_time_us || r.time_us + 1_000_000 < self.next_time_us)
        {
            self.next_time_us = r.time_us + TIME_EVERY_US;
            server.broadcast_time(stamp);
        }
    }

    /// Logs one alarm event.
    pub fn event(&mut self, e: &AlarmEvent) {
        if self.alarms.has_sinks() {
            self.text.clear();
            let class = Alarm::in_bits(e.alarm).next().map_or("", Alarm::name);
            let _ = write!(
                self.text,
                "{{\"time_s\":{},\"instance\":{},\"frame\":{},\"raised\":{},\"alarm\":{},\"class\":\"{class}\",\"alarms\":{},\"standing\":\"{}\",\"candidates\":{},\"why\":\"{}\"}}",
                e.time_us as f64 * 1e-6,
                e.instance,
                e.frame_count,
                e.raised,
                e.alarm,
                e.alarms,
                Alarm::names(e.alarms),
                e.candidates,
                e.evidence(),
            );
            let meta = PartialMetadata::with_log_time(self.stamp(e.time_us));
            self.alarms.log_with_meta(self.text.as_bytes(), meta);
        }
    }

    /// Logs a gap: frames whose residuals this dashboard never received (stamped at the frame
    /// before it, so that the file stays in time order).
    pub fn gap(&mut self, g: &Gap) {
        if self.gaps.has_sinks() {
            self.text.clear();
            let _ = write!(
                self.text,
                "{{\"instance\":{},\"after_frame\":{},\"before_frame\":{},\"frames\":{},\"from_s\":{},\"to_s\":{}}}",
                g.instance,
                g.after_frame,
                g.before_frame,
                g.frames,
                g.from_us as f64 * 1e-6,
                g.to_us as f64 * 1e-6,
            );
            let meta = PartialMetadata::with_log_time(self.stamp(g.from_us));
            self.gaps.log_with_meta(self.text.as_bytes(), meta);
        }
    }
}

/// Starts a message with the residual's time and identity: `{"time_s":..,"instance":..,"frame":..`.
fn head(out: &mut String, r: &Residual) {
    out.clear();
    let _ = write!(
        out,
        "{{\"time_s\":{},\"instance\":{},\"frame\":{}",
        r.time_us as f64 * 1e-6,
        r.instance,
        r.frame_count
    );
}
