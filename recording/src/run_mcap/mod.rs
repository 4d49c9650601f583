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

mod reader;
mod schema;
mod writer;

use std::io;

use observer::output::Output;

use crate::cdr::CdrError;

pub use reader::{McapReader, Recorded};
pub use writer::McapRun;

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

#[cfg(test)]
mod tests {
    use super::*;
    use wire::{Alarm, AlarmEvent, Frame, Gap, Residual, Status};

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
            r.round_trip_ns = u64::from(k) * 11;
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
            // the raise, as the service published it, with its evidence
            let mut raise = AlarmEvent::bare(3, k, f.time_us, Alarm::Baro.bit(), true);
            (raise.test, raise.signal, raise.statistic, raise.threshold) = (2, 19, 31.5, 12.0);
            run.write(&f, &r, (k == 20).then_some(&raise)).unwrap();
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
                (
                    r.status,
                    r.reason,
                    r.alarms,
                    r.compute_ns,
                    r.round_trip_ns,
                    r.time_us
                ),
                (
                    wr.status,
                    wr.reason,
                    wr.alarms,
                    wr.compute_ns,
                    wr.round_trip_ns,
                    wr.time_us
                )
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
        let why: Vec<String> = items
            .iter()
            .filter_map(|i| match i {
                Recorded::Event(e) => Some(e.evidence()),
                _ => None,
            })
            .collect();
        assert_eq!(why, ["cusum of baro_gps at 31.50 (threshold 12.00)", ""]);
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
