//! `sitl-observer demo`, the README's main command, end to end: the service and a watch
//! subscriber as processes, the built-in flight with a fault from a scenario file through the
//! shim, the summary over the sensor channels, and a recording that replays bit for bit.

use std::ffi::OsStr;

/// Runs `demo` with `args`; checks that it flew through `phases`, and returns what it printed.
fn demo(args: &[&OsStr], phases: &[&str]) -> String {
    let stdout = system_tests::run_ok(&[&[OsStr::new("demo")], args].concat());
    for phase in phases {
        assert!(stdout.contains(phase), "no {phase}:\n{stdout}");
    }
    stdout
}

/// Whether the summary marks channel `name` as raised by the fault.
fn flagged(stdout: &str, name: &str) -> bool {
    stdout
        .lines()
        .find(|l| l.split_whitespace().next() == Some(name))
        .unwrap_or_else(|| panic!("no row {name}:\n{stdout}"))
        .ends_with("<-")
}

/// The demo's verdict, checked to say that `kind`'s fault, from `onset` s, raised the alarm of
/// `class` in the second after it, named right.
fn detected<'a>(stdout: &'a str, class: &str, kind: &str, onset: &str) -> &'a str {
    let verdict = stdout
        .split("verdict of the fault detector:")
        .nth(1)
        .expect("a verdict");
    assert!(
        verdict.contains(&format!("alarm {class} raised {onset}."))
            && verdict.contains(&format!(
                "after the {kind} fault's onset at {onset}.0 s, the right class"
            )),
        "{verdict}"
    );
    verdict
}

#[test]
fn the_demo_flies_the_mission_shows_the_glitch_and_its_recording_replays_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("glitch.toml");
    std::fs::write(
        &scenario,
        "[[fault]]\nkind = \"gps-glitch\"\nvalue = [20.0, 0.0, 0.0]\nstart_s = 40.0\nend_s = 50.0\n",
    )
    .unwrap();
    let record = dir.path().join("run");
    let plots = dir.path().join("plots");
    let stdout = demo(
        &[
            OsStr::new("--scenario"),
            scenario.as_os_str(),
            OsStr::new("--record"),
            record.as_os_str(),
            OsStr::new("--plots"),
            plots.as_os_str(),
        ],
        &["take-off", "waypoint 1", "waypoint 4", "landing", "landed"],
    );
    // the watch subscriber printed residual lines
    assert!(
        stdout.contains("r_ahrs_yaw") && stdout.matches(" ok ").count() >= 2,
        "{stdout}"
    );

    // the glitch is north only: it shows on the GPS's north and on no other sensor
    assert!(flagged(&stdout, "gps_n"), "{stdout}");
    for name in [
        "gps_e",
        "gps_d",
        "gps_vd",
        "baro_alt",
        "gyro_x",
        "gyro_y",
        "gyro_z",
        "accel_z",
        "ahrs_roll",
        "ahrs_pitch",
        "ahrs_yaw",
    ] {
        assert!(!flagged(&stdout, name), "{name}: {stdout}");
    }

    // the summary's frame count is the service's, with nothing lost or rejected
    let frames: u64 = stdout
        .split(" frames at 1200 Hz")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(frames > 100_000, "{frames}");
    assert!(stdout.contains(&format!("frames: {frames}\n")), "{stdout}");
    assert!(
        stdout.contains("lost: 0\n") && stdout.contains("rejected: 0\n"),
        "{stdout}"
    );

    // the verdict: the glitch raised the GPS alarm within a fix of its onset, and its end again
    let verdict = detected(&stdout, "gps", "gps-glitch", "40");
    assert!(
        !verdict.contains("false alarm") && !verdict.contains("missed"),
        "{verdict}"
    );
    assert!(stdout.contains("alarms: raised "), "{stdout}");

    // replaying the recording with the settings it ran under reproduces every residual, alarms
    // included
    let exported = system_tests::assert_replay_reproduces(&record);
    let residuals = std::fs::read_to_string(exported.join("residuals.csv")).unwrap();
    assert!(
        residuals.contains(",gps,1,0,0,0,0,0,0,"),
        "the alarm is in the recording"
    );
    let settings = std::fs::read_to_string(record.join("settings.toml")).unwrap();
    assert!(settings.contains("\"gps_n\""), "{settings}");

    // the figures: one per quantity, a row per sensor channel, listed at the end
    for (name, rows) in [
        ("position", 4),
        ("velocity", 3),
        ("rates", 3),
        ("acceleration", 3),
        ("attitude", 3),
    ] {
        let path = plots.join(format!("{name}.png"));
        assert!(stdout.contains(&path.display().to_string()), "{stdout}");
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!((info.width, info.height), (1800, 50 + 260 * rows), "{name}");
    }
    // `plot` draws the recording again, as SVG, with the fault's window the demo left beside it
    let svg = dir.path().join("svg");
    let listed = system_tests::run_ok(&[
        OsStr::new("plot"),
        record.as_os_str(),
        OsStr::new("--format"),
        OsStr::new("svg"),
        OsStr::new("--out"),
        svg.as_os_str(),
    ]);
    assert_eq!(listed.lines().count(), 5, "{listed}");
    let position = std::fs::read_to_string(svg.join("position.svg")).unwrap();
    assert!(position.contains("fault (true window)") && position.contains("alarm band"));
}

#[test]
fn the_demo_flies_a_mission_file_in_wind_and_shows_a_weak_motor_in_rates_and_thrust() {
    let dir = tempfile::tempdir().unwrap();
    let mission = dir.path().join("hover.toml");
    std::fs::write(
        &mission,
        "altitude = 15.0\n[[waypoint]]\nn = 5.0\ne = 5.0\nyaw_deg = 45.0\nhold_s = 35.0\n",
    )
    .unwrap();
    // under a prefix of the user's (the demo removes the files of its own prefix itself)
    let setup = system_tests::Setup::new("demoprefix");
    let stdout = demo(
        &[
            OsStr::new("--iceoryx-prefix"),
            OsStr::new(&setup.0),
            OsStr::new("--mission"),
            mission.as_os_str(),
            OsStr::new("--wind"),
            OsStr::new("3"),
            OsStr::new("--wind-dir"),
            OsStr::new("90"),
            OsStr::new("--turbulence"),
            OsStr::new("0.5"),
            OsStr::new("--fault"),
            OsStr::new("motor"),
            OsStr::new("--value"),
            OsStr::new("0.75,2"),
            OsStr::new("--start"),
            OsStr::new("32"),
            OsStr::new("--end"),
            OsStr::new("42"),
        ],
        &["take-off", "waypoint 1", "landing", "landed"],
    );
    assert!(
        stdout.contains("1 waypoint(s)") && stdout.contains("wind 3 m/s from 90 deg"),
        "{stdout}"
    );
    // motor 2 (rear left) weak: the model expects torque the rates do not show
    assert!(
        flagged(&stdout, "gyro_x") || flagged(&stdout, "gyro_y"),
        "{stdout}"
    );
    assert!(!flagged(&stdout, "baro_alt"), "{stdout}");
    detected(&stdout, "actuator", "motor", "32");
    // its service, watcher and shim gone, the setup's files went with the last of them
    assert!(
        setup.files().is_empty(),
        "left behind: {:#?}",
        setup.files()
    );
}

#[test]
fn a_swarm_of_three_flies_side_by_side_each_judged_on_its_own_fault() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("swarm");
    let setup = system_tests::Setup::new("demoswarm");
    let stdout = system_tests::run_ok(&[
        OsStr::new("demo"),
        OsStr::new("--vehicles"),
        OsStr::new("3"),
        OsStr::new("--scenario"),
        OsStr::new("gps-glitch,none,baro-drift"),
        OsStr::new("--iceoryx-prefix"),
        OsStr::new(&setup.0),
        OsStr::new("--record"),
        record.as_os_str(),
    ]);
    let vehicle = |i: usize| {
        stdout
            .split(&format!("\nvehicle {i} (instance {i}, seed {}):", i + 1))
            .nth(1)
            .and_then(|rest| rest.split("\nvehicle ").next())
            .and_then(|rest| rest.split("the observer service's report").next())
            .unwrap_or_else(|| panic!("no vehicle {i}:\n{stdout}"))
    };
    let (glitch, clean, drift) = (vehicle(0), vehicle(1), vehicle(2));
    assert!(
        glitch.contains("alarm gps raised 60.") && glitch.contains("the right class"),
        "{glitch}"
    );
    assert!(clean.contains("no alarm rose in"), "{clean}");
    assert!(
        drift.contains("alarm baro raised") && drift.contains("the right class"),
        "{drift}"
    );
    // each mission 20 m east of the one before, each vehicle its own instance of one service
    assert!(drift.contains("from 40 m east"), "{drift}");
    let report = stdout
        .split("the observer service's report:")
        .nth(1)
        .unwrap();
    for i in 0..3 {
        let block = report
            .split(&format!("sitl-observer serve: instance {i}\n"))
            .nth(1)
            .unwrap_or_else(|| panic!("no instance {i} in\n{report}"));
        assert!(block.contains("  lost: 0\n"), "{block}");
        assert!(
            record.join(format!("instance-{i}/run.mcap")).exists(),
            "instance {i} recorded"
        );
    }
    assert!(
        setup.files().is_empty(),
        "left behind: {:#?}",
        setup.files()
    );
}

#[test]
fn a_bad_scenario_is_refused_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("bad.toml");
    std::fs::write(
        &scenario,
        "[[fault]]\nkind = \"gps-glitch\"\nvalue = [1, 2]\nstart_s = 1\n",
    )
    .unwrap();
    for arg in [scenario.to_str().unwrap(), "lightning"] {
        system_tests::assert_refused(&system_tests::run(&["demo", "--scenario", arg]), "scenario");
    }
    system_tests::assert_refused(
        &system_tests::run(&["demo", "--mission", "loop"]),
        "mission",
    );
    system_tests::assert_refused(
        &system_tests::run(&["demo", "--fault", "motor", "--value", "1.5,1"]),
        "SIM_ENGINE_MUL",
    );
    system_tests::assert_refused(&system_tests::run(&["demo", "--wind=-2"]), "wind");
    system_tests::assert_refused(
        &system_tests::run(&[
            "demo",
            "--fault",
            "accel-bias",
            "--value",
            "2,0",
            "--start",
            "50",
            "--end",
            "40",
        ]),
        "end_s",
    );
}
