//! The simulator's vehicle and flight: hover trim, the mission flown within tolerances.

use simulator::airframe::{Airframe, Dynamics, RigidBody};
use simulator::controller::{Mission, Phase};
use simulator::scenario::Scenario;
use simulator::simulation::{SimSettings, Simulation};

#[test]
fn hover_trim_holds_the_weight_within_one_percent() {
    let frame = Airframe::default();
    let dynamics = Dynamics::new(&frame);
    let pwm = frame
        .pwm_for_thrust(frame.mass * frame.gravity / 4.0)
        .round() as u16;
    // start airborne with the rotors at their steady speed, then hold the PWM for 2 s
    let mut body = RigidBody::on_ground(0.0, frame.gravity);
    body.position.z = -50.0;
    body.rotors = nalgebra::Vector4::repeat(frame.commanded_speed(pwm));
    let thrust: f64 = (0..4).map(|i| frame.rotor_thrust(body.rotors[i])).sum();
    let weight = frame.mass * frame.gravity;
    assert!(
        (thrust - weight).abs() < 0.01 * weight,
        "thrust {thrust} weight {weight}"
    );
    for _ in 0..2400 {
        body = dynamics.step(&body, &[pwm; 4], 1.0 / 1200.0);
    }
    // a whole-us PWM is within a fraction of a percent of the trim: it barely moves
    assert!(body.velocity.norm() < 0.2, "{:?}", body.velocity);
    assert!(body.rates.norm() < 1e-9, "{:?}", body.rates);
}

#[test]
fn the_mission_is_flown_within_tolerances() {
    let mut sim = Simulation::new(
        &SimSettings::default(),
        Mission::default(),
        Scenario::default(),
    );
    let mut phases = vec![sim.phase()];
    let mut worst_tilt = 0.0f64;
    let mut top = 0.0f64;
    while !sim.finished() && sim.time_s() < 400.0 {
        sim.step();
        if *phases.last().unwrap() != sim.phase() {
            phases.push(sim.phase());
            eprintln!(
                "{:7.2} s {:?} at {:?}",
                sim.time_s(),
                sim.phase(),
                sim.body().position
            );
        }
        let [r, p, _] = sim.body().euler();
        worst_tilt = worst_tilt.max(r.abs().max(p.abs()));
        top = top.max(-sim.body().position.z);
    }
    eprintln!(
        "finished at {:.1} s, tilt {worst_tilt}, top {top}",
        sim.time_s()
    );
    assert!(sim.finished(), "landed within 400 s");
    assert_eq!(
        phases,
        vec![
            Phase::Armed,
            Phase::Takeoff,
            Phase::Waypoint(0),
            Phase::Waypoint(1),
            Phase::Waypoint(2),
            Phase::Waypoint(3),
            Phase::Land,
            Phase::Landed
        ]
    );
    // the stated tolerances: 100 m +- 2, never beyond the 25-degree lean limit by more than 5
    assert!((top - 100.0).abs() < 2.0, "climbed to {top} m");
    assert!(worst_tilt < 30f64.to_radians(), "tilted {worst_tilt} rad");
    let home = sim.body().position;
    assert!(home.xy().norm() < 3.0, "landed at {home:?}");
}
