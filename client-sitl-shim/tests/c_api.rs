//! The shim's C ABI across processes. The test binary runs itself as a child (`echo` role) that
//! stands in for the observer service, answering each frame with a residual of the same
//! frame_count. C and C++ clients are compiled here with the system compiler and ArduPilot's flags
//! and linked against the static library, as SITL links it. Each test uses its own iceoryx2
//! prefix; what a run leaves in iceoryx2's directories is removed at the end.

use std::ffi::{CStr, CString};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use sitl_shim::*;
use wire::services::ServiceNames;
use wire::{Frame, Residual, Status, Transport};

const INSTANCE: u32 = 0;

fn prefix(test: &str) -> String {
    format!("shim{}{test}_", std::process::id())
}

/// The child: answers frames until `count` were answered or nothing came for 10 s.
fn echo(prefix: &str, count: u64) -> Result<(), String> {
    let t = Transport::new(Some(prefix)).map_err(|e| e.to_string())?;
    t.clean_up_dead_peers();
    let names = ServiceNames::for_instance(INSTANCE);
    let frames = t.frame_subscriber(INSTANCE).map_err(|e| e.to_string())?;
    let residuals = t.residual_publisher(INSTANCE).map_err(|e| e.to_string())?;
    let ready = t
        .notifier(&names.residuals_ready)
        .map_err(|e| e.to_string())?;
    let wake = t.listener(&names.frames_ready).map_err(|e| e.to_string())?;
    println!("ready");
    let (mut answered, mut last) = (0, Instant::now());
    while answered < count && last.elapsed() < Duration::from_secs(10) {
        while let Some(sample) = frames.receive().map_err(|e| format!("{e:?}"))? {
            let f: Frame = *sample;
            let mut r = Residual::pending(f.instance, f.frame_count, f.time_us);
            r.status = Status::Ok as u32;
            r.xhat[..3].copy_from_slice(&f.position_ned);
            residuals.send_copy(r).map_err(|e| format!("{e:?}"))?;
            ready.notify().map_err(|e| format!("{e:?}"))?;
            answered += 1;
            last = Instant::now();
        }
        wake.timed_wait(|_| {}, Duration::from_millis(20))
            .map_err(|e| format!("{e:?}"))?;
    }
    if answered < count {
        Err(format!("answered {answered} of {count} frames"))
    } else {
        Ok(())
    }
}

fn spawn_echo(prefix: &str, count: u64) -> Child {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["echo", prefix, &count.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("the test binary runs as a child");
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready", "the stand-in service did not start");
    child
}

/// `libsitl_shim.a`, as SITL links it. `cargo test` builds this crate as an rlib only, so the
/// static library is built here, once, by the same cargo into the same target directory.
fn static_library() -> &'static Path {
    static LIBRARY: OnceLock<PathBuf> = OnceLock::new();
    LIBRARY.get_or_init(|| {
        let exe = std::env::current_exe().unwrap();
        let profile_dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let mut build = Command::new(cargo);
        build
            .args(["build", "--lib", "-p", "client-sitl-shim"])
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if profile_dir.file_name().is_some_and(|p| p == "release") {
            build.arg("--release");
        }
        let status = build.status().expect("cargo runs");
        assert!(status.success(), "building the static library failed");
        let library = profile_dir.join("libsitl_shim.a");
        assert!(library.exists(), "{} was not built", library.display());
        library
    })
}

/// ArduPilot's C++ flags for SITL code.
const ARDUPILOT_CXX: [&str; 4] = ["-std=gnu++11", "-fno-exceptions", "-Wall", "-Werror"];

/// Compiles and links one client program against the static library; returns its path.
fn build_client(source: &str, compiler: &str, flags: &[&str]) -> PathBuf {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!(
        "sitl-shim-{}-{}",
        std::process::id(),
        source.replace(['/', '.'], "-")
    ));
    let status = Command::new(compiler)
        .args(flags)
        .arg(format!("-I{}", crate_dir.join("include").display()))
        .arg(format!("-I{}", crate_dir.join("ardupilot").display()))
        .arg(crate_dir.join(source))
        .arg("-o")
        .arg(&out)
        .arg(static_library())
        .args(["-lpthread", "-ldl", "-lrt", "-lm"])
        .status()
        .expect("the system compiler runs");
    assert!(status.success(), "{compiler} failed on {source}");
    out
}

fn run(program: &Path, args: &[&str]) -> std::process::Output {
    Command::new(program)
        .args(args)
        .output()
        .expect("the client runs")
}

fn options(prefix: &CString, timeout_us: u64) -> SitlShimOptions {
    SitlShimOptions {
        instance: INSTANCE,
        wait_for_residuals: 1,
        timeout_us,
        spin_us: 0,
        prefix: prefix.as_ptr(),
    }
}

fn open(options: &SitlShimOptions) -> Result<*mut SitlShim, (i32, String)> {
    let mut shim = std::ptr::null_mut();
    let rc = unsafe { sitl_shim_open(options, &mut shim) };
    if rc == SITL_SHIM_OK {
        Ok(shim)
    } else {
        Err((rc, last_error()))
    }
}

fn last_error() -> String {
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

/// Publishes frame `k` through the C ABI and waits up to `timeout_us` for its residual.
fn round_trip(shim: *mut SitlShim, k: u32, timeout_us: u64) -> i32 {
    assert_eq!(unsafe { sitl_shim_publish(shim, &frame(k)) }, SITL_SHIM_OK);
    let mut r = Residual::pending(0, 0, 0);
    let rc = unsafe { sitl_shim_wait_residual(shim, k, timeout_us, &mut r) };
    if rc == SITL_SHIM_OK {
        assert_eq!((r.frame_count, r.xhat[0]), (k, f64::from(k)));
    }
    rc
}

fn c_client_round_trips_through_a_service() {
    let p = prefix("c");
    let program = build_client(
        "tests/c/roundtrip.c",
        "cc",
        &["-std=gnu11", "-Wall", "-Werror"],
    );
    let mut service = spawn_echo(&p, 300);
    let out = run(&program, &[&p, "300"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("300 published, 300 residuals"));
    assert!(service.wait().unwrap().success());
}

fn cpp_sim_json_loop_at_1200_hz() {
    let p = prefix("cpp");
    let program = build_client("tests/c/sim_json_loop.cpp", "c++", &ARDUPILOT_CXX);
    let mut service = spawn_echo(&p, u64::MAX);
    let out = run(&program, &[&p, "2400", "1200"]);
    service.kill().unwrap();
    service.wait().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // every 50th step is a resend: 2400 steps publish 2352 frames
    assert!(stdout.contains("2400 steps, 2352 published"), "{stdout}");
}

fn ardupilot_adapter_fills_frames_and_publishes() {
    let program = build_client("tests/c/adapter.cpp", "c++", &ARDUPILOT_CXX);
    let out = Command::new(&program)
        .env("SITL_SHIM_PREFIX", prefix("adapter"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "adapter ok");
}

fn publishing_without_a_service_returns_at_once_and_counts() {
    let p = CString::new(prefix("alone")).unwrap();
    let shim = open(&options(&p, 20_000)).unwrap();
    let start = Instant::now();
    for k in 1..=1000 {
        assert_eq!(unsafe { sitl_shim_publish(shim, &frame(k)) }, SITL_SHIM_OK);
    }
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "1000 publishes took {:?}",
        start.elapsed()
    );
    let mut r = Residual::pending(0, 0, 0);
    assert_eq!(
        unsafe { sitl_shim_poll_residual(shim, &mut r) },
        SITL_SHIM_NO_DATA
    );
    let start = Instant::now();
    assert_eq!(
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
    unsafe impl Send for Shim {}
    let (done, finished) = std::sync::mpsc::channel();
    let moved = Shim(shim);
    std::thread::spawn(move || {
        let moved = moved;
        let mut r = Residual::pending(0, 0, 0);
        let all = (0..2000).all(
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
    assert_eq!(unsafe { sitl_shim_stats(shim, &mut stats) }, SITL_SHIM_OK);
    assert_eq!(
        stats,
        SitlShimStats {
            published: 1000,
            unobserved: 1000,
            residuals: 0,
            timeouts: 2001
        }
    );
    unsafe { sitl_shim_close(shim) };
}

fn bad_arguments_are_refused_with_a_reason() {
    let mut r = Residual::pending(0, 0, 0);
    let mut stats = SitlShimStats::default();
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
    let p = CString::new(prefix("bad")).unwrap();
    let shim = open(&options(&p, 20_000)).unwrap();
    let too_many = Frame {
        pwm_count: 33,
        ..frame(1)
    };
    assert_eq!(
        unsafe { sitl_shim_publish(shim, &too_many) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(last_error().contains("pwm_count 33"), "{}", last_error());
    unsafe { sitl_shim_close(shim) };
    let publish_only = SitlShimOptions {
        wait_for_residuals: 0,
        ..options(&p, 20_000)
    };
    let shim = open(&publish_only).unwrap();
    assert_eq!(unsafe { sitl_shim_publish(shim, &frame(1)) }, SITL_SHIM_OK);
    assert_eq!(
        unsafe { sitl_shim_poll_residual(shim, &mut r) },
        SITL_SHIM_ERR_INVALID
    );
    assert!(
        last_error().contains("without wait_for_residuals"),
        "{}",
        last_error()
    );
    unsafe { sitl_shim_close(shim) };
    let not_a_name = CString::new("no/slashes/allowed").unwrap();
    let (rc, message) = open(&options(&not_a_name, 20_000)).unwrap_err();
    assert_eq!(rc, SITL_SHIM_ERR_INVALID);
    assert!(message.contains("no/slashes/allowed"), "{message}");
}

fn peer_of_another_type_version_is_refused() {
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("sitl_observer::Residual@0")]
    struct OldResidual {
        bytes: [u64; 41],
    }
    let p = prefix("ver");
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
        message.contains("sitl_observer::Residual@1") && message.contains("another version"),
        "{message}"
    );
}

fn either_side_killed_and_restarted_needs_no_cleanup() {
    let p = prefix("kill");
    let pc = CString::new(p.clone()).unwrap();
    // the SITL side dies holding its ports
    let program = build_client(
        "tests/c/roundtrip.c",
        "cc",
        &["-std=gnu11", "-Wall", "-Werror"],
    );
    let mut service = spawn_echo(&p, u64::MAX);
    let mut doomed = Command::new(&program)
        .args([&p, "1000000"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    doomed.kill().unwrap();
    doomed.wait().unwrap();
    let shim = open(&options(&pc, 2_000_000)).unwrap();
    assert_eq!(
        round_trip(shim, 1, 2_000_000),
        SITL_SHIM_OK,
        "a new SITL side works after a kill -9"
    );
    // the service dies
    service.kill().unwrap();
    service.wait().unwrap();
    let start = Instant::now();
    assert_eq!(round_trip(shim, 2, 30_000), SITL_SHIM_TIMEOUT);
    assert!(start.elapsed() < Duration::from_millis(500));
    // a new service: it first gets frame 2 from the history, then answers 3 to 5
    let mut restarted = spawn_echo(&p, 4);
    for k in 3..=5 {
        assert_eq!(
            round_trip(shim, k, 2_000_000),
            SITL_SHIM_OK,
            "frame {k} after the service restarted"
        );
    }
    assert!(restarted.wait().unwrap().success());
    unsafe { sitl_shim_close(shim) };
}

fn main() -> ExitCode {
    set_log_level(LogLevel::Error);
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("echo") {
        return match echo(&args[2], args[3].parse().unwrap()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("echo: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let tests: [(&str, fn()); 7] = [
        (
            "c_client_round_trips_through_a_service",
            c_client_round_trips_through_a_service,
        ),
        ("cpp_sim_json_loop_at_1200_hz", cpp_sim_json_loop_at_1200_hz),
        (
            "ardupilot_adapter_fills_frames_and_publishes",
            ardupilot_adapter_fills_frames_and_publishes,
        ),
        (
            "publishing_without_a_service_returns_at_once_and_counts",
            publishing_without_a_service_returns_at_once_and_counts,
        ),
        (
            "bad_arguments_are_refused_with_a_reason",
            bad_arguments_are_refused_with_a_reason,
        ),
        (
            "peer_of_another_type_version_is_refused",
            peer_of_another_type_version_is_refused,
        ),
        (
            "either_side_killed_and_restarted_needs_no_cleanup",
            either_side_killed_and_restarted_needs_no_cleanup,
        ),
    ];
    let mut failed = 0;
    for (name, test) in tests {
        let ok = std::panic::catch_unwind(test).is_ok();
        println!("test {name} ... {}", if ok { "ok" } else { "FAILED" });
        failed += usize::from(!ok);
    }
    wire::services::remove_setup_files(&format!("shim{}", std::process::id()));
    println!("{} passed, {failed} failed", tests.len() - failed);
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
