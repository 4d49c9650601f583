//! Many vehicles through one service: `serve --instances 0-(N-1)` and one publisher process per
//! instance, as `sim_vehicle.py --count N` runs one SITL process per vehicle, all at the rate at
//! once, each instance's round trip timed by its own publisher (every answer checked to be its
//! frame's); and the service's CPU and memory, per instance.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use crate::lanes::{finish_measuring, start_measuring, start_service};
use crate::load::Report;
use crate::report::placed;
use crate::usage::{Usage, cpu_seconds, memory_mb};
use crate::{BenchError, Options, Placement};

/// Runs `options.instances` publishers against one service at once, `options.frames` frames
/// each at the rate; returns the table.
pub fn run_instances(
    exe: &Path,
    options: &Options,
    placement: Option<Placement>,
) -> Result<String, BenchError> {
    let rate = options.rate.hz();
    if rate <= 0.0 {
        return Err(BenchError::Invalid(
            "--instances needs a rate in frames per second, not `max`".to_owned(),
        ));
    }
    let (peers, prefix) = start_service(exe, options, placement)?;
    let pid = peers[0].id();
    let (cpu_before, started) = (cpu_seconds(pid)?, Instant::now());
    let rss_start_mb = memory_mb(pid, "VmRSS:")?;
    let frames = options.frames.to_string();
    let rate_text = rate.to_string();
    let sitl_side = Placement::flag(placement, true);
    let args: Vec<Vec<String>> = (0..options.instances)
        .map(|i| {
            let mut a: Vec<String> = [
                "bench-peer",
                "publisher",
                "--prefix",
                &prefix,
                "--instance",
                &i.to_string(),
                "--frames",
                &frames,
                "--rate",
                &rate_text,
            ]
            .map(str::to_owned)
            .to_vec();
            a.extend(sitl_side.iter().cloned());
            a
        })
        .collect();
    let args: Vec<Vec<&str>> = args
        .iter()
        .map(|a| a.iter().map(String::as_str).collect())
        .collect();
    let children = args
        .iter()
        .map(|a| start_measuring(exe, a))
        .collect::<Result<Vec<_>, _>>()?;
    let reports = args
        .iter()
        .zip(children)
        .map(|(a, child)| finish_measuring(a, child))
        .collect::<Result<Vec<_>, _>>()?;
    let usage = Usage {
        cpu_share: (cpu_seconds(pid)? - cpu_before) / started.elapsed().as_secs_f64(),
        rss_start_mb,
        rss_mb: memory_mb(pid, "VmRSS:")?,
        peak_rss_mb: memory_mb(pid, "VmHWM:")?,
        window_rss_mb: Vec::new(),
    };
    drop(peers);
    wire::services::remove_setup_files(&prefix);
    Ok(table(options, placement, &reports, &usage))
}

/// One row per instance, then the service's use of the machine, in all and per instance.
fn table(
    options: &Options,
    placement: Option<Placement>,
    reports: &[Report],
    usage: &Usage,
) -> String {
    let n = reports.len();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{n} instances through one `serve --instances 0-{}`, each {} frames at {} Hz from a publisher process of its own, {} extra subscriber(s) of them all, {} wait, {}:",
        n - 1,
        options.frames,
        options.rate.hz(),
        options.subscribers,
        options.wait.name(),
        placed(placement)
    );
    let _ = writeln!(
        s,
        "  {:<9} {:>9} {:>9} {:>9} {:>10} {:>6} {:>16}",
        "instance", "p50 us", "p99 us", "p99.9 us", "max us", "lost", "deadline misses"
    );
    for (i, r) in reports.iter().enumerate() {
        let m = r.total;
        let _ = writeln!(
            s,
            "  {:<9} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>6} {:>16}",
            i, m.p50_us, m.p99_us, m.p999_us, m.max_us, m.lost, m.deadline_misses
        );
    }
    let lost: u64 = reports.iter().map(|r| r.total.lost).sum();
    let worst_p99 = reports.iter().map(|r| r.total.p99_us).fold(0.0, f64::max);
    let _ = writeln!(
        s,
        "all: {lost} lost of {} frames, every answer its frame's; the worst instance's p99 {worst_p99:.1} us",
        options.frames * n as u64
    );
    let _ = writeln!(
        s,
        "service: {:.1} % of a core ({:.1} % per instance), RSS {:.1} MB at the start, {:.1} MB at the end ({:.1} MB per instance; peak {:.1} MB)",
        usage.cpu_share * 100.0,
        usage.cpu_share * 100.0 / n as f64,
        usage.rss_start_mb,
        usage.rss_mb,
        usage.rss_mb / n as f64,
        usage.peak_rss_mb
    );
    s
}
