//! Writing a run: [`McapRun`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use mcap::records::MessageHeader;
use observer::output::Output;
use observer::state::State;
use wire::{Alarm, AlarmEvent, Frame, Gap, Residual};

use super::schema::{
    EVENT_SCHEMA, FRAME_SCHEMA, GAP_SCHEMA, channels_schema, status_schema, write_frame,
};
use super::{CHUNK_BYTES, McapError, RUN_METADATA, RunInfo, SUMMARY_METADATA};
use crate::cdr::CdrWriter;

/// The ids of one instance's channels.
struct Channels {
    frame: u16,
    residual: u16,
    measurement: u16,
    estimate: u16,
    status: u16,
    alarms: u16,
    gaps: u16,
}

/// The file's writer, and the buffer its messages are encoded in.
struct Writer {
    mcap: mcap::Writer<BufWriter<File>>,
    buf: Vec<u8>,
    sequence: u32,
}

impl Writer {
    /// Writes one message on `channel` at physics time `time_us` from what `fill` writes.
    fn message(
        &mut self,
        channel: u16,
        time_us: u64,
        fill: impl FnOnce(&mut CdrWriter<'_>),
    ) -> Result<(), McapError> {
        fill(&mut CdrWriter::new(&mut self.buf));
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time_us * 1000,
            publish_time: time_us * 1000,
        };
        self.mcap.write_to_known_channel(&header, &self.buf)?;
        Ok(())
    }
}

/// Writes a run into an MCAP file.
pub struct McapRun {
    writer: Writer,
    channels: Channels,
    measured: Vec<Output>,
    instance: u32,
    alarms: u64,
}

impl McapRun {
    /// Creates `path` (it must not exist) for the run `info` describes, with its metadata and
    /// its settings attached.
    pub fn create(path: &Path, info: &RunInfo) -> Result<McapRun, McapError> {
        let file = File::create_new(path)?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            // 16 bytes a message, uncompressed, for five messages a frame: a fifth of the file;
            // readers find a time in the chunks' own index
            .emit_message_indexes(false)
            .profile("ros2")
            .library(format!("sitl-observer {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))?;
        let names: Vec<(&str, &str)> = info.measured.iter().map(|c| (c.name(), c.unit())).collect();
        let list = names.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(",");
        let states = State::ALL.map(|s| (s.name(), s.unit()));
        // (topic, ROS 2 message name, schema), in the order of `Channels`
        let schemas = [
            ("frame", "Frame", FRAME_SCHEMA.to_owned()),
            (
                "residual",
                "Residual",
                channels_schema(
                    "What the model expected each measured channel to read, minus what it read.",
                    names.iter().copied(),
                    "residual",
                ),
            ),
            (
                "measurement",
                "Measurement",
                channels_schema(
                    "Each measured channel as the autopilot read it.",
                    names.iter().copied(),
                    "measurement",
                ),
            ),
            (
                "estimate",
                "Estimate",
                channels_schema(
                    "The observer's estimate of the state.",
                    states.iter().copied(),
                    "estimate",
                ),
            ),
            ("status", "Status", status_schema()),
            ("alarms", "AlarmEvent", EVENT_SCHEMA.to_owned()),
            ("gaps", "Gap", GAP_SCHEMA.to_owned()),
        ];
        let mut ids = Vec::with_capacity(schemas.len());
        for (topic, message, text) in &schemas {
            let name = format!("sitl_observer/msg/{message}");
            let schema = writer.add_schema(&name, "ros2msg", text.as_bytes())?;
            let metadata = BTreeMap::from([("channels".to_owned(), list.clone())]);
            let topic = format!("/sitl/{}/{topic}", info.instance);
            ids.push(writer.add_channel(schema, &topic, "cdr", &metadata)?);
        }
        let mut run = BTreeMap::from([
            ("instance".to_owned(), info.instance.to_string()),
            ("measured".to_owned(), list),
            (
                "version".to_owned(),
                format!("sitl-observer {}", env!("CARGO_PKG_VERSION")),
            ),
            ("clock".to_owned(), "physics time, ns".to_owned()),
            ("settings".to_owned(), info.settings.clone()),
        ]);
        if let Some(scenario) = &info.scenario {
            run.insert("scenario".to_owned(), scenario.clone());
        }
        writer.write_metadata(&mcap::records::Metadata {
            name: RUN_METADATA.to_owned(),
            metadata: run,
        })?;
        writer.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "settings.toml".to_owned(),
            media_type: "application/toml".to_owned(),
            data: info.settings.as_bytes().into(),
        })?;
        Ok(McapRun {
            writer: Writer {
                mcap: writer,
                buf: Vec::with_capacity(1024),
                sequence: 0,
            },
            channels: Channels {
                frame: ids[0],
                residual: ids[1],
                measurement: ids[2],
                estimate: ids[3],
                status: ids[4],
                alarms: ids[5],
                gaps: ids[6],
            },
            measured: info.measured.clone(),
            instance: info.instance,
            alarms: 0,
        })
    }

    /// Writes one frame, its residual, and the alarm events its alarms differ from the last by;
    /// `raise`, the frame's raise as the service published it, gives that event its evidence.
    pub fn write(
        &mut self,
        frame: &Frame,
        r: &Residual,
        raise: Option<&AlarmEvent>,
    ) -> Result<(), McapError> {
        let t = r.time_us;
        let (c, measured, out) = (&self.channels, &self.measured, &mut self.writer);
        let head = |w: &mut CdrWriter<'_>| {
            w.u64(t);
            w.u32(r.instance);
            w.u32(r.frame_count);
        };
        out.message(c.frame, frame.time_us, |w| write_frame(w, frame))?;
        out.message(c.residual, t, |w| {
            head(w);
            measured.iter().for_each(|c| w.f64(r.r[c.index()]));
        })?;
        out.message(c.measurement, t, |w| {
            head(w);
            measured.iter().for_each(|c| w.f64(r.y[c.index()]));
        })?;
        out.message(c.estimate, t, |w| {
            head(w);
            r.xhat.iter().for_each(|&v| w.f64(v));
        })?;
        out.message(c.status, t, |w| {
            head(w);
            w.u32(r.status);
            w.u32(r.reason);
            w.u64(r.alarms);
            w.u64(r.compute_ns);
            w.u64(r.round_trip_ns);
            for a in Alarm::ALL {
                w.u8(u8::from(r.alarms & a.bit() != 0));
            }
        })?;
        let changed = self.alarms ^ r.alarms;
        for class in Alarm::in_bits(changed) {
            let raised = r.alarms & class.bit() != 0;
            let bare = AlarmEvent::bare(r.instance, r.frame_count, t, class.bit(), raised);
            let told = raise.filter(|e| raised && e.alarm == class.bit());
            let event = AlarmEvent {
                alarms: r.alarms,
                ..told.copied().unwrap_or(bare)
            };
            self.event(&event)?;
        }
        self.alarms = r.alarms;
        Ok(())
    }

    fn event(&mut self, e: &AlarmEvent) -> Result<(), McapError> {
        self.writer.message(self.channels.alarms, e.time_us, |w| {
            w.u64(e.time_us);
            w.u32(e.instance);
            w.u32(e.frame_count);
            w.u8(e.raised as u8);
            w.u64(e.alarm);
            w.u64(e.alarms);
            w.string(Alarm::in_bits(e.alarm).next().map_or("", Alarm::name));
            w.string(&Alarm::names(e.alarms));
            w.u32(e.test);
            w.u32(e.signal);
            w.u64(e.candidates);
            w.f64(e.statistic);
            w.f64(e.threshold);
            w.string(&e.evidence());
        })
    }

    /// Writes a gap: frames the recorder could not keep (stamped at the frame before it).
    pub fn gap(&mut self, g: &Gap) -> Result<(), McapError> {
        self.writer.message(self.channels.gaps, g.from_us, |w| {
            w.u32(g.instance);
            w.u32(g.after_frame);
            w.u32(g.before_frame);
            w.u64(g.frames);
            w.u64(g.from_us);
            w.u64(g.to_us);
        })
    }

    /// Writes the chunk under way out to the file, so that a recorder killed after this loses
    /// nothing before it.
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.writer.mcap.flush()?;
        Ok(())
    }

    /// Sums the recording up in its metadata (`summary`: key, value) and closes it with its
    /// index.
    pub fn finish(mut self, summary: &[(&str, String)]) -> Result<(), McapError> {
        let metadata = summary
            .iter()
            .map(|(k, v)| ((*k).to_owned(), v.clone()))
            .chain([("instance".to_owned(), self.instance.to_string())])
            .collect();
        self.writer.mcap.write_metadata(&mcap::records::Metadata {
            name: SUMMARY_METADATA.to_owned(),
            metadata,
        })?;
        self.writer.mcap.finish()?;
        Ok(())
    }
}
