//! The zenoh streams' key expressions, and the session both sides open. Per host and instance:
//!
//! - `sitl-observer/HOST/N/residual`: every residual, at full rate ([`crate::payload`]);
//! - `sitl-observer/HOST/N/summary`: a JSON summary of the residuals 20 times a second;
//! - `sitl-observer/HOST/N/alarm`: every alarm raise and clear, sent reliably;
//! - liveliness tokens `sitl-observer/HOST` (the bridge is up) and `sitl-observer/HOST/N` (and
//!   instance N's service publishes), which a viewer sees go when the bridge, the service or the
//!   network does.
//!
//! Sessions are peers that connect and listen only where told: multicast scouting is off, so a
//! bridge joins no network it was not given.

use std::fmt;
use std::str::FromStr;

use zenoh::Wait;
use zenoh::config::EndPoint;

use crate::BridgeError;

/// The first chunk of every key.
pub const ROOT: &str = "sitl-observer";

/// The transports the bridge is built with.
const PROTOCOLS: [&str; 2] = ["tcp", "udp"];

/// The streams of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Every residual.
    Residual,
    /// The 20 Hz summary.
    Summary,
    /// Alarm events.
    Alarm,
}

impl Stream {
    fn name(self) -> &'static str {
        match self {
            Stream::Residual => "residual",
            Stream::Summary => "summary",
            Stream::Alarm => "alarm",
        }
    }
}

/// `host`'s key of `stream` of instance `instance` (`host` may be `*`).
pub fn key(host: &str, instance: u32, stream: Stream) -> String {
    format!("{ROOT}/{host}/{instance}/{}", stream.name())
}

/// `host`'s liveliness token (`instance`: `None`), or its instance's.
pub fn token(host: &str, instance: Option<u32>) -> String {
    match instance {
        Some(n) => format!("{ROOT}/{host}/{n}"),
        None => format!("{ROOT}/{host}"),
    }
}

/// What a key or a token names: the host, the instance (none for a host's token) and the
/// stream (none for a token).
pub fn parse(key: &str) -> Option<(&str, Option<u32>, Option<Stream>)> {
    let mut chunks = key.strip_prefix(ROOT)?.strip_prefix('/')?.split('/');
    let host = chunks.next()?;
    let instance = match chunks.next() {
        None => return Some((host, None, None)),
        Some(n) => n.parse().ok()?,
    };
    let stream = match chunks.next() {
        None => None,
        Some(s) => Some(
            [Stream::Residual, Stream::Summary, Stream::Alarm]
                .into_iter()
                .find(|k| k.name() == s)?,
        ),
    };
    chunks
        .next()
        .is_none()
        .then_some((host, Some(instance), stream))
}

/// A zenoh endpoint the bridge can use: `tcp/HOST:PORT` or `udp/HOST:PORT`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint(String);

/// Why an endpoint is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{text}` is not a zenoh endpoint: tcp/HOST:PORT or udp/HOST:PORT ({reason})")]
pub struct EndpointError {
    text: String,
    reason: String,
}

impl FromStr for Endpoint {
    type Err = EndpointError;

    fn from_str(text: &str) -> Result<Endpoint, EndpointError> {
        let bad = |reason: &str| EndpointError {
            text: text.to_owned(),
            reason: reason.to_owned(),
        };
        let endpoint = EndPoint::from_str(text).map_err(|e| bad(&e.to_string()))?;
        let locator = endpoint.to_locator();
        let protocol = locator.protocol();
        if !PROTOCOLS.contains(&protocol.as_str()) {
            return Err(bad(&format!("{protocol} is not built in")));
        }
        let address = locator.address();
        let port = address.as_str().rsplit_once(':').map(|(_, p)| p);
        if port.is_none_or(|p| p.parse::<u16>().is_err()) {
            return Err(bad("no port"));
        }
        Ok(Endpoint(text.to_owned()))
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Opens a peer session that listens on `listen` and connects to `connect` (and keeps trying
/// to, for as long as it runs), with multicast scouting off, and a congestion control that never
/// lets a slow link hold up a put.
pub fn open(listen: &[Endpoint], connect: &[Endpoint]) -> Result<zenoh::Session, BridgeError> {
    let zenoh = |e: zenoh::Error| BridgeError::Zenoh(e.to_string());
    let list = |endpoints: &[Endpoint]| {
        serde_json::to_string(&endpoints.iter().map(|e| e.0.as_str()).collect::<Vec<_>>())
            .expect("strings serialise")
    };
    let mut config = zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"peer\"".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("listen/endpoints", list(listen)),
        ("connect/endpoints", list(connect)),
        // a viewer started before its bridge, or left by it, waits for it rather than exits, and
        // is back within a second of the bridge
        ("connect/exit_on_failure", "false".to_owned()),
        (
            "connect/retry",
            "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }".to_owned(),
        ),
        ("listen/exit_on_failure", "true".to_owned()),
        // a peer gone without a word (a cable, a machine) is seen gone within 3 s
        ("transport/link/tx/lease", "3000".to_owned()),
        // a link that cannot keep up drops its residuals at once, so that the put to every other
        // link never waits for it; its queue holds 1 MB (0.9 s of a vehicle) before it drops
        (
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
            "0".to_owned(),
        ),
        ("transport/link/tx/queue/size/data", "16".to_owned()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(|e| BridgeError::Zenoh(format!("{key} = {value}: {e}")))?;
    }
    zenoh::open(config).wait().map_err(zenoh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_what_they_carry_and_parse_back() {
        let k = key("lab", 3, Stream::Summary);
        assert_eq!(k, "sitl-observer/lab/3/summary");
        assert_eq!(parse(&k), Some(("lab", Some(3), Some(Stream::Summary))));
        assert_eq!(parse(&token("lab", Some(7))), Some(("lab", Some(7), None)));
        assert_eq!(parse(&token("lab", None)), Some(("lab", None, None)));
        for bad in [
            "sitl-observer",
            "other/lab/3/residual",
            "sitl-observer/lab/x/residual",
            "sitl-observer/lab/3/frames",
            "sitl-observer/lab/3/residual/more",
        ] {
            assert_eq!(parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn tcp_and_udp_endpoints_are_taken_and_anything_else_refused() {
        for good in ["tcp/127.0.0.1:7447", "udp/[::1]:7447", "tcp/localhost:7447"] {
            assert_eq!(good.parse::<Endpoint>().unwrap().to_string(), good);
        }
        for bad in [
            "127.0.0.1:7447",
            "quic/127.0.0.1:7447",
            "tcp/127.0.0.1",
            "tcp/127.0.0.1:port",
        ] {
            let err = bad.parse::<Endpoint>().unwrap_err().to_string();
            assert!(
                err.starts_with(&format!("`{bad}` is not a zenoh endpoint")),
                "{err}"
            );
        }
    }
}
