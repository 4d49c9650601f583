//! The dashboard's exporters from outside: Foxglove WebSocket clients speaking the protocol
//! under both its names (`foxglove.sdk.v1`, `foxglove.websocket.v1`), the MCAP recording parsed record by record from the format's
//! specification, and a UDP listener in PlotJuggler's place, each checked against the residuals
//! and alarm events the test published.

use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::sync::mpsc;
use std::time::Duration;

use observer::output::Output;
use serde_json::{Value, json};
use system_tests::{FakeService, Service, Setup};
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;
use wire::{Alarm, Residual};

/// The residual the test publishes on gps_n at `frame`.
fn gps_n(frame: u32) -> f64 {
    f64::from(frame) * 1e-3
}

fn fill(r: &mut Residual) {
    r.r[Output::GpsN.index()] = gps_n(r.frame_count);
    r.r[Output::BaroAlt.index()] = -0.5;
}

/// One record of an MCAP file: its opcode and content.
fn records(mut bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
    let mut out = Vec::new();
    while bytes.len() >= 9 {
        let op = bytes[0];
        let len = u64::from_le_bytes(bytes[1..9].try_into().unwrap()) as usize;
        out.push((op, bytes[9..9 + len].to_vec()));
        bytes = &bytes[9 + len..];
    }
    assert!(bytes.is_empty(), "a record is cut short");
    out
}

/// A reader of MCAP's little-endian primitive fields.
struct Fields<'a>(&'a [u8]);

impl Fields<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        head
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take(2).try_into().unwrap())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take(8).try_into().unwrap())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        String::from_utf8(self.take(n).to_vec()).unwrap()
    }
}

/// What an MCAP file holds: topic -> (schema name, schema encoding, message encoding), and per
/// topic its messages as (log time, JSON).
type Mcap = (
    BTreeMap<String, (String, String, String)>,
    BTreeMap<String, Vec<(u64, Value)>>,
);

/// Parses an MCAP file by the specification (magic, records, chunks stored as they are or as an
/// LZ4 frame, decoded by an LZ4 implementation of its own).
fn read_mcap(bytes: &[u8]) -> Mcap {
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    assert!(
        bytes.starts_with(MAGIC) && bytes.ends_with(MAGIC),
        "MCAP magic at both ends"
    );
    let mut flat = Vec::new();
    for (op, content) in records(&bytes[8..bytes.len() - 8]) {
        if op == 0x06 {
            let mut f = Fields(&content);
            f.take(8 + 8);
            let size = f.u64() as usize;
            f.take(4);
            let compression = f.string();
            let n = f.u64() as usize;
            let stored = f.take(n);
            let chunk = match compression.as_str() {
                "" => stored.to_vec(),
                "lz4" => {
                    let mut out = Vec::with_capacity(size);
                    let mut decoder = lz4_flex::frame::FrameDecoder::new(stored);
                    std::io::Read::read_to_end(&mut decoder, &mut out).expect("an LZ4 frame");
                    out
                }
                other => panic!("a chunk compressed with {other:?}"),
            };
            assert_eq!(chunk.len(), size, "the chunk's uncompressed size");
            flat.extend(records(&chunk));
        } else {
            flat.push((op, content));
        }
    }
    let (mut schemas, mut channels, mut topics) =
        (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    let mut messages: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for (op, content) in flat {
        let mut f = Fields(&content);
        match op {
            0x03 => {
                let id = f.u16();
                let name = f.string();
                let encoding = f.string();
                let n = f.u32() as usize;
                let data: Value = serde_json::from_slice(f.take(n)).expect("a JSON schema");
                schemas.insert(id, (name, encoding, data));
            }
            0x04 => {
                let id = f.u16();
                let schema = f.u16();
                let topic = f.string();
                let encoding = f.string();
                let (name, schema_encoding, _) = schemas[&schema].clone();
                topics.insert(topic.clone(), (name, schema_encoding, encoding));
                channels.insert(id, topic);
            }
            0x05 => {
                let channel = f.u16();
                let _sequence = f.u32();
                let log_time = f.u64();
                let _publish_time = f.u64();
                let json: Value = serde_json::from_slice(f.0).expect("a JSON message");
                messages
                    .entry(channels[&channel].clone())
                    .or_default()
                    .push((log_time, json));
            }
            _ => {}
        }
    }
    (topics, messages)
}

/// The Foxglove server's address, as the dashboard's ready line names it.
fn foxglove_address(dashboard: &Service) -> String {
    dashboard
        .ready
        .split("Foxglove at ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .unwrap_or_else(|| panic!("no Foxglove address in {:?}", dashboard.ready))
        .to_owned()
}

/// A Foxglove client offering `subprotocol` alone, once the server has said who it is and
/// advertised its channels (and said it broadcasts its time): the socket, and the channels by
/// topic.
fn foxglove_client(
    address: &str,
    subprotocol: &str,
) -> (
    tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>,
    BTreeMap<String, Value>,
) {
    let mut request = address.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", subprotocol.parse().unwrap());
    let (mut client, response) = tungstenite::connect(request).expect("a Foxglove connection");
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        subprotocol,
        "the protocol the client asked for"
    );
    let (mut info, mut advertised) = (Value::Null, BTreeMap::new());
    while info.is_null() || advertised.len() < 10 {
        let Message::Text(text) = client.read().unwrap() else {
            continue;
        };
        let m: Value = serde_json::from_str(&text).unwrap();
        match m["op"].as_str() {
            Some("serverInfo") => info = m,
            Some("advertise") => {
                for c in m["channels"].as_array().unwrap() {
                    advertised.insert(c["topic"].as_str().unwrap().to_owned(), c.clone());
                }
            }
            _ => {}
        }
    }
    // every server broadcasts its time
    assert!(
        info["capabilities"]
            .as_array()
            .unwrap()
            .contains(&json!("time")),
        "{info}"
    );
    (client, advertised)
}

/// Subscribes `client` to `topics`, numbered from 1: subscription id -> topic.
fn subscribe<'a>(
    client: &mut tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>,
    advertised: &BTreeMap<String, Value>,
    topics: &[&'a str],
) -> BTreeMap<u64, &'a str> {
    topics
        .iter()
        .zip(1..)
        .map(|(topic, sub)| {
            let channel = advertised[*topic]["id"].as_u64().unwrap();
            client
                .send(Message::text(
                    json!({"op": "subscribe", "subscriptions": [{"id": sub, "channelId": channel}]})
                        .to_string(),
                ))
                .unwrap();
            (sub, *topic)
        })
        .collect()
}

#[test]
fn foxglove_clients_mcap_and_plotjuggler_get_every_frame_with_its_physics_time() {
    let setup = Setup::new("dashexp");
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("run.mcap");
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    udp.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    // room for every datagram of the run, should the listener's thread wait for a core
    let room: libc::c_int = 16 << 20;
    // SAFETY: the option value is a live c_int of the size passed, and the fd is the open socket's
    let set = unsafe {
        libc::setsockopt(
            std::os::fd::AsRawFd::as_raw_fd(&udp),
            libc::SOL_SOCKET,
            libc::SO_RCVBUFFORCE,
            (&raw const room).cast(),
            size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(set, 0, "the suite runs as root, as CI does");
    let udp_addr = udp.local_addr().unwrap().to_string();
    let dashboard = Service::launch(
        &setup,
        "dashboard",
        &[
            "--bind",
            "127.0.0.1:0",
            "--foxglove",
            "127.0.0.1:0",
            "--mcap",
            mcap.to_str().unwrap(),
            "--plotjuggler",
            &udp_addr,
            "--plotjuggler-rate",
            "0",
        ],
        "dashboard of SITL instance 0 at http://",
        |_| {},
    );
    let foxglove = foxglove_address(&dashboard);

    // a Foxglove client: the subprotocol, the server's advertisement, a subscription
    let (mut client, advertised) = foxglove_client(&foxglove, "foxglove.sdk.v1");
    let residual = &advertised["/sitl/0/residual"];
    assert_eq!(
        (
            residual["encoding"].as_str(),
            residual["schemaEncoding"].as_str()
        ),
        (Some("json"), Some("jsonschema"))
    );
    let schema: Value = serde_json::from_str(residual["schema"].as_str().unwrap()).unwrap();
    let property = &schema["properties"]["gps_n"];
    assert_eq!(property["type"], "number", "the Plot panel finds gps_n");
    assert!(
        property["description"].as_str().unwrap().ends_with(", m"),
        "the unit: {property}"
    );
    let status: Value =
        serde_json::from_str(advertised["/sitl/0/status"]["schema"].as_str().unwrap()).unwrap();
    let code = &status["properties"]["status"];
    assert_eq!(code["enum"], json!([0, 1, 2, 3]));
    assert!(
        code["description"]
            .as_str()
            .unwrap()
            .contains("1 ok, 2 rejected"),
        "the codes' names: {code}"
    );
    let ids = subscribe(
        &mut client,
        &advertised,
        &["/sitl/0/residual", "/sitl/0/alarms"],
    );
    let (tx, received) = mpsc::channel();
    let (time_tx, times) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        while let Ok(m) = client.read() {
            if let Message::Binary(b) = m {
                if b[0] == 0x02 {
                    let _ = time_tx.send(u64::from_le_bytes(b[1..9].try_into().unwrap()));
                    continue;
                }
                assert_eq!(b[0], 0x01, "message data");
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let json: Value = serde_json::from_slice(&b[13..]).unwrap();
                if tx.send((u64::from(sub), time, json)).is_err() {
                    break;
                }
            }
        }
    });
    let (udp_tx, datagrams) = mpsc::channel();
    let listener = std::thread::spawn(move || {
        let mut buf = [0u8; 65536];
        while let Ok(n) = udp.recv(&mut buf) {
            let _ = udp_tx.send(buf[..n].to_vec());
        }
    });
    std::thread::sleep(Duration::from_millis(300));

    let mut service = FakeService::new(&setup);
    service.fly(1.0, 0, fill);
    service.event(Alarm::Baro, true);
    service.fly(0.5, Alarm::Baro.bit(), fill);
    service.event(Alarm::Baro, false);
    service.fly(0.5, 0, fill);
    let frames = service.frame;
    std::thread::sleep(Duration::from_millis(500));
    let report = dashboard.stop();
    assert!(
        report.contains(&format!(
            "PlotJuggler datagrams: {} sent, 0 refused",
            3 * frames
        )),
        "{report}"
    );

    // live: every residual, stamped with its physics time, and both events
    let live: Vec<_> = received.try_iter().collect();
    let residuals: Vec<_> = live
        .iter()
        .filter(|(s, ..)| ids[s] == "/sitl/0/residual")
        .collect();
    assert_eq!(
        residuals.len(),
        frames as usize,
        "every frame reaches the Foxglove client"
    );
    for (_, time, m) in &residuals {
        let frame = m["frame"].as_u64().unwrap() as u32;
        assert_eq!(*time, u64::from(frame) * 1_000_000 / 1200 * 1000);
        assert_eq!(m["gps_n"].as_f64(), Some(gps_n(frame)));
        assert_eq!(m["baro_alt"].as_f64(), Some(-0.5));
        assert!(m.get("n").is_none(), "an unmeasured channel is left out");
    }
    // the server's time, every 20 ms of physics time, by the frames' clock
    let times: Vec<u64> = times.try_iter().collect();
    assert!(
        (95..=101).contains(&times.len()) && times.windows(2).all(|w| w[1] - w[0] == 20_000_000),
        "{times:?}"
    );
    let events: Vec<_> = live
        .iter()
        .filter(|(s, ..)| ids[s] == "/sitl/0/alarms")
        .map(|(_, _, m)| {
            (
                m["raised"].as_u64(),
                m["class"].as_str().map(str::to_owned),
                m["standing"].as_str().map(str::to_owned),
            )
        })
        .collect();
    let named = |raised, class: &str, standing: &str| {
        (
            Some(raised),
            Some(class.to_owned()),
            Some(standing.to_owned()),
        )
    };
    assert_eq!(
        events,
        [named(1, "baro", "baro"), named(0, "baro", "-")],
        "both events, by name"
    );
    drop(reader);

    // the recording: LZ4 chunks; five channels with JSON schemas, every frame on each, in order
    let bytes = std::fs::read(&mcap).unwrap();
    let (topics, messages) = read_mcap(&bytes);
    let json: usize = messages
        .values()
        .flatten()
        .map(|(_, m)| m.to_string().len())
        .sum();
    assert!(
        bytes.len() * 2 < json,
        "{} bytes for {json} of JSON: compressed",
        bytes.len()
    );
    assert_eq!(topics.len(), 5, "{topics:?}");
    for (topic, (name, schema_encoding, encoding)) in &topics {
        assert!(name.starts_with("sitl_observer."), "{topic}: {name}");
        assert_eq!(
            (schema_encoding.as_str(), encoding.as_str()),
            ("jsonschema", "json")
        );
    }
    for topic in ["residual", "measurement", "estimate", "status"] {
        let m = &messages[&format!("/sitl/0/{topic}")];
        assert_eq!(m.len(), frames as usize, "{topic}");
        assert!(
            m.windows(2).all(|w| w[0].0 < w[1].0),
            "{topic} in time order"
        );
    }
    let recorded = &messages["/sitl/0/residual"];
    assert!(recorded.iter().all(|(t, m)| {
        let frame = m["frame"].as_u64().unwrap() as u32;
        *t == u64::from(frame) * 1_000_000 / 1200 * 1000
            && m["gps_n"].as_f64() == Some(gps_n(frame))
    }));
    let status = &messages["/sitl/0/status"];
    assert_eq!(status.iter().filter(|(_, m)| m["baro"] == 1).count(), 600);
    assert_eq!(messages["/sitl/0/estimate"][0].1["yaw"].as_f64(), Some(0.5));
    assert_eq!(
        messages["/sitl/0/measurement"][0].1["gyro_x"].as_f64(),
        Some(17.0)
    );
    assert_eq!(messages["/sitl/0/alarms"].len(), 2);

    // PlotJuggler: three JSON objects per frame (status and estimate, measurement, residual),
    // one per datagram, each within one Ethernet frame (1 472 bytes of payload), each with a
    // numeric timestamp; the values
    let datagrams: Vec<Vec<u8>> = datagrams.try_iter().collect();
    assert_eq!(datagrams.len(), 3 * frames as usize);
    let mut residuals = 0u32;
    for d in &datagrams {
        assert!(d.len() <= 1472, "{} bytes", d.len());
        let m: Value = serde_json::from_slice(d).expect("one JSON object");
        let frame = m["frame"].as_u64().unwrap() as u32;
        assert_eq!(
            m["timestamp"].as_f64(),
            Some((u64::from(frame) * 1_000_000 / 1200) as f64 * 1e-6)
        );
        if let Some(r) = m.get("r") {
            assert_eq!(r["gps_n"].as_f64(), Some(gps_n(frame)));
            residuals += 1;
        }
    }
    assert_eq!(residuals, frames);
    drop(listener);
}

#[test]
fn a_client_of_the_protocols_first_name_gets_the_wall_clock_the_servers_time_and_thin_channels() {
    let setup = Setup::new("dashfox");
    let dashboard = Service::launch(
        &setup,
        "dashboard",
        &[
            "--bind",
            "127.0.0.1:0",
            "--foxglove",
            "127.0.0.1:0",
            "--clock",
            "wall",
            "--foxglove-thin",
            "20",
        ],
        "dashboard of SITL instance 0 at http://",
        |_| {},
    );
    let foxglove = foxglove_address(&dashboard);
    // the public specification's name, as @foxglove/ws-protocol and Lichtblick offer it
    let (mut client, advertised) = foxglove_client(&foxglove, "foxglove.websocket.v1");
    let ids = subscribe(
        &mut client,
        &advertised,
        &["/sitl/0/thin/residual", "/sitl/0/residual"],
    );
    let (tx, received) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        while let Ok(m) = client.read() {
            if let Message::Binary(b) = m
                && tx.send(b.to_vec()).is_err()
            {
                break;
            }
        }
    });
    std::thread::sleep(Duration::from_millis(300));
    let wall_ns = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64
    };
    let before = wall_ns();
    let mut service = FakeService::new(&setup);
    service.fly(2.0, 0, fill);
    let frames = service.frame;
    std::thread::sleep(Duration::from_millis(500));
    let after = wall_ns();
    dashboard.stop();
    drop(reader);

    let (mut thin, mut full, mut times) = (Vec::new(), 0, Vec::new());
    for b in received.try_iter() {
        match b[0] {
            0x01 => {
                let sub = u64::from(u32::from_le_bytes(b[1..5].try_into().unwrap()));
                let stamp = u64::from_le_bytes(b[5..13].try_into().unwrap());
                assert!(
                    (before..=after).contains(&stamp),
                    "stamped by the wall clock: {stamp} not in {before}..{after}"
                );
                let m: Value = serde_json::from_slice(&b[13..]).unwrap();
                match ids[&sub] {
                    "/sitl/0/thin/residual" => thin.push(m["frame"].as_u64().unwrap()),
                    _ => full += 1,
                }
            }
            0x02 => times.push(u64::from_le_bytes(b[1..9].try_into().unwrap())),
            op => panic!("a binary message of opcode {op}"),
        }
    }
    assert_eq!(full, frames as usize, "every frame on the full channel");
    // 2 s of frames at 20 Hz, each the frame due 50 ms after the last
    assert!((39..=41).contains(&thin.len()), "{} thinned", thin.len());
    assert!(
        thin.windows(2).all(|w| w[1] - w[0] == 60),
        "one frame in 60: {thin:?}"
    );
    // the server's time, every 20 ms of the frames, by the same clock
    assert!((95..=101).contains(&times.len()), "{} times", times.len());
    assert!(times.iter().all(|t| (before..=after).contains(t)));
}

#[test]
fn a_dashboard_starved_for_a_second_loses_nothing_and_its_recording_marks_a_longer_stalls_hole() {
    let setup = Setup::new("dashstall");
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("run.mcap");
    let dashboard = Service::launch(
        &setup,
        "dashboard",
        &["--bind", "127.0.0.1:0", "--mcap", mcap.to_str().unwrap()],
        "dashboard of SITL instance 0 at http://",
        |_| {},
    );
    std::thread::sleep(Duration::from_millis(200));
    let mut service = FakeService::new(&setup);
    service.fly(0.5, 0, fill);
    // a second of 1200 Hz with the dashboard stopped (a machine that starves it)
    dashboard.signal(libc::SIGSTOP);
    service.fly(1.0, 0, fill);
    dashboard.signal(libc::SIGCONT);
    service.fly(0.5, 0, fill);
    let long_stall = service.frame;
    // then 2.5 s: more than its queue holds
    dashboard.signal(libc::SIGSTOP);
    service.fly(2.5, 0, fill);
    dashboard.signal(libc::SIGCONT);
    service.fly(0.5, 0, fill);
    let frames = service.frame;
    std::thread::sleep(Duration::from_millis(300));
    let report = dashboard.stop();
    let lost: u64 = report
        .split(" lost")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no lost count in {report}"));

    let (_, messages) = read_mcap(&std::fs::read(&mcap).unwrap());
    let recorded: Vec<u64> = messages["/sitl/0/residual"]
        .iter()
        .map(|(_, m)| m["frame"].as_u64().unwrap())
        .collect();
    let gaps: Vec<(u64, u64, u64)> = messages
        .get("/sitl/0/gaps")
        .map(|g| {
            g.iter()
                .map(|(_, m)| {
                    let n = |k: &str| m[k].as_u64().unwrap();
                    (n("after_frame"), n("before_frame"), n("frames"))
                })
                .collect()
        })
        .unwrap_or_default();
    assert!(lost > 0, "2.5 s outlasts the queue: {report}");
    // the first second's stall lost nothing; the hole is in the second, and the file says so
    assert!(
        gaps.iter()
            .all(|&(after, ..)| after >= u64::from(long_stall)),
        "{gaps:?} before frame {long_stall}"
    );
    assert_eq!(gaps.iter().map(|g| g.2).sum::<u64>(), lost, "{gaps:?}");
    for &(after, before, missed) in &gaps {
        assert_eq!(before - after - 1, missed);
        assert!(!recorded.iter().any(|&f| f > after && f < before));
    }
    assert_eq!(recorded.len() as u64 + lost, u64::from(frames), "{report}");
}

#[test]
fn a_swarms_foxglove_server_and_mcap_carry_every_instances_channels() {
    let setup = Setup::new("foxswarm");
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("swarm.mcap");
    let dashboard = Service::launch(
        &setup,
        "dashboard",
        &[
            "--bind",
            "127.0.0.1:0",
            "--instances",
            "0,1",
            "--foxglove",
            "127.0.0.1:0",
            "--mcap",
            mcap.to_str().unwrap(),
        ],
        "dashboard of SITL instances 0,1 at http://",
        |_| {},
    );
    let (_client, advertised) = foxglove_client(&foxglove_address(&dashboard), "foxglove.sdk.v1");
    for n in [0, 1] {
        for topic in [
            "residual",
            "measurement",
            "estimate",
            "status",
            "alarms",
            "gaps",
        ] {
            for name in [
                format!("/sitl/{n}/{topic}"),
                format!("/sitl/{n}/thin/{topic}"),
            ] {
                let thin_of_events = name.contains("thin/") && matches!(topic, "alarms" | "gaps");
                assert_eq!(
                    advertised.contains_key(&name),
                    !thin_of_events,
                    "{name} in {:?}",
                    advertised.keys()
                );
            }
        }
    }
    // both vehicles at once, half a second each, one raising an alarm
    std::thread::scope(|scope| {
        for instance in [0u32, 1] {
            let setup = &setup;
            scope.spawn(move || {
                let mut service = FakeService::of_instance(setup, instance);
                service.fly(0.5, 0, fill);
                if instance == 1 {
                    service.event(Alarm::Gps, true);
                }
            });
        }
    });
    std::thread::sleep(Duration::from_millis(300));
    dashboard.stop();
    let read = system_tests::python_mcap::read(&mcap).expect("the official reader opens it");
    let topics = &read["topics"];
    for n in [0, 1] {
        assert_eq!(topics[format!("/sitl/{n}/residual")], 600, "{topics}");
        assert_eq!(topics[format!("/sitl/{n}/status")], 600, "{topics}");
    }
    assert_eq!(topics["/sitl/1/alarms"], 1, "{topics}");
    assert!(topics.get("/sitl/0/alarms").is_none(), "{topics}");
    assert!(
        !topics
            .as_object()
            .unwrap()
            .keys()
            .any(|t| t.contains("/thin/")),
        "{topics}"
    );
}
