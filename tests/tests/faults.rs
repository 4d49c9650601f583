//! The system the way it fails in a lab, each fault a test: a service stopped for 2 s under a SITL
//! at 1200 Hz, fifty `kill -9`s of either side, SITL restarted mid-flight, a recording that fills
//! its disk, subscribers that never read or die, and four instances side by side.

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use simulator::model_flight::turning_hover;
use system_tests::{
    C_FLAGS, Reaped, Service, Setup, Sitl, build_client, count, output_ok, run_ok, sitl_observer,
};
use wire::{RejectReason, Status};

/// SITL's frame period at 1200 Hz.
const PERIOD: Duration = Duration::from_nanos(833_333);

#[test]
fn a_service_stopped_for_two_seconds_costs_sitl_its_timeouts_only_and_counts_what_it_missed() {
    let setup = Setup::new("stop");
    let service = Service::start(&setup, &[]);
    let mut sitl = Sitl::open(&setup.0);
    let flight = turning_hover(5.0, 833, 0.0, 0.01);
    let timeout_us = PERIOD.as_micros() as u64;
    let (mut longest, mut answered) = (Duration::ZERO, Vec::with_capacity(flight.len()));
    let started = Instant::now();
    let (stop_at, resume_at) = (1200, 3600);
    for (k, f) in flight.iter().enumerate() {
        if k == stop_at {
            service.signal(libc::SIGSTOP);
        }
        if k == resume_at {
            service.signal(libc::SIGCONT);
        }
        sitl.publish(f);
        // the last frame waits long: the service has then read everything before the report
        let timeout = if k + 1 == flight.len() {
            2_000_000
        } else {
            timeout_us
        };
        let asked = Instant::now();
        let answer = sitl.wait(f.frame_count, timeout);
        if k + 1 < flight.len() {
            longest = longest.max(asked.elapsed());
        }
        answered.push(answer.is_some());
        // real time: the next frame one period after this one was due
        let due = started + PERIOD * (k as u32 + 1);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
    let stalled = resume_at - stop_at;
    // every wait returned within its timeout (with room for the scheduler of a shared machine,
    // whose stalls reach tens of ms: still far from the 2 s a wait blocked by the stop would take)
    assert!(
        longest < Duration::from_micros(timeout_us) + Duration::from_millis(250),
        "a wait took {longest:?}"
    );
    let missed = |range: std::ops::Range<usize>| answered[range].iter().filter(|a| !**a).count();
    assert!(
        missed(stop_at + 100..resume_at) == resume_at - stop_at - 100,
        "nothing is answered while the service is stopped"
    );
    // and it answers again: the last second mostly within one period (a debug build, beside the
    // suite's other tests)
    let last_second = flight.len() - 1200..flight.len();
    assert!(
        missed(last_second.clone()) < 240,
        "{} of the last 1200 frames missed",
        missed(last_second)
    );
    let report = service.stop();
    let (frames, lost) = (count(&report, "frames"), count(&report, "lost"));
    // each frame was read or counted lost, none twice; what waited in the buffer was bounded by it
    assert_eq!(frames + lost, flight.len() as u64, "{report}");
    let buffer = wire::services::FRAME_BUFFER as u64;
    assert!(
        lost + buffer + 10 >= stalled as u64,
        "lost {lost} of a {stalled}-frame stall: the service read more than its buffer held\n{report}"
    );
    assert!(sitl.stats().timeouts as usize >= stalled - 100);
}

#[test]
fn fifty_kill_9_restarts_of_either_side_need_no_clean_up_and_leave_no_files_behind() {
    let setup = Setup::new("kill50");
    let program = build_client("roundtrip.c", "cc", &C_FLAGS);
    let mut files_after = Vec::new();
    for _ in 0..50 {
        let service = Service::start(&setup, &[]);
        // a new SITL side works at once against the new service, whatever the last cycle left
        output_ok(Command::new(&program).args([&setup.0, "20"]));
        // a SITL side dies in mid-flight (once its first frame was answered), holding its ports
        // and a frame in flight
        let mut doomed = Reaped(
            Command::new(&program)
                .args([&setup.0, "100000000"])
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        let mut flying = String::new();
        BufReader::new(doomed.0.stdout.take().unwrap())
            .read_line(&mut flying)
            .unwrap();
        assert_eq!(flying.trim(), "flying");
        std::thread::sleep(Duration::from_millis(5));
        doomed.signal(libc::SIGKILL);
        // and the service dies too
        service.signal(libc::SIGKILL);
        drop((doomed, service));
        files_after.push(setup.files().len());
    }
    let (first, most) = (files_after[1], files_after[1..].iter().max().unwrap());
    assert!(
        *most <= first,
        "iceoryx2's files grew from {first} to {most} over 48 kill -9 cycles: {files_after:?}\n{:#?}",
        setup.files()
    );
}

#[test]
fn sitl_restarted_mid_flight_reinitialises_and_takes_no_answer_of_the_old_run() {
    let setup = Setup::new("rerun");
    let service = Service::start(&setup, &[]);
    let flight = turning_hover(0.5, 833, 0.0, 0.01);
    let old = Sitl::open(&setup.0).fly(&flight);
    // SITL restarts: counts and time start again, and its shim is a new link
    let mut sitl = Sitl::open(&setup.0);
    let mut again = flight.clone();
    for f in &mut again {
        f.gps_position_ned[1] += 5.0;
    }
    let new = sitl.fly(&again[..300]);
    assert_eq!(
        (new[0].status(), new[0].reason()),
        (
            Some(Status::Reinitialised),
            Some(RejectReason::FrameCountDecreased)
        )
    );
    assert!(new[1..].iter().all(|a| a.status() == Some(Status::Ok)));
    for (k, (a, f)) in new.iter().zip(&again).enumerate() {
        assert_ne!(a.link, old[0].link);
        assert_eq!((a.sequence, a.y[1]), (k as u64 + 1, f.gps_position_ned[1]));
    }
    let report = service.stop();
    assert_eq!(count(&report, "reinitialised"), 1, "{report}");
}

#[test]
fn a_recording_that_fills_its_disk_stops_once_with_the_reason_and_what_it_wrote_replays() {
    let setup = Setup::new("full");
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("run");
    // a size limit on every file the service writes (RLIMIT_FSIZE): a write past it fails with
    // EFBIG, as one on a full disk fails with ENOSPC (34 MiB: above its largest shared-memory
    // segment, the residuals' 32 MB, below the 90 s flight's recording of about 60 MB)
    let limit = 34 << 20;
    let service = Service::start_with(
        &setup,
        &["--record", record.to_str().unwrap()],
        // SAFETY: the hook only calls setrlimit, which is async-signal-safe, on a local value
        |c| unsafe {
            c.pre_exec(move || {
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                let rlimit = libc::rlimit {
                    rlim_cur: limit,
                    rlim_max: limit,
                };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &rlimit) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        },
    );
    let flight = turning_hover(90.0, 833, 0.0, 0.01);
    let answers = Sitl::open(&setup.0).fly(&flight);
    assert!(answers[1..].iter().all(|a| a.status() == Some(Status::Ok)));
    let (report, log) = service.stop_with_log();
    assert_eq!(count(&report, "frames"), flight.len() as u64, "{report}");
    let said = log.matches("recording into").count();
    assert_eq!(said, 1, "said once: {log}");
    assert!(log.contains("File too large"), "{log}");
    let written: usize = report
        .split("recorded ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{report}"));
    assert!(written > 0 && written < flight.len(), "{report}");
    assert!(
        report.contains("recording stopped early: File too large"),
        "{report}"
    );
    let mcap = record.join("run.mcap");
    assert!(std::fs::metadata(&mcap).unwrap().len() <= limit);
    // the file holds the whole chunks written before: `recover` indexes them, and a replay of
    // them equals what was recorded
    let recovered = run_ok(&["recover", mcap.to_str().unwrap()]);
    assert!(recovered.contains("indexed"), "{recovered}");
    let exported = system_tests::assert_replay_reproduces(&record);
    let rows = std::fs::read_to_string(exported.join("frames.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(
        rows <= written && rows + 2000 > written,
        "{rows} frames kept of {written} written"
    );
}

#[test]
fn a_subscriber_killed_mid_flight_costs_sitl_and_the_other_subscribers_nothing() {
    let setup = Setup::new("subkill");
    let service = Service::start(&setup, &[]);
    let watch = || {
        Reaped(
            sitl_observer()
                .args(["watch", "--every", "0.05", "--iceoryx-prefix", &setup.0])
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        )
    };
    let (doomed, mut survivor) = (watch(), watch());
    let mut sitl = Sitl::open(&setup.0);
    let flight = turning_hover(2.0, 833, 0.0, 0.01);
    let (first, second) = flight.split_at(flight.len() / 2);
    sitl.fly(first);
    doomed.signal(libc::SIGKILL);
    drop(doomed);
    let answers = sitl.fly(second);
    assert_eq!(answers.len(), second.len());
    assert_eq!(sitl.stats().timeouts, 0);
    std::thread::sleep(Duration::from_millis(200));
    survivor.signal(libc::SIGTERM);
    let out = stdout_of(&mut survivor.0);
    // the survivor printed residuals after the other died: the last frame's among them
    let last = second.last().unwrap().frame_count.to_string();
    assert!(
        out.lines()
            .any(|l| l.split_whitespace().next() == Some(&last)),
        "{out}"
    );
    let report = service.stop();
    assert_eq!(count(&report, "frames"), flight.len() as u64, "{report}");
}

/// Waits for a child and returns what it printed on stdout.
fn stdout_of(child: &mut std::process::Child) -> String {
    use std::io::Read;
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    child.wait().unwrap();
    out
}

#[test]
fn four_instances_side_by_side_have_no_crosstalk() {
    let setup = Setup::new("four");
    let services: Vec<Service> = (0..4)
        .map(|i| Service::start(&setup, &["--instance", &i.to_string()]))
        .collect();
    let flight = turning_hover(1.0, 833, 0.0, 0.01);
    let flights: Vec<_> = (0..4u32)
        .map(|i| {
            let (prefix, mut mine) = (setup.0.clone(), flight.clone());
            std::thread::spawn(move || {
                for f in &mut mine {
                    f.instance = i;
                    f.gps_position_ned[0] += 100.0 * f64::from(i);
                }
                let answers = Sitl::open_instance(&prefix, i).fly(&mine);
                for (a, f) in answers.iter().zip(&mine) {
                    assert_eq!((a.instance, a.frame_count), (i, f.frame_count));
                    assert_eq!(a.y[0], f.gps_position_ned[0], "instance {i}");
                }
                answers.len()
            })
        })
        .collect();
    for handle in flights {
        assert_eq!(handle.join().unwrap(), flight.len());
    }
    for service in services {
        let report = service.stop();
        assert_eq!(count(&report, "frames"), flight.len() as u64, "{report}");
        assert_eq!(count(&report, "rejected"), 0, "{report}");
    }
}

#[test]
fn a_second_sitl_on_the_instance_is_not_answered_and_said_once_and_takes_over_when_the_first_goes()
{
    let setup = Setup::new("twositl");
    let service = Service::start(&setup, &[]);
    let (mut first, mut second) = (Sitl::open(&setup.0), Sitl::open(&setup.0));
    let flight = turning_hover(1.0, 833, 0.0, 0.01);
    // two SITL processes publishing on one instance, frame for frame
    for f in &flight[..300] {
        assert!(first.publish(f));
        assert!(
            first.wait(f.frame_count, 2_000_000).is_some(),
            "the first is answered"
        );
        second.publish(f);
        assert!(
            second.wait(f.frame_count, 5_000).is_none(),
            "the second is not"
        );
    }
    assert_eq!(first.stats().timeouts, 0);
    drop(first);
    // the first one gone, the second is followed, as a restarted SITL is
    let started = Instant::now();
    let mut next = flight[300..].iter();
    let answered = loop {
        let f = next.next().expect("frames left");
        second.publish(f);
        if second.wait(f.frame_count, 10_000).is_some() {
            break started.elapsed();
        }
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "the second was never followed"
        );
    };
    assert!(answered < Duration::from_secs(2), "{answered:?}");
    for f in next.take(100) {
        second.publish(f);
        assert!(second.wait(f.frame_count, 2_000_000).is_some());
    }
    let (report, log) = service.stop_with_log();
    let unanswered = count(&report, "frames of a second SITL, not answered");
    assert!((300..400).contains(&unanswered), "{report}");
    assert_eq!(
        log.matches("SITL processes publish frames on instance 0")
            .count(),
        1,
        "{log}"
    );
}
