//! One observer service per SITL instance and setup: the service claims the instance before it
//! opens its ports, so that a second one refuses to start instead of answering every frame again.
//!
//! The claim is an exclusive `flock` on a small file beside iceoryx2's own, named after the
//! setup's prefix and the instance, holding the owner's pid. The kernel releases the lock when the
//! owner exits in any way (`kill -9` included), so a crashed service never blocks its successor and
//! no clean-up is needed; the file itself stays, one per instance, and is reused.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;

/// Why the instance could not be claimed.
#[derive(Debug, thiserror::Error)]
pub enum ClaimError {
    /// Another process holds the claim.
    #[error(
        "SITL instance {instance} is already observed by process {pid} ({command}) under iceoryx2 prefix {prefix:?}: stop it, or serve another instance or prefix"
    )]
    Taken {
        /// The instance.
        instance: u32,
        /// The owner's pid, 0 if it has not written it yet.
        pid: u32,
        /// The owner's command line, as /proc shows it.
        command: String,
        /// The setup's prefix.
        prefix: String,
    },
    /// The claim's file could not be created or locked.
    #[error("cannot claim SITL instance {instance} in {}: {reason}", path.display())]
    Io {
        /// The instance.
        instance: u32,
        /// The claim's file.
        path: PathBuf,
        /// What the system said (in the message, not repeated as a source).
        reason: std::io::Error,
    },
}

/// A held claim on one instance; released when dropped or when the process ends.
#[derive(Debug)]
pub struct InstanceClaim {
    _file: File,
}

impl InstanceClaim {
    /// Claims `instance` of the setup whose iceoryx2 files live in `root` under `prefix`.
    pub(crate) fn take(root: &str, prefix: &str, instance: u32) -> Result<Self, ClaimError> {
        let path = PathBuf::from(root).join(format!("{prefix}sitl_{instance}_observer.claim"));
        let io = |reason| ClaimError::Io {
            instance,
            path: path.clone(),
            reason,
        };
        std::fs::create_dir_all(root).map_err(io)?;
        // closed to other users, as iceoryx2's own files are, whoever made the directory
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let pid = text.trim().parse().unwrap_or(0);
                return Err(ClaimError::Taken {
                    instance,
                    pid,
                    command: command_line(pid),
                    prefix: prefix.to_owned(),
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        Ok(InstanceClaim { _file: file })
    }
}

/// A process's command line, space-separated, or a note that it is not known.
fn command_line(pid: u32) -> String {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .ok()
        .filter(|bytes| !bytes.is_empty())
        .map(|bytes| {
            String::from_utf8_lossy(&bytes)
                .trim_end_matches('\0')
                .replace('\0', " ")
        })
        .unwrap_or_else(|| "command line not known".to_owned())
}
