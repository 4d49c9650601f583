//! Reading a run back: [`McapReader`], record by record.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use observer::output::Output;
use wire::{AlarmEvent, Frame, Gap, Residual};

use super::schema::read_frame;
use super::{McapError, RUN_METADATA};
use crate::cdr::{CdrError, CdrReader};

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
                    res.round_trip_ns = r.u64().map_err(bad)?;
                }
                // the status is a frame's last message
                return Ok(self.frame.take().map(|f| Recorded::Frame(Box::new(f))));
            }
            Topic::Alarms => {
                let time_us = r.u64().map_err(bad)?;
                let instance = r.u32().map_err(bad)?;
                let frame_count = r.u32().map_err(bad)?;
                let raised = r.u8().map_err(bad)?;
                let alarm = r.u64().map_err(bad)?;
                let alarms = r.u64().map_err(bad)?;
                // the names, for people: the bits say the same
                r.string().and_then(|_| r.string()).map_err(bad)?;
                let mut e = AlarmEvent {
                    alarms,
                    ..AlarmEvent::bare(instance, frame_count, time_us, alarm, raised != 0)
                };
                (e.test, e.signal) = (r.u32().map_err(bad)?, r.u32().map_err(bad)?);
                e.candidates = r.u64().map_err(bad)?;
                (e.statistic, e.threshold) = (r.f64().map_err(bad)?, r.f64().map_err(bad)?);
                // the evidence in words, for people
                r.string().map_err(bad)?;
                return Ok(Some(Recorded::Event(e)));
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
