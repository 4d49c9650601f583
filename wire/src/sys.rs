//! The few C library calls the wire needs, each behind a safe function: the clock that frame
//! stamps and latencies are read from, the CPU a thread runs on, random bytes, and the user.

/// Nanoseconds of `CLOCK_MONOTONIC` (since an arbitrary point, the same in every process on the
/// machine, unlike `std::time::Instant`, whose values cannot cross a process).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC cannot fail with one
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The CPU the calling thread runs on now, if the kernel tells (without a system call where the
/// kernel offers it in the vDSO).
pub fn current_cpu() -> Option<u32> {
    // SAFETY: sched_getcpu takes no argument and touches no memory of ours
    u32::try_from(unsafe { libc::sched_getcpu() }).ok()
}

/// Fills `bytes` from the kernel's random generator; false if it could not fill them all.
pub fn fill_random(bytes: &mut [u8]) -> bool {
    // without flags getrandom blocks only before the kernel's pool is first seeded, at boot
    // SAFETY: the pointer and length describe `bytes`, writable for the whole call
    let filled = unsafe { libc::getrandom(bytes.as_mut_ptr().cast(), bytes.len(), 0) };
    usize::try_from(filled).is_ok_and(|n| n == bytes.len())
}

/// The effective user id of this process.
pub fn effective_uid() -> u32 {
    // SAFETY: geteuid takes no argument, touches no memory and cannot fail
    unsafe { libc::geteuid() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_advances_with_real_time() {
        let a = monotonic_ns();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = monotonic_ns();
        assert!(b - a >= 5_000_000 && b - a < 1_000_000_000, "{a} {b}");
    }

    #[test]
    fn the_kernel_answers() {
        let cpus = std::thread::available_parallelism().unwrap().get() as u32;
        assert!(current_cpu().is_some_and(|c| c < cpus.max(1024)));
        let mut bytes = [0u8; 32];
        assert!(fill_random(&mut bytes));
        assert!(bytes.iter().any(|&b| b != 0));
        assert_eq!(
            effective_uid(),
            std::fs::metadata("/proc/self").map_or(0, |m| {
                use std::os::unix::fs::MetadataExt;
                m.uid()
            })
        );
    }
}
