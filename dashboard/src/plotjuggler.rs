//! PlotJuggler's UDP server reads one JSON object per datagram, with a numeric `timestamp` (s)
//! that it plots against; every other number, nested or not, becomes a series named by its path
//! (`r/gps_n`). A residual becomes one such object: its status, reason and alarms (each class as
//! 0 or 1), and the estimate, measurement and residual of each measured channel. Channels not
//! measured are left out (JSON has no NaN), so a datagram of the 16 sensor channels stays near
//! 1.5 KB, under the 2 KB a datagram may safely carry.

use std::fmt::Write as _;
use std::io;
use std::net::{SocketAddr, UdpSocket};

use observer::output::Output;
use observer::state::State;
use wire::{Alarm, Residual};

use crate::json::object;

/// The largest datagram sent, bytes.
pub const MAX_DATAGRAM: usize = 2048;

/// Writes `residual` as one PlotJuggler JSON object into `out` (cleared first). Returns false,
/// leaving `out` empty, if it would exceed [`MAX_DATAGRAM`].
pub fn datagram(residual: &Residual, out: &mut String) -> bool {
    out.clear();
    let r = residual;
    let _ = write!(
        out,
        "{{\"timestamp\":{},\"instance\":{},\"frame\":{},\"status\":{},\"reason\":{},\"alarms\":{{",
        r.time_us as f64 * 1e-6,
        r.instance,
        r.frame_count,
        r.status,
        r.reason
    );
    for (k, class) in Alarm::ALL.iter().enumerate() {
        let on = u8::from(r.alarms & class.bit() != 0);
        let _ = write!(out, "{}\"{class}\":{on}", if k > 0 { "," } else { "" });
    }
    out.push('}');
    let names = State::ALL.map(State::name);
    object(out, "xhat", names.iter().copied().zip(r.xhat));
    let outputs = Output::ALL.map(Output::name);
    object(out, "y", outputs.iter().copied().zip(r.y));
    object(out, "r", outputs.iter().copied().zip(r.r));
    out.push('}');
    if out.len() > MAX_DATAGRAM {
        out.clear();
        return false;
    }
    true
}

/// Sends residuals to a PlotJuggler UDP server at most `rate_hz` times a second (every
/// residual at 0), each as one [`datagram`]; a datagram the network refuses is counted, not
/// retried.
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
        if datagram(residual, &mut self.text)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_residual_of_the_sensors_is_one_object_under_2_kb_with_its_values() {
        let mut r = Residual::pending(2, 1234, 61_250_000);
        r.status = wire::Status::Ok as u32;
        r.alarms = wire::Alarm::Gps.bit();
        for (i, o) in Output::SENSORS.iter().enumerate() {
            r.y[o.index()] = -123.456_789_012_345 * (i as f64 + 1.0);
            r.r[o.index()] = 1.0e-7 / (i as f64 + 3.0);
        }
        r.xhat = std::array::from_fn(|i| 1000.0 + i as f64 / 7.0);
        let mut out = String::new();
        assert!(datagram(&r, &mut out));
        assert!(out.len() <= MAX_DATAGRAM, "{} bytes", out.len());
        let v: serde_json::Value = serde_json::from_str(&out).expect("valid JSON");
        assert_eq!(v["timestamp"], 61.25);
        assert_eq!(
            (v["instance"].as_u64(), v["frame"].as_u64()),
            (Some(2), Some(1234))
        );
        assert_eq!(v["alarms"]["gps"], 1);
        assert_eq!(v["alarms"]["baro"], 0);
        // every number comes back exactly; channels not measured are absent
        assert_eq!(v["y"]["gyro_x"].as_f64(), Some(r.y[Output::GyroX.index()]));
        assert_eq!(
            v["r"]["ahrs_yaw"].as_f64(),
            Some(r.r[Output::AhrsYaw.index()])
        );
        assert_eq!(v["xhat"]["yaw"].as_f64(), Some(r.xhat[11]));
        assert!(v["r"].get("n").is_none() && v["r"].as_object().unwrap().len() == 16);
    }

    #[test]
    fn a_residual_of_every_channel_is_refused_rather_than_cut() {
        let mut r = Residual::pending(0, 1, 1);
        r.y = [-1.234_567_890_123_456_7e-300; wire::residual::OUTPUTS];
        r.r = [-1.234_567_890_123_456_7e-300; wire::residual::OUTPUTS];
        r.xhat = [-1.234_567_890_123_456_7e-300; wire::residual::STATES];
        let mut out = String::from("stale");
        assert!(!datagram(&r, &mut out));
        assert!(out.is_empty());
    }
}
