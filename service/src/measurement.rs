//! What each output channel reads in a frame: the groups of what the autopilot reads (primary
//! IMU, GPS, barometer, attitude estimate), or the true state as the report measured it.
//!
//! SITL's frames carry both: the shim fills the true state from SIM_JSON's `Aircraft` and the
//! sensor groups from ArduPilot's own sensor libraries, so the configuration chooses what the
//! observer takes (`[observer] measured`) and the frame is the same either way.

use observer::output::{N_OUTPUTS, Output, OutputVector};
use wire::Frame;
use wire::frame::{
    VALID_AHRS, VALID_ATTITUDE, VALID_BARO, VALID_GPS, VALID_GYRO, VALID_IMU1, VALID_POSITION,
    VALID_VELOCITY,
};

/// The frame group (a `VALID_*` bit) that holds a channel.
pub const fn group(channel: Output) -> u32 {
    use Output::*;
    match channel {
        GpsN | GpsE | GpsD | GpsVn | GpsVe | GpsVd => VALID_GPS,
        BaroAlt => VALID_BARO,
        GyroX | GyroY | GyroZ | AccelX | AccelY | AccelZ => VALID_IMU1,
        AhrsRoll | AhrsPitch | AhrsYaw => VALID_AHRS,
        N | E | D => VALID_POSITION,
        Vn | Ve | Vd => VALID_VELOCITY,
        P | Q | R => VALID_GYRO,
        Roll | Pitch | Yaw => VALID_ATTITUDE,
    }
}

/// The groups a set of channels needs, as `VALID_*` bits.
pub fn groups(channels: &[Output]) -> u32 {
    channels.iter().fold(0, |bits, c| bits | group(*c))
}

/// Every channel's value in the frame ([`Output::ALL`] order), NaN where its group is not valid.
pub fn measure(frame: &Frame) -> OutputVector {
    let f = frame;
    let values: [f64; N_OUTPUTS] = [
        f.gps_position_ned[0],
        f.gps_position_ned[1],
        f.gps_position_ned[2],
        f.gps_velocity_ned[0],
        f.gps_velocity_ned[1],
        f.gps_velocity_ned[2],
        f.baro_altitude,
        f.imu_gyro[0][0],
        f.imu_gyro[0][1],
        f.imu_gyro[0][2],
        f.imu_accel[0][0],
        f.imu_accel[0][1],
        f.imu_accel[0][2],
        f.ahrs_attitude[0],
        f.ahrs_attitude[1],
        f.ahrs_attitude[2],
        f.position_ned[0],
        f.position_ned[1],
        f.position_ned[2],
        f.velocity_ned[0],
        f.velocity_ned[1],
        f.velocity_ned[2],
        f.gyro[0],
        f.gyro[1],
        f.gyro[2],
        f.attitude[0],
        f.attitude[1],
        f.attitude[2],
    ];
    OutputVector::from_fn(|i, _| {
        if f.valid & group(Output::ALL[i]) != 0 {
            values[i]
        } else {
            f64::NAN
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::frame::{VALID_SENSORS, VALID_TRUE_STATE};

    /// Each channel reads its own field: a frame whose every value is distinct reads back into
    /// 28 distinct channels, each from the group it belongs to.
    #[test]
    fn each_channel_reads_its_field_and_an_invalid_group_reads_nan() {
        let mut f = Frame {
            valid: VALID_TRUE_STATE | VALID_SENSORS,
            ..Frame::EMPTY
        };
        let mut next = 0.0;
        let mut fill = |v: &mut [f64]| {
            for x in v {
                next += 1.0;
                *x = next;
            }
        };
        fill(&mut f.position_ned);
        fill(&mut f.velocity_ned);
        fill(&mut f.gyro);
        fill(&mut f.accel_body);
        fill(&mut f.attitude);
        fill(&mut f.imu_gyro[0]);
        fill(&mut f.imu_accel[0]);
        fill(&mut f.gps_position_ned);
        fill(&mut f.gps_velocity_ned);
        fill(std::slice::from_mut(&mut f.baro_altitude));
        fill(&mut f.ahrs_attitude);
        let y = measure(&f);
        assert_eq!(y[Output::GpsN.index()], f.gps_position_ned[0]);
        assert_eq!(y[Output::GpsVd.index()], f.gps_velocity_ned[2]);
        assert_eq!(y[Output::BaroAlt.index()], f.baro_altitude);
        assert_eq!(y[Output::GyroZ.index()], f.imu_gyro[0][2]);
        assert_eq!(y[Output::AccelX.index()], f.imu_accel[0][0]);
        assert_eq!(y[Output::AhrsPitch.index()], f.ahrs_attitude[1]);
        assert_eq!(y[Output::E.index()], f.position_ned[1]);
        assert_eq!(y[Output::R.index()], f.gyro[2]);
        assert_eq!(y[Output::Yaw.index()], f.attitude[2]);
        let mut distinct: Vec<u64> = y.iter().map(|v| v.to_bits()).collect();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), N_OUTPUTS);
        let no_fix = Frame {
            valid: f.valid & !VALID_GPS,
            ..f
        };
        let y = measure(&no_fix);
        for c in Output::ALL {
            assert_eq!(y[c.index()].is_nan(), group(c) == VALID_GPS, "{c}");
        }
        assert_eq!(
            groups(Output::TRUTH),
            VALID_TRUE_STATE & !wire::frame::VALID_ACCEL
        );
    }
}
