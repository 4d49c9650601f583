//! The per-frame step never allocates, even when a new frame period needs a new discretisation.

use observer::config::Config;
use observer::design::Design;
use observer::luenberger::Observer;
use observer::mixer::Mixer;
use observer::output::OutputVector;

#[test]
fn observer_step_and_pwm_mapping_do_not_allocate() {
    let design = Design::new(&Config::default()).unwrap();
    let mixer = Mixer::new(&design.params);
    let mut obs = Observer::new(&design);
    let mut y = OutputVector::zeros();
    // counts this thread's allocations only: the test harness's own threads are not the frame path
    let allocations = allocation_counter::measure(|| {
        for k in 0..5000u64 {
            // periods 831..836 us: more distinct periods than cache slots, so misses happen too
            let interval = 831 + (k * 7919) % 6;
            y[0] = (k as f64 * 1e-3).sin();
            let pwm = [1500u16 + (k % 50) as u16, 1510, 1490, 1500];
            let u = mixer.virtual_input(&pwm).unwrap();
            let est = obs.step(interval, &u, &y).unwrap();
            assert!(est.residual[0].is_finite());
        }
    });
    assert!(
        obs.discretisations_computed() > 6,
        "the test exercised cache misses"
    );
    assert_eq!(allocations.count_total, 0, "allocations during 5000 steps");
}
