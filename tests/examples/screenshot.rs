//! Takes a screenshot of a running dashboard as the README shows it: headless Chromium, once the
//! page is live and has 30 updates, and `SECONDS` later (default 1). Usage:
//! `cargo run -p system-tests --example screenshot -- http://127.0.0.1:8080/ dashboard.png [SECONDS]`.
//! The browser starts before the page is live: its start takes both cores for a moment.

use std::time::Duration;

fn main() {
    let mut args = std::env::args().skip(1);
    let (Some(url), Some(out)) = (args.next(), args.next()) else {
        eprintln!("usage: screenshot URL OUT.png [SECONDS]");
        std::process::exit(2);
    };
    let after: f64 = args
        .next()
        .map_or(1.0, |s| s.parse().expect("SECONDS is a number"));
    let mut browser = system_tests::browser::Browser::launch();
    let page = browser.open(&url, 1400, 1000);
    let (_, live) = browser.wait_for(
        &page,
        "document.getElementById('liveness').textContent === 'live' && window.dashboard.t.length > 30",
        Duration::from_secs(60),
    );
    if !live {
        eprintln!("the page at {url} did not go live within 60 s");
        std::process::exit(1);
    }
    std::thread::sleep(Duration::from_secs_f64(after));
    browser.screenshot(&page, std::path::Path::new(&out));
    println!("{out}");
}
