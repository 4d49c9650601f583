//! `sitl-observer dashboard` as its users see it: a headless Chromium opens the page while the
//! test publishes residuals and alarm events as the observer service would, and reads what the
//! page shows: the values, a one-frame spike, an alarm logged and shaded, eight pages at once
//! beside a stalled viewer, frames stopping, the service going and coming back.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use observer::output::Output;
use serde_json::Value;
use system_tests::browser::{Browser, Page};
use system_tests::{FakeService, Service, Setup, build_dir};
use wire::{Alarm, Residual};

/// What the test publishes on the measured channels: channel k reads this residual (gps_n's
/// well apart from the others, which it would otherwise share its pixels with, and well inside
/// its calibrated band).
fn value(k: usize) -> f64 {
    if k == 0 {
        1.5
    } else {
        0.001 * (k as f64 + 1.0)
    }
}

/// The index of `gyro_x` among the 16 sensor channels, and the spike it gets in one frame.
const SPIKE_CHANNEL: usize = 7;
const SPIKE: f64 = 0.0625;

/// Residuals as the test publishes them, with the spike in frame `spike`.
fn fill(spike: Option<u32>) -> impl Fn(&mut Residual) {
    move |r| {
        for (i, c) in Output::SENSORS.iter().enumerate() {
            r.r[c.index()] = value(i);
        }
        if spike == Some(r.frame_count) {
            r.r[Output::SENSORS[SPIKE_CHANNEL].index()] = SPIKE;
        }
    }
}

fn wait_text(browser: &mut Browser, page: &Page, id: &str, want: &str) {
    let (v, ok) = browser.wait_for(
        page,
        &format!("document.getElementById('{id}').textContent.includes('{want}') && document.getElementById('{id}').textContent"),
        Duration::from_secs(10),
    );
    assert!(ok, "#{id} never read {want:?}: {v}");
}

/// Pixels of the panel's canvas near `rgb` (within `tolerance` per component).
fn pixels(browser: &mut Browser, page: &Page, panel: &str, rgb: [u8; 3], tolerance: u8) -> u64 {
    let [r, g, b] = rgb;
    let script = format!(
        "(() => {{ const c = document.querySelector('#panel-{panel} canvas'); \
         const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0; \
         for (let i = 0; i < d.length; i += 4) {{ \
           if (Math.abs(d[i] - {r}) <= {tolerance} && Math.abs(d[i + 1] - {g}) <= {tolerance} && Math.abs(d[i + 2] - {b}) <= {tolerance}) n++; }} \
         return n; }})()"
    );
    browser.evaluate(page, &script).as_u64().unwrap()
}

/// A raw HTTP request; returns the status line.
fn request(port: u16, head: &str) -> String {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.write_all(head.as_bytes()).unwrap();
    let mut reply = String::new();
    let _ = s.read_to_string(&mut reply);
    reply.lines().next().unwrap_or_default().to_owned()
}

/// A client that opens the live socket and then never reads: a stalled browser.
fn stalled_viewer(port: u16) -> TcpStream {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        s,
        "GET /live HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    )
    .unwrap();
    s
}

#[test]
fn the_page_shows_the_residuals_alarms_and_liveness_to_eight_viewers_and_survives_a_restart() {
    let setup = Setup::new("dashweb");
    let dashboard = Service::dashboard(&setup, &[]);
    let (url, port) = (dashboard.url(), dashboard.port());

    // only its own paths, only GET, no cross-origin socket; the vendored licence is served
    assert_eq!(
        request(port, "GET /nope HTTP/1.1\r\n\r\n"),
        "HTTP/1.1 404 Not Found"
    );
    assert_eq!(
        request(port, "POST / HTTP/1.1\r\n\r\n"),
        "HTTP/1.1 405 Method Not Allowed"
    );
    assert_eq!(
        request(
            port,
            &format!(
                "GET /live HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://evil.example\r\nUpgrade: websocket\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
            )
        ),
        "HTTP/1.1 403 Forbidden"
    );
    assert_eq!(
        request(port, "GET /vendor/uplot/LICENSE HTTP/1.1\r\n\r\n"),
        "HTTP/1.1 200 OK"
    );

    let mut browser = Browser::launch();
    let page = browser.open(&url, 1400, 1000);
    wait_text(
        &mut browser,
        &page,
        "liveness",
        "waiting for the observer service",
    );
    assert_eq!(
        browser.text(&page, "round-trip"),
        "sitl round trip not reported"
    );

    // residuals arrive: the page goes live and shows what was published
    let mut service = FakeService::new(&setup);
    // (frame 1506 lies inside a burst of 12: never the last sample a tick sees)
    service.fly(2.0, 0, fill(Some(1506)));
    wait_text(&mut browser, &page, "liveness", "live");
    for (k, c) in Output::SENSORS.iter().enumerate() {
        let shown = browser.evaluate(
            &page,
            &format!(
                "document.querySelector('tr[data-channel={}] .last').textContent",
                c.name()
            ),
        );
        let shown: f64 = shown.as_str().unwrap().parse().unwrap();
        assert!(
            (shown - value(k)).abs() <= 1e-3 * value(k).abs(),
            "{c}: the page shows {shown}, the service published {}",
            value(k)
        );
    }
    assert!(browser.dashboard_frames(&page) >= 2000);
    wait_text(&mut browser, &page, "compute", "p50 2.500 us");
    // SITL's round trip, from the frames whose shim reported one
    wait_text(
        &mut browser,
        &page,
        "round-trip",
        "sitl round trip p50 830.0 us",
    );
    // the one-frame spike among 40 frames a tick survives into the plotted maxima
    let maxima = browser.evaluate(&page, &format!("window.dashboard.hi[{SPIKE_CHANNEL}]"));
    let maxima: Vec<f64> = maxima
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert_eq!(
        maxima.iter().filter(|&&m| m == SPIKE).count(),
        1,
        "exactly one tick holds the spike"
    );
    // the plots are drawn: gps_n's colour in the position panel, its trace over the 4 s
    // published (about 50 pixels of the 60 s window; its dashed band may lie under gps_e's,
    // whose calibrated band is within 0.3 % of its own)
    let ink = pixels(&mut browser, &page, "position", [0x15, 0x65, 0xc0], 12);
    assert!(ink > 30, "only {ink} pixels of gps_n's trace");
    // every plot's y axis carries three labelled ticks or more, at the page's default size
    let ticks = browser.evaluate(
        &page,
        "[...document.querySelectorAll('.panel')].map((p) => p.id + '=' + (p.dataset.yticks || ''))",
    );
    let ticks: Vec<&str> = ticks
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert_eq!(ticks.len(), 5, "{ticks:?}");
    for panel in &ticks {
        let labels: Vec<&str> = panel.split_once('=').unwrap().1.split('|').collect();
        assert!(labels.len() >= 3, "{panel}");
        // numbers, and none a negative zero
        assert!(
            labels.iter().all(|l| l
                .parse::<f64>()
                .is_ok_and(|v| v != 0.0 || !l.starts_with('-'))),
            "{panel}"
        );
    }

    // an alarm: logged, named in the header while it stands, shaded
    // the canvas is transparent: a shaded pixel holds the fill's own colour, at its alpha
    let shade = [229, 57, 53];
    let unshaded = pixels(&mut browser, &page, "position", shade, 8);
    service.event(Alarm::Gps, true);
    let raised_s = service.time_us() as f64 * 1e-6;
    service.fly(0.3, Alarm::Gps.bit(), fill(None));
    wait_text(&mut browser, &page, "alarms", "alarms gps");
    // the standing alarm at the top, also for a viewer who joins while it stands
    let standing = format!("ALARM gps since {raised_s:.2} s");
    wait_text(&mut browser, &page, "standing", &standing);
    let late = browser.open(&url, 1000, 800);
    wait_text(&mut browser, &late, "standing", &standing);
    // the first page to the front again: a page behind is not redrawn
    browser.call(Some(&page), "Page.bringToFront", serde_json::json!({}));
    service.fly(0.9, Alarm::Gps.bit(), fill(None));
    service.event(Alarm::Gps, false);
    let cleared_s = service.time_us() as f64 * 1e-6;
    service.fly(1.0, 0, fill(None));
    wait_text(&mut browser, &page, "alarm-log", &format!("{cleared_s:.3}"));
    let log = browser.text(&page, "alarm-log");
    // with why it rose: the fake service's evidence, an onset of the barometer
    assert!(
        log.contains(&format!(
            "gps{raised_s:.3}{cleared_s:.3}onset of baro_alt at 9.50 (threshold 4.00)"
        )),
        "the alarm log reads {log:?}"
    );
    wait_text(&mut browser, &page, "alarms", "alarms -");
    for p in [&page, &late] {
        assert_eq!(
            browser.evaluate(p, "document.getElementById('standing').hidden"),
            Value::Bool(true),
            "the banner goes with the alarm"
        );
    }
    let shaded = pixels(&mut browser, &page, "position", shade, 8);
    assert!(
        shaded > unshaded + 500,
        "the alarm's 1.2 s are not shaded: {shaded} pixels against {unshaded} before"
    );
    let shot = build_dir().join("dashboard.png");
    browser.screenshot(&page, &shot);
    assert!(std::fs::metadata(&shot).unwrap().len() > 20_000);
    eprintln!("the page as it looked: {}", shot.display());

    // eight pages at once, and a viewer that never reads, which delays nobody
    let _stalled = stalled_viewer(port);
    let mut pages = vec![page.clone(), late];
    for _ in 2..8 {
        pages.push(browser.open(&url, 1000, 800));
    }
    service.fly(1.0, 0, fill(None));
    for p in &pages {
        wait_text(&mut browser, p, "liveness", "live");
        wait_text(&mut browser, p, "alarm-log", &format!("{raised_s:.3}"));
        // a page opened after the alarm has it once: from the log, not again from the history
        let rows = browser.evaluate(p, "document.querySelectorAll('#alarm-log tbody tr').length");
        assert_eq!(rows, 1, "{}", browser.text(p, "alarm-log"));
    }
    let before: Vec<u64> = pages.iter().map(|p| browser.dashboard_frames(p)).collect();
    service.fly(1.5, 0, fill(None));
    let published = u64::from(service.frame);
    for (p, before) in pages.iter().zip(before) {
        let (v, ok) = browser.wait_for(
            p,
            &format!(
                "parseInt(document.getElementById('counts').textContent.slice(7)) >= {published}"
            ),
            Duration::from_secs(5),
        );
        assert!(
            ok,
            "a page stopped at {v} of {published} frames (it had {before})"
        );
    }

    // frames stop; then the service goes; then it comes back with a new run
    std::thread::sleep(Duration::from_millis(2500));
    wait_text(&mut browser, &page, "liveness", "no frames for 2 s");
    drop(service);
    wait_text(&mut browser, &page, "liveness", "service gone");
    let mut service = FakeService::new(&setup);
    service.fly(1.0, 0, fill(None));
    for p in &pages {
        wait_text(&mut browser, p, "liveness", "live");
    }
    let (t, ok) = browser.wait_for(
        &page,
        "window.dashboard.t.length > 5 && Math.max(...window.dashboard.t) < 2 && window.dashboard.t.length",
        Duration::from_secs(5),
    );
    assert!(
        ok,
        "the plots did not start again with the new run: first t {t}"
    );
    drop(pages);
    drop(browser);
    let report = dashboard.stop();
    assert!(report.starts_with("dashboard: "), "{report}");
}

#[test]
fn a_swarms_page_lists_every_vehicle_with_its_alarms_and_shows_each_ones_plots() {
    let setup = Setup::new("dashswarm");
    let dashboard = Service::dashboard(&setup, &["--instances", "0,1"]);
    assert!(
        dashboard
            .ready
            .contains("dashboard of SITL instances 0,1 at http://"),
        "{}",
        dashboard.ready
    );
    let (url, port) = (dashboard.url(), dashboard.port());
    assert_eq!(
        request(port, "GET /live?instance=7 HTTP/1.1\r\n\r\n"),
        "HTTP/1.1 404 Not Found",
        "an instance the dashboard does not show"
    );
    // vehicle 1 has a GPS alarm standing, vehicle 0 none
    let mut calm = FakeService::of_instance(&setup, 0);
    let mut glitched = FakeService::of_instance(&setup, 1);
    calm.fly(0.5, 0, fill(None));
    glitched.fly(0.5, 0, fill(None));
    glitched.event(Alarm::Gps, true);
    glitched.fly(0.5, Alarm::Gps.bit(), fill(None));
    calm.fly(0.5, 0, fill(None));

    let mut browser = Browser::launch();
    let page = browser.open(&url, 1400, 1000);
    wait_text(&mut browser, &page, "instance", "instance 0");
    let overview = |browser: &mut Browser, page: &Page, n: u32| {
        browser
            .evaluate(
                page,
                &format!(
                    "(() => {{ const a = document.querySelector('#vehicles a[data-instance=\"{n}\"]'); \
                     return a && !document.getElementById('vehicles').hidden && [a.textContent, a.className, a.getAttribute('aria-current')]; }})()"
                ),
            )
    };
    let (v, ok) = browser.wait_for(
        &page,
        "document.querySelectorAll('#vehicles a').length == 2 && document.querySelector('#vehicles a[data-instance=\"1\"]').textContent.includes('alarms gps')",
        Duration::from_secs(10),
    );
    assert!(ok, "the overview never listed both vehicles: {v}");
    let zero = overview(&mut browser, &page, 0);
    let one = overview(&mut browser, &page, 1);
    assert!(
        zero[0].as_str().unwrap().starts_with("instance 0: ")
            && zero[0]
                .as_str()
                .unwrap()
                .contains(", no alarm, 1200 frames")
            && zero[2] == "page",
        "{zero}"
    );
    assert!(
        one[0].as_str().unwrap().starts_with("instance 1: ")
            && one[0]
                .as_str()
                .unwrap()
                .contains(", alarms gps, 1200 frames")
            && one[1].as_str().unwrap().contains("raised")
            && one[2].is_null(),
        "{one}"
    );
    assert_eq!(browser.text(&page, "alarms"), "alarms -");
    let shot = build_dir().join("dashboard-swarm.png");
    browser.screenshot(&page, &shot);
    eprintln!("the swarm's page as it looked: {}", shot.display());
    // the other vehicle's plots, on demand
    let second = browser.open(&format!("{url}?instance=1"), 1400, 1000);
    wait_text(&mut browser, &second, "instance", "instance 1");
    wait_text(&mut browser, &second, "alarms", "alarms gps");
    wait_text(&mut browser, &second, "standing", "gps");
    drop(browser);
    let report = dashboard.stop();
    assert!(report.starts_with("dashboard: "), "{report}");
}
