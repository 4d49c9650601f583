//! Where each measured state comes from in a frame (`[measurement]` in the configuration).
//!
//! SITL's frames carry the true state (SIM_JSON's `Aircraft` members), before SITL's sensor
//! faults, so an ArduPilot run observes the state and sees a fault only through the flight it
//! causes. Frames that also carry the GPS fix and the barometer (the built-in simulator's) can
//! have position, velocity and altitude measured from those sensors instead, as the autopilot
//! sees them: then a GPS glitch or a baro drift enters the measurement itself.

use observer::model::StateVector;
use serde::{Deserialize, Serialize};
use wire::Frame;
use wire::frame::{
    VALID_ATTITUDE, VALID_BARO, VALID_GPS, VALID_GYRO, VALID_POSITION, VALID_VELOCITY,
};

/// A source of north-east position or of velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// The frame's true state.
    #[default]
    State,
    /// The frame's GPS fix.
    Gps,
}

/// A source of the down position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AltitudeSource {
    /// The frame's true state.
    #[default]
    State,
    /// The frame's GPS fix.
    Gps,
    /// The barometer: d = -altitude.
    Baro,
}

/// The sources of the measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sources {
    /// North and east position.
    pub position: Source,
    /// Velocity, all three axes.
    pub velocity: Source,
    /// Down position.
    pub altitude: AltitudeSource,
}

impl Sources {
    /// The frame's measurement in state order; NaN where the source is not marked valid.
    pub fn measure(&self, frame: &Frame) -> StateVector {
        let valid = |bit: u32| frame.valid & bit != 0;
        let group = |bit: u32, v: [f64; 3]| if valid(bit) { v } else { [f64::NAN; 3] };
        let gps_position = group(VALID_GPS, frame.gps_position_ned);
        let [n, e, state_d] = match self.position {
            Source::State => group(VALID_POSITION, frame.position_ned),
            Source::Gps => gps_position,
        };
        let d = match self.altitude {
            AltitudeSource::State if self.position == Source::State => state_d,
            AltitudeSource::State => group(VALID_POSITION, frame.position_ned)[2],
            AltitudeSource::Gps => gps_position[2],
            AltitudeSource::Baro if valid(VALID_BARO) => -frame.baro_altitude,
            AltitudeSource::Baro => f64::NAN,
        };
        let [vn, ve, vd] = match self.velocity {
            Source::State => group(VALID_VELOCITY, frame.velocity_ned),
            Source::Gps => group(VALID_GPS, frame.gps_velocity_ned),
        };
        let [p, q, r] = group(VALID_GYRO, frame.gyro);
        let [roll, pitch, yaw] = group(VALID_ATTITUDE, frame.attitude);
        StateVector::from([n, e, d, vn, ve, vd, p, q, r, roll, pitch, yaw])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::frame::VALID_TRUE_STATE;

    #[test]
    fn each_source_reads_its_field_and_an_invalid_one_reads_nan() {
        let f = Frame {
            valid: VALID_TRUE_STATE | VALID_GPS | VALID_BARO,
            position_ned: [1.0, 2.0, -3.0],
            velocity_ned: [0.1, 0.2, 0.3],
            gps_position_ned: [1.5, 2.5, -3.5],
            gps_velocity_ned: [0.15, 0.25, 0.35],
            baro_altitude: 3.25,
            ..Frame::EMPTY
        };
        let y = Sources::default().measure(&f);
        assert_eq!(y.as_slice()[..6], [1.0, 2.0, -3.0, 0.1, 0.2, 0.3]);
        let sensors = Sources {
            position: Source::Gps,
            velocity: Source::Gps,
            altitude: AltitudeSource::Baro,
        };
        let y = sensors.measure(&f);
        assert_eq!(y.as_slice()[..6], [1.5, 2.5, -3.25, 0.15, 0.25, 0.35]);
        let mixed = Sources {
            position: Source::Gps,
            altitude: AltitudeSource::State,
            ..Sources::default()
        };
        assert_eq!(mixed.measure(&f)[2], -3.0);
        let no_fix = Frame {
            valid: VALID_TRUE_STATE,
            ..f
        };
        let y = sensors.measure(&no_fix);
        assert!(y.as_slice()[..6].iter().all(|v| v.is_nan()));
        assert_eq!(y[6], 0.0);
    }
}
