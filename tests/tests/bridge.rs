//! `sitl-observer-bridge --mavlink` from outside: pymavlink (PyPI, in the test's own virtual
//! environment), a MAVLink parser this project did not write, listens where a ground station
//! would and reads each vehicle's heartbeat, residuals and alarm texts, each under its own system
//! id and the observer's component id.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::Duration;

use observer::output::Output;
use serde_json::Value;
use system_tests::python_mcap::python_with;
use system_tests::{FakeService, Service, Setup, bridge_binary};
use wire::Alarm;

/// Listens on `udpin:ADDRESS` for that many seconds and prints what came, per system id.
const LISTENER: &str = r#"
import json, sys, time
from pymavlink import mavutil
link = mavutil.mavlink_connection("udpin:" + sys.argv[1], dialect="ardupilotmega")
print("listening", flush=True)
end = time.time() + float(sys.argv[2])
out = {"heartbeats": {}, "values": {}, "texts": [], "components": [], "types": [], "bad": 0}
while time.time() < end:
    m = link.recv_match(blocking=True, timeout=0.2)
    if m is None:
        continue
    kind = m.get_type()
    if kind == "BAD_DATA":
        out["bad"] += 1
        continue
    system = str(m.get_srcSystem())
    if m.get_srcComponent() not in out["components"]:
        out["components"].append(m.get_srcComponent())
    if kind == "HEARTBEAT":
        out["heartbeats"][system] = out["heartbeats"].get(system, 0) + 1
        if m.type not in out["types"]:
            out["types"].append(m.type)
    elif kind == "NAMED_VALUE_FLOAT":
        out["values"].setdefault(system, {}).setdefault(m.name, []).append(m.value)
    elif kind == "STATUSTEXT":
        out["texts"].append([int(system), m.severity, m.text])
print(json.dumps(out))
"#;

#[test]
fn a_ground_station_reads_each_vehicles_heartbeat_residuals_and_alarms() {
    let setup = Setup::new("mavbridge");
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let python = python_with("python-mavlink", "pymavlink==2.4.50");
    let mut listener = Command::new(&python)
        .args(["-c", LISTENER, &format!("127.0.0.1:{port}"), "6"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(listener.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    assert_eq!(line.trim(), "listening");

    let bridge = Service::launch_program(
        bridge_binary(),
        &setup,
        &[
            "--instances",
            "0,1",
            "--mavlink",
            &format!("udpout:127.0.0.1:{port}"),
        ],
        "bridging instance(s) 0,1",
    );
    // both vehicles at once for 2.5 s, each its own gps_n residual; vehicle 1's GPS alarm rises
    std::thread::scope(|scope| {
        for (instance, gps_n) in [(0u32, 1.5), (1, -2.5)] {
            let setup = &setup;
            scope.spawn(move || {
                let mut service = FakeService::of_instance(setup, instance);
                service.fly(2.5, 0, |r| {
                    for (k, c) in Output::SENSORS.iter().enumerate() {
                        r.r[c.index()] = 0.001 * (k as f64 + 1.0);
                    }
                    r.r[Output::SENSORS[0].index()] = gps_n;
                });
                if instance == 1 {
                    service.event(Alarm::Gps, true);
                }
            });
        }
    });
    std::thread::sleep(Duration::from_millis(300));
    let report = bridge.stop();
    assert!(
        report.starts_with("bridge: 6000 residuals of 2 instance(s), 0 lost"),
        "{report}"
    );

    let mut text = String::new();
    std::io::Read::read_to_string(&mut out, &mut text).unwrap();
    assert!(listener.wait().unwrap().success());
    let heard: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(heard["bad"], 0, "{heard}");
    assert_eq!(heard["components"], serde_json::json!([191]), "{heard}");
    // an onboard controller (MAV_TYPE 18), each vehicle a heartbeat a second
    assert_eq!(heard["types"], serde_json::json!([18]), "{heard}");
    for system in ["1", "2"] {
        let beats = heard["heartbeats"][system].as_u64().unwrap_or(0);
        assert!(
            (2..=5).contains(&beats),
            "system {system}: {beats} heartbeats\n{heard}"
        );
    }
    // each vehicle's residual under its own system id, about 10 a second over 2.5 s
    for (system, value) in [("1", 1.5), ("2", -2.5)] {
        let values: Vec<f64> = heard["values"][system]["gps_n"]
            .as_array()
            .unwrap_or_else(|| panic!("no gps_n of system {system}: {heard}"))
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!((18..=32).contains(&values.len()), "{} values", values.len());
        assert!(values.iter().all(|&v| v == value), "{values:?}");
        // every sensor channel, under its whole name
        assert_eq!(
            heard["values"][system].as_object().unwrap().len(),
            Output::SENSORS.len(),
            "{heard}"
        );
        let pitch = &heard["values"][system]["ahrs_pitch"][0];
        assert!((pitch.as_f64().unwrap() - 0.015).abs() < 1e-6, "{heard}");
    }
    // the alarm's raise, once, from vehicle 1 (system 2), as a warning (MAV_SEVERITY 4), then
    // its evidence (the fake service's onset of the barometer, 9.5 over 4)
    let texts = heard["texts"].as_array().unwrap();
    assert_eq!(texts.len(), 2, "{heard}");
    assert_eq!(
        texts[1][2], "observer: gps onset baro_alt 9.5/4.0",
        "{heard}"
    );
    assert_eq!(texts[0][0], 2);
    assert_eq!(texts[0][1], 4);
    assert!(
        texts[0][2]
            .as_str()
            .unwrap()
            .starts_with("observer: gps alarm raised at 2.50 s"),
        "{heard}"
    );
}
