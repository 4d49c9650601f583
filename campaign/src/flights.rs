//! The campaign's flights, drawn from seeds: fault-free random missions in random wind, and for
//! each fault at each size ([`CASES`]) the same kind of flight with the fault at a random onset,
//! direction and motor.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use simulator::mission::Plan;
use simulator::scenario::{Fault, FaultKind};
use simulator::wind::WindSpec;
use wire::Alarm;

/// The three disjoint ranges a simulated flight's seed falls in: calibrations fly one, the
/// detector was designed on another, and what is reported comes from the third, drawn after the
/// design was frozen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SeedRange {
    /// Seeds 1 to 99 999 999: the flights the detector was designed and tuned on (`evaluate`'s
    /// default); figures from them are not a held-out result.
    Development,
    /// Seeds 100 000 000 to 899 999 999: flights nobody looked at while designing.
    HeldOut,
    /// Seeds 900 000 000 and up: the flights `calibrate --simulated` learns from.
    Calibration,
}

impl SeedRange {
    /// The range `seed` falls in.
    pub fn of(seed: u64) -> SeedRange {
        match seed {
            0..100_000_000 => SeedRange::Development,
            100_000_000..900_000_000 => SeedRange::HeldOut,
            _ => SeedRange::Calibration,
        }
    }

    /// The range all `seeds` fall in, or two of the ranges they straddle.
    pub fn of_all(
        mut seeds: impl Iterator<Item = u64>,
    ) -> Result<SeedRange, (SeedRange, SeedRange)> {
        let first = SeedRange::of(seeds.next().unwrap_or(1));
        match seeds.map(SeedRange::of).find(|r| *r != first) {
            Some(other) => Err((first, other)),
            None => Ok(first),
        }
    }

    /// What the range is, in a phrase.
    pub fn describe(self) -> &'static str {
        match self {
            SeedRange::Development => {
                "the development range (seeds below 100000000: the detector was designed on them, so this is not a held-out result)"
            }
            SeedRange::HeldOut => {
                "a held-out range (seeds 100000000 to 899999999: never used while the detector was designed)"
            }
            SeedRange::Calibration => {
                "the calibration range (seeds 900000000 and up: calibrate --simulated learns from them)"
            }
        }
    }
}

/// How long a fault lasts in a campaign flight, s; the flight ends 2 s after it.
pub const FAULT_S: f64 = 10.0;
/// Onsets are drawn in this interval of flight time, s (after take-off, in the mission's legs).
pub const ONSET_S: (f64, f64) = (25.0, 60.0);
/// Largest mean wind of a flight, m/s.
pub const MAX_WIND: f64 = 8.0;
/// Largest turbulence of a flight, m/s.
pub const MAX_TURBULENCE: f64 = 1.0;

/// One fault at one size, as the campaign injects it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Case {
    /// The class a correct alarm names.
    #[serde(serialize_with = "class_name")]
    pub class: Alarm,
    /// The fault's kind, as SITL injects it.
    #[serde(serialize_with = "kind_name")]
    pub kind: FaultKind,
    /// Its size: GPS glitch m, baro drift m/s, accelerometer bias m/s^2, gyro noise deg/s, the
    /// share of one motor's thrust left.
    pub size: f64,
    /// The size's unit.
    pub unit: &'static str,
}

pub(crate) fn class_name<S: serde::Serializer>(c: &Alarm, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(c.name())
}

fn kind_name<S: serde::Serializer>(k: &FaultKind, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(k.name())
}

/// The campaign's faults and sizes.
pub const CASES: [Case; 13] = {
    const fn case(class: Alarm, kind: FaultKind, size: f64, unit: &'static str) -> Case {
        Case {
            class,
            kind,
            size,
            unit,
        }
    }
    use Alarm as C;
    use FaultKind as K;
    [
        case(C::Gps, K::GpsGlitch, 2.0, "m"),
        case(C::Gps, K::GpsGlitch, 5.0, "m"),
        case(C::Gps, K::GpsGlitch, 15.0, "m"),
        case(C::Baro, K::BaroDrift, 0.1, "m/s"),
        case(C::Baro, K::BaroDrift, 0.5, "m/s"),
        case(C::Accel, K::AccelBias, 0.2, "m/s^2"),
        case(C::Accel, K::AccelBias, 0.5, "m/s^2"),
        case(C::Accel, K::AccelBias, 1.0, "m/s^2"),
        case(C::Gyro, K::GyroNoise, 5.0, "deg/s"),
        case(C::Gyro, K::GyroNoise, 15.0, "deg/s"),
        case(C::Gyro, K::GyroNoise, 30.0, "deg/s"),
        case(C::Actuator, K::Motor, 0.9, "thrust"),
        case(C::Actuator, K::Motor, 0.7, "thrust"),
    ]
};

/// One flight of a campaign, drawn from its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightSpec {
    /// Seed of the mission, the wind and the sensors' noise.
    pub seed: u64,
    /// The mission.
    pub plan: Plan,
    /// The wind.
    pub wind: WindSpec,
    /// The fault and the case it stands for (none: a fault-free flight, flown to its landing).
    pub fault: Option<(usize, Fault)>,
}

impl FlightSpec {
    /// A fault-free flight: a random mission in random wind, flown to its landing.
    pub fn fault_free(seed: u64) -> FlightSpec {
        let mut rng = StdRng::seed_from_u64(seed ^ 0x00fa_u64.rotate_left(40));
        FlightSpec {
            seed,
            plan: Plan::random(seed),
            wind: draw_wind(&mut rng),
            fault: None,
        }
    }

    /// A flight with case `case`'s fault, its onset, direction (and motor) drawn from the seed;
    /// the mission flies its waypoints twice, so that it is in the air when the fault ends.
    pub fn faulty(seed: u64, case: usize) -> FlightSpec {
        let mut rng = StdRng::seed_from_u64(seed ^ 0xfa17_u64.rotate_left(40));
        let wind = draw_wind(&mut rng);
        let c = CASES[case];
        let start_s = rng.random_range(ONSET_S.0..ONSET_S.1);
        let direction = unit_vector(&mut rng);
        let value = match c.kind {
            FaultKind::GpsGlitch | FaultKind::AccelBias => direction.map(|d| d * c.size),
            FaultKind::BaroDrift => [
                if rng.random_bool(0.5) {
                    c.size
                } else {
                    -c.size
                },
                0.0,
                0.0,
            ],
            FaultKind::GyroNoise => [c.size, 0.0, 0.0],
            FaultKind::Motor => [c.size, f64::from(1u8 << rng.random_range(0..4u8)), 0.0],
        };
        let mut plan = Plan::random(seed);
        let legs = plan.waypoint.clone();
        plan.waypoint
            .splice(0..0, legs[..legs.len() - 1].iter().cloned());
        FlightSpec {
            seed,
            plan,
            wind,
            fault: Some((
                case,
                Fault {
                    kind: c.kind,
                    value,
                    start_s,
                    ramp_s: 0.0,
                    end_s: Some(start_s + FAULT_S),
                },
            )),
        }
    }
}

/// The seeds of a campaign's flights ([`campaign`]'s).
pub fn campaign_seeds(seed: u64, fault_free: usize, per_case: usize) -> impl Iterator<Item = u64> {
    let cases = (0..CASES.len() as u64).flat_map(move |case| {
        let base = seed + 1_000_000 * (case + 1);
        base..base + per_case as u64
    });
    (seed..seed + fault_free as u64).chain(cases)
}

/// A campaign's flights: `fault_free` fault-free ones from seed `seed` on, then `per_case` per
/// case of [`CASES`], each case's seeds from `seed + 1 000 000 (case + 1)` on.
pub fn campaign(seed: u64, fault_free: usize, per_case: usize) -> Vec<FlightSpec> {
    let mut specs: Vec<FlightSpec> = (0..fault_free as u64)
        .map(|i| FlightSpec::fault_free(seed + i))
        .collect();
    for case in 0..CASES.len() {
        let base = seed + 1_000_000 * (case as u64 + 1);
        specs.extend((0..per_case as u64).map(|i| FlightSpec::faulty(base + i, case)));
    }
    specs
}

fn draw_wind(rng: &mut StdRng) -> WindSpec {
    WindSpec {
        speed: rng.random_range(0.0..MAX_WIND),
        direction_deg: rng.random_range(0.0..360.0),
        turbulence: rng.random_range(0.0..MAX_TURBULENCE),
        ..WindSpec::default()
    }
}

/// A direction drawn uniformly on the sphere.
fn unit_vector(rng: &mut StdRng) -> [f64; 3] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let r = (1.0 - z * z).sqrt();
    [r * angle.cos(), r * angle.sin(), z]
}
