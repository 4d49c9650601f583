//! The observer's state: its 12 states by name and unit, the vector's size, and angle wrapping.

use std::f64::consts::PI;
use std::fmt;

use serde::{Deserialize, Serialize};

/// Number of states: position NED, velocity NED, body rates, Euler angles.
pub const N_STATES: usize = 12;
/// Number of virtual inputs: total thrust and the three body torques.
pub const N_INPUTS: usize = 4;

/// One of the 12 states, in the report's order `[n, e, d, vn, ve, vd, p, q, r, roll, pitch, yaw]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// North position, m.
    N,
    /// East position, m.
    E,
    /// Down position, m.
    D,
    /// North velocity, m/s.
    Vn,
    /// East velocity, m/s.
    Ve,
    /// Down velocity, m/s.
    Vd,
    /// Body roll rate, rad/s.
    P,
    /// Body pitch rate, rad/s.
    Q,
    /// Body yaw rate, rad/s.
    R,
    /// Roll angle, rad.
    Roll,
    /// Pitch angle, rad.
    Pitch,
    /// Yaw angle, rad (wrapped to [-pi, pi)).
    Yaw,
}

impl State {
    /// All channels in state order.
    pub const ALL: [State; N_STATES] = [
        State::N,
        State::E,
        State::D,
        State::Vn,
        State::Ve,
        State::Vd,
        State::P,
        State::Q,
        State::R,
        State::Roll,
        State::Pitch,
        State::Yaw,
    ];

    /// Position of this channel in the state vector.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Short lowercase name, as used in configuration files and CSV headers.
    pub const fn name(self) -> &'static str {
        match self {
            State::N => "n",
            State::E => "e",
            State::D => "d",
            State::Vn => "vn",
            State::Ve => "ve",
            State::Vd => "vd",
            State::P => "p",
            State::Q => "q",
            State::R => "r",
            State::Roll => "roll",
            State::Pitch => "pitch",
            State::Yaw => "yaw",
        }
    }

    /// Physical unit of the channel.
    pub const fn unit(self) -> &'static str {
        match self {
            State::N | State::E | State::D => "m",
            State::Vn | State::Ve | State::Vd => "m/s",
            State::P | State::Q | State::R => "rad/s",
            State::Roll | State::Pitch | State::Yaw => "rad",
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Wraps an angle to [-pi, pi).
pub fn wrap_angle(angle: f64) -> f64 {
    if (-PI..PI).contains(&angle) {
        return angle; // the per-frame case: no division
    }
    let wrapped = angle - 2.0 * PI * ((angle + PI) / (2.0 * PI)).floor();
    // the product may round to just outside the interval
    if wrapped >= PI {
        wrapped - 2.0 * PI
    } else if wrapped < -PI {
        wrapped + 2.0 * PI
    } else {
        wrapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_are_in_state_order() {
        for (i, c) in State::ALL.into_iter().enumerate() {
            assert_eq!(c.index(), i);
        }
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        assert_eq!(wrap_angle(PI), -PI);
        assert_eq!(wrap_angle(-PI), -PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-15);
        for k in -1000..1000 {
            let a = k as f64 * 0.0137;
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            let turns = (a - w) / (2.0 * PI);
            assert!((turns - turns.round()).abs() < 1e-9);
        }
    }
}
