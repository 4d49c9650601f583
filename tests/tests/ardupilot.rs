//! The real ArduCopter SITL (4.7.0-dev), built from ArduPilot's source and linked with the shim by
//! the steps of `client-sitl-shim/ardupilot/README.md`, flown over MAVLink (pymavlink) against
//! the built-in quadrotor as its JSON physics and the observer service:
//!
//! - without the shim, `sim --json --publish` feeds the service the true state, which it takes
//!   with `[observer] measured = "truth"`, every frame of the flight;
//! - with the shim: three fault-free flights of different missions, recorded, from which
//!   `calibrate` learns the detector's table for this vehicle, sensors and autopilot; then, with
//!   that calibration, a third mission raises no alarm, and SITL's own fault parameters, set over
//!   MAVLink one after the other (a GPS glitch, an accelerometer bias, gyro noise, a baro drift;
//!   a motor's lost thrust in a flight of its own), are each named, soon, by the first alarm of
//!   their true windows.
//!
//! The flights take turns (one SITL instance, two cores); each test has its own iceoryx2 prefix.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, OnceLock};

use campaign::verdict::{AlarmLog, Answered, Judged, expected_class, judge, verdict};
use serde_json::{Value, json};
use service::wait::WaitStrategy;
use simulator::scenario::{Fault, FaultKind, Scenario};
use system_tests::ardupilot::{Ardupilot, Flight, Flown};
use system_tests::{Setup, count, run_ok};

/// Longest a fault may act before the right class is named, s of the autopilot's time: the
/// goal delays of DETECTION.md at the sizes flown (a GPS glitch's at 5 m, for SITL's 11 m). The
/// onsets are the ground station's last known time before it sent the parameter, so the delays
/// measured are upper bounds.
fn named_within_s(kind: FaultKind) -> f64 {
    match kind {
        FaultKind::GpsGlitch => 0.4,
        FaultKind::BaroDrift => 3.0,
        FaultKind::AccelBias => 0.5,
        FaultKind::GyroNoise => 0.25,
        FaultKind::Motor => 0.3,
    }
}

/// SITL's speed-up: five times real time, 6000 frames a second, so that the service's frame
/// buffer (1024) holds what arrives while two busy cores stall it for 170 ms.
const SPEEDUP: u32 = 5;

/// The flights take turns.
fn flying() -> MutexGuard<'static, ()> {
    static FLYING: Mutex<()> = Mutex::new(());
    FLYING
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// ArduCopter, built once per machine and once per test run.
fn ardupilot() -> &'static Ardupilot {
    static BUILT: OnceLock<Ardupilot> = OnceLock::new();
    BUILT.get_or_init(Ardupilot::prepare)
}

/// The test's directory (its configurations and recordings): removed at its end, or kept and
/// named with `SITL_OBSERVER_KEEP_FLIGHTS` set, to look at the flights with `figures` or
/// `replay`.
struct Workdir {
    path: PathBuf,
    removed_on_drop: Option<tempfile::TempDir>,
}

impl Workdir {
    fn new() -> Workdir {
        let dir = tempfile::tempdir().expect("a directory for the flights");
        if std::env::var_os("SITL_OBSERVER_KEEP_FLIGHTS").is_some() {
            let kept = dir.keep();
            eprintln!("the flights are kept in {}", kept.display());
            Workdir {
                path: kept,
                removed_on_drop: None,
            }
        } else {
            Workdir {
                path: dir.path().to_owned(),
                removed_on_drop: Some(dir),
            }
        }
    }

    fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Removes a recording once it has been used, unless the flights are kept: a flight's
    /// recording is 3.5 MB per second of flight, and a disk still writing back the flights before
    /// stalls the service's recorder.
    fn done_with(&self, record: &Path) {
        if self.removed_on_drop.is_some() {
            std::fs::remove_dir_all(record).expect("the recording removed");
        }
    }
}

/// A square with turns, `size` metres a side at `altitude` metres; SITL's IMU noise on (with
/// JSON physics it counts the throttle only of the motors `SIM_VIB_MOT_MASK` names).
fn square(altitude: f64, size: f64) -> Value {
    json!({
        "altitude": altitude,
        "waypoints": [[size, 0, 0], [size, size, 90], [0, size, 180], [0, 0, 270]],
        "hold_s": 2,
        "params": {"SIM_VIB_MOT_MASK": 15},
    })
}

fn flight(with_shim: bool, config: &Path, plan: Value, record: Option<&Path>) -> Flight {
    Flight {
        with_shim,
        config: Some(config.to_owned()),
        plan,
        record: record.map(Path::to_owned),
        speedup: SPEEDUP,
        wait: WaitStrategy::Hybrid,
    }
}

/// What a flight's recording says: its alarms, as intervals of physics time, the time of its
/// last frame, and the frames the service refused (time and status).
struct Residuals {
    alarms: AlarmLog,
    end_s: f64,
    refused: Vec<(f64, String)>,
}

fn residuals(record: &Path) -> Residuals {
    let mut out = Residuals {
        alarms: AlarmLog::default(),
        end_s: 0.0,
        refused: Vec::new(),
    };
    let path = recording::RunDir::new(record).mcap_path();
    for item in recording::run_mcap::McapReader::open(&path).expect("run.mcap") {
        if let recording::run_mcap::Recorded::Frame(pair) = item.expect("a whole record") {
            let r = &pair.1;
            let t = r.time_us as f64 * 1e-6;
            out.alarms.add(t, r.alarms);
            if r.status() == Some(wire::Status::Rejected) {
                out.refused.push((t, r.status_text()));
            }
            out.end_s = t;
        }
    }
    out
}

/// The faults a flight set, with their windows in the autopilot's time (which is the physics').
fn scenario_of(flown: &Flown) -> Scenario {
    let time = |event: &str, name: &str| {
        flown
            .events
            .iter()
            .find(|e| e["event"] == event && e["name"] == name)
            .and_then(|e| e["boot_ms"].as_f64())
            .map(|ms| ms * 1e-3)
    };
    let fault = flown
        .events
        .iter()
        .filter(|e| e["event"] == "fault on")
        .map(|on| {
            let name = on["name"].as_str().expect("a fault's name");
            Fault {
                kind: FaultKind::named(name).expect("a fault the simulator knows"),
                value: [0.0; 3],
                start_s: time("fault on", name).expect("its onset"),
                ramp_s: 0.0,
                end_s: time("fault off", name),
            }
        })
        .collect();
    Scenario { fault }
}

/// Flies `plan` and says what happened.
fn fly(setup: &Setup, what: &str, flight: &Flight) -> Flown {
    let flown = ardupilot().fly(setup, flight);
    eprintln!(
        "== {what}: airborne at {:?} s, landed at {:?} s\n{}\n{}",
        flown.time_of("airborne"),
        flown.time_of("landed"),
        flown.report,
        flown.texts("observer").join("\n")
    );
    assert!(
        flown.time_of("landed").is_some(),
        "{what}: the flight did not end with a landing on command: {:?}",
        flown.events.last()
    );
    flown
}

/// Checks that the service had every frame of the flight (within 1 %: the machine may stall it
/// for longer than its buffer holds) and refused none after the take-off
/// (before it, the autopilot's sensors start: the GPS has no fix for some seconds); returns the
/// recording.
fn every_frame_taken(flown: &Flown, record: &Path) -> Residuals {
    let run = residuals(record);
    let frames = count(&flown.report, "frames");
    let lost = count(&flown.report, "lost");
    let airborne = flown.time_of("airborne").expect("a take-off");
    // SIM_JSON's physics runs at 1200 Hz of the autopilot's time
    assert!(
        frames as f64 > 0.98 * 1200.0 * run.end_s && lost * 100 < frames,
        "{frames} frames ({lost} lost) in a flight of {:.1} s:\n{}",
        run.end_s,
        flown.report
    );
    // the true position moves as its velocity says, frame to frame: its zero stays put (SITL
    // moves the point its `position` is measured from to the vehicle once a second)
    let mut last: Option<wire::Frame> = None;
    let mut worst = (0.0, 0.0);
    for frame in recording::RunDir::new(record).frames().expect("run.mcap") {
        let frame = frame.expect("a frame");
        if let Some(l) = last {
            let dt = (frame.time_us - l.time_us) as f64 * 1e-6;
            for i in 0..3 {
                let v = 0.5 * (frame.velocity_ned[i] + l.velocity_ned[i]);
                let off = (frame.position_ned[i] - l.position_ned[i] - v * dt).abs();
                if off > worst.0 {
                    worst = (off, frame.time_us as f64 * 1e-6);
                }
            }
        }
        last = Some(frame);
    }
    assert!(
        worst.0 < 0.01,
        "the true position jumps {:.3} m at {:.3} s",
        worst.0,
        worst.1
    );
    let late: Vec<_> = run.refused.iter().filter(|(t, _)| *t > airborne).collect();
    assert!(
        late.is_empty(),
        "{} frames refused in the air, the first {:?}:\n{}",
        late.len(),
        late.first(),
        flown.report
    );
    run
}

#[test]
fn arducopter_without_the_shim_flies_on_the_true_state_every_frame() {
    let _turn = flying();
    let setup = Setup::new("ardupilot-truth");
    let dir = Workdir::new();
    let truth = dir.join("truth.toml");
    std::fs::write(&truth, "[observer]\nmeasured = \"truth\"\n").unwrap();
    let record = dir.join("truth");
    let flown = fly(
        &setup,
        "without the shim",
        &flight(false, &truth, square(10.0, 20.0), Some(&record)),
    );
    let run = every_frame_taken(&flown, &record);
    dir.done_with(&record);
    // on the true state the residuals are the model's alone: no alarm
    assert!(
        run.alarms.intervals().is_empty(),
        "alarms on the true state: {:?}",
        run.alarms.intervals()
    );
}

#[test]
fn the_detector_calibrated_on_three_real_flights_names_sitls_faults_and_nothing_else() {
    let _turn = flying();
    let setup = Setup::new("ardupilot-faults");
    let dir = Workdir::new();
    // the service is told which vehicle the physics flies; the calibration learns the rest
    let vehicle = Path::new(env!("CARGO_MANIFEST_DIR")).join("../calibration/simulator.toml");
    // squares smaller and larger than the test's, lower and higher, several laps: 7.7 minutes
    // in the air, for thresholds are the largest statistics the calibration saw
    let missions = [(10.0, 15.0, 5), (15.0, 30.0, 4), (20.0, 20.0, 4)];
    let records: Vec<PathBuf> = (0..missions.len())
        .map(|k| dir.join(&format!("calibration{k}")))
        .collect();
    for (&(altitude, size, laps), record) in missions.iter().zip(&records) {
        let mut plan = square(altitude, size);
        plan["laps"] = json!(laps);
        fly(
            &setup,
            "a calibration flight",
            &flight(true, &vehicle, plan, Some(record)),
        );
    }
    let calibration = dir.join("calibration.toml");
    let mut args = vec![
        "calibrate".to_owned(),
        // minutes of flight promise no false-alarm rate: thresholds from the largest statistics
        "--false-alarms-per-hour".to_owned(),
        "0".to_owned(),
        "--out".to_owned(),
        calibration.to_string_lossy().into_owned(),
        "--recording".to_owned(),
    ];
    args.extend(records.iter().map(|r| r.to_string_lossy().into_owned()));
    eprintln!("{}", run_ok(&args));
    for record in &records {
        dir.done_with(record);
    }

    // a third mission, fault-free
    let record = dir.join("fault-free");
    let flown = fly(
        &setup,
        "fault-free",
        &flight(true, &calibration, square(12.0, 25.0), Some(&record)),
    );
    let run = every_frame_taken(&flown, &record);
    dir.done_with(&record);
    assert!(
        run.alarms.intervals().is_empty(),
        "false alarms in a fault-free flight:\n{}",
        verdict(&run.alarms, &Scenario::default(), run.end_s)
    );

    // the sensors' faults, one after the other; the baro's last, for its offset stays
    let mut plan = square(12.0, 25.0);
    plan["faults"] = json!([
        {"name": "gps-glitch", "at_s": 10, "for_s": 8, "params": {"SIM_GPS1_GLTCH_X": 0.0001}},
        {"name": "accel-bias", "at_s": 35, "for_s": 8, "params": {"SIM_ACC1_BIAS_X": 1.0}},
        {"name": "gyro-noise", "at_s": 60, "for_s": 8, "params": {"SIM_GYR1_RND": 30}},
        {"name": "baro-drift", "at_s": 85, "for_s": 8, "params": {"SIM_BARO_DRIFT": 0.5}},
    ]);
    plan["after_faults_s"] = json!(3);
    faults_are_named(&setup, &calibration, plan, &dir.join("sensors"));
    dir.done_with(&dir.join("sensors"));

    // a motor's lost thrust, in a flight of its own: the autopilot may end it with a failsafe
    let mut plan = square(12.0, 25.0);
    plan["faults"] = json!([
        {"name": "motor", "at_s": 10, "for_s": 5, "params": {"SIM_ENGINE_FAIL": 1, "SIM_ENGINE_MUL": 0.8}, "off": {"SIM_ENGINE_MUL": 1}},
    ]);
    plan["after_faults_s"] = json!(3);
    faults_are_named(&setup, &calibration, plan, &dir.join("motor"));
}

/// Flies `plan`'s faults and checks that each was named, rightly and soon, with no alarm before
/// the first.
fn faults_are_named(setup: &Setup, calibration: &Path, plan: Value, record: &Path) {
    let flown = fly(
        setup,
        "faults",
        &flight(true, calibration, plan, Some(record)),
    );
    let run = every_frame_taken(&flown, record);
    let scenario = scenario_of(&flown);
    // beside the recording, for `plot` to shade the faults' windows
    recording::RunDir::new(record)
        .write_scenario(&scenario)
        .expect("the scenario");
    let text = verdict(&run.alarms, &scenario, run.end_s);
    eprintln!("{text}");
    let (judged, missed) = judge(&run.alarms, &scenario, run.end_s);
    assert!(missed.is_empty(), "faults missed:\n{text}");
    for (k, fault) in scenario.fault.iter().enumerate() {
        let first = judged
            .iter()
            .find(|j| j.answered == Answered::Onset(k))
            .unwrap_or_else(|| panic!("{} answered only at its end:\n{text}", fault.kind.name()));
        assert!(
            first.right_class,
            "the {} fault's first alarm is {}, not {}:\n{text}",
            fault.kind.name(),
            first.alarm.class,
            expected_class(fault.kind)
        );
        let delay = first.alarm.raised_s - fault.start_s;
        assert!(
            delay < named_within_s(fault.kind),
            "the {} fault named {delay:.3} s after its onset:\n{text}",
            fault.kind.name()
        );
    }
    // before the first fault, the flight is fault-free; after it, the autopilot answers each
    // fault (it follows a glitched GPS away and flies back when it clears, it corrects the
    // drift a biased accelerometer caused), and those manoeuvres may raise alarms no fault-free
    // flight would: they are shown, not judged, as the campaign counts its false alarms in
    // fault-free flights
    let first_onset = scenario
        .fault
        .iter()
        .map(|f| f.start_s)
        .fold(f64::INFINITY, f64::min);
    let false_alarms: Vec<&Judged> = judged
        .iter()
        .filter(|j| j.answered == Answered::Nothing && j.alarm.raised_s < first_onset)
        .collect();
    assert!(false_alarms.is_empty(), "false alarms:\n{text}");
}
