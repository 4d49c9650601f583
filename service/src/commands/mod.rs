//! One module per subcommand: argument parsing and reporting; the work is in the `observer` crate
//! and the service library.

pub mod bench;
pub mod bench_peer;
pub mod calibrate;
pub mod dashboard;
pub mod demo;
pub mod evaluate;
pub mod gain;
pub mod place;
pub mod plot;
pub mod replay;
pub mod serve;
pub mod sim;
pub mod watch;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use faer::c64;

/// A complex number as the `[re, im]` pair the JSON interfaces use.
pub fn pair(z: c64) -> [f64; 2] {
    [z.re, z.im]
}

/// Options shared by the commands that use shared memory.
#[derive(Debug, Clone, clap::Args)]
pub struct Shm {
    /// iceoryx2 prefix of a separate setup (several demos side by side, tests); the shim joins it
    /// with `SITL_SHIM_PREFIX`.
    #[arg(long, value_name = "PREFIX")]
    pub iceoryx_prefix: Option<String>,
}

/// A child process of this binary, asked to stop (SIGTERM) when dropped, however the parent
/// command ends.
pub struct Peer(pub std::process::Child);

impl Peer {
    /// Suspends it (SIGSTOP): a paused peer takes no CPU, however it waits.
    pub fn pause(&self) {
        unsafe { libc::kill(self.0.id() as i32, libc::SIGSTOP) };
    }

    /// Lets a paused peer go on (SIGCONT).
    pub fn resume(&self) {
        unsafe { libc::kill(self.0.id() as i32, libc::SIGCONT) };
    }

    /// Asks it to stop (SIGTERM, and SIGCONT should it be paused), waits for it, and returns what
    /// it printed on a piped stdout.
    pub fn stop(mut self) -> Result<String> {
        use std::io::Read;
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        self.resume();
        self.0.wait()?;
        let mut out = String::new();
        if let Some(mut stdout) = self.0.stdout.take() {
            stdout.read_to_string(&mut out)?;
        }
        Ok(out)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
            self.resume();
            let _ = self.0.wait();
        }
    }
}

/// A flag that turns true on SIGINT or SIGTERM.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("cannot install the SIGINT and SIGTERM handlers")?;
    }
    Ok(stop)
}
