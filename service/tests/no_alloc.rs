//! The service's frame path never allocates: validation, PWM mapping, the observer step, the
//! residual, the timing histograms and the recorder's queue, over frames of every kind. Only the
//! thread that runs the frame path is counted (the recorder's own thread writes files).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use service::pipeline::Pipeline;
use service::recording::Recorder;
use service::settings::Settings;
use service::timing::Timing;

mod common;

/// Counts the allocations of the threads that armed it.
struct PerThread;

static COUNTED: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    // try_with: the allocator also runs while thread-locals are torn down
    if ARMED.try_with(Cell::get).unwrap_or(false) {
        COUNTED.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for PerThread {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: PerThread = PerThread;

#[test]
fn the_frame_path_does_not_allocate() {
    let mut frames = common::turning_hover(2.0, 833, 0.0, 0.03);
    // refused, re-initialising and gap frames, and a second frame period
    frames[100].attitude[0] = f64::NAN;
    frames[200].pwm[1] = 0;
    frames[300].pwm[2] = 2500;
    frames.drain(400..405);
    for f in &mut frames[700..] {
        f.time_us -= 500_000;
    }
    for f in &mut frames[1200..] {
        f.time_us += (f.frame_count as u64 % 3) * 2;
    }
    // scheduling off: a re-linearisation allocates, and runs after the frame's answer is out
    let settings = Settings::from_toml_str("[observer]\nrelinearise_yaw_deg = 0\n").unwrap();
    let mut pipeline = Pipeline::new(&settings).unwrap();
    let mut timing = Timing::default();
    let dir = tempfile::tempdir().unwrap();
    let mut recorder = Recorder::create(dir.path()).unwrap();

    ARMED.with(|a| a.set(true));
    for f in &frames {
        let processed = pipeline.process(f);
        timing.record_frame(
            &processed.residual,
            processed.lost,
            1500,
            Some((9000, 833_000)),
        );
        recorder.push(f, &processed);
    }
    ARMED.with(|a| a.set(false));

    assert_eq!(
        COUNTED.load(Ordering::Relaxed),
        0,
        "allocations on the frame path"
    );
    assert!(timing.rejected >= 3 && timing.reinitialised >= 1 && timing.lost == 5);
    let written = recorder.finish().unwrap();
    assert_eq!((written.written, written.dropped), (frames.len() as u64, 0));
}
