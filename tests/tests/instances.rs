//! `serve --instances`: several vehicles in one service, as `sim_vehicle.py --count N` flies them,
//! each instance on a thread of its own: every answer its own vehicle's, each instance with the
//! settings its `[instance.N]` table gives it and a recording of its own, one instance that cannot
//! start reported alone while the others serve, and `watch --instances` showing them all.

use std::process::Stdio;
use std::time::{Duration, Instant};

use service::settings::Settings;
use simulator::model_flight::turning_hover;
use system_tests::{Service, Setup, Sitl, count, sitl_observer};

#[test]
fn one_service_answers_each_vehicle_with_its_own_settings_and_a_failed_one_stays_alone() {
    let setup = Setup::new("multi");
    // instance 2 is served already: the new service cannot claim it, and serves the others
    let other = Service::start(&setup, &["--instance", "2"]);
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("swarm.toml");
    std::fs::write(
        &config,
        "[vehicle]\nmass = 1.5\n[instance.1.vehicle]\nmass = 1.8\n",
    )
    .unwrap();
    let record = dir.path().join("run");
    let service = Service::start(
        &setup,
        &[
            "--instances",
            "0-2",
            "--config",
            config.to_str().unwrap(),
            "--record",
            record.to_str().unwrap(),
        ],
    );
    assert!(
        service
            .ready
            .contains("waiting for frames of instance(s) 0,1"),
        "{}",
        service.ready
    );
    let watch = std::thread::spawn({
        let prefix = setup.0.clone();
        move || {
            sitl_observer()
                .args(["watch", "--iceoryx-prefix", &prefix, "--instances", "0,1"])
                .args(["--every", "0.2", "--lines", "2"])
                .stderr(Stdio::null())
                .output()
                .unwrap()
        }
    });

    // both vehicles at once, at SITL's pace, one second each
    let flights: Vec<_> = [0u32, 1]
        .map(|instance| {
            let prefix = setup.0.clone();
            std::thread::spawn(move || {
                let mut flight = turning_hover(1.0, 833, 0.0, 0.01);
                flight.iter_mut().for_each(|f| f.instance = instance);
                let mut sitl = Sitl::open_instance(&prefix, instance);
                let start = Instant::now();
                for (k, chunk) in flight.chunks(12).enumerate() {
                    for (f, answer) in chunk.iter().zip(sitl.fly(chunk)) {
                        assert_eq!(
                            (answer.instance, answer.frame_count),
                            (instance, f.frame_count),
                            "an answer of its own vehicle's frame"
                        );
                    }
                    let due = start + Duration::from_secs_f64((k + 1) as f64 * 0.01);
                    std::thread::sleep(due.saturating_duration_since(Instant::now()));
                }
                flight.len() as u64
            })
        })
        .into();
    let flown: Vec<u64> = flights.into_iter().map(|t| t.join().unwrap()).collect();

    let watched = watch.join().unwrap();
    let lines = String::from_utf8_lossy(&watched.stdout);
    assert!(watched.status.success(), "{lines}");
    assert!(lines.starts_with("instance"), "{lines}");
    for instance in ["0", "1"] {
        let shown = lines
            .lines()
            .skip(1)
            .filter(|l| l.split_whitespace().next() == Some(instance))
            .count();
        assert_eq!(shown, 2, "instance {instance}'s lines:\n{lines}");
    }

    let (status, report, log) = service.stop_by_with_status(libc::SIGINT);
    assert!(
        !status.success(),
        "a failed instance fails the run:\n{report}"
    );
    let blocks: Vec<&str> = report
        .split("sitl-observer serve: instance ")
        .skip(1)
        .collect();
    for (block, n) in blocks.iter().take(2).zip(&flown) {
        assert_eq!(count(block, "frames"), *n, "{block}");
        assert_eq!(count(block, "lost"), 0, "{block}");
    }
    assert!(
        blocks.len() == 3 && blocks[2].starts_with("2 failed:") && blocks[2].contains("instance 2"),
        "{report}\n{log}"
    );
    assert!(log.contains("1 of 3 instance(s) failed: 2"), "{log}");
    // each recorded with its own settings: instance 1 the heavier vehicle
    let mass = |n: u32| {
        let path = record.join(format!("instance-{n}/settings.toml"));
        Settings::load(Some(&path)).unwrap().vehicle.mass
    };
    assert_eq!((mass(0), mass(1)), (1.5, 1.8));
    assert!(!record.join("instance-2").exists());
    other.stop();
}
