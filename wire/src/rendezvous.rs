//! Who sleeps on an event, in a few words of shared memory per SITL instance, so that a publisher
//! wakes its peer with a system call only when the peer is asleep (as futex-based locks do).
//!
//! An iceoryx2 notification is a datagram on a socket: a system call for the notifier, and another
//! for the listener that collects it, on every frame and every residual. A side that polls needs
//! neither. So each side counts itself in the segment before it sleeps on an event, looks for
//! data once more, and only then sleeps; a publisher sends its sample, then notifies only if a
//! sleeper is counted. With a sequentially consistent fence on each side between its own write
//! and its read of the other's (the Dekker pattern), either the sleeper sees the sample in its
//! second look or the publisher sees the sleeper: a wake-up is never lost.
//!
//! The segment is `/dev/shm/<iceoryx2 prefix>sitl_<N>.rendezvous1` (mode 0600), created by the
//! first side to open it, all zeros at first. It holds:
//! - whether an observer service that counts its sleeps serves the instance (a shim notifies every
//!   frame otherwise, as for a service of an earlier version), and whether it busy-polls for
//!   frames, in which case a shim busy-polls for its answer too: the hard real-time mode, where
//!   neither side ever waits for a wake-up;
//! - how many service threads sleep on `frames/ready`, and how many subscribers on
//!   `residuals/ready`;
//! - the CPU the service last ran on, so that a shim that spins for its answer yields the core
//!   only when the service needs that same core.
//!
//! A process that dies while counted leaves its count raised: its peer then notifies needlessly,
//! never too little. A service that dies leaves its mark until the next one takes it over; a shim
//! busy-polls for an answer only after a publish that a service received, so a dead service's
//! mark never makes a shim spin for nothing. (A service of an earlier version started after a
//! crashed one of this version would not be notified: it finds its frames at its 50 ms polls.)

use std::fs::OpenOptions;
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering, fence};
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::ipc;

use crate::error::TransportError;

/// A counter alone on its cache line, so that one side's writes do not slow the other's reads of
/// its neighbours.
#[repr(C, align(64))]
struct Line<T>(T);

/// The service's mark.
#[repr(C)]
struct Service {
    /// The pid of the service that counts its sleeps, 0 when none does.
    pid: AtomicU64,
    /// Non-zero while that service busy-polls for frames (`serve --wait spin`).
    spins: AtomicU32,
}

/// The segment's layout (version 1, in the file name).
#[repr(C)]
struct Shared {
    service: Line<Service>,
    /// Service threads asleep on `frames/ready`.
    frame_sleepers: Line<AtomicU32>,
    /// Subscribers asleep on `residuals/ready`.
    residual_sleepers: Line<AtomicU32>,
    /// The CPU the service ran on at its latest frame, plus one (0: not known).
    service_cpu: Line<AtomicU32>,
}

/// One process's mapping of an instance's segment.
#[derive(Debug)]
pub struct Rendezvous {
    shared: NonNull<Shared>,
}

// SAFETY: the mapping holds atomics only, which any thread may read and write, and it stays
// mapped for the value's whole life (unmapped in `drop`)
unsafe impl Send for Rendezvous {}
// SAFETY: as for Send: every access through `&Rendezvous` is an atomic operation
unsafe impl Sync for Rendezvous {}

impl Rendezvous {
    /// Opens (creating it if need be) the segment of `instance` in the setup named `prefix`.
    pub fn open(prefix: &str, instance: u32) -> Result<Rendezvous, TransportError> {
        let path = format!("/dev/shm/{prefix}sitl_{instance}.rendezvous1");
        let failed = |e: std::io::Error| TransportError::Service {
            service: path.clone(),
            reason: e.to_string(),
        };
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .map_err(failed)?;
        let size = std::mem::size_of::<Shared>();
        if file.metadata().map_err(failed)?.len() < size as u64 {
            // extends with zeros; a second opener's call changes nothing
            file.set_len(size as u64).map_err(failed)?;
        }
        // SAFETY: a fresh shared mapping of `size` bytes of a file at least that long, opened read
        // and write; no Rust reference points into the region yet
        let map = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                size,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if map == libc::MAP_FAILED {
            return Err(failed(std::io::Error::last_os_error()));
        }
        Ok(Rendezvous {
            shared: NonNull::new(map.cast()).expect("mmap returned no address"),
        })
    }

    fn shared(&self) -> &Shared {
        // SAFETY: `shared` is the start of a live mapping of `size_of::<Shared>()` bytes, page
        // aligned (so aligned for `Shared`), zeroed or written by peers only through atomics: all
        // zeros and every bit pattern a peer writes are valid values of its atomics
        unsafe { self.shared.as_ref() }
    }

    /// Marks the instance as served by this process, a service that counts its sleeps and
    /// busy-polls for frames if `spins`, until the returned guard (which holds this mapping and
    /// is used as it) is dropped.
    pub fn serve(self, spins: bool) -> Serving {
        let pid = u64::from(std::process::id());
        let service = &self.shared().service.0;
        service.spins.store(u32::from(spins), Ordering::SeqCst);
        service.pid.store(pid, Ordering::SeqCst);
        Serving {
            rendezvous: self,
            pid,
        }
    }

    /// Whether a service busy-polls for frames: its answer comes without a wake-up, so a waiter
    /// for it should busy-poll too.
    pub fn service_spins(&self) -> bool {
        let service = &self.shared().service.0;
        service.pid.load(Ordering::Relaxed) != 0 && service.spins.load(Ordering::Relaxed) != 0
    }

    /// Records the CPU the service runs on (`None`: not known).
    pub fn set_service_cpu(&self, cpu: Option<u32>) {
        let value = cpu.map_or(0, |c| c.saturating_add(1));
        let slot = &self.shared().service_cpu.0;
        if slot.load(Ordering::Relaxed) != value {
            slot.store(value, Ordering::Relaxed);
        }
    }

    /// The CPU the service ran on at its latest frame, if known.
    pub fn service_cpu(&self) -> Option<u32> {
        self.shared()
            .service_cpu
            .0
            .load(Ordering::Relaxed)
            .checked_sub(1)
    }

    /// After a frame is sent: wakes the service if it may be asleep (or does not count its sleeps).
    pub fn wake_service(&self, frames_ready: &Notifier<ipc::Service>) {
        fence(Ordering::SeqCst);
        let shared = self.shared();
        if shared.service.0.pid.load(Ordering::Relaxed) == 0
            || shared.frame_sleepers.0.load(Ordering::Relaxed) > 0
        {
            // a failed wake-up costs the waiter only its own timeout
            let _ = frames_ready.notify();
        }
    }

    /// After a residual is sent: wakes its subscribers if one may be asleep, or always when
    /// `always` (the frame came from a shim that does not count its sleeps).
    pub fn wake_subscribers(&self, residuals_ready: &Notifier<ipc::Service>, always: bool) {
        fence(Ordering::SeqCst);
        if always || self.shared().residual_sleepers.0.load(Ordering::Relaxed) > 0 {
            let _ = residuals_ready.notify();
        }
    }

    /// Sleeps on the event of `sleeper` (`frames/ready` for the service, `residuals/ready` for a
    /// subscriber) for at most `timeout`, counted, unless `ready` (asked once more after
    /// counting) says data is there.
    pub fn sleep(
        &self,
        sleeper: Sleeper,
        listener: &Listener<ipc::Service>,
        timeout: Duration,
        ready: impl FnOnce() -> Result<bool, TransportError>,
    ) -> Result<(), TransportError> {
        let sleepers = match sleeper {
            Sleeper::Service => &self.shared().frame_sleepers.0,
            Sleeper::Subscriber => &self.shared().residual_sleepers.0,
        };
        sleepers.fetch_add(1, Ordering::SeqCst);
        fence(Ordering::SeqCst);
        let slept = match ready() {
            Ok(true) => Ok(()),
            Ok(false) => sleep_on(listener, timeout),
            Err(e) => Err(e),
        };
        sleepers.fetch_sub(1, Ordering::SeqCst);
        slept
    }
}

/// Sleeps on an event until a notification or `timeout`; a signal ends the sleep early, as a
/// notification would. iceoryx2 gives the timeout to the event's socket in whole microseconds,
/// where zero means "forever": a timeout under 1 us therefore only looks for a notification.
pub fn sleep_on(
    listener: &Listener<ipc::Service>,
    timeout: std::time::Duration,
) -> Result<(), TransportError> {
    let woken = if timeout < std::time::Duration::from_micros(1) {
        listener.try_wait(|_| {})
    } else {
        listener.timed_wait(|_| {}, timeout)
    };
    match woken {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(TransportError::Wait(format!("{e:?}"))),
    }
}

/// Who sleeps: which event, and which count it is counted in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sleeper {
    /// The service, for frames.
    Service,
    /// A subscriber of residuals (a shim, `watch`), for residuals.
    Subscriber,
}

impl Drop for Rendezvous {
    fn drop(&mut self) {
        // SAFETY: the mapping `open` made, of that size; no reference into it outlives `self`
        unsafe { libc::munmap(self.shared.as_ptr().cast(), std::mem::size_of::<Shared>()) };
    }
}

/// The mark of [`Rendezvous::serve`], holding the rendezvous it marked (it derefs to it);
/// dropping it clears the mark if it is still this process's.
#[derive(Debug)]
pub struct Serving {
    rendezvous: Rendezvous,
    pid: u64,
}

impl std::ops::Deref for Serving {
    type Target = Rendezvous;

    fn deref(&self) -> &Rendezvous {
        &self.rendezvous
    }
}

impl Drop for Serving {
    fn drop(&mut self) {
        let _ = self.rendezvous.shared().service.0.pid.compare_exchange(
            self.pid,
            0,
            Ordering::SeqCst,
            Ordering::Relaxed,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Transport;
    use std::time::Instant;

    /// A setup of its own, removed when the test ends.
    struct Setup(String);

    impl Drop for Setup {
        fn drop(&mut self) {
            crate::services::remove_setup_files(&self.0);
        }
    }

    fn pending(listener: &Listener<ipc::Service>) -> usize {
        let mut count = 0;
        listener.try_wait(|_| count += 1).unwrap();
        count
    }

    #[test]
    fn a_publisher_notifies_only_a_counted_sleeper_and_always_without_a_counting_service() {
        let setup = Setup(format!("rdv{}a_", std::process::id()));
        let t = Transport::new(Some(&setup.0)).unwrap();
        let (a, b) = (t.rendezvous(7).unwrap(), t.rendezvous(7).unwrap());
        let listener = t.listener("sitl/7/frames/ready").unwrap();
        let notifier = t.notifier("sitl/7/frames/ready").unwrap();
        // no service counts its sleeps: every frame is notified
        a.wake_service(&notifier);
        assert_eq!(pending(&listener), 1);
        {
            let b = b.serve(true);
            assert!(a.service_spins());
            a.wake_service(&notifier);
            assert_eq!(pending(&listener), 0, "nobody sleeps: no notification");
            // a sleeper that finds data at its second look does not sleep
            let started = Instant::now();
            b.sleep(Sleeper::Service, &listener, Duration::from_secs(5), || {
                Ok(true)
            })
            .unwrap();
            assert!(started.elapsed() < Duration::from_secs(1));
        }
        // the mark is gone with its guard
        assert!(!a.service_spins());
        a.wake_service(&notifier);
        assert_eq!(pending(&listener), 1);
        // the residual side: `always` for a shim that does not count
        let r_listener = t.listener("sitl/7/residuals/ready").unwrap();
        let r_notifier = t.notifier("sitl/7/residuals/ready").unwrap();
        a.wake_subscribers(&r_notifier, false);
        assert_eq!(pending(&r_listener), 0);
        a.wake_subscribers(&r_notifier, true);
        assert_eq!(pending(&r_listener), 1);
        let b = t.rendezvous(7).unwrap();
        a.set_service_cpu(Some(3));
        assert_eq!(b.service_cpu(), Some(3));
        a.set_service_cpu(None);
        assert_eq!(b.service_cpu(), None);
    }

    #[test]
    fn a_counted_sleeper_is_woken_by_the_publisher_at_once() {
        let setup = Setup(format!("rdv{}b_", std::process::id()));
        let prefix = setup.0.clone();
        let (asleep_tx, asleep) = std::sync::mpsc::channel();
        let sleeper = std::thread::spawn(move || {
            let t = Transport::new(Some(&prefix)).unwrap();
            let r = t.rendezvous(0).unwrap().serve(false);
            let listener = t.listener("sitl/0/frames/ready").unwrap();
            asleep_tx.send(()).unwrap();
            let started = Instant::now();
            r.sleep(Sleeper::Service, &listener, Duration::from_secs(10), || {
                Ok(false)
            })
            .unwrap();
            started.elapsed()
        });
        let t = Transport::new(Some(&setup.0)).unwrap();
        let r = t.rendezvous(0).unwrap();
        let notifier = t.notifier("sitl/0/frames/ready").unwrap();
        asleep.recv().unwrap();
        // until the sleeper is counted, a wake-up would be skipped: wait for the count
        while r.shared().frame_sleepers.0.load(Ordering::SeqCst) == 0 {
            std::thread::yield_now();
        }
        r.wake_service(&notifier);
        let slept = sleeper.join().unwrap();
        assert!(slept < Duration::from_secs(5), "woken after {slept:?}");
        assert_eq!(r.shared().frame_sleepers.0.load(Ordering::SeqCst), 0);
    }
}
