//! The discrete observer against an independent fine-step integration of its ODE, its design's
//! eigenvalues, and the yaw residual across +-pi.
#![allow(clippy::needless_range_loop)] // matrix entries read clearer by index

use std::f64::consts::PI;

use faer::c64;
use observer::config::{Config, Pole};
use observer::design::Design;
use observer::model::{InputVector, StateVector, hover_input};
use observer::observer::{Observer, StepError};
use observer::state::{Channel, wrap_angle};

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

/// A smooth manoeuvre with a little deterministic "noise", as a measurement sequence.
fn measurement(t: f64) -> StateVector {
    let wob = |f: f64, a: f64| a * (f * t).sin() + 0.01 * a * (37.0 * f * t).cos();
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

fn input(params_hover: &InputVector, t: f64) -> InputVector {
    params_hover
        + InputVector::new(
            0.5 * (0.8 * t).sin(),
            0.01 * (3.0 * t).cos(),
            -0.01 * (2.0 * t).sin(),
            0.002 * t.sin(),
        )
}

/// RK4 over the continuous observer with u, y held, in `substeps` steps per frame; the matrices
/// are built here from the design's A, B and H directly, not from the library's discretisation.
fn reference_trajectory(design: &Design, times: &[u64], substeps: usize) -> Vec<StateVector> {
    let n = 12;
    let p = design.measured.len();
    let c_index: Vec<usize> = design.measured.iter().map(|c| c.index()).collect();
    let ue = hover_input(&design.params);
    let t0 = times[0];
    let y0 = measurement(0.0);
    let mut xe = StateVector::zeros();
    for i in 0..3 {
        if c_index.contains(&i) {
            xe[i] = y0[i];
        }
    }
    xe[11] = design.psi0;
    let mut xhat = StateVector::zeros();
    for &i in &c_index {
        xhat[i] = y0[i] - xe[i];
    }
    let mut out = vec![xe + xhat];
    for w in times.windows(2) {
        let t = (w[1] - t0) as f64 * 1e-6;
        let dt = (w[1] - w[0]) as f64 * 1e-6;
        let y = measurement(t);
        let du = input(&ue, t) - ue;
        let dy: Vec<f64> = c_index.iter().map(|&i| y[i] - xe[i]).collect();
        let rhs = |x: &StateVector| -> StateVector {
            let mut d = design.a * x + design.b * du;
            for k in 0..p {
                let innovation = dy[k] - x[c_index[k]];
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
    times
        .iter()
        .map(|&time| {
            let t = (time - times[0]) as f64 * 1e-6;
            obs.step(time, &input(&ue, t), &measurement(t))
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

#[test]
fn exact_discretisation_matches_fine_step_integration_over_10_s() {
    let design = Design::new(&Config::default()).unwrap();
    assert_matches_reference(&design, 3000);
    assert_matches_reference(&design, 833);
}

#[test]
fn partial_measurement_observer_matches_integration_and_places_its_poles() {
    let mut config = Config::default();
    config.observer.measured = vec![
        Channel::N,
        Channel::E,
        Channel::D,
        Channel::P,
        Channel::Q,
        Channel::R,
        Channel::Roll,
        Channel::Pitch,
        Channel::Yaw,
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
    assert_matches_reference(&design, 3000);
}

#[test]
fn full_measurement_gain_is_exactly_a_minus_diag_poles() {
    let design = Design::new(&Config::default()).unwrap();
    let poles: Vec<f64> = (12..=23).rev().map(|p| -(p as f64)).collect();
    for i in 0..12 {
        for j in 0..12 {
            let want = design.a[(i, j)] - if i == j { poles[i] } else { 0.0 };
            assert_eq!(design.h[(i, j)], want, "H[{i}][{j}]");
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
    let mut y = StateVector::zeros();
    y[2] = -100.0;
    let rate = 1.0; // rad/s, from yaw 2.5 through pi to -2.5
    let period = 3000u64;
    for k in 0..2000u64 {
        let t = k as f64 * period as f64 * 1e-6;
        y[8] = rate;
        y[11] = wrap_angle(2.5 + rate * t);
        let est = obs.step(k * period, &ue, &y).unwrap();
        let r = est.residual[11];
        assert!((-PI..PI).contains(&r));
        assert!(r.abs() < 0.1, "frame {k}: yaw {} residual {r}", y[11]);
        assert!((-PI..PI).contains(&est.state[11]));
        assert!(wrap_angle(est.state[11] - y[11]).abs() < 0.1);
    }
}

#[test]
fn reset_starts_again_from_the_next_frame_whatever_its_time() {
    let design = Design::new(&Config::default()).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    obs.step(10_000, &ue, &measurement(0.0)).unwrap();
    let moved = obs.step(13_000, &ue, &measurement(1.0)).unwrap();
    assert!(moved.residual.iter().any(|r| r.abs() > 1e-6));
    obs.reset();
    // a physics reset: time goes back, and the observer starts at the new measurement
    let fresh = obs.step(5_000, &ue, &measurement(2.0)).unwrap();
    assert!(
        fresh.residual.iter().all(|r| *r == 0.0),
        "{:?}",
        fresh.residual
    );
    let mut clean = Observer::new(&design);
    assert_eq!(fresh, clean.step(5_000, &ue, &measurement(2.0)).unwrap());
}

#[test]
fn bad_frames_are_refused_and_change_nothing() {
    let design = Design::new(&Config::default()).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    let y = measurement(0.0);
    let first = obs.step(1000, &ue, &y).unwrap();
    assert!(
        first.residual.iter().all(|r| r.abs() < 1e-15),
        "first frame starts at the measurement"
    );
    assert_eq!(
        obs.step(1000, &ue, &y),
        Err(StepError::TimeNotIncreasing {
            previous_us: 1000,
            current_us: 1000
        })
    );
    let mut bad = y;
    bad[4] = f64::NAN;
    assert!(matches!(
        obs.step(4000, &ue, &bad),
        Err(StepError::NonFiniteMeasurement {
            channel: Channel::Ve,
            ..
        })
    ));
    let bad_u = InputVector::new(f64::INFINITY, 0.0, 0.0, 0.0);
    assert!(matches!(
        obs.step(4000, &bad_u, &y),
        Err(StepError::NonFiniteInput { index: 0, .. })
    ));
    // the refused frames left the observer where it was: the next good frame equals a clean run
    let mut clean = Observer::new(&design);
    clean.step(1000, &ue, &y).unwrap();
    assert_eq!(obs.step(4000, &ue, &y), clean.step(4000, &ue, &y));
    assert_eq!(obs.discretisations_computed(), 1);
}

#[test]
fn relinearising_keeps_the_estimate_and_moves_the_operating_point() {
    let config = Config::default();
    let design = Design::new(&config).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    assert_eq!(obs.estimate(), None);
    let mut t = 10_000;
    for k in 0..50 {
        t += 3000;
        obs.step(t, &ue, &measurement(k as f64 * 0.003)).unwrap();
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
    let y = measurement(50.0 * 0.003);
    let next = obs.step(t + 3000, &ue, &y).unwrap();
    let kept = twin.step(t + 3000, &ue, &y).unwrap();
    for i in 0..3 {
        assert!(
            (next.residual[i] - kept.residual[i]).abs() < 1e-5,
            "position {i}"
        );
    }
    assert!((3..5).any(|i| (next.residual[i] - kept.residual[i]).abs() > 1e-5));
}
