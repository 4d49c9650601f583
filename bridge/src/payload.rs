//! The bytes of the zenoh streams. A residual or an alarm event travels as a four-byte tag that
//! names it and its layout, then its fields in the order of `wire`'s `repr(C)` struct, each in
//! little-endian order (so a viewer of any byte order reads what the host published):
//!
//! - `SOR4` and the 608 bytes of a `Residual@4` (612 bytes in all);
//! - `SOA2` and the 72 bytes of an `AlarmEvent@2` (76 bytes in all).
//!
//! The summary stream is JSON ([`Summary`]), for thin links and for any zenoh client.

use serde::{Deserialize, Serialize};
use wire::{AlarmEvent, Residual};

/// The tag of a residual's payload.
pub const RESIDUAL_TAG: [u8; 4] = *b"SOR4";
/// The tag of an alarm event's payload.
pub const ALARM_TAG: [u8; 4] = *b"SOA2";
/// Bytes of a residual's payload.
pub const RESIDUAL_BYTES: usize = 4 + size_of::<Residual>();
/// Bytes of an alarm event's payload.
pub const ALARM_BYTES: usize = 4 + size_of::<AlarmEvent>();

/// Why a payload is not the one its key expression carries.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    /// Too short or too long.
    #[error("{len} bytes, where {what} takes {want}")]
    Length {
        /// What was expected.
        what: &'static str,
        /// Bytes received.
        len: usize,
        /// Bytes expected.
        want: usize,
    },
    /// Another tag (another layout, or not ours at all).
    #[error("it starts with {found:?}, not {want:?} ({what} of this version)")]
    Tag {
        /// What was expected.
        what: &'static str,
        /// The first four bytes received.
        found: String,
        /// The tag expected.
        want: String,
    },
    /// A payload of another instance than its key's.
    #[error("it is instance {of}'s, on instance {key}'s key")]
    Instance {
        /// The instance the payload names.
        of: u32,
        /// The instance of its key.
        key: u32,
    },
}

/// Appends little-endian fields to a payload.
struct Writer<'a>(&'a mut Vec<u8>);

impl Writer<'_> {
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64s(&mut self, vs: &[f64]) -> &mut Self {
        for v in vs {
            self.0.extend_from_slice(&v.to_le_bytes());
        }
        self
    }
}

/// Takes little-endian fields from a payload whose length is checked.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        head.try_into().expect("split at N")
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        std::array::from_fn(|_| f64::from_le_bytes(self.take()))
    }
}

/// Checks `bytes`' length and tag and returns its fields.
fn fields<'a>(
    bytes: &'a [u8],
    what: &'static str,
    tag: [u8; 4],
    want: usize,
) -> Result<Reader<'a>, PayloadError> {
    if bytes.len() != want {
        return Err(PayloadError::Length {
            what,
            len: bytes.len(),
            want,
        });
    }
    let (found, rest) = bytes.split_at(4);
    if found != tag {
        return Err(PayloadError::Tag {
            what,
            found: String::from_utf8_lossy(found).into_owned(),
            want: String::from_utf8_lossy(&tag).into_owned(),
        });
    }
    Ok(Reader(rest))
}

/// Writes `r`'s payload into `out` (cleared first).
pub fn encode_residual(r: &Residual, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&RESIDUAL_TAG);
    Writer(out)
        .u32(r.instance)
        .u32(r.frame_count)
        .u64(r.time_us)
        .u32(r.status)
        .u32(r.reason)
        .u64(r.alarms)
        .u64(r.compute_ns)
        .f64s(&r.xhat)
        .f64s(&r.y)
        .f64s(&r.r)
        .u64(r.link)
        .u64(r.sequence)
        .u64(r.round_trip_ns);
}

/// The residual of a payload of [`encode_residual`].
pub fn decode_residual(bytes: &[u8]) -> Result<Residual, PayloadError> {
    let mut f = fields(bytes, "a residual", RESIDUAL_TAG, RESIDUAL_BYTES)?;
    Ok(Residual {
        instance: f.u32(),
        frame_count: f.u32(),
        time_us: f.u64(),
        status: f.u32(),
        reason: f.u32(),
        alarms: f.u64(),
        compute_ns: f.u64(),
        xhat: f.f64s(),
        y: f.f64s(),
        r: f.f64s(),
        link: f.u64(),
        sequence: f.u64(),
        round_trip_ns: f.u64(),
    })
}

/// Writes `e`'s payload into `out` (cleared first).
pub fn encode_alarm(e: &AlarmEvent, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&ALARM_TAG);
    Writer(out)
        .u32(e.instance)
        .u32(e.frame_count)
        .u64(e.time_us)
        .u64(e.alarm)
        .u32(e.raised)
        .u32(e.test)
        .u64(e.alarms)
        .u64(e.candidates)
        .u32(e.signal)
        .u32(e.reserved)
        .f64s(&[e.statistic, e.threshold]);
}

/// The alarm event of a payload of [`encode_alarm`].
pub fn decode_alarm(bytes: &[u8]) -> Result<AlarmEvent, PayloadError> {
    let mut f = fields(bytes, "an alarm event", ALARM_TAG, ALARM_BYTES)?;
    let mut e = AlarmEvent {
        instance: f.u32(),
        frame_count: f.u32(),
        time_us: f.u64(),
        alarm: f.u64(),
        raised: f.u32(),
        test: f.u32(),
        alarms: f.u64(),
        candidates: f.u64(),
        signal: f.u32(),
        reserved: f.u32(),
        ..AlarmEvent::default()
    };
    [e.statistic, e.threshold] = f.f64s();
    Ok(e)
}

/// One vehicle's residuals over one period of the summary stream (50 ms at its 20 Hz): per
/// channel the smallest, largest and last value, as the dashboard's buckets keep them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// SITL instance.
    pub instance: u32,
    /// The last residual's frame.
    pub frame: u32,
    /// Physics time of the period's first and last residual, s.
    pub time_s: [f64; 2],
    /// Residuals in the period.
    pub residuals: u32,
    /// Residuals the bridge lost since it started (gaps in `frame_count`).
    pub lost: u64,
    /// The last residual's status (`ok`, `rejected`, ...).
    pub status: String,
    /// The alarms that stood at any residual of the period, by name.
    pub alarms: Vec<String>,
    /// Per channel (`gps_n`, ...): `[min, max, last]` (null where the period had no finite
    /// value).
    pub channels: std::collections::BTreeMap<String, [Option<f64>; 3]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual() -> Residual {
        let mut r = Residual::pending(3, 1234, 5_678_901);
        (r.status, r.reason, r.alarms) = (1, 2, 0b101);
        (r.compute_ns, r.link, r.sequence, r.round_trip_ns) = (11, 12, 13, 14);
        for (k, v) in r
            .xhat
            .iter_mut()
            .chain(&mut r.y)
            .chain(&mut r.r)
            .enumerate()
        {
            *v = (k as f64 - 30.0) * 0.37;
        }
        r.r[5] = f64::NAN;
        r
    }

    #[test]
    fn a_residual_comes_back_field_for_field() {
        let (r, mut bytes) = (residual(), Vec::new());
        encode_residual(&r, &mut bytes);
        assert_eq!(bytes.len(), RESIDUAL_BYTES);
        assert_eq!(RESIDUAL_BYTES, 612);
        let back = decode_residual(&bytes).unwrap();
        // NaN is not equal to itself: compare the bits
        let bits = |r: &Residual| -> Vec<u64> { r.r.iter().map(|v| v.to_bits()).collect() };
        assert_eq!(bits(&back), bits(&r));
        let (mut a, mut b) = (back, r);
        (a.r[5], b.r[5]) = (0.0, 0.0);
        assert_eq!(a, b);
        // the layout is little-endian field by field: the frame count sits at bytes 8..12
        assert_eq!(&bytes[8..12], &1234u32.to_le_bytes());
    }

    #[test]
    fn an_alarm_event_comes_back_field_for_field() {
        let e = AlarmEvent {
            instance: 2,
            frame_count: 99,
            time_us: 7,
            alarm: 64,
            raised: 1,
            test: 4,
            alarms: 68,
            candidates: 40,
            signal: 12,
            reserved: 0,
            statistic: 24.17,
            threshold: 4.0,
        };
        let mut bytes = Vec::new();
        encode_alarm(&e, &mut bytes);
        assert_eq!(bytes.len(), 76);
        // the statistic sits at bytes 60..68
        assert_eq!(&bytes[60..68], &24.17f64.to_le_bytes());
        assert_eq!(decode_alarm(&bytes), Ok(e));
    }

    #[test]
    fn a_payload_of_another_length_or_tag_is_refused() {
        let mut bytes = Vec::new();
        encode_residual(&residual(), &mut bytes);
        let short = decode_residual(&bytes[..100]).unwrap_err();
        assert_eq!(short.to_string(), "100 bytes, where a residual takes 612");
        bytes[3] = b'3';
        let old = decode_residual(&bytes).unwrap_err();
        assert_eq!(
            old.to_string(),
            "it starts with \"SOR3\", not \"SOR4\" (a residual of this version)"
        );
        let mut alarm = Vec::new();
        encode_alarm(&AlarmEvent::default(), &mut alarm);
        assert!(decode_residual(&alarm).is_err());
        assert!(decode_alarm(&bytes[..76]).is_err());
    }
}
