//! Leaving a setup as it was found. iceoryx2 removes a node's files when the node goes, but keeps
//! a setup's global management segment (`<prefix><hash>_node.<version>.global_mgmt` in /dev/shm)
//! for whoever comes next, and this crate's own files (each instance's rendezvous segment and
//! observer claim) stay too: every `serve --iceoryx-prefix P` left three files behind, every
//! `bench` run a few more. So the last process of a setup to leave removes them ([`LastOut`]).
//!
//! "Last" is decided under an exclusive `flock` on iceoryx2's root directory (`/tmp/iceoryx2`),
//! which node creation, the rendezvous's opening and the claim's taking also hold
//! ([`SetupLock`]): a process joining the setup either has its node listed before the leaver
//! looks, or creates the files afresh after they are gone. A node that died (`kill -9`) is not
//! counted: its own files are for the next process's cleanup (`Transport::clean_up_dead_peers`).

use std::fs::File;

use iceoryx2::prelude::*;

use crate::error::TransportError;
use crate::services::{remove_setup_files_named, setup_config};

/// An exclusive lock on a setup's root directory, released when dropped. Not taken (none) when
/// the directory cannot be opened: the files are then removed as before it, at the caller's risk.
pub(crate) struct SetupLock(Option<File>);

impl SetupLock {
    /// Waits for the lock of `config`'s root directory.
    pub(crate) fn take(config: &Config) -> SetupLock {
        let root = config.global.root_path().to_string();
        let _ = std::fs::create_dir_all(&root);
        let file = File::open(&root).ok().filter(|f| f.lock().is_ok());
        SetupLock(file)
    }
}

impl Drop for SetupLock {
    fn drop(&mut self) {
        if let Some(file) = &self.0 {
            let _ = file.unlock();
        }
    }
}

/// Removes a setup's remaining files when dropped, if no other process is in the setup by then.
/// Make it before the process's first port of the setup, so that it is dropped after the last.
#[derive(Debug)]
pub struct LastOut {
    config: Config,
}

impl LastOut {
    /// The departure from the setup under `prefix` (iceoryx2's default without one).
    pub fn new(prefix: Option<&str>) -> Result<LastOut, TransportError> {
        let config = setup_config(prefix, Config::global_config().global.creation_timeout)?;
        Ok(LastOut { config })
    }

    /// Removes the setup's remaining files if no node of it is alive (this process's own are
    /// gone by now); how many it removed.
    pub fn leave(&self) -> usize {
        let _lock = SetupLock::take(&self.config);
        let mut alive = false;
        let listed = Node::<ipc::Service>::list(&self.config, |state| {
            if matches!(state, NodeState::Dead(_)) {
                CallbackProgression::Continue
            } else {
                alive = true;
                CallbackProgression::Stop
            }
        });
        if listed.is_err() || alive {
            return 0;
        }
        let global = &self.config.global;
        remove_setup_files_named(&global.prefix.to_string(), &global.root_path().to_string())
    }
}

impl Drop for LastOut {
    fn drop(&mut self) {
        self.leave();
    }
}
