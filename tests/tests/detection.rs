//! Fault detection across processes: `serve` with the shipped calibration raises a GPS alarm in
//! the residual of the frame where it decides it, publishes its raise and clear on the alarm
//! service, logs them, counts them in its report, records them in residuals.csv, and `replay`
//! reproduces them bit for bit; `calibrate` learns from recordings and refuses bad ones in one
//! line.

use std::path::{Path, PathBuf};

use recording::frames_csv::FramesCsv;
use service::settings::{SIMULATOR_CALIBRATION, Settings};
use simulator::mission::{Mission, Plan};
use simulator::scenario::{Fault, FaultKind, Scenario};
use simulator::simulation::{SimSettings, Simulation};
use system_tests::{Service, Setup, Sitl, assert_refused, run, run_ok};
use wire::{Alarm, Frame};

/// `seconds` of the built-in hover mission under `scenario`, frame by frame.
fn hover(seconds: f64, scenario: Scenario, seed: u64) -> Vec<Frame> {
    let settings = SimSettings {
        seed,
        ..SimSettings::default()
    };
    let mut sim = Simulation::new(
        &settings,
        Mission::new(Plan::builtin("hover", 0).unwrap()),
        scenario,
    );
    (0..(seconds * 1200.0) as usize)
        .map(|_| sim.step())
        .collect()
}

fn fault(kind: FaultKind, value: [f64; 3], start_s: f64, end_s: f64) -> Scenario {
    Scenario {
        fault: vec![Fault {
            kind,
            value,
            start_s,
            ramp_s: 0.0,
            end_s: Some(end_s),
        }],
    }
}

fn write(path: &Path, text: &str) -> PathBuf {
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

#[test]
fn serve_raises_publishes_logs_counts_and_records_an_alarm_that_replay_reproduces() {
    let setup = Setup::new("alarm");
    let dir = tempfile::tempdir().unwrap();
    let config = write(&dir.path().join("calibrated.toml"), SIMULATOR_CALIBRATION);
    let record = dir.path().join("run");
    let transport = wire::Transport::new(Some(&setup.0)).unwrap();
    let events = transport.subscriber(wire::Alarms, 0).unwrap();
    let service = Service::start(
        &setup,
        &[
            "--config",
            config.to_str().unwrap(),
            "--record",
            record.to_str().unwrap(),
        ],
    );
    let frames = hover(
        20.0,
        fault(FaultKind::GpsGlitch, [8.0, -6.0, 0.0], 12.0, 15.0),
        3,
    );
    let answers = Sitl::open(&setup.0).fly(&frames);
    let mut received = Vec::new();
    while let Some(event) = events.receive().unwrap() {
        received.push(*event);
    }
    let (report, log) = service.stop_with_log();

    // the alarm stands in the residuals from the frame that decided it, at the glitch's onset
    // within a fix, and while the glitch stands (the observer follows the jumped fixes within a
    // second, but they stay off the position their own velocity carries from the last fix
    // trusted): it clears a release after the glitch ends
    let gps = Alarm::Gps.bit();
    assert!(
        answers.iter().all(|a| a.alarms == 0 || a.alarms == gps),
        "only the GPS is named"
    );
    let changes: Vec<usize> = (1..answers.len())
        .filter(|&k| answers[k].alarms != answers[k - 1].alarms)
        .collect();
    let at = |k: usize| answers[k].time_us as f64 * 1e-6;
    assert_eq!(
        changes.len(),
        2,
        "{:?}",
        changes.iter().map(|&k| at(k)).collect::<Vec<_>>()
    );
    let [rise, fall] = [changes[0], changes[1]];
    assert_eq!(answers[rise].alarms, gps);
    for (k, window) in [(rise, 12.0..12.25), (fall, 16.0..17.0)] {
        assert!(
            window.contains(&at(k)),
            "{} at {} s",
            answers[k].alarms,
            at(k)
        );
    }

    // each raise and clear on the alarm service, in the frames the residuals say
    let expected: Vec<(u32, u64, u32)> = changes
        .iter()
        .map(|&k| {
            (
                answers[k].frame_count,
                gps,
                u32::from(answers[k].alarms != 0),
            )
        })
        .collect();
    let got: Vec<(u32, u64, u32)> = received
        .iter()
        .map(|e| (e.frame_count, e.alarm, e.raised))
        .collect();
    assert_eq!(got, expected);
    assert!(
        received
            .iter()
            .all(|e| e.alarms == u64::from(e.raised) * gps)
    );
    // the raise says why: a test of a GPS residual past its threshold; a clear says nothing
    for e in &received {
        let why = e.evidence();
        if e.raised == 1 {
            assert!(why.contains("of gps_"), "{why}");
            assert!(e.statistic >= e.threshold && e.threshold > 0.0, "{e:?}");
            assert!(log.contains(&why), "{why} not in {log}");
        } else {
            assert_eq!(why, "", "{e:?}");
        }
    }

    // logged with its time, and counted in the report
    assert!(log.contains("fault detection on"), "{log}");
    for (k, word) in [(rise, "raised"), (fall, "cleared")] {
        let line = format!(
            "alarm {word}: gps at {:.3} s (frame {})",
            at(k),
            answers[k].frame_count
        );
        assert!(log.contains(&line), "{line} not in {log}");
    }
    assert!(
        report.contains("alarms: raised 1 (gps 1), cleared 1 (gps 1)"),
        "{report}"
    );

    // the recording holds the events as they were published, the raise with its evidence
    let events_of = |file: &Path| -> Vec<(u32, u32, String)> {
        recording::run_mcap::McapReader::open(file)
            .unwrap()
            .filter_map(|item| match item.unwrap() {
                recording::run_mcap::Recorded::Event(e) => {
                    Some((e.frame_count, e.raised, e.evidence()))
                }
                _ => None,
            })
            .collect()
    };
    let published: Vec<(u32, u32, String)> = received
        .iter()
        .map(|e| (e.frame_count, e.raised, e.evidence()))
        .collect();
    assert_eq!(events_of(&record.join("run.mcap")), published);
    // and `recover`, which writes a file again, keeps them
    let copy = dir.path().join("copy.mcap");
    std::fs::copy(record.join("run.mcap"), &copy).unwrap();
    run_ok(&["recover", copy.to_str().unwrap()]);
    assert_eq!(events_of(&copy), published);

    // the recording carries them (exported as residuals.csv), and the replay reproduces the run
    // with them
    let exported = system_tests::assert_replay_reproduces(&record);
    let csv = std::fs::read_to_string(exported.join("residuals.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (names, gps_column) = (column("alarms"), column("alarm_gps"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let flagged = rows.iter().filter(|r| r[gps_column] == "1").count();
    assert_eq!(flagged, answers.iter().filter(|a| a.alarms == gps).count());
    assert_eq!(rows[rise][names], "gps");
    assert_eq!(rows[0][names], "-");
    assert_eq!(
        rows.iter()
            .filter(|r| r[column("alarm_baro")] == "1")
            .count(),
        0
    );
}

/// A recording directory as `serve --record` leaves it, of `frames` flown with `settings`.
fn recording(root: &Path, name: &str, frames: &[Frame], settings: &Settings) -> PathBuf {
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let file = std::fs::File::create(dir.join("frames.csv")).unwrap();
    let mut csv = FramesCsv::new(std::io::BufWriter::new(file)).unwrap();
    frames.iter().for_each(|f| csv.write(f).unwrap());
    csv.finish().unwrap();
    write(&dir.join("settings.toml"), &settings.to_toml());
    dir
}

/// `command --out OUT --recording DIR`.
fn on_recording<'a>(command: &'a str, out: &'a Path, dir: &'a Path) -> [&'a str; 5] {
    [
        command,
        "--out",
        out.to_str().unwrap(),
        "--recording",
        dir.to_str().unwrap(),
    ]
}

#[test]
fn calibrate_learns_from_recordings_and_refuses_bad_ones_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let flown = Settings {
        vehicle: SimSettings::default().airframe.observer_params(),
        ..Settings::default()
    };
    let good: Vec<PathBuf> = (0..3)
        .map(|seed| {
            recording(
                root,
                &format!("good{seed}"),
                &hover(45.0, Scenario::default(), seed),
                &flown,
            )
        })
        .collect();
    let out = root.join("learnt.toml");
    // 2 minutes of flight promise no false-alarm rate: calibrate says so, and how much would
    let mut args: Vec<&str> = vec!["calibrate", "--out", out.to_str().unwrap(), "--recording"];
    args.extend(good.iter().map(|p| p.to_str().unwrap()));
    assert_refused(
        &run(&args),
        "cannot promise 0.04 false alarms per hour per class",
    );
    // without a promise, thresholds from the largest statistics
    let unpromised = |recordings: &[&Path]| {
        let mut args: Vec<&str> = vec![
            "calibrate",
            "--false-alarms-per-hour",
            "0",
            "--out",
            out.to_str().unwrap(),
            "--recording",
        ];
        args.extend(recordings.iter().map(|p| p.to_str().unwrap()));
        run(&args)
    };
    let good_paths: Vec<&Path> = good.iter().map(PathBuf::as_path).collect();
    let done = unpromised(&good_paths);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let said = String::from_utf8_lossy(&done.stdout).into_owned();
    assert!(said.contains("no false-alarm rate promised"), "{said}");
    assert!(
        said.contains("calibrated 21 residual(s) from 3 recording(s)"),
        "{said}"
    );
    let learnt = Settings::load(Some(&out)).unwrap();
    assert!(learnt.detection.enabled());
    assert_eq!(learnt.vehicle, flown.vehicle);
    assert_eq!(learnt.detection.rate_hz, 1200.0);
    assert!(
        (learnt.detection.gps_lag_s - 0.2).abs() < 0.05,
        "{}",
        learnt.detection.gps_lag_s
    );

    let refused = |extra: &Path, needle: &str| {
        assert_refused(&unpromised(&[good_paths[0], good_paths[1], extra]), needle);
    };
    let short = recording(root, "short", &hover(8.0, Scenario::default(), 5), &flown);
    refused(&short, "flight 3 has");
    let noisy = recording(
        root,
        "noisy",
        &hover(
            45.0,
            fault(FaultKind::GyroNoise, [20.0, 0.0, 0.0], 20.0, 40.0),
            6,
        ),
        &flown,
    );
    refused(&noisy, "flight 3: the gyro_");
    let mut heavier = flown.clone();
    heavier.vehicle.mass *= 1.5;
    let foreign = recording(
        root,
        "foreign",
        &hover(45.0, Scenario::default(), 7),
        &heavier,
    );
    refused(&foreign, "another vehicle");
    // a recording without its settings needs --config
    std::fs::remove_file(foreign.join("settings.toml")).unwrap();
    assert_refused(
        &run(&on_recording("calibrate", &out, &foreign)),
        "no settings.toml",
    );
}

#[test]
fn evaluate_runs_a_campaign_as_tables_or_one_json_object_and_needs_a_calibration() {
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "evaluate",
        "--flights",
        "1",
        "--fault-free",
        "1",
        "--json",
    ]))
    .unwrap();
    assert_eq!(json["flights"], 14);
    assert_eq!(json["fault_free_flights"], 1);
    for side in ["detector", "gate"] {
        assert_eq!(json[side]["cases"].as_array().unwrap().len(), 13, "{side}");
        let [low, high] = [0, 1].map(|k| json[side]["false_alarms"]["interval_95"][k].as_f64());
        assert!(low.unwrap() <= high.unwrap(), "{side}");
    }
    // two-fault flights: one per ordered pair of the five classes
    let pairs: serde_json::Value = serde_json::from_str(&run_ok(&[
        "evaluate",
        "--flights",
        "0",
        "--fault-free",
        "0",
        "--pairs",
        "1",
        "--json",
    ]))
    .unwrap();
    assert_eq!(pairs["pair_flights"], 20);
    let scored = pairs["detector"]["pairs"].as_array().unwrap();
    assert_eq!(scored.len(), 20);
    assert!(scored.iter().all(|p| p["flights"] == 1), "{scored:?}");
    let tables = run_ok(&["evaluate", "--flights", "1", "--fault-free", "1"]);
    assert!(tables.contains("| gps-glitch | 15 m | 1 |"), "{tables}");
    assert!(
        tables.contains("h of fault-free flight, per flight hour (count; 95 % interval)"),
        "{tables}"
    );
    assert!(tables.contains("the development range"), "{tables}");
    let dir = tempfile::tempdir().unwrap();
    let plain = write(&dir.path().join("plain.toml"), "");
    assert_refused(
        &run(&["evaluate", "--config", plain.to_str().unwrap()]),
        "no calibrated [detection] table",
    );
    // the seed ranges stay apart: no campaign on the calibration's flights, none across ranges,
    // and calibration flies its own
    assert_refused(
        &run(&["evaluate", "--seed", "900000000"]),
        "the calibration range",
    );
    assert_refused(
        &run(&["evaluate", "--flights", "1", "--seed", "99999990"]),
        "keep a campaign's flights in one seed range",
    );
    let out = dir.path().join("out.toml");
    assert_refused(
        &run(&[
            "calibrate",
            "--simulated",
            "2",
            "--seed",
            "5",
            "--out",
            out.to_str().unwrap(),
        ]),
        "calibration flights come from the calibration range",
    );
    let held_out = run_ok(&[
        "evaluate",
        "--flights",
        "1",
        "--fault-free",
        "1",
        "--seed",
        "500000000",
    ]);
    assert!(held_out.contains("a held-out range"), "{held_out}");
}

#[test]
fn identify_refuses_too_little_flight_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let flown = Settings {
        vehicle: SimSettings::default().airframe.observer_params(),
        ..Settings::default()
    };
    let short = recording(
        dir.path(),
        "short",
        &hover(40.0, Scenario::default(), 3),
        &flown,
    );
    let out = dir.path().join("identified.toml");
    assert_refused(
        &run(&on_recording("identify", &out, &short)),
        "identification needs 60 s or more",
    );
    assert!(!out.exists());
}
