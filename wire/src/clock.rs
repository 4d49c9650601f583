//! The clock that frame stamps and latencies are read from: `CLOCK_MONOTONIC`, which every process
//! on the machine shares, unlike `std::time::Instant`, whose values cannot cross a process.

/// Nanoseconds of `CLOCK_MONOTONIC` (since an arbitrary point, the same in every process).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // CLOCK_MONOTONIC cannot fail with a valid pointer
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advances_with_real_time() {
        let a = monotonic_ns();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = monotonic_ns();
        assert!(b - a >= 5_000_000 && b - a < 1_000_000_000, "{a} {b}");
    }
}
