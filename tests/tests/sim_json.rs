//! `sitl-observer sim --json` against a stand-in for SITL's side of the JSON protocol, written
//! here from the reference page alone: servo packets built byte by byte, replies parsed by
//! SIM_JSON's rules (the text between the last two newlines, keys by first substring match, no
//! space allowed between a key's colon and its vector), a resend after 1.1 s, a restart, bad
//! packets, the 32-channel form, and a take-off flown from the replies.

use std::io::{BufRead, BufReader, Read};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Stdio};
use std::time::Duration;

const RATE: u16 = 1200;

/// The backend as a child process, and the address it listens on.
struct Backend {
    child: Child,
    address: SocketAddr,
}

impl Backend {
    fn start(extra: &[&str]) -> Backend {
        let mut child = system_tests::sitl_observer()
            .args(["sim", "--json", "--bind", "127.0.0.1:0"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let address = loop {
            let line = lines.next().expect("the backend logs its address").unwrap();
            if let Some(rest) = line.split("listening on ").nth(1) {
                break rest
                    .split(':')
                    .take(2)
                    .collect::<Vec<_>>()
                    .join(":")
                    .parse()
                    .unwrap();
            }
        };
        std::thread::spawn(move || lines.for_each(drop));
        Backend { child, address }
    }

    /// SIGTERM, then what it printed.
    fn stop(mut self) -> String {
        // SAFETY: kill takes two integers; the pid is this test's own child, not yet reaped
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        assert!(self.child.wait().unwrap().success());
        let mut out = String::new();
        self.child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut out)
            .unwrap();
        out
    }
}

impl Drop for Backend {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A servo packet as SITL sends it: magic, frame_rate, frame_count, pwm, little-endian.
fn packet(frame_count: u32, motors: u16, channels: usize) -> Vec<u8> {
    let magic: u16 = if channels == 32 { 29569 } else { 18458 };
    let mut p = Vec::new();
    p.extend_from_slice(&magic.to_le_bytes());
    p.extend_from_slice(&RATE.to_le_bytes());
    p.extend_from_slice(&frame_count.to_le_bytes());
    for i in 0..channels {
        let pwm: u16 = if i < 4 { motors } else { 0 };
        p.extend_from_slice(&pwm.to_le_bytes());
    }
    assert_eq!(p.len(), if channels == 32 { 72 } else { 40 });
    p
}

/// What SIM_JSON reads from a reply.
#[derive(Debug, Clone, PartialEq)]
struct Sensors {
    timestamp: f64,
    gyro: [f64; 3],
    accel_body: [f64; 3],
    position: [f64; 3],
    attitude: [f64; 3],
    velocity: [f64; 3],
}

/// SIM_JSON's parser: newlines become NULs, the text between the last two is parsed; a key is
/// found by its first occurrence, then its closing quote and colon are skipped, then a number is
/// read with atof or a vector with sscanf("[%f, %f, %f]").
fn parse(datagram: &[u8]) -> Sensors {
    let text = std::str::from_utf8(datagram).unwrap();
    assert!(
        text.starts_with('\n') && text.ends_with('\n'),
        "framed by newlines: {text:?}"
    );
    let parts: Vec<&str> = text.split('\n').collect();
    let json = parts[parts.len() - 2];
    let after = |key: &str| -> &str {
        let at = json
            .find(&format!("\"{key}"))
            .unwrap_or_else(|| panic!("no {key} in {json}"));
        let rest = &json[at + key.len() + 1..];
        rest.strip_prefix("\":")
            .unwrap_or_else(|| panic!("{key}: not followed by its quote and colon"))
    };
    let vector = |key: &str| -> [f64; 3] {
        let rest = after(key)
            .strip_prefix('[')
            .unwrap_or_else(|| panic!("{key}: sscanf needs `[` right after the colon"));
        let inside = &rest[..rest.find(']').unwrap()];
        let v: Vec<f64> = inside
            .split(',')
            .map(|x| x.trim().parse().unwrap())
            .collect();
        [v[0], v[1], v[2]]
    };
    let number = after("timestamp");
    let end = number.find([',', '}']).unwrap();
    // velocity must be found before any velocity_wind
    assert!(
        !json.contains("velocity_wind") || json.find("\"velocity\"") < json.find("velocity_wind")
    );
    Sensors {
        timestamp: number[..end].parse().unwrap(),
        gyro: vector("gyro"),
        accel_body: vector("accel_body"),
        position: vector("position"),
        attitude: vector("attitude"),
        velocity: vector("velocity"),
    }
}

/// SITL's side: sends a packet, waits for the one reply.
struct Sitl {
    socket: UdpSocket,
    backend: SocketAddr,
}

impl Sitl {
    fn new(backend: SocketAddr) -> Sitl {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        Sitl { socket, backend }
    }

    fn send(&self, bytes: &[u8]) -> Option<Vec<u8>> {
        self.socket.send_to(bytes, self.backend).unwrap();
        let mut buf = [0u8; 2048];
        match self.socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                assert_eq!(
                    from, self.backend,
                    "the reply comes from the backend's port"
                );
                Some(buf[..n].to_vec())
            }
            Err(_) => None,
        }
    }
}

#[test]
fn a_stand_in_for_sitl_flies_thousands_of_frames_against_the_json_backend() {
    let backend = Backend::start(&[]);
    let sitl = Sitl::new(backend.address);
    let step = (1_000_000 / u64::from(RATE)) as f64 * 1e-6; // the backend's whole-us step
    let mut last = parse(&sitl.send(&packet(1, 1000, 16)).expect("a reply"));
    assert!((last.timestamp - step).abs() < 1e-12);
    assert_eq!(
        last.accel_body[2].signum(),
        -1.0,
        "specific force at rest points up"
    );
    let mut top = 0.0f64;
    for k in 2..=3000u32 {
        // a climb to 10 m flown from the replies: P on height, D on climb rate
        let height = -last.position[2];
        let climb = -last.velocity[2];
        let pwm = (1700.0 + 30.0 * (10.0 - height) - 60.0 * climb).clamp(1000.0, 2000.0) as u16;
        let channels = if (2000..2100).contains(&k) { 32 } else { 16 };
        let reply = sitl
            .send(&packet(k, pwm, channels))
            .unwrap_or_else(|| panic!("frame {k} answered"));
        let now = parse(&reply);
        assert!(
            (now.timestamp - last.timestamp - step).abs() < 1e-9,
            "frame {k}: time"
        );
        // equal motors: no torque, so the vehicle stays level and does not turn
        assert!(
            now.attitude.iter().all(|a| a.abs() < 1e-9),
            "{:?}",
            now.attitude
        );
        assert!(now.gyro.iter().all(|g| g.abs() < 1e-9));
        top = top.max(-now.position[2]);
        last = now;

        if k == 1500 {
            // SITL heard nothing for 1.1 s and sends the same frame again: the same reply
            std::thread::sleep(Duration::from_millis(1100));
            assert_eq!(sitl.send(&packet(k, pwm, 16)).unwrap(), reply);
        }
        if k == 2500 {
            // malformed datagrams are ignored, and the next good one is answered
            let mut wrong_magic = packet(k + 1, pwm, 16);
            wrong_magic[0] ^= 0xff;
            assert_eq!(sitl.send(&wrong_magic), None);
            assert_eq!(sitl.send(&packet(k + 1, pwm, 16)[..39]), None);
            let mut mixed = packet(k + 1, pwm, 32);
            mixed[..2].copy_from_slice(&18458u16.to_le_bytes());
            assert_eq!(sitl.send(&mixed), None);
        }
    }
    assert!((5.0..15.0).contains(&top), "climbed to {top} m");
    assert!((last.timestamp - 3000.0 * step).abs() < 1e-9);

    // SITL restarted: frame_count starts again, the vehicle is back on the ground
    let restarted = parse(&sitl.send(&packet(1, 1000, 16)).unwrap());
    assert!((restarted.timestamp - step).abs() < 1e-12);
    assert_eq!(restarted.position, [0.0, 0.0, 0.0]);

    let report = backend.stop();
    assert!(
        report.contains("frames 3001, resends 1, restarts 1, bad packets 3"),
        "{report}"
    );
}

#[test]
fn with_publish_every_frame_reaches_the_observer_service() {
    let prefix = format!("simjson{}_", std::process::id());
    let transport = wire::Transport::new(Some(&prefix)).unwrap();
    let frames = transport.subscriber(wire::Frames, 0).unwrap();
    let backend = Backend::start(&["--publish", "--iceoryx-prefix", &prefix]);
    let sitl = Sitl::new(backend.address);
    let mut received = Vec::new();
    for k in 1..=200u32 {
        sitl.send(&packet(k, 1500 + (k % 7) as u16, 16))
            .expect("answered");
        while let Some(sample) = frames.receive().unwrap() {
            received.push(*sample);
        }
    }
    std::thread::sleep(Duration::from_millis(50));
    while let Some(sample) = frames.receive().unwrap() {
        received.push(*sample);
    }
    backend.stop();
    drop((frames, transport));
    wire::services::remove_setup_files(&prefix);
    assert_eq!(received.len(), 200);
    for (k, f) in received.iter().enumerate() {
        let count = k as u32 + 1;
        assert_eq!(f.frame_count, count);
        assert_eq!(f.time_us, u64::from(count) * 833);
        assert_eq!(f.channels().len(), 16);
        assert_eq!(f.pwm[..4], [1500 + (count % 7) as u16; 4]);
        assert_eq!(f.pwm[4..16], [0; 12]);
    }
}

/// Whether SIM_JSON's backend must refuse `datagram` (its size, magic and frame rate).
fn malformed(datagram: &[u8]) -> bool {
    let magic = |m: u16| datagram[..2] == m.to_le_bytes();
    let rate_zero = || datagram[2..4] == [0, 0];
    match datagram.len() {
        40 => !magic(18458) || rate_zero(),
        72 => !magic(29569) || rate_zero(),
        _ => true,
    }
}

#[test]
fn datagrams_of_any_shape_never_stop_the_backend_and_are_counted_exactly() {
    use rand::{Rng, RngExt, SeedableRng};
    let seed = system_tests::fuzz_seed(23);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let backend = Backend::start(&[]);
    let sitl = Sitl::new(backend.address);
    let (mut bad, mut good, mut next) = (0u64, 0u64, 1u32);
    let cases = system_tests::fuzz_cases(3_000);
    for case in 0..cases {
        let mut datagram = packet(next, rng.random_range(900..2100), [16, 32][case % 2]);
        match rng.random_range(0..6) {
            // random bytes of any length
            0 => {
                datagram = vec![0; rng.random_range(0..200)];
                rng.fill_bytes(&mut datagram);
            }
            // a packet cut or grown by a few bytes
            1 => datagram.resize(
                (datagram.len() as i64 + rng.random_range(-8..8)).max(0) as usize,
                7,
            ),
            // one byte flipped anywhere
            2 => {
                let at = rng.random_range(0..datagram.len());
                datagram[at] ^= 1 << rng.random_range(0..8);
            }
            // a frame rate of any value, zero included
            3 => datagram[2..4].copy_from_slice(&rng.random_range(0u16..3).to_le_bytes()),
            // any frame count: a restart, a resend or a jump
            4 => datagram[4..8].copy_from_slice(&rng.random::<u32>().to_le_bytes()),
            _ => {}
        }
        // a good packet gets exactly one reply, a malformed one none (the next good one's reply
        // shows that it was read: loopback keeps the order)
        let reply = if malformed(&datagram) {
            bad += 1;
            sitl.socket.send_to(&datagram, backend.address).unwrap();
            continue;
        } else {
            good += 1;
            next = u32::from_le_bytes(datagram[4..8].try_into().unwrap()).wrapping_add(1);
            sitl.send(&datagram)
        };
        let reply = reply.unwrap_or_else(|| panic!("seed {seed} case {case}: no reply"));
        assert!(
            reply.starts_with(b"\n{\"timestamp\":"),
            "seed {seed} case {case}"
        );
    }
    // nothing more came than one reply per good packet
    sitl.socket.set_nonblocking(true).unwrap();
    assert!(
        sitl.socket.recv_from(&mut [0u8; 2048]).is_err(),
        "seed {seed}: a stray reply"
    );
    let report = backend.stop();
    assert!(
        report.contains(&format!("bad packets {bad}")),
        "seed {seed}: {bad} malformed of {} sent: {report}",
        bad + good
    );
}

#[test]
fn a_default_service_says_once_that_published_true_states_need_measured_truth_and_then_takes_them()
{
    let setup = system_tests::Setup::new("simtruth");
    let frames = 100u32;
    for (config, answered) in [
        (None, false),
        (Some("[observer]\nmeasured = \"truth\"\n"), true),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let mut extra = vec!["--frames".to_owned(), frames.to_string()];
        if let Some(text) = config {
            let path = dir.path().join("truth.toml");
            std::fs::write(&path, text).unwrap();
            extra.extend(["--config".to_owned(), path.to_string_lossy().into_owned()]);
        }
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        let service = system_tests::Service::start(&setup, &extra);
        let backend = Backend::start(&["--publish", "--iceoryx-prefix", &setup.0]);
        let sitl = Sitl::new(backend.address);
        for k in 1..=frames {
            sitl.send(&packet(k, 1500, 16)).expect("answered");
        }
        backend.stop();
        let (report, log) = service.stop_with_log();
        let hints = log.matches("the frames carry the true state only").count();
        let refused = system_tests::count(&report, "rejected");
        if answered {
            assert_eq!((hints, refused), (0, 0), "{report}{log}");
        } else {
            assert_eq!(hints, 1, "{log}");
            assert_eq!(refused, u64::from(frames), "{report}");
            assert!(report.contains("  sensor-missing: 100"), "{report}");
        }
    }
}
