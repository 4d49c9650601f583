//! The real ArduCopter SITL, for the system tests that fly it: built once per machine into a
//! cache outside the checkout, linked with the shim by the very steps
//! `client-sitl-shim/ardupilot/README.md` gives a user, and flown over MAVLink by
//! `tests/sitl/fly.py` against `sitl-observer sim --json` and `serve`.
//!
//! The cache is `$SITL_OBSERVER_ARDUPILOT` (default `~/.cache/sitl-observer/ardupilot`); the build
//! script is `$SITL_OBSERVER_BUILD_SITL` (default `../shared/ardupilot/build-sitl.sh` beside the
//! checkout). The first build takes 10 to 25 minutes on two cores; later ones recompile
//! `SIM_JSON.cpp` and relink, in seconds.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use service::wait::WaitStrategy;

use crate::{Reaped, Service, Setup, binary};

/// The options the shared build script configures ArduPilot with besides the board (the README's
/// `$WAF_OPTIONS`).
pub const WAF_OPTIONS: &str = "--debug --no-submodule-update";

/// ArduCopter SITL, built: without the shim, and with it.
#[derive(Debug, Clone)]
pub struct Ardupilot {
    /// The cache.
    pub dir: PathBuf,
    /// The source tree.
    pub tree: PathBuf,
    /// ArduCopter as the archive builds it.
    pub plain: PathBuf,
    /// ArduCopter with the shim in SIM_JSON.cpp.
    pub shim: PathBuf,
    /// The Python with pymavlink (the build's own environment).
    pub python: PathBuf,
}

fn repository() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .expect("the repository")
}

/// Runs `command` to its end; on failure panics with what it said.
fn run(what: &str, command: &mut Command) -> String {
    let out = command
        .output()
        .unwrap_or_else(|e| panic!("cannot run {what}: {e}"));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{text}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The shell block of the adapter's README between its step markers.
pub fn readme_steps() -> String {
    let readme = std::fs::read_to_string(repository().join("client-sitl-shim/ardupilot/README.md"))
        .expect("the adapter's README");
    let start = readme
        .find("<!-- the steps")
        .expect("the README marks its steps");
    let end = readme[start..]
        .find("<!-- end of the steps -->")
        .expect("the README ends its steps")
        + start;
    let block = &readme[start..end];
    let open = block.find("```sh\n").expect("a shell block") + "```sh\n".len();
    let close = block[open..].find("```").expect("its end") + open;
    block[open..close].to_owned()
}

impl Ardupilot {
    /// The SITL binaries, built if need be.
    pub fn prepare() -> Ardupilot {
        let home = std::env::var_os("HOME").expect("HOME");
        let dir = std::env::var_os("SITL_OBSERVER_ARDUPILOT").map_or_else(
            || Path::new(&home).join(".cache/sitl-observer/ardupilot"),
            PathBuf::from,
        );
        let script = std::env::var_os("SITL_OBSERVER_BUILD_SITL").map_or_else(
            || repository().join("../shared/ardupilot/build-sitl.sh"),
            PathBuf::from,
        );
        assert!(
            script.exists(),
            "{} is missing: the real-SITL tests build ArduCopter with it (set SITL_OBSERVER_BUILD_SITL)",
            script.display()
        );
        std::fs::create_dir_all(&dir).expect("the SITL cache");
        let tree = dir.join("ardupilot");
        let sim_json = "libraries/SITL/SIM_JSON.cpp";
        // the archive's SIM_JSON.cpp first: the plain binary has no shim
        if tree.join(".git").exists() {
            run(
                "git checkout of SIM_JSON.cpp",
                Command::new("git")
                    .arg("-C")
                    .arg(&tree)
                    .args(["checkout", "--", sim_json]),
            );
        }
        let built = run("build-sitl.sh", Command::new("bash").arg(&script).arg(&dir));
        let binary = PathBuf::from(built.lines().last().expect("the binary's path").trim());
        let plain = dir.join("arducopter-plain");
        std::fs::copy(&binary, &plain).expect("the plain binary");
        // the README's steps, word for word
        let venv = dir.join("venv/bin");
        let path = format!(
            "{}:{}",
            venv.display(),
            std::env::var("PATH").unwrap_or_default()
        );
        run(
            "the README's steps",
            Command::new("bash")
                .args(["-euo", "pipefail", "-c", &readme_steps()])
                .env("SHIM", repository())
                .env("AP", &tree)
                .env("WAF_OPTIONS", WAF_OPTIONS)
                .env("CARGO_TARGET_DIR", dir.join("shim-target"))
                .env("PATH", path),
        );
        let shim = dir.join("arducopter-shim");
        std::fs::copy(&binary, &shim).expect("the shim's binary");
        Ardupilot {
            python: venv.join("python"),
            dir,
            tree,
            plain,
            shim,
        }
    }
}

/// The SITL instance the tests fly (`-I`): its MAVLink port is 5760 + 10 N, its JSON port
/// 9002 + 10 N, away from a SITL a developer may run at 0.
pub const INSTANCE: u32 = 7;

/// One flight.
#[derive(Debug, Clone)]
pub struct Flight {
    /// ArduCopter with the shim, or without (then the physics publishes the true state).
    pub with_shim: bool,
    /// The service's configuration, if any.
    pub config: Option<PathBuf>,
    /// The plan `fly.py` flies.
    pub plan: Value,
    /// Where `serve` records, if anywhere.
    pub record: Option<PathBuf>,
    /// SITL's `--speedup`.
    pub speedup: u32,
    /// The service's `--wait`.
    pub wait: WaitStrategy,
}

/// What a flight left.
#[derive(Debug, Clone)]
pub struct Flown {
    /// `fly.py`'s events, in order.
    pub events: Vec<Value>,
    /// The service's report.
    pub report: String,
    /// The service's log.
    pub log: String,
}

impl Flown {
    /// The autopilot's time of the first event named `event`, s.
    pub fn time_of(&self, event: &str) -> Option<f64> {
        self.events
            .iter()
            .find(|e| e["event"] == event)
            .and_then(|e| e["boot_ms"].as_f64())
            .map(|ms| ms * 1e-3)
    }

    /// The ground station's texts that contain `needle`.
    pub fn texts(&self, needle: &str) -> Vec<String> {
        self.events
            .iter()
            .filter(|e| e["event"] == "text")
            .filter_map(|e| e["text"].as_str())
            .filter(|t| t.contains(needle))
            .map(str::to_owned)
            .collect()
    }
}

/// Starts `sitl-observer ARGS` and waits until its log says `ready`.
fn start(args: &[&str], ready: &str) -> Reaped {
    let mut child = Command::new(binary())
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sitl-observer starts");
    let mut lines = BufReader::new(child.stderr.take().expect("piped")).lines();
    loop {
        match lines.next() {
            Some(Ok(line)) if line.contains(ready) => break,
            Some(Ok(_)) => {}
            _ => panic!(
                "sitl-observer {} ended before it said {ready}",
                args.join(" ")
            ),
        }
    }
    std::thread::spawn(move || lines.for_each(drop));
    Reaped(child)
}

impl Ardupilot {
    /// Flies `flight` on `setup`: the service, the built-in vehicle as SIM_JSON's physics,
    /// ArduCopter in a directory of its own, and `fly.py`; then stops them all.
    pub fn fly(&self, setup: &Setup, flight: &Flight) -> Flown {
        let work = tempfile::tempdir().expect("a directory for SITL");
        let mut serve = vec![
            "--instance".to_owned(),
            INSTANCE.to_string(),
            "--wait".to_owned(),
            flight.wait.name().to_owned(),
        ];
        if let Some(config) = &flight.config {
            serve.extend(["--config".to_owned(), config.to_string_lossy().into_owned()]);
        }
        if let Some(dir) = &flight.record {
            serve.extend(["--record".to_owned(), dir.to_string_lossy().into_owned()]);
        }
        let serve: Vec<&str> = serve.iter().map(String::as_str).collect();
        let service = Service::start(setup, &serve);
        let json = format!("127.0.0.1:{}", 9002 + 10 * INSTANCE);
        let mut physics = vec![
            "sim",
            "--json",
            "--bind",
            &json,
            "--iceoryx-prefix",
            &setup.0,
        ];
        let instance = INSTANCE.to_string();
        if !flight.with_shim {
            physics.extend(["--publish", "--instance", &instance]);
        }
        let physics = start(&physics, "listening on");
        let defaults = ["copter.parm", "airsim-quadX.parm"]
            .map(|p| {
                self.tree
                    .join("Tools/autotest/default_params")
                    .join(p)
                    .to_string_lossy()
                    .into_owned()
            })
            .join(",");
        let sitl = Reaped(
            Command::new(if flight.with_shim {
                &self.shim
            } else {
                &self.plain
            })
            .args([
                "-S",
                "-w",
                "-I",
                &instance,
                "--model",
                "JSON:127.0.0.1",
                "--speedup",
            ])
            .arg(flight.speedup.to_string())
            .args([
                "--home",
                "-35.363261,149.165230,584,353",
                "--defaults",
                &defaults,
            ])
            .current_dir(work.path())
            // no SITL_SHIM_INSTANCE: the shim publishes as SITL's own `-I`, as each vehicle of
            // `sim_vehicle.py --count N` does
            .env("SITL_SHIM_PREFIX", &setup.0)
            .env_remove("SITL_SHIM_INSTANCE")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("arducopter starts"),
        );
        let plan = work.path().join("plan.json");
        std::fs::write(&plan, flight.plan.to_string()).expect("the plan");
        let out = Command::new(&self.python)
            .arg(repository().join("tests/sitl/fly.py"))
            .arg((5760 + 10 * INSTANCE).to_string())
            .arg(&plan)
            .output()
            .expect("fly.py runs");
        let events: Vec<Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        // SITL first: the physics and the service then see its last frame
        sitl.signal(libc::SIGTERM);
        drop(sitl);
        std::thread::sleep(Duration::from_millis(200));
        physics.signal(libc::SIGTERM);
        drop(physics);
        let (report, log) = service.stop_with_log();
        assert!(
            out.status.success(),
            "the flight failed: {}\nits events: {events:?}\nthe service: {report}\n{log}",
            String::from_utf8_lossy(&out.stderr)
        );
        Flown {
            events,
            report,
            log,
        }
    }
}
