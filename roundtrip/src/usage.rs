//! A process's CPU time and memory, from `/proc`: the service's share of a core over its rounds,
//! and its resident memory at the start, the end and every soak window.

use std::time::Duration;

use crate::BenchError;

/// The service's resource use over the timed run.
#[derive(Debug, Clone)]
pub struct Usage {
    /// Its share of a core over its rounds.
    pub cpu_share: f64,
    /// RSS as the timed run started, MB.
    pub rss_start_mb: f64,
    /// RSS at its end, MB.
    pub rss_mb: f64,
    /// Its peak RSS, MB.
    pub peak_rss_mb: f64,
    /// RSS at the end of each soak window, MB.
    pub window_rss_mb: Vec<f64>,
}

/// CPU seconds (user + system) of a process so far.
pub fn cpu_seconds(pid: u32) -> Result<f64, BenchError> {
    let bad = |reason: String| BenchError::Proc {
        pid,
        file: "stat",
        reason,
    };
    let stat =
        std::fs::read_to_string(format!("/proc/{pid}/stat")).map_err(|e| bad(e.to_string()))?;
    // the fields after the command name, which is in parentheses and may hold spaces
    let after = stat
        .rfind(')')
        .map(|i| &stat[i + 2..])
        .ok_or_else(|| bad("no command name".to_owned()))?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .ok_or_else(|| bad(format!("field {} is not a number of ticks", i + 3)))
    };
    Ok((ticks(11)? + ticks(12)?) / clock_ticks_per_second())
}

/// The kernel's clock ticks per second, the unit of `/proc/PID/stat`'s times.
fn clock_ticks_per_second() -> f64 {
    // SAFETY: sysconf takes an integer and touches no memory of ours
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if ticks > 0 { ticks as f64 } else { 100.0 }
}

/// A `VmRSS`-style line of /proc/PID/status, MB.
pub fn memory_mb(pid: u32, key: &str) -> Result<f64, BenchError> {
    let bad = |reason: String| BenchError::Proc {
        pid,
        file: "status",
        reason,
    };
    let status =
        std::fs::read_to_string(format!("/proc/{pid}/status")).map_err(|e| bad(e.to_string()))?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| bad(format!("no {key} line")))?;
    Ok(kb / 1024.0)
}

/// Reads a process's RSS once per period from a thread of its own, until finished.
pub struct RssSampler {
    stop: std::sync::mpsc::Sender<()>,
    thread: std::thread::JoinHandle<Vec<f64>>,
}

impl RssSampler {
    /// Starts sampling `pid` every `period`.
    pub fn start(pid: u32, period: Duration) -> RssSampler {
        let (stop, stopped) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let mut samples = Vec::new();
            while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = stopped.recv_timeout(period)
            {
                samples.extend(memory_mb(pid, "VmRSS:").ok());
            }
            samples
        });
        RssSampler { stop, thread }
    }

    /// The samples taken, MB.
    pub fn finish(self) -> Vec<f64> {
        let _ = self.stop.send(());
        self.thread.join().unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_has_cpu_time_and_memory() {
        let me = std::process::id();
        let spent = std::time::Instant::now();
        while spent.elapsed() < Duration::from_millis(50) {
            std::hint::spin_loop();
        }
        assert!(cpu_seconds(me).unwrap() > 0.0);
        let rss = memory_mb(me, "VmRSS:").unwrap();
        assert!(rss > 0.1 && rss < 10_000.0, "{rss}");
        assert!(matches!(
            memory_mb(me, "NoSuchKey:"),
            Err(BenchError::Proc { file: "status", .. })
        ));
    }
}
