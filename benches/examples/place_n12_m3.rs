//! Places the pair of the `place_n12_m3` benchmark ([`benchmarks::random_pair_n12_m3`]) COUNT
//! times in a loop, for a profiler or an instruction counter:
//!
//! `valgrind --tool=callgrind target/release/examples/place_n12_m3 200 [MAX_SWEEPS]`
//!
//! MAX_SWEEPS (default 50, the default options') caps the eigenvector ascent; 0 times a placement
//! without any sweep. Prints the time per placement and the sweeps taken.

use observer::place::{PlaceOptions, place_with};

fn main() {
    let arg = |i: usize, default: usize| {
        std::env::args()
            .nth(i)
            .map_or(default, |a| a.parse().expect("a whole number"))
    };
    let (count, max_iterations) = (arg(1, 20_000), arg(2, 50));
    let (a, b, poles) = benchmarks::random_pair_n12_m3();
    let options = PlaceOptions {
        max_iterations,
        ..PlaceOptions::default()
    };
    let started = std::time::Instant::now();
    let mut sweeps = 0;
    for _ in 0..count {
        let placed = place_with(a.as_ref(), b.as_ref(), &poles, &options).expect("placed");
        sweeps = placed.iterations;
        std::hint::black_box(placed);
    }
    println!(
        "{:?} per placement, {sweeps} sweeps",
        started.elapsed() / count.max(1) as u32
    );
}
