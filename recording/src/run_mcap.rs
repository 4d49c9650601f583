//! A run as one MCAP file (`run.mcap`), what `serve --record` writes: per frame the whole frame
//! (every value exact, so that a replay from it gives the live residuals bit for bit) and the
//! dashboard's channels (residual, measurement, estimate, status), the alarm events, and a gap
//! wherever the recorder could not keep frames; ROS 2 message schemas (`ros2msg`, each field with
//! its unit, each code with its name as a constant) and CDR messages, which Foxglove and
//! PlotJuggler decode; zstd-compressed chunks of at most [`CHUNK_BYTES`], so that a recorder
//! killed outright loses at most its last chunk (under a second); the run's configuration,
//! scenario and versions as metadata, `settings.toml` as an attachment. Topics are
//! `/sitl/<instance>/<channel>`, stamped with the frame's physics time.
//!
//! [`McapRun`] writes; [`McapReader`] reads the frames back with their residuals, the gaps and the
//! alarm events, in order, also from a file whose writer was killed (it stops at the last whole
//! record and says where).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{self, BufWriter, Read};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use observer::output::Output;
use observer::state::State;
use wire::{Alarm, AlarmEvent, Frame, Gap, RejectReason, Residual, Status};

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// The largest chunk, uncompressed, bytes: about 0.4 s of frames at 1200 Hz.
pub const CHUNK_BYTES: u64 = 512 * 1024;

/// The metadata record that describes the run.
pub const RUN_METADATA: &str = "sitl_observer.run";
/// The metadata record that sums up what was kept, written when the recording closes.
pub const SUMMARY_METADATA: &str = "sitl_observer.summary";

/// What a recording says of its run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// The SITL instance.
    pub instance: u32,
    /// The measured channels, in the service's order.
    pub measured: Vec<Output>,
    /// The configuration the service ran with (`settings.toml`).
    pub settings: String,
    /// The faults injected, with their true windows (`scenario.toml`), when known.
    pub scenario: Option<String>,
}

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file could not be created, written or read.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// The MCAP library refused a record, or its file a write.
    #[error("{}", library_reason(.0))]
    Mcap(#[from] mcap::McapError),
    /// A message is not what its schema says.
    #[error("a {topic} message: {source}")]
    Message {
        /// Its topic.
        topic: String,
        /// What is wrong.
        source: CdrError,
    },
    /// A channel names a measured channel this version does not know.
    #[error("{topic} names an unknown channel `{name}`")]
    Channel {
        /// The topic.
        topic: String,
        /// The name.
        name: String,
    },
}

/// What the MCAP library said, with what the system told it (its own text omits that).
fn library_reason(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// The channels of one kind of message: its name, its ROS 2 schema.
struct Kind {
    topic: &'static str,
    schema: &'static str,
}

const FRAME: Kind = Kind {
    topic: "frame",
    schema: "sitl_observer/msg/Frame",
};
const RESIDUAL: Kind = Kind {
    topic: "residual",
    schema: "sitl_observer/msg/Residual",
};
const MEASUREMENT: Kind = Kind {
    topic: "measurement",
    schema: "sitl_observer/msg/Measurement",
};
const ESTIMATE: Kind = Kind {
    topic: "estimate",
    schema: "sitl_observer/msg/Estimate",
};
const STATUS: Kind = Kind {
    topic: "status",
    schema: "sitl_observer/msg/Status",
};
const ALARMS: Kind = Kind {
    topic: "alarms",
    schema: "sitl_observer/msg/AlarmEvent",
};
const GAPS: Kind = Kind {
    topic: "gaps",
    schema: "sitl_observer/msg/Gap",
};

/// The frame's schema: wire::Frame's fields, in an order CDR packs without padding.
const FRAME_SCHEMA: &str = "\
# One physics frame of SITL, as the shim published it.
uint64 time_us # physics time, us
uint32 instance # the SITL instance
uint32 frame_count # SIM_JSON's frame count
uint32 valid # which groups hold values: SITL_VALIDITY_* bits
uint32 gps_status # 0 no GPS, 1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK fixed
uint32 pwm_count # how many servo outputs SITL sent
uint16[32] pwm # servo outputs, us (0: not driven)
float64[3] position_ned # true position, NED, m from home
float64[3] velocity_ned # true velocity, NED, m/s
float64[3] gyro # true angular rate, body FRD, rad/s
float64[3] accel_body # true specific force, body FRD, m/s^2
float64[3] attitude # true roll, pitch, yaw, rad
float64[3] imu1_gyro # the first IMU's rate, rad/s
float64[3] imu2_gyro # the second IMU's rate, rad/s
float64[3] imu1_accel # the first IMU's specific force, m/s^2
float64[3] imu2_accel # the second IMU's specific force, m/s^2
float64[3] gps_position_ned # the GPS's position, NED, m from home
float64[3] gps_velocity_ned # the GPS's velocity, NED, m/s
float64 baro_altitude # barometric altitude above home, m
float64[3] ahrs_attitude # the autopilot's roll, pitch, yaw, rad
float64 ekf_velocity_ratio # EKF velocity innovation test ratio
float64 ekf_position_ratio # EKF horizontal position innovation test ratio
float64 ekf_height_ratio # EKF height innovation test ratio
float64[3] ekf_magnetometer_ratio # EKF magnetometer innovation test ratios
float64 ekf_airspeed_ratio # EKF airspeed innovation test ratio
";

/// The head every per-frame message starts with.
const FRAME_HEAD: &str = "\
uint64 time_us # physics time, us
uint32 instance # the SITL instance
uint32 frame # SIM_JSON's frame count
";

/// The alarm event's schema.
const EVENT_SCHEMA: &str = "\
# An alarm raised or cleared.
uint64 time_us # physics time, us
uint32 instance # the SITL instance
uint32 frame # SIM_JSON's frame count
uint8 raised # 1 raised, 0 cleared
uint64 alarm # the class's bit
uint64 alarms # the alarms standing after it, one bit each
string class # the class's name
string standing # the alarms standing after it, by name (gps+baro; - for none)
";

/// The gap's schema.
const GAP_SCHEMA: &str = "\
# Frames the recording lacks, between two it holds.
uint32 instance # the SITL instance
uint32 after_frame # the frame kept before the gap
uint32 before_frame # the frame kept after it (one past the last missed, if the run ended in it)
uint64 frames # frames missed
uint64 from_us # physics time of the frame before, us
uint64 to_us # physics time of the frame after, us
";

/// A schema of the frame head and one float64 per `(name, unit)`, each described by `describe`.
fn channels_schema<'a>(
    what: &str,
    fields: impl Iterator<Item = (&'a str, &'a str)>,
    describe: &str,
) -> String {
    let mut text = format!("# {what}\n{FRAME_HEAD}");
    for (name, unit) in fields {
        text += &format!("float64 {name} # {describe}, {unit}\n");
    }
    text
}

/// The status's schema: codes with their names as constants.
fn status_schema() -> String {
    let mut text = "# What the service did with a frame, and the alarms standing.\n".to_owned();
    for s in Status::ALL {
        text += &format!("uint32 STATUS_{}={}\n", constant(s.name()), s as u32);
    }
    for r in RejectReason::ALL {
        text += &format!("uint32 REASON_{}={}\n", constant(r.name()), r as u32);
    }
    for a in Alarm::ALL {
        text += &format!("uint64 ALARM_{}={}\n", constant(a.name()), a.bit());
    }
    text += FRAME_HEAD;
    text +=
        "uint32 status # STATUS_*\nuint32 reason # REASON_*: why refused, or what was unusual\n";
    text += "uint64 alarms # the standing alarms, ALARM_* bits\nuint64 compute_ns # the service's compute time, ns\n";
    for a in Alarm::ALL {
        text += &format!("uint8 {a} # 1 while the {a} alarm stands\n");
    }
    text
}

/// A name as a ROS constant: `frame-gap` -> `FRAME_GAP`.
fn constant(name: &str) -> String {
    name.to_uppercase().replace('-', "_")
}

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
        let schemas = [
            (&FRAME, FRAME_SCHEMA.to_owned()),
            (
                &RESIDUAL,
                channels_schema(
                    "What the model expected each measured channel to read, minus what it read.",
                    names.iter().copied(),
                    "residual",
                ),
            ),
            (
                &MEASUREMENT,
                channels_schema(
                    "Each measured channel as the autopilot read it.",
                    names.iter().copied(),
                    "measurement",
                ),
            ),
            (
                &ESTIMATE,
                channels_schema(
                    "The observer's estimate of the state.",
                    states.iter().copied(),
                    "estimate",
                ),
            ),
            (&STATUS, status_schema()),
            (&ALARMS, EVENT_SCHEMA.to_owned()),
            (&GAPS, GAP_SCHEMA.to_owned()),
        ];
        let mut ids = Vec::with_capacity(schemas.len());
        for (kind, text) in &schemas {
            let schema = writer.add_schema(kind.schema, "ros2msg", text.as_bytes())?;
            let metadata = BTreeMap::from([("channels".to_owned(), list.clone())]);
            let topic = format!("/sitl/{}/{}", info.instance, kind.topic);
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

    /// Writes one frame, its residual, and the alarm events its alarms differ from the last by.
    pub fn write(&mut self, frame: &Frame, r: &Residual) -> Result<(), McapError> {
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
            for a in Alarm::ALL {
                w.u8(u8::from(r.alarms & a.bit() != 0));
            }
        })?;
        let changed = self.alarms ^ r.alarms;
        for class in Alarm::in_bits(changed) {
            let event = AlarmEvent {
                instance: r.instance,
                frame_count: r.frame_count,
                time_us: t,
                alarm: class.bit(),
                raised: u32::from(r.alarms & class.bit() != 0),
                reserved: 0,
                alarms: r.alarms,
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

/// The frame's fields, in [`FRAME_SCHEMA`]'s order.
fn write_frame(w: &mut CdrWriter<'_>, f: &Frame) {
    w.u64(f.time_us);
    w.u32(f.instance);
    w.u32(f.frame_count);
    w.u32(f.valid);
    w.u32(f.gps_status);
    w.u32(f.pwm_count);
    f.pwm.iter().for_each(|&p| w.u16(p));
    for v in frame_vectors_of(f) {
        v.iter().for_each(|&x| w.f64(x));
    }
}

/// The frame's floating-point fields, in [`FRAME_SCHEMA`]'s order.
fn frame_vectors_of(f: &Frame) -> [&[f64]; 18] {
    [
        &f.position_ned,
        &f.velocity_ned,
        &f.gyro,
        &f.accel_body,
        &f.attitude,
        &f.imu_gyro[0],
        &f.imu_gyro[1],
        &f.imu_accel[0],
        &f.imu_accel[1],
        &f.gps_position_ned,
        &f.gps_velocity_ned,
        std::slice::from_ref(&f.baro_altitude),
        &f.ahrs_attitude,
        std::slice::from_ref(&f.ekf_velocity_ratio),
        std::slice::from_ref(&f.ekf_position_ratio),
        std::slice::from_ref(&f.ekf_height_ratio),
        &f.ekf_magnetometer_ratio,
        std::slice::from_ref(&f.ekf_airspeed_ratio),
    ]
}

/// The frame's floating-point fields to fill, in [`FRAME_SCHEMA`]'s order.
fn frame_vectors_mut(f: &mut Frame) -> [&mut [f64]; 18] {
    let [g1, g2] = &mut f.imu_gyro;
    let [a1, a2] = &mut f.imu_accel;
    [
        &mut f.position_ned,
        &mut f.velocity_ned,
        &mut f.gyro,
        &mut f.accel_body,
        &mut f.attitude,
        g1,
        g2,
        a1,
        a2,
        &mut f.gps_position_ned,
        &mut f.gps_velocity_ned,
        std::slice::from_mut(&mut f.baro_altitude),
        &mut f.ahrs_attitude,
        std::slice::from_mut(&mut f.ekf_velocity_ratio),
        std::slice::from_mut(&mut f.ekf_position_ratio),
        std::slice::from_mut(&mut f.ekf_height_ratio),
        &mut f.ekf_magnetometer_ratio,
        std::slice::from_mut(&mut f.ekf_airspeed_ratio),
    ]
}

/// The residual of `frame` that a message starting with the frame head fills, past that head:
/// none if the message is another frame's (its own frame message was lost).
fn of_frame<'f>(
    r: &mut CdrReader<'_>,
    frame: &'f mut Option<(Frame, Residual)>,
) -> Result<Option<&'f mut Residual>, CdrError> {
    let (time_us, _, count) = (r.u64()?, r.u32()?, r.u32()?);
    Ok(frame
        .as_mut()
        .filter(|(f, _)| f.frame_count == count)
        .map(|(_, res)| {
            res.time_us = time_us;
            res
        }))
}

fn read_frame(r: &mut CdrReader<'_>) -> Result<Frame, CdrError> {
    let mut f = Frame::EMPTY;
    f.time_us = r.u64()?;
    f.instance = r.u32()?;
    f.frame_count = r.u32()?;
    f.valid = r.u32()?;
    f.gps_status = r.u32()?;
    f.pwm_count = r.u32()?;
    for p in &mut f.pwm {
        *p = r.u16()?;
    }
    for v in frame_vectors_mut(&mut f) {
        for x in v.iter_mut() {
            *x = r.f64()?;
        }
    }
    Ok(f)
}

/// What a recording holds, in the order it was written.
#[derive(Debug, Clone, PartialEq)]
pub enum Recorded {
    /// A frame and its residual.
    Frame(Box<(Frame, Residual)>),
    /// Frames the recorder could not keep.
    Gap(Gap),
    /// An alarm raised or cleared.
    Event(AlarmEvent),
}

/// What each channel of the file is.
#[derive(Debug, Clone)]
enum Topic {
    Frame,
    Residual(Vec<Output>),
    Measurement(Vec<Output>),
    Estimate,
    Status,
    Alarms,
    Gaps,
    Other,
}

/// Reads a recording's frames, residuals, gaps and events in order, record by record (a file of
/// any length in little memory).
pub struct McapReader {
    path: PathBuf,
    file: File,
    reader: LinearReader,
    topics: HashMap<u16, (String, Topic)>,
    /// The frame being assembled from its messages.
    frame: Option<(Frame, Residual)>,
    /// The run's metadata, once read.
    run: Option<BTreeMap<String, String>>,
    /// Where a file cut short ended (its writer killed), once reached.
    cut: Option<String>,
    done: bool,
}

impl McapReader {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<McapReader, McapError> {
        Ok(McapReader {
            path: path.to_owned(),
            file: File::open(path)?,
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_validate_chunk_crcs(true)
                    .with_record_length_limit(64 << 20),
            ),
            topics: HashMap::new(),
            frame: None,
            run: None,
            cut: None,
            done: false,
        })
    }

    /// The run's metadata (`sitl_observer.run`), once the reader has passed it.
    pub fn run_metadata(&self) -> Option<&BTreeMap<String, String>> {
        self.run.as_ref()
    }

    /// Why the file ended before its index, if it did (its writer was killed, or the disk
    /// filled): everything before was read.
    pub fn cut_short(&self) -> Option<&str> {
        self.cut.as_deref()
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The next record of the file, parsed: `None` at its end (or where it was cut short).
    fn next_record(&mut self) -> Option<Result<Record<'static>, McapError>> {
        loop {
            let event = self.reader.next_event()?;
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let read = self.file.read(self.reader.insert(need));
                    match read {
                        Ok(n) => self.reader.notify_read(n),
                        Err(e) => return Some(Err(e.into())),
                    }
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    return Some(
                        mcap::parse_record(opcode, data)
                            .map(Record::into_owned)
                            .map_err(McapError::from),
                    );
                }
                Err(e) => return Some(Err(e.into())),
            }
        }
    }

    /// Takes one message; a whole frame, a gap or an event when it completes one.
    fn take(&mut self, channel: u16, data: &[u8]) -> Result<Option<Recorded>, McapError> {
        let Some((topic, kind)) = self.topics.get(&channel) else {
            return Ok(None);
        };
        let bad = |source| McapError::Message {
            topic: topic.clone(),
            source,
        };
        let mut r = CdrReader::new(data).map_err(bad)?;
        match kind {
            Topic::Frame => {
                let frame = read_frame(&mut r).map_err(bad)?;
                let residual = Residual::pending(frame.instance, frame.frame_count, frame.time_us);
                self.frame = Some((frame, residual));
            }
            Topic::Residual(channels) | Topic::Measurement(channels) => {
                let residual = matches!(kind, Topic::Residual(_));
                if let Some(res) = of_frame(&mut r, &mut self.frame).map_err(bad)? {
                    for c in channels {
                        let v = r.f64().map_err(bad)?;
                        if residual {
                            res.r[c.index()] = v;
                        } else {
                            res.y[c.index()] = v;
                        }
                    }
                }
            }
            Topic::Estimate => {
                if let Some(res) = of_frame(&mut r, &mut self.frame).map_err(bad)? {
                    for x in &mut res.xhat {
                        *x = r.f64().map_err(bad)?;
                    }
                }
            }
            Topic::Status => {
                if let Some(res) = of_frame(&mut r, &mut self.frame).map_err(bad)? {
                    res.status = r.u32().map_err(bad)?;
                    res.reason = r.u32().map_err(bad)?;
                    res.alarms = r.u64().map_err(bad)?;
                    res.compute_ns = r.u64().map_err(bad)?;
                }
                // the status is a frame's last message
                return Ok(self.frame.take().map(|f| Recorded::Frame(Box::new(f))));
            }
            Topic::Alarms => {
                let time_us = r.u64().map_err(bad)?;
                let instance = r.u32().map_err(bad)?;
                let frame_count = r.u32().map_err(bad)?;
                let raised = u32::from(r.u8().map_err(bad)?);
                let alarm = r.u64().map_err(bad)?;
                let alarms = r.u64().map_err(bad)?;
                // the names, for people: the bits say the same
                r.string().and_then(|_| r.string()).map_err(bad)?;
                return Ok(Some(Recorded::Event(AlarmEvent {
                    instance,
                    frame_count,
                    time_us,
                    alarm,
                    raised,
                    reserved: 0,
                    alarms,
                })));
            }
            Topic::Gaps => {
                return Ok(Some(Recorded::Gap(Gap {
                    instance: r.u32().map_err(bad)?,
                    after_frame: r.u32().map_err(bad)?,
                    before_frame: r.u32().map_err(bad)?,
                    frames: r.u64().map_err(bad)?,
                    from_us: r.u64().map_err(bad)?,
                    to_us: r.u64().map_err(bad)?,
                })));
            }
            Topic::Other => {}
        }
        Ok(None)
    }

    /// Learns a channel: which of ours it is, and its measured channels.
    fn channel(
        &mut self,
        id: u16,
        topic: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<(), McapError> {
        let measured = || -> Result<Vec<Output>, McapError> {
            metadata
                .get("channels")
                .map(String::as_str)
                .unwrap_or_default()
                .split(',')
                .filter(|n| !n.is_empty())
                .map(|n| {
                    n.parse::<Output>().map_err(|_| McapError::Channel {
                        topic: topic.to_owned(),
                        name: n.to_owned(),
                    })
                })
                .collect()
        };
        let kind = match topic.rsplit('/').next() {
            Some("frame") => Topic::Frame,
            Some("residual") => Topic::Residual(measured()?),
            Some("measurement") => Topic::Measurement(measured()?),
            Some("estimate") => Topic::Estimate,
            Some("status") => Topic::Status,
            Some("alarms") => Topic::Alarms,
            Some("gaps") => Topic::Gaps,
            _ => Topic::Other,
        };
        self.topics.insert(id, (topic.to_owned(), kind));
        Ok(())
    }
}

impl Iterator for McapReader {
    type Item = Result<Recorded, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let record = match self.next_record() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    // a file cut short: what came before stands
                    self.done = true;
                    self.cut = Some(e.to_string());
                    return None;
                }
                Some(Ok(record)) => record,
            };
            let taken = match record {
                Record::Channel(c) => self.channel(c.id, &c.topic, &c.metadata).map(|()| None),
                Record::Message { header, data } => self.take(header.channel_id, &data),
                Record::Metadata(m) if m.name == RUN_METADATA => {
                    self.run = Some(m.metadata);
                    Ok(None)
                }
                Record::DataEnd(_) => {
                    self.done = true;
                    Ok(None)
                }
                _ => Ok(None),
            };
            match taken {
                Ok(Some(item)) => return Some(Ok(item)),
                Ok(None) => {}
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_residuals_gaps_and_alarms_read_back_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("run_mcap_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let _ = std::fs::remove_file(&path);
        let measured = vec![Output::GpsN, Output::BaroAlt, Output::GyroZ];
        let info = RunInfo {
            instance: 3,
            measured: measured.clone(),
            settings: "[observer]\n".to_owned(),
            scenario: Some("[[fault]]\n".to_owned()),
        };
        let mut run = McapRun::create(&path, &info).unwrap();
        let mut written = Vec::new();
        for k in 1..=50u32 {
            let mut f = Frame::EMPTY;
            (f.instance, f.frame_count, f.time_us) = (3, k, u64::from(k) * 833);
            f.pwm[3] = 1500 + k as u16;
            f.imu_gyro[1][2] = 0.1 + f64::from(k) * 1e-17;
            f.ekf_airspeed_ratio = -f64::MIN_POSITIVE;
            let mut r = Residual::pending(3, k, f.time_us);
            (r.status, r.reason, r.compute_ns) = (Status::Ok as u32, 6, u64::from(k) * 7);
            r.alarms = if (20..30).contains(&k) {
                Alarm::Baro.bit()
            } else {
                0
            };
            for (i, c) in measured.iter().enumerate() {
                r.r[c.index()] = f64::from(k) / 3.0 + i as f64;
                r.y[c.index()] = -f64::from(k) / 7.0;
            }
            r.xhat = std::array::from_fn(|i| i as f64 * 0.1 + f64::from(k));
            if k == 40 {
                let gap = Gap {
                    instance: 3,
                    after_frame: 39,
                    before_frame: 40,
                    frames: 0,
                    from_us: 39 * 833,
                    to_us: 40 * 833,
                };
                run.gap(&gap).unwrap();
            }
            run.write(&f, &r).unwrap();
            written.push((f, r));
        }
        run.finish(&[("frames", "50".to_owned())]).unwrap();

        let mut reader = McapReader::open(&path).unwrap();
        let items: Vec<Recorded> = reader.by_ref().map(Result::unwrap).collect();
        assert!(reader.cut_short().is_none());
        assert_eq!(reader.run_metadata().unwrap()["scenario"], "[[fault]]\n");
        let frames: Vec<&(Frame, Residual)> = items
            .iter()
            .filter_map(|i| match i {
                Recorded::Frame(pair) => Some(&**pair),
                _ => None,
            })
            .collect();
        assert_eq!(frames.len(), written.len());
        for ((f, r), (wf, wr)) in frames.iter().zip(&written) {
            assert_eq!(f, wf);
            let bits = |r: &Residual| {
                [&r.xhat[..], &r.y, &r.r]
                    .concat()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(r), bits(wr));
            assert_eq!(
                (r.status, r.reason, r.alarms, r.compute_ns, r.time_us),
                (wr.status, wr.reason, wr.alarms, wr.compute_ns, wr.time_us)
            );
        }
        let events: Vec<(u32, u32)> = items
            .iter()
            .filter_map(|i| match i {
                Recorded::Event(e) => Some((e.frame_count, e.raised)),
                _ => None,
            })
            .collect();
        assert_eq!(events, [(20, 1), (30, 0)], "a raise and a clear");
        assert_eq!(
            items
                .iter()
                .filter(|i| matches!(i, Recorded::Gap(_)))
                .count(),
            1
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
