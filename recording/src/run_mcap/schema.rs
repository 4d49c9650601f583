//! The file's ROS 2 message schemas (`ros2msg`), and the frame's fields in its schema's order.

use wire::{Alarm, Frame, RejectReason, Status};

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// The frame's schema: wire::Frame's fields, in an order CDR packs without padding.
pub(super) const FRAME_SCHEMA: &str = "\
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
pub(super) const EVENT_SCHEMA: &str = "\
# An alarm raised or cleared.
uint64 time_us # physics time, us
uint32 instance # the SITL instance
uint32 frame # SIM_JSON's frame count
uint8 raised # 1 raised, 0 cleared
uint64 alarm # the class's bit
uint64 alarms # the alarms standing after it, one bit each
string class # the class's name
string standing # the alarms standing after it, by name (gps+baro; - for none)
uint32 test # the test that opened a raise's decision: 0 none, 1 jump, 2 cusum, 3 variance, 4 onset
uint32 signal # the residual it fired on: 0-15 the sensor channels (gps_n ... ahrs_yaw), 16-18 the fix steps (n, e, d), 19 baro_gps, 20 accel_gps; 4294967295 none
uint64 candidates # for an unexplained alarm beside another, the bits of the classes it could not tell apart
float64 statistic # the test's statistic (sigmas, a CUSUM sum or a variance ratio; NaN: none)
float64 threshold # its threshold, in the same unit
string why # the evidence in words (onset of accel_z at 24.17 (threshold 4.00), accel or actuator)
";

/// The gap's schema.
pub(super) const GAP_SCHEMA: &str = "\
# Frames the recording lacks, between two it holds.
uint32 instance # the SITL instance
uint32 after_frame # the frame kept before the gap
uint32 before_frame # the frame kept after it (one past the last missed, if the run ended in it)
uint64 frames # frames missed
uint64 from_us # physics time of the frame before, us
uint64 to_us # physics time of the frame after, us
";

/// A schema of the frame head and one float64 per `(name, unit)`, each described by `describe`.
pub(super) fn channels_schema<'a>(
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
pub(super) fn status_schema() -> String {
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
    text += "uint64 round_trip_ns # SITL's round trip of an earlier publish, as its shim reported it with this frame, ns (0: none)\n";
    for a in Alarm::ALL {
        text += &format!("uint8 {a} # 1 while the {a} alarm stands\n");
    }
    text
}

/// A name as a ROS constant: `frame-gap` -> `FRAME_GAP`.
fn constant(name: &str) -> String {
    name.to_uppercase().replace('-', "_")
}

/// The frame's fields, in [`FRAME_SCHEMA`]'s order.
pub(super) fn write_frame(w: &mut CdrWriter<'_>, f: &Frame) {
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

pub(super) fn read_frame(r: &mut CdrReader<'_>) -> Result<Frame, CdrError> {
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
