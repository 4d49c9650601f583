//! The wire services across processes. The test binary runs itself as a child (`echo` role) that
//! stands in for the observer service: it answers each frame with a residual carrying the same
//! frame_count. Each test uses its own iceoryx2 prefix, so tests never meet each other's services
//! or what a crashed run left behind.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use wire::frame::VALID_TRUE_STATE;
use wire::services::ServiceNames;
use wire::{Frame, Residual, Status, Transport, TransportError};

const INSTANCE: u32 = 0;

fn prefix(test: &str) -> String {
    format!("sox{}{test}_", std::process::id())
}

/// The child: answer frames until `count` were answered or nothing came for 10 s.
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
    let mut answered = 0;
    let mut last = Instant::now();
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

/// Starts an echo child and waits until its ports exist.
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
    assert_eq!(line.trim(), "ready", "child failed to start");
    child
}

/// SITL's side: publishes frames and reads each one's residual back.
struct Sitl {
    _transport: Transport,
    frames: iceoryx2::port::publisher::Publisher<ipc::Service, Frame, ()>,
    residuals: iceoryx2::port::subscriber::Subscriber<ipc::Service, Residual, ()>,
    notify: iceoryx2::port::notifier::Notifier<ipc::Service>,
    wake: iceoryx2::port::listener::Listener<ipc::Service>,
}

impl Sitl {
    fn new(prefix: &str) -> Sitl {
        let t = Transport::new(Some(prefix)).unwrap();
        let names = ServiceNames::for_instance(INSTANCE);
        Sitl {
            frames: t.frame_publisher(INSTANCE).unwrap(),
            residuals: t.residual_subscriber(INSTANCE).unwrap(),
            notify: t.notifier(&names.frames_ready).unwrap(),
            wake: t.listener(&names.residuals_ready).unwrap(),
            _transport: t,
        }
    }

    /// Publishes frame `k` and returns its residual, or None after `timeout`.
    fn round_trip(&self, k: u32, timeout: Duration) -> Option<Residual> {
        let frame = Frame {
            instance: INSTANCE,
            frame_count: k,
            time_us: 1_000_000 + u64::from(k) * 833,
            pwm_count: 16,
            valid: VALID_TRUE_STATE,
            position_ned: [f64::from(k), -1.0, -100.0],
            ..Frame::EMPTY
        };
        let sample = self.frames.loan_uninit().ok()?;
        sample.write_payload(frame).send().ok()?;
        self.notify.notify().ok()?;
        let start = Instant::now();
        while start.elapsed() < timeout {
            while let Some(r) = self.residuals.receive().ok()? {
                if r.frame_count == k {
                    return Some(*r);
                }
            }
            self.wake
                .timed_wait(|_| {}, Duration::from_millis(5))
                .ok()?;
        }
        None
    }
}

fn round_trip_carries_the_frame_count_and_content() {
    let p = prefix("rt");
    let sitl = Sitl::new(&p);
    let mut child = spawn_echo(&p, 500);
    for k in 1..=500 {
        let r = sitl
            .round_trip(k, Duration::from_secs(2))
            .unwrap_or_else(|| panic!("no residual for frame {k}"));
        assert_eq!(r.frame_count, k);
        assert_eq!(r.status(), Some(Status::Ok));
        assert_eq!(r.xhat[0], f64::from(k));
    }
    assert!(child.wait().unwrap().success());
}

fn peer_of_another_type_version_is_refused() {
    /// The same layout under an older type name, as a peer built from an older release has it.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("sitl_observer::Frame@0")]
    struct OldFrame {
        bytes: [u64; 33],
    }
    let p = prefix("ver");
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(p.as_bytes()).unwrap();
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceNames::for_instance(INSTANCE).frames;
    let _old = node
        .service_builder(&ServiceName::new(&name).unwrap())
        .publish_subscribe::<OldFrame>()
        .open_or_create()
        .unwrap();
    let t = Transport::new(Some(&p)).unwrap();
    match t.frame_publisher(INSTANCE) {
        Err(e @ TransportError::IncompatibleType { .. }) => {
            let message = e.to_string();
            assert!(
                message.contains("sitl_observer::Frame@1") && message.contains("another version"),
                "{message}"
            );
        }
        other => panic!("expected IncompatibleType, got {other:?}"),
    }
}

fn late_subscriber_gets_the_latest_residual_at_once() {
    let p = prefix("hist");
    let t = Transport::new(Some(&p)).unwrap();
    let publisher = t.residual_publisher(INSTANCE).unwrap();
    for k in 1..=5 {
        publisher
            .send_copy(Residual::pending(INSTANCE, k, 0))
            .unwrap();
    }
    let late = Transport::new(Some(&p)).unwrap();
    let subscriber = late.residual_subscriber(INSTANCE).unwrap();
    let mut got = Vec::new();
    let start = Instant::now();
    while got.is_empty() && start.elapsed() < Duration::from_secs(1) {
        publisher.update_connections().unwrap();
        while let Some(r) = subscriber.receive().unwrap() {
            got.push(r.frame_count);
        }
    }
    assert_eq!(
        got,
        vec![5],
        "a late subscriber gets exactly the latest residual"
    );
}

fn sixteen_subscribers_each_get_every_residual() {
    let p = prefix("sub16");
    let t = Transport::new(Some(&p)).unwrap();
    let publisher = t.residual_publisher(INSTANCE).unwrap();
    let peers: Vec<Transport> = (0..16).map(|_| Transport::new(Some(&p)).unwrap()).collect();
    let subscribers: Vec<_> = peers
        .iter()
        .map(|t| t.residual_subscriber(INSTANCE).unwrap())
        .collect();
    for k in 1..=20 {
        publisher
            .send_copy(Residual::pending(INSTANCE, k, 0))
            .unwrap();
    }
    for (i, s) in subscribers.iter().enumerate() {
        let mut got = Vec::new();
        while let Some(r) = s.receive().unwrap() {
            got.push(r.frame_count);
        }
        assert_eq!(got, (1..=20).collect::<Vec<u32>>(), "subscriber {i}");
    }
}

fn killed_peer_is_replaced_without_manual_cleanup() {
    let p = prefix("kill");
    let sitl = Sitl::new(&p);
    let mut first = spawn_echo(&p, 1_000_000);
    assert!(sitl.round_trip(1, Duration::from_secs(2)).is_some());
    first.kill().unwrap(); // SIGKILL: nothing is released
    first.wait().unwrap();
    // while no service runs, SITL's side answers at once with nothing
    let start = Instant::now();
    assert!(sitl.round_trip(2, Duration::from_millis(50)).is_none());
    assert!(start.elapsed() < Duration::from_millis(500));
    // the new service first receives frame 2 from the history, then frames 3 to 5
    let mut second = spawn_echo(&p, 4);
    for k in 3..=5 {
        assert!(
            sitl.round_trip(k, Duration::from_secs(2)).is_some(),
            "frame {k} after the restart"
        );
    }
    assert!(second.wait().unwrap().success());
}

/// Removes what this run's prefixes left in iceoryx2's directories (its global management
/// segments outlive the nodes by design), so that repeated runs do not pile up.
fn remove_leftovers(run_prefix: &str) {
    for dir in [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/nodes",
        "/tmp/iceoryx2/services",
    ] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for entry in entries.flatten() {
            if entry.file_name().to_string_lossy().starts_with(run_prefix) {
                let path = entry.path();
                let _ = if path.is_dir() {
                    std::fs::remove_dir_all(&path)
                } else {
                    std::fs::remove_file(&path)
                };
            }
        }
    }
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
    let tests: [(&str, fn()); 5] = [
        (
            "round_trip_carries_the_frame_count_and_content",
            round_trip_carries_the_frame_count_and_content,
        ),
        (
            "peer_of_another_type_version_is_refused",
            peer_of_another_type_version_is_refused,
        ),
        (
            "late_subscriber_gets_the_latest_residual_at_once",
            late_subscriber_gets_the_latest_residual_at_once,
        ),
        (
            "sixteen_subscribers_each_get_every_residual",
            sixteen_subscribers_each_get_every_residual,
        ),
        (
            "killed_peer_is_replaced_without_manual_cleanup",
            killed_peer_is_replaced_without_manual_cleanup,
        ),
    ];
    let mut failed = 0;
    for (name, test) in tests {
        let ok = std::panic::catch_unwind(test).is_ok();
        println!("test {name} ... {}", if ok { "ok" } else { "FAILED" });
        failed += usize::from(!ok);
    }
    remove_leftovers(&format!("sox{}", std::process::id()));
    println!("{} passed, {failed} failed", tests.len() - failed);
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
