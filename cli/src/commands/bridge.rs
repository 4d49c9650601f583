//! `sitl-observer bridge`: runs `sitl-observer-bridge`, the binary of its own beside this one
//! (the MAVLink dialect and zenoh it is built with take a while, which no other command should
//! wait for), with the same arguments. [`Mirror`] runs it as a remote host's mirror for
//! `watch --remote` and `dashboard --remote`.

use std::ffi::OsString;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow, bail};

/// Arguments of `bridge`: all of them `sitl-observer-bridge`'s (`sitl-observer bridge --help`).
#[derive(Debug, clap::Args)]
#[command(disable_help_flag = true)]
pub struct Args {
    /// The bridge's arguments (`--mavlink ADDRESS`, `--zenoh-listen ENDPOINT`, `--instances
    /// LIST`, ...).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<OsString>,
}

/// The bridge's binary, beside this one.
fn bridge_binary() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the sitl-observer binary")?;
    let bridge = exe.with_file_name("sitl-observer-bridge");
    if !bridge.exists() {
        bail!(
            "{} is not built: `cargo build --release -p sitl-observer-bridge` builds it beside this binary",
            bridge.display()
        );
    }
    Ok(bridge)
}

/// Runs `bridge`: becomes `sitl-observer-bridge`.
pub fn run(args: &Args) -> Result<()> {
    let bridge = bridge_binary()?;
    // named as it was called, in its usage and errors
    let error = Command::new(&bridge)
        .arg0("sitl-observer bridge")
        .args(&args.args)
        .exec();
    Err(error).with_context(|| format!("cannot run {}", bridge.display()))
}

/// How long the mirror may take to open its session.
const START: std::time::Duration = std::time::Duration::from_secs(10);

/// A remote host's instances mirrored onto this machine's iceoryx2, under a setup of their own,
/// by a child `sitl-observer-bridge --mirror`; it stops when this is dropped. Its log lines
/// come out on this process's stderr; an error that stops it is this process's error.
pub struct Mirror {
    /// The iceoryx2 prefix it publishes on.
    pub prefix: String,
    child: Mutex<Child>,
    /// The mirror's error line, once it said one.
    error: Arc<Mutex<Option<String>>>,
    forward: Option<JoinHandle<()>>,
}

impl Mirror {
    /// Starts the mirror of `host`'s (default: the first heard) `instances` from the bridge
    /// listening at `endpoint`.
    pub fn start(endpoint: &str, host: Option<&str>, instances: &[u32]) -> Result<Mirror> {
        let prefix = format!("remote_{}", std::process::id());
        let list = wire::services::instance_list(instances);
        let mut command = Command::new(bridge_binary()?);
        command
            .args(["--mirror", endpoint, "--instances", &list])
            .args(["--iceoryx-prefix", &prefix])
            .args(host.map(|h| ["--host", h]).into_iter().flatten())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = command.spawn().context("cannot start the mirror")?;
        let stderr = child.stderr.take().expect("piped");
        let error = Arc::new(Mutex::new(None));
        let (said, (ready, started)) = (Arc::clone(&error), std::sync::mpsc::channel());
        let forward = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                match line.strip_prefix("error: ") {
                    Some(e) => {
                        *said.lock().expect("not poisoned") = Some(e.to_owned());
                        let _ = ready.send(false);
                    }
                    None => {
                        eprintln!("{line}");
                        if line.contains("mirroring instance(s)") {
                            let _ = ready.send(true);
                        }
                    }
                }
            }
        });
        let mirror = Mirror {
            prefix,
            child: Mutex::new(child),
            error,
            forward: Some(forward),
        };
        // a refused endpoint is said before anything is shown
        match started.recv_timeout(START) {
            Ok(true) => Ok(mirror),
            Ok(false) | Err(_) => {
                mirror.finish()?;
                bail!(
                    "the mirror of {endpoint} did not start within {} s",
                    START.as_secs()
                )
            }
        }
    }

    /// Whether the mirror stopped (its error, if any, is [`Mirror::finish`]'s).
    pub fn stopped(&self) -> bool {
        let mut child = self.child.lock().unwrap_or_else(|p| p.into_inner());
        child.try_wait().ok().flatten().is_some()
    }

    /// Asks the mirror to stop (SIGTERM, so that it leaves its setup clean) unless it has, and
    /// reaps it.
    fn stop(&self) -> std::io::Result<std::process::ExitStatus> {
        let mut child = self.child.lock().unwrap_or_else(|p| p.into_inner());
        if child.try_wait()?.is_none() {
            // SAFETY: kill(2) on our own child's pid, which wait() below reaps
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        }
        child.wait()
    }

    /// Stops the mirror; its error if it stopped on one.
    pub fn finish(mut self) -> Result<()> {
        let status = self.stop().context("cannot wait for the mirror")?;
        if let Some(forward) = self.forward.take() {
            let _ = forward.join();
        }
        let said = self.error.lock().expect("not poisoned").take();
        match (status.success(), said) {
            (_, Some(error)) => Err(anyhow!(error)),
            (false, None) if status.code().is_some() => {
                Err(anyhow!("the mirror stopped: {status}"))
            }
            _ => Ok(()),
        }
    }
}

impl Drop for Mirror {
    fn drop(&mut self) {
        // a mirror already reaped (by finish) returns its status at once
        let _ = self.stop();
    }
}
