//! The ground station's side: MAVLink 2 messages of the ardupilotmega dialect, per vehicle with
//! that vehicle's system id and the observer's own component id, so that the ground station lists
//! the observer as a component of each vehicle: a HEARTBEAT a second (an onboard controller,
//! active while the vehicle's residuals arrive, standby otherwise), each channel's residual as a
//! NAMED_VALUE_FLOAT named as the channel (`gps_n`, `ahrs_pitch`: at most 10 characters, as the
//! message allows) at the rate asked, and a STATUSTEXT for each alarm's raise (a warning) and
//! clear (information) with the text the ArduPilot adapter sends (`observer: gps alarm raised
//! at 60.03 s`), a raise's followed by its evidence (`observer: gps jump gps_step_n 9.1/4.0`).

use mavlink::dialects::ardupilotmega::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavSeverity, MavState, MavType,
    NAMED_VALUE_FLOAT_DATA, STATUSTEXT_DATA,
};
use std::time::{Duration, Instant};

use mavlink::{Connection, MavConnection, MavHeader};
use observer::output::Output;
use wire::{AlarmEvent, GROUND_TEXT_CHARS, Residual};

use crate::address::MavAddress;
use crate::follow::{Destination, Followed};
use crate::{BridgeError, SILENCE};

/// The component id the observer uses unless told otherwise: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPONENT_ID: u8 = 191;

/// A MAVLink connection to the ground station, and what went through it.
pub struct Ground {
    connection: Connection<MavMessage>,
    component: u8,
    /// The next sequence number of each system id.
    sequence: [u8; 256],
    /// Messages sent.
    pub sent: u64,
    /// Messages the connection refused (a ground station not listening yet, over TCP).
    pub failed: u64,
    warned: bool,
}

impl Ground {
    /// Opens `address` (a `tcpout` waits for its ground station to accept) as component
    /// `component` of every vehicle.
    pub fn connect(address: &MavAddress, component: u8) -> Result<Ground, BridgeError> {
        let connection = mavlink::connect::<MavMessage>(&address.to_string()).map_err(|e| {
            BridgeError::Connect {
                address: address.to_string(),
                reason: e.to_string(),
            }
        })?;
        Ok(Ground {
            connection,
            component,
            sequence: [0; 256],
            sent: 0,
            failed: 0,
            warned: false,
        })
    }

    fn send(&mut self, system: u8, message: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(system),
            component_id: self.component,
            sequence: self.sequence[usize::from(system)],
        };
        self.sequence[usize::from(system)] = header.sequence.wrapping_add(1);
        match self.connection.send(&header, message) {
            Ok(_) => self.sent += 1,
            Err(e) => {
                self.failed += 1;
                if !self.warned {
                    self.warned = true;
                    tracing::warn!(
                        "the ground station's link refused a message: {e} (counted, said once)"
                    );
                }
            }
        }
    }

    /// The observer's heartbeat as a component of vehicle `system`: active while `live`.
    pub fn heartbeat(&mut self, system: u8, live: bool) {
        let message = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: if live {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        });
        self.send(system, &message);
    }

    /// Each of `channels`' residual in `residual` (the measured ones; NaN is not sent) as a
    /// NAMED_VALUE_FLOAT of vehicle `system`, stamped with the frame's physics time.
    pub fn residuals(&mut self, system: u8, residual: &Residual, channels: &[Output]) {
        let time_boot_ms = (residual.time_us / 1000) as u32;
        for c in channels {
            let value = residual.r[c.index()];
            if !value.is_finite() {
                continue;
            }
            let message = MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms,
                value: value as f32,
                name: c.name().into(),
            });
            self.send(system, &message);
        }
    }

    /// An alarm's raise (a warning) or clear (information) as STATUSTEXTs of vehicle `system`:
    /// the event, then a raise's evidence on a line of its own ([`AlarmEvent::ground_text`]).
    pub fn alarm(&mut self, system: u8, event: &AlarmEvent) {
        let severity = match event.raised {
            1 => MavSeverity::MAV_SEVERITY_WARNING,
            _ => MavSeverity::MAV_SEVERITY_INFO,
        };
        for line in (0..).map_while(|k| event.ground_text(k)) {
            let text: String = line.to_string().chars().take(GROUND_TEXT_CHARS).collect();
            let message = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: text.as_str().into(),
            });
            self.send(system, &message);
        }
    }
}

/// The ground station as a destination of the bridge: each vehicle's heartbeat every second,
/// its newest residual at the rate asked, and every alarm event as it comes.
pub struct GroundStation {
    ground: Ground,
    /// Each followed vehicle's system id.
    systems: Vec<u8>,
    channels: Vec<Output>,
    every: Duration,
    next_values: Instant,
    next_beat: Instant,
    /// Each vehicle's newest residual since its last NAMED_VALUE_FLOATs.
    fresh: Vec<Option<Residual>>,
}

impl GroundStation {
    /// Sends to `ground` as `systems` (one per followed vehicle), `channels`' residuals `rate`
    /// times a second.
    pub fn new(ground: Ground, systems: Vec<u8>, channels: Vec<Output>, rate: f64) -> Self {
        let now = Instant::now();
        GroundStation {
            ground,
            fresh: vec![None; systems.len()],
            systems,
            channels,
            every: Duration::from_secs_f64(1.0 / rate),
            next_values: now,
            next_beat: now,
        }
    }
}

impl Destination for GroundStation {
    fn residual(&mut self, k: usize, residual: &Residual) {
        self.fresh[k] = Some(*residual);
    }

    fn event(&mut self, k: usize, event: &AlarmEvent) {
        self.ground.alarm(self.systems[k], event);
    }

    fn tick(&mut self, now: Instant, vehicles: &[Followed]) {
        if now >= self.next_beat {
            self.next_beat += Duration::from_secs(1);
            for (v, &system) in vehicles.iter().zip(&self.systems) {
                let live = v.heard.is_some_and(|h| now - h < SILENCE);
                self.ground.heartbeat(system, live);
            }
        }
        if now >= self.next_values {
            self.next_values = (self.next_values + self.every).max(now);
            for (fresh, &system) in self.fresh.iter_mut().zip(&self.systems) {
                if let Some(residual) = fresh.take() {
                    self.ground.residuals(system, &residual, &self.channels);
                }
            }
        }
    }

    fn report(&self) -> String {
        format!(
            "MAVLink: {} messages sent, {} refused",
            self.ground.sent, self.ground.failed
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_name_fits_the_message_whole() {
        for c in Output::ALL {
            let name: mavlink::types::CharArray<10> = c.name().into();
            assert_eq!(name.to_str(), Ok(c.name()));
        }
    }
}
