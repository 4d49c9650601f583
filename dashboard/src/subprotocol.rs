//! The Foxglove server's front door, for clients of the protocol's first name. The protocol the
//! `foxglove` crate serves as `foxglove.sdk.v1` was published as `foxglove.websocket.v1` (its
//! public specification, the `@foxglove/ws-protocol` client, Foxglove Studio and Lichtblick
//! before late 2025), with the same messages; the crate refuses a client that offers only the
//! older name. So the server listens behind this door: each connection's upgrade request is read,
//! a client offering `foxglove.websocket.v1` and neither of the crate's names is offered
//! `foxglove.sdk.v1` in its stead, and the answer names the protocol the client asked for. From
//! then on the door copies bytes both ways and reads none.

use std::net::SocketAddr;

use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};

use crate::web::{HEAD_TIMEOUT, read_head};

/// The protocol's first name.
pub const WEBSOCKET_V1: &str = "foxglove.websocket.v1";

/// The crate's name for the same protocol.
const SDK_V1: &str = "foxglove.sdk.v1";

/// The names the crate accepts itself.
const SDK_NAMES: [&str; 2] = [SDK_V1, "foxglove.sdk.v1.1"];

/// Serves the door on `listener`, each connection passed to the Foxglove server at `inner`.
pub async fn serve(listener: TcpListener, inner: SocketAddr) {
    loop {
        match listener.accept().await {
            Ok((stream, _)) => {
                let _ = stream.set_nodelay(true);
                tokio::spawn(pass(stream, inner));
            }
            Err(e) => {
                tracing::warn!("the Foxglove server cannot accept a connection: {e}");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            }
        }
    }
}

/// One connection: its request renamed if need be, the server's answer renamed back, then the
/// bytes both ways until either side closes.
async fn pass(mut client: TcpStream, inner: SocketAddr) {
    let Ok(Ok(bytes)) = tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut client)).await else {
        return;
    };
    let (request, renamed) = offered_as_sdk(&bytes);
    let Ok(mut server) = TcpStream::connect(inner).await else {
        return;
    };
    let _ = server.set_nodelay(true);
    if server.write_all(&request).await.is_err() {
        return;
    }
    if renamed {
        let Ok(Ok(answer)) = tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut server)).await
        else {
            return;
        };
        if client.write_all(&answered_as_v1(&answer)).await.is_err() {
            return;
        }
    }
    let _ = tokio::io::copy_bidirectional(&mut client, &mut server).await;
}

/// The end of an HTTP head in `bytes` (past its blank line), if it has one.
fn head_end(bytes: &[u8]) -> Option<usize> {
    bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| i + 4)
}

/// The request in `bytes` with `foxglove.websocket.v1` offered as `foxglove.sdk.v1` when the
/// client offers it and neither of the crate's names, and whether it was.
fn offered_as_sdk(bytes: &[u8]) -> (Vec<u8>, bool) {
    let Some(end) = head_end(bytes) else {
        return (bytes.to_vec(), false);
    };
    let offered: Vec<&str> = header_lines(&bytes[..end])
        .filter_map(|(name, value)| {
            name.eq_ignore_ascii_case("sec-websocket-protocol")
                .then_some(value)
        })
        .flat_map(|value| value.split(','))
        .map(str::trim)
        .collect();
    let rename =
        offered.contains(&WEBSOCKET_V1) && !offered.iter().any(|name| SDK_NAMES.contains(name));
    if !rename {
        return (bytes.to_vec(), false);
    }
    (
        renamed_header(bytes, end, &format!("Sec-WebSocket-Protocol: {SDK_V1}")),
        true,
    )
}

/// The server's answer in `bytes` with the protocol it chose named `foxglove.websocket.v1`.
fn answered_as_v1(bytes: &[u8]) -> Vec<u8> {
    match head_end(bytes) {
        Some(end) => renamed_header(
            bytes,
            end,
            &format!("Sec-WebSocket-Protocol: {WEBSOCKET_V1}"),
        ),
        None => bytes.to_vec(),
    }
}

/// `bytes` with its head (to `end`) rewritten: every `Sec-WebSocket-Protocol` line gives way to
/// `line`, in the first one's place; what follows the head is kept.
fn renamed_header(bytes: &[u8], end: usize, line: &str) -> Vec<u8> {
    let head = String::from_utf8_lossy(&bytes[..end - 4]);
    let mut out = Vec::with_capacity(bytes.len() + line.len());
    let mut placed = false;
    for (k, text) in head.split("\r\n").enumerate() {
        let protocol = k > 0
            && text.split_once(':').is_some_and(|(name, _)| {
                name.trim().eq_ignore_ascii_case("sec-websocket-protocol")
            });
        if protocol {
            if placed {
                continue;
            }
            placed = true;
            out.extend_from_slice(line.as_bytes());
        } else {
            out.extend_from_slice(text.as_bytes());
        }
        out.extend_from_slice(b"\r\n");
    }
    out.extend_from_slice(b"\r\n");
    out.extend_from_slice(&bytes[end..]);
    out
}

/// The header lines of an HTTP head, as (name, value), past its first line.
fn header_lines(head: &[u8]) -> impl Iterator<Item = (&str, &str)> {
    std::str::from_utf8(head)
        .unwrap_or_default()
        .split("\r\n")
        .skip(1)
        .filter_map(|line| line.split_once(':'))
        .map(|(name, value)| (name.trim(), value.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const V1_ONLY: &str = "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\nSec-WebSocket-Key: k\r\n\r\n";

    #[test]
    fn a_v1_client_is_offered_as_the_sdks_and_answered_in_its_own_name() {
        let (request, renamed) = offered_as_sdk(V1_ONLY.as_bytes());
        assert!(renamed);
        let text = String::from_utf8(request).unwrap();
        assert_eq!(
            text,
            V1_ONLY.replace("foxglove.websocket.v1", "foxglove.sdk.v1"),
        );
        let answer = "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\nUpgrade: websocket\r\n\r\n\x01\x02{}";
        let back = String::from_utf8(answered_as_v1(answer.as_bytes())).unwrap();
        assert_eq!(
            back,
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\nUpgrade: websocket\r\n\r\n\x01\x02{}"
        );
    }

    #[test]
    fn a_client_offering_the_sdks_names_or_none_passes_as_it_came() {
        for offer in [
            "foxglove.websocket.v1, foxglove.sdk.v1",
            "foxglove.sdk.v1.1",
            "something.else",
        ] {
            let request = V1_ONLY.replace("foxglove.websocket.v1", offer);
            let (out, renamed) = offered_as_sdk(request.as_bytes());
            assert!(!renamed, "{offer}");
            assert_eq!(out, request.as_bytes());
        }
        // two lines of offers are read as one list
        let split = V1_ONLY.replace(
            "Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n",
            "Sec-WebSocket-Protocol: a\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n",
        );
        let (out, renamed) = offered_as_sdk(split.as_bytes());
        assert!(renamed);
        let out = String::from_utf8(out).unwrap();
        assert_eq!(out.matches("foxglove.sdk.v1").count(), 1, "{out}");
        assert!(!out.contains("websocket.v1"), "{out}");
    }
}
