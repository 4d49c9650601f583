//! Flights flown on the observer's own model: a PD attitude loop on the true state, integer PWM
//! as ArduPilot sends it, RK4 on the nonlinear model the observer linearises, and noise-free
//! sensors that read what the observer's output model says they read. The observer's residual
//! over such a flight is small and known, which makes them the reference flights of the tests and
//! benchmarks (the [`crate::simulation`] flights, on AirSim's rotor law, are not).

use nalgebra::{Matrix4, Vector4};
use observer::mixer::Mixer;
use observer::model::{InputVector, StateVector, dynamics};
use observer::output::{Output, outputs};
use observer::params::Params;
use observer::state::wrap_angle;
use wire::Frame;
use wire::frame::{
    VALID_AHRS, VALID_BARO, VALID_GPS, VALID_IMU1, VALID_IMU2, VALID_TRUE_STATE, gps_status,
};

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

/// The frame of state `x` under motor PWM `pwm` on the observer's model of `params`: the true
/// state, and noise-free sensors (both IMUs, a 3D GPS fix, the barometer, the attitude estimate)
/// reading what the output model says they read.
pub fn model_frame(
    params: &Params,
    x: &StateVector,
    pwm: [u16; 4],
    frame_count: u32,
    time_us: u64,
) -> Frame {
    let u = Mixer::new(params).virtual_input(&pwm).expect("valid PWM");
    let y = outputs(params, x, &u);
    let read = |first: Output| {
        let i = first.index();
        [y[i], y[i + 1], y[i + 2]]
    };
    let imu = [read(Output::GyroX), read(Output::AccelX)];
    let attitude = [x[9], x[10], wrap_angle(x[11])];
    let mut frame = Frame {
        frame_count,
        time_us,
        pwm_count: 16,
        valid: VALID_TRUE_STATE | VALID_IMU1 | VALID_IMU2 | VALID_GPS | VALID_BARO | VALID_AHRS,
        position_ned: [x[0], x[1], x[2]],
        velocity_ned: [x[3], x[4], x[5]],
        gyro: [x[6], x[7], x[8]],
        accel_body: imu[1],
        attitude,
        imu_gyro: [imu[0]; 2],
        imu_accel: [imu[1]; 2],
        gps_position_ned: read(Output::GpsN),
        gps_velocity_ned: read(Output::GpsVn),
        gps_status: gps_status::FIX_3D,
        baro_altitude: y[Output::BaroAlt.index()],
        ahrs_attitude: attitude,
        ..Frame::EMPTY
    };
    frame.pwm[..4].copy_from_slice(&pwm);
    frame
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
        frames.push(model_frame(&params, &x, pwm, k, time_us));
    }
    frames
}
