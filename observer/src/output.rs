//! The output model: what each sensor should read for a state and an input, `y = h(x, u)`, and
//! its linearisation at hover, `y ~ h(xe, ue) + C (x - xe) + D (u - ue)`.
//!
//! The channels are the sensors the autopilot reads (GPS position and velocity, barometric
//! altitude, gyro, accelerometer, the autopilot's attitude estimate) and, as the report measured
//! them, the 12 true states. In NED with the model of `shared/reference/observer-model.md`:
//!
//! - GPS: `[n, e, d]` and `[vn, ve, vd]`; barometer: `-d` (up positive, from the origin);
//! - gyro: the body rates `[p, q, r]`; attitude estimate: `[roll, pitch, yaw]`;
//! - accelerometer: the specific force in the body frame, `f = R^T (dv/dt - g e3)`. With
//!   `m dv/dt = -R e3 uf - kt v + m g e3` this is `f = -e3 uf / m - (kt / m) R^T v`: it does not
//!   see the attitude (a multirotor's accelerometer reads "level" in any steady tilt), only the
//!   thrust the PWM commands and the drag. At hover `C` has `-(kt / m) Rz(psi0)^T` on the
//!   velocity and `D` has `-1 / m` from `uf` to the vertical axis: an accelerometer bias shows in
//!   the residual at once, whatever the observer does with the other channels.

use std::fmt;
use std::str::FromStr;

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::model::{InputVector, StateVector};
use crate::params::Params;
use crate::state::{N_INPUTS, N_STATES, State};

/// Number of output channels: 16 sensor channels and the 12 true states.
pub const N_OUTPUTS: usize = 28;

/// A vector over all output channels, in [`Output::ALL`] order.
pub type OutputVector = SVector<f64, N_OUTPUTS>;
/// The output matrix C over all channels (28 x 12).
pub type OutputMatrix = SMatrix<f64, N_OUTPUTS, N_STATES>;
/// The feedthrough matrix D over all channels (28 x 4).
pub type FeedthroughMatrix = SMatrix<f64, N_OUTPUTS, N_INPUTS>;

/// The sensor an output channel belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Sensor {
    /// GPS position and velocity.
    Gps,
    /// Barometric altitude.
    Baro,
    /// The primary IMU's gyro.
    Gyro,
    /// The primary IMU's accelerometer.
    Accel,
    /// The autopilot's attitude estimate.
    Ahrs,
    /// The simulator's true state (the report's measurement).
    Truth,
}

impl Sensor {
    /// Lowercase name.
    pub const fn name(self) -> &'static str {
        match self {
            Sensor::Gps => "gps",
            Sensor::Baro => "baro",
            Sensor::Gyro => "gyro",
            Sensor::Accel => "accel",
            Sensor::Ahrs => "ahrs",
            Sensor::Truth => "truth",
        }
    }
}

/// What an output channel reads, the way dashboards and figures group channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Quantity {
    /// A position or height, m.
    Position,
    /// A velocity, m/s.
    Velocity,
    /// An angular rate, rad/s.
    Rates,
    /// A specific force, m/s^2.
    Acceleration,
    /// An attitude angle, rad.
    Attitude,
}

impl Quantity {
    /// Every quantity, in the order dashboards and figures show them.
    pub const ALL: [Quantity; 5] = [
        Quantity::Position,
        Quantity::Velocity,
        Quantity::Rates,
        Quantity::Acceleration,
        Quantity::Attitude,
    ];

    /// Lowercase name.
    pub const fn name(self) -> &'static str {
        match self {
            Quantity::Position => "position",
            Quantity::Velocity => "velocity",
            Quantity::Rates => "rates",
            Quantity::Acceleration => "acceleration",
            Quantity::Attitude => "attitude",
        }
    }
}

/// One output channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)] // each variant is named for what it reads; `unit` and `name` say the rest
pub enum Output {
    GpsN,
    GpsE,
    GpsD,
    GpsVn,
    GpsVe,
    GpsVd,
    BaroAlt,
    GyroX,
    GyroY,
    GyroZ,
    AccelX,
    AccelY,
    AccelZ,
    AhrsRoll,
    AhrsPitch,
    AhrsYaw,
    N,
    E,
    D,
    Vn,
    Ve,
    Vd,
    P,
    Q,
    R,
    Roll,
    Pitch,
    Yaw,
}

impl Output {
    /// Every channel, in the order of [`OutputVector`] and of the wire's residual.
    pub const ALL: [Output; N_OUTPUTS] = [
        Output::GpsN,
        Output::GpsE,
        Output::GpsD,
        Output::GpsVn,
        Output::GpsVe,
        Output::GpsVd,
        Output::BaroAlt,
        Output::GyroX,
        Output::GyroY,
        Output::GyroZ,
        Output::AccelX,
        Output::AccelY,
        Output::AccelZ,
        Output::AhrsRoll,
        Output::AhrsPitch,
        Output::AhrsYaw,
        Output::N,
        Output::E,
        Output::D,
        Output::Vn,
        Output::Ve,
        Output::Vd,
        Output::P,
        Output::Q,
        Output::R,
        Output::Roll,
        Output::Pitch,
        Output::Yaw,
    ];

    /// The preset `"sensors"`: what the autopilot reads (the first 16 channels).
    pub const SENSORS: &'static [Output] = Output::ALL.split_at(16).0;

    /// The preset `"truth"`: the 12 true states, as the report measured them.
    pub const TRUTH: &'static [Output] = Output::ALL.split_at(16).1;

    /// The channels a preset name stands for: `"sensors"` or `"truth"`.
    pub fn preset(name: &str) -> Option<&'static [Output]> {
        match name {
            "sensors" => Some(Output::SENSORS),
            "truth" => Some(Output::TRUTH),
            _ => None,
        }
    }

    /// Position in [`OutputVector`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The sensor it belongs to.
    pub const fn sensor(self) -> Sensor {
        use Output::*;
        match self {
            GpsN | GpsE | GpsD | GpsVn | GpsVe | GpsVd => Sensor::Gps,
            BaroAlt => Sensor::Baro,
            GyroX | GyroY | GyroZ => Sensor::Gyro,
            AccelX | AccelY | AccelZ => Sensor::Accel,
            AhrsRoll | AhrsPitch | AhrsYaw => Sensor::Ahrs,
            _ => Sensor::Truth,
        }
    }

    /// The quantity it reads (a truth channel reads the same quantity as its sensors).
    pub const fn quantity(self) -> Quantity {
        use Output::*;
        match self {
            GpsN | GpsE | GpsD | BaroAlt | N | E | D => Quantity::Position,
            GpsVn | GpsVe | GpsVd | Vn | Ve | Vd => Quantity::Velocity,
            GyroX | GyroY | GyroZ | P | Q | R => Quantity::Rates,
            AccelX | AccelY | AccelZ => Quantity::Acceleration,
            AhrsRoll | AhrsPitch | AhrsYaw | Roll | Pitch | Yaw => Quantity::Attitude,
        }
    }

    /// The true state a truth channel reads.
    pub const fn state(self) -> Option<State> {
        let i = self.index();
        if i >= 16 {
            Some(State::ALL[i - 16])
        } else {
            None
        }
    }

    /// Whether the channel is an angle (its residual is wrapped to [-pi, pi)).
    pub const fn is_angle(self) -> bool {
        use Output::*;
        matches!(self, AhrsRoll | AhrsPitch | AhrsYaw | Roll | Pitch | Yaw)
    }

    /// Lowercase name, as configuration files and CSV headers write it.
    pub const fn name(self) -> &'static str {
        use Output::*;
        match self {
            GpsN => "gps_n",
            GpsE => "gps_e",
            GpsD => "gps_d",
            GpsVn => "gps_vn",
            GpsVe => "gps_ve",
            GpsVd => "gps_vd",
            BaroAlt => "baro_alt",
            GyroX => "gyro_x",
            GyroY => "gyro_y",
            GyroZ => "gyro_z",
            AccelX => "accel_x",
            AccelY => "accel_y",
            AccelZ => "accel_z",
            AhrsRoll => "ahrs_roll",
            AhrsPitch => "ahrs_pitch",
            AhrsYaw => "ahrs_yaw",
            other => match other.state() {
                Some(c) => c.name(),
                None => unreachable!(),
            },
        }
    }

    /// Physical unit.
    pub const fn unit(self) -> &'static str {
        use Output::*;
        match self {
            GpsN | GpsE | GpsD | BaroAlt => "m",
            GpsVn | GpsVe | GpsVd => "m/s",
            GyroX | GyroY | GyroZ => "rad/s",
            AccelX | AccelY | AccelZ => "m/s^2",
            AhrsRoll | AhrsPitch | AhrsYaw => "rad",
            other => match other.state() {
                Some(c) => c.unit(),
                None => unreachable!(),
            },
        }
    }
}

impl fmt::Display for Output {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no output channel.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown output channel `{0}` (sensors: gps_n gps_e gps_d gps_vn gps_ve gps_vd baro_alt gyro_x gyro_y gyro_z accel_x accel_y accel_z ahrs_roll ahrs_pitch ahrs_yaw; true states: n e d vn ve vd p q r roll pitch yaw)"
)]
pub struct UnknownOutput(pub String);

impl FromStr for Output {
    type Err = UnknownOutput;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Output::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| UnknownOutput(s.to_owned()))
    }
}

/// Channels as a flag names them: a preset (`sensors`, `truth`), or channel names separated by
/// commas (`gps_n,baro_alt`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputList(pub Vec<Output>);

impl FromStr for OutputList {
    type Err = UnknownOutput;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        if let Some(preset) = Output::preset(text) {
            return Ok(OutputList(preset.to_vec()));
        }
        text.split(',')
            .map(|name| name.trim().parse::<Output>())
            .collect::<Result<_, _>>()
            .map(OutputList)
    }
}

/// What every channel reads for state `x` under input `u`: the nonlinear sensor model.
pub fn outputs(params: &Params, x: &StateVector, u: &InputVector) -> OutputVector {
    let (m, kt) = (params.mass, params.linear_drag);
    let (sphi, cphi) = x[9].sin_cos();
    let (sth, cth) = x[10].sin_cos();
    let (spsi, cpsi) = x[11].sin_cos();
    // R^T v, with R = Rz(psi) Ry(theta) Rx(phi) (body to earth)
    let (vn, ve, vd) = (x[3], x[4], x[5]);
    let v1 = cpsi * vn + spsi * ve; // Rz^T v
    let v2 = -spsi * vn + cpsi * ve;
    let w1 = cth * v1 - sth * vd; // Ry^T
    let w3 = sth * v1 + cth * vd;
    let body = [w1, cphi * v2 + sphi * w3, -sphi * v2 + cphi * w3]; // Rx^T
    let mut y = OutputVector::zeros();
    for i in 0..6 {
        y[i] = x[i]; // GPS position and velocity
    }
    y[Output::BaroAlt.index()] = -x[2];
    for i in 0..3 {
        y[Output::GyroX.index() + i] = x[6 + i];
        y[Output::AccelX.index() + i] = -kt / m * body[i];
        y[Output::AhrsRoll.index() + i] = x[9 + i];
    }
    y[Output::AccelZ.index()] -= u[0] / m;
    y.fixed_rows_mut::<N_STATES>(16).copy_from(x);
    y
}

/// The Jacobians `(C, D)` of [`outputs`] at hover with yaw `psi0`, in closed form.
pub fn linearise_outputs_at_hover(params: &Params, psi0: f64) -> (OutputMatrix, FeedthroughMatrix) {
    let (m, kt) = (params.mass, params.linear_drag);
    let (spsi, cpsi) = psi0.sin_cos();
    let mut c = OutputMatrix::zeros();
    for i in 0..6 {
        c[(i, i)] = 1.0;
    }
    c[(Output::BaroAlt.index(), 2)] = -1.0;
    for i in 0..3 {
        c[(Output::GyroX.index() + i, 6 + i)] = 1.0;
        c[(Output::AhrsRoll.index() + i, 9 + i)] = 1.0;
    }
    // -(kt / m) Rz(psi0)^T on the velocity (level, at rest: the attitude does not enter)
    let ax = Output::AccelX.index();
    c[(ax, 3)] = -kt / m * cpsi;
    c[(ax, 4)] = -kt / m * spsi;
    c[(ax + 1, 3)] = kt / m * spsi;
    c[(ax + 1, 4)] = -kt / m * cpsi;
    c[(ax + 2, 5)] = -kt / m;
    for i in 0..N_STATES {
        c[(16 + i, i)] = 1.0;
    }
    let mut d = FeedthroughMatrix::zeros();
    d[(Output::AccelZ.index(), 0)] = -1.0 / m;
    (c, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{hover_input, hover_state};

    #[test]
    fn a_list_of_channels_is_a_preset_or_names() {
        assert_eq!("sensors".parse::<OutputList>().unwrap().0, Output::SENSORS);
        assert_eq!(
            "gps_n, baro_alt".parse::<OutputList>().unwrap().0,
            [Output::GpsN, Output::BaroAlt]
        );
        assert_eq!("gps_n,nope".parse::<OutputList>().unwrap_err().0, "nope");
    }

    #[test]
    fn names_round_trip_in_wire_order_and_presets_split_the_channels() {
        for (i, c) in Output::ALL.into_iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(c.name().parse::<Output>().unwrap(), c);
        }
        assert_eq!(Output::SENSORS.len(), 16);
        assert!(Output::SENSORS.iter().all(|c| c.sensor() != Sensor::Truth));
        assert_eq!(Output::TRUTH.len(), 12);
        for (c, s) in Output::TRUTH.iter().zip(State::ALL) {
            assert_eq!(c.state(), Some(s));
            assert_eq!(c.name(), s.name());
        }
        assert!("gps".parse::<Output>().is_err());
    }

    #[test]
    fn at_rest_the_accelerometer_reads_minus_g_and_the_baro_the_height() {
        let p = Params::default();
        let y = outputs(&p, &hover_state([3.0, -4.0, -100.0], 1.0), &hover_input(&p));
        assert!((y[Output::AccelZ.index()] + p.gravity).abs() < 1e-12);
        assert_eq!(y[Output::AccelX.index()], 0.0);
        assert_eq!(y[Output::BaroAlt.index()], 100.0);
        assert_eq!(y[Output::AhrsYaw.index()], 1.0);
    }
}
