//! Child processes of the `sitl-observer` binary, as `demo` and `bench` run them: a service, its
//! subscribers, a benchmark's answering side. A [`Peer`] is asked to stop (SIGTERM) when dropped,
//! however its parent's command ends, so that no child outlives a failed run.

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command};

/// Why a peer could not be started, waited for or stopped.
#[derive(Debug, thiserror::Error)]
pub enum PeerError {
    /// The program could not be started.
    #[error("cannot start {command}")]
    Start {
        /// The command line.
        command: String,
        /// What the system said.
        source: std::io::Error,
    },
    /// The peer's stream ended before it said what it was waited for.
    #[error("{command} stopped before it said `{needle}`")]
    Ended {
        /// The command line.
        command: String,
        /// What it was to say.
        needle: String,
    },
    /// Waiting for the peer, or reading what it printed, failed.
    #[error("cannot collect {command}")]
    Collect {
        /// The command line.
        command: String,
        /// What the system said.
        source: std::io::Error,
    },
}

/// A child process, stopped when dropped.
#[derive(Debug)]
pub struct Peer {
    child: Child,
    command: String,
}

impl Peer {
    /// Starts `command` (its standard streams set up by the caller).
    pub fn start(command: &mut Command) -> Result<Peer, PeerError> {
        let shown = std::iter::once(command.get_program())
            .chain(command.get_args())
            .map(|a| a.to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join(" ");
        let child = command.spawn().map_err(|source| PeerError::Start {
            command: shown.clone(),
            source,
        })?;
        Ok(Peer {
            child,
            command: shown,
        })
    }

    /// Its process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Reads its piped standard error until a line contains `needle`, and returns that line;
    /// the rest is drained on a thread of its own, so that the peer never blocks on a full pipe.
    pub fn wait_for_log(&mut self, needle: &str) -> Result<String, PeerError> {
        let stream = self.child.stderr.take();
        self.wait_for(stream, needle)
    }

    /// As [`Peer::wait_for_log`], on its piped standard output.
    pub fn wait_for_output(&mut self, needle: &str) -> Result<String, PeerError> {
        let stream = self.child.stdout.take();
        self.wait_for(stream, needle)
    }

    fn wait_for(
        &self,
        stream: Option<impl Read + Send + 'static>,
        needle: &str,
    ) -> Result<String, PeerError> {
        let ended = || PeerError::Ended {
            command: self.command.clone(),
            needle: needle.to_owned(),
        };
        let mut lines = BufReader::new(stream.ok_or_else(ended)?).lines();
        let line = loop {
            match lines.next() {
                Some(Ok(line)) if line.contains(needle) => break line,
                Some(Ok(_)) => {}
                _ => return Err(ended()),
            }
        };
        std::thread::spawn(move || lines.for_each(drop));
        Ok(line)
    }

    /// Suspends it (SIGSTOP): a paused peer takes no CPU, however it waits.
    pub fn pause(&self) {
        signal(self.child.id(), libc::SIGSTOP);
    }

    /// Lets a paused peer go on (SIGCONT).
    pub fn resume(&self) {
        signal(self.child.id(), libc::SIGCONT);
    }

    /// Asks it to stop (SIGTERM, and SIGCONT should it be paused), waits for it, and returns what
    /// it printed on a piped standard output.
    pub fn stop(mut self) -> Result<String, PeerError> {
        let collect = |source| PeerError::Collect {
            command: self.command.clone(),
            source,
        };
        self.terminate();
        self.child.wait().map_err(collect)?;
        let mut out = String::new();
        if let Some(mut stdout) = self.child.stdout.take() {
            stdout.read_to_string(&mut out).map_err(collect)?;
        }
        Ok(out)
    }

    fn terminate(&self) {
        signal(self.child.id(), libc::SIGTERM);
        self.resume();
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.terminate();
            let _ = self.child.wait();
        }
    }
}

/// Sends `sig` to process `pid` (best effort: a peer that has gone needs no signal).
fn signal(pid: u32, sig: i32) {
    let Ok(pid) = i32::try_from(pid) else {
        return;
    };
    // SAFETY: kill reads no memory; `pid` is our child, unreaped, so no other process's id
    unsafe { libc::kill(pid, sig) };
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Stdio;

    #[test]
    fn a_peer_is_waited_for_paused_and_stopped_with_its_output() {
        let mut command = Command::new("sh");
        command
            .args([
                "-c",
                "echo out; echo starting >&2; echo ready >&2; exec sleep 30",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut peer = Peer::start(&mut command).unwrap();
        assert_eq!(peer.wait_for_log("ready").unwrap(), "ready");
        peer.pause();
        let state = || {
            std::fs::read_to_string(format!("/proc/{}/stat", peer.id()))
                .unwrap()
                .rsplit(')')
                .next()
                .unwrap()
                .split_whitespace()
                .next()
                .unwrap()
                .to_owned()
        };
        let started = std::time::Instant::now();
        while state() != "T" && started.elapsed().as_secs() < 5 {
            std::thread::yield_now();
        }
        assert_eq!(state(), "T", "paused");
        peer.resume();
        assert_eq!(peer.stop().unwrap(), "out\n");
    }

    #[test]
    fn a_peer_that_ends_before_it_is_ready_is_an_error_and_a_bad_program_too() {
        let mut command = Command::new("sh");
        command.args(["-c", "echo bye >&2"]).stderr(Stdio::piped());
        let mut peer = Peer::start(&mut command).unwrap();
        let e = peer.wait_for_log("ready").unwrap_err().to_string();
        assert_eq!(e, "sh -c echo bye >&2 stopped before it said `ready`");
        let e = Peer::start(&mut Command::new("/nonexistent/program")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("cannot start /nonexistent/program")
        );
    }
}
