//! Viewers on another machine, on loopback: `sitl-observer bridge --zenoh-listen` publishes the
//! host's residuals over zenoh, and `watch --remote` and `dashboard --remote` show them as the
//! local ones are shown. The bridge goes and comes back; a remote reader stops reading; eight
//! vehicles at 1200 Hz reach one remote watch; a remote page is compared with a local one in
//! Chromium.

use std::net::TcpListener;
use std::process::Command;
use std::sync::Barrier;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::{Duration, Instant};

use observer::output::Output;
use system_tests::browser::Browser;
use system_tests::{FakeService, Service, Setup, assert_refused, binary, bridge_binary, build_dir};
use wire::{Alarm, Residual, Residuals, Transport};

/// A loopback port nobody listens on (the bridge takes it right after).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `sitl-observer-bridge --zenoh-listen tcp/127.0.0.1:PORT` of `setup`'s `instances`, as host
/// `lab`.
fn bridge(setup: &Setup, port: u16, instances: &str) -> Service {
    Service::launch_program(
        bridge_binary(),
        setup,
        &[
            "--instances",
            instances,
            "--zenoh-listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--host",
            "lab",
        ],
        "publishing instance(s)",
    )
}

/// `sitl-observer COMMAND --remote tcp/127.0.0.1:PORT extra...`, ready once it logs `ready`.
fn remote(command: &str, port: u16, extra: &[&str], ready: &str) -> Service {
    let mut c = Command::new(binary());
    c.args([command, "--remote", &format!("tcp/127.0.0.1:{port}")])
        .args(extra);
    Service::started(c, &format!("{command} --remote"), ready)
}

/// Channel k's residual as the tests publish it.
fn fill(r: &mut Residual) {
    for (k, c) in Output::SENSORS.iter().enumerate() {
        r.r[c.index()] = 0.001 * (k as f64 + 1.0);
    }
    r.r[Output::SENSORS[0].index()] = 1.5;
}

/// The numbers of a `watch` log line `instance N: F residuals, L lost, ...`.
fn watched(log: &str, instance: u32) -> (u64, u64) {
    let line = log
        .lines()
        .find(|l| l.contains(&format!("instance {instance}: ")) && l.contains(" residuals, "))
        .unwrap_or_else(|| panic!("no count of instance {instance}:\n{log}"));
    let numbers: Vec<u64> = line
        .split_once(&format!("instance {instance}: "))
        .unwrap()
        .1
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|n| n.parse().ok())
        .collect();
    (numbers[0], numbers[1])
}

#[test]
fn a_remote_watch_shows_the_residuals_and_alarms_and_says_when_the_bridge_goes_and_is_back() {
    let setup = Setup::new("remwatch");
    let port = free_port();
    let mut service = FakeService::new(&setup);
    let first = bridge(&setup, port, "0");
    let watch = remote(
        "watch",
        port,
        &["--every", "0.2"],
        "instance 0 of host lab is served",
    );
    // zenoh's subscriptions reach the bridge
    std::thread::sleep(Duration::from_millis(500));
    service.fly(1.0, 0, fill);
    service.event(Alarm::Gps, true);
    service.fly(1.0, Alarm::Gps.bit(), fill);
    let before = service.frame;
    std::thread::sleep(Duration::from_millis(300));
    let report = first.stop();
    assert!(
        report.starts_with(&format!(
            "bridge: {before} residuals of 1 instance(s), 0 lost"
        )),
        "{report}"
    );
    assert!(
        report.contains("zenoh as host lab: instance 0: residual "),
        "{report}"
    );
    // the host flies on while its bridge is down: the viewer says so, and counts what it missed
    service.fly(3.0, Alarm::Gps.bit(), fill);
    let missed = service.frame - before;
    let second = bridge(&setup, port, "0");
    service.fly(3.0, Alarm::Gps.bit(), fill);
    std::thread::sleep(Duration::from_millis(300));
    let (lines, log) = watch.stop_with_log();
    second.stop();

    let gone = log
        .find("no residuals of SITL instance 0 for 2 s: is `sitl-observer bridge --zenoh-listen` running on the remote host and listening at tcp/127.0.0.1:")
        .unwrap_or_else(|| panic!("the watch never said the bridge went:\n{log}"));
    let back = log
        .find("residuals of SITL instance 0 are arriving again")
        .unwrap_or_else(|| panic!("the watch never said the bridge is back:\n{log}"));
    assert!(gone < back, "{log}");
    assert!(log.contains("instance 0 of host lab is gone"), "{log}");
    // every residual the bridges published reached the watch; what it missed is counted as lost
    let (received, lost) = watched(&log, 0);
    assert_eq!(received + lost, u64::from(service.frame), "{log}");
    // (the frames of the second bridge's first moments, before the viewer is back, too)
    assert!(
        lost >= u64::from(missed),
        "{lost} lost of {missed} missed\n{log}"
    );
    assert!(
        lost < u64::from(missed) + 2400,
        "{lost} lost of {missed} missed\n{log}"
    );

    assert!(
        lines
            .lines()
            .next()
            .unwrap()
            .trim_start()
            .starts_with("frame"),
        "{lines}"
    );
    let alarm = lines
        .lines()
        .find(|l| l.contains("alarm gps raised"))
        .unwrap_or_else(|| panic!("no alarm line:\n{lines}"));
    assert!(alarm.trim_start().starts_with("1200 "), "{alarm}");
    // residual lines from both bridges' times, gps_n's value as published
    let frames: Vec<u32> = lines
        .lines()
        .filter(|l| l.contains(" ok "))
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect();
    assert!(frames.iter().any(|&f| f < before), "{lines}");
    assert!(frames.iter().any(|&f| f > before + missed), "{lines}");
    assert!(lines.contains("1.50e0"), "{lines}");
}

#[test]
fn eight_vehicles_at_1200_hz_reach_one_remote_watch_with_none_lost() {
    let setup = Setup::new("remeight");
    let port = free_port();
    // each vehicle's publishers stand before the bridge starts, then all fly at once
    let (created, go) = (Barrier::new(9), Barrier::new(9));
    let (bridge, watch) = std::thread::scope(|scope| {
        for n in 0..8 {
            let (setup, created, go) = (&setup, &created, &go);
            scope.spawn(move || {
                let mut service = FakeService::of_instance(setup, n);
                created.wait();
                go.wait();
                service.fly(5.0, 0, fill);
            });
        }
        created.wait();
        let bridge = bridge(&setup, port, "0-7");
        let watch = remote(
            "watch",
            port,
            &["--instances", "0-7", "--every", "0.5"],
            "mirroring instance(s) 0,1,2,3,4,5,6,7",
        );
        // zenoh's subscriptions reach the bridge
        std::thread::sleep(Duration::from_millis(1500));
        go.wait();
        (bridge, watch)
    });
    std::thread::sleep(Duration::from_millis(500));
    let (_, log) = watch.stop_with_log();
    let report = bridge.stop();
    assert!(
        report.starts_with("bridge: 48000 residuals of 8 instance(s), 0 lost"),
        "{report}"
    );
    for n in 0..8 {
        assert_eq!(watched(&log, n), (6000, 0), "instance {n}:\n{log}");
    }
}

#[test]
fn a_remote_reader_that_stops_reading_delays_neither_the_bridge_nor_another_reader() {
    let (host, stalled, live) = (
        Setup::new("remstallhost"),
        Setup::new("remstallslow"),
        Setup::new("remstalllive"),
    );
    let port = free_port();
    let mut service = FakeService::new(&host);
    let bridge = bridge(&host, port, "0");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mirror = |setup: &Setup| {
        Service::launch_program(
            bridge_binary(),
            setup,
            &["--mirror", &endpoint],
            "instance 0 of host lab is served",
        )
    };
    let (slow, fast) = (mirror(&stalled), mirror(&live));
    // the live reader's residuals, and how late each came after the host published it
    let stop = AtomicBool::new(false);
    // the last frame the live reader saw
    let last_seen = AtomicU32::new(0);
    // fast enough to fill a stopped reader's link within seconds, slow enough that the bridge
    // keeps up on two cores shared with the rest of the suite (at 10 kHz it lost 384 frames
    // from its own queue in one full run, starved, not delayed by the stopped reader)
    const HZ: f64 = 5_000.0;
    let (received, worst) = std::thread::scope(|scope| {
        let reader = scope.spawn(|| {
            let transport = Transport::new(Some(&live.0)).unwrap();
            let residuals = transport.subscriber(Residuals, 0).unwrap();
            let (mut received, mut worst, mut start) = (0u64, Duration::ZERO, None);
            while !stop.load(Ordering::Relaxed) {
                while let Some(r) = residuals.receive().unwrap() {
                    let now = Instant::now();
                    // frame k is due at k / HZ after the first
                    let start = *start.get_or_insert(now);
                    let due = start + Duration::from_secs_f64(f64::from(r.frame_count - 1) / HZ);
                    worst = worst.max(now.saturating_duration_since(due));
                    received += 1;
                    last_seen.store(r.frame_count, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            (received, worst)
        });
        service.fly_at(HZ, 0.5, 0, fill);
        // one reader stops reading: its link fills within two seconds at this rate (3 MB/s)
        slow.signal(libc::SIGSTOP);
        service.fly_at(HZ, 6.0, 0, fill);
        // the last residual through the live mirror (on a loaded machine it trails by more than
        // a few hundred milliseconds), then a little more for the reader's queue
        let deadline = Instant::now() + Duration::from_secs(10);
        while last_seen.load(Ordering::Relaxed) < service.frame && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(100));
        stop.store(true, Ordering::Relaxed);
        reader.join().unwrap()
    });
    slow.signal(libc::SIGCONT);
    let published = u64::from(service.frame);
    let report = bridge.stop();
    let (fast_report, _) = fast.stop_with_log();
    let (slow_report, _) = slow.stop_with_log();
    assert!(
        report.starts_with(&format!(
            "bridge: {published} residuals of 1 instance(s), 0 lost"
        )),
        "{report}"
    );
    // (the test's own reader may lose a few from its queue, when the machine starves it)
    assert!(
        received * 100 >= published * 99,
        "{received} of {published}"
    );
    assert!(
        fast_report.starts_with(&format!("mirror: {published} residuals")),
        "{fast_report}"
    );
    assert!(
        worst < Duration::from_millis(500),
        "the live reader got a residual {worst:?} late"
    );
    // the stalled one lost what its link could not hold, and counted it
    assert!(slow_report.starts_with("mirror: "), "{slow_report}");
    eprintln!("live: {fast_report}stalled: {slow_report}worst lateness {worst:?}");
}

#[test]
fn a_remote_page_shows_what_a_local_page_shows() {
    let setup = Setup::new("rempage");
    let port = free_port();
    let mut service = FakeService::new(&setup);
    let bridge = bridge(&setup, port, "0");
    let local = Service::dashboard(&setup, &[]);
    let mut c = Command::new(binary());
    c.args(["dashboard", "--bind", "127.0.0.1:0", "--remote"])
        .arg(format!("tcp/127.0.0.1:{port}"));
    let far = Service::started(c, "dashboard --remote", "dashboard of SITL instance");
    let mut browser = Browser::launch();
    let pages = [
        browser.open(&local.url(), 1400, 1000),
        browser.open(&far.url(), 1400, 1000),
    ];
    std::thread::sleep(Duration::from_millis(1000));
    service.fly(2.0, 0, fill);
    service.event(Alarm::Baro, true);
    let raised_s = service.time_us() as f64 * 1e-6;
    service.fly(1.0, Alarm::Baro.bit(), fill);
    service.event(Alarm::Baro, false);
    service.fly(1.0, 0, fill);
    let published = service.frame;
    let shown = |browser: &mut Browser, page| {
        let (v, ok) = browser.wait_for(
            page,
            &format!(
                "parseInt(document.getElementById('counts').textContent.slice(7)) >= {published}"
            ),
            Duration::from_secs(10),
        );
        assert!(ok, "a page stopped at {v} of {published} frames");
        let script = "JSON.stringify({ \
            last: [...document.querySelectorAll('tr[data-channel] .last')].map((e) => e.textContent), \
            log: document.getElementById('alarm-log').textContent, \
            counts: document.getElementById('counts').textContent, \
            liveness: document.getElementById('liveness').textContent, \
            compute: document.getElementById('compute').textContent, \
            max: window.dashboard.hi.map((h) => Math.max(...h.filter((v) => v !== null))) })";
        browser.evaluate(page, script).as_str().unwrap().to_owned()
    };
    let (near, remote) = (
        shown(&mut browser, &pages[0]),
        shown(&mut browser, &pages[1]),
    );
    assert_eq!(near, remote, "the local page against the remote one");
    assert!(remote.contains(&format!("baro{raised_s:.3}")), "{remote}");
    assert!(remote.contains("\"liveness\":\"live\""), "{remote}");
    let shot = build_dir().join("dashboard-remote.png");
    browser.screenshot(&pages[1], &shot);
    eprintln!("the remote page as it looked: {}", shot.display());

    // the bridge goes: the remote page says the service is gone, the local one does not
    let _ = bridge.stop();
    let (v, ok) = browser.wait_for(
        &pages[1],
        "document.getElementById('liveness').textContent.includes('service gone') && document.getElementById('liveness').textContent",
        Duration::from_secs(10),
    );
    assert!(ok, "the remote page never said the service went: {v}");
    drop(browser);
    far.stop();
    local.stop();
}

#[test]
fn a_malformed_remote_endpoint_is_refused_with_one_line() {
    for endpoint in ["127.0.0.1:7447", "quic/127.0.0.1:7447", "tcp/127.0.0.1"] {
        let out = Command::new(binary())
            .args(["watch", "--remote", endpoint, "--lines", "1"])
            .output()
            .unwrap();
        assert_refused(&out, "is not a zenoh endpoint");
    }
    let out = Command::new(bridge_binary())
        .args(["--zenoh-listen", "udp/127.0.0.1"])
        .output()
        .unwrap();
    assert_refused(&out, "is not a zenoh endpoint");
}
