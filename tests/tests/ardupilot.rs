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
//!   their true windows;
//! - with that calibration, every ordered pair of the five classes, the second fault set 2-10 s
//!   after the first while the first still acts: each fault named in time, beside the other
//!   (or, where DETECTION.md says the first hides the second, `unexplained` with both
//!   candidates), in at least 18 of the 20 pairs;
//! - the GPS glitch of a hover, named `gps` before ArduCopter's EKF3 reports it, on the same flight
//!   and in the same ground station's messages.
//!
//! The flights take turns (one SITL instance, two cores); each test has its own iceoryx2 prefix.
//! The calibration is flown once per test run, by the first test that needs it.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, OnceLock};

use campaign::flights::{PAIRS, SECOND_MARGIN_S};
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

/// A fault of `kind` as SITL's own parameters set it, `at_s` after the take-off for `for_s`, at
/// the size every real-SITL flight sets: a GPS glitch of 0.0001 deg north (11 m), an
/// accelerometer bias of 1 m/s^2 along x, gyro noise of 30 deg/s, a baro drift of 0.5 m/s, motor
/// 1 left with 80 % of its thrust.
fn sitl_fault(kind: FaultKind, at_s: f64, for_s: f64) -> Value {
    let (params, off) = match kind {
        FaultKind::GpsGlitch => (json!({"SIM_GPS1_GLTCH_X": 0.0001}), json!({})),
        FaultKind::AccelBias => (json!({"SIM_ACC1_BIAS_X": 1.0}), json!({})),
        FaultKind::GyroNoise => (json!({"SIM_GYR1_RND": 30}), json!({})),
        FaultKind::BaroDrift => (json!({"SIM_BARO_DRIFT": 0.5}), json!({})),
        FaultKind::Motor => (
            json!({"SIM_ENGINE_FAIL": 1, "SIM_ENGINE_MUL": 0.8}),
            json!({"SIM_ENGINE_MUL": 1}),
        ),
    };
    json!({"name": kind.name(), "at_s": at_s, "for_s": for_s, "params": params, "off": off})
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

/// What a flight's recording says: its alarms, as intervals of physics time, the raises with
/// their evidence, the time of its last frame, and the frames the service refused (time and
/// status).
struct Residuals {
    alarms: AlarmLog,
    raises: Vec<wire::AlarmEvent>,
    end_s: f64,
    refused: Vec<(f64, String)>,
}

fn residuals(record: &Path) -> Residuals {
    let mut out = Residuals {
        alarms: AlarmLog::default(),
        raises: Vec::new(),
        end_s: 0.0,
        refused: Vec::new(),
    };
    let path = recording::RunDir::new(record).mcap_path();
    for item in recording::run_mcap::McapReader::open(&path).expect("run.mcap") {
        match item.expect("a whole record") {
            recording::run_mcap::Recorded::Frame(pair) => {
                let r = &pair.1;
                let t = r.time_us as f64 * 1e-6;
                out.alarms.add(t, r.alarms);
                if r.status() == Some(wire::Status::Rejected) {
                    out.refused.push((t, r.status_text()));
                }
                out.end_s = t;
            }
            recording::run_mcap::Recorded::Event(e) if e.raised == 1 => out.raises.push(e),
            _ => {}
        }
    }
    out
}

/// The faults a flight set, with their windows in the autopilot's time (which is the physics'),
/// in order of onset: each "fault off" ends the earliest of that name still acting.
fn scenario_of(flown: &Flown) -> Scenario {
    let mut fault: Vec<Fault> = Vec::new();
    for e in &flown.events {
        let (Some(name), Some(ms)) = (e["name"].as_str(), e["boot_ms"].as_f64()) else {
            continue;
        };
        let kind = || FaultKind::named(name).expect("a fault the simulator knows");
        if e["event"] == "fault on" {
            fault.push(Fault {
                kind: kind(),
                value: [0.0; 3],
                start_s: ms * 1e-3,
                ramp_s: 0.0,
                end_s: None,
            });
        } else if e["event"] == "fault off" {
            fault
                .iter_mut()
                .find(|f| f.kind == kind() && f.end_s.is_none())
                .expect("a fault ends after its onset")
                .end_s = Some(ms * 1e-3);
        }
    }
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

/// The detector's table for this vehicle, sensors and autopilot, learnt by `calibrate` from
/// three fault-free flights of different missions: squares smaller and larger than the tests',
/// lower and higher, several laps, 7.7 minutes in the air. Flown once per test run, by the first
/// test that needs it (holding the flights' turn), into the run's scratch directory.
fn calibration(setup: &Setup) -> &'static Path {
    static CALIBRATION: OnceLock<PathBuf> = OnceLock::new();
    CALIBRATION.get_or_init(|| {
        let dir = Workdir::new();
        // the service is told which vehicle the physics flies; the calibration learns the rest
        let vehicle = Path::new(env!("CARGO_MANIFEST_DIR")).join("../calibration/simulator.toml");
        let missions = [(10.0, 15.0, 5), (15.0, 30.0, 4), (20.0, 20.0, 4)];
        let records: Vec<PathBuf> = (0..missions.len())
            .map(|k| dir.join(&format!("calibration{k}")))
            .collect();
        for (&(altitude, size, laps), record) in missions.iter().zip(&records) {
            let mut plan = square(altitude, size);
            plan["laps"] = json!(laps);
            fly(
                setup,
                "a calibration flight",
                &flight(true, &vehicle, plan, Some(record)),
            );
        }
        let calibration = Path::new(env!("CARGO_TARGET_TMPDIR")).join("ardupilot-calibration.toml");
        let mut args = vec![
            "calibrate".to_owned(),
            // minutes of flight promise no false-alarm rate: thresholds from the largest
            // statistics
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
        calibration
    })
}

#[test]
fn the_detector_calibrated_on_three_real_flights_names_sitls_faults_and_nothing_else() {
    let _turn = flying();
    let setup = Setup::new("ardupilot-faults");
    let calibration = calibration(&setup);
    let dir = Workdir::new();

    // a third mission, fault-free
    let record = dir.join("fault-free");
    let flown = fly(
        &setup,
        "fault-free",
        &flight(true, calibration, square(12.0, 25.0), Some(&record)),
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
        sitl_fault(FaultKind::GpsGlitch, 10.0, 8.0),
        sitl_fault(FaultKind::AccelBias, 35.0, 8.0),
        sitl_fault(FaultKind::GyroNoise, 60.0, 8.0),
        sitl_fault(FaultKind::BaroDrift, 85.0, 8.0),
    ]);
    plan["after_faults_s"] = json!(3);
    faults_are_named(&setup, calibration, plan, &dir.join("sensors"));
    dir.done_with(&dir.join("sensors"));

    // a motor's lost thrust, in a flight of its own: the autopilot may end it with a failsafe
    let mut plan = square(12.0, 25.0);
    plan["faults"] = json!([sitl_fault(FaultKind::Motor, 10.0, 5.0)]);
    plan["after_faults_s"] = json!(3);
    faults_are_named(&setup, calibration, plan, &dir.join("motor"));
}

/// The pairs where the first fault's signature hides what tells the second from another class
/// (DETECTION.md, "Two faults"): gyro noise hides the torque that tells a lost motor or an
/// accelerometer bias apart, and the observer says `unexplained` with both candidates.
fn undecided(first: FaultKind, second: FaultKind) -> bool {
    first == FaultKind::GyroNoise && matches!(second, FaultKind::Motor | FaultKind::AccelBias)
}

/// The second fault's onset after the first's for pair `p` of [`PAIRS`], s: spread over 2-10 s.
fn second_after_s(p: usize) -> f64 {
    2.0 + (p as f64 * 3.7) % 8.0
}

/// The flights that fly every ordered pair of [`PAIRS`] once, each fault at the size of the
/// single-fault flights ([`sitl_fault`]; a motor left with 70 % of its thrust beside a 5 m
/// glitch makes ArduCopter's EKF failsafe land the vehicle), two pairs a flight: the second fault lasts 6 s and the first until it ends, and
/// 30 s follow before the next pair (the autopilot's own answer to a fault, an EKF3 glitch state
/// and its reset, lasts up to 20 s). A baro drift's offset stays once it ends, so the 8 pairs
/// that hold one each end a flight.
fn pair_flights() -> Vec<Vec<usize>> {
    let baro = |p: &usize| {
        let pair = PAIRS[*p];
        [pair.first_case(), pair.second_case()]
            .iter()
            .any(|c| c.kind == FaultKind::BaroDrift)
    };
    let (with_baro, mut others): (Vec<usize>, Vec<usize>) = (0..PAIRS.len()).partition(baro);
    let mut flights: Vec<Vec<usize>> = with_baro
        .iter()
        .zip(others.drain(..with_baro.len()))
        .map(|(&last, first)| vec![first, last])
        .collect();
    flights.extend(others.chunks(2).map(<[usize]>::to_vec));
    flights
}

/// A square's plan that flies `pairs` one after the other, from 10 s after the take-off.
fn pairs_plan(pairs: &[usize]) -> Value {
    let mut faults = Vec::new();
    let mut at_s = 10.0;
    for &p in pairs {
        let (first, second) = (PAIRS[p].first_case().kind, PAIRS[p].second_case().kind);
        let after_s = second_after_s(p);
        faults.push(sitl_fault(first, at_s, after_s + 6.0));
        faults.push(sitl_fault(second, at_s + after_s, 6.0));
        at_s += after_s + 6.0 + 30.0;
    }
    let mut plan = square(12.0, 25.0);
    plan["faults"] = json!(faults);
    plan["after_faults_s"] = json!(3);
    plan
}

/// How one fault of a pair was named: the alarm's class and its delay, or nothing.
fn named_text(raise: Option<&wire::AlarmEvent>, start_s: f64) -> String {
    raise.map_or("nothing".to_owned(), |e| {
        let delay = e.time_us as f64 * 1e-6 - start_s;
        format!(
            "{} after {delay:.3} s ({})",
            wire::Alarm::names(e.alarm),
            e.evidence()
        )
    })
}

/// Pairs of the 20, flown once each, whose two faults must be named in time (or the second
/// `unexplained` where [`undecided`]): one flight per pair cannot show the campaign's 95 % per
/// pair, so the test holds the whole to 90 %. Runs of it have missed one pair each: a motor at
/// 80 % beside an accelerometer alarm, or an accelerometer bias named `actuator` (DETECTION.md,
/// "In ArduCopter SITL").
const PAIRS_NAMED: usize = 18;

#[test]
fn every_pair_of_sitls_faults_is_named_fault_by_fault() {
    let _turn = flying();
    let setup = Setup::new("ardupilot-pairs");
    let calibration = calibration(&setup);
    let dir = Workdir::new();
    let mut lines = Vec::new();
    let mut false_alarms = Vec::new();
    let mut failures = Vec::new();
    for (k, pairs) in pair_flights().iter().enumerate() {
        let record = dir.join(&format!("pairs{k}"));
        let flown = fly(
            &setup,
            "two faults",
            &flight(true, calibration, pairs_plan(pairs), Some(&record)),
        );
        let run = every_frame_taken(&flown, &record);
        let scenario = scenario_of(&flown);
        recording::RunDir::new(&record)
            .write_scenario(&scenario)
            .expect("the scenario");
        eprintln!("{}", verdict(&run.alarms, &scenario, run.end_s));
        assert_eq!(scenario.fault.len(), 2 * pairs.len(), "every fault set");
        let raised_s = |e: &wire::AlarmEvent| e.time_us as f64 * 1e-6;
        // nothing before the first fault
        false_alarms.extend(
            run.raises
                .iter()
                .filter(|e| raised_s(e) < scenario.fault[0].start_s)
                .map(|e| format!("flight {k}: {}", named_text(Some(e), 0.0))),
        );
        // each pair's first fault named within its single-fault goal, and the second within
        // that goal and SECOND_MARGIN_S, beside the first
        for (faults, &p) in scenario.fault.chunks(2).zip(pairs) {
            let (one, two) = (&faults[0], &faults[1]);
            let (class_one, class_two) = (expected_class(one.kind), expected_class(two.kind));
            let first = run.raises.iter().find(|e| raised_s(e) >= one.start_s);
            let first_ok = first.is_some_and(|e| {
                e.alarm == class_one.bit() && raised_s(e) - one.start_s < named_within_s(one.kind)
            });
            let window = two.start_s..two.start_s + named_within_s(two.kind) + SECOND_MARGIN_S;
            let in_window: Vec<&wire::AlarmEvent> = run
                .raises
                .iter()
                .filter(|e| window.contains(&raised_s(e)))
                .collect();
            let second = in_window.iter().find(|e| e.alarm == class_two.bit());
            let said_unexplained = in_window.iter().find(|e| {
                e.alarm == wire::Alarm::Unexplained.bit() && e.candidates & class_two.bit() != 0
            });
            let second_ok =
                second.is_some() || (undecided(one.kind, two.kind) && said_unexplained.is_some());
            let line = format!(
                "{} then {} {:.1} s later: first {}; second {}",
                one.kind.name(),
                two.kind.name(),
                second_after_s(p),
                named_text(first, one.start_s),
                named_text(second.or(said_unexplained).copied(), two.start_s)
            );
            if !(first_ok && second_ok) {
                failures.push(line.clone());
            }
            lines.push(line);
        }
        dir.done_with(&record);
    }
    eprintln!(
        "== every pair in real SITL:\n{}\n== not named in time:\n{}",
        lines.join("\n"),
        failures.join("\n")
    );
    assert_eq!(lines.len(), PAIRS.len(), "every pair flown");
    assert!(
        false_alarms.is_empty(),
        "false alarms before the first fault:\n{}",
        false_alarms.join("\n")
    );
    assert!(
        lines.len() - failures.len() >= PAIRS_NAMED,
        "{} of {} pairs named in time, fewer than {PAIRS_NAMED}; not:\n{}",
        lines.len() - failures.len(),
        lines.len(),
        failures.join("\n")
    );
}

#[test]
fn a_gps_glitch_in_real_sitl_is_named_gps_before_ekf3_reports_it() {
    let _turn = flying();
    let setup = Setup::new("ardupilot-glitch");
    let calibration = calibration(&setup);
    let dir = Workdir::new();
    // the flight: take-off to 10 m in GUIDED, a hover, an 11 m glitch north for 10 s
    let plan = json!({
        "altitude": 10,
        "waypoints": [[0, 0, 0]],
        "hold_s": 2,
        "params": {"SIM_VIB_MOT_MASK": 15},
        "faults": [sitl_fault(FaultKind::GpsGlitch, 10.0, 10.0)],
        "after_faults_s": 12,
    });
    let record = dir.join("glitch");
    let flown = fly(
        &setup,
        "a GPS glitch in a hover",
        &flight(true, calibration, plan, Some(&record)),
    );
    let run = every_frame_taken(&flown, &record);
    dir.done_with(&record);
    let onset_s = flown.time_of("fault on").expect("the glitch set");
    let text_s = |needle: &str| {
        flown
            .events
            .iter()
            .position(|e| {
                e["event"] == "text" && e["text"].as_str().is_some_and(|t| t.contains(needle))
            })
            .map(|k| {
                (
                    k,
                    flown.events[k]["boot_ms"].as_f64().expect("its time") * 1e-3,
                )
            })
    };
    let ekf = text_s("GPS Glitch or Compass error");
    let ours = text_s("observer: gps alarm raised");
    let raise = run
        .raises
        .iter()
        .find(|e| e.time_us as f64 * 1e-6 >= onset_s);
    eprintln!(
        "== the glitch set at {onset_s:.3} s (the ground station's time when it sent it):\n  \
         ours: raised {}, its text received at {:?} s\n  EKF3's text received at {:?} s\n{}",
        named_text(raise, onset_s),
        ours.map(|o| o.1),
        ekf.map(|e| e.1),
        flown.texts("").join("\n")
    );
    assert!(
        run.raises
            .iter()
            .all(|e| e.time_us as f64 * 1e-6 >= onset_s),
        "an alarm before the glitch: {}",
        named_text(run.raises.first(), 0.0)
    );
    let raise = raise.expect("the glitch named");
    assert_eq!(
        raise.alarm,
        wire::Alarm::Gps.bit(),
        "named {}",
        named_text(Some(raise), onset_s)
    );
    let (ekf_at, ekf_s) = ekf.expect("EKF3 reports the glitch");
    let (ours_at, _) = ours.expect("the observer's text reaches the ground station");
    // in the autopilot's time: EKF3's text is stamped with the last time the ground station had
    // read before it (a lower bound of when it was sent), ours with the frame's own time
    assert!(
        (raise.time_us as f64) * 1e-6 < ekf_s,
        "named at {:.3} s, EKF3 at {ekf_s:.3} s",
        raise.time_us as f64 * 1e-6
    );
    // and on the ground station's own link, ours came first
    assert!(ours_at < ekf_at, "EKF3's text came before ours");
    // with its evidence, on a line of its own
    let evidence = flown.events[ours_at + 1..]
        .iter()
        .filter_map(|e| e["text"].as_str())
        .find(|t| t.starts_with("observer:"))
        .unwrap_or_default();
    assert!(
        evidence.starts_with("observer: gps ") && evidence.contains(" gps_"),
        "the raise's evidence: {evidence:?}"
    );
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
