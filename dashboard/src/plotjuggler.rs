//! PlotJuggler's UDP server reads one JSON object per datagram, with a numeric `timestamp` (s)
//! that it plots against; every other number, nested or not, becomes a series named by its path
//! (`r/gps_n`), and datagrams of the same timestamp add to the same series. A residual becomes
//! [`GROUPS`] such objects, each with its timestamp, instance and frame: its status, reason,
//! alarms (each class as 0 or 1) and estimate; the measurement of each measured channel; the
//! residual of each. Channels not measured are left out (JSON has no NaN). Split so, a datagram
//! of every channel at its longest number stays under [`MAX_DATAGRAM`], 1 472 bytes: what one
//! Ethernet frame of 1 500 carries after the IPv4 and UDP headers, so nothing fragments.

use std::fmt::Write as _;
use std::io;
use std::net::{SocketAddr, UdpSocket};

use observer::output::Output;
use observer::state::State;
use wire::{Alarm, Residual};

use crate::json::object;

/// The largest datagram sent, bytes: a 1 500-byte MTU less 20 bytes of IPv4 and 8 of UDP header.
pub const MAX_DATAGRAM: usize = 1472;

/// The datagrams a residual is sent as: the status and estimate, the measurement, the residual.
pub const GROUPS: usize = 3;

/// Writes group `group` (below [`GROUPS`]) of `residual` as one PlotJuggler JSON object into
/// `out` (cleared first). Returns false, leaving `out` empty, if it would exceed
/// [`MAX_DATAGRAM`] (no residual does: the test of every channel at its longest number).
pub fn datagram(residual: &Residual, group: usize, out: &mut String) -> bool {
    out.clear();
    let r = residual;
    let _ = write!(
        out,
        "{{\"timestamp\":{},\"instance\":{},\"frame\":{}",
        r.time_us as f64 * 1e-6,
        r.instance,
        r.frame_count,
    );
    let outputs = Output::ALL.map(Output::name);
    match group {
        0 => {
            let _ = write!(
                out,
                ",\"status\":{},\"reason\":{},\"alarms\":{{",
                r.status, r.reason
            );
            for (k, class) in Alarm::ALL.iter().enumerate() {
                let on = u8::from(r.alarms & class.bit() != 0);
                let _ = write!(out, "{}\"{class}\":{on}", if k > 0 { "," } else { "" });
            }
            out.push('}');
            let names = State::ALL.map(State::name);
            object(out, "xhat", names.iter().copied().zip(r.xhat));
        }
        1 => object(out, "y", outputs.iter().copied().zip(r.y)),
        _ => object(out, "r", outputs.iter().copied().zip(r.r)),
    }
    out.push('}');
    if out.len() > MAX_DATAGRAM {
        out.clear();
        return false;
    }
    true
}

/// Sends residuals to a PlotJuggler UDP server at most `rate_hz` times a second (every
/// residual at 0), each as [`GROUPS`] [`datagram`]s; a datagram the network refuses is counted,
/// not retried.
pub struct Sender {
    socket: UdpSocket,
    target: SocketAddr,
    period_us: u64,
    next_us: Option<u64>,
    text: String,
    /// Datagrams sent.
    pub sent: u64,
    /// Datagrams refused: too large, or the system refused the send (a full buffer).
    pub refused: u64,
}

impl Sender {
    /// A sender to `target` from an ephemeral port on the matching loopback or any address.
    pub fn new(target: SocketAddr, rate_hz: f64) -> io::Result<Sender> {
        let local: SocketAddr = if target.is_ipv4() {
            "0.0.0.0:0".parse().expect("an address")
        } else {
            "[::]:0".parse().expect("an address")
        };
        // not connected: a connected socket reports the ICMP refusal of one datagram at the next
        // send, so that with nobody listening every other send would fail
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        let period_us = if rate_hz > 0.0 {
            (1e6 / rate_hz) as u64
        } else {
            0
        };
        Ok(Sender {
            socket,
            target,
            period_us,
            next_us: None,
            text: String::with_capacity(MAX_DATAGRAM),
            sent: 0,
            refused: 0,
        })
    }

    /// Sends `residual` if its physics time is due (a time going back starts the schedule again).
    pub fn offer(&mut self, residual: &Residual) {
        let t = residual.time_us;
        if let Some(next) = self.next_us
            && t < next
            && next - t <= self.period_us
        {
            return;
        }
        self.next_us = Some(t + self.period_us);
        for group in 0..GROUPS {
            if datagram(residual, group, &mut self.text)
                && self
                    .socket
                    .send_to(self.text.as_bytes(), self.target)
                    .is_ok()
            {
                self.sent += 1;
            } else {
                self.refused += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The residual's groups, parsed.
    fn groups(r: &Residual) -> Vec<serde_json::Value> {
        let mut out = String::new();
        (0..GROUPS)
            .map(|g| {
                assert!(datagram(r, g, &mut out), "group {g}");
                assert!(out.len() <= MAX_DATAGRAM, "group {g}: {} bytes", out.len());
                serde_json::from_str(&out).expect("valid JSON")
            })
            .collect()
    }

    #[test]
    fn a_residual_of_the_sensors_is_three_objects_with_their_values_and_times() {
        let mut r = Residual::pending(2, 1234, 61_250_000);
        r.status = wire::Status::Ok as u32;
        r.alarms = wire::Alarm::Gps.bit();
        for (i, o) in Output::SENSORS.iter().enumerate() {
            r.y[o.index()] = -123.456_789_012_345 * (i as f64 + 1.0);
            r.r[o.index()] = 1.0e-7 / (i as f64 + 3.0);
        }
        r.xhat = std::array::from_fn(|i| 1000.0 + i as f64 / 7.0);
        let [status, y, res] = <[serde_json::Value; 3]>::try_from(groups(&r)).unwrap();
        for v in [&status, &y, &res] {
            assert_eq!(v["timestamp"], 61.25);
            assert_eq!(
                (v["instance"].as_u64(), v["frame"].as_u64()),
                (Some(2), Some(1234))
            );
        }
        assert_eq!(status["alarms"]["gps"], 1);
        assert_eq!(status["alarms"]["baro"], 0);
        assert_eq!(status["xhat"]["yaw"].as_f64(), Some(r.xhat[11]));
        // every number comes back exactly; channels not measured are absent
        assert_eq!(y["y"]["gyro_x"].as_f64(), Some(r.y[Output::GyroX.index()]));
        assert_eq!(
            res["r"]["ahrs_yaw"].as_f64(),
            Some(r.r[Output::AhrsYaw.index()])
        );
        assert!(res["r"].get("n").is_none() && res["r"].as_object().unwrap().len() == 16);
        assert!(status.get("r").is_none() && y.get("r").is_none() && res.get("y").is_none());
    }

    #[test]
    fn every_channel_at_its_longest_number_fits_one_ethernet_frame_per_group() {
        let mut r = Residual::pending(u32::MAX, u32::MAX, u64::MAX);
        (r.status, r.reason, r.alarms) = (u32::MAX, u32::MAX, u64::MAX);
        r.y = [-1.234_567_890_123_456_7e-300; wire::residual::OUTPUTS];
        r.r = [-1.234_567_890_123_456_7e-300; wire::residual::OUTPUTS];
        r.xhat = [-1.234_567_890_123_456_7e-300; wire::residual::STATES];
        let all = groups(&r);
        assert_eq!(
            all[1]["y"].as_object().unwrap().len(),
            wire::residual::OUTPUTS
        );
        assert_eq!(
            all[2]["r"].as_object().unwrap().len(),
            wire::residual::OUTPUTS
        );
    }
}
