//! One physics frame as SIM_JSON has it after `recv_fdm`: the true state and the PWM that
//! produced it, and what the autopilot's own sensors and estimator read at that step.

use iceoryx2::prelude::ZeroCopySend;

/// Most servo channels SITL sends (`SERVO_32_ENABLE=1`).
pub const MAX_CHANNELS: usize = 32;
const _: () = assert!(std::mem::size_of::<[u16; 32]>() == MAX_CHANNELS * 2);

/// IMUs a frame has room for (primary and second).
pub const IMUS: usize = 2;
const _: () = assert!(
    IMUS == 2,
    "the arrays below are written out as 2 for the C header"
);

/// The groups of a frame that can hold values, as bits of its `valid`. The first five are
/// the true state (SIM_JSON's `Aircraft`); the rest are what the autopilot reads.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Validity {
    /// `position_ned` holds the true position.
    Position = 1 << 0,
    /// `velocity_ned` holds the true velocity.
    Velocity = 1 << 1,
    /// `gyro` holds the true body rates.
    Gyro = 1 << 2,
    /// `accel_body` holds the true specific force.
    Accel = 1 << 3,
    /// `attitude` holds the true attitude.
    Attitude = 1 << 4,
    /// `gps_position_ned` and `gps_velocity_ned` hold a 3D fix (`gps_status` says which kind).
    Gps = 1 << 5,
    /// `baro_altitude` holds a reading.
    Baro = 1 << 6,
    /// `imu_gyro[0]` and `imu_accel[0]` hold the primary IMU's readings.
    Imu1 = 1 << 7,
    /// `imu_gyro[1]` and `imu_accel[1]` hold the second IMU's readings.
    Imu2 = 1 << 8,
    /// `ahrs_attitude` holds the autopilot's attitude estimate.
    Ahrs = 1 << 9,
    /// The `ekf_*_ratio` fields hold the autopilot estimator's innovation test ratios.
    Ekf = 1 << 10,
}

/// Bit of [`Validity::Position`].
pub const VALID_POSITION: u32 = Validity::Position as u32;
/// Bit of [`Validity::Velocity`].
pub const VALID_VELOCITY: u32 = Validity::Velocity as u32;
/// Bit of [`Validity::Gyro`].
pub const VALID_GYRO: u32 = Validity::Gyro as u32;
/// Bit of [`Validity::Accel`].
pub const VALID_ACCEL: u32 = Validity::Accel as u32;
/// Bit of [`Validity::Attitude`].
pub const VALID_ATTITUDE: u32 = Validity::Attitude as u32;
/// Bit of [`Validity::Gps`].
pub const VALID_GPS: u32 = Validity::Gps as u32;
/// Bit of [`Validity::Baro`].
pub const VALID_BARO: u32 = Validity::Baro as u32;
/// Bit of [`Validity::Imu1`].
pub const VALID_IMU1: u32 = Validity::Imu1 as u32;
/// Bit of [`Validity::Imu2`].
pub const VALID_IMU2: u32 = Validity::Imu2 as u32;
/// Bit of [`Validity::Ahrs`].
pub const VALID_AHRS: u32 = Validity::Ahrs as u32;
/// Bit of [`Validity::Ekf`].
pub const VALID_EKF: u32 = Validity::Ekf as u32;
/// The groups the true state fills: what the shim sets for every frame SITL applied.
pub const VALID_TRUE_STATE: u32 =
    VALID_POSITION | VALID_VELOCITY | VALID_GYRO | VALID_ACCEL | VALID_ATTITUDE;
/// The groups of what the autopilot reads.
pub const VALID_SENSORS: u32 =
    VALID_GPS | VALID_BARO | VALID_IMU1 | VALID_IMU2 | VALID_AHRS | VALID_EKF;

/// `gps_status` values: ArduPilot's `AP_GPS::GPS_Status`.
pub mod gps_status {
    /// No GPS connected.
    pub const NO_GPS: u32 = 0;
    /// Receiving messages, no fix.
    pub const NO_FIX: u32 = 1;
    /// A 2D fix.
    pub const FIX_2D: u32 = 2;
    /// A 3D fix: the least [`super::VALID_GPS`] stands for.
    pub const FIX_3D: u32 = 3;
    /// A 3D fix with differential corrections.
    pub const DGPS: u32 = 4;
    /// RTK, float ambiguities.
    pub const RTK_FLOAT: u32 = 5;
    /// RTK, fixed ambiguities.
    pub const RTK_FIXED: u32 = 6;
}

/// One physics frame. Fields are ordered so that `repr(C)` inserts no padding.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sitl_observer::Frame@2")]
pub struct Frame {
    /// SITL instance (`-I N`).
    pub instance: u32,
    /// SIM_JSON's `frame_count` of the servo packet that produced this state (wraps at 2^32).
    pub frame_count: u32,
    /// Physics time of the state, us (`Aircraft::time_now_us`).
    pub time_us: u64,
    /// Servo outputs, us (`input.servos`); 0 where ArduPilot does not drive a channel.
    /// (32: the most SITL sends, with `SERVO_32_ENABLE=1`.)
    pub pwm: [u16; 32],
    /// How many entries of `pwm` SITL sent (16 or 32).
    pub pwm_count: u32,
    /// Which groups below hold values: `SITL_VALIDITY_*` bits (`VALID_*` in Rust).
    pub valid: u32,
    /// True position, NED, m from SITL's home (`Aircraft::get_position_relhome()`; SITL's
    /// origin moves with the vehicle once a second, its home stays put).
    pub position_ned: [f64; 3],
    /// True velocity, NED, m/s (`Aircraft::velocity_ef`).
    pub velocity_ned: [f64; 3],
    /// True angular rate, body FRD, rad/s (`Aircraft::gyro`).
    pub gyro: [f64; 3],
    /// True specific force, body FRD, m/s^2 (`Aircraft::accel_body`; about [0, 0, -9.81] at rest).
    pub accel_body: [f64; 3],
    /// True roll, pitch, yaw (ZYX Euler angles of the body-to-earth rotation), rad.
    pub attitude: [f64; 3],
    /// Angular rate each IMU reads, body FRD, rad/s (`AP::ins().get_gyro(i)`; faults included).
    pub imu_gyro: [[f64; 3]; 2],
    /// Specific force each IMU reads, body FRD, m/s^2 (`AP::ins().get_accel(i)`).
    pub imu_accel: [[f64; 3]; 2],
    /// Position the GPS reports, NED, m from SITL's home (`AP::gps().location()`).
    pub gps_position_ned: [f64; 3],
    /// Velocity the GPS reports, NED, m/s (`AP::gps().velocity()`).
    pub gps_velocity_ned: [f64; 3],
    /// Barometric altitude, m above the ground at home, up positive (`AP::baro().get_altitude()`).
    pub baro_altitude: f64,
    /// The autopilot's attitude estimate: roll, pitch, yaw, rad (`AP::ahrs()`).
    pub ahrs_attitude: [f64; 3],
    /// The estimator's velocity innovation test ratio (0 consistent, 1 the gate).
    pub ekf_velocity_ratio: f64,
    /// The estimator's horizontal position innovation test ratio.
    pub ekf_position_ratio: f64,
    /// The estimator's height innovation test ratio.
    pub ekf_height_ratio: f64,
    /// The estimator's magnetometer innovation test ratio per axis.
    pub ekf_magnetometer_ratio: [f64; 3],
    /// The estimator's airspeed innovation test ratio (0 without an airspeed sensor).
    pub ekf_airspeed_ratio: f64,
    /// The GPS's fix kind, ArduPilot's `AP_GPS::GPS_Status` (`AP::gps().status()`): 0 no GPS,
    /// 1 no fix, 2 a 2D fix, 3 a 3D fix, 4 DGPS, 5 RTK float, 6 RTK fixed.
    pub gps_status: u32,
    /// Zero.
    pub reserved: u32,
}

/// The iceoryx2 user header of every frame sample: which publish of which link it is, when and on
/// which CPU it was published. The shim stamps it, so C callers never fill it. The service echoes
/// `link` and `sequence` in the frame's [`Residual`](crate::Residual), so that the shim takes an
/// answer only for the publish it answers; it measures its end-to-end latency from `published_ns`,
/// counts the frames for which it ran on SITL's CPU, and passes `round_trip_ns` on in the residual.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("sitl_observer::FrameStamp@4")]
pub struct FrameStamp {
    /// [`crate::sys::monotonic_ns`] at publish.
    pub published_ns: u64,
    /// The publishing link: a random number drawn when the shim opened (never 0), so that a
    /// restarted SITL, whose frame counts start again, is another link.
    pub link: u64,
    /// The link's count of publishes: 1 for its first frame, one more for each after it.
    pub sequence: u64,
    /// The CPU the publishing thread ran on, [`FrameStamp::UNKNOWN_CPU`] if not known.
    pub publisher_cpu: u32,
    /// [`FrameStamp::COUNTS_SLEEPS`] or zero (a shim of an earlier version, whose field was
    /// reserved and zero).
    pub flags: u32,
    /// The SITL side's round trip of the newest earlier publish whose answer the shim took since
    /// its previous publish: from that publish to the shim holding its residual, ns (0: none).
    pub round_trip_ns: u64,
}

impl FrameStamp {
    /// `publisher_cpu` when the kernel did not tell.
    pub const UNKNOWN_CPU: u32 = u32::MAX;
    /// A flag: the publisher counts itself in the instance's [`crate::rendezvous`] whenever it
    /// sleeps for the answer, so the service notifies only a counted sleeper.
    pub const COUNTS_SLEEPS: u32 = 1;

    /// The stamp of publish `sequence` of `link`, at this moment, from the calling thread's CPU,
    /// with `flags`.
    pub fn now(link: u64, sequence: u64, flags: u32) -> FrameStamp {
        FrameStamp {
            published_ns: crate::sys::monotonic_ns(),
            link,
            sequence,
            publisher_cpu: crate::sys::current_cpu().unwrap_or(Self::UNKNOWN_CPU),
            flags,
            round_trip_ns: 0,
        }
    }
}

/// A new link's identity: random (the kernel's generator), never 0, so that two links, in one
/// process or in two, or a process that reuses a dead one's pid, never share one.
pub fn new_link_id() -> u64 {
    let mut bytes = [0u8; 8];
    let filled = crate::sys::fill_random(&mut bytes);
    let random = u64::from_ne_bytes(bytes);
    if filled && random != 0 {
        random
    } else {
        // no random bytes: the time and the pid still differ between any two links in practice
        (crate::sys::monotonic_ns() ^ (u64::from(std::process::id()) << 40)) | 1
    }
}

impl Frame {
    /// A frame with nothing valid: zero values, no PWM.
    pub const EMPTY: Frame = Frame {
        instance: 0,
        frame_count: 0,
        time_us: 0,
        pwm: [0; MAX_CHANNELS],
        pwm_count: 0,
        valid: 0,
        position_ned: [0.0; 3],
        velocity_ned: [0.0; 3],
        gyro: [0.0; 3],
        accel_body: [0.0; 3],
        attitude: [0.0; 3],
        imu_gyro: [[0.0; 3]; IMUS],
        imu_accel: [[0.0; 3]; IMUS],
        gps_position_ned: [0.0; 3],
        gps_velocity_ned: [0.0; 3],
        baro_altitude: 0.0,
        ahrs_attitude: [0.0; 3],
        ekf_velocity_ratio: 0.0,
        ekf_position_ratio: 0.0,
        ekf_height_ratio: 0.0,
        ekf_magnetometer_ratio: [0.0; 3],
        ekf_airspeed_ratio: 0.0,
        gps_status: gps_status::NO_GPS,
        reserved: 0,
    };

    /// The PWM channels SITL sent.
    pub fn channels(&self) -> &[u16] {
        &self.pwm[..(self.pwm_count as usize).min(MAX_CHANNELS)]
    }
}

impl Default for Frame {
    fn default() -> Self {
        Frame::EMPTY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    /// The layout the C header promises; a change here is a new type version.
    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<Frame>(), 448);
        assert_eq!(align_of::<Frame>(), 8);
        assert_eq!(offset_of!(Frame, instance), 0);
        assert_eq!(offset_of!(Frame, frame_count), 4);
        assert_eq!(offset_of!(Frame, time_us), 8);
        assert_eq!(offset_of!(Frame, pwm), 16);
        assert_eq!(offset_of!(Frame, pwm_count), 80);
        assert_eq!(offset_of!(Frame, valid), 84);
        assert_eq!(offset_of!(Frame, position_ned), 88);
        assert_eq!(offset_of!(Frame, velocity_ned), 112);
        assert_eq!(offset_of!(Frame, gyro), 136);
        assert_eq!(offset_of!(Frame, accel_body), 160);
        assert_eq!(offset_of!(Frame, attitude), 184);
        assert_eq!(offset_of!(Frame, imu_gyro), 208);
        assert_eq!(offset_of!(Frame, imu_accel), 256);
        assert_eq!(offset_of!(Frame, gps_position_ned), 304);
        assert_eq!(offset_of!(Frame, gps_velocity_ned), 328);
        assert_eq!(offset_of!(Frame, baro_altitude), 352);
        assert_eq!(offset_of!(Frame, ahrs_attitude), 360);
        assert_eq!(offset_of!(Frame, ekf_velocity_ratio), 384);
        assert_eq!(offset_of!(Frame, ekf_magnetometer_ratio), 408);
        assert_eq!(offset_of!(Frame, ekf_airspeed_ratio), 432);
        assert_eq!(offset_of!(Frame, gps_status), 440);
        assert_eq!(
            // SAFETY: reading the name the derive wrote; the layout it stands for is pinned above
            unsafe { <Frame as iceoryx2::prelude::ZeroCopySend>::type_name() },
            "sitl_observer::Frame@2"
        );
    }

    #[test]
    fn stamp_layout_is_pinned_and_links_differ() {
        assert_eq!(size_of::<FrameStamp>(), 40);
        assert_eq!(offset_of!(FrameStamp, link), 8);
        assert_eq!(offset_of!(FrameStamp, sequence), 16);
        assert_eq!(offset_of!(FrameStamp, publisher_cpu), 24);
        assert_eq!(offset_of!(FrameStamp, flags), 28);
        assert_eq!(offset_of!(FrameStamp, round_trip_ns), 32);
        assert_eq!(
            // SAFETY: reading the name the derive wrote; the layout it stands for is pinned above
            unsafe { <FrameStamp as iceoryx2::prelude::ZeroCopySend>::type_name() },
            "sitl_observer::FrameStamp@4"
        );
        let links: std::collections::HashSet<u64> = (0..1000).map(|_| new_link_id()).collect();
        assert_eq!(links.len(), 1000);
        assert!(!links.contains(&0));
    }

    #[test]
    fn channels_are_bounded_by_the_count() {
        let mut f = Frame {
            pwm_count: 16,
            ..Frame::EMPTY
        };
        f.pwm[3] = 1500;
        assert_eq!(f.channels().len(), 16);
        assert_eq!(f.channels()[3], 1500);
        f.pwm_count = 1000;
        assert_eq!(f.channels().len(), MAX_CHANNELS);
    }
}
