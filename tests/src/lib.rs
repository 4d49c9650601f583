//! What the system tests share: the `sitl-observer` binary and its `serve` as a process, the SITL
//! side of the shim, the shim's static library and C and C++ clients built against it, and a
//! setup of iceoryx2 files of each test's own.
//!
//! The suite runs under `cargo test --workspace`, which builds the binary (for the `cli` crate's
//! own test) and the shim's static library (a dependency of this crate, built with every crate type)
//! before any test starts, so nothing is compiled twice.

use std::ffi::OsStr;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use sitl_shim::link::ShimLink;
use wire::{Frame, Residual};

pub mod ardupilot;
pub mod browser;
pub mod python_mcap;

/// The directory cargo builds into for this profile (`target/debug`), from this test's own path.
pub fn build_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its path");
    // target/debug/deps/link-HASH
    exe.parent()
        .and_then(Path::parent)
        .expect("tests run from cargo's target directory")
        .to_path_buf()
}

/// The `sitl-observer` binary that `cargo test --workspace` built, checked once to be newer than
/// every source it is built from: a run filtered to some test targets (`--test link`) does not
/// rebuild it, and would otherwise test an old binary without a word.
pub fn binary() -> PathBuf {
    static CHECKED: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    CHECKED
        .get_or_init(|| {
            checked_build(
                "sitl-observer",
                &[
                    "observer",
                    "wire",
                    "simulator",
                    "client-sitl-shim",
                    "recording",
                    "service",
                    "campaign",
                    "identify",
                    "dashboard",
                    "figures",
                    "peers",
                    "roundtrip",
                    "cli",
                ],
                &[
                    "dashboard/assets",
                    "Cargo.lock",
                    "calibration/simulator.toml",
                ],
            )
        })
        .clone()
}

/// The `sitl-observer-bridge` binary, checked once as [`binary`] is.
pub fn bridge_binary() -> PathBuf {
    static CHECKED: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    CHECKED
        .get_or_init(|| checked_build("sitl-observer-bridge", &["observer", "wire", "bridge"], &[]))
        .clone()
}

/// The binary `name` of the build directory, after checking it is newer than the sources of
/// `crates` and the files below `inputs` (paths from the repository's top: what else it is built
/// from, such as embedded assets).
fn checked_build(name: &str, crates: &[&str], inputs: &[&str]) -> PathBuf {
    let path = build_dir().join(name);
    let built = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .unwrap_or_else(|_| {
            panic!(
                "{} is missing: run the suite with `cargo test --workspace`, which builds it",
                path.display()
            )
        });
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    if let Some(newer) = crates
        .iter()
        .flat_map(|c| files_below(&root.join(c).join("src")))
        .chain(inputs.iter().flat_map(|i| {
            let path = root.join(i);
            if path.is_dir() {
                files_below(&path)
            } else {
                vec![path]
            }
        }))
        .find(|f| {
            std::fs::metadata(f)
                .and_then(|m| m.modified())
                .is_ok_and(|t| t > built)
        })
    {
        panic!(
            "{} is older than {}: build it first (`cargo test --workspace --no-run`, \
             then any filtered run), or run the whole suite",
            path.display(),
            newer.display()
        );
    }
    path
}

/// Every file below `dir`.
fn files_below(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .flat_map(|e| {
            let path = e.path();
            if path.is_dir() {
                files_below(&path)
            } else {
                vec![path]
            }
        })
        .collect()
}

/// A command of the binary.
pub fn sitl_observer() -> Command {
    Command::new(binary())
}

/// Runs `sitl-observer` with `args` to its end.
pub fn run<S: AsRef<OsStr>>(args: &[S]) -> Output {
    sitl_observer()
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Runs `sitl-observer` with `args`, checks that it succeeded, and returns its stdout.
pub fn run_ok<S: AsRef<OsStr>>(args: &[S]) -> String {
    output_ok(sitl_observer().args(args))
}

/// Runs `command` to its end, checks that it succeeded, and returns its stdout.
pub fn output_ok(command: &mut Command) -> String {
    let out = command.output().expect("the program runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Checks that a run refused: a failure, nothing on stdout, and exactly one line on stderr that
/// contains `needle` (in any case).
pub fn assert_refused(out: &Output, needle: &str) {
    assert!(!out.status.success());
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.to_lowercase().contains(&needle.to_lowercase()),
        "{needle:?} not in {stderr:?}"
    );
}

/// Exports a `serve --record` directory's `run.mcap` (into `exported/` beside it), replays the
/// MCAP with the settings the run used, and checks that the residuals come out byte for byte as
/// recorded; returns the exported directory.
pub fn assert_replay_reproduces(record: &Path) -> PathBuf {
    let exported = record.join("exported");
    let (mcap, settings) = (record.join("run.mcap"), record.join("settings.toml"));
    run_ok(&[
        OsStr::new("export"),
        record.as_os_str(),
        OsStr::new("--out"),
        exported.as_os_str(),
    ]);
    let replayed = record.join("replayed.csv");
    run_ok(&[
        OsStr::new("replay"),
        OsStr::new("--frames"),
        mcap.as_os_str(),
        OsStr::new("--config"),
        settings.as_os_str(),
        OsStr::new("--out"),
        replayed.as_os_str(),
    ]);
    let original = std::fs::read(exported.join("residuals.csv")).unwrap();
    assert!(
        original == std::fs::read(&replayed).unwrap(),
        "the replay differs from the run"
    );
    exported
}

/// Cases of a fuzz test: `default` (what CI runs), or `SITL_FUZZ_CASES` for a long local run.
pub fn fuzz_cases(default: usize) -> usize {
    std::env::var("SITL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The seed of a fuzz test: `default` (fixed, what CI runs), or `SITL_FUZZ_SEED` to explore.
pub fn fuzz_seed(default: u64) -> u64 {
    std::env::var("SITL_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A residual's values as bits, to compare runs exactly.
pub fn bits(r: &Residual) -> Vec<u64> {
    [&r.xhat[..], &r.y, &r.r]
        .concat()
        .iter()
        .map(|v| v.to_bits())
        .collect()
}

/// An iceoryx2 prefix of this test's own; dropping it removes what iceoryx2 left under it.
pub struct Setup(pub String);

impl Setup {
    /// The prefix for `test` in this process.
    pub fn new(test: &str) -> Setup {
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        Setup(format!("sys{}{test}_", std::process::id()))
    }

    /// The files iceoryx2 (and the instance claims) keep for this setup, by path.
    pub fn files(&self) -> Vec<PathBuf> {
        wire::services::setup_files(&self.0)
    }
}

impl Drop for Setup {
    fn drop(&mut self) {
        wire::services::remove_setup_files(&self.0);
    }
}

/// A child process that is killed if a failing test leaves it behind.
pub struct Reaped(pub Child);

impl Reaped {
    /// Sends `signal` to it.
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill takes two integers; the pid is this test's own child, not yet reaped
        assert_eq!(unsafe { libc::kill(self.0.id() as i32, signal) }, 0);
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// A running `serve` (or another long-running command), ready once it logged that it is.
pub struct Service {
    /// The process.
    pub child: Reaped,
    /// The log line that said it was ready.
    pub ready: String,
    command: String,
    log: std::thread::JoinHandle<String>,
}

impl Service {
    /// Starts `serve` on `setup` with `extra` arguments, and waits until it is ready.
    pub fn start(setup: &Setup, extra: &[&str]) -> Service {
        Self::start_with(setup, extra, |_| {})
    }

    /// As [`start`](Self::start), after `prepare` has adjusted the command.
    pub fn start_with(
        setup: &Setup,
        extra: &[&str],
        prepare: impl FnOnce(&mut Command),
    ) -> Service {
        Self::launch(setup, "serve", extra, "waiting for frames", prepare)
    }

    /// Starts `sitl-observer COMMAND --iceoryx-prefix P extra...` and waits until it logs a line
    /// containing `ready`.
    pub fn launch(
        setup: &Setup,
        subcommand: &str,
        extra: &[&str],
        ready: &str,
        prepare: impl FnOnce(&mut Command),
    ) -> Service {
        let mut command = sitl_observer();
        command
            .args([subcommand, "--iceoryx-prefix", &setup.0])
            .args(extra);
        prepare(&mut command);
        Self::started(command, subcommand, ready)
    }

    /// Starts `program --iceoryx-prefix P extra...` (a binary other than `sitl-observer`) and
    /// waits until it logs a line containing `ready`.
    pub fn launch_program(program: PathBuf, setup: &Setup, extra: &[&str], ready: &str) -> Service {
        let mut command = Command::new(&program);
        command.args(["--iceoryx-prefix", &setup.0]).args(extra);
        Self::started(command, &program.display().to_string(), ready)
    }

    /// Starts `command`, its output piped, and waits until it logs a line containing `ready`.
    pub fn started(mut command: Command, subcommand: &str, ready: &str) -> Service {
        command.stdout(Stdio::piped()).stderr(Stdio::piped());
        let mut child = command.spawn().expect("the command starts");
        let stderr = child.stderr.take().unwrap();
        let mut lines = BufReader::new(stderr).lines();
        let mut log = String::new();
        let ready = loop {
            let Some(Ok(line)) = lines.next() else {
                let _ = child.kill();
                panic!("{subcommand} ended before it was ready:\n{log}");
            };
            log += &line;
            log += "\n";
            if line.contains(ready) {
                break line;
            }
        };
        // keep reading the log, so that the process never blocks on a full pipe
        let log = std::thread::spawn(move || {
            lines
                .map_while(Result::ok)
                .fold(log, |log, line| log + &line + "\n")
        });
        Service {
            child: Reaped(child),
            ready,
            command: subcommand.to_owned(),
            log,
        }
    }

    /// Sends `signal` to it.
    pub fn signal(&self, signal: i32) {
        self.child.signal(signal);
    }

    /// Starts `sitl-observer dashboard` on a free loopback port with `extra` arguments, and waits
    /// until it says where its page is ([`Service::url`]).
    pub fn dashboard(setup: &Setup, extra: &[&str]) -> Service {
        let args = [&["--bind", "127.0.0.1:0"], extra].concat();
        Self::launch(
            setup,
            "dashboard",
            &args,
            "dashboard of SITL instance",
            |_| {},
        )
    }

    /// The port of a `dashboard`'s page.
    pub fn port(&self) -> u16 {
        let url = self.url();
        url.trim_start_matches("http://127.0.0.1:")
            .trim_end_matches('/')
            .parse()
            .unwrap_or_else(|_| panic!("no loopback port in {url}"))
    }

    /// The address a `dashboard` said it serves its page at (its ready line ends `at URL`).
    pub fn url(&self) -> String {
        let url = self.ready.rsplit("at ").next().unwrap_or_default().trim();
        assert!(url.starts_with("http://"), "no address in {:?}", self.ready);
        url.to_owned()
    }

    /// Stops it with SIGTERM and returns its final report.
    pub fn stop(self) -> String {
        self.stop_with_log().0
    }

    /// Stops it with SIGTERM and returns its final report and all it logged.
    pub fn stop_with_log(self) -> (String, String) {
        self.stop_by(libc::SIGTERM)
    }

    /// Stops it with `signal` (SIGTERM or SIGINT), and returns its final report and all it
    /// logged.
    pub fn stop_by(self, signal: i32) -> (String, String) {
        let command = self.command.clone();
        let (status, report, log) = self.stop_by_with_status(signal);
        assert!(
            status.success(),
            "{command} exits cleanly on signal {signal}: {status}\n{log}"
        );
        (report, log)
    }

    /// Stops it with `signal`, and returns how it exited, its final report and all it logged.
    pub fn stop_by_with_status(
        mut self,
        signal: i32,
    ) -> (std::process::ExitStatus, String, String) {
        self.signal(signal);
        let status = self.child.0.wait().unwrap();
        let mut report = String::new();
        self.child
            .0
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut report)
            .unwrap();
        (
            status,
            report,
            self.log.join().expect("the log reader ends with the log"),
        )
    }
}

/// The number after `key: ` in a report.
pub fn count(report: &str, key: &str) -> u64 {
    report
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{key}: ")))
        .unwrap_or_else(|| panic!("no `{key}` in the report:\n{report}"))
        .parse()
        .unwrap()
}

/// The SITL side: the shim's C API, as SIM_JSON calls it.
pub struct Sitl(pub ShimLink);

impl Sitl {
    /// Opens the shim for `instance` of `prefix`, reading residuals back.
    pub fn open_instance(prefix: &str, instance: u32) -> Sitl {
        Sitl(ShimLink::open(instance, Some(prefix), true, 0).expect("sitl_shim_open"))
    }

    /// Opens the shim for instance 0 of `prefix`, reading residuals back.
    pub fn open(prefix: &str) -> Sitl {
        Self::open_instance(prefix, 0)
    }

    /// Publishes a frame; whether a service received it.
    pub fn publish(&mut self, frame: &Frame) -> bool {
        self.0.publish(frame).expect("sitl_shim_publish")
    }

    /// The answer to the latest publish (of `frame_count`), waiting at most `timeout_us`.
    pub fn wait(&mut self, frame_count: u32, timeout_us: u64) -> Option<Residual> {
        self.0
            .wait(frame_count, timeout_us)
            .expect("sitl_shim_wait_residual")
    }

    /// The shim's counters.
    pub fn stats(&self) -> sitl_shim::SitlShimStats {
        self.0.stats().expect("sitl_shim_stats")
    }

    /// Publishes each frame and waits for its residual, as SIM_JSON in lockstep.
    pub fn fly(&mut self, frames: &[Frame]) -> Vec<Residual> {
        frames
            .iter()
            .map(|f| {
                assert!(
                    self.publish(f),
                    "frame {} reached the service",
                    f.frame_count
                );
                self.wait(f.frame_count, 2_000_000)
                    .unwrap_or_else(|| panic!("frame {} answered", f.frame_count))
            })
            .collect()
    }
}

/// `libsitl_shim.a`, as SITL links it: cargo builds it beside the rlib, with every crate type of
/// the shim, because this crate depends on the shim.
pub fn static_library() -> PathBuf {
    let library = build_dir().join("deps").join("libsitl_shim.a");
    assert!(
        library.exists(),
        "{} is missing: cargo builds it with this crate's dependencies",
        library.display()
    );
    library
}

/// ArduPilot's C++ flags for SITL code.
pub const ARDUPILOT_CXX: [&str; 4] = ["-std=gnu++11", "-fno-exceptions", "-Wall", "-Werror"];
/// The flags of the plain C clients.
pub const C_FLAGS: [&str; 3] = ["-std=gnu11", "-Wall", "-Werror"];

/// Compiles and links one client program of `tests/c/` against the static library, with the
/// shim's header and the ArduPilot adapter on the include path; returns its path.
pub fn build_client(source: &str, compiler: &str, flags: &[&str]) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shim = root.join("../client-sitl-shim");
    let out = std::env::temp_dir().join(format!(
        "sitl-shim-{}-{}",
        std::process::id(),
        source.replace(['/', '.'], "-")
    ));
    let status = Command::new(compiler)
        .args(flags)
        .arg(format!("-I{}", shim.join("include").display()))
        .arg(format!("-I{}", shim.join("ardupilot").display()))
        .arg(root.join("c").join(source))
        .arg("-o")
        .arg(&out)
        .arg(static_library())
        .args(["-lpthread", "-ldl", "-lrt", "-lm"])
        .status()
        .expect("the system compiler runs");
    assert!(status.success(), "{compiler} failed on {source}");
    out
}

/// The observer service's side of the wire, played by a test: residuals and alarm events of one
/// instance, published in real time.
pub struct FakeService {
    residuals: iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, Residual, ()>,
    alarms:
        iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, wire::AlarmEvent, ()>,
    instance: u32,
    /// The last frame published.
    pub frame: u32,
    _transport: wire::Transport,
}

impl FakeService {
    /// Publishers of instance 0 on `setup`, starting at frame 1 (physics time 0).
    pub fn new(setup: &Setup) -> FakeService {
        Self::of_instance(setup, 0)
    }

    /// Publishers of `instance` on `setup`, starting at frame 1 (physics time 0).
    pub fn of_instance(setup: &Setup, instance: u32) -> FakeService {
        let transport = wire::Transport::new(Some(&setup.0)).unwrap();
        FakeService {
            residuals: transport.publisher(wire::Residuals, instance).unwrap(),
            alarms: transport.publisher(wire::Alarms, instance).unwrap(),
            instance,
            frame: 0,
            _transport: transport,
        }
    }

    /// Physics time of the last frame, us (1200 frames a second).
    pub fn time_us(&self) -> u64 {
        u64::from(self.frame) * 1_000_000 / 1200
    }

    /// Publishes `seconds` of residuals at 1200 Hz in real time, status ok, with `alarms`
    /// standing, a compute time of 2.5 us, SITL's round trip of 830 us on every other frame (as
    /// a shim that polls reports it), measurements `10 + k` and estimates 0.5; `fill` sets the
    /// residuals.
    pub fn fly(&mut self, seconds: f64, alarms: u64, fill: impl Fn(&mut Residual)) {
        self.fly_at(1200.0, seconds, alarms, fill);
    }

    /// As [`fly`](Self::fly), publishing `hz` residuals a second of wall time (their physics
    /// time still 1200 a second).
    pub fn fly_at(&mut self, hz: f64, seconds: f64, alarms: u64, fill: impl Fn(&mut Residual)) {
        let start = std::time::Instant::now();
        let frames = (seconds * hz) as u32;
        for k in 0..frames {
            self.frame += 1;
            let mut r = Residual::pending(self.instance, self.frame, self.time_us());
            // a service's first answer is its observer's start, as the real one's is
            let status = if self.frame == 1 {
                wire::Status::Initialising
            } else {
                wire::Status::Ok
            };
            r.status = status as u32;
            r.alarms = alarms;
            r.compute_ns = 2500;
            r.round_trip_ns = if self.frame.is_multiple_of(2) {
                830_000
            } else {
                0
            };
            for (i, c) in observer::output::Output::SENSORS.iter().enumerate() {
                r.y[c.index()] = 10.0 + i as f64;
            }
            r.xhat = [0.5; 12];
            fill(&mut r);
            self.residuals.send_copy(r).unwrap();
            if k % 12 == 11 {
                let due = start + std::time::Duration::from_secs_f64(f64::from(k + 1) / hz);
                std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
            }
        }
    }

    /// Publishes the raise or the clear of `alarm` at the last frame; a raise with the evidence
    /// of an onset of the barometer's channel, 9.5 sigmas over a threshold of 4.
    pub fn event(&mut self, alarm: wire::Alarm, raised: bool) {
        let mut event = wire::AlarmEvent {
            alarms: if raised { alarm.bit() } else { 0 },
            ..wire::AlarmEvent::bare(
                self.instance,
                self.frame,
                self.time_us(),
                alarm.bit(),
                raised,
            )
        };
        if raised {
            (event.test, event.signal) = (wire::AlarmTest::Onset as u32, 6);
            (event.statistic, event.threshold) = (9.5, 4.0);
        }
        self.alarms.send_copy(event).unwrap();
    }
}
