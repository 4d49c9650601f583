//! The per-frame step never allocates, even when a new frame period needs a new discretisation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use observer::config::Config;
use observer::design::Design;
use observer::mixer::Mixer;
use observer::model::StateVector;
use observer::observer::Observer;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn observer_step_and_pwm_mapping_do_not_allocate() {
    let design = Design::new(&Config::default()).unwrap();
    let mixer = Mixer::new(&design.params);
    let mut obs = Observer::new(&design);
    let mut y = StateVector::zeros();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut time = 0u64;
    for k in 0..5000u64 {
        // periods 831..836 us: more distinct periods than cache slots, so misses happen too
        time += 831 + (k * 7919) % 6;
        y[0] = (k as f64 * 1e-3).sin();
        let pwm = [1500u16 + (k % 50) as u16, 1510, 1490, 1500];
        let u = mixer.virtual_input(&pwm).unwrap();
        let est = obs.step(time, &u, &y).unwrap();
        assert!(est.residual[0].is_finite());
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(
        obs.discretisations_computed() > 6,
        "the test exercised cache misses"
    );
    assert_eq!(after - before, 0, "allocations during 5000 steps");
}
