//! The service's frame path never allocates: validation, PWM mapping, the observer step, the
//! residual, the timing histograms and the recorder's queue, over frames of every kind. Only the
//! thread that runs the frame path is counted (the recorder's own thread writes files).

use service::pipeline::Pipeline;
use service::recording::Recorder;
use service::settings::Settings;
use service::timing::Timing;
use simulator::model_flight::turning_hover;

#[test]
fn the_frame_path_does_not_allocate() {
    let mut frames = turning_hover(2.0, 833, 0.0, 0.03);
    // refused, re-initialising and gap frames, and a second frame period
    frames[100].ahrs_attitude[0] = f64::NAN;
    frames[150].valid &= !wire::frame::VALID_GPS;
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

    let allocations = allocation_counter::measure(|| {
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
    });

    assert_eq!(allocations.count_total, 0, "allocations on the frame path");
    assert!(timing.rejected >= 4 && timing.reinitialised >= 1 && timing.lost == 5);
    let written = recorder.finish().unwrap();
    assert_eq!((written.written, written.dropped), (frames.len() as u64, 0));
}
