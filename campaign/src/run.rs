//! Flying a campaign's flights on every core.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::flights::FlightSpec;
use crate::score::FlightOutcome;

/// Flies `specs` with `fly` on `threads` threads (0: every core), in any order, calling
/// `progress` with the count flown after each; the outcomes in `specs` order, or the first error.
pub fn fly_all<E: Send>(
    specs: &[FlightSpec],
    threads: usize,
    fly: impl Fn(&FlightSpec) -> Result<FlightOutcome, E> + Sync,
    progress: impl Fn(usize) + Sync,
) -> Result<Vec<FlightOutcome>, E> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<FlightOutcome, E>>>> =
        Mutex::new((0..specs.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.min(specs.len()).max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(spec) = specs.get(i) else { break };
                    let outcome = fly(spec);
                    results.lock().expect("no thread panics holding it")[i] = Some(outcome);
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("no thread panics holding it")
        .into_iter()
        .map(|r| r.expect("every flight flown"))
        .collect()
}
