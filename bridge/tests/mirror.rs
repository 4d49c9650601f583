//! `sitl-observer-bridge --mirror` against a host played by the test with a zenoh session of its
//! own: what is not a payload of its key is refused, said once per key and counted, and nothing
//! else is lost or published for it.

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use sitl_observer_bridge::payload;
use sitl_observer_bridge::session::{self, Stream};
use wire::{Residual, Residuals, Transport};
use zenoh::Wait;

#[test]
fn a_malformed_payload_is_refused_once_per_key_and_the_others_pass() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let prefix = format!("brg{}malformed_", std::process::id());
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let host = session::open(&[endpoint.parse().unwrap()], &[]).unwrap();
    let _token = host
        .liveliness()
        .declare_token(session::token("lab", Some(0)))
        .wait()
        .unwrap();
    let mut mirror = Command::new(env!("CARGO_BIN_EXE_sitl-observer-bridge"))
        .args(["--mirror", &endpoint, "--iceoryx-prefix", &prefix])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (lines, log) = mpsc::channel();
    let stderr = mirror.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let mut said = Vec::new();
    while !said
        .iter()
        .any(|l: &String| l.contains("instance 0 of host lab is served"))
    {
        said.push(
            log.recv_timeout(Duration::from_secs(10))
                .unwrap_or_else(|_| panic!("the mirror never served instance 0: {said:?}")),
        );
    }
    let transport = Transport::new(Some(&prefix)).unwrap();
    let residuals = transport.subscriber(Residuals, 0).unwrap();

    let put = |stream, bytes: &[u8]| {
        host.put(session::key("lab", 0, stream), bytes)
            .wait()
            .unwrap()
    };
    let mut good = Vec::new();
    let mut other = Residual::pending(5, 3, 1000);
    other.status = 1;
    let mut bytes = Vec::new();
    payload::encode_residual(&other, &mut bytes);
    // too short; another layout's tag; another instance's residual on instance 0's key
    put(Stream::Residual, &[0; 10]);
    let mut old = bytes.clone();
    old[..4].copy_from_slice(b"SOR3");
    put(Stream::Residual, &old);
    put(Stream::Residual, &bytes);
    put(Stream::Alarm, b"nonsense");
    payload::encode_residual(&Residual::pending(0, 7, 5000), &mut good);
    put(Stream::Residual, &good);

    let deadline = Instant::now() + Duration::from_secs(10);
    let mut received = Vec::new();
    while received.is_empty() && Instant::now() < deadline {
        while let Some(r) = residuals.receive().unwrap() {
            received.push(r.frame_count);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // nothing more comes after the good one
    std::thread::sleep(Duration::from_millis(300));
    while let Some(r) = residuals.receive().unwrap() {
        received.push(r.frame_count);
    }
    assert_eq!(received, [7]);

    Command::new("kill")
        .args(["-TERM", &mirror.id().to_string()])
        .status()
        .unwrap();
    assert!(mirror.wait().unwrap().success());
    let mut report = String::new();
    mirror
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut report)
        .unwrap();
    said.extend(log.try_iter());
    assert_eq!(
        report.trim(),
        "mirror: 1 residuals and 0 alarm events of 1 instance(s), 0 lost, 4 payloads refused",
        "{said:?}"
    );
    // said once per key, with the reason of the first
    let refusals: Vec<&String> = said
        .iter()
        .filter(|l| l.contains("refused a payload"))
        .collect();
    assert_eq!(refusals.len(), 2, "{said:?}");
    assert!(
        refusals[0]
            .contains("on sitl-observer/lab/0/residual: 10 bytes, where a residual takes 612"),
        "{refusals:?}"
    );
    assert!(
        refusals[1]
            .contains("on sitl-observer/lab/0/alarm: 8 bytes, where an alarm event takes 76"),
        "{refusals:?}"
    );
    assert!(!said.iter().any(|l| l.contains("panicked")), "{said:?}");
    drop((residuals, transport));
    wire::services::remove_setup_files(&prefix);
}
