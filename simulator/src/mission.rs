//! Missions: take off, fly waypoints (each with its altitude, heading, speed and hold), land
//! where it started. Built-in missions are chosen by name, like scenarios; a TOML file gives any
//! other; `random` draws a new flight from a seed, so that a campaign flies many different ones.
//!
//! ```toml
//! altitude = 30.0          # take-off altitude, m above home
//! [[waypoint]]
//! n = 60.0                 # m north of home
//! e = 0.0                  # m east of home
//! altitude = 40.0          # optional: the take-off altitude
//! yaw_deg = 90.0           # optional: heading while flying there, degrees (0: north)
//! speed = 6.0              # optional: largest horizontal speed, m/s
//! hold_s = 5.0             # optional: seconds to stay once there
//! ```

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::controller::Setpoint;
use crate::estimator::Estimate;

/// One waypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// North of home, m.
    pub n: f64,
    /// East of home, m.
    pub e: f64,
    /// Altitude above home, m (default: the mission's).
    #[serde(default)]
    pub altitude: Option<f64>,
    /// Heading while flying there, degrees from north.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Largest horizontal speed, m/s.
    #[serde(default = "default_speed")]
    pub speed: f64,
    /// Seconds to stay once there.
    #[serde(default)]
    pub hold_s: f64,
}

fn default_speed() -> f64 {
    6.0
}

impl Waypoint {
    fn at(n: f64, e: f64) -> Waypoint {
        Waypoint {
            n,
            e,
            altitude: None,
            yaw_deg: 0.0,
            speed: default_speed(),
            hold_s: 0.0,
        }
    }
}

/// A mission as a file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Take-off altitude, m above home.
    pub altitude: f64,
    /// The waypoints, in order.
    #[serde(default)]
    pub waypoint: Vec<Waypoint>,
}

/// A mission that cannot be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    /// The TOML is malformed or has an unknown key.
    #[error("{0}")]
    Syntax(String),
    /// A value is out of range.
    #[error("{0}")]
    Value(String),
    /// A built-in name that does not exist.
    #[error("unknown mission `{0}` (square, hover, fast, turns, climb, random, or a TOML file)")]
    Unknown(String),
}

/// The built-in missions' names.
pub const BUILTIN: [&str; 6] = ["square", "hover", "fast", "turns", "climb", "random"];

impl Plan {
    /// Parses and checks a mission file.
    pub fn from_toml_str(text: &str) -> Result<Plan, MissionError> {
        let plan: Plan =
            observer::config::parse_toml(text).map_err(|e| MissionError::Syntax(e.to_string()))?;
        plan.validate()?;
        Ok(plan)
    }

    /// Checks every number.
    pub fn validate(&self) -> Result<(), MissionError> {
        let bad = |m: String| Err(MissionError::Value(m));
        if !(self.altitude.is_finite() && self.altitude >= 2.0) {
            return bad(format!("altitude = {} must be 2 m or more", self.altitude));
        }
        for (i, w) in self.waypoint.iter().enumerate() {
            let k = i + 1;
            if !(w.n.is_finite() && w.e.is_finite() && w.yaw_deg.is_finite()) {
                return bad(format!("waypoint {k}: n, e and yaw_deg must be finite"));
            }
            if let Some(a) = w.altitude
                && !(a.is_finite() && a >= 2.0)
            {
                return bad(format!("waypoint {k}: altitude = {a} must be 2 m or more"));
            }
            if !(w.speed.is_finite() && w.speed > 0.0 && w.speed <= 20.0) {
                return bad(format!(
                    "waypoint {k}: speed = {} must be in (0, 20] m/s",
                    w.speed
                ));
            }
            if !(w.hold_s.is_finite() && w.hold_s >= 0.0) {
                return bad(format!(
                    "waypoint {k}: hold_s = {} must be 0 or more",
                    w.hold_s
                ));
            }
        }
        Ok(())
    }

    /// A built-in mission; `seed` draws the `random` one (the others do not use it).
    pub fn builtin(name: &str, seed: u64) -> Result<Plan, MissionError> {
        let plan = |altitude, waypoint| Plan { altitude, waypoint };
        Ok(match name {
            // the report's: take-off to 100 m, a 60 m square
            "square" => plan(
                100.0,
                [[60.0, 0.0], [60.0, 60.0], [0.0, 60.0], [0.0, 0.0]]
                    .map(|[n, e]| Waypoint::at(n, e))
                    .to_vec(),
            ),
            "hover" => plan(
                30.0,
                vec![Waypoint {
                    hold_s: 90.0,
                    ..Waypoint::at(0.0, 0.0)
                }],
            ),
            "fast" => plan(
                50.0,
                [[150.0, 0.0], [150.0, 150.0], [0.0, 150.0], [0.0, 0.0]]
                    .map(|[n, e]| Waypoint {
                        speed: 12.0,
                        ..Waypoint::at(n, e)
                    })
                    .to_vec(),
            ),
            // the heading turns at each corner: the observer's yaw scheduling at work
            "turns" => plan(
                40.0,
                [
                    (60.0, 0.0, 0.0),
                    (60.0, 60.0, 90.0),
                    (0.0, 60.0, 180.0),
                    (0.0, 0.0, 270.0),
                ]
                .map(|(n, e, yaw_deg)| Waypoint {
                    yaw_deg,
                    hold_s: 5.0,
                    ..Waypoint::at(n, e)
                })
                .to_vec(),
            ),
            "climb" => plan(
                20.0,
                [
                    (40.0, 0.0, 80.0),
                    (40.0, 40.0, 30.0),
                    (0.0, 40.0, 100.0),
                    (0.0, 0.0, 20.0),
                ]
                .map(|(n, e, altitude)| Waypoint {
                    altitude: Some(altitude),
                    ..Waypoint::at(n, e)
                })
                .to_vec(),
            ),
            "random" => Plan::random(seed),
            other => return Err(MissionError::Unknown(other.to_owned())),
        })
    }

    /// A flight drawn from `seed`: 3 to 6 waypoints within 150 m of home, altitudes 15 to 120 m,
    /// headings anywhere, speeds 2 to 12 m/s, some holds; then home.
    pub fn random(seed: u64) -> Plan {
        let mut rng = StdRng::seed_from_u64(seed ^ 0x6d15_5103);
        let count = rng.random_range(3..=6);
        let mut waypoint: Vec<Waypoint> = (0..count)
            .map(|_| Waypoint {
                n: rng.random_range(-150.0..150.0),
                e: rng.random_range(-150.0..150.0),
                altitude: Some(rng.random_range(15.0..120.0)),
                yaw_deg: rng.random_range(-180.0..180.0),
                speed: rng.random_range(2.0..12.0),
                hold_s: if rng.random_bool(0.3) {
                    rng.random_range(2.0..15.0)
                } else {
                    0.0
                },
            })
            .collect();
        waypoint.push(Waypoint::at(0.0, 0.0));
        Plan {
            altitude: rng.random_range(15.0..60.0),
            waypoint,
        }
    }
}

/// Where a mission stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Armed on the ground, motors idling.
    Armed,
    /// Climbing to the mission altitude.
    Takeoff,
    /// Flying to waypoint `n` (0-based).
    Waypoint(usize),
    /// Descending to the ground.
    Land,
    /// On the ground, disarmed.
    Landed,
}

/// A plan being flown.
#[derive(Debug, Clone)]
pub struct Mission {
    plan: Plan,
    /// Seconds armed on the ground before take-off.
    pub arm_s: f64,
    phase: Phase,
    since: f64,
    /// When the current waypoint was reached.
    arrived: Option<f64>,
}

impl Default for Mission {
    /// The report's take-off to 100 m, then a 60 m square.
    fn default() -> Self {
        Mission::new(Plan::builtin("square", 0).expect("a built-in mission"))
    }
}

impl Mission {
    /// A mission flying `plan`.
    pub fn new(plan: Plan) -> Mission {
        Mission {
            plan,
            arm_s: 2.0,
            phase: Phase::Armed,
            since: 0.0,
            arrived: None,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Advances the mission from the estimate at time `t`; the setpoint to fly, or none to idle
    /// on the ground.
    pub fn update(&mut self, t: f64, est: &Estimate, on_ground: bool) -> Option<Setpoint> {
        let p = est.position;
        let plan = &self.plan;
        let target = |w: &Waypoint| Vector3::new(w.n, w.e, -w.altitude.unwrap_or(plan.altitude));
        let next = match self.phase {
            Phase::Armed if t >= self.arm_s => Some(Phase::Takeoff),
            Phase::Takeoff if (-p.z - plan.altitude).abs() < 1.0 => {
                Some(if plan.waypoint.is_empty() {
                    Phase::Land
                } else {
                    Phase::Waypoint(0)
                })
            }
            Phase::Waypoint(i) => {
                let w = &plan.waypoint[i];
                if self.arrived.is_none() && (target(w) - p).norm() < 2.0 {
                    self.arrived = Some(t);
                }
                match self.arrived {
                    Some(at) if t - at >= w.hold_s && i + 1 < plan.waypoint.len() => {
                        Some(Phase::Waypoint(i + 1))
                    }
                    Some(at) if t - at >= w.hold_s => Some(Phase::Land),
                    _ => None,
                }
            }
            Phase::Land if on_ground && t - self.since > 2.0 => Some(Phase::Landed),
            _ => None,
        };
        if let Some(phase) = next {
            self.phase = phase;
            self.since = t;
            self.arrived = None;
        }
        let setpoint = |position, yaw_deg: f64, max_speed| Setpoint {
            position,
            yaw: yaw_deg.to_radians(),
            max_speed,
            max_climb: 3.0,
            max_descent: 2.0,
        };
        let plan = &self.plan;
        match self.phase {
            Phase::Armed | Phase::Landed => None,
            Phase::Takeoff => Some(setpoint(Vector3::new(0.0, 0.0, -plan.altitude), 0.0, 6.0)),
            Phase::Waypoint(i) => {
                let w = &plan.waypoint[i];
                Some(setpoint(target(w), w.yaw_deg, w.speed))
            }
            Phase::Land => {
                let (home, yaw) = plan
                    .waypoint
                    .last()
                    .map_or(([0.0, 0.0], 0.0), |w| ([w.n, w.e], w.yaw_deg));
                let mut s = setpoint(Vector3::new(home[0], home[1], 5.0), yaw, 6.0);
                // slow down for the last metres
                s.max_descent = if -p.z > 10.0 { 2.0 } else { 0.6 };
                Some(s)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_valid_and_random_draws_differ_by_seed() {
        for name in BUILTIN {
            Plan::builtin(name, 7).unwrap().validate().unwrap();
        }
        assert_ne!(Plan::random(1), Plan::random(2));
        assert_eq!(Plan::random(3), Plan::random(3));
        assert!(matches!(
            Plan::builtin("loop", 0),
            Err(MissionError::Unknown(_))
        ));
    }

    #[test]
    fn files_parse_and_errors_name_the_waypoint() {
        let plan = Plan::from_toml_str(
            "altitude = 30.0\n[[waypoint]]\nn = 10.0\ne = 5.0\nyaw_deg = 90.0\nhold_s = 3.0\n",
        )
        .unwrap();
        assert_eq!(plan.waypoint[0].speed, 6.0);
        assert_eq!(plan.waypoint[0].altitude, None);
        for (text, needle) in [
            ("altitude = 1.0\n", "altitude"),
            (
                "altitude = 30.0\n[[waypoint]]\nn = 1.0\ne = 1.0\nspeed = 0.0\n",
                "waypoint 1: speed",
            ),
            ("altitude = 30.0\n[[waypoint]]\nn = 1.0\n", "e"),
            ("altitude = 30.0\nheight = 3\n", "height"),
        ] {
            let err = Plan::from_toml_str(text).unwrap_err().to_string();
            assert!(err.contains(needle), "{text:?}: {err}");
        }
    }
}
