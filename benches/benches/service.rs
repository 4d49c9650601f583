//! The service's cost per frame and per re-linearisation. Run with
//! `cargo bench -p benchmarks --bench service`.
//!
//! - `frame_pipeline`: validate, map PWM, step the observer, fill the residual, measuring the 16
//!   sensor channels (the default) or the report's 12 true states, and with the sensors, the
//!   fault detector of the shipped calibration (`sensors+detection`: its 20 residuals' tests and
//!   the isolation);
//! - `frame_whole`: one frame through the service's frame loop (`FrameLoop::answer`, what
//!   `serve` runs for every frame it receives): the sensors with detection, the residual's
//!   publish and wake-up over iceoryx2 (to one subscriber), the alarm events and their log, the
//!   timing histograms; `live` as `serve` has it (the compute time from the arrival's clock, the
//!   latency from the publish stamp), `offline` without those clocks (as a recording's or a
//!   simulation's frames go through);
//! - `relinearise`: placing H at a new yaw and recomputing the discretisations in use (1 or 4
//!   frame periods), the work yaw scheduling does between two frames.

use divan::{Bencher, black_box};
use observer::config::Config;
use observer::design::Design;
use observer::luenberger::Observer;
use observer::model::StateVector;
use observer::params::Params;
use service::frame_loop::FrameLoop;
use service::pipeline::Pipeline;
use service::settings::{ServiceSettings, Settings};
use service::sinks::Sink;
use service::sinks::alarm_log::AlarmLog;
use service::sinks::publisher::AnswerPublisher;
use service::sources::{Arrival, Next, Source};
use simulator::model_flight::model_frame;
use std::time::Instant;
use wire::services::ServiceNames;
use wire::{Frame, FrameStamp, Residuals, Transport};

fn main() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    divan::main();
}

/// The motors' PWM the frames move about, us.
const PWM: [u16; 4] = [1540, 1545, 1538, 1542];

/// A frame near hover at 1200 Hz, the true state and the sensors on the observer's model;
/// `next` advances it by one frame.
struct Frames(Frame);

impl Frames {
    fn new() -> Frames {
        let x = StateVector::from([
            1.0, -2.0, -100.0, 0.1, 0.05, -0.02, 0.01, -0.02, 0.005, 0.02, -0.01, 0.1,
        ]);
        Frames(model_frame(&Params::default(), &x, PWM, 1, 1_000_000))
    }

    /// The next frame: the four motors' PWM moved together (a sawtooth of 20 us over 20 frames),
    /// so that the thrust changes and the torque does not, as the static sensors say (a torque
    /// they did not answer would be a model that does not fit, and the detector would stop
    /// testing once the model-fit check said so).
    fn next(&mut self) -> &Frame {
        self.0.frame_count += 1;
        self.0.time_us += 833;
        let step = (self.0.frame_count % 20) as u16;
        for (pwm, base) in self.0.pwm.iter_mut().zip(PWM) {
            *pwm = base - 10 + step;
        }
        &self.0
    }
}

/// A pipeline measuring the `measured` preset (with `+detection`: the sensors, and the shipped
/// calibration's detector) that has taken `frames` past its detector's warm-up (its frame period
/// is cached, its tests run).
fn pipeline(frames: &mut Frames, measured: &str) -> Pipeline {
    let mut settings = Settings::from_toml_str(&format!(
        "[observer]\nrelinearise_yaw_deg = 0\nmeasured = \"{}\"\n",
        measured.trim_end_matches("+detection")
    ))
    .unwrap();
    if measured.ends_with("+detection") {
        settings.detection = Settings::from_toml_str(service::settings::SIMULATOR_CALIBRATION)
            .unwrap()
            .detection;
    }
    let mut p = Pipeline::new(&settings).unwrap();
    let warm_up = settings.detection.frames(settings.detection.warmup_s) + 10;
    for _ in 0..warm_up {
        p.process(frames.next());
    }
    assert_eq!(p.detects(), measured.ends_with("+detection"));
    p
}

#[divan::bench(sample_count = 1000, sample_size = 100, args = ["sensors", "sensors+detection", "truth"])]
fn frame_pipeline(bencher: Bencher, measured: &str) {
    let mut frames = Frames::new();
    let mut p = pipeline(&mut frames, measured);
    let mut misfit = None;
    bencher.bench_local(|| {
        let out = p.process(black_box(frames.next()));
        debug_assert_eq!(out.residual.status(), Some(wire::Status::Ok));
        misfit = misfit.or(out.misfit);
        black_box(out)
    });
    // the detector tested every frame: the model-fit check never stopped it
    assert_eq!(misfit, None, "the frames do not fit the model");
}

/// A source that gives nothing: the benchmark hands the loop each frame itself.
struct Handed;

impl Source for Handed {
    type Error = std::convert::Infallible;

    fn next(&mut self) -> Result<Next, Self::Error> {
        Ok(Next::End)
    }
}

#[divan::bench(sample_count = 1000, sample_size = 100, args = ["live", "offline"])]
fn frame_whole(bencher: Bencher, arrival: &str) {
    let prefix = format!("bench{}_", std::process::id());
    let transport = Transport::new(Some(&prefix)).unwrap();
    let names = ServiceNames::for_instance(0);
    let mut publisher = AnswerPublisher::open(&transport, 0).unwrap();
    let subscriber = transport.subscriber(Residuals, 0).unwrap();
    let _listener = transport.listener(&names.residuals_ready).unwrap();
    let mut frames = Frames::new();
    let mut frame_loop = FrameLoop::new(
        pipeline(&mut frames, "sensors+detection"),
        &ServiceSettings::default(),
    );
    let mut alarm_log = AlarmLog;
    // a shim that does not count its sleeps: the residual's wake-up is sent every frame
    let stamp = FrameStamp::now(1, 1, 0);
    let mut k = 0u32;
    let live = arrival == "live";
    bencher.bench_local(|| {
        let frame = *frames.next();
        let arrival = if live {
            Arrival {
                frame,
                stamp,
                at: Some(Instant::now()),
                on_publisher_cpu: false,
            }
        } else {
            Arrival::offline(frame)
        };
        let mut sinks: [&mut dyn Sink; 2] = [&mut publisher, &mut alarm_log];
        frame_loop
            .answer(black_box(&arrival), &mut Handed, &mut sinks)
            .unwrap();
        // the subscriber keeps up now and then, as a reader at a slower rate would
        k += 1;
        if k.is_multiple_of(32) {
            while let Ok(Some(s)) = subscriber.receive() {
                black_box(&*s);
            }
        }
    });
    drop((publisher, subscriber, _listener, transport));
    wire::services::remove_setup_files(&prefix);
}

#[divan::bench(args = [1, 4])]
fn relinearise(bencher: Bencher, periods: u64) {
    let config = Config::default();
    let mut observer = Observer::new(&Design::new(&config).unwrap());
    let (u, y) = (
        Design::new(&config).unwrap().hover_input(),
        observer::output::OutputVector::zeros(),
    );
    for k in 0..=periods {
        observer.step(800 + k, &u, &y).unwrap();
    }
    let mut yaw = 0.0;
    bencher.bench_local(|| {
        yaw += 0.2;
        let design = Design::at_yaw(&config, yaw).unwrap();
        observer.relinearise(&design);
    });
}
