//! The service's live loop allocates nothing of its own: the SITL source waiting for and
//! receiving each frame, validation, PWM mapping, the observer step, the residual, fault
//! detection (its tests, a raise and a clear), the residual and alarm events published, the
//! alarm log, the timing histograms and the recorder's queue, over frames of every kind,
//! published through the shim by a SITL on another thread. Only the thread that runs the loop is
//! counted (the SITL thread and the recorder's own thread are not the frame path).
//!
//! The one allocation left is iceoryx2's own: 0.10 allocates a small shared state (an `Arc`) for
//! every sample a publisher loans. The test learns that allocation's size from a loan of its own
//! and accounts for exactly one per residual and alarm event published; any other allocation, of
//! any size, fails it. (Both sides busy-poll, so that no wake-up is notified: iceoryx2's notify
//! allocates too, and the rendezvous sends one only to a side asleep.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::RefCell;
use std::time::Duration;

use recording::run_mcap::RunInfo;
use service::frame_loop::FrameLoop;
use service::pipeline::Pipeline;
use service::settings::Settings;
use service::sinks::Sink;
use service::sinks::alarm_log::AlarmLog;
use service::sinks::publisher::AnswerPublisher;
use service::sinks::recorder::{Recorder, WhenFull};
use service::sources::sitl::SitlSource;
use service::wait::WaitStrategy;
use simulator::model_flight::turning_hover;
use sitl_shim::link::ShimLink;
use wire::{Residuals, Transport};

/// The allocations of one thread while it counts: how many of each size (a few sizes only), and
/// how many of sizes beyond those.
#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    sizes: [(usize, u64); 8],
    beyond: u64,
}

impl Tally {
    fn record(&mut self, size: usize) {
        match self.sizes.iter_mut().find(|(s, n)| *s == size || *n == 0) {
            Some(slot) => *slot = (size, slot.1 + 1),
            None => self.beyond += 1,
        }
    }

    fn count(&self, size: usize) -> u64 {
        self.sizes
            .iter()
            .filter(|(s, n)| *s == size && *n > 0)
            .map(|(_, n)| n)
            .sum()
    }

    fn total(&self) -> u64 {
        self.sizes.iter().map(|(_, n)| n).sum::<u64>() + self.beyond
    }
}

thread_local! {
    static TALLY: RefCell<Option<Tally>> = const { RefCell::new(None) };
}

/// The system's allocator, counting on the threads that ask ([`counting`]).
struct Counting;

// SAFETY: every call is forwarded to the system allocator unchanged; the tally only reads the
// layout, and touches a thread-local that needs no allocation
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = TALLY.try_with(|t| {
            if let Ok(mut t) = t.try_borrow_mut()
                && let Some(t) = t.as_mut()
            {
                t.record(layout.size());
            }
        });
        // SAFETY: the caller's layout, as GlobalAlloc::alloc requires it
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: a block this allocator (the system's) gave, with its layout
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Runs `f`, counting this thread's allocations.
fn counting(f: impl FnOnce()) -> Tally {
    TALLY.with(|t| *t.borrow_mut() = Some(Tally::default()));
    f();
    TALLY.with(|t| t.borrow_mut().take().expect("counting"))
}

#[test]
fn the_live_loop_does_not_allocate() {
    let mut frames = turning_hover(2.0, 833, 0.0, 0.03);
    // refused, re-initialising and gap frames, and a second frame period
    frames[100].ahrs_attitude[0] = f64::NAN;
    frames[150].valid &= !wire::frame::VALID_GPS;
    frames[200].pwm[1] = 0;
    frames[300].pwm[2] = 2500;
    // lost frames after the glitch: the tests wait a quarter second after a gap
    frames.drain(1000..1005);
    for f in &mut frames[700..] {
        f.time_us -= 500_000;
    }
    for f in &mut frames[1200..] {
        f.time_us += (f.frame_count as u64 % 3) * 2;
    }
    // a GPS glitch for a sixth of a second, which the detector raises, and the re-initialisation
    // at frame 700 clears
    for f in &mut frames[450..650] {
        f.gps_position_ned[0] += 20.0;
    }
    // scheduling off: a re-linearisation allocates, and runs after the frame's answer is out
    let mut settings = Settings::from_toml_str("[observer]\nrelinearise_yaw_deg = 0\n").unwrap();
    settings.detection = Settings::from_toml_str(service::settings::SIMULATOR_CALIBRATION)
        .unwrap()
        .detection;
    settings.detection.warmup_s = 0.1;
    settings.service.summary_interval_s = 0.0;
    let prefix = format!("noalloc{}_", std::process::id());
    let transport = Transport::new(Some(&prefix)).unwrap();
    let mut source = SitlSource::open(&transport, 0, WaitStrategy::Spin).unwrap();
    let mut publisher = AnswerPublisher::open(&transport, 0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let info = RunInfo {
        instance: 0,
        measured: settings.observer.measured.clone(),
        settings: settings.to_toml(),
        scenario: None,
    };
    let mut recorder =
        Recorder::create(&dir.path().join("run.mcap"), &info, WhenFull::Drop).unwrap();
    let mut frame_loop = FrameLoop::new(Pipeline::new(&settings).unwrap(), &settings.service);

    // the size of what iceoryx2 allocates for a sample it loans, from a loan of this test's own
    let probe = transport.publisher(Residuals, 9).unwrap();
    drop(probe.loan_uninit().unwrap());
    let loan = counting(|| drop(probe.loan_uninit().unwrap()));
    assert_eq!(loan.total(), 1, "{loan:?}");
    let loan_size = loan.sizes[0].0;

    // SITL, on a thread of its own: each frame through the shim, waiting for its answer
    let sitl = {
        let (prefix, frames) = (prefix.clone(), frames.clone());
        std::thread::spawn(move || {
            let mut link = ShimLink::open(0, Some(&prefix), true, 50).unwrap();
            let started = std::time::Instant::now();
            while !link.publish(&frames[0]).unwrap() {
                assert!(started.elapsed() < Duration::from_secs(10), "no service");
                std::thread::sleep(Duration::from_millis(5));
            }
            link.wait(frames[0].frame_count, 2_000_000)
                .unwrap()
                .unwrap();
            // twice: a first flight, then the same again (a SITL restart: frame_count goes back)
            for f in frames[1..].iter().chain(&frames) {
                link.publish(f).unwrap();
                assert!(link.wait(f.frame_count, 2_000_000).unwrap().is_some());
            }
        })
    };
    let total = frames.len() as u64;
    let mut alarm_log = AlarmLog;
    let mut sinks: [&mut dyn Sink; 3] = [&mut publisher, &mut alarm_log, &mut recorder];
    // what allocates once (iceoryx2 connecting ports, a log's call site on its first use) does so
    // in the first flight, uncounted; the second, the same frames again, is counted
    frame_loop
        .run(&mut source, &mut sinks, &|t| t.frames >= total)
        .unwrap();
    let before = frame_loop.timing().clone();
    let tally = counting(|| {
        frame_loop
            .run(&mut source, &mut sinks, &|t| t.frames >= 2 * total)
            .unwrap();
    });
    sitl.join().unwrap();

    let timing = frame_loop.timing();
    let alarms = |t: &service::timing::Timing| -> (u64, u64) {
        (t.alarms_raised.iter().sum(), t.alarms_cleared.iter().sum())
    };
    let ((raised, cleared), (raised_before, cleared_before)) = (alarms(timing), alarms(&before));
    let published = total + (raised - raised_before) + (cleared - cleared_before);
    assert_eq!(
        (tally.total(), tally.count(loan_size)),
        (published, published),
        "the live loop allocated more than one {loan_size}-byte sample state per residual and \
         alarm event ({published}): {tally:?}"
    );
    assert_eq!(timing.frames, 2 * total);
    let (rejected, reinitialised) = (
        timing.rejected - before.rejected,
        timing.reinitialised - before.reinitialised,
    );
    assert!(rejected >= 4 && reinitialised >= 1 && timing.lost - before.lost == 5);
    assert!(
        raised > raised_before && cleared > cleared_before,
        "{}",
        timing.alarms()
    );
    assert!(frame_loop.pipeline().detects());
    let counted = |t: &service::timing::Timing| -> (u64, u64) {
        (t.alarms_raised.iter().sum(), t.alarms_cleared.iter().sum())
    };
    let ((raised, cleared), (raised_before, cleared_before)) = (counted(timing), counted(&before));
    assert!(
        raised > raised_before && cleared > cleared_before,
        "{}",
        timing.alarms()
    );
    assert_eq!(publisher.failures(), 0);
    let written = recorder.finish().unwrap();
    assert_eq!((written.written, written.dropped), (2 * total, 0));
    drop((source, publisher, probe));
    drop(transport);
    wire::services::remove_setup_files(&prefix);
}
