//! What `bench` prints: the interleaved run's table of transports (each quantile's median over
//! rounds with its spread, the p50 ratios, the service's usage) or a soak's rows per window, or
//! either as one JSON line.

use std::fmt::Write as _;

use serde_json::json;

use crate::lanes::Lane;
use crate::load::{Measured, Report};
use crate::usage::Usage;
use crate::{Options, Placement, Rate, Soak};

/// The interleaved run's summary: the tables, or (with `json`) one JSON line; `frames` is how
/// many each transport timed.
pub fn summary(
    options: &Options,
    frames: u64,
    placement: Option<Placement>,
    lanes: &[Lane],
    usage: &Usage,
) -> String {
    if !options.json {
        return table(options, frames, placement, lanes, usage);
    }
    let transports: serde_json::Map<String, serde_json::Value> = lanes
        .iter()
        .map(|lane| {
            let mut v = serde_json::to_value(lane.combined()).expect("plain numbers");
            v["p50_us_spread"] = json!(lane.spread(|m| m.p50_us));
            v["p99_us_spread"] = json!(lane.spread(|m| m.p99_us));
            v["p999_us_spread"] = json!(lane.spread(|m| m.p999_us));
            v["rounds"] = json!(lane.rounds);
            (lane.name.to_owned(), v)
        })
        .collect();
    let mut v = summary_json(
        options,
        frames,
        placement,
        options.rate.hz(),
        transports,
        usage,
    );
    v["rounds"] = json!(options.rounds);
    format!("{v}\n")
}

/// The JSON line's fields that every run has (`frames`: those timed per transport).
fn summary_json(
    options: &Options,
    frames: u64,
    placement: Option<Placement>,
    rate: f64,
    transports: serde_json::Map<String, serde_json::Value>,
    usage: &Usage,
) -> serde_json::Value {
    let rate_hz = if rate > 0.0 {
        json!(rate)
    } else {
        json!("max")
    };
    json!({
        "rate_hz": rate_hz,
        "frames": frames,
        "subscribers": options.subscribers,
        "wait": options.wait.name(),
        "cpus": placement.map(|p| json!({"sitl": p.sitl, "service": p.service})),
        "transports": transports,
        "service": {
            "cpu_share": usage.cpu_share,
            "rss_mb": usage.rss_mb,
            "peak_rss_mb": usage.peak_rss_mb,
            "rss_start_mb": usage.rss_start_mb,
        },
    })
}

/// A soak's summary: a row per window and the whole run's, or (with `json`) one JSON line.
pub fn soak_report(
    options: &Options,
    soak: Soak,
    frames: u64,
    placement: Option<Placement>,
    shm: &Report,
    usage: &Usage,
) -> String {
    let rate = options.rate.hz();
    let duration = soak.duration;
    let rows: Vec<(f64, &Measured, Option<f64>)> = shm
        .windows
        .iter()
        .enumerate()
        .map(|(i, m)| {
            (
                i as f64 * soak.window,
                m,
                usage.window_rss_mb.get(i).copied(),
            )
        })
        .collect();
    if options.json {
        let mut out = summary_json(
            options,
            frames,
            placement,
            rate,
            [(
                "shm".to_owned(),
                serde_json::to_value(shm.total).expect("plain numbers"),
            )]
            .into_iter()
            .collect(),
            usage,
        );
        out["duration_s"] = json!(duration.as_secs_f64());
        out["windows"] = rows
            .iter()
            .map(|(start_s, m, rss)| {
                let mut w = serde_json::to_value(m).expect("plain numbers");
                w["start_s"] = json!(start_s);
                w["rss_mb"] = json!(rss);
                w
            })
            .collect();
        return format!("{out}\n");
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "soak: {frames} frames at {rate} Hz ({:.0} s), {} extra subscriber(s), {} wait, {}:",
        duration.as_secs_f64(),
        options.subscribers,
        options.wait.name(),
        placed(placement)
    );
    let _ = writeln!(
        s,
        "  {:<14} {:>9} {:>9} {:>9} {:>10} {:>6} {:>16} {:>15}",
        "from s",
        "p50 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "lost",
        "deadline misses",
        "service RSS MB"
    );
    let total = ("all".to_owned(), &shm.total, Some(usage.rss_mb));
    for (from, m, rss) in rows
        .iter()
        .map(|(start_s, m, rss)| (format!("{start_s:.0}"), *m, *rss))
        .chain(std::iter::once(total))
    {
        let rss = rss.map_or("-".to_owned(), |r| format!("{r:.1}"));
        let _ = writeln!(
            s,
            "  {:<14} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>6} {:>16} {:>15}",
            from, m.p50_us, m.p99_us, m.p999_us, m.max_us, m.lost, m.deadline_misses, rss
        );
    }
    let _ = writeln!(
        s,
        "service: {:.1} % of a core, RSS {:.1} MB at the start, {:.1} MB at the end (peak {:.1} MB)",
        usage.cpu_share * 100.0,
        usage.rss_start_mb,
        usage.rss_mb,
        usage.peak_rss_mb
    );
    s
}

/// Where the two sides ran, in words.
pub(crate) fn placed(placement: Option<Placement>) -> String {
    placement.map_or("placed by the kernel".to_owned(), |p| {
        format!(
            "SITL side on CPU {}, service side on CPU {}",
            p.sitl, p.service
        )
    })
}

fn table(
    options: &Options,
    frames: u64,
    placement: Option<Placement>,
    lanes: &[Lane],
    usage: &Usage,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "round trip of {frames} frames at {} Hz in {} interleaved rounds, {} extra subscriber(s), {} wait, {}:",
        rate_name(options.rate),
        options.rounds,
        options.subscribers,
        options.wait.name(),
        placed(placement)
    );
    let _ = writeln!(
        s,
        "  {:<13} {:>19} {:>19} {:>19} {:>10} {:>6} {:>16}",
        "transport", "p50 us", "p99 us", "p99.9 us", "max us", "lost", "deadline misses"
    );
    let _ = writeln!(
        s,
        "  {:<13} {:>19} {:>19} {:>19}",
        "", "median [spread]", "median [spread]", "median [spread]"
    );
    let cell = |m: f64, [lo, hi]: [f64; 2]| format!("{m:.1} [{lo:.1}-{hi:.1}]");
    for lane in lanes {
        let m = lane.combined();
        let _ = writeln!(
            s,
            "  {:<13} {:>19} {:>19} {:>19} {:>10.1} {:>6} {:>16}",
            lane.name,
            cell(m.p50_us, lane.spread(|m| m.p50_us)),
            cell(m.p99_us, lane.spread(|m| m.p99_us)),
            cell(m.p999_us, lane.spread(|m| m.p999_us)),
            m.max_us,
            m.lost,
            m.deadline_misses
        );
    }
    let p50 = |name: &str| {
        lanes
            .iter()
            .find(|l| l.name == name)
            .map_or(f64::NAN, |l| l.combined().p50_us)
    };
    let shm = p50("shm");
    let _ = writeln!(
        s,
        "p50 ratios: UDP blocking / shm {:.2}x, UDP spinning / shm {:.2}x, shm / raw iceoryx2 {:.2}x, shm / floor {:.2}x",
        p50("udp") / shm,
        p50("udp_spin") / shm,
        shm / p50("iceoryx2_raw"),
        shm / p50("floor")
    );
    let _ = writeln!(
        s,
        "service: {:.1} % of a core over its rounds, RSS {:.1} MB (peak {:.1} MB)",
        usage.cpu_share * 100.0,
        usage.rss_mb,
        usage.peak_rss_mb
    );
    s
}

/// The rate as the flag said it: a number, or `max`.
fn rate_name(rate: Rate) -> String {
    match rate {
        Rate::Hz(hz) => hz.to_string(),
        Rate::Max => "max".to_owned(),
    }
}
