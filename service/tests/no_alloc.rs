//! The service's frame path never allocates: validation, PWM mapping, the observer step, the
//! residual, fault detection (its tests, a raise and a clear), the alarm events, the timing
//! histograms and the recorder's queue, over frames of every kind. Only the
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
    let mut pipeline = Pipeline::new(&settings).unwrap();
    let mut timing = Timing::default();
    let dir = tempfile::tempdir().unwrap();
    let mut recorder = Recorder::create(dir.path()).unwrap();

    let allocations = allocation_counter::measure(|| {
        for f in &frames {
            let processed = pipeline.process(f);
            for event in service::alarms::events(&processed.residual, &processed.decision) {
                std::hint::black_box(event);
            }
            timing.record_decision(&processed.decision);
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
    assert!(pipeline.detects());
    let raised: u64 = timing.alarms_raised.iter().sum();
    let cleared: u64 = timing.alarms_cleared.iter().sum();
    assert!(raised >= 1 && cleared >= 1, "{}", timing.alarms());
    let written = recorder.finish().unwrap();
    assert_eq!((written.written, written.dropped), (frames.len() as u64, 0));
}
