//! The residuals the detector tests: the observer's residual of each sensor channel, and two
//! structured residuals that involve one sensor alone, so that a fault of any other sensor
//! leaves them unchanged (analytical redundancy; J. Gertler, "Fault Detection and Diagnosis in
//! Engineering Systems", 1998, ch. 6, parity relations):
//!
//! - `gps_step_n/e/d`, at each new GPS fix: the position's change since the last fix minus the
//!   trapezoidal integral of the fix's own velocity, `dp - (v + v_last) dt / 2`. It is a few
//!   decimetres of noise in flight and jumps by a glitch's size on the fix where it starts.
//! - `baro_gps`, at each new GPS fix: the barometric altitude's mean since the last fix, plus the
//!   GPS down position at the interval's middle, plus the GPS lag times its down velocity: the
//!   disagreement of the two height sensors, whatever the observer estimates. The GPS lag is
//!   learnt by calibration (the least-squares fit of the disagreement on the down velocity).

use std::fmt;

use crate::output::{N_OUTPUTS, Output};

/// The sensor channels the detector can test (the observer's first 16 outputs).
pub const SENSOR_CHANNELS: usize = 16;
/// Residuals the detector can test.
pub const SIGNALS: usize = SENSOR_CHANNELS + 4;

/// One residual the detector tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Signal {
    /// The observer's residual of a sensor channel.
    Sensor(Output),
    /// A GPS fix's position step against its velocity, per NED axis (0, 1, 2).
    GpsStep(usize),
    /// Barometric altitude against GPS height.
    BaroGps,
}

impl Signal {
    /// Every residual, in the detector's order.
    pub const ALL: [Signal; SIGNALS] = {
        let mut all = [Signal::BaroGps; SIGNALS];
        let mut i = 0;
        while i < SENSOR_CHANNELS {
            all[i] = Signal::Sensor(Output::ALL[i]);
            i += 1;
        }
        all[SENSOR_CHANNELS] = Signal::GpsStep(0);
        all[SENSOR_CHANNELS + 1] = Signal::GpsStep(1);
        all[SENSOR_CHANNELS + 2] = Signal::GpsStep(2);
        all
    };

    /// Name, as the `[detection]` table writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Signal::Sensor(output) => output.name(),
            Signal::GpsStep(0) => "gps_step_n",
            Signal::GpsStep(1) => "gps_step_e",
            Signal::GpsStep(_) => "gps_step_d",
            Signal::BaroGps => "baro_gps",
        }
    }

    /// Its position in [`Signal::ALL`], as an alarm event's `signal` says it
    /// ([`wire::SIGNAL_NAMES`]).
    pub fn index(self) -> u32 {
        Signal::ALL
            .iter()
            .position(|s| *s == self)
            .expect("every signal") as u32
    }

    /// The residual of that name.
    pub fn named(name: &str) -> Option<Signal> {
        Signal::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Whether it can be evaluated when the observer measures `measured`.
    pub fn available(self, measured: &[Output]) -> bool {
        let has = |o: Output| measured.contains(&o);
        match self {
            Signal::Sensor(output) => has(output),
            Signal::GpsStep(axis) => {
                has(Output::ALL[axis]) && has(Output::ALL[Output::GpsVn.index() + axis])
            }
            Signal::BaroGps => has(Output::BaroAlt) && has(Output::GpsD),
        }
    }
}

impl fmt::Display for Signal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Longest interval between two fixes the GPS step is taken across, s.
const MAX_FIX_INTERVAL_S: f64 = 1.0;

/// The last GPS fix, for the step residual.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    time_us: u64,
    position: [f64; 3],
    velocity: [f64; 3],
}

/// The structured residuals of one frame (NaN where the frame does not give them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParityValues {
    /// Whether the frame brought a new GPS fix.
    pub fix: bool,
    /// The GPS step per axis, at a new fix (NaN at the first fix, or one after a gap).
    pub gps_step: [f64; 3],
    /// The height disagreement, at a new fix.
    pub baro_gps: f64,
    /// That disagreement without the lag term, and the down velocity it was fitted on.
    pub baro_gps_unlagged: (f64, f64),
}

/// Intervals between fixes the fix period is the median of.
const PERIOD_INTERVALS: usize = 15;

/// The last intervals between fixes, s: their median is the GPS's fix period, whatever a few
/// fixes seen late or early (or missed) did.
#[derive(Debug, Clone, Copy, Default)]
struct FixIntervals {
    seen: [f64; PERIOD_INTERVALS],
    count: usize,
}

impl FixIntervals {
    fn add(&mut self, seen: f64) {
        self.seen[self.count % PERIOD_INTERVALS] = seen;
        self.count += 1;
    }

    /// The median of the intervals held (none before the first).
    fn period_s(&self) -> Option<f64> {
        let n = self.count.min(PERIOD_INTERVALS);
        let mut sorted = self.seen;
        let held = &mut sorted[..n];
        held.sort_unstable_by(f64::total_cmp);
        (n > 0).then(|| held[n / 2])
    }
}

/// Computes the structured residuals from each frame's measurement.
#[derive(Debug, Clone, Default)]
pub struct Parity {
    gps_lag_s: f64,
    last: Option<Fix>,
    /// The intervals between fixes, for the fix period.
    intervals: FixIntervals,
    baro_sum: f64,
    baro_count: u32,
}

impl Parity {
    /// The structured residuals of a GPS with lag `gps_lag_s`.
    pub fn new(gps_lag_s: f64) -> Parity {
        Parity {
            gps_lag_s,
            ..Parity::default()
        }
    }

    /// Forgets the last fix and the fix period.
    pub fn reset(&mut self) {
        self.last = None;
        self.intervals = FixIntervals::default();
        (self.baro_sum, self.baro_count) = (0.0, 0);
    }

    /// The structured residuals after the frame with measurement `y` (over all output channels,
    /// NaN where not measured).
    pub fn update(&mut self, time_us: u64, y: &[f64; N_OUTPUTS]) -> ParityValues {
        let baro = y[Output::BaroAlt.index()];
        let mut values = ParityValues {
            fix: false,
            gps_step: [f64::NAN; 3],
            baro_gps: f64::NAN,
            baro_gps_unlagged: (f64::NAN, f64::NAN),
        };
        let fix = Fix {
            time_us,
            position: [y[0], y[1], y[2]],
            velocity: [y[3], y[4], y[5]],
        };
        let fresh = match self.last {
            None => true,
            Some(last) => last.position != fix.position || last.velocity != fix.velocity,
        };
        if !fresh {
            self.baro_sum += baro;
            self.baro_count += 1;
            return values;
        }
        values.fix = true;
        if let Some(last) = self.last {
            let seen = time_us.saturating_sub(last.time_us) as f64 * 1e-6;
            let dt = self.fix_interval(seen);
            if dt > 0.0 && seen <= MAX_FIX_INTERVAL_S {
                values.gps_step = std::array::from_fn(|i| {
                    fix.position[i]
                        - last.position[i]
                        - 0.5 * (fix.velocity[i] + last.velocity[i]) * dt
                });
                if self.baro_count > 0 {
                    let baro_mean = self.baro_sum / f64::from(self.baro_count);
                    let d = 0.5 * (fix.position[2] + last.position[2]);
                    let vd = 0.5 * (fix.velocity[2] + last.velocity[2]);
                    values.baro_gps_unlagged = (baro_mean + d, vd);
                    values.baro_gps = baro_mean + d + self.gps_lag_s * vd;
                }
            }
        }
        self.last = Some(fix);
        (self.baro_sum, self.baro_count) = (baro, 1);
        values
    }

    /// The time between two fixes the frames saw `seen` s apart. A receiver fixes at exact
    /// epochs, but the frames see each fix when the autopilot's GPS driver has read it, tens of
    /// milliseconds late or early at times (ArduPilot SITL: 0.241 s, then 0.159 s, for a 5 Hz
    /// GPS), and 40 ms at 5 m/s is a 0.2 m step: the interval is taken as the whole number of
    /// fix periods nearest to it, the period the median of the last intervals.
    fn fix_interval(&mut self, seen: f64) -> f64 {
        self.intervals.add(seen);
        match self.intervals.period_s() {
            Some(period) if period > 0.0 => (seen / period).round().max(1.0) * period,
            _ => seen,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_availability_follows_the_measured_channels() {
        for r in Signal::ALL {
            assert_eq!(Signal::named(r.name()), Some(r));
            // the C side names a residual by its index in the wire's list
            assert_eq!(wire::SIGNAL_NAMES[r.index() as usize], r.name());
        }
        for (i, test) in crate::detection::detector::TESTS.iter().enumerate() {
            assert_eq!(wire::AlarmTest::ALL[i + 1].name(), *test);
        }
        assert_eq!(Signal::named("n"), None);
        assert!(Signal::BaroGps.available(Output::SENSORS));
        assert!(!Signal::BaroGps.available(&[Output::BaroAlt]));
        assert!(Signal::GpsStep(2).available(&[Output::GpsD, Output::GpsVd]));
        assert!(!Signal::GpsStep(2).available(&[Output::GpsD, Output::GpsVn]));
    }

    #[test]
    fn the_gps_step_is_zero_for_a_consistent_track_and_a_glitch_on_its_first_fix() {
        // constant acceleration: the trapezoid is exact
        let (a, v0) = ([0.4, -0.2, 0.0], [3.0, 1.0, 0.0]);
        let y_at = |t: f64, glitch: f64| {
            let mut y = [f64::NAN; N_OUTPUTS];
            for i in 0..3 {
                y[i] = v0[i] * t + 0.5 * a[i] * t * t + if i == 0 { glitch } else { 0.0 };
                y[3 + i] = v0[i] + a[i] * t;
            }
            y[Output::BaroAlt.index()] = -y[2] + 0.3;
            y
        };
        let mut parity = Parity::default();
        let first = parity.update(0, &y_at(0.0, 0.0));
        assert!(
            first.gps_step.iter().all(|s| s.is_nan()),
            "no step at the first fix"
        );
        assert!(first.baro_gps.is_nan());
        let step = parity.update(200_000, &y_at(0.2, 0.0)).gps_step;
        assert!(step.iter().all(|s| s.abs() < 1e-12), "{step:?}");
        // a held fix is no new fix
        let held = parity.update(201_000, &y_at(0.2, 0.0));
        assert!(held.gps_step.iter().all(|s| s.is_nan()));
        let glitch = parity.update(400_000, &y_at(0.4, 5.0));
        assert!(
            (glitch.gps_step[0] - 5.0).abs() < 1e-9 && glitch.gps_step[1].abs() < 1e-9,
            "{glitch:?}"
        );
        // the barometer reads 0.3 m above the GPS height, held over the fix interval
        assert!((glitch.baro_gps - 0.3).abs() < 1e-9, "{}", glitch.baro_gps);
    }

    #[test]
    fn fixes_seen_late_or_early_are_stepped_across_their_epochs() {
        // a track at 5 m/s north, fixed every 0.2 s; the frames see every fifth fix 40 ms late
        // (as in SITL: 0.241 s, then 0.159 s)
        let y_at = |epoch: u64| {
            let mut y = [f64::NAN; N_OUTPUTS];
            let t = epoch as f64 * 0.2;
            y[..6].copy_from_slice(&[5.0 * t, 0.0, -10.0, 5.0, 0.0, 0.0]);
            y[Output::BaroAlt.index()] = 10.0;
            y
        };
        let mut parity = Parity::default();
        let mut worst = 0.0f64;
        for epoch in 0..60 {
            let jitter = if epoch % 5 == 3 { 40_000 } else { 0 };
            let seen_us = (epoch * 200_000) as i64 + jitter;
            let step = parity.update(seen_us as u64, &y_at(epoch)).gps_step[0];
            if epoch > 1 {
                worst = worst.max(step.abs());
            }
        }
        // 40 ms late is 0.2 m at 5 m/s
        assert!(worst < 1e-9, "a step of {worst} m from the jitter alone");
        // a missed fix is two epochs
        let across = parity.update(62 * 200_000, &y_at(62)).gps_step[0];
        assert!(across.abs() < 1e-9, "{across}");
    }
}
