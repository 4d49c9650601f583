//! `frames.csv`: the frames a run received, whole (the true state, every sensor group, the
//! estimator's test ratios, the validity bits, the PWM), so that `replay` feeds the pipeline the
//! very frames `serve` had. Numbers are written in Rust's shortest round-trip form and read back to
//! the same bits.
//!
//! Columns: `time_us,frame_count,valid,gps_status`, the value columns of [`VALUE_COLUMNS`], then
//! `pwm1`..`pwm16`. Reading is lenient with older files: only `time_us`, `frame_count` and
//! `pwm1`..`pwm4` are required; a group's columns come all or none, and without a `valid` column
//! the groups present are the valid ones (a file of the report's 12 states replays as truth).

use std::io::{self, BufRead, Write};

use wire::Frame;
use wire::frame::{
    MAX_CHANNELS, VALID_ACCEL, VALID_AHRS, VALID_ATTITUDE, VALID_BARO, VALID_EKF, VALID_GPS,
    VALID_GYRO, VALID_IMU1, VALID_IMU2, VALID_POSITION, VALID_VELOCITY, gps_status,
};

/// PWM channels `frames.csv` holds.
pub const RECORDED_CHANNELS: usize = 16;

/// Number of value columns.
pub const VALUES: usize = 44;

/// Each value column's name and the frame group it belongs to, in the frame's field order.
pub const VALUE_COLUMNS: [(&str, u32); VALUES] = [
    ("n", VALID_POSITION),
    ("e", VALID_POSITION),
    ("d", VALID_POSITION),
    ("vn", VALID_VELOCITY),
    ("ve", VALID_VELOCITY),
    ("vd", VALID_VELOCITY),
    ("p", VALID_GYRO),
    ("q", VALID_GYRO),
    ("r", VALID_GYRO),
    ("accel_body_x", VALID_ACCEL),
    ("accel_body_y", VALID_ACCEL),
    ("accel_body_z", VALID_ACCEL),
    ("roll", VALID_ATTITUDE),
    ("pitch", VALID_ATTITUDE),
    ("yaw", VALID_ATTITUDE),
    ("imu1_gyro_x", VALID_IMU1),
    ("imu1_gyro_y", VALID_IMU1),
    ("imu1_gyro_z", VALID_IMU1),
    ("imu2_gyro_x", VALID_IMU2),
    ("imu2_gyro_y", VALID_IMU2),
    ("imu2_gyro_z", VALID_IMU2),
    ("imu1_accel_x", VALID_IMU1),
    ("imu1_accel_y", VALID_IMU1),
    ("imu1_accel_z", VALID_IMU1),
    ("imu2_accel_x", VALID_IMU2),
    ("imu2_accel_y", VALID_IMU2),
    ("imu2_accel_z", VALID_IMU2),
    ("gps_n", VALID_GPS),
    ("gps_e", VALID_GPS),
    ("gps_d", VALID_GPS),
    ("gps_vn", VALID_GPS),
    ("gps_ve", VALID_GPS),
    ("gps_vd", VALID_GPS),
    ("baro_alt", VALID_BARO),
    ("ahrs_roll", VALID_AHRS),
    ("ahrs_pitch", VALID_AHRS),
    ("ahrs_yaw", VALID_AHRS),
    ("ekf_vel", VALID_EKF),
    ("ekf_pos", VALID_EKF),
    ("ekf_hgt", VALID_EKF),
    ("ekf_mag_x", VALID_EKF),
    ("ekf_mag_y", VALID_EKF),
    ("ekf_mag_z", VALID_EKF),
    ("ekf_tas", VALID_EKF),
];

/// The frame's value fields, in [`VALUE_COLUMNS`] order.
fn value_fields(f: &mut Frame) -> impl Iterator<Item = &mut f64> {
    let Frame {
        position_ned,
        velocity_ned,
        gyro,
        accel_body,
        attitude,
        imu_gyro,
        imu_accel,
        gps_position_ned,
        gps_velocity_ned,
        baro_altitude,
        ahrs_attitude,
        ekf_velocity_ratio,
        ekf_position_ratio,
        ekf_height_ratio,
        ekf_magnetometer_ratio,
        ekf_airspeed_ratio,
        // the rest are integers, written apart; naming them makes a new field a compile error
        instance: _,
        frame_count: _,
        time_us: _,
        pwm: _,
        pwm_count: _,
        valid: _,
        gps_status: _,
        reserved: _,
    } = f;
    position_ned
        .iter_mut()
        .chain(velocity_ned)
        .chain(gyro)
        .chain(accel_body)
        .chain(attitude)
        .chain(imu_gyro.iter_mut().flatten())
        .chain(imu_accel.iter_mut().flatten())
        .chain(gps_position_ned)
        .chain(gps_velocity_ned)
        .chain(std::iter::once(baro_altitude))
        .chain(ahrs_attitude)
        .chain([ekf_velocity_ratio, ekf_position_ratio, ekf_height_ratio])
        .chain(ekf_magnetometer_ratio)
        .chain(std::iter::once(ekf_airspeed_ratio))
}

/// A frame's values in [`VALUE_COLUMNS`] order.
fn values(frame: &Frame) -> [f64; VALUES] {
    let mut copy = *frame;
    let mut out = [0.0; VALUES];
    let mut n = 0;
    for (slot, v) in out.iter_mut().zip(value_fields(&mut copy)) {
        *slot = *v;
        n += 1;
    }
    debug_assert_eq!(n, VALUES);
    out
}

/// `frames.csv`, written row by row.
pub struct FramesCsv<W: Write>(pub(crate) W);

impl<W: Write> FramesCsv<W> {
    /// Starts the file with its header.
    pub fn new(mut w: W) -> io::Result<Self> {
        write!(w, "time_us,frame_count,valid,gps_status")?;
        for (name, _) in VALUE_COLUMNS {
            write!(w, ",{name}")?;
        }
        for i in 1..=RECORDED_CHANNELS {
            write!(w, ",pwm{i}")?;
        }
        writeln!(w)?;
        Ok(FramesCsv(w))
    }

    /// One row: the whole frame, its first 16 channels (0 where it sent fewer).
    pub fn write(&mut self, frame: &Frame) -> io::Result<()> {
        let w = &mut self.0;
        write!(
            w,
            "{},{},{},{}",
            frame.time_us, frame.frame_count, frame.valid, frame.gps_status
        )?;
        for v in values(frame) {
            write!(w, ",{v}")?;
        }
        let channels = frame.channels();
        for i in 0..RECORDED_CHANNELS {
            write!(w, ",{}", channels.get(i).copied().unwrap_or(0))?;
        }
        writeln!(w)
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.0.flush()?;
        Ok(self.0)
    }
}

/// Why a `frames.csv` cannot be replayed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FramesCsvError {
    /// Reading failed.
    #[error("cannot read: {0}")]
    Read(String),
    /// The header lacks a column, repeats one, or has one that is not a frames column.
    #[error("header: {0}")]
    Header(String),
    /// A row is malformed.
    #[error("line {line}: {message}")]
    Row {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// Where each known column sits in the file.
#[derive(Debug, Clone)]
struct Layout {
    time_us: usize,
    frame_count: usize,
    valid: Option<usize>,
    gps_status: Option<usize>,
    values: [Option<usize>; VALUES],
    pwm: Vec<usize>,
    /// The groups whose columns are present.
    present: u32,
}

impl Layout {
    fn new(names: &[&str]) -> Result<Layout, String> {
        let pwm_names: Vec<String> = (1..=RECORDED_CHANNELS).map(|i| format!("pwm{i}")).collect();
        let known = |n: &str| {
            ["time_us", "frame_count", "valid", "gps_status"].contains(&n)
                || VALUE_COLUMNS.iter().any(|(c, _)| *c == n)
                || pwm_names.iter().any(|p| p == n)
        };
        if let Some(unknown) = names.iter().find(|n| !known(n)) {
            return Err(format!(
                "unknown column `{unknown}` (expected time_us, frame_count, valid, gps_status, the frame's values n ... ekf_tas, pwm1 ... pwm16)"
            ));
        }
        let find = |want: &str| -> Result<Option<usize>, String> {
            let found: Vec<usize> = (0..names.len()).filter(|&i| names[i] == want).collect();
            match found[..] {
                [] => Ok(None),
                [i] => Ok(Some(i)),
                _ => Err(format!("column `{want}` appears twice")),
            }
        };
        let required = |want: &str| find(want)?.ok_or_else(|| format!("missing column `{want}`"));
        let mut values = [None; VALUES];
        for (slot, (name, _)) in values.iter_mut().zip(VALUE_COLUMNS) {
            *slot = find(name)?;
        }
        let present = VALUE_COLUMNS
            .iter()
            .zip(&values)
            .filter(|(_, slot)| slot.is_some())
            .fold(0, |bits, ((_, group), _)| bits | group);
        if let Some(k) =
            (0..VALUES).find(|&k| values[k].is_none() && present & VALUE_COLUMNS[k].1 != 0)
        {
            return Err(format!(
                "missing column `{}`: a group's columns come together",
                VALUE_COLUMNS[k].0
            ));
        }
        let mut pwm = Vec::new();
        for (i, name) in pwm_names.iter().enumerate() {
            match find(name)? {
                Some(c) => pwm.push(c),
                None if i < 4 => return Err(format!("missing column `{name}`")),
                None => break,
            }
        }
        if let Some(hole) = pwm_names[pwm.len()..]
            .iter()
            .find(|n| names.contains(&n.as_str()))
        {
            return Err(format!(
                "pwm columns must run pwm1 ... pwmN without a hole (pwm{} is missing, {hole} is there)",
                pwm.len() + 1
            ));
        }
        Ok(Layout {
            time_us: required("time_us")?,
            frame_count: required("frame_count")?,
            valid: find("valid")?,
            gps_status: find("gps_status")?,
            values,
            pwm,
            present,
        })
    }
}

/// Reads `frames.csv` row by row as frames.
pub struct FramesReader<R: BufRead> {
    lines: io::Lines<R>,
    line: usize,
    layout: Layout,
    width: usize,
}

impl<R: BufRead> FramesReader<R> {
    /// Reads and checks the header.
    pub fn new(input: R) -> Result<Self, FramesCsvError> {
        let mut lines = input.lines();
        let header = lines
            .next()
            .ok_or_else(|| FramesCsvError::Header("the file is empty".into()))?
            .map_err(|e| FramesCsvError::Read(e.to_string()))?;
        let names: Vec<&str> = header.trim_end().split(',').map(str::trim).collect();
        let layout = Layout::new(&names).map_err(FramesCsvError::Header)?;
        Ok(FramesReader {
            lines,
            line: 1,
            width: names.len(),
            layout,
        })
    }

    fn parse(&self, text: &str) -> Result<Frame, String> {
        let cells: Vec<&str> = text.split(',').map(str::trim).collect();
        if cells.len() != self.width {
            return Err(format!(
                "{} cells where the header has {}",
                cells.len(),
                self.width
            ));
        }
        let l = &self.layout;
        let integer = |column: usize, name: &str| {
            cells[column]
                .parse::<u64>()
                .map_err(|_| format!("{name} `{}` is not a whole number", cells[column]))
        };
        let small = |column: usize, name: &str| {
            u32::try_from(integer(column, name)?)
                .map_err(|_| format!("{name} `{}` is above 2^32 - 1", cells[column]))
        };
        let mut frame = Frame {
            time_us: integer(l.time_us, "time_us")?,
            frame_count: small(l.frame_count, "frame_count")?,
            pwm_count: l.pwm.len() as u32,
            ..Frame::EMPTY
        };
        frame.valid = match l.valid {
            Some(c) => small(c, "valid")?,
            None => l.present,
        };
        frame.gps_status = match l.gps_status {
            Some(c) => small(c, "gps_status")?,
            None if frame.valid & VALID_GPS != 0 => gps_status::FIX_3D,
            None => gps_status::NO_GPS,
        };
        for ((slot, column), (name, _)) in
            value_fields(&mut frame).zip(&l.values).zip(VALUE_COLUMNS)
        {
            if let Some(c) = column {
                *slot = cells[*c]
                    .parse::<f64>()
                    .map_err(|_| format!("{name} `{}` is not a number", cells[*c]))?;
            }
        }
        for (i, &c) in l.pwm.iter().enumerate().take(MAX_CHANNELS) {
            frame.pwm[i] = cells[c]
                .parse::<u16>()
                .map_err(|_| format!("pwm{} `{}` is not a PWM value 0..65535", i + 1, cells[c]))?;
        }
        Ok(frame)
    }
}

impl<R: BufRead> Iterator for FramesReader<R> {
    type Item = Result<Frame, FramesCsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let text = match self.lines.next()? {
                Ok(text) => text,
                Err(e) => return Some(Err(FramesCsvError::Read(e.to_string()))),
            };
            self.line += 1;
            if text.trim().is_empty() {
                continue;
            }
            return Some(self.parse(&text).map_err(|message| FramesCsvError::Row {
                line: self.line,
                message,
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::frame::{VALID_SENSORS, VALID_TRUE_STATE};

    #[test]
    fn whole_frames_round_trip_bit_for_bit() {
        let mut f = Frame {
            frame_count: 7,
            time_us: 1_644_230_077_096_643,
            pwm_count: 16,
            valid: VALID_TRUE_STATE | (VALID_SENSORS & !VALID_IMU2),
            gps_status: gps_status::RTK_FIXED,
            ..Frame::EMPTY
        };
        let specials = [
            0.1,
            -1e-300,
            123456.789,
            f64::INFINITY,
            -0.0,
            1.0 / 3.0,
            2e-17,
        ];
        for (k, v) in value_fields(&mut f).enumerate() {
            *v = specials[k % specials.len()] * (k as f64 + 1.0);
        }
        f.gps_velocity_ned[1] = f64::NAN;
        f.pwm[..4].copy_from_slice(&[1000, 1500, 2000, 1234]);
        let mut csv = FramesCsv::new(Vec::new()).unwrap();
        csv.write(&f).unwrap();
        let bytes = csv.finish().unwrap();
        let back: Vec<Frame> = FramesReader::new(bytes.as_slice())
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back.len(), 1);
        let g = back[0];
        assert_eq!(
            (
                g.time_us,
                g.frame_count,
                g.pwm,
                g.pwm_count,
                g.valid,
                g.gps_status
            ),
            (f.time_us, 7, f.pwm, 16, f.valid, f.gps_status)
        );
        let bits = |f: &Frame| values(f).map(f64::to_bits);
        assert_eq!(bits(&g), bits(&f));
    }

    #[test]
    fn a_file_of_the_report_s_states_replays_as_truth() {
        let header = "time_us,frame_count,n,e,d,vn,ve,vd,p,q,r,roll,pitch,yaw,pwm1,pwm2,pwm3,pwm4";
        let row = "10,1,1,2,3,4,5,6,7,8,9,10,11,12,1500,1500,1500,1500";
        let frames: Vec<Frame> = FramesReader::new(format!("{header}\n{row}\n").as_bytes())
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        let f = frames[0];
        assert_eq!(
            f.valid,
            VALID_POSITION | VALID_VELOCITY | VALID_GYRO | VALID_ATTITUDE
        );
        assert_eq!(f.attitude, [10.0, 11.0, 12.0]);
        assert_eq!(f.pwm_count, 4);
    }

    #[test]
    fn bad_files_name_the_problem() {
        let header = "time_us,frame_count,n,e,d,vn,ve,vd,p,q,r,roll,pitch,yaw,pwm1,pwm2,pwm3,pwm4";
        let row = "10,1,0,0,0,0,0,0,0,0,0,0,0,0,1500,1500,1500,1500";
        let ok = format!("{header}\n{row}\n\n{row}\n");
        assert_eq!(FramesReader::new(ok.as_bytes()).unwrap().count(), 2);
        let err = |text: String| match FramesReader::new(text.as_bytes()) {
            Err(e) => e.to_string(),
            Ok(mut r) => r.find_map(Result::err).expect("an error").to_string(),
        };
        assert!(err(format!("{header},pwm6\n")).contains("pwm5"));
        assert!(err(header.replace(",vn", ",speed")).contains("speed"));
        assert!(err(header.replace(",vn", "")).contains("`vn`: a group's columns come together"));
        assert!(err(header.replace(",pwm4", "")).contains("pwm4"));
        assert!(err(format!("{header},n\n")).contains("twice"));
        assert!(err(format!("{header}\n{}\n", row.replace("10,1", "10,x"))).contains("line 2"));
        assert!(
            err(format!(
                "{header}\n{}\n",
                row.replace(",1500,1500,1500,1500", ",1500")
            ))
            .contains("cells")
        );
        assert!(err(format!("{header}\n{},7\n", row)).contains("cells"));
        assert!(err(String::new()).contains("empty"));
    }
}
