//! ArduPilot SITL's JSON physics protocol (`--model JSON`), the physics side: servo packets in,
//! one line of compact JSON out per packet. No sockets here; `sitl-observer sim --json` owns the
//! UDP socket.
//!
//! Packets: `{u16 magic = 18458, u16 frame_rate, u32 frame_count, u16 pwm[16]}` (40 bytes) or
//! magic 29569 with `pwm[32]` (72 bytes), little-endian. A repeated `frame_count` (SITL resending
//! after about 1.1 s without an answer) gets the cached reply again; a lower one is a SITL
//! restart, and the vehicle starts again on the ground; a malformed packet is counted and gets no
//! reply. Replies are `"\n" + json + "\n"` with nothing between a key's quote and its colon and
//! no space before a vector's `[`, as SIM_JSON's `strstr`/`sscanf` parser needs.

use std::fmt::Write as _;

use crate::airframe::Airframe;
use crate::simulation::Physics;

/// Magic of the 16-channel packet.
pub const MAGIC_16: u16 = 18458;
/// Magic of the 32-channel packet (`SERVO_32_ENABLE=1`).
pub const MAGIC_32: u16 = 29569;

/// One servo packet from SITL.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoPacket {
    /// SITL's physics rate, Hz.
    pub frame_rate: u16,
    /// SITL's frame counter.
    pub frame_count: u32,
    /// PWM, us (0 where not driven); `channels` of them are meaningful.
    pub pwm: [u16; 32],
    /// 16 or 32.
    pub channels: usize,
}

/// Why a datagram is not a servo packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// Neither 40 nor 72 bytes.
    #[error("a servo packet has 40 or 72 bytes, this one {0}")]
    Size(usize),
    /// The magic does not match the size.
    #[error("magic {magic} does not match a {size}-byte servo packet")]
    Magic {
        /// The magic read.
        magic: u16,
        /// The datagram's size.
        size: usize,
    },
    /// A frame rate of 0 gives no time step.
    #[error("frame_rate is 0")]
    ZeroRate,
}

impl ServoPacket {
    /// Parses one datagram.
    pub fn parse(bytes: &[u8]) -> Result<ServoPacket, PacketError> {
        let (channels, magic) = match bytes.len() {
            40 => (16, MAGIC_16),
            72 => (32, MAGIC_32),
            n => return Err(PacketError::Size(n)),
        };
        let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
        if u16_at(0) != magic {
            return Err(PacketError::Magic {
                magic: u16_at(0),
                size: bytes.len(),
            });
        }
        let frame_rate = u16_at(2);
        if frame_rate == 0 {
            return Err(PacketError::ZeroRate);
        }
        let mut pwm = [0u16; 32];
        for (i, p) in pwm.iter_mut().take(channels).enumerate() {
            *p = u16_at(8 + 2 * i);
        }
        Ok(ServoPacket {
            frame_rate,
            frame_count: u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]),
            pwm,
            channels,
        })
    }

    /// The datagram SITL would send for this packet.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(8 + 2 * self.channels);
        out.extend_from_slice(
            &if self.channels == 32 {
                MAGIC_32
            } else {
                MAGIC_16
            }
            .to_le_bytes(),
        );
        out.extend_from_slice(&self.frame_rate.to_le_bytes());
        out.extend_from_slice(&self.frame_count.to_le_bytes());
        for p in &self.pwm[..self.channels] {
            out.extend_from_slice(&p.to_le_bytes());
        }
        out
    }

    /// Motors 1..4.
    pub fn motors(&self) -> [u16; 4] {
        [self.pwm[0], self.pwm[1], self.pwm[2], self.pwm[3]]
    }
}

/// What a backend has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BackendStats {
    /// Packets that advanced the physics.
    pub frames: u64,
    /// Repeated packets answered from the cache.
    pub resends: u64,
    /// SITL restarts (a lower `frame_count`).
    pub restarts: u64,
    /// Malformed datagrams, ignored.
    pub bad: u64,
}

/// What the backend did with a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// A new frame: the physics advanced.
    Stepped(ServoPacket),
    /// A repeated frame: the cached reply is sent again.
    Resent,
    /// Not a servo packet: nothing is sent.
    Ignored(PacketError),
}

/// The physics side of the protocol.
#[derive(Debug, Clone)]
pub struct JsonBackend {
    airframe: Airframe,
    physics: Physics,
    last: Option<u32>,
    reply: String,
    stats: BackendStats,
}

impl JsonBackend {
    /// A backend for `airframe`, the vehicle on the ground.
    pub fn new(airframe: &Airframe) -> JsonBackend {
        JsonBackend {
            airframe: airframe.clone(),
            physics: Physics::new(airframe),
            last: None,
            reply: String::new(),
            stats: BackendStats::default(),
        }
    }

    /// The counters.
    pub fn stats(&self) -> BackendStats {
        self.stats
    }

    /// The physics.
    pub fn physics(&self) -> &Physics {
        &self.physics
    }

    /// The reply to send for the last packet handled (empty before the first).
    pub fn reply(&self) -> &[u8] {
        self.reply.as_bytes()
    }

    /// Handles one datagram; after `Stepped` or `Resent`, [`reply`](Self::reply) is the answer.
    pub fn handle(&mut self, datagram: &[u8]) -> Handled {
        let packet = match ServoPacket::parse(datagram) {
            Ok(p) => p,
            Err(e) => {
                self.stats.bad += 1;
                return Handled::Ignored(e);
            }
        };
        match self.last {
            Some(last) if packet.frame_count == last => {
                self.stats.resends += 1;
                return Handled::Resent;
            }
            Some(last) if packet.frame_count < last => {
                self.stats.restarts += 1;
                self.physics = Physics::new(&self.airframe);
            }
            _ => {}
        }
        self.physics
            .step(&packet.motors(), 1_000_000 / u64::from(packet.frame_rate));
        self.last = Some(packet.frame_count);
        self.stats.frames += 1;
        self.reply = sensor_line(&self.physics);
        Handled::Stepped(packet)
    }
}

/// The reply for the physics' state: `"\n{...}\n"`.
pub fn sensor_line(physics: &Physics) -> String {
    let b = physics.body();
    let mut s = String::with_capacity(256);
    let vector = |s: &mut String, key: &str, v: [f64; 3]| {
        let _ = write!(s, "\"{key}\":[{},{},{}]", v[0], v[1], v[2]);
    };
    let _ = write!(
        s,
        "\n{{\"timestamp\":{},\"imu\":{{",
        physics.time_us() as f64 * 1e-6
    );
    vector(&mut s, "gyro", b.rates.into());
    s.push(',');
    vector(&mut s, "accel_body", b.specific_force.into());
    s.push_str("},");
    vector(&mut s, "position", b.position.into());
    s.push(',');
    vector(&mut s, "attitude", b.euler());
    s.push(',');
    vector(&mut s, "velocity", b.velocity.into());
    s.push_str("}\n");
    s
}
