//! The simulator's vehicle and flight: hover trim, the mission flown within tolerances.

use simulator::airframe::{Airframe, Dynamics, Environment, RigidBody};
use simulator::mission::{Mission, Phase, Plan};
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
        body = dynamics.step(&body, &[pwm; 4], 1.0 / 1200.0, &Environment::CALM);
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

/// Flies `plan` to the end (at most `limit` s), calling `each` with every frame.
fn fly(
    settings: &SimSettings,
    plan: Plan,
    scenario: Scenario,
    limit: f64,
    mut each: impl FnMut(&Simulation, &wire::Frame),
) -> Simulation {
    let mut sim = Simulation::new(settings, Mission::new(plan), scenario);
    while !sim.finished() && sim.time_s() < limit {
        let frame = sim.step();
        each(&sim, &frame);
    }
    sim
}

#[test]
fn every_builtin_mission_is_flown_and_turns_and_climbs_show() {
    for name in simulator::mission::BUILTIN {
        let plan = Plan::builtin(name, 11).unwrap();
        let (mut yaws, mut top, mut low_after_top) = (Vec::new(), 0.0f64, f64::INFINITY);
        let sim = fly(
            &SimSettings::default(),
            plan.clone(),
            Scenario::default(),
            900.0,
            |s, f| {
                if let Phase::Waypoint(_) = s.phase() {
                    yaws.push(f.attitude[2]);
                    top = top.max(-f.position_ned[2]);
                    if top > 90.0 {
                        low_after_top = low_after_top.min(-f.position_ned[2]);
                    }
                }
            },
        );
        assert!(
            sim.finished(),
            "{name}: landed within 900 s ({:.0} s)",
            sim.time_s()
        );
        assert!(
            sim.body().position.xy().norm() < 3.0,
            "{name}: landed at home"
        );
        match name {
            "turns" => {
                // the heading went round: north, east, south, west
                for want in [0.0f64, 90.0, 180.0, -90.0] {
                    let w = want.to_radians();
                    assert!(
                        yaws.iter()
                            .any(|y| observer::state::wrap_angle(y - w).abs() < 0.05),
                        "turns: never headed {want} degrees"
                    );
                }
            }
            "climb" => {
                assert!(top > 98.0, "climb: reached {top} m");
                assert!(
                    low_after_top < 35.0,
                    "climb: came down to {low_after_top} m"
                );
            }
            _ => {}
        }
    }
}

#[test]
fn wind_leans_the_vehicle_into_it_and_a_weak_motor_is_flown_harder() {
    let hover = Plan::builtin("hover", 0).unwrap();
    let calm = SimSettings::default();
    let windy = SimSettings {
        wind: simulator::wind::WindSpec {
            speed: 6.0,
            direction_deg: 0.0, // from the north
            ..Default::default()
        },
        ..SimSettings::default()
    };
    let mean_pitch = |settings: &SimSettings| {
        let (mut sum, mut n) = (0.0, 0);
        fly(
            settings,
            hover.clone(),
            Scenario::default(),
            60.0,
            |s, f| {
                if s.time_s() > 40.0 {
                    sum += f.attitude[1];
                    n += 1;
                }
            },
        );
        sum / n as f64
    };
    let (still, leaning) = (mean_pitch(&calm), mean_pitch(&windy));
    assert!(still.abs() < 0.2f64.to_radians(), "calm pitch {still}");
    // to hold against a wind from the north it pushes north: nose down
    assert!(leaning < -1.0f64.to_radians(), "pitch in wind {leaning}");

    let mut spread = Vec::new();
    let scenario = Scenario::builtin("motor").unwrap(); // motor 1 at 70 % from 60 s to 90 s
    fly(&calm, hover, scenario, 85.0, |s, f| {
        if s.time_s() > 70.0 {
            let others = (f.pwm[1] + f.pwm[2] + f.pwm[3]) as f64 / 3.0;
            spread.push(f.pwm[0] as f64 - others);
        }
    });
    let mean = spread.iter().sum::<f64>() / spread.len() as f64;
    assert!(mean > 40.0, "motor 1 runs {mean} us above the others");
}

#[test]
fn every_sensor_group_is_filled_and_reads_near_the_truth() {
    let mut checked = 0;
    let scenario = Scenario::default();
    fly(
        &SimSettings::default(),
        Plan::builtin("square", 0).unwrap(),
        scenario,
        80.0,
        |s, f| {
            if s.time_s() < 30.0 {
                return;
            }
            assert_eq!(
                f.valid,
                wire::frame::VALID_TRUE_STATE | wire::frame::VALID_SENSORS
            );
            assert_eq!(f.gps_status, wire::frame::gps_status::FIX_3D);
            let near = |a: [f64; 3], b: [f64; 3], tol: f64, what: &str| {
                for i in 0..3 {
                    assert!(
                        (a[i] - b[i]).abs() < tol,
                        "{what}[{i}]: {} vs {}",
                        a[i],
                        b[i]
                    );
                }
            };
            for imu in 0..2 {
                // the sensors read the state one physics step before the frame's
                near(f.imu_gyro[imu], f.gyro, 0.05, "gyro");
                near(f.imu_accel[imu], f.accel_body, 0.5, "accel");
            }
            assert_ne!(f.imu_gyro[0], f.imu_gyro[1], "two IMUs, two noises");
            // a fix is 0.2 s old when it comes and held 0.2 s more
            let speed = nalgebra::Vector3::from(f.velocity_ned).norm();
            near(
                f.gps_position_ned,
                f.position_ned,
                0.5 + 0.45 * speed,
                "gps position",
            );
            near(f.gps_velocity_ned, f.velocity_ned, 1.5, "gps velocity");
            assert!((f.baro_altitude + f.position_ned[2]).abs() < 0.25);
            near(f.ahrs_attitude, f.attitude, 0.1, "ahrs");
            for r in [
                f.ekf_velocity_ratio,
                f.ekf_position_ratio,
                f.ekf_height_ratio,
            ] {
                assert!(
                    (0.0..1.0).contains(&r),
                    "a fault-free ratio {r} under the gate"
                );
            }
            checked += 1;
        },
    );
    assert!(checked > 50 * 1200 - 10, "{checked}");
    // a GPS glitch of 15 m goes through the gate at its first fix
    let mut worst = 0.0f64;
    fly(
        &SimSettings::default(),
        Plan::builtin("square", 0).unwrap(),
        Scenario::builtin("gps-glitch").unwrap(),
        62.0,
        |_, f| worst = worst.max(f.ekf_position_ratio),
    );
    assert!(worst > 1.0, "the glitch's position test ratio {worst}");
}
