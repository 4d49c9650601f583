//! How each way of waiting (`serve --wait`) meets real ArduPilot SITL's timing: the shim-built
//! ArduCopter flown in real time (`--speedup 1`) against the built-in physics, a take-off, one
//! square and a landing per flight, the wait modes in interleaved rounds; each flight's deadline
//! misses, latency and learnt pace, as `serve` reports them, printed as one line each and, at the
//! end, a Markdown table of the rounds.
//!
//! ```sh
//! cargo build --release -p sitl-observer
//! cargo run --release -p system-tests --example sitl_timing -- [ROUNDS] [MODES] > timing.md
//! ```
//!
//! `ROUNDS` defaults to 2, `MODES` (comma-separated) to `spin,block,hybrid`. Each flight takes
//! about 100 s of wall time. Run it alone: anything else on two cores moves the tails.

use serde_json::json;
use service::wait::WaitStrategy;
use system_tests::ardupilot::{Ardupilot, Flight};
use system_tests::{Setup, count};

/// The report's line that starts with `key: `, without it.
fn line<'a>(report: &'a str, key: &str) -> &'a str {
    report
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{key}: ")))
        .unwrap_or("?")
}

fn main() {
    let mut args = std::env::args().skip(1);
    let rounds: usize = args
        .next()
        .map_or(2, |r| r.parse().expect("ROUNDS: a number"));
    let modes: Vec<WaitStrategy> = args.next().map_or_else(
        || WaitStrategy::ALL.to_vec(),
        |m| {
            m.split(',')
                .map(|w| w.parse().unwrap_or_else(|e| panic!("MODES: {e}")))
                .collect()
        },
    );
    let ardupilot = Ardupilot::prepare();
    let mut rows = Vec::new();
    for round in 1..=rounds {
        for mode in &modes {
            let setup = Setup::new(&format!("timing-{}", mode.name()));
            let flight = Flight {
                with_shim: true,
                config: None,
                plan: json!({
                    "altitude": 10,
                    "waypoints": [[15, 0, 0], [15, 15, 90], [0, 15, 180], [0, 0, 270]],
                    "hold_s": 2,
                }),
                record: None,
                speedup: 1,
                wait: *mode,
            };
            let flown = ardupilot.fly(&setup, &flight);
            let (frames, misses) = (
                count(&flown.report, "frames"),
                count(&flown.report, "deadline misses"),
            );
            let pace = flown
                .report
                .lines()
                .find_map(|l| l.split_once("computed, ").map(|(_, pace)| pace.to_owned()))
                .unwrap_or_default();
            let row = format!(
                "| {round} | {} | {frames} | {misses} ({:.3} %) | {} | {} | {pace} |",
                mode.name(),
                100.0 * misses as f64 / frames.max(1) as f64,
                line(&flown.report, "latency"),
                line(&flown.report, "lost"),
            );
            eprintln!("{row}");
            rows.push(row);
        }
    }
    println!("| round | --wait | frames | deadline misses | latency | lost | pace learnt |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for row in rows {
        println!("{row}");
    }
}
