//! Foxglove: the residuals, measurements, estimates, status and alarm events of each frame as
//! JSON messages on five channels, with JSON schemas naming every field so that the Plot panel
//! finds them, logged with the frame's physics time. The channels go live to any number of
//! Foxglove app clients through the Foxglove WebSocket protocol (`foxglove.sdk.v1`), and into an
//! MCAP file (LZ4-compressed chunks) that Foxglove and PlotJuggler open. A message is encoded only when a client
//! subscribes or a file records.

use std::fs::File;
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use foxglove::{
    Context, McapCompression, McapWriteOptions, McapWriterHandle, PartialMetadata, RawChannel,
    Schema, WebSocketServerHandle,
};
use observer::output::Output;
use observer::state::State;
use serde_json::json;
use std::fmt::Write as _;
use wire::{AlarmEvent, Residual};

use crate::DashboardError;
use crate::json::fields;
use crate::layout::Layout;

/// The five channels of one instance, and where they go.
pub struct Foxglove {
    _context: Arc<Context>,
    residual: Arc<RawChannel>,
    measurement: Arc<RawChannel>,
    estimate: Arc<RawChannel>,
    status: Arc<RawChannel>,
    alarms: Arc<RawChannel>,
    server: Option<WebSocketServerHandle>,
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
    text: String,
}

/// A JSON schema of an object with `numbers` and `integers` as its fields.
fn schema(title: &str, numbers: &[&str], integers: &[&str]) -> Schema {
    let mut properties = serde_json::Map::new();
    for n in numbers {
        properties.insert((*n).to_owned(), json!({"type": "number"}));
    }
    for n in integers {
        properties.insert((*n).to_owned(), json!({"type": "integer"}));
    }
    let schema = json!({"title": title, "type": "object", "properties": properties});
    Schema::new(
        title,
        "jsonschema",
        serde_json::to_vec(&schema).expect("a schema"),
    )
}

impl Foxglove {
    /// The channels of `layout`'s instance, served to Foxglove clients on `server` and recorded
    /// to a new MCAP file `mcap`, each when given.
    pub fn start(
        layout: &Layout,
        server: Option<(SocketAddr, &tokio::runtime::Handle)>,
        mcap: Option<&Path>,
    ) -> Result<Foxglove, DashboardError> {
        let context = Context::new();
        let base = format!("/sitl/{}", layout.instance);
        let measured: Vec<&str> = layout.channels.iter().map(|c| c.name).collect();
        let states = State::ALL.map(State::name);
        let ids = ["instance", "frame"];
        let channel = |topic: &str, schema: Schema| {
            context
                .channel_builder(format!("{base}/{topic}"))
                .message_encoding("json")
                .schema(schema)
                .build_raw()
                .map_err(|e| DashboardError::Foxglove(e.to_string()))
        };
        let status_fields = ["time_s", "compute_us"];
        let classes: Vec<&str> = wire::Alarm::ALL.iter().map(|c| c.name()).collect();
        let integer_fields: Vec<&str> = ["instance", "frame", "status", "reason", "alarms"]
            .into_iter()
            .chain(classes.iter().copied())
            .collect();
        let residual = channel(
            "residual",
            schema("sitl_observer.Residual", &with_time(&measured), &ids),
        )?;
        let measurement = channel(
            "measurement",
            schema("sitl_observer.Measurement", &with_time(&measured), &ids),
        )?;
        let estimate = channel(
            "estimate",
            schema("sitl_observer.Estimate", &with_time(&states), &ids),
        )?;
        let status = channel(
            "status",
            schema("sitl_observer.Status", &status_fields, &integer_fields),
        )?;
        let alarms = channel(
            "alarms",
            schema(
                "sitl_observer.AlarmEvent",
                &["time_s"],
                &["instance", "frame", "raised", "alarm", "alarms"],
            ),
        )?;
        let server = match server {
            Some((addr, runtime)) => Some(
                context
                    .websocket_server()
                    .name(format!("sitl-observer instance {}", layout.instance))
                    .bind(addr.ip().to_string(), addr.port())
                    .tokio_runtime(runtime)
                    .start_blocking()
                    .map_err(|e| DashboardError::Bind {
                        what: "Foxglove WebSocket server",
                        addr,
                        reason: e.to_string(),
                    })?,
            ),
            None => None,
        };
        let mcap = match mcap {
            Some(path) => Some(
                context
                    .mcap_writer_with_options(
                        McapWriteOptions::new().compression(Some(McapCompression::Lz4)),
                    )
                    .create_new_buffered_file(path)
                    .map_err(|e| DashboardError::Mcap {
                        path: path.to_owned(),
                        reason: e.to_string(),
                    })?,
            ),
            None => None,
        };
        Ok(Foxglove {
            _context: context,
            residual,
            measurement,
            estimate,
            status,
            alarms,
            server,
            mcap,
            text: String::with_capacity(4096),
        })
    }

    /// The port the Foxglove server listens on, if it runs.
    pub fn port(&self) -> Option<u16> {
        self.server.as_ref().map(WebSocketServerHandle::port)
    }

    /// Logs one residual on the residual, measurement, estimate and status channels.
    pub fn residual(&mut self, r: &Residual) {
        let meta = PartialMetadata::with_log_time(r.time_us * 1000);
        let outputs = Output::ALL.map(Output::name);
        for (channel, values) in [(&self.residual, &r.r), (&self.measurement, &r.y)] {
            if channel.has_sinks() {
                head(&mut self.text, r);
                fields(
                    &mut self.text,
                    outputs.iter().copied().zip(values.iter().copied()),
                );
                self.text.push('}');
                channel.log_with_meta(self.text.as_bytes(), meta);
            }
        }
        if self.estimate.has_sinks() {
            head(&mut self.text, r);
            let states = State::ALL.map(State::name);
            fields(&mut self.text, states.iter().copied().zip(r.xhat));
            self.text.push('}');
            self.estimate.log_with_meta(self.text.as_bytes(), meta);
        }
        if self.status.has_sinks() {
            head(&mut self.text, r);
            let _ = write!(
                self.text,
                ",\"status\":{},\"reason\":{},\"alarms\":{},\"compute_us\":{}",
                r.status,
                r.reason,
                r.alarms,
                r.compute_ns as f64 * 1e-3
            );
            for class in wire::Alarm::ALL {
                let on = u8::from(r.alarms & class.bit() != 0);
                let _ = write!(self.text, ",\"{class}\":{on}");
            }
            self.text.push('}');
            self.status.log_with_meta(self.text.as_bytes(), meta);
        }
    }

    /// Logs one alarm event.
    pub fn event(&mut self, e: &AlarmEvent) {
        if self.alarms.has_sinks() {
            self.text.clear();
            let _ = write!(
                self.text,
                "{{\"time_s\":{},\"instance\":{},\"frame\":{},\"raised\":{},\"alarm\":{},\"alarms\":{}}}",
                e.time_us as f64 * 1e-6,
                e.instance,
                e.frame_count,
                e.raised,
                e.alarm,
                e.alarms
            );
            let meta = PartialMetadata::with_log_time(e.time_us * 1000);
            self.alarms.log_with_meta(self.text.as_bytes(), meta);
        }
    }

    /// Stops the server and closes the MCAP file, so that it is complete.
    pub fn finish(self) -> Result<(), DashboardError> {
        if let Some(server) = self.server {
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

/// `time_s`, then `names`.
fn with_time<'a>(names: &[&'a str]) -> Vec<&'a str> {
    std::iter::once("time_s")
        .chain(names.iter().copied())
        .collect()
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
