//! How the kernel schedules the frame loop's thread: which CPUs it runs on, and how precisely its
//! timed sleeps wake. On a machine with few cores the kernel may put SITL and the service on the
//! same one, where each waits for the other to give it up; pinning them apart (`taskset -c 0` for
//! SITL, `service.cpus = [1]`) keeps the round trip on two running cores. The C library calls are
//! all here, behind safe functions.

use std::io;

/// Why a thread cannot be pinned.
#[derive(Debug, thiserror::Error)]
pub enum CpuError {
    /// A CPU outside the set this process may use.
    #[error("CPU {cpu} is not available (this process may use {allowed})")]
    Unavailable {
        /// The CPU asked for.
        cpu: usize,
        /// The CPUs allowed, as a list.
        allowed: String,
    },
    /// The kernel refused (its reason in the message, not repeated as a source).
    #[error("cannot set the CPU affinity: {0}")]
    Affinity(io::Error),
}

/// An empty CPU set.
fn empty_set() -> libc::cpu_set_t {
    // SAFETY: cpu_set_t is a plain bit array, for which all zeros is the empty set
    unsafe { std::mem::zeroed::<libc::cpu_set_t>() }
}

/// The CPUs this thread may run on, in increasing order.
pub fn allowed() -> Result<Vec<usize>, CpuError> {
    let mut set = empty_set();
    let size = std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: `set` is a valid cpu_set_t of `size` bytes, writable for the call
    if unsafe { libc::sched_getaffinity(0, size, &mut set) } != 0 {
        return Err(CpuError::Affinity(io::Error::last_os_error()));
    }
    Ok((0..libc::CPU_SETSIZE as usize)
        // SAFETY: `cpu` is below CPU_SETSIZE, inside the set's bits
        .filter(|&cpu| unsafe { libc::CPU_ISSET(cpu, &set) })
        .collect())
}

/// Restricts the calling thread (and the threads it starts afterwards) to `cpus`; an empty list
/// leaves it where it is.
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), CpuError> {
    if cpus.is_empty() {
        return Ok(());
    }
    let allowed = allowed()?;
    let mut set = empty_set();
    for &cpu in cpus {
        if !allowed.contains(&cpu) {
            return Err(CpuError::Unavailable {
                cpu,
                allowed: list(&allowed),
            });
        }
        // SAFETY: `cpu` is one the kernel allows, so below CPU_SETSIZE, inside the set's bits
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    let size = std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: `set` is a valid cpu_set_t of `size` bytes, read by the call
    if unsafe { libc::sched_setaffinity(0, size, &set) } != 0 {
        return Err(CpuError::Affinity(io::Error::last_os_error()));
    }
    Ok(())
}

/// The CPU the calling thread runs on now, if the kernel tells.
pub fn current() -> Option<u32> {
    wire::sys::current_cpu()
}

/// Asks the kernel to wake this thread's timed sleeps without its default slack of 50 us, which
/// the hybrid strategy would otherwise have to spin through. Harmless where it is not granted.
pub fn precise_timers() {
    // SAFETY: PR_SET_TIMERSLACK takes the slack by value (1 ns, the least); no memory is involved
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1u64, 0u64, 0u64, 0u64) };
}

/// CPUs as `taskset` writes them: `0,2,5`.
pub fn list(cpus: &[usize]) -> String {
    cpus.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pinned_thread_runs_only_where_it_was_pinned() {
        let cpus = allowed().unwrap();
        let last = *cpus.last().unwrap();
        std::thread::spawn(move || {
            pin_current_thread(&[last]).unwrap();
            assert_eq!(allowed().unwrap(), vec![last]);
            for _ in 0..100 {
                assert_eq!(current(), Some(last as u32));
                std::thread::yield_now();
            }
        })
        .join()
        .unwrap();
        // the calling thread was not moved
        assert_eq!(allowed().unwrap(), cpus);
    }

    #[test]
    fn an_unavailable_cpu_is_refused_with_the_allowed_ones() {
        let cpus = allowed().unwrap();
        let missing = libc::CPU_SETSIZE as usize - 1;
        assert!(!cpus.contains(&missing));
        let e = pin_current_thread(&[missing]).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "CPU {missing} is not available (this process may use {})",
                list(&cpus)
            )
        );
        assert_eq!(allowed().unwrap(), cpus, "nothing changed");
    }
}
