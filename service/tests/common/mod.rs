//! What the service's tests share: frames of a simulated flight, and the SITL side of the shim.
#![allow(dead_code)] // each test file uses its own part

use nalgebra::{Matrix4, Vector4};
use observer::mixer::Mixer;
use observer::model::{InputVector, StateVector, dynamics};
use observer::params::Params;
use wire::frame::VALID_TRUE_STATE;
use wire::{Frame, Residual};

/// The PWM of each motor that gives the virtual input `u` (the mixer inverted), rounded to whole
/// microseconds as ArduPilot sends it.
fn pwm_for(mixer: &Mixer, params: &Params, u: &InputVector) -> [u16; 4] {
    // column i of M maps motor i's w^2 / w_max^2 to u
    let column = |i: usize| {
        let mut pwm = [params.pwm_min; 4];
        pwm[i] = params.pwm_max;
        mixer.virtual_input(&pwm).expect("valid PWM")
    };
    let m = Matrix4::from_columns(&[column(0), column(1), column(2), column(3)]);
    let cmd = m.try_inverse().expect("the quad-X mixer is invertible") * Vector4::from(*u);
    cmd.map(|c| {
        (params.pwm_min + c.clamp(0.0, 1.0) * (params.pwm_max - params.pwm_min)).round() as u16
    })
    .into()
}

/// A hover that turns: the attitude follows small roll and pitch oscillations (`tilt` rad) and the
/// yaw rate `yaw_rate` (rad/s), flown by a PD attitude loop on the true state through integer
/// PWM, and integrated with RK4 (10 substeps per frame) on the nonlinear model.
pub fn turning_hover(seconds: f64, period_us: u64, yaw_rate: f64, tilt: f64) -> Vec<Frame> {
    let params = Params::default();
    let mixer = Mixer::new(&params);
    let mut x = StateVector::zeros();
    x[2] = -100.0;
    let mut frames = Vec::new();
    let (mut time_us, dt) = (1_000_000u64, period_us as f64 * 1e-6);
    let mut k = 0u32;
    while (k as f64) * dt < seconds {
        let t = k as f64 * dt;
        let (roll_d, pitch_d) = (tilt * (1.3 * t).sin(), tilt * (0.9 * t + 0.5).sin());
        let [ix, iy, iz] = params.inertia;
        let u_wanted = InputVector::new(
            params.mass * (params.gravity + 2.0 * x[5]) / (x[9].cos() * x[10].cos()),
            ix * (40.0 * (roll_d - x[9]) - 10.0 * x[6]),
            iy * (40.0 * (pitch_d - x[10]) - 10.0 * x[7]),
            iz * 5.0 * (yaw_rate - x[8]),
        );
        let pwm = pwm_for(&mixer, &params, &u_wanted);
        let u = mixer.virtual_input(&pwm).expect("valid PWM");
        // this frame's PWM acts over the next period; the frame shows the state it produced
        let h = dt / 10.0;
        for _ in 0..10 {
            let k1 = dynamics(&params, &x, &u);
            let k2 = dynamics(&params, &(x + k1 * (h / 2.0)), &u);
            let k3 = dynamics(&params, &(x + k2 * (h / 2.0)), &u);
            let k4 = dynamics(&params, &(x + k3 * h), &u);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        time_us += period_us;
        k += 1;
        let mut frame = Frame {
            frame_count: k,
            time_us,
            pwm_count: 16,
            valid: VALID_TRUE_STATE,
            position_ned: [x[0], x[1], x[2]],
            velocity_ned: [x[3], x[4], x[5]],
            gyro: [x[6], x[7], x[8]],
            attitude: [x[9], x[10], observer::state::wrap_angle(x[11])],
            ..Frame::EMPTY
        };
        frame.pwm[..4].copy_from_slice(&pwm);
        frames.push(frame);
    }
    frames
}

/// Runs `sitl-observer` with `args` to its end.
pub fn run<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_sitl-observer"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Runs `sitl-observer` with `args`, checks that it succeeded, and returns its stdout.
pub fn run_ok<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> String {
    let out = run(args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Checks that a run refused: a failure, nothing on stdout, and exactly one line on stderr that
/// contains `needle` (in any case).
pub fn assert_refused(out: &std::process::Output, needle: &str) {
    assert!(!out.status.success());
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.to_lowercase().contains(&needle.to_lowercase()),
        "{needle:?} not in {stderr:?}"
    );
}

/// Replays a `serve --record` directory with the settings it ran under, and checks that the
/// residuals come out byte for byte as recorded.
pub fn assert_replay_reproduces(record: &std::path::Path) {
    let replayed = record.join("replayed.csv");
    let (frames, settings) = (record.join("frames.csv"), record.join("settings.toml"));
    run_ok(&[
        std::ffi::OsStr::new("replay"),
        std::ffi::OsStr::new("--frames"),
        frames.as_os_str(),
        std::ffi::OsStr::new("--config"),
        settings.as_os_str(),
        std::ffi::OsStr::new("--out"),
        replayed.as_os_str(),
    ]);
    let original = std::fs::read(record.join("residuals.csv")).unwrap();
    assert!(
        original == std::fs::read(&replayed).unwrap(),
        "the replay differs from the run"
    );
}

/// A residual's values as bits, to compare runs exactly.
pub fn bits(r: &Residual) -> Vec<u64> {
    r.xhat
        .iter()
        .chain(&r.y)
        .chain(&r.r)
        .map(|v| v.to_bits())
        .collect()
}

/// The SITL side: the shim's C API, as SIM_JSON calls it.
pub struct Sitl(service::shim_link::ShimLink);

impl Sitl {
    /// Opens the shim for instance 0 of `prefix`, reading residuals back.
    pub fn open(prefix: &str) -> Sitl {
        Sitl(service::shim_link::ShimLink::open(0, Some(prefix), true, 0).expect("sitl_shim_open"))
    }

    /// Publishes a frame; whether a service received it.
    pub fn publish(&mut self, frame: &Frame) -> bool {
        self.0.publish(frame).expect("sitl_shim_publish")
    }

    /// The residual of `frame_count`, waiting at most `timeout_us`.
    pub fn wait(&mut self, frame_count: u32, timeout_us: u64) -> Option<Residual> {
        self.0
            .wait(frame_count, timeout_us)
            .expect("sitl_shim_wait_residual")
    }

    /// The shim's counters.
    pub fn stats(&self) -> sitl_shim::SitlShimStats {
        self.0.stats().expect("sitl_shim_stats")
    }
}
