//! `sitl-observer replay` over a frames file written here (its own number format, only the four
//! motor columns), against an integration of the observer built here from the reference page
//! alone: A and B at hover with the report's constants, H = A - diag(poles) for C = I, the quad-X
//! PWM law, and RK4 with 40 steps per frame. And a simulated flight through `serve --record`:
//! every frame group the simulator writes comes back from `frames.csv` bit for bit.
#![allow(clippy::needless_range_loop)] // matrix entries read clearer by index

use std::ffi::OsStr;
use std::fmt::Write as _;

type Vec12 = [f64; 12];
type Mat12 = [[f64; 12]; 12];

const M: f64 = 1.22;
const G: f64 = 9.807;
const INERTIA: [f64; 3] = [0.008154, 0.009846, 0.017458];
const ARM: f64 = 0.25;
const KT: f64 = 1.077e-5;
const KQ: f64 = 9.596e-8;
const MAX_RPM: f64 = 6396.667;

/// The measured flight: a slow wander around hover, yaw within a few degrees of 0.
fn measurement(t: f64) -> Vec12 {
    let s = |f: f64, a: f64, phase: f64| a * (f * t + phase).sin();
    [
        12.0 + s(0.4, 1.5, 0.0),
        -4.0 + s(0.25, 2.0, 1.0),
        -100.0 + s(0.15, 0.8, 2.0),
        s(0.4, 0.6, 1.6),
        s(0.25, 0.5, 2.6),
        s(0.15, 0.12, 3.6),
        s(2.1, 0.15, 0.3),
        s(1.7, 0.12, 0.7),
        s(0.8, 0.04, 1.1),
        s(1.2, 0.04, 0.2),
        s(0.9, 0.05, 0.9),
        s(0.07, 0.06, 0.0),
    ]
}

fn pwm(t: f64, k: usize) -> [u16; 4] {
    let hover =
        1000.0 + 1000.0 * (M * G / 4.0 / KT) / (MAX_RPM / 60.0 * std::f64::consts::TAU).powi(2);
    std::array::from_fn(|i| {
        (hover + 60.0 * (1.3 * t + i as f64).sin() + ((k * 7 + i * 3) % 11) as f64).round() as u16
    })
}

/// `[uf, up, uq, ur]` from the reference page's quad-X law.
fn virtual_input(pwm: [u16; 4]) -> [f64; 4] {
    let w_max = MAX_RPM / 60.0 * std::f64::consts::TAU;
    let w2 = pwm.map(|p| ((f64::from(p) - 1000.0) / 1000.0).clamp(0.0, 1.0) * w_max * w_max);
    let t = w2.map(|w| KT * w);
    let d = ARM / 2f64.sqrt();
    [
        t.iter().sum(),
        d * (-t[0] + t[1] + t[2] - t[3]),
        d * (t[0] - t[1] + t[2] - t[3]),
        KQ * (w2[0] + w2[1] - w2[2] - w2[3]),
    ]
}

struct Observer {
    a: Mat12,
    b: [[f64; 4]; 12],
    h: Mat12,
}

impl Observer {
    fn new() -> Observer {
        let mut a = [[0.0; 12]; 12];
        a[0][3] = 1.0;
        a[1][4] = 1.0;
        a[2][5] = 1.0;
        a[3][10] = -G; // psi0 = 0: A[3][9] = -g sin 0, A[3][10] = -g cos 0
        a[4][9] = G;
        a[9][6] = 1.0;
        a[10][7] = 1.0;
        a[11][8] = 1.0;
        let mut b = [[0.0; 4]; 12];
        b[5][0] = -1.0 / M;
        b[6][1] = 1.0 / INERTIA[0];
        b[7][2] = 1.0 / INERTIA[1];
        b[8][3] = 1.0 / INERTIA[2];
        let mut h = a;
        for i in 0..12 {
            h[i][i] -= -23.0 + i as f64; // poles -23 (north) ... -12 (yaw)
        }
        Observer { a, b, h }
    }

    /// d/dt xhat = A xhat + B du + H (dy - xhat).
    fn rate(&self, xhat: &Vec12, du: &[f64; 4], dy: &Vec12) -> Vec12 {
        std::array::from_fn(|i| {
            (0..12)
                .map(|j| self.a[i][j] * xhat[j] + self.h[i][j] * (dy[j] - xhat[j]))
                .sum::<f64>()
                + (0..4).map(|j| self.b[i][j] * du[j]).sum::<f64>()
        })
    }

    fn advance(&self, xhat: &Vec12, du: &[f64; 4], dy: &Vec12, dt: f64, steps: usize) -> Vec12 {
        let h = dt / steps as f64;
        let add =
            |x: &Vec12, k: &Vec12, s: f64| -> Vec12 { std::array::from_fn(|i| x[i] + s * k[i]) };
        let mut x = *xhat;
        for _ in 0..steps {
            let k1 = self.rate(&x, du, dy);
            let k2 = self.rate(&add(&x, &k1, h / 2.0), du, dy);
            let k3 = self.rate(&add(&x, &k2, h / 2.0), du, dy);
            let k4 = self.rate(&add(&x, &k3, h), du, dy);
            x = std::array::from_fn(|i| {
                x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
        x
    }
}

fn column(header: &[&str], name: &str) -> usize {
    header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

#[test]
fn replaying_an_independent_frames_file_matches_an_independent_integration_to_1e_9() {
    // 8 s of frames about 3 ms apart, jittering by a microsecond as the report's log shows
    let times: Vec<u64> = (0..2700u64)
        .map(|k| 1_644_230_077_096_643 + 3000 * k + k % 3)
        .collect();
    let t0 = times[0];
    let mut csv = String::from(
        "time_us,frame_count,n,e,d,vn,ve,vd,p,q,r,roll,pitch,yaw,pwm1,pwm2,pwm3,pwm4\n",
    );
    for (k, &time) in times.iter().enumerate() {
        let t = (time - t0) as f64 * 1e-6;
        let _ = write!(csv, "{time},{}", k + 1);
        for v in measurement(t) {
            let _ = write!(csv, ",{v:.17e}");
        }
        for p in pwm(t, k) {
            let _ = write!(csv, ",{p}");
        }
        csv.push('\n');
    }
    let dir = tempfile::tempdir().unwrap();
    let (frames, out) = (dir.path().join("frames.csv"), dir.path().join("out.csv"));
    std::fs::write(&frames, csv).unwrap();
    // the report's measurement: the 12 true states
    let config = dir.path().join("truth.toml");
    std::fs::write(&config, "[observer]\nmeasured = \"truth\"\n").unwrap();
    system_tests::run_ok(&[
        OsStr::new("replay"),
        OsStr::new("--frames"),
        frames.as_os_str(),
        OsStr::new("--out"),
        out.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
    ]);

    // the reference: xe from the first frame, xhat_0 = y_0 - xe, u and y held over each period
    let observer = Observer::new();
    let y0 = measurement(0.0);
    let mut xe = [0.0; 12];
    xe[..3].copy_from_slice(&y0[..3]);
    let deviation = |y: &Vec12| -> Vec12 { std::array::from_fn(|i| y[i] - xe[i]) };
    let mut xhat = deviation(&y0);
    let mut reference = vec![y0];
    for k in 1..times.len() {
        let t = (times[k] - t0) as f64 * 1e-6;
        let dt = (times[k] - times[k - 1]) as f64 * 1e-6;
        let u = virtual_input(pwm(t, k));
        let du = [u[0] - M * G, u[1], u[2], u[3]];
        xhat = observer.advance(&xhat, &du, &deviation(&measurement(t)), dt, 40);
        reference.push(std::array::from_fn(|i| xe[i] + xhat[i]));
    }

    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let names = [
        "n", "e", "d", "vn", "ve", "vd", "p", "q", "r", "roll", "pitch", "yaw",
    ];
    let xhat_cols: Vec<usize> = names
        .iter()
        .map(|n| column(&header, &format!("xhat_{n}")))
        .collect();
    let status = column(&header, "status");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), times.len());
    // each channel relative to its own range over the flight
    let range: Vec<f64> = (0..12)
        .map(|i| reference.iter().map(|x| x[i].abs()).fold(0.0, f64::max))
        .collect();
    let mut worst = 0.0f64;
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[status], if k == 0 { "initialising" } else { "ok" });
        for i in 0..12 {
            let got: f64 = row[xhat_cols[i]].parse().unwrap();
            worst = worst.max((got - reference[k][i]).abs() / range[i]);
        }
    }
    assert!(worst < 1e-9, "worst relative difference {worst:e}");
    // and the observer did work: the estimate is not the measurement
    let last = rows.last().unwrap();
    let vn: f64 = last[xhat_cols[3]].parse().unwrap();
    let t_last = (times[times.len() - 1] - t0) as f64 * 1e-6;
    assert!((vn - measurement(t_last)[3]).abs() > 1e-6);
}

#[test]
fn every_group_of_a_simulated_flight_comes_back_from_the_recording_bit_for_bit() {
    use simulator::mission::{Mission, Plan};
    use simulator::scenario::Scenario;
    use simulator::simulation::{SimSettings, Simulation};
    use system_tests::{Service, Setup, Sitl};
    use wire::frame::{VALID_SENSORS, VALID_TRUE_STATE};

    let setup = Setup::new("groups");
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("run");
    let service = Service::start(&setup, &["--record", record.to_str().unwrap()]);
    // a windy hover with a glitching GPS: every group moves, the test ratios too
    let settings = SimSettings {
        wind: simulator::wind::WindSpec {
            speed: 4.0,
            turbulence: 1.0,
            ..Default::default()
        },
        ..SimSettings::default()
    };
    let mut glitch = Scenario::builtin("gps-glitch").unwrap();
    glitch.fault[0].start_s = 8.0;
    let mut sim = Simulation::new(
        &settings,
        Mission::new(Plan::builtin("hover", 0).unwrap()),
        glitch,
    );
    let sent: Vec<wire::Frame> = (0..12_000).map(|_| sim.step()).collect();
    assert!(
        sent.iter()
            .all(|f| f.valid == VALID_TRUE_STATE | VALID_SENSORS)
    );
    assert!(
        sent.iter().any(|f| f.ekf_position_ratio > 1.0),
        "the glitch moved a test ratio"
    );
    let answers = Sitl::open(&setup.0).fly(&sent);
    assert!(
        answers[1..]
            .iter()
            .all(|a| a.status() == Some(wire::Status::Ok))
    );
    service.stop();

    let read: Vec<wire::Frame> = recording::RunDir::new(&record)
        .frames()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(read.len(), sent.len());
    for (k, (a, b)) in read.iter().zip(&sent).enumerate() {
        assert_eq!(a, b, "frame {k} comes back whole from run.mcap");
    }
    // and the service read what the simulator wrote: each sensor's measurement is its field
    let (first, frame) = (&answers[100], &sent[100]);
    assert_eq!(
        first.y[observer::output::Output::GpsN.index()],
        frame.gps_position_ned[0]
    );
    assert_eq!(
        first.y[observer::output::Output::BaroAlt.index()],
        frame.baro_altitude
    );
    assert_eq!(
        first.y[observer::output::Output::GyroY.index()],
        frame.imu_gyro[0][1]
    );
    assert_eq!(
        first.y[observer::output::Output::AccelZ.index()],
        frame.imu_accel[0][2]
    );
    assert_eq!(
        first.y[observer::output::Output::AhrsYaw.index()],
        frame.ahrs_attitude[2]
    );
    // and from the frames.csv `export` writes of it
    let exported = system_tests::assert_replay_reproduces(&record);
    let file = std::fs::File::open(exported.join("frames.csv")).unwrap();
    let csv: Vec<wire::Frame> =
        recording::frames_csv::FramesReader::new(std::io::BufReader::new(file))
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
    assert!(csv == sent, "frames.csv's frames come back whole");
}
