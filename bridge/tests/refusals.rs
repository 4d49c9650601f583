//! The bridge's binary refuses what it cannot use with one line on stderr and nothing on stdout.
//! (Being an integration test of this crate is also what makes `cargo test --workspace` build the
//! binary that `sitl-observer bridge` and the system tests run.)

use std::process::{Command, Output};

fn bridge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sitl-observer-bridge"))
        .args(args)
        .output()
        .expect("the bridge's binary runs")
}

/// Fails unless `out` is a refusal: a failed exit, no stdout, and one stderr line holding `needle`.
fn assert_refused(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(needle), "{needle:?} not in {stderr:?}");
}

#[test]
fn a_malformed_mavlink_address_is_refused_with_one_line() {
    for address in [
        "127.0.0.1:14550",
        "udp:127.0.0.1:14550",
        "udpout:127.0.0.1:x",
    ] {
        assert_refused(&bridge(&["--mavlink", address]), "is not a MAVLink address");
    }
}
