//! MAVLink addresses as MAVProxy writes them (`--out udpout:127.0.0.1:14550`): the kind of
//! connection, then the host and port it opens or listens on.

use std::fmt;
use std::net::ToSocketAddrs;
use std::str::FromStr;

/// The kinds of connection the bridge opens.
const KINDS: [&str; 5] = ["udpout", "udpin", "udpbcast", "tcpout", "tcpin"];

/// A MAVLink address, checked: `udpout:HOST:PORT` and the other kinds of [`KINDS`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MavAddress(String);

/// Why an address is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{0}` is not a MAVLink address: udpout:HOST:PORT (to a ground station listening there), udpin:HOST:PORT, udpbcast:HOST:PORT, tcpout:HOST:PORT or tcpin:HOST:PORT, as MAVProxy's --out takes them"
)]
pub struct AddressError(String);

impl FromStr for MavAddress {
    type Err = AddressError;

    fn from_str(text: &str) -> Result<MavAddress, AddressError> {
        let bad = || AddressError(text.to_owned());
        let (kind, place) = text.split_once(':').ok_or_else(bad)?;
        let (host, port) = place.rsplit_once(':').ok_or_else(bad)?;
        let port: u16 = port.parse().map_err(|_| bad())?;
        if !KINDS.contains(&kind) || host.is_empty() || port == 0 {
            return Err(bad());
        }
        // the host must resolve now: a typo is said at start, not as a silent link
        (host, port)
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next())
            .ok_or_else(bad)?;
        Ok(MavAddress(text.to_owned()))
    }
}

impl fmt::Display for MavAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mavproxy_addresses_are_taken_and_anything_else_refused() {
        for good in [
            "udpout:127.0.0.1:14550",
            "tcpin:0.0.0.0:5760",
            "udpin:localhost:14551",
        ] {
            assert_eq!(good.parse::<MavAddress>().unwrap().to_string(), good);
        }
        for bad in [
            "127.0.0.1:14550",
            "udp:127.0.0.1:14550",
            "udpout:127.0.0.1",
            "udpout:127.0.0.1:port",
            "udpout::14550",
            "udpout:127.0.0.1:0",
            "udpout:no.such.host.invalid:14550",
        ] {
            let err = bad.parse::<MavAddress>().unwrap_err().to_string();
            assert!(
                err.starts_with(&format!("`{bad}` is not a MAVLink address")),
                "{err}"
            );
        }
    }
}
