//! `sitl-observer serve`, `watch` and `replay` as separate processes, with the shim's C API on the
//! SITL side: every frame answered, the answers equal to the in-process pipeline's and to a
//! replay of the recording bit for bit, 16 subscribers at once, a killed service replaced.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{ChildStdout, Stdio};
use std::time::{Duration, Instant};

use service::pipeline::Pipeline;
use service::settings::Settings;
use simulator::model_flight::turning_hover;
use system_tests::{Reaped, Service, Setup, Sitl, bits, count, sitl_observer};
use wire::{Status, Transport};

fn lines_of(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count()
}

#[test]
fn every_frame_is_answered_and_replay_reproduces_the_run_bit_for_bit() {
    let setup = Setup::new("e2e");
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("run");
    let service = Service::start(&setup, &["--record", record.to_str().unwrap()]);
    let mut sitl = Sitl::open(&setup.0);

    // a turning flight at 1200 Hz with a corrupt frame, three lost ones and a physics reset
    let mut frames = turning_hover(3.0, 833, 0.4, 0.03);
    frames[1000].imu_gyro[0][1] = f64::NAN;
    frames.drain(1500..1503);
    for f in &mut frames[2500..] {
        f.time_us -= 1_000_000;
    }
    let answers = sitl.fly(&frames);

    // the answers are the pipeline's, computed here in-process, bit for bit
    let mut local = Pipeline::new(&Settings::default()).unwrap();
    for (f, a) in frames.iter().zip(&answers) {
        let mine = local.process(f).residual;
        local.relinearise_if_due();
        assert_eq!((a.frame_count, a.time_us), (f.frame_count, f.time_us));
        assert_eq!(
            (a.status, a.reason),
            (mine.status, mine.reason),
            "frame {}",
            f.frame_count
        );
        assert_eq!(bits(a), bits(&mine), "frame {}", f.frame_count);
        assert!(a.compute_ns > 0);
    }
    let status = |s: Status| answers.iter().filter(|a| a.status() == Some(s)).count() as u64;
    assert_eq!(status(Status::Rejected), 1);
    assert_eq!(status(Status::Reinitialised), 1);

    let report = service.stop();
    eprintln!("{report}");
    assert_eq!(count(&report, "frames"), frames.len() as u64, "{report}");
    assert_eq!(count(&report, "rejected"), 1);
    assert_eq!(count(&report, "reinitialised"), 1);
    assert_eq!(count(&report, "lost"), 3);
    assert!(report.contains("latency: p50"), "{report}");
    assert!(
        report.contains(&format!("recorded {} frame(s)", frames.len())),
        "{report}"
    );

    // replay with the settings the run used gives the same residuals, byte for byte
    let exported = system_tests::assert_replay_reproduces(&record);
    // exported: one row per frame, the report's logs one line per frame taken
    assert_eq!(lines_of(&exported.join("frames.csv")), frames.len() + 1);
    assert_eq!(lines_of(&exported.join("residuals.csv")), frames.len() + 1);
    for log in ["Observer state.txt", "Sensor state.txt", "Error.txt"] {
        assert_eq!(lines_of(&exported.join(log)), frames.len() - 1, "{log}");
    }
}

/// The first line a `watch` prints (its header, once it is subscribed).
fn first_line(stdout: &mut BufReader<ChildStdout>) -> String {
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    line
}

#[test]
fn sixteen_subscribers_one_never_reading_do_not_slow_the_service() {
    let setup = Setup::new("subs");
    // pinned to one CPU, as the README advises beside a pinned SITL
    let cpu = service::sched::allowed()
        .unwrap()
        .last()
        .unwrap()
        .to_string();
    let service = Service::start(&setup, &["--wait", "hybrid", "--cpus", &cpu]);
    // the frame loop is the thread of instance 0
    let tasks = format!("/proc/{}/task", service.child.0.id());
    let status = std::fs::read_dir(&tasks)
        .unwrap()
        .flatten()
        .find(|t| {
            std::fs::read_to_string(t.path().join("comm")).is_ok_and(|c| c.trim() == "instance-0")
        })
        .map(|t| std::fs::read_to_string(t.path().join("status")).unwrap())
        .unwrap_or_else(|| panic!("no thread instance-0 in {tasks}"));
    assert!(
        status
            .lines()
            .any(|l| l == format!("Cpus_allowed_list:\t{cpu}")),
        "the frame loop runs on CPU {cpu} only: {status}"
    );
    let mut watchers: Vec<(Reaped, BufReader<ChildStdout>)> = (0..15)
        .map(|_| {
            let mut child = sitl_observer()
                .args(["watch", "--every", "0.1", "--iceoryx-prefix", &setup.0])
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            let mut stdout = BufReader::new(child.stdout.take().unwrap());
            assert!(first_line(&mut stdout).contains("r_ahrs_yaw"));
            (Reaped(child), stdout)
        })
        .collect();
    // the sixteenth subscribes and never reads: its buffer overflows, nobody waits for it
    let transport = Transport::new(Some(&setup.0)).unwrap();
    let _idle = transport.subscriber(wire::Residuals, 0).unwrap();

    let mut sitl = Sitl::open(&setup.0);
    let frames = turning_hover(2.0, 833, 0.0, 0.02);
    let started = Instant::now();
    let answers = sitl.fly(&frames);
    let elapsed = started.elapsed();
    assert_eq!(answers.len(), frames.len());
    assert_eq!(sitl.stats().timeouts, 0);

    // let every watcher print at least one more line, then stop them
    std::thread::sleep(Duration::from_millis(300).max(elapsed / 10));
    for (child, stdout) in &mut watchers {
        // SAFETY: kill takes two integers; the pid is this test's own child, not yet reaped
        assert_eq!(unsafe { libc::kill(child.0.id() as i32, libc::SIGTERM) }, 0);
        assert!(child.0.wait().unwrap().success());
        let mut rest = String::new();
        stdout.read_to_string(&mut rest).unwrap();
        assert!(rest.lines().count() >= 1, "a watcher printed residuals");
        assert!(rest.contains(" ok "), "{rest}");
    }
    let report = service.stop();
    assert_eq!(count(&report, "frames"), frames.len() as u64, "{report}");
    assert_eq!(count(&report, "lost"), 0);
    assert_eq!(count(&report, "rejected"), 0);
}

#[test]
fn a_killed_service_is_replaced_without_manual_clean_up() {
    let setup = Setup::new("kill");
    let frames = turning_hover(0.5, 2500, 0.0, 0.02);
    let (first, second) = frames.split_at(100);
    let mut sitl = Sitl::open(&setup.0);
    let service = Service::start(&setup, &[]);
    sitl.fly(first);
    service.signal(libc::SIGKILL);
    let mut service = service;
    service.child.0.wait().unwrap();

    let replacement = Service::start(&setup, &[]);
    let answers = sitl.fly(second);
    assert!(answers[1..].iter().all(|a| a.status() == Some(Status::Ok)));
    let report = replacement.stop();
    assert!(count(&report, "frames") >= second.len() as u64, "{report}");
}

#[test]
fn the_report_counts_the_frames_read_on_sitls_cpu() {
    let cpus = service::sched::allowed().unwrap();
    let frames = turning_hover(0.25, 833, 0.0, 0.02);
    // SITL's thread on the first CPU; the service there too, then (given two) on the last
    let mut placements = vec![(cpus[0], frames.len() as u64)];
    if let [_, .., last] = cpus[..] {
        placements.push((last, 0));
    }
    for (service_cpu, expected) in placements {
        let setup = Setup::new(&format!("cpu{service_cpu}"));
        let service = Service::start(&setup, &["--cpus", &service_cpu.to_string()]);
        let (prefix, sitl_cpu, flown) = (setup.0.clone(), cpus[0], frames.clone());
        std::thread::spawn(move || {
            service::sched::pin_current_thread(&[sitl_cpu]).unwrap();
            Sitl::open(&prefix).fly(&flown).len()
        })
        .join()
        .unwrap();
        let report = service.stop();
        assert_eq!(count(&report, "frames"), frames.len() as u64, "{report}");
        assert_eq!(
            count(&report, "frames on sitl's cpu"),
            expected,
            "service on CPU {service_cpu}, SITL on CPU {sitl_cpu}: {report}",
            sitl_cpu = cpus[0]
        );
    }
}

#[test]
fn watch_without_a_service_says_what_it_waits_for_and_sees_it_come() {
    let setup = Setup::new("silent");
    let mut watch = Reaped(
        sitl_observer()
            .args(["watch", "--every", "0.1", "--iceoryx-prefix", &setup.0])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut stderr = BufReader::new(watch.0.stderr.take().unwrap()).lines();
    let waiting = stderr.next().expect("a line within its silence").unwrap();
    assert!(
        waiting.contains("no residuals of SITL instance 0 for 2 s")
            && waiting.contains(&format!(
                "sitl-observer serve --instance 0 --iceoryx-prefix {}",
                setup.0
            )),
        "{waiting}"
    );
    let service = Service::start(&setup, &[]);
    Sitl::open(&setup.0).fly(&turning_hover(0.2, 833, 0.0, 0.01));
    let back = stderr.next().expect("a line when residuals come").unwrap();
    assert!(back.contains("arriving again"), "{back}");
    service.stop();
}
