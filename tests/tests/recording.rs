//! `serve --record` from outside: one MCAP file that the official Python reader opens with its
//! CRC checks on (every frame on every channel, the run's metadata, the settings attached), from
//! which a replay reproduces the live residuals bit for bit; and a recorder killed outright
//! (`kill -9`) loses at most its last second, which `sitl-observer recover` makes a complete,
//! indexed file again; and a recorder beside a dashboard that eight browser pages load keeps every
//! frame of a flight at SITL's pace.

use std::time::{Duration, Instant};

use recording::RunDir;
use simulator::model_flight::turning_hover;
use simulator::scenario::Scenario;
use system_tests::browser::{Browser, Page};
use system_tests::{Service, Setup, Sitl, python_mcap, run_ok};

/// Flies `flight` at SITL's pace, 1200 frames a second, each in lockstep with the service.
fn fly_at_pace(sitl: &mut Sitl, flight: &[wire::Frame]) {
    let start = Instant::now();
    for (k, chunk) in flight.chunks(12).enumerate() {
        assert_eq!(sitl.fly(chunk).len(), chunk.len());
        let due = start + Duration::from_secs_f64((k + 1) as f64 * 0.01);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
}

#[test]
fn serve_records_one_mcap_that_the_official_reader_opens_and_a_replay_reproduces() {
    let setup = Setup::new("mcaprec");
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("run");
    // a scenario put beside the recording before the run goes into its metadata
    RunDir::create(&record)
        .unwrap()
        .write_scenario(&Scenario::default())
        .unwrap();
    let service = Service::start(&setup, &["--record", record.to_str().unwrap()]);
    let flight = turning_hover(3.0, 833, 0.0, 0.01);
    let answers = Sitl::open(&setup.0).fly(&flight);
    assert_eq!(answers.len(), flight.len());
    let (report, _) = service.stop_by(libc::SIGINT);
    assert!(
        report.contains(&format!("recorded {} frame(s)", flight.len()))
            && report.contains("0 dropped, in 0 gap(s)"),
        "{report}"
    );

    let mcap = record.join("run.mcap");
    let read = python_mcap::read(&mcap).expect("the official reader opens it");
    let n = flight.len() as u64;
    for topic in ["frame", "residual", "measurement", "estimate", "status"] {
        assert_eq!(read["topics"][format!("/sitl/0/{topic}")], n, "{topic}");
    }
    let counts: Vec<u64> = flight.iter().map(|f| u64::from(f.frame_count)).collect();
    assert_eq!(
        read["frames"],
        serde_json::json!(counts),
        "every frame, in order"
    );
    let settings = std::fs::read_to_string(record.join("settings.toml")).unwrap();
    let run = &read["metadata"]["sitl_observer.run"];
    assert_eq!(run["settings"], settings.as_str());
    assert_eq!(run["instance"], "0");
    assert!(
        run["measured"].as_str().unwrap().starts_with("gps_n,gps_e"),
        "{run}"
    );
    assert!(run.get("scenario").is_some(), "{run}");
    assert_eq!(
        read["metadata"]["sitl_observer.summary"]["frames"],
        n.to_string()
    );
    assert_eq!(read["attachments"]["settings.toml"], settings.as_str());
    // a tenth of the 3.5 MB per flight second of the CSV files it replaces, or less
    let per_frame = std::fs::metadata(&mcap).unwrap().len() / n;
    assert!(per_frame < 700, "{per_frame} bytes per frame");

    system_tests::assert_replay_reproduces(&record);
}

#[test]
fn a_recorder_killed_outright_loses_at_most_its_last_second_and_recover_indexes_the_rest() {
    let setup = Setup::new("mcapkill");
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("run");
    let service = Service::start(&setup, &["--record", record.to_str().unwrap()]);
    let flight = turning_hover(5.0, 833, 0.0, 0.01);
    fly_at_pace(&mut Sitl::open(&setup.0), &flight);
    service.signal(libc::SIGKILL);
    drop(service);

    let mcap = record.join("run.mcap");
    let refused = python_mcap::read(&mcap).expect_err("a file without its index");
    assert!(!refused.is_empty());
    // every whole chunk reads: at most the last second is lost
    let mut frames = RunDir::new(&record).frames().unwrap();
    let kept: Vec<u32> = frames.by_ref().map(|f| f.unwrap().frame_count).collect();
    assert!(frames.cut_short().is_some(), "said to end early");
    let counts: Vec<u32> = flight.iter().map(|f| f.frame_count).collect();
    assert_eq!(kept[..], counts[..kept.len()], "the first frames, in order");
    assert!(
        kept.len() + 1200 >= flight.len(),
        "{} of {} frames kept",
        kept.len(),
        flight.len()
    );

    let said = run_ok(&["recover", mcap.to_str().unwrap()]);
    assert!(said.contains(&format!("{} frame(s)", kept.len())), "{said}");
    let read = python_mcap::read(&mcap).expect("the recovered file opens");
    assert_eq!(read["topics"]["/sitl/0/frame"], kept.len() as u64);
    assert_eq!(read["topics"]["/sitl/0/residual"], kept.len() as u64);
    assert!(record.join("run.mcap.cut").exists(), "the cut file is kept");
}

/// Seconds of the flight beside the dashboard: 60 in the suite; `SITL_OBSERVER_SOAK_S=600` flies
/// the ten minutes BENCHMARKS.md reports.
fn soak_seconds() -> f64 {
    std::env::var("SITL_OBSERVER_SOAK_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0)
}

#[test]
fn a_recorder_beside_a_dashboard_with_eight_viewers_keeps_every_frame() {
    let setup = Setup::new("mcapsoak");
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("run");
    // the recorder as a flight runs it: it never waits for the disk, it drops and counts
    let service = Service::start(&setup, &["--record", record.to_str().unwrap()]);
    let dashboard = Service::dashboard(&setup, &[]);
    let mut browser = Browser::launch();
    let url = dashboard.url();
    let pages: Vec<Page> = (0..8).map(|_| browser.open(&url, 1400, 1000)).collect();

    let seconds = soak_seconds();
    let flight = turning_hover(seconds, 833, 0.0, 0.01);
    let n = flight.len() as u64;
    let start = Instant::now();
    fly_at_pace(&mut Sitl::open(&setup.0), &flight);
    assert!(
        start.elapsed().as_secs_f64() >= seconds * 0.99,
        "at SITL's pace"
    );
    // every page was live throughout: it saw every frame, or counted the ones it missed
    for page in &pages {
        let (v, ok) = browser.wait_for(
            page,
            &format!(
                "(() => {{ const m = document.getElementById('counts').textContent.match(/frames (\\d+), lost (\\d+)/); \
                 return m && +m[1] + +m[2] >= {n} && m[0]; }})()"
            ),
            Duration::from_secs(10),
        );
        assert!(ok, "a page stopped at {v} of {n} frames");
    }
    let shown = browser.text(&pages[0], "counts");
    drop(pages);
    drop(browser);
    dashboard.stop();

    let (report, _) = service.stop_by(libc::SIGINT);
    eprintln!("{seconds} s beside 8 viewers ({shown}):\n{report}");
    assert!(
        report.contains(&format!("recorded {n} frame(s)"))
            && report.contains("0 dropped, in 0 gap(s)"),
        "{report}"
    );
    let read = python_mcap::read(&record.join("run.mcap")).expect("the official reader opens it");
    assert_eq!(read["topics"]["/sitl/0/frame"], n);
    assert_eq!(read["topics"]["/sitl/0/residual"], n);
    assert!(
        read["topics"].get("/sitl/0/gaps").is_none_or(|g| g == 0),
        "{}",
        read["topics"]
    );
}
