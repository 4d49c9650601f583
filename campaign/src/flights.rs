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

/// The case that stands for each class in two-fault flights, and the delay its single-fault goal
/// (DETECTION.md) allows, s: a GPS glitch of 5 m, a baro drift of 0.5 m/s, an accelerometer bias
/// of 0.5 m/s^2, gyro noise of 30 deg/s, a motor at 70 %.
pub const REPRESENTATIVES: [(usize, f64); 5] =
    [(1, 0.4), (4, 3.0), (6, 1.0), (10, 0.25), (12, 0.3)];

/// The second fault's onset after the first's, s: the first still acts (it lasts until the
/// second ends).
pub const SECOND_AFTER_S: (f64, f64) = (2.0, 10.0);

/// How much later than its single-fault goal the second fault may be named, s.
pub const SECOND_MARGIN_S: f64 = 0.5;

/// A two-fault case: [`REPRESENTATIVES`]' `first`, then, [`SECOND_AFTER_S`] later, `second`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Pair {
    /// The first fault's representative, a [`REPRESENTATIVES`] index.
    pub first: usize,
    /// The second's.
    pub second: usize,
}

impl Pair {
    /// The first fault's case ([`CASES`]).
    pub fn first_case(self) -> Case {
        CASES[REPRESENTATIVES[self.first].0]
    }

    /// The second fault's case.
    pub fn second_case(self) -> Case {
        CASES[REPRESENTATIVES[self.second].0]
    }

    /// The latest delay from the second's onset that names it in time, s.
    pub fn second_goal_s(self) -> f64 {
        REPRESENTATIVES[self.second].1 + SECOND_MARGIN_S
    }
}

/// Every ordered pair of two of the five classes.
pub const PAIRS: [Pair; 20] = {
    let mut pairs = [Pair {
        first: 0,
        second: 0,
    }; 20];
    let (mut first, mut k) = (0, 0);
    while first < 5 {
        let mut second = 0;
        while second < 5 {
            if second != first {
                pairs[k] = Pair { first, second };
                k += 1;
            }
            second += 1;
        }
        first += 1;
    }
    pairs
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
    /// In a two-fault flight, the second fault and its pair's [`PAIRS`] index.
    pub second: Option<(usize, Fault)>,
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
            second: None,
        }
    }

    /// A flight with case `case`'s fault, its onset, direction (and motor) drawn from the seed;
    /// the mission flies its waypoints twice, so that it is in the air when the fault ends.
    pub fn faulty(seed: u64, case: usize) -> FlightSpec {
        let mut rng = StdRng::seed_from_u64(seed ^ 0xfa17_u64.rotate_left(40));
        let wind = draw_wind(&mut rng);
        let start_s = rng.random_range(ONSET_S.0..ONSET_S.1);
        let fault = draw_fault(&mut rng, CASES[case], start_s);
        let mut plan = Plan::random(seed);
        let legs = plan.waypoint.clone();
        plan.waypoint
            .splice(0..0, legs[..legs.len() - 1].iter().cloned());
        FlightSpec {
            seed,
            plan,
            wind,
            fault: Some((case, fault)),
            second: None,
        }
    }

    /// A flight with pair `pair`'s two faults ([`PAIRS`]): the first as [`FlightSpec::faulty`]
    /// draws it, lasting until the second ends, and the second drawn [`SECOND_AFTER_S`] after it.
    pub fn two_faults(seed: u64, pair: usize) -> FlightSpec {
        let p = PAIRS[pair];
        let mut spec = FlightSpec::faulty(seed, REPRESENTATIVES[p.first].0);
        let mut rng = StdRng::seed_from_u64(seed ^ 0x2fa1_u64.rotate_left(40));
        let first = &mut spec.fault.as_mut().expect("faulty").1;
        let start_s = first.start_s + rng.random_range(SECOND_AFTER_S.0..SECOND_AFTER_S.1);
        let second = draw_fault(&mut rng, p.second_case(), start_s);
        first.end_s = second.end_s;
        // the mission flies its waypoints three times, so that it is in the air to the end
        let legs = Plan::random(seed).waypoint;
        spec.plan
            .waypoint
            .splice(0..0, legs[..legs.len() - 1].iter().cloned());
        spec.second = Some((pair, second));
        spec
    }

    /// The faults, in their order.
    pub fn faults(&self) -> impl Iterator<Item = &Fault> {
        self.fault.iter().chain(&self.second).map(|(_, f)| f)
    }
}

/// Case `c`'s fault from `start_s`, for [`FAULT_S`], its direction (and motor) drawn from `rng`.
fn draw_fault(rng: &mut StdRng, c: Case, start_s: f64) -> Fault {
    {
        let direction = unit_vector(rng);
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
        Fault {
            kind: c.kind,
            value,
            start_s,
            ramp_s: 0.0,
            end_s: Some(start_s + FAULT_S),
        }
    }
}

/// How many flights of each kind a campaign flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    /// Fault-free flights.
    pub fault_free: usize,
    /// Flights per case of [`CASES`].
    pub per_case: usize,
    /// Flights per pair of [`PAIRS`].
    pub per_pair: usize,
}

impl Counts {
    /// Each kind's seeds from `seed`: the fault-free flights' from it on, case `k`'s from
    /// `seed + 1 000 000 (k + 1)` on, and pair `p`'s after the cases', from
    /// `seed + 1 000 000 (14 + p)` on.
    fn seeds(self, seed: u64) -> impl Iterator<Item = (Option<usize>, Option<usize>, u64)> {
        let block = move |k: usize, n: usize| {
            let base = seed + 1_000_000 * (k as u64 + 1);
            base..base + n as u64
        };
        let cases = (0..CASES.len())
            .flat_map(move |k| block(k, self.per_case).map(move |s| (Some(k), None, s)));
        let pairs = (0..PAIRS.len()).flat_map(move |p| {
            block(CASES.len() + p, self.per_pair).map(move |s| (None, Some(p), s))
        });
        (seed..seed + self.fault_free as u64)
            .map(|s| (None, None, s))
            .chain(cases)
            .chain(pairs)
    }
}

/// The seeds of a campaign's flights ([`campaign`]'s).
pub fn campaign_seeds(seed: u64, counts: Counts) -> impl Iterator<Item = u64> {
    counts.seeds(seed).map(|(_, _, s)| s)
}

/// A campaign's flights, from seed `seed` on ([`Counts::seeds`]).
pub fn campaign(seed: u64, counts: Counts) -> Vec<FlightSpec> {
    counts
        .seeds(seed)
        .map(|(case, pair, s)| match (case, pair) {
            (Some(k), _) => FlightSpec::faulty(s, k),
            (_, Some(p)) => FlightSpec::two_faults(s, p),
            _ => FlightSpec::fault_free(s),
        })
        .collect()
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
