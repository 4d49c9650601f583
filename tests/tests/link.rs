//! The link between SITL and the service through the shim's C ABI, across processes: every answer
//! belongs to its publish (equal counts, a restarted publisher, a second service refused), callers
//! built against older headers, and the C and C++ clients compiled with the system compiler and
//! ArduPilot's flags and linked against the static library, as SITL links it, against a real
//! `serve`.

use std::ffi::{CStr, CString};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use simulator::model_flight::turning_hover;
use sitl_shim::*;
use system_tests::{
    ARDUPILOT_CXX, C_FLAGS, Service, Setup, Sitl, assert_refused, build_client, count, output_ok,
    run,
};
use wire::services::ServiceNames;
use wire::{Frame, RejectReason, Residual};

const INSTANCE: u32 = 0;

fn options(prefix: &CString, timeout_us: u64) -> SitlShimOptions {
    SitlShimOptions {
        instance: INSTANCE,
        wait_for_residuals: 1,
        timeout_us,
        prefix: prefix.as_ptr(),
        ..SitlShimOptions::new()
    }
}

fn open(options: &SitlShimOptions) -> Result<*mut SitlShim, (i32, String)> {
    let mut shim = std::ptr::null_mut();
    // SAFETY: the options and the out pointer are live locals, the prefix NUL-terminated
    let rc = unsafe { sitl_shim_open(options, &mut shim) };
    if rc == SITL_SHIM_OK {
        Ok(shim)
    } else {
        Err((rc, last_error()))
    }
}

fn last_error() -> String {
    // SAFETY: sitl_shim_last_error never returns null, and its text stays valid until the next failing call on this thread
    unsafe { CStr::from_ptr(sitl_shim_last_error()) }
        .to_string_lossy()
        .into_owned()
}

fn frame(k: u32) -> Frame {
    Frame {
        frame_count: k,
        time_us: 1_000_000 + u64::from(k) * 833,
        pwm_count: 16,
        position_ned: [f64::from(k), 0.0, -100.0],
        ..Frame::EMPTY
    }
}

/// Runs a client program with `args`; checks that it succeeded and returns its stdout.
fn run_client(program: &std::path::Path, args: &[&str]) -> String {
    output_ok(std::process::Command::new(program).args(args))
}

#[test]
fn an_answer_belongs_to_its_publish_even_when_counts_repeat() {
    let setup = Setup::new("same");
    let service = Service::start(&setup, &[]);
    let mut sitl = Sitl::open(&setup.0);
    let flight = turning_hover(0.1, 833, 0.0, 0.01);
    let mut publishes = 0;
    for f in &flight {
        // SITL's resend of a frame, and a publish of equal count but other content: each publish
        // gets its own answer, which shows the content it was sent
        for (copy, north) in [0.0, 0.25, 0.5].into_iter().enumerate() {
            let mut sent = *f;
            sent.gps_position_ned[0] += north;
            assert!(sitl.publish(&sent));
            publishes += 1;
            let answer = sitl
                .wait(f.frame_count, 2_000_000)
                .unwrap_or_else(|| panic!("publish {publishes} answered"));
            assert_eq!(answer.frame_count, f.frame_count);
            assert_eq!(
                answer.sequence, publishes,
                "the answer to publish {publishes}"
            );
            assert_eq!(
                answer.y[0], sent.gps_position_ned[0],
                "frame {} copy {copy}: the answer shows what was sent",
                f.frame_count
            );
            if copy > 0 {
                assert_eq!(answer.reason(), Some(RejectReason::Repeated));
            }
        }
    }
    assert_eq!(sitl.stats().residuals, publishes);
    let report = service.stop();
    assert_eq!(count(&report, "frames"), publishes, "{report}");
}

#[test]
fn each_answer_reports_sitls_round_trip_of_the_publish_before() {
    let setup = Setup::new("trip");
    let service = Service::start(&setup, &[]);
    let mut sitl = Sitl::open(&setup.0);
    let flight = turning_hover(0.1, 833, 0.0, 0.01);
    // lockstep: the shim times each answer it takes and reports it with its next publish; the
    // time lies within what the caller saw from before that publish to the answer
    let mut seen_ns = 0;
    for (k, f) in flight.iter().enumerate() {
        let start = Instant::now();
        assert!(sitl.publish(f));
        let answer = sitl.wait(f.frame_count, 2_000_000).expect("answered");
        if k == 0 {
            assert_eq!(answer.round_trip_ns, 0, "no answer taken before the first");
        } else {
            assert!(
                (1..=seen_ns).contains(&answer.round_trip_ns),
                "frame {}: reported {} ns, the caller saw {seen_ns} ns",
                f.frame_count,
                answer.round_trip_ns
            );
        }
        seen_ns = start.elapsed().as_nanos() as u64;
    }
    // an answer the shim takes late, as a SITL that polls a frame later: timed to when it took it
    let mut next = *flight.last().unwrap();
    let late = Duration::from_millis(20);
    let mut answers = Vec::new();
    for _ in 0..2 {
        (next.frame_count, next.time_us) = (next.frame_count + 1, next.time_us + 833);
        assert!(sitl.publish(&next));
        std::thread::sleep(late);
        answers.push(sitl.wait(next.frame_count, 2_000_000).expect("answered"));
    }
    assert!(
        answers[1].round_trip_ns >= late.as_nanos() as u64,
        "{} ns",
        answers[1].round_trip_ns
    );
    let report = service.stop();
    assert!(report.contains("sitl round trip: p50"), "{report}");
}

#[test]
fn a_restarted_publisher_never_takes_the_previous_runs_answers() {
    let setup = Setup::new("restart");
    let service = Service::start(&setup, &[]);
    let flight = turning_hover(0.2, 833, 0.0, 0.01);
    let (first, second) = flight.split_at(100);
    let mut old = Sitl::open(&setup.0);
    let answers = old.fly(first);
    let last = *answers.last().unwrap();
    drop(old);
    // the new run starts where the old one stopped, at the same count, with other content; it is
    // handed the old run's last answer (the service's history) and must not take it
    let mut new = Sitl::open(&setup.0);
    let mut restart = first[first.len() - 1];
    restart.gps_position_ned[0] += 3.0;
    assert!(new.publish(&restart));
    let answer = new.wait(restart.frame_count, 2_000_000).expect("answered");
    assert_ne!(answer.link, last.link, "the new run is another link");
    assert_eq!(
        (answer.sequence, answer.y[0]),
        (1, restart.gps_position_ned[0])
    );
    for (k, f) in second.iter().enumerate() {
        let mut moved = *f;
        moved.gps_position_ned[0] += 3.0;
        assert!(new.publish(&moved));
        let answer = new.wait(f.frame_count, 2_000_000).expect("answered");
        assert_eq!(
            (answer.sequence, answer.y[0]),
            (k as u64 + 2, moved.gps_position_ned[0])
        );
    }
    assert!(new.stats().foreign >= 1, "{:?}", new.stats());
    service.stop();
}

#[test]
fn one_service_per_instance_a_second_refuses_and_names_the_first() {
    let setup = Setup::new("two");
    let first = Service::start(&setup, &[]);
    let pid = first.child.0.id();
    // (`--frames 0`: were it to start, it would stop at once rather than hang the test)
    let second = run(&["serve", "--iceoryx-prefix", &setup.0, "--frames", "0"]);
    assert_refused(&second, "already observed by process");
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(
        stderr.contains(&format!("process {pid} (")) && stderr.contains("serve"),
        "{stderr}"
    );
    // another instance of the same setup is free
    let other = Service::start(&setup, &["--instance", "1"]);
    other.stop();
    // the claim goes with its holder, however it ends
    first.signal(libc::SIGKILL);
    let mut first = first;
    first.child.0.wait().unwrap();
    Service::start(&setup, &[]).stop();
}

#[test]
fn callers_of_older_layouts_work_and_unsized_ones_are_refused() {
    let setup = Setup::new("layout");
    let service = Service::start(&setup, &[]);
    let program = build_client("old_layout.c", "cc", &C_FLAGS);
    let stdout = run_client(&program, &[&setup.0]);
    assert_eq!(stdout.trim(), "old layouts ok", "{stdout}");
    service.stop();
}

#[test]
fn c_client_round_trips_through_serve() {
    let setup = Setup::new("c");
    let service = Service::start(&setup, &[]);
    let program = build_client("roundtrip.c", "cc", &C_FLAGS);
    let stdout = run_client(&program, &[&setup.0, "300"]);
    assert!(stdout.contains("300 published, 300 residuals"), "{stdout}");
    assert_eq!(count(&service.stop(), "frames"), 300);
}

#[test]
fn cpp_sim_json_loop_at_1200_hz_against_serve() {
    let setup = Setup::new("cpp");
    let service = Service::start(&setup, &[]);
    let program = build_client("sim_json_loop.cpp", "c++", &ARDUPILOT_CXX);
    let stdout = run_client(&program, &[&setup.0, "2400", "1200"]);
    // every 50th step is a resend: 2400 steps publish 2352 frames
    assert!(stdout.contains("2400 steps, 2352 published"), "{stdout}");
    assert_eq!(count(&service.stop(), "frames"), 2352);
}

#[test]
fn ardupilot_adapter_fills_frames_and_publishes() {
    let setup = Setup::new("adapter");
    let program = build_client("adapter.cpp", "c++", &ARDUPILOT_CXX);
    // the instance from the environment, and without it SITL's own
    for instance in [Some("3"), None] {
        let mut command = std::process::Command::new(&program);
        command.env("SITL_SHIM_PREFIX", &setup.0);
        match instance {
            Some(n) => command.env("SITL_SHIM_INSTANCE", n),
            None => command.env_remove("SITL_SHIM_INSTANCE"),
        };
        let out = command.output().unwrap();
        assert!(
            out.status.success(),
            "{instance:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "adapter ok");
    }
}

#[test]
fn publishing_without_a_service_returns_at_once_and_counts() {
    let setup = Setup::new("alone");
    let p = CString::new(setup.0.clone()).unwrap();
    let shim = open(&options(&p, 20_000)).unwrap();
    let start = Instant::now();
    for k in 1..=1000 {
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        assert_eq!(unsafe { sitl_shim_publish(shim, &frame(k)) }, SITL_SHIM_OK);
    }
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "1000 publishes took {:?}",
        start.elapsed()
    );
    let mut r = Residual::pending(0, 0, 0);
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_poll_residual(shim, &mut r) },
        SITL_SHIM_NO_DATA
    );
    let start = Instant::now();
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_wait_residual(shim, 1000, 0, &mut r) },
        SITL_SHIM_TIMEOUT
    );
    let waited = start.elapsed();
    assert!(
        waited >= Duration::from_millis(20) && waited < Duration::from_millis(500),
        "waited {waited:?}"
    );
    // the shortest timeouts return too: a socket timeout rounded down to zero would never return
    struct Shim(*mut SitlShim);
    // SAFETY: the shim is used by one thread at a time: the spawned one, until it ends
    unsafe impl Send for Shim {}
    let (done, finished) = std::sync::mpsc::channel();
    let moved = Shim(shim);
    std::thread::spawn(move || {
        let moved = moved;
        let mut r = Residual::pending(0, 0, 0);
        let all = (0..2000).all(
            // SAFETY: a shim this test opened and has not closed, and pointers to live locals
            |_| unsafe { sitl_shim_wait_residual(moved.0, 1000, 1, &mut r) } == SITL_SHIM_TIMEOUT,
        );
        let _ = done.send(all);
    });
    assert_eq!(
        finished.recv_timeout(Duration::from_secs(20)),
        Ok(true),
        "2000 waits of 1 us each returned SITL_SHIM_TIMEOUT"
    );
    let mut stats = SitlShimStats::default();
    // SAFETY: a shim this test opened and has not closed, and pointers to live locals
    assert_eq!(unsafe { sitl_shim_stats(shim, &mut stats) }, SITL_SHIM_OK);
    assert_eq!(
        stats,
        SitlShimStats {
            published: 1000,
            unobserved: 1000,
            residuals: 0,
            timeouts: 2001,
            ..SitlShimStats::default()
        }
    );
    // SAFETY: a shim this test opened, not used after this
    unsafe { sitl_shim_close(shim) };
}

#[test]
fn bad_arguments_are_refused_with_a_reason() {
    let mut r = Residual::pending(0, 0, 0);
    let mut stats = SitlShimStats::default();
    // SAFETY: null pointers, which every call of the C API refuses without reading
    unsafe {
        assert_eq!(
            sitl_shim_open(std::ptr::null(), std::ptr::null_mut()),
            SITL_SHIM_ERR_NULL
        );
        assert_eq!(
            sitl_shim_publish(std::ptr::null_mut(), &frame(1)),
            SITL_SHIM_ERR_NULL
        );
        assert_eq!(
            sitl_shim_poll_residual(std::ptr::null_mut(), &mut r),
            SITL_SHIM_ERR_NULL
        );
        assert_eq!(
            sitl_shim_wait_residual(std::ptr::null_mut(), 1, 1, &mut r),
            SITL_SHIM_ERR_NULL
        );
        assert_eq!(
            sitl_shim_stats(std::ptr::null(), &mut stats),
            SITL_SHIM_ERR_NULL
        );
        sitl_shim_close(std::ptr::null_mut());
    }
    assert!(last_error().contains("must not be null"));
    let setup = Setup::new("bad");
    let p = CString::new(setup.0.clone()).unwrap();
    let shim = open(&options(&p, 20_000)).unwrap();
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_wait_residual(shim, 1, 1, &mut r) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(
        last_error().contains("nothing was published"),
        "{}",
        last_error()
    );
    // SAFETY: a shim this test opened and has not closed, and pointers to live locals
    assert_eq!(unsafe { sitl_shim_publish(shim, &frame(5)) }, SITL_SHIM_OK);
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_wait_residual(shim, 4, 1, &mut r) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(
        last_error().contains("frame_count 4 is not the latest publish's (5)"),
        "{}",
        last_error()
    );
    let mut unsized_stats = SitlShimStats {
        size: 0,
        ..SitlShimStats::default()
    };
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_stats(shim, &mut unsized_stats) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(
        last_error().contains("sitl_shim_stats_init"),
        "{}",
        last_error()
    );
    let too_many = Frame {
        pwm_count: 33,
        ..frame(1)
    };
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_publish(shim, &too_many) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(last_error().contains("pwm_count 33"), "{}", last_error());
    // SAFETY: a shim this test opened, not used after this
    unsafe { sitl_shim_close(shim) };
    let publish_only = SitlShimOptions {
        wait_for_residuals: 0,
        ..options(&p, 20_000)
    };
    let shim = open(&publish_only).unwrap();
    // SAFETY: a shim this test opened and has not closed, and pointers to live locals
    assert_eq!(unsafe { sitl_shim_publish(shim, &frame(1)) }, SITL_SHIM_OK);
    assert_eq!(
        // SAFETY: a shim this test opened and has not closed, and pointers to live locals
        unsafe { sitl_shim_poll_residual(shim, &mut r) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(
        last_error().contains("without wait_for_residuals"),
        "{}",
        last_error()
    );
    // SAFETY: a shim this test opened, not used after this
    unsafe { sitl_shim_close(shim) };
    let not_a_name = CString::new("no/slashes/allowed").unwrap();
    let (rc, message) = open(&options(&not_a_name, 20_000)).unwrap_err();
    assert_eq!(rc, SITL_SHIM_ERR_INVALID);
    assert!(message.contains("no/slashes/allowed"), "{message}");
}

#[test]
fn peer_of_another_type_version_is_refused() {
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("sitl_observer::Residual@0")]
    struct OldResidual {
        bytes: [u64; 41],
    }
    let setup = Setup::new("ver");
    let p = setup.0.clone();
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(p.as_bytes()).unwrap();
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&ServiceNames::for_instance(INSTANCE).residuals).unwrap();
    let _old = node
        .service_builder(&name)
        .publish_subscribe::<OldResidual>()
        .open_or_create()
        .unwrap();
    let p = CString::new(p).unwrap();
    let (rc, message) = open(&options(&p, 20_000)).unwrap_err();
    assert_eq!(rc, SITL_SHIM_ERR_INCOMPATIBLE);
    assert!(
        message.contains("sitl_observer::Residual@4") && message.contains("another version"),
        "{message}"
    );
}
