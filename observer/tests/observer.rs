//! The discrete observer against an independent fine-step integration of its ODE, its design's
//! eigenvalues, redundant and blind channels, and the yaw residual across +-pi.
#![allow(clippy::needless_range_loop)] // matrix entries read clearer by index

use std::f64::consts::PI;

use faer::c64;
use nalgebra::DMatrix;
use observer::config::{Config, Pole};
use observer::design::{Design, DesignError};
use observer::luenberger::{Observer, StepError};
use observer::model::{InputVector, StateVector, hover_input, hover_state};
use observer::output::{Output, OutputVector, outputs};
use observer::params::Params;
use observer::state::{State, wrap_angle};

/// Frame times at about 3 ms whose period jitters by a microsecond or two, as SITL's do.
fn frame_times(seconds: f64, period_us: u64) -> Vec<u64> {
    let mut t = 1_644_230_077_096_643u64;
    let mut times = Vec::new();
    let mut k = 0u64;
    while (times.len() as f64) * period_us as f64 * 1e-6 < seconds {
        times.push(t);
        t += period_us + [0, 1, 2, 1, 0, 0, 1][(k % 7) as usize] - 1;
        k += 1;
    }
    times
}

/// A smooth manoeuvre: the state at time t.
fn state(t: f64) -> StateVector {
    let wob = |f: f64, a: f64| a * (f * t).sin();
    StateVector::from([
        3.0 + wob(0.3, 2.0),
        -1.0 + wob(0.2, 1.5),
        -100.0 + wob(0.1, 0.5),
        wob(0.3, 0.6),
        wob(0.2, 0.3),
        wob(0.1, 0.05),
        wob(2.0, 0.1),
        wob(1.5, 0.1),
        wob(0.7, 0.05),
        wob(1.1, 0.05),
        wob(0.9, 0.05),
        0.4 + wob(0.05, 0.3),
    ])
}

/// What every channel reads along the manoeuvre, with a little deterministic "noise" of its own
/// per channel (so that redundant channels disagree).
fn measurement(params: &Params, t: f64) -> OutputVector {
    let ue = hover_input(params);
    let y = outputs(params, &state(t), &input(&ue, t));
    OutputVector::from_fn(|i, _| y[i] + 0.002 * (37.0 * (i as f64 + 1.0) * t).cos())
}

fn input(params_hover: &InputVector, t: f64) -> InputVector {
    params_hover
        + InputVector::new(
            0.5 * (0.8 * t).sin(),
            0.01 * (3.0 * t).cos(),
            -0.01 * (2.0 * t).sin(),
            0.002 * t.sin(),
        )
}

/// RK4 over the continuous observer `A xhat + B du + H (dy - C xhat - D du)` with u, y held, in
/// `substeps` steps per frame; the matrices are taken row by row from the design's A, B, C, D and
/// H, the start from a least-squares fit of its own, not from the library's discretisation.
fn reference_trajectory(design: &Design, times: &[u64], substeps: usize) -> Vec<StateVector> {
    let n = 12;
    let p = design.measured.len();
    let rows: Vec<usize> = design.measured.iter().map(|c| c.index()).collect();
    let params = &design.params;
    let ue = hover_input(params);
    let t0 = times[0];
    let cm = DMatrix::from_fn(p, n, |k, j| design.c[(rows[k], j)]);
    let dm = DMatrix::from_fn(p, 4, |k, j| design.d[(rows[k], j)]);
    let fit = cm.clone().pseudo_inverse(1e-9).unwrap();
    // the first frame: the fit of y - h(level at the origin) - D du
    let y0 = measurement(params, 0.0);
    let du0 = DMatrix::from_fn(4, 1, |j, _| input(&ue, 0.0)[j] - ue[j]);
    let at_origin = outputs(params, &hover_state([0.0; 3], design.psi0), &ue);
    let target = DMatrix::from_fn(p, 1, |k, _| y0[rows[k]] - at_origin[rows[k]]) - &dm * &du0;
    let z = &fit * target;
    let xe = hover_state([z[0], z[1], z[2]], design.psi0);
    let ye = outputs(params, &xe, &ue);
    let mut xhat = StateVector::from_fn(|i, _| if i < 3 { 0.0 } else { z[i] });
    let mut out = vec![xe + xhat];
    for w in times.windows(2) {
        let t = (w[1] - t0) as f64 * 1e-6;
        let dt = (w[1] - w[0]) as f64 * 1e-6;
        let y = measurement(params, t);
        let du = input(&ue, t) - ue;
        let dy: Vec<f64> = rows.iter().map(|&i| y[i] - ye[i]).collect();
        let rhs = |x: &StateVector| -> StateVector {
            let mut d = design.a * x + design.b * du;
            for k in 0..p {
                let expected: f64 = (0..n).map(|j| cm[(k, j)] * x[j]).sum::<f64>()
                    + (0..4).map(|j| dm[(k, j)] * du[j]).sum::<f64>();
                let innovation = dy[k] - expected;
                for i in 0..n {
                    d[i] += design.h[(i, k)] * innovation;
                }
            }
            d
        };
        let h = dt / substeps as f64;
        for _ in 0..substeps {
            let k1 = rhs(&xhat);
            let k2 = rhs(&(xhat + k1 * (h / 2.0)));
            let k3 = rhs(&(xhat + k2 * (h / 2.0)));
            let k4 = rhs(&(xhat + k3 * h));
            xhat += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        out.push(xe + xhat);
    }
    out
}

fn run_observer(design: &Design, times: &[u64]) -> Vec<StateVector> {
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(design);
    let mut previous = times[0];
    times
        .iter()
        .map(|&time| {
            let t = (time - times[0]) as f64 * 1e-6;
            let interval = time - std::mem::replace(&mut previous, time);
            obs.step(interval, &input(&ue, t), &measurement(&design.params, t))
                .unwrap()
                .state
        })
        .collect()
}

fn assert_matches_reference(design: &Design, period_us: u64) {
    let times = frame_times(10.0, period_us);
    let exact = run_observer(design, &times);
    let reference = reference_trajectory(design, &times, 64);
    let mut worst = 0.0f64;
    for (k, (e, r)) in exact.iter().zip(&reference).enumerate() {
        let mut diff = e - r;
        diff[11] = wrap_angle(diff[11]);
        let rel = diff.norm() / r.norm();
        worst = worst.max(rel);
        assert!(rel < 1e-9, "frame {k}: relative difference {rel:e}");
    }
    assert!(worst > 0.0, "the two integrations are independent");
}

fn assert_places(design: &Design, config: &Config) {
    let eig = design.observer_eigenvalues().unwrap();
    for pole in config.poles() {
        let nearest = eig
            .iter()
            .map(|e| (e - pole).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 1e-9 * pole.norm(),
            "pole {pole} missed by {nearest:e}"
        );
    }
}

fn truth() -> Config {
    let mut config = Config::default();
    config.observer.measured = Output::TRUTH.to_vec();
    config
}

#[test]
fn exact_discretisation_matches_fine_step_integration_over_10_s() {
    let design = Design::new(&Config::default()).unwrap();
    assert_matches_reference(&design, 3000);
    assert_matches_reference(&design, 833);
    // with drag the accelerometer sees the velocity too, and the report's true states
    let mut dragged = Config::default();
    dragged.vehicle.linear_drag = 0.15;
    dragged.vehicle.angular_drag = 0.002;
    dragged.observer.psi0 = 0.3;
    let design = Design::new(&dragged).unwrap();
    assert_places(&design, &dragged);
    assert_matches_reference(&design, 833);
    assert_matches_reference(&Design::new(&truth()).unwrap(), 3000);
}

#[test]
fn partial_measurement_observer_matches_integration_and_places_its_poles() {
    let mut config = Config::default();
    config.observer.measured = vec![
        Output::GpsN,
        Output::GpsE,
        Output::BaroAlt,
        Output::GyroX,
        Output::GyroY,
        Output::GyroZ,
        Output::AhrsRoll,
        Output::AhrsPitch,
        Output::AhrsYaw,
    ];
    config.observer.psi0 = 0.6;
    config.observer.poles = vec![
        Pole::Complex([-6.0, 2.0]),
        Pole::Complex([-6.0, -2.0]),
        Pole::Real(-8.0),
        Pole::Real(-9.0),
        Pole::Real(-10.0),
        Pole::Real(-11.0),
        Pole::Real(-12.0),
        Pole::Real(-13.0),
        Pole::Real(-14.0),
        Pole::Real(-15.0),
        Pole::Real(-16.0),
        Pole::Real(-17.0),
    ];
    let design = Design::new(&config).unwrap();
    assert_eq!((design.h.nrows(), design.h.ncols()), (12, 9));
    assert_places(&design, &config);
    assert_matches_reference(&design, 3000);
}

#[test]
fn redundant_sensors_share_their_correction_and_blind_ones_get_none() {
    let config = Config::default();
    let design = Design::new(&config).unwrap();
    // 16 channels, 12 independent directions: baro repeats the GPS height, and without drag the
    // accelerometer sees nothing of the state
    assert_eq!(design.rank, 12);
    assert_places(&design, &config);
    let column = |o: Output| design.measured.iter().position(|c| *c == o).unwrap();
    let (gps_d, baro) = (column(Output::GpsD), column(Output::BaroAlt));
    for i in 0..12 {
        let (g, b) = (design.h[(i, gps_d)], design.h[(i, baro)]);
        assert!(
            (g + b).abs() < 1e-9 * (1.0 + g.abs()),
            "H[{i}]: gps_d {g}, baro {b}"
        );
        for accel in [Output::AccelX, Output::AccelY, Output::AccelZ] {
            assert!(design.h[(i, column(accel))].abs() < 1e-12);
        }
    }
    assert!(design.h[(2, gps_d)].abs() > 1.0, "the height is corrected");
    // so a baro that drifts away from the GPS shows in both residuals, in opposite directions
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    let mut est = None;
    for k in 0..3000u64 {
        let mut y = outputs(&design.params, &hover_state([0.0, 0.0, -50.0], 0.0), &ue);
        y[Output::BaroAlt.index()] += 0.5 * k as f64 * 1e-3; // 0.5 m/s for 3 s
        est = Some(obs.step(1000, &ue, &y).unwrap());
    }
    let r = est.unwrap().residual;
    let (rg, rb) = (r[Output::GpsD.index()], r[Output::BaroAlt.index()]);
    assert!(
        (rg.abs() - 0.75).abs() < 0.05 && (rb.abs() - 0.75).abs() < 0.05,
        "{rg} {rb}"
    );
    assert!(
        rg * rb > 0.0,
        "gps_d sees the height go down as the baro sees it go up"
    );
}

#[test]
fn unobservable_channels_name_what_they_cannot_see() {
    let mut config = Config::default();
    config.observer.measured = vec![Output::N, Output::E];
    let err = Design::new(&config).unwrap_err();
    assert_eq!(
        err,
        DesignError::NotObservable {
            measured: vec![Output::N, Output::E],
            unseen: vec![State::D, State::Vd, State::R, State::Yaw],
        }
    );
    let text = err.to_string();
    assert!(text.contains("not observable"), "{text}");
    assert!(text.contains("d (gps_d or baro_alt)"), "{text}");
    assert!(text.contains("yaw (ahrs_yaw)"), "{text}");
    // the accelerometer alone sees nothing at all without drag
    config.observer.measured = vec![Output::AccelX, Output::AccelY, Output::AccelZ];
    let Err(DesignError::NotObservable { unseen, .. }) = Design::new(&config) else {
        panic!("an accelerometer without drag sees no state");
    };
    assert_eq!(unseen, State::ALL);
    // without the attitude estimate the heading is lost; tilt is still seen through the GPS
    config.observer.measured = Output::SENSORS
        .iter()
        .copied()
        .filter(|o| !matches!(o, Output::AhrsYaw))
        .collect();
    let Err(DesignError::NotObservable { unseen, .. }) = Design::new(&config) else {
        panic!("nothing sees the heading");
    };
    assert_eq!(unseen, [State::Yaw]);
}

#[test]
fn full_measurement_gain_is_a_minus_diag_poles() {
    let design = Design::new(&truth()).unwrap();
    let poles: Vec<f64> = (12..=23).rev().map(|p| -(p as f64)).collect();
    for i in 0..12 {
        for j in 0..12 {
            let want = design.a[(i, j)] - if i == j { poles[i] } else { 0.0 };
            assert!((design.h[(i, j)] - want).abs() < 1e-12, "H[{i}][{j}]");
        }
    }
    let eig = design.observer_eigenvalues().unwrap();
    for p in &poles {
        assert!(eig.iter().any(|e| (*e - c64::new(*p, 0.0)).norm() < 1e-12));
    }
}

#[test]
fn yaw_residual_stays_small_and_wrapped_across_pi() {
    let design = Design::new(&Config::default()).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    let rate = 1.0; // rad/s, from yaw 2.5 through pi to -2.5
    let period = 3000u64;
    let yaw = Output::AhrsYaw.index();
    for k in 0..2000u64 {
        let t = k as f64 * period as f64 * 1e-6;
        let mut x = hover_state([0.0, 0.0, -100.0], 0.0);
        x[8] = rate;
        x[11] = wrap_angle(2.5 + rate * t);
        let y = outputs(&design.params, &x, &ue);
        let est = obs.step(period, &ue, &y).unwrap();
        let r = est.residual[yaw];
        assert!((-PI..PI).contains(&r));
        assert!(r.abs() < 0.1, "frame {k}: yaw {} residual {r}", y[yaw]);
        assert!((-PI..PI).contains(&est.state[11]));
        assert!(wrap_angle(est.state[11] - y[yaw]).abs() < 0.1);
    }
}

#[test]
fn reset_starts_again_from_the_next_frame_whatever_its_time() {
    let design = Design::new(&truth()).unwrap();
    let p = &design.params;
    let ue = hover_input(p);
    let mut obs = Observer::new(&design);
    obs.step(10_000, &ue, &measurement(p, 0.0)).unwrap();
    let moved = obs.step(3_000, &ue, &measurement(p, 1.0)).unwrap();
    assert!(moved.residual.iter().any(|r| r.abs() > 1e-6));
    obs.reset();
    // a physics reset: time goes back, and the observer starts at the new measurement
    let fresh = obs.step(5_000, &ue, &measurement(p, 2.0)).unwrap();
    assert!(
        fresh.residual.iter().all(|r| r.is_nan() || r.abs() < 1e-12),
        "{:?}",
        fresh.residual
    );
    let mut clean = Observer::new(&design);
    let again = clean.step(5_000, &ue, &measurement(p, 2.0)).unwrap();
    assert_eq!(fresh.state, again.state);
}

#[test]
fn bad_frames_are_refused_and_change_nothing() {
    let design = Design::new(&Config::default()).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    let y = measurement(&design.params, 0.0);
    let first = obs.step(1000, &ue, &y).unwrap();
    // the first frame starts at the fit of the measurement: only where two channels disagree
    // (GPS and baro height) is there a residual, split between them
    let (rg, rb) = (
        first.residual[Output::GpsD.index()],
        first.residual[Output::BaroAlt.index()],
    );
    assert!(rg.abs() > 1e-6 && (rg - rb).abs() < 1e-12, "{rg} {rb}");
    for (i, r) in first.residual.iter().enumerate() {
        if ![Output::GpsD.index(), Output::BaroAlt.index()].contains(&i) && i < 16 {
            let accel = (10..13).contains(&i);
            assert!(accel || r.abs() < 1e-12, "{}: {r}", Output::ALL[i]);
        } else if i >= 16 {
            assert!(r.is_nan(), "the true state is not measured");
        }
    }
    assert_eq!(obs.step(0, &ue, &y), Err(StepError::ZeroInterval));
    let mut bad = y;
    bad[4] = f64::NAN;
    assert!(matches!(
        obs.step(3000, &ue, &bad),
        Err(StepError::NonFiniteMeasurement {
            channel: Output::GpsVe,
            ..
        })
    ));
    let bad_u = InputVector::new(f64::INFINITY, 0.0, 0.0, 0.0);
    assert!(matches!(
        obs.step(3000, &bad_u, &y),
        Err(StepError::NonFiniteInput { index: 0, .. })
    ));
    // the refused frames left the observer where it was: the next good frame equals a clean run
    let mut clean = Observer::new(&design);
    clean.step(1000, &ue, &y).unwrap();
    let (next, twin) = (
        obs.step(3000, &ue, &y).unwrap(),
        clean.step(3000, &ue, &y).unwrap(),
    );
    assert_eq!(next.state, twin.state);
    let bits = |v: &OutputVector| v.map(f64::to_bits);
    assert_eq!(bits(&next.residual), bits(&twin.residual));
    assert_eq!(obs.discretisations_computed(), 1);
}

#[test]
fn relinearising_keeps_the_estimate_and_moves_the_operating_point() {
    let config = Config::default();
    let design = Design::new(&config).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    assert_eq!(obs.estimate(), None);
    for k in 0..50 {
        obs.step(3000, &ue, &measurement(&design.params, k as f64 * 0.003))
            .unwrap();
    }
    let before = obs.estimate().unwrap();
    let mut twin = obs.clone();
    let turned = Design::at_yaw(&config, 3.0).unwrap();
    obs.relinearise(&turned);
    assert_eq!(obs.psi0(), 3.0);
    let after = obs.estimate().unwrap();
    for i in 0..12 {
        assert!(
            (after[i] - before[i]).abs() < 1e-12,
            "state {i}: {} {}",
            before[i],
            after[i]
        );
    }
    // the next frame goes on from there: the positions, which the new linearisation reaches
    // only through the velocities, stay with the twin that kept psi0; the velocities do not
    let y = measurement(&design.params, 50.0 * 0.003);
    let next = obs.step(3000, &ue, &y).unwrap();
    let kept = twin.step(3000, &ue, &y).unwrap();
    for i in 0..3 {
        assert!(
            (next.residual[i] - kept.residual[i]).abs() < 1e-5,
            "position {i}"
        );
    }
    assert!((3..5).any(|i| (next.residual[i] - kept.residual[i]).abs() > 1e-5));
}
